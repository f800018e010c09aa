"""The camera model: pixel -> image -> camera -> world, and depth linearisation.

Pure numpy (no renderer: the OpenGL matrices that make PyBullet render a camera are in
:mod:`rcm_edu.frustum`). Introduced in ``notebooks/03_camera.ipynb``. Conventions (see the
README): pixels follow OpenCV, integer ``(u, v)`` is the centre of column ``u``, row ``v``,
``u`` grows right and ``v`` down. The optical frame has x right in the image, y down and z
forward along the optical axis (for the eye-in-hand camera: along the needle). Depth is metric
z along the optical axis, in m. Every function broadcasts over leading axes.

The seed's four steps, one function each:

1. a pixel ``(u, v)`` (from the click);
2. :meth:`PinholeCamera.pixel_to_image`: normalised image coordinates
   ``(x / z, y / z) = ((u - cx) / fx, (v - cy) / fy)``;
3. :func:`image_to_camera`: the point ``z * (x / z, y / z, 1)`` in the optical frame;
4. :func:`camera_to_world`: ``W_cam T . p_cam``.

:class:`Camera` is what the rest of the package asks of a camera model (its size, its range, the
two maps between pixels and the optical frame, whether a pixel is on the image);
:class:`PinholeCamera` is one, and a real camera's calibrated model can be another.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .errors import InputError
from .params import CameraSpec
from .validation import (
    as_poses,
    as_vectors,
    broadcast_shape,
    check_clip_planes,
    check_finite,
    check_image_size,
    first_bad,
    instance,
    real,
    real_array,
)


def focal_length_px(size_px: float, fov_deg: float) -> float:
    """Focal length in pixels of an image ``size_px`` wide (or high) seeing ``fov_deg`` across it.

    ``f = (size / 2) / tan(fov / 2)``. The seed's 277 is a 320-pixel-wide, 60-degree camera:

    >>> round(focal_length_px(320, 60.0), 1), round(focal_length_px(1280, 60.0), 1)
    (277.1, 1108.5)
    """
    size_px = real(size_px, "size_px", "focal_length_px", low=0.0, low_open=True, unit="px")
    fov_deg = real(fov_deg, "fov_deg", "focal_length_px", low=0.0, high=180.0, low_open=True, high_open=True,
                   unit="deg")
    return (size_px / 2) / math.tan(math.radians(fov_deg) / 2)


@runtime_checkable
class Camera(Protocol):
    """A camera model, as :class:`~rcm_edu.frame.Frame` and :func:`pixel_to_world` use it.

    Pixels follow OpenCV (integer ``(u, v)`` the centre of column ``u``, row ``v``); points are in
    the optical frame (x right, y down, z forward), m; depth is metric z along the optical axis, m.
    :class:`PinholeCamera` is the ideal one the simulator renders; a camera with lens distortion, or a
    real sensor's calibration, implements the same members. ``isinstance(x, Camera)`` checks that
    they are there, not what they compute.

    Attributes
    ----------
    width, height : int
        The image size, pixels.
    far : float
        The depth (m) at and beyond which a pixel sees no surface (a renderer's far plane, a sensor's range).
    """

    width: int
    height: int
    far: float

    def pixel_to_camera(self, u, v, depth) -> np.ndarray:
        """Deproject: the point (m, optical frame, shape (..., 3)) seen at pixel ``(u, v)`` with metric ``depth``."""

    def camera_to_pixel(self, p_cam) -> np.ndarray:
        """Project: the pixel ``(u, v)`` (shape (..., 2)) where a point of the optical frame (m) is imaged."""

    def contains(self, u, v) -> np.ndarray:
        """Whether ``(u, v)`` lies on the image (bool, broadcast shape of ``u`` and ``v``)."""


@dataclass(frozen=True)
class PinholeCamera:
    """An ideal pinhole camera without lens distortion, in OpenCV pixel conventions.

    Attributes
    ----------
    width, height : int
        Image size, pixels.
    fx, fy : float
        Focal lengths, pixels.
    cx, cy : float
        Principal point, pixels (OpenCV indices: ``((W-1)/2, (H-1)/2)`` for a symmetric camera
        whose samples fall on pixel centres).
    near, far : float
        Clipping planes of the renderer, m: depth lies in ``[near, far]``, and a pixel at
        ``far`` sees no surface. :func:`rcm_edu.frustum.projection_matrix` renders with them.

    Examples
    --------
    >>> cam = PinholeCamera.from_spec(CameraSpec())
    >>> cam.K.round(1).tolist()
    [[1108.5, 0.0, 639.5], [0.0, 1108.5, 359.5], [0.0, 0.0, 1.0]]
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float = 0.01
    far: float = 2.0

    def __post_init__(self):
        check_image_size(self.width, self.height, "PinholeCamera")
        for name in ("fx", "fy"):
            value = real(getattr(self, name), name, "PinholeCamera")
            if not value > 0:
                raise InputError(f"PinholeCamera.{name} must be a finite focal length > 0 px, got {value!r}")
        for name in ("cx", "cy"):
            real(getattr(self, name), name, "PinholeCamera", unit="px")
        check_clip_planes(self.near, self.far, "PinholeCamera")

    # --- construction -------------------------------------------------------------------

    @classmethod
    def from_fov(cls, width: int, height: int, fov_y_deg: float, near: float = 0.01, far: float = 2.0):
        """A symmetric camera with square pixels from its vertical field of view (degrees).

        PyBullet names its field of view this way. The principal point is the image centre in
        OpenCV indices, ``((W-1)/2, (H-1)/2)``.

        >>> round(PinholeCamera.from_fov(320, 240, 45.0).fx, 2)
        289.71
        """
        width, height = check_image_size(width, height, "PinholeCamera.from_fov")
        f = focal_length_px(height, fov_y_deg)
        return cls(width, height, f, f, (width - 1) / 2, (height - 1) / 2, near, far)

    @classmethod
    def from_spec(cls, spec: CameraSpec | None = None):
        """The symmetric camera that :class:`~rcm_edu.params.CameraSpec` asks for (horizontal FOV)."""
        spec = CameraSpec() if spec is None else instance(spec, CameraSpec, "spec", "PinholeCamera.from_spec")
        f = focal_length_px(spec.width, spec.fov_x_deg)
        return cls(spec.width, spec.height, f, f, (spec.width - 1) / 2, (spec.height - 1) / 2, spec.near, spec.far)

    # --- the matrices -------------------------------------------------------------------

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, pixels."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_x_deg(self) -> float:
        """Horizontal field of view, degrees (for the centred principal point)."""
        return math.degrees(2 * math.atan(self.width / (2 * self.fx)))

    @property
    def fov_y_deg(self) -> float:
        """Vertical field of view, degrees (PyBullet's ``fov``)."""
        return math.degrees(2 * math.atan(self.height / (2 * self.fy)))

    # --- the seed's steps 2 and 3, and their inverse --------------------------------------

    def pixel_to_image(self, u, v) -> np.ndarray:
        """Step 2: normalised image coordinates ``((u - cx)/fx, (v - cy)/fy)``, shape (..., 2).

        The point where the pixel's ray crosses the plane z = 1 m in front of the camera
        (dimensionless: x/z and y/z).

        >>> PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5).pixel_to_image(819.5, 239.5)
        array([1., 0.])
        """
        u, v = check_finite(u, "u"), check_finite(v, "v")
        broadcast_shape({"u": u.shape, "v": v.shape}, "PinholeCamera.pixel_to_image")
        u, v = np.broadcast_arrays(u, v)
        return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy], axis=-1)

    def pixel_to_camera(self, u, v, depth) -> np.ndarray:
        """Steps 2 and 3: the point (m, optical frame) seen at pixel ``(u, v)`` with metric ``depth``.

        Shape (..., 3); ``depth`` is z along the optical axis, m (not the ray length).

        >>> PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5).pixel_to_camera(819.5, 239.5, 0.2)
        array([0.2, 0. , 0.2])
        """
        return image_to_camera(self.pixel_to_image(u, v), depth)

    def camera_to_pixel(self, p_cam) -> np.ndarray:
        """The pixel ``(u, v)`` where a point of the optical frame (m) projects, shape (..., 2).

        Raises :class:`InputError` for a point on or behind the camera plane (z <= 0), and for one so
        close to it that its pixel is beyond the float range (``x / z`` overflows).

        >>> PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5).camera_to_pixel([0.2, 0.0, 0.2])
        array([819.5, 239.5])
        """
        p = as_vectors(p_cam, "p_cam")
        z = p[..., 2]
        behind = z <= 0
        if behind.any():
            index, where = first_bad(behind, "p_cam")
            raise InputError(
                f"{where} is not in front of the camera: z = {float(z[index]):.4f} m (must be > 0)"
                + ("" if behind.sum() == 1 else f"; {int(behind.sum())} points are")
            )
        with np.errstate(over="ignore"):
            pixel = np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], axis=-1)
        beyond = ~np.isfinite(pixel).all(axis=-1)
        if beyond.any():
            index, where = first_bad(beyond, "p_cam")
            raise InputError(
                f"{where} projects outside any image: z = {float(z[index]):.3g} m "
                f"is too close to the camera plane for x = {float(p[index][0]):.3g} m, y = {float(p[index][1]):.3g} m "
                "(the pixel overflows the float range)"
            )
        return pixel

    def pixel_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """``(u, v)`` of every pixel, each (H, W) float arrays (``u`` the column, ``v`` the row).

        >>> u, v = PinholeCamera(4, 3, 2.0, 2.0, 1.5, 1.0).pixel_grid()
        >>> u[2, 3], v[2, 3]
        (np.float64(3.0), np.float64(2.0))
        """
        v, u = np.mgrid[0:self.height, 0:self.width].astype(float)
        return u, v

    def contains(self, u, v) -> np.ndarray:
        """Whether ``(u, v)`` lies on the image: within half a pixel of a pixel centre."""
        u, v = real_array(u, "u", "PinholeCamera.contains"), real_array(v, "v", "PinholeCamera.contains")
        broadcast_shape({"u": u.shape, "v": v.shape}, "PinholeCamera.contains")
        return (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)


