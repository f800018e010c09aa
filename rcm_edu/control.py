"""Trajectories, actuator limits, gain design, controllers and step-response metrics.

Pure numpy: no simulator here. :mod:`rcm_edu.sim` runs the controllers under PyBullet's
physics; this module holds what a controller is (a law ``tau = f(state, reference, model)``)
and how to judge its response. Joint order ``q = (theta1, theta2, d)`` in (rad, rad, m);
efforts ``tau`` in (N m, N m, N). Introduced in ``notebooks/05_control.ipynb``.

Sections
--------
1. Actuators: the motors behind joints A, B and C, and saturation.
2. Time scalings and trajectories: quintic, trapezoidal velocity, Cartesian straight line.
3. Gain design from a specification (natural frequency, damping ratio).
4. Controllers: joint PD with gravity compensation, computed torque, PyBullet's position control.
5. Step-response metrics from logged ``(t, y)``.
6. Logged responses, move results and the specification they are judged by.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .errors import InputError, UnreachableError
from .kinematics import ik, jacobian, tip_position
from .params import RCMParams
from .validation import as_vectors, check_finite, default, instance, real, real_array

# --------------------------------------------------------------------------------------------
# 1. Actuators
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Motor:
    """A brushed DC (gear)motor, optionally driving a lead screw, as one joint's actuator.

    The linear torque-speed line of a DC motor, ``omega = omega_0 (1 - T / T_stall)``, gives the
    speed still available at the torque limit; that is the joint's velocity limit here.

    Attributes
    ----------
    name : str
        What it is, as a catalogue would name it.
    stall_torque : float
        Stall torque at the output shaft (after any gearbox), N m.
    no_load_speed : float
        No-load speed at the output shaft, rad/s.
    torque_limit : float
        The torque we allow at the output shaft, N m (a gearbox or thermal rating).
    lead : float or None
        Lead of the screw, m per revolution, for a linear actuator; ``None`` for a rotary joint.
    screw_efficiency : float
        Efficiency of the screw (torque to force), 0..1.
    source : str
        Where the numbers come from.

    >>> round(MOTOR_C.effort_limit, 2), round(MOTOR_C.velocity_limit, 3)   # N, m/s
    (9.63, 0.667)
    """

    name: str
    stall_torque: float
    no_load_speed: float
    torque_limit: float
    lead: float | None = None
    screw_efficiency: float = 1.0
    source: str = ""

    @property
    def _per_radian(self) -> float:
        """Joint travel per radian of the output shaft: 1 (rad/rad) or lead / 2 pi (m/rad)."""
        return 1.0 if self.lead is None else self.lead / (2 * math.pi)

    @property
    def effort_limit(self) -> float:
        """Largest joint effort: N m for a rotary joint, N (``2 pi eta T / lead``) for the screw."""
        return self.torque_limit * (1.0 if self.lead is None else self.screw_efficiency) / self._per_radian

    @property
    def velocity_limit(self) -> float:
        """Joint speed available at the torque limit, rad/s or m/s, from the torque-speed line."""
        return self.no_load_speed * (1.0 - self.torque_limit / self.stall_torque) * self._per_radian


_RPM = 2 * math.pi / 60
_KG_CM = 9.80665e-2  # N m per kg cm
_POLOLU_37D = (
    "Pololu 37D metal gearmotors, 12 V (datasheet performance summary and product page "
    "pololu.com/product/1442: no-load speed, extrapolated stall torque; continuous loads "
    "recommended under 10 kg cm)"
)

#: Motor A (yaw): a 50:1 37 mm brushed gearmotor, 200 rpm, 21 kg cm stall, 10 kg cm allowed.
MOTOR_A = Motor("37D 12 V brushed DC gearmotor, 50:1", 21 * _KG_CM, 200 * _RPM, 10 * _KG_CM, source=_POLOLU_37D)
#: Motor B (pitch through the parallelogram): the same gearmotor as A.
MOTOR_B = Motor("37D 12 V brushed DC gearmotor, 50:1", 21 * _KG_CM, 200 * _RPM, 10 * _KG_CM, source=_POLOLU_37D)
#: Motor C (insertion): the same motor without gearbox (10,000 rpm, 0.5 kg cm stall) on an
#: 8 mm-lead screw (the 4-start T8 screw of 3-D printers), half the stall torque allowed,
#: screw efficiency 0.5 (acme-type screws: 0.2 to 0.7).
MOTOR_C = Motor("37D 12 V brushed DC motor (no gearbox) on an 8 mm-lead screw", 0.5 * _KG_CM, 10_000 * _RPM,
                0.25 * _KG_CM, lead=0.008, screw_efficiency=0.5, source=_POLOLU_37D)
#: The three joint actuators, in joint order (theta1, theta2, d).
MOTORS = (MOTOR_A, MOTOR_B, MOTOR_C)


def effort_limits(motors=MOTORS) -> np.ndarray:
    """Joint effort limits (N m, N m, N), shape (3,), from the motors.

    >>> effort_limits().round(3)
    array([0.981, 0.981, 9.628])
    """
    return np.array([m.effort_limit for m in motors])


def velocity_limits(motors=MOTORS) -> np.ndarray:
    """Joint velocity limits (rad/s, rad/s, m/s), shape (3,), from the motors' torque-speed lines.

    >>> velocity_limits().round(3)
    array([10.971, 10.971,  0.667])
    """
    return np.array([m.velocity_limit for m in motors])


def saturate(tau, limits=None) -> np.ndarray:
    """Clip the commanded efforts ``tau`` (..., 3) to ``+-limits`` (default :func:`effort_limits`).

    What a motor driver does when asked for more than it gives: the effort stops at the limit,
    so the closed loop loses its linear behaviour (slower, larger overshoot) while saturated.

    >>> saturate([2.0, -0.5, -20.0]).round(3)
    array([ 0.981, -0.5  , -9.628])
    """
    limits = effort_limits() if limits is None else as_vectors(limits, "limits")
    if (limits <= 0).any():
        raise InputError(f"effort limits must be > 0, got {limits}")
    return np.clip(as_vectors(tau, "tau"), -limits, limits)


# --------------------------------------------------------------------------------------------
# 2. Time scalings and trajectories
# --------------------------------------------------------------------------------------------


def _check_positive(value, name: str, unit: str) -> float:
    return real(value, name, low=0.0, low_open=True, unit=unit)


def _positive_vector(x, name: str) -> np.ndarray:
    """``x`` as 3 values > 0, one per joint (a scalar is used for every joint)."""
    x = real_array(x, name)
    x = as_vectors(np.full(3, x) if x.ndim == 0 else x, name)
    if x.shape != (3,) or (x <= 0).any():
        raise InputError(f"{name} must be 3 values > 0 (one per joint), got {x}")
    return x


@dataclass(frozen=True)
class QuinticScaling:
    """``s(t) = 10 u^3 - 15 u^4 + 6 u^5`` with ``u = t / duration``: rest to rest, zero acceleration at both ends.

    Peaks: ``ds/dt = 15 / (8 T)`` at ``u = 1/2``; ``|d2s/dt2| = 10 / (sqrt(3) T^2)`` at
    ``u = (3 -+ sqrt(3)) / 6``.

    >>> QuinticScaling(2.0)(np.array([0.0, 1.0, 2.0]))[0]
    array([0. , 0.5, 1. ])
    """

    duration: float

    def __post_init__(self):
        _check_positive(self.duration, "duration", "s")

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, ds/dt, d2s/dt2)`` at times ``t`` (s); held at the ends outside ``[0, duration]``."""
        T = self.duration
        u = np.clip(np.asarray(t, dtype=float) / T, 0.0, 1.0)
        s = u**3 * (10 - 15 * u + 6 * u**2)
        sd = 30 * u**2 * (1 - u) ** 2 / T
        sdd = 60 * u * (1 - u) * (1 - 2 * u) / T**2
        return s, sd, sdd


