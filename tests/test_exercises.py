"""Every checker passes a right answer and fails a known wrong one, saying by how much."""

import numpy as np
import pytest

from rcm_edu import RCMParams, exercises, fk, ik, jacobian, jog, tip_position
from rcm_edu.camera import focal_length_px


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
    assert repr(good).startswith("PASS")
    bad = checker(wrong)
    assert not bad.ok
    text = repr(bad)
    assert text.startswith("FAIL") and f"of {bad.n_cases} cases fail" in text
    assert bad.failures[0] in text
    missing = checker(not_implemented)
    assert not missing.ok and "not implemented yet" in missing.failures[0]


def test_seed_ik_fails_exactly_the_targets_with_positive_x():
    result = exercises.check_ik(seed_ik)
    # The checker's targets: the seed's atan(y/x) is wrong exactly where the tip's x > 0.
    from rcm_edu.exercises import _random_poses
    from rcm_edu.kinematics import tip_position

    targets = tip_position(_random_poses(result.n_cases, RCMParams(), seed=21))
    assert len(result.failures) == int((targets[:, 0] > 0).sum())
    assert 0.4 < len(result.failures) / result.n_cases < 0.6


def test_ik_checker_reports_the_miss_distance():
    result = exercises.check_ik(lambda p, l1: ik(p) + [0.0, 0.0, 0.001])  # 1 mm too deep
    assert len(result.failures) == result.n_cases
    assert "the tip lands 0.001 m away" in result.failures[0]


# -- notebook 03 --


def test_seed_intrinsics_fail_every_case_and_the_report_says_by_how_much():
    result = exercises.check_intrinsics(seed_intrinsics)
    assert len(result.failures) == result.n_cases
    # At the seed's own 1280x720, 60 deg: f is 4x too short (277 is the focal length of a 320-px camera).
    first = result.failures[0]
    assert first.startswith("1280x720 px, fov_x 60.0 deg:")
    assert f"fx off by {focal_length_px(1280, 60.0) - 277:.3g} px" in first and "cx off by 0.5 px" in first
    assert abs(focal_length_px(320, 60.0) - 277) < 0.2


def test_the_half_pixel_principal_point_alone_fails_by_half_a_pixel():
    def centre_at_half_size(width, height, fov_x_deg):
        K = right_intrinsics(width, height, fov_x_deg)
        K[:2, 2] = width / 2, height / 2
        return K

    result = exercises.check_intrinsics(centre_at_half_size)
    assert len(result.failures) == result.n_cases
    assert all(f.endswith("cx off by 0.5 px, cy off by 0.5 px") for f in result.failures)


def test_seed_intrinsics_in_pixel_to_camera_fail_all_but_the_principal_point():
    result = exercises.check_pixel_to_camera(seed_pixel_to_camera)
    assert len(result.failures) == result.n_cases


def test_pixel_to_camera_cases_are_checked_against_projection():
    # The oracle: a point in front of the camera projects to (u, v) with z as its third coordinate.
    cam = exercises._cameras(32, 10)[3]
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
    for label, t, y, target, band, wn, zeta in exercises._step_cases(40, seed=51):
        want = exercises.step_metrics(t, y, target, band=band).settling_time
        if not np.isfinite(want):
            assert np.abs(y[-1] - target) > band * abs(target - y[0]), label
            continue
        y0, step = y[0], target - y[0]

        def gap(s, y0=y0, step=step, wn=wn, zeta=zeta, target=target, band=band):
            return abs(y0 + step * exercises._second_order_step(np.array(s), wn, zeta) - target) - band * abs(step)

        i = np.nonzero(np.abs(y - target) > band * abs(step))[0][-1]
        lo, hi = t[i], t[i + 1]
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if gap(mid) > 0 else (lo, mid)
        assert abs(want - lo) < 1e-4, label  # a tenth of a sample


def test_settling_time_cases_include_overshoot_and_logs_that_never_settle():
    cases = exercises._step_cases(40, seed=51)
    overshoots = [exercises.step_metrics(t, y, g, band=b).overshoot for _, t, y, g, b, *_ in cases]
    never = [not np.isfinite(exercises.step_metrics(t, y, g, band=b).settling_time) for _, t, y, g, b, *_ in cases]
    assert sum(o > 0.05 for o in overshoots) >= 15 and sum(o == 0 for o in overshoots) >= 3
    assert sum(never) == 4
    # A downward step, so that a sign slip shows.
    assert any(g < y[0] for _, _, y, g, *_ in cases)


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
        kp, kd = exercises.pd_gains(m, wn, zeta)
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
    theta1 = exercises._random_poses(result.n_cases, RCMParams(), seed=64)[:, 0]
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
