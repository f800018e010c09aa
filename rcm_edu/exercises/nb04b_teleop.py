"""Checkers for ``notebooks/04b_teleop.ipynb``: teleoperation: damped rates, camera velocity, the dead zone.

Each takes the student's function and returns a :class:`~rcm_edu.exercises.CheckResult` (see :mod:`rcm_edu.exercises`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..camera import PinholeCamera
from ..kinematics import jacobian
from ..params import CameraSpec, RCMParams
from .core import CheckResult, q_label, random_poses, run_cases


def check_damped_rate(student_rate: Callable[[np.ndarray, np.ndarray, float], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 4b.1: ``student_rate(J, v, lam)`` returns the damped least-squares joint rates for tip velocity ``v``.

    The oracle is the SVD form ``sum_i s_i / (s_i^2 + lam^2) (u_i . v) v_i`` (not the package's
    solve), on poses from well conditioned to the vertical needle, with ``lam`` of 0 (off the
    singular pose only), 0.005 and 0.02 m/rad.

    >>> check_damped_rate(lambda J, v, lam: J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(3), v))
    PASS check_damped_rate: all 200 cases within 1e-09 relative
    >>> check_damped_rate(lambda J, v, lam: np.linalg.pinv(J) @ v).ok   # no damping
    False
    """
    params = RCMParams()
    rng = np.random.default_rng(41)
    poses = random_poses(n, params, seed=42)
    poses[: n // 4, 1] = params.theta2_limits[0] + rng.uniform(0.0, 1e-3, n // 4)  # at or near the vertical
    poses[0, 1] = params.theta2_limits[0]  # exactly singular

    def case(q, v, lam):
        J = jacobian(q, params)
        U, S, Vt = np.linalg.svd(J)
        want = Vt.T @ (S / (S**2 + lam**2) * (U.T @ v))
        got = np.asarray(student_rate(J.copy(), v.copy(), lam), dtype=float)
        err = float(np.linalg.norm(got - want)) / max(float(np.linalg.norm(want)), 1e-12)
        return None if err < 1e-9 else f"{q_label(q)}, lam = {lam:g} m/rad: relative error {err:.3g}"

    cases = []
    for i, q in enumerate(poses):
        v = rng.normal(size=3) * 0.02
        lam = (0.005, 0.02)[i % 2] if i < n // 4 else (0.0, 0.005, 0.02)[i % 3]
        cases.append((f"case {i}", lambda q=q, v=v, lam=lam: case(q, v, lam)))
    return run_cases("check_damped_rate", cases, "1e-09 relative")


def check_camera_velocity(student_velocity: Callable[[np.ndarray, np.ndarray, float], np.ndarray],
                          n: int = 120) -> CheckResult:
    """Exercise 4b.2: ``student_velocity(u, T_world_cam, speed)``: the world tip velocity (m/s) for the
    stick command ``u = (right, down, in)``, ``|u| <= 1`` after scaling.

    Judged through the camera: a point on the optical axis, moved a small step along the answer and
    projected by the pinhole model (``rcm_edu.camera.world_to_pixel``) in the camera at rest, must
    move its pixel the way the stick points (right: +u, down: +v) within 0.1 degrees, and its depth
    by the ``in`` share of the step; the speed must be ``speed * min(|u|, 1)``.

    >>> check_camera_velocity(lambda u, T, speed: speed * T[:3, :3] @ (u / max(1.0, np.linalg.norm(u))))
    PASS check_camera_velocity: all 120 cases within 0.1 deg and 1e-9 m/s
    >>> print(check_camera_velocity(lambda u, T, speed: speed * np.asarray(u, float)).failures[0])  # world axes
    case 0: stick (+0.21, -0.64, +0.00): the depth changes by -2.06e-06 m, should by 0
    """
    from ..camera import world_to_camera, world_to_pixel
    from ..kinematics import camera_pose

    params = RCMParams()
    camera = PinholeCamera.from_spec(CameraSpec())
    rng = np.random.default_rng(43)
    poses = random_poses(n, params, seed=44)
    speed, dt = 0.02, 1e-3

    def case(q, u):
        T = camera_pose(q, params)
        p = T[:3, 3] + 0.2 * T[:3, 2]  # 0.2 m ahead on the optical axis: the image centre
        v = np.asarray(student_velocity(u.copy(), T.copy(), speed), dtype=float)
        want_speed = speed * min(float(np.linalg.norm(u)), 1.0)
        if abs(float(np.linalg.norm(v)) - want_speed) > 1e-9:
            return f"stick {_u_label(u)}: speed {1e3 * np.linalg.norm(v):.3f} mm/s, should be {1e3 * want_speed:.3f}"
        depth_change = float(world_to_camera(p + v * dt, T)[2] - world_to_camera(p, T)[2])
        want_depth = dt * want_speed * u[2] / max(float(np.linalg.norm(u)), 1e-12)
        if abs(depth_change - want_depth) > 1e-12:
            return f"stick {_u_label(u)}: the depth changes by {depth_change:.3g} m, should by {want_depth:.3g}"
        if u[0] == u[1] == 0:
            return None
        du, dv = world_to_pixel(p + v * dt, camera, T) - world_to_pixel(p, camera, T)
        got, want = np.degrees(np.arctan2(dv, du)), np.degrees(np.arctan2(u[1], u[0]))
        off = abs((got - want + 180) % 360 - 180)
        if off < 0.1:
            return None
        return f"stick {_u_label(u)}: the image moves at {got:.1f} deg, the stick at {want:.1f} deg"

    cases = []
    for i, q in enumerate(poses):
        kind = i % 4
        if kind == 0:
            u = np.append(rng.uniform(-1, 1, 2) * 0.7, 0.0)  # in the image plane
        elif kind == 1:
            u = np.array([0.0, 0.0, rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 1.0)])  # insertion only
        elif kind == 2:
            u = rng.uniform(-1, 1, 3) * 0.5
        else:
            u = np.append(np.sign(rng.uniform(-1, 1, 2)), 0.0)  # full diagonal: |u| = 1.41, scaled to 1
        cases.append((f"case {i}", lambda q=q, u=u: case(q, u)))
    return run_cases("check_camera_velocity", cases, "0.1 deg and 1e-9 m/s")


