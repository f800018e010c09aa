"""Checkers for ``notebooks/06_learned_ik.ipynb``: the learned IK: the workspace sampler, encodings, the task error.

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


#: Samples :func:`check_workspace_sampler` draws, and the Kolmogorov-Smirnov distance it allows: the critical
#: value at the 1e-4 level for that many samples, ``sqrt(ln(2 / 1e-4) / (2 n))``, about 0.016.
SAMPLER_DRAWS = 20_000
KS_LIMIT = float(np.sqrt(np.log(2 / 1e-4) / (2 * SAMPLER_DRAWS)))


def ks_distance(u: np.ndarray) -> float:
    """The Kolmogorov-Smirnov distance of the samples ``u`` from the uniform distribution on [0, 1].

    >>> round(ks_distance(np.array([0.1, 0.4, 0.6, 0.9])), 3)
    0.15
    """
    u = np.sort(np.asarray(u, dtype=float))
    n = len(u)
    ranks = np.arange(1, n + 1) / n
    return float(max(np.max(ranks - u), np.max(u - (ranks - 1 / n))))


def _sampler_readings(q: np.ndarray, lim: np.ndarray) -> dict[str, tuple[np.ndarray, tuple]]:
    """For each coordinate, its CDF under uniform-in-volume (should be uniform on [0, 1]) and under common mistakes."""
    (a1, b1), (a2, b2), (a3, b3) = lim
    t1, t2, d = q.T
    return {
        "theta1": ((t1 - a1) / (b1 - a1), ()),
        "theta2": ((np.sin(t2) - np.sin(a2)) / (np.sin(b2) - np.sin(a2)),
                   (("theta2 uniform between its limits: a band of elevation holds volume in proportion to cos theta2 "
                     "(dV = d^2 cos theta2 dd dtheta2 dtheta1), so sin theta2 must be uniform",
                     (t2 - a2) / (b2 - a2)),)),
        "d": ((d**3 - a3**3) / (b3**3 - a3**3),
              (("d uniform between its limits: that crowds the samples near the remote centre; a shell at d holds "
                "volume in proportion to d^2, so d^3 must be uniform", (d - a3) / (b3 - a3)),
               ("d^2 uniform: that is the density of a disc's area (r dr); a volume's is d^2 dd, so d^3 must be "
                "uniform", (d**2 - a3**2) / (b3**2 - a3**2)))),
    }


def check_workspace_sampler(student_sampler: Callable[[int, np.ndarray, np.random.Generator], np.ndarray]
                            ) -> CheckResult:
    """Exercise 6.1: ``student_sampler(n, limits, rng)`` returns ``n`` poses ``(theta1, theta2, d)`` (rad, rad, m),
    shape (n, 3), whose tips are uniform in the reachable volume; ``limits`` is (3, 2), the rows theta1, theta2, d,
    and ``rng`` a :class:`numpy.random.Generator` to draw from.

    Graded by the distribution, so any exact sampler passes (inverse CDF in any order, rejection sampling):
    :data:`SAMPLER_DRAWS` poses, all inside the limits; each coordinate's CDF under the uniform volume,
    ``(theta1 - a) / (b - a)``, ``(sin theta2 - sin a) / (sin b - sin a)``, ``(d^3 - a^3) / (b^3 - a^3)``,
    must be uniform on [0, 1] by the Kolmogorov-Smirnov distance (at most :data:`KS_LIMIT`); and the three must be
    independent (a chi-square over the 27 cells of their tertiles against the product of their own shares, at most
    52.4, the 1e-4 level of its 20 degrees of freedom).
    A failure names the mistake it matches (``d`` or ``theta2`` uniform, ``d^2`` uniform, one draw reused).

    >>> def by_inverse_cdf(n, limits, rng):
    ...     (a1, b1), (a2, b2), (a3, b3) = limits
    ...     return np.column_stack([rng.uniform(a1, b1, n), np.arcsin(rng.uniform(np.sin(a2), np.sin(b2), n)),
    ...                             np.cbrt(rng.uniform(a3**3, b3**3, n))])
    >>> check_workspace_sampler(by_inverse_cdf)
    PASS check_workspace_sampler: all 5 cases within KS distance 0.016, chi-square 52.4 (27 cells)
    >>> by_joints = lambda n, limits, rng: rng.uniform(limits[:, 0], limits[:, 1], size=(n, 3))
    >>> print(check_workspace_sampler(by_joints).failures[-1])
    d: KS distance 0.33 from the volume's distribution (at most 0.016): d uniform between its limits: that crowds \
the samples near the remote centre; a shell at d holds volume in proportion to d^2, so d^3 must be uniform
    """
    lim = RCMParams().limits
    n = SAMPLER_DRAWS
    drawn = []

    def draw():
        q = np.asarray(student_sampler(n, lim.copy(), np.random.default_rng(67)), dtype=float)
        if q.shape != (n, 3):
            return f"answered shape {q.shape}, should be ({n}, 3)"
        if not np.isfinite(q).all():
            return "some poses are not finite numbers"
        past = np.maximum(lim[:, 0] - q, q - lim[:, 1]).max(axis=0)
        if past.max() > 1e-12:
            k = int(np.argmax(past))
            return (f"{('theta1', 'theta2', 'd')[k]} leaves its limits by up to {past[k]:.3g}: every pose must be "
                    "reachable")
        drawn.append(q)
        return None

    def coordinate(name):
        if not drawn:
            return "no samples to judge (see above)"
        cdf, mistakes = _sampler_readings(drawn[0], lim)[name]
        distance = ks_distance(cdf)
        if distance <= KS_LIMIT:
            return None
        text = f"KS distance {distance:.2g} from the volume's distribution (at most {KS_LIMIT:.2g})"
        for what, reading in mistakes:
            if ks_distance(reading) <= KS_LIMIT:
                return f"{text}: {what}"
        return text

    def independence():
        if not drawn:
            return "no samples to judge (see above)"
        cdfs = [np.clip(_sampler_readings(drawn[0], lim)[k][0], 0, 1 - 1e-12) for k in ("theta1", "theta2", "d")]
        cells = np.floor(3 * np.array(cdfs)).astype(int)
        counts = np.bincount(cells[0] * 9 + cells[1] * 3 + cells[2], minlength=27).reshape(3, 3, 3)
        shares = [np.bincount(c, minlength=3) / n for c in cells]  # each coordinate's own tertile shares
        expected = n * np.einsum("i,j,k->ijk", *shares)  # independence: the product of the three
        chi2 = float(((counts - expected) ** 2 / np.maximum(expected, 1e-12)).sum())
        if chi2 <= 52.4:
            return None
        return (f"chi-square {chi2:.0f} over the 27 cells (at most 52.4): each coordinate is right on its own but they "
                "are not independent; draw a fresh uniform number for each (one draw reused?)")

    cases = [("drawing the poses", draw), ("independence", independence)]
    cases[1:1] = [(name, lambda name=name: coordinate(name)) for name in ("theta1", "theta2", "d")]
    return run_cases("check_workspace_sampler", cases, f"KS distance {KS_LIMIT:.2g}, chi-square 52.4 (27 cells)")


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


def _sampler_answer(n, limits, rng):
    """:func:`rcm_edu.learn.sample_workspace` on these limits, its seed drawn from ``rng``."""
    from ..learn import sample_workspace

    (a1, b1), (a2, b2), (a3, b3) = np.asarray(limits, dtype=float)
    params = RCMParams(theta1_limits=(a1, b1), theta2_limits=(a2, b2), d_limits=(a3, b3))
    return sample_workspace(n, params, seed=int(rng.integers(2**32))).q


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_workspace_sampler": _sampler_answer,
    "check_encode_joints": _learn("encode_joints"),
    "check_decode_joints": _learn("decode_joints"),
    "check_task_error": lambda q, p, l1: float(_learn("task_errors")(q, p, RCMParams(l1=l1))),
}

__all__ = ["check_decode_joints", "check_encode_joints", "check_task_error", "check_workspace_sampler"]
