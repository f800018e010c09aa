"""The click pipeline without widgets: from a click on a frame to joint waypoints, and running them.

One click (``ARCHITECTURE.md``, "one click"), each step a function a script or a test can call:

1. a click's CSS position on the displayed image becomes an image pixel (:func:`css_to_pixel`);
2. :func:`plan_click` reads the pixel in the frame that was on screen (its metric depth, intrinsics
   and camera pose): the camera point, the world point, ``ik(point, q_ref=q)`` (any IK with
   :func:`rcm_edu.ik`'s signature: a student's drives the pipeline the same way), the check that the
   needle's line of insertion is free, and the legs of :func:`approach_waypoints`; a click the robot
   declines is a :class:`ClickPlan` with ``ok=False`` and the reason;
3. :class:`ClickSession` runs a plan's joint waypoints under physics
   (:meth:`rcm_edu.RCMSim.move_joints_steps`, no IK round trip), in chunks, paced to a playback
   speed, and compares PyBullet's tip with the clicked point (:class:`ClickResult`).

A :class:`ClickSession` may read clicks through a :class:`CameraModel` other than the simulator's
truth (:class:`rcm_edu.calibration.CalibratedCamera`: the image of an imperfect camera, a measured
depth, the calibrated intrinsics and ``C_cam T``); each result then also says how far the tip is from
the point truly under the click, which the simulator knows and a real robot does not.

:class:`rcm_edu.ClickApp` is the widget shell around a :class:`ClickSession`. This module imports
neither ipywidgets nor meshcat, and PyBullet only through the sim it is given.
"""

from __future__ import annotations

import asyncio
import collections
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Protocol

import numpy as np

from . import kinematics
from .camera import camera_to_world
from .errors import ClosedError, InputError, InputTypeError, JointLimitError, NoSurfaceError, UnreachableError
from .kinematics import tip_position
from .params import RCMParams
from .validation import check_image_size, default, describe, is_real, real

if TYPE_CHECKING:
    from .frame import Frame
    from .sim import RCMSim

#: A click succeeds when the tip ends within this distance of the clicked point, m.
CLICK_TOLERANCE = 1e-3
#: The insertion d (m) at which the needle re-aims between two targets: the tip is then at least
#: ``l1 - APPROACH_DEPTH`` (0.22 m) above the table, far above every target.
APPROACH_DEPTH = 0.08
#: Hold at the end of the retract and re-aim legs, and of the final insertion, s (simulated).
LEG_HOLD, FINAL_HOLD = 0.05, 0.3
#: Physics steps between two yields of a motion (25 ms of simulated time at 1 kHz): at 1x the UI can show up to
#: 40 live frames a second, one after each chunk.
CHUNK_STEPS = 25
#: How far before the clicked point the insertion line must be free of objects, m. The cast is exact
#: (:func:`rcm_edu.scene.cast_rays`); the margin is the renderer's: a sub-pixel click takes the depth of the
#: nearest pixel, and the rendered sphere is a polyhedron inside the true one, so the clicked point can lie
#: millimetres inside the true surface (up to ~8 mm on a sphere at 320x180, notebook 03).
LINE_MARGIN = 3e-3
#: How many results :attr:`ClickSession.results` keeps (the newest; 0.2 to 0.3 MB each, mostly joint logs:
#: 15 MB at most).
RESULTS_KEPT = 50
LEG_NAMES = ("retract", "re-aim", "insert")
#: The refusal of a click (or a move home) while the needle moves.
BUSY_MESSAGE = ("click refused: the needle is still moving to the previous click; clicks during a motion are not "
                "queued, click again once it has stopped")
#: A leg whose waypoint is this close to the pose before it (every joint, rad or m) has nothing to do.
STILL = 1e-6


# --------------------------------------------------------------------------------------------
# The pure steps: the exercises of notebook 04 check a student's version of each.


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
    pixel = np.array([x * width / w - 0.5, y * height / h - 0.5])
    if not np.isfinite(pixel).all():  # finite numbers whose pixel overflows (x_css = 1e305 px)
        raise InputError(f"css_to_pixel: x_css = {x:g}, y_css = {y:g} CSS px on an image shown {w:g} x {h:g} "
                         "CSS px make a pixel beyond floating point")
    return pixel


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


