"""Calibrate the eye-in-hand camera and the remote centre as on a real robot (``notebooks/07_calibration.ipynb``).

The simulator knows the truth; a real robot does not. :func:`estimate_camera` puts a checkerboard on
the table, looks at it from many joint poses through an *imperfect* camera (:class:`CameraTruth`:
lens distortion, intrinsics off the nominal ones, a mounting turned by 1 degree, blur and pixel
noise), finds the corners with OpenCV (``findChessboardCorners``, ``cornerSubPix``), estimates the
intrinsics (``calibrateCamera``) and the mounting ``C_cam T`` (``calibrateHandEye``, ``AX = XB``),
and compares both with the truth. :func:`pivot_calibration` finds the remote centre from noisy tip
measurements; :func:`click_covariance` propagates the errors of a click to the tip to first order.

Needs OpenCV (``pip install rcm_edu[calibration]``) and PyBullet. World frame {W}, frame C the needle
frame (``fk(q)``), the optical frame "cam" (x right, y down, z forward); SI units, pixels as OpenCV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import cv2
import numpy as np

from ._pybullet import pybullet
from .camera import PinholeCamera
from .errors import InputError
from .frame import Frame
from .frustum import projection_matrix, view_matrix
from .imperfect import DepthModel, DistortedCamera, mounting, robust_depth, rotation_about
from .kinematics import fk, ik
from .params import RCMParams
from .sim import RCMSim
from .validation import instance, integer, real

#: Fewest views that must see the whole board for :func:`estimate_camera` (OpenCV needs 3; hand-eye
#: calibration with 6 or more views is far better conditioned).
MIN_VIEWS = 6
#: Smallest spread (degrees) of the rotation axes between views below which hand-eye is degenerate.
MIN_AXIS_SPREAD_DEG = 5.0
#: Samples per pixel along each axis when rendering the true camera (averaged: the optics' anti-aliasing).
SUPERSAMPLE = 2
#: Rows of the image the needle can cover (from ``v = cy + fy b / a`` down): views keep the board above them.
BOARD_ROWS_MARGIN_PX = 30


class CalibrationError(ValueError):
    """Calibration cannot run on this input (too few views saw the board, ...); says how many and why."""


@dataclass(frozen=True)
class Checkerboard:
    """A flat checkerboard lying on the table, as black squares on a white plate.

    Attributes
    ----------
    columns, rows : int
        Inner corners along world x and y (OpenCV's ``patternSize``); the board has one more square each way.
    square : float
        Side of a square, m. The default board (22 x 14 squares of 7 mm, 154 x 98 mm, an A5 print) fills
        much of the image from the views :func:`plan_views` picks: the principal point is told apart from
        a turn of the mounting only by corners far from the image centre.
    center : (float, float)
        The board's centre on the table top (world x, y), m. Clear of the default targets.
    height : float
        The height of the black squares' top faces above the table (z = 0), m.
    """

    columns: int = 21
    rows: int = 13
    square: float = 0.007
    center: tuple[float, float] = (0.0, 0.12)
    height: float = 0.0021

    def object_points(self) -> np.ndarray:
        """The inner corners in the world (N, 3), m, in OpenCV's order (x fastest)."""
        i, j = np.meshgrid(np.arange(self.columns), np.arange(self.rows))
        x = self.center[0] + (i.ravel() - (self.columns - 1) / 2) * self.square
        y = self.center[1] + (j.ravel() - (self.rows - 1) / 2) * self.square
        return np.stack([x, y, np.full(x.shape, self.height)], axis=-1)

    def outline(self) -> np.ndarray:
        """The four outer corners of the squares (4, 3), world, m."""
        hx, hy = (self.columns + 1) * self.square / 2, (self.rows + 1) * self.square / 2
        cx, cy = self.center
        return np.array([[cx - hx, cy - hy, self.height], [cx + hx, cy - hy, self.height],
                         [cx + hx, cy + hy, self.height], [cx - hx, cy + hy, self.height]])


@dataclass(frozen=True)
class CameraTruth:
    """What the simulated camera really is, unknown to the calibration: the imperfections switched on.

    Attributes
    ----------
    camera : DistortedCamera
        The true intrinsics and lens distortion.
    T_c_cam : ndarray (4, 4)
        The true mounting ``C_cam T`` (m).
    blur_px : float
        Standard deviation of the Gaussian blur of the optics, pixels (0: none).
    noise_grey : float
        Standard deviation of the pixel noise, grey levels of 255.
    depth : DepthModel or None
        The depth sensor's errors (None: exact metric depth).
    """

    camera: DistortedCamera
    T_c_cam: np.ndarray = field(repr=False)
    blur_px: float = 0.8
    noise_grey: float = 2.0
    depth: DepthModel | None = None

    @classmethod
    def ideal(cls, sim) -> CameraTruth:
        """The simulator as it is: the sim's pinhole, the seed's ``C_cam T``, no blur, noise or depth errors."""
        return cls(DistortedCamera.from_pinhole(sim.camera), mounting(sim.params), 0.0, 0.0, None)

    @classmethod
    def realistic(cls, sim, seed: int = 0, rotation_deg: float = 1.0) -> CameraTruth:
        """A plausible real camera near the sim's nominal one, drawn by ``seed``.

        Focal lengths up to 1 % off, the principal point up to 5 px off, barrel distortion ``k1 = -0.12``,
        a mounting turned by ``rotation_deg`` about a random axis and shifted by up to 1 mm,
        blur 0.8 px, pixel noise 2 grey levels, and the default :class:`~rcm_edu.imperfect.DepthModel`.
        """
        rng = np.random.default_rng(integer(seed, "seed", "CameraTruth.realistic"))
        nominal = sim.camera
        scale = 1 + rng.uniform(-0.01, 0.01, 2)
        shift = rng.uniform(-5.0, 5.0, 2)
        pinhole = PinholeCamera(nominal.width, nominal.height, nominal.fx * scale[0], nominal.fy * scale[1],
                                nominal.cx + shift[0], nominal.cy + shift[1], nominal.near, nominal.far)
        camera = DistortedCamera(pinhole, k1=-0.12, k2=0.04, p1=float(rng.uniform(-5e-4, 5e-4)),
                                 p2=float(rng.uniform(-5e-4, 5e-4)))
        T = mounting(sim.params, rotation_deg, rng.normal(size=3), rng.uniform(-0.001, 0.001, 3))
        return cls(camera, T, 0.8, 2.0, DepthModel())


# --- rendering through the imperfect camera ---------------------------------------------------


@lru_cache(maxsize=4)
def _distortion_map(camera: DistortedCamera) -> tuple[PinholeCamera, np.ndarray, np.ndarray]:
    """The pinhole canvas to render and, for each pixel of ``camera``'s image, where to sample it on the canvas."""
    u, v = camera.pinhole.pixel_grid()
    ideal = camera.undistort(np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy], axis=-1))
    cu, cv_ = camera.fx * ideal[..., 0], camera.fy * ideal[..., 1]  # relative to the canvas's principal point
    left, top = math.ceil(-cu.min()) + 2, math.ceil(-cv_.min()) + 2
    width, height = left + math.ceil(cu.max()) + 3, top + math.ceil(cv_.max()) + 3
    canvas = PinholeCamera(width, height, camera.fx, camera.fy, float(left), float(top), camera.near, camera.far)
    return canvas, (cu + left).astype(np.float32), (cv_ + top).astype(np.float32)


