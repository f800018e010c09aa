"""The control specification a move is judged by, its verdict, and seeded moves to judge it on.

Tip moves in the world frame (m); times in s of simulated time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, UnreachableError
from ..kinematics import ik, tip_position
from ..params import RCMParams
from ..validation import default
from .metrics import Response, tip_metrics


@dataclass(frozen=True)
class SpecResult:
    """One move judged against a :class:`Specification`: ``ok`` when every item passes, and a
    ``message`` naming the items that fail (with their values and bounds).

    Times in s, ``overshoot`` a fraction of the move, ``tip_error`` and ``joint_limit_excess`` in
    the joints' and tip's units (m; rad for a revolute joint past its limit), ``peak_effort_ratio``
    the largest ``|tau| / limit``.
    """

    ok: bool
    message: str
    settling_time: float
    overshoot: float
    tip_error: float
    peak_effort_ratio: float
    joint_limit_excess: float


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

    def check(self, response: Response, p_target, p_start=None, params: RCMParams | None = None) -> SpecResult:
        """Judge a logged move toward ``p_target`` (m, world) by :func:`tip_metrics`, the joint
        limits of ``params`` and ``response.peak_effort_ratio``."""
        params = default(params, RCMParams, "params", "Specification.check")
        m = tip_metrics(response.t, response.tip, p_target, p_start, self.tolerance)
        limits = params.limits
        excess = float(np.max(np.maximum(limits[:, 0] - response.q, response.q - limits[:, 1])))
        ratio = float(response.peak_effort_ratio.max())
        error = float(np.linalg.norm(response.tip[-1] - np.asarray(p_target, dtype=float)))
        failures = []
        if not m.settling_time <= self.settling_time:
            failures.append(f"settles in {m.settling_time:.3f} s, more than {self.settling_time} s")
        if not m.overshoot <= self.overshoot:
            failures.append(f"overshoots by {100 * m.overshoot:.2f} %, more than {100 * self.overshoot:g} %")
        if not ratio <= 1.0:
            failures.append(f"asks for {ratio:.3f} times an actuator's effort limit")
        if not excess <= 1e-6:
            failures.append(f"leaves a joint's limit by {excess:.2e} (rad or m)")
        message = "meets the specification" if not failures else "fails the specification: " + "; ".join(failures)
        return SpecResult(not failures, message, m.settling_time, m.overshoot, error, ratio, excess)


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