def image_to_camera(xy, depth) -> np.ndarray:
    """Step 3 (similar triangles): ``z * (x/z, y/z, 1)``, the point in the optical frame, m.

    ``xy`` are normalised image coordinates (..., 2), ``depth`` metric z (...), m; it must be
    > 0, in front of the camera (:class:`InputError` otherwise).

    >>> image_to_camera([0.5, -0.25], 0.4)
    array([ 0.2, -0.1,  0.4])
    """
    xy = as_vectors(xy, "xy", size=2)
    z = check_finite(depth, "depth")
    behind = z <= 0
    if behind.any():
        index, where = first_bad(behind, "depth")
        raise InputError(f"depth must be > 0 m (in front of the camera); {where} is {float(z[index])!r} m")
    broadcast_shape({"depth": z.shape, "xy[..., 0]": xy.shape[:-1]}, "image_to_camera")
    z, x, y = np.broadcast_arrays(z, xy[..., 0], xy[..., 1])
    return np.stack([x * z, y * z, z], axis=-1)


def camera_to_world(p_cam, T_world_cam) -> np.ndarray:
    """Step 4: ``W_cam T . p_cam``, a point of the optical frame in the world frame, m, shape (..., 3).

    >>> T = np.eye(4); T[:3, 3] = [0.0, 0.0, 0.3]
    >>> camera_to_world([0.1, 0.0, 0.2], T)
    array([0.1, 0. , 0.5])
    """
    p = as_vectors(p_cam, "p_cam")
    T = as_poses(T_world_cam, "T_world_cam")
    broadcast_shape({"p_cam[..., 0]": p.shape[:-1], "T_world_cam[..., 0, 0]": T.shape[:-2]}, "camera_to_world")
    return np.einsum("...ij,...j->...i", T[..., :3, :3], p) + T[..., :3, 3]


