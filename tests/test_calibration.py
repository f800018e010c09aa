"""Calibration against the truth the simulator knows, OpenCV's projectPoints, synthetic AX = XB and Monte Carlo."""

import math

import cv2
import numpy as np
import pytest

from rcm_edu import NoSurfaceError, RCMSim
from rcm_edu.calibration import (
    BUDGET_TERMS,
    CalibrationError,
    CameraTruth,
    Checkerboard,
    add_board,
    click_covariance,
    click_jacobian,
    click_point,
    css_pixel,
    estimate_camera,
    find_corners,
    hand_eye,
    measure_tips,
    measured_frame,
    motion_axis_spread_deg,
    pivot_calibration,
    remove_board,
    render_truth,
    rotation_angle_deg,
)
from rcm_edu.camera import Camera, PinholeCamera, pixel_to_world
from rcm_edu.frame import Frame
from rcm_edu.imperfect import DepthModel, DistortedCamera, mounting, robust_depth, rotation_about
from rcm_edu.kinematics import fk

LENS = DistortedCamera(PinholeCamera(1280, 720, 1115.0, 1102.0, 644.0, 355.0), k1=-0.12, k2=0.04, p1=3e-4, p2=-2e-4,
                       k3=0.01)


@pytest.fixture(scope="module")
def sim():
    with RCMSim() as s:
        yield s


def _random_pose(rng, spread=1.0):
    T = np.eye(4)
    T[:3, :3] = rotation_about(rng.normal(size=3), rng.uniform(0.1, spread))
    T[:3, 3] = rng.uniform(-0.2, 0.2, 3)
    return T


# --- the distorted camera ----------------------------------------------------------------------


def test_distorted_projection_equals_opencv_projectpoints():
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(-0.1, 0.1, 200), rng.uniform(-0.06, 0.06, 200), rng.uniform(0.15, 0.4, 200)])
    expected = cv2.projectPoints(p, np.zeros(3), np.zeros(3), LENS.K, LENS.distortion)[0][:, 0]
    np.testing.assert_allclose(LENS.camera_to_pixel(p), expected, atol=1e-9)


def test_distorted_deprojection_inverts_projection_and_matches_opencv_undistort():
    rng = np.random.default_rng(2)
    u, v = rng.uniform(0, 1279, 300), rng.uniform(0, 719, 300)
    z = rng.uniform(0.1, 0.5, 300)
    p = LENS.pixel_to_camera(u, v, z)
    np.testing.assert_allclose(p[:, 2], z)
    np.testing.assert_allclose(LENS.camera_to_pixel(p), np.column_stack([u, v]), atol=1e-6)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    xy = cv2.undistortPoints(np.column_stack([u, v])[:, None], LENS.K, LENS.distortion, criteria=criteria)[:, 0]
    np.testing.assert_allclose(p[:, :2] / z[:, None], xy, atol=1e-7)


def test_distorted_camera_is_a_camera_and_makes_frames():
    assert isinstance(LENS, Camera)
    frame = Frame(np.zeros((720, 1280, 3), np.uint8), np.full((720, 1280), 0.3), np.zeros((720, 1280), int), LENS,
                  np.eye(4), np.zeros(3))
    p = frame.pixel_to_world(100.0, 50.0)
    np.testing.assert_allclose(frame.world_to_pixel(p), [100.0, 50.0], atol=1e-6)


def test_undistorted_lens_is_the_pinhole():
    cam = PinholeCamera.from_spec()
    lens = DistortedCamera.from_pinhole(cam)
    p = np.array([[0.03, -0.02, 0.25], [-0.1, 0.05, 0.3]])
    np.testing.assert_allclose(lens.camera_to_pixel(p), cam.camera_to_pixel(p))


# --- rendering through the true camera ---------------------------------------------------------