def render_truth(sim, truth: CameraTruth, rng: np.random.Generator | None = None,
                 supersample: int = SUPERSAMPLE) -> Frame:
    """The frame the true camera takes at the robot's pose now: distorted, blurred, noisy as ``truth`` says.

    Rendered from the true pose ``W_C T . C_cam T_true`` (frame C read from PyBullet's tip link) on a
    pinhole canvas wide enough for the lens, then resampled through the distortion (``cv2.remap``).
    The frame's ``camera`` and ``T_world_cam`` are the truth; its depth is exact metric z (apply
    ``truth.depth`` with :func:`measured_frame`). ``supersample`` samples per pixel along each axis
    (1: a quarter of the work, for the click app; calibration keeps :data:`SUPERSAMPLE`).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    canvas, map_u, map_v = _distortion_map(truth.camera)
    T = sim.link_pose(sim.tip_link) @ truth.T_c_cam
    s = integer(supersample, "supersample", "render_truth", low=1)
    fine = PinholeCamera(s * canvas.width, s * canvas.height, s * canvas.fx, s * canvas.fy, s * canvas.cx + (s - 1) / 2,
                         s * canvas.cy + (s - 1) / 2, canvas.near, canvas.far)  # s x s samples per canvas pixel
    _, _, rgba, buffer, seg = pybullet.getCameraImage(
        fine.width, fine.height, view_matrix(T), projection_matrix(fine),
        renderer=pybullet.ER_TINY_RENDERER, physicsClientId=sim.client,
    )
    shape = (fine.height, fine.width)
    rgb = cv2.resize(np.reshape(rgba, (*shape, 4))[..., :3].astype(np.uint8), (canvas.width, canvas.height),
                     interpolation=cv2.INTER_AREA)
    buffer = np.reshape(buffer, shape)[(s - 1) // 2::s, (s - 1) // 2::s].astype(np.float32)
    seg = np.reshape(seg, shape)[(s - 1) // 2::s, (s - 1) // 2::s].astype(np.float32)
    rgb = cv2.remap(rgb, map_u, map_v, cv2.INTER_LINEAR)
    buffer = np.clip(cv2.remap(buffer, map_u, map_v, cv2.INTER_NEAREST).astype(float), 0.0, 1.0)
    seg = cv2.remap(seg, map_u, map_v, cv2.INTER_NEAREST).astype(np.int32)
    if truth.blur_px > 0:
        rgb = cv2.GaussianBlur(rgb, (0, 0), truth.blur_px)
    if truth.noise_grey > 0:
        rgb = np.clip(rgb + rng.normal(0.0, truth.noise_grey, rgb.shape), 0, 255).astype(np.uint8)
    far, near = truth.camera.far, truth.camera.near
    depth = far * near / (far - (far - near) * buffer)
    return Frame(rgb, depth, seg, truth.camera, T, sim.q)


def measured_frame(frame: Frame, model: DepthModel, rng: np.random.Generator) -> tuple[Frame, np.ndarray]:
    """``frame`` with the depth a sensor following ``model`` reports, and its ``valid`` mask (H, W).

    Missing pixels are put at the camera's far plane, so ``Frame.pixel_to_world`` raises
    :class:`~rcm_edu.errors.NoSurfaceError` on them (a :class:`Frame` holds finite depth only).
    """
    measured, valid = model.measure(frame.depth, rng)
    depth = np.where(valid, np.clip(measured, frame.camera.near, frame.camera.far), frame.camera.far)
    return Frame(frame.rgb, depth, frame.seg, frame.camera, frame.T_world_cam, frame.q), valid


# --- the board in the world and the views of it -----------------------------------------------


def add_board(sim, board: Checkerboard) -> list[int]:
    """Put ``board`` on the sim's table (static, visual only); returns the body ids (remove them after)."""
    cid = sim.client
    hx, hy = (board.columns + 3) * board.square / 2, (board.rows + 3) * board.square / 2
    plate = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=[hx, hy, board.height / 2 - 5e-5],
                                       rgbaColor=[0.95, 0.95, 0.95, 1], physicsClientId=cid)
    ids = [pybullet.createMultiBody(0.0, -1, plate, basePosition=[*board.center, board.height / 2 - 5e-5],
                                    physicsClientId=cid)]
    square = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=[board.square / 2, board.square / 2, 5e-5],
                                        rgbaColor=[0.05, 0.05, 0.05, 1], physicsClientId=cid)
    for i in range(board.columns + 1):
        for j in range(board.rows + 1):
            if (i + j) % 2 == 0:
                x = board.center[0] + (i - board.columns / 2) * board.square
                y = board.center[1] + (j - board.rows / 2) * board.square
                ids.append(pybullet.createMultiBody(0.0, -1, square, basePosition=[x, y, board.height - 5e-5],
                                                    physicsClientId=cid))
    return ids


def remove_board(sim, ids: list[int]) -> None:
    """Take the bodies :func:`add_board` put in the sim's world away again."""
    for body in ids:
        pybullet.removeBody(body, physicsClientId=sim.client)


