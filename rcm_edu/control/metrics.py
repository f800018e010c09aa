"""Step-response metrics from logged ``(t, y)``, and the logs themselves: :class:`Response` (a controlled
motion, one row per physics step) and :class:`MoveResult` (what a tip move did).

Times in s from the log's start; every figure in its signal's unit (rad, m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..validation import as_vectors, real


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
    tol = real(tol, "tol", low=0.0, low_open=True, unit="(the error's unit)")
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
        The tip in the world, m: forward kinematics of the logged joints (``RCMSim`` also samples PyBullet's
        tip link as an independent check: :class:`rcm_edu.motion.SimResponse`).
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
