"""The headless click pipeline (``rcm_edu.pipeline``) and the joint waypoints it runs.

Oracles: the exact first hit of a pixel's ray with the scene geometry (``tests/oracles.py``), PyBullet's
tip link and joint states, ``tip_position`` (forward kinematics) of the joints an IK returns, and a fresh
Python process whose ``sys.modules`` shows what the pipeline imported.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from oracles import exact_points

import rcm_edu
from rcm_edu import CameraSpec, RCMParams, RCMSim, tip_position
from rcm_edu.errors import InputError, UnreachableError
from rcm_edu.motion import run_to_end
from rcm_edu.pipeline import (
    CLICK_TOLERANCE,
    LEG_NAMES,
    ClickSession,
    approach_legs,
    approach_waypoints,
    centre_pixel,
    plan_click,
)
from rcm_edu.sim import LIMIT_TOLERANCE

P = RCMParams()
SMALL = CameraSpec(640, 360)
TESTS = Path(__file__).parent


@pytest.fixture
def sim():
    with RCMSim(camera=SMALL) as s:
        s.set_robot_collisions(False)
        yield s


def other_branch_ik(p, params=None, q_ref=None):
    """The cos(theta2) < 0 solution: theta1 half a turn on, theta2 mirrored about -pi/2 (past its limit)."""
    theta1, theta2, d = rcm_edu.ik(p, params, q_ref=q_ref)
    return np.array([math.remainder(theta1 + math.pi, 2 * math.pi), -math.pi - theta2, d])


def test_plan_click_runs_on_a_rendered_frame_in_a_process_without_widgets_or_meshcat():
    code = f"""
import json, sys
sys.path.insert(0, {str(TESTS)!r})
import numpy as np
from oracles import exact_points
from rcm_edu import CameraSpec, RCMSim
from rcm_edu.pipeline import ClickSession, centre_pixel, plan_click
with RCMSim(camera=CameraSpec(640, 360)) as sim:
    sim.set_robot_collisions(False)
    frame = sim.render()
    u, v = centre_pixel(frame, sim.target_ids[0])
    plan = plan_click(frame, u, v, sim.q, sim.params, sim)
    session = ClickSession(sim, speed=float("inf"))
    session.frame = frame
    result = session.click(u, v)
    exact, _ = exact_points(frame, sim.scene, np.array([u]), np.array([v]))
    print(json.dumps({{"plan": [plan.ok, plan.name, list(plan.legs)], "ok": result.ok,
                      "miss": float(np.linalg.norm(sim.tip_position() - exact[0])),
                      "loaded": sorted(m for m in ("ipywidgets", "meshcat", "ipyevents", "IPython")
                                       if m in sys.modules)}}))
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["loaded"] == []
    assert out["plan"] == [True, "red box", list(LEG_NAMES)]
    assert out["ok"] and out["miss"] < CLICK_TOLERANCE


def test_a_plan_reads_the_pixel_once_and_its_points_agree_with_the_frame(sim):
    frame = sim.render()
    u, v = centre_pixel(frame, sim.target_ids[1]) + [0.3, -0.2]
    plan = plan_click(frame, u, v, sim.q, P, sim)
    assert plan.ok and plan.name == sim.names[sim.target_ids[1]], plan.message
    np.testing.assert_array_equal(plan.pixel, [u, v])
    assert plan.p_cam[2] == plan.depth == frame.depth[int(round(v)), int(round(u))]  # z is the metric depth
    np.testing.assert_allclose(plan.p_world, frame.pixel_to_world(u, v), atol=1e-12)
    exact, _ = exact_points(frame, sim.scene, np.array([u]), np.array([v]))
    assert np.linalg.norm(plan.p_world - exact[0]) < 1e-4  # on the true surface
    np.testing.assert_allclose(tip_position(plan.q_target, P), plan.p_world, atol=1e-9)
    np.testing.assert_allclose(plan.waypoints, approach_waypoints(sim.q, plan.q_target, P), atol=0)
    assert plan.legs == LEG_NAMES and set(plan.timings) == {"pixel to world", "ik", "line check"}


