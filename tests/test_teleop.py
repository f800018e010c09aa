"""Teleoperation: stick, key and button inputs move the simulated tip the documented way.

The gamepad is an ``ipywidgets.Controller`` whose read-only traits are set from Python with
``set_trait`` (what the browser's widget does through its model). Oracles: PyBullet's own tip
and camera link frames (the URDF, not the Jacobian), the pinhole projection of
``rcm_edu.camera`` (which way a point moves in the image), the joint limits of ``RCMParams``.
"""

import asyncio
import math
import types

import numpy as np
import pybullet
import pytest
from clock import VirtualClockLoop
from ipywidgets.widgets.widget_controller import Axis, Button
from oracles import arc_about_the_z_axis, ray_hits

import rcm_edu
from rcm_edu import jog
from rcm_edu import teleop as tp
from rcm_edu.camera import PinholeCamera, world_to_pixel
from rcm_edu.errors import InputError
from rcm_edu.params import CameraSpec

CAMERA = PinholeCamera.from_spec(CameraSpec(320, 180))


@pytest.fixture
def sim():
    with rcm_edu.RCMSim(camera=CAMERA) as sim:
        yield sim


@pytest.fixture
def teleop(sim):
    t = rcm_edu.Teleop(sim, preview=None)
    yield t
    t.close()


def connect(teleop, n_axes=4, n_buttons=17):
    ctrl = teleop.controller
    ctrl.set_trait("axes", tuple(Axis() for _ in range(n_axes)))
    ctrl.set_trait("buttons", tuple(Button() for _ in range(n_buttons)))
    ctrl.set_trait("connected", True)
    return ctrl


def set_axis(ctrl, i, value):
    ctrl.axes[i].set_trait("value", value)


def set_button(ctrl, i, value):
    ctrl.buttons[i].set_trait("value", value)
    ctrl.buttons[i].set_trait("pressed", value > 0.5)


def loop_tips(teleop, steps):
    """Run the loop ``steps`` times; return the tips (PyBullet's tip link) before and after each."""
    tips = [teleop.sim.tip_position()]
    for _ in range(steps):
        teleop.step()
        tips.append(teleop.sim.tip_position())
    return np.array(tips)


def angle_deg(a, b):
    return math.degrees(math.acos(np.clip(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1)))


# (what the student does, how to do it, the camera axis the tip should follow, its sign)
STICKS = [
    ("left stick right", lambda c: set_axis(c, 0, 1.0), 0, +1),
    ("left stick left", lambda c: set_axis(c, 0, -1.0), 0, -1),
    ("left stick up", lambda c: set_axis(c, 1, -1.0), 1, -1),
    ("left stick down", lambda c: set_axis(c, 1, 1.0), 1, +1),
    ("right trigger", lambda c: set_button(c, 7, 1.0), 2, +1),
    ("left trigger", lambda c: set_button(c, 6, 1.0), 2, -1),
    ("right stick up", lambda c: set_axis(c, 3, -1.0), 2, +1),
]


@pytest.mark.parametrize(("what", "push", "axis", "sign"), STICKS, ids=[s[0] for s in STICKS])
def test_each_stick_moves_the_tip_along_the_camera_axis_within_5_degrees_and_the_speed(teleop, what, push, axis,
                                                                                        sign):
    ctrl = connect(teleop)
    T_cam = teleop.sim.camera_pose()  # PyBullet's camera link: the optical frame as rendered
    push(ctrl)
    tips = loop_tips(teleop, 6)
    moved = tips[-1] - tips[0]
    assert angle_deg(moved, sign * T_cam[:3, axis]) < 5.0, what
    speeds = np.linalg.norm(np.diff(tips, axis=0), axis=1) / teleop.tick
    assert speeds.max() <= jog.SPEED_LIMIT
    assert speeds[1:].min() > 0.95 * teleop.speed and speeds.max() < 1.01 * teleop.speed
    if axis < 2:  # the tip moves the way the stick points in the image it was seen in
        du, dv = world_to_pixel(tips[-1], CAMERA, T_cam) - world_to_pixel(tips[0], CAMERA, T_cam)
        stick = (sign, 0) if axis == 0 else (0, sign)
        assert angle_deg([du, dv], stick) < 5.0


def test_a_diagonal_is_no_faster_than_full_deflection(teleop):
    ctrl = connect(teleop)
    set_axis(ctrl, 0, 1.0)
    set_axis(ctrl, 1, -1.0)
    set_button(ctrl, 7, 1.0)
    tips = loop_tips(teleop, 4)
    assert np.linalg.norm(np.diff(tips, axis=0), axis=1).max() / teleop.tick < 1.01 * teleop.speed


def test_the_dead_zone_holds_the_robot_still_and_beyond_it_the_tip_moves(teleop):
    ctrl = connect(teleop)
    q0 = teleop.sim.q
    for a0, a1 in [(0.1, 0.0), (0.1, -0.1), (0.0, 0.149)]:
        set_axis(ctrl, 0, a0)
        set_axis(ctrl, 1, a1)
        set_button(ctrl, 7, 0.04)  # trigger under its own dead zone
        assert teleop.step() is False
        np.testing.assert_array_equal(teleop.sim.q, q0)
    set_axis(ctrl, 0, 0.3)
    set_axis(ctrl, 1, 0.0)
    tips = loop_tips(teleop, 2)
    speed = np.linalg.norm(tips[-1] - tips[-2]) / teleop.tick
    want = teleop.speed * (0.3 - jog.DEAD_ZONE) / (1 - jog.DEAD_ZONE)  # the rescaled deflection
    assert speed == pytest.approx(want, rel=0.01)


def test_a_disconnect_mid_motion_stops_the_robot_without_a_jump(teleop):
    ctrl = connect(teleop)
    set_axis(ctrl, 0, 1.0)
    tips = loop_tips(teleop, 3)
    ctrl.set_trait("connected", False)
    assert teleop.step() is False  # the stopping segment, then idle
    stopped = teleop.sim.tip_position()
    assert np.linalg.norm(stopped - tips[-1]) < 1e-5  # comes to rest where the reference was
    q = teleop.sim.q
    for _ in range(3):
        assert teleop.step() is False
    np.testing.assert_array_equal(teleop.sim.q, q)
    assert np.linalg.norm(teleop.sim.qd) < 1e-6