def board_views(params: RCMParams, camera: PinholeCamera, board: Checkerboard, n_views: int,
                rng: np.random.Generator) -> list[np.ndarray]:
    """``n_views`` joint poses from which the nominal camera sees the whole board clear of the needle.

    Planned with the nominal model (``fk``, ``C_cam T`` from ``a`` and ``b``, the sim's pinhole), as on
    a real robot: aim the needle near the board, from heights and angles drawn by ``rng``.
    """
    T_c_cam = mounting(params)
    needle_row = camera.cy + camera.fy * params.b / params.a - BOARD_ROWS_MARGIN_PX
    corners = board.outline()
    centre = np.array([*board.center, 0.0])
    remote_centre = np.array([0.0, 0.0, params.l1])
    views: list[np.ndarray] = []
    for _ in range(200 * n_views):
        if len(views) == n_views:
            break
        aim = centre + np.array([*rng.uniform(-0.06, 0.06, 2), 0.0])
        direction = (aim - remote_centre) / np.linalg.norm(aim - remote_centre)
        d = rng.uniform(0.15, 0.24)
        try:
            q = ik(remote_centre + d * direction, params)
        except ValueError:
            continue
        T = fk(q, params) @ T_c_cam
        p_cam = (corners - T[:3, 3]) @ T[:3, :3]
        if (p_cam[:, 2] <= 0.05).any():
            continue
        uv = camera.camera_to_pixel(p_cam)
        if uv[:, 0].min() > 40 and uv[:, 0].max() < camera.width - 40 and uv[:, 1].min() > 40 \
                and uv[:, 1].max() < needle_row:
            views.append(q)
    return views


#: Candidate views :func:`plan_views` draws per view it keeps.
CANDIDATES_PER_VIEW = 10
#: Prior standard deviations that keep :func:`plan_views`' first information matrices invertible: 1000 px for
#: the intrinsics, 0.1 for the distortion terms, rotations (rad) and translations (m). Far wider than any truth.
PLAN_PRIOR_SIGMAS = np.array([1000.0] * 4 + [0.1] * 16)


def plan_views(params: RCMParams, camera: PinholeCamera, board: Checkerboard, n_views: int,
               rng: np.random.Generator) -> list[np.ndarray]:
    """``n_views`` joint poses for calibration, picked to pin down the principal point (nominal model only).

    To first order a shift of the principal point looks like a turn of the mounting (their correlation
    in :func:`refine` is above 0.99 for random views); what tells them apart are corners far from the
    image centre. This draws ``CANDIDATES_PER_VIEW * n_views`` views with :func:`board_views`, then adds,
    one at a time, the candidate that most lowers the predicted variance of ``(cx, cy)``: the trace of
    that block of ``(sum J_i^T J_i + prior)^-1``, with ``J_i`` the Jacobian of :func:`refine`'s
    residuals for view ``i`` under the *nominal* model (the sim's pinhole, no distortion, ``C_cam T``
    from ``a`` and ``b``, the board where it was put), as a real robot's planner would. A-optimal design,
    greedy; the truth is not used.
    """
    candidates = board_views(params, camera, board, CANDIDATES_PER_VIEW * n_views, rng)
    nominal = DistortedCamera.from_pinhole(camera)
    T_world_board = _pose(np.eye(3), [*board.center, board.height])
    local = board.object_points() - T_world_board[:3, 3]
    x = _pack(nominal, mounting(params), T_world_board)
    informations = []
    for q in candidates:
        J = _jacobian(x, nominal, [fk(q, params)], local, np.zeros((1, len(local), 2)))
        informations.append(J.T @ J)
    information = np.diag(PLAN_PRIOR_SIGMAS ** -2.0)
    chosen: list[int] = []
    for _ in range(min(n_views, len(candidates))):
        variances = {i: _principal_variance(information + informations[i])
                     for i in range(len(candidates)) if i not in chosen}
        best = min(variances, key=variances.get)
        chosen.append(best)
        information = information + informations[best]
    return [candidates[i] for i in chosen]


def _principal_variance(information: np.ndarray) -> float:
    """Predicted variance of cx plus that of cy (px^2 per unit corner variance) from refine's information."""
    covariance = np.linalg.inv(information)
    return float(covariance[2, 2] + covariance[3, 3])


