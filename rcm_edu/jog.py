"""Resolved-rate jogging without widgets: stick values to a command, a command to joint rates, one step under physics.

The teleoperation panel (:class:`rcm_edu.Teleop`, ``rcm_edu/teleop.py``) reads a gamepad, the keyboard and
on-screen buttons and runs a loop; everything it computes from what it reads is here, importable and testable
with no ``ipywidgets``: the input clean-up (:func:`gamepad_input`), the camera-view mapping
(:func:`camera_velocity`), damped least squares (:func:`damping`, :func:`damped_rate`) and
:class:`JogStepper`, whose :meth:`~JogStepper.step` moves the simulated robot for one step and returns a
:class:`JogResult`. Introduced in ``notebooks/04b_teleop.ipynb``.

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
perpendicular to the needle), camera z the needle. Gamepad "standard" mapping: the left stick
(axes 0, 1) moves the tip in the image plane; the right trigger (button 7, 0..1) inserts along the
needle, the left trigger (button 6) retracts, and the right stick's vertical (axis 3) does the
same, up = insert.

One step
--------
:meth:`JogStepper.step` turns a tip velocity into joint rates at the integrated reference
``q_ref``, limits them (the table, the joint rates, the tip speed, each joint's limit, the scene's
targets) and runs the segment ``q_ref + qd t`` under the sim's physics and a servo, in simulated
time. Its :class:`JogResult` says what was commanded and what limited it; ``ok`` is False when a
motion was asked for and nothing moved (a limit, a target, another motion owning the robot), and
``message`` says why.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from . import control
from .errors import InputError, InputTypeError
from .kinematics import jacobian, tip_position
from .params import RCMParams
from .sim import CONTROL_TIME_STEP, RCMSim
from .validation import as_poses, as_vector, check_finite, describe, instance, is_real, real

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
#: Largest joint rates any command may ask for (rad/s, rad/s, m/s): a command beyond them is
#: scaled down as a whole, so its direction is kept. Near the vertical needle theta1 would
#: otherwise spin (``theta1' = v / (d cos theta2)``).
JOINT_RATE_LIMITS = (1.0, 1.0, SPEED_LIMIT)
#: Below this smallest singular value of J (m/rad) damped least squares takes over.
DAMPING_THRESHOLD = 0.02
#: The damping ``lambda`` at the singular pose itself (m/rad).
MAX_DAMPING = 0.02
#: The tip is kept this high above the table top (z = 0), m.
TABLE_CLEARANCE = 0.005
#: The tip stops this far before a target's surface (the scene's boxes and spheres), m. The cast of
#: :meth:`rcm_edu.RCMSim.scene_hit` is exact (:func:`rcm_edu.scene.cast_rays`); the clearance covers the
#: servo's tracking and the chord of a step, which leave the tip ~0.2 µm inside at a clearance of 0.
SCENE_CLEARANCE = 2e-5
#: A step whose every joint moves less than this (rad or m) moved nothing: refused if it was asked to move.
MOVED_NOTHING = 1e-9
#: When the measured pose and the integrated reference differ by more than this (rad or m),
#: the reference restarts from the measured pose (something else moved the robot, or it touches).
RESYNC_TOLERANCE = 1e-3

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
    return _damped_solve(J, v, damping(_sigma_min(J), threshold, max_damping))


def _sigma_min(J: np.ndarray) -> float:
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def _damped_solve(J: np.ndarray, v: np.ndarray, lam: float) -> np.ndarray:
    """``J^T (J J^T + lam^2 I)^-1 v`` for a damping ``lam`` already chosen."""
    return J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(3), v)


def check_dt(dt, where: str) -> float:
    """A step's duration ``dt`` (s, simulated) checked to lie in [0.001, 1] s and rounded up to whole physics steps.

    >>> check_dt(0.0495, "Teleop.command")
    0.05
    """
    dt = real(dt, "dt", where, low=1e-3, high=1.0, unit="s")
    return CONTROL_TIME_STEP * math.ceil(dt / CONTROL_TIME_STEP - 1e-9)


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


@dataclass(frozen=True, eq=False)
class JogResult:
    """What one jog step did: refused (``ok`` False, ``message`` says why) or what it commanded and what limited it.

    Attributes
    ----------
    ok : bool
        False when the step was asked to move and moved nothing (no joint by more than
        :data:`MOVED_NOTHING`): a joint at its limit, the table, a target in the way, or another motion
        owns the robot (:attr:`JogStepper.blocked`). A zero command is not refused.
    message : str
        The limits met, joined by "; " (``"theta2 stopped at its lower limit -90.0 deg"``, ``"the red box
        (1 mm clearance)"``, ``"speed limited to 50 mm/s"``), or ``"jogging paused: <reason>"``; "" when
        nothing limited the step.
    q : ndarray (3,)
        The measured joints at the end of the step (rad, rad, m; read from PyBullet).
    q_ref : ndarray (3,)
        The integrated reference at the end of the step (rad, rad, m).
    qd : ndarray (3,)
        The joint rates commanded (rad/s, rad/s, m/s), after every limit.
    damping : float
        ``lambda`` of damped least squares (m/rad); 0 for a joint-space command.
    limited : tuple of str
        Each limit met, as in ``message``.
    """

    ok: bool
    message: str
    q: np.ndarray
    q_ref: np.ndarray
    qd: np.ndarray
    damping: float
    limited: tuple[str, ...]


class JogStepper:
    """Resolved-rate jog steps of the robot of ``sim``: a tip velocity (or joint rates) in, a :class:`JogResult` out.

    The stepper keeps the integrated joint reference ``q_ref`` that the servo tracks (restarted from the
    measured pose when they drift apart by :data:`RESYNC_TOLERANCE`) and a planned way home. It has no
    widgets and no loop: :class:`rcm_edu.Teleop` reads the inputs and calls it.

    Parameters
    ----------
    sim : rcm_edu.RCMSim
        The simulated robot; every motion runs under its physics, in simulated time.
    servo : rcm_edu.control.Controller, optional
        Tracks the reference; default PyBullet's position servo at the actuator limits
        (:class:`rcm_edu.control.BuiltinPosition`): it follows a ramp to within microns.
        ``sim.default_controller()`` (computed torque) also works, with lag and speed transients
        of a few percent when the command changes, since its integral restarts every segment.
    blocked : callable, optional
        Asked before every step; a non-empty string (the reason) means another motion owns the robot:
        the step moves nothing and is refused with that reason.

    >>> from rcm_edu import RCMSim
    >>> with RCMSim() as sim:
    ...     result = JogStepper(sim).step([0.0, 0.0, -0.01], 0.1)   # 1 mm straight down, world frame
    ...     result.ok, round(1e3 * float(sim.tip_position()[2] - tip_position(sim.params.home)[2]), 2)
    (True, -1.0)
    """

    def __init__(self, sim, *, servo=None, blocked: Callable[[], str | None] | None = None):
        where = "JogStepper"
        self._sim = instance(sim, RCMSim, "sim", where)
        self._follow: Callable[[], RCMSim] | None = None
        if blocked is not None and not callable(blocked):
            raise InputTypeError(f"{where}: blocked must be a callable or None, got {type(blocked).__name__}")
        self.blocked = blocked
        self.servo = control.BuiltinPosition() if servo is None else control.check_controller(servo, "servo", where)
        self._q_ref = sim.q
        self._plan: tuple[control.Trajectory, float] | None = None

    # -- the robot jogged --------------------------------------------------------------------

    @property
    def sim(self) -> RCMSim:
        """The simulated robot jogged; after :meth:`follow`, always the getter's current sim."""
        if self._follow is not None:
            current = self._follow()
            if current is not self._sim:  # a new world (an app's new targets): start from its pose, no plan
                self._take(current)
        return self._sim

    @sim.setter
    def sim(self, sim) -> None:
        self._take(instance(sim, RCMSim, "sim", "JogStepper.sim"))

    def follow(self, getter: Callable[[], RCMSim]) -> None:
        """Jog ``getter()`` from now on: it is asked at every use, and a new sim restarts the reference from its pose.

        For a panel that shares an app's robot (:func:`rcm_edu.teleop.attach`: ``follow(lambda: app.sim)``),
        where the app may build a new world. ``getter`` is called once here and must return an RCMSim.
        """
        where = "JogStepper.follow"
        if not callable(getter):
            raise InputTypeError(f"{where}: getter must be callable, got {describe(getter)}")
        current = getter()
        if not isinstance(current, RCMSim):
            raise InputTypeError(f"{where}: getter must return a RCMSim, got {describe(current)}")
        self._follow = getter
        self._take(current)

    def _take(self, sim: RCMSim) -> None:
        self._sim, self._plan = sim, None
        self._q_ref = self._clip(sim.q, sim.params)

    @property
    def params(self) -> RCMParams:
        """The robot's parameters (its joint limits): the sim's."""
        return self.sim.params

    @staticmethod
    def _clip(q, params: RCMParams) -> np.ndarray:
        return np.clip(q, params.limits[:, 0], params.limits[:, 1])

    def reference(self) -> np.ndarray:
        """The integrated reference ``q_ref`` (rad, rad, m), restarted from the measured pose (clipped into the
        limits) when they differ by more than :data:`RESYNC_TOLERANCE` (something else moved the robot)."""
        q = self.sim.q
        if np.abs(q - self._q_ref).max() > RESYNC_TOLERANCE:
            self._q_ref = self._clip(q, self.params)
        return self._q_ref

    def pause_reason(self) -> str:
        """Why another motion owns the robot (:attr:`blocked`'s answer), "" when the stepper may move it."""
        return (self.blocked() or "") if self.blocked is not None else ""

    # -- one step ------------------------------------------------------------------------------

    def step(self, v_tip, dt: float) -> JogResult:
        """Move the tip with world-frame velocity ``v_tip`` (m/s) for ``dt`` s of simulated time.

        One resolved-rate step: ``qd = damped_rate(J(q_ref), v)``, kept :data:`TABLE_CLEARANCE` above the
        table and :data:`SCENE_CLEARANCE` short of the targets (contacts may be off, as in the click app),
        within :data:`JOINT_RATE_LIMITS` and the tip within :data:`SPEED_LIMIT` less :data:`SERVO_MARGIN`
        (``|J qd|`` at both ends of the segment), each joint stopped at its limit. The reference
        ``q_ref + qd t`` is tracked under physics by :attr:`servo` for ``dt`` (rounded up to whole 1 ms
        physics steps).

        Raises :class:`~rcm_edu.errors.InputError` for a NaN, infinite or mis-shaped ``v_tip`` or a
        ``dt`` outside [0.001, 1] s.
        """
        v = as_vector(v_tip, "v_tip", where="JogStepper.step")
        dt = check_dt(dt, "JogStepper.step")
        reason = self.pause_reason()
        if reason:
            return self._refused(reason)
        q_ref = self.reference()
        asked = bool(np.any(v != 0.0))
        limited = []
        floor_rate = min(0.0, (TABLE_CLEARANCE - float(tip_position(q_ref, self.params)[2])) / dt)
        if v[2] < floor_rate:  # no lower than the clearance above the table; never pushed up by it
            v = np.array([v[0], v[1], floor_rate])
            limited.append(f"the table ({1e3 * TABLE_CLEARANCE:.0f} mm clearance)")
        J = jacobian(q_ref, self.params)
        lam = damping(_sigma_min(J))
        return self._advance(q_ref, _damped_solve(J, v, lam), dt, lam, limited, asked)

    def step_joints(self, qd, dt: float) -> JogResult:
        """Jog the joints at rates ``qd`` (rad/s, rad/s, m/s) for ``dt`` s of simulated time.

        The same limits as :meth:`step` (joint rates, joint limits, the tip speed, the table, the targets);
        no Jacobian.
        """
        qd = as_vector(qd, "qd", where="JogStepper.step_joints")
        dt = check_dt(dt, "JogStepper.step_joints")
        reason = self.pause_reason()
        if reason:
            return self._refused(reason)
        q_ref = self.reference()
        asked = bool(np.any(qd != 0.0))
        limited = []
        tip_z0 = float(tip_position(q_ref, self.params)[2])
        tip_z1 = float(tip_position(self._clip(q_ref + qd * dt, self.params), self.params)[2])
        if tip_z1 < TABLE_CLEARANCE and tip_z1 < tip_z0:
            qd = qd * max(0.0, (tip_z0 - TABLE_CLEARANCE) / (tip_z0 - tip_z1))
            limited.append(f"the table ({1e3 * TABLE_CLEARANCE:.0f} mm clearance)")
        return self._advance(q_ref, qd, dt, 0.0, limited, asked)

    def _refused(self, reason: str) -> JogResult:
        return JogResult(False, f"jogging paused: {reason}", self.sim.q, self._q_ref.copy(), np.zeros(3), 0.0, ())

    def _advance(self, q_ref, qd, dt, lam, limited, asked: bool) -> JogResult:
        """Apply the rate, speed, joint and scene limits to ``qd``, run the segment under physics."""
        qd = np.array(qd, dtype=float)
        worst = float(np.max(np.abs(qd) / np.array(JOINT_RATE_LIMITS)))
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
            limited.append(f"the {obstacle} ({1e3 * SCENE_CLEARANCE:g} mm clearance)")
        self.sim.run(RateSegment(q_ref.copy(), qd.copy(), dt), self.servo, hold=0.0)
        self._q_ref = q_end
        ok = not asked or bool(np.any(np.abs(qd) * dt > MOVED_NOTHING))
        return JogResult(ok, "; ".join(limited), self.sim.q, q_end.copy(), qd, lam, tuple(limited))

    def _scene_share(self, q_ref, q_end) -> tuple[float, str]:
        """The share of the segment ``q_ref -> q_end`` the tip may travel before a target: ``(share, name)``.

        The tip's path (a straight chord: a step is at most a few millimetres) is cast against the
        scene (:meth:`rcm_edu.RCMSim.scene_hit`), lengthened by :data:`SCENE_CLEARANCE`; the step
        stops that far before the first target surface. A tip already on or in a target (the ray
        starts inside) may only move out of it: the reverse ray, from the end back to the start,
        must then find the surface. The table is left to :data:`TABLE_CLEARANCE`. ``(1.0, "")``
        when nothing is in the way.
        """
        sim = self.sim
        a, b = tip_position(q_ref, self.params), tip_position(q_end, self.params)
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            return 1.0, ""
        direction = (b - a) / length
        hit = sim.scene_hit(a, b + SCENE_CLEARANCE * direction)
        if hit is None or hit[0] == sim.table_id:
            return 1.0, ""
        body, point = hit
        reach = float(np.linalg.norm(point - a))
        name = sim.names.get(body, "object")
        if reach > 1e-7:  # outside: stop short of the surface
            return max(0.0, (reach - SCENE_CLEARANCE) / length), name
        back = sim.scene_hit(b, a)  # inside (or touching) at the start
        if back is not None and back[0] == body and float(np.linalg.norm(back[1] - b)) > 1e-7:
            return 1.0, ""  # the end is outside this target: leaving it
        return 0.0, name

    # -- going home ----------------------------------------------------------------------------

    def plan_home(self) -> control.Trajectory:
        """Plan the quintic joint trajectory from the reference to ``params.home`` within a tenth of the motors'
        speeds and the sim's acceleration limits; :meth:`play_home` plays it, a slice per call."""
        start = self.reference()
        traj = control.quintic(start, self.params.home, None, 0.1 * control.velocity_limits(),
                               0.1 * self.sim.acceleration_limits(), self.params)
        self._plan = (traj, 0.0)
        return traj

    @property
    def homing(self) -> bool:
        """Whether a planned way home is still to be played (:meth:`plan_home`)."""
        return self._plan is not None

    def cancel_home(self) -> None:
        """Forget the planned way home (the robot stays where the last step left it)."""
        self._plan = None

    def play_home(self, dt: float) -> JogResult:
        """Play the next ``dt`` s (simulated) of the planned way home under physics.

        The plan ends one slice after the trajectory (the servo settles at home); the result's
        message is then "home". Refused (and the plan dropped) while :attr:`blocked` gives a reason,
        or when nothing is planned.
        """
        dt = check_dt(dt, "JogStepper.play_home")
        reason = self.pause_reason()
        if reason or self._plan is None:
            self._plan = None
            return self._refused(reason) if reason else JogResult(False, "no way home planned: call plan_home()",
                                                                  self.sim.q, self._q_ref.copy(), np.zeros(3), 0.0, ())
        traj, t0 = self._plan
        self.sim.run(_Slice(traj, t0, dt), self.servo, hold=0.0)
        t1 = t0 + dt
        self._q_ref, qd, _ = traj(t1)  # held at home after the end
        done = t1 >= traj.duration + dt - 1e-9
        self._plan = None if done else (traj, t1)
        return JogResult(True, "home" if done else "", self.sim.q, self._q_ref.copy(), qd, 0.0, ())

    def home(self, dt: float) -> JogResult:
        """Go home now: :meth:`plan_home`, then :meth:`play_home` in slices of ``dt`` s to the end; the last result."""
        dt = check_dt(dt, "JogStepper.home")
        self.plan_home()
        result = self.play_home(dt)
        while self.homing:
            result = self.play_home(dt)
        return result