@dataclass(frozen=True)
class TrapezoidalScaling:
    """A trapezoidal-velocity scaling of ``s`` from 0 to 1: accelerate, cruise, decelerate.

    ``v_max`` (1/s) and ``a_max`` (1/s^2) bound ``ds/dt`` and ``d2s/dt2``. Without
    ``duration`` it is the shortest such profile (a triangle when ``v_max`` is never reached);
    with a longer ``duration`` it keeps ``a_max`` and cruises slower.

    >>> sc = TrapezoidalScaling(v_max=2.0, a_max=8.0)
    >>> sc.duration, sc.cruise_speed, sc.accel_time
    (0.75, 2.0, 0.25)
    """

    v_max: float
    a_max: float
    duration: float | None = None
    cruise_speed: float = field(init=False)
    accel_time: float = field(init=False)

    def __post_init__(self):
        v, a = _check_positive(self.v_max, "v_max", "1/s"), _check_positive(self.a_max, "a_max", "1/s^2")
        if v * v >= a:  # triangle: the peak speed sqrt(a) is below v_max
            v = math.sqrt(a)
        shortest = 1.0 / v + v / a
        T = shortest if self.duration is None else _check_positive(self.duration, "duration", "s")
        if T < shortest * (1 - 1e-12):
            raise InputError(
                f"duration {T:.4f} s is shorter than the {shortest:.4f} s the limits allow "
                f"(v_max = {self.v_max:.4g} 1/s, a_max = {self.a_max:.4g} 1/s^2)"
            )
        # cruise speed v with accel time v/a: v (T - v/a) = 1, the smaller root
        v = (a * T - math.sqrt(max(a * a * T * T - 4 * a, 0.0))) / 2
        object.__setattr__(self, "duration", T)
        object.__setattr__(self, "cruise_speed", v)
        object.__setattr__(self, "accel_time", v / a)

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, ds/dt, d2s/dt2)`` at times ``t`` (s); held at the ends outside ``[0, duration]``."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        v, ta, T = self.cruise_speed, self.accel_time, self.duration
        a = v / ta
        rising, falling = t < ta, t > T - ta
        tf = T - t
        s = np.where(rising, 0.5 * a * t**2, np.where(falling, 1 - 0.5 * a * tf**2, v * (t - ta / 2)))
        sd = np.where(rising, a * t, np.where(falling, a * tf, v))
        sdd = np.where(rising, a, np.where(falling, -a, 0.0))
        sdd = np.where((t <= 0) | (t >= T), 0.0, sdd)
        return s, sd, sdd


