"""Checkers for ``notebooks/03_camera.ipynb``: the camera: pixel to camera, intrinsics, depth.

Each takes the student's function and returns a :class:`~rcm_edu.exercises.CheckResult` (see :mod:`rcm_edu.exercises`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..camera import PinholeCamera, depth_to_buffer, linearize_depth
from ..params import CameraSpec
from .core import CheckResult, run_cases


def _cameras(seed: int, n: int) -> list[PinholeCamera]:
    """The rendering camera (1280x720, 60 deg) and ``n - 1`` seeded others: other sizes, non-square pixels."""
    rng = np.random.default_rng(seed)
    cams = [PinholeCamera.from_spec()]
    for _ in range(n - 1):
        w, h = (int(s) for s in rng.choice([(320, 240), (640, 480), (1280, 720), (1920, 1080)]))
        fx = float(rng.uniform(200, 2000))
        cams.append(PinholeCamera(w, h, fx, fx * float(rng.uniform(0.9, 1.1)),
                                  (w - 1) / 2 + float(rng.uniform(-20, 20)), (h - 1) / 2 + float(rng.uniform(-20, 20))))
    return cams


def check_pixel_to_camera(student_pixel_to_camera: Callable[[float, float, float, np.ndarray], np.ndarray],
                          n: int = 200) -> CheckResult:
    """Exercise 3.1: ``student_pixel_to_camera(u, v, z, K)`` returns the point (m, optical frame) seen at
    pixel ``(u, v)`` with metric depth ``z`` (m, along the optical axis), for intrinsics ``K`` (3x3, px).

    Cases: the rendering camera and 9 others (other sizes, non-square pixels, off-centre
    principal points), sub-pixel clicks anywhere on the image, depths from 0.05 to 2 m. A point passes when it lies
    within 1e-9 m of the one seen there; a failure says what the point misses: its depth z (naming the distance
    along the ray), or its pixel, where it images through ``K`` (naming a flipped y, swapped u and v).

    >>> check_pixel_to_camera(lambda u, v, z, K: z * np.linalg.solve(K, [u, v, 1.0]))
    PASS check_pixel_to_camera: all 200 cases within 1e-09 m
    >>> ray_length = lambda u, v, z, K: z * (r := np.linalg.solve(K, [u, v, 1.0])) / np.linalg.norm(r)
    >>> print(check_pixel_to_camera(ray_length).failures[0].split("off by ")[1])
    0.188 m: the point's depth (its z, along the optical axis) is 1.1964 m, should be 1.3618 m: the depth was taken \
as the distance along the pixel's ray
    """
    rng = np.random.default_rng(31)
    cams = _cameras(32, 10)

    def case(cam, u, v, z):
        want = cam.pixel_to_camera(u, v, z)
        got = np.asarray(student_pixel_to_camera(u, v, z, cam.K), dtype=float)
        if got.shape != (3,):
            return f"returned shape {got.shape}, should be (3,)"
        err = float(np.linalg.norm(got - want))
        if err < 1e-9:
            return None
        where = f"(u, v) = ({u:.1f}, {v:.1f}) px, z = {z:.3f} m, camera {cam.width}x{cam.height}: off by {err:.3g} m"
        return f"{where}: {_what_the_point_misses(got, u, v, z, cam)}"

    cases = []
    for i in range(n):
        cam = cams[i % len(cams)]
        u, v = rng.uniform(-0.5, cam.width - 0.5), rng.uniform(-0.5, cam.height - 0.5)
        z = rng.uniform(0.05, 2.0)
        cases.append((f"case {i}", lambda c=cam, u=float(u), v=float(v), z=float(z): case(c, u, v, z)))
    return run_cases("check_pixel_to_camera", cases, "1e-09 m")


def _what_the_point_misses(got: np.ndarray, u: float, v: float, z: float, cam: PinholeCamera) -> str:
    """What a wrong deprojection ``got`` (m, optical frame) fails to achieve: its depth z, or its pixel (u, v)."""
    if not np.all(np.isfinite(got)):
        return "the point is not finite"
    if abs(got[2] - z) >= 1e-9:
        text = f"the point's depth (its z, along the optical axis) is {got[2]:.4f} m, should be {z:.4f} m"
        ray = np.linalg.norm(cam.pixel_to_camera(u, v, 1.0))
        if abs(got[2] * ray - z) < 1e-9:
            text += ": the depth was taken as the distance along the pixel's ray"
        return text
    u_got, v_got = cam.K[0, 0] * got[0] / got[2] + cam.K[0, 2], cam.K[1, 1] * got[1] / got[2] + cam.K[1, 2]
    text = f"the depth is right, but the point images at ({u_got:.2f}, {v_got:.2f}) px, not at the click"
    if abs(u_got - u) < 1e-6 and abs(v_got - (2 * cam.cy - v)) < 1e-6:
        text += ": y is flipped (the optical frame's y points down the image, as v does)"
    elif abs(u_got - v) < 1e-6 and abs(v_got - u) < 1e-6:
        text += ": u and v are swapped (u is the column, along x)"
    return text


_K_ENTRIES = {(0, 0): "fx", (1, 1): "fy", (0, 2): "cx", (1, 2): "cy"}

#: Principal-point conventions a student meets, for an image side of n pixels: where, its formula, whose it is.
PRINCIPAL_POINT_CONVENTIONS = (
    (lambda n: (n - 1) / 2, "(n-1)/2", "OpenCV's image centre, pixel centres at integers (this camera's)"),
    (lambda n: (n + 1) / 2, "(n+1)/2", "the default of Gazebo's ROS camera plugin (what its camera_info reports)"),
    (lambda n: n / 2, "n/2", "the image centre with pixel corners at integers (the seed's (640, 360) at 1280x720)"),
)


def _principal_point_convention(value: float, n: int) -> tuple[str, str] | None:
    """The convention of :data:`PRINCIPAL_POINT_CONVENTIONS` that puts the principal point at ``value`` (px)."""
    for where, formula, whose in PRINCIPAL_POINT_CONVENTIONS:
        if abs(value - where(n)) < 1e-9:
            return formula, whose
    return None


def _principal_point_report(got: np.ndarray, want: np.ndarray, w: int, h: int) -> str:
    """What is wrong with the principal point ``got[:2, 2]``, naming the convention it follows when it follows one."""
    (cx, cy), (wx, wy) = got[:2, 2], want[:2, 2]
    if abs(cx - w / 2) < 1e-9 and abs(cy - (h / 2 - 1)) < 1e-9:
        return (f"principal point ({cx:g}, {cy:g}) = (W/2, H/2 - 1), where PyBullet's TinyRenderer samples with a "
                f"symmetric frustum; RCMSim shifts its frustum half a pixel to put it at OpenCV's ((W-1)/2, (H-1)/2) "
                f"= ({wx:g}, {wy:g})")
    found = _principal_point_convention(cx, w), _principal_point_convention(cy, h)
    if found[0] is not None and found[0] == found[1]:
        formula, whose = found[0]
        off = f"{abs(cx - wx):.3g} px off per axis" if abs(abs(cx - wx) - abs(cy - wy)) < 1e-9 else \
            f"cx off by {abs(cx - wx):.3g} px, cy off by {abs(cy - wy):.3g} px"
        return (f"principal point ({cx:g}, {cy:g}) = ({formula.replace('n', 'W')}, {formula.replace('n', 'H')}), "
                f"{whose}; this camera's is OpenCV's ((W-1)/2, (H-1)/2) = ({wx:g}, {wy:g}): {off}")
    parts = []
    for name, value, right, n, convention in (("cx", cx, wx, "W", found[0]), ("cy", cy, wy, "H", found[1])):
        if abs(value - right) >= 1e-9:
            named = f" ({name} = {convention[0].replace('n', n)}, {convention[1]})" if convention else ""
            parts.append(f"{name} off by {abs(value - right):.3g} px{named}")
    return ", ".join(parts)


def check_intrinsics(student_intrinsics: Callable[[int, int, float], np.ndarray]) -> CheckResult:
    """Exercise 3.2: ``student_intrinsics(width, height, fov_x_deg)`` returns ``K`` (3x3, px) of the camera
    ``RCMSim`` renders: square pixels, horizontal field of view ``fov_x_deg`` (degrees), principal
    point at the image centre with pixel centres at integers (OpenCV's ``((W-1)/2, (H-1)/2)``).

    A principal point in another convention is named in the report (:data:`PRINCIPAL_POINT_CONVENTIONS`):
    Gazebo's ROS camera ``((W+1)/2, (H+1)/2)``, or ``(W/2, H/2)`` as the seed's (640, 360).

    >>> f = lambda W, fov: (W / 2) / np.tan(np.radians(fov) / 2)
    >>> K = lambda W, H, fov: np.array([[f(W, fov), 0, (W - 1) / 2], [0, f(W, fov), (H - 1) / 2], [0, 0, 1]])
    >>> check_intrinsics(K)
    PASS check_intrinsics: all 12 cases within 1e-09 px per entry
    >>> print(check_intrinsics(lambda W, H, fov: np.array([[277.0, 0, 640], [0, 277, 360], [0, 0, 1]])).failures[0])
    1280x720 px, fov_x 60.0 deg: fx off by 832 px, fy off by 832 px; principal point (640, 360) = (W/2, H/2), \
the image centre with pixel corners at integers (the seed's (640, 360) at 1280x720); this camera's is OpenCV's \
((W-1)/2, (H-1)/2) = (639.5, 359.5): 0.5 px off per axis
    """
    rng = np.random.default_rng(33)
    sizes = [(1280, 720, 60.0), (320, 240, 60.0), (640, 480, 45.0), (1920, 1080, 90.0), (800, 600, 70.0),
             (1024, 768, 50.0), (1280, 720, 100.0), (640, 360, 30.0)]
    sizes += [(int(w), int(h), float(rng.uniform(30, 120))) for w, h in rng.choice([(320, 240), (1280, 720)], 4)]

    def case(w, h, fov):
        want = PinholeCamera.from_spec(CameraSpec(width=w, height=h, fov_x_deg=fov)).K
        got = np.asarray(student_intrinsics(w, h, fov), dtype=float)
        if got.shape != (3, 3):
            return f"returned shape {got.shape}, should be (3, 3)"
        bad = np.abs(got - want) >= 1e-9
        if not bad.any():
            return None
        off = np.abs(got - want)
        entries = ", ".join(f"{_K_ENTRIES.get((int(i), int(j)), f'K[{i}, {j}]')} off by {off[i, j]:.3g} px"
                            for i, j in np.argwhere(bad) if j != 2 or i == 2)
        centre = _principal_point_report(got, want, w, h) if bad[:2, 2].any() else ""
        return "; ".join(part for part in (entries, centre) if part)

    cases = [(f"{w}x{h} px, fov_x {fov:.1f} deg", lambda w=w, h=h, f=fov: case(w, h, f)) for w, h, fov in sizes]
    return run_cases("check_intrinsics", cases, "1e-09 px per entry")


def check_linearize_depth(student_linearize: Callable[[float, float, float], float], n: int = 200) -> CheckResult:
    """Exercise 3.3: ``student_linearize(buffer, near, far)`` returns the metric depth z (m) of an OpenGL
    depth-buffer value in [0, 1], for clipping planes ``near`` and ``far`` (m).

    Cases: four pairs of planes (the renderer's 0.01 / 2 m among them), depths spread evenly
    in log scale between them, and the buffer's ends 0 and 1.

    >>> check_linearize_depth(lambda b, n, f: f * n / (f - (f - n) * b))
    PASS check_linearize_depth: all 200 cases within 1e-09 m
    >>> print(check_linearize_depth(lambda b, n, f: b).failures[0])  # the raw buffer read as metres
    case 0: buffer 0.0000000 (near 0.01 m, far 2 m): answered 0 m, should be 0.01 m
    """
    rng = np.random.default_rng(34)
    planes = [(0.01, 2.0), (0.1, 10.0), (0.05, 1.0), (0.02, 5.0)]

    def case(b, near, far):
        want = float(linearize_depth(b, near, far))
        got = float(np.asarray(student_linearize(b, near, far), dtype=float))
        if abs(got - want) < 1e-9:
            return None
        return f"buffer {b:.7f} (near {near:g} m, far {far:g} m): answered {got:.3g} m, should be {want:.3g} m"

    cases = []
    for i in range(n):
        near, far = planes[i % len(planes)]
        if i < 2 * len(planes):
            b = 0.0 if i < len(planes) else 1.0
        else:
            b = float(depth_to_buffer(np.exp(rng.uniform(np.log(near), np.log(far))), near, far))
        cases.append((f"case {i}", lambda b=b, n_=near, f=far: case(b, n_, f)))
    return run_cases("check_linearize_depth", cases, "1e-09 m")


# -- the package's answers, with the exercises' signatures


def _intrinsics_answer(width, height, fov_x_deg):
    return PinholeCamera.from_spec(CameraSpec(width=width, height=height, fov_x_deg=fov_x_deg)).K


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_pixel_to_camera": lambda u, v, z, K: z * np.linalg.solve(K, [u, v, 1.0]),
    "check_intrinsics": _intrinsics_answer,
    "check_linearize_depth": lambda buffer, near, far: float(linearize_depth(buffer, near, far)),
}

__all__ = ["check_intrinsics", "check_linearize_depth", "check_pixel_to_camera"]
