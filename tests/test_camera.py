"""The camera model against OpenCV, PyBullet's own matrix helpers and round trips; the Camera protocol."""

import math
import subprocess
import sys

import cv2
import numpy as np
import pybullet
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcm_edu import (
    CameraSpec,
    Frame,
    InputError,
    NoSurfaceError,
    PinholeCamera,
    RCMParams,
    camera_pose,
    linearize_depth,
    pixel_to_world,
)
from rcm_edu.camera import (
    Camera,
    camera_to_world,
    depth_to_buffer,
    depth_to_points,
    focal_length_px,
    image_to_camera,
    world_to_camera,
    world_to_pixel,
)
from rcm_edu.frustum import opengl_pose, pinhole_from_projection, projection_matrix, view_matrix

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
    from_pb = pinhole_from_projection(P, w, h)
    from_fov = PinholeCamera.from_fov(w, h, fov_y, 0.05, 4.0)
    assert from_pb.fx == pytest.approx(from_fov.fx, rel=1e-6)
    assert from_pb.fy == pytest.approx(from_fov.fy, rel=1e-6)
    # The Intrinsics contract: a symmetric frustum gives TinyRenderer's (W/2, H/2 - 1).
    assert (from_pb.cx, from_pb.cy) == pytest.approx((w / 2, h / 2 - 1), abs=1e-9)
    assert (from_pb.near, from_pb.far) == pytest.approx((0.05, 4.0), rel=1e-5)


def test_projection_matrix_of_the_tinyrenderer_centred_camera_is_pybullets_symmetric_frustum():
    cam = PinholeCamera(1280, 720, CAM.fx, CAM.fy, 640.0, 359.0, CAM.near, CAM.far)
    expected = pybullet.computeProjectionMatrixFOV(CAM.fov_y_deg, 1280 / 720, CAM.near, CAM.far)
    np.testing.assert_allclose(projection_matrix(cam), expected, rtol=1e-6, atol=1e-7)


def test_centred_camera_is_rendered_with_the_half_pixel_shifted_frustum():
    P = np.reshape(projection_matrix(CAM), (4, 4), order="F")
    assert P[0, 2] == pytest.approx(1 / 1280) and P[1, 2] == pytest.approx(1 / 720)


@pytest.mark.parametrize("cam", [CAM, ODD])
def test_projection_matrix_round_trip(cam):
    back = pinhole_from_projection(projection_matrix(cam), cam.width, cam.height)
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
        pinhole_from_projection(np.zeros(9), 640, 480)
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


def test_pinhole_from_projection_refuses_a_row_major_reshape_of_pybullets_floats():
    flat = pybullet.computeProjectionMatrixFOV(fov=40.0, aspect=4 / 3, nearVal=0.02, farVal=3.0)
    good = pinhole_from_projection(np.reshape(flat, (4, 4), order="F"), 640, 480)
    assert math.isclose(good.near, 0.02, rel_tol=1e-5) and math.isclose(good.far, 3.0, rel_tol=1e-5)  # float32
    hint = r"transposed\? PyBullet's 16 floats are column-major: np\.reshape\(P, \(4, 4\), order='F'\)"
    with pytest.raises(InputError, match=hint):
        pinhole_from_projection(np.reshape(flat, (4, 4)), 640, 480)
    with pytest.raises(InputError, match=hint):  # the same mistake, flattened again
        pinhole_from_projection(np.reshape(flat, (4, 4)).flatten(order="F"), 640, 480)


# --- the Camera protocol: a second camera model drives Frame -------------------------------------------


class EquidistantFisheye:
    """A camera model that is not a pinhole: the equidistant fisheye, pixel radius ``r = f * angle off the axis``.

    Written here, from the model's definition only, to drive :class:`Frame` and :func:`pixel_to_world`
    through the :class:`Camera` protocol (no fx/fy/cx/cy/K for them to read).
    """

    def __init__(self, width, height, f, far=2.0):
        self.width, self.height, self.f, self.far = width, height, f, far
        self.cx, self.cy = (width - 1) / 2, (height - 1) / 2

    def pixel_to_camera(self, u, v, depth):
        du, dv = np.asarray(u, float) - self.cx, np.asarray(v, float) - self.cy
        angle, azimuth = np.hypot(du, dv) / self.f, np.arctan2(dv, du)
        ray = np.stack([np.sin(angle) * np.cos(azimuth), np.sin(angle) * np.sin(azimuth), np.cos(angle)], axis=-1)
        return ray * (np.asarray(depth, float) / np.cos(angle))[..., None]  # depth is z, not the ray length

    def camera_to_pixel(self, p_cam):
        p = np.asarray(p_cam, float)
        angle = np.arctan2(np.hypot(p[..., 0], p[..., 1]), p[..., 2])
        azimuth = np.arctan2(p[..., 1], p[..., 0])
        return np.stack([self.cx + self.f * angle * np.cos(azimuth), self.cy + self.f * angle * np.sin(azimuth)], -1)

    def contains(self, u, v):
        u, v = np.asarray(u, float), np.asarray(v, float)
        return (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)


