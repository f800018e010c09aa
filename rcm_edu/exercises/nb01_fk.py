"""Checkers for ``notebooks/01_fk.ipynb``: forward kinematics: rotations, the tip pose, the needle axis.

Each takes the student's function and returns a :class:`~rcm_edu.exercises.CheckResult` (see :mod:`rcm_edu.exercises`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..kinematics import fk
from ..params import RCMParams
from .core import CheckResult, q_label, random_poses, run_cases


def check_is_rotation(student_is_rotation: Callable[[np.ndarray], bool]) -> CheckResult:
    """Exercise 1.1: ``student_is_rotation(R)`` says whether a 3x3 matrix is a rotation.

    Cases: rotations from the FK, the seed's printed ``A_B T`` block, a reflection
    (``det = -1``), a scaled rotation and a shear.

    >>> check_is_rotation(lambda R: bool(np.allclose(R.T @ R, np.eye(3))))
    FAIL check_is_rotation: 1 of 6 cases fail (tolerance exact answer)
      - a reflection (det R = -1): answered True, should be False
    """
    R_ok = fk([0.4, -0.9, 0.2])[:3, :3]
    c2, s2, s1 = np.cos(-0.8), np.sin(-0.8), np.sin(0.3)
    seed = np.array([[c2, -s2, 0], [0, 0, 2], [-s1, -c2, 0]])
    cases = [
        ("a rotation from fk", R_ok, True),
        ("the identity", np.eye(3), True),
        ("the seed's printed A_B T block", seed, False),
        ("a reflection (det R = -1)", R_ok @ np.diag([1, 1, -1]), False),
        ("a rotation scaled by 1.01", 1.01 * R_ok, False),
        ("a shear", np.array([[1, 0.1, 0], [0, 1, 0], [0, 0, 1.0]]), False),
    ]

    def case(R, want):
        got = bool(student_is_rotation(R.copy()))
        return None if got == want else f"answered {got}, should be {want}"

    return run_cases("check_is_rotation", [(label, lambda R=R, w=w: case(R, w)) for label, R, w in cases],
                     "exact answer")


def check_fk(student_fk: Callable[[np.ndarray, float], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 1.2: ``student_fk(q, l1)`` returns ``W_C T`` (4x4) for one pose.

    A failure says which part is wrong: a block that is no rotation (the seed's printed ``A_B T``), the orientation
    only, or the tip only (by how much).

    >>> check_fk(lambda q, l1: fk(q, RCMParams(l1=l1)))
    PASS check_fk: all 200 cases within 1e-09 per entry
    >>> tip_from_the_table = lambda q, l1: fk(q, RCMParams(l1=l1)) - np.outer(np.eye(4)[2], [0, 0, 0, l1])
    >>> print(check_fk(tip_from_the_table).failures[0].split(": ", 2)[2])
    largest entry error 0.3: the orientation is right, the tip is 300.0 mm off
    """
    params = RCMParams()

    def case(q):
        got = np.asarray(student_fk(q.copy(), params.l1), dtype=float)
        if got.shape != (4, 4):
            return f"{q_label(q)}: answered shape {got.shape}, should be (4, 4)"
        want = fk(q, params)
        err = np.abs(got - want).max()
        if err < 1e-9:
            return None
        return f"{q_label(q)}: largest entry error {err:.3g}: {_what_the_pose_misses(got, want)}"

    poses = random_poses(n, params, seed=11)
    return run_cases("check_fk", [(f"case {i}", lambda q=q: case(q)) for i, q in enumerate(poses)], "1e-09 per entry")


def _what_the_pose_misses(got: np.ndarray, want: np.ndarray) -> str:
    """Which part of a wrong ``W_C T`` is wrong: a block that is no rotation, the orientation, the tip, the last row."""
    R = got[:3, :3]
    if not np.all(np.isfinite(got)):
        return "the matrix is not finite"
    if not np.allclose(got[3], [0, 0, 0, 1], atol=1e-9):
        return "the last row of a homogeneous transform is (0, 0, 0, 1)"
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or abs(np.linalg.det(R) - 1) > 1e-9:
        return ("its rotation block is no rotation (R^T R != I or det R != 1), as with the seed's printed A_B T: "
                "test each factor with is_rotation")
    tip_off = float(np.linalg.norm(got[:3, 3] - want[:3, 3]))
    if np.abs(R - want[:3, :3]).max() < 1e-9:
        return f"the orientation is right, the tip is {1e3 * tip_off:.1f} mm off"
    if tip_off < 1e-9:
        return "the tip is right, the orientation is not (frame C's axes: z along the needle)"
    return f"the tip is {1e3 * tip_off:.1f} mm off and the orientation is wrong"


