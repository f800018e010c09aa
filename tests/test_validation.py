"""Bad input everywhere: every public entry point answers a wrong type or value with the package's error.

The contract (``rcm_edu.validation``): a wrong type raises ``InputTypeError`` (an ``InputError`` and a
``TypeError``), a wrong value ``InputError``; both are ``ValueError``\\ s, and the message names the
argument. Never a raw numpy, PyBullet or Python ``TypeError``/``AttributeError``/``IndexError``/
``OverflowError``, never a silent NaN, never a string, bool or complex number taken for a number.

The table below covers every name of ``rcm_edu.__all__`` and the public methods of ``ClickApp``,
``Teleop``, ``RCMSim``, ``RobotModel``, ``Viewer``, ``Frame`` and ``PinholeCamera``
(``test_the_table_covers_every_public_name`` checks that it does); hypothesis adds random junk for
the pure functions. One sim, app, teleop and viewer serve the whole module.
"""

import asyncio
import html
import inspect
import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rcm_edu
from rcm_edu import (
    CameraSpec,
    ClickApp,
    Frame,
    LearnedIK,
    PinholeCamera,
    RCMParams,
    RCMSim,
    RobotModel,
    Teleop,
    Viewer,
    axis_distance_to_remote_centre,
    camera_pose,
    control,
    fk,
    ik,
    jacobian,
    linearize_depth,
    pixel_to_world,
    tip_position,
    validation,
)
from rcm_edu.errors import ClosedError, InputError, InputTypeError, SimClosedError, UnreachableError
from rcm_edu.frustum import pinhole_from_projection, projection_matrix, view_matrix
from rcm_edu.jog import JogStepper, camera_velocity, damping
from rcm_edu.pipeline import centre_pixel, css_to_pixel
from rcm_edu.scene import cast_rays
from rcm_edu.teleop import attach

P = RCMParams()
HOME = list(P.home)
T_HOME = camera_pose(P.home)
SMALL = CameraSpec(160, 90)
CAM = PinholeCamera.from_spec(SMALL)
TARGET = [-0.12, 0.02, 0.1]  # a reachable tip target, m

# --- bad values, by what the argument is --------------------------------------------------------

NAN, INF = math.nan, math.inf
#: Never a real number: the wrong type.
NOT_REAL = ["0.3", b"1", True, np.bool_(False), None, 1 + 0j, 0.5 + 1j, [0.3], (0.3,), {}, object()]
#: Real numbers that no finite quantity can be.
NOT_FINITE = [NAN, INF, -INF, 10**400]
#: Wrong for a finite real scalar.
BAD_REAL = NOT_REAL + NOT_FINITE
#: Wrong for a positive real scalar (also every BAD_REAL).
BAD_POSITIVE = BAD_REAL + [0.0, -1.0]
#: Wrong for an integer.
BAD_INT = ["1", True, 1.0, 2.5, None, 1 + 0j, NAN, INF, [1], object()]
#: Wrong for an array of real numbers of shape (..., 3).
BAD_VECTOR = [
    "x", ["1", "2", "3"], True, [True, False, True], None, [None, 0.0, 0.0], [0.1 + 0.5j, 0.0, 0.1],
    np.array([1j, 0, 0]), [NAN, 0.0, 0.1], [0.0, INF, 0.1], [10**400, 0.0, 0.0], [0.1, 0.2], [], 0.3,
    [[0.1, 0.2, 0.3], [0.1, 0.2]], {"x": 1}, object(),
]
#: Wrong for one pose (4, 4).
BAD_POSE = ["x", None, True, np.eye(3), np.zeros(4), np.full((4, 4), NAN), np.eye(4) * (1 + 1j), [[1, 2], [3]],
            np.eye(4).astype(str), object()]
#: Wrong for a rcm_edu object argument (RCMParams, PinholeCamera, Scene, ...).
BAD_OBJECT = ["x", 1, 0.5, True, [1, 2, 3], object()]
#: Wrong for an image size in pixels (the first four are out of range, the rest the wrong type).
BAD_SIZE = [0, -1, 4097, 10**6, 640.0, 640.5, "640", True, None, NAN]


def optional(values):
    """The bad values of an argument whose default is None (None is not bad there)."""
    return [v for v in values if v is not None]


GOOD_EVENT = {"type": "click", "clientX": 50.0, "clientY": 40.0, "boundingRectLeft": 0.0, "boundingRectTop": 0.0,
              "boundingRectWidth": 160.0, "boundingRectHeight": 90.0}


@pytest.fixture(scope="module")
def world():
    """One sim, app, teleop, model and viewer for the module's bad calls (none of them moves anything)."""
    sim = RCMSim(camera=SMALL, seed=3)
    app = ClickApp(camera=SMALL, viewer=False, speed=math.inf, live=False)
    teleop = Teleop(sim, preview=None)
    model = RobotModel()
    viewer = Viewer(camera=SMALL)
    frame = sim.render()
    yield {"sim": sim, "app": app, "teleop": teleop, "model": model, "viewer": viewer, "frame": frame}
    teleop.close()
    app.close()
    viewer.close()
    model.close()
    sim.close()


def run_rows(method):
    """The table's rows of ``RCMSim.run`` or ``RCMSim.run_steps``, which take the same arguments."""
    good = object()  # stands for a valid trajectory or controller (None is one of the bad values)

    def run(w, trajectory=good, controller=good, **kwargs):
        trajectory = control.quintic(HOME, HOME, 0.01) if trajectory is good else trajectory
        controller = control.BuiltinPosition() if controller is good else controller
        return getattr(w["sim"], method)(trajectory, controller, **kwargs)

    return [
        (f"RCMSim.{method}(trajectory)", "trajectory", BAD_OBJECT + [None], lambda w, x: run(w, trajectory=x)),
        (f"RCMSim.{method}(controller)", "controller", BAD_OBJECT + [None], lambda w, x: run(w, controller=x)),
        (f"RCMSim.{method}(hold)", "hold", BAD_REAL + [-1.0, 1e7], lambda w, x: run(w, hold=x)),
        (f"RCMSim.{method}(trajectory.duration)", "trajectory.duration", [3600.0, 60.1],
         lambda w, x: run(w, trajectory=control.quintic(HOME, HOME, x))),
        (f"RCMSim.{method}(time_step)", "time_step", BAD_POSITIVE + [1e-9, 0.1], lambda w, x: run(w, time_step=x)),
        (f"RCMSim.{method}(effort_limits)", "effort_limits", optional(BAD_VECTOR),
         lambda w, x: run(w, effort_limits=x)),
    ]


def frame_args(**changes):
    """Frame(...) arguments of a consistent 160x90 frame, some replaced."""
    h, w = CAM.height, CAM.width
    args = {"rgb": np.zeros((h, w, 3), np.uint8), "depth": np.full((h, w), 0.5), "seg": np.zeros((h, w), np.int32),
            "camera": CAM, "T_world_cam": T_HOME, "q": HOME}
    return {**args, **changes}