FISHEYE = EquidistantFisheye(64, 48, 40.0)  # at most 1 rad off the axis in the corners


def wall_frame(camera, T, depth=0.4):
    """A frame of ``camera`` at pose ``T`` seeing a wall ``depth`` m ahead (the plane z = depth, optical frame)."""
    h, w = camera.height, camera.width
    return Frame(np.zeros((h, w, 3), np.uint8), np.full((h, w), depth), np.zeros((h, w), np.int32), camera, T,
                 np.zeros(3))


def test_pinhole_camera_is_a_camera_and_a_camera_spec_is_not():
    assert isinstance(CAM, Camera) and isinstance(ODD, Camera) and isinstance(FISHEYE, Camera)
    assert not isinstance(CameraSpec(), Camera)  # a size and planes, but no projection


def test_a_frame_of_another_camera_model_turns_pixels_into_points_by_that_model():
    T = random_pose(np.random.default_rng(7))
    frame = wall_frame(FISHEYE, T)
    rng = np.random.default_rng(8)
    u, v = rng.uniform(-0.5, 63.4, 200), rng.uniform(-0.5, 47.4, 200)
    p_world = frame.pixel_to_world(u, v)
    p_cam = (p_world - T[:3, 3]) @ T[:3, :3]
    # The fisheye's defining property, from the pixel alone: the angle off the axis is r / f, the azimuth the
    # pixel's; the wall fixes z.
    np.testing.assert_allclose(p_cam[:, 2], 0.4, atol=1e-12)
    angle = np.arctan2(np.hypot(p_cam[:, 0], p_cam[:, 1]), p_cam[:, 2])
    np.testing.assert_allclose(angle, np.hypot(u - FISHEYE.cx, v - FISHEYE.cy) / FISHEYE.f, atol=1e-12)
    np.testing.assert_allclose(np.arctan2(p_cam[:, 1], p_cam[:, 0]),
                               np.arctan2(v - FISHEYE.cy, u - FISHEYE.cx), atol=1e-12)
    # A pinhole with the same focal length would put the same pixels elsewhere: the model is the one used.
    pinhole = PinholeCamera(64, 48, FISHEYE.f, FISHEYE.f, FISHEYE.cx, FISHEYE.cy)
    assert np.linalg.norm(wall_frame(pinhole, T).pixel_to_world(u, v) - p_world, axis=-1).max() > 0.1
    np.testing.assert_allclose(frame.world_to_pixel(p_world), np.column_stack([u, v]), atol=1e-9)
    np.testing.assert_allclose(pixel_to_world(u, v, 0.4, FISHEYE, T), p_world, atol=1e-15)
    points, _ = frame.point_cloud()
    assert points.shape == (64 * 48, 3)
    with pytest.raises(NoSurfaceError, match=r"pixel \(64, 3\) is outside the 64x48 image"):
        frame.pixel_to_world(64, 3)


def test_a_frame_refuses_a_camera_without_the_protocols_members():
    args = wall_frame(FISHEYE, np.eye(4))
    with pytest.raises(InputError, match=r"Frame.camera must be a Camera \(width, height, far, pixel_to_camera"):
        Frame(args.rgb, args.depth, args.seg, CameraSpec(64, 48), args.T_world_cam, args.q)
    with pytest.raises(InputError, match="pixel_to_world: camera must be a Camera, got CameraSpec"):
        pixel_to_world(1.0, 2.0, 0.3, CameraSpec(), np.eye(4))


@pytest.mark.timeout(120)
def test_a_frame_imports_without_pybullet_or_widgets():
    """A real camera can make a Frame: ``rcm_edu.frame`` and ``from rcm_edu import Frame`` load no simulator."""
    code = (
        "import sys\n"
        "import rcm_edu.frame\n"
        "from rcm_edu import Frame\n"
        "assert Frame is rcm_edu.frame.Frame\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('pybullet', 'ipywidgets', 'meshcat'))\n"
        "print(heavy, 'rcm_edu.sim' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=100, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[] False"