def test_the_waypoints_run_directly_reach_the_exact_surface_and_every_joint_target(sim):
    frame = sim.render()
    session = ClickSession(sim, speed=math.inf)
    session.frame = frame
    u, v = centre_pixel(frame, sim.target_ids[2])
    plan = session.plan(u, v)
    result = session.click(u, v)
    assert result.ok, result.message
    exact, _ = exact_points(frame, sim.scene, np.array([u]), np.array([v]))
    assert np.linalg.norm(sim.link_pose(sim.tip_link)[:3, 3] - exact[0]) < CLICK_TOLERANCE
    assert len(result.moves) == len(plan.waypoints) == 3
    for move, waypoint in zip(result.moves, plan.waypoints, strict=True):
        # Each leg ended at its joint waypoint (PyBullet's joint states, logged), not merely at its tip.
        assert np.abs(move.response.q[-1] - waypoint).max() < 10 * max(LIMIT_TOLERANCE)
    assert session.results[-1] is result and session.clicks == 1 and not session.busy


def test_the_joints_of_the_given_ik_are_the_ones_that_run(sim):
    """A student's IK, half a millimetre off (within the click's tolerance): the plan takes its joints, and the
    needle ends where they put it (forward kinematics), not at the clicked point."""
    calls = []

    def offset_ik(p, params=None, q_ref=None):
        calls.append((np.array(p), np.array(q_ref)))
        return rcm_edu.ik(np.asarray(p) + [0.0, 0.0, 5e-4], params, q_ref=q_ref)

    frame = sim.render()
    session = ClickSession(sim, ik=offset_ik, speed=math.inf)
    session.frame = frame
    u, v = centre_pixel(frame, sim.target_ids[0])
    q_start = sim.q
    result = session.click(u, v)
    assert result.ok, result.message
    [(p, q_ref)] = calls
    np.testing.assert_array_equal(p, result.p_world)
    np.testing.assert_array_equal(q_ref, q_start)
    aimed = tip_position(result.q_target, P)
    assert np.linalg.norm(aimed - result.p_world) == pytest.approx(5e-4, abs=1e-9)
    assert np.linalg.norm(sim.tip_position() - aimed) < 1e-4  # PyBullet's tip where the student's joints put it
    assert result.error == pytest.approx(5e-4, abs=1e-4)


def test_joint_waypoints_keep_theta1_at_the_vertical_where_a_tip_round_trip_loses_it():
    """Straight below the remote centre theta1 is free. ``move_joints_steps`` runs the joints given;
    ``move_tip_to`` of the same tip solves ik again (q_ref = now) and keeps the theta1 it had."""
    start, target = np.array([0.3, -1.0, 0.2]), np.array([1.1, -math.pi / 2, 0.2])
    with RCMSim(camera=CameraSpec(160, 90)) as sim:
        sim.reset(start)
        moves = run_to_end(sim.move_joints_steps(target))
        assert moves[0].ok, moves[0].message
        assert sim.q[0] == pytest.approx(1.1, abs=1e-3) and sim.q[1] == pytest.approx(-math.pi / 2, abs=1e-4)
        tip = sim.tip_position()
        sim.reset(start)
        assert sim.move_tip_to(tip).ok
        assert sim.q[0] == pytest.approx(0.3, abs=1e-3)  # the round trip through ik: theta1 did not turn


@pytest.mark.parametrize("ik, words", [
    (other_branch_ik, "out of reach"),
    (lambda p, params=None, q_ref=None: (_ for _ in ()).throw(UnreachableError("no, says the student's ik")),
     "no, says the student's ik"),
    (lambda p, params=None, q_ref=None: rcm_edu.ik(np.asarray(p) + [0.005, 0.0, 0.0], params, q_ref=q_ref),
     "put the tip 5.000 mm from the clicked point"),
])
def test_a_custom_ik_that_declines_misses_or_leaves_the_limits_refuses_the_click_and_nothing_moves(sim, ik, words):
    frame = sim.render()
    u, v = centre_pixel(frame, sim.target_ids[0])
    plan = plan_click(frame, u, v, sim.q, P, sim, ik=ik)
    assert not plan.ok and words in plan.message, plan.message
    assert plan.waypoints.shape == (0, 3) and plan.legs == ()
    session = ClickSession(sim, ik=ik, speed=math.inf)
    session.frame = frame
    q = sim.q
    result = session.click(u, v)
    assert not result.ok and result.message == plan.message
    np.testing.assert_array_equal(sim.q, q)