def test_rendered_board_corners_are_where_opencv_projects_them_through_the_truth(sim):
    """The distortion map and the true mounting: the corners found in the image lie where projectPoints puts them."""
    truth = CameraTruth.realistic(sim, seed=3)
    board = Checkerboard()
    from rcm_edu.calibration import board_views

    q = board_views(sim.params, sim.camera, board, 1, np.random.default_rng(0))[0]
    ids = add_board(sim, board)
    try:
        sim.reset(q)
        frame = render_truth(sim, truth, np.random.default_rng(0))
    finally:
        remove_board(sim, ids)
    T_cam_world = np.linalg.inv(sim.link_pose(sim.tip_link) @ truth.T_c_cam)
    rvec = cv2.Rodrigues(T_cam_world[:3, :3])[0]
    expected = cv2.projectPoints(board.object_points(), rvec, T_cam_world[:3, 3], truth.camera.K,
                                 truth.camera.distortion)[0][:, 0]
    corners = find_corners(frame.rgb, board, expected)
    assert corners is not None
    error = np.linalg.norm(corners - expected, axis=1)
    assert np.sqrt(np.mean(error ** 2)) < 0.3 and error.max() < 0.8  # px: blur, noise and rasterisation


def test_ideal_truth_is_the_simulators_camera(sim):
    truth = CameraTruth.ideal(sim)
    np.testing.assert_allclose(truth.T_c_cam, [[1, 0, 0, 0], [0, 1, 0, -sim.params.b], [0, 0, 1, -sim.params.a],
                                               [0, 0, 0, 1]])
    sim.reset(sim.params.home)
    frame = render_truth(sim, truth)
    np.testing.assert_allclose(frame.T_world_cam, sim.camera_pose(), atol=1e-6)
    reference = sim.render()
    inside = reference.surface & frame.surface
    assert inside.mean() > 0.9
    difference = np.abs(frame.depth[inside] - reference.depth[inside])
    assert np.median(difference) < 1e-4 and np.mean(difference > 2e-3) < 0.01  # m; the misses are edge pixels


# --- hand-eye ----------------------------------------------------------------------------------


def test_hand_eye_recovers_a_known_X_from_synthetic_AX_XB():
    rng = np.random.default_rng(4)
    X = _random_pose(rng, 0.5)
    T_world_board = _random_pose(rng)
    T_world_C = [_random_pose(rng, 1.5) for _ in range(10)]
    T_cam_board = [np.linalg.inv(T @ X) @ T_world_board for T in T_world_C]
    estimate = hand_eye(T_world_C, T_cam_board)
    np.testing.assert_allclose(estimate, X, atol=1e-6)


def _roll_deg(T_c_cam, params) -> float:
    """The turn (degrees) of ``C_cam T``'s optical frame about its own z axis (the needle's), from the seed's."""
    R = mounting(params)[:3, :3].T @ T_c_cam[:3, :3]
    return math.degrees(math.atan2(R[1, 0], R[0, 0]))


ROLL = mounting(rotation_deg=2.0, axis=(0.0, 0.0, 1.0))  # the camera turned 2 degrees about the needle


def test_the_seeds_a_b_model_cannot_express_a_roll():
    """Whatever a and b, the seed's C_cam T is a pure shift: its rotation is the identity, 2 degrees off ROLL."""
    from rcm_edu.params import RCMParams

    for a, b in [(0.1, 0.02), (0.05, 0.0), (0.2, 0.03)]:
        T = mounting(RCMParams(a=a, b=b))
        np.testing.assert_array_equal(T[:3, :3], np.eye(3))
        assert rotation_angle_deg(T[:3, :3].T @ ROLL[:3, :3]) == pytest.approx(2.0)


def test_calibration_recovers_a_roll_from_the_robots_own_poses_and_noisy_corners(sim):
    """The views the robot can reach (plan_views), the corners OpenCV's projectPoints puts through a lens and a
    camera turned 2 degrees about the needle, plus 0.15 px noise: calibrate_corners finds the roll."""
    from rcm_edu.calibration import calibrate_corners, plan_views

    board = Checkerboard()
    rng = np.random.default_rng(8)
    qs = plan_views(sim.params, sim.camera, board, 20, rng)
    T_world_board = np.eye(4)
    T_world_board[:3, 3] = [*board.center, board.height]
    local = board.object_points() - T_world_board[:3, 3]
    corners = []
    for q in qs:
        truth = np.linalg.inv(fk(q, sim.params) @ ROLL) @ T_world_board
        seen = cv2.projectPoints(local, cv2.Rodrigues(truth[:3, :3])[0], truth[:3, 3], LENS.K, LENS.distortion)[0]
        corners.append(seen[:, 0] + rng.normal(0.0, 0.15, seen[:, 0].shape))
    result = calibrate_corners(sim, qs, corners, board)
    assert result.ok and result.error is None  # no truth given
    assert _roll_deg(ROLL, sim.params) == pytest.approx(2.0)
    assert _roll_deg(result.T_c_cam, sim.params) == pytest.approx(2.0, abs=0.05)
    assert rotation_angle_deg(ROLL[:3, :3].T @ result.T_c_cam[:3, :3]) < 0.1
    assert np.linalg.norm(result.T_c_cam[:3, 3] - ROLL[:3, 3]) < 5e-4
    assert math.hypot(result.camera.cx - LENS.cx, result.camera.cy - LENS.cy) < 1.0


