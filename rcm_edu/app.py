"""Click-to-target: click a point in the camera image and the needle tip goes there, under physics.

:class:`ClickApp` is the interface the seed planned in PyQt, as ipywidgets: the eye-in-hand
camera image (RGB, depth or segmentation), the meshcat view of :class:`rcm_edu.viz.Viewer`, a
status panel and controls (home, new targets, speed, resolution). Introduced in
``notebooks/04_sim_click.ipynb``; ``make app`` serves it alone with Voilà (``apps/click_app.ipynb``).

One click runs the seed's pipeline (``ARCHITECTURE.md``, "one click"):

1. the click's CSS position on the displayed image becomes an image pixel (:func:`css_to_pixel`);
2. the frame that was on screen (:attr:`ClickApp.frame`, not a new render) turns the pixel into a
   camera point and a world point (its metric depth, intrinsics and camera pose);
3. ``ik(point, q_ref=current q)`` gives the joint target (the solution nearest the current pose);
4. the needle retracts to :data:`APPROACH_DEPTH`, re-aims about the remote centre and inserts along
   its final line (:func:`approach_waypoints`), each leg a :meth:`rcm_edu.RCMSim.move_tip_steps`
   under physics (computed torque at 1 kHz), the image and the 3-D view refreshing as it moves;
5. the tip (read from PyBullet) is compared with the clicked point.

Collisions: the app turns the robot's contacts with the table and targets off
(:meth:`RCMSim.set_robot_collisions`), so the needle neither pushes a target (targets are static
anyway) nor bounces off it, and its tip rests *on* the clicked surface. Instead of contacts the
approach keeps the needle out of the objects: with the tip retracted to a few centimetres below
the remote centre (far above every target) the needle re-aims, and the last leg is a pure insertion
along the line from the remote centre to the point, which is checked free of other objects first
(:meth:`RCMSim.scene_hit`); a blocked line is refused. A teleop attached to the app
(:func:`rcm_edu.teleop.attach`) casts the tip's path of every jog step against the targets the same
way and stops it :data:`rcm_edu.jog.SCENE_CLEARANCE` short of a surface.

The camera rides on the needle, so after a move it sees little more than the target reached.
While the needle rests, **look from home** (:meth:`ClickApp.look_from_home`) shows the frame the
camera would see from the home pose, the needle staying where it is; a click on that frame is
read from it (its depth and camera pose) like any other, so the next target can be any target.

A click while the needle moves is **refused** (the status says so; click again once it stopped):
the motion in progress is never replaced half-way. In a kernel the click handler starts the motion
as an asyncio task on the kernel's event loop, stepping physics in chunks and yielding between
them, so the page stays live; :meth:`ClickApp.click` runs the same pipeline and returns when the
move has ended.
"""

from __future__ import annotations

import asyncio
import collections
import html
import math
import re
import time
import urllib.parse
from dataclasses import dataclass, field, replace

import ipywidgets as widgets
import numpy as np
from ipyevents import Event

from .camera import PinholeCamera, world_to_camera
from .errors import ClosedError, InputError, InputTypeError, NoSurfaceError, UnreachableError
from .kinematics import ik, tip_position
from .params import CameraSpec, RCMParams
from .pictures import depth_image, jpeg, mark_pixel, render_from, segmentation_image
from .sim import Frame, RCMSim
from .validation import check_image_size, default, describe, flag, instance, integer, is_real, real

#: A click succeeds when the tip ends within this distance of the clicked point, m.
CLICK_TOLERANCE = 1e-3
#: The insertion d (m) at which the needle re-aims between two targets: the tip is then at least
#: ``l1 - APPROACH_DEPTH`` (0.22 m) above the table, far above every target.
APPROACH_DEPTH = 0.08
#: Hold at the end of the retract and re-aim legs, and of the final insertion, s (simulated).
LEG_HOLD, FINAL_HOLD = 0.05, 0.3
#: Physics steps between two yields of a motion (50 ms of simulated time at 1 kHz).
CHUNK_STEPS = 50
#: How often the camera image is re-rendered while the needle moves, s of wall time (at most).
LIVE_PERIOD = 0.15
#: How far before the clicked point the insertion line must be free of objects, m (rayTest is
#: approximate to about a millimetre on small shapes).
LINE_MARGIN = 3e-3
#: The resolutions offered, (width, height) in pixels (each within :data:`MAX_APP_RESOLUTION`).
RESOLUTIONS = {"1280×720": (1280, 720), "640×360": (640, 360)}
#: The largest camera the app may offer, (width, height) in pixels (a page's kernel holds about 200 MB at 1280x720).
MAX_APP_RESOLUTION = (1920, 1080)
#: How many results :attr:`ClickApp.results` keeps (the newest; 0.2 to 0.3 MB each, mostly joint logs: 15 MB at most).
RESULTS_KEPT = 50
#: The playback speeds offered: simulated seconds per wall second (inf: as fast as the machine goes).
SPEEDS = {"0.25×": 0.25, "0.5×": 0.5, "1× (real time)": 1.0, "fastest": math.inf}
VIEWS = ("RGB", "depth", "segmentation")
LEG_NAMES = ("retract", "re-aim", "insert")
#: The note beside the image: the camera rides on the needle, so after a move it sees what the needle reached.
AIM_HINT = ("The camera rides on the needle: after a move it sees only what the needle reached. To aim at another "
            "target, press <b>look from home</b> (the view from the home pose; the needle stays where it is and the "
            "next click is read from that view) or <b>home</b> (the needle goes back).")


# --------------------------------------------------------------------------------------------
# The pure steps (no widgets): the exercises of notebook 04 check a student's version of each.


