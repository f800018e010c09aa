"""Opt-in imperfections of the eye-in-hand camera: lens distortion, a true mounting, a depth sensor's errors.

The simulator renders an ideal pinhole at ``C_cam T`` from ``a`` and ``b`` with exact metric depth;
a real camera does not. This module holds the models of what differs, in numpy only, so a real
camera's calibration can use them too; :mod:`rcm_edu.calibration` renders frames through them and
estimates them back (``notebooks/07_calibration.ipynb``). Nothing here changes :class:`rcm_edu.RCMSim`:
every imperfection is off unless a caller asks for it.

Conventions as in :mod:`rcm_edu.camera`: OpenCV pixels, the optical frame x right, y down, z forward,
metric depth along z (m). The distortion is OpenCV's five-term model ``(k1, k2, p1, p2, k3)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import PinholeCamera, image_to_camera
from .errors import InputError
from .params import RCMParams
from .validation import as_vectors, broadcast_shape, check_finite, instance, integer, real, real_array

#: Fixed-point iterations of :meth:`DistortedCamera.undistort` (OpenCV's ``undistortPoints`` uses 5 by default;
#: 30 bring the five-term model to float precision for the distortions this course uses, |k1| <= 0.3).
UNDISTORT_ITERATIONS = 30


@dataclass(frozen=True)
class DistortedCamera:
    """A pinhole camera with OpenCV's radial and tangential lens distortion; a :class:`~rcm_edu.camera.Camera`.

    A point ``(X, Y, Z)`` of the optical frame goes to ``(x, y) = (X/Z, Y/Z)``, then with
    ``r^2 = x^2 + y^2`` to ``x' = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)``,
    ``y' = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y``, then to the pixel
    ``(fx x' + cx, fy y' + cy)``, as ``cv2.projectPoints`` does. Not a :class:`PinholeCamera` (the
    renderer cannot draw the distortion): :mod:`rcm_edu.calibration` renders it through ``cv2.remap``.

    Attributes
    ----------
    pinhole : PinholeCamera
        The same camera without distortion: size, focal lengths and principal point (pixels), clipping planes (m).
    k1, k2, k3 : float
        Radial distortion coefficients (dimensionless; ``k1 < 0`` is barrel distortion).
    p1, p2 : float
        Tangential distortion coefficients (dimensionless).

    >>> cam = DistortedCamera(PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5), k1=-0.2)
    >>> cam.camera_to_pixel([0.1, 0.0, 0.2]).round(3)  # x = 0.5: x' = 0.5 (1 - 0.2 * 0.25) = 0.475
    array([557. , 239.5])
    >>> cam.pixel_to_camera(557.0, 239.5, 0.2).round(6)
    array([0.1, 0. , 0.2])
    """

    pinhole: PinholeCamera
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def __post_init__(self):
        instance(self.pinhole, PinholeCamera, "pinhole", "DistortedCamera")
        for name in ("k1", "k2", "p1", "p2", "k3"):
            object.__setattr__(self, name, real(getattr(self, name), name, "DistortedCamera"))

    @classmethod
    def from_pinhole(cls, camera: PinholeCamera, distortion=(0.0, 0.0, 0.0, 0.0, 0.0)) -> DistortedCamera:
        """``camera`` with the OpenCV ``distortion`` coefficients ``(k1, k2, p1, p2, k3)``."""
        coefficients = as_vectors(distortion, "distortion", size=5, where="DistortedCamera.from_pinhole")
        if coefficients.shape != (5,):
            raise InputError(f"DistortedCamera.from_pinhole: distortion must be 5 numbers, got {coefficients.shape}")
        return cls(camera, *(float(c) for c in coefficients))

    width = property(lambda self: self.pinhole.width, doc="Image width, pixels.")
    height = property(lambda self: self.pinhole.height, doc="Image height, pixels.")
    fx = property(lambda self: self.pinhole.fx, doc="Focal length along u, pixels.")
    fy = property(lambda self: self.pinhole.fy, doc="Focal length along v, pixels.")
    cx = property(lambda self: self.pinhole.cx, doc="Principal point u, pixels.")
    cy = property(lambda self: self.pinhole.cy, doc="Principal point v, pixels.")
    near = property(lambda self: self.pinhole.near, doc="Near clipping plane, m.")
    far = property(lambda self: self.pinhole.far, doc="Far plane (no surface at and beyond it), m.")

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix, pixels."""
        return self.pinhole.K

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV's ``distCoeffs``: ``(k1, k2, p1, p2, k3)``."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    def distort(self, xy) -> np.ndarray:
        """Ideal normalised image coordinates (..., 2) -> distorted ones (..., 2), as in the class docstring."""
        xy = as_vectors(xy, "xy", size=2, where="DistortedCamera.distort")
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x * x)
        yd = y * radial + self.p1 * (r2 + 2 * y * y) + 2 * self.p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def undistort(self, xy_distorted) -> np.ndarray:
        """Distorted normalised coordinates (..., 2) -> ideal ones: :meth:`distort` inverted by fixed-point steps."""
        xd = as_vectors(xy_distorted, "xy_distorted", size=2, where="DistortedCamera.undistort")
        xy = xd.copy()
        for _ in range(UNDISTORT_ITERATIONS):
            xy = xy + (xd - self.distort(xy))
        return xy

    def pixel_to_camera(self, u, v, depth) -> np.ndarray:
        """The point (m, optical frame, (..., 3)) seen at pixel ``(u, v)`` with metric ``depth`` (m)."""
        return image_to_camera(self.undistort(self.pinhole.pixel_to_image(u, v)), depth)

    def camera_to_pixel(self, p_cam) -> np.ndarray:
        """The pixel ``(u, v)`` (..., 2) where a point of the optical frame (m, z > 0) is imaged."""
        ideal = self.pinhole.camera_to_pixel(p_cam)  # checks z > 0
        xy = self.distort(np.stack([(ideal[..., 0] - self.cx) / self.fx, (ideal[..., 1] - self.cy) / self.fy], -1))
        return np.stack([self.fx * xy[..., 0] + self.cx, self.fy * xy[..., 1] + self.cy], axis=-1)

    def contains(self, u, v) -> np.ndarray:
        """Whether ``(u, v)`` lies on the image: within half a pixel of a pixel centre."""
        return self.pinhole.contains(u, v)

    def resized(self, width: int, height: int) -> DistortedCamera:
        """The same lens on an image of ``width`` x ``height`` pixels (the same aspect): a scaled pinhole.

        Focal lengths scale with the width; a pixel's edges, not its centre, scale (OpenCV's centres are
        at integers): ``c' = (c + 1/2) s - 1/2``. The distortion acts on normalised coordinates: unchanged.

        >>> cam = DistortedCamera(PinholeCamera(1280, 720, 1108.5, 1108.5, 639.5, 359.5), k1=-0.12)
        >>> small = cam.resized(640, 360)
        >>> small.fx, small.cx, small.cy, small.k1
        (554.25, 319.5, 179.5, -0.12)
        """
        width, height = integer(width, "width", "DistortedCamera.resized", low=1), \
            integer(height, "height", "DistortedCamera.resized", low=1)
        s = width / self.width
        if abs(height / self.height - s) > 1 / self.height:
            raise InputError(f"DistortedCamera.resized: {width}x{height} has not the aspect of {self.width}x"
                             f"{self.height}")
        c = self.pinhole
        pinhole = PinholeCamera(width, height, c.fx * s, c.fy * s, (c.cx + 0.5) * s - 0.5, (c.cy + 0.5) * s - 0.5,
                                c.near, c.far)
        return DistortedCamera(pinhole, self.k1, self.k2, self.p1, self.p2, self.k3)


