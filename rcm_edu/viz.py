"""The robot in 3-D in the browser: a meshcat scene, over the notebook's widget connection or a loopback server.

:class:`Viewer` draws the RCM robot (base, yaw link, the double-parallelogram linkage of
:mod:`rcm_edu.linkage`, needle and tip), the remote centre as a red point, the world, tip and
camera frames as triads, the camera's frustum, the table and targets of a
:class:`rcm_edu.scene.Scene` (the same geometry PyBullet builds its world from), a marker for a
clicked point and a trail of the tip's path. World frame {W}, metres.

Two transports carry the same meshcat commands to meshcat's browser viewer. ``"widget"``
(:mod:`rcm_edu.viewer_widget`): a widget the notebook displays, over the connection the notebook
already has, so it works wherever the notebook does (JupyterHub, Binder, an SSH tunnel to Jupyter's
port, Voilà) and opens no port; the kernel keeps the scene, so every page that shows the widget
shows all of it. ``"server"``: a meshcat page at :attr:`Viewer.url`, for scripts. ``"auto"``
(the default) picks ``"widget"`` in a kernel with widgets (:func:`choose_transport`).

The server: one per Python process (kernel), shared by its viewers and stopped when the last
one closes, at interpreter exit, or when the process dies (the server checks that its parent
is alive). It is our own small module, :mod:`rcm_edu._meshcat_server`, which runs meshcat's
bridge with both its web and ZMQ sockets on 127.0.0.1 (meshcat 0.3.2's own server listens on
every interface). All viewers of a process share that server and so one scene: a new viewer
clears and redraws it.

A dead server (exited, or not answering within :data:`REPLY_TIMEOUT_MS`) is noticed at the next
drawing call without waiting when its process has exited (the wait for a reply checks the process
every :data:`POLL_MS`): the viewer logs one warning, :attr:`Viewer.offline` says why, and from then
on its drawing calls do nothing, so a script or the click app carries on without the 3-D view.
A new :class:`Viewer` starts a new server.

The mechanism drawn is the parallelogram linkage; the mechanism simulated (PyBullet) and
solved (:mod:`rcm_edu.kinematics`) is the equivalent RRP chain. Both put the needle on the
same line through the remote centre.
"""

from __future__ import annotations

import atexit
import contextlib
import html
import importlib.util
import logging
import os
import selectors
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import zmq

with warnings.catch_warnings():
    # meshcat 0.3.2 imports zmq.eventloop.ioloop, which pyzmq >= 17 deprecates (harmless).
    warnings.filterwarnings("ignore", "zmq.eventloop.ioloop is deprecated", DeprecationWarning)
    import meshcat.animation
    import meshcat.geometry as g
    import umsgpack
    from meshcat.visualizer import ViewerWindow, Visualizer

from .camera import PinholeCamera
from .errors import ClosedError, InputError, InputTypeError
from .kinematics import camera_pose, fk
from .linkage import linkage_pose
from .params import CameraSpec, RCMParams
from .scene import Box, Scene, Sphere, default_scene
from .validation import as_vectors, default, flag, instance, integer, real

log = logging.getLogger(__name__)

#: The first web port tried (meshcat's usual one); the server moves up from it when it is taken.
DEFAULT_PORT = 7000
#: How long (s) to wait for the server to report that it listens (generous: a loaded machine).
START_TIMEOUT_S = 60.0
#: How long (ms) to wait for the server to answer one command.
REPLY_TIMEOUT_MS = 20_000
#: How often (ms) a wait for a reply checks that the server process still runs.
POLL_MS = 100
#: The longest trail a viewer keeps, tip positions.
MAX_TRAIL_LENGTH = 1_000_000
#: Root of everything this module draws in the meshcat tree.
ROOT = "/rcm_edu"
#: The transports a Viewer takes ("auto" picks one of the other two: :func:`choose_transport`).
TRANSPORTS = ("auto", "widget", "server")

