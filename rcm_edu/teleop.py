"""Teleoperation: drive the needle tip with a gamepad or the keyboard, by resolved-rate control.

The seed's Xbox-joystick option, for a notebook: the gamepad is on the student's side, in the
browser, read by an ``ipywidgets.Controller`` (the browser's Gamepad API, "standard" mapping);
the kernel turns stick deflections into a tip velocity and the tip velocity into joint rates
through the Jacobian of ``notebooks/02_ik.ipynb``. Introduced in ``notebooks/04b_teleop.ipynb``.

Resolved rate
-------------
``qd = J(q)^-1 v`` moves the tip with the world-frame velocity ``v`` (m/s). The joints are
``q = (theta1, theta2, d)`` of the RRP chain, so whatever ``qd`` is, the needle still passes
through the remote centre: the invariant holds by construction, not by control. ``J``'s columns
are orthogonal (spherical coordinates about the remote centre), its singular values are
``d cos(theta2)`` (m/rad), ``d`` (m/rad) and 1 (m/m), so the smallest one, ``d cos(theta2)``,
vanishes at the vertical needle (``theta2 = -90 deg``, the lower limit). There the inverse is
replaced by damped least squares, ``qd = J^T (J J^T + lambda^2 I)^-1 v``, with the damping
schedule of :func:`damping` (zero where ``sigma_min >= DAMPING_THRESHOLD``, so the tip moves
exactly as commanded away from the singular pose).

Mapping: the camera's view (eye-in-hand)
----------------------------------------
Stick values become ``u = (right, down, in)`` in [-1, 1]^3 (:func:`gamepad_input`) and the tip
velocity is ``v = speed * R_world_cam @ u`` (:func:`camera_velocity`), with ``R_world_cam`` the
rotation of ``rcm_edu.camera_pose(q)``: camera x is the image's right, camera y its down (both
perpendicular to the needle), camera z the needle. So, Gamepad "standard" mapping:

- left stick (axes 0, 1): the tip moves in the image plane; right moves it toward what the
  image shows on its right, up (axis 1 = -1) toward the image's top;
- right trigger (button 7, 0..1) inserts (along the needle), left trigger (button 6) retracts;
  the right stick's vertical (axis 3) does the same, up = insert;
- button 0 (A): home; button 3 (Y): switch between tip (Cartesian) and joint jogging.

Joint jogging uses the same ``u``: ``qd = (-u_right w1, -u_down w2, u_in w3)`` with
``w = JOINT_SPEEDS``, signs chosen so a stick direction moves the tip the same way in both modes
at the home pose (image right is -theta1, image up is +theta2).

Keyboard fallback (:class:`Teleop`'s key pad, via ipyevents; hover it): arrow keys = left stick,
W / S (or PageUp / PageDown) = insert / retract, H = home, M = mode. The on-screen buttons jog
for :data:`NUDGE_TIME` of simulated time each click, and clicks add up. All three go through the
same velocity command.

The loop
--------
A held stick sends no new widget messages, so a task on the kernel's asyncio event loop (not a
thread racing PyBullet) advances the motion every :data:`TICK` s while any input is deflected,
one :meth:`Teleop.step` of ``TICK`` s of simulated time each; when everything is released or
the gamepad disconnects it runs one last segment at zero velocity (the robot stops where the
reference is, no jump) and ends. A step that took longer (a render) is followed by steps back to
back until the simulated time has caught up with the wall clock (:data:`CATCH_UP_LIMIT`), so a held
input moves the tip about as far as its hold time says; a button click jogs its
:data:`NUDGE_TIME` of simulated time whatever the wall time.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import ipywidgets as widgets
import numpy as np

from . import control
from .errors import ClosedError, InputError, InputTypeError
from .kinematics import axis_distance_to_remote_centre, camera_pose, jacobian, tip_position
from .params import CameraSpec, RCMParams
from .pictures import jpeg
from .sim import CONTROL_TIME_STEP, RCMSim
from .validation import as_poses, as_vector, as_vectors, check_finite, describe, instance, is_real, real

#: Radial dead zone of a stick: deflections below this (of full scale) count as released.
DEAD_ZONE = 0.15
#: Dead zone of a trigger (0..1) and of the right stick's vertical axis.
TRIGGER_DEAD_ZONE = 0.05
#: The tip's speed limit, m/s: no command moves it faster.
SPEED_LIMIT = 0.05
#: Share of :data:`SPEED_LIMIT` kept free for the servo: after a change of direction it catches up
#: with the reference (a few microns of lag), so commands stop at ``(1 - SERVO_MARGIN) * SPEED_LIMIT``
#: and the measured tip stays within the limit.
SERVO_MARGIN = 0.01
#: The tip speed at full deflection unless the student sets another, m/s.
DEFAULT_SPEED = 0.02
#: Joint rates at full deflection in joint jogging (rad/s, rad/s, m/s).
JOINT_SPEEDS = (0.25, 0.25, 0.02)
#: Largest joint rates any command may ask for (rad/s, rad/s, m/s): a command beyond them is
#: scaled down as a whole, so its direction is kept. Near the vertical needle theta1 would
#: otherwise spin (``theta1' = v / (d cos theta2)``).
JOINT_RATE_LIMITS = (1.0, 1.0, SPEED_LIMIT)
#: Below this smallest singular value of J (m/rad) damped least squares takes over.
DAMPING_THRESHOLD = 0.02
#: The damping ``lambda`` at the singular pose itself (m/rad).
MAX_DAMPING = 0.02
#: Simulated (and, live, wall-clock) time per step of the jogging loop, s.
TICK = 0.05
#: How long one click of an on-screen button jogs, s of simulated time.
NUDGE_TIME = 0.25
#: At most this much button jogging waits its turn, s of simulated time (8 clicks); a click beyond it is ignored.
NUDGE_QUEUE_LIMIT = 2.0
#: A key with no keydown (auto-repeat) for this long (s, wall clock) counts as released.
KEY_TIMEOUT = 1.0
#: When a step took long (a render on a busy machine), the live loop runs its next steps back to back until
#: the simulated time has caught up with the wall clock; it stays at most this far behind (s): a longer
#: stall of the kernel is not made up for.
CATCH_UP_LIMIT = 0.5
#: The tip is kept this high above the table top (z = 0), m.
TABLE_CLEARANCE = 0.005
#: The tip stops this far before a target's surface (the scene's boxes and spheres), m: rayTest is
#: approximate to about a millimetre on small shapes (``notebooks/03_camera.ipynb``).
SCENE_CLEARANCE = 0.001
#: When the measured pose and the integrated reference differ by more than this (rad or m),
#: the reference restarts from the measured pose (something else moved the robot, or it touches).
RESYNC_TOLERANCE = 1e-3
#: Keyboard keys (``KeyboardEvent.key``) and the input ``u = (right, down, in)`` each gives.
KEYMAP = {
    "ArrowRight": (1.0, 0.0, 0.0), "ArrowLeft": (-1.0, 0.0, 0.0),
    "ArrowDown": (0.0, 1.0, 0.0), "ArrowUp": (0.0, -1.0, 0.0),
    "w": (0.0, 0.0, 1.0), "W": (0.0, 0.0, 1.0), "PageUp": (0.0, 0.0, 1.0),
    "s": (0.0, 0.0, -1.0), "S": (0.0, 0.0, -1.0), "PageDown": (0.0, 0.0, -1.0),
}
#: The camera the live preview renders (small, so it keeps up with the loop).
PREVIEW = CameraSpec(320, 180)

_JOINT_LABELS = ("theta1", "theta2", "d")


# --------------------------------------------------------------------------------------------
# Input: gamepad values to a normalised command u = (right, down, in)
# --------------------------------------------------------------------------------------------


def clean_axis(value, low: float = -1.0, high: float = 1.0) -> float:
    """A gamepad value as a float in ``[low, high]``: NaN and non-numbers become 0, the rest is clipped.

    >>> clean_axis(float("nan")), clean_axis(3.0), clean_axis(-0.25)
    (0.0, 1.0, -0.25)
    """
    try:
        x = float(value)
    except (TypeError, ValueError):
        return 0.0
    if math.isnan(x):
        return 0.0
    return min(max(x, low), high)


def radial_dead_zone(x: float, y: float, dead_zone: float = DEAD_ZONE) -> tuple[float, float]:
    """A stick's ``(x, y)`` with a radial dead zone, rescaled so the output grows from 0 at its edge.

    Deflections with ``r = |(x, y)| <= dead_zone`` give (0, 0); beyond, the direction is kept and
    the length becomes ``(min(r, 1) - dead_zone) / (1 - dead_zone)``, so full deflection is 1.

    >>> radial_dead_zone(0.1, 0.1)
    (0.0, 0.0)
    >>> [round(c, 4) for c in radial_dead_zone(0.6, 0.0, 0.2)]
    [0.5, 0.0]
    """
    r = math.hypot(x, y)
    if r <= dead_zone:
        return 0.0, 0.0
    scale = (min(r, 1.0) - dead_zone) / (1.0 - dead_zone) / r
    return x * scale, y * scale


def _scalar_dead_zone(x: float, dead_zone: float) -> float:
    if abs(x) <= dead_zone:
        return 0.0
    return math.copysign((min(abs(x), 1.0) - dead_zone) / (1.0 - dead_zone), x)


def gamepad_input(axes: Sequence[float], buttons: Sequence[float], dead_zone: float = DEAD_ZONE) -> np.ndarray:
    """The normalised command ``u = (right, down, in)`` from Gamepad "standard" values, each in [-1, 1].

    ``axes``: 0/1 the left stick (x right, y down), 2/3 the right stick; ``buttons``: the button
    values, 6/7 the left/right triggers (0..1). NaN or out-of-range values are cleaned by
    :func:`clean_axis`; missing entries count as 0. ``in`` is the right trigger minus the left
    one, plus the right stick pushed up; the result has ``|u| <= 1``.

    >>> gamepad_input([0.0, -1.0, 0.0, 0.0], [0.0] * 8)   # left stick up: toward the image's top
    array([ 0., -1.,  0.])
    >>> gamepad_input([0.0, 0.0], [0.0] * 7 + [1.0])     # right trigger: insert
    array([0., 0., 1.])
    >>> gamepad_input([0.1, float("nan")], [])
    array([0., 0., 0.])
    """
    a = [clean_axis(v) for v in axes] + [0.0] * 4
    b = [clean_axis(v, 0.0, 1.0) for v in buttons] + [0.0] * 8
    x, y = radial_dead_zone(a[0], a[1], dead_zone)
    inward = (_scalar_dead_zone(b[7], TRIGGER_DEAD_ZONE) - _scalar_dead_zone(b[6], TRIGGER_DEAD_ZONE)
              - _scalar_dead_zone(a[3], dead_zone))
    return limit_norm(np.array([x, y, min(max(inward, -1.0), 1.0)]))


def limit_norm(u, bound: float = 1.0) -> np.ndarray:
    """``u`` scaled down (direction kept) so that ``|u| <= bound``.

    >>> limit_norm([3.0, 4.0, 0.0])
    array([0.6, 0.8, 0. ])
    """
    u = np.asarray(u, dtype=float)
    n = float(np.linalg.norm(u))
    return u * (bound / n) if n > bound else u


# --------------------------------------------------------------------------------------------
# Resolved rate: u -> v (world) -> qd
# --------------------------------------------------------------------------------------------


def camera_velocity(u, T_world_cam, speed: float) -> np.ndarray:
    """The tip velocity (world frame, m/s) for the command ``u = (right, down, in)``: ``speed * R @ u``.

    ``R`` is the rotation of ``T_world_cam`` (``rcm_edu.camera_pose(q)``): camera x points to the
    image's right, y to its bottom, z along the needle. ``|u|`` is limited to 1, so the tip moves
    at most at ``speed``.

    >>> from rcm_edu import RCMParams, camera_pose
    >>> camera_velocity([1, 0, 0], camera_pose(RCMParams().home), 0.02).round(4)  # right: +y in the world
    array([0.  , 0.02, 0.  ])
    """
    where = "camera_velocity"
    T = as_poses(T_world_cam, "T_world_cam", where)
    if T.shape != (4, 4):
        raise InputError(f"{where}: T_world_cam must be one pose of shape (4, 4), got shape {T.shape}")
    speed = real(speed, "speed", where, low=0.0, unit="m/s")
    return speed * (T[:3, :3] @ limit_norm(as_vector(u, "u", where=where)))


def damping(sigma_min: float, threshold: float = DAMPING_THRESHOLD, max_damping: float = MAX_DAMPING) -> float:
    """The damping ``lambda`` (m/rad) of damped least squares for the smallest singular value ``sigma_min``.

    The schedule (Nakamura and Hanafusa; Maciejewski and Klein): ``lambda^2 = (1 - (sigma_min /
    threshold)^2) max_damping^2`` below the threshold, 0 above it. Continuous, ``max_damping`` at the
    singular pose, and zero wherever the plain inverse is well conditioned. ``threshold = math.inf``
    damps every pose with ``max_damping``.

    >>> damping(0.1), damping(0.0), round(damping(0.01), 5)
    (0.0, 0.02, 0.01732)
    """
    sigma_min = real(sigma_min, "sigma_min", "damping", low=0.0, unit="m/rad")
    if not (is_real(threshold) and threshold == math.inf):  # inf: always damped, with max_damping at any pose
        threshold = real(threshold, "threshold", "damping", low=0.0, low_open=True, unit="m/rad")
    max_damping = real(max_damping, "max_damping", "damping", low=0.0, unit="m/rad")
    if sigma_min >= threshold:
        return 0.0
    return max_damping * math.sqrt(1.0 - (sigma_min / threshold) ** 2)


def damped_rate(J, v, threshold: float = DAMPING_THRESHOLD, max_damping: float = MAX_DAMPING) -> np.ndarray:
    """Joint rates ``qd = J^T (J J^T + lambda^2 I)^-1 v`` for the tip velocity ``v`` (m/s, world).

    ``lambda`` comes from :func:`damping` of J's smallest singular value; with ``lambda = 0`` this
    is ``J^-1 v``. Near the singular pose it trades accuracy (``J qd`` is shorter than ``v`` along
    the lost direction) for bounded joint rates, at most ``|v| / (2 lambda)``.

    >>> from rcm_edu import jacobian
    >>> J = jacobian([0.0, -np.pi / 3, 0.2])
    >>> bool(np.allclose(J @ damped_rate(J, [0.01, 0.0, 0.0]), [0.01, 0.0, 0.0]))
    True
    >>> damped_rate(jacobian([0.0, -np.pi / 2, 0.2]), [0.0, 0.01, 0.0]).round(4)  # vertical needle
    array([-0.,  0.,  0.])
    """
    J = check_finite(J, "J", "damped_rate")
    if J.shape != (3, 3):
        raise InputError(f"damped_rate: J must have shape (3, 3), got shape {J.shape}")
    v = as_vector(v, "v", where="damped_rate")
    return _damped_solve(J, v, damping(float(np.linalg.svd(J, compute_uv=False)[-1]), threshold, max_damping))


def _damped_solve(J: np.ndarray, v: np.ndarray, lam: float) -> np.ndarray:
    """``J^T (J J^T + lam^2 I)^-1 v`` for a damping ``lam`` already chosen."""
    return J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(3), v)


# --------------------------------------------------------------------------------------------
# Physics: one segment of constant joint rate, under the sim's controller
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RateSegment:
    """The reference ``q(t) = q0 + qd t`` for ``0 <= t <= duration`` (held at the end), a trajectory for
    :meth:`rcm_edu.RCMSim.run`: ``(q, qd, qdd)`` of shape ``t.shape + (3,)``."""

    q0: np.ndarray
    qd: np.ndarray
    duration: float

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        inside = ((t >= 0) & (t < self.duration))[..., None]
        tc = np.clip(t, 0.0, self.duration)[..., None]
        return self.q0 + tc * self.qd, np.where(inside, self.qd, 0.0), np.zeros(t.shape + (3,))


@dataclass(frozen=True, eq=False)
class _Slice:
    """``trajectory`` from ``start`` for ``duration`` s, as a trajectory of its own (time from 0)."""

    trajectory: control.Trajectory
    start: float
    duration: float

    def __call__(self, t):
        return self.trajectory(np.asarray(t, dtype=float) + self.start)


@dataclass(frozen=True)
class JogStep:
    """What one resolved-rate step commanded and what limited it.

    Attributes
    ----------
    q_ref : ndarray (3,)
        The integrated reference at the end of the step (rad, rad, m).
    qd : ndarray (3,)
        The joint rates commanded (rad/s, rad/s, m/s), after every limit.
    damping : float
        ``lambda`` of damped least squares (m/rad); 0 for a joint-space command.
    limited : tuple of str
        The joints a joint limit stopped (``"theta2 at its lower limit"``...), the table, a target
        (``"the red box (1 mm clearance)"``), the speed limit.
    """

    q_ref: np.ndarray
    qd: np.ndarray
    damping: float
    limited: tuple[str, ...]


class Teleop:
    """Jog the robot of ``sim`` with a gamepad, the keyboard or on-screen buttons (resolved-rate control).

    Parameters
    ----------
    sim : rcm_edu.RCMSim
        The simulated robot; every motion runs under its physics and controller, in simulated time.
    viewer : rcm_edu.Viewer, optional
        A meshcat view that follows the motion (shown in :attr:`widget`).
    servo : rcm_edu.control controller, optional
        Tracks the integrated joint reference (:attr:`servo`); default PyBullet's position servo at the actuator
        limits (:class:`rcm_edu.control.BuiltinPosition`): it follows a ramp to within microns.
        ``sim.default_controller()`` (computed torque) also works, with lag and speed transients
        of a few percent when the command changes, since its integral restarts every segment.
    speed : float
        Tip speed at full deflection, m/s, at most :data:`SPEED_LIMIT`.
    tick : float
        Time per loop step, s (simulated; the live loop also waits about this long).
    preview : CameraSpec or None
        The eye-in-hand image shown in :attr:`widget` (None: no image, e.g. when an app shows its own).
    blocked : callable, optional
        Asked before every loop step; a non-empty string (the reason) means another motion owns the
        robot: the step moves nothing, drops the held inputs' motion and says why (see :func:`attach`).

    Attributes
    ----------
    controller : ipywidgets.Controller
        The gamepad read (index 0); displayed in :attr:`panel`, where the browser polls it.
    mode : str
        ``"tip"`` (Cartesian, the camera's view) or ``"joints"``.
    note : str
        The last limit note ("theta2 stopped at its lower limit -90.0 deg"), "" when nothing limits.
    last : JogStep or None
        The last step commanded.

    >>> from rcm_edu import RCMSim
    >>> with RCMSim() as sim:
    ...     teleop = Teleop(sim, preview=None)
    ...     q = teleop.command([0.0, 0.0, -0.01], 0.1)   # 1 mm straight down, world frame
    ...     round(1e3 * float(sim.tip_position()[2] - tip_position(sim.params.home)[2]), 2)
    -1.0
    """

    def __init__(self, sim, viewer=None, *, servo=None, speed: float = DEFAULT_SPEED, tick: float = TICK,
                 preview: CameraSpec | None = PREVIEW, blocked: Callable[[], str | None] | None = None):
        where = "Teleop"
        self._sim = instance(sim, RCMSim, "sim", where)
        self._closed = False
        self._follow: Callable[[], object] | None = None
        if blocked is not None and not callable(blocked):
            raise InputTypeError(f"{where}: blocked must be a callable or None, got {type(blocked).__name__}")
        self.blocked = blocked
        self.params: RCMParams = sim.params
        if viewer is not None and not callable(getattr(viewer, "show", None)):
            raise InputTypeError(f"{where}: viewer must be a rcm_edu.Viewer or None, got {type(viewer).__name__}")
        self.viewer = viewer
        if servo is not None and getattr(servo, "mode", None) not in ("torque", "position"):
            raise InputTypeError(f"{where}: servo must be a rcm_edu.control controller, got {type(servo).__name__}")
        self.servo = servo or control.BuiltinPosition()
        self.speed = real(speed, "speed", where, low=0.0, high=SPEED_LIMIT, low_open=True, unit="m/s")
        self.tick = real(tick, "tick", where, low=1e-3, high=0.5, unit="s")
        instance(preview, (CameraSpec, type(None)), "preview", where)
        self.mode = "tip"
        self.note = ""
        self.input_note = ""
        self.last: JogStep | None = None
        self._q_ref = sim.q
        self._moving = False
        self._plan: tuple[control.Trajectory, float] | None = None
        self._nudges: deque[tuple[np.ndarray, float]] = deque()  # button clicks: (u, simulated time left)
        self._keys: dict[str, float] = {}
        self._await_release = False  # set by a pause (blocked): input is ignored until it has read zero
        self._task: asyncio.Task | None = None
        self._listeners: list[Callable[[Teleop], None]] = []
        self._watched: list = []
        self._preview_camera = None
        self.controller = widgets.Controller(index=0)
        self.controller.observe(self._on_pad_layout, names=["axes", "buttons"])
        self.controller.observe(self._on_pad_connected, names=["connected"])
        self._build_panel(preview)

    @property
    def sim(self):
        """The simulated robot jogged; attached to an app (:func:`attach`), always the app's current ``sim``."""
        if self._follow is not None:
            current = self._follow()
            if current is not self._sim:  # the app built a new world (new targets): start from its pose
                self._sim, self._plan, self._moving = current, None, False
                self._q_ref = np.clip(current.q, self.params.limits[:, 0], self.params.limits[:, 1])
        return self._sim

    @sim.setter
    def sim(self, sim) -> None:
        self._sim = instance(sim, RCMSim, "sim", "Teleop.sim")
        self._q_ref = sim.q

    # -- the resolved-rate command ---------------------------------------------------------

    def command(self, v_tip, dt: float) -> np.ndarray:
        """Move the tip with world-frame velocity ``v_tip`` (m/s) for ``dt`` s of simulated time; return q.

        One resolved-rate step: ``qd = damped_rate(J(q_ref), v)``, kept above the table and
        :data:`SCENE_CLEARANCE` short of the targets (contacts may be off, as in the click app), within
        :data:`JOINT_RATE_LIMITS` and the tip within :data:`SPEED_LIMIT` less :data:`SERVO_MARGIN`
        (``|J qd|`` at both ends of the segment), each joint stopped at its limit (:attr:`note` says
        which). The reference ``q_ref + qd t`` is tracked under physics by :attr:`servo` for ``dt``
        (rounded up to whole 1 ms physics steps).
        Returns the measured ``q`` (rad, rad, m) at the end.

        Raises :class:`~rcm_edu.errors.InputError` for a NaN, infinite or mis-shaped ``v_tip`` or a
        ``dt`` outside [0.001, 1] s.
        """
        self._check_open()
        v = as_vectors(v_tip, "v_tip", where="Teleop.command")
        if v.shape != (3,):
            raise InputError(f"v_tip must be one velocity of shape (3,), got shape {v.shape}")
        dt = self._check_dt(dt, "Teleop.command")
        q_ref = self._reference()
        limited = []
        floor_rate = min(0.0, (TABLE_CLEARANCE - float(tip_position(q_ref, self.params)[2])) / dt)
        if v[2] < floor_rate:  # no lower than the clearance above the table; never pushed up by it
            v = np.array([v[0], v[1], floor_rate])
            limited.append(f"the table ({1e3 * TABLE_CLEARANCE:.0f} mm clearance)")
        J = jacobian(q_ref, self.params)
        lam = damping(float(np.linalg.svd(J, compute_uv=False)[-1]))
        qd = _damped_solve(J, v, lam)
        return self._advance(q_ref, qd, dt, lam, limited)

    def command_joints(self, qd, dt: float) -> np.ndarray:
        """Jog the joints at rates ``qd`` (rad/s, rad/s, m/s) for ``dt`` s of simulated time; return q.

        The same limits as :meth:`command` (joint rates, joint limits, the table); no Jacobian.
        """
        self._check_open()
        qd = np.array(as_vectors(qd, "qd", where="Teleop.command_joints"))
        if qd.shape != (3,):
            raise InputError(f"qd must be one rate vector of shape (3,), got shape {qd.shape}")
        dt = self._check_dt(dt, "Teleop.command_joints")
        q_ref = self._reference()
        limited = []
        q_next = q_ref + qd * dt
        tip_z0 = float(tip_position(q_ref, self.params)[2])
        tip_z1 = float(tip_position(np.clip(q_next, self.params.limits[:, 0], self.params.limits[:, 1]),
                                    self.params)[2])
        if tip_z1 < TABLE_CLEARANCE and tip_z1 < tip_z0:
            share = max(0.0, (tip_z0 - TABLE_CLEARANCE) / (tip_z0 - tip_z1))
            qd = qd * share
            limited.append(f"the table ({1e3 * TABLE_CLEARANCE:.0f} mm clearance)")
        return self._advance(q_ref, qd, dt, 0.0, limited)

    def _check_dt(self, dt, where: str = "Teleop") -> float:
        dt = real(dt, "dt", where, low=1e-3, high=1.0, unit="s")
        return CONTROL_TIME_STEP * math.ceil(dt / CONTROL_TIME_STEP - 1e-9)

    def _reference(self) -> np.ndarray:
        """The integrated reference, restarted from the measured pose when they have drifted apart."""
        q = self.sim.q
        if np.abs(q - self._q_ref).max() > RESYNC_TOLERANCE:
            self._q_ref = np.clip(q, self.params.limits[:, 0], self.params.limits[:, 1])
        return self._q_ref

    def _advance(self, q_ref, qd, dt, lam, limited) -> np.ndarray:
        """Apply the rate and joint limits to ``qd``, run the segment under physics, return the measured q."""
        qd = np.array(qd, dtype=float)
        rate_limits = np.array(JOINT_RATE_LIMITS)
        worst = float(np.max(np.abs(qd) / rate_limits))
        if worst > 1.0:
            qd = qd / worst
            limited.append("a joint's rate limit")
        low, high = self.params.limits[:, 0], self.params.limits[:, 1]
        # The tip's speed |J(q) qd| along the segment, largest at one of its ends (J varies slowly).
        q_end = np.clip(q_ref + qd * dt, low, high)
        tip_speed = max(float(np.linalg.norm(jacobian(q, self.params) @ qd)) for q in (q_ref, q_end))
        cap = SPEED_LIMIT * (1.0 - SERVO_MARGIN)
        if tip_speed > cap:
            qd = qd * (cap / tip_speed)
            if tip_speed > SPEED_LIMIT:
                limited.append(f"speed limited to {1e3 * SPEED_LIMIT:.0f} mm/s")
        q_next = q_ref + qd * dt
        for j in range(3):
            for bound, side, past in ((low[j], "lower", q_next[j] < low[j]), (high[j], "upper", q_next[j] > high[j])):
                if past:
                    qd[j] = (bound - q_ref[j]) / dt
                    shown = f"{math.degrees(bound):.1f} deg" if j < 2 else f"{1e3 * bound:.0f} mm"
                    limited.append(f"{_JOINT_LABELS[j]} stopped at its {side} limit {shown}")
        q_end = np.clip(q_ref + qd * dt, low, high)
        share, obstacle = self._scene_share(q_ref, q_end)
        if share < 1.0:
            qd = qd * share
            q_end = np.clip(q_ref + qd * dt, low, high)
            limited.append(f"the {obstacle} ({1e3 * SCENE_CLEARANCE:.0f} mm clearance)")
        self.sim.run(RateSegment(q_ref.copy(), qd.copy(), dt), self.servo, hold=0.0)
        self._q_ref = q_end
        self.last = JogStep(q_end, qd, lam, tuple(limited))
        self.note = "; ".join(limited)
        return self.sim.q

    def _scene_share(self, q_ref, q_end) -> tuple[float, str]:
        """The share of the segment ``q_ref -> q_end`` the tip may travel before a target: ``(share, name)``.

        The tip's path (a straight chord: a step is at most a few millimetres) is cast against the
        scene (:meth:`rcm_edu.RCMSim.scene_hit`, PyBullet's ``rayTest``), lengthened by
        :data:`SCENE_CLEARANCE`; the step stops that far before the first target surface. A tip
        already on or in a target (the ray starts inside) may only move out of it: the reverse
        ray, from the end back to the start, must then find the surface. The table is left to
        :data:`TABLE_CLEARANCE`. ``(1.0, "")`` when nothing is in the way.
        """
        a, b = tip_position(q_ref, self.params), tip_position(q_end, self.params)
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            return 1.0, ""
        direction = (b - a) / length
        hit = self.sim.scene_hit(a, b + SCENE_CLEARANCE * direction)
        if hit is None or hit[0] == self.sim.table_id:
            return 1.0, ""
        body, point = hit
        reach = float(np.linalg.norm(point - a))
        name = self.sim.names.get(body, "object")
        if reach > 1e-7:  # outside: stop short of the surface
            return max(0.0, (reach - SCENE_CLEARANCE) / length), name
        back = self.sim.scene_hit(b, a)  # inside (or touching) at the start
        if back is not None and back[0] == body and float(np.linalg.norm(back[1] - b)) > 1e-7:
            return 1.0, ""  # the end is outside this target: leaving it
        return 0.0, name

    # -- going home --------------------------------------------------------------------------

    def plan_home(self) -> control.Trajectory:
        """The quintic joint trajectory from the reference to ``params.home`` within a tenth of the motors'
        speeds and the sim's acceleration limits; the loop (or :meth:`home`) plays it."""
        self._check_open()
        start = self._reference()
        traj = control.quintic(start, self.params.home, None, 0.1 * control.velocity_limits(),
                               0.1 * self.sim.acceleration_limits(), self.params)
        self._plan = (traj, 0.0)
        return traj

    def home(self) -> np.ndarray:
        """Go home now, under physics (the whole quintic of :meth:`plan_home`); return the measured q."""
        self._check_open()
        self.plan_home()
        while self._plan is not None:
            self._play_plan(self.tick)
        self._refresh()
        return self.sim.q

    def _play_plan(self, dt: float) -> None:
        traj, t0 = self._plan
        part = self._check_dt(dt)
        self.sim.run(_Slice(traj, t0, part), self.servo, hold=0.0)
        t1 = t0 + part
        self._q_ref = traj(t1)[0]  # held at home after the end
        if t1 >= traj.duration + part - 1e-9:  # one slice at rest after the end: the controller settles
            self._plan = None
            self.note = "home"
        else:
            self._plan = (traj, t1)

    # -- the jogging loop ----------------------------------------------------------------------

    def input(self) -> np.ndarray:
        """The normalised command ``u = (right, down, in)`` from the gamepad, the held keys and a nudge."""
        self._check_open()
        return self._with_nudge(self._held_input())

    def _with_nudge(self, held: np.ndarray) -> np.ndarray:
        """``held`` plus the current nudge's command, clipped to [-1, 1] and to norm 1."""
        return limit_norm(np.clip(held + (self._nudges[0][0] if self._nudges else 0.0), -1.0, 1.0))

    def _held_input(self) -> np.ndarray:
        """The sum of the gamepad's and the held keys' commands, before clipping: :meth:`input` without a nudge."""
        u = np.zeros(3)
        ctrl = self.controller
        if ctrl.connected:
            axes = [a.value for a in ctrl.axes]
            buttons = [b.value for b in ctrl.buttons]
            bad = [i for i, x in enumerate(axes) if not (isinstance(x, (int, float)) and -1 <= x <= 1)]
            self.input_note = f"gamepad axis {bad[0]} sent {axes[bad[0]]!r}: cleaned" if bad else ""
            u += gamepad_input(axes, buttons)
        now = _wall_clock()
        for key, pressed_at in list(self._keys.items()):
            if now - pressed_at > KEY_TIMEOUT:
                del self._keys[key]
            else:
                u += KEYMAP[key]
        return u

    def joint_rates(self, u) -> np.ndarray:
        """Joint jogging: ``qd = (-u_right w1, -u_down w2, u_in w3)`` (rad/s, rad/s, m/s), ``w = JOINT_SPEEDS``."""
        u = as_vector(u, "u", where="Teleop.joint_rates")
        return np.array([-u[0], -u[1], u[2]]) * np.array(JOINT_SPEEDS)

    def step(self, dt: float | None = None) -> bool:
        """One step of the jogging loop (``dt`` s of simulated time, default :attr:`tick`); True while moving.

        Reads :meth:`input`; plays a planned home motion (any input cancels it), or jogs in
        :attr:`mode`, or, just after everything was released, runs one segment at zero velocity
        so the robot comes to rest. Updates the views. While :attr:`blocked` gives a reason it
        moves nothing and forgets the held keys; afterwards input is ignored until it has read
        zero once (a stick held through the pause must be released and pushed again), unless it is
        new: a button click (it jogs at once; a stick still held stays ignored) or a key pressed anew
        (not its auto-repeat).
        """
        self._check_open()
        dt = self._check_dt(self.tick if dt is None else dt, "Teleop.step")
        reason = self.blocked() if self.blocked is not None else None
        if reason:  # another motion owns the robot: no physics here, nothing to resume
            self._moving, self._plan = False, None
            self._nudges.clear()
            self._keys.clear()
            self._await_release = True
            self.note = f"jogging paused: {reason}"
            self.status.value = self._status_html(self._shown_q())
            return False
        held = self._held_input()
        if self._await_release:  # after a pause, inputs held through it count only once released
            if np.any(held != 0.0):  # still held: ignored, but a click (new input) jogs all the same
                held = np.zeros(3)
            else:
                self._await_release = False
        u = self._with_nudge(held)
        active = bool(np.any(u != 0.0))
        if self._nudges:  # a click jogs for exactly its time, in simulated time: the step ends with it
            u_click, left = self._nudges.popleft()
            dt = max(min(dt, left), CONTROL_TIME_STEP)
            if left - dt > 1e-9:
                self._nudges.appendleft((u_click, left - dt))
        if self._plan is not None:
            if not active:
                self._play_plan(dt)
                self._refresh()
                return True
            self._plan = None
        if active:
            if self.mode == "tip":
                self.command(camera_velocity(u, camera_pose(self._reference(), self.params), self.speed), dt)
            else:
                self.command_joints(self.joint_rates(u), dt)
            self._moving = True
            self._refresh()
            return True
        if self._moving:
            self.command_joints(np.zeros(3), dt)
            self._moving = False
            self._refresh()
        return False

    @property
    def moving(self) -> bool:
        """Whether the last loop step jogged (or played the home motion): the robot is under way."""
        return self._moving or self._plan is not None

    def stop(self) -> None:
        """Forget every input (keys, nudge, a planned home motion); the loop stops the robot and ends."""
        self._keys.clear()
        self._nudges.clear()
        self._plan = None

    def wake(self) -> None:
        """Start the loop task on the running event loop (the kernel's) unless it already runs."""
        self._check_open()
        if self._task is not None and not self._task.done():
            return
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            self.input_note = "no running event loop: call step() to move"
            return
        self._task = loop.create_task(self._drive())

    async def _drive(self) -> None:
        loop = asyncio.get_running_loop()
        next_time = loop.time()
        while True:
            try:
                moving = self.step()
            except Exception as exc:  # never let the UI die: stop, say why
                self.stop()
                self.note = f"stopped: {type(exc).__name__}: {exc}"
                self._refresh()
                return
            if not moving:
                return
            next_time = max(next_time + self.tick, loop.time() - CATCH_UP_LIMIT)
            await asyncio.sleep(max(0.0, next_time - loop.time()))

    # -- views and listeners -----------------------------------------------------------------

    def on_motion(self, callback: Callable[[Teleop], None]) -> None:
        """Call ``callback(teleop)`` after every step that moved the robot (e.g. an app redraws its image)."""
        self._check_open()
        if not callable(callback):
            raise InputTypeError(f"Teleop.on_motion: callback must be callable, got {type(callback).__name__}")
        self._listeners.append(callback)

    def _shown_q(self) -> np.ndarray:
        """The measured q, clipped to the limits (PyBullet's may exceed one by microns) for display."""
        return np.clip(self.sim.q, self.params.limits[:, 0], self.params.limits[:, 1])

    def _refresh(self) -> None:
        q = self._shown_q()
        if self.viewer is not None:
            self.viewer.show(q)
        if self._preview_camera is not None:
            self.image.value = self._render_preview()
        self.status.value = self._status_html(q)
        for callback in self._listeners:
            callback(self)

    def _render_preview(self) -> bytes:
        return jpeg(self.sim.render(self._preview_camera).rgb, quality=85)

    def _status_html(self, q) -> str:
        """The status line: ``q`` (shown clipped) and, measured in PyBullet, the tip link and its axis's
        distance to the remote centre (not ``fk(q)``, where that distance is 0 by construction)."""
        T_tip = self.sim.link_pose(self.sim.tip_link)
        tip = T_tip[:3, 3]
        rcm = float(axis_distance_to_remote_centre(T_tip, self.params))
        shown = self.note if self.note.startswith("jogging paused") else f"limit: {self.note}"
        note = f'<br><span style="color:#c60">{shown}</span>' if self.note and self.note != "home" else ""
        warn = f'<br><span style="color:#c00">{self.input_note}</span>' if self.input_note else ""
        data = " ".join(f"{x:.9g}" for x in (*q, *tip))
        return (
            f'<span class="rcm-teleop-state" data-state="{data}" data-rcm="{rcm:.3g}" '
            f'data-moving="{int(self.moving)}">'
            f"mode <b>{self.mode}</b> &middot; q = ({math.degrees(q[0]):.1f}&deg;, {math.degrees(q[1]):.1f}&deg;, "
            f"{1e3 * q[2]:.1f} mm) &middot; tip = ({1e3 * tip[0]:.1f}, {1e3 * tip[1]:.1f}, {1e3 * tip[2]:.1f}) mm"
            f" &middot; needle to remote centre {1e3 * rcm:.1e} mm</span>{note}{warn}"
        )

    def _build_panel(self, preview: CameraSpec | None) -> None:
        import ipyevents

        from .camera import PinholeCamera

        self.mode_switch = widgets.ToggleButtons(options=[("tip (camera view)", "tip"), ("joints", "joints")],
                                                 value="tip", description="jog")
        self.mode_switch.observe(lambda change: self._set_mode(change["new"]), names="value")
        self.speed_slider = widgets.FloatSlider(value=1e3 * self.speed, min=1.0, max=1e3 * SPEED_LIMIT, step=1.0,
                                                description="mm/s", continuous_update=False)
        self.speed_slider.observe(lambda change: setattr(self, "speed", 1e-3 * change["new"]), names="value")
        self.keypad = widgets.HTML(
            '<div style="padding:6px;border:1px dashed #888;text-align:center">'
            "keyboard: hover here, then arrows = tip in the image, W/S = insert/retract, H = home, M = mode</div>"
        )
        self._key_events = ipyevents.Event(source=self.keypad, watched_events=["keydown", "keyup", "mouseleave"])
        self._key_events.on_dom_event(self._on_key)
        buttons = []
        for label, u in (("\u2190", (-1, 0, 0)), ("\u2192", (1, 0, 0)), ("\u2191", (0, -1, 0)),
                         ("\u2193", (0, 1, 0)), ("insert", (0, 0, 1)), ("retract", (0, 0, -1))):
            b = widgets.Button(description=label, layout=widgets.Layout(width="70px"))
            b.on_click(lambda _b, u=u: self.nudge(u))
            buttons.append(b)
        self.home_button = widgets.Button(description="home", button_style="info", layout=widgets.Layout(width="70px"))
        self.home_button.on_click(lambda _b: self._start_home())
        self.buttons = widgets.HBox([*buttons, self.home_button])
        self.status = widgets.HTML(self._status_html(self._shown_q()))
        self.panel = widgets.VBox([self.controller, self.mode_switch, self.speed_slider, self.keypad, self.buttons,
                                   self.status])
        views = []
        if preview is not None:
            self._preview_camera = PinholeCamera.from_spec(preview)
            self.image = widgets.Image(value=self._render_preview(), format="jpeg",
                                       layout=widgets.Layout(width=f"{2 * preview.width}px"))
            views.append(self.image)
        if self.viewer is not None:
            size = preview or PREVIEW  # the 3-D view as large as the image beside it
            views.append(widgets.HTML(f'<iframe src="{self.viewer.url}" width="{2 * size.width}" '
                                      f'height="{2 * size.height}" style="border:0"></iframe>'))
        self.widget = widgets.VBox([widgets.HBox(views), self.panel]) if views else self.panel
        boxes = [self.widget, self.panel, self.buttons, *self.buttons.children, *views]
        self._owned = [self._key_events, self.controller, self.mode_switch, self.speed_slider, self.keypad,
                       self.status, *boxes]

    def _set_mode(self, mode: str) -> None:
        if mode not in ("tip", "joints"):
            raise InputError(f'mode must be "tip" or "joints", got {mode!r}')
        self.mode = mode
        if self.mode_switch.value != mode:
            self.mode_switch.value = mode
        self.status.value = self._status_html(self._shown_q())

    def nudge(self, u) -> None:
        """Jog with the command ``u = (right, down, in)`` for :data:`NUDGE_TIME` s of simulated time (a button).

        Clicks add up, in order: each waits for the ones before it, so n clicks of one button jog
        ``n * NUDGE_TIME * speed`` however long the loop's steps take in wall time. At most
        :data:`NUDGE_QUEUE_LIMIT` s wait; a click beyond that is ignored and :attr:`note` says so.
        """
        self._check_open()
        u = limit_norm(np.clip(as_vector(u, "u", where="Teleop.nudge"), -1, 1))
        waiting = sum(left for _, left in self._nudges)
        if waiting + NUDGE_TIME > NUDGE_QUEUE_LIMIT + 1e-9:
            self.note = f"click ignored: {waiting:.2f} s of button jogging still to go"
            self.status.value = self._status_html(self._shown_q())
            return
        self._nudges.append((u, NUDGE_TIME))
        self.wake()

    def _start_home(self) -> None:
        self.plan_home()
        self.wake()

    def _on_key(self, event: dict) -> None:
        kind, key = event.get("type"), event.get("key")
        if kind == "mouseleave":
            self._keys.clear()
        elif kind == "keydown" and key in KEYMAP:
            self._keys[key] = _wall_clock()
            if not event.get("repeat"):  # a new press, not a key held through a pause: it counts
                self._await_release = False
            self.wake()
        elif kind == "keyup":
            self._keys.pop(key, None)
        elif kind == "keydown" and key in ("h", "H") and not event.get("repeat"):
            self._start_home()
        elif kind == "keydown" and key in ("m", "M") and not event.get("repeat"):
            self._set_mode("joints" if self.mode == "tip" else "tip")

    def _on_pad_layout(self, change) -> None:
        for widget, handler in self._watched:
            widget.unobserve(handler, names="value")
        self._watched = []
        for axis in self.controller.axes:
            axis.observe(self._on_pad_value, names="value")
            self._watched.append((axis, self._on_pad_value))
        for i, button in enumerate(self.controller.buttons):
            handler = self._on_pad_value if i not in (0, 3) else (lambda change, i=i: self._on_pad_button(i, change))
            button.observe(handler, names="value")
            self._watched.append((button, handler))
        self.wake()

    def _on_pad_value(self, change) -> None:
        if self.controller.connected:
            self.wake()

    def _on_pad_button(self, index: int, change) -> None:
        pressed = clean_axis(change["new"], 0, 1) > 0.5 >= clean_axis(change["old"], 0, 1)
        if not (self.controller.connected and pressed):
            return
        if index == 0:
            self._start_home()
        else:
            self._set_mode("joints" if self.mode == "tip" else "tip")

    def _on_pad_connected(self, change) -> None:
        if change["new"]:
            self.wake()
        # disconnected: input() now reads zeros, so a running loop stops the robot and ends

    def _check_open(self) -> None:
        if self._closed:
            raise ClosedError("this Teleop is closed: make a new one (rcm_edu.teleop.attach for an app)")

    def close(self) -> None:
        """Stop jogging and cancel the loop task (the sim and viewer stay the caller's). Idempotent; afterwards
        every method but :meth:`stop` and :meth:`close` raises :class:`~rcm_edu.errors.ClosedError`."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        if self._task is not None and not self._task.done():
            self._task.cancel()
        for widget, handler in self._watched:
            widget.unobserve(handler, names="value")
        self._watched = []
        for widget in self._owned:
            widget.close()


#: While jogging inside an app, its camera image is re-rendered once this much wall time (s) has passed since
#: the last render ended (a full-size TinyRenderer frame takes 0.2 to 0.5 s); always once the robot has stopped.
FOLLOW_PERIOD = 0.3


def _wall_clock() -> float:
    """Wall time, s: the running event loop's clock (the kernel's), else ``time.monotonic()``."""
    try:
        return asyncio.get_running_loop().time()
    except RuntimeError:
        return time.monotonic()


def attach(app, **kwargs) -> Teleop:
    """A teleop panel inside a click app's widget (:class:`rcm_edu.ClickApp`), sharing its robot.

    The policy: **a click cancels jogging.** While the app moves the needle to a click (``app.busy``)
    every loop step of the teleop moves nothing and says why; held keys are forgotten and a stick held
    through the click's motion does not resume by itself, not even when it jitters or a key repeats
    (the input must read zero once: release and push again), so the two never fight over the motors;
    a jog button clicked or a key pressed after the motion jogs at once. Between clicks the teleop jogs
    ``app.sim`` (followed to a new sim when the app replaces it), the 3-D view follows every step, and
    the app's camera image (the frame a click is measured on) is re-rendered :data:`FOLLOW_PERIOD` s
    after its last render while moving and once when the robot stops.

    ``app`` needs ``sim``, ``viewer``, ``busy``, ``refresh()`` and ``add_panel()``;
    ``kwargs`` go to :class:`Teleop`. Returns the teleop.
    """
    missing = [name for name in ("sim", "viewer", "busy", "refresh", "add_panel") if not hasattr(app, name)]
    if missing:
        raise InputTypeError(f"attach: app must be a rcm_edu.ClickApp, got {describe(app)} (no {', '.join(missing)})")
    rendered = [-math.inf]

    def blocked() -> str | None:
        return "the needle is moving to a click" if app.busy else None

    def follow(t: Teleop) -> None:
        if not t.moving or _wall_clock() - rendered[0] >= FOLLOW_PERIOD:
            app.refresh()
            rendered[0] = _wall_clock()  # from the render's end: one that takes longer than the period leaves
            # time for the steps after it to catch up with the wall clock

    teleop = Teleop(app.sim, app.viewer, preview=None, blocked=blocked, **kwargs)
    teleop._follow = lambda: app.sim  # every entry point (command, home, the buttons) drives app.sim
    teleop.on_motion(follow)
    app.add_panel(teleop)  # shown below the app, closed with it
    return teleop
