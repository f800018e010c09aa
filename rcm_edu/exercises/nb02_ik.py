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


#: Exercise 2.3's limits: motor B may tip the needle past the vertical, to 150 deg below the horizontal (theta1 and d
#: as the robot's). Exercise-local: :class:`~rcm_edu.params.RCMParams` keeps ``cos theta2 >= 0``, the robot's contract.
WIDE_THETA2_LIMITS = (np.radians(-150.0), np.radians(-10.0))


def _wrap(angle: float) -> float:
    """``angle`` wrapped into [-pi, pi)."""
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def _all_branches(p: np.ndarray, l1: float, limits: np.ndarray) -> list[np.ndarray]:
    """Every ``q`` within ``limits`` that puts the tip at ``p`` (off the vertical axis): the checker's own count.

    With ``d > 0`` the tip fixes ``d``, ``sin theta2`` and ``|cos theta2| = rho / d``; the sign of ``cos theta2`` picks
    the branch, and ``theta1`` follows from ``(x, y) = -d cos theta2 (cos theta1, sin theta1)``.
    """
    x, y, z = p
    rho, d = np.hypot(x, y), float(np.linalg.norm(p - [0.0, 0.0, l1]))
    found = []
    for sign in (1.0, -1.0):  # cos theta2 > 0, then < 0
        theta2 = float(np.arctan2(z - l1, sign * rho))
        theta1 = float(np.arctan2(-sign * y, -sign * x))
        for turn in (-2 * np.pi, 0.0, 2 * np.pi):
            q = np.array([theta1 + turn, theta2, d])
            if np.all(q >= limits[:, 0] - 1e-9) and np.all(q <= limits[:, 1] + 1e-9):
                found.append(q)
    return found


def _same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    return abs(_wrap(a[0] - b[0])) < 1e-7 and abs(a[1] - b[1]) < 1e-7 and abs(a[2] - b[2]) < 1e-9


def _outside_note(q: np.ndarray, limits: np.ndarray) -> str | None:
    """Which joint of ``q`` is outside ``limits``, by how much and the likely reason; None when ``q`` is inside."""
    outside = (q < limits[:, 0] - 1e-9) | (q > limits[:, 1] + 1e-9)
    if not outside.any():
        return None
    j = int(np.argmax(outside))
    scale, unit = (1e3, "mm") if j == 2 else (180 / np.pi, "deg")
    text = (f"{JOINT_NAMES[j]} = {scale * q[j]:.1f} {unit} is outside [{scale * limits[j, 0]:.1f}, "
            f"{scale * limits[j, 1]:.1f}] {unit}")
    if j == 0:
        text += ": wrap theta1 + 180 deg back into [-180, 180] deg"
    elif j == 1 and -np.pi / 2 <= _wrap(q[1]) <= np.pi / 2 and limits[1, 1] < -np.pi / 2:
        text += ": that is the branch cos theta2 > 0, which these limits exclude"
    elif j == 1 and limits[1, 0] <= _wrap(q[1]) <= limits[1, 1]:
        text += f" (it is {scale * _wrap(q[1]):.1f} deg a turn away: wrap it)"
    elif j == 1:
        text += ": return only the branches the limits allow"
    elif q[2] < 0:
        text += ": insertion is a distance, d > 0"
    else:
        text += ": the target is out of the needle's reach, so no row is the answer"
    return text


def _deg_label(q: np.ndarray) -> str:
    return f"(theta1, theta2, d) = ({np.degrees(q[0]):+.1f} deg, {np.degrees(q[1]):+.1f} deg, {q[2]:.3f} m)"