@pytest.mark.parametrize("value", [float("nan"), 7.5, -3.0, float("inf")])
def test_bad_axis_values_are_cleaned_not_raised(teleop, value):
    ctrl = connect(teleop)
    # The Axis trait refuses values outside [-1, 1]; store it the way a front end that sends one would.
    ctrl.axes[0]._trait_values["value"] = value
    tips = loop_tips(teleop, 3)
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1).max() / teleop.tick
    if math.isnan(value):
        assert speed == 0.0
    else:
        assert speed < 1.01 * teleop.speed  # clipped to full deflection, not 7.5 times it
    assert "axis 0" in teleop.input_note
    q = teleop.sim.q
    assert np.all(np.isfinite(q))
    teleop.params.check_q(q, tol=1e-6)
    assert jog.gamepad_input([None, "x"], [float("nan")] * 8).tolist() == [0.0, 0.0, 0.0]


def test_limits_hold_and_the_note_names_the_joint(sim, teleop):
    ctrl = connect(teleop)
    teleop.mode = "joints"
    cases = [  # start pose, axis or button, value, joint, side
        ([0.0, -1.45, 0.2], ("axis", 1), 1.0, "theta2", "lower"),  # stick down tilts toward the vertical
        ([0.0, -0.20, 0.2], ("axis", 1), -1.0, "theta2", "upper"),
        ([3.10, -1.0, 0.2], ("axis", 0), -1.0, "theta1", "upper"),  # stick left: theta1 grows
        ([0.0, -0.5, 0.445], ("button", 7), 1.0, "d", "upper"),
        ([0.0, -1.0, 0.055], ("button", 6), 1.0, "d", "lower"),
    ]
    for q0, (kind, index), value, joint, side in cases:
        sim.reset(q0)
        (set_axis if kind == "axis" else set_button)(ctrl, index, value)
        for _ in range(12):
            teleop.step()
            sim.params.check_q(sim.q, tol=1e-6)
        assert f"{joint} stopped at its {side} limit" in teleop.note
        (set_axis if kind == "axis" else set_button)(ctrl, index, 0.0)
        teleop.step()
    lim = sim.params.limits
    assert sim.q[2] == pytest.approx(lim[2, 0], abs=1e-6)


def test_the_tip_stays_above_the_table(sim, teleop):
    sim.reset([0.0, -1.4, 0.295])  # tip 9 mm above the table top
    ctrl = connect(teleop)
    set_button(ctrl, 7, 1.0)  # insert, straight into the table
    for _ in range(10):
        teleop.step()
        assert sim.tip_position()[2] > jog.TABLE_CLEARANCE - 1e-6
    assert "the table" in teleop.note


def test_commands_at_the_singular_pose_stay_finite_and_slow(sim, teleop):
    sim.reset([0.4, -math.pi / 2, 0.2])  # vertical needle: d cos(theta2) = 0
    for v in ([0.02, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, -0.02], [-0.02, -0.02, 0.0]):
        q0 = sim.q
        q = teleop.command(v, 0.05)
        assert np.all(np.isfinite(q))
        sim.params.check_q(q, tol=1e-6)
        assert np.all(np.abs(q - q0) <= np.array(jog.JOINT_RATE_LIMITS) * 0.05 + 1e-6)
        assert teleop.last.damping == pytest.approx(jog.MAX_DAMPING, rel=0.05)
    # Damped least squares against the SVD form sum_i s_i / (s_i^2 + l^2) (u_i . v) v_i.
    J = rcm_edu.jacobian([0.4, -math.pi / 2 + 0.05, 0.2])
    U, S, Vt = np.linalg.svd(J)
    lam = jog.damping(S[-1])
    v = np.array([0.01, -0.02, 0.005])
    np.testing.assert_allclose(jog.damped_rate(J, v), Vt.T @ (S / (S**2 + lam**2) * (U.T @ v)), atol=1e-12)
    assert 0 < lam < jog.MAX_DAMPING


def test_the_remote_centre_holds_along_a_jog_in_fk_and_in_pybullet(sim, teleop):
    ctrl = connect(teleop)
    for a0, a1, rt in [(1.0, 0.0, 0.0), (0.5, -0.8, 0.0), (0.0, 0.0, 1.0), (-0.7, 0.7, 0.3)]:
        set_axis(ctrl, 0, a0)
        set_axis(ctrl, 1, a1)
        set_button(ctrl, 7, rt)
        for _ in range(5):
            teleop.step()
            q = sim.q
            # PyBullet hands its link frames over as quaternions (rotations good to about 2e-7).
            T_tip = sim.link_pose(sim.tip_link)
            assert rcm_edu.axis_distance_to_remote_centre(T_tip) < 1e-7
            np.testing.assert_allclose(T_tip[:3, 3], rcm_edu.tip_position(q), atol=1e-7)
            np.testing.assert_allclose(T_tip[:3, :3], rcm_edu.fk(q)[:3, :3], atol=1e-6)


def test_joint_mode_moves_one_joint_per_input_with_the_same_signs(sim, teleop):
    ctrl = connect(teleop)
    teleop.mode = "joints"
    for push, joint, sign in [(lambda: set_axis(ctrl, 0, 1.0), 0, -1), (lambda: set_axis(ctrl, 1, -1.0), 1, +1),
                              (lambda: set_button(ctrl, 7, 1.0), 2, +1)]:
        q0 = sim.q
        push()
        for _ in range(3):
            teleop.step()
        delta = sim.q - q0
        assert np.sign(delta[joint]) == sign
        assert np.abs(np.delete(delta, joint)).max() < 1e-5  # the servo's coupling only
        assert abs(delta[joint]) == pytest.approx(3 * teleop.tick * tp.JOINT_SPEEDS[joint], rel=0.02)
        set_axis(ctrl, 0, 0.0)
        set_axis(ctrl, 1, 0.0)
        set_button(ctrl, 7, 0.0)
        teleop.step()