# Drawing sizes (m) and colours (RGBA, 0..1). Only the look: the geometry is in RCMParams.
BAR = 0.012  # link bars: height in the plane of motion
BAR_THICKNESS = 0.006  # link bars: thickness along the pin axis
LAYER = 0.012  # the two layers of links sit this far either side of the needle's plane
PIN_RADIUS = 0.005
NEEDLE_RADIUS = 0.0015
TIP_RADIUS = 0.003
REMOTE_CENTRE_RADIUS = 0.006
MARKER_RADIUS = 0.005
TRIAD_SCALE = 0.04
LINK_RGBA = (0.72, 0.74, 0.78, 1.0)
HOLDER_RGBA = (0.25, 0.30, 0.40, 1.0)
MOTOR_RGBA = (0.18, 0.18, 0.20, 1.0)
NEEDLE_RGBA = (0.88, 0.88, 0.90, 1.0)
TIP_RGBA = (0.10, 0.10, 0.10, 1.0)
REMOTE_CENTRE_RGBA = (1.0, 0.0, 0.0, 1.0)
MARKER_RGBA = (1.0, 0.55, 0.0, 1.0)
TRAIL_RGBA = (0.0, 0.45, 1.0, 1.0)
FRUSTUM_RGBA = (0.95, 0.95, 0.30, 1.0)


# --------------------------------------------------------------------------------------------
# The server: one per process, reference-counted.


class _ServerProcess:
    """A running :mod:`rcm_edu._meshcat_server` child: its URLs, its log, how to stop it."""

    def __init__(self, port: int):
        self.owner_pid = os.getpid()
        self.log = tempfile.TemporaryFile(prefix="rcm_edu-meshcat-")
        package_parent = str(Path(__file__).resolve().parent.parent)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (package_parent, env.get("PYTHONPATH")) if p)
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-m", "rcm_edu._meshcat_server", "--port", str(port),
             "--parent-pid", str(self.owner_pid)],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self.log, env=env,
            # Its own session: interrupting a notebook cell (SIGINT to the kernel's process
            # group) must not kill the server; it stops with its last viewer or its parent.
            start_new_session=True,
        )
        try:
            fields = self._read_ready_line()
        except BaseException:
            self.stop()
            raise
        self.web_url = fields["web_url"]
        self.zmq_url = fields["zmq_url"]
        self.skipped = [int(p) for p in fields["skipped"].split(",") if p]
        self.port = int(self.web_url.rsplit(":", 1)[1].split("/", 1)[0])
        self.note = ""
        if self.skipped:
            taken = ", ".join(map(str, self.skipped))
            plural = len(self.skipped) > 1
            self.note = (f"meshcat: port{'s' if plural else ''} {taken} on 127.0.0.1 {'are' if plural else 'is'} "
                         f"in use; the viewer serves on port {self.port} instead")
            # INFO, not WARNING: a warning would land on stderr in whichever notebook cell made the
            # viewer, and change that cell's stored output; the note is shown by Viewer.cell().
            log.info(self.note)

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process.poll() is None

    def _read_ready_line(self) -> dict[str, str]:
        deadline = time.monotonic() + START_TIMEOUT_S
        with selectors.DefaultSelector() as selector:
            selector.register(self.process.stdout, selectors.EVENT_READ)
            while time.monotonic() < deadline:
                if selector.select(timeout=0.2):
                    line = self.process.stdout.readline().decode()
                    if line.startswith("ready "):
                        return dict(item.split("=", 1) for item in line.split()[1:])
                    if not line and self.process.poll() is not None:
                        break
                elif self.process.poll() is not None:
                    break
        self.log.seek(0)
        detail = self.log.read().decode(errors="replace").strip()[-2000:]
        status = self.process.poll()
        what = f"exited with code {status}" if status is not None else f"did not start in {START_TIMEOUT_S:.0f} s"
        raise RuntimeError(f"the meshcat server {what}" + (f":\n{detail}" if detail else ""))

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.process.stdout.close()
        self.log.close()


_lock = threading.Lock()
_server: _ServerProcess | None = None
_users = 0
_atexit_registered = False


def _acquire_server(port: int) -> _ServerProcess:
    """The process's server (started on ``port`` or above if none runs), with one more user."""
    global _server, _users, _atexit_registered
    with _lock:
        if _server is not None and (_server.owner_pid != os.getpid() or not _server.alive()):
            # Inherited through fork (the parent owns it) or dead: forget it, start our own.
            if _server.owner_pid == os.getpid():
                _server.stop()
            _server, _users = None, 0
        if _server is None:
            _server = _ServerProcess(port)
            if not _atexit_registered:
                atexit.register(_stop_server)
                _atexit_registered = True
        _users += 1
        return _server