def check_ik_branches(student_branches: Callable[[np.ndarray, float, np.ndarray], np.ndarray],
                      n: int = 300) -> CheckResult:
    """Exercise 2.3: ``student_branches(p, l1, limits)`` returns every joint vector ``q`` (one per row, any order,
    shape (k, 3); k = 0 when there is none) that puts the tip at ``p`` (world frame, m) within ``limits`` (3x2: rad,
    rad, m, one row (low, high) per joint).

    Graded by what the answer achieves, not by one formula: each row must put the tip on ``p`` (1e-9 m) and lie within
    the limits, no pose may come twice, and every solution must be there. The limits are the robot's, the wide
    :data:`WIDE_THETA2_LIMITS` (theta2 from -150 to -10 deg: two branches where theta2 is below -30 deg, one above),
    and limits that exclude the usual branch (theta2 from -170 to -95 deg), on targets off the vertical axis, and a few
    out of reach (no solution).

    >>> from rcm_edu import ik
    >>> only_one = lambda p, l1, limits: [ik(p, RCMParams(l1=l1))]
    >>> print(check_ik_branches(only_one).failures[0])
    case 0: p = (+0.054, -0.271, +0.112) m, theta2 limits [-150, -10] deg: found 1 of the 2 solutions: missing \
(theta1, theta2, d) = (-78.8 deg, -145.8 deg, 0.334 m), the branch cos theta2 < 0 (the needle past the vertical), \
which these limits allow
    """
    params = RCMParams()
    rng = np.random.default_rng(23)
    robot = params.limits
    wide = robot.copy()
    wide[1] = WIDE_THETA2_LIMITS
    flipped = robot.copy()
    flipped[1] = np.radians([-170.0, -95.0])
    sets = ((wide, "[-150, -10]"), (robot, "[-90, -10]"), (flipped, "[-170, -95]"))

    def case(p, limits):
        want = _all_branches(p, params.l1, limits)
        got = np.asarray(student_branches(p.copy(), params.l1, limits.copy()), dtype=float)
        if got.size == 0:
            got = got.reshape(0, 3)
        if got.ndim != 2 or got.shape[1] != 3:
            return f"answered shape {got.shape}, should be (k, 3): one row (theta1, theta2, d) per solution"
        matched = []
        for q in got:
            miss = float(np.linalg.norm(tip_position(q, params) - p)) if np.all(np.isfinite(q)) else np.inf
            if not miss < 1e-9:
                return f"the row {_deg_label(q)} puts the tip {miss:.3g} m away"
            note = _outside_note(q, limits)
            if note is not None:
                return f"the row {_deg_label(q)} reaches the tip, but {note}"
            twin = next((k for k, w in enumerate(want) if _same_pose(q, w)), None)
            if twin in matched:
                return f"the solution {_deg_label(q)} comes twice"
            matched.append(twin)
        missing = [w for k, w in enumerate(want) if k not in matched]
        if not missing:
            return None
        w = missing[0]
        which = ("cos theta2 < 0 (the needle past the vertical)" if np.cos(w[1]) < 0 else
                 "cos theta2 > 0 (the usual one)")
        return (f"found {len(got)} of the {len(want)} solutions: missing {_deg_label(w)}, the branch {which}, "
                f"which these limits allow")

    cases = []
    poses = random_poses(n, params, seed=21)
    poses[:, 1] = rng.uniform(np.radians(-89.0), np.radians(-10.0), n)  # off the vertical, where theta1 is free
    targets = tip_position(poses, params)
    for i, p in enumerate(targets):
        if i % 25 == 24:  # out of reach: beyond the stroke
            p = params.remote_centre + (p - params.remote_centre) * 0.5 / np.linalg.norm(p - params.remote_centre)
        limits, text = sets[i % 3]
        cases.append((f"case {i}: {p_label(p)}, theta2 limits {text} deg", lambda p=p, lim=limits: case(p, lim)))
    return run_cases("check_ik_branches", cases, "1e-09 m")


# -- the package's answers, with the exercises' signatures


def _ik_answer(p, l1):
    from ..kinematics import ik

    return ik(p, RCMParams(l1=l1))


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_ik": _ik_answer,
    "check_jacobian": lambda q: jacobian(q),
    "check_ik_branches": lambda p, l1, limits: np.array(_all_branches(np.asarray(p, dtype=float), l1,
                                                                      np.asarray(limits, dtype=float))).reshape(-1, 3),
}

__all__ = ["check_ik", "check_ik_branches", "check_jacobian"]
