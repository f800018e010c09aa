"""Kinematics benchmarks: batch and single-point ik, fk, tip_position and jacobian against the formulas
written by hand (numpy for a batch, :mod:`math` on floats for one point: no checks, no limits, no q_ref)."""

import math

import numpy as np

from rcm_edu import RCMParams, fk, ik, jacobian, tip_position

from .harness import accuracy_row, timing_row

P = RCMParams()


def hand_ik(p: np.ndarray, l1: float) -> np.ndarray:
    """The IK formula in bare numpy: no checks, no limits, no q_ref."""
    x, y, z = p[..., 0], p[..., 1], p[..., 2] - l1
    return np.stack([np.arctan2(-y, -x), np.arctan2(z, np.hypot(x, y)), np.sqrt(x * x + y * y + z * z)], axis=-1)


def scalar_ik(x: float, y: float, z: float, l1: float) -> tuple[float, float, float]:
    """The IK formula on floats: the least a one-point ik can cost in Python."""
    rho, dz = math.hypot(x, y), z - l1
    return math.atan2(-y, -x), math.atan2(dz, rho), math.sqrt(rho * rho + dz * dz)


def scalar_tip(t1: float, t2: float, d: float, l1: float) -> tuple[float, float, float]:
    c2 = d * math.cos(t2)
    return -c2 * math.cos(t1), -c2 * math.sin(t1), l1 + d * math.sin(t2)


def scalar_fk(t1: float, t2: float, d: float, l1: float) -> tuple[float, ...]:
    s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
    return (-s1, -s2 * c1, -c1 * c2, -c1 * c2 * d, c1, -s1 * s2, -s1 * c2, -s1 * c2 * d,
            0.0, -c2, s2, s2 * d + l1, 0.0, 0.0, 0.0, 1.0)


def scalar_jacobian(t1: float, t2: float, d: float) -> tuple[float, ...]:
    s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
    return (s1 * c2 * d, c1 * s2 * d, -c1 * c2, -c1 * c2 * d, s1 * s2 * d, -s1 * c2, 0.0, c2 * d, s2)


def rows():
    rng = np.random.default_rng(0)
    n = 1_000_000
    q = rng.uniform(P.limits[:, 0], P.limits[:, 1], size=(n, 3))
    p = tip_position(q, P)
    one, q_one = p[0].tolist(), q[0].tolist()
    scalar = "closed form on floats (math), one point"
    for ours, theirs in [(ik(one, P), scalar_ik(*one, P.l1)), (fk(q_one, P).ravel(), scalar_fk(*q_one, P.l1)),
                         (tip_position(q_one, P), scalar_tip(*q_one, P.l1)),
                         (jacobian(q_one, P).ravel(), scalar_jacobian(*q_one))]:
        assert np.allclose(ours, theirs, rtol=0, atol=1e-15), "a baseline must compute what it is compared with"
    out = [
        timing_row("kinematics", "ik, batch of 1,000,000 points (per point)", lambda: ik(p, P),
                   "same formula by hand in numpy", lambda: hand_ik(p, P.l1), unit_scale=1e9 / n, unit="ns",
                   repeat=5),
        timing_row("kinematics", "ik, one point per call (checks, limits, q_ref choice)", lambda: ik(one, P),
                   scalar, lambda: scalar_ik(*one, P.l1), unit_scale=1e6, unit="µs", repeat=7, number=20000,
                   note="goal: ratio <= 10"),
        timing_row("kinematics", "ik, one point per call, as a numpy array", lambda: ik(p[0], P),
                   "same formula by hand in numpy, one point", lambda: hand_ik(p[0], P.l1), unit_scale=1e6,
                   unit="µs", repeat=7, number=20000),
        timing_row("kinematics", "fk, one pose per call", lambda: fk(q_one, P),
                   scalar, lambda: scalar_fk(*q_one, P.l1), unit_scale=1e6, unit="µs", repeat=7, number=20000,
                   note="goal: ratio <= 10"),
        timing_row("kinematics", "tip_position, one pose per call", lambda: tip_position(q_one, P),
                   scalar, lambda: scalar_tip(*q_one, P.l1), unit_scale=1e6, unit="µs", repeat=7, number=20000,
                   note="goal: ratio <= 10"),
        timing_row("kinematics", "jacobian, one pose per call", lambda: jacobian(q_one, P),
                   scalar, lambda: scalar_jacobian(*q_one), unit_scale=1e6, unit="µs", repeat=7, number=20000,
                   note="goal: ratio <= 10"),
        accuracy_row("kinematics", "tip error of ik on 1,000,000 reachable points",
                     np.linalg.norm(tip_position(ik(p, P), P) - p, axis=-1), unit_scale=1e9, unit="nm",
                     note="ground truth: fk of the sampled q"),
    ]
    return out