def test_keys_and_on_screen_buttons_use_the_same_command(sim, teleop, monkeypatch):
    now = [100.0]  # the wall clock the teleop reads (no event loop runs here), s
    monkeypatch.setattr(tp, "time", types.SimpleNamespace(monotonic=lambda: now[0]))
    T_cam = sim.camera_pose()
    teleop.press("ArrowRight")
    tips = loop_tips(teleop, 3)
    assert angle_deg(tips[-1] - tips[0], T_cam[:3, 0]) < 5.0
    teleop.release("ArrowRight")
    assert teleop.step() is False
    teleop.press("ArrowUp")
    np.testing.assert_array_equal(teleop.input(), tp.KEYMAP["ArrowUp"])
    teleop.release()  # the pointer left the key pad: every key is released
    assert not teleop.input().any()
    teleop.press("ArrowDown")  # and its keyup never comes
    now[0] += 0.9 * tp.KEY_TIMEOUT
    np.testing.assert_array_equal(teleop.input(), tp.KEYMAP["ArrowDown"])  # held: within the timeout
    now[0] += 0.2 * tp.KEY_TIMEOUT
    assert not teleop.input().any()  # no keydown (auto-repeat) for longer than KEY_TIMEOUT: released
    teleop.press("x")  # not a jog key: ignored
    assert not teleop.input().any() and not teleop.running
    q0 = sim.q
    down = teleop.buttons.children[3]
    assert down.description == "\u2193"
    down.click()  # one nudge: NUDGE_TIME of jogging toward the image's bottom
    T_cam = sim.camera_pose()
    tips = loop_tips(teleop, int(round(tp.NUDGE_TIME / teleop.tick)) + 2)
    assert angle_deg(tips[-1] - tips[0], T_cam[:3, 1]) < 5.0
    assert np.linalg.norm(tips[-1] - tips[0]) == pytest.approx(teleop.speed * tp.NUDGE_TIME, rel=0.03)
    assert not np.allclose(sim.q, q0)


def test_home_button_and_key_bring_the_robot_home_and_a_stick_cancels_it(sim, teleop):
    ctrl = connect(teleop)
    sim.reset([0.8, -0.6, 0.3])
    set_button(ctrl, 0, 1.0)  # A
    set_button(ctrl, 0, 0.0)
    steps = 0
    while teleop.step():
        steps += 1
        assert steps < 200
    np.testing.assert_allclose(sim.q, sim.params.home, atol=1e-5)
    sim.reset([0.8, -0.6, 0.3])
    teleop.press("h")
    assert teleop.stepper.homing
    teleop.step()
    set_axis(ctrl, 0, 1.0)
    T_cam = sim.camera_pose()
    tips = loop_tips(teleop, 3)
    assert not teleop.stepper.homing  # the stick took over: the tip moves toward the image's right
    assert angle_deg(tips[-1] - tips[1], T_cam[:3, 0]) < 5.0
    q = teleop.home()
    np.testing.assert_allclose(q, sim.params.home, atol=1e-5)


def test_command_rejects_bad_arguments_and_limits_speed(sim, teleop):
    with pytest.raises(InputError, match="v_tip"):
        teleop.command([float("nan"), 0, 0], 0.05)
    with pytest.raises(InputError, match="dt"):
        teleop.command([0, 0, 0], 0.0)
    with pytest.raises(InputError, match="speed"):
        rcm_edu.Teleop(sim, speed=1.0, preview=None)
    tips = [sim.tip_position()]
    for v in ([0.0, 0.3, 0.0], [0.3, 0.0, 0.0], [0.0, -0.3, 0.1], [-0.2, 0.2, -0.2]):  # six times the limit, turning
        for _ in range(2):
            teleop.command(v, 0.05)
            tips.append(sim.tip_position())
            assert "speed limited" in teleop.note
    speeds = np.linalg.norm(np.diff(tips, axis=0), axis=1) / 0.05
    assert speeds.max() <= jog.SPEED_LIMIT and speeds.min() > 0.95 * jog.SPEED_LIMIT
    sim.reset([0.0, -0.3, 0.44])  # joint mode at full deflection, far out: theta2 alone would be 110 mm/s
    tips = [sim.tip_position()]
    for _ in range(3):
        teleop.command_joints(np.array(tp.JOINT_SPEEDS) * [1, 1, -1], 0.05)
        tips.append(sim.tip_position())
    assert (np.linalg.norm(np.diff(tips, axis=0), axis=1) / 0.05).max() <= jog.SPEED_LIMIT


def test_the_loop_runs_on_the_event_loop_while_a_stick_is_held_and_ends_on_disconnect(sim):
    """One stick message starts the loop task, which then steps once a tick (of the virtual clock) with no more
    messages; a disconnect stops the robot and ends the task."""
    teleop = rcm_edu.Teleop(sim, preview=None, tick=0.02)
    loop = VirtualClockLoop()
    steps = []  # (virtual time, tip) after each step that moved the robot
    teleop.on_motion(lambda t: steps.append((loop.time(), sim.tip_position())))
    seen = {}

    async def scenario():
        ctrl = connect(teleop)
        start = sim.tip_position()
        set_axis(ctrl, 0, 1.0)  # one message; the loop keeps moving with no more of them
        seen["started"] = teleop.running
        while len(steps) < 10:
            await asyncio.sleep(teleop.tick)
        seen["running"], seen["travelled"] = teleop.running, np.linalg.norm(sim.tip_position() - start)
        ctrl.set_trait("connected", False)
        while teleop.running:
            await asyncio.sleep(teleop.tick)

    loop.run_scenario(scenario())
    assert seen["started"] and seen["running"] and not teleop.running
    times = np.array([t for t, _ in steps])
    np.testing.assert_allclose(np.diff(times), teleop.tick, atol=1e-9)  # one step a tick, the stop included
    assert seen["travelled"] > 8 * teleop.tick * teleop.speed  # ten ticks of motion from one message
    tips = np.array([tip for _, tip in steps])
    assert np.linalg.norm(tips[-1] - tips[-2]) < 1e-5  # the last step, after the disconnect, stopped the robot
    q = sim.q
    assert teleop.step() is False
    np.testing.assert_array_equal(sim.q, q)
    teleop.close()


