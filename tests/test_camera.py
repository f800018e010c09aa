"""The pinhole camera model against OpenCV, PyBullet's own matrix helpers and round trips."""

import math

import cv2
import numpy as np
import pybullet
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcm_edu import CameraSpec, InputError, PinholeCamera, RCMParams, camera_pose, linearize_depth, pixel_to_world
from rcm_edu.camera import (
    camera_to_world,
    depth_to_buffer,
    depth_to_points,
    focal_length_px,
    image_to_camera,
    opengl_pose,
    view_matrix,
    world_to_camera,
    world_to_pixel,
)

CAM = PinholeCamera.from_spec(CameraSpec())
# An asymmetric camera, so that a swapped fx/fy or cx/cy would show.
ODD = PinholeCamera(640, 400, 510.0, 530.0, 300.25, 210.75, near=0.02, far=3.0)


def random_pose(rng):
    """A random rigid transform (4x4) from a random rotation vector (OpenCV's Rodrigues)."""
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rng.normal(size=3))[0]
    T[:3, 3] = rng.uniform(-0.5, 0.5, size=3)
    return T


def test_default_camera_is_the_seed_image_with_a_60_degree_horizontal_fov():
    assert (CAM.width, CAM.height) == (1280, 720)
    expected_f = 640 / math.tan(math.radians(30))  # 1108.5 px, not the seed's 277
    assert CAM.fx == pytest.approx(expected_f) and CAM.fy == pytest.approx(expected_f)
    assert (CAM.cx, CAM.cy) == (639.5, 359.5)
    assert CAM.fov_x_deg == pytest.approx(60.0) and CAM.fov_y_deg == pytest.approx(CameraSpec().fov_y_deg)
    assert (CAM.near, CAM.far) == (CameraSpec().near, CameraSpec().far)


def test_277_is_the_focal_length_of_a_320_pixel_60_degree_camera():
    assert focal_length_px(320, 60.0) == pytest.approx(277.128, abs=1e-3)
    assert focal_length_px(1280, 60.0) / focal_length_px(320, 60.0) == pytest.approx(4.0)


def test_from_fov_matches_pybullet_projection_matrix():
    # PyBullet's computeProjectionMatrixFOV takes the vertical field of view in degrees.
    fov_y, w, h = 41.0, 800, 600
    P = pybullet.computeProjectionMatrixFOV(fov_y, w / h, 0.05, 4.0)
    from_pb = PinholeCamera.from_projection_matrix(P, w, h)
    from_fov = PinholeCamera.from_fov(w, h, fov_y, 0.05, 4.0)
    assert from_pb.fx == pytest.approx(from_fov.fx, rel=1e-6)
    assert from_pb.fy == pytest.approx(from_fov.fy, rel=1e-6)
    # The Intrinsics contract: a symmetric frustum gives TinyRenderer's (W/2, H/2 - 1).
    assert (from_pb.cx, from_pb.cy) == pytest.approx((w / 2, h / 2 - 1), abs=1e-9)
    assert (from_pb.near, from_pb.far) == pytest.approx((0.05, 4.0), rel=1e-5)


def test_projection_matrix_of_the_tinyrenderer_centred_camera_is_pybullets_symmetric_frustum():
    cam = PinholeCamera(1280, 720, CAM.fx, CAM.fy, 640.0, 359.0, CAM.near, CAM.far)
    expected = pybullet.computeProjectionMatrixFOV(CAM.fov_y_deg, 1280 / 720, CAM.near, CAM.far)
    np.testing.assert_allclose(cam.projection_matrix(), expected, rtol=1e-6, atol=1e-7)


def test_centred_camera_is_rendered_with_the_half_pixel_shifted_frustum():
    P = np.reshape(CAM.projection_matrix(), (4, 4), order="F")
    assert P[0, 2] == pytest.approx(1 / 1280) and P[1, 2] == pytest.approx(1 / 720)


@pytest.mark.parametrize("cam", [CAM, ODD])
def test_projection_matrix_round_trip(cam):
    back = PinholeCamera.from_projection_matrix(cam.projection_matrix(), cam.width, cam.height)
    for name in ("fx", "fy", "cx", "cy", "near", "far"):
        assert getattr(back, name) == pytest.approx(getattr(cam, name), rel=1e-12), name