def test_the_other_branch_is_a_true_ik_solution_past_theta2_s_limit():
    """The oracle of the first case above: fk of the other branch reaches the point, and its theta2 is outside."""
    p = np.array([-0.15, 0.05, 0.02])
    q = other_branch_ik(p, P)
    np.testing.assert_allclose(tip_position(q, P), p, atol=1e-12)
    assert q[1] < P.theta2_limits[0] - 0.1


def test_declined_clicks_are_plans_with_a_reason_and_malformed_ones_raise(sim):
    sim.reset((0.0, -0.35, 0.3))  # the needle 20 degrees down: the camera sees past the table
    frame = sim.render()
    background = np.argwhere(frame.seg == -1)[0][::-1]
    robot = np.argwhere(frame.seg == sim.robot_id)[0][::-1]
    for (u, v), words in ((background, "sees no surface"), (robot, "on the robot itself"),
                          ((640, 10), "outside the 640x360 image"), ((10**400, 3), "far outside the image")):
        plan = plan_click(frame, u, v, sim.q, P, sim)
        assert not plan.ok and words in plan.message, plan.message
        assert plan.waypoints.shape == (0, 3)
    for u, error in ((math.nan, "not finite"), ("10", "two real numbers")):
        with pytest.raises(InputError, match=error):
            plan_click(frame, u, 3, sim.q, P, sim)


def test_a_blocked_line_is_declined_through_the_worlds_scene_hit(sim):
    """A stand-in world whose caster reports an object half-way: the plan names it and plans nothing."""
    frame = sim.render()
    u, v = centre_pixel(frame, sim.target_ids[0])

    class Blocked:
        names, robot_id = sim.names, sim.robot_id

        @staticmethod
        def scene_hit(start, end):
            return sim.target_ids[1], (np.asarray(start) + np.asarray(end)) / 2

    plan = plan_click(frame, u, v, sim.q, P, Blocked())
    assert not plan.ok and f"passes through the {sim.names[sim.target_ids[1]]}" in plan.message, plan.message
    assert plan.waypoints.shape == (0, 3)


def test_approach_legs_leave_out_the_legs_with_nothing_to_do():
    retracted, target = [0.0, -1.0, 0.08], [0.3, -0.8, 0.3]
    names, waypoints = approach_legs(retracted, target, P)
    assert names == ("re-aim", "insert")
    np.testing.assert_array_equal(waypoints, approach_waypoints(retracted, target, P)[1:])
    names, waypoints = approach_legs([0.3, -0.8, 0.2], target, P)  # aimed already: retract, then insert
    assert names == ("retract", "insert")
    assert approach_legs(target, target, P)[0] == () and approach_legs(target, target, P)[1].shape == (0, 3)


def test_a_plan_made_before_the_robot_moved_is_refused(sim):
    frame = sim.render()
    session = ClickSession(sim, speed=math.inf)
    session.frame = frame
    plan = session.plan(*centre_pixel(frame, sim.target_ids[0]))
    sim.reset([0.2, -1.0, 0.2])
    result = run_to_end(session.click_steps(plan))
    assert not result.ok and "moved since the click was planned" in result.message
    np.testing.assert_allclose(sim.q, [0.2, -1.0, 0.2], atol=1e-12)


def test_move_joints_steps_takes_one_hold_per_leg_and_yields_the_time_since_the_first_leg():
    with RCMSim(camera=CameraSpec(160, 90)) as sim:
        waypoints = [[0.2, -1.0, 0.2], [0.2, -1.1, 0.25]]
        steps = sim.move_joints_steps(waypoints, hold=[0.1, 0.2], chunk=20)
        times = []
        while True:
            try:
                times.append(next(steps))
            except StopIteration as stop:
                moves = stop.value
                break
        assert [m.ok for m in moves] == [True, True]
        durations = [float(m.response.t[-1]) for m in moves]
        assert np.all(np.diff(times) > 0) and times[-1] <= sum(durations) + 1e-12
        assert max(times) > durations[0]  # the second leg's times go on from the first's end
        np.testing.assert_allclose(sim.q, waypoints[-1], atol=1e-4)
        for move, waypoint, hold in zip(moves, waypoints, (0.1, 0.2), strict=True):
            np.testing.assert_allclose(move.target, tip_position(waypoint, P), atol=0)
            assert move.response.t[-1] >= hold