# The table: (label, the argument's name as the message must say it, bad values, call(world, value)).
CASES = [
    # --- rcm_edu.__all__: the pure layer
    ("RCMParams(l1)", "l1", BAD_REAL + [-0.1], lambda w, x: RCMParams(l1=x)),
    ("RCMParams(a)", "a", BAD_REAL + [-0.1], lambda w, x: RCMParams(a=x)),
    ("RCMParams(b)", "b", BAD_REAL, lambda w, x: RCMParams(b=x)),
    ("RCMParams(theta2_limits)", "theta2_limits", ["ab", 1.0, None, (NAN, 0.0), (0.0, "1"), (-1.0, -2.0), (1j, 0)],
     lambda w, x: RCMParams(theta2_limits=x)),
    ("RCMParams(d_limits)", "d_limits", [(0.0, 0.4), (0.1,), (0.1, INF), ("0.1", 0.4), None],
     lambda w, x: RCMParams(d_limits=x)),
    ("RCMParams(link_lengths)", "link_lengths", [(0.2,), "ab", None, (0.2, NAN), (0.2, "0.1"), (0.2, 1j)],
     lambda w, x: RCMParams(link_lengths=x)),
    ("RCMParams(home)", "home", BAD_VECTOR, lambda w, x: RCMParams(home=x)),
    ("RCMParams.check_q(q)", "q", BAD_VECTOR, lambda w, x: P.check_q(x)),
    ("RCMParams.check_q(tol)", "tol", BAD_REAL + [-1.0], lambda w, x: P.check_q(HOME, tol=x)),
    ("CameraSpec(width)", "width", BAD_SIZE, lambda w, x: CameraSpec(x, 360)),
    ("CameraSpec(height)", "height", BAD_SIZE, lambda w, x: CameraSpec(640, x)),
    ("CameraSpec(fov_x_deg)", "fov_x_deg", BAD_POSITIVE + [180.0], lambda w, x: CameraSpec(fov_x_deg=x)),
    ("CameraSpec(near)", "near", BAD_POSITIVE, lambda w, x: CameraSpec(near=x)),
    ("CameraSpec(far)", "far", BAD_POSITIVE, lambda w, x: CameraSpec(far=x)),
    ("PinholeCamera(width)", "width", BAD_SIZE, lambda w, x: PinholeCamera(x, 480, 500.0, 500.0, 319.5, 239.5)),
    ("PinholeCamera(height)", "height", BAD_SIZE, lambda w, x: PinholeCamera(640, x, 500.0, 500.0, 319.5, 239.5)),
    ("PinholeCamera(fx)", "fx", BAD_POSITIVE, lambda w, x: PinholeCamera(640, 480, x, 500.0, 319.5, 239.5)),
    ("PinholeCamera(cy)", "cy", BAD_REAL, lambda w, x: PinholeCamera(640, 480, 500.0, 500.0, 319.5, x)),
    ("PinholeCamera(far)", "far", BAD_POSITIVE, lambda w, x: PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5,
                                                                        far=x)),
    ("PinholeCamera.from_fov(width)", "width", BAD_SIZE, lambda w, x: PinholeCamera.from_fov(x, 240, 45.0)),
    ("PinholeCamera.from_fov(fov)", "fov_deg", BAD_POSITIVE + [180.0],
     lambda w, x: PinholeCamera.from_fov(320, 240, x)),
    ("PinholeCamera.from_spec(spec)", "spec", BAD_OBJECT + [CAM], lambda w, x: PinholeCamera.from_spec(x)),
    ("PinholeCamera.pixel_to_image(u)", "u", ["x", None, True, [1j], [NAN], [1.0, 2.0, 3.0]],
     lambda w, x: CAM.pixel_to_image(x, [1.0, 2.0])),
    ("PinholeCamera.pixel_to_camera(depth)", "depth", ["x", None, 1j, NAN, 0.0, -0.1, [0.1, 0.2, 0.3]],
     lambda w, x: CAM.pixel_to_camera([1.0, 2.0], [3.0, 4.0], x)),
    ("PinholeCamera.camera_to_pixel(p_cam)", "p_cam", BAD_VECTOR + [[0.0, 0.0, -1.0]],
     lambda w, x: CAM.camera_to_pixel(x)),
    ("PinholeCamera.contains(u)", "u", ["x", None, 1j, [1.0, 2.0, 3.0]], lambda w, x: CAM.contains(x, [1.0, 2.0])),
    ("fk(q)", "q", BAD_VECTOR, lambda w, x: fk(x)),
    ("fk(params)", "params", BAD_OBJECT, lambda w, x: fk(HOME, x)),
    ("tip_position(q)", "q", BAD_VECTOR, lambda w, x: tip_position(x)),
    ("tip_position(params)", "params", BAD_OBJECT, lambda w, x: tip_position(HOME, params=x)),
    ("jacobian(q)", "q", BAD_VECTOR, lambda w, x: jacobian(x)),
    ("jacobian(params)", "params", BAD_OBJECT, lambda w, x: jacobian(HOME, x)),
    ("camera_pose(q)", "q", BAD_VECTOR, lambda w, x: camera_pose(x)),
    ("camera_pose(params)", "params", BAD_OBJECT, lambda w, x: camera_pose(HOME, x)),
    ("ik(p)", "p", BAD_VECTOR, lambda w, x: ik(x)),
    ("ik(params)", "params", BAD_OBJECT, lambda w, x: ik(TARGET, params=x)),
    ("ik(q_ref)", "q_ref", optional(BAD_VECTOR), lambda w, x: ik(TARGET, q_ref=x)),
    ("axis_distance_to_remote_centre(T_world_C)", "T_world_C", BAD_POSE,
     lambda w, x: axis_distance_to_remote_centre(x)),
    ("axis_distance_to_remote_centre(params)", "params", BAD_OBJECT,
     lambda w, x: axis_distance_to_remote_centre(fk(HOME), x)),
    ("linearize_depth(buffer)", "buffer", ["x", None, True, [1j], [NAN], [1.5], [-0.1]],
     lambda w, x: linearize_depth(x, 0.01, 2.0)),
    ("linearize_depth(near)", "near", BAD_POSITIVE, lambda w, x: linearize_depth([0.5], x, 2.0)),
    ("linearize_depth(far)", "far", BAD_POSITIVE, lambda w, x: linearize_depth([0.5], 0.01, x)),
    ("pixel_to_world(u)", "u", ["x", None, True, 1j, NAN, INF, [1.0, 2.0, 3.0]],
     lambda w, x: pixel_to_world(x, [2.0, 3.0], 0.3, CAM, T_HOME)),
    ("pixel_to_world(depth)", "depth", ["0.3", None, 1j, NAN, 0.0, -0.3],
     lambda w, x: pixel_to_world(1, 2, x, CAM, T_HOME)),
    ("pixel_to_world(camera)", "camera", BAD_OBJECT + [None, SMALL], lambda w, x: pixel_to_world(1, 2, 0.3, x, T_HOME)),
    ("pixel_to_world(T_world_cam)", "T_world_cam", BAD_POSE, lambda w, x: pixel_to_world(1, 2, 0.3, CAM, x)),
    # --- LearnedIK
    ("LearnedIK(params)", "params", BAD_OBJECT, lambda w, x: LearnedIK(params=x)),
    ("LearnedIK(hidden_layer_sizes)", "hidden_layer_sizes", ["64", 64, (64.0,), (0,), (True,), ()],
     lambda w, x: LearnedIK(hidden_layer_sizes=x)),
    ("LearnedIK(max_iter)", "max_iter", BAD_INT + [0, 10**9], lambda w, x: LearnedIK(max_iter=x)),
    ("LearnedIK(encode_theta1)", "encode_theta1", ["yes", 1, None], lambda w, x: LearnedIK(encode_theta1=x)),
    ("LearnedIK(random_state)", "random_state", BAD_INT, lambda w, x: LearnedIK(random_state=x)),
    ("LearnedIK.fit(train)", "Dataset", BAD_OBJECT + [None], lambda w, x: LearnedIK().fit(x)),
    # --- Frame
    ("Frame(camera)", "camera", BAD_OBJECT + [SMALL], lambda w, x: Frame(**frame_args(camera=x))),
    ("Frame(depth)", "depth", ["x", None, np.full((90, 160), NAN), np.zeros((10, 10)), np.full((90, 160), 1j)],
     lambda w, x: Frame(**frame_args(depth=x))),
    ("Frame(rgb)", "rgb", [np.zeros((90, 160, 3), float), np.zeros((90, 160)), "x"],
     lambda w, x: Frame(**frame_args(rgb=x))),
    ("Frame(T_world_cam)", "T_world_cam", BAD_POSE, lambda w, x: Frame(**frame_args(T_world_cam=x))),
    ("Frame(q)", "q", BAD_VECTOR, lambda w, x: Frame(**frame_args(q=x))),
    ("Frame.pixel_to_world(u)", "u", ["10", None, True, 1j, [1.0, 2.0, 3.0]],
     lambda w, x: w["frame"].pixel_to_world(x, [45.0, 46.0])),
    ("Frame.world_to_pixel(p_world)", "p_world", BAD_VECTOR, lambda w, x: w["frame"].world_to_pixel(x)),
    ("Frame.point_cloud(step)", "step", BAD_INT + [0, -2], lambda w, x: w["frame"].point_cloud(x)),
    # --- RCMSim
    ("RCMSim(params)", "params", BAD_OBJECT, lambda w, x: RCMSim(params=x)),
    ("RCMSim(camera)", "camera", BAD_OBJECT, lambda w, x: RCMSim(camera=x)),
    ("RCMSim(seed)", "seed", BAD_INT, lambda w, x: RCMSim(camera=SMALL, seed=x)),
    ("RCMSim(scene)", "scene", BAD_OBJECT, lambda w, x: RCMSim(camera=SMALL, scene=x)),
    ("RCMSim.reset(q)", "q", BAD_VECTOR, lambda w, x: w["sim"].reset(x)),
    ("ClickApp.add_panel(panel)", "panel", BAD_OBJECT, lambda w, x: w["app"].add_panel(x)),
    ("RCMSim.render(camera)", "camera", BAD_OBJECT, lambda w, x: w["sim"].render(x)),
    ("RCMSim.hold(q)", "q", optional(BAD_VECTOR), lambda w, x: w["sim"].hold(x)),
    ("RCMSim.link_pose(link)", "link", BAD_INT + [-1, -2, 99], lambda w, x: w["sim"].link_pose(x)),
    ("RCMSim.set_robot_collisions(enabled)", "enabled", [1, "yes", None],
     lambda w, x: w["sim"].set_robot_collisions(x)),
    ("RCMSim.scene_hit(start)", "start", BAD_VECTOR, lambda w, x: w["sim"].scene_hit(x, [0.0, 0.0, -0.1])),
    ("RCMSim.set_payload(mass)", "mass", BAD_REAL + [-0.1], lambda w, x: w["sim"].set_payload(x)),
    ("RCMSim.move_tip_to(p)", "p", BAD_VECTOR, lambda w, x: w["sim"].move_tip_to(x)),
    ("RCMSim.move_tip_to(duration)", "duration", optional(BAD_POSITIVE) + [3600.0, 60.5],
     lambda w, x: w["sim"].move_tip_to(TARGET, duration=x)),
    ("RCMSim.move_tip_to(hold)", "hold", BAD_REAL + [-0.1, 1e7], lambda w, x: w["sim"].move_tip_to(TARGET, hold=x)),
    ("RCMSim.move_tip_to(path)", "path", ["circle", None, 1, True], lambda w, x: w["sim"].move_tip_to(TARGET, path=x)),
    ("RCMSim.move_tip_to(controller)", "controller", ["pd", 1, True], lambda w, x: w["sim"].move_tip_to(TARGET, x)),
    # the generator methods: no next(), so a bad argument must raise when called (a generator returned fails)
    ("RCMSim.move_tip_steps(p)", "p", BAD_VECTOR, lambda w, x: w["sim"].move_tip_steps(x)),
    ("RCMSim.move_tip_steps(duration)", "duration", optional(BAD_POSITIVE) + [3600.0, 60.5],
     lambda w, x: w["sim"].move_tip_steps(TARGET, duration=x)),
    ("RCMSim.move_tip_steps(hold)", "hold", BAD_REAL + [-0.1, 1e7],
     lambda w, x: w["sim"].move_tip_steps(TARGET, hold=x)),
    ("RCMSim.move_tip_steps(path)", "path", ["circle", None, 1, True],
     lambda w, x: w["sim"].move_tip_steps(TARGET, path=x)),
    ("RCMSim.move_tip_steps(controller)", "controller", ["pd", 1, True],
     lambda w, x: w["sim"].move_tip_steps(TARGET, x)),
    ("RCMSim.move_tip_steps(chunk)", "chunk", BAD_INT + [0], lambda w, x: w["sim"].move_tip_steps(TARGET, chunk=x)),
    *run_rows("run"),
    *run_rows("run_steps"),
    ("RCMSim.run_steps(chunk)", "chunk", BAD_INT + [0],
     lambda w, x: w["sim"].run_steps(control.quintic(HOME, HOME, 0.01), control.BuiltinPosition(), chunk=x)),
    ("RCMSim.acceleration_limits(samples)", "samples", BAD_INT + [0, 10**9],
     lambda w, x: w["sim"].acceleration_limits(x)),
    ("RCMSim.acceleration_limits(share)", "share", BAD_POSITIVE + [1.5],
     lambda w, x: w["sim"].acceleration_limits(share=x)),
    # --- RobotModel
    ("RobotModel(params)", "params", BAD_OBJECT, lambda w, x: RobotModel(x)),
    ("RobotModel.mass_matrix(q)", "q", BAD_VECTOR, lambda w, x: w["model"].mass_matrix(x)),
    ("RobotModel.gravity(q)", "q", BAD_VECTOR, lambda w, x: w["model"].gravity(x)),
    ("RobotModel.inverse_dynamics(qdd)", "qdd", BAD_VECTOR, lambda w, x: w["model"].inverse_dynamics(HOME, [0] * 3, x)),
    # --- ClickApp
    ("ClickApp(sim)", "sim", BAD_OBJECT, lambda w, x: ClickApp(sim=x, viewer=False)),
    ("ClickApp(viewer)", "viewer", ["x", 1, True], lambda w, x: ClickApp(w["sim"], viewer=x)),
    ("ClickApp(seed)", "seed", BAD_INT, lambda w, x: ClickApp(w["sim"], viewer=False, seed=x)),
    ("ClickApp(speed)", "speed", NOT_REAL + [NAN, 0.0, -1.0], lambda w, x: ClickApp(w["sim"], viewer=False, speed=x)),
    ("ClickApp(live)", "live", [1, "yes", None], lambda w, x: ClickApp(w["sim"], viewer=False, live=x)),
    ("ClickApp(camera)", "camera", BAD_OBJECT, lambda w, x: ClickApp(viewer=False, camera=x)),
    ("ClickApp.handle_event(event)", "event", ["click", None, [1, 2], 5], lambda w, x: w["app"].handle_event(x)),
    ("ClickApp.new_targets(seed)", "seed", optional(BAD_INT), lambda w, x: w["app"].new_targets(x)),
    ("ClickApp.set_resolution(width)", "width", BAD_SIZE + [6000], lambda w, x: w["app"].set_resolution(x, 90)),
    ("ClickApp.set_resolution(height)", "height", BAD_SIZE, lambda w, x: w["app"].set_resolution(160, x)),
    ("css_to_pixel(x_css)", "x_css", BAD_REAL, lambda w, x: css_to_pixel(x, 1.0, 10.0, 10.0, 640, 360)),
    ("css_to_pixel(displayed_width)", "displayed_width", BAD_REAL,
     lambda w, x: css_to_pixel(1.0, 1.0, x, 10.0, 640, 360)),
    ("css_to_pixel(width)", "width", BAD_SIZE, lambda w, x: css_to_pixel(1.0, 1.0, 10.0, 10.0, x, 360)),
    ("css_to_pixel(height)", "height", BAD_SIZE, lambda w, x: css_to_pixel(1.0, 1.0, 10.0, 10.0, 640, x)),
    # --- Teleop
    ("Teleop(sim)", "sim", BAD_OBJECT + [None], lambda w, x: Teleop(x, preview=None)),
    ("Teleop(viewer)", "viewer", ["x", 1, True], lambda w, x: Teleop(w["sim"], x, preview=None)),
    ("Teleop(servo)", "servo", ["x", 1, True], lambda w, x: Teleop(w["sim"], servo=x, preview=None)),
    ("Teleop(speed)", "speed", BAD_POSITIVE + [0.5], lambda w, x: Teleop(w["sim"], speed=x, preview=None)),
    ("Teleop(tick)", "tick", BAD_POSITIVE + [1.0], lambda w, x: Teleop(w["sim"], tick=x, preview=None)),
    ("Teleop(preview)", "preview", BAD_OBJECT + [CAM], lambda w, x: Teleop(w["sim"], preview=x)),
    ("Teleop(blocked)", "blocked", ["x", 1, True], lambda w, x: Teleop(w["sim"], preview=None, blocked=x)),
    ("Teleop.command(v_tip)", "v_tip", BAD_VECTOR, lambda w, x: w["teleop"].command(x, 0.05)),
    ("Teleop.command(dt)", "dt", BAD_POSITIVE + [2.0, 1e-4], lambda w, x: w["teleop"].command([0.0] * 3, x)),
    ("Teleop.command_joints(qd)", "qd", BAD_VECTOR, lambda w, x: w["teleop"].command_joints(x, 0.05)),
    ("Teleop.command_joints(dt)", "dt", BAD_POSITIVE, lambda w, x: w["teleop"].command_joints([0.0] * 3, x)),
    ("Teleop.joint_rates(u)", "u", BAD_VECTOR, lambda w, x: w["teleop"].joint_rates(x)),
    ("Teleop.nudge(u)", "u", BAD_VECTOR, lambda w, x: w["teleop"].nudge(x)),
    ("Teleop.step(dt)", "dt", optional(BAD_POSITIVE), lambda w, x: w["teleop"].step(x)),
    ("Teleop.on_motion(callback)", "callback", ["x", 1, None], lambda w, x: w["teleop"].on_motion(x)),
    ("Teleop.sim", "sim", BAD_OBJECT + [None], lambda w, x: setattr(w["teleop"], "sim", x)),
    ("attach(app)", "app", ["x", None, 1], lambda w, x: attach(x)),
    ("camera_velocity(u)", "u", BAD_VECTOR, lambda w, x: camera_velocity(x, T_HOME, 0.02)),
    ("camera_velocity(T_world_cam)", "T_world_cam", BAD_POSE + [np.stack([T_HOME] * 2)],
     lambda w, x: camera_velocity([1.0, 0.0, 0.0], x, 0.02)),
    ("camera_velocity(speed)", "speed", BAD_REAL + [-0.01], lambda w, x: camera_velocity([1.0, 0.0, 0.0], T_HOME, x)),
    ("damping(sigma_min)", "sigma_min", BAD_REAL + [-0.01], lambda w, x: damping(x)),
    ("damping(threshold)", "threshold", [v for v in BAD_POSITIVE if v is not INF], lambda w, x: damping(0.01, x)),
    ("pd_gains(wn)", "wn", ["30", None, 1j, NAN, INF, [INF]], lambda w, x: control.pd_gains(1.0, x, 1.0)),
    ("pd_gains(zeta)", "zeta", ["1", None, 1j, NAN, INF], lambda w, x: control.pd_gains(1.0, 30.0, x)),
    ("pd_gains(inertia)", "inertia", ["1", None, 1j, NAN, INF, -1.0], lambda w, x: control.pd_gains(x, 30.0, 1.0)),
    ("pid_gains(wi)", "wi", ["1", None, 1j, NAN, INF, 0.0], lambda w, x: control.pid_gains(1.0, 30.0, 1.0, x)),
    ("quintic(duration)", "duration", BAD_POSITIVE, lambda w, x: control.quintic(HOME, HOME, x)),
    ("quintic(v_max)", "v_max", BAD_VECTOR[:8] + [0.0, -1.0],
     lambda w, x: control.quintic(HOME, [0.5, -1.0, 0.2], None, x, 1.0)),
    # --- Viewer
    ("Viewer(params)", "params", BAD_OBJECT, lambda w, x: Viewer(params=x)),
    ("Viewer(scene)", "scene", BAD_OBJECT, lambda w, x: Viewer(scene=x)),
    ("Viewer(camera)", "camera", BAD_OBJECT, lambda w, x: Viewer(camera=x)),
    ("Viewer(port)", "port", BAD_INT + [0, 80, 70000], lambda w, x: Viewer(port=x)),
    ("Viewer(frustum_depth)", "frustum_depth", BAD_POSITIVE, lambda w, x: Viewer(frustum_depth=x)),
    ("Viewer(trail_length)", "trail_length", BAD_INT + [1, 10**9], lambda w, x: Viewer(trail_length=x)),
    ("Viewer.show(q)", "q", BAD_VECTOR, lambda w, x: w["viewer"].show(x)),
    ("Viewer.play(trajectory)", "trajectory", BAD_VECTOR, lambda w, x: w["viewer"].play(x)),
    ("Viewer.play(dt)", "dt", BAD_POSITIVE, lambda w, x: w["viewer"].play([HOME, HOME], dt=x)),
    ("Viewer.play(repetitions)", "repetitions", BAD_INT + [0],
     lambda w, x: w["viewer"].play([HOME, HOME], repetitions=x)),
    ("Viewer.mark_point(p)", "p", BAD_VECTOR, lambda w, x: w["viewer"].mark_point(x)),
    ("Viewer.set_targets(targets)", "targets", ["x", 1, None, [1, 2]], lambda w, x: w["viewer"].set_targets(x)),
    ("Viewer.cell(height)", "height", BAD_INT + [0], lambda w, x: w["viewer"].cell(height=x)),
    ("Viewer.cell(static)", "static", [1, "yes"], lambda w, x: w["viewer"].cell(static=x)),
    ("Viewer.save_html(path)", "path", [None, 1, True], lambda w, x: w["viewer"].save_html(x)),
    # --- control: gains for a move, the Controller protocol and its commands
    ("gains_for_move(trajectory)", "trajectory", BAD_OBJECT + [None],
     lambda w, x: control.gains_for_move(x, w["sim"].model)),
    ("gains_for_move(model)", "model", BAD_OBJECT + [None],
     lambda w, x: control.gains_for_move(control.quintic(HOME, HOME, 0.1), x)),
    ("gains_for_move(spec)", "spec", BAD_OBJECT + [None],
     lambda w, x: control.gains_for_move(control.quintic(HOME, HOME, 0.1), w["sim"].model, x)),
    ("gains_for_move(samples)", "samples", BAD_INT + [1, 10**6],
     lambda w, x: control.gains_for_move(control.quintic(HOME, HOME, 0.1), w["sim"].model, samples=x)),
    ("check_controller(controller)", "controller", BAD_OBJECT + [None, control.PDGravity],
     lambda w, x: control.check_controller(x)),
    ("JointEfforts(tau)", "tau", BAD_VECTOR, lambda w, x: control.JointEfforts(x)),
    ("PositionTarget(q)", "q", BAD_VECTOR, lambda w, x: control.PositionTarget(x, HOME, 0.1, 1.0)),
    ("PositionTarget(qd)", "qd", BAD_VECTOR, lambda w, x: control.PositionTarget(HOME, x, 0.1, 1.0)),
    ("PositionTarget(position_gain)", "position_gain", BAD_REAL + [-1.0],
     lambda w, x: control.PositionTarget(HOME, HOME, x, 1.0)),
    ("PositionTarget(velocity_gain)", "velocity_gain", BAD_REAL + [-1.0],
     lambda w, x: control.PositionTarget(HOME, HOME, 0.1, x)),
    # --- the frustum glue (rcm_edu.frustum, was PinholeCamera's) and the exact scene caster (rcm_edu.scene)
    ("pinhole_from_projection(projection)", "projection", ["x", None, [1j] * 16, [NAN] * 16, [0.0] * 9],
     lambda w, x: pinhole_from_projection(x, 640, 480)),
    ("pinhole_from_projection(width)", "width", BAD_SIZE,
     lambda w, x: pinhole_from_projection(projection_matrix(CAM), x, 480)),
    ("projection_matrix(camera)", "camera", BAD_OBJECT + [None, SMALL], lambda w, x: projection_matrix(x)),
    ("view_matrix(T_world_cam)", "T_world_cam", BAD_POSE + [np.stack([np.eye(4)] * 2)], lambda w, x: view_matrix(x)),
    ("cast_rays(scene)", "scene", BAD_OBJECT + [None], lambda w, x: cast_rays(x, [0.0, 0.0, 0.3], [0.0, 0.0, -1.0])),
    ("cast_rays(origins)", "origins", BAD_VECTOR, lambda w, x: cast_rays(w["sim"].scene, x, [0.0, 0.0, -1.0])),
    ("cast_rays(directions)", "directions", BAD_VECTOR + [[0.0, 0.0, 0.0], [[0.0, 0.0, 1.0]] * 3],
     lambda w, x: cast_rays(w["sim"].scene, [[0.0, 0.0, 0.3]] * 2, x)),
    # --- Teleop's seams and rcm_edu.jog (issue 15): the stepper is the world's teleop's
    ("Teleop.follow(getter)", "getter", ["x", 1, None, lambda: "x"], lambda w, x: w["teleop"].follow(x)),
    ("Teleop.mode", "mode", ["x", "Tip", 1, None, True], lambda w, x: setattr(w["teleop"], "mode", x)),
    ("Teleop.press(key)", "key", [1, None, True, b"w", ["w"]], lambda w, x: w["teleop"].press(x)),
    ("Teleop.press(repeat)", "repeat", [1, "yes", None], lambda w, x: w["teleop"].press("x", x)),
    ("Teleop.release(key)", "key", [1, True, b"w", ["w"]], lambda w, x: w["teleop"].release(x)),
    ("JogStepper(sim)", "sim", BAD_OBJECT + [None], lambda w, x: rcm_edu.jog.JogStepper(x)),
    ("JogStepper(servo)", "servo", ["x", 1, True, control.PDGravity],
     lambda w, x: rcm_edu.jog.JogStepper(w["sim"], servo=x)),
    ("JogStepper(blocked)", "blocked", ["x", 1, True], lambda w, x: rcm_edu.jog.JogStepper(w["sim"], blocked=x)),
    ("JogStepper.step(v_tip)", "v_tip", BAD_VECTOR, lambda w, x: w["teleop"].stepper.step(x, 0.05)),
    ("JogStepper.step(dt)", "dt", BAD_POSITIVE + [2.0, 1e-4], lambda w, x: w["teleop"].stepper.step([0.0] * 3, x)),
    ("JogStepper.step_joints(qd)", "qd", BAD_VECTOR, lambda w, x: w["teleop"].stepper.step_joints(x, 0.05)),
    ("JogStepper.step_joints(dt)", "dt", BAD_POSITIVE + [2.0],
     lambda w, x: w["teleop"].stepper.step_joints([0.0] * 3, x)),
    ("JogStepper.play_home(dt)", "dt", BAD_POSITIVE + [2.0], lambda w, x: w["teleop"].stepper.play_home(x)),
    ("JogStepper.home(dt)", "dt", BAD_POSITIVE + [2.0], lambda w, x: w["teleop"].stepper.home(x)),
    ("JogStepper.follow(getter)", "getter", ["x", 1, None, lambda: "x"], lambda w, x: w["teleop"].stepper.follow(x)),
    ("JogStepper.sim", "sim", BAD_OBJECT + [None], lambda w, x: setattr(w["teleop"].stepper, "sim", x)),
    ("check_dt(dt)", "dt", BAD_POSITIVE + [2.0, 1e-4], lambda w, x: rcm_edu.jog.check_dt(x, "check_dt")),
    # --- the headless click pipeline (rcm_edu.pipeline), the app's ik and RCMSim's joint waypoints (issue 15)
    ("ClickApp(ik)", "ik", [1, "x", None], lambda w, x: ClickApp(w["sim"], viewer=False, ik=x)),
    ("ClickApp.speed", "speed", NOT_REAL + [NAN, 0.0, -1.0], lambda w, x: setattr(w["app"], "speed", x)),
    ("RCMSim.move_joints_steps(waypoints)", "waypoints", BAD_VECTOR + [[HOME] * 17],
     lambda w, x: w["sim"].move_joints_steps(x)),
    ("RCMSim.move_joints_steps(duration)", "duration",
     [x for x in optional(BAD_POSITIVE) if not isinstance(x, (list, tuple))] + [3600.0, [0.5, 0.5], [NAN], [[0.5]]],
     lambda w, x: w["sim"].move_joints_steps(HOME, duration=x)),
    ("RCMSim.move_joints_steps(hold)", "hold",
     [x for x in BAD_REAL if not isinstance(x, (list, tuple))] + [-0.1, 1e7, [0.1, 0.2], [-1.0]],
     lambda w, x: w["sim"].move_joints_steps(HOME, hold=x)),
    ("RCMSim.move_joints_steps(chunk)", "chunk", BAD_INT + [0], lambda w, x: w["sim"].move_joints_steps(HOME, chunk=x)),
    ("RCMSim.move_joints_steps(controller)", "controller", ["pd", 1, True],
     lambda w, x: w["sim"].move_joints_steps(HOME, x)),
    ("plan_click(u)", "u", ["10", True, None, 1j, NAN, INF, [10.0]],
     lambda w, x: rcm_edu.pipeline.plan_click(w["frame"], x, 45, HOME, P, w["sim"])),
    ("plan_click(frame)", "frame", BAD_OBJECT + [None],
     lambda w, x: rcm_edu.pipeline.plan_click(x, 80, 45, HOME, P, w["sim"])),
    ("plan_click(v)", "v", ["10", True, None, 1j, NAN, INF, [10.0]],
     lambda w, x: rcm_edu.pipeline.plan_click(w["frame"], 80, x, HOME, P, w["sim"])),
    ("plan_click(q)", "q", BAD_VECTOR, lambda w, x: rcm_edu.pipeline.plan_click(w["frame"], 80, 45, x, P, w["sim"])),
    ("plan_click(ik)", "ik", [1, "x", None],
     lambda w, x: rcm_edu.pipeline.plan_click(w["frame"], 80, 45, HOME, P, w["sim"], ik=x)),
    ("event_pixel(event)", "event", [{}, {**GOOD_EVENT, "clientX": "a"}, {**GOOD_EVENT, "clientY": None}],
     lambda w, x: rcm_edu.pipeline.event_pixel(x, 160, 90)),
    # --- Viewer's transport (issue 14)
    ("Viewer(transport)", "transport", [None, 1, True, "zmq", "", "Widget"], lambda w, x: Viewer(transport=x)),
]