@pytest.mark.parametrize("cam", [CAM, ODD])
def test_camera_to_pixel_equals_opencv_project_points(cam):
    rng = np.random.default_rng(1)
    p_cam = np.column_stack([rng.uniform(-0.3, 0.3, (500, 2)), rng.uniform(0.05, 2.0, 500)])
    expected, _ = cv2.projectPoints(p_cam, np.zeros(3), np.zeros(3), cam.K, None)
    np.testing.assert_allclose(cam.camera_to_pixel(p_cam), expected[:, 0, :], atol=1e-9)


def test_world_to_pixel_equals_opencv_project_points_with_the_camera_pose():
    rng = np.random.default_rng(2)
    T = random_pose(rng)
    p_cam = np.column_stack([rng.uniform(-0.3, 0.3, (300, 2)), rng.uniform(0.05, 2.0, 300)])
    p_world = p_cam @ T[:3, :3].T + T[:3, 3]
    T_cam_world = np.linalg.inv(T)
    rvec = cv2.Rodrigues(T_cam_world[:3, :3])[0]
    expected, _ = cv2.projectPoints(p_world, rvec, T_cam_world[:3, 3], ODD.K, None)
    np.testing.assert_allclose(world_to_pixel(p_world, ODD, T), expected[:, 0, :], atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.5, 1279.5), st.floats(-0.5, 719.5), st.floats(0.01, 2.0))
def test_camera_to_pixel_inverts_pixel_to_camera(u, v, z):
    p = CAM.pixel_to_camera(u, v, z)
    assert p[2] == pytest.approx(z, rel=1e-12)
    np.testing.assert_allclose(CAM.camera_to_pixel(p), [u, v], atol=1e-9)


def test_the_four_steps_compose_to_pixel_to_world_and_invert():
    rng = np.random.default_rng(3)
    T = camera_pose(rng.uniform(RCMParams().limits[:, 0], RCMParams().limits[:, 1]), RCMParams())
    u, v, z = rng.uniform(0, 1279, 100), rng.uniform(0, 719, 100), rng.uniform(0.05, 1.5, 100)
    xy = CAM.pixel_to_image(u, v)
    np.testing.assert_allclose(xy, np.column_stack([(u - CAM.cx) / CAM.fx, (v - CAM.cy) / CAM.fy]))
    p_cam = image_to_camera(xy, z)
    np.testing.assert_allclose(p_cam, np.column_stack([xy * z[:, None], z]))
    p_world = camera_to_world(p_cam, T)
    np.testing.assert_allclose(p_world, (T @ np.column_stack([p_cam, np.ones(100)]).T).T[:, :3])
    np.testing.assert_allclose(pixel_to_world(u, v, z, CAM, T), p_world, atol=1e-15)
    np.testing.assert_allclose(world_to_camera(p_world, T), p_cam, atol=1e-12)
    np.testing.assert_allclose(world_to_pixel(p_world, CAM, T), np.column_stack([u, v]), atol=1e-8)


def test_depth_to_points_is_the_per_pixel_path_over_the_whole_image():
    rng = np.random.default_rng(4)
    depth = rng.uniform(0.1, 1.0, (ODD.height, ODD.width))
    T = random_pose(rng)
    cloud = depth_to_points(depth, ODD, T)
    assert cloud.shape == (ODD.height, ODD.width, 3)
    for v, u in rng.integers(0, [ODD.height, ODD.width], size=(20, 2)):
        np.testing.assert_allclose(cloud[v, u], pixel_to_world(u, v, depth[v, u], ODD, T), atol=1e-15)
    with pytest.raises(InputError, match=r"shape \(400, 640\)"):
        depth_to_points(depth[:10], ODD)


def test_linearize_depth_inverts_the_opengl_projection():
    # The buffer of a point at metric depth z, computed with PyBullet's own projection matrix.
    near, far = 0.01, 2.0
    P = np.reshape(pybullet.computeProjectionMatrixFOV(40.0, 1.0, near, far), (4, 4), order="F")
    z = np.geomspace(1.01 * near, 0.99 * far, 50)  # inside, against the float32 matrix
    clip = P @ np.stack([np.zeros_like(z), np.zeros_like(z), -z, np.ones_like(z)])  # OpenGL looks down -z
    buffer = (clip[2] / clip[3] + 1) / 2
    np.testing.assert_allclose(linearize_depth(buffer, near, far), z, rtol=1e-5)
    np.testing.assert_allclose(depth_to_buffer(z, near, far), buffer, atol=1e-6)
    np.testing.assert_allclose(linearize_depth(depth_to_buffer(z, near, far), near, far), z, rtol=1e-12)