def test_the_widget_shows_the_state_the_views_follow(sim):
    with rcm_edu.Viewer() as viewer:
        teleop = rcm_edu.Teleop(sim, viewer=viewer, preview=CameraSpec(200, 100))
        before = teleop.image.value
        teleop.nudge([1, 0, 0])
        while teleop.step():
            pass
        assert teleop.image.value != before
        np.testing.assert_allclose(viewer.q, sim.q, atol=1e-9)
        state = teleop.status.value.split('data-state="')[1].split('"')[0]
        values = np.array(state.split(), dtype=float)
        np.testing.assert_allclose(values[:3], sim.q, atol=1e-8)
        np.testing.assert_allclose(values[3:], sim.link_pose(sim.tip_link)[:3, 3], atol=1e-8)  # PyBullet's tip link
        rcm = float(teleop.status.value.split('data-rcm="')[1].split('"')[0])  # PyBullet's needle axis
        assert 0 < rcm < 1e-6  # measured (not 0 by construction as from fk): PyBullet's float32 frames
        shown = teleop.status.value.split("needle to remote centre ")[1].split(" mm")[0]
        assert float(shown) == pytest.approx(1e3 * rcm, rel=0.06)
        assert 'data-moving="0"' in teleop.status.value
        iframe = teleop.widget.children[0].children[1].value
        assert viewer.url in iframe and 'width="400" height="200"' in iframe  # as large as the image beside it
        teleop.close()