#: The methods that take no argument (or only valid ones): covered by the closed-object tests below.
NO_ARGUMENT = {
    # click's (u, v) are refused as results: see below
    "ClickApp": {"click", "home", "refresh", "close", "busy", "look_from_home", "home_view", "sim", "frame", "results",
                 "clicks"},
    "Teleop": {"home", "plan_home", "input", "stop", "wake", "close", "moving", "params", "running", "start_home"},
    "JogStepper": {"reference", "pause_reason", "plan_home", "homing", "cancel_home", "params"},
    "RCMSim": {"tip_position", "camera_pose", "default_controller", "close", "closed", "q", "qd", "payload",
               "model", "client"},
    "RobotModel": {"close", "closed", "client"},
    "Viewer": {"clear_mark", "clear_trail", "static_html", "close", "port_note", "url", "server_pid", "q", "trail",
               "offline", "port", "widget"},
    "Frame": {"surface", "pixel_to_world"},
    "PinholeCamera": {"K", "fov_x_deg", "fov_y_deg", "projection_matrix", "pixel_grid", "pixel_to_camera"},
}


def names(message: str, name: str) -> bool:
    """Whether ``message`` names the argument ``name`` where an argument stands, not inside a word or a sentence.

    ``name in message`` cannot fail for a short name: ``a`` is in "must be a real number", ``b`` in
    ``b'1'``. Here ``name`` stands alone (optionally as ``Class.name``) and is followed by what a
    message says of an argument: ``=``, ``<``, an index, ``must``, ``is``, ``holds``, ``,`` ...

    >>> names("RCMParams: a must be a real number", "a"), names("RCMParams: b must be a real number", "a")
    (True, False)
    >>> names("RCMParams.d_limits[0] must be > 0 m", "d_limits"), names("dt_max = 2 s", "dt")
    (True, False)
    """
    after = r"(?=\[| ?[=<]|,| \(| (?:must|is|holds|has|of|and)\b)"
    return re.search(rf"(?<![\w.])(?:[A-Z]\w*\.)?{re.escape(name)}{after}", message) is not None