def approach_legs(q_now, q_target, params: RCMParams | None = None) -> tuple[tuple[str, ...], np.ndarray]:
    """The legs of :func:`approach_waypoints` that have something to do: their names and waypoints (k, 3).

    A retract or re-aim leg within :data:`STILL` of the pose before it is left out; nothing at all
    when ``q_now`` is already ``q_target``.

    >>> names, waypoints = approach_legs([0.0, -1.0, 0.08], [0.3, -0.8, 0.3])
    >>> names, waypoints.round(2).tolist()
    (('re-aim', 'insert'), [[0.3, -0.8, 0.08], [0.3, -0.8, 0.3]])
    """
    waypoints = approach_waypoints(q_now, q_target, params)
    before = np.asarray(q_now, dtype=float)
    if np.abs(waypoints[-1] - before).max() < STILL:
        return (), waypoints[:0]
    keep = []
    for i, waypoint in enumerate(waypoints):
        if i == 2 or np.abs(waypoint - before).max() >= STILL:
            keep.append(i)
            before = waypoint
    return tuple(LEG_NAMES[i] for i in keep), waypoints[keep]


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
# Planning one click.


class ClickWorld(Protocol):
    """What :func:`plan_click` needs of the world that rendered the frame (:class:`rcm_edu.RCMSim` is one).

    ``names`` maps the body ids of ``frame.seg`` to names ("robot", "table", a target's name),
    ``robot_id`` is the robot's, and ``scene_hit(start, end)`` returns the first table or target
    surface on a segment (world, m) as ``(body id, point)``, or None.
    """

    names: Mapping[int, str]
    robot_id: int

    def scene_hit(self, start, end) -> tuple[int, np.ndarray] | None: ...


class CameraModel(Protocol):
    """A camera model a :class:`ClickSession` reads clicks through (:class:`rcm_edu.calibration.CalibratedCamera`).

    ``frames_at(sim, q)`` returns two frames of the robot at ``q`` (the robot's state left as it was):
    the one clicks are read from (the real camera's image and measured depth, with the model's camera
    and ``W_cam T = fk(q) C_cam T`` as the model believes them) and the truth's (exact depth, the true
    camera and pose), pixel for pixel the same image. ``depth_at(frame, u, v)`` is the depth (m) a click
    at ``(u, v)`` takes from the first and a sentence saying how it was chosen (it raises
    :class:`~rcm_edu.errors.NoSurfaceError` when there is none); ``label`` names the model in messages.
    """

    label: str

    def frames_at(self, sim, q) -> tuple[Frame, Frame]: ...

    def depth_at(self, frame: Frame, u, v) -> tuple[float, str]: ...


@dataclass(frozen=True, eq=False)
class ClickPlan:
    """A click read from a frame and planned, or the reason it is declined (then ``ok`` is False).

    Attributes
    ----------
    ok : bool
        The click can be run: every waypoint is within the limits and the line of insertion is free.
    message : str
        What is planned, or why the click is declined.
    pixel : ndarray (2,) or None
        The image pixel ``(u, v)`` (OpenCV convention); None when it is not a finite point.
    q_start : ndarray (3,)
        The pose the plan starts from (rad, rad, m).
    body : int or None
        The body id the pixel sees (``frame.seg``, -1: the background); ``name`` its name.
    depth : float or None
        Metric depth at the pixel, m.
    depth_note : str
        How the depth was chosen when ``plan_click``'s ``depth_at`` chose it ("" for the pixel's own depth).
    p_cam, p_world : ndarray (3,) or None
        The clicked point in the optical frame and in the world, m.
    q_target : ndarray (3,) or None
        ``ik(p_world, params, q_ref=q_start)``.
    legs : tuple of str
        The names of the legs to run (of :data:`LEG_NAMES`; none when already there).
    waypoints : ndarray (len(legs), 3)
        Their joint waypoints (:func:`approach_legs`).
    timings : dict
        Wall times (s): ``"pixel to world"``, ``"ik"``, ``"line check"`` (the steps reached).
    """

    ok: bool
    message: str
    pixel: np.ndarray | None
    q_start: np.ndarray
    body: int | None = None
    name: str | None = None
    depth: float | None = None
    depth_note: str = ""
    p_cam: np.ndarray | None = None
    p_world: np.ndarray | None = None
    q_target: np.ndarray | None = None
    legs: tuple[str, ...] = ()
    waypoints: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    timings: dict = field(default_factory=dict)


