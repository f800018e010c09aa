"""The PyBullet world against independent oracles: the chain composed by hand, the exact
ray-box intersection with the scene's geometry (slab method), and isolation between clients."""

import re

import numpy as np
import pybullet
import pytest
from oracles import exact_points, signed_distance, well_conditioned

from rcm_edu import (
    CameraSpec,
    InputError,
    JointLimitError,
    NoSurfaceError,
    PinholeCamera,
    RCMParams,
    RCMSim,
    camera_pose,
    control,
    fk,
)
from rcm_edu.errors import SimClosedError
from rcm_edu.frustum import projection_matrix
from rcm_edu.motion import run_to_end
from rcm_edu.scene import Box

P = RCMParams()
SMALL = PinholeCamera.from_spec(CameraSpec(320, 180))


# --- oracles ---------------------------------------------------------------------------------


def rot(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    T = np.eye(4)
    T[i, i], T[i, j], T[j, i], T[j, j] = c, -s, s, c
    return T


def trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def chain_by_hand(q, params):
    """Link frames of the seed's chain (typo fixed), from elementary transforms."""
    t1, t2, d = q
    W_A = rot("z", t1)
    W_B = W_A @ trans(0, 0, params.l1) @ rot("x", -np.pi / 2) @ rot("z", t2)
    W_C = W_B @ rot("y", -np.pi / 2) @ trans(0, 0, d)
    W_cam = W_C @ trans(0, -params.b, -params.a)
    return {"yaw_link": W_A, "pitch_link": W_B, "needle": W_C, "tip": W_C, "camera": W_cam}


# --- fixtures (renders are shared: a 1280x720 render takes 0.1 to 0.5 s) ---------------------


@pytest.fixture(scope="module")
def sim():
    with RCMSim(seed=0) as s:
        yield s


@pytest.fixture(scope="module")
def frames(sim):
    """Default-camera frames at home and at a second pose, turned and tilted."""
    out = {}
    for name, q in {"home": P.home, "turned": (0.35, -1.2, 0.16)}.items():
        sim.reset(q)
        out[name] = sim.render()
    sim.reset(P.home)
    return out


@pytest.fixture(scope="module")
def small_sim():
    with RCMSim(camera=SMALL, seed=0) as s:
        yield s


# --- the robot -------------------------------------------------------------------------------


def test_pybullet_link_frames_equal_fk_and_the_camera_pose(sim):
    rng = np.random.default_rng(0)
    qs = rng.uniform(P.limits[:, 0], P.limits[:, 1], size=(100, 3))
    qs[:4] = [P.limits[:, 0], P.limits[:, 1], [np.pi, -np.pi / 2, 0.45], [-np.pi, -0.2, 0.05]]
    for q in qs:
        sim.reset(q)
        np.testing.assert_allclose(sim.q, q, atol=1e-12)
        hand = chain_by_hand(q, P)
        for name, T in hand.items():
            np.testing.assert_allclose(sim.link_pose(sim.link_indices[name]), T, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(sim.link_pose(sim.tip_link), fk(q, P), atol=1e-6)
        np.testing.assert_allclose(sim.camera_pose(), camera_pose(q, P), atol=1e-6)
        np.testing.assert_allclose(sim.tip_position(), fk(q, P)[:3, 3], atol=1e-6)
    sim.reset(P.home)


def test_urdf_follows_other_params():
    params = RCMParams(l1=0.25, a=0.06, b=0.0, d_limits=(0.03, 0.30))
    q = np.array([-2.0, -0.4, 0.28])
    with RCMSim(params, camera=SMALL) as s:
        s.reset(q)
        np.testing.assert_allclose(s.camera_pose(), chain_by_hand(q, params)["camera"], atol=1e-6)
        info = pybullet.getJointInfo(s.robot_id, s.joint_indices[2], physicsClientId=s.client)
        assert (info[8], info[9]) == pytest.approx(params.d_limits)
        with pytest.raises(JointLimitError, match="d = 0.3500 m is outside"):
            s.reset([0.0, -0.5, 0.35])


def test_reset_rejects_bad_poses(sim):
    with pytest.raises(JointLimitError, match="theta2"):
        sim.reset([0.0, 0.5, 0.2])
    with pytest.raises(InputError, match=r"shape \(3,\)"):
        sim.reset([P.home, P.home])
    with pytest.raises(InputError, match="finite"):
        sim.reset([np.nan, -1.0, 0.2])
    np.testing.assert_allclose(sim.q, P.home, atol=1e-12)


def test_scene_bodies_are_static_and_where_the_scene_says(sim):
    assert len(sim.target_ids) == len(sim.scene.targets)
    for _ in range(50):
        pybullet.stepSimulation(physicsClientId=sim.client)
    for body, shape in zip((sim.table_id, *sim.target_ids), (sim.scene.table, *sim.scene.targets), strict=True):
        position, orientation = pybullet.getBasePositionAndOrientation(body, physicsClientId=sim.client)
        np.testing.assert_allclose(position, shape.center, atol=1e-12)
        yaw = pybullet.getEulerFromQuaternion(orientation)[2]
        assert yaw == pytest.approx(shape.yaw if isinstance(shape, Box) else 0.0, abs=1e-6)
        assert pybullet.getDynamicsInfo(body, -1, physicsClientId=sim.client)[0] == 0.0
    sim.reset(P.home)


def test_several_sims_do_not_interfere():
    q1, q2 = np.array([0.5, -1.0, 0.2]), np.array([-1.5, -0.6, 0.35])
    with RCMSim(camera=SMALL, seed=1) as a:
        client_a = a.client
        a.reset(q1)
        before = a.render()
        with RCMSim(camera=SMALL, seed=2) as b:
            assert a.client != b.client
            b.reset(q2)
            np.testing.assert_allclose(a.q, q1, atol=1e-12)
            np.testing.assert_allclose(b.q, q2, atol=1e-12)
            np.testing.assert_allclose(a.tip_position(), fk(q1)[:3, 3], atol=1e-6)
            np.testing.assert_allclose(b.tip_position(), fk(q2)[:3, 3], atol=1e-6)
            for sim_, seed_scene in ((a, a.scene), (b, b.scene)):
                position, _ = pybullet.getBasePositionAndOrientation(sim_.target_ids[0], physicsClientId=sim_.client)
                np.testing.assert_allclose(position, seed_scene.targets[0].center)
            assert a.scene != b.scene
            np.testing.assert_array_equal(a.render().depth, before.depth)
        assert b.closed
        np.testing.assert_array_equal(a.render().seg, before.seg)
    assert a.closed
    assert not pybullet.getConnectionInfo(physicsClientId=client_a)["isConnected"]


def test_a_closed_sim_raises_instead_of_driving_the_world_that_reuses_its_client_id():
    a = RCMSim(camera=SMALL, seed=1)
    a.reset([0.5, -1.0, 0.2])
    old = a.client
    a.close()
    with RCMSim(camera=SMALL, seed=2) as b:
        assert b.client == old  # PyBullet hands the freed id out again
        b.reset([-1.5, -0.6, 0.35])
        calls = {
            "q": lambda: a.q, "qd": lambda: a.qd, "client": lambda: a.client, "tip_position": a.tip_position,
            "camera_pose": a.camera_pose, "link_pose": lambda: a.link_pose(a.tip_link), "render": a.render,
            "reset": lambda: a.reset(a.params.home), "hold": a.hold, "model": lambda: a.model,
            "set_payload": lambda: a.set_payload(0.01), "payload": lambda: a.payload,
            "set_robot_collisions": lambda: a.set_robot_collisions(False),
            "scene_hit": lambda: a.scene_hit([0, 0, 0.3], [0, 0, -0.1]),
            "move_tip_to": lambda: a.move_tip_to(a.params.remote_centre - [0, 0, 0.2]),
        }
        for name, call in calls.items():
            with pytest.raises(SimClosedError, match="this RCMSim is closed"):
                call()
            assert isinstance(SimClosedError("x"), ValueError), name
        np.testing.assert_allclose(b.q, [-1.5, -0.6, 0.35], atol=1e-12)  # b untouched by the calls on a
        assert "closed" in repr(a)
        a.close()  # closing twice is harmless


# --- the camera ------------------------------------------------------------------------------


def test_frame_is_what_the_camera_saw(sim, frames):
    frame = frames["home"]
    assert frame.rgb.shape == (720, 1280, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == frame.seg.shape == (720, 1280)
    assert frame.camera == sim.camera
    np.testing.assert_allclose(frame.q, P.home, atol=1e-12)
    np.testing.assert_allclose(frame.T_world_cam, camera_pose(P.home, P), atol=1e-6)
    assert set(np.unique(frame.seg)) <= {-1, sim.robot_id, sim.table_id, *sim.target_ids}
    assert set(sim.target_ids) <= set(np.unique(frame.seg))  # every target is seen from home
    assert not frame.depth.flags.writeable
    # Each box's top centre projects onto that box in the image (not mirrored, not flipped).
    for body, shape in zip(sim.target_ids, sim.scene.targets, strict=True):
        top = np.array(shape.center) + [0, 0, shape.half_extents[2] if isinstance(shape, Box) else shape.radius]
        u, v = np.rint(frame.world_to_pixel(top)).astype(int)
        assert frame.seg[v, u] == body, shape.name
    # A box target's colour is its scene colour, shaded.
    body, shape = sim.target_ids[0], sim.scene.targets[0]
    mean = frame.rgb[frame.seg == body].mean(axis=0)
    assert np.argmax(mean) == np.argmax(shape.rgba[:3])


@pytest.mark.parametrize("pose", ["home", "turned"])
def test_pixel_to_world_lies_on_the_exact_box_surface(sim, frames, pose):
    frame = frames[pose]
    box_ids = [i for i, t in zip(sim.target_ids, sim.scene.targets, strict=True) if isinstance(t, Box)]
    v, u = well_conditioned(frame, box_ids)
    assert u.size > 5000
    exact, who = exact_points(frame, sim.scene, u, v)
    seen = frame.seg[v, u]
    expected_who = np.array([sim.target_ids.index(s) + 1 for s in seen])
    agree = who == expected_who
    assert agree.mean() > 0.999
    error = np.linalg.norm(frame.pixel_to_world(u[agree], v[agree]) - exact[agree], axis=-1)
    assert np.median(error) < 1e-5  # 0.01 mm
    assert np.percentile(error, 95) < 5e-5  # 0.05 mm


def test_the_tinyrenderer_principal_point_of_a_symmetric_frustum():
    """The Intrinsics contract: a symmetric frustum renders with (W/2, H/2 - 1), not the image centre."""
    symmetric = PinholeCamera(640, 360, SMALL.fx * 2, SMALL.fy * 2, 320.0, 179.0)
    P_sym = np.reshape(projection_matrix(symmetric), (4, 4), order="F")
    assert P_sym[0, 2] == 0 and P_sym[1, 2] == 0
    with RCMSim(camera=symmetric, seed=0) as s:
        frame = s.render()
        box_ids = [i for i, t in zip(s.target_ids, s.scene.targets, strict=True) if isinstance(t, Box)]
        v, u = well_conditioned(frame, [s.table_id, *box_ids])
        exact, who = exact_points(frame, s.scene, u, v)
        hit = who >= 0
        error = np.linalg.norm(frame.pixel_to_world(u[hit], v[hit]) - exact[hit], axis=-1)
        assert np.median(error) < 1e-5
        # The same depths read with the image centre as principal point miss by far more.
        centred = PinholeCamera.from_fov(640, 360, symmetric.fov_y_deg)
        wrong = np.linalg.norm(
            centred.pixel_to_camera(u[hit], v[hit], frame.depth[v[hit], u[hit]])
            - (exact[hit] - frame.T_world_cam[:3, 3]) @ frame.T_world_cam[:3, :3], axis=-1
        )
        assert np.median(wrong) > 10 * np.median(error)


def test_point_cloud_is_every_surface_pixel(small_sim):
    frame = small_sim.render()
    points, colours = frame.point_cloud()
    assert points.shape == (int(frame.surface.sum()), 3) and colours.shape == points.shape
    v, u = np.nonzero(frame.surface)
    np.testing.assert_allclose(points, frame.pixel_to_world(u, v), atol=1e-12)
    np.testing.assert_array_equal(colours, frame.rgb[v, u])
    assert frame.point_cloud(step=4)[0].shape[0] == int(frame.surface[::4, ::4].sum())
    with pytest.raises(InputError, match="step"):
        frame.point_cloud(step=0)


def test_pixels_without_a_surface_raise(small_sim):
    small_sim.reset([0.0, P.theta2_limits[1], 0.2])  # the needle near the horizontal: the sky shows
    frame = small_sim.render()
    small_sim.reset(P.home)
    v, u = np.nonzero(frame.seg < 0)
    assert u.size > 0
    np.testing.assert_allclose(frame.depth[v, u], SMALL.far, rtol=1e-6)
    with pytest.raises(NoSurfaceError, match=rf"pixel \({u[0]}, {v[0]}\) sees no surface within 2 m"):
        frame.pixel_to_world(u[0], v[0])
    with pytest.raises(NoSurfaceError, match=r"pixel \(320, 10\) is outside the 320x180 image"):
        frame.pixel_to_world(320, 10)
    with pytest.raises(NoSurfaceError, match=r"pixel \(-1, 10\) is outside"):
        frame.pixel_to_world(-1, 10)
    sv, su = np.argwhere(frame.surface)[0]
    with pytest.raises(NoSurfaceError, match=r"pixel \(nan, 10\) at index 1 is not finite"):
        frame.pixel_to_world([su, np.nan], [sv, 10])
    with pytest.raises(NoSurfaceError, match=r"\(2 of 3 pixels see no surface\)"):
        frame.pixel_to_world([su, u[0], 400], [sv, v[0], 10])
    assert issubclass(NoSurfaceError, ValueError)


def test_pybullet_inverse_kinematics_on_the_urdf_reaches_the_fk_tip(sim):
    """PyBullet's own IK on this URDF lands on fk's tip (it takes a fixed base's centre of mass as
    the base frame: an offset inertial origin in the base link would move every answer)."""
    rng = np.random.default_rng(7)
    qs = rng.uniform(P.limits[:, 0] + [0, 0.1, 0.05], P.limits[:, 1] - [0, 0.1, 0.05], size=(20, 3))
    errors = []
    for q in qs:
        start = q + rng.normal(0, [0.02, 0.02, 0.005])
        sim.reset(np.clip(start, P.limits[:, 0], P.limits[:, 1]))
        target = fk(q, P)[:3, 3]
        solution = pybullet.calculateInverseKinematics(
            sim.robot_id, sim.tip_link, target, currentPositions=list(sim.q), maxNumIterations=1000,
            residualThreshold=1e-12, physicsClientId=sim.client,
        )
        errors.append(np.linalg.norm(fk(solution, P)[:3, 3] - target))
    sim.reset(P.home)
    assert np.median(errors) < 1e-6


def test_frame_checks_its_arrays(frames):
    frame = frames["home"]
    with pytest.raises(InputError, match=r"Frame.depth must have shape \(720, 1280\) for this camera, got \(10, 10\)"):
        type(frame)(frame.rgb, np.zeros((10, 10)), frame.seg, frame.camera, frame.T_world_cam, frame.q)
    with pytest.raises(InputError, match="Frame.camera must be a Camera"):
        type(frame)(frame.rgb, frame.depth, frame.seg, None, frame.T_world_cam, frame.q)


def test_close_also_disconnects_the_controllers_model_and_acceleration_limits_follow_their_arguments():
    import pybullet

    from rcm_edu import RCMSim

    sim = RCMSim()
    half, most = sim.acceleration_limits(share=0.5), sim.acceleration_limits(share=0.9)
    np.testing.assert_allclose(most, half * 0.9 / 0.5)
    model_client = sim.model.client
    assert pybullet.isConnected(physicsClientId=model_client)
    sim.close()
    assert not pybullet.isConnected(physicsClientId=model_client)


@pytest.mark.parametrize("controller", ["computed torque", "PD + gravity", "PyBullet position"])
def test_two_identical_moves_from_the_same_state_log_the_same_motion(controller):
    """No command outlives its motion: PyBullet would add a torque sent after the last step to the next
    motion's first step, so a move would depend on the one before it (how it ended, too)."""
    with RCMSim(camera=PinholeCamera.from_spec(CameraSpec(160, 90))) as sim:
        gains = control.spec_gains(control.SPEC, sim.model.mass_matrix(sim.params.home).diagonal(),
                                   control.MOVE_TIME_BUDGET)
        ctl = {"computed torque": sim.default_controller(), "PD + gravity": control.PDGravity(*gains),
               "PyBullet position": control.BuiltinPosition()}[controller]
        start, target = np.array([0.3, -0.9, 0.25]), np.array([-0.05, 0.06, 0.08])
        responses = []
        for away, chunks in (([-0.1, 0.12, 0.05], None), ([0.1, -0.08, 0.12], 3)):  # different motions before
            steps = sim.move_tip_steps(away, controller=ctl, chunk=50)
            if chunks is None:
                run_to_end(steps)
            else:  # stopped mid-way, as a closed app does: the step in progress leaves nothing behind either
                for _ in range(chunks):
                    next(steps)
                steps.close()
            sim.reset(start)
            responses.append(sim.move_tip_to(target, controller=ctl).response)
        first, second = responses
        assert first.t.size > 100
        for name in ("q", "qd", "tau", "tip"):
            np.testing.assert_array_equal(getattr(second, name), getattr(first, name), err_msg=name)


def test_the_effort_logged_for_a_motions_first_step_is_the_effort_that_moved_the_robot():
    """The oracle is PyBullet's inverse dynamics on the model: from rest, ``ID(q, 0, qdd)`` over the first step
    is the joint effort that acted then; a torque left pending by the motion before would add to it."""
    with RCMSim(camera=PinholeCamera.from_spec(CameraSpec(160, 90))) as sim:
        sim.move_tip_to([-0.1, 0.12, 0.05])  # a torque-controlled motion ends just before this one starts
        sim.reset([0.3, -0.9, 0.25])  # at rest
        r = sim.move_tip_to([-0.05, 0.06, 0.08]).response
        np.testing.assert_array_equal(r.qd[0], 0.0)  # at rest: no Coriolis term in the oracle
        qdd = (r.qd[1] - r.qd[0]) / (r.t[1] - r.t[0])
        applied = sim.model.inverse_dynamics(r.q[0], r.qd[0], qdd)
        assert (np.abs(applied - r.tau[0]) <= 1e-5 * control.effort_limits()).all(), (applied, r.tau[0])
        assert np.abs(r.tau[0][1:]).min() > 0.01  # theta2 and d hold against gravity: a real effort to compare


@pytest.mark.parametrize(("joint", "outside", "unit"), [(1, 2e-4, "rad"), (2, 4e-5, "m")])
def test_a_joint_just_past_its_limit_reads_as_at_it_and_one_further_past_is_refused_with_its_excess(
        joint, outside, unit):
    """Within its ``LIMIT_TOLERANCE`` (what PyBullet's servos leave) ``q`` is clamped; beyond it the pose is reported.

    ``outside`` is really outside: for d, 40 micrometres is more than ten times the worst overshoot measured
    (3.1e-6 m), a tolerance that kept it (1e-4, in radians and metres alike) hid a needle pushed past its stop."""
    from rcm_edu.sim import LIMIT_TOLERANCE

    tolerance, start = LIMIT_TOLERANCE[joint], [0.3, -1.2, 0.2]
    with RCMSim(camera=PinholeCamera.from_spec(CameraSpec(160, 90))) as sim:
        low = P.limits[joint, 0]
        for past, reads in ((0.5 * tolerance, low), (outside, low - outside)):
            sim.reset(start)
            pybullet.resetJointState(sim.robot_id, sim.joint_indices[joint], low - past, physicsClientId=sim.client)
            assert sim.q[joint] == reads
            others = [i for i in range(3) if i != joint]
            np.testing.assert_array_equal(sim.q[others], np.array(start)[others])
        result = sim.move_tip_to([-0.1, 0.0, 0.1])  # refused, saying by how much
        assert not result.ok and result.response is None
        name = ("theta1", "theta2", "d")[joint]
        assert re.fullmatch(rf"{name} = .* {unit} is outside .* by {outside:.2g} {unit}", result.message), (
            result.message)


def test_render_with_another_camera_sees_the_same_scene_at_its_resolution():
    """A preview camera renders from the same pose: the same body at the centre, its own size, the same depth
    there within a pixel's worth of the larger image (both cameras share the field of view)."""
    with RCMSim(camera=CameraSpec(320, 180)) as sim:
        full = sim.render()
        small = sim.render(CameraSpec(160, 90))
    assert small.rgb.shape == (90, 160, 3) and small.camera.width == 160
    np.testing.assert_array_equal(small.T_world_cam, full.T_world_cam)
    assert small.seg[45, 80] == full.seg[90, 160]
    assert abs(small.depth[45, 80] - full.depth[90, 160]) < 2e-3


def test_scene_hit_is_the_first_surface_on_the_segment_exactly(small_sim):
    """Segments from above onto the targets, many of them grazing edges: the point is on the named body's surface
    (signed distance 0, where rayTest misses by up to centimetres at box edges) and nothing is met before it."""
    sim = small_sim
    rng = np.random.default_rng(11)
    bodies = (sim.table_id, *sim.target_ids)
    shapes = dict(zip(bodies, sim.scene.shapes, strict=True))
    aims = np.array([t.center for t in sim.scene.targets])[rng.integers(0, len(sim.target_ids), 300)]
    aims += rng.normal(0.0, 0.015, aims.shape)
    starts = aims + rng.normal(0.0, 0.08, aims.shape) * [1, 1, 0] + [0.0, 0.0, 0.15]
    met = 0
    for a, b in zip(starts, aims + 0.5 * (aims - starts), strict=True):
        hit = sim.scene_hit(a, b)
        s = np.linspace(0.0, 1.0, 400)[:, None]
        if hit is None:  # the whole segment is outside every shape (sampled)
            assert min(signed_distance(shape, a + s * (b - a)).min() for shape in shapes.values()) > 0
            continue
        body, point = hit
        met += 1
        assert abs(signed_distance(shapes[body], point)) < 1e-12
        before = a + s[:-1] * (point - a)
        assert min(signed_distance(shape, before).min() for shape in shapes.values()) > 0
    assert met > 250
    # From inside a target the segment is in it at once (rayTest missed it); leaving a top face meets nothing.
    box_id, box = sim.target_ids[0], sim.scene.targets[0]
    centre, top = np.array(box.center), np.array(box.center) + [0.0, 0.0, box.half_extents[2]]
    body, point = sim.scene_hit(centre, centre + [0.0, 0.0, 0.1])
    assert body == box_id and np.array_equal(point, centre)
    assert sim.scene_hit(top, top + [0.0, 0.0, 0.1]) is None
    body, point = sim.scene_hit(top, top - [0.0, 0.0, 0.001])
    assert body == box_id and np.array_equal(point, top)
    assert sim.scene_hit(top, top) is None


# --- the motion machinery of rcm_edu.motion, behind RCMSim's methods ----------------------------

#: RCMSim's public members before the motion machinery moved to rcm_edu.motion (main at 5fbe9de), with their
#: parameters in order (None: a property). Notebooks and the app call them so.
RCMSIM_API = {
    "acceleration_limits": ["samples", "share"], "camera_pose": [], "client": None, "close": [], "closed": None,
    "default_controller": [], "hold": ["q"], "link_pose": ["link"], "model": None,
    "move_joints_steps": ["waypoints", "controller", "duration", "hold", "chunk"],
    "move_tip_steps": ["p", "controller", "duration", "path", "hold", "chunk"],
    "move_tip_to": ["p", "controller", "duration", "path", "hold"], "payload": None, "q": None, "qd": None,
    "render": ["camera"], "reset": ["q"], "run": ["trajectory", "controller", "hold", "time_step", "effort_limits"],
    "run_steps": ["trajectory", "controller", "hold", "time_step", "effort_limits", "chunk"],
    "scene_hit": ["start", "end"], "set_payload": ["mass"], "set_robot_collisions": ["enabled"], "tip_position": [],
}


def test_rcmsim_kept_every_public_member_and_its_parameters_through_the_split():
    import inspect

    members = dict(inspect.getmembers(RCMSim))
    for name, parameters in RCMSIM_API.items():
        assert name in members, f"RCMSim.{name} is gone"
        if parameters is None:
            assert isinstance(members[name], property), name
        else:
            assert list(inspect.signature(members[name]).parameters)[1:] == parameters, name


@pytest.fixture(scope="module")
def bare_sim():
    """A sim with the table only (no targets): the moves' physics does not depend on them."""
    from rcm_edu.scene import Scene, default_scene

    with RCMSim(camera=PinholeCamera.from_spec(CameraSpec(160, 90)), scene=Scene(default_scene().table, ())) as s:
        yield s


@pytest.mark.parametrize("payload", [0.0, 0.05])
@pytest.mark.parametrize("controller", ["computed torque", "PD + gravity", "PyBullet position"])
def test_the_tip_logged_from_the_joints_is_pybullets_tip_link_where_the_motion_yields(bare_sim, controller, payload):
    """The oracle is PyBullet's own tip link, read by the caller at each yield of the generator (the log's
    ``tip_measured`` must be those readings) and compared with the log's ``tip``, computed from the logged q."""
    from rcm_edu import tip_position

    sim = bare_sim
    gains = control.spec_gains(control.SPEC, sim.model.mass_matrix(P.home).diagonal(), control.MOVE_TIME_BUDGET)
    ctl = {"computed torque": sim.default_controller(), "PD + gravity": control.PDGravity(*gains),
           "PyBullet position": control.BuiltinPosition()}[controller]
    sim.set_payload(payload)
    sim.reset([0.3, -0.9, 0.25])
    steps, chunk, read = sim.move_tip_steps([-0.05, 0.06, 0.08], controller=ctl, chunk=37), 37, []
    try:
        while True:
            next(steps)
            read.append(sim.tip_position())
    except StopIteration as stop:
        result = stop.value
    finally:
        sim.set_payload(0.0)
    r = result.response
    n = len(r.t) - 1
    assert n > 300
    np.testing.assert_array_equal(r.tip_steps, [*range(0, n + 1, chunk), *([n] if n % chunk else [])])
    np.testing.assert_array_equal(r.tip_measured[:len(read)], read)  # what PyBullet said at the yields
    np.testing.assert_array_equal(r.tip_measured[-1], result.tip)  # and at the end
    np.testing.assert_allclose(r.tip, tip_position(r.q, P), rtol=0, atol=1e-15)
    assert np.abs(r.tip_measured - r.tip[r.tip_steps]).max() < 1e-7  # PyBullet's rounding: about 1e-8 m


def test_a_controller_written_here_moves_the_tip_through_move_tip_to_and_the_joint_waypoints(bare_sim):
    """Any object with a name, reset() and command(step) is a controller for the moves too (not only for run):
    here computed torque written in the test (critically damped at 30 rad/s), not rcm_edu.control's class."""

    class MyPD:
        name = "my computed torque"

        def __init__(self):
            self.resets = 0

        def reset(self):
            self.resets += 1

        def command(self, step):
            qdd = step.qdd_ref + 900.0 * (step.q_ref - step.q) + 60.0 * (step.qd_ref - step.qd)
            return control.JointEfforts(step.model.inverse_dynamics(step.q, step.qd, qdd))

    sim, mine = bare_sim, MyPD()
    sim.reset([0.3, -0.9, 0.25])
    target = np.array([-0.05, 0.06, 0.08])
    result = sim.move_tip_to(target, controller=mine, hold=0.6)
    assert result.response.controller == "my computed torque" and mine.resets == 1
    assert np.linalg.norm(sim.tip_position() - target) < 1e-3  # PyBullet's tip link, not the log
    moves = run_to_end(sim.move_joints_steps([[0.3, -0.9, 0.25], [0.1, -1.0, 0.2]], controller=mine, hold=0.6))
    assert mine.resets == 3 and all(np.linalg.norm(m.tip - m.target) < 1e-3 for m in moves)


def test_the_models_fast_check_still_refuses_a_nan_or_an_infinity_in_a_float_array():
    with RCMSim(camera=PinholeCamera.from_spec(CameraSpec(160, 90))) as sim:
        model = sim.model
        q, zero = np.array(P.home, dtype=float), np.zeros(3)
        np.testing.assert_array_equal(model.inverse_dynamics(q, zero, zero), model.gravity(list(P.home)))
        for bad in (np.array([np.nan, 0.0, 0.0]), np.array([0.0, np.inf, 0.0])):
            with pytest.raises(InputError, match="qd must be finite"):
                model.inverse_dynamics(q, bad, zero)