def _outcome(world, name, value, call) -> str | None:
    """None when ``call(world, value)`` raised the package's error naming ``name``; else what went wrong."""
    try:
        result = call(world, value)
    except InputError as exc:
        if not names(str(exc), name):
            return f"{value!r}: the message does not name {name!r}: {exc}"
        if isinstance(exc, InputTypeError) and not isinstance(exc, TypeError):
            return f"{value!r}: InputTypeError is not a TypeError"
        return None
    except Exception as exc:  # noqa: BLE001 -- the point: any other error is a failure, shown with its type
        return f"{value!r}: {type(exc).__module__}.{type(exc).__name__} instead of rcm_edu's InputError: {exc}"
    if callable(getattr(result, "close", None)):
        result.close()
    return f"{value!r} was accepted (returned {type(result).__name__})"


@pytest.mark.parametrize(("name", "values", "call"), [pytest.param(*row, id=label) for label, *row in CASES])
def test_a_bad_argument_raises_the_packages_error_naming_it(world, name, values, call):
    failures = [f for f in (_outcome(world, name, value, call) for value in values) if f is not None]
    assert not failures, "\n".join(failures)


MOTION_ROWS = [pytest.param(*row, id=row[0]) for row in CASES if row[0].startswith(("RCMSim.run", "RCMSim.move_tip"))]