def test_view_matrix_equals_pybullets_look_at():
    rng = np.random.default_rng(5)
    for _ in range(10):
        T = random_pose(rng)
        eye, forward, down = T[:3, 3], T[:3, 2], T[:3, 1]
        expected = pybullet.computeViewMatrix(eye, eye + forward, -down)
        np.testing.assert_allclose(view_matrix(T), expected, atol=1e-6)


def test_opengl_pose_flips_y_and_z_and_is_its_own_inverse():
    T = random_pose(np.random.default_rng(6))
    G = opengl_pose(T)
    np.testing.assert_allclose(G[:3, 0], T[:3, 0])
    np.testing.assert_allclose(G[:3, 1:3], -T[:3, 1:3])
    np.testing.assert_allclose(G[:3, 3], T[:3, 3])
    np.testing.assert_allclose(opengl_pose(G), T)


def test_bad_input_raises_with_a_message():
    with pytest.raises(InputError, match="fx must be a finite focal length > 0"):
        PinholeCamera(640, 480, -1.0, 500.0, 320.0, 240.0)
    with pytest.raises(InputError, match="0 < near < far"):
        PinholeCamera(640, 480, 500.0, 500.0, 320.0, 240.0, near=2.0, far=1.0)
    with pytest.raises(InputError, match="size must be positive integers"):
        PinholeCamera(640.5, 480, 500.0, 500.0, 320.0, 240.0)
    with pytest.raises(InputError, match=r"p_cam\[1\] is not in front of the camera: z = -0.1000 m"):
        CAM.camera_to_pixel([[0.0, 0.0, 1.0], [0.0, 0.0, -0.1]])
    with pytest.raises(InputError, match=r"p_cam\[1\] projects outside any image: z = 1e-300 m is too close"):
        CAM.camera_to_pixel([[0.0, 0.0, 1.0], [0.0, 1.3e7, 1e-300]])  # was inf with an overflow warning
    with pytest.raises(InputError, match=r"u must be finite; u\[1\] is nan"):
        CAM.pixel_to_camera([1.0, np.nan], [2.0, 3.0], 0.5)
    with pytest.raises(InputError, match=r"buffer must lie in \[0, 1\]; buffer\[2\] is 1.5"):
        linearize_depth([0.0, 0.5, 1.5], 0.01, 2.0)
    with pytest.raises(InputError, match="buffer must be finite"):
        linearize_depth(np.nan, 0.01, 2.0)
    with pytest.raises(InputError, match="16 floats"):
        PinholeCamera.from_projection_matrix(np.zeros(9), 640, 480)
    with pytest.raises(InputError, match=r"T_world_cam must have shape \(\.\.\., 4, 4\)"):
        camera_to_world([0.0, 0.0, 1.0], np.eye(3))


@pytest.mark.parametrize(("depth", "where"), [(0.0, r"depth is 0\.0"), (-0.2, r"depth is -0\.2"),
                                              ([0.3, -0.1], r"depth\[1\] is -0\.1")])
def test_depth_on_or_behind_the_camera_is_refused(depth, where):
    T = camera_pose(RCMParams().home)
    with pytest.raises(InputError, match=r"depth must be > 0 m .*; " + where):
        pixel_to_world([100.0, 200.0], [50.0, 60.0], depth, CAM, T)
    with pytest.raises(InputError, match=where):
        image_to_camera([[0.1, 0.2], [0.0, 0.0]], depth)


def test_from_projection_matrix_refuses_a_row_major_reshape_of_pybullets_floats():
    flat = pybullet.computeProjectionMatrixFOV(fov=40.0, aspect=4 / 3, nearVal=0.02, farVal=3.0)
    good = PinholeCamera.from_projection_matrix(np.reshape(flat, (4, 4), order="F"), 640, 480)
    assert math.isclose(good.near, 0.02, rel_tol=1e-5) and math.isclose(good.far, 3.0, rel_tol=1e-5)  # float32
    hint = r"transposed\? PyBullet's 16 floats are column-major: np\.reshape\(P, \(4, 4\), order='F'\)"
    with pytest.raises(InputError, match=hint):
        PinholeCamera.from_projection_matrix(np.reshape(flat, (4, 4)), 640, 480)
    with pytest.raises(InputError, match=hint):  # the same mistake, flattened again
        PinholeCamera.from_projection_matrix(np.reshape(flat, (4, 4)).flatten(order="F"), 640, 480)