def css_to_pixel(x_css, y_css, displayed_width, displayed_height, width: int, height: int) -> np.ndarray:
    """The image pixel ``(u, v)`` (OpenCV convention) under a click on the displayed image.

    ``(x_css, y_css)`` is the click's offset from the image element's top-left corner in CSS
    pixels, as the browser reports it (``clientX - boundingRect.left``), and the element is shown
    ``displayed_width`` x ``displayed_height`` CSS pixels for an image of ``width`` x ``height``
    pixels. A CSS position is a point on a continuous plane where pixel ``u`` spans
    ``[u, u + 1)`` once scaled; OpenCV's pixel centres sit at integers, hence the half pixel:
    ``u = x_css * width / displayed_width - 1/2``.

    >>> css_to_pixel(312.5, 100.0, 625, 351.5625, 1280, 720)
    array([639.5, 204.3])
    """
    where = "css_to_pixel"
    x, y, w, h = (real(value, name, where)
                  for value, name in ((x_css, "x_css"), (y_css, "y_css"),
                                      (displayed_width, "displayed_width"), (displayed_height, "displayed_height")))
    width, height = check_image_size(width, height, where)
    if w <= 0 or h <= 0:
        raise InputError(f"the displayed image must have a size > 0 CSS px, got {w:g} x {h:g}")
    return np.array([x * width / w - 0.5, y * height / h - 0.5])


def approach_waypoints(q_now, q_target, params: RCMParams | None = None, depth: float = APPROACH_DEPTH) -> np.ndarray:
    """The joint waypoints (3, 3) of a safe approach from ``q_now`` to ``q_target`` (rad, rad, m).

    1. retract: the needle slides back along its current line to ``d_aim = min(d_now, depth)``;
    2. re-aim: theta1 and theta2 turn to the target's while d stays ``d_aim`` (the tip moves on a
       sphere of radius ``d_aim`` about the remote centre, far above the table);
    3. insert: d grows to the target's along the final line, which passes through the remote
       centre and the target: a pure insertion.

    ``q_target`` should come from ``ik(p, q_ref=q_now)``, so that theta1 takes the turn nearest
    the current one. A leg with nothing to do repeats the previous waypoint.

    >>> approach_waypoints([0.0, -1.0, 0.2], [0.3, -0.8, 0.3]).round(2).tolist()
    [[0.0, -1.0, 0.08], [0.3, -0.8, 0.08], [0.3, -0.8, 0.3]]
    """
    params = default(params, RCMParams, "params", "approach_waypoints")
    q_now, q_target = params.check_q(q_now), params.check_q(q_target)
    if q_now.shape != (3,) or q_target.shape != (3,):
        raise InputError(f"approach_waypoints takes two poses of shape (3,), got {q_now.shape} and {q_target.shape}")
    d_aim = max(min(float(q_now[2]), float(depth)), params.d_limits[0])
    return np.array([[q_now[0], q_now[1], d_aim], [q_target[0], q_target[1], d_aim], q_target])


def centre_pixel(frame: Frame, body: int) -> np.ndarray:
    """The pixel ``(u, v)`` of ``body`` nearest the centroid of the pixels that see it (integers).

    Raises :class:`NoSurfaceError` when the frame does not see the body.
    """
    v, u = np.nonzero(frame.seg == body)
    if u.size == 0:
        raise NoSurfaceError(f"body {body} is not seen in this {frame.camera.width}x{frame.camera.height} frame")
    k = np.argmin((u - u.mean()) ** 2 + (v - v.mean()) ** 2)
    return np.array([float(u[k]), float(v[k])])


# --------------------------------------------------------------------------------------------
# The page's query (``make app``: ``?resolution=640x360&seed=3&viewer=off``).

#: The query parameters the page takes; ``token`` (the server's access token) passes through unread.
QUERY_PARAMETERS = ("resolution", "seed", "viewer")
#: The longest query read, characters, and the most ``name=value`` fields in it.
MAX_QUERY_LENGTH, MAX_QUERY_FIELDS = 500, 8
#: The largest scene seed a query may ask for.
MAX_QUERY_SEED = 999_999_999


@dataclass(frozen=True)
class AppQuery:
    """The app's options from the page's query: camera ``resolution`` (width, height) px, scene ``seed``,
    ``viewer`` (the 3-D view on or off)."""

    resolution: tuple[int, int] = (1280, 720)
    seed: int = 0
    viewer: bool = True


def parse_query(query: str) -> AppQuery:
    """The :class:`AppQuery` of a URL query string (without its ``?``); :class:`InputError` for a bad one.

    Nothing is converted before it is checked: a size must be one the app offers
    (:data:`RESOLUTIONS`, spelt ``640x360``), a seed at most nine digits, ``viewer`` ``on`` or ``off``.
    An unknown or repeated parameter is refused, so that a typo is not silently ignored.

    >>> parse_query("resolution=640x360&seed=3")
    AppQuery(resolution=(640, 360), seed=3, viewer=True)
    >>> parse_query("resolution=999999x999999")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: ?resolution=999999x999999 is not a size the app offers: use 1280x720 or 640x360
    """
    if not isinstance(query, str):
        raise InputError(f"the query must be a string, got {type(query).__name__}")
    if len(query) > MAX_QUERY_LENGTH:
        raise InputError(f"the query is {len(query)} characters long, more than the {MAX_QUERY_LENGTH} read")
    try:
        fields = urllib.parse.parse_qsl(query, keep_blank_values=True, max_num_fields=MAX_QUERY_FIELDS)
    except ValueError:
        raise InputError(f"the query has more than {MAX_QUERY_FIELDS} parameters") from None
    values = {}
    for name, value in fields:
        if name == "token":
            continue
        if name not in QUERY_PARAMETERS:
            known = ", ".join(f"?{p}=" for p in QUERY_PARAMETERS)
            raise InputError(f"?{_shown(name)}= is not a parameter of the app (it takes {known})")
        if name in values:
            raise InputError(f"?{name}= is given twice ({_shown(values[name])!r} and {_shown(value)!r}): give it once")
        values[name] = value.strip()
    sizes = {f"{w}x{h}": (w, h) for w, h in RESOLUTIONS.values()}
    options = AppQuery()
    if "resolution" in values:
        text = values["resolution"].lower().replace("×", "x")
        if text not in sizes:
            raise InputError(f"?resolution={_shown(values['resolution'])} is not a size the app offers: "
                             f"use {' or '.join(sizes)}")
        options = replace(options, resolution=sizes[text])
    if "seed" in values:
        if not re.fullmatch(r"[0-9]{1,9}", values["seed"]):
            raise InputError(f"?seed={_shown(values['seed'])} is not a scene seed: use a whole number "
                             f"from 0 to {MAX_QUERY_SEED}")
        options = replace(options, seed=int(values["seed"]))
    if "viewer" in values:
        if values["viewer"] not in ("on", "off"):
            raise InputError(f"?viewer={_shown(values['viewer'])}: use on or off")
        options = replace(options, viewer=values["viewer"] == "on")
    return options