@pytest.mark.parametrize(("label", "name", "values", "call"), MOTION_ROWS)
def test_a_motion_methods_error_names_the_method_called(world, label, name, values, call):
    """``move_tip_to`` and ``run`` share their checks with the generator methods: each error names the one called."""
    method = label.split("(")[0]
    for value in values:
        with pytest.raises(InputError) as info:
            call(world, value)
        assert re.search(rf"{re.escape(method)}\b", str(info.value)), f"{value!r}: {info.value}"


def test_the_table_covers_every_public_name():
    labels = {label.split("(")[0].split(".")[0] for label, *_ in CASES}
    methods = {label.split("(")[0] for label, *_ in CASES}
    for name in rcm_edu.__all__:
        obj = getattr(rcm_edu, name)
        if isinstance(obj, type) and issubclass(obj, Exception):
            assert issubclass(obj, ValueError), name  # the error classes: caught by one except ValueError
            continue
        assert name in labels, f"rcm_edu.{name} has no row in the table"
    for cls in (ClickApp, Teleop, JogStepper, RCMSim, RobotModel, Viewer, Frame, PinholeCamera):
        public = {n for n, _ in inspect.getmembers(cls) if not n.startswith("_")}
        fields = set(getattr(cls, "__dataclass_fields__", {}))
        missing = {n for n in public - fields if f"{cls.__name__}.{n}" not in methods} - NO_ARGUMENT[cls.__name__]
        assert not missing, f"{cls.__name__}: public members without a row: {sorted(missing)}"