def find_corners(rgb: np.ndarray, board: Checkerboard, expected_uv: np.ndarray) -> np.ndarray | None:
    """The board's inner corners (N, 2), pixels, in :meth:`Checkerboard.object_points`' order, or None.

    ``cv2.findChessboardCorners`` then ``cv2.cornerSubPix``; the order is made to match ``expected_uv``
    (where the nominal model predicts them): OpenCV may start from any of the four outer corners.
    """
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    found, corners = cv2.findChessboardCorners(grey, (board.columns, board.rows),
                                               flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    corners = cv2.cornerSubPix(grey, corners, (7, 7), (-1, -1), criteria).reshape(-1, 2).astype(float)
    grid = corners.reshape(board.rows, board.columns, 2)
    orders = [grid, grid[::-1, ::-1], grid[::-1], grid[:, ::-1]]
    return min((o.reshape(-1, 2) for o in orders), key=lambda c: float(np.linalg.norm(c - expected_uv, axis=1).mean()))


# --- hand-eye ---------------------------------------------------------------------------------


def _pose(R, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.ravel(t)
    return T


def rotation_angle_deg(R) -> float:
    """The angle (degrees) of a rotation matrix ``R`` (3x3)."""
    return math.degrees(math.acos(float(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


def motion_axis_spread_deg(T_world_C: list[np.ndarray]) -> float:
    """How far apart (degrees) the rotation axes of the motions between poses are: 0 when all share one axis.

    The largest angle between the axis of the motion from the first pose to the most-turned one and
    the axis of any other motion (of more than 1 degree). Hand-eye calibration needs two distinct axes.
    """
    motions = [np.linalg.inv(T_world_C[0]) @ T for T in T_world_C[1:]]
    axes = []
    for A in motions:
        rvec = cv2.Rodrigues(A[:3, :3])[0].ravel()
        if np.linalg.norm(rvec) > math.radians(1.0):
            axes.append(rvec / np.linalg.norm(rvec))
    if len(axes) < 2:
        return 0.0
    first = axes[0]
    return max(math.degrees(math.acos(min(1.0, abs(float(first @ k))))) for k in axes[1:])


def hand_eye(T_world_C: list[np.ndarray], T_cam_board: list[np.ndarray]) -> np.ndarray:
    """``C_cam T`` from the robot's poses ``W_C T`` and the board's poses in the camera ``cam_board T``: AX = XB.

    ``cv2.calibrateHandEye`` (Park and Martin's method), frame C as OpenCV's gripper, the world as
    its base, the board as its target. Poses are 4x4, m.
    """
    R_g, t_g = [T[:3, :3] for T in T_world_C], [T[:3, 3] for T in T_world_C]
    R_t, t_t = [T[:3, :3] for T in T_cam_board], [T[:3, 3] for T in T_cam_board]
    R, t = cv2.calibrateHandEye(R_g, t_g, R_t, t_t, method=cv2.CALIB_HAND_EYE_PARK)
    return _pose(R, t)


# --- the estimate ------------------------------------------------------------------------------


@dataclass(frozen=True)
class CameraErrors:
    """How far a calibration is from the truth the simulator knows.

    Attributes
    ----------
    focal_pct : float
        The larger of the relative errors of fx and fy, %.
    principal_px : float
        Distance between the estimated and true principal points, pixels.
    translation_mm : float
        Distance between the estimated and true camera origins in frame C, mm.
    rotation_deg : float
        Angle of the rotation between the estimated and true optical frames, degrees.
    """

    focal_pct: float
    principal_px: float
    translation_mm: float
    rotation_deg: float


def camera_errors(camera, T_c_cam, truth: CameraTruth) -> CameraErrors:
    """The :class:`CameraErrors` of an estimate (``camera`` with fx, fy, cx, cy; ``C_cam T``) against ``truth``."""
    true = truth.camera
    focal = 100 * max(abs(camera.fx / true.fx - 1), abs(camera.fy / true.fy - 1))
    principal = math.hypot(camera.cx - true.cx, camera.cy - true.cy)
    translation = 1000 * float(np.linalg.norm(T_c_cam[:3, 3] - truth.T_c_cam[:3, 3]))
    rotation = rotation_angle_deg(truth.T_c_cam[:3, :3].T @ T_c_cam[:3, :3])
    return CameraErrors(float(focal), float(principal), translation, rotation)


@dataclass(frozen=True)
class CalibrationResult:
    """The outcome of :func:`estimate_camera`.

    Attributes
    ----------
    ok : bool
        Whether both the intrinsics and ``C_cam T`` were estimated.
    message : str
        What was done, or why ``C_cam T`` could not be estimated.
    camera : DistortedCamera
        The estimated camera (intrinsics and distortion), a :class:`~rcm_edu.camera.Camera`.
    T_c_cam : ndarray (4, 4) or None
        The estimated ``C_cam T`` (m); None when hand-eye calibration was refused.
    reprojection_error : float
        RMS distance between the detected corners and the estimate's projections, pixels.
    error : CameraErrors or None
        Against the truth (None when ``C_cam T`` was refused or there is no truth).
    truth : CameraTruth or None
        What the simulated camera really was (None: not known, e.g. a real camera's corners).
    q : ndarray (n, 3)
        The joint poses of the views that saw the board.
    corners : ndarray (n, N, 2)
        The corners found in each of those views, pixels.
    residuals : ndarray (n, N, 2)
        Detected minus reprojected corners, pixels.
    """

    ok: bool
    message: str
    camera: DistortedCamera
    T_c_cam: np.ndarray | None
    reprojection_error: float
    error: CameraErrors | None
    truth: CameraTruth | None = field(repr=False)
    q: np.ndarray = field(repr=False)
    corners: np.ndarray = field(repr=False)
    residuals: np.ndarray = field(repr=False)


def estimate_camera(sim, n_views: int = 20, seed: int = 0, truth: CameraTruth | None = None,
                    board: Checkerboard | None = None, poses=None) -> CalibrationResult:
    """Calibrate the eye-in-hand camera of ``sim``: intrinsics, lens distortion and ``C_cam T``.

    Puts ``board`` on the table, takes ``n_views`` views through the ``truth`` camera
    (default :meth:`CameraTruth.realistic` drawn by ``seed``: the imperfections on) from joint poses
    planned with the nominal model (:func:`plan_views`, or ``poses``, a sequence of ``q``), finds the corners, runs
    ``cv2.calibrateCamera`` and ``cv2.calibrateHandEye``, then takes the board away and puts the
    robot back. The views are drawn by ``seed`` too.

    Raises :class:`CalibrationError` when fewer than :data:`MIN_VIEWS` views saw the whole board.
    Returns ``ok=False`` (the intrinsics, no ``C_cam T``) when the motions between views turn about
    one axis only, which leaves hand-eye calibration degenerate.
    """
    where = "estimate_camera"
    instance(sim, RCMSim, "sim", where)
    n_views = integer(n_views, "n_views", where, low=1)
    seed = integer(seed, "seed", where)
    truth = CameraTruth.realistic(sim, seed) if truth is None else instance(truth, CameraTruth, "truth", where)
    board = Checkerboard() if board is None else instance(board, Checkerboard, "board", where)
    rng = np.random.default_rng(seed)
    qs = plan_views(sim.params, sim.camera, board, n_views, rng) if poses is None else \
        [sim.params.check_q(q) for q in poses]
    saved_q = sim.q
    ids = add_board(sim, board)
    found_q, found_corners = [], []
    try:
        for q in qs:
            T_nominal = fk(q, sim.params) @ mounting(sim.params)
            p_cam = (board.object_points() - T_nominal[:3, 3]) @ T_nominal[:3, :3]
            if (p_cam[:, 2] <= 0).any():  # the board is behind the nominal camera: it cannot be seen whole
                continue
            sim.reset(q)
            corners = find_corners(render_truth(sim, truth, rng).rgb, board, sim.camera.camera_to_pixel(p_cam))
            if corners is not None:
                found_q.append(np.asarray(q, float))
                found_corners.append(corners)
    finally:
        remove_board(sim, ids)
        sim.reset(saved_q)
    if len(found_q) < MIN_VIEWS:
        raise CalibrationError(
            f"estimate_camera: only {len(found_q)} of {len(qs)} views saw the whole board "
            f"({board.columns}x{board.rows} corners); at least {MIN_VIEWS} are needed: "
            "ask for more views or move the board"
        )
    return calibrate_corners(sim, found_q, found_corners, board, truth)


def calibrate_corners(sim, q, corners, board: Checkerboard | None = None,
                      truth: CameraTruth | None = None) -> CalibrationResult:
    """Intrinsics, distortion and ``C_cam T`` from the board's corners (n, N, 2) px seen at joint poses ``q`` (n, 3).

    :func:`estimate_camera`'s second half, for corners found by :func:`find_corners` or measured
    elsewhere (a real camera's): ``cv2.calibrateCamera`` from the sim's nominal intrinsics,
    :func:`hand_eye` on its board poses and the robot's ``fk(q)``, then :func:`refine` of all together.
    ``truth`` (optional) gives the result's ``error``. Returns ``ok=False`` (intrinsics only) when the
    motions between views turn about one axis.
    """
    board = Checkerboard() if board is None else board
    q, corners = np.asarray(q, float), np.asarray(corners, float)
    world = board.object_points()
    T_world_board = _pose(np.eye(3), [*board.center, board.height])
    local = world - T_world_board[:3, 3]
    nominal = sim.camera
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [local.astype(np.float32)] * len(q), [c.astype(np.float32) for c in corners], (nominal.width, nominal.height),
        nominal.K.copy(), np.zeros(5), flags=cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3,
        criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-12),
    )
    camera = DistortedCamera.from_pinhole(_pinhole_like(nominal, K[0, 0], K[1, 1], K[0, 2], K[1, 2]),
                                          np.ravel(dist)[:5])
    residuals = np.array([c - cv2.projectPoints(local, r, t, K, dist)[0].reshape(-1, 2)
                          for c, r, t in zip(corners, rvecs, tvecs, strict=True)])
    T_world_C = [fk(qi, sim.params) for qi in q]
    spread = motion_axis_spread_deg(T_world_C)
    common = dict(camera=camera, reprojection_error=float(rms), truth=truth, q=q, corners=corners,
                  residuals=residuals)
    if spread < MIN_AXIS_SPREAD_DEG:
        return CalibrationResult(
            ok=False, T_c_cam=None, error=None, **common,
            message=(f"intrinsics from {len(q)} views; C_cam T not estimated: the motions between views turn about "
                     f"one axis (their axes are within {spread:.1f} deg of each other, {MIN_AXIS_SPREAD_DEG:g} deg "
                     "needed); move both joints theta1 and theta2 between views"),
        )
    T_cam_board = [_pose(cv2.Rodrigues(r)[0], t) for r, t in zip(rvecs, tvecs, strict=True)]
    T_c_cam = hand_eye(T_world_C, T_cam_board)
    T_world_board = T_world_C[0] @ T_c_cam @ T_cam_board[0]
    camera, T_c_cam, _, residuals = refine(camera, T_c_cam, T_world_board, T_world_C, local, corners)
    rms = float(np.sqrt(np.mean(np.sum(residuals ** 2, axis=-1))))
    common.update(camera=camera, reprojection_error=rms, residuals=residuals)
    return CalibrationResult(
        ok=True, T_c_cam=T_c_cam, error=None if truth is None else camera_errors(camera, T_c_cam, truth), **common,
        message=f"calibrated from {len(q)} views: reprojection error {rms:.2f} px RMS",
    )


def _pinhole_like(like, fx, fy, cx, cy) -> PinholeCamera:
    """A pinhole of ``like``'s size and clipping planes with other intrinsics (pixels)."""
    return PinholeCamera(like.width, like.height, float(fx), float(fy), float(cx), float(cy), like.near, like.far)


def _pack(camera: DistortedCamera, T_c_cam, T_world_board) -> np.ndarray:
    """:func:`refine`'s unknowns as one vector: 4 intrinsics, 4 distortion terms, ``C_cam T``, ``W_board T``."""
    return np.concatenate([[camera.fx, camera.fy, camera.cx, camera.cy, camera.k1, camera.k2, camera.p1, camera.p2],
                           cv2.Rodrigues(T_c_cam[:3, :3])[0].ravel(), T_c_cam[:3, 3],
                           cv2.Rodrigues(T_world_board[:3, :3])[0].ravel(), T_world_board[:3, 3]])


def _unpack(x, like: DistortedCamera) -> tuple[DistortedCamera, np.ndarray, np.ndarray]:
    camera = DistortedCamera(_pinhole_like(like, *x[:4]), *(float(v) for v in x[4:8]), 0.0)
    return camera, _pose(cv2.Rodrigues(x[8:11])[0], x[11:14]), _pose(cv2.Rodrigues(x[14:17])[0], x[17:20])


def _residuals(x, like, T_world_C, local, corners) -> np.ndarray:
    camera, T_c_cam, T_world_board = _unpack(x, like)
    out = []
    for T, seen in zip(T_world_C, corners, strict=True):
        T_cam_board = np.linalg.inv(T @ T_c_cam) @ T_world_board
        rvec = cv2.Rodrigues(T_cam_board[:3, :3])[0]
        out.append(seen - cv2.projectPoints(local, rvec, T_cam_board[:3, 3], camera.K, camera.distortion)[0][:, 0])
    return np.array(out)


#: Forward-difference steps of :func:`refine`'s Jacobian: px for the intrinsics, then the distortion terms,
#: rotation vectors (rad) and translations (m).
_STEPS = np.array([1e-3] * 4 + [1e-6] * 4 + [1e-7] * 12)


def _jacobian(x, like, T_world_C, local, corners) -> np.ndarray:
    """The Jacobian of ``_residuals(x, ...).ravel()`` by forward differences (pixels per unit of each unknown)."""
    r = _residuals(x, like, T_world_C, local, corners).ravel()
    J = np.empty((r.size, x.size))
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = _STEPS[k]
        J[:, k] = (_residuals(x + dx, like, T_world_C, local, corners).ravel() - r) / _STEPS[k]
    return J


def refine(camera: DistortedCamera, T_c_cam, T_world_board, T_world_C, local, corners, iterations: int = 20):
    """Intrinsics, ``C_cam T`` and the board's pose ``W_board T`` refined together (Levenberg-Marquardt).

    Every view sees the same board through the same mounting, so the unknowns are shared: 8 intrinsics
    and distortion terms (``k3`` held at 0), ``C_cam T`` and ``W_board T``, against all corners at once,
    the robot's poses ``W_C T`` (from the joint encoders) taken as exact. Returns the refined camera,
    ``C_cam T``, ``W_board T`` and the residuals (n, N, 2), pixels.
    """
    x = _pack(camera, T_c_cam, T_world_board)
    r = _residuals(x, camera, T_world_C, local, corners).ravel()
    damping = 1e-3
    for _ in range(iterations):
        J = _jacobian(x, camera, T_world_C, local, corners)
        H, g = J.T @ J, J.T @ r
        improved = False
        while not improved and damping <= 1e6:
            delta = -np.linalg.solve(H + damping * np.diag(np.diag(H)), g)
            if (x + delta)[:2].min() > 0:  # a step to a focal length <= 0 is a step too far: damp it
                r_new = _residuals(x + delta, camera, T_world_C, local, corners).ravel()
                improved = r_new @ r_new < r @ r
            if not improved:
                damping *= 10
        if not improved:
            break
        x, r, damping = x + delta, r_new, max(damping / 10, 1e-9)
    camera, T_c_cam, T_world_board = _unpack(x, camera)
    return camera, T_c_cam, T_world_board, r.reshape(len(corners), -1, 2)


# --- clicks through a calibrated camera ------------------------------------------------------------------

#: The side (pixels) of the window :meth:`CalibratedCamera.depth_at` takes the median depth of, at 1280 px wide.
DEPTH_WINDOW = 5


@dataclass(frozen=True, eq=False)
class CalibratedCamera:
    """A camera model for the click pipeline (:class:`rcm_edu.pipeline.CameraModel`): clicks on a real camera.

    The frames come from the ``truth`` (the imperfect camera the simulator renders through
    :func:`render_truth`, its depth measured by ``truth.depth``), and are read through the model: its
    ``camera`` (intrinsics and distortion) and ``T_c_cam`` (``C_cam T``), with the robot's pose from
    the joint encoders, ``fk(q)``. ``truth=None`` takes the simulator's own camera as the real one
    (an ideal pinhole at ``C_cam T`` from ``a`` and ``b``, exact depth: its frames as they are).

    Attributes
    ----------
    camera : DistortedCamera or PinholeCamera
        The model's intrinsics (and distortion), pixels; resized to the sim's image when it differs.
    T_c_cam : ndarray (4, 4)
        The model's ``C_cam T``, m.
    truth : CameraTruth or None
        What the camera really is (None: the simulator's own camera).
    label : str
        The model's name in the click messages.
    seed : int
        The draws of the truth's pixel and depth noise (one stream per frame, the same for each).
    """

    camera: object
    T_c_cam: np.ndarray = field(repr=False)
    truth: CameraTruth | None = None
    label: str = "camera model"
    seed: int = 0

    @classmethod
    def from_result(cls, result: CalibrationResult, seed: int = 0) -> CalibratedCamera:
        """The camera :func:`estimate_camera` calibrated, looking through the truth it was calibrated on."""
        instance(result, CalibrationResult, "result", "CalibratedCamera.from_result")
        if not result.ok:
            raise CalibrationError(f"CalibratedCamera.from_result: this calibration has no C_cam T ({result.message})")
        return cls(result.camera, result.T_c_cam, result.truth,
                   f"calibrated camera ({len(result.q)} views, {result.reprojection_error:.2f} px RMS)", seed)

    @classmethod
    def ideal(cls, sim) -> CalibratedCamera:
        """The simulator's own camera read through its own model: clicks exactly as without a model."""
        return cls(sim.camera, mounting(sim.params), None, "simulator's ideal camera")

    def frames_at(self, sim, q) -> tuple[Frame, Frame]:
        """The frame clicks are read from and the truth's, with the robot at ``q`` (its joint state restored).

        The first holds the truth's image (rendered one sample per pixel), body ids and measured depth
        (a missing pixel at the far plane), with the model's camera and ``W_cam T = fk(q) C_cam T``; the
        second the exact depth, the true camera and the true pose.
        """
        instance(sim, RCMSim, "sim", "CalibratedCamera.frames_at")
        q = sim.params.check_q(q)
        rng = np.random.default_rng(self.seed)
        client, robot, joints = sim.client, sim.robot_id, sim.joint_indices
        saved = [state[:2] for state in pybullet.getJointStates(robot, joints, physicsClientId=client)]
        try:
            sim.reset(q)
            if self.truth is None:
                truth = sim.render()
            else:
                width, height = sim.camera.width, sim.camera.height
                true = self.truth if (self.truth.camera.width, self.truth.camera.height) == (width, height) else \
                    replace(self.truth, camera=self.truth.camera.resized(width, height),
                            blur_px=self.truth.blur_px * width / self.truth.camera.width)
                truth = render_truth(sim, true, rng, supersample=1)
        finally:
            for j, (position, velocity) in zip(joints, saved, strict=True):
                pybullet.resetJointState(robot, j, position, velocity, physicsClientId=client)
        depth = truth.depth
        if self.truth is not None and self.truth.depth is not None:
            depth = measured_frame(truth, self.truth.depth, rng)[0].depth
        camera = self.camera
        if (camera.width, camera.height) != (truth.camera.width, truth.camera.height):
            lens = camera if isinstance(camera, DistortedCamera) else DistortedCamera.from_pinhole(camera)
            camera = lens.resized(truth.camera.width, truth.camera.height)
        frame = Frame(truth.rgb, depth, truth.seg, camera, fk(q, sim.params) @ self.T_c_cam, q)
        return frame, truth

    def depth_at(self, frame: Frame, u, v) -> tuple[float, str]:
        """The depth (m) of a click at ``(u, v)`` in ``frame`` and how it was chosen.

        Exact depth (no depth model): the pixel's own. A measured depth: the median of the valid pixels
        of a :data:`DEPTH_WINDOW`-pixel window (scaled to the image: at least 3) about the click
        (:func:`~rcm_edu.imperfect.robust_depth`), which a single noisy, quantised or missing pixel cannot
        move far. Raises :class:`~rcm_edu.errors.NoSurfaceError` when the window has no valid pixel.
        """
        if self.truth is None or self.truth.depth is None:
            iu, iv = (int(i) for i in np.rint([u, v]))
            return float(frame.depth[iv, iu]), f"the pixel's own (exact) depth at ({iu}, {iv})"
        window = max(3, 2 * round(DEPTH_WINDOW * frame.camera.width / 1280 / 2) + 1)
        return robust_depth(frame.depth, frame.surface, u, v, window)


# --- the remote centre ----------------------------------------------------------------------------


@dataclass(frozen=True)
class PivotResult:
    """The remote centre from needle-line measurements (:func:`pivot_calibration`).

    Attributes
    ----------
    ok, message
        As every ``*Result``; ``ok=False`` when the needle directions are (nearly) parallel.
    centre : ndarray (3,) or None
        The remote centre in the world, m.
    insertion_offset : float or None
        The zero offset of the insertion ``d`` (m): the tip is at ``centre + (d + offset) n``.
    covariance : ndarray (4, 4) or None
        First-order covariance of ``(centre, offset)`` for the stated measurement noise, m^2.
    rms : float or None
        RMS residual of the measurements, m.
    """

    ok: bool
    message: str
    centre: np.ndarray | None
    insertion_offset: float | None
    covariance: np.ndarray | None
    rms: float | None


def pivot_calibration(directions, insertions, tips, noise: float) -> PivotResult:
    """The remote centre ``c`` and the insertion offset ``delta`` from measured tips: linear least squares.

    Each measurement ``i`` is a tip position ``p_i`` (world, m, from a tracker or the camera, with
    isotropic noise of standard deviation ``noise``, m) at insertion ``d_i`` (m) along the needle
    direction ``n_i`` (unit, from the joint encoders): ``p_i = c + (d_i + delta) n_i``. Unknowns
    ``(c, delta)``; ``covariance = noise^2 (A^T A)^-1``.
    """
    n = np.asarray(directions, float)
    d = np.asarray(insertions, float)
    p = np.asarray(tips, float)
    noise = real(noise, "noise", "pivot_calibration", low=0.0, unit="m")
    if n.ndim != 2 or n.shape[1] != 3 or p.shape != n.shape or d.shape != n.shape[:1]:
        raise InputError(f"pivot_calibration: directions and tips must be (N, 3) and insertions (N,), got "
                         f"{n.shape}, {p.shape}, {d.shape}")
    if not (np.isfinite(n).all() and np.isfinite(d).all() and np.isfinite(p).all()):
        raise InputError("pivot_calibration: the measurements must be finite")
    A = np.zeros((3 * len(n), 4))
    A[:, :3] = np.tile(np.eye(3), (len(n), 1))
    A[:, 3] = n.ravel()
    b = (p - d[:, None] * n).ravel()
    singular = np.linalg.svd(A, compute_uv=False)
    if singular[-1] < 1e-3 * singular[0]:
        return PivotResult(False, "the needle directions are nearly parallel: the centre along them is undetermined; "
                           "measure at several angles theta1, theta2", None, None, None, None)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    rms = float(np.sqrt(np.mean((A @ x - b) ** 2)))
    covariance = noise ** 2 * np.linalg.inv(A.T @ A)
    return PivotResult(True, f"remote centre from {len(n)} tip measurements", x[:3], float(x[3]), covariance, rms)


def measure_tips(sim, n_poses: int = 12, per_pose: int = 3, noise: float = 0.0002, seed: int = 0):
    """Tip measurements for :func:`pivot_calibration`: directions, insertions and noisy tips (world, m).

    The robot is put at ``n_poses`` random needle directions and ``per_pose`` insertions each; the tip is
    read from PyBullet's tip link (the truth) plus isotropic Gaussian noise of ``noise`` m (a tracker's);
    the direction and insertion come from the joint encoders through the nominal model ``fk``.
    """
    where = "measure_tips"
    instance(sim, RCMSim, "sim", where)
    n_poses, per_pose = integer(n_poses, "n_poses", where, low=1), integer(per_pose, "per_pose", where, low=1)
    noise = real(noise, "noise", where, low=0.0, unit="m")
    rng = np.random.default_rng(integer(seed, "seed", where))
    lo1, hi1 = sim.params.theta1_limits
    lo2, hi2 = sim.params.theta2_limits
    lo3, hi3 = sim.params.d_limits
    saved = sim.q
    directions, insertions, tips = [], [], []
    try:
        for _ in range(n_poses):
            t1, t2 = rng.uniform(max(lo1, -1.0), min(hi1, 1.0)), rng.uniform(max(lo2, -1.3), min(hi2, -0.3))
            for d in rng.uniform(lo3, min(hi3, 0.25), per_pose):
                q = np.array([t1, t2, d])
                sim.reset(q)
                directions.append(fk(q, sim.params)[:3, 2])
                insertions.append(d)
                tips.append(sim.tip_position() + rng.normal(0.0, noise, 3))
    finally:
        sim.reset(saved)
    return np.array(directions), np.array(insertions), np.array(tips)


# --- the error budget -------------------------------------------------------------------------

#: The terms of :func:`click_jacobian`, in its column order.
BUDGET_TERMS = ("click u", "click v", "depth", "fx", "fy", "cx", "cy", "C_cam t x", "C_cam t y", "C_cam t z",
                "C_cam rot x", "C_cam rot y", "C_cam rot z")


def click_point(u, v, z, intrinsics, T_world_C, T_c_cam, dt=(0.0, 0.0, 0.0), dr=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The world point (m) of a click at pixel ``(u, v)`` with depth ``z`` (m) through a pinhole model.

    ``intrinsics = (fx, fy, cx, cy)``; the mounting is ``C_cam T`` shifted by ``dt`` (m) and turned by
    ``dr`` (rad, rotation vector), both in the optical frame: the model the budget perturbs.
    """
    fx, fy, cx, cy = intrinsics
    p_cam = np.array([z * (u - cx) / fx, z * (v - cy) / fy, z])
    dr = np.asarray(dr, float)
    R = T_c_cam[:3, :3] @ (rotation_about(dr, float(np.linalg.norm(dr))) if np.any(dr) else np.eye(3))
    p_c = R @ p_cam + T_c_cam[:3, :3] @ np.asarray(dt) + T_c_cam[:3, 3]
    return T_world_C[:3, :3] @ p_c + T_world_C[:3, 3]


def click_jacobian(u, v, z, intrinsics, T_world_C, T_c_cam) -> np.ndarray:
    """The 3x13 Jacobian of :func:`click_point` (m per unit of each :data:`BUDGET_TERMS` term), analytic.

    ``p_W = R_WC (R_Ccam p_cam + t) + t_WC`` with ``p_cam = z ((u - cx)/fx, (v - cy)/fy, 1)``; a
    rotation ``dr`` of the optical frame moves the point by ``-R_WC R_Ccam [p_cam]x dr``.
    """
    fx, fy, cx, cy = intrinsics
    x, y = (u - cx) / fx, (v - cy) / fy
    p_cam = np.array([z * x, z * y, z])
    d_cam = np.zeros((3, 7))
    d_cam[0, 0] = z / fx
    d_cam[1, 1] = z / fy
    d_cam[:, 2] = [x, y, 1.0]
    d_cam[0, 3] = -z * x / fx
    d_cam[1, 4] = -z * y / fy
    d_cam[0, 5] = -z / fx
    d_cam[1, 6] = -z / fy
    R = T_world_C[:3, :3] @ T_c_cam[:3, :3]
    skew = np.array([[0, -p_cam[2], p_cam[1]], [p_cam[2], 0, -p_cam[0]], [-p_cam[1], p_cam[0], 0]])
    return np.hstack([R @ d_cam, R, -R @ skew])


def css_pixel(displayed_width_css: float = 725.0, image_width: int = 1280) -> float:
    """Image pixels per CSS pixel when an ``image_width``-pixel image is shown ``displayed_width_css`` wide.

    >>> round(css_pixel(725.0, 1280), 3)
    1.766
    """
    return image_width / real(displayed_width_css, "displayed_width_css", "css_pixel", low=1.0)


def click_covariance(jacobian: np.ndarray, sigmas) -> tuple[np.ndarray, np.ndarray]:
    """First-order covariance of the clicked point (3x3, m^2) and each term's share of its trace (13,), m^2.

    ``sigmas`` are the standard deviations of the :data:`BUDGET_TERMS` (independent terms).
    """
    s = np.asarray(sigmas, float)
    contributions = (jacobian ** 2).sum(axis=0) * s ** 2
    return (jacobian * s ** 2) @ jacobian.T, contributions


# --- the exercises of notebooks/07_calibration.ipynb ----------------------------------------------


def check_pivot(student_pivot, n: int = 20):
    """Exercise 1 of notebook 07: ``student_pivot(directions, insertions, tips)`` returns the remote centre (3,), m.

    Cases: a remote centre and an insertion offset (up to 5 mm) drawn at random, 8 needle directions
    with 3 insertions each, tips with 0.3 mm noise. An answer passes when it is within 4 standard
    deviations of the truth (the first-order uncertainty of least squares on that data), so averaging the
    tips, or leaving the insertion offset out, fails.

    >>> check_pivot(lambda n, d, p: pivot_calibration(n, d, p, 3e-4).centre)
    PASS check_pivot: all 20 cases within 4 sigma of the true centre
    >>> check_pivot(lambda n, d, p: np.mean(p - d[:, None] * n, axis=0)).ok
    False
    """
    from .exercises.core import run_cases  # the course's checker loop: a student's exception is reported

    rng = np.random.default_rng(71)
    noise = 3e-4

    def case(centre, offset, n_dir, d):
        tips = centre + (d + offset)[:, None] * n_dir + rng.normal(0.0, noise, n_dir.shape)
        got = np.asarray(student_pivot(n_dir, d, tips), float).reshape(-1)
        sigma = np.sqrt(np.diag(pivot_calibration(n_dir, d, tips, noise).covariance))[:3]
        if got.shape == (3,) and (np.abs(got - centre) < 4 * sigma).all():
            return None
        return (f"centre ({', '.join(f'{1000 * c:.2f}' for c in centre)}) mm, offset {1000 * offset:.1f} mm: answered "
                f"({', '.join(f'{1000 * g:.2f}' for g in got)}) mm")

    cases = []
    for i in range(n):
        centre = np.array([0.0, 0.0, 0.3]) + rng.uniform(-0.003, 0.003, 3)
        offset = float(rng.uniform(0.002, 0.005) * rng.choice([-1, 1]))
        t1, t2 = rng.uniform(-1.0, 1.0, 8), rng.uniform(-1.3, -0.3, 8)
        directions = np.column_stack([-np.cos(t1) * np.cos(t2), -np.sin(t1) * np.cos(t2), np.sin(t2)])
        n_dir = np.repeat(directions, 3, axis=0)
        d = rng.uniform(0.05, 0.25, len(n_dir))
        cases.append((f"case {i}", lambda c=centre, o=offset, nd=n_dir, dd=d: case(c, o, nd, dd)))
    return run_cases("check_pivot", cases, "4 sigma of the true centre")


def check_tip_spread(student_spread, n: int = 50):
    """Exercise 2 of notebook 07: ``student_spread(J, sigmas)`` returns the first-order RMS tip error (m).

    ``J`` is a 3 x k Jacobian (m per unit of each term), ``sigmas`` the k independent terms' standard
    deviations; the answer is ``sqrt(trace(J diag(sigmas^2) J^T))``. Adding the terms' errors linearly, or
    forgetting to square the sigmas, fails.

    >>> check_tip_spread(lambda J, s: float(np.sqrt(np.trace(click_covariance(J, s)[0]))))
    PASS check_tip_spread: all 50 cases within 1e-09 relative
    >>> check_tip_spread(lambda J, s: float(np.sum(np.linalg.norm(J, axis=0) * s))).ok
    False
    """
    from .exercises.core import run_cases

    rng = np.random.default_rng(72)

    def case(J, s):
        want = math.sqrt(float(np.trace(click_covariance(J, s)[0])))
        got = float(student_spread(J, s))
        if abs(got - want) <= 1e-9 * want:
            return None
        return f"{J.shape[1]} terms: answered {1000 * got:.4f} mm, should be {1000 * want:.4f} mm"

    cases = []
    for i in range(n):
        k = int(rng.integers(2, 14))
        J, s = rng.normal(0.0, 1e-3, (3, k)), rng.uniform(0.1, 2.0, k)
        cases.append((f"case {i}", lambda J=J, s=s: case(J, s)))
    return run_cases("check_tip_spread", cases, "1e-09 relative")
