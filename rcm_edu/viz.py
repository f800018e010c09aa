"""The robot in 3-D in the browser: a meshcat scene, over the notebook's widget connection or a loopback server.

:class:`Viewer` shows the RCM robot, the remote centre, the frames, the camera's frustum, the table and targets
of a :class:`rcm_edu.scene.Scene` (drawn by :mod:`rcm_edu.viewer_drawing`), a marker for a clicked point and a
trail of the tip's path. World frame {W}, metres.

Two transports carry the same meshcat commands to meshcat's browser viewer. ``"widget"``
(:mod:`rcm_edu.viewer_widget`): a widget the notebook displays, over the connection the notebook
already has, so it works wherever the notebook does (JupyterHub, Binder, an SSH tunnel to Jupyter's
port, Voilà) and opens no port; the kernel keeps the scene, so every page that shows the widget
shows all of it. ``"server"`` (:mod:`rcm_edu.viewer_server`): a meshcat page at :attr:`Viewer.url`, served
on 127.0.0.1 by one server process per kernel, for scripts. ``"auto"`` (the default) picks ``"widget"`` in a
kernel with widgets (:func:`choose_transport`).

A dead server is noticed at the next drawing call: the viewer logs one warning, :attr:`Viewer.offline` says
why, and from then on its drawing calls do nothing, so a script or the click app carries on without the 3-D
view. A new :class:`Viewer` starts a new server.
"""

from __future__ import annotations

import html
import importlib.util
import os
import sys
import warnings
from pathlib import Path

import numpy as np

with warnings.catch_warnings():
    # meshcat 0.3.2 imports zmq.eventloop.ioloop, which pyzmq >= 17 deprecates (harmless).
    warnings.filterwarnings("ignore", "zmq.eventloop.ioloop is deprecated", DeprecationWarning)
    import meshcat.animation
    from meshcat.visualizer import Visualizer

from .camera import PinholeCamera
from .errors import ClosedError, InputError, InputTypeError
from .params import CameraSpec, RCMParams
from .scene import Box, Scene, Sphere, default_scene
from .validation import as_vectors, default, flag, instance, integer, real
from .viewer_drawing import (
    ROOT,
    animate_transform,
    draw_scene,
    draw_shape,
    moving_transforms,
    path_name,
    trail_object,
    translation,
)
from .viewer_server import DEFAULT_PORT, ServerTransport

#: The longest trail a viewer keeps, tip positions.
MAX_TRAIL_LENGTH = 1_000_000
#: The transports a Viewer takes ("auto" picks one of the other two: :func:`choose_transport`).
TRANSPORTS = ("auto", "widget", "server")


def choose_transport(transport: str = "auto") -> str:
    """The transport a :class:`Viewer` uses: ``"widget"`` or ``"server"``, for ``"auto"`` the one that works here.

    ``"auto"`` is ``"widget"`` when this process is a Jupyter kernel (ipykernel's shell is running: a frontend
    with widgets may show them; one without shows the widget's one-line text) and ipywidgets and anywidget are
    installed, else ``"server"`` (a script, a terminal IPython, a test run).

    >>> choose_transport("server"), choose_transport("auto")  # no kernel runs these doctests
    ('server', 'server')
    """
    if transport not in TRANSPORTS:
        raise InputError(f"Viewer: transport must be one of {', '.join(map(repr, TRANSPORTS))}, got {transport!r}")
    if transport != "auto":
        return transport
    return "widget" if in_kernel() and all(importlib.util.find_spec(m) for m in ("ipywidgets", "anywidget")) \
        else "server"


def in_kernel() -> bool:
    """Whether this process is a Jupyter kernel (ipykernel's shell runs), without importing IPython if it is not."""
    if "ipykernel" not in sys.modules:
        return False
    shell = sys.modules["IPython"].get_ipython() if "IPython" in sys.modules else None
    return getattr(shell, "kernel", None) is not None