def test_move_joints_steps_runs_any_controller_and_resets_it_at_each_leg():
    """A controller written here (the Controller protocol: name, reset(), command(step)) around the default one."""
    with RCMSim(camera=CameraSpec(160, 90)) as sim:
        inner = sim.default_controller()

        class Counting:
            name, resets, commands = "counting", 0, 0

            def reset(self):
                self.resets += 1
                inner.reset()

            def command(self, step):
                self.commands += 1
                return inner.command(step)

        counting = Counting()
        waypoints = np.array([[0.1, -1.0, 0.2], [0.1, -1.0, 0.15]])
        moves = run_to_end(sim.move_joints_steps(waypoints, counting, hold=0.1))
        assert [m.ok for m in moves] == [True, True]
        assert counting.resets == 2
        assert counting.commands == sum(len(m.response.t) - 1 for m in moves)  # one command per physics step
        np.testing.assert_allclose(sim.q, waypoints[-1], atol=1e-4)


def test_closing_move_joints_steps_early_stops_the_motion_where_it_is():
    import pybullet

    with RCMSim(camera=CameraSpec(160, 90)) as sim:
        before = pybullet.getPhysicsEngineParameters(physicsClientId=sim.client)["fixedTimeStep"]
        steps = sim.move_joints_steps([[0.6, -1.0, 0.2], [0.6, -1.2, 0.3]], chunk=10)
        for _ in range(8):
            next(steps)
        steps.close()
        assert pybullet.getPhysicsEngineParameters(physicsClientId=sim.client)["fixedTimeStep"] == before
        q = sim.q
        assert 0.01 < q[0] < 0.59  # stopped part-way through the first leg
        for _ in range(300):
            pybullet.stepSimulation(physicsClientId=sim.client)
        np.testing.assert_allclose(sim.q, q, atol=2e-3)  # and held there


def test_css_to_pixel_refuses_a_position_whose_pixel_overflows():
    """Found by hypothesis (tests/test_validation.py): 2.8e305 CSS px times 640 overflowed to an infinite pixel."""
    with pytest.raises(InputError, match="x_css = 1e[+]306"):
        rcm_edu.pipeline.css_to_pixel(1e306, 1.0, 10.0, 10.0, 640, 360)
    with pytest.raises(InputError, match="beyond floating point"):
        rcm_edu.pipeline.css_to_pixel(1.0, 1.0, 1e-310, 90.0, 640, 360)


# --- clicks through a camera model (issue 17, deliverable 3) ------------------------------------


def _each_box(session, sim):
    """Each box's body in turn, the robot back at home and its frame the session's before each."""
    for body, shape in zip(sim.target_ids, sim.scene.targets, strict=True):
        if type(shape).__name__ != "Box":
            continue
        run_to_end(session.home_steps())
        session.frame = sim.render()
        yield body


def _box_clicks(session, sim):
    """Click the centre pixel of each box in turn from the home pose; the results."""
    return [session.click(*centre_pixel(session.frame, body)) for body in _each_box(session, sim)]


def test_the_ideal_camera_model_leaves_clicks_as_they_are(sim):
    """The simulator's own camera as a CameraModel: the same points, joints and tips as without a model,
    and the honest error is the reported one (the truth is the frame)."""
    from rcm_edu.calibration import CalibratedCamera

    plain = _box_clicks(ClickSession(sim, speed=math.inf), sim)
    modelled = _box_clicks(ClickSession(sim, speed=math.inf, camera_model=CalibratedCamera.ideal(sim)), sim)
    assert len(plain) == 4
    for a, b in zip(plain, modelled, strict=True):
        assert a.ok and b.ok and a.body == b.body
        assert a.true_error is None and a.depth_note == ""
        # the model's W_cam T is fk(q) C_cam T, the sim's PyBullet's link at the held pose: microns apart
        np.testing.assert_allclose(b.p_world, a.p_world, atol=1e-5)
        np.testing.assert_allclose(b.q_target, a.q_target, atol=1e-4)
        np.testing.assert_allclose(b.tip, a.tip, atol=1e-5)
        assert b.true_error == pytest.approx(b.error, abs=1e-5)
        assert "exact" in b.depth_note and "truly under the click" in b.message


def _true_point(sim, truth, pixel):
    """Oracle: where the true camera's ray through ``pixel`` first meets the scene (OpenCV undistorts, exact cast)."""
    import cv2
    from oracles import ray_hits

    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    x, y = cv2.undistortPoints(np.array([[pixel]], float), truth.camera.K, truth.camera.distortion,
                               criteria=criteria)[0, 0]
    T = sim.link_pose(sim.tip_link) @ truth.T_c_cam
    direction = T[:3, :3] @ np.array([x, y, 1.0])
    t, _ = ray_hits(sim.scene, T[:3, 3], direction[None])
    return T[:3, 3] + t[0] * direction


