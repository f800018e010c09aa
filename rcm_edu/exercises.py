"""Checkers for the notebooks' exercises: run a student's function against the package's answer.

Each ``check_*`` function takes the student's function, runs it on many cases (seeded, so the
report is the same every time) and returns a :class:`CheckResult` whose message lists the cases
that fail and by how much, naming the mistake when it recognises one (the other IK branch, a finite
difference, Gazebo's principal point, the first entry into the band, ...). A function that raises
(``NotImplementedError`` in the student version of a notebook) is reported, not re-raised, so the
rest of the notebook still runs.

:func:`adopt` lets the cells after an exercise use the student's function once it passes (the
package's answer, :data:`ANSWERS`, until then); :func:`package_functions_used` tells a graded test
whether an answer is the student's own or hands the work to rcm_edu (``grading/``, ``docs/instructor.md``).
"""

from __future__ import annotations

import contextlib
import dis
import types
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .camera import PinholeCamera, depth_to_buffer, linearize_depth
from .control import pd_gains, step_metrics
from .errors import InputTypeError
from .kinematics import fk, jacobian, tip_position
from .params import JOINT_NAMES, CameraSpec, RCMParams
from .validation import describe

_PACKAGE_DIR = Path(__file__).resolve().parent
#: How many failing cases a report lists before it summarises the rest.
SHOWN_FAILURES = 5


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one checker: ``ok`` when every case passed; ``failures`` describe the others.

    Like every ``*Result`` of the package, it has ``ok`` and a ``message`` saying why (CONTRIBUTING.md); a
    notebook cell shows the message.

    >>> result = CheckResult("check_fk", 3, ("q = (0, 0, 0.1): tip off by 0.2 m",), "1e-09 m")
    >>> result.ok
    False
    >>> print(result.message)
    FAIL check_fk: 1 of 3 cases fail (tolerance 1e-09 m)
      - q = (0, 0, 0.1): tip off by 0.2 m
    """

    name: str
    n_cases: int
    failures: tuple[str, ...]
    tolerance: str

    @property
    def ok(self) -> bool:
        return not self.failures

    def __repr__(self) -> str:
        return self.message

    @property
    def message(self) -> str:
        """``PASS ...`` with the number of cases, or ``FAIL ...`` listing the first failing cases."""
        if self.ok:
            return f"PASS {self.name}: all {self.n_cases} cases within {self.tolerance}"
        lines = [f"FAIL {self.name}: {len(self.failures)} of {self.n_cases} cases fail (tolerance {self.tolerance})"]
        lines += [f"  - {f}" for f in self.failures[:SHOWN_FAILURES]]
        if len(self.failures) > SHOWN_FAILURES:
            lines.append(f"  ... and {len(self.failures) - SHOWN_FAILURES} more")
        return "\n".join(lines)


def _run(name: str, cases: Iterable[tuple[str, Callable[[], str | None]]], tolerance: str) -> CheckResult:
    """Run each case; a case returns None when it passes or a description of how it fails."""
    failures, n = [], 0
    for label, case in cases:
        n += 1
        try:
            problem = case()
        except NotImplementedError:
            problem = "not implemented yet (the function raises NotImplementedError)"
        except Exception as exc:  # a student's bug is reported, not raised
            problem = f"raised {type(exc).__name__}: {exc}"
        if problem is not None:
            failures.append(f"{label}: {problem}")
    return CheckResult(name, n, tuple(failures), tolerance)


def _random_poses(n: int, params: RCMParams, seed: int) -> np.ndarray:
    lim = params.limits
    return np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], size=(n, 3))


def _q_label(q) -> str:
    return f"q = ({q[0]:+.3f} rad, {q[1]:+.3f} rad, {q[2]:.3f} m)"


def _p_label(p) -> str:
    return f"p = ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m"


# -- notebook 01 -------------------------------------------------------------------------


def check_is_rotation(student_is_rotation: Callable[[np.ndarray], bool]) -> CheckResult:
    """Exercise 1.1: ``student_is_rotation(R)`` says whether a 3x3 matrix is a rotation.

    Cases: rotations from the FK, the seed's printed ``A_B T`` block, a reflection
    (``det = -1``), a scaled rotation and a shear.

    >>> check_is_rotation(lambda R: bool(np.allclose(R.T @ R, np.eye(3))))
    FAIL check_is_rotation: 1 of 6 cases fail (tolerance exact answer)
      - a reflection (det R = -1): answered True, should be False
    """
    R_ok = fk([0.4, -0.9, 0.2])[:3, :3]
    c2, s2, s1 = np.cos(-0.8), np.sin(-0.8), np.sin(0.3)
    seed = np.array([[c2, -s2, 0], [0, 0, 2], [-s1, -c2, 0]])
    cases = [
        ("a rotation from fk", R_ok, True),
        ("the identity", np.eye(3), True),
        ("the seed's printed A_B T block", seed, False),
        ("a reflection (det R = -1)", R_ok @ np.diag([1, 1, -1]), False),
        ("a rotation scaled by 1.01", 1.01 * R_ok, False),
        ("a shear", np.array([[1, 0.1, 0], [0, 1, 0], [0, 0, 1.0]]), False),
    ]

    def case(R, want):
        got = bool(student_is_rotation(R.copy()))
        return None if got == want else f"answered {got}, should be {want}"

    return _run("check_is_rotation", [(label, lambda R=R, w=w: case(R, w)) for label, R, w in cases], "exact answer")


def check_fk(student_fk: Callable[[np.ndarray, float], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 1.2: ``student_fk(q, l1)`` returns ``W_C T`` (4x4) for one pose.

    >>> check_fk(lambda q, l1: fk(q, RCMParams(l1=l1)))
    PASS check_fk: all 200 cases within 1e-09 per entry
    """
    params = RCMParams()

    def case(q):
        err = np.abs(np.asarray(student_fk(q.copy(), params.l1), dtype=float) - fk(q, params)).max()
        return None if err < 1e-9 else f"{_q_label(q)}: largest entry error {err:.3g}"

    poses = _random_poses(n, params, seed=11)
    return _run("check_fk", [(f"case {i}", lambda q=q: case(q)) for i, q in enumerate(poses)], "1e-09 per entry")


