"""Checkers for ``notebooks/06_learned_ik.ipynb``: the learned IK: encodings, the task error.

Each takes the student's function and returns a :class:`~rcm_edu.exercises.CheckResult` (see :mod:`rcm_edu.exercises`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..kinematics import tip_position
from ..params import RCMParams
from .core import CheckResult, p_label, q_label, random_poses, run_cases


def _vector(x, size: int, what: str) -> np.ndarray:
    got = np.asarray(x, dtype=float)
    if got.shape != (size,):
        raise ValueError(f"{what} has shape {got.shape}, should be ({size},)")
    return got


def check_encode_joints(student_encode: Callable[[np.ndarray], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 6.1: ``student_encode(q)`` turns one pose ``(theta1, theta2, d)`` (rad, rad, m) into the
    network's targets ``(sin theta1, cos theta1, theta2, d)``.

    Cases: poses over the joint limits, a band around the seam theta1 = +-pi, and the seam
    itself (theta1 = +pi and -pi are one pose and must get one encoding).

    >>> check_encode_joints(lambda q: np.array([np.sin(q[0]), np.cos(q[0]), q[1], q[2]]))
    PASS check_encode_joints: all 201 cases within 1e-12 per entry
    >>> print(check_encode_joints(lambda q: np.array([q[0], 0.0, q[1], q[2]])).failures[0])  # theta1 itself
    theta1 = +pi and -pi (one pose): the two encodings differ by 6.28
    """
    from ..learn import encode_joints

    params = RCMParams()
    poses = random_poses(n, params, seed=61)
    poses[: n // 4, 0] = np.pi - np.random.default_rng(62).uniform(-0.05, 0.05, n // 4)  # near the seam
    poses[: n // 4, 0] = (poses[: n // 4, 0] + np.pi) % (2 * np.pi) - np.pi

    def seam():
        q = np.array([np.pi, -1.0, 0.2])
        a, b = (_vector(student_encode(x), 4, "the encoding") for x in (q, q * [-1, 1, 1]))
        gap = float(np.abs(a - b).max())
        return None if gap < 1e-12 else f"the two encodings differ by {gap:.3g}"

    def case(q):
        got = _vector(student_encode(q.copy()), 4, "the encoding")
        err = float(np.abs(got - encode_joints(q)).max())
        return None if err < 1e-12 else f"{q_label(q)}: largest entry error {err:.3g}"

    cases = [("theta1 = +pi and -pi (one pose)", seam)]
    cases += [(f"case {i}", lambda q=q: case(q)) for i, q in enumerate(poses)]
    return run_cases("check_encode_joints", cases, "1e-12 per entry")


def check_decode_joints(student_decode: Callable[[np.ndarray], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 6.2: ``student_decode(y)`` turns one network output ``(s, c, theta2, d)`` back into
    ``(theta1, theta2, d)`` (rad, rad, m), theta1 in [-pi, pi].

    Cases: encodings of poses in every quadrant of theta1 with ``(s, c)`` scaled by 0.5 to 1.5,
    as a network's output is never exactly on the unit circle.

    >>> check_decode_joints(lambda y: np.array([np.arctan2(y[0], y[1]), y[2], y[3]]))
    PASS check_decode_joints: all 200 cases within 1e-12 rad or m
    >>> check_decode_joints(lambda y: np.array([np.arcsin(y[0]), y[2], y[3]])).ok
    False
    """
    from ..learn import decode_joints, encode_joints

    params = RCMParams()
    rng = np.random.default_rng(63)
    outputs = encode_joints(random_poses(n, params, seed=64))
    outputs[:, :2] *= rng.uniform(0.5, 1.5, size=(n, 1))

    def case(y):
        got = _vector(student_decode(y.copy()), 3, "the decoded pose")
        want = decode_joints(y)
        err = np.abs(got - want)
        if err.max() < 1e-12:
            return None
        j = int(np.argmax(err))
        unit = "m" if j == 2 else "rad"
        return (f"y = ({y[0]:+.3f}, {y[1]:+.3f}, {y[2]:+.3f}, {y[3]:.3f}): {('theta1', 'theta2', 'd')[j]} "
                f"answered {got[j]:+.3f} {unit}, should be {want[j]:+.3f} {unit}")

    return run_cases("check_decode_joints", [(f"case {i}", lambda y=y: case(y)) for i, y in enumerate(outputs)],
                "1e-12 rad or m")


def check_task_error(student_task_error: Callable[[np.ndarray, np.ndarray, float], float], n: int = 200) -> CheckResult:
    """Exercise 6.3: ``student_task_error(q_pred, p, l1)`` returns the distance (m) from the tip at the
    predicted pose ``q_pred`` (rad, rad, m) to the target ``p`` (m, world frame).

    Cases: predictions off the true pose by errors like a network's (a degree, a few mm);
    every fourth one also turned a whole turn in theta1, which moves the tip not at all.

    >>> from rcm_edu.kinematics import tip_position
    >>> check_task_error(lambda q, p, l1: np.linalg.norm(tip_position(q, RCMParams(l1=l1)) - p))
    PASS check_task_error: all 200 cases within 1e-09 m
    >>> from rcm_edu import ik
    >>> check_task_error(lambda q, p, l1: np.linalg.norm(q - ik(p))).ok  # a joint-space error
    False
    """
    from ..learn import task_errors

    params = RCMParams()
    rng = np.random.default_rng(65)
    q_true = random_poses(n, params, seed=66)
    targets = tip_position(q_true, params)
    q_pred = q_true + rng.normal(0.0, [0.02, 0.02, 0.003], size=(n, 3))
    q_pred[::4, 0] += 2 * np.pi * rng.choice([-1.0, 1.0], size=len(q_pred[::4]))

    def case(q, p):
        want = float(task_errors(q, p, params))
        got = float(np.asarray(student_task_error(q.copy(), p.copy(), params.l1), dtype=float))
        if abs(got - want) < 1e-9:
            return None
        return f"{q_label(q)}, {p_label(p)}: answered {got:.3g} m, should be {want:.3g} m"

    cases = [(f"case {i}", lambda q=q, p=p: case(q, p)) for i, (q, p) in enumerate(zip(q_pred, targets, strict=True))]
    return run_cases("check_task_error", cases, "1e-09 m")


# -- the package's answers, with the exercises' signatures


def _learn(name: str) -> Callable:
    def answer(*args):
        from .. import learn

        return getattr(learn, name)(*args)

    return answer


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_encode_joints": _learn("encode_joints"),
    "check_decode_joints": _learn("decode_joints"),
    "check_task_error": lambda q, p, l1: float(_learn("task_errors")(q, p, RCMParams(l1=l1))),
}

__all__ = ["check_decode_joints", "check_encode_joints", "check_task_error"]