class Trajectory(Protocol):
    """What a controller follows: ``traj(t) -> (q, qd, qdd)``, each of shape ``t.shape + (3,)``."""

    duration: float

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A straight line in joint space, ``q(t) = q0 + (q1 - q0) s(t)``, all joints in step.

    Build it with :func:`quintic` or :func:`trapezoidal`. Calling it at times ``t`` (s, any shape)
    returns ``(q, qd, qdd)`` of shape ``t.shape + (3,)`` in (rad, rad/s, rad/s^2; m, m/s, m/s^2);
    before 0 it holds ``q0``, after ``duration`` it holds ``q1``.
    """

    q0: np.ndarray
    q1: np.ndarray
    scaling: QuinticScaling | TrapezoidalScaling

    @property
    def duration(self) -> float:
        """Time from start to rest at ``q1``, s."""
        return self.scaling.duration

    def __call__(self, t):
        s, sd, sdd = self.scaling(t)
        delta = self.q1 - self.q0
        return (self.q0 + s[..., None] * delta, sd[..., None] * delta, sdd[..., None] * delta)


def _check_move(q0, q1, params: RCMParams) -> tuple[np.ndarray, np.ndarray]:
    q0, q1 = params.check_q(q0), params.check_q(q1)
    if q0.shape != (3,) or q1.shape != (3,):
        raise InputError(f"q0 and q1 must be single poses of shape (3,), got {q0.shape} and {q1.shape}")
    return q0, q1


def quintic(q0, q1, duration=None, v_max=None, a_max=None, params: RCMParams | None = None) -> JointTrajectory:
    """A quintic rest-to-rest joint trajectory from ``q0`` to ``q1``.

    Give ``duration`` (s), or ``v_max`` and ``a_max`` (per joint, rad/s and m/s; rad/s^2 and
    m/s^2) for the shortest quintic within them: ``T = max(15 |dq| / (8 v), sqrt(10 |dq| / (sqrt(3) a)))``.
    Both poses must lie within the joint limits (:class:`JointLimitError` otherwise).

    >>> traj = quintic([0, -1, 0.2], [0.5, -1, 0.2], v_max=1.0, a_max=10.0)
    >>> round(traj.duration, 4), traj(traj.duration / 2)[1].round(4)
    (0.9375, array([1., 0., 0.]))
    """
    params = default(params, RCMParams, "params", "quintic")
    q0, q1 = _check_move(q0, q1, params)
    if duration is None:
        if v_max is None or a_max is None:
            raise InputError("quintic needs a duration, or both v_max and a_max")
        dist = np.abs(q1 - q0)
        v, a = _positive_vector(v_max, "v_max"), _positive_vector(a_max, "a_max")
        duration = float(max(np.max(15 * dist / (8 * v)), np.max(np.sqrt(10 * dist / (math.sqrt(3) * a)))))
        if duration == 0.0:
            duration = 1e-3  # no motion: a token duration
    return JointTrajectory(q0, q1, QuinticScaling(duration))


def trapezoidal(q0, q1, v_max, a_max, duration=None, params: RCMParams | None = None) -> JointTrajectory:
    """A trapezoidal-velocity joint trajectory, synchronised: every joint starts and stops together.

    All joints share one scaling ``s(t)``, so the path is the straight line from ``q0`` to ``q1``
    in joint space. Joint i bounds it by ``ds/dt <= v_i / |dq_i|`` and ``d2s/dt2 <= a_i / |dq_i|``;
    the profile is the shortest that keeps every joint within ``v_max`` and ``a_max`` (rad/s or m/s,
    rad/s^2 or m/s^2, per joint), or stretched to ``duration`` (s).

    >>> traj = trapezoidal([0, -1, 0.2], [1.0, -0.5, 0.2], v_max=[2.0, 2.0, 0.5], a_max=[8.0, 8.0, 5.0])
    >>> round(traj.duration, 4), traj(0.5)[1].round(4)   # joint 1 cruises at its v_max, joint 2 at half
    (0.75, array([2., 1., 0.]))
    """
    params = default(params, RCMParams, "params", "trapezoidal")
    q0, q1 = _check_move(q0, q1, params)
    v, a = _positive_vector(v_max, "v_max"), _positive_vector(a_max, "a_max")
    dist = np.abs(q1 - q0)
    if not dist.any():  # no motion: hold q0
        return JointTrajectory(q0, q1, QuinticScaling(duration or 1e-3))
    moving = dist > 0
    scaling = TrapezoidalScaling(float(np.min(v[moving] / dist[moving])), float(np.min(a[moving] / dist[moving])),
                                 duration)
    return JointTrajectory(q0, q1, scaling)


@dataclass(frozen=True, eq=False)
class CartesianTrajectory:
    """The tip on a straight line from ``tip(q0)`` to ``p1`` (world, m), timed by a quintic ``s(t)``.

    ``q(t) = ik(p(s(t)))`` with ``p(s) = p0 + s (p1 - p0)``, each pose solved with ``q_ref`` the
    neighbouring sample of a dense chain started at ``q0`` (so theta1 never jumps a turn);
    ``qd = J^-1 p'(s) ds/dt`` and ``qdd = J^-1 (p' d2s/dt2 - (dJ/ds) q'(s) (ds/dt)^2)``. Build it with
    :func:`cartesian_line`.
    """

    q0: np.ndarray
    p1: np.ndarray
    scaling: QuinticScaling
    params: RCMParams
    chain: np.ndarray  # (n, 3) joint values at s = linspace(0, 1, n)

    @property
    def duration(self) -> float:
        """Time from start to rest at ``p1``, s."""
        return self.scaling.duration

    @property
    def p0(self) -> np.ndarray:
        """The start tip position, m."""
        return tip_position(self.q0, self.params)

    def __call__(self, t):
        s, sd, sdd = self.scaling(t)
        flat = np.ravel(s)
        delta = self.p1 - self.p0
        grid = np.linspace(0.0, 1.0, len(self.chain))
        ref = np.stack([np.interp(flat, grid, self.chain[:, j]) for j in range(3)], axis=-1)
        q = ik(self.p0 + flat[:, None] * delta, self.params, q_ref=ref)
        dq_ds, d2q_ds2 = _path_derivatives(q, delta, self.params)
        shape = np.shape(s) + (3,)
        sd, sdd = np.ravel(sd)[:, None], np.ravel(sdd)[:, None]
        qd = dq_ds * sd
        qdd = d2q_ds2 * sd**2 + dq_ds * sdd
        return q.reshape(shape), qd.reshape(shape), qdd.reshape(shape)


def _path_derivatives(q, delta, params, h: float = 1e-6):
    """``dq/ds = J^-1 delta`` and ``d2q/ds2 = -J^-1 (dJ/ds) dq/ds`` along a tip line of direction ``delta``."""
    J = jacobian(q, params)
    dq = np.linalg.solve(J, delta[None, :, None])[..., 0]
    dJ = (jacobian(q + h * dq, params) - jacobian(q - h * dq, params)) / (2 * h)
    d2q = -np.linalg.solve(J, (dJ @ dq[..., None]))[..., 0]
    return dq, d2q


#: Samples of the IK chain along a Cartesian line (and of the checks on it).
CHAIN_SAMPLES = 401


def cartesian_line(q0, p1, duration=None, v_max=None, a_max=None, params: RCMParams | None = None,
                   ) -> CartesianTrajectory:
    """A straight tip line from ``tip(q0)`` to ``p1`` (world, m) through :func:`rcm_edu.ik`.

    Give ``duration`` (s), or ``v_max`` and ``a_max`` per joint for the shortest quintic timing
    that keeps every joint within them (found on :data:`CHAIN_SAMPLES` points of the path: a
    quintic's joint speeds scale as ``1/T`` and its accelerations as ``1/T^2``).

    Raises
    ------
    UnreachableError
        Some point of the line is outside the workspace (the line cuts the sphere of radius
        ``d_min`` around the remote centre, or leaves the joint limits), or the line passes so
        close to the vertical below the remote centre that theta1 would have to jump.

    >>> q0 = [0.0, -1.0, 0.2]
    >>> traj = cartesian_line(q0, tip_position(q0) + [0.0, 0.05, 0.0], duration=0.5)
    >>> bool(np.allclose(tip_position(traj(0.25)[0]), tip_position(q0) + [0.0, 0.025, 0.0]))
    True
    """
    params = default(params, RCMParams, "params", "cartesian_line")
    q0 = params.check_q(q0)
    p1 = as_vectors(p1, "p1")
    if q0.shape != (3,) or p1.shape != (3,):
        raise InputError(f"q0 and p1 must have shape (3,), got {q0.shape} and {p1.shape}")
    p0 = tip_position(q0, params)
    s = np.linspace(0.0, 1.0, CHAIN_SAMPLES)
    points = p0 + s[:, None] * (p1 - p0)
    chain = np.empty((CHAIN_SAMPLES, 3))
    ref = q0
    for i, point in enumerate(points):
        try:
            ref = chain[i] = ik(point, params, q_ref=ref)
        except UnreachableError as exc:
            raise UnreachableError(f"the straight line to ({p1[0]:.3f}, {p1[1]:.3f}, {p1[2]:.3f}) m leaves "
                                   f"the workspace at {100 * s[i]:.1f} % of the way: {exc}") from None
    step = np.abs(np.diff(chain[:, 0]))
    i = int(np.argmax(step))
    if step[i] > 1.5 * np.pi:  # ik wrapped theta1 by a turn to stay within motor A's limits
        raise UnreachableError(
            f"the straight line to ({p1[0]:.3f}, {p1[1]:.3f}, {p1[2]:.3f}) m crosses motor A's limit "
            f"theta1 = +-180 deg at {100 * s[i]:.1f} % of the way"
        )
    if step[i] > 0.1:  # rad in 1/400 of the path: theta1 turns too fast near the vertical
        raise UnreachableError(
            f"the straight line to ({p1[0]:.3f}, {p1[1]:.3f}, {p1[2]:.3f}) m comes within "
            f"{1e3 * np.hypot(*points[i, :2]):.1f} mm (sampled) of the vertical below the remote centre at "
            f"{100 * s[i]:.1f} % of the way: theta1 would turn {np.degrees(step[i]):.1f} deg "
            f"in 1/{CHAIN_SAMPLES - 1} of the path"
        )
    if duration is None:
        if v_max is None or a_max is None:
            raise InputError("cartesian_line needs a duration, or both v_max and a_max")
        v, a = _positive_vector(v_max, "v_max"), _positive_vector(a_max, "a_max")
        unit = CartesianTrajectory(q0, p1, QuinticScaling(1.0), params, chain)
        _, qd, qdd = unit(np.linspace(0.0, 1.0, CHAIN_SAMPLES))
        duration = max(float(np.max(np.abs(qd) / v)), float(np.sqrt(np.max(np.abs(qdd) / a))), 1e-3)
    return CartesianTrajectory(q0, p1, QuinticScaling(duration), params, chain)


def peak_rates(traj: Trajectory, samples: int = 2001) -> tuple[np.ndarray, np.ndarray]:
    """Largest ``|qd|`` and ``|qdd|`` per joint over ``samples`` times in ``[0, duration]``.

    >>> qd, qdd = peak_rates(quintic([0, -1, 0.2], [1.0, -1, 0.2], duration=1.0))
    >>> round(float(qd[0]), 4), round(float(qdd[0]), 2)   # 15/8 and 10/sqrt(3)
    (1.875, 5.77)
    """
    _, qd, qdd = traj(np.linspace(0.0, traj.duration, samples))
    return np.abs(qd).max(axis=0), np.abs(qdd).max(axis=0)


# --------------------------------------------------------------------------------------------
# 3. Gain design
# --------------------------------------------------------------------------------------------


def damping_for_overshoot(overshoot: float) -> float:
    """The damping ratio whose second-order step overshoots by ``overshoot`` (a fraction, 0..1).

    Inverts ``overshoot = exp(-zeta pi / sqrt(1 - zeta^2))``:
    ``zeta = -ln(Mp) / sqrt(pi^2 + ln(Mp)^2)``.

    >>> round(damping_for_overshoot(0.02), 4)
    0.7797
    """
    mp = real(overshoot, "overshoot", "damping_for_overshoot")
    if not 0 < mp < 1:
        raise InputError(f"overshoot must be a fraction in (0, 1), got {overshoot!r}")
    log = math.log(mp)
    return -log / math.sqrt(math.pi**2 + log**2)


def natural_frequency_for_settling(settling_time: float, zeta: float, band: float = 0.02) -> float:
    """Natural frequency (rad/s) for which a second-order step settles into ``+-band`` by ``settling_time`` (s).

    For ``zeta < 1`` from the envelope ``exp(-zeta wn t) / sqrt(1 - zeta^2) = band`` (an upper
    bound on the true settling time, so the answer is on the safe side); for ``zeta = 1`` from
    the exact ``(1 + wn t) exp(-wn t) = band``.

    >>> round(natural_frequency_for_settling(0.2, 1.0), 2)
    29.17
    """
    ts = _check_positive(settling_time, "settling_time", "s")
    zeta = real(zeta, "zeta", "natural_frequency_for_settling")
    band = real(band, "band", "natural_frequency_for_settling")
    if not 0 < zeta <= 1:
        raise InputError(f"zeta must lie in (0, 1], got {zeta!r}")
    if not 0 < band < 1:
        raise InputError(f"band must be a fraction in (0, 1), got {band!r}")
    if zeta < 1:
        return math.log(1 / (band * math.sqrt(1 - zeta**2))) / (zeta * ts)
    x = -math.log(band)  # Newton on f(x) = (1 + x) exp(-x) - band, f' = -x exp(-x)
    for _ in range(50):
        x_new = x + ((1 + x) * math.exp(-x) - band) / (x * math.exp(-x))
        if abs(x_new - x) < 1e-14:
            break
        x = x_new
    return x / ts


def pd_gains(inertia, wn, zeta) -> tuple[np.ndarray, np.ndarray]:
    """``Kp = m wn^2`` and ``Kd = 2 zeta wn m`` for joints of effective inertia ``m``.

    ``m`` in kg m^2 (revolute) or kg (prismatic), ``wn`` in rad/s: then ``m e'' + Kd e' + Kp e = 0``
    has natural frequency ``wn`` and damping ratio ``zeta``. Use ``m = 1`` for the
    acceleration-level gains of computed torque. Shapes broadcast.

    >>> kp, kd = pd_gains([0.01, 0.02, 0.1], 30.0, 1.0)
    >>> kp.round(3), kd.round(3)
    (array([ 9., 18., 90.]), array([0.6, 1.2, 6. ]))
    """
    m = real_array(inertia, "inertia", "pd_gains")
    wn, zeta = check_finite(wn, "wn", "pd_gains"), check_finite(zeta, "zeta", "pd_gains")
    if not (np.isfinite(m).all() and (m > 0).all()):
        raise InputError(f"inertia must be finite and > 0, got {m}")
    if not ((wn > 0).all() and (zeta > 0).all()):
        raise InputError(f"wn and zeta must be > 0, got wn={wn}, zeta={zeta}")
    return m * wn**2, 2 * zeta * wn * m


def pid_gains(inertia, wn, zeta, wi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PID gains that place the closed-loop poles at ``s^2 + 2 zeta wn s + wn^2 = 0`` and ``s = -wi``.

    ``m s^3 + Kd s^2 + Kp s + Ki = m (s^2 + 2 zeta wn s + wn^2)(s + wi)``: ``Kd = m (2 zeta wn + wi)``,
    ``Kp = m (wn^2 + 2 zeta wn wi)``, ``Ki = m wn^2 wi``. The integral removes the steady-state error a
    constant unmodelled load (a payload) leaves; ``wi`` (rad/s) sets how fast.

    >>> [float(g) for g in pid_gains(1.0, 10.0, 1.0, 5.0)]
    [200.0, 25.0, 500.0]
    """
    kp, kd = pd_gains(inertia, wn, zeta)
    m = real_array(inertia, "inertia", "pid_gains")
    wi = check_finite(wi, "wi", "pid_gains")
    if not (wi > 0).all():
        raise InputError(f"wi must be > 0 rad/s, got {wi}")
    return kp + kd * wi, kd + m * wi, kp * wi


def spec_gains(spec: Specification, inertia, trajectory_time: float = 0.0, zeta: float = 1.0,
               integral_ratio: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Kp, Kd, Ki)`` from a specification, for joints of effective inertia ``inertia``.

    The damping ratio ``zeta`` (default 1: no overshoot) must be at least
    ``damping_for_overshoot(spec.overshoot)``. The natural frequency ``wn`` is the one at which
    even a pure step of the whole ``spec.move`` settles into ``spec.tolerance`` in the time the
    trajectory leaves, ``spec.settling_time - trajectory_time``: whatever error the trajectory
    leaves, the loop removes it in time. ``integral_ratio > 0`` adds an integral pole at
    ``integral_ratio * wn`` (:func:`pid_gains`), against constant unmodelled loads.

    >>> kp, kd, ki = spec_gains(SPEC, 1.0, trajectory_time=0.3)
    >>> round(float(np.sqrt(kp)), 2), float(ki)   # wn (rad/s) for a 0.1 % step in 0.3 s, no integral
    (30.78, 0.0)
    """
    where = "spec_gains"
    instance(spec, Specification, "spec", where)
    zeta = real(zeta, "zeta", where)
    trajectory_time = real(trajectory_time, "trajectory_time", where, unit="s")
    integral_ratio = real(integral_ratio, "integral_ratio", where, low=0.0)
    zeta_min = damping_for_overshoot(spec.overshoot)
    if zeta < zeta_min:
        raise InputError(f"zeta = {zeta:.3f} overshoots more than {100 * spec.overshoot:.1f} %: "
                         f"it needs zeta >= {zeta_min:.3f}")
    time_left = spec.settling_time - float(trajectory_time)
    if not time_left > 0:
        raise InputError(f"trajectory_time {trajectory_time!r} s leaves no time to settle within "
                         f"{spec.settling_time} s")
    wn = natural_frequency_for_settling(time_left, zeta, spec.tolerance / spec.move)
    if integral_ratio == 0:
        kp, kd = pd_gains(inertia, wn, zeta)
        return kp, kd, np.zeros_like(kp)
    return pid_gains(inertia, wn, zeta, integral_ratio * wn)


#: The trajectory time :func:`spec_gains` budgets for a specified move by default, s: the
#: shortest quintic for 0.1 m is 0.28 s in d alone (15 * 0.1 / (8 * 0.667 m/s)).
MOVE_TIME_BUDGET = 0.3


# --------------------------------------------------------------------------------------------
# 4. Controllers
# --------------------------------------------------------------------------------------------


class Dynamics(Protocol):
    """The rigid-body model a controller uses (the simulator supplies one from PyBullet).

    ``inverse_dynamics(q, qd, qdd) = M(q) qdd + C(q, qd) qd + g(q)``, efforts in (N m, N m, N).
    It is the controller's belief about the robot: a payload it does not know of is a disturbance.
    """

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray: ...


def _gain(x, name: str) -> np.ndarray:
    g = np.broadcast_to(np.asarray(x, dtype=float), (3,))
    if not (np.isfinite(g).all() and (g >= 0).all()):
        raise InputError(f"gain {name} must be 3 finite values >= 0, got {g}")
    return g.copy()


def _check_gains(controller) -> None:
    """The ``__post_init__`` of the torque controllers: ``kp``, ``kd``, ``ki`` as checked (3,) arrays."""
    for k in ("kp", "kd", "ki"):
        object.__setattr__(controller, k, _gain(getattr(controller, k), k))


@dataclass(frozen=True, eq=False)
class PDGravity:
    """Joint PD with gravity compensation: ``tau = Kp e + Kd e' + Ki int(e) + g(q)``, ``e = q_r - q``.

    Gains in N m/rad, N m s/rad and N m/(rad s) (N/m, N s/m, N/(m s) for d): design them with
    :func:`pd_gains` or :func:`pid_gains` on the joint's effective inertia. ``g(q)`` is the model's
    ``inverse_dynamics(q, 0, 0)``. No feed-forward of the reference acceleration, so the joint lags
    a moving reference and the zero of ``Kd s + Kp`` adds overshoot.

    >>> class NoGravity:
    ...     def inverse_dynamics(self, q, qd, qdd): return np.zeros(3)
    >>> PDGravity(kp=[10, 10, 100], kd=[1, 1, 10]).effort(np.zeros(3), np.zeros(3), np.full(3, 0.1),
    ...     np.zeros(3), np.zeros(3), NoGravity())
    array([ 1.,  1., 10.])
    """

    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray = 0.0
    name: str = "PD + gravity"
    mode = "torque"

    __post_init__ = _check_gains

    def effort(self, q, qd, q_ref, qd_ref, qdd_ref, dynamics: Dynamics, e_int=0.0) -> np.ndarray:
        """The commanded joint efforts (before saturation); ``e_int`` is ``int(q_r - q) dt``."""
        zero = np.zeros(3)
        return (self.kp * (q_ref - q) + self.kd * (qd_ref - qd) + self.ki * e_int
                + dynamics.inverse_dynamics(q, zero, zero))


@dataclass(frozen=True, eq=False)
class ComputedTorque:
    """Computed torque: ``tau = ID(q, qd, qdd_r + Kd e' + Kp e + Ki int(e))``, ``e = q_r - q``.

    The inverse dynamics ``ID`` cancels inertia, Coriolis and gravity, so with an exact model
    each joint's error obeys ``e'' + Kd e' + Kp e (+ Ki int e) = 0`` whatever the pose: gains per
    unit inertia, from :func:`pd_gains` or :func:`pid_gains` with ``inertia = 1``
    (``Kp = wn^2`` in 1/s^2, ``Kd = 2 zeta wn`` in 1/s).

    >>> class UnitMass:
    ...     def inverse_dynamics(self, q, qd, qdd): return np.asarray(qdd)
    >>> ComputedTorque(kp=[100.0] * 3, kd=[20.0] * 3).effort(np.zeros(3), np.zeros(3), np.full(3, 0.01),
    ...     np.zeros(3), np.ones(3), UnitMass())
    array([2., 2., 2.])
    """

    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray = 0.0
    name: str = "computed torque"
    mode = "torque"

    __post_init__ = _check_gains

    def effort(self, q, qd, q_ref, qd_ref, qdd_ref, dynamics: Dynamics, e_int=0.0) -> np.ndarray:
        """The commanded joint efforts (before saturation); ``e_int`` is ``int(q_r - q) dt``."""
        qdd = qdd_ref + self.kd * (qd_ref - qd) + self.kp * (q_ref - q) + self.ki * e_int
        return dynamics.inverse_dynamics(q, qd, qdd)


@dataclass(frozen=True)
class BuiltinPosition:
    """PyBullet's own POSITION_CONTROL motors, for comparison: no model, no feed-forward.

    PyBullet makes each motor a constraint of its solver, which finds the effort (at most the
    ``force`` it is given, here the actuator limit) that drives
    ``position_gain (q_r - q) + velocity_gain (qd_r - qd)`` to zero within the step. The gains
    are solver weights, not N m/rad: an implicit, very stiff servo that no real drive matches.
    """

    position_gain: float = 0.1
    velocity_gain: float = 1.0
    name: str = "PyBullet POSITION_CONTROL"
    mode = "position"


# --------------------------------------------------------------------------------------------
# 5. Step-response metrics
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StepMetrics:
    """Step-response figures of one signal, in its own unit and seconds from the log's start.

    Attributes
    ----------
    rise_time : float
        10 % to 90 % of the step, s (inf if 90 % is never reached).
    overshoot : float
        Largest excursion past the target, as a fraction of the step (0 if none).
    settling_time : float
        From the log's start to the time after which the signal stays inside the band around the
        target (its last entry into the band), s (inf if the last sample is outside it).
    steady_state_error : float
        ``target - y[-1]``, the signal's unit.
    step : float
        ``target - initial``.
    """

    rise_time: float
    overshoot: float
    settling_time: float
    steady_state_error: float
    step: float


def _check_log(t, y) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape or len(t) < 2:
        raise InputError(f"t and y must be 1-D of the same length >= 2, got shapes {t.shape} and {y.shape}")
    if not (np.isfinite(t).all() and np.isfinite(y).all()):
        raise InputError("t and y must be finite")
    if (np.diff(t) <= 0).any():
        raise InputError(f"t must increase strictly; t[{int(np.argmax(np.diff(t) <= 0)) + 1}] does not")
    return t, y


def _first_crossing(t, x, level) -> float:
    """First time ``x`` reaches ``level`` (linear between samples), inf if never."""
    above = np.nonzero(x >= level)[0]
    if len(above) == 0:
        return math.inf
    i = int(above[0])
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (level - x[i - 1]) / (x[i] - x[i - 1]) * (t[i] - t[i - 1]))


def settling_time(t, error, tol: float) -> float:
    """Time (from ``t[0]``, s) after which ``|error| <= tol`` to the end of the log; inf if it ends outside.

    The last entry into the band is located linearly between samples.

    >>> settling_time([0.0, 1.0, 2.0, 3.0], [1.0, 0.5, 0.0, 0.0], 0.25)
    1.5
    """
    t, e = _check_log(t, error)
    tol = _check_positive(tol, "tol", "(the error's unit)")
    outside = np.abs(e) > tol
    if outside[-1]:
        return math.inf
    if not outside.any():
        return 0.0
    i = int(np.nonzero(outside)[0][-1])  # last sample outside; i + 1 is inside
    a, b = abs(e[i]), abs(e[i + 1])
    frac = (a - tol) / (a - b) if a != b else 1.0
    return float(t[i] + frac * (t[i + 1] - t[i]) - t[0])


def step_metrics(t, y, target: float, initial: float | None = None, band: float = 0.02,
                 tol: float | None = None) -> StepMetrics:
    """Rise time (10-90 %), overshoot, settling time and steady-state error of a logged step.

    ``y`` is measured against ``target`` (the commanded final value, not the final sample, so a
    steady-state error shows up as no settling). ``initial`` defaults to ``y[0]``. The settling
    band is ``+-band |step|``, or ``+-tol`` in ``y``'s unit when ``tol`` is given. The rise time
    is inf when ``y`` never reaches 90 % of the step (whether or not it reaches 10 %).

    >>> t = np.linspace(0.0, 5.0, 5001)
    >>> m = step_metrics(t, 1 - np.exp(-t), 1.0)
    >>> round(m.rise_time, 4), m.overshoot, round(m.settling_time, 3)   # ln 9, 0, ln 50
    (2.1972, 0.0, 3.912)
    """
    t, y = _check_log(t, y)
    y0 = float(y[0]) if initial is None else float(initial)
    step = float(target) - y0
    if step == 0 or not math.isfinite(step):
        raise InputError(f"the step target - initial must be finite and non-zero, got {step!r}")
    x = (y - y0) / step  # 0 at the start, 1 at the target, whichever the direction
    t90 = _first_crossing(t, x, 0.9)
    rise = math.inf if math.isinf(t90) else t90 - _first_crossing(t, x, 0.1)  # not inf - inf = nan
    overshoot = max(0.0, float(x.max()) - 1.0)
    band_abs = band * abs(step) if tol is None else tol
    settle = settling_time(t, y - target, band_abs)
    return StepMetrics(float(rise), overshoot, settle, float(target - y[-1]), step)


def joint_metrics(t, q, q_target, q_start=None, band: float = 0.02) -> tuple[StepMetrics | None, ...]:
    """:func:`step_metrics` of each joint of a logged ``q`` (n, 3) toward ``q_target`` (3,).

    A joint that does not move (``q_target == q_start``) gets ``None``.
    """
    q = np.asarray(q, dtype=float)
    q_target = as_vectors(q_target, "q_target")
    q_start = q[0] if q_start is None else as_vectors(q_start, "q_start")
    return tuple(
        step_metrics(t, q[:, j], q_target[j], q_start[j], band) if q_target[j] != q_start[j] else None
        for j in range(3)
    )


def tip_metrics(t, tip, p_target, p_start=None, tol: float = 1e-4) -> StepMetrics:
    """Step metrics of the tip (m): progress along the move, settling into a ball of radius ``tol``.

    Rise time, overshoot and steady-state error are those of the tip's projection on the
    move's direction ``(p_target - p_start) / |p_target - p_start|`` (m); the settling time is
    when ``|tip - p_target|`` last leaves ``tol`` (m, 0.1 mm by default).

    >>> t = np.linspace(0.0, 1.0, 101)
    >>> tip = np.outer(np.minimum(t / 0.5, 1.0), [0.1, 0.0, 0.0])
    >>> m = tip_metrics(t, tip, [0.1, 0.0, 0.0])
    >>> round(m.rise_time, 3), round(m.settling_time, 4)
    (0.4, 0.4995)
    """
    tip = as_vectors(tip, "tip")
    p_target = as_vectors(p_target, "p_target")
    p_start = tip[0] if p_start is None else as_vectors(p_start, "p_start")
    move = p_target - p_start
    length = float(np.linalg.norm(move))
    if length == 0:
        raise InputError("the tip move has zero length")
    along = (tip - p_start) @ (move / length)
    m = step_metrics(t, along, length, 0.0)
    settle = settling_time(t, np.linalg.norm(tip - p_target, axis=-1), tol)
    return StepMetrics(m.rise_time, m.overshoot, settle, m.steady_state_error, length)


# --------------------------------------------------------------------------------------------
# 6. Logged responses, move results and the specification
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Response:
    """A controlled motion as logged, one row per physics step of simulated time.

    Attributes
    ----------
    t : ndarray (n,)
        Simulated time from the start of the motion, s.
    q, qd : ndarray (n, 3)
        Joint values and velocities read from the simulator (rad, m; rad/s, m/s).
    q_ref : ndarray (n, 3)
        The trajectory's reference at those times.
    tau : ndarray (n, 3)
        Efforts applied over the step that follows (N m, N m, N), after saturation; the last row,
        which no step follows, repeats the row before.
    tip : ndarray (n, 3)
        The tip in the world, m, from the simulator's tip link.
    controller : str
        The controller's name.
    effort_limits : ndarray (3,)
        The actuator limits the efforts were saturated to.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    tau: np.ndarray
    tip: np.ndarray
    controller: str
    effort_limits: np.ndarray

    def __post_init__(self):
        for name in ("t", "q", "qd", "q_ref", "tau", "tip", "effort_limits"):
            frozen = np.array(getattr(self, name))  # a copy: the caller's array stays writeable
            frozen.flags.writeable = False
            object.__setattr__(self, name, frozen)

    @property
    def peak_effort_ratio(self) -> np.ndarray:
        """``max |tau| / effort_limits`` per joint: 1 means the actuator saturated."""
        return np.abs(self.tau).max(axis=0) / self.effort_limits


@dataclass(frozen=True, eq=False)
class MoveResult:
    """What a tip move did: ``ok``, a ``message``, the final state and the logged response.

    ``q`` (rad, rad, m) and ``tip`` (m, world) are read from the simulator at the end; ``error``
    is ``|tip - target|`` (m). When the move was refused (unreachable target) ``ok`` is False,
    ``q`` is the unchanged pose and ``response`` is None.
    """

    ok: bool
    message: str
    q: np.ndarray
    tip: np.ndarray
    error: float
    target: np.ndarray
    response: Response | None = None


@dataclass(frozen=True)
class SpecCheck:
    """One move judged against a :class:`Specification`; ``ok`` when every item passes."""

    settling_time: float
    overshoot: float
    tip_error: float
    peak_effort_ratio: float
    joint_limit_excess: float
    ok: bool


@dataclass(frozen=True)
class Specification:
    """The control specification: a ``move`` (m) of the tip settles into ``tolerance`` (m) within
    ``settling_time`` (s of simulated time) with at most ``overshoot`` (fraction of the move), no
    joint past its limit and no effort past its actuator's limit.

    >>> SPEC
    Specification(move=0.1, tolerance=0.0001, settling_time=0.6, overshoot=0.02)
    """

    move: float = 0.1
    tolerance: float = 1e-4
    settling_time: float = 0.6
    overshoot: float = 0.02

    def check(self, response: Response, p_target, p_start=None, params: RCMParams | None = None) -> SpecCheck:
        """Judge a logged move toward ``p_target`` (m, world) by :func:`tip_metrics`, the joint
        limits of ``params`` and ``response.peak_effort_ratio``."""
        params = default(params, RCMParams, "params", "Specification.check")
        m = tip_metrics(response.t, response.tip, p_target, p_start, self.tolerance)
        limits = params.limits
        excess = float(np.max(np.maximum(limits[:, 0] - response.q, response.q - limits[:, 1])))
        ratio = float(response.peak_effort_ratio.max())
        error = float(np.linalg.norm(response.tip[-1] - np.asarray(p_target, dtype=float)))
        ok = (m.settling_time <= self.settling_time and m.overshoot <= self.overshoot and ratio <= 1.0
              and excess <= 1e-6)
        return SpecCheck(m.settling_time, m.overshoot, error, ratio, excess, bool(ok))


#: The specification of issue 7: 0.1 m in 0.6 s to 0.1 mm, overshoot at most 2 %.
SPEC = Specification()


#: How many draws in a row :func:`random_moves` makes for one move before it gives up.
MOVE_TRIES = 10_000


def random_moves(n: int, seed: int, length: float = SPEC.move, min_height: float = 0.03,
                 params: RCMParams | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` seeded tip moves ``(q_start, p_target)`` of ``length`` (m) within the workspace.

    Start poses are drawn uniformly a little inside the joint limits; the direction uniformly on
    the sphere; both ends stay ``min_height`` (m) above the table top (z = 0) and the target is
    reachable by :func:`rcm_edu.ik`. Raises :class:`~rcm_edu.errors.InputError` when
    :data:`MOVE_TRIES` draws in a row give no such move (a ``length`` the workspace cannot hold).

    >>> [(q.shape, round(float(np.linalg.norm(p - tip_position(q))), 6)) for q, p in random_moves(2, seed=0)]
    [((3,), 0.1), ((3,), 0.1)]
    """
    params = default(params, RCMParams, "params", "random_moves")
    rng = np.random.default_rng(seed)
    lim = params.limits
    margin = np.array([0.3, 0.05, 0.05])
    out = []
    misses = 0
    while len(out) < n:
        if misses == MOVE_TRIES:
            raise InputError(
                f"random_moves found only {len(out)} of {n} moves of length {length:.3f} m: {MOVE_TRIES} draws "
                f"in a row left the table's {min_height:.3f} m margin or the workspace (the tip stays "
                f"{params.d_limits[0]:.3f} to {params.d_limits[1]:.3f} m from the remote centre)"
            )
        misses += 1
        q0 = rng.uniform(lim[:, 0] + margin, lim[:, 1] - margin)
        u = rng.normal(size=3)
        p0 = tip_position(q0, params)
        p1 = p0 + length * u / np.linalg.norm(u)
        if min(p0[2], p1[2]) < min_height:
            continue
        try:
            ik(p1, params, q_ref=q0)
        except UnreachableError:
            continue
        misses = 0
        out.append((q0, p1))
    return out