@pytest.mark.slow
def test_estimate_camera_recovers_a_roll_of_the_mounting_from_rendered_views(sim):
    """The rendered images of a camera turned 2 degrees about the needle: estimate_camera finds the turn."""
    from dataclasses import replace

    truth = replace(CameraTruth.realistic(sim, seed=1), T_c_cam=ROLL)
    result = estimate_camera(sim, n_views=20, seed=1, truth=truth)
    assert result.ok, result.message
    assert _roll_deg(result.T_c_cam, sim.params) == pytest.approx(2.0, abs=0.05)
    assert result.error.rotation_deg < 0.05 and result.error.translation_mm < 0.5


def test_motion_axis_spread_is_zero_for_turns_about_one_axis():
    rng = np.random.default_rng(5)
    base = _random_pose(rng)
    about_one = [base @ np.block([[rotation_about([0, 1, 1], a), np.zeros((3, 1))], [np.zeros((1, 3)), 1]])
                 for a in np.linspace(0, 0.8, 6)]
    assert motion_axis_spread_deg(about_one) < 1e-3
    assert motion_axis_spread_deg([_random_pose(rng) for _ in range(6)]) > 20


def test_rotation_angle_of_a_known_turn():
    assert rotation_angle_deg(rotation_about([1, 2, 3], math.radians(7.0))) == pytest.approx(7.0)


# --- estimate_camera: the "Done when" ------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(8))
def test_estimate_camera_recovers_the_truth_with_every_imperfection_on(sim, seed):
    """20 views, blur 0.8 px, noise 2 grey levels, k1 = -0.12, a mounting turned by 1 degree: the issue's bounds.

    Eight seeds, each its own truth (intrinsics, distortion, mounting) and views: about 40 s each on 2 cores.
    """
    q_before = sim.q
    result = estimate_camera(sim, n_views=20, seed=seed)
    assert result.ok, result.message
    truth = result.truth
    assert rotation_angle_deg(truth.T_c_cam[:3, :3]) == pytest.approx(1.0)
    # the truth is far enough from nominal that a calibration is needed
    assert abs(truth.camera.fx / sim.camera.fx - 1) + abs(truth.camera.fy / sim.camera.fy - 1) > 1e-3
    assert abs(result.camera.fx / truth.camera.fx - 1) < 0.005
    assert abs(result.camera.fy / truth.camera.fy - 1) < 0.005
    assert math.hypot(result.camera.cx - truth.camera.cx, result.camera.cy - truth.camera.cy) < 1.0
    assert np.linalg.norm(result.T_c_cam[:3, 3] - truth.T_c_cam[:3, 3]) < 0.001
    assert rotation_angle_deg(truth.T_c_cam[:3, :3].T @ result.T_c_cam[:3, :3]) < 0.5
    assert result.error.focal_pct < 0.5 and result.error.principal_px < 1.0
    assert result.reprojection_error < 0.5
    assert abs(result.camera.k1 - truth.camera.k1) < 0.02
    np.testing.assert_allclose(sim.q, q_before)  # the robot is put back


def test_too_few_views_that_see_the_board_raise_and_say_how_many(sim):
    away = [[2.0, -0.6, 0.2], [2.2, -0.7, 0.2], [2.4, -0.6, 0.2]]  # looking away from the board
    with pytest.raises(CalibrationError, match="only 0 of 3 views saw the whole board"):
        estimate_camera(sim, poses=away)
    with pytest.raises(ValueError, match=r"only \d of 3 views"):
        estimate_camera(sim, n_views=3)