def check_axis_distance(student_distance: Callable[[np.ndarray, np.ndarray], float], n: int = 200) -> CheckResult:
    """Exercise 1.3: ``student_distance(T, c)``: distance (m) from point ``c`` to the line through
    frame ``T``'s origin along its z axis.

    Cases on FK poses: the remote centre itself (distance 0) and points placed by construction at a
    known distance from the line, ``c = o + s z + r (cos phi x + sin phi y)`` with frame T's axes
    ``x, y, z``: ``s`` anywhere along the line (behind and past the tip), ``r`` from 0 to 50 mm and
    ``phi`` all round it. So the component along one axis, or the distance to the tip, fails.

    >>> check_axis_distance(lambda T, c: float(np.linalg.norm(np.cross(c - T[:3, 3], T[:3, 2]))))
    PASS check_axis_distance: all 200 cases within 1e-09 m
    >>> along_x = check_axis_distance(lambda T, c: abs(float((c - T[:3, 3]) @ T[:3, 0])))
    >>> print(along_x.failures[0].split(": ", 2)[2])
    answered 4.5 mm, should be 4.8 mm: that is the offset along frame C's x alone; \
the distance to a line counts every direction perpendicular to it
    """
    params = RCMParams()
    rng = np.random.default_rng(13)
    poses = _random_poses(n, params, seed=12)

    def case(q, along, off, phi):
        T = fk(q, params)
        x, y, z, o = T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3]
        c = o + along * z + off * (np.cos(phi) * x + np.sin(phi) * y)
        got = float(student_distance(T.copy(), c.copy()))
        if abs(got - off) < 1e-9:
            return None
        text = f"answered {1e3 * got:.1f} mm, should be {1e3 * off:.1f} mm"
        for wrong, what in ((abs(off * np.cos(phi)), "the offset along frame C's x alone"),
                            (abs(off * np.sin(phi)), "the offset along frame C's y alone"),
                            (np.hypot(along, off), "the distance to the frame's origin (the tip), not to the line"),
                            (abs(along), "the distance along the line, not from it")):
            if abs(got - wrong) < 1e-9:
                text += f": that is {what}"
                if "alone" in what:
                    text += "; the distance to a line counts every direction perpendicular to it"
                break
        return text

    cases = []
    for i, q in enumerate(poses):
        if i % 4 == 0:  # the remote centre: d behind the tip, on the line
            along, off, label = -q[2], 0.0, "the remote centre"
        else:
            along = float(rng.uniform(-0.5, 0.2))
            off = 0.0 if i % 4 == 1 else float(rng.uniform(0.001, 0.05))
            label = f"a point {1e3 * off:.1f} mm off the line, {1e3 * along:+.1f} mm along it"
        phi = float(rng.uniform(0.0, 2 * np.pi))
        cases.append((f"case {i}: {_q_label(q)}, {label}", lambda q=q, s=along, r=off, a=phi: case(q, s, r, a)))
    return _run("check_axis_distance", cases, "1e-09 m")


# -- notebook 02 -------------------------------------------------------------------------


def _branch_note(q: np.ndarray) -> str:
    """Why a joint vector that puts the tip right is still not this robot's answer (its limits, its branch)."""
    if q[2] < 0:
        return ("d < 0: the branch (theta1 + 180 deg, theta2 -> -theta2, d -> -d) reaches the same point with the "
                "needle reversed through the remote centre; insertion is a distance, d > 0")
    if np.cos(q[1]) < 0:
        return ("cos theta2 < 0: the other branch (theta1 + 180 deg, theta2 -> 180 deg - theta2) tips the needle "
                "past the vertical, which motor B's limits exclude")
    if not -np.pi <= q[0] <= np.pi:
        return "theta1 is a whole turn off: the same pose as theta1 wrapped into [-180, 180] deg, outside the limits"
    return "outside the joint limits"


def check_ik(student_ik: Callable[[np.ndarray, float], np.ndarray], n: int = 400) -> CheckResult:
    """Exercise 2.1: ``student_ik(p, l1)`` returns ``q`` that puts the tip at ``p`` (one target), within
    the joint limits of :class:`~rcm_edu.params.RCMParams`.

    Targets cover every quadrant of the workspace; a case fails when the tip of the answer
    misses ``p`` by more than 1e-9 m, or when it hits ``p`` from outside the limits: the other
    branch (``cos theta2 < 0``, e.g. theta2 = 237 deg), a negative insertion ``d``, theta1 a turn off.
    The seed's ``atan(y/x)`` fails about half of them.

    >>> from rcm_edu import ik
    >>> check_ik(lambda p, l1: ik(p))
    PASS check_ik: all 400 cases within 1e-09 m
    >>> seed_ik = lambda p, l1: np.array([np.arctan(p[1] / p[0]), *ik(p)[1:]])
    >>> print(check_ik(seed_ik).failures[0])
    case 0: p = (+0.049, -0.245, +0.079) m: the tip lands 0.500 m away
    >>> other_branch = lambda p, l1: ik(p) + [np.pi, 0, 0] - [0, 2 * ik(p)[1] - np.pi, 0]
    >>> print(check_ik(other_branch).failures[0].split(": ", 2)[2])
    the tip is right, but theta2 = 221.5 deg is outside [-90.0, -10.0] deg: cos theta2 < 0: the other branch \
(theta1 + 180 deg, theta2 -> 180 deg - theta2) tips the needle past the vertical, which motor B's limits exclude
    """
    params = RCMParams()
    targets = tip_position(_random_poses(n, params, seed=21), params)
    lim = params.limits

    def case(p):
        q = np.asarray(student_ik(p.copy(), params.l1), dtype=float)
        if q.shape != (3,):
            return f"{_p_label(p)}: answered shape {q.shape}, should be (3,)"
        miss = float(np.linalg.norm(tip_position(q, params) - p))
        if not miss < 1e-9:
            return f"{_p_label(p)}: the tip lands {miss:.3f} m away"
        outside = (q < lim[:, 0] - 1e-9) | (q > lim[:, 1] + 1e-9)
        if not outside.any():
            return None
        # Name the joint that shows the branch: d < 0 first, then cos theta2 < 0, then whatever is outside.
        j = 2 if q[2] < 0 else 1 if np.cos(q[1]) < 0 else int(np.argmax(outside))
        scale, unit = (1e3, "mm") if j == 2 else (180 / np.pi, "deg")
        value = (f"{JOINT_NAMES[j]} = {scale * q[j]:.1f} {unit} is outside [{scale * lim[j, 0]:.1f}, "
                 f"{scale * lim[j, 1]:.1f}] {unit}")
        return f"{_p_label(p)}: the tip is right, but {value}: {_branch_note(q)}"

    return _run("check_ik", [(f"case {i}", lambda p=p: case(p)) for i, p in enumerate(targets)], "1e-09 m")


#: A hand-derived Jacobian of this robot agrees with the package's to rounding (about 1e-16 per entry); central finite
#: differences at best to about 5e-13 (rounding against truncation, whatever the step): the tolerance lies between.
JACOBIAN_TOLERANCE = 1e-13