def rotation_about(axis, angle: float) -> np.ndarray:
    """The 3x3 rotation by ``angle`` (rad) about ``axis`` (any non-zero length; Rodrigues' formula).

    >>> rotation_about([0, 0, 1], math.pi / 2).round(6).tolist()
    [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    k = as_vectors(axis, "axis", where="rotation_about")
    norm = float(np.linalg.norm(k))
    if k.shape != (3,) or not norm > 0:
        raise InputError(f"rotation_about: axis must be a non-zero 3-vector, got {k.tolist()}")
    k = k / norm
    angle = real(angle, "angle", "rotation_about", unit="rad")
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def mounting(params: RCMParams | None = None, rotation_deg: float = 0.0, axis=(1.0, 0.0, 0.0),
             offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A true mounting ``C_cam T`` (4x4): the nominal one from ``a`` and ``b``, turned and shifted in its own frame.

    ``rotation_deg`` about ``axis`` (the optical frame's; ``(0, 0, 1)`` is a roll about the needle,
    which the seed's ``a``, ``b`` model cannot express), then ``offset`` (m, optical frame). With the
    defaults it is the seed's ``C_cam T``.

    >>> mounting(RCMParams())[:3, 3].tolist()
    [0.0, -0.02, -0.1]
    """
    params = RCMParams() if params is None else params
    T = np.eye(4)
    T[:3, 3] = [0.0, -params.b, -params.a]
    turn = np.eye(4)
    turn[:3, :3] = rotation_about(axis, math.radians(real(rotation_deg, "rotation_deg", "mounting", unit="deg")))
    turn[:3, 3] = as_vectors(offset, "offset", where="mounting")
    return T @ turn