@pytest.mark.slow
def test_motions_about_one_axis_are_refused_with_a_message(sim):
    board = Checkerboard()
    from rcm_edu.calibration import board_views

    base = board_views(sim.params, sim.camera, board, 1, np.random.default_rng(0))[0]
    # pitch and insertion only; pitched up, the board stays clear of the needle at the image's bottom
    poses = [[base[0], base[1] + t, base[2] + s] for t in (-0.05, -0.04, -0.03, -0.02, -0.01) for s in (0.0, 0.01)]
    result = estimate_camera(sim, poses=poses, board=board)
    assert not result.ok and result.T_c_cam is None and result.error is None
    assert "one axis" in result.message
    assert result.camera.fx > 0  # the intrinsics are still estimated


# --- depth model -----------------------------------------------------------------------------------


def test_depth_noise_grows_with_the_square_of_the_range():
    model = DepthModel(noise_at_1m=0.004, step=0.0, bias=0.0, edge_jump=math.inf)
    rng = np.random.default_rng(6)
    for z in (0.2, 0.5):
        measured, valid = model.measure(np.full((200, 200), z), rng)
        assert valid.all()
        assert np.std(measured - z) == pytest.approx(0.004 * z ** 2, rel=0.03)


def test_depth_is_quantised_biased_and_missing_at_edges():
    model = DepthModel(noise_at_1m=0.0, step=0.001, bias=0.002, edge_jump=0.01)
    depth = np.full((10, 10), 0.3)
    depth[:, 5:] = 0.5  # an edge between columns 4 and 5
    measured, valid = model.measure(depth, np.random.default_rng(0))
    assert not valid[:, 4].any() and not valid[:, 5].any() and valid[:, :4].all() and valid[:, 6:].all()
    assert np.isnan(measured[~valid]).all()
    np.testing.assert_allclose(measured[:, :4], 0.302)
    np.testing.assert_allclose(measured[valid] / 0.001, np.round(measured[valid] / 0.001), atol=1e-9)


def test_missing_depth_gives_no_surface_and_a_robust_depth_skips_it(sim):
    sim.reset(sim.params.home)
    frame = sim.render()
    noisy, valid = measured_frame(frame, DepthModel(), np.random.default_rng(0))
    iv, iu = np.argwhere(~valid & frame.surface)[0]
    with pytest.raises(NoSurfaceError):
        noisy.pixel_to_world(float(iu), float(iv))
    z, how = robust_depth(np.where(valid, noisy.depth, np.nan), valid, iu, iv, window=7)
    assert "median" in how and abs(z - frame.depth[iv, iu]) < 0.02


# --- pivot calibration -------------------------------------------------------------------------


def test_pivot_calibration_finds_the_simulators_remote_centre_within_its_stated_uncertainty(sim):
    misses = []
    for seed in range(8):
        n, d, p = measure_tips(sim, noise=0.0005, seed=seed)
        result = pivot_calibration(n, d, p, noise=0.0005)
        assert result.ok
        sigma = np.sqrt(np.diag(result.covariance))
        misses.append((result.centre - [0.0, 0.0, sim.params.l1]) / sigma[:3])
        assert abs(result.insertion_offset) < 5 * sigma[3]
        assert result.rms == pytest.approx(0.0005, rel=0.3)
    misses = np.array(misses)
    assert np.abs(misses).max() < 4.5
    assert 0.5 < np.std(misses) < 1.6  # the stated covariance is the spread, neither far too small nor too large


def test_pivot_calibration_refuses_parallel_needle_lines():
    n = np.tile([0.0, 0.0, -1.0], (6, 1))
    d = np.linspace(0.1, 0.2, 6)
    p = np.array([0.0, 0.0, 0.3]) + (d[:, None]) * n
    result = pivot_calibration(n, d, p, noise=1e-4)
    assert not result.ok and "parallel" in result.message and result.centre is None


# --- the error budget -------------------------------------------------------------------------


def _case():
    q = np.array([0.2, -1.0, 0.22])
    T_world_C = fk(q)
    T_c_cam = mounting(rotation_deg=1.0, axis=[0.3, 1.0, 0.2])
    return 900.0, 200.0, 0.25, (1108.5, 1108.5, 639.5, 359.5), T_world_C, T_c_cam


def test_click_point_is_the_packages_pixel_to_world():
    u, v, z, k, T_world_C, T_c_cam = _case()
    camera = PinholeCamera(1280, 720, *k)
    np.testing.assert_allclose(click_point(u, v, z, k, T_world_C, T_c_cam),
                               pixel_to_world(u, v, z, camera, T_world_C @ T_c_cam), atol=1e-12)