def _release_server(server: _ServerProcess) -> None:
    """One user fewer; stop the server when none is left."""
    global _server, _users
    with _lock:
        if server is not _server:
            return  # already stopped and replaced
        _users -= 1
        if _users <= 0:
            _stop_server_locked()


def _stop_server_locked() -> None:
    global _server, _users
    if _server is not None and _server.owner_pid == os.getpid():
        _server.stop()
    _server, _users = None, 0


def _stop_server() -> None:
    """Stop the server whatever its users (at interpreter exit)."""
    with _lock:
        _stop_server_locked()


class _Window(ViewerWindow):
    """meshcat's connection to a server we started: no print, a dead server noticed, close().

    Once the server is found dead (:attr:`gone` says why, logged once), commands are dropped.
    """

    def __init__(self, server: _ServerProcess):
        # ViewerWindow.__init__ would start a server or print the URL; we do neither.
        self.server_proc = None
        self.server = server
        self.zmq_url = server.zmq_url
        self.web_url = server.web_url
        self.gone = ""
        self._send_lock = threading.Lock()
        self.connect_zmq()

    def connect_zmq(self):
        super().connect_zmq()
        self.zmq_socket.setsockopt(zmq.SNDTIMEO, REPLY_TIMEOUT_MS)
        self.zmq_socket.setsockopt(zmq.LINGER, 0)

    def send(self, command):
        # The frames of meshcat's ViewerWindow.send; the reply is awaited by _request.
        data = command.lower()
        self._request([data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)])

    def get_scene(self):
        reply = self._request([b"get_scene"])
        if reply is None:
            raise RuntimeError(f"no scene to read: {self.gone}")
        return reply.decode("utf-8")

    def _request(self, frames: list[bytes]) -> bytes | None:
        """Send one request and return the server's reply; None (nothing sent) once the server is gone."""
        with self._send_lock:
            if self.gone:
                return None
            try:
                self._check_running()
                self.zmq_socket.send_multipart(frames)
                deadline = time.monotonic() + REPLY_TIMEOUT_MS / 1000
                while not self.zmq_socket.poll(POLL_MS):
                    self._check_running()
                    if time.monotonic() > deadline:
                        raise _ServerGone(f"the meshcat server at {self.web_url} did not answer within "
                                          f"{REPLY_TIMEOUT_MS / 1000:.0f} s")
                return self.zmq_socket.recv()
            except _ServerGone as exc:
                self._give_up(str(exc))
            except zmq.Again:
                self._give_up(f"the meshcat server at {self.web_url} did not take a command within "
                              f"{REPLY_TIMEOUT_MS / 1000:.0f} s")
            return None

    def _give_up(self, why: str) -> None:
        self.gone = why
        self.zmq_socket.close(linger=0)  # a REQ socket that missed its reply is stuck: never used again
        log.warning("%s: the 3-D view is off from now on (a new Viewer starts a new server)", why)

    def _check_running(self) -> None:
        if self.server.owner_pid != os.getpid():
            return  # inherited through fork: the parent's child, not ours to poll
        code = self.server.process.poll()
        if code is not None:
            raise _ServerGone(f"the meshcat server at {self.web_url} (pid {self.server.pid}) exited with code {code}")

    def close(self):
        self.zmq_socket.close(linger=0)


class _ServerGone(Exception):
    """The meshcat server has exited or stopped answering."""


class _WidgetWindow:
    """The window a :class:`meshcat.Visualizer` sends its commands to, in widget mode: a :class:`ViewerWidget`.

    Inside :meth:`batch`, commands are collected and go to the page as one message at the end.
    """

    gone = ""  # a widget has no server to lose

    def __init__(self, widget):
        self.widget = widget
        self._batch: list | None = None

    def send(self, command) -> None:
        data = command.lower()
        item = (data["type"], data["path"], umsgpack.packb(data))
        if self._batch is not None:
            self._batch.append(item)
        else:
            self.widget.send_commands([item])

    @contextlib.contextmanager
    def batch(self):
        if self._batch is not None:  # already inside one: it sends
            yield
            return
        self._batch = []
        try:
            yield
        finally:
            batch, self._batch = self._batch, None
            self.widget.send_commands(batch)

    def get_scene(self) -> str:
        return self.widget.tree.static_html()

    def close(self) -> None:
        self.widget.close()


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


