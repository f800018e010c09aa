"""Checkers for ``notebooks/04b_teleop.ipynb``: teleoperation: the jog step, damped rates, camera velocity, dead zone.

Each takes the student's function and returns a :class:`~rcm_edu.exercises.CheckResult` (see :mod:`rcm_edu.exercises`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..camera import PinholeCamera
from ..kinematics import jacobian
from ..params import JOINT_NAMES, CameraSpec, RCMParams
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


#: The free and limit cases' poses keep J's smallest singular value, ``d cos(theta2)``, at least this (m/rad): twice
#: the package's damping threshold, so a damping schedule a student picks (up to twice the package's) leaves them alone.
WELL_CONDITIONED = 0.04


def _well_conditioned(q: np.ndarray) -> np.ndarray:
    """``q`` with theta2 raised, if need be, until ``d cos(theta2)`` reaches :data:`WELL_CONDITIONED`."""
    q[1] = max(q[1], -np.arccos(min(1.0, WELL_CONDITIONED / q[2])))
    return q


def _jog_cases(n: int, params: RCMParams, seed: int) -> list[tuple[str, str, np.ndarray, np.ndarray, int]]:
    """Seeded jog steps ``(kind, label, q, v, joint)``: ``kind`` is "free" (a well-conditioned pose, the step stays
    inside the limits), "vertical" (the needle within 0.5 deg of the vertical, or on it) or "limit" (the step would
    carry ``joint`` past its limit, or the joint already sits on it and is pushed outward)."""
    rng = np.random.default_rng(seed)
    lim = params.limits
    out = []
    for i in range(n):  # free: 100 to 400 mm, theta2 -80 to -20 deg
        q = _well_conditioned(np.array([rng.uniform(-2.5, 2.5), np.radians(rng.uniform(-80, -20)),
                                        rng.uniform(0.1, 0.4)]))
        v = rng.normal(size=3)
        out.append(("free", f"free step {i}", q, v / np.linalg.norm(v) * rng.uniform(0.005, 0.05), -1))
    for i in range(n // 2):  # at or near the vertical needle
        off = 0.0 if i % 4 == 0 else np.radians(rng.uniform(1e-3, 0.5))
        q = np.array([rng.uniform(-3, 3), lim[1, 0] + off, rng.uniform(0.1, 0.4)])
        v = rng.normal(size=3)
        pitch = jacobian(q, params)[:, 1]
        v -= 2 * min(0.0, v @ pitch) / (pitch @ pitch) * pitch  # theta2 away from its limit (the limit cases test it)
        out.append(("vertical", f"vertical needle {i}", q, v / np.linalg.norm(v) * rng.uniform(0.01, 0.05), -1))
    # (joint, which end, the joint's rate direction outward)
    ends = [(0, 1, 1.0), (0, 0, -1.0), (1, 1, 1.0), (2, 1, 1.0), (2, 0, -1.0)]
    for i in range(2 * n // 5):
        j, end, outward = ends[i % len(ends)]
        q = np.array([rng.uniform(-2.5, 2.5), np.radians(rng.uniform(-70, -30)), rng.uniform(0.15, 0.35)])
        gap = 0.0 if i % 3 == 0 else rng.uniform(1e-4, 1e-3)  # on the limit, or a step from it
        q[j] = lim[j, end] - outward * gap
        q = _well_conditioned(q)  # d at its lower limit (50 mm) tilted far would be near the vertical's singularity
        J = jacobian(q, params)
        others = [k for k in range(3) if k != j]
        rate = np.zeros(3)
        rate[j] = outward * rng.uniform(0.03, 0.1) / (1.0 if j == 2 else q[2])
        rate[others] = rng.normal(size=2) * 0.02 / np.array([q[2], q[2], 1.0])[others]
        label = f"{JOINT_NAMES[j]} {'at' if gap == 0 else 'near'} its {('lower', 'upper')[end]} limit {i}"
        out.append(("limit", label, q, J @ rate, j))
    return out


def check_jog_rate(student_jog_rate: Callable[..., np.ndarray], n: int = 100) -> CheckResult:
    """Exercise 4b.1: ``student_jog_rate(q, v, J, limits, dt)``: the joint rates ``qd`` (rad/s, rad/s, m/s) of one
    resolved-rate jog step that moves the tip with the world velocity ``v`` (m/s) from the pose ``q`` for ``dt`` s,
    ``J`` the Jacobian at ``q`` and ``limits`` the joint limits (3, 2).

    Graded by what the step does, so many answers pass (any damping schedule, any threshold):

    - at well-conditioned poses (smallest singular value ``d cos(theta2)`` >= 40 mm/rad, :data:`WELL_CONDITIONED`)
      the tip moves at ``v`` within 1 %;
    - at and near the vertical needle the rates stay within the motors' speeds
      (:func:`rcm_edu.control.velocity_limits`) and the tip still moves, within 20 %, with the part of ``v`` the pose
      allows (``v`` less its component along the lost direction, the yaw's);
    - no step ends past a joint limit; a joint whose step would pass its limit stops on it (within 1e-9), and the
      other joints keep moving the tip with the rest of ``v`` (within 1 %), rather than the whole step stopping.

    ``dt`` is 0.05 s, the teleop's tick.

    >>> from rcm_edu import jog
    >>> def clamped(q, v, J, limits, dt):
    ...     qd = jog.damped_rate(J, v)
    ...     return np.clip(q + qd * dt, limits[:, 0], limits[:, 1]) / dt - q / dt
    >>> check_jog_rate(clamped)
    PASS check_jog_rate: all 190 cases within 1 % of v (20 % at the vertical needle), the limits to 1e-09
    >>> plain = lambda q, v, J, limits, dt: np.clip(q + np.linalg.solve(J, v) * dt, *limits.T) / dt - q / dt
    >>> print(check_jog_rate(plain).failures[0].split(": ", 1)[1])
    asks theta1 for 63.1 rad/s, more than its motor's 11: the plain inverse near the vertical needle; damp there
    """
    from ..control import velocity_limits

    params = RCMParams()
    lim, dt, speeds = params.limits, 0.05, velocity_limits()

    def case(kind, q, v, j):
        J = jacobian(q, params)
        try:
            got = student_jog_rate(q.copy(), v.copy(), J.copy(), lim.copy(), dt)
        except np.linalg.LinAlgError as exc:
            return (f"raised LinAlgError: {exc}: J has no inverse at the vertical needle (theta2 = -90 deg): damp "
                    "near it (damped least squares)")
        qd = np.asarray(got, dtype=float)
        if qd.shape != (3,) or not np.isfinite(qd).all():
            return f"answered {qd if qd.size <= 3 else qd.shape}, should be 3 finite joint rates"
        q_next = q + qd * dt
        past = np.maximum(lim[:, 0] - q_next, q_next - lim[:, 1])
        if past.max() > 1e-9:
            k = int(np.argmax(past))
            return f"the step ends {past[k]:.3g} {'m' if k == 2 else 'rad'} past {JOINT_NAMES[k]}'s limit"
        tip = J @ qd
        if kind == "free":
            err = float(np.linalg.norm(tip - v)) / float(np.linalg.norm(v))
            if err <= 0.01:
                return None
            return (f"the tip moves {100 * err:.1f} % off the command at a well-conditioned pose (smallest singular "
                    f"value {1e3 * q[2] * np.cos(q[1]):.0f} mm/rad): damp only near the vertical needle, where the "
                    "inverse asks too much")
        if kind == "vertical":
            too_fast = np.abs(qd) > speeds
            if too_fast.any():
                k = int(np.argmax(too_fast))
                return (f"asks {JOINT_NAMES[k]} for {abs(qd[k]):.3g} {'m/s' if k == 2 else 'rad/s'}, more than its "
                        f"motor's {speeds[k]:.3g}: the plain inverse near the vertical needle; damp there")
            lost = np.cross(J[:, 1], J[:, 2])  # the yaw's direction (its column vanishes on the vertical itself)
            lost /= float(np.linalg.norm(lost))
            allowed, achieved = v - (v @ lost) * lost, tip - (tip @ lost) * lost
            err = float(np.linalg.norm(achieved - allowed)) / float(np.linalg.norm(allowed))
            if err > 0.2:
                return (f"the tip moves {100 * err:.0f} % off the part of v this pose allows: near the vertical needle "
                        "only the yaw's direction is lost; the other two must still move")
            if float(np.linalg.norm(tip)) > 1.01 * float(np.linalg.norm(v)):
                return (f"the tip moves at {1e3 * np.linalg.norm(tip):.1f} mm/s, faster than the "
                        f"{1e3 * np.linalg.norm(v):.1f} asked")
            return None
        # a limit: the joint must stop on it, the others keep their share of v
        end = 0 if abs(q[j] - lim[j, 0]) < abs(q[j] - lim[j, 1]) else 1
        bound = lim[j, end]
        if abs(q_next[j] - bound) > 1e-9:
            return (f"{JOINT_NAMES[j]} ends {abs(q_next[j] - bound):.3g} {'m' if j == 2 else 'rad'} short of its "
                    "limit: stop the joint on its limit, not a step before it")
        column = J[:, j] / float(np.linalg.norm(J[:, j]))
        rest = v - (v @ column) * column  # what the other joints give (J's columns are orthogonal)
        err = float(np.linalg.norm(tip - J[:, j] * qd[j] - rest)) / float(np.linalg.norm(v))
        if err <= 0.01:
            return None
        return (f"the tip moves {100 * err:.1f} % of |v| off the part of v the other joints give: clamp only the joint "
                "at its limit; the others keep moving the tip (the whole step stopped or scaled down?)")

    cases = [(label, lambda k=kind, q=q, v=v, j=j: case(k, q, v, j)) for kind, label, q, v, j in
             _jog_cases(n, params, seed=47)]
    return run_cases("check_jog_rate", cases, "1 % of v (20 % at the vertical needle), the limits to 1e-09")


def _u_label(u) -> str:
    return f"({u[0]:+.2f}, {u[1]:+.2f}, {u[2]:+.2f})"


# -- the package's answers, with the exercises' signatures


def _jog(name: str) -> Callable:
    def answer(*args):
        from .. import jog

        return getattr(jog, name)(*args)

    return answer


def _jog_rate_answer(q, v, J, limits, dt):
    """The package's step (:meth:`rcm_edu.jog.JogStepper.step`'s rates): damped least squares, each joint stopped on
    its limit."""
    from ..jog import damped_rate

    q = np.asarray(q, dtype=float)
    q_next = np.clip(q + damped_rate(J, v) * dt, limits[:, 0], limits[:, 1])
    return (q_next - q) / dt


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_jog_rate": _jog_rate_answer,
    "check_damped_rate": lambda J, v, lam: _jog("damped_rate")(J, v, np.inf, lam),
    "check_camera_velocity": _jog("camera_velocity"),
    "check_dead_zone": _jog("radial_dead_zone"),
}

__all__ = ["check_camera_velocity", "check_damped_rate", "check_dead_zone", "check_jog_rate"]