@pytest.mark.parametrize("u", ["10", True, None, 1j, NAN, INF, 10**400, [10.0]])
def test_a_bad_click_is_refused_naming_u_and_v_and_nothing_moves(world, u):
    app = world["app"]
    q = app.sim.q
    result = app.click(u, 45)
    assert not result.ok and re.search(r"\bu = |\(u, v\) = ", result.message) and not app.busy, result.message
    np.testing.assert_array_equal(app.sim.q, q)


# --- hypothesis: random junk for the pure functions -------------------------------------------

JUNK = st.recursive(
    st.one_of(st.none(), st.booleans(), st.text(max_size=4), st.complex_numbers(allow_nan=True),
              st.floats(allow_nan=True, allow_infinity=True), st.integers(min_value=-10**400, max_value=10**400)),
    lambda children: st.lists(children, max_size=4) | st.tuples(children, children, children),
    max_leaves=8,
)


def _is_real(v) -> bool:
    """A finite real number as the package means it (no bool), without numpy's conversion."""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def _is_valid_vector(x) -> bool:
    """The oracle: the junk values that are (..., 3) arrays of finite reals, written without numpy's conversion."""
    def row(r):
        return isinstance(r, (list, tuple)) and len(r) == 3 and all(_is_real(v) for v in r)

    return row(x) or (isinstance(x, (list, tuple)) and len(x) > 0 and all(row(r) for r in x))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(JUNK)