def test_click_jacobian_equals_finite_differences():
    u, v, z, k, T_world_C, T_c_cam = _case()
    J = click_jacobian(u, v, z, k, T_world_C, T_c_cam)
    assert J.shape == (3, len(BUDGET_TERMS))
    base = np.array([u, v, z, *k, 0, 0, 0, 0, 0, 0], float)

    def point(x):
        return click_point(x[0], x[1], x[2], x[3:7], T_world_C, T_c_cam, x[7:10], x[10:13])

    numeric = np.column_stack([(point(base + h * e) - point(base - h * e)) / (2 * h)
                               for e, h in zip(np.eye(13), [1e-3] * 2 + [1e-6] + [1e-3] * 4 + [1e-7] * 6,
                                               strict=True)])
    np.testing.assert_allclose(J, numeric, rtol=1e-5, atol=1e-9)


def test_first_order_budget_agrees_with_monte_carlo_within_20_percent():
    """2000 draws of every term through the package's pixel_to_world: the spread is the linear budget's."""
    u, v, z, k, T_world_C, T_c_cam = _case()
    sigmas = np.array([css_pixel() / math.sqrt(12)] * 2 + [DepthModel().sigma(z)] + [3.0, 3.0, 1.0, 1.0]
                      + [0.0005] * 3 + [math.radians(0.1)] * 3)
    covariance, contributions = click_covariance(click_jacobian(u, v, z, k, T_world_C, T_c_cam), sigmas)
    np.testing.assert_allclose(contributions.sum(), np.trace(covariance))
    rng = np.random.default_rng(7)
    draws = rng.normal(size=(2000, 13)) * sigmas
    points = []
    for e in draws:
        fx, fy, cx, cy = np.array(k) + e[3:7]
        camera = PinholeCamera(1280, 720, fx, fy, cx, cy)
        turn = np.eye(4)
        turn[:3, :3] = rotation_about(e[10:13], float(np.linalg.norm(e[10:13])))
        turn[:3, 3] = e[7:10]
        points.append(pixel_to_world(u + e[0], v + e[1], z + e[2], camera, T_world_C @ T_c_cam @ turn))
    spread = math.sqrt(np.trace(np.cov(np.array(points).T)))
    assert spread == pytest.approx(math.sqrt(np.trace(covariance)), rel=0.2)


# --- bad input ------------------------------------------------------------------------------------


@pytest.mark.parametrize("call, match", [
    (lambda sim: estimate_camera(None), "sim"),
    (lambda sim: estimate_camera(sim, n_views=0), "n_views"),
    (lambda sim: estimate_camera(sim, n_views="20"), "n_views"),
    (lambda sim: estimate_camera(sim, poses=[[0.0, 0.0, 0.2]]), "theta2"),
    (lambda sim: measure_tips(sim, noise=-1.0), "noise"),
    (lambda sim: pivot_calibration(np.zeros((3, 3)), np.zeros(2), np.zeros((3, 3)), 1e-4), "insertions"),
    (lambda sim: pivot_calibration(np.full((3, 3), np.nan), np.zeros(3), np.zeros((3, 3)), 1e-4), "finite"),
    (lambda sim: robust_depth(np.zeros((5, 5)), np.ones((5, 5)), 2, 2, window=4), "odd"),
    (lambda sim: robust_depth(np.zeros((5, 5)), np.ones((5, 5)), float("nan"), 2), "u"),
    (lambda sim: DepthModel(noise_at_1m=-0.1), "noise_at_1m"),
    (lambda sim: DistortedCamera(PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5), k1=float("nan")), "k1"),
    (lambda sim: DistortedCamera((640, 480, 500.0, 500.0, 319.5, 239.5)), "pinhole"),
])
def test_bad_input_raises_a_value_error_naming_the_argument(sim, call, match):
    with pytest.raises(ValueError, match=match):
        call(sim)


# --- the checkers of notebook 07's exercises ----------------------------------------------------------------------


def _pivot_normal_equations(n, d, p):
    """A valid alternative to lstsq: the 4x4 normal equations of p_i = c + (d_i + delta) n_i, solved."""
    A = np.hstack([np.tile(np.eye(3), (len(n), 1)), n.reshape(-1, 1)])
    return np.linalg.solve(A.T @ A, A.T @ (p - d[:, None] * n).ravel())[:3]