# --------------------------------------------------------------------------------------------
# Geometry helpers (pure numpy).


def behind_a_hub() -> bool:
    """True in a JupyterHub or Binder session, where the browser is not on the kernel's machine."""
    return bool(os.environ.get("JUPYTERHUB_SERVICE_PREFIX") or os.environ.get("BINDER_SERVICE_HOST"))


def frustum_corners(camera: PinholeCamera, depth: float) -> np.ndarray:
    """The four corners of the image at ``depth`` (m) in the camera's optical frame, shape (4, 3).

    The image's outer edges are the pixel borders ``u = -0.5`` and ``u = width - 0.5`` (OpenCV
    convention: integer pixels are centres), likewise for v; corners in the order top-left,
    top-right, bottom-right, bottom-left.

    >>> frustum_corners(PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5), 1.0)[0].round(4)
    array([-0.64, -0.48,  1.  ])
    """
    u = np.array([-0.5, camera.width - 0.5, camera.width - 0.5, -0.5])
    v = np.array([-0.5, -0.5, camera.height - 0.5, camera.height - 0.5])
    return camera.pixel_to_camera(u, v, np.full(4, float(depth)))


def _frame_along(p0, p1, y_axis) -> np.ndarray:
    """A frame at ``p0`` with x along ``p1 - p0`` and y along ``y_axis`` (perpendicular to it)."""
    x = (p1 - p0) / np.linalg.norm(p1 - p0)
    y = np.asarray(y_axis, dtype=float)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, np.cross(x, y), p0
    return T


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


#: Cylinders (three.js) have their axis along y; this turns it onto z.
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


def _material(rgba, basic: bool = False):
    r, gr, b, a = rgba
    colour = (int(round(r * 255)) << 16) + (int(round(gr * 255)) << 8) + int(round(b * 255))
    kind = g.MeshBasicMaterial if basic else g.MeshLambertMaterial
    return kind(color=colour, opacity=a)


def _colour(rgba) -> int:
    return _material(rgba).color