def test_random_junk_in_the_kinematics_raises_input_error_naming_the_argument(x):
    for call, name in ((fk, "q"), (tip_position, "q"), (jacobian, "q"), (camera_pose, "q"),
                       (lambda v: ik(v), "p"), (lambda v: P.check_q(v), "q"),
                       (lambda v: CAM.camera_to_pixel(v), "p_cam")):
        try:
            call(x)
        except InputError as exc:
            assert names(str(exc), name), exc
            assert not _is_valid_vector(x) or "outside" in str(exc) or "front" in str(exc), exc
        except ValueError as exc:  # UnreachableError, JointLimitError: a valid vector out of the workspace
            assert _is_valid_vector(x), f"{type(exc).__name__} for invalid {x!r}: {exc}"
        else:
            assert _is_valid_vector(x), f"{x!r} was accepted for {name}"


@settings(max_examples=150, deadline=None)
@given(JUNK)
def test_random_junk_as_a_number_raises_input_error(x):
    calls = (
        (lambda v: damping(v), "sigma_min", lambda v: _is_real(v) and v >= 0),
        (lambda v: css_to_pixel(v, 1.0, 10.0, 10.0, 640, 360), "x_css",
         lambda v: _is_real(v) and math.isfinite(float(v) * 640 / 10.0)),
        (lambda v: RCMParams(l1=v), "l1", lambda v: _is_real(v) and v >= 0),
        (lambda v: CameraSpec(v, 90), "width",
         lambda v: isinstance(v, int) and not isinstance(v, bool) and 0 < v <= validation.MAX_IMAGE_SIDE),
    )
    for call, name, valid in calls:
        try:
            out = call(x)
        except InputError as exc:
            assert names(str(exc), name), exc
            assert not valid(x), f"{x!r} refused for {name}: {exc}"
        else:
            assert valid(x), f"{x!r} was accepted for {name}"
            if name in ("sigma_min", "x_css"):
                assert np.all(np.isfinite(out)), f"{name} = {x!r} gave {out!r}"


# --- the defects of issue 13, one test each ----------------------------------------------------


def test_complex_input_is_refused_not_truncated(world):
    sim = world["sim"]
    q = sim.q
    for p in ([-0.12 + 0.5j, 0.02, 0.1], np.array([-0.12 + 0.5j, 0.02, 0.1])):
        with pytest.raises(InputTypeError, match=r"p must hold real numbers, got complex"):
            sim.move_tip_to(p)  # a numpy complex array lost its imaginary part, with a ComplexWarning
        np.testing.assert_array_equal(sim.q, q)  # the robot did not move
    with pytest.raises(InputTypeError, match="complex"):
        fk(np.array([0.0 + 1e-3j, -1.0, 0.2]))


def test_strings_and_bools_are_not_coerced_to_numbers(world):
    with pytest.raises(InputTypeError, match=r"Teleop.command: dt must be a real number, got str '0.05'"):
        world["teleop"].command([0.0, 0.0, 0.0], dt="0.05")
    with pytest.raises(InputTypeError, match=r"RCMParams: l1 must be a real number, got str '0.3'"):
        RCMParams(l1="0.3")
    with pytest.raises(InputTypeError, match=r"RCMSim.move_tip_to: duration must be a real number, got str '1'"):
        world["sim"].move_tip_to(TARGET, duration="1")
    with pytest.raises(InputTypeError, match="l1 must be a real number, got bool True"):
        RCMParams(l1=True)


def test_a_huge_target_is_unreachable_not_an_overflow():
    with pytest.raises(UnreachableError, match=r"target \(1e\+300, 0.000, 0.000\) m is inf m from the remote centre"):
        ik([1e300, 0.0, 0.0])  # was numpy's RuntimeWarning "overflow encountered in square"


def test_a_float_is_not_an_image_size():
    with pytest.raises(InputTypeError, match=r"CameraSpec size must be positive integers \(pixels\), got 640.0x360.0: "
                                             r"width is a float"):
        CameraSpec(640.0, 360.0)
    assert issubclass(InputTypeError, InputError) and issubclass(InputTypeError, TypeError)


def test_objects_of_the_wrong_type_are_named(world):
    with pytest.raises(InputTypeError, match=r"ik: params must be a RCMParams, got str 'x'"):
        ik(TARGET, params="x")
    with pytest.raises(InputTypeError, match=r"pixel_to_world: camera must be a Camera, got NoneType None"):
        pixel_to_world(1, 2, 0.3, None, T_HOME)
    with pytest.raises(InputTypeError, match=r"Viewer: params must be a RCMParams, got str 'x'"):
        Viewer(params="x")
    with pytest.raises(InputTypeError, match=r"RCMSim: seed must be an integer, got str 'x'"):
        RCMSim(seed="x")


@pytest.mark.timeout(60)
def test_durations_are_bounded_before_anything_runs(world):
    sim = world["sim"]
    limit = validation.MAX_MOTION_TIME
    with pytest.raises(InputError, match=rf"duration = 3600 s is above its limit {limit:g} s by {3600 - limit:g} s"):
        sim.move_tip_to(TARGET, duration=3600)
    with pytest.raises(InputError, match=rf"hold = 1e\+07 s is above its limit {limit:g} s"):
        sim.move_tip_to(TARGET, hold=1e7)
    traj = control.quintic(sim.q, sim.q, 40.0)
    with pytest.raises(InputError, match=rf"trajectory.duration \+ hold = 70 s is above its limit {limit:g} s"):
        sim.run(traj, control.BuiltinPosition(), hold=30.0)