def check_jacobian(student_jacobian: Callable[[np.ndarray], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 2.2: ``student_jacobian(q)`` returns the 3x3 tip Jacobian ``d tip / d q``, derived by hand.

    The tolerance, 1e-13 per entry, is what a hand-derived formula meets (rounding only, about
    1e-16) and what central finite differences cannot (at best about 5e-13, whatever the step): the
    exercise asks for the derivative, and a failure within 1e-5 says it looks like a difference quotient.

    >>> check_jacobian(lambda q: jacobian(q))
    PASS check_jacobian: all 200 cases within 1e-13 per entry
    >>> h = 1e-3
    >>> central = lambda q: np.column_stack([(tip_position(q + e) - tip_position(q - e)) / (2 * h)
    ...                                      for e in h * np.eye(3)])
    >>> print(check_jacobian(central).failures[0].split(": ", 2)[2])
    column d/d theta2 off by 1.02e-08: agrees only as far as a finite difference does; the exercise asks for the \
derivative itself, by hand (exact up to rounding)
    """
    params = RCMParams()

    def case(q):
        got = np.asarray(student_jacobian(q.copy()), dtype=float)
        if got.shape != (3, 3):
            return f"{_q_label(q)}: answered shape {got.shape}, should be (3, 3)"
        want = jacobian(q, params)
        err = np.abs(got - want)
        if err.max() < JACOBIAN_TOLERANCE:
            return None
        column = int(np.argmax(err.max(axis=0)))
        text = f"{_q_label(q)}: column d/d {JOINT_NAMES[column]} off by {err.max():.3g}"
        if np.abs(got.T - want).max() < JACOBIAN_TOLERANCE:
            text += ": the transpose (rows are the tip's x, y, z; columns the joints)"
        elif err.max() < 1e-5:
            text += (": agrees only as far as a finite difference does; the exercise asks for the derivative "
                     "itself, by hand (exact up to rounding)")
        return text

    poses = _random_poses(n, params, seed=22)
    return _run("check_jacobian", [(f"case {i}", lambda q=q: case(q)) for i, q in enumerate(poses)],
                "1e-13 per entry")


# -- notebook 03 -------------------------------------------------------------------------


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
    principal points), sub-pixel clicks anywhere on the image, depths from 0.05 to 2 m.

    >>> check_pixel_to_camera(lambda u, v, z, K: z * np.linalg.solve(K, [u, v, 1.0]))
    PASS check_pixel_to_camera: all 200 cases within 1e-09 m
    >>> ray_length = lambda u, v, z, K: z * (r := np.linalg.solve(K, [u, v, 1.0])) / np.linalg.norm(r)
    >>> check_pixel_to_camera(ray_length).ok  # depth taken as the distance along the ray
    False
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
        return f"(u, v) = ({u:.1f}, {v:.1f}) px, z = {z:.3f} m, camera {cam.width}x{cam.height}: off by {err:.3g} m"

    cases = []
    for i in range(n):
        cam = cams[i % len(cams)]
        u, v = rng.uniform(-0.5, cam.width - 0.5), rng.uniform(-0.5, cam.height - 0.5)
        z = rng.uniform(0.05, 2.0)
        cases.append((f"case {i}", lambda c=cam, u=float(u), v=float(v), z=float(z): case(c, u, v, z)))
    return _run("check_pixel_to_camera", cases, "1e-09 m")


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
    return _run("check_intrinsics", cases, "1e-09 px per entry")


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
    return _run("check_linearize_depth", cases, "1e-09 m")


# -- notebook 04 -------------------------------------------------------------------------


def check_css_to_pixel(student_css_to_pixel: Callable[..., np.ndarray], n: int = 300) -> CheckResult:
    """Exercise 4.1: ``student_css_to_pixel(x_css, y_css, displayed_width, displayed_height, width, height)``
    returns the image pixel ``(u, v)`` (OpenCV convention) under a click at CSS offset ``(x_css, y_css)``
    from the top-left corner of an image of ``width`` x ``height`` pixels shown at the displayed size.

    Cases: random clicks on images shown larger, smaller and at their own size, and stretched
    differently along the two axes. Forgetting the half pixel fails every case by 0.5 px.

    >>> from rcm_edu.pipeline import css_to_pixel
    >>> check_css_to_pixel(css_to_pixel)
    PASS check_css_to_pixel: all 300 cases within 1e-09 px
    >>> print(check_css_to_pixel(lambda x, y, w, h, W, H: np.array([x * W / w, y * H / h])).failures[0])
    case 0: click (1192.69, 539.95) CSS px on 1280x720 shown at 1250.0x703.1: answered (1221.31, 552.91), \
should be (1220.81, 552.41)
    """
    from .pipeline import css_to_pixel

    rng = np.random.default_rng(41)
    images = [(1280, 720), (640, 360), (320, 240)]
    scales = [(1250 / 1280, 1250 / 1280), (1.0, 1.0), (0.5, 0.5), (2.0, 2.0), (0.8, 0.6)]

    def case(x, y, w, h, W, H):
        want = css_to_pixel(x, y, w, h, W, H)
        got = np.asarray(student_css_to_pixel(x, y, w, h, W, H), dtype=float).reshape(-1)
        if got.shape == (2,) and np.abs(got - want).max() < 1e-9:
            return None
        shown = ", ".join(f"{g:.2f}" for g in got)
        return (f"click ({x:.2f}, {y:.2f}) CSS px on {W}x{H} shown at {w:.1f}x{h:.1f}: answered ({shown}), "
                f"should be ({want[0]:.2f}, {want[1]:.2f})")

    cases = []
    for i in range(n):
        W, H = images[i % len(images)]
        sx, sy = scales[i % len(scales)]
        w, h = W * sx, H * sy
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        cases.append((f"case {i}", lambda x=x, y=y, w=w, h=h, W=W, H=H: case(x, y, w, h, W, H)))
    return _run("check_css_to_pixel", cases, "1e-09 px")


def check_click_to_world(student_click_to_world: Callable[..., np.ndarray], per_frame: int = 40) -> CheckResult:
    """Exercise 4.2: ``student_click_to_world(frame, u, v)`` returns the world point (m) under the
    (possibly fractional) pixel ``(u, v)`` of a :class:`rcm_edu.sim.Frame`: the ray through
    ``(u, v)``, the metric depth of the nearest pixel, the frame's intrinsics and camera pose.

    Frames from three poses of a 320x180 camera; pixels that see a surface. Using ``fk(q)``
    (the tip frame) instead of the camera pose misses by the camera's offsets ``a`` and ``b``.

    >>> check_click_to_world(lambda frame, u, v: frame.pixel_to_world(u, v))
    PASS check_click_to_world: all 120 cases within 1e-09 m
    """
    from .params import CameraSpec
    from .sim import RCMSim

    rng = np.random.default_rng(42)
    params = RCMParams()
    frames = []
    with RCMSim(params, camera=CameraSpec(320, 180), seed=0) as sim:
        for q in (params.home, (0.35, -1.2, 0.16), (-0.4, -0.9, 0.25)):
            sim.reset(q)
            frames.append(sim.render())

    def case(frame, u, v):
        want = frame.pixel_to_world(u, v)
        got = np.asarray(student_click_to_world(frame, u, v), dtype=float).reshape(-1)
        if got.shape == (3,) and np.linalg.norm(got - want) < 1e-9:
            return None
        return (f"pixel ({u:.2f}, {v:.2f}) at {_q_label(frame.q)}: answered "
                f"({', '.join(f'{g:+.4f}' for g in got)}) m, {1e3 * np.linalg.norm(got - want):.2f} mm off"
                if got.shape == (3,) else f"pixel ({u:.2f}, {v:.2f}): answered shape {got.shape}, should be (3,)")

    cases = []
    for k, frame in enumerate(frames):
        v, u = np.nonzero(frame.surface)
        pick = rng.choice(u.size, per_frame, replace=False)
        du, dv = rng.uniform(-0.4, 0.4, (2, per_frame)) * (np.arange(per_frame) % 2)  # half of them fractional
        for i, j in enumerate(pick):
            cases.append((f"frame {k}, case {i}",
                          lambda f=frame, uu=u[j] + du[i], vv=v[j] + dv[i]: case(f, float(uu), float(vv))))
    return _run("check_click_to_world", cases, "1e-09 m")


def check_plan_click(student_plan: Callable[[np.ndarray, np.ndarray], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 4.3: ``student_plan(p, q_now)`` returns the joint waypoints (3, 3) that take the
    needle from ``q_now`` to the tip target ``p`` (m): retract to ``d = min(d_now, 0.08 m)``,
    re-aim, insert; the target joints from ``ik`` with the current pose as reference.

    Cases: random poses and targets, and targets straight below the remote centre, where theta1
    is free: without ``q_ref = q_now`` the needle would turn about its axis for nothing.

    >>> from rcm_edu import ik
    >>> from rcm_edu.pipeline import approach_waypoints
    >>> check_plan_click(lambda p, q: approach_waypoints(q, ik(p, q_ref=q)))
    PASS check_plan_click: all 200 cases within 1e-09 (rad, m)
    >>> print(check_plan_click(lambda p, q: approach_waypoints(q, ik(p))).failures[0])
    case 0 (straight below the remote centre): waypoint 2 (re-aim) is (+0.000, -1.571, 0.080), \
should be (-2.371, -1.571, 0.080)
    """
    from .kinematics import ik
    from .pipeline import LEG_NAMES, approach_waypoints

    params = RCMParams()
    rng = np.random.default_rng(43)
    q_now = _random_poses(n, params, seed=44)
    targets = tip_position(_random_poses(n, params, seed=45), params)
    below = np.arange(n) % 5 == 0
    targets[below] = params.remote_centre - np.c_[np.zeros((below.sum(), 2)), rng.uniform(0.1, 0.4, below.sum())]

    def case(p, q):
        want = approach_waypoints(q, ik(p, params, q_ref=q), params)
        got = np.asarray(student_plan(p.copy(), q.copy()), dtype=float)
        if got.shape != (3, 3):
            return f"answered shape {got.shape}, should be (3, 3)"
        bad = np.abs(got - want).max(axis=1) > 1e-9
        if not bad.any():
            return None
        k = int(np.argmax(bad))
        return (f"waypoint {k + 1} ({LEG_NAMES[k]}) is ({got[k, 0]:+.3f}, {got[k, 1]:+.3f}, {got[k, 2]:.3f}), "
                f"should be ({want[k, 0]:+.3f}, {want[k, 1]:+.3f}, {want[k, 2]:.3f})")

    cases = [(f"case {i}" + (" (straight below the remote centre)" if below[i] else ""),
              lambda p=p, q=q: case(p, q)) for i, (p, q) in enumerate(zip(targets, q_now, strict=True))]
    return _run("check_plan_click", cases, "1e-09 (rad, m)")


# -- notebook 05 -------------------------------------------------------------------------


def _second_order_step(t: np.ndarray, wn: float, zeta: float) -> np.ndarray:
    """The unit step response of ``e'' + 2 zeta wn e' + wn^2 e = wn^2``, ``0 < zeta <= 1``, from rest."""
    if zeta == 1:
        return 1 - (1 + wn * t) * np.exp(-wn * t)
    wd = wn * np.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))