def check_dead_zone(student_dead_zone: Callable[[float, float, float], tuple[float, float]]) -> CheckResult:
    """Exercise 4b.3: ``student_dead_zone(x, y, dead_zone)``: a stick's ``(x, y)`` with a radial dead zone.

    Inside the circle ``r <= dead_zone``: (0, 0). Outside: the same direction, the length growing
    from 0 at the circle to 1 at full deflection, linearly in ``r`` (so no jump at the edge).

    >>> def radial(x, y, dz):
    ...     r = np.hypot(x, y)
    ...     return (0.0, 0.0) if r <= dz else tuple(np.array([x, y]) * (min(r, 1) - dz) / (1 - dz) / r)
    >>> check_dead_zone(radial)
    PASS check_dead_zone: all 10 cases within 1e-09
    >>> print(check_dead_zone(lambda x, y, dz: (x if abs(x) > dz else 0.0, y if abs(y) > dz else 0.0)).failures[0])
    a diagonal outside the circle (0.12, 0.12): answered (0.000, 0.000), should be (0.016, 0.016)
    """
    dz = 0.15
    c = np.cos(np.radians(30)), np.sin(np.radians(30))
    cases = [  # label, (x, y), wanted output
        ("at rest", (0.0, 0.0), (0.0, 0.0)),
        ("a diagonal inside the circle (0.10, 0.10)", (0.10, 0.10), (0.0, 0.0)),
        ("on the circle's edge", (0.15, 0.0), (0.0, 0.0)),
        ("a diagonal outside the circle (0.12, 0.12)", (0.12, 0.12), None),
        ("full deflection right", (1.0, 0.0), (1.0, 0.0)),
        ("full deflection up", (0.0, -1.0), (0.0, -1.0)),
        ("half way at 30 deg", (0.5 * c[0], 0.5 * c[1]), None),
        ("just past the edge", (0.0, 0.16), None),
        ("full deflection at 30 deg", (c[0], c[1]), (c[0], c[1])),
        ("a corner of the square (1, 1), past full deflection", (1.0, 1.0), (2**-0.5, 2**-0.5)),
    ]

    def oracle(x, y):
        r = float(np.hypot(x, y))
        length = 0.0 if r <= dz else (min(r, 1.0) - dz) / (1.0 - dz)
        return (0.0, 0.0) if r == 0 else (x / r * length, y / r * length)

    def case(xy, wanted):
        want = np.array(oracle(*xy) if wanted is None else wanted)
        got = np.asarray(student_dead_zone(*xy, dz), dtype=float)
        if got.shape == (2,) and np.abs(got - want).max() < 1e-9:
            return None
        shown = got.round(3) if got.shape == (2,) else got
        return f"answered ({', '.join(f'{g:.3f}' for g in np.ravel(shown))}), should be ({want[0]:.3f}, {want[1]:.3f})"

    return run_cases("check_dead_zone", [(label, lambda xy=xy, w=w: case(xy, w)) for label, xy, w in cases], "1e-09")


def _u_label(u) -> str:
    return f"({u[0]:+.2f}, {u[1]:+.2f}, {u[2]:+.2f})"


# -- the package's answers, with the exercises' signatures


def _jog(name: str) -> Callable:
    def answer(*args):
        from .. import jog

        return getattr(jog, name)(*args)

    return answer


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_damped_rate": lambda J, v, lam: _jog("damped_rate")(J, v, np.inf, lam),
    "check_camera_velocity": _jog("camera_velocity"),
    "check_dead_zone": _jog("radial_dead_zone"),
}

__all__ = ["check_camera_velocity", "check_damped_rate", "check_dead_zone"]