def world_to_camera(p_world, T_world_cam) -> np.ndarray:
    """The inverse of :func:`camera_to_world`: ``cam_W T . p_world`` in the optical frame, m.

    >>> T = np.eye(4); T[:3, 3] = [0.0, 0.0, 0.3]
    >>> world_to_camera([0.1, 0.0, 0.5], T)
    array([0.1, 0. , 0.2])
    """
    p = as_vectors(p_world, "p_world")
    T = as_poses(T_world_cam, "T_world_cam")
    broadcast_shape({"p_world[..., 0]": p.shape[:-1], "T_world_cam[..., 0, 0]": T.shape[:-2]}, "world_to_camera")
    R, t = T[..., :3, :3], T[..., :3, 3]
    return np.einsum("...ji,...j->...i", R, p - t)


def pixel_to_world(u, v, depth, camera: Camera, T_world_cam) -> np.ndarray:
    """The world point (m) seen at pixel ``(u, v)`` with metric ``depth`` (m), shape (..., 3).

    All four steps: pixel -> image -> camera -> world, for any :class:`Camera` (steps 2 and 3 are
    its ``pixel_to_camera``). ``T_world_cam`` is the camera's optical frame in the world
    (``rcm_edu.camera_pose(q)``).

    >>> cam = PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5)
    >>> T = np.eye(4); T[:3, 3] = [0.0, 0.0, 0.3]
    >>> pixel_to_world(819.5, 239.5, 0.2, cam, T)
    array([0.2, 0. , 0.5])
    """
    instance(camera, Camera, "camera", "pixel_to_world")
    return camera_to_world(camera.pixel_to_camera(u, v, depth), T_world_cam)


