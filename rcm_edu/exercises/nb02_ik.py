"""Checkers for ``notebooks/02_ik.ipynb``: inverse kinematics and the Jacobian.

Each takes the student's function and returns a :class:`~rcm_edu.exercises.CheckResult` (see :mod:`rcm_edu.exercises`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..kinematics import jacobian, tip_position
from ..params import JOINT_NAMES, RCMParams
from .core import CheckResult, p_label, q_label, random_poses, run_cases


def _branch_note(q: np.ndarray) -> str:
    """Why a joint vector that puts the tip right is still not this robot's answer (its limits, its branch)."""
    if q[2] < 0:
        return ("d < 0: the branch (theta1 + 180 deg, theta2 -> -theta2, d -> -d) reaches the same point with the "
                "needle reversed through the remote centre; insertion is a distance, d > 0")
    if np.cos(q[1]) < 0:
        return ("cos theta2 < 0: the other branch (theta1 + 180 deg, theta2 -> 180 deg - theta2) tips the needle "
                "past the vertical, which motor B's limits exclude")
    if not -np.pi <= q[0] <= np.pi:
        return "theta1 is a whole turn off: the same pose as theta1 wrapped into [-180, 180] deg, outside the limits"
    return "outside the joint limits"


def check_ik(student_ik: Callable[[np.ndarray, float], np.ndarray], n: int = 400) -> CheckResult:
    """Exercise 2.1: ``student_ik(p, l1)`` returns ``q`` that puts the tip at ``p`` (one target), within
    the joint limits of :class:`~rcm_edu.params.RCMParams`.

    Targets cover every quadrant of the workspace; a case fails when the tip of the answer
    misses ``p`` by more than 1e-9 m, or when it hits ``p`` from outside the limits: the other
    branch (``cos theta2 < 0``, e.g. theta2 = 237 deg), a negative insertion ``d``, theta1 a turn off.
    The seed's ``atan(y/x)`` fails about half of them.

    >>> from rcm_edu import ik
    >>> check_ik(lambda p, l1: ik(p))
    PASS check_ik: all 400 cases within 1e-09 m
    >>> seed_ik = lambda p, l1: np.array([np.arctan(p[1] / p[0]), *ik(p)[1:]])
    >>> print(check_ik(seed_ik).failures[0])
    case 0: p = (+0.049, -0.245, +0.079) m: the tip lands 0.500 m away
    >>> other_branch = lambda p, l1: ik(p) + [np.pi, 0, 0] - [0, 2 * ik(p)[1] - np.pi, 0]
    >>> print(check_ik(other_branch).failures[0].split(": ", 2)[2])
    the tip is right, but theta2 = 221.5 deg is outside [-90.0, -10.0] deg: cos theta2 < 0: the other branch \
(theta1 + 180 deg, theta2 -> 180 deg - theta2) tips the needle past the vertical, which motor B's limits exclude
    """
    params = RCMParams()
    targets = tip_position(random_poses(n, params, seed=21), params)
    lim = params.limits

    def case(p):
        q = np.asarray(student_ik(p.copy(), params.l1), dtype=float)
        if q.shape != (3,):
            return f"{p_label(p)}: answered shape {q.shape}, should be (3,)"
        miss = float(np.linalg.norm(tip_position(q, params) - p))
        if not miss < 1e-9:
            return f"{p_label(p)}: the tip lands {miss:.3f} m away"
        outside = (q < lim[:, 0] - 1e-9) | (q > lim[:, 1] + 1e-9)
        if not outside.any():
            return None
        # Name the joint that shows the branch: d < 0 first, then cos theta2 < 0, then whatever is outside.
        j = 2 if q[2] < 0 else 1 if np.cos(q[1]) < 0 else int(np.argmax(outside))
        scale, unit = (1e3, "mm") if j == 2 else (180 / np.pi, "deg")
        value = (f"{JOINT_NAMES[j]} = {scale * q[j]:.1f} {unit} is outside [{scale * lim[j, 0]:.1f}, "
                 f"{scale * lim[j, 1]:.1f}] {unit}")
        return f"{p_label(p)}: the tip is right, but {value}: {_branch_note(q)}"

    return run_cases("check_ik", [(f"case {i}", lambda p=p: case(p)) for i, p in enumerate(targets)], "1e-09 m")


#: A hand-derived Jacobian of this robot agrees with the package's to rounding (about 1e-16 per entry); central finite
#: differences at best to about 5e-13 (rounding against truncation, whatever the step): the tolerance lies between.
JACOBIAN_TOLERANCE = 1e-13


def check_jacobian(student_jacobian: Callable[[np.ndarray], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 2.2: ``student_jacobian(q)`` returns the 3x3 tip Jacobian ``d tip / d q``, derived by hand.

    The tolerance, 1e-13 per entry, is what a hand-derived formula meets (rounding only, about
    1e-16) and what central finite differences cannot (at best about 5e-13, whatever the step): the
    exercise asks for the derivative, and a failure within 1e-5 says it looks like a difference quotient.

    >>> check_jacobian(lambda q: jacobian(q))
    PASS check_jacobian: all 200 cases within 1e-13 per entry
    >>> h = 1e-3
    >>> central = lambda q: np.column_stack([(tip_position(q + e) - tip_position(q - e)) / (2 * h)
    ...                                      for e in h * np.eye(3)])
    >>> print(check_jacobian(central).failures[0].split(": ", 2)[2])
    column d/d theta2 off by 1.02e-08: agrees only as far as a finite difference does; the exercise asks for the \
derivative itself, by hand (exact up to rounding)
    """
    params = RCMParams()

    def case(q):
        got = np.asarray(student_jacobian(q.copy()), dtype=float)
        if got.shape != (3, 3):
            return f"{q_label(q)}: answered shape {got.shape}, should be (3, 3)"
        want = jacobian(q, params)
        err = np.abs(got - want)
        if err.max() < JACOBIAN_TOLERANCE:
            return None
        column = int(np.argmax(err.max(axis=0)))
        text = f"{q_label(q)}: column d/d {JOINT_NAMES[column]} off by {err.max():.3g}"
        if np.abs(got.T - want).max() < JACOBIAN_TOLERANCE:
            text += ": the transpose (rows are the tip's x, y, z; columns the joints)"
        elif err.max() < 1e-5:
            text += (": agrees only as far as a finite difference does; the exercise asks for the derivative "
                     "itself, by hand (exact up to rounding)")
        return text

    poses = random_poses(n, params, seed=22)
    return run_cases("check_jacobian", [(f"case {i}", lambda q=q: case(q)) for i, q in enumerate(poses)],
                "1e-13 per entry")


# -- the package's answers, with the exercises' signatures


def _ik_answer(p, l1):
    from ..kinematics import ik

    return ik(p, RCMParams(l1=l1))


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_ik": _ik_answer,
    "check_jacobian": lambda q: jacobian(q),
}

__all__ = ["check_ik", "check_jacobian"]