def test_the_student_version_of_notebook_04b_runs_and_reports_its_three_open_exercises(tmp_path):
    import json
    from pathlib import Path

    import nbformat
    from nbclient import NotebookClient

    from rcm_edu.course import student_notebook

    source = Path(__file__).parent.parent / "notebooks" / "04b_teleop.ipynb"
    student = nbformat.from_dict(student_notebook(json.loads(source.read_text())))
    NotebookClient(student, timeout=120, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    reports = [o.get("data", {}).get("text/plain", "") for c in student.cells if c.cell_type == "code"
               for o in c.outputs]
    open_exercises = [r for r in reports if r.startswith("FAIL check_") and "not implemented yet" in r]
    assert len(open_exercises) == 3


class StandInApp:
    """What :func:`rcm_edu.teleop.attach` uses of a click app: sim, viewer, busy, refresh(), add_panel()."""

    def __init__(self, sim):
        import ipywidgets

        self.sim, self.viewer, self.busy = sim, None, False
        self.widget = ipywidgets.VBox([ipywidgets.HTML("the app")])
        self.frames = []

    def refresh(self):
        self.frames.append(self.sim.q)

    def add_panel(self, panel):
        self.widget.children = (*self.widget.children, panel.panel)


def test_attached_to_an_app_a_click_cancels_jogging_and_the_image_follows(sim):
    app = StandInApp(sim)
    teleop = tp.attach(app, tick=0.02)
    assert app.widget.children[-1] is teleop.panel

    loop = VirtualClockLoop()
    seen = {}

    async def scenario():
        ctrl = connect(teleop)
        set_axis(ctrl, 0, 1.0)  # jogging
        await asyncio.sleep(5 * teleop.tick)
        seen["jogging"], seen["q_jogged"] = teleop.running, sim.q
        app.busy = True  # a click starts its motion: the next step moves nothing and the loop ends
        await asyncio.sleep(teleop.tick)
        seen["ended"], seen["q_paused"] = not teleop.running, sim.q
        await asyncio.sleep(5 * teleop.tick)
        app.busy = False  # the click's motion has ended; the stick is still held
        await asyncio.sleep(5 * teleop.tick)
        seen["running_after"], seen["q_after"] = teleop.running, sim.q

    loop.run_scenario(scenario())
    assert seen["jogging"] and not np.allclose(seen["q_jogged"], sim.params.home)
    assert seen["ended"] and not seen["running_after"]
    q_paused = seen["q_paused"]
    np.testing.assert_array_equal(seen["q_after"], q_paused)  # no motion by itself after the click
    assert "jogging paused: the needle is moving to a click" in teleop.status.value
    assert len(app.frames) >= 1
    ctrl = teleop.controller
    for jitter in (1.0, 0.97, 0.99):  # the stick, still held, jitters: each new value wakes the loop
        set_axis(ctrl, 0, jitter)
        teleop.step()
    teleop.press("ArrowUp", repeat=True)  # and a key's auto-repeat
    teleop.step()
    np.testing.assert_array_equal(sim.q, q_paused)  # none of it resumes the jog: as attach() documents
    teleop.release("ArrowUp")
    set_axis(ctrl, 0, 0.0)
    teleop.step()  # released once ...
    set_axis(ctrl, 0, 1.0)
    teleop.step()  # ... and pushed again: jogs
    assert not np.array_equal(sim.q, q_paused)
    set_axis(ctrl, 0, 0.0)
    teleop.step()  # released: the robot stops and the app renders the frame a click will use
    np.testing.assert_array_equal(app.frames[-1], sim.q)
    with rcm_edu.RCMSim(camera=CAMERA) as other:  # the app builds a new sim (new targets)
        app.sim = other
        set_axis(ctrl, 1, -1.0)
        teleop.step()
        assert teleop.sim is other and not np.allclose(other.q, other.params.home)
        set_axis(ctrl, 1, 0.0)
        teleop.step()
    teleop.close()


def test_inside_the_click_app_a_click_cancels_jogging_and_reaches_its_target():
    from rcm_edu.app import ClickApp
    from rcm_edu.errors import NoSurfaceError
    from rcm_edu.pipeline import CLICK_TOLERANCE, centre_pixel

    app = ClickApp(viewer=False, camera=CameraSpec(320, 180), speed=math.inf, live=False)
    teleop = tp.attach(app, tick=0.02)
    assert app.widget.children[-1] is teleop.panel

    loop = VirtualClockLoop()
    seen = {}

    async def scenario():
        ctrl = connect(teleop)
        set_axis(ctrl, 1, -0.5)  # jog toward the image's top
        await asyncio.sleep(5 * teleop.tick)
        assert teleop.moving and teleop.running and not np.allclose(app.sim.q, app.sim.params.home)
        frame = app.frame  # the frame on screen, re-rendered while jogging
        assert frame.q[1] != app.sim.params.home[1]
        for body in app.sim.target_ids:
            try:
                u, v = centre_pixel(frame, body)
                break
            except NoSurfaceError:
                continue
        cam = frame.camera
        click = {"type": "click", "clientX": u + 0.5, "clientY": v + 0.5, "boundingRectLeft": 0.0,
                 "boundingRectTop": 0.0, "boundingRectWidth": cam.width, "boundingRectHeight": cam.height}
        seen["result"] = await app.handle_event(click)  # the stick is still held
        seen["q_after"], seen["ended"] = app.sim.q, not teleop.running
        await asyncio.sleep(5 * teleop.tick)
        seen["running_later"] = teleop.running

    loop.run_scenario(scenario())
    result = seen["result"]
    assert result.ok and result.error < CLICK_TOLERANCE, result.message
    assert seen["ended"] and not seen["running_later"]  # the jog gave way to the click and did not come back
    np.testing.assert_array_equal(app.sim.q, seen["q_after"])
    assert "jogging paused" in teleop.note
    teleop.close()
    app.close()


def penetration(box, p):
    """How deep the point ``p`` (world, m) lies inside ``box`` (its distance to the nearest face; < 0 outside)."""
    T = box.pose
    local = (np.asarray(p) - T[:3, 3]) @ T[:3, :3]
    return float(np.min(np.array(box.half_extents) - np.abs(local)))


def test_inside_the_click_app_jogging_stops_at_a_target_and_never_drives_the_needle_into_it():
    """The app turns robot-scene contacts off: the teleop itself must keep the tip out of the targets."""
    from rcm_edu.app import ClickApp
    from rcm_edu.pipeline import centre_pixel

    with ClickApp(viewer=False, camera=CameraSpec(320, 180), speed=math.inf, live=False) as app:
        teleop = tp.attach(app)
        sim = app.sim
        index = [t.name for t in sim.scene.targets].index("red box")
        box = sim.scene.targets[index]
        result = app.click(*centre_pixel(app.frame, sim.target_ids[index]))
        assert result.ok, result.message
        tip = sim.link_pose(sim.tip_link)[:3, 3]  # PyBullet's tip link, on the box's surface
        assert abs(penetration(box, tip)) < 1e-3
        for _ in range(10):  # 20 mm/s straight down for 0.5 s: 10 mm into the box without the check
            teleop.command([0.0, 0.0, -0.02], 0.05)
            assert penetration(box, sim.link_pose(sim.tip_link)[:3, 3]) < 1e-3
        assert teleop.note == f"the red box ({1e3 * jog.SCENE_CLEARANCE:g} mm clearance)"
        teleop.command([0.0, 0.0, 0.02], 0.25)  # away from the box: free
        up = sim.link_pose(sim.tip_link)[:3, 3]
        assert up[2] - tip[2] > 4e-3 and teleop.note == ""
        for _ in range(10):  # back down from 5 mm above: stops about SCENE_CLEARANCE short of the face
            teleop.command([0.0, 0.0, -0.02], 0.05)
        gap = -penetration(box, sim.link_pose(sim.tip_link)[:3, 3])
        assert 0.0 < gap < 3e-3 and "the red box" in teleop.note


def test_attached_to_an_app_every_entry_point_drives_the_apps_current_sim():
    from rcm_edu.app import ClickApp

    with ClickApp(viewer=False, camera=CameraSpec(320, 180), speed=math.inf, live=False) as app:
        teleop = tp.attach(app)
        old = app.sim
        app.new_targets()  # the app builds a new world and closes its old one
        assert old.closed and app.sim is not old
        home_tip = app.sim.tip_position()
        teleop.command([0.0, 0.01, 0.0], 0.2)  # command
        assert np.linalg.norm(app.sim.tip_position() - home_tip) > 1e-3
        teleop.home()  # home
        np.testing.assert_allclose(app.sim.tip_position(), home_tip, atol=1e-4)
        app.new_targets()
        teleop.command_joints([0.2, 0.0, 0.0], 0.2)
        moved = app.sim.q
        app.new_targets()
        np.testing.assert_allclose(app.sim.q, moved, atol=1e-9)  # the new world starts where the robot was
        teleop.home_button.click()  # the home button: plans from the new sim's pose, then the loop plays it
        while teleop.step():
            pass
        np.testing.assert_allclose(app.sim.tip_position(), home_tip, atol=1e-4)
        app.new_targets()
        teleop.plan_home()  # plan_home from the current world, not the closed one
        assert teleop.sim is app.sim


def pybullet_q(sim):
    """The joint values exactly as PyBullet reports them (``sim.q`` reads a joint just past a limit as at it)."""
    states = pybullet.getJointStates(sim.robot_id, sim.joint_indices, physicsClientId=sim.client)
    return np.array([s[0] for s in states])


def jog_into_the_vertical_needle(teleop):
    """Yaw while tilting down until the position servo leaves theta2 past its lower limit; by how much (rad)."""
    sim = teleop.sim
    sim.reset([-2.4, -1.4, 0.1348])
    lowest = sim.params.theta2_limits[0]
    for _ in range(40):
        teleop.command_joints([0.2, -0.25, 0.0], 0.05)
        past = lowest - pybullet_q(sim)[1]
        if past > 1e-7:
            return past
    pytest.fail("the jog never took theta2 past its limit: nothing to test")


def click_the_table(app):
    """Click the table pixel nearest the image centre."""
    frame = app.frame
    rows, cols = np.nonzero(frame.seg == app.sim.table_id)
    nearest = np.argmin(np.hypot(cols - frame.camera.width / 2, rows - frame.camera.height / 2))
    return app.click(cols[nearest], rows[nearest])


ACTIONS_AFTER_THE_JOG = {
    "click the table": lambda app, teleop: click_the_table(app),
    "app home": lambda app, teleop: app.home(),
    "new targets, then home": lambda app, teleop: (app.new_targets(), app.home())[1],
    "teleop home": lambda app, teleop: teleop.home(),
    "view and move_tip_to": lambda app, teleop: (app.refresh(), app.sim.move_tip_to([-0.1, 0.0, 0.1]))[1],
}


@pytest.mark.parametrize("action", ACTIONS_AFTER_THE_JOG)
def test_a_jog_that_stops_theta2_just_past_its_limit_leaves_every_motion_available(action):
    """Issue 13: PyBullet's servo left theta2 1.16 microradians past -90 deg, and every later click and home was
    refused; motions start from the measured pose clamped into the limits (within ``sim.LIMIT_TOLERANCE``)."""
    from rcm_edu.app import ClickApp
    from rcm_edu.sim import LIMIT_TOLERANCE

    with ClickApp(viewer=False, camera=CameraSpec(320, 180), speed=math.inf, live=False) as app:
        teleop = tp.attach(app)
        past = jog_into_the_vertical_needle(teleop)
        assert past <= LIMIT_TOLERANCE[1] / 10  # what the servo leaves: microradians
        assert app.sim.q[1] == app.sim.params.theta2_limits[0]  # read as at the limit, not past it
        result = ACTIONS_AFTER_THE_JOG[action](app, teleop)
        if hasattr(result, "ok"):
            assert result.ok, result.message
        assert np.linalg.norm(app.sim.q - [-2.4, -np.pi / 2, 0.1348]) > 0.01  # it moved away
        teleop.close()


def test_a_jog_that_retracts_d_just_past_its_limit_reads_as_at_it_and_the_next_move_runs():
    """d's tolerance is in metres and tight (``sim.LIMIT_TOLERANCE[2]``), yet still above what the servo leaves
    when a retraction stops at d's lower limit (tens of nanometres), so the next plan starts from the limit."""
    from rcm_edu.sim import LIMIT_TOLERANCE, RCMSim

    with RCMSim(camera=CameraSpec(160, 90)) as sim:
        teleop = tp.Teleop(sim, preview=None)
        sim.reset([0.3, -0.5, 0.25])
        low = sim.params.d_limits[0]
        for _ in range(100):
            teleop.command_joints([0.0, 0.0, -0.1], 0.05)
        past = low - pybullet_q(sim)[2]
        assert 0.0 < past <= LIMIT_TOLERANCE[2] / 10, past
        assert sim.q[2] == low
        result = sim.move_tip_to([-0.1, 0.0, 0.1])
        assert result.ok, result.message
        teleop.close()


def button(teleop, label):
    return next(b for b in teleop.buttons.children if b.description == label)


@pytest.mark.parametrize("step_wall_time", [0.0, 0.5])
def test_clicks_on_a_button_add_up_to_their_documented_distance_however_long_a_step_takes(sim, step_wall_time):
    """Four clicks on "→", 0.2 s apart, each while the one before still jogs: 4 x NUDGE_TIME at 20 mm/s = 20 mm
    of tip path (PyBullet's tip link), whether a step takes no wall time or 0.5 s (a render on a busy machine)."""
    teleop = rcm_edu.Teleop(sim, preview=None)
    loop = VirtualClockLoop()
    tips = [sim.tip_position()]

    def slow_views(t):  # a listener that takes wall time, as the app's render does
        loop.now += step_wall_time
        tips.append(sim.tip_position())

    teleop.on_motion(slow_views)

    async def scenario():
        for _ in range(4):
            button(teleop, "\u2192").click()
            await asyncio.sleep(0.2)
        while teleop.moving:
            await asyncio.sleep(0.05)

    loop.run_scenario(scenario(), teleop)
    tol = rcm_edu.control.SPEC.tolerance
    path = np.linalg.norm(np.diff(tips, axis=0), axis=1).sum()
    assert path == pytest.approx(4 * tp.NUDGE_TIME * teleop.speed, abs=tol)
    # Image right at home is -theta1: the tip ran along the horizontal circle about the z axis, that far.
    arc, off_radius, off_height = arc_about_the_z_axis(tips[0], tips[-1])
    assert arc == pytest.approx(path, abs=tol) and max(abs(off_radius), abs(off_height)) < tol
    assert tips[-1][1] > tips[0][1]


def test_button_jogging_waits_at_most_its_queue_limit_and_says_when_a_click_is_ignored(sim, teleop):
    clicks = int(round(tp.NUDGE_QUEUE_LIMIT / tp.NUDGE_TIME))
    for _ in range(clicks + 2):  # no event loop runs here: the clicks wait for step()
        button(teleop, "\u2192").click()
    assert teleop.note.startswith(f"click ignored: {tp.NUDGE_QUEUE_LIMIT:.2f} s of button jogging still to go")
    tips = [sim.tip_position()]
    while teleop.step():
        tips.append(sim.tip_position())
    tips.append(sim.tip_position())
    path = np.linalg.norm(np.diff(tips, axis=0), axis=1).sum()
    assert path == pytest.approx(tp.NUDGE_QUEUE_LIMIT * teleop.speed, abs=rcm_edu.control.SPEC.tolerance)


class SlowApp(StandInApp):
    """A stand-in app whose camera render takes ``render_time`` s of the virtual wall clock of ``loop``, as a
    1280x720 frame does on a busy 2-core machine."""

    def __init__(self, sim, loop, render_time):
        super().__init__(sim)
        self.loop, self.render_time = loop, render_time

    def refresh(self):
        super().refresh()
        self.loop.now += self.render_time


def test_a_key_held_inside_a_slow_app_jogs_about_as_long_as_it_is_held(sim, monkeypatch):
    """Holding "→" for 1.5 s moved the tip 3 mm in the app (every step re-rendered its camera); the renders now
    leave time for the loop to catch up, so the tip moves ``speed x 1.5 s`` less at most one render's time.
    Every clock the teleop reads is the virtual one."""
    loop = VirtualClockLoop()
    monkeypatch.setattr(tp, "time", types.SimpleNamespace(monotonic=loop.time, perf_counter=loop.time))
    app = SlowApp(sim, loop, render_time=0.5)
    teleop = tp.attach(app)
    hold, repeat = 1.5, 0.03  # the browser's auto-repeat sends a keydown every 30 ms
    start = sim.tip_position()

    async def scenario():
        for k in range(int(hold / repeat)):
            loop.call_at(k * repeat, teleop.press, "ArrowRight", k > 0)  # then the browser's auto-repeat
        loop.call_at(hold, teleop.release, "ArrowRight")
        await asyncio.sleep(hold + 0.1)
        while teleop.moving:
            await asyncio.sleep(0.05)

    loop.run_scenario(scenario(), teleop)
    tol = rcm_edu.control.SPEC.tolerance
    arc, off_radius, off_height = arc_about_the_z_axis(start, sim.tip_position())  # at home: right is a yaw
    assert max(abs(off_radius), abs(off_height)) < tol
    shortest, longest = teleop.speed * (hold - app.render_time - teleop.tick), teleop.speed * (hold + teleop.tick)
    assert shortest - tol <= arc <= longest + tol, arc
    assert len(app.frames) >= 2  # the image followed the jog


def test_after_a_click_in_the_app_a_button_or_a_key_pressed_anew_jogs_at_once(sim):
    """A click's motion pauses the teleop and inputs held through it wait for a release; new input does not:
    a button click jogs its NUDGE_TIME (it moved nothing before), a key pressed anew moves the tip."""
    app = StandInApp(sim)
    teleop = tp.attach(app)
    teleop.press("ArrowLeft")  # held through the click's motion
    app.busy = True
    assert teleop.step() is False and "jogging paused" in teleop.note
    app.busy = False
    teleop.press("ArrowLeft", repeat=True)
    assert teleop.step() is False  # its auto-repeat does not resume the jog
    teleop.release("ArrowLeft")
    tips = [sim.tip_position()]
    button(teleop, "\u2192").click()
    while teleop.step():
        tips.append(sim.tip_position())
    tips.append(sim.tip_position())
    path = np.linalg.norm(np.diff(tips, axis=0), axis=1).sum()
    assert path == pytest.approx(tp.NUDGE_TIME * teleop.speed, abs=rcm_edu.control.SPEC.tolerance)
    app.busy = True
    teleop.step()
    app.busy = False
    before = sim.tip_position()
    teleop.press("ArrowRight")  # a new press
    assert teleop.step() is True
    assert np.linalg.norm(sim.tip_position() - before) > 0.5 * teleop.tick * teleop.speed
    teleop.close()


def test_after_a_click_in_the_app_a_button_jogs_at_once_but_a_stick_held_through_it_stays_ignored(sim):
    """The click's nudge is new input and jogs its NUDGE_TIME; the stick held through the pause adds nothing to it
    and does not resume when the nudge ends, until it has read zero once (attach()'s policy). Simulated time:
    each step jogs ``tick`` s, no wall clock."""
    app = StandInApp(sim)
    teleop = tp.attach(app)
    ctrl = connect(teleop)
    set_axis(ctrl, 0, 1.0)  # the stick pushed right, held from here on
    assert teleop.step() is True
    app.busy = True  # a click in the app: jogging pauses
    assert teleop.step() is False and "jogging paused" in teleop.note
    app.busy = False
    q_paused = sim.q
    assert teleop.step() is False  # the held stick is ignored
    np.testing.assert_array_equal(sim.q, q_paused)
    tips = [sim.tip_position()]
    button(teleop, "\u2193").click()  # down: a direction the stick does not push
    for _ in range(round(10 * tp.NUDGE_TIME / teleop.tick)):  # bounded: the nudge lasts NUDGE_TIME / tick steps
        moving = teleop.step()
        tips.append(sim.tip_position())
        if not moving:
            break
    assert not moving, "the jog went on after the nudge: the held stick resumed"
    path = np.linalg.norm(np.diff(tips, axis=0), axis=1).sum()
    assert path == pytest.approx(tp.NUDGE_TIME * teleop.speed, abs=rcm_edu.control.SPEC.tolerance)
    q_nudged = sim.q
    assert teleop.step() is False  # the stick, still held, still ignored
    np.testing.assert_array_equal(sim.q, q_nudged)
    set_axis(ctrl, 0, 0.0)
    assert teleop.step() is False  # released once ...
    set_axis(ctrl, 0, 1.0)
    assert teleop.step() is True  # ... and pushed again: jogs
    assert not np.array_equal(sim.q, q_nudged)
    teleop.close()


# --- the stepper alone (rcm_edu.jog): no widgets, oracles from PyBullet, the limits and the exact scene -----------


def test_the_stepper_module_imports_no_widget_library():
    import subprocess
    import sys

    code = "import sys, rcm_edu.jog; print(sorted({'ipywidgets', 'ipyevents', 'meshcat'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_a_step_moves_pybullets_tip_by_v_dt_and_its_needle_through_the_remote_centre(sim):
    """Seeded poses away from the vertical needle and the table, seeded velocities under the speed limit: the tip link
    moves by ``v dt`` (to the servo's lag), the needle axis of PyBullet's link stays on the remote centre."""
    rng = np.random.default_rng(15)
    stepper = jog.JogStepper(sim)
    lim = sim.params.limits
    checked = 0
    for _ in range(60):  # bounded: a stepper that limits every step fails below, it does not hang
        q0 = rng.uniform(lim[:, 0] + [0.2, 0.3, 0.1], lim[:, 1] - [0.2, 0.1, 0.1])
        if sim.params.l1 + q0[2] * np.sin(q0[1]) < 0.03:  # the tip near the table: the floor would cut the step
            continue
        sim.reset(q0)
        v = 0.02 * rng.uniform(-1, 1, 3)
        stepper.step(v, 0.05)  # from rest: the servo's start-up
        before = sim.link_pose(sim.tip_link)[:3, 3]
        result = stepper.step(v, 0.05)
        T_tip = sim.link_pose(sim.tip_link)
        if result.limited:  # a target in the way: not this test's subject
            continue
        assert result.ok and result.message == "" and result.damping == 0.0
        np.testing.assert_allclose(T_tip[:3, 3] - before, v * 0.05, atol=2e-5)  # the servo's lag: microns
        assert rcm_edu.axis_distance_to_remote_centre(T_tip) < 1e-7
        np.testing.assert_array_equal(result.q, sim.q)
        np.testing.assert_allclose(result.q_ref, sim.q, atol=1e-5)
        checked += 1
    assert checked >= 20  # of the 60 seeded poses, most are free steps


@pytest.mark.parametrize(("joint", "side"), [(1, 0), (1, 1), (2, 0), (2, 1)])
def test_a_step_into_a_joint_limit_stops_on_it_and_the_next_is_refused_naming_the_limit(sim, joint, side):
    lim = sim.params.limits
    q0 = np.array([0.3, -0.5, 0.25])  # the tip at least 50 mm above the table
    inside = 0.005 if joint == 1 else 0.001  # rad or m: less than one step toward the limit goes
    q0[joint] = lim[joint, side] + (inside if side == 0 else -inside)
    sim.reset(q0)
    stepper = jog.JogStepper(sim)
    qd = np.zeros(3)
    qd[joint] = (0.15 if joint == 1 else 0.03) * (-1 if side == 0 else 1)  # 7.5 mrad or 1.5 mm a step, under 50 mm/s
    bound = lim[joint, side]
    shown = f"{math.degrees(bound):.1f} deg" if joint < 2 else f"{1e3 * bound:.0f} mm"
    note = f"{['theta1', 'theta2', 'd'][joint]} stopped at its {['lower', 'upper'][side]} limit {shown}"
    first = stepper.step_joints(qd, 0.05)
    assert first.ok and note in first.message  # shortened: it stopped on the limit
    assert first.q_ref[joint] == bound
    moved_to = sim.q
    assert abs(moved_to[joint] - bound) < 1e-5
    refused = stepper.step_joints(qd, 0.05)
    assert not refused.ok and note in refused.message
    np.testing.assert_allclose(sim.q, moved_to, atol=1e-6)  # nothing moved
    away = stepper.step_joints(-qd, 0.05)
    assert away.ok and away.message == "" and abs(sim.q[joint] - bound) > 1e-3


def test_a_blocked_stepper_refuses_every_step_and_runs_no_physics(sim):
    reason = ["the needle is moving to a click"]
    stepper = jog.JogStepper(sim, blocked=lambda: reason[0])
    sim.reset([0.5, -0.7, 0.3])
    q = sim.q
    stepper.plan_home()
    for result in (stepper.step([0.01, 0.0, 0.0], 0.05), stepper.step_joints([0.1, 0.0, 0.0], 0.05),
                   stepper.play_home(0.05)):
        assert not result.ok and result.message == "jogging paused: the needle is moving to a click"
        assert not result.qd.any()
    np.testing.assert_array_equal(sim.q, q)  # not one physics step ran
    assert not stepper.homing  # the way home is dropped: a click cancels jogging
    reason[0] = None
    assert stepper.step([0.01, 0.0, 0.0], 0.05).ok and not np.array_equal(sim.q, q)


def test_the_stepper_goes_home_under_physics_and_says_so(sim):
    sim.reset([0.8, -0.6, 0.3])
    result = jog.JogStepper(sim).home(0.05)
    assert result.ok and result.message == "home"
    np.testing.assert_allclose(pybullet_q(sim), sim.params.home, atol=1e-5)  # PyBullet's joint states


def test_a_stepper_that_follows_a_getter_jogs_the_current_sim_from_its_pose(sim):
    current = [sim]
    stepper = jog.JogStepper(sim)
    stepper.follow(lambda: current[0])
    with rcm_edu.RCMSim(camera=CAMERA) as other:
        other.reset([0.4, -0.9, 0.22])
        current[0] = other
        before = other.link_pose(other.tip_link)[:3, 3]
        q_sim = sim.q
        result = stepper.step([0.0, 0.0, 0.01], 0.1)  # 1 mm up, in the new world
        assert stepper.sim is other and result.ok
        np.testing.assert_allclose(other.link_pose(other.tip_link)[:3, 3] - before, [0.0, 0.0, 1e-3], atol=2e-5)
        np.testing.assert_array_equal(sim.q, q_sim)  # the old world is left alone


@pytest.mark.parametrize("target", range(5))
def test_inserting_toward_a_target_stops_short_of_its_exact_surface_and_is_refused_there(target):
    """The needle aimed at a target's centre, its tip 6 mm before the surface the exact caster of tests/oracles.py
    finds on that line: 12 steps of 1 mm inward never reach it (PyBullet's tip link), the tip stops within a few
    millimetres of it, and the steps that can no longer move are refused naming the target."""
    with rcm_edu.RCMSim(camera=CAMERA) as sim:
        sim.set_robot_collisions(False)  # as in the click app: only the stepper keeps the needle out
        shape = sim.scene.targets[target]
        rc = np.array([0.0, 0.0, sim.params.l1])
        direction = np.array(shape.center) - rc
        direction /= np.linalg.norm(direction)
        t_surface, who = ray_hits(sim.scene, rc, direction[None])
        assert who[0] == target + 1, "another shape lies before the target on this line"
        sim.reset(rcm_edu.ik(rc + (t_surface[0] - 0.006) * direction, sim.params))
        stepper = jog.JogStepper(sim)
        results, gaps = [], []
        for _ in range(12):
            results.append(stepper.step(0.02 * direction, 0.05))
            tip = sim.link_pose(sim.tip_link)[:3, 3]
            gaps.append(t_surface[0] - np.linalg.norm(tip - rc))  # along the needle's line, to the exact surface
        assert min(gaps) > 0.0  # never on or in the target
        assert gaps[-1] < jog.SCENE_CLEARANCE + 2e-3
        note = f"the {shape.name} ({1e3 * jog.SCENE_CLEARANCE:g} mm clearance)"
        assert not results[-1].ok and results[-1].message == note
        assert results[0].ok and results[0].message == ""
        back = stepper.step(-0.02 * direction, 0.05)
        assert back.ok and back.message == ""


def test_attached_to_a_busy_app_command_and_home_are_refused_and_move_nothing(sim):
    """A click's motion owns the robot: the teleop's own entry points give way too, not only its loop."""
    app = StandInApp(sim)
    teleop = tp.attach(app)
    sim.reset([0.5, -0.7, 0.3])
    q = sim.q
    app.busy = True
    np.testing.assert_array_equal(teleop.command([0.0, 0.01, 0.0], 0.05), q)
    assert not teleop.last.ok and teleop.note == "jogging paused: the needle is moving to a click"
    teleop.command_joints([0.2, 0.0, 0.0], 0.05)
    assert not teleop.last.ok
    np.testing.assert_array_equal(teleop.home(), q)
    assert teleop.note == "jogging paused: the needle is moving to a click"
    np.testing.assert_array_equal(sim.q, q)  # not one physics step
    app.busy = False
    teleop.command([0.0, 0.01, 0.0], 0.05)
    assert teleop.last.ok and not np.array_equal(sim.q, q)
    teleop.close()