@dataclass(frozen=True)
class DepthModel:
    """A depth sensor's errors: noise growing with z^2, quantisation, a bias and missing pixels at edges.

    The measured depth is ``round((z + bias + n) / step) * step`` with ``n ~ N(0, (noise_at_1m z^2)^2)``
    (z in m, as a stereo or structured-light sensor's error grows with the square of the range);
    a pixel whose true depth differs from a 4-neighbour's by more than ``edge_jump`` is missing.

    Attributes
    ----------
    noise_at_1m : float
        Standard deviation of the noise at z = 1 m, m (it is ``noise_at_1m * z^2`` at z).
    step : float
        Quantisation step, m (0: none).
    bias : float
        Constant offset added to every depth, m.
    edge_jump : float
        Depth discontinuity (m) above which both pixels are reported missing (``inf``: none).
    """

    noise_at_1m: float = 0.002
    step: float = 0.0005
    bias: float = 0.0005
    edge_jump: float = 0.01

    def __post_init__(self):
        real(self.noise_at_1m, "noise_at_1m", "DepthModel", low=0.0, unit="m")
        real(self.step, "step", "DepthModel", low=0.0, unit="m")
        real(self.bias, "bias", "DepthModel", unit="m")
        value = self.edge_jump
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0):
            raise InputError(f"DepthModel.edge_jump must be a depth step > 0 m (inf for none), got {value!r}")

    def sigma(self, z) -> np.ndarray:
        """The noise's standard deviation (m) at depth ``z`` (m): ``noise_at_1m z^2``."""
        return self.noise_at_1m * np.square(real_array(z, "z", "DepthModel.sigma"))

    def measure(self, depth, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """What the sensor reports for a true metric ``depth`` image (H, W), m: ``(measured, valid)``.

        ``measured`` holds NaN where ``valid`` (H, W, bool) is False (the pixels at depth edges).
        """
        z = check_finite(depth, "depth", "DepthModel.measure")
        if z.ndim != 2:
            raise InputError(f"DepthModel.measure: depth must be an image (H, W), got shape {z.shape}")
        measured = z + self.bias + rng.normal(0.0, 1.0, z.shape) * self.sigma(z)
        if self.step > 0:
            measured = np.round(measured / self.step) * self.step
        valid = np.ones(z.shape, bool)
        jump_x = np.abs(np.diff(z, axis=1)) > self.edge_jump
        jump_y = np.abs(np.diff(z, axis=0)) > self.edge_jump
        valid[:, 1:] &= ~jump_x
        valid[:, :-1] &= ~jump_x
        valid[1:, :] &= ~jump_y
        valid[:-1, :] &= ~jump_y
        return np.where(valid, measured, np.nan), valid


def robust_depth(depth, valid, u, v, window: int = 5) -> tuple[float, str]:
    """A depth (m) for a click at ``(u, v)``: the median of the valid pixels in a ``window`` x ``window`` square.

    Returns the depth and a sentence saying how it was chosen. Raises
    :class:`~rcm_edu.errors.NoSurfaceError` when no pixel of the window is valid.

    >>> d = np.full((5, 5), 0.30); d[2, 2] = 0.31; ok = np.ones((5, 5), bool); ok[0] = False
    >>> robust_depth(d, ok, 2, 2, window=3)
    (0.3, 'median of 9 valid pixels in the 3x3 window at (2, 2)')
    """
    from .errors import NoSurfaceError

    depth = real_array(depth, "depth", "robust_depth")
    valid = np.asarray(valid, bool)
    window = integer(window, "window", "robust_depth", low=1)
    if window % 2 == 0:
        raise InputError(f"robust_depth: window must be an odd number of pixels, got {window}")
    u, v = real(u, "u", "robust_depth", unit="px"), real(v, "v", "robust_depth", unit="px")
    broadcast_shape({"depth": depth.shape, "valid": valid.shape}, "robust_depth")
    iu, iv, h = int(round(float(u))), int(round(float(v))), window // 2
    rows = slice(max(iv - h, 0), iv + h + 1)
    cols = slice(max(iu - h, 0), iu + h + 1)
    patch = depth[rows, cols][valid[rows, cols] & np.isfinite(depth[rows, cols])]
    if patch.size == 0:
        raise NoSurfaceError(f"pixel ({u:g}, {v:g}): no valid depth in the {window}x{window} window around it")
    how = f"median of {patch.size} valid pixels in the {window}x{window} window at ({iu}, {iv})"
    return float(np.median(patch)), how