def bad_query_html(message: str) -> str:
    """The app's message for a bad query, an HTML fragment (the page and the server's refusal show it)."""
    sizes = ", ".join(f"<code>?resolution={w}x{h}</code>" for w, h in RESOLUTIONS.values())
    return (f'<div class="rcm-bad-query"><p style="color:#c00"><b>The app did not start:</b> '
            f"{html.escape(message)}.</p><p>Query parameters: {sizes}, <code>?seed=3</code>, "
            "<code>?viewer=off</code>; none for the defaults (1280x720, seed 0, with the 3-D view).</p></div>")


def _shown(text: str, limit: int = 40) -> str:
    """``text`` for a message: unprintable characters as ``?``, cut to ``limit`` characters."""
    text = "".join(ch if ch.isprintable() else "?" for ch in text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


# --------------------------------------------------------------------------------------------
# Results.


@dataclass(frozen=True, eq=False)
class ClickResult:
    """What one click did. ``message`` is the text the status panel shows.

    Attributes
    ----------
    ok : bool
        The tip ended within :data:`CLICK_TOLERANCE` of the clicked point.
    message : str
        What happened, or why the click was refused (then the robot did not move).
    pixel : ndarray (2,) or None
        The image pixel ``(u, v)`` clicked (OpenCV convention).
    body : str or None
        What the pixel sees ("red box", "table", ...).
    depth : float or None
        Metric depth at the pixel in the frame on screen, m.
    p_cam, p_world : ndarray (3,) or None
        The clicked point in the optical frame and in the world, m.
    q_target : ndarray (3,) or None
        ``ik(p_world, q_ref=q_start)`` (rad, rad, m).
    q_start, q : ndarray (3,)
        The joints before and after (read from PyBullet).
    tip : ndarray (3,)
        The tip after the move, world, m (PyBullet's tip link).
    error : float or None
        ``|tip - p_world|``, m.
    moves : tuple of rcm_edu.control.MoveResult
        The legs run (retract, re-aim, insert; a leg with nothing to do is skipped).
    timings : dict
        Wall times (s) of the steps: see :meth:`ClickApp.click`.
    """

    ok: bool
    message: str
    pixel: np.ndarray | None = None
    body: str | None = None
    depth: float | None = None
    p_cam: np.ndarray | None = None
    p_world: np.ndarray | None = None
    q_target: np.ndarray | None = None
    q_start: np.ndarray | None = None
    q: np.ndarray | None = None
    tip: np.ndarray | None = None
    error: float | None = None
    moves: tuple = ()
    timings: dict = field(default_factory=dict)


class _Refused(Exception):
    """A click the pipeline turns down before anything moves (its message goes to the status)."""


# --------------------------------------------------------------------------------------------
# The app.


class ClickApp:
    """The click-to-target app: the camera image, the 3-D view, a status panel and controls.

    Parameters
    ----------
    sim : RCMSim, optional
        The world to drive; default a new ``RCMSim(camera=camera, seed=seed)``. The app turns its
        robot's contacts with the scene off (see the module docstring).
    viewer : rcm_edu.Viewer or False, optional
        The 3-D view; default a new ``Viewer`` of the same robot, scene and camera. ``False``:
        no 3-D view (and no meshcat server), for scripts and tests.
    camera : PinholeCamera or CameraSpec, optional
        The camera of the sim the app makes (default 1280x720, as in the seed).
    seed : int
        The scene's seed when the app makes its own sim; "new targets" moves to the next seed.
    speed : float
        Playback speed, simulated seconds per wall second (``math.inf``: as fast as possible).
        It paces the display only: the physics and so the result of a click do not depend on it.
    live : bool
        Re-render the camera (every :data:`LIVE_PERIOD` s of wall time at most) and update the
        3-D view while the needle moves. The final frame is rendered either way.

    Attributes
    ----------
    sim : RCMSim
    frame : Frame
        The frame on screen: clicks are read from it. The camera's frame at the robot's pose, or
        after :meth:`look_from_home` the one from the home pose.
    widget : ipywidgets.VBox
        What a notebook displays.
    results : collections.deque of ClickResult
        The last :data:`RESULTS_KEPT` clicks and home moves, refused ones included, oldest first.
    clicks : int
        How many clicks and home moves so far, refused ones included.

    Examples
    --------
    >>> app = ClickApp(viewer=False, speed=math.inf, live=False)
    >>> result = app.click(-3, 10)
    >>> result.ok, result.message
    (False, 'pixel (-3, 10) is outside the 1280x720 image: click on the picture')
    >>> app.close()
    """

    def __init__(self, sim: RCMSim | None = None, viewer=None, *, camera=None, seed: int = 0, speed: float = 1.0,
                 live: bool = True):
        where = "ClickApp"
        instance(sim, (RCMSim, type(None)), "sim", where)
        if sim is not None and sim.closed:
            raise ClosedError(f"{where}: sim is a closed RCMSim: give an open one (or none)")
        if viewer is not None and viewer is not False and not callable(getattr(viewer, "show", None)):
            raise InputTypeError(f"{where}: viewer must be a rcm_edu.Viewer, None or False, got {describe(viewer)}")
        self.seed = integer(seed, "seed", where)
        self.speed = self._check_speed(speed)
        self.live = flag(live, "live", where)
        self._closed = False
        self._own_sim = sim is None
        self.sim = RCMSim(camera=camera, seed=seed) if sim is None else sim
        self.sim.set_robot_collisions(False)
        self._own_viewer = viewer is None
        if viewer is None:
            from .viz import Viewer

            viewer = Viewer(self.sim.params, self.sim.scene, self.sim.camera)
        self.viewer = viewer or None
        self.results: collections.deque[ClickResult] = collections.deque(maxlen=RESULTS_KEPT)
        self.clicks = 0
        self.frame: Frame | None = None
        self._busy = False
        self._task: asyncio.Task | None = None
        self._steps = None  # the pipeline generator the task drives
        self._panels: list = []  # panels added with add_panel (e.g. rcm_edu.teleop.attach): closed with the app
        self._marker: np.ndarray | None = None
        self._view_off_shown = False
        self._state = "idle"
        self._last: ClickResult | None = None
        self._home_view = False  # the frame on screen is the home pose's (look_from_home)
        self._build_widgets()
        self.refresh()
        self._update_status(None)  # the panel and its labels from the start: the layout does not move later

    # -- public -------------------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        """Whether the needle is moving (a click now is refused)."""
        return self._busy

    @property
    def home_view(self) -> bool:
        """Whether the image shows the frame from the home pose (:meth:`look_from_home`), not the camera's now."""
        return self._home_view

    def refresh(self) -> Frame:
        """Render the camera, show the frame (it becomes :attr:`frame`) and the robot in the 3-D view.

        This is the live view: it ends a :meth:`look_from_home`.
        """
        self._check_open("refresh")
        self.frame = self.sim.render()
        self._set_home_view(False)
        self._show_frame()
        if self.viewer is not None:
            self.viewer.show(self.frame.q)
        return self.frame

    def look_from_home(self) -> Frame:
        """Show the frame the camera would see from ``params.home``, the needle staying where it rests.

        The robot is put at home for one render and back at once, its joint positions and velocities
        restored exactly (no physics step runs in between), so nothing moves. The frame becomes
        :attr:`frame`: the next click is read from it (its depth, intrinsics and camera pose) and the
        needle goes from where it is to the clicked point. :meth:`refresh` (or any motion) returns to
        the live view. Refused, with a message, while the needle moves.
        """
        self._check_open("look_from_home")
        if self._busy:
            self._set_message("look from home: refused, the needle is moving; try again once it has stopped")
            self._set_home_view(False)
            return self.frame
        self.frame = render_from(self.sim, self.sim.params.home)
        self._set_home_view(True)
        self._show_frame()
        self._set_message("the image shows the view from the home pose (the needle has not moved): "
                          "click any target in it")
        return self.frame

    def click(self, u, v) -> ClickResult:
        """Click image pixel ``(u, v)`` of :attr:`frame` and return when the move has ended.

        The same pipeline as a click in the page (a script's or a test's way in). Bad clicks
        return ``ok=False`` with the reason and leave the robot where it is. ``timings`` holds
        wall times in s: ``"pixel to world"`` (deprojection), ``"ik"``, ``"line check"``,
        ``"to first command"`` (from the call until the first physics command), ``"motion"``
        and ``"final view"`` (the last render and display).

        Raises :class:`~rcm_edu.errors.ClosedError` once the app or its sim is closed (the app stays idle).
        """
        self._check_open("click")
        return self._submit(self._click_steps(u, v, time.perf_counter(), None), wait=True)

    def handle_event(self, event: dict):
        """The image's click handler (ipyevents calls it with the browser's event).

        Maps the event's CSS position to an image pixel and starts the click: as an asyncio task
        when an event loop runs (a kernel; returns the task), otherwise to its end (returns the
        :class:`ClickResult`). A click while the needle moves is refused at once.
        """
        start = time.perf_counter()
        instance(event, dict, "event", "ClickApp.handle_event")
        self._check_open("handle_event")
        if event.get("type") != "click":
            return None
        try:
            x = float(event["clientX"]) - float(event["boundingRectLeft"])
            y = float(event["clientY"]) - float(event["boundingRectTop"])
            w, h = float(event["boundingRectWidth"]), float(event["boundingRectHeight"])
            cam = self.frame.camera
            u, v = css_to_pixel(x, y, w, h, cam.width, cam.height)
        except (KeyError, TypeError, ValueError) as exc:
            return self._record(self._refuse(f"could not read the click's position from the browser ({exc})",
                                             {"q_start": self.sim.q}, {}))
        return self._submit(self._click_steps(u, v, start, (x, y, w, h)))

    def home(self) -> ClickResult:
        """Move to ``params.home`` (retract, re-aim, insert) and return when the move has ended.

        The home button does the same as a task on the kernel's loop, like a click in the page.
        """
        self._check_open("home")
        return self._submit(self._home_steps(), wait=True)

    def new_targets(self, seed: int | None = None) -> None:
        """Rebuild the world with the scene of ``seed`` (default: the next seed), the robot where it is."""
        self._check_open("new_targets")
        if seed is not None:
            seed = integer(seed, "seed", "ClickApp.new_targets")
        if self._busy:
            self._set_message("new targets: refused, the needle is moving; try again once it has stopped")
            return
        self.seed = self.seed + 1 if seed is None else seed
        old, q = self.sim, self.sim.q
        self.sim = RCMSim(old.params, old.camera, seed=self.seed)
        self.sim.set_robot_collisions(False)
        self.sim.reset(q)
        if self._own_sim:
            old.close()
        self._own_sim = True
        self._marker = None
        if self.viewer is not None:
            self.viewer.set_targets(self.sim.scene.targets)
            self.viewer.clear_mark()
            self.viewer.clear_trail()
        self.refresh()
        names = ", ".join(t.name for t in self.sim.scene.targets)
        self._set_message(f"new targets (scene seed {self.seed}): {names}")

    def set_resolution(self, width: int, height: int) -> None:
        """Render at ``width`` x ``height`` pixels from now on (same field of view); shows a new frame.

        The size is checked (:func:`rcm_edu.validation.check_image_size`) before anything is rendered.
        """
        self._check_open("set_resolution")
        check_image_size(width, height, "ClickApp.set_resolution")
        if self._busy:
            self._set_message("resolution: refused, the needle is moving; try again once it has stopped")
            return
        cam = self.sim.camera
        spec = CameraSpec(width, height, cam.fov_x_deg, cam.near, cam.far)
        self.sim.camera = PinholeCamera.from_spec(spec)
        self.refresh()
        self._set_message(f"camera at {width}x{height} px, f = {self.sim.camera.fx:.1f} px")

    def add_panel(self, panel) -> None:
        """Show ``panel.panel`` (a widget) below the app and close ``panel`` with the app.

        :func:`rcm_edu.teleop.attach` adds a :class:`rcm_edu.Teleop` this way; any object with a
        ``panel`` widget and a ``close()`` method will do.
        """
        self._check_open("add_panel")
        if not isinstance(getattr(panel, "panel", None), widgets.Widget) or not callable(getattr(panel, "close", None)):
            raise InputTypeError(f"ClickApp.add_panel: panel must have a `panel` widget and a close() method, "
                                 f"got {describe(panel)}")
        self._panels.append(panel)
        self.widget.children = (*self.widget.children, panel.panel)

    def close(self) -> None:
        """Stop a motion in progress, close the widgets, an attached teleop and what the app made itself
        (its sim, its viewer).

        The motion stops at once: its generator is closed and the app marked idle here, before the
        sim goes, so the cancelled task has nothing left to do with PyBullet. Idempotent; afterwards every
        method but :meth:`close` raises :class:`~rcm_edu.errors.ClosedError`.
        """
        if self._closed:
            return
        self._closed = True
        if self._task is not None and not self._task.done():
            if self._steps is not None:
                self._steps.close()
            self._busy, self._state = False, "idle"
            self._task.cancel()
        self._task = self._steps = None
        for panel in self._panels:
            panel.close()
        self._panels = []
        for widget in self._owned:
            widget.close()
        if self._own_viewer and self.viewer is not None:
            self.viewer.close()
        if self._own_sim:
            self.sim.close()

    def __enter__(self) -> ClickApp:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the pipeline -------------------------------------------------------------------------
    # Generators: they yield the simulated time of the motion so far (s) between physics chunks
    # and return a ClickResult; _run_sync and _run_async drive them.

    def _click_steps(self, u, v, start: float, css):
        frame, sim, params = self.frame, self.sim, self.sim.params
        q_start = sim.q
        timings = {}
        known = {"q_start": q_start}
        try:
            pixel = self._check_pixel(u, v, frame, known)
            iu, iv = (int(i) for i in np.rint(pixel))
            body = int(frame.seg[iv, iu])
            name = sim.names.get(body, "the background")
            known["body"] = name
            where = f"pixel ({pixel[0]:.1f}, {pixel[1]:.1f})"
            if body == sim.robot_id:
                raise _Refused(f"{where} is on the robot itself (its needle): click a target or the table")
            t = time.perf_counter()
            try:
                p_world = frame.pixel_to_world(*pixel)
            except NoSurfaceError as exc:
                raise _Refused(f"{exc}: nothing there to reach") from None
            depth = float(frame.depth[iv, iu])
            p_cam = world_to_camera(p_world, frame.T_world_cam)  # the same point, in the optical frame
            timings["pixel to world"] = time.perf_counter() - t
            known.update(depth=depth, p_cam=p_cam, p_world=p_world)
            t = time.perf_counter()
            try:
                q_target = ik(p_world, params, q_ref=q_start)
            except UnreachableError as exc:
                raise _Refused(f"the {name} at {where} is out of reach: {exc}") from None
            timings["ik"] = time.perf_counter() - t
            known["q_target"] = q_target
            t = time.perf_counter()
            self._check_line(p_world, body, name)
            timings["line check"] = time.perf_counter() - t
        except _Refused as refusal:
            return self._refuse(str(refusal), known, timings)
        self._marker = p_world
        if self.viewer is not None:
            self.viewer.mark_point(p_world)
        label = f"the {name}"
        self._state = f"moving to {label}"
        self._update_status(ClickResult(False, f"moving to {label} ...", timings=timings, **known))
        moves = yield from self._approach(q_target, timings, start)
        t = time.perf_counter()
        self.refresh()
        timings["final view"] = time.perf_counter() - t
        tip = sim.tip_position()
        error = float(np.linalg.norm(tip - p_world))
        ok = error <= CLICK_TOLERANCE
        legs = " + ".join(f"{LEG_NAMES[i]} {m.response.t[-1]:.2f} s" for i, m in moves)
        motion = f"{legs} simulated" if moves else "already there, no motion"
        message = (f"reached {label}: the tip is {1e3 * error:.3f} mm from the clicked point ({motion})" if ok else
                   f"missed {label}: the tip stopped {1e3 * error:.3f} mm from the clicked point "
                   f"(more than {1e3 * CLICK_TOLERANCE:.1f} mm; {motion})")
        return ClickResult(ok, message, q=sim.q, tip=tip, error=error, moves=tuple(m for _, m in moves),
                           timings=timings, **known)

    def _home_steps(self):
        sim = self.sim
        q_start = sim.q
        timings = {}
        home = np.array(sim.params.home)
        self._state = "moving home"
        self._update_status(ClickResult(False, "moving home ...", q_start=q_start))
        moves = yield from self._approach(home, timings, time.perf_counter())
        self.refresh()
        tip = sim.tip_position()
        error = float(np.linalg.norm(tip - tip_position(home, sim.params)))
        ok = error <= CLICK_TOLERANCE
        message = f"home: the tip is {1e3 * error:.3f} mm from the home pose's tip"
        return ClickResult(ok, message, q_target=home, q_start=q_start, q=sim.q, tip=tip, error=error,
                           moves=tuple(m for _, m in moves), timings=timings)

    def _approach(self, q_target, timings: dict, start: float):
        """Run the legs of :func:`approach_waypoints` under physics; yields the motion's simulated time."""
        sim = self.sim
        waypoints = approach_waypoints(sim.q, q_target, sim.params)
        moves, elapsed, first = [], 0.0, True
        t_motion = time.perf_counter()
        if np.abs(waypoints[-1] - sim.q).max() < 1e-6:
            waypoints = waypoints[:0]  # already there
        for i, wp in enumerate(waypoints):
            if i < 2 and np.abs(wp - sim.q).max() < 1e-6:
                continue  # nothing to retract or re-aim
            self._state = f"moving: {LEG_NAMES[i]} (leg {i + 1} of 3)"
            hold = FINAL_HOLD if i == 2 else LEG_HOLD
            steps = sim.move_tip_steps(tip_position(wp, sim.params), hold=hold, chunk=CHUNK_STEPS)
            while True:
                try:
                    t_leg = next(steps)
                except StopIteration as stop:
                    result = stop.value
                    break
                if first:
                    timings["to first command"] = time.perf_counter() - start
                    first = False
                yield elapsed + t_leg
            if result.response is None:  # refused by move_tip_to: cannot happen for checked waypoints
                raise RuntimeError(f"leg {LEG_NAMES[i]} was refused: {result.message}")
            elapsed += float(result.response.t[-1])
            moves.append((i, result))
        timings["motion"] = time.perf_counter() - t_motion
        timings["simulated"] = elapsed
        return moves

    @staticmethod
    def _check_pixel(u, v, frame: Frame, known: dict) -> np.ndarray:
        if not (is_real(u) and is_real(v)):
            raise _Refused(f"a click needs two real numbers (u, v), got u = {describe(u)}, v = {describe(v)}")
        try:
            pixel = np.array([float(u), float(v)])
        except OverflowError:
            raise _Refused(f"pixel (u, v) = ({u}, {v}) is far outside the image: click on the picture") from None
        if not np.isfinite(pixel).all():
            raise _Refused(f"pixel (u, v) = ({u}, {v}) is not finite: click on the picture")
        known["pixel"] = pixel
        if not frame.camera.contains(*pixel):
            raise _Refused(f"pixel ({pixel[0]:g}, {pixel[1]:g}) is outside the "
                           f"{frame.camera.width}x{frame.camera.height} image: click on the picture")
        return pixel

    def _check_line(self, p_world: np.ndarray, body: int, name: str) -> None:
        """Refuse a point whose insertion line (remote centre -> point) passes through an object first."""
        centre = self.sim.params.remote_centre
        line = p_world - centre
        length = float(np.linalg.norm(line))
        if length <= LINE_MARGIN:
            return
        hit = self.sim.scene_hit(centre, p_world - LINE_MARGIN * line / length)
        if hit is None:
            return
        other, point = hit
        before = 1e3 * float(np.linalg.norm(p_world - point))
        what = (f"enters the {name} itself {before:.1f} mm before the clicked point (a face turned away from "
                "the remote centre)" if other == body else
                f"passes through the {self.sim.names.get(other, 'an object')} {before:.1f} mm before the clicked point")
        raise _Refused(f"the needle's line from the remote centre to the {name} {what}: not reachable "
                       "without a collision")

    def _refuse(self, message: str, known: dict, timings: dict) -> ClickResult:
        return ClickResult(False, message, q=self.sim.q, tip=self.sim.tip_position(), timings=timings, **known)

    # -- driving the pipeline -----------------------------------------------------------------

    def _submit(self, steps, wait: bool = False):
        if self._busy:
            steps.close()
            return self._record(self._refuse(
                "click refused: the needle is still moving to the previous click; clicks during a motion "
                "are not queued, click again once it has stopped", {"q_start": self.sim.q}, {}), keep_status=True)
        try:
            loop = None if wait else asyncio.get_running_loop()
        except RuntimeError:
            loop = None
        if loop is None:
            return self._run_sync(steps)
        self._steps = steps
        self._task = loop.create_task(self._run_async(steps))
        self._busy = True  # set before the task starts: a second click in the same tick is refused
        self._enable_controls(False)
        return self._task

    def _run_sync(self, steps) -> ClickResult:
        self._begin()
        wall0 = time.perf_counter()
        try:
            while True:
                try:
                    simulated = next(steps)
                except StopIteration as stop:
                    return self._end(stop.value)
                delay = self._between_chunks(simulated, wall0)
                if delay > 0:
                    time.sleep(delay)
        except Exception as exc:  # never a traceback in the page: the status says what broke
            return self._end(self._crashed(exc))
        finally:
            self._idle()  # whatever escaped, the app is not left busy

    async def _run_async(self, steps) -> ClickResult:
        self._begin()
        wall0 = time.perf_counter()
        try:
            while True:
                try:
                    simulated = next(steps)
                except StopIteration as stop:
                    return self._end(stop.value)
                await asyncio.sleep(max(self._between_chunks(simulated, wall0), 0.0))
        except asyncio.CancelledError:
            steps.close()
            if not self.sim.closed:  # closed: close() has already stopped the motion and the app
                self._end(self._crashed(RuntimeError("the motion was cancelled")))
            raise
        except Exception as exc:
            return self._end(self._crashed(exc))
        finally:
            self._idle()

    def _begin(self) -> None:
        self._busy = True
        self._enable_controls(False)
        self._set_home_view(False)  # the frames shown while moving are live ones
        self._last_live = time.perf_counter()

    def _idle(self) -> None:
        self._busy = False
        self._state = "idle"
        self._enable_controls(True)

    def _end(self, result: ClickResult) -> ClickResult:
        self._idle()
        return self._record(result)

    def _crashed(self, exc: Exception) -> ClickResult:
        """The result of a motion stopped by ``exc``: the robot held where it is, unless its sim is gone."""
        message = f"the move stopped on an error: {type(exc).__name__}: {exc}"
        if self.sim.closed:  # PyBullet's own error then says "Not connected to physics server"
            return ClickResult(False, "the move stopped: the app's RCMSim was closed during the motion; make a new app")
        try:
            self.sim.hold()
            return ClickResult(False, message, q=self.sim.q, tip=self.sim.tip_position())
        except ClosedError:
            return ClickResult(False, message)

    def _between_chunks(self, simulated: float, wall0: float) -> float:
        """Update the views while moving; return how long to wait (s) to keep to :attr:`speed`."""
        now = time.perf_counter()
        if self.live:
            if self.viewer is not None:
                self.viewer.show(self.sim.q)
            if now - self._last_live >= LIVE_PERIOD:
                self.frame = self.sim.render()
                self._show_frame()
                self._update_status(None)
                self._last_live = now = time.perf_counter()
        return simulated / self.speed - (now - wall0)

    def _record(self, result: ClickResult, keep_status: bool = False) -> ClickResult:
        self.results.append(result)
        self.clicks += 1
        if keep_status and self._last is not None:
            self._set_message(result.message)
        else:
            self._update_status(result)
        return result

    # -- widgets ------------------------------------------------------------------------------

    def _build_widgets(self) -> None:
        # No margin: a 100 % wide image with ipywidgets' 2 px margins overflows its pane, which the browser then
        # scrolls by 2 px when the image is clicked or brought into view (and the "view" label loses its "v").
        self.image = widgets.Image(format="jpeg", layout=widgets.Layout(width="100%", height="auto", margin="0"))
        self.image.add_class("rcm-camera")
        self._events = Event(source=self.image, watched_events=["click"], prevent_default_action=True)
        self._events.on_dom_event(self.handle_event)
        self.view = widgets.ToggleButtons(options=VIEWS, value="RGB", style={"button_width": "auto"})
        self.view.observe(lambda change: self._show_frame(), names="value")
        self.home_view_toggle = widgets.ToggleButton(
            value=False, description="look from home", icon="eye",
            tooltip="show the camera's view from the home pose (the needle stays): then click any target")
        self.home_view_toggle.observe(self._on_home_view_toggle, names="value")
        view_label = widgets.Label("view", layout=widgets.Layout(flex="0 0 auto", margin="0 0.5em 0 0"))
        view_row = widgets.HBox([view_label, self.view, self.home_view_toggle],
                                layout=widgets.Layout(flex_flow="row wrap", align_items="center"))
        hint = widgets.HTML(f'<div style="font-size:90%;line-height:1.35;color:#555">{AIM_HINT}</div>')
        self.home_button = widgets.Button(description="home", icon="home", tooltip="move the needle to its home pose")
        self.home_button.on_click(lambda _: self._submit(self._home_steps()))
        self.targets_button = widgets.Button(description="new targets", tooltip="a new scene (the next seed)")
        self.targets_button.on_click(lambda _: self.new_targets())
        speed_label = next((k for k, s in SPEEDS.items() if s == self.speed), None)
        options = dict(SPEEDS) if speed_label else {f"{self.speed:g}×": self.speed, **SPEEDS}
        self.speed_menu = widgets.Dropdown(options=options, value=self.speed, description="speed")
        self.speed_menu.observe(lambda change: setattr(self, "speed", change["new"]), names="value")
        size = (self.sim.camera.width, self.sim.camera.height)
        options = dict(RESOLUTIONS) if size in RESOLUTIONS.values() else {f"{size[0]}×{size[1]}": size, **RESOLUTIONS}
        self.resolution_menu = widgets.Dropdown(options=options, value=size, description="camera")
        self.resolution_menu.observe(lambda change: self.set_resolution(*change["new"]), names="value")
        self.status = widgets.HTML()
        self.status.add_class("rcm-status")
        left = widgets.VBox([view_row, self.image, hint], layout=widgets.Layout(width="58%", overflow="hidden"))
        panes = [left]
        if self.viewer is not None:
            self.view3d = widgets.Output(layout=widgets.Layout(width="42%"))
            self.view3d.append_display_data(self.viewer.cell(height=420))  # into the widget, not the cell
            panes.append(self.view3d)
        controls = widgets.HBox([self.home_button, self.targets_button, self.speed_menu, self.resolution_menu])
        title = widgets.HTML("<b>Click a target in the camera image: the needle tip goes there.</b>")
        self.widget = widgets.VBox([title, widgets.HBox(panes), controls, self.status])
        self._owned = [self._events, self.image, self.view, self.home_view_toggle, view_label, view_row, hint,
                       self.home_button, self.targets_button, self.speed_menu, self.resolution_menu, self.status,
                       title, controls, left, *panes[1:], self.widget.children[1], self.widget]

    def _enable_controls(self, enabled: bool) -> None:
        for control in (self.home_button, self.targets_button, self.resolution_menu, self.home_view_toggle):
            control.disabled = not enabled

    def _set_home_view(self, on: bool) -> None:
        """Record which frame is on screen and show it on the toggle (without running its handler)."""
        self._home_view = on
        if self.home_view_toggle.value != on:
            self.home_view_toggle.unobserve(self._on_home_view_toggle, names="value")
            self.home_view_toggle.value = on
            self.home_view_toggle.observe(self._on_home_view_toggle, names="value")

    def _on_home_view_toggle(self, change) -> None:
        if change["new"]:
            self.look_from_home()
        else:
            self.refresh()
            self._set_message("the image shows the camera's view now")

    def _show_frame(self) -> None:
        if self.frame is None:
            return
        self.image.value = jpeg(self._picture())

    def _picture(self) -> np.ndarray:
        """The frame as the chosen view (RGB, depth or segmentation), the clicked point marked."""
        frame, mode = self.frame, self.view.value
        if mode == "depth":
            picture = depth_image(frame)
        elif mode == "segmentation":
            picture = segmentation_image(frame, self.sim)
        else:
            picture = np.array(frame.rgb)
        if self._marker is not None:
            p_cam = world_to_camera(self._marker, frame.T_world_cam)
            if p_cam[2] > frame.camera.near:
                u, v = frame.camera.camera_to_pixel(p_cam)
                picture = mark_pixel(picture, u, v)
        return picture

    def _set_message(self, message: str) -> None:
        self._update_status(replace(self._last or ClickResult(False, message), message=message))

    def _update_status(self, result: ClickResult | None) -> None:
        if result is not None:
            self._last = result
        r = self._last or ClickResult(True, "click a target in the camera image")
        clicks = self.clicks

        def mm(p):
            return "" if p is None else ", ".join(f"{1e3 * x:.3f}" for x in p)

        rows = [
            ("state", "state", "moving" if self._busy else "idle", self._state if self._busy else ""),
            ("image", "image", "from the home pose" if self._home_view else "the camera now",
             "the needle rests elsewhere; clicks are read from this view" if self._home_view else ""),
            ("clicks", "clicks", str(clicks), "clicks and home moves so far, refused ones included"),
            ("pixel", "clicked pixel (u, v)", "" if r.pixel is None else f"{r.pixel[0]:.2f}, {r.pixel[1]:.2f}",
             f"px of the {self.frame.camera.width}x{self.frame.camera.height} frame on screen" if self.frame else ""),
            ("body", "seen there", r.body or "", ""),
            ("depth", "depth z", "" if r.depth is None else f"{1e3 * r.depth:.3f}", "mm (optical axis)"),
            ("p_cam", "camera point", mm(r.p_cam), "mm, optical frame"),
            ("p_world", "world point", mm(r.p_world), "mm, world frame"),
            ("q_target", "IK joints", "" if r.q_target is None else
             f"{math.degrees(r.q_target[0]):.3f}°, {math.degrees(r.q_target[1]):.3f}°, {1e3 * r.q_target[2]:.3f} mm",
             "theta1, theta2, d"),
            ("tip", "tip (PyBullet)", mm(r.tip), "mm, world frame, after the move"),
            ("error", "tip error", "" if r.error is None else f"{1e3 * r.error:.3f}", "mm, |tip - clicked point|"),
            ("message", "message", r.message, ""),
        ]
        if self.viewer is not None and self.viewer.offline:
            rows.append(("view3d", "3-D view", "off", self.viewer.offline))
            self._show_view_off()
        body = "".join(
            f'<tr><th style="text-align:left;padding-right:1em;vertical-align:top">{html.escape(label)}</th>'
            f'<td data-field="{key}" style="padding-right:1em;overflow-wrap:anywhere">{html.escape(value)}</td>'
            f'<td style="color:#666">{html.escape(unit)}</td></tr>'
            for key, label, value, unit in rows
        )
        # Fixed column widths: what the cells hold never moves the layout.
        columns = '<colgroup><col style="width:13em"><col style="width:50%"><col></colgroup>'
        self.status.value = (f'<table class="rcm-status-table" style="font-size:90%;line-height:1.3;width:100%;'
                             f'table-layout:fixed">{columns}{body}</table>')

    def _check_open(self, method: str) -> None:
        if self._closed:
            raise ClosedError(f"ClickApp.{method}: this ClickApp is closed: make a new one")
        if self.sim.closed:
            message = f"ClickApp.{method}: the app's RCMSim is closed: make a new app (or give it an open sim)"
            self._set_message(message)  # a button or a click in the page raises into the kernel's log: say it here
            raise ClosedError(message)

    def _show_view_off(self) -> None:
        """Replace the 3-D view by a note, once, when its server is found dead (clicks carry on)."""
        if self._view_off_shown:
            return
        self._view_off_shown = True
        self.view3d.outputs = ()
        self.view3d.append_display_data(self.viewer.cell())

    @staticmethod
    def _check_speed(speed) -> float:
        if not is_real(speed):
            raise InputTypeError(f"ClickApp: speed must be a real number (math.inf: fastest), got {describe(speed)}")
        speed = float(speed)
        if not speed > 0:  # also NaN
            raise InputError(f"speed must be > 0 simulated s per wall s (math.inf: fastest), got {speed!r}")
        return speed