def snapshot_cell(page: str, height: int):
    """The HTML page ``page`` as a cell's output: an iframe ``height`` px high holding it (``srcdoc``)."""
    from IPython.display import HTML

    frame = f'<iframe srcdoc="{html.escape(page, quote=True)}" style="width: 100%; height: {int(height)}px; border: 0">'
    return HTML(f"<div>{frame}</iframe></div>")


# --------------------------------------------------------------------------------------------
# The viewer.


class Viewer:
    """The RCM robot in a meshcat scene: a widget (:attr:`widget`) or a page at :attr:`url` (http://127.0.0.1:PORT/static/).

    Parameters
    ----------
    params : RCMParams, optional
        The robot; its joint limits check every pose shown.
    scene : rcm_edu.scene.Scene, optional
        Table and targets, as the PyBullet world has them (``default_scene()`` by default).
    camera : PinholeCamera or CameraSpec, optional
        The eye-in-hand camera whose frustum is drawn, as :class:`rcm_edu.RCMSim` takes it;
        default ``PinholeCamera.from_spec(CameraSpec())``.
    transport : {"auto", "widget", "server"}
        How the scene reaches the browser (:func:`choose_transport`; "auto": a widget in a Jupyter kernel, the
        server elsewhere). A widget viewer has no port, server or URL.
    port : int
        Server mode: first web port tried, 1024 to 65535 if this process has no server yet (the next free one is
        used and a warning logged when it is taken). Ignored when the server already runs, and in widget mode.
    frustum_depth : float
        Depth (m) to which the frustum is drawn.
    trail_length : int
        How many tip positions the trail keeps (the oldest are dropped).

    The viewer starts at ``params.home``. Close it with :meth:`close` or use it as a context
    manager; the server stops with the process's last open viewer. A widget viewer keeps the whole
    scene in the kernel (:class:`rcm_edu.viewer_widget.SceneTree`): every page showing the widget,
    also one loaded later, shows it all; ``save_html`` writes it.

    >>> with Viewer() as viewer:
    ...     viewer.show([0.3, -1.0, 0.25])
    ...     viewer.url.startswith("http://127.0.0.1:")
    True
    """

    def __init__(self, params: RCMParams | None = None, scene: Scene | None = None, camera=None, *,
                 transport: str = "auto", port: int = DEFAULT_PORT, frustum_depth: float = 0.12,
                 trail_length: int = 2000):
        self.params = default(params, RCMParams, "params", "Viewer")
        self.scene = default_scene() if scene is None else instance(scene, Scene, "scene", "Viewer")
        instance(camera, (PinholeCamera, CameraSpec, type(None)), "camera", "Viewer")
        if camera is None or isinstance(camera, CameraSpec):
            camera = PinholeCamera.from_spec(camera)
        self.camera = camera
        # Port 0 would let the OS choose a port the server does not report: refused, as privileged ports are.
        port = integer(port, "port", "Viewer", low=1024, high=65535)
        self.frustum_depth = real(frustum_depth, "frustum_depth", "Viewer", low=0.0, low_open=True, unit="m")
        self.trail_length = integer(trail_length, "trail_length", "Viewer", low=2, high=MAX_TRAIL_LENGTH)
        self.transport = choose_transport(instance(transport, str, "transport", "Viewer"))
        self._trail: list[np.ndarray] = []
        self._q = None
        if self.transport == "widget":
            from .viewer_widget import WidgetTransport

            self._transport = WidgetTransport()
        else:
            self._transport = ServerTransport(port)
        self._vis = Visualizer(window=self._transport.window)
        self._closed = False
        try:
            with self._transport.batch():
                draw_scene(self._vis, self.params, self.scene, self.camera, self.frustum_depth)
                self.show(self.params.home)
        except BaseException:
            self.close()
            raise

    # -- public ---------------------------------------------------------------------------

    @property
    def widget(self):
        """What a notebook displays in widget mode (a :class:`~rcm_edu.viewer_widget.ViewerWidget`); None otherwise."""
        return self._transport.widget

    @property
    def port(self) -> int | None:
        """The server's web port (127.0.0.1); None in widget mode."""
        return self._transport.port

    @property
    def port_note(self) -> str | None:
        """Why the server is not on the port asked for ("" when it is; None in widget mode); :meth:`cell` shows it."""
        return self._transport.port_note

    @property
    def url(self) -> str | None:
        """The viewer's page, ``http://127.0.0.1:PORT/static/``; None in widget mode."""
        return self._transport.url

    @property
    def offline(self) -> str:
        """Why the 3-D view is off ("" while the server answers): its server exited or stopped answering.

        Drawing calls then do nothing (the warning is logged once); :attr:`q` and :attr:`trail` still
        follow the poses shown. A new :class:`Viewer` starts a new server.
        """
        return self._transport.offline

    @property
    def server_pid(self) -> int | None:
        """The process id of the meshcat server this viewer talks to; None in widget mode."""
        return self._transport.pid

    @property
    def q(self) -> np.ndarray:
        """The pose shown, ``(theta1, theta2, d)`` in (rad, rad, m)."""
        return self._q.copy()

    @property
    def trail(self) -> np.ndarray:
        """The tip positions of the trail, world frame, m, shape (N, 3), oldest first."""
        return np.array(self._trail).reshape(-1, 3)

    def show(self, q) -> None:
        """Draw the robot at ``q = (theta1, theta2, d)`` (rad, rad, m) and extend the tip's trail.

        Raises :class:`InputError` (NaN, wrong shape) or :class:`JointLimitError` (outside the
        limits) before anything is drawn: the scene stays as it was.
        """
        self._check_open()
        q = self._check_pose(q)
        transforms = moving_transforms(q, self.params)
        with self._batch():  # widget mode: one message
            for path, T in transforms.items():
                self._vis[path].set_transform(T)
            self._q = q
            self._extend_trail(transforms[f"{ROOT}/needle"][:3, 3][None, :])

    def play(self, trajectory, dt: float = 1 / 30, repetitions: int = 1) -> None:
        """Play a joint trajectory (N, 3), one pose every ``dt`` seconds, as a meshcat animation.

        Every pose is checked first (nothing is sent if one is bad). The browser plays the clip
        (its Animations panel replays it); the static scene, :attr:`q` and the trail move to the
        trajectory's end, the trail gaining its whole tip path.
        """
        self._check_open()
        qs = self.params.check_q(trajectory, name="trajectory")
        if qs.ndim != 2 or len(qs) < 2:
            raise InputError(f"trajectory must have shape (N, 3) with N >= 2, got shape {qs.shape}")
        dt = real(dt, "dt", "Viewer.play", low=0.0, low_open=True, unit="s")
        repetitions = integer(repetitions, "repetitions", "Viewer.play", low=1, high=10_000)
        frames = [moving_transforms(q, self.params) for q in qs]
        animation = meshcat.animation.Animation(default_framerate=1 / dt)
        for i, transforms in enumerate(frames):
            with animation.at_frame(self._vis, i) as frame:
                for path, T in transforms.items():
                    animate_transform(frame[path], T)
        with self._batch():
            for path, T in frames[-1].items():  # the static scene: where the clip ends
                self._vis[path].set_transform(T)
            self._q = qs[-1]
            self._vis.set_animation(animation, play=True, repetitions=int(repetitions))
            self._extend_trail(np.array([f[f"{ROOT}/needle"][:3, 3] for f in frames]))

    def set_targets(self, targets) -> None:
        """Replace the drawn targets by ``targets``, a sequence of :class:`rcm_edu.scene.Box` / ``Sphere``."""
        self._check_open()
        if isinstance(targets, (str, bytes)) or not hasattr(targets, "__iter__"):
            raise InputTypeError(f"Viewer.set_targets: targets must be a sequence of Box or Sphere, got "
                                 f"{type(targets).__name__}")
        targets = tuple(targets)
        for t in targets:
            if not isinstance(t, (Box, Sphere)):
                raise InputTypeError(f"Viewer.set_targets: targets must be rcm_edu.scene.Box or Sphere objects, "
                                     f"got {type(t).__name__}")
        with self._batch():
            self._vis[f"{ROOT}/targets"].delete()
            for t in targets:
                draw_shape(self._vis[f"{ROOT}/targets/{path_name(t.name)}"], t)
        self.scene = Scene(self.scene.table, targets)

    def mark_point(self, p) -> None:
        """Show the clicked-point marker (an orange dot) at ``p`` (world frame, m)."""
        self._check_open()
        p = as_vectors(p, "p", where="Viewer.mark_point")
        if p.shape != (3,):
            raise InputError(f"p must be one point of shape (3,), got shape {p.shape}")
        marker = self._vis[f"{ROOT}/marker"]
        with self._batch():
            marker.set_transform(translation(p))
            marker.set_property("visible", True)

    def clear_mark(self) -> None:
        """Hide the clicked-point marker."""
        self._check_open()
        self._vis[f"{ROOT}/marker"].set_property("visible", False)

    def clear_trail(self) -> None:
        """Forget the tip's trail; it starts again from the next pose shown."""
        self._check_open()
        self._trail = []
        self._vis[f"{ROOT}/trail"].delete()

    def cell(self, height: int = 420, static: bool | None = None):
        """The view for a notebook cell: the live :attr:`widget`, an iframe of the live page :attr:`url`, or a snapshot.

        Widget mode: the widget, ``height`` px high, live wherever the notebook is (``static=True``: the
        snapshot instead). Server mode: the live page is served on 127.0.0.1 by this kernel's machine, so the
        browser must run there too. Behind JupyterHub or Binder it does not (and meshcat 0.3.2's page opens its
        websocket at the server's root, which a hub's path-based proxy cannot forward): there
        ``static`` defaults to True and the cell shows :meth:`static_html`, the scene as it is now,
        re-drawn each time the cell runs. Make it the cell's last expression; its output carries
        the URL or the widget's id, so a notebook checked by nbval marks the cell ``# NBVAL_IGNORE_OUTPUT``.
        """
        self._check_open()
        height = integer(height, "height", "Viewer.cell", low=1, high=10_000, unit="px")
        static = self._transport.static_by_default() if static is None else flag(static, "static", "Viewer.cell")
        if static and not self.offline:
            return snapshot_cell(self.static_html(), height)
        return self._transport.live_cell(height)

    def static_html(self) -> str:
        """The current scene as one self-contained HTML page (three.js inlined, about 1 MB)."""
        self._check_open()
        return self._vis.static_html()

    def save_html(self, path) -> Path:
        """Write :meth:`static_html` to ``path``; returns the path."""
        path = Path(instance(path, (str, os.PathLike), "path", "Viewer.save_html"))
        path.write_text(self.static_html(), encoding="utf-8")
        return path

    def close(self) -> None:
        """Disconnect (widget mode: close the widget and its views); a server stops with its last viewer. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._transport.close()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else self.url or "widget"
        return f"<rcm_edu.Viewer {state}>"

    # -- internals ------------------------------------------------------------------------

    def _batch(self):
        """A context in which widget mode collects the commands sent and sends them as one message at its end."""
        return self._transport.batch()

    def _check_open(self) -> None:
        if self._closed:
            raise ClosedError("this Viewer is closed; create a new one")

    def _check_pose(self, q) -> np.ndarray:
        q = self.params.check_q(q)
        if q.shape != (3,):
            raise InputError(f"q must be one pose of shape (3,), got shape {q.shape}; use play() for a trajectory")
        return q

    def _extend_trail(self, tips: np.ndarray) -> None:
        if len(tips) == 1 and self._trail and np.array_equal(tips[0], self._trail[-1]):
            return  # the same pose again: nothing new to draw
        self._trail.extend(tips)
        del self._trail[:-self.trail_length]
        if len(self._trail) >= 2:
            self._vis[f"{ROOT}/trail"].set_object(trail_object(self._trail))
