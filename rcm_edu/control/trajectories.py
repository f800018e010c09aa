"""Time scalings and trajectories: quintic, synchronised trapezoidal velocity, Cartesian straight line.

A trajectory is what a controller follows: ``traj(t) -> (q, qd, qdd)`` in (rad, rad/s, rad/s^2; m, m/s,
m/s^2), joint order ``q = (theta1, theta2, d)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..errors import InputError, UnreachableError
from ..kinematics import ik, jacobian, tip_position
from ..params import RCMParams
from ..validation import as_vectors, default, real, real_array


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
