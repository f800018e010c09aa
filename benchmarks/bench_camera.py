"""Camera and simulator benchmarks: whole-frame deprojection, render(), and batch ik against
PyBullet's calculateInverseKinematics on the same URDF."""

import time

import numpy as np
import pybullet

from rcm_edu import PinholeCamera, RCMParams, RCMSim, ik, tip_position
from rcm_edu.camera import depth_to_points
from rcm_edu.frustum import projection_matrix, view_matrix
from rcm_edu.scene import cast_rays

from .harness import Row, accuracy_row, median_time, timing_row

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


def deprojection_rows(sim, frame):
    cam = frame.camera
    rng = np.random.default_rng(0)
    v, u = rng.integers(0, [cam.height, cam.width], size=(LOOP_PIXELS, 2)).T
    z = frame.depth[v, u]

    def loop():
        return [seed_matrices_point(u[i], v[i], z[i], cam.fx, cam.cx, cam.cy, frame.q, sim.params)
                for i in range(LOOP_PIXELS)]

    fast = median_time(lambda: depth_to_points(frame.depth, cam, frame.T_world_cam), repeat=7)
    per_pixel = median_time(loop, repeat=3)
    whole_loop = per_pixel * cam.width * cam.height / LOOP_PIXELS
    cloud = depth_to_points(frame.depth, cam, frame.T_world_cam)
    gap = np.linalg.norm(np.array(loop()) - cloud[v, u], axis=-1).max()
    return [
        Row("camera", f"whole-frame deprojection, {cam.width}x{cam.height} (depth_to_points)", "timing", fast * 1e3,
            "ms", baseline="per-pixel loop over the seed's matrices", ratio=fast / whole_loop,
            note=f"loop timed on {LOOP_PIXELS} pixels and scaled to the frame ({whole_loop:.1f} s); "
                 f"same points to {gap:.0e} m (PyBullet's camera pose against fk's)"),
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
                            "~30 mm at box edges (notebook 03)")]


def ik_rows(sim):
    rng = np.random.default_rng(1)
    n = 200
    limits = P.limits
    q_true = rng.uniform(limits[:, 0], limits[:, 1], size=(n, 3))
    targets = tip_position(q_true, P)
    home = np.array(P.home)
    nearby = np.clip(q_true + rng.normal(0, [0.05, 0.05, 0.01], size=(n, 3)), limits[:, 0], limits[:, 1])

    def pybullet_ik(i, start):
        sim.reset(start)
        return pybullet.calculateInverseKinematics(
            sim.robot_id, sim.tip_link, targets[i], currentPositions=list(start), maxNumIterations=1000,
            residualThreshold=1e-12, physicsClientId=sim.client,
        )

    def solve_all(starts):
        t0 = time.perf_counter()
        q = np.array([pybullet_ik(i, starts[i]) for i in range(n)])
        return q, (time.perf_counter() - t0) / n

    q_home, t_home = solve_all(np.broadcast_to(home, (n, 3)))
    q_near, t_near = solve_all(nearby)
    sim.reset(P.home)
    batch = median_time(lambda: ik(targets, P, q_ref=nearby), repeat=7)
    settings = "maxNumIterations=1000, residualThreshold=1e-12, currentPositions, no null space"
    return [
        Row("camera", f"ik, batch of {n} (per point)", "timing", batch / n * 1e6, "µs",
            baseline="pybullet calculateInverseKinematics, seeded near", ratio=(batch / n) / t_near,
            note=f"PyBullet {t_near * 1e6:.0f} µs per point seeded near, {t_home * 1e6:.0f} µs from home; {settings}"),
        accuracy_row("camera", "tip error of rcm_edu.ik", np.linalg.norm(tip_position(ik(targets, P), P) - targets,
                                                                      axis=-1),
                     unit_scale=1e9, unit="nm", note=f"{n} random reachable targets; ground truth: fk of sampled q"),
        accuracy_row("camera", "tip error of calculateInverseKinematics, seeded near the answer",
                     np.linalg.norm(tip_position(q_near, P) - targets, axis=-1), unit_scale=1e3, unit="mm",
                     note="seed: the true q + N(0, (0.05 rad, 0.05 rad, 0.01 m))"),
        accuracy_row("camera", "tip error of calculateInverseKinematics, seeded at home",
                     np.linalg.norm(tip_position(q_home, P) - targets, axis=-1), unit_scale=1e3, unit="mm",
                     note="targets across the workspace"),
    ]


def rows():
    with RCMSim() as sim:
        frame = sim.render()
        out = deprojection_rows(sim, frame) + caster_rows(sim, frame)
        out += ik_rows(sim)
    return out[:2] + render_rows() + out[2:]
