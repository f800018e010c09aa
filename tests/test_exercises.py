"""Every checker passes a right answer and fails a known wrong one, saying by how much."""

import numpy as np
import pytest

from rcm_edu import RCMParams, exercises, fk, ik, jacobian, jog, tip_position
from rcm_edu.camera import focal_length_px
from rcm_edu.control import pd_gains, step_metrics


def seed_fk(q, l1):
    """The seed's chain with its printed A_B T (the typos of notebook 01)."""
    t1, t2, d = q
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    W_A = np.array([[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    A_B = np.array([[c2, -s2, 0, 0], [0, 0, 2, 0], [-s1, -c2, 0, l1], [0, 0, 0, 1]])
    B_C = np.array([[0, 0, -1, -d], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    return W_A @ A_B @ B_C


def right_fk(q, l1):
    return fk(q, RCMParams(l1=l1))


def seed_ik(p, l1):
    x, y, z = p
    return np.array([np.arctan(y / x), np.arctan((z - l1) / np.hypot(x, y)), np.linalg.norm(p - [0, 0, l1])])


def right_ik(p, l1):
    x, y, z = p
    return np.array([np.arctan2(-y, -x), np.arctan2(z - l1, np.hypot(x, y)), np.linalg.norm(p - [0, 0, l1])])


def right_pixel_to_camera(u, v, z, K):
    return z * np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])


def ray_length_pixel_to_camera(u, v, z, K):
    """Takes the depth for the distance along the pixel's ray, not z along the optical axis."""
    ray = right_pixel_to_camera(u, v, 1.0, K)
    return z * ray / np.linalg.norm(ray)


def seed_pixel_to_camera(u, v, z, K):
    """The seed's typed-in intrinsics, f = 277 px and (u0, v0) = (640, 360), whatever the camera."""
    return z * np.array([(u - 640) / 277, (v - 360) / 277, 1.0])


def right_intrinsics(width, height, fov_x_deg):
    f = (width / 2) / np.tan(np.radians(fov_x_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])


def seed_intrinsics(width, height, fov_x_deg):
    return np.array([[277.0, 0, 640], [0, 277, 360], [0, 0, 1]])


def right_settling_time(t, y, target, band):
    """By samples: the first sample of the last stay inside the band (no interpolation)."""
    outside = np.abs(y - target) > band * abs(target - y[0])
    if outside[-1]:
        return np.inf
    return t[np.nonzero(outside)[0][-1] + 1] - t[0] if outside.any() else 0.0


def first_entry_settling_time(t, y, target, band):
    """The first time the response enters the band, not the last time it leaves it."""
    return t[np.argmax(np.abs(y - target) <= band * abs(target - y[0]))] - t[0]


def right_encode(q):
    return np.array([np.sin(q[0]), np.cos(q[0]), q[1], q[2]])


def raw_theta1_encode(q):
    """theta1 fed directly, as the seed's plan would: +pi and -pi become two different labels."""
    return np.array([q[0], 1.0, q[1], q[2]])


def right_task_error(q, p, l1):
    return float(np.linalg.norm(tip_position(q, RCMParams(l1=l1)) - p))


def joint_space_error(q, p, l1):
    """The distance in joint space to the analytic IK: mixes rad and m and counts whole turns."""
    return float(np.linalg.norm(q - ik(p, RCMParams(l1=l1))))


def not_implemented(*args):
    raise NotImplementedError


def right_css_to_pixel(x, y, w, h, W, H):
    return np.array([(x / w) * W - 0.5, (y / h) * H - 0.5])


def right_click_to_world(frame, u, v):
    """By hand: nearest pixel's metric depth, K^-1 [u, v, 1] * z, then W_cam T."""
    z = frame.depth[int(np.rint(v)), int(np.rint(u))]
    p_cam = np.linalg.solve(frame.camera.K, [u, v, 1.0]) * z
    return frame.T_world_cam[:3, :3] @ p_cam + frame.T_world_cam[:3, 3]


def tip_frame_click_to_world(frame, u, v):
    """Wrong: uses the tip frame fk(q) as if it were the camera (forgets C_cam T)."""
    z = frame.depth[int(np.rint(v)), int(np.rint(u))]
    T = fk(frame.q)
    return T[:3, :3] @ (np.linalg.solve(frame.camera.K, [u, v, 1.0]) * z) + T[:3, 3]


def right_plan(p, q_now):
    q_target = ik(p, q_ref=q_now)
    d_aim = min(q_now[2], 0.08)
    return np.array([[q_now[0], q_now[1], d_aim], [q_target[0], q_target[1], d_aim], q_target])


def no_q_ref_plan(p, q_now):
    """Wrong: ik without the current pose as reference (theta1 jumps where it is free)."""
    q_target = ik(p)
    d_aim = min(q_now[2], 0.08)
    return np.array([[q_now[0], q_now[1], d_aim], [q_target[0], q_target[1], d_aim], q_target])


CASES = [
    (exercises.check_is_rotation, lambda R: bool(np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1)),
     lambda R: bool(np.allclose(R.T @ R, np.eye(3)))),  # forgets det = +1
    (exercises.check_fk, right_fk, seed_fk),
    (exercises.check_axis_distance, lambda T, c: float(np.linalg.norm(np.cross(c - T[:3, 3], T[:3, 2]))),
     lambda T, c: float(np.linalg.norm(np.cross(c - T[:3, 3], T[:3, 1])))),  # the wrong axis
    (exercises.check_ik, right_ik, seed_ik),
    (exercises.check_jacobian, lambda q: jacobian(q), lambda q: jacobian(q)[:, [1, 0, 2]]),  # columns swapped
    (exercises.check_pixel_to_camera, right_pixel_to_camera, ray_length_pixel_to_camera),
    (exercises.check_intrinsics, right_intrinsics, seed_intrinsics),
    (exercises.check_linearize_depth, lambda b, n, f: f * n / (f - (f - n) * b), lambda b, n, f: b),  # the raw buffer
    (exercises.check_settling_time, right_settling_time, first_entry_settling_time),
    (exercises.check_pd_gains, lambda m, wn, zeta: (m * wn**2, 2 * zeta * np.sqrt(m * m * wn**2)),
     lambda m, wn, zeta: (m * wn**2, 2 * zeta * wn)),  # Kd without the mass
    (exercises.check_encode_joints, right_encode, raw_theta1_encode),
    (exercises.check_decode_joints, lambda y: np.array([np.arctan2(y[0], y[1]), y[2], y[3]]),
     lambda y: np.array([np.arctan(y[0] / y[1]), y[2], y[3]])),  # loses the half turn, like the seed's IK
    (exercises.check_task_error, right_task_error, joint_space_error),
    (exercises.check_css_to_pixel, right_css_to_pixel, lambda x, y, w, h, W, H: np.array([x * W / w, y * H / h])),
    (exercises.check_click_to_world, right_click_to_world, tip_frame_click_to_world),
    (exercises.check_plan_click, right_plan, no_q_ref_plan),
    # notebook 04b: the package's teleop functions are the right answers
    (exercises.check_damped_rate, lambda J, v, lam: jog.damped_rate(J, v, threshold=np.inf, max_damping=lam),
     lambda J, v, lam: np.linalg.pinv(J) @ v),  # no damping
    (exercises.check_camera_velocity, jog.camera_velocity,
     lambda u, T, speed: speed * np.asarray(u, dtype=float)),  # the world's axes, not the camera's
    (exercises.check_dead_zone, jog.radial_dead_zone,
     lambda x, y, dz: (x if abs(x) > dz else 0.0, y if abs(y) > dz else 0.0)),  # a square, unscaled
]


@pytest.mark.parametrize(("checker", "right", "wrong"), CASES, ids=[c[0].__name__ for c in CASES])
def test_checker_passes_a_right_answer_and_fails_a_wrong_one(checker, right, wrong):
    good = checker(right)
    assert good.ok, repr(good)
    assert repr(good).startswith("PASS") and good.message == repr(good)
    bad = checker(wrong)
    assert not bad.ok
    text = bad.message
    assert text.startswith("FAIL") and f"of {bad.n_cases} cases fail" in text
    assert bad.failures[0] in text
    missing = checker(not_implemented)
    assert not missing.ok and "not implemented yet" in missing.failures[0]


def test_seed_ik_fails_exactly_the_targets_with_positive_x():
    result = exercises.check_ik(seed_ik)
    # The checker's targets: the seed's atan(y/x) is wrong exactly where the tip's x > 0.
    from rcm_edu.exercises.core import random_poses as _random_poses
    from rcm_edu.kinematics import tip_position

    targets = tip_position(_random_poses(result.n_cases, RCMParams(), seed=21))
    assert len(result.failures) == int((targets[:, 0] > 0).sum())
    assert 0.4 < len(result.failures) / result.n_cases < 0.6


def test_ik_checker_reports_the_miss_distance():
    result = exercises.check_ik(lambda p, l1: ik(p) + [0.0, 0.0, 0.001])  # 1 mm too deep
    assert len(result.failures) == result.n_cases
    assert "the tip lands 0.001 m away" in result.failures[0]


def test_axis_distance_rejects_one_component_and_the_distance_to_the_tip():
    along_x = exercises.check_axis_distance(lambda T, c: abs(float((c - T[:3, 3]) @ T[:3, 0])))
    # The points lie off the line in every direction about it: frame C's x alone misses nearly all of them.
    assert len(along_x.failures) >= 0.45 * along_x.n_cases
    assert all("the offset along frame C's x alone" in f for f in along_x.failures)
    to_tip = exercises.check_axis_distance(lambda T, c: float(np.linalg.norm(c - T[:3, 3])))
    assert len(to_tip.failures) == to_tip.n_cases  # every point lies off the tip along the line
    assert "the distance to the frame's origin (the tip), not to the line" in to_tip.failures[0]


def test_axis_distance_by_projection_passes_and_the_remote_centre_is_on_every_line():
    def by_projection(T, c):  # a valid other route: remove the component along the axis
        v = np.asarray(c) - T[:3, 3]
        return float(np.linalg.norm(v - (v @ T[:3, 2]) * T[:3, 2]))

    assert exercises.check_axis_distance(by_projection).ok
    # Oracle for the checker's remote-centre cases: tip - d * axis is the remote centre (notebook 01's proof).
    q = np.array([0.7, -1.1, 0.3])
    T = fk(q)
    np.testing.assert_allclose(T[:3, 3] - q[2] * T[:3, 2], RCMParams().remote_centre, atol=1e-15)


def wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def other_branch_ik(p, l1):
    """The branch cos theta2 < 0: theta1 half a turn on, theta2 mirrored about 90 deg. Same tip."""
    t1, t2, d = right_ik(p, l1)
    return np.array([wrap(t1 + np.pi), np.pi - t2, d])


def negative_d_ik(p, l1):
    """The branch d < 0: theta1 half a turn on, theta2 and d negated. Same tip."""
    t1, t2, d = right_ik(p, l1)
    return np.array([wrap(t1 + np.pi), -t2, -d])


@pytest.mark.parametrize(("wrong", "joint", "why"), [
    (other_branch_ik, "theta2", "cos theta2 < 0: the other branch"),
    (negative_d_ik, "d", "d < 0: the branch"),
    (lambda p, l1: right_ik(p, l1) + [2 * np.pi * (right_ik(p, l1)[0] < 0), 0, 0], "theta1", "a whole turn off"),
], ids=["cos-theta2-negative", "d-negative", "theta1-in-0-to-2pi"])
def test_ik_on_another_branch_hits_the_tip_and_is_rejected_by_the_limits(wrong, joint, why):
    p = np.array([-0.12, 0.05, 0.1])
    # Oracle: the wrong answer really puts the tip on the target (so only the limits can reject it).
    np.testing.assert_allclose(tip_position(wrong(p, 0.3)), p, atol=1e-12)
    result = exercises.check_ik(wrong)
    failing = [f for f in result.failures if "the tip is right, but" in f]
    assert failing and len(failing) == len(result.failures)
    assert all(f"{joint} = " in f and why in f for f in failing)
    if joint == "theta2":  # every answer of that branch: theta2 beyond 90 deg, e.g. 237 deg for -57 deg
        assert len(failing) == result.n_cases
        assert all(90 < float(f.split("theta2 = ")[1].split(" deg")[0]) <= 270 for f in failing)


def test_ik_by_arcsin_passes():
    def by_arcsin(p, l1):  # a valid other route to theta2: z - l1 = d sin(theta2), on the branch cos >= 0
        d = float(np.linalg.norm(np.asarray(p) - [0, 0, l1]))
        return np.array([np.arctan2(-p[1], -p[0]), np.arcsin((p[2] - l1) / d), d])

    assert exercises.check_ik(by_arcsin).ok


def central_difference_jacobian(h):
    def jac(q):
        return np.column_stack([(tip_position(q + e) - tip_position(q - e)) / (2 * h) for e in h * np.eye(3)])

    return jac


@pytest.mark.parametrize("h", [1e-3, 1e-4, 1e-5, 6e-6, 1e-6, 1e-7])
def test_jacobian_rejects_central_differences_at_any_step(h):
    result = exercises.check_jacobian(central_difference_jacobian(h))
    assert len(result.failures) == result.n_cases
    assert all("as far as a finite difference does" in f for f in result.failures)


def test_jacobian_from_sympy_and_from_the_joint_axes_pass():
    import sympy as sp

    from rcm_edu import symbolic as S

    # Independent oracle: sympy's derivative of the tip, lambdified.
    tip = S.tip_expr().subs(S.l1, RCMParams().l1)
    joints = (S.theta1, S.theta2, S.d)
    by_sympy = sp.lambdify([joints], tip.jacobian(sp.Matrix(joints)), "numpy")
    assert exercises.check_jacobian(lambda q: np.array(by_sympy(q), dtype=float)).ok

    def by_axes(q):  # a valid other route: revolute columns z_i x (tip - o_i), the prismatic column the needle axis
        T = fk(q)
        tip_, z2 = T[:3, 3], np.array([-np.sin(q[0]), np.cos(q[0]), 0.0])  # motor B's axis: frame B's z
        return np.column_stack([np.cross([0.0, 0.0, 1.0], tip_), np.cross(z2, tip_ - RCMParams().remote_centre),
                                T[:3, 2]])

    assert exercises.check_jacobian(by_axes).ok
    transposed = exercises.check_jacobian(lambda q: jacobian(q).T)
    assert "the transpose" in transposed.failures[0]


# -- notebook 03 --


def test_seed_intrinsics_fail_every_case_and_the_report_says_by_how_much():
    result = exercises.check_intrinsics(seed_intrinsics)
    assert len(result.failures) == result.n_cases
    # At the seed's own 1280x720, 60 deg: f is 4x too short (277 is the focal length of a 320-px camera).
    first = result.failures[0]
    assert first.startswith("1280x720 px, fov_x 60.0 deg:")
    assert f"fx off by {focal_length_px(1280, 60.0) - 277:.3g} px" in first
    assert "(640, 360) = (W/2, H/2)" in first and "0.5 px off per axis" in first
    assert abs(focal_length_px(320, 60.0) - 277) < 0.2


def intrinsics_with_centre(centre):
    def intrinsics(width, height, fov_x_deg):
        K = right_intrinsics(width, height, fov_x_deg)
        K[:2, 2] = centre(width, height)
        return K

    return intrinsics


def test_the_half_pixel_principal_point_alone_fails_by_half_a_pixel_and_is_named():
    result = exercises.check_intrinsics(intrinsics_with_centre(lambda w, h: (w / 2, h / 2)))
    assert len(result.failures) == result.n_cases
    assert all("principal point" in f and "= (W/2, H/2), the image centre with pixel corners at integers" in f
               and f.endswith(": 0.5 px off per axis") for f in result.failures)
    assert not any("fx" in f or "fy" in f for f in result.failures)


def test_gazebos_principal_point_is_named_as_gazebos_convention():
    result = exercises.check_intrinsics(intrinsics_with_centre(lambda w, h: ((w + 1) / 2, (h + 1) / 2)))
    assert len(result.failures) == result.n_cases
    first = result.failures[0]
    assert "(640.5, 360.5) = ((W+1)/2, (H+1)/2), the default of Gazebo's ROS camera plugin" in first
    assert "OpenCV's ((W-1)/2, (H-1)/2) = (639.5, 359.5): 1 px off per axis" in first


def test_a_principal_point_off_on_one_axis_names_that_axis_only():
    result = exercises.check_intrinsics(intrinsics_with_centre(lambda w, h: ((w + 1) / 2, (h - 1) / 2)))
    assert all(f.endswith("cx off by 1 px (cx = (W+1)/2, the default of Gazebo's ROS camera plugin "
                          "(what its camera_info reports))") for f in result.failures)
    tiny = exercises.check_intrinsics(intrinsics_with_centre(lambda w, h: (w / 2, h / 2 - 1)))
    assert all("(W/2, H/2 - 1), where PyBullet's TinyRenderer samples" in f for f in tiny.failures)


def test_intrinsics_from_the_vertical_field_of_view_pass():
    # A valid other route: fy from the vertical field of view of the same camera (square pixels).
    def from_vertical(width, height, fov_x_deg):
        fov_y = 2 * np.arctan(np.tan(np.radians(fov_x_deg) / 2) * height / width)
        fy = (height / 2) / np.tan(fov_y / 2)
        return [[fy, 0.0, (width - 1) / 2], [0.0, fy, (height - 1) / 2], [0.0, 0.0, 1.0]]

    assert exercises.check_intrinsics(from_vertical).ok


def test_seed_intrinsics_in_pixel_to_camera_fail_all_but_the_principal_point():
    result = exercises.check_pixel_to_camera(seed_pixel_to_camera)
    assert len(result.failures) == result.n_cases


def test_pixel_to_camera_cases_are_checked_against_projection():
    # The oracle: a point in front of the camera projects to (u, v) with z as its third coordinate.
    cam = exercises.nb03_camera._cameras(32, 10)[3]
    p = np.array([0.05, -0.02, 0.4])
    u, v = cam.camera_to_pixel(p)
    np.testing.assert_allclose(right_pixel_to_camera(u, v, 0.4, cam.K), p, atol=1e-15)


def test_linear_reading_of_the_buffer_fails_except_at_the_planes():
    result = exercises.check_linearize_depth(lambda b, n, f: n + b * (f - n))
    # Buffer 0 and 1 are the near and far planes, where a linear reading happens to be right.
    assert len(result.failures) == result.n_cases - 8


def test_linearize_depth_cases_round_trip_through_the_projection_matrix():
    # Oracle independent of linearize_depth: OpenGL's projection of a point at depth z gives the buffer value.
    from rcm_edu import PinholeCamera
    from rcm_edu.frustum import projection_matrix

    cam = PinholeCamera.from_spec()
    P = np.reshape(projection_matrix(cam), (4, 4), order="F")
    for z in (0.02, 0.3, 1.7):
        clip = P @ np.array([0.0, 0.0, -z, 1.0])
        buffer = (clip[2] / clip[3] + 1) / 2
        assert abs(cam.far * cam.near / (cam.far - (cam.far - cam.near) * buffer) - z) < 1e-12


# -- notebook 05 --


def test_settling_time_reference_matches_the_continuous_closed_form():
    # The checker's reference (the package, linear between 1 ms samples) against the exact last exit of the
    # continuous closed-form response from the band, found by bisection.
    for label, t, y, target, band, wn, zeta in exercises.nb05_control._step_cases(40, seed=51):
        want = step_metrics(t, y, target, band=band).settling_time
        if not np.isfinite(want):
            assert np.abs(y[-1] - target) > band * abs(target - y[0]), label
            continue
        y0, step = y[0], target - y[0]

        def gap(s, y0=y0, step=step, wn=wn, zeta=zeta, target=target, band=band):
            response = exercises.nb05_control._second_order_step(np.array(s), wn, zeta)
            return abs(y0 + step * response - target) - band * abs(step)

        i = np.nonzero(np.abs(y - target) > band * abs(step))[0][-1]
        lo, hi = t[i], t[i + 1]
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if gap(mid) > 0 else (lo, mid)
        assert abs(want - lo) < 1e-4, label  # a tenth of a sample


def test_settling_time_cases_include_overshoot_and_logs_that_never_settle():
    cases = exercises.nb05_control._step_cases(40, seed=51)
    overshoots = [step_metrics(t, y, g, band=b).overshoot for _, t, y, g, b, *_ in cases]
    never = [not np.isfinite(step_metrics(t, y, g, band=b).settling_time) for _, t, y, g, b, *_ in cases]
    assert sum(o > 0.05 for o in overshoots) >= 15 and sum(o == 0 for o in overshoots) >= 3
    assert sum(never) == 4
    # A downward step, so that a sign slip shows.
    assert any(g < y[0] for _, _, y, g, *_ in cases)


def test_first_entry_settling_is_named_and_given_in_ms():
    result = exercises.check_settling_time(first_entry_settling_time)
    named = [f for f in result.failures if "that is the first entry into the band" in f]
    assert len(named) >= 0.5 * len(result.failures)
    first = result.failures[0]
    assert " ms, should be " in first and " ms early)" in first  # not "0.202 vs 0.201 s"


def test_settling_misreadings_are_named():
    from rcm_edu.control import settling_time

    def in_ms(t, y, target, band):
        return 1e3 * settling_time(t, y - target, band * abs(target - y[0]))

    assert all("that is the time in ms; answer in seconds" in f for f in exercises.check_settling_time(in_ms).failures)
    absolute = exercises.check_settling_time(lambda t, y, target, band: settling_time(t, y - target, band))
    assert sum("the band taken in the signal's units" in f for f in absolute.failures) >= 10

    def end_of_log(t, y, target, band):  # never inf: the end of the log for a step that never settles
        time = settling_time(t, y - target, band * abs(target - y[0]))
        return time if np.isfinite(time) else t[-1] - t[0]

    never = exercises.check_settling_time(end_of_log)
    assert len(never.failures) == 4 and all("should be inf: the log ends" in f for f in never.failures)
    late = exercises.check_settling_time(lambda t, y, g, b: settling_time(t, y - g, b * abs(g - y[0])) + 0.0015)
    assert all("(1.5 ms late); one 1-ms sample is allowed" in f for f in late.failures)


def test_wrong_damping_formulas_fail_and_report_the_loop_they_make():
    missing_two = exercises.check_pd_gains(lambda m, wn, zeta: (m * wn**2, zeta * wn * m))
    assert len(missing_two.failures) == missing_two.n_cases
    # Kd = zeta wn m gives half the damping ratio: the report shows the loop's zeta, not just "wrong".
    first = missing_two.failures[0]
    zeta = float(first.split("zeta = ")[1].split(":")[0])
    assert f"zeta = {zeta / 2:.3g}" in first.split("your loop has")[1]
    sqrt_kp = exercises.check_pd_gains(lambda m, wn, zeta: (m * wn**2, 2 * zeta * np.sqrt(m * wn**2)))
    assert len(sqrt_kp.failures) == sqrt_kp.n_cases


def test_pd_gains_reference_gives_the_closed_loop_its_poles():
    # Oracle: the roots of m s^2 + Kd s + Kp are -zeta wn +- wn sqrt(zeta^2 - 1).
    for m, wn, zeta in [(0.031, 30.8, 1.0), (2e-4, 80.0, 0.7), (0.5, 10.0, 1.4)]:
        kp, kd = pd_gains(m, wn, zeta)
        poles = np.sort_complex(np.roots([m, float(kd), float(kp)]))
        want = np.sort_complex(-zeta * wn + wn * np.sqrt(complex(zeta**2 - 1)) * np.array([-1, 1]))
        np.testing.assert_allclose(poles, want, rtol=1e-6)


# -- notebook 06 --


def test_raw_theta1_fails_at_the_seam_first():
    result = exercises.check_encode_joints(raw_theta1_encode)
    assert result.failures[0].startswith("theta1 = +pi and -pi (one pose): the two encodings differ by 6.28")


def test_decoders_that_lose_the_quadrant_or_read_the_radius_fail():
    # atan(s / c) is off by a half turn exactly where cos theta1 < 0 (the checker's poses, seed 64).
    result = exercises.check_decode_joints(lambda y: np.array([np.arctan(y[0] / y[1]), y[2], y[3]]))
    theta1 = exercises.core.random_poses(result.n_cases, RCMParams(), seed=64)[:, 0]
    assert len(result.failures) == int((np.cos(theta1) < 0).sum())
    # arcsin(s) also trusts |(s, c)| = 1, which a network's output never is: every case fails.
    result = exercises.check_decode_joints(lambda y: np.array([np.arcsin(np.clip(y[0], -1, 1)), y[2], y[3]]))
    assert len(result.failures) == result.n_cases


def test_task_error_cases_with_a_whole_turn_have_the_error_of_the_pose_without_it():
    # A joint-space error counts the extra turn of theta1; the tip does not move. Oracle: fk.
    result = exercises.check_task_error(joint_space_error)
    assert "answered 6.3" in result.failures[0] and "should be 0.00" in result.failures[0]
    q = np.array([0.3, -0.8, 0.2])
    p = fk(q)[:3, 3]
    assert right_task_error(q + [2 * np.pi, 0, 0], p, RCMParams().l1) < 1e-15


def test_css_checker_reports_the_half_pixel():
    result = exercises.check_css_to_pixel(lambda x, y, w, h, W, H: np.array([x * W / w, y * H / h]))
    assert len(result.failures) == result.n_cases  # every click is half a pixel off on both axes


def test_plan_checker_fails_only_the_free_theta1_targets_without_q_ref():
    result = exercises.check_plan_click(no_q_ref_plan)
    assert result.failures and all("straight below the remote centre" in f for f in result.failures)


def test_click_to_world_checker_says_by_how_much():
    result = exercises.check_click_to_world(tip_frame_click_to_world)
    assert len(result.failures) == result.n_cases
    assert "mm off" in result.failures[0]


# -- adopt --


def test_adopt_keeps_a_passing_answer_and_replaces_a_failing_one(capsys):
    assert exercises.adopt(right_ik, exercises.check_ik) is right_ik
    assert capsys.readouterr().out == "Using your right_ik: it passes check_ik (all 400 cases within 1e-09 m).\n"
    fallback = exercises.adopt(seed_ik, exercises.check_ik)
    note = capsys.readouterr().out
    assert fallback is not seed_ik and note.startswith("Using rcm_edu's answer to check_ik: your seed_ik does not pass")
    p = np.array([0.1, 0.05, 0.12])  # x > 0: where the seed's atan(y/x) is wrong
    np.testing.assert_allclose(tip_position(fallback(p, 0.3)), p, atol=1e-12)


@pytest.mark.parametrize("name", sorted(exercises.CHECKERS))
def test_the_fallback_of_every_checker_passes_it(name, capsys):
    checker = exercises.CHECKERS[name]
    adopted = exercises.adopt(not_implemented, checker)
    assert "does not pass yet" in capsys.readouterr().out
    assert checker(adopted).ok


def test_every_checker_has_a_fallback_and_adopt_refuses_other_checkers():
    from rcm_edu.errors import InputTypeError

    assert set(exercises.ANSWERS) == set(exercises.CHECKERS) == {n for n in exercises.__all__ if n.startswith("check_")}
    assert {c.__name__ for c, *_ in CASES} <= set(exercises.ANSWERS)  # the others: tests/test_exercises_nb*.py
    with pytest.raises(InputTypeError, match="checker must be one of"):
        exercises.adopt(right_ik, lambda f: exercises.check_ik(f))
    with pytest.raises(InputTypeError, match="student_fn must be a function"):
        exercises.adopt(None, exercises.check_ik)


# -- package_functions_used --


def test_package_functions_used_finds_the_package_behind_an_answer():
    import rcm_edu

    assert exercises.package_functions_used(right_ik) == ()
    assert exercises.package_functions_used(seed_ik) == ()
    assert exercises.package_functions_used(lambda p, l1: ik(p)) == ("ik",)
    assert "rcm_edu" in exercises.package_functions_used(lambda p, l1: rcm_edu.ik(p))

    def imports_inside(p, l1):
        from rcm_edu.kinematics import ik as solve

        return solve(p)

    assert "rcm_edu.kinematics" in exercises.package_functions_used(imports_inside)

    def nested(p, l1):
        def helper(x):
            return tip_position(x)
        return helper(p)

    borrowed = ik

    def from_closure(p, l1):
        return borrowed(p)

    assert exercises.package_functions_used(nested) == ("tip_position",)
    assert exercises.package_functions_used(from_closure) == ("borrowed",)
    assert exercises.package_functions_used(lambda p, l1, f=fk: f(p)) == ("fk",)
    assert exercises.package_functions_used(ik) == ("ik",)
    # The parameters are data an answer may build (RCMParams(l1=l1)); the package's other classes hold answers.
    assert exercises.package_functions_used(lambda p, l1: RCMParams(l1=l1).l1) == ()
    from rcm_edu import CameraSpec, PinholeCamera

    assert exercises.package_functions_used(lambda w, h, fov: PinholeCamera.from_spec(CameraSpec(w, h, fov)).K) == \
        ("PinholeCamera",)


# -- the graded hidden tests --


@pytest.mark.parametrize("name", sorted(exercises.CHECKERS))
def test_the_packages_answer_passes_the_hidden_cases_a_graded_cell_runs(name):
    # An nbgrader test cell runs its checker again on 5 times the cases (rcm_edu.course.hidden_keywords): a right
    # answer that fails there scores 0 for a student who wrote it, so the package's answer must pass them.
    from rcm_edu.course import hidden_keywords

    checker = exercises.CHECKERS[name]
    more = hidden_keywords(checker)
    if not more:
        pytest.skip(f"{name} takes no count of cases")
    result = checker(exercises.ANSWERS[name], **more)
    assert result.ok, result.message