@pytest.mark.parametrize("answer, passes", [
    (lambda n, d, p: pivot_calibration(n, d, p, 3e-4).centre, True),
    (_pivot_normal_equations, True),
    (lambda n, d, p: np.mean(p - d[:, None] * n, axis=0), False),  # the insertion offset left out
    (lambda n, d, p: np.linalg.lstsq(np.hstack([np.tile(np.eye(3), (len(n), 1)), n.reshape(-1, 1)]),
                                     p.ravel(), rcond=None)[0][:3], False),  # the insertions not subtracted
    (lambda n, d, p: np.mean(p, axis=0), False),  # the tips' centroid
])
def test_check_pivot_accepts_least_squares_and_rejects_plausible_mistakes(answer, passes):
    from rcm_edu.calibration import check_pivot

    assert check_pivot(answer).ok is passes


@pytest.mark.parametrize("answer, passes", [
    (lambda J, s: math.sqrt(float(np.trace(click_covariance(J, s)[0]))), True),
    (lambda J, s: float(np.sqrt(np.sum((np.linalg.norm(J, axis=0) * s) ** 2))), True),  # term by term
    (lambda J, s: float(np.sum(np.linalg.norm(J, axis=0) * s)), False),  # sizes added, not variances
    (lambda J, s: float(np.sqrt(np.trace(J @ np.diag(s) @ J.T))), False),  # sigmas not squared
    (lambda J, s: float(np.max(np.linalg.norm(J, axis=0) * s)), False),  # the largest term alone
])
def test_check_tip_spread_accepts_the_rms_and_rejects_plausible_mistakes(answer, passes):
    from rcm_edu.calibration import check_tip_spread

    assert check_tip_spread(answer).ok is passes


# --- clicks through a calibrated camera -----------------------------------------------------------------------------


def test_a_model_calibrated_at_1280_reads_a_640_image_as_its_truth_does(sim):
    """The truth and the model are the same camera (calibrated at 1280x720) on a 640x360 sim: both are resized,
    so the point the model reads at a pixel with exact depth is the point the truth's frame sees there."""
    from dataclasses import replace

    from rcm_edu import CameraSpec
    from rcm_edu.calibration import CalibratedCamera

    truth = replace(CameraTruth.realistic(sim, seed=4), depth=None)
    model = CalibratedCamera(truth.camera, truth.T_c_cam, truth)
    with RCMSim(camera=CameraSpec(640, 360)) as small:
        small.reset(small.params.home)
        frame, true = model.frames_at(small, small.params.home)
        assert (frame.camera.width, frame.camera.height) == (true.camera.width, true.camera.height) == (640, 360)
        assert frame.camera.fx == pytest.approx(truth.camera.fx / 2)
        np.testing.assert_allclose(frame.T_world_cam, true.T_world_cam, atol=1e-6)
        v, u = np.argwhere(np.isin(true.seg, small.target_ids))[::37].T
        seen = frame.pixel_to_world(u, v)
        np.testing.assert_allclose(seen, true.pixel_to_world(u, v), atol=1e-6)
        # oracle: the 1280x720 lens (OpenCV) through the same point of the sensor, (u + 1/2) 2 - 1/2, cast exactly
        from oracles import ray_hits

        full = np.column_stack([(u + 0.5) * 2 - 0.5, (v + 0.5) * 2 - 0.5])
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
        xy = cv2.undistortPoints(full[:, None], truth.camera.K, truth.camera.distortion, criteria=criteria)[:, 0]
        T = small.link_pose(small.tip_link) @ truth.T_c_cam
        rays = np.column_stack([xy, np.ones(len(xy))]) @ T[:3, :3].T
        t, _ = ray_hits(small.scene, T[:3, 3], rays)
        miss = np.linalg.norm(seen - (T[:3, 3] + t[:, None] * rays), axis=1)
        assert len(miss) > 50 and np.median(miss) < 3e-4 and np.mean(miss < 2e-3) > 0.9  # rendered depth; edges
        z, how = model.depth_at(frame, float(u[0]), float(v[0]))
        assert z == frame.depth[v[0], u[0]] and "exact" in how