def _step_cases(n: int, seed: int) -> list[tuple[str, np.ndarray, np.ndarray, float, float, float, float]]:
    """Seeded logged steps ``(label, t, y, target, band, wn, zeta)``, sampled every 1 ms from t = 0.

    Most are closed-form second-order steps (``zeta`` from 0.15 to 1) from ``y0`` to the
    target, logged until well after they settle. Every tenth case never settles within the log:
    odd ones stop 10 % short of the target (a steady-state error), even ones end too early.
    """
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        wn = float(rng.uniform(5.0, 40.0))
        zeta = 1.0 if i % 7 == 3 else float(rng.uniform(0.15, 0.95))
        y0 = float(rng.uniform(-1.0, 1.0))
        step = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.5))
        band = 0.05 if i % 5 == 4 else 0.02
        envelope = 6.0 / wn if zeta == 1 else np.log(1 / (band * np.sqrt(1 - zeta**2))) / (zeta * wn)
        duration = 1.5 * envelope + 0.1
        reach = 1.0
        if i % 10 == 9:
            if (i // 10) % 2 == 0:
                duration = 0.2 * envelope
            else:
                reach = 0.9
        t = np.arange(0.0, duration, 1e-3)
        y = y0 + reach * step * _second_order_step(t, wn, zeta)
        label = f"wn = {wn:.3g} rad/s, zeta = {zeta:.3g}, {y0:+.3f} -> {y0 + step:+.3f}, band {100 * band:.0f} %"
        out.append((label, t, y, y0 + step, band, wn, zeta))
    return out


def _settling_readings(t: np.ndarray, y: np.ndarray, target: float, band: float) -> list[tuple[float, str]]:
    """Settling times (s) that common misreadings of the definition give for one log, each with what it reads."""
    step = abs(target - y[0])
    inside = np.abs(y - target) <= band * step

    def last_entry(inside):
        if not inside[-1]:
            return np.inf
        outside = np.nonzero(~inside)[0]
        return float(t[outside[-1] + 1] - t[0]) if outside.size else 0.0

    readings = [(float(t[np.argmax(inside)] - t[0]) if inside.any() else np.inf,
                 "the first entry into the band; the settling time is the last one, after which the response "
                 "stays inside")]
    if target != 0:
        readings.append((last_entry(np.abs(y - target) <= band * abs(target)),
                         "the band taken as a share of the target value; it is a share of the step, "
                         "band * |target - y[0]|"))
    readings.append((last_entry(np.abs(y - target) <= band),
                     "the band taken in the signal's units; it is a share of the step, band * |target - y[0]|"))
    return readings


def check_settling_time(student_settling_time: Callable[[np.ndarray, np.ndarray, float, float], float],
                        n: int = 40) -> CheckResult:
    """Exercise 5.1: ``student_settling_time(t, y, target, band)`` returns the settling time (s, from
    ``t[0]``) of a logged step from ``y[0]`` to ``target``: the time after which ``|y - target|``
    stays within ``band * |target - y[0]|`` (its last entry into the band); ``inf`` if the log ends
    outside the band.

    Cases: closed-form second-order steps (:func:`_step_cases`), logged every 1 ms; an
    answer passes within one sample (1 ms) of :func:`rcm_edu.control.step_metrics`'s. A failure
    gives both times in ms and names the misreading it matches (the first entry into the band, a
    band not scaled by the step, an answer in ms, a finite time for a log that never settles).

    >>> from rcm_edu.control import settling_time
    >>> check_settling_time(lambda t, y, target, band: settling_time(t, y - target, band * abs(target - y[0])))
    PASS check_settling_time: all 40 cases within 1 ms (one sample)
    >>> first_entry = lambda t, y, target, band: t[np.argmax(np.abs(y - target) <= band * abs(target - y[0]))]
    >>> print(check_settling_time(first_entry).failures[0].split(": ", 1)[1])
    answered 56.0 ms, should be 221.4 ms (165.4 ms early): that is the first entry into the band; the settling \
time is the last one, after which the response stays inside
    """
    def case(t, y, target, band):
        want = step_metrics(t, y, target, band=band).settling_time
        got = float(np.asarray(student_settling_time(t.copy(), y.copy(), target, band), dtype=float))
        if want == np.inf:
            if got == np.inf:
                return None
            short = abs(target - y[-1]) / abs(target - y[0])
            return (f"answered {1e3 * got:.1f} ms, should be inf: the log ends {100 * short:.1f} % of the step from "
                    f"the target, outside the {100 * band:.0f} % band, so the response has not settled (a steady-state "
                    f"error, or a log too short)")
        if abs(got - want) <= 1e-3:
            return None
        if got == np.inf:
            return (f"answered inf, should be {1e3 * want:.1f} ms: the response enters the band for the last time "
                    f"there and stays inside to the end of the log")
        if want > 0 and abs(got - 1e3 * want) <= 1.0:
            return f"answered {got:.4g}, should be {want:.4g} s: that is the time in ms; answer in seconds"
        early = f"{abs(got - want) * 1e3:.1f} ms {'early' if got < want else 'late'}"
        text = f"answered {1e3 * got:.1f} ms, should be {1e3 * want:.1f} ms ({early})"
        for reading, what in _settling_readings(t, y, target, band):
            if abs(got - reading) <= 1e-3 and abs(reading - want) > 3e-3:  # a misreading this log tells apart
                return f"{text}: that is {what}"
        return f"{text}; one 1-ms sample is allowed"

    cases = [(label, lambda t=t, y=y, g=g, b=b: case(t, y, g, b)) for label, t, y, g, b, *_ in _step_cases(n, seed=51)]
    return _run("check_settling_time", cases, "1 ms (one sample)")


def check_pd_gains(student_pd_gains: Callable[[float, float, float], tuple[float, float]], n: int = 100) -> CheckResult:
    """Exercise 5.2: ``student_pd_gains(m, wn, zeta)`` returns ``(Kp, Kd)`` for a joint of effective inertia
    ``m`` (kg m^2 or kg) so that ``m e'' + Kd e' + Kp e = 0`` has natural frequency ``wn`` (rad/s)
    and damping ratio ``zeta``.

    Cases: inertias from 1e-4 to 1 (the links of this robot are near the low end), ``wn``
    from 5 to 100 rad/s, ``zeta`` from 0.5 to 1.5. A failure says what your gains do instead.

    >>> check_pd_gains(lambda m, wn, zeta: (m * wn**2, 2 * zeta * wn * m))
    PASS check_pd_gains: all 100 cases within relative 1e-09
    >>> kd_without_mass = check_pd_gains(lambda m, wn, zeta: (m * wn**2, 2 * zeta * wn))
    >>> print(kd_without_mass.failures[0].split("): ")[-1])
    your loop has wn = 59.6 rad/s, zeta = 35.1
    """
    rng = np.random.default_rng(52)

    def case(m, wn, zeta):
        kp_want, kd_want = (float(g) for g in pd_gains(m, wn, zeta))
        kp, kd = (float(g) for g in student_pd_gains(m, wn, zeta))
        if abs(kp - kp_want) <= 1e-9 * kp_want and abs(kd - kd_want) <= 1e-9 * kd_want:
            return None
        text = f"Kp = {kp:.3g}, Kd = {kd:.3g} (should be {kp_want:.3g}, {kd_want:.3g})"
        if kp > 0:
            text += f": your loop has wn = {np.sqrt(kp / m):.3g} rad/s, zeta = {kd / (2 * np.sqrt(kp * m)):.3g}"
        return text

    cases = []
    for i in range(n):
        m, wn, zeta = 10 ** rng.uniform(-4, 0), rng.uniform(5, 100), rng.uniform(0.5, 1.5)
        label = f"case {i}: m = {m:.3g}, wn = {wn:.3g} rad/s, zeta = {zeta:.3g}"
        cases.append((label, lambda m=float(m), w=float(wn), z=float(zeta): case(m, w, z)))
    return _run("check_pd_gains", cases, "relative 1e-09")


# -- notebook 06 -------------------------------------------------------------------------


def _vector(x, size: int, what: str) -> np.ndarray:
    got = np.asarray(x, dtype=float)
    if got.shape != (size,):
        raise ValueError(f"{what} has shape {got.shape}, should be ({size},)")
    return got


def check_encode_joints(student_encode: Callable[[np.ndarray], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 6.1: ``student_encode(q)`` turns one pose ``(theta1, theta2, d)`` (rad, rad, m) into the
    network's targets ``(sin theta1, cos theta1, theta2, d)``.

    Cases: poses over the joint limits, a band around the seam theta1 = +-pi, and the seam
    itself (theta1 = +pi and -pi are one pose and must get one encoding).

    >>> check_encode_joints(lambda q: np.array([np.sin(q[0]), np.cos(q[0]), q[1], q[2]]))
    PASS check_encode_joints: all 201 cases within 1e-12 per entry
    >>> print(check_encode_joints(lambda q: np.array([q[0], 0.0, q[1], q[2]])).failures[0])  # theta1 itself
    theta1 = +pi and -pi (one pose): the two encodings differ by 6.28
    """
    from .learn import encode_joints

    params = RCMParams()
    poses = _random_poses(n, params, seed=61)
    poses[: n // 4, 0] = np.pi - np.random.default_rng(62).uniform(-0.05, 0.05, n // 4)  # near the seam
    poses[: n // 4, 0] = (poses[: n // 4, 0] + np.pi) % (2 * np.pi) - np.pi

    def seam():
        q = np.array([np.pi, -1.0, 0.2])
        a, b = (_vector(student_encode(x), 4, "the encoding") for x in (q, q * [-1, 1, 1]))
        gap = float(np.abs(a - b).max())
        return None if gap < 1e-12 else f"the two encodings differ by {gap:.3g}"

    def case(q):
        got = _vector(student_encode(q.copy()), 4, "the encoding")
        err = float(np.abs(got - encode_joints(q)).max())
        return None if err < 1e-12 else f"{_q_label(q)}: largest entry error {err:.3g}"

    cases = [("theta1 = +pi and -pi (one pose)", seam)]
    cases += [(f"case {i}", lambda q=q: case(q)) for i, q in enumerate(poses)]
    return _run("check_encode_joints", cases, "1e-12 per entry")


def check_decode_joints(student_decode: Callable[[np.ndarray], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 6.2: ``student_decode(y)`` turns one network output ``(s, c, theta2, d)`` back into
    ``(theta1, theta2, d)`` (rad, rad, m), theta1 in [-pi, pi].

    Cases: encodings of poses in every quadrant of theta1 with ``(s, c)`` scaled by 0.5 to 1.5,
    as a network's output is never exactly on the unit circle.

    >>> check_decode_joints(lambda y: np.array([np.arctan2(y[0], y[1]), y[2], y[3]]))
    PASS check_decode_joints: all 200 cases within 1e-12 rad or m
    >>> check_decode_joints(lambda y: np.array([np.arcsin(y[0]), y[2], y[3]])).ok
    False
    """
    from .learn import decode_joints, encode_joints

    params = RCMParams()
    rng = np.random.default_rng(63)
    outputs = encode_joints(_random_poses(n, params, seed=64))
    outputs[:, :2] *= rng.uniform(0.5, 1.5, size=(n, 1))

    def case(y):
        got = _vector(student_decode(y.copy()), 3, "the decoded pose")
        want = decode_joints(y)
        err = np.abs(got - want)
        if err.max() < 1e-12:
            return None
        j = int(np.argmax(err))
        unit = "m" if j == 2 else "rad"
        return (f"y = ({y[0]:+.3f}, {y[1]:+.3f}, {y[2]:+.3f}, {y[3]:.3f}): {('theta1', 'theta2', 'd')[j]} "
                f"answered {got[j]:+.3f} {unit}, should be {want[j]:+.3f} {unit}")

    return _run("check_decode_joints", [(f"case {i}", lambda y=y: case(y)) for i, y in enumerate(outputs)],
                "1e-12 rad or m")


def check_task_error(student_task_error: Callable[[np.ndarray, np.ndarray, float], float], n: int = 200) -> CheckResult:
    """Exercise 6.3: ``student_task_error(q_pred, p, l1)`` returns the distance (m) from the tip at the
    predicted pose ``q_pred`` (rad, rad, m) to the target ``p`` (m, world frame).

    Cases: predictions off the true pose by errors like a network's (a degree, a few mm);
    every fourth one also turned a whole turn in theta1, which moves the tip not at all.

    >>> from rcm_edu.kinematics import tip_position
    >>> check_task_error(lambda q, p, l1: np.linalg.norm(tip_position(q, RCMParams(l1=l1)) - p))
    PASS check_task_error: all 200 cases within 1e-09 m
    >>> from rcm_edu import ik
    >>> check_task_error(lambda q, p, l1: np.linalg.norm(q - ik(p))).ok  # a joint-space error
    False
    """
    from .learn import task_errors

    params = RCMParams()
    rng = np.random.default_rng(65)
    q_true = _random_poses(n, params, seed=66)
    targets = tip_position(q_true, params)
    q_pred = q_true + rng.normal(0.0, [0.02, 0.02, 0.003], size=(n, 3))
    q_pred[::4, 0] += 2 * np.pi * rng.choice([-1.0, 1.0], size=len(q_pred[::4]))

    def case(q, p):
        want = float(task_errors(q, p, params))
        got = float(np.asarray(student_task_error(q.copy(), p.copy(), params.l1), dtype=float))
        if abs(got - want) < 1e-9:
            return None
        return f"{_q_label(q)}, {_p_label(p)}: answered {got:.3g} m, should be {want:.3g} m"

    cases = [(f"case {i}", lambda q=q, p=p: case(q, p)) for i, (q, p) in enumerate(zip(q_pred, targets, strict=True))]
    return _run("check_task_error", cases, "1e-09 m")


# -- notebook 04b -------------------------------------------------------------------------


def check_damped_rate(student_rate: Callable[[np.ndarray, np.ndarray, float], np.ndarray], n: int = 200) -> CheckResult:
    """Exercise 4b.1: ``student_rate(J, v, lam)`` returns the damped least-squares joint rates for tip velocity ``v``.

    The oracle is the SVD form ``sum_i s_i / (s_i^2 + lam^2) (u_i . v) v_i`` (not the package's
    solve), on poses from well conditioned to the vertical needle, with ``lam`` of 0 (off the
    singular pose only), 0.005 and 0.02 m/rad.

    >>> check_damped_rate(lambda J, v, lam: J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(3), v))
    PASS check_damped_rate: all 200 cases within 1e-09 relative
    >>> check_damped_rate(lambda J, v, lam: np.linalg.pinv(J) @ v).ok   # no damping
    False
    """
    params = RCMParams()
    rng = np.random.default_rng(41)
    poses = _random_poses(n, params, seed=42)
    poses[: n // 4, 1] = params.theta2_limits[0] + rng.uniform(0.0, 1e-3, n // 4)  # at or near the vertical
    poses[0, 1] = params.theta2_limits[0]  # exactly singular

    def case(q, v, lam):
        J = jacobian(q, params)
        U, S, Vt = np.linalg.svd(J)
        want = Vt.T @ (S / (S**2 + lam**2) * (U.T @ v))
        got = np.asarray(student_rate(J.copy(), v.copy(), lam), dtype=float)
        err = float(np.linalg.norm(got - want)) / max(float(np.linalg.norm(want)), 1e-12)
        return None if err < 1e-9 else f"{_q_label(q)}, lam = {lam:g} m/rad: relative error {err:.3g}"

    cases = []
    for i, q in enumerate(poses):
        v = rng.normal(size=3) * 0.02
        lam = (0.005, 0.02)[i % 2] if i < n // 4 else (0.0, 0.005, 0.02)[i % 3]
        cases.append((f"case {i}", lambda q=q, v=v, lam=lam: case(q, v, lam)))
    return _run("check_damped_rate", cases, "1e-09 relative")


def check_camera_velocity(student_velocity: Callable[[np.ndarray, np.ndarray, float], np.ndarray],
                          n: int = 120) -> CheckResult:
    """Exercise 4b.2: ``student_velocity(u, T_world_cam, speed)``: the world tip velocity (m/s) for the
    stick command ``u = (right, down, in)``, ``|u| <= 1`` after scaling.

    Judged through the camera: a point on the optical axis, moved a small step along the answer and
    projected by the pinhole model (``rcm_edu.camera.world_to_pixel``) in the camera at rest, must
    move its pixel the way the stick points (right: +u, down: +v) within 0.1 degrees, and its depth
    by the ``in`` share of the step; the speed must be ``speed * min(|u|, 1)``.

    >>> check_camera_velocity(lambda u, T, speed: speed * T[:3, :3] @ (u / max(1.0, np.linalg.norm(u))))
    PASS check_camera_velocity: all 120 cases within 0.1 deg and 1e-9 m/s
    >>> print(check_camera_velocity(lambda u, T, speed: speed * np.asarray(u, float)).failures[0])  # world axes
    case 0: stick (+0.21, -0.64, +0.00): the depth changes by -2.06e-06 m, should by 0
    """
    from .camera import PinholeCamera, world_to_camera, world_to_pixel
    from .kinematics import camera_pose
    from .params import CameraSpec

    params = RCMParams()
    camera = PinholeCamera.from_spec(CameraSpec())
    rng = np.random.default_rng(43)
    poses = _random_poses(n, params, seed=44)
    speed, dt = 0.02, 1e-3

    def case(q, u):
        T = camera_pose(q, params)
        p = T[:3, 3] + 0.2 * T[:3, 2]  # 0.2 m ahead on the optical axis: the image centre
        v = np.asarray(student_velocity(u.copy(), T.copy(), speed), dtype=float)
        want_speed = speed * min(float(np.linalg.norm(u)), 1.0)
        if abs(float(np.linalg.norm(v)) - want_speed) > 1e-9:
            return f"stick {_u_label(u)}: speed {1e3 * np.linalg.norm(v):.3f} mm/s, should be {1e3 * want_speed:.3f}"
        depth_change = float(world_to_camera(p + v * dt, T)[2] - world_to_camera(p, T)[2])
        want_depth = dt * want_speed * u[2] / max(float(np.linalg.norm(u)), 1e-12)
        if abs(depth_change - want_depth) > 1e-12:
            return f"stick {_u_label(u)}: the depth changes by {depth_change:.3g} m, should by {want_depth:.3g}"
        if u[0] == u[1] == 0:
            return None
        du, dv = world_to_pixel(p + v * dt, camera, T) - world_to_pixel(p, camera, T)
        got, want = np.degrees(np.arctan2(dv, du)), np.degrees(np.arctan2(u[1], u[0]))
        off = abs((got - want + 180) % 360 - 180)
        if off < 0.1:
            return None
        return f"stick {_u_label(u)}: the image moves at {got:.1f} deg, the stick at {want:.1f} deg"

    cases = []
    for i, q in enumerate(poses):
        kind = i % 4
        if kind == 0:
            u = np.append(rng.uniform(-1, 1, 2) * 0.7, 0.0)  # in the image plane
        elif kind == 1:
            u = np.array([0.0, 0.0, rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 1.0)])  # insertion only
        elif kind == 2:
            u = rng.uniform(-1, 1, 3) * 0.5
        else:
            u = np.append(np.sign(rng.uniform(-1, 1, 2)), 0.0)  # full diagonal: |u| = 1.41, scaled to 1
        cases.append((f"case {i}", lambda q=q, u=u: case(q, u)))
    return _run("check_camera_velocity", cases, "0.1 deg and 1e-9 m/s")


def check_dead_zone(student_dead_zone: Callable[[float, float, float], tuple[float, float]]) -> CheckResult:
    """Exercise 4b.3: ``student_dead_zone(x, y, dead_zone)``: a stick's ``(x, y)`` with a radial dead zone.

    Inside the circle ``r <= dead_zone``: (0, 0). Outside: the same direction, the length growing
    from 0 at the circle to 1 at full deflection, linearly in ``r`` (so no jump at the edge).

    >>> def radial(x, y, dz):
    ...     r = np.hypot(x, y)
    ...     return (0.0, 0.0) if r <= dz else tuple(np.array([x, y]) * (min(r, 1) - dz) / (1 - dz) / r)
    >>> check_dead_zone(radial)
    PASS check_dead_zone: all 10 cases within 1e-09
    >>> print(check_dead_zone(lambda x, y, dz: (x if abs(x) > dz else 0.0, y if abs(y) > dz else 0.0)).failures[0])
    a diagonal outside the circle (0.12, 0.12): answered (0.000, 0.000), should be (0.016, 0.016)
    """
    dz = 0.15
    c = np.cos(np.radians(30)), np.sin(np.radians(30))
    cases = [  # label, (x, y), wanted output
        ("at rest", (0.0, 0.0), (0.0, 0.0)),
        ("a diagonal inside the circle (0.10, 0.10)", (0.10, 0.10), (0.0, 0.0)),
        ("on the circle's edge", (0.15, 0.0), (0.0, 0.0)),
        ("a diagonal outside the circle (0.12, 0.12)", (0.12, 0.12), None),
        ("full deflection right", (1.0, 0.0), (1.0, 0.0)),
        ("full deflection up", (0.0, -1.0), (0.0, -1.0)),
        ("half way at 30 deg", (0.5 * c[0], 0.5 * c[1]), None),
        ("just past the edge", (0.0, 0.16), None),
        ("full deflection at 30 deg", (c[0], c[1]), (c[0], c[1])),
        ("a corner of the square (1, 1), past full deflection", (1.0, 1.0), (2**-0.5, 2**-0.5)),
    ]

    def oracle(x, y):
        r = float(np.hypot(x, y))
        length = 0.0 if r <= dz else (min(r, 1.0) - dz) / (1.0 - dz)
        return (0.0, 0.0) if r == 0 else (x / r * length, y / r * length)

    def case(xy, wanted):
        want = np.array(oracle(*xy) if wanted is None else wanted)
        got = np.asarray(student_dead_zone(*xy, dz), dtype=float)
        if got.shape == (2,) and np.abs(got - want).max() < 1e-9:
            return None
        shown = got.round(3) if got.shape == (2,) else got
        return f"answered ({', '.join(f'{g:.3f}' for g in np.ravel(shown))}), should be ({want[0]:.3f}, {want[1]:.3f})"

    return _run("check_dead_zone", [(label, lambda xy=xy, w=w: case(xy, w)) for label, xy, w in cases], "1e-09")


def _u_label(u) -> str:
    return f"({u[0]:+.2f}, {u[1]:+.2f}, {u[2]:+.2f})"


# -- the package's answers, and adopting a student's function ------------------------------


def _intrinsics_answer(width, height, fov_x_deg):
    return PinholeCamera.from_spec(CameraSpec(width=width, height=height, fov_x_deg=fov_x_deg)).K


def _plan_answer(p, q_now):
    from .kinematics import ik
    from .pipeline import approach_waypoints

    return approach_waypoints(q_now, ik(p, q_ref=q_now))


def _settling_answer(t, y, target, band):
    from .control import settling_time

    return settling_time(t, np.asarray(y) - target, band * abs(target - y[0]))


def _learn(name: str) -> Callable:
    def answer(*args):
        from . import learn

        return getattr(learn, name)(*args)

    return answer


def _jog(name: str) -> Callable:
    def answer(*args):
        from . import jog

        return getattr(jog, name)(*args)

    return answer


def _ik_answer(p, l1):
    from .kinematics import ik

    return ik(p, RCMParams(l1=l1))


def _css_answer(*args):
    from .pipeline import css_to_pixel

    return css_to_pixel(*args)


#: For each checker, the package's answer with the exercise's signature (what :func:`adopt` falls back to).
ANSWERS: dict[str, Callable] = {
    "check_is_rotation": lambda R: bool(np.allclose(np.asarray(R).T @ R, np.eye(3), atol=1e-9)
                                        and abs(np.linalg.det(R) - 1) < 1e-9),
    "check_fk": lambda q, l1: fk(q, RCMParams(l1=l1)),
    "check_axis_distance": lambda T, c: float(np.linalg.norm(np.cross(np.asarray(c) - T[:3, 3], T[:3, 2]))),
    "check_ik": _ik_answer,
    "check_jacobian": lambda q: jacobian(q),
    "check_pixel_to_camera": lambda u, v, z, K: z * np.linalg.solve(K, [u, v, 1.0]),
    "check_intrinsics": _intrinsics_answer,
    "check_linearize_depth": lambda buffer, near, far: float(linearize_depth(buffer, near, far)),
    "check_css_to_pixel": _css_answer,
    "check_click_to_world": lambda frame, u, v: frame.pixel_to_world(u, v),
    "check_plan_click": _plan_answer,
    "check_settling_time": _settling_answer,
    "check_pd_gains": lambda m, wn, zeta: tuple(float(g) for g in pd_gains(m, wn, zeta)),
    "check_encode_joints": _learn("encode_joints"),
    "check_decode_joints": _learn("decode_joints"),
    "check_task_error": lambda q, p, l1: float(_learn("task_errors")(q, p, RCMParams(l1=l1))),
    "check_damped_rate": lambda J, v, lam: _jog("damped_rate")(J, v, np.inf, lam),
    "check_camera_velocity": _jog("camera_velocity"),
    "check_dead_zone": _jog("radial_dead_zone"),
}


def adopt(student_fn: Callable, checker: Callable[[Callable], CheckResult]) -> Callable:
    """The student's function if it passes ``checker``, else the package's answer to the same exercise.

    For the cells below an exercise: ``ik = exercises.adopt(my_ik, exercises.check_ik)`` lets a
    working answer drive what follows, and a missing or wrong one (the student version's
    ``raise NotImplementedError``) be replaced, so the notebook still runs to the end. It prints
    one line saying which it uses and why. The function returned has the exercise's signature
    (``my_ik(p, l1)``, not :func:`rcm_edu.ik`'s); wrap it where a package call wants another.

    >>> from rcm_edu import ik
    >>> def my_ik(p, l1):
    ...     raise NotImplementedError
    >>> adopted = adopt(my_ik, check_ik)
    Using rcm_edu's answer to check_ik: your my_ik does not pass yet (400 of 400 cases fail). \
Fix it, run its checker, then this cell again.
    >>> bool(np.allclose(adopted([-0.1, 0.0, 0.1], 0.3), ik([-0.1, 0.0, 0.1])))
    True
    >>> adopt(ANSWERS["check_ik"], check_ik) is ANSWERS["check_ik"]
    Using your _ik_answer: it passes check_ik (all 400 cases within 1e-09 m).
    True
    """
    name = getattr(checker, "__name__", "")
    if name not in ANSWERS or globals().get(name) is not checker:
        raise InputTypeError(f"adopt: checker must be one of rcm_edu.exercises' check_* functions, "
                             f"got {describe(checker)}")
    if not callable(student_fn):
        raise InputTypeError(f"adopt: student_fn must be a function, got {describe(student_fn)}")
    result = checker(student_fn)
    mine = getattr(student_fn, "__name__", "function")
    if result.ok:
        print(f"Using your {mine}: it passes {name} (all {result.n_cases} cases within {result.tolerance}).")
        return student_fn
    print(f"Using rcm_edu's answer to {name}: your {mine} does not pass yet ({len(result.failures)} of "
          f"{result.n_cases} cases fail). Fix it, run its checker, then this cell again.")
    return ANSWERS[name]


def _from_package(obj) -> bool:
    """Whether ``obj`` is one of rcm_edu's modules, functions or classes (the parameters' dataclasses apart)."""
    if isinstance(obj, types.ModuleType):
        return obj.__name__.split(".")[0] == "rcm_edu"
    if isinstance(obj, type):
        return obj.__module__.split(".")[0] == "rcm_edu" and obj not in (RCMParams, CameraSpec)
    code = getattr(obj, "__code__", None) if isinstance(obj, types.FunctionType) else None
    return code is not None and Path(code.co_filename).resolve().is_relative_to(_PACKAGE_DIR)


def package_functions_used(student_fn: Callable) -> tuple[str, ...]:
    """The names by which ``student_fn`` reaches rcm_edu's functions, classes or modules: its globals, closure and
    defaults, and what it imports (the parameters, ``RCMParams`` and ``CameraSpec``, are data any answer may use).

    A checker passes ``lambda p, l1: rcm_edu.ik(p)``: fine for practice, not for a grade. A graded test cell
    asserts that this is empty, so the answer is the student's own (the functions it defines inside are searched too).
    It reads what the function refers to, not what it runs: a determined student can hide a call (``getattr``,
    ``eval``), which a reader of the answer sees.

    >>> from rcm_edu import ik
    >>> package_functions_used(lambda p, l1: ik(p)), package_functions_used(lambda p, l1: np.hypot(p[0], p[1]))
    (('ik',), ())
    """
    if not callable(student_fn):
        raise InputTypeError(f"package_functions_used: student_fn must be a function, got {describe(student_fn)}")
    fn = getattr(student_fn, "__func__", student_fn)
    if _from_package(fn):
        return (getattr(fn, "__name__", repr(fn)),)
    code = getattr(fn, "__code__", None)
    if code is None:
        return ()
    found = set()
    globs = getattr(fn, "__globals__", {})

    def visit(code):
        for name in code.co_names:
            if name in globs and _from_package(globs[name]):
                found.add(name)
        found.update(i.argval for i in dis.get_instructions(code)  # an import inside the function
                     if i.opname == "IMPORT_NAME" and str(i.argval).split(".")[0] == "rcm_edu")
        for const in code.co_consts:
            if isinstance(const, types.CodeType):
                visit(const)

    visit(code)
    for name, cell in zip(code.co_freevars, fn.__closure__ or (), strict=False):
        with contextlib.suppress(ValueError):  # a cell not yet filled holds nothing
            if _from_package(cell.cell_contents):
                found.add(name)
    found.update(getattr(d, "__name__", repr(d)) for d in (fn.__defaults__ or ()) if _from_package(d))
    return tuple(sorted(found))


__all__ = [
    "ANSWERS",
    "CheckResult",
    "adopt",
    "check_axis_distance",
    "check_camera_velocity",
    "check_click_to_world",
    "check_css_to_pixel",
    "check_damped_rate",
    "check_dead_zone",
    "check_decode_joints",
    "check_encode_joints",
    "check_fk",
    "check_ik",
    "check_intrinsics",
    "check_is_rotation",
    "check_jacobian",
    "check_linearize_depth",
    "check_pd_gains",
    "check_pixel_to_camera",
    "check_plan_click",
    "check_settling_time",
    "check_task_error",
    "package_functions_used",
]