@pytest.mark.parametrize("calibrated", [False, True])
def test_a_camera_model_reports_the_tip_error_the_truth_knows(sim, calibrated):
    """An imperfect camera (lens, a mounting turned 1 degree, depth noise, bias, quantisation): the tip goes where
    the model reads the click, and ``true_error`` is its distance to where the true ray meets the scene."""
    from rcm_edu.calibration import CalibratedCamera, CameraTruth

    truth = CameraTruth.realistic(sim, seed=2)
    model = CalibratedCamera(truth.camera, truth.T_c_cam, truth, "true model") if calibrated else \
        CalibratedCamera(sim.camera, mounting_of(sim), truth, "nominal model")
    session = ClickSession(sim, speed=math.inf, camera_model=model)
    errors = []
    for body in _each_box(session, sim):
        assert session.truth_frame is not None and np.array_equal(session.frame.rgb, session.truth_frame.rgb)
        pixel = centre_pixel(session.frame, body)
        exact = _true_point(sim, truth, pixel)
        result = session.click(*pixel)
        assert result.ok, result.message
        assert result.depth_note.startswith("median of") and "valid pixels in the 3x3 window" in result.depth_note
        np.testing.assert_allclose(result.true_point, exact, atol=3e-4)  # the truth's rendered depth, a box top
        assert result.true_error == pytest.approx(float(np.linalg.norm(result.tip - exact)), abs=3e-4)
        assert "truly under the click" in result.message
        errors.append(result.true_error)
    if calibrated:  # only the depth errors are left: bias 0.5 mm, noise 0.002 z^2, 0.5 mm steps, a 3x3 median
        assert max(errors) < 1.5e-3
    else:  # a 1 degree turn of the mounting, 0.25 m away, and the lens: millimetres the model cannot see
        assert min(errors) > 2e-3


def mounting_of(sim):
    from rcm_edu.imperfect import mounting

    return mounting(sim.params)


def test_a_camera_model_must_be_one():
    with RCMSim(camera=SMALL) as s, pytest.raises(TypeError, match="camera_model must be a CameraModel"):
        ClickSession(s, camera_model=object())


def test_a_click_on_a_missing_depth_takes_the_median_around_it(sim):
    """The depth sensor reports nothing at a target's edge: the click takes the valid pixels around it and says
    so; the depth is the target's or the table's there, not the far plane."""
    from rcm_edu.calibration import CalibratedCamera, CameraTruth

    truth = CameraTruth.realistic(sim, seed=2)
    session = ClickSession(sim, speed=math.inf, camera_model=CalibratedCamera(truth.camera, truth.T_c_cam, truth))
    session.frame = sim.render()
    frame, true = session.frame, session.truth_frame
    missing = np.argwhere(~frame.surface & np.isin(frame.seg, sim.target_ids))
    assert len(missing) > 10
    for iv, iu in missing[::max(1, len(missing) // 5)]:
        plan = session.plan(float(iu), float(iv))
        assert plan.depth_note.startswith("median of") and "3x3 window" in plan.depth_note, plan.message
        window = true.depth[iv - 1:iv + 2, iu - 1:iu + 2]
        assert window.min() - 0.003 < plan.depth < window.max() + 0.003  # m: noise, bias and steps of the sensor


def test_the_click_app_passes_its_camera_model_to_the_session():
    """ClickApp(camera_model=...): the frame on screen is the model's, and a click reports the honest error."""
    from rcm_edu import ClickApp
    from rcm_edu.calibration import CalibratedCamera, CameraTruth

    with RCMSim(camera=SMALL) as s:
        truth = CameraTruth.realistic(s, seed=2)
        app = ClickApp(s, viewer=False, speed=math.inf, live=False,
                       camera_model=CalibratedCamera(truth.camera, truth.T_c_cam, truth, "true model"))
        try:
            assert app.session.truth_frame is not None and app.frame.camera is truth.camera
            result = app.click(*centre_pixel(app.frame, s.target_ids[0]))
            assert result.ok and result.true_error is not None and "through the true model" in result.message
        finally:
            app.close()
