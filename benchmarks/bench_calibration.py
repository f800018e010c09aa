"""Calibration benchmarks: estimate_camera's accuracy over seeds against the number of views, and the
click-to-tip error with the realistic camera and depth, calibrated and not, beside today's ideal figure."""

import numpy as np

from rcm_edu import RCMSim
from rcm_edu import calibration as cal
from rcm_edu.camera import pixel_to_world
from rcm_edu.errors import NoSurfaceError
from rcm_edu.imperfect import mounting, robust_depth
from rcm_edu.kinematics import fk

from .harness import Row, accuracy_row

SEEDS = range(8)
VIEWS = (8, 20)
CLICKS = 300
#: The displayed width of the 1280-px image in the click app, CSS px (one CSS px = 1280/725 image px).
DISPLAYED_WIDTH_CSS = 725.0


def accuracy_rows(sim) -> tuple[list[Row], dict]:
    out, results = [], {}
    for n in VIEWS:
        runs = [cal.estimate_camera(sim, n_views=n, seed=s) for s in SEEDS]
        results[n] = runs
        errors = [r.error for r in runs if r.ok]
        note = (f"{len(errors)} of {len(runs)} seeds calibrated; imperfections on (CameraTruth.realistic); "
                "views by plan_views, 21x13-corner board of 7 mm")
        out += [
            accuracy_row("calibration", f"focal length error, {n} views", [e.focal_pct for e in errors], 1.0, "%",
                         note),
            accuracy_row("calibration", f"principal point error, {n} views", [e.principal_px for e in errors], 1.0,
                         "px"),
            accuracy_row("calibration", f"C_cam T translation error, {n} views",
                         [e.translation_mm for e in errors], 1.0, "mm"),
            accuracy_row("calibration", f"C_cam T rotation error, {n} views", [e.rotation_deg for e in errors], 1.0,
                         "deg"),
        ]
    return out, results


def _click_errors(sim, truth, camera, T_c_cam, depth_model, rng) -> list[float]:
    """Tip errors (m) of clicks on targets seen by the true camera, deprojected through a model."""
    scale = cal.css_pixel(DISPLAYED_WIDTH_CSS, sim.camera.width)
    errors = []
    for q in ([0.0, -1.05, 0.2], [0.15, -0.95, 0.22], [-0.15, -1.1, 0.18]):
        sim.reset(q)
        frame = cal.render_truth(sim, truth, rng)
        target = np.argwhere(np.isin(frame.seg, sim.target_ids))
        measured, valid = (frame.depth, np.ones(frame.depth.shape, bool)) if depth_model is None else \
            depth_model.measure(frame.depth, rng)
        for iv, iu in target[rng.choice(len(target), CLICKS // 3)]:
            intended = np.array([iu, iv]) + rng.uniform(-0.5, 0.5, 2)
            clicked = (np.floor(intended / scale) + 0.5) * scale  # the centre of the CSS pixel clicked
            try:
                z, _ = robust_depth(measured, valid, *clicked, window=5)
                p_true = frame.pixel_to_world(*intended)
            except NoSurfaceError:
                continue
            p = pixel_to_world(*clicked, z, camera, fk(q, sim.params) @ T_c_cam)
            errors.append(float(np.linalg.norm(p - p_true)))
    return errors


def click_rows(sim, calibrated) -> list[Row]:
    rng = np.random.default_rng(0)
    truth = calibrated.truth
    ideal = cal.CameraTruth.ideal(sim)
    nominal = cal.DistortedCamera.from_pinhole(sim.camera)
    cases = [
        ("ideal camera and depth (today's simulator)", ideal, nominal, mounting(sim.params), None),
        ("realistic camera and depth, calibrated (20 views)", truth, calibrated.camera, calibrated.T_c_cam,
         truth.depth),
        ("realistic camera and depth, nominal model (not calibrated)", truth, nominal, mounting(sim.params),
         truth.depth),
    ]
    saved = sim.q
    out = []
    for name, the_truth, camera, T_c_cam, depth_model in cases:
        errors = _click_errors(sim, the_truth, camera, T_c_cam, depth_model, rng)
        out.append(accuracy_row("calibration", f"click-to-world error: {name}", errors,
                                note=f"{len(errors)} clicks on targets, 1 CSS px = {1280 / DISPLAYED_WIDTH_CSS:.2f} "
                                     "image px, median depth of a 5x5 window"))
    sim.reset(saved)
    return out


def rows():
    with RCMSim() as sim:
        out, results = accuracy_rows(sim)
        out += click_rows(sim, results[20][0])
    return out