def check_axis_distance(student_distance: Callable[[np.ndarray, np.ndarray], float], n: int = 200) -> CheckResult:
    """Exercise 1.3: ``student_distance(T, c)``: distance (m) from point ``c`` to the line through
    frame ``T``'s origin along its z axis.

    Cases on FK poses: the remote centre itself (distance 0) and points placed by construction at a
    known distance from the line, ``c = o + s z + r (cos phi x + sin phi y)`` with frame T's axes
    ``x, y, z``: ``s`` anywhere along the line (behind and past the tip), ``r`` from 0 to 50 mm and
    ``phi`` all round it. So the component along one axis, or the distance to the tip, fails.

    >>> check_axis_distance(lambda T, c: float(np.linalg.norm(np.cross(c - T[:3, 3], T[:3, 2]))))
    PASS check_axis_distance: all 200 cases within 1e-09 m
    >>> along_x = check_axis_distance(lambda T, c: abs(float((c - T[:3, 3]) @ T[:3, 0])))
    >>> print(along_x.failures[0].split(": ", 2)[2])
    answered 4.5 mm, should be 4.8 mm: that is the offset along frame C's x alone; \
the distance to a line counts every direction perpendicular to it
    """
    params = RCMParams()
    rng = np.random.default_rng(13)
    poses = random_poses(n, params, seed=12)

    def case(q, along, off, phi):
        T = fk(q, params)
        x, y, z, o = T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3]
        c = o + along * z + off * (np.cos(phi) * x + np.sin(phi) * y)
        got = float(student_distance(T.copy(), c.copy()))
        if abs(got - off) < 1e-9:
            return None
        text = f"answered {1e3 * got:.1f} mm, should be {1e3 * off:.1f} mm"
        for wrong, what in ((abs(off * np.cos(phi)), "the offset along frame C's x alone"),
                            (abs(off * np.sin(phi)), "the offset along frame C's y alone"),
                            (np.hypot(along, off), "the distance to the frame's origin (the tip), not to the line"),
                            (abs(along), "the distance along the line, not from it")):
            if abs(got - wrong) < 1e-9:
                text += f": that is {what}"
                if "alone" in what:
                    text += "; the distance to a line counts every direction perpendicular to it"
                break
        return text

    cases = []
    for i, q in enumerate(poses):
        if i % 4 == 0:  # the remote centre: d behind the tip, on the line
            along, off, label = -q[2], 0.0, "the remote centre"
        else:
            along = float(rng.uniform(-0.5, 0.2))
            off = 0.0 if i % 4 == 1 else float(rng.uniform(0.001, 0.05))
            label = f"a point {1e3 * off:.1f} mm off the line, {1e3 * along:+.1f} mm along it"
        phi = float(rng.uniform(0.0, 2 * np.pi))
        cases.append((f"case {i}: {q_label(q)}, {label}", lambda q=q, s=along, r=off, a=phi: case(q, s, r, a)))
    return run_cases("check_axis_distance", cases, "1e-09 m")


# -- the package's answers, with the exercises' signatures


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_is_rotation": lambda R: bool(np.allclose(np.asarray(R).T @ R, np.eye(3), atol=1e-9)
                                        and abs(np.linalg.det(R) - 1) < 1e-9),
    "check_fk": lambda q, l1: fk(q, RCMParams(l1=l1)),
    "check_axis_distance": lambda T, c: float(np.linalg.norm(np.cross(np.asarray(c) - T[:3, 3], T[:3, 2]))),
}

__all__ = ["check_axis_distance", "check_fk", "check_is_rotation"]
