"""Camera and simulator benchmarks: whole-frame deprojection, render(), the exact scene caster, and ik against
PyBullet's calculateInverseKinematics on the same URDF, one point per call on both sides."""

import numpy as np
import pybullet

from rcm_edu import PinholeCamera, RCMParams, RCMSim, ik, tip_position
from rcm_edu.camera import depth_to_points
from rcm_edu.frustum import projection_matrix, view_matrix
from rcm_edu.scene import cast_rays

from .harness import accuracy_row, median_time, timing_row

P = RCMParams()
LOOP_PIXELS = 2000


def seed_matrices_point(u, v, z, f, u0, v0, q, params):
    """One pixel the seed's way: invert its intrinsic matrix and multiply its (fixed) transforms."""
    K = np.array([[f, 0.0, u0], [0.0, f, v0], [0.0, 0.0, 1.0]])
    p_cam = np.linalg.inv(K) @ np.array([u, v, 1.0]) * z
    t1, t2, d = q
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    W_A = np.array([[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    A_B = np.array([[c2, -s2, 0, 0], [0, 0, 1, 0], [-s2, -c2, 0, params.l1], [0, 0, 0, 1]])
    B_C = np.array([[0, 0, -1, -d], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    C_cam = np.array([[1, 0, 0, 0], [0, 1, 0, -params.b], [0, 0, 1, -params.a], [0, 0, 0, 1]])
    return (W_A @ A_B @ B_C @ C_cam @ np.append(p_cam, 1.0))[:3]


def seed_matrices_frame(depth, f, u0, v0, T_world_cam):
    """Every pixel the seed's way, vectorised: ``inv(K)`` once, then one matrix product for the whole frame."""
    h, w = depth.shape
    K_inv = np.linalg.inv(np.array([[f, 0.0, u0], [0.0, f, v0], [0.0, 0.0, 1.0]]))
    v, u = np.mgrid[0:h, 0:w]
    p_cam = (np.stack([u, v, np.ones_like(u)], axis=-1) @ K_inv.T) * depth[..., None]
    return p_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]


def deprojection_rows(sim, frame):
    cam = frame.camera
    rng = np.random.default_rng(0)
    v, u = rng.integers(0, [cam.height, cam.width], size=(LOOP_PIXELS, 2)).T
    z = frame.depth[v, u]

    def loop():
        return [seed_matrices_point(u[i], v[i], z[i], cam.fx, cam.cx, cam.cy, frame.q, sim.params)
                for i in range(LOOP_PIXELS)]

    def vectorised():
        return seed_matrices_frame(frame.depth, cam.fx, cam.cx, cam.cy, frame.T_world_cam)

    cloud = depth_to_points(frame.depth, cam, frame.T_world_cam)
    surface = frame.surface
    assert np.allclose(vectorised()[surface], cloud[surface], rtol=0, atol=1e-9), "the baseline computes the same"
    per_pixel = median_time(loop, repeat=3)
    whole_loop = per_pixel * cam.width * cam.height / LOOP_PIXELS
    gap = np.linalg.norm(np.array(loop()) - cloud[v, u], axis=-1).max()
    return [
        timing_row("camera", f"whole-frame deprojection, {cam.width}x{cam.height} (depth_to_points)",
                   lambda: depth_to_points(frame.depth, cam, frame.T_world_cam),
                   "the seed's K and pose, vectorised numpy (inv(K) once, one product)", vectorised,
                   unit_scale=1e3, unit="ms", repeat=7,
                   note=f"depth_to_points also checks the depth and marks what has no surface; a per-pixel Python loop "
                        f"over the seed's matrices takes {whole_loop:.1f} s (timed on {LOOP_PIXELS} pixels, scaled; "
                        f"same points to {gap:.0e} m, PyBullet's camera pose against fk's)"),
    ]


def render_rows():
    out = []
    for width, height in ((1280, 720), (640, 360)):
        cam = PinholeCamera.from_fov(width, height, PinholeCamera.from_spec().fov_y_deg)
        with RCMSim(camera=cam) as sim:
            view, proj = view_matrix(sim.camera_pose()), projection_matrix(cam)

            def bare(sim=sim, view=view, proj=proj, w=width, h=height):
                return pybullet.getCameraImage(w, h, view, proj, renderer=pybullet.ER_TINY_RENDERER,
                                               physicsClientId=sim.client)

            out.append(timing_row("camera", f"render() at {width}x{height}", sim.render,
                                  "bare getCameraImage, same matrices", bare, unit_scale=1e3, unit="ms",
                                  repeat=5, note="TinyRenderer; rcm_edu adds the pose, depth linearisation, copies"))
    return out


def caster_rows(sim, frame):
    """The exact scene caster on every 4th pixel's ray of a frame, against PyBullet's rayTestBatch on the same rays."""
    cam = frame.camera
    v, u = np.mgrid[0:cam.height:4, 0:cam.width:4].reshape(2, -1).astype(float)
    origin = frame.T_world_cam[:3, 3]
    rays = cam.pixel_to_camera(u, v, cam.far) @ frame.T_world_cam[:3, :3].T
    batch = 16_000  # rayTestBatch's largest batch

    def exact():
        return cast_rays(sim.scene, origin, rays)

    def ray_test():
        return [pybullet.rayTestBatch([origin.tolist()] * len(rays[i:i + batch]), (origin + rays[i:i + batch]).tolist(),
                                      collisionFilterMask=1, physicsClientId=sim.client)
                for i in range(0, len(rays), batch)]

    return [timing_row("camera", f"exact scene caster, {len(rays)} rays (cast_rays)", exact,
                       "pybullet rayTestBatch, same rays", ray_test, unit_scale=1e3, unit="ms", repeat=5,
                       note="boxes by slabs, the sphere by its quadratic, vectorised numpy; rayTest is off by up to "
                            "~30 mm at box edges (notebook 03x)")]


def ik_rows(sim):
    """rcm_edu.ik and PyBullet's numeric IK, one point per call, both seeded near the answer; PyBullet at its
    defaults and at its best settings. PyBullet has no batch IK, so there is no batch row against it."""
    rng = np.random.default_rng(1)
    n = 200
    limits = P.limits
    q_true = rng.uniform(limits[:, 0], limits[:, 1], size=(n, 3))
    targets = tip_position(q_true, P)
    nearby = np.clip(q_true + rng.normal(0, [0.05, 0.05, 0.01], size=(n, 3)), limits[:, 0], limits[:, 1])
    points, seeds = targets.tolist(), nearby.tolist()
    home = [list(P.home)] * n
    best = {"maxNumIterations": 1000, "residualThreshold": 1e-12}

    def pybullet_all(starts, **settings):
        return [pybullet.calculateInverseKinematics(sim.robot_id, sim.tip_link, points[i], currentPositions=starts[i],
                                                    physicsClientId=sim.client, **settings) for i in range(n)]

    def ours():
        return [ik(points[i], P, q_ref=seeds[i]) for i in range(n)]

    sim.reset(P.home)
    per_point = {"unit_scale": 1e6 / n, "unit": "µs", "repeat": 7}
    solved = {"ours": ours(), "defaults": pybullet_all(seeds), "best": pybullet_all(seeds, **best),
              "best, home": pybullet_all(home, **best)}
    errors = {name: np.linalg.norm(tip_position(np.array(q), P) - targets, axis=-1) for name, q in solved.items()}
    best_text = "maxNumIterations=1000, residualThreshold=1e-12"
    return [
        timing_row("camera", "ik, one point per call, q_ref near the answer", ours,
                   "pybullet calculateInverseKinematics at its defaults, one point per call, seeded near",
                   lambda: pybullet_all(seeds), note="its defaults: 20 iterations, residual 1e-4", **per_point),
        timing_row("camera", "ik, one point per call, q_ref near the answer (against PyBullet's best)", ours,
                   "pybullet calculateInverseKinematics at its best settings, one point per call, seeded near",
                   lambda: pybullet_all(seeds, **best), note=best_text, **per_point),
        accuracy_row("camera", "tip error of rcm_edu.ik", errors["ours"], unit_scale=1e9, unit="nm",
                     note=f"{n} random reachable targets; ground truth: fk of the sampled q"),
        accuracy_row("camera", "tip error of calculateInverseKinematics at its defaults, seeded near",
                     errors["defaults"], unit_scale=1e3, unit="mm",
                     note="seed: the true q + N(0, (0.05 rad, 0.05 rad, 0.01 m))"),
        accuracy_row("camera", "tip error of calculateInverseKinematics at its best settings, seeded near",
                     errors["best"], unit_scale=1e3, unit="mm", note=best_text),
        accuracy_row("camera", "tip error of calculateInverseKinematics at its best settings, seeded at home",
                     errors["best, home"], unit_scale=1e3, unit="mm", note="targets across the workspace"),
    ]


def rows():
    with RCMSim() as sim:
        frame = sim.render()
        out = deprojection_rows(sim, frame) + caster_rows(sim, frame)
        out += ik_rows(sim)
    return out[:2] + render_rows() + out[2:]