def world_to_pixel(p_world, camera: Camera, T_world_cam) -> np.ndarray:
    """The pixel ``(u, v)`` where a world point (m) projects, shape (..., 2); inverse of :func:`pixel_to_world`.

    >>> cam = PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5)
    >>> T = np.eye(4); T[:3, 3] = [0.0, 0.0, 0.3]
    >>> world_to_pixel([0.2, 0.0, 0.5], cam, T)
    array([819.5, 239.5])
    """
    instance(camera, Camera, "camera", "world_to_pixel")
    return camera.camera_to_pixel(world_to_camera(p_world, T_world_cam))


def depth_to_points(depth, camera: Camera, T_world_cam=None) -> np.ndarray:
    """A whole depth image (H, W), metric z in m, as points (H, W, 3), m.

    In the optical frame, or in the world when ``T_world_cam`` is given. The vectorised path:
    one pass over the image instead of a loop over pixels. Pixels at the far plane become
    points on it; mask them out with the segmentation image (see ``Frame.point_cloud``).

    >>> cam = PinholeCamera(4, 3, 2.0, 2.0, 1.5, 1.0)
    >>> depth_to_points(np.full((3, 4), 0.5), cam)[0, 0]
    array([-0.375, -0.25 ,  0.5  ])
    """
    instance(camera, Camera, "camera", "depth_to_points")
    depth = check_finite(depth, "depth")
    if depth.shape != (camera.height, camera.width):
        raise InputError(f"depth must have the camera's shape ({camera.height}, {camera.width}), got {depth.shape}")
    v, u = np.mgrid[0:camera.height, 0:camera.width].astype(float)
    points = camera.pixel_to_camera(u, v, depth)
    return points if T_world_cam is None else camera_to_world(points, T_world_cam)


def linearize_depth(buffer, near: float, far: float) -> np.ndarray:
    """Metric depth z (m) from an OpenGL depth buffer in [0, 1]: ``far near / (far - (far - near) buffer)``.

    The buffer is not linear in z: with near = 0.01 m and far = 2 m, half of its range covers
    the first 2 cm. Raises :class:`InputError` for values outside [0, 1] or NaN.

    >>> linearize_depth([0.0, 0.5, 1.0], 0.01, 2.0).round(5)
    array([0.01  , 0.0199, 2.    ])
    """
    b = check_finite(buffer, "buffer")
    check_clip_planes(near, far, "linearize_depth")
    outside = (b < 0) | (b > 1)
    if outside.any():
        index, where = first_bad(outside, "buffer")
        raise InputError(f"depth buffer must lie in [0, 1]; {where} is {float(b[index])!r}")
    return far * near / (far - (far - near) * b)


def depth_to_buffer(depth, near: float, far: float) -> np.ndarray:
    """The OpenGL depth-buffer value of a metric depth z (m) in [near, far]: the inverse of :func:`linearize_depth`.

    >>> depth_to_buffer([0.01, 2.0], 0.01, 2.0)
    array([0., 1.])
    """
    z = check_finite(depth, "depth")
    check_clip_planes(near, far, "depth_to_buffer")
    outside = (z < near) | (z > far)
    if outside.any():
        index, where = first_bad(outside, "depth")
        raise InputError(f"depth must lie in [{near}, {far}] m; {where} is {float(z[index])!r} m")
    return far * (z - near) / (z * (far - near))
