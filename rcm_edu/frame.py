"""A camera frame: colour, metric depth and body ids with the camera model and pose that took them.

:class:`Frame` turns its pixels into world points (``notebooks/03_camera.ipynb``). It imports
neither PyBullet nor widgets: :meth:`rcm_edu.RCMSim.render` makes frames, and so can a real
camera. World frame {W}, SI units; pixels and depth as in :mod:`rcm_edu.camera`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Camera, camera_to_world, depth_to_points, world_to_pixel
from .errors import InputError, InputTypeError, NoSurfaceError
from .validation import broadcast_shape, check_finite, first_bad, integer, real_array


@dataclass(frozen=True, eq=False)
class Frame:
    """One camera frame and everything needed to turn its pixels into world points (read-only arrays).

    :meth:`rcm_edu.RCMSim.render` makes one; so can a real depth camera (this module imports
    neither the simulator nor widgets): give its images, its :class:`~rcm_edu.camera.Camera` model
    and its pose.

    Attributes
    ----------
    rgb : ndarray (H, W, 3) integer
        The colour image (uint8 colours); row 0 is the top row.
    depth : ndarray (H, W) float
        Metric depth, z along the optical axis, m (the far plane where nothing is seen).
    seg : ndarray (H, W) int
        The body id seen at each pixel (PyBullet's, for a rendered frame); -1 for the background.
    camera : Camera
        The camera model that took the frame (a :class:`~rcm_edu.camera.PinholeCamera` when rendered).
    T_world_cam : ndarray (4, 4)
        ``W_cam T``, the optical frame in the world when the frame was taken.
    q : ndarray (3,)
        The joint values when the frame was taken (rad, rad, m).

    >>> from rcm_edu.camera import PinholeCamera
    >>> cam = PinholeCamera(4, 3, 2.0, 2.0, 1.5, 1.0)  # a flat wall 0.5 m in front of the camera
    >>> frame = Frame(np.zeros((3, 4, 3), np.uint8), np.full((3, 4), 0.5), np.zeros((3, 4), int), cam,
    ...               np.eye(4), np.zeros(3))
    >>> frame.pixel_to_world(3.0, 1.0)  # 1.5 px right of the principal point, f = 2 px: x = 0.5 m * 1.5 / 2
    array([0.375, 0.   , 0.5  ])
    """

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray
    camera: Camera
    T_world_cam: np.ndarray
    q: np.ndarray

    def __post_init__(self):
        cam = self.camera
        if not isinstance(cam, Camera):
            raise InputTypeError("Frame.camera must be a Camera (width, height, far, pixel_to_camera, camera_to_pixel, "
                                 f"contains), got {type(cam).__name__}")
        shapes = {"rgb": (cam.height, cam.width, 3), "depth": (cam.height, cam.width),
                  "seg": (cam.height, cam.width), "T_world_cam": (4, 4), "q": (3,)}
        for name, shape in shapes.items():
            if name in ("rgb", "seg"):
                try:
                    value = np.array(getattr(self, name))  # a copy: the caller's arrays stay writeable
                except (TypeError, ValueError):
                    value = np.array(None)
                if value.dtype.kind not in "iu":
                    raise InputTypeError(f"Frame.{name} must be an integer array (uint8 colours, body ids), "
                                         f"got dtype {value.dtype}")
            else:
                value = np.array(check_finite(getattr(self, name), name, "Frame"))
            if value.shape != shape:
                raise InputError(f"Frame.{name} must have shape {shape} for this camera, got {value.shape}")
            value.flags.writeable = False  # a frame is a record of what was seen
            object.__setattr__(self, name, value)

    @property
    def surface(self) -> np.ndarray:
        """(H, W) bool: the pixels that see a surface, a body (``seg >= 0``) nearer than ``camera.far``."""
        return (self.seg >= 0) & (self.depth < self.camera.far)

    def pixel_to_world(self, u, v) -> np.ndarray:
        """The world point (m) under pixel ``(u, v)``, shape (..., 3).

        ``(u, v)`` may be fractional (a click): the ray goes through ``(u, v)`` and its depth is
        that of the nearest pixel. Raises :class:`~rcm_edu.errors.NoSurfaceError` for a pixel
        outside the image, on the background, or not finite.

        >>> from rcm_edu.camera import PinholeCamera
        >>> cam = PinholeCamera(160, 90, 100.0, 100.0, 79.5, 44.5)
        >>> frame = Frame(np.zeros((90, 160, 3), np.uint8), np.full((90, 160), 0.3), np.zeros((90, 160), int), cam,
        ...               np.eye(4), np.zeros(3))
        >>> frame.pixel_to_world(79.5, 44.5)
        array([0. , 0. , 0.3])
        >>> frame.pixel_to_world(80, 90)
        Traceback (most recent call last):
        ...
        rcm_edu.errors.NoSurfaceError: pixel (80, 90) is outside the 160x90 image
        """
        where = "Frame.pixel_to_world"
        u, v = real_array(u, "u", where), real_array(v, "v", where)
        broadcast_shape({"u": u.shape, "v": v.shape}, where)
        u, v = np.broadcast_arrays(u, v)
        finite = np.isfinite(u) & np.isfinite(v)
        inside = finite & self.camera.contains(np.where(finite, u, 0), np.where(finite, v, 0))
        iu = np.rint(np.where(inside, u, 0)).astype(int)
        iv = np.rint(np.where(inside, v, 0)).astype(int)
        seen = inside & self.surface[iv, iu]
        if not seen.all():
            index, at = first_bad(~seen)
            bu, bv = float(u[index]), float(v[index])
            where = f"pixel ({bu:g}, {bv:g}){at}"
            if not finite[index]:
                reason = "is not finite"
            elif not inside[index]:
                reason = f"is outside the {self.camera.width}x{self.camera.height} image"
            else:
                reason = f"sees no surface within {self.camera.far:g} m"
            count = int((~seen).sum())
            more = "" if count == 1 else f" ({count} of {seen.size} pixels see no surface)"
            raise NoSurfaceError(f"{where} {reason}{more}")
        return camera_to_world(self.camera.pixel_to_camera(u, v, self.depth[iv, iu]), self.T_world_cam)

    def world_to_pixel(self, p_world) -> np.ndarray:
        """The pixel ``(u, v)`` where a world point (m) projects in this frame, shape (..., 2)."""
        return world_to_pixel(p_world, self.camera, self.T_world_cam)

    def point_cloud(self, step: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """The pixels that see a surface as world points (N, 3), m, and their colours (N, 3) uint8.

        ``step`` keeps every step-th row and column (a lighter cloud for plotting).
        """
        step = integer(step, "step", "Frame.point_cloud", low=1)
        points = depth_to_points(self.depth, self.camera, self.T_world_cam)
        keep = np.zeros_like(self.surface)
        keep[::step, ::step] = True
        keep &= self.surface
        return points[keep], self.rgb[keep]
