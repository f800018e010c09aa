"""Checkers for ``notebooks/04_sim_click.ipynb``: the click: CSS pixels, click to world, the plan.

Each takes the student's function and returns a :class:`~rcm_edu.exercises.CheckResult` (see :mod:`rcm_edu.exercises`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..kinematics import tip_position
from ..params import CameraSpec, RCMParams
from .core import CheckResult, q_label, random_poses, run_cases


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
    from ..pipeline import css_to_pixel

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
    return run_cases("check_css_to_pixel", cases, "1e-09 px")


def check_click_to_world(student_click_to_world: Callable[..., np.ndarray], per_frame: int = 40) -> CheckResult:
    """Exercise 4.2: ``student_click_to_world(frame, u, v)`` returns the world point (m) under the
    (possibly fractional) pixel ``(u, v)`` of a :class:`rcm_edu.sim.Frame`: the ray through
    ``(u, v)``, the metric depth of the nearest pixel, the frame's intrinsics and camera pose.

    Frames from three poses of a 320x180 camera; pixels that see a surface. Using ``fk(q)``
    (the tip frame) instead of the camera pose misses by the camera's offsets ``a`` and ``b``.

    >>> check_click_to_world(lambda frame, u, v: frame.pixel_to_world(u, v))
    PASS check_click_to_world: all 120 cases within 1e-09 m
    """
    from ..sim import RCMSim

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
        return (f"pixel ({u:.2f}, {v:.2f}) at {q_label(frame.q)}: answered "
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
    return run_cases("check_click_to_world", cases, "1e-09 m")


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
    from ..kinematics import ik
    from ..pipeline import LEG_NAMES, approach_waypoints

    params = RCMParams()
    rng = np.random.default_rng(43)
    q_now = random_poses(n, params, seed=44)
    targets = tip_position(random_poses(n, params, seed=45), params)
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
    return run_cases("check_plan_click", cases, "1e-09 (rad, m)")


# -- the package's answers, with the exercises' signatures


def _plan_answer(p, q_now):
    from ..kinematics import ik
    from ..pipeline import approach_waypoints

    return approach_waypoints(q_now, ik(p, q_ref=q_now))


def _css_answer(*args):
    from ..pipeline import css_to_pixel

    return css_to_pixel(*args)


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_css_to_pixel": _css_answer,
    "check_click_to_world": lambda frame, u, v: frame.pixel_to_world(u, v),
    "check_plan_click": _plan_answer,
}

__all__ = ["check_click_to_world", "check_css_to_pixel", "check_plan_click"]