# Links of the parallelogram: name, from pivot, to pivot, pins at these fractions, layer side.
_LINKS = (
    ("crank", "motor_pivot", "crank_pin", (0.0, 1.0), +1),
    ("rocker", "base_pin", "rocker_pin", (0.0, 0.5, 1.0), +1),
    ("upper_link", "crank_pin", "holder_front", (0.0, 0.5, 1.0), -1),
    ("coupler", "rocker_pin", "holder_back", (0.0, 1.0), -1),
    ("holder", "holder_back", "holder_front", (), 0),
)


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
        self._closed = True
        self._trail: list[np.ndarray] = []
        self._q = None
        self._server = None
        if self.transport == "widget":
            from .viewer_widget import ViewerWidget

            window = _WidgetWindow(ViewerWidget())
        else:
            server = _acquire_server(port)
            try:
                window = _Window(server)
            except BaseException:
                _release_server(server)
                raise
            self._server = server
        self._window = window
        self._vis = Visualizer(window=window)
        self._closed = False
        try:
            with self._batch():
                self._draw_static()
                self.show(self.params.home)
        except BaseException:
            self.close()
            raise

    # -- public ---------------------------------------------------------------------------

    @property
    def widget(self):
        """What a notebook displays in widget mode (a :class:`~rcm_edu.viewer_widget.ViewerWidget`); None otherwise."""
        return self._window.widget if self.transport == "widget" else None

    @property
    def port(self) -> int | None:
        """The server's web port (127.0.0.1); None in widget mode."""
        return None if self._server is None else self._server.port

    @property
    def port_note(self) -> str | None:
        """Why the server is not on the port asked for ("" when it is; None in widget mode); :meth:`cell` shows it."""
        return None if self._server is None else self._server.note

    @property
    def url(self) -> str | None:
        """The viewer's page, ``http://127.0.0.1:PORT/static/``; None in widget mode."""
        return None if self._server is None else self._server.web_url

    @property
    def offline(self) -> str:
        """Why the 3-D view is off ("" while the server answers): its server exited or stopped answering.

        Drawing calls then do nothing (the warning is logged once); :attr:`q` and :attr:`trail` still
        follow the poses shown. A new :class:`Viewer` starts a new server.
        """
        return self._window.gone

    @property
    def server_pid(self) -> int | None:
        """The process id of the meshcat server this viewer talks to; None in widget mode."""
        return None if self._server is None else self._server.pid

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
        transforms = self._moving_transforms(q)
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
        frames = [self._moving_transforms(q) for q in qs]
        animation = meshcat.animation.Animation(default_framerate=1 / dt)
        for i, transforms in enumerate(frames):
            with animation.at_frame(self._vis, i) as frame:
                for path, T in transforms.items():
                    _animate_transform(frame[path], T)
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
                self._draw_shape(f"{ROOT}/targets/{_path_name(t.name)}", t)
        self.scene = Scene(self.scene.table, targets)

    def mark_point(self, p) -> None:
        """Show the clicked-point marker (an orange dot) at ``p`` (world frame, m)."""
        self._check_open()
        p = as_vectors(p, "p", where="Viewer.mark_point")
        if p.shape != (3,):
            raise InputError(f"p must be one point of shape (3,), got shape {p.shape}")
        marker = self._vis[f"{ROOT}/marker"]
        with self._batch():
            marker.set_transform(_translation(p))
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
        from IPython.display import HTML, IFrame

        self._check_open()
        height = integer(height, "height", "Viewer.cell", low=1, high=10_000, unit="px")
        if static is not None:
            static = flag(static, "static", "Viewer.cell")
        if self.transport == "widget" and not static:
            self.widget.height = height
            return self.widget
        if self.offline:
            return HTML(f"<p>The 3-D view is off: {html.escape(self.offline)}.</p>")
        if static is None:
            static = behind_a_hub()
        if static:
            page = html.escape(self.static_html(), quote=True)
            frame = f'<iframe srcdoc="{page}" style="width: 100%; height: {int(height)}px; border: 0"></iframe>'
            return HTML(f"<div>{frame}</div>")
        if self.port_note:
            frame = f'<iframe src="{self.url}" style="width: 100%; height: {int(height)}px; border: 0"></iframe>'
            return HTML(f"<div><p>{html.escape(self.port_note)}</p>{frame}</div>")
        return IFrame(self.url, width="100%", height=int(height))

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
        self._window.close()
        if self._server is not None:
            _release_server(self._server)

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
        return self._window.batch() if self.transport == "widget" else contextlib.nullcontext()

    def _check_open(self) -> None:
        if self._closed:
            raise ClosedError("this Viewer is closed; create a new one")

    def _check_pose(self, q) -> np.ndarray:
        q = self.params.check_q(q)
        if q.shape != (3,):
            raise InputError(f"q must be one pose of shape (3,), got shape {q.shape}; use play() for a trajectory")
        return q

    def _moving_transforms(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World transforms of every moving node at pose ``q`` (keys: paths under ROOT)."""
        theta1, _, d = q
        c1, s1 = np.cos(theta1), np.sin(theta1)
        yaw = np.eye(4)
        yaw[:2, :2] = [[c1, -s1], [s1, c1]]
        pitch_axis = yaw[:3, 1]
        pose = linkage_pose(q, self.params)
        out = {"yaw_link": yaw}
        for name, start, end, _, _ in _LINKS:
            out[f"linkage/{name}"] = _frame_along(getattr(pose, start), getattr(pose, end), pitch_axis)
        T_tip = fk(q, self.params)
        out["needle"] = T_tip
        # The insertion rod runs from the holder's front pin E to the tip: length c + d.
        length = self.params.link_lengths[1] + d
        shaft = np.diag([1.0, length, 1.0, 1.0])  # the unit cylinder, stretched along its axis (y)
        out["needle/shaft"] = _translation([0.0, 0.0, -length / 2]) @ _Y_TO_Z @ shaft
        out["camera"] = camera_pose(q, self.params)
        return {f"{ROOT}/{path}": T for path, T in out.items()}

    def _extend_trail(self, tips: np.ndarray) -> None:
        if len(tips) == 1 and self._trail and np.array_equal(tips[0], self._trail[-1]):
            return  # the same pose again: nothing new to draw
        self._trail.extend(tips)
        del self._trail[:-self.trail_length]
        if len(self._trail) >= 2:
            points = np.array(self._trail, dtype=np.float32).T
            self._vis[f"{ROOT}/trail"].set_object(
                g.Line(g.PointsGeometry(points), g.LineBasicMaterial(color=_colour(TRAIL_RGBA), linewidth=2)))

    def _draw_shape(self, path: str, shape) -> None:
        node = self._vis[path]
        if isinstance(shape, Box):
            node.set_object(g.Box([2 * h for h in shape.half_extents]), _material(shape.rgba))
            node.set_transform(shape.pose)
        else:
            node.set_object(g.Sphere(shape.radius), _material(shape.rgba))
            node.set_transform(_translation(shape.center))

    def _draw_static(self) -> None:
        vis, p = self._vis, self.params
        crank = p.link_lengths[1]
        vis[ROOT].delete()
        vis["/Grid"].set_property("visible", False)  # it would cut through the table top (z = 0)
        vis["/Axes"].set_property("visible", False)  # our world triad replaces it
        # meshcat's camera orbits meshcat's origin. Our world hangs below it by the remote centre
        # (ROOT's transform), so the view orbits the remote centre; the camera looks at it from
        # the front left, above the table (its frame "rotated" is y up: (x, z, -y) of ours).
        vis[ROOT].set_transform(_translation(-p.remote_centre))
        vis["/Cameras/default/rotated/<object>"].set_property("fov", 40)
        vis["/Cameras/default/rotated/<object>"].set_property("position", [0.75, 0.40, 1.40])

        vis[f"{ROOT}/world_frame"].set_object(g.triad(2 * TRIAD_SCALE))
        self._draw_shape(f"{ROOT}/table", self.scene.table)
        for t in self.scene.targets:
            self._draw_shape(f"{ROOT}/targets/{_path_name(t.name)}", t)
        vis[f"{ROOT}/remote_centre"].set_object(g.Sphere(REMOTE_CENTRE_RADIUS),
                                                 _material(REMOTE_CENTRE_RGBA, basic=True))
        vis[f"{ROOT}/remote_centre"].set_transform(_translation(p.remote_centre))
        marker = vis[f"{ROOT}/marker"]
        marker.set_object(g.Sphere(MARKER_RADIUS), _material(MARKER_RGBA, basic=True))
        marker.set_property("visible", False)

        # Base (fixed): a mount above the robot holding motor A on the yaw axis (world z).
        hub = p.l1 + 2 * crank + 0.05  # above the holder's highest point (2c above the centre)
        base = vis[f"{ROOT}/base"]
        base["motor_a"].set_object(g.Cylinder(0.05, 0.03), _material(MOTOR_RGBA))
        base["motor_a"].set_transform(_translation([0, 0, hub + 0.035]) @ _Y_TO_Z)
        base["post"].set_object(g.Cylinder(0.08, 0.012), _material(LINK_RGBA))
        base["post"].set_transform(_translation([0, 0, hub + 0.10]) @ _Y_TO_Z)
        base["mount"].set_object(g.Box([0.16, 0.16, 0.01]), _material(MOTOR_RGBA))
        base["mount"].set_transform(_translation([0, 0, hub + 0.145]))

        # Yaw link (turns with theta1): hub, an arm beside the linkage down to motor B's pivot A,
        # and the base link A-D. Drawn in frame A (theta1 = 0), moved by its transform.
        rest = linkage_pose([0.0, p.home[1], 0.0], p)
        a, d = rest.motor_pivot, rest.base_pin
        side = np.array([0.0, 3 * LAYER, 0.0])
        yaw = vis[f"{ROOT}/yaw_link"]
        yaw["hub"].set_object(g.Cylinder(0.02, 0.025), _material(LINK_RGBA))
        yaw["hub"].set_transform(_translation([0, 0, hub]) @ _Y_TO_Z)
        flange = np.array([0.0, 0.0, hub - 0.01]) + side
        _draw_bar(yaw["arm"], flange, a + side, [0, 1, 0], LINK_RGBA, pins=())
        _draw_bar(yaw["base_link"], a + side, d + side, [0, 1, 0], LINK_RGBA, pins=(0.0, 1.0))
        yaw["motor_b"].set_object(g.Cylinder(0.03, 0.022), _material(MOTOR_RGBA))
        yaw["motor_b"].set_transform(_translation(a + 1.9 * side))

        # Linkage: each link's node sits at its first pivot, x along the link, y along the pins.
        for name, start, end, pins, layer in _LINKS:
            length = float(np.linalg.norm(getattr(rest, end) - getattr(rest, start)))
            node = vis[f"{ROOT}/linkage/{name}"]
            if name == "holder":
                node["body"].set_object(g.Box([length, 0.016, 0.016]), _material(HOLDER_RGBA))
                node["body"].set_transform(_translation([length / 2, 0, 0]))
                continue
            node["bar"].set_object(g.Box([length, BAR_THICKNESS, BAR]), _material(LINK_RGBA))
            node["bar"].set_transform(_translation([length / 2, layer * LAYER, 0]))
            for i, f in enumerate(pins):
                node[f"pin{i}"].set_object(g.Cylinder(2.2 * LAYER, PIN_RADIUS), _material(MOTOR_RGBA))
                node[f"pin{i}"].set_transform(_translation([f * length, 0, 0]))

        # Needle (frame C at the tip, z along the needle), its tip and frame.
        needle = vis[f"{ROOT}/needle"]
        needle["shaft"].set_object(g.Cylinder(1.0, NEEDLE_RADIUS), _material(NEEDLE_RGBA))
        needle["tip"].set_object(g.Sphere(TIP_RADIUS), _material(TIP_RGBA))
        needle["tip_frame"].set_object(g.triad(TRIAD_SCALE))

        # Camera (its optical frame: x right, y down, z along the needle) and frustum.
        cam = vis[f"{ROOT}/camera"]
        cam["camera_frame"].set_object(g.triad(TRIAD_SCALE))
        cam["body"].set_object(g.Box([0.02, 0.015, 0.015]), _material(MOTOR_RGBA))
        cam["body"].set_transform(_translation([0, 0, -0.0075]))
        corners = frustum_corners(self.camera, self.frustum_depth)
        segments = [np.zeros(3), corners[0], np.zeros(3), corners[1], np.zeros(3), corners[2],
                    np.zeros(3), corners[3], *(x for i in range(4) for x in (corners[i], corners[(i + 1) % 4]))]
        cam["frustum"].set_object(g.LineSegments(g.PointsGeometry(np.array(segments, dtype=np.float32).T),
                                                 g.LineBasicMaterial(color=_colour(FRUSTUM_RGBA))))


def _draw_bar(node, p0, p1, y_axis, rgba, pins) -> None:
    """A bar from ``p0`` to ``p1`` (in the node's parent frame), pins at fractions of its length."""
    length = float(np.linalg.norm(np.asarray(p1) - p0))
    node.set_transform(_frame_along(np.asarray(p0, float), np.asarray(p1, float), y_axis))
    node["bar"].set_object(g.Box([length, BAR_THICKNESS, BAR]), _material(rgba))
    node["bar"].set_transform(_translation([length / 2, 0, 0]))
    for i, f in enumerate(pins):
        node[f"pin{i}"].set_object(g.Cylinder(2 * LAYER, PIN_RADIUS), _material(MOTOR_RGBA))
        node[f"pin{i}"].set_transform(_translation([f * length, -LAYER, 0]))


def _animate_transform(frame, T: np.ndarray) -> None:
    """Key ``T`` (rotation, translation and a scale along the columns) into an animation frame."""
    scale = np.linalg.norm(T[:3, :3], axis=0)
    rigid = T.copy()
    rigid[:3, :3] = T[:3, :3] / scale
    frame.set_transform(rigid)
    frame.set_property("scale", "vector3", [float(s) for s in scale])


def _path_name(name: str) -> str:
    """A scene name as a meshcat path element ("red box" -> "red_box")."""
    return "".join(ch if ch.isalnum() else "_" for ch in name)