def event_pixel(event: Mapping, width: int, height: int) -> np.ndarray:
    """The image pixel ``(u, v)`` under a browser click ``event`` (ipyevents' fields) on a ``width`` x ``height``
    image: :func:`css_to_pixel` of its position in the image element (``clientX - boundingRectLeft``, ...).

    Raises :class:`InputError` when the event lacks a field or holds one that is not a number.

    >>> event_pixel({"clientX": 330.0, "clientY": 300.0, "boundingRectLeft": 17.5, "boundingRectTop": 200.0,
    ...              "boundingRectWidth": 625.0, "boundingRectHeight": 351.5625}, 1280, 720)
    array([639.5, 204.3])
    """
    try:
        x = float(event["clientX"]) - float(event["boundingRectLeft"])
        y = float(event["clientY"]) - float(event["boundingRectTop"])
        w, h = float(event["boundingRectWidth"]), float(event["boundingRectHeight"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"the click event has no position in the image ({type(exc).__name__}: {exc})") from None
    return css_to_pixel(x, y, w, h, width, height)


def plan_fields(plan: ClickPlan) -> dict:
    """The fields a :class:`ClickResult` takes from ``plan`` (pixel, body name, depth, points, joints)."""
    return {"pixel": plan.pixel, "body": plan.name, "depth": plan.depth, "depth_note": plan.depth_note,
            "p_cam": plan.p_cam, "p_world": plan.p_world, "q_target": plan.q_target, "q_start": plan.q_start}


def plan_click(frame: Frame, u, v, q, params: RCMParams | None, world: ClickWorld, *,
               ik: Callable = kinematics.ik, depth_at: Callable | None = None) -> ClickPlan:
    """Plan a click on pixel ``(u, v)`` of ``frame`` for the robot at ``q``: a :class:`ClickPlan`.

    The pixel is read in ``frame`` (the frame on screen, which may have been rendered from another
    pose than ``q``): its body (``frame.seg``), metric depth, camera point and world point. Then
    ``q_target = ik(p_world, params, q_ref=q)``; its tip is checked against the point (an IK off by
    more than :data:`CLICK_TOLERANCE` is declined, as is one past the joint limits), the line from
    the remote centre to the point against the scene (``world.scene_hit``, up to
    :data:`LINE_MARGIN` before the point), and the legs of :func:`approach_legs` planned.

    A well-formed click the robot declines (outside the image, on the background or the robot, out
    of reach, a blocked line) gives ``ok=False`` and the reason in ``message``; malformed
    arguments raise :class:`~rcm_edu.errors.InputError` (a ``u`` or ``v`` that is not a finite
    real number, a bad ``q``). ``ik`` may be any function with :func:`rcm_edu.ik`'s signature:
    its :class:`~rcm_edu.errors.UnreachableError` or
    :class:`~rcm_edu.errors.JointLimitError` declines the click. ``depth_at(frame, u, v)`` (a
    :class:`CameraModel`'s) chooses the depth from a measured one and says how (``depth_note``); by
    default the click takes its pixel's metric depth.

    >>> from rcm_edu import CameraSpec, RCMSim
    >>> with RCMSim(camera=CameraSpec(160, 90)) as sim:
    ...     plan = plan_click(sim.render(), 10, 45, sim.q, sim.params, sim)
    >>> plan.ok, plan.name, plan.legs
    (True, 'table', ('retract', 're-aim', 'insert'))
    >>> abs(float(plan.p_world[2])) < 1e-5  # on the table top
    True
    """
    if not all(hasattr(frame, name) for name in ("seg", "depth", "surface", "camera", "T_world_cam")):
        raise InputTypeError(f"plan_click: frame must be a rendered Frame (rcm_edu.RCMSim.render), got "
                             f"{describe(frame)}")
    params = default(params, RCMParams, "params", "plan_click")
    q = params.check_q(q, name="q")
    if q.shape != (3,):
        raise InputError(f"plan_click takes one pose q of shape (3,), got shape {q.shape}")
    if not callable(ik):
        raise InputTypeError(f"plan_click: ik must be a function like rcm_edu.ik, got {describe(ik)}")
    pixel, outside = _read_pixel(u, v, frame)
    known = {"pixel": pixel, "q_start": q}
    if outside:
        return ClickPlan(False, outside, **known)
    timings: dict = {}
    iu, iv = (int(i) for i in np.rint(pixel))
    body = int(frame.seg[iv, iu])
    name = world.names.get(body, "the background")
    known.update(body=body, name=name, timings=timings)
    at = f"pixel ({pixel[0]:.1f}, {pixel[1]:.1f})"
    if body == world.robot_id:
        return ClickPlan(False, f"{at} is on the robot itself (its needle): click a target or the table", **known)
    t = time.perf_counter()
    # a measured depth may be missing on a body's pixel (a depth edge): depth_at looks around it
    if not (frame.surface[iv, iu] or (depth_at is not None and body >= 0)):
        return ClickPlan(False, f"pixel ({pixel[0]:g}, {pixel[1]:g}) sees no surface within {frame.camera.far:g} m: "
                                "nothing there to reach", **known)
    depth, depth_note = float(frame.depth[iv, iu]), ""
    if depth_at is not None:
        try:
            depth, depth_note = depth_at(frame, pixel[0], pixel[1])
        except NoSurfaceError as exc:
            return ClickPlan(False, f"{at} has no measured depth: {exc}", **known)
    p_cam = frame.camera.pixel_to_camera(pixel[0], pixel[1], depth)
    p_world = camera_to_world(p_cam, frame.T_world_cam)
    timings["pixel to world"] = time.perf_counter() - t
    known.update(depth=depth, depth_note=depth_note, p_cam=p_cam, p_world=p_world)
    t = time.perf_counter()
    try:
        q_target = params.check_q(ik(p_world, params, q_ref=q), name="ik's q_target")
    except (UnreachableError, JointLimitError) as exc:
        return ClickPlan(False, f"the {name} at {at} is out of reach: {exc}", **known)
    timings["ik"] = time.perf_counter() - t
    known["q_target"] = q_target
    if q_target.shape != (3,):
        raise InputError(f"plan_click: ik returned joints of shape {q_target.shape} for one point, not (3,)")
    miss = float(np.linalg.norm(tip_position(q_target, params) - p_world))
    if miss > CLICK_TOLERANCE:
        return ClickPlan(False, f"ik's joints for the {name} at {at} put the tip {1e3 * miss:.3f} mm from the "
                                f"clicked point (more than {1e3 * CLICK_TOLERANCE:.1f} mm): not planned", **known)
    t = time.perf_counter()
    blocked = _line_blocked(p_world, body, name, params, world)
    timings["line check"] = time.perf_counter() - t
    if blocked:
        return ClickPlan(False, blocked, **known)
    legs, waypoints = approach_legs(q, q_target, params)
    plan = " + ".join(legs) if legs else "nothing to do, already there"
    return ClickPlan(True, f"to the {name}: {plan}", legs=legs, waypoints=waypoints, **known)


def _read_pixel(u, v, frame: Frame) -> tuple[np.ndarray | None, str]:
    """The pixel as floats and, when it lies outside the image, why it is declined ("" inside).

    Raises :class:`InputError` for a ``u`` or ``v`` that is not a finite real number.
    """
    if not (is_real(u) and is_real(v)):
        raise InputTypeError(f"plan_click: a click needs two real numbers (u, v), got u = {describe(u)}, "
                             f"v = {describe(v)}")
    try:
        pixel = np.array([float(u), float(v)])
    except OverflowError:
        return None, f"pixel (u, v) = ({u}, {v}) is far outside the image: click on the picture"
    if not np.isfinite(pixel).all():
        raise InputError(f"plan_click: the pixel u = {u!r}, v = {v!r} is not finite: click on the picture")
    if not frame.camera.contains(*pixel):
        return pixel, (f"pixel ({pixel[0]:g}, {pixel[1]:g}) is outside the {frame.camera.width}x"
                       f"{frame.camera.height} image: click on the picture")
    return pixel, ""


def _line_blocked(p_world: np.ndarray, body: int, name: str, params: RCMParams, world: ClickWorld) -> str:
    """Why the insertion line (remote centre -> ``p_world``) is blocked by an object, or "" when it is free."""
    centre = params.remote_centre
    line = p_world - centre
    length = float(np.linalg.norm(line))
    if length <= LINE_MARGIN:
        return ""
    hit = world.scene_hit(centre, p_world - LINE_MARGIN * line / length)
    if hit is None:
        return ""
    other, point = hit
    before = 1e3 * float(np.linalg.norm(p_world - point))
    what = (f"enters the {name} itself {before:.1f} mm before the clicked point (a face turned away from "
            "the remote centre)" if other == body else
            f"passes through the {world.names.get(other, 'an object')} {before:.1f} mm before the clicked point")
    return f"the needle's line from the remote centre to the {name} {what}: not reachable without a collision"


# --------------------------------------------------------------------------------------------
# Running a plan.


@dataclass(frozen=True, eq=False)
class ClickResult:
    """What one click (or a move home) did. ``message`` is the text the status panel shows.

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
    depth_note : str
        How that depth was chosen (a :class:`CameraModel`'s robust depth), "" for the pixel's own.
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
    true_point : ndarray (3,) or None
        With a :class:`CameraModel`: the world point truly under the clicked pixel (the truth's frame), m.
    true_error : float or None
        ``|tip - true_point|``, m: the honest error of the click, camera model and depth included.
    moves : tuple of rcm_edu.control.MoveResult
        The legs run (retract, re-aim, insert; a leg with nothing to do is skipped).
    timings : dict
        Wall times (s) of the steps: those of :class:`ClickPlan`, ``"to first command"`` (from the
        click until the first physics command), ``"motion"``, ``"final view"`` (the last render and
        display) and ``"simulated"`` (the motion's simulated time).
    """

    ok: bool
    message: str
    pixel: np.ndarray | None = None
    body: str | None = None
    depth: float | None = None
    depth_note: str = ""
    p_cam: np.ndarray | None = None
    p_world: np.ndarray | None = None
    q_target: np.ndarray | None = None
    q_start: np.ndarray | None = None
    q: np.ndarray | None = None
    tip: np.ndarray | None = None
    error: float | None = None
    true_point: np.ndarray | None = None
    true_error: float | None = None
    moves: tuple = ()
    timings: dict = field(default_factory=dict)


def _no_update(*args) -> None:
    """The default of :class:`ClickSession`'s callbacks: nothing to show."""


class ClickSession:
    """A sim, the frame clicks are read from and the results so far: plans clicks and runs them, headless.

    Parameters
    ----------
    sim : RCMSim
        The world; its robot's contacts with the scene should be off
        (:meth:`~rcm_edu.RCMSim.set_robot_collisions`): the approach keeps the needle out of objects.
    ik : callable
        The inverse kinematics of :func:`plan_click` (default :func:`rcm_edu.ik`).
    camera_model : CameraModel or None
        Read clicks through this model instead of the simulator's truth (None, the default: the
        sim's own frames, exact). Each frame set as :attr:`frame` is then replaced by the model's
        frame at the same pose, the click's depth is the model's ``depth_at`` and each result says
        how far the tip is from the point truly under the click (``true_error``).
    speed : float
        Playback speed, simulated seconds per wall second (``math.inf``: as fast as possible).
    on_start, on_chunk, on_finish, on_idle, on_result : callable, optional
        What a UI shows: ``on_start(plan)`` when a motion is submitted (``plan`` None for a move
        home), ``on_chunk(clock)`` between two physics chunks (``clock()``: the runner's wall clock, s),
        ``on_finish()`` when a motion has ended, before its result is made (a UI shows its final view
        there: the result's ``"final view"`` timing), ``on_idle()`` once a motion has stopped,
        however it stopped, and ``on_result(result)`` when a result is recorded.

    Attributes
    ----------
    frame : Frame or None
        The frame clicks are read from (the caller sets it: a render, or one from another pose;
        with a ``camera_model``, the model's frame at that frame's pose ``q`` takes its place).
    truth_frame : Frame or None
        With a ``camera_model``: the truth's frame beside :attr:`frame` (None without one).
    results : collections.deque of ClickResult
        The last :data:`RESULTS_KEPT` results, refused ones included, oldest first.
    clicks : int
        How many results so far.
    state : str
        "idle" or what the motion does ("moving to the red box", "moving home").
    task : asyncio.Task or None
        The motion running on an event loop.

    >>> import math
    >>> from rcm_edu import CameraSpec, RCMSim
    >>> with RCMSim(camera=CameraSpec(160, 90)) as sim:
    ...     sim.set_robot_collisions(False)
    ...     session = ClickSession(sim, speed=math.inf)
    ...     session.frame = sim.render()
    ...     result = session.click(10, 45)
    >>> result.ok, result.body, len(result.moves)
    (True, 'table', 3)
    """

    def __init__(self, sim: RCMSim, *, ik: Callable = kinematics.ik, camera_model: CameraModel | None = None,
                 speed: float = 1.0, on_start: Callable = _no_update, on_chunk: Callable = _no_update,
                 on_finish: Callable = _no_update, on_idle: Callable = _no_update, on_result: Callable = _no_update):
        if not callable(ik):
            raise InputTypeError(f"ClickSession: ik must be a function like rcm_edu.ik, got {describe(ik)}")
        self.sim, self.ik, self.speed = sim, ik, check_speed(speed, "ClickSession")
        self.camera_model = check_camera_model(camera_model, "ClickSession")
        self.on_start, self.on_chunk, self.on_finish = on_start, on_chunk, on_finish
        self.on_idle, self.on_result = on_idle, on_result
        self._frame: Frame | None = None
        self.truth_frame: Frame | None = None
        self.results: collections.deque[ClickResult] = collections.deque(maxlen=RESULTS_KEPT)
        self.clicks = 0
        self.state = "idle"
        self.task: asyncio.Task | None = None
        self._steps = None  # the generator a task drives
        self._busy = False

    @property
    def busy(self) -> bool:
        """Whether a motion runs (a click now is refused)."""
        return self._busy

    @property
    def frame(self) -> Frame | None:
        """The frame clicks are read from (see the class docstring)."""
        return self._frame

    @frame.setter
    def frame(self, frame: Frame | None) -> None:
        if frame is None or self.camera_model is None:
            self._frame, self.truth_frame = frame, None
        else:
            self._frame, self.truth_frame = self.camera_model.frames_at(self.sim, frame.q)

    def plan(self, u, v) -> ClickPlan:
        """:func:`plan_click` of pixel ``(u, v)`` of :attr:`frame` from the robot's pose now."""
        depth_at = None if self.camera_model is None else self.camera_model.depth_at
        return plan_click(self.frame, u, v, self.sim.q, self.sim.params, self.sim, ik=self.ik, depth_at=depth_at)

    def click(self, u, v, *, wait: bool = True, start: float | None = None):
        """Plan pixel ``(u, v)`` of :attr:`frame` and run the plan (:meth:`submit`).

        Returns the recorded :class:`ClickResult`: at once when the click is refused (busy, or
        declined by :func:`plan_click`), at the motion's end when ``wait`` or no event loop runs;
        otherwise the asyncio task of the motion. ``start`` is the click's time
        (``time.perf_counter()``, default now) for the ``"to first command"`` timing.
        Raises :class:`~rcm_edu.errors.InputError` for a ``u`` or ``v`` that is not a finite real number.
        """
        start = time.perf_counter() if start is None else start
        if self._busy:  # before planning: the motion in progress is not disturbed
            return self.record(self.refused(BUSY_MESSAGE))
        plan = self.plan(u, v)
        if not plan.ok:
            return self.record(_run_to_end(self.click_steps(plan)))
        return self.submit(self.click_steps(plan, start), f"moving to the {plan.name}", plan, wait=wait)

    def home(self, *, wait: bool = True):
        """Move to ``params.home`` (retract, re-aim, insert): :meth:`submit` of :meth:`home_steps`."""
        return self.submit(self.home_steps(), "moving home", wait=wait)

    def new_scene(self, seed: int) -> RCMSim:
        """Replace :attr:`sim` by a new one with the scene of ``seed``, the same robot, camera and pose, its
        robot's contacts off; returns the old sim (still open: its owner closes it)."""
        from .sim import RCMSim  # pybullet: only for a session that makes a world

        old = self.sim
        self.sim = RCMSim(old.params, old.camera, seed=seed)
        self.sim.set_robot_collisions(False)
        self.sim.reset(old.q)
        return old

    def refused(self, message: str, **known) -> ClickResult:
        """A click refused before anything moved: ``ok=False``, the robot's pose and tip now."""
        known.setdefault("q_start", self.sim.q)
        return ClickResult(False, message, q=self.sim.q, tip=self.sim.tip_position(), **known)

    def click_steps(self, plan: ClickPlan, start: float | None = None):
        """A generator running ``plan``: it yields the simulated time (s) between physics chunks and returns
        the :class:`ClickResult` (a refusal at once, without yielding, when ``plan.ok`` is False).

        ``start`` is the click's time (``time.perf_counter()``) for the ``"to first command"`` timing.
        """
        known = plan_fields(plan)
        timings = dict(plan.timings)
        if not plan.ok:
            return self.refused(plan.message, timings=timings, **known)
        if np.abs(self.sim.q - plan.q_start).max() >= STILL:
            return self.refused("the robot has moved since the click was planned: click again", timings=timings,
                                **known)
        label = f"the {plan.name}"
        moves = yield from self._legs(plan.legs, plan.waypoints, timings, start)
        tip = self.sim.tip_position()
        error = float(np.linalg.norm(tip - plan.p_world))
        ok = error <= CLICK_TOLERANCE
        run = " + ".join(f"{leg} {m.response.t[-1]:.2f} s" for leg, m in zip(plan.legs, moves, strict=True))
        motion = f"{run} simulated" if moves else "already there, no motion"
        message = (f"reached {label}: the tip is {1e3 * error:.3f} mm from the clicked point ({motion})" if ok else
                   f"missed {label}: the tip stopped {1e3 * error:.3f} mm from the clicked point "
                   f"(more than {1e3 * CLICK_TOLERANCE:.1f} mm; {motion})")
        true_point, true_error = truth_under(self.truth_frame, plan.pixel, tip)
        if self.camera_model is not None:
            truly = ("the truth sees no surface under the click" if true_point is None else
                     f"{1e3 * true_error:.2f} mm from the point truly under the click")
            message += f"; {truly} (through the {self.camera_model.label}; depth: {plan.depth_note})"
        return ClickResult(ok, message, q=self.sim.q, tip=tip, error=error, true_point=true_point,
                           true_error=true_error, moves=moves, timings=timings, **known)

    def home_steps(self):
        """A generator moving the robot to ``params.home`` (retract, re-aim, insert), like :meth:`click_steps`."""
        sim = self.sim
        q_start, home = sim.q, np.array(sim.params.home)
        legs, waypoints = approach_legs(q_start, home, sim.params)
        timings: dict = {}
        moves = yield from self._legs(legs, waypoints, timings, None)
        tip = sim.tip_position()
        error = float(np.linalg.norm(tip - tip_position(home, sim.params)))
        return ClickResult(error <= CLICK_TOLERANCE, f"home: the tip is {1e3 * error:.3f} mm from the home pose's tip",
                           q_target=home, q_start=q_start, q=sim.q, tip=tip, error=error, moves=moves,
                           timings=timings)

    def _legs(self, legs, waypoints, timings: dict, start: float | None):
        """Run the legs' joint waypoints directly (:meth:`RCMSim.move_joints_steps`); their MoveResults."""
        t_motion = time.perf_counter()
        moves: tuple = ()
        if len(legs):
            holds = [FINAL_HOLD if leg == "insert" else LEG_HOLD for leg in legs]
            steps = self.sim.move_joints_steps(waypoints, hold=holds, chunk=CHUNK_STEPS)
            try:
                done, value = _advance(steps)
                while not done:
                    if start is not None and "to first command" not in timings:
                        timings["to first command"] = time.perf_counter() - start
                    yield value
                    done, value = _advance(steps)
            finally:
                steps.close()  # closed early (a stop): the motion ends here and the joints hold where they are
            moves = value
        timings["motion"] = time.perf_counter() - t_motion
        timings["simulated"] = float(sum(m.response.t[-1] for m in moves))
        return moves

    # -- running generators -------------------------------------------------------------------

    def submit(self, steps, doing: str = "moving", plan: ClickPlan | None = None, wait: bool = False):
        """Run ``steps`` (:meth:`click_steps`, :meth:`home_steps`; ``doing`` says what it does, for
        :attr:`state`): as an asyncio task on the running loop (returns the task), or to the end when
        ``wait`` or no loop runs (returns the result). ``on_start(plan)`` runs first.

        While a motion runs, ``steps`` is refused at once (a :class:`ClickResult`, ``ok=False``).
        """
        if self._busy:
            steps.close()
            return self.record(self.refused(BUSY_MESSAGE))
        try:
            loop = None if wait else asyncio.get_running_loop()
        except RuntimeError:
            loop = None
        self._busy, self.state = True, doing  # before a task starts: a second click in the same tick is refused
        self.on_start(plan)
        if loop is None:
            return self._run(steps)
        self._steps = steps
        self.task = loop.create_task(self._run_async(steps, loop))
        return self.task

    def _run(self, steps) -> ClickResult:
        """Run ``steps`` to its end here, paced to :attr:`speed` with ``time.sleep``; records the result."""
        wall0 = time.perf_counter()
        try:
            while True:
                done, value = _advance(steps)
                if done:
                    return self._end(value)
                self.on_chunk(time.perf_counter)
                delay = value / self.speed - (time.perf_counter() - wall0)
                if delay > 0:
                    time.sleep(delay)
        except Exception as exc:  # never a traceback in the page: the result says what broke
            return self._end(self._crashed(exc), finished=False)
        finally:
            self._idle()  # whatever escaped, the session is not left busy

    async def _run_async(self, steps, loop) -> ClickResult:
        """Run ``steps`` on ``loop``, paced to :attr:`speed` on the loop's clock, yielding between chunks."""
        wall0 = loop.time()
        try:
            while True:
                done, value = _advance(steps)
                if done:
                    return self._end(value)
                self.on_chunk(loop.time)
                await asyncio.sleep(max(value / self.speed - (loop.time() - wall0), 0.0))
        except asyncio.CancelledError:
            steps.close()
            if not self.sim.closed:  # closed: stop() has already ended the motion
                self._end(self._crashed(RuntimeError("the motion was cancelled")), finished=False)
            raise
        except Exception as exc:
            return self._end(self._crashed(exc), finished=False)
        finally:
            self._idle()

    def record(self, result: ClickResult) -> ClickResult:
        """Keep ``result`` in :attr:`results`, count it and pass it to ``on_result``."""
        self.results.append(result)
        self.clicks += 1
        self.on_result(result)
        return result

    def stop(self) -> None:
        """Stop a motion in progress at once (its generator closed, the session idle) and cancel its task."""
        if self.task is not None and not self.task.done():
            if self._steps is not None:
                self._steps.close()
            self._idle()
            self.task.cancel()
        self.task = self._steps = None

    def _idle(self) -> None:
        if self._busy:
            self._busy, self.state = False, "idle"
            self.on_idle()

    def _end(self, result: ClickResult, finished: bool = True) -> ClickResult:
        """Record the motion's ``result``: after ``on_finish`` (timed) when the motion ran to its end."""
        if finished:
            t = time.perf_counter()
            self.on_finish()
            result = replace(result, timings={**result.timings, "final view": time.perf_counter() - t})
        self._idle()
        return self.record(result)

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


def truth_under(truth_frame: Frame | None, pixel, tip) -> tuple[np.ndarray | None, float | None]:
    """The world point ``truth_frame`` sees at ``pixel`` and its distance to ``tip`` (m); Nones without a truth or
    a surface there."""
    if truth_frame is None:
        return None, None
    try:
        point = truth_frame.pixel_to_world(*pixel)
    except NoSurfaceError:
        return None, None
    return point, float(np.linalg.norm(tip - point))


def check_camera_model(model, where: str):
    """``model`` when it is a :class:`CameraModel` (``frames_at``, ``depth_at``) or None; else InputTypeError."""
    if model is not None and not all(callable(getattr(model, name, None)) for name in ("frames_at", "depth_at")):
        raise InputTypeError(f"{where}: camera_model must be a CameraModel (frames_at, depth_at), such as "
                             f"rcm_edu.calibration.CalibratedCamera, or None, got {describe(model)}")
    return model


def _advance(steps) -> tuple[bool, object]:
    """Run the generator ``steps`` to its next yield: ``(False, what it yielded)``, or ``(True, what it
    returned)`` once it has ended."""
    try:
        return False, next(steps)
    except StopIteration as stop:
        return True, stop.value


def _run_to_end(steps):
    """The return value of a generator that does not yield (a refused click)."""
    try:
        next(steps)
    except StopIteration as stop:
        return stop.value
    raise RuntimeError("a refused click's generator moved the robot")


def check_speed(speed, where: str) -> float:
    """A playback speed: a real number > 0, simulated s per wall s (``math.inf``: as fast as possible)."""
    if not is_real(speed):
        raise InputTypeError(f"{where}: speed must be a real number (math.inf: fastest), got {describe(speed)}")
    speed = float(speed)
    if not speed > 0:  # also NaN
        raise InputError(f"speed must be > 0 simulated s per wall s (math.inf: fastest), got {speed!r}")
    return speed