def test_css_to_pixel_refuses_a_nan_or_zero_image_size():
    with pytest.raises(InputTypeError, match=r"css_to_pixel size must be positive integers .*width is a float"):
        css_to_pixel(1.0, 1.0, 10.0, 10.0, NAN, 360)  # was (nan, -0.4)
    with pytest.raises(InputError, match=r"css_to_pixel size must be positive integers \(pixels\), got 0x360"):
        css_to_pixel(1.0, 1.0, 10.0, 10.0, 0, 360)  # was (-0.5, 35.5)


def test_camera_velocity_refuses_a_nan_pose():
    bad = T_HOME.copy()
    bad[0, 0] = NAN
    with pytest.raises(InputError, match=r"T_world_cam must be finite; T_world_cam\[0, 0\] is nan"):
        camera_velocity([1.0, 0.0, 0.0], bad, 0.02)


def test_damping_refuses_nan():
    with pytest.raises(InputError, match="damping: sigma_min must be finite, got nan"):
        damping(NAN)


def test_pd_gains_refuses_an_infinite_frequency():
    with pytest.raises(InputError, match=r"pd_gains: wn must be finite; wn is inf"):
        control.pd_gains(1.0, INF, 1.0)


def test_viewer_port_zero_is_refused_rather_than_reported_wrongly():
    with pytest.raises(InputError, match=r"Viewer: port = 0 must be at least 1024"):
        Viewer(port=0)


# --- image sizes: one bound for the package ---------------------------------------------------


@pytest.mark.parametrize(("width", "height", "match"), [
    (4097, 10, r"width = 4097 px is above the limit of 4096 px a side by 1 px"),
    (10, 5000, r"height = 5000 px is above the limit of 4096 px a side by 904 px"),
    (4096, 4096, r"size 4096x4096 is 16,777,216 pixels, above the limit of 8,000,000 \(8 megapixels\) by 8,777,216"),
    (3840, 2160, r"size 3840x2160 is 8,294,400 pixels, above the limit of 8,000,000"),
    (999999, 999999, r"width = 999999 px is above the limit of 4096 px"),
])
def test_image_sizes_above_the_bound_are_refused_everywhere(world, width, height, match):
    with pytest.raises(InputError, match="CameraSpec " + match):
        CameraSpec(width, height)
    with pytest.raises(InputError, match="PinholeCamera " + match):
        PinholeCamera(width, height, 500.0, 500.0, 0.0, 0.0)
    with pytest.raises(InputError, match="PinholeCamera.from_fov " + match):
        PinholeCamera.from_fov(width, height, 45.0)
    app = world["app"]
    camera = app.sim.camera
    with pytest.raises(InputError, match="ClickApp.set_resolution " + match):
        app.set_resolution(width, height)
    assert app.sim.camera is camera and not app.busy  # nothing changed, nothing rendered


def test_the_largest_allowed_sizes_are_accepted():
    side = validation.MAX_IMAGE_SIDE
    assert CameraSpec(side, validation.MAX_IMAGE_PIXELS // side).width == side
    assert PinholeCamera.from_fov(side, 1, 45.0).width == side


# --- use after close ----------------------------------------------------------------------------


def test_a_closed_sim_has_no_model_and_no_acceleration_limits():
    sim = RCMSim(camera=SMALL)
    model = sim.model
    sim.close()
    with pytest.raises(SimClosedError, match="this RCMSim is closed"):
        sim.model  # noqa: B018 -- it returned the closed model
    with pytest.raises(SimClosedError, match="this RCMSim is closed"):
        sim.acceleration_limits()  # not pybullet.error from the closed model
    assert model.closed
    assert issubclass(SimClosedError, ClosedError) and issubclass(ClosedError, ValueError)


def test_cached_acceleration_limits_are_not_served_by_a_closed_sim():
    sim = RCMSim(camera=SMALL)
    sim.acceleration_limits()
    sim.close()
    with pytest.raises(SimClosedError):
        sim.acceleration_limits()


def test_a_closed_robot_model_does_not_answer_for_the_world_that_reuses_its_client_id():
    model = RobotModel()
    q = [0.3, -0.9, 0.3]
    old = model.client
    model.close()
    with RCMSim(camera=SMALL) as other:
        assert other.client == old  # PyBullet hands the freed id out again
        for call in (lambda: model.mass_matrix(q), lambda: model.gravity(q), lambda: model.client,
                     lambda: model.inverse_dynamics(q, [0] * 3, [0] * 3)):
            with pytest.raises(ClosedError, match="this RobotModel is closed"):
                call()
    model.close()  # closing twice is harmless


def test_a_closed_viewer_raises_the_closed_error():
    viewer = Viewer(camera=SMALL)
    viewer.close()
    for call in (lambda: viewer.show(HOME), viewer.static_html, viewer.clear_trail, lambda: viewer.mark_point(TARGET)):
        with pytest.raises(ClosedError, match="this Viewer is closed"):
            call()


def test_a_closed_teleop_raises_the_closed_error(world):
    teleop = Teleop(world["sim"], preview=None)
    teleop.close()
    calls = (lambda: teleop.command([0.0, 0.0, 0.01], 0.05), lambda: teleop.command_joints([0.0] * 3, 0.05),
             teleop.step, teleop.home, teleop.plan_home, lambda: teleop.nudge([1, 0, 0]), teleop.wake, teleop.input)
    for call in calls:
        with pytest.raises(ClosedError, match="this Teleop is closed"):
            call()
    teleop.close()


def test_a_closed_app_raises_the_closed_error_and_stays_idle():
    app = ClickApp(camera=SMALL, viewer=False, speed=math.inf, live=False)
    app.close()
    for call in (lambda: app.click(80, 45), app.home, app.refresh, lambda: app.new_targets(2),
                 lambda: app.set_resolution(320, 180), lambda: app.handle_event(GOOD_EVENT)):
        with pytest.raises(ClosedError, match="this ClickApp is closed"):
            call()
    assert not app.busy
    app.close()


def test_an_app_whose_sim_was_closed_raises_the_closed_error_and_is_not_left_busy():
    sim = RCMSim(camera=SMALL)
    app = ClickApp(sim, viewer=False, speed=math.inf, live=False)
    u, v = centre_pixel(app.frame, sim.target_ids[0])
    sim.close()
    with pytest.raises(ClosedError, match="the app's RCMSim is closed"):
        app.click(u, v)
    assert not app.busy
    assert "the app's RCMSim is closed" in html.unescape(app.status.value)  # the page says why nothing happens
    with pytest.raises(ClosedError):
        app.home()
    assert not app.busy
    app.close()


def test_a_sim_closed_during_a_motion_ends_the_click_with_a_message_and_the_app_idle():
    sim = RCMSim(camera=SMALL)
    app = ClickApp(sim, viewer=False, speed=1.0, live=False)
    u, v = centre_pixel(app.frame, sim.target_ids[0])
    event = dict(GOOD_EVENT, clientX=float(u) + 0.5, clientY=float(v) + 0.5)

    async def click_then_close():
        task = app.handle_event(event)
        assert isinstance(task, asyncio.Task) and app.busy
        for _ in range(3):  # let the motion run a few chunks
            await asyncio.sleep(0)
        sim.close()  # closed by another cell while the needle moves
        return await task

    result = asyncio.run(click_then_close())
    assert not result.ok and "RCMSim was closed during the motion" in result.message and result.q is None
    assert not app.busy
    app.close()
