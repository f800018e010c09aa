"""The PyBullet world: the robot from :func:`rcm_edu.robot.urdf`, the table and targets of a
:class:`~rcm_edu.scene.Scene`, and the eye-in-hand depth camera.

Every :class:`RCMSim` owns its own PyBullet client in ``DIRECT`` mode (no GUI, no server), and
passes ``physicsClientId`` to every call, so several sims in one process do not interfere.
Introduced in ``notebooks/03_camera.ipynb``. World frame {W}, SI units.
"""

from __future__ import annotations

import math
import tempfile
import weakref
from pathlib import Path

import numpy as np

from . import control
from ._pybullet import pybullet
from .camera import PinholeCamera, linearize_depth
from .errors import (
    ClosedError,
    InputError,
    InputTypeError,
    JointLimitError,
    SimClosedError,
    UnreachableError,
)
from .frame import Frame  # also re-exported: ``from rcm_edu.sim import Frame`` works until the merge moves its users
from .frustum import projection_matrix, view_matrix
from .kinematics import ik
from .params import CameraSpec, RCMParams
from .robot import JOINT_NAMES, LINK_NAMES, urdf
from .scene import Box, Scene, Sphere, cast_rays, default_scene
from .validation import (
    as_vectors,
    choice,
    default,
    flag,
    instance,
    integer,
    motion_time,
    real,
)

#: Gravity in the world frame, m/s^2.
GRAVITY = (0.0, 0.0, -9.81)
#: Physics and control step of :meth:`RCMSim.run`, s of simulated time (1 kHz).
CONTROL_TIME_STEP = 1e-3
#: Collision filter groups (bits): the table and targets, and the robot's links.
SCENE_GROUP, ROBOT_GROUP = 1, 2
#: How far past its limit each joint ``(theta1, theta2, d)`` may be left by PyBullet and still count as at
#: the limit (:attr:`RCMSim.q`): (rad, rad, m). Its limit constraint and servos are that soft. Measured on
#: the revolute joints: up to 2.5e-6 rad past during a jog into a limit under the position servo and
#: 7.6e-6 rad after a computed-torque move ended at one; 1e-4 rad is 13 times that and moves the tip at
#: most 45 micrometres (d <= 0.45 m), within ``control.SPEC.tolerance``. Measured on d: 1.0e-7 m jogging
#: into either limit, and at the end of computed-torque moves to a d limit (holds 0.05 to 0.3 s, payloads
#: 0 to 0.2 kg unknown to the model) up to 3.1e-6 m; 2e-5 m is 6 times that and moves the tip 20
#: micrometres. Beyond these a joint really is outside its limits.
LIMIT_TOLERANCE = (1e-4, 1e-4, 2e-5)


def _run_to_end(steps):
    """Run a generator of :meth:`RCMSim.run_steps` or :meth:`RCMSim.move_tip_steps` to its end; its return value."""
    while True:
        try:
            next(steps)
        except StopIteration as stop:
            return stop.value


def _world_with_robot(params: RCMParams) -> tuple[int, int]:
    """A new ``DIRECT`` client with gravity and the robot of ``params`` on a fixed base: (client, robot id)."""
    client = pybullet.connect(pybullet.DIRECT)
    pybullet.setGravity(*GRAVITY, physicsClientId=client)
    with tempfile.TemporaryDirectory(prefix="rcm_edu_") as tmp:
        path = Path(tmp) / "rcm_needle.urdf"
        path.write_text(urdf(params))
        robot = pybullet.loadURDF(
            str(path), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client
        )
    return client, robot


def _disconnect(client: int) -> None:
    if pybullet.getConnectionInfo(physicsClientId=client)["isConnected"]:
        pybullet.disconnect(physicsClientId=client)


class RCMSim:
    """The robot, a table with coloured targets and the eye-in-hand camera, in a PyBullet world.

    Parameters
    ----------
    params : RCMParams, optional
        The robot; its URDF comes from :func:`rcm_edu.robot.urdf`.
    camera : PinholeCamera or CameraSpec, optional
        The camera to render; default ``PinholeCamera.from_spec(CameraSpec())`` (1280x720,
        60 degrees horizontal). Rendered with the frustum that puts PyBullet's samples on the
        pixel centres this camera's intrinsics assume.
    seed : int
        Places the targets (``rcm_edu.scene.default_scene(seed)``).
    scene : Scene, optional
        The world to build instead of ``default_scene(seed)``.

    Attributes
    ----------
    client : int
        The PyBullet client id (pass it as ``physicsClientId``). After :meth:`close` every method
        and property that reads or drives the world raises :class:`~rcm_edu.errors.SimClosedError`.
    robot_id, table_id : int
        Body ids.
    target_ids : tuple of int
        Body ids of ``scene.targets``, in that order.
    joint_indices : tuple of int
        PyBullet joint indices of ``(theta1, theta2, d)``.
    tip_link, camera_link : int
        Link indices of the tip frame (``fk(q)``) and the optical frame (``camera_pose(q)``).
    names : dict
        Body id -> name ("robot", "table" or the target's name).

    The robot starts at ``params.home``; nothing moves until the caller steps the physics
    (``pybullet.stepSimulation(physicsClientId=sim.client)``, see :mod:`rcm_edu.control`).

    >>> with RCMSim() as sim:
    ...     sim.reset([0.0, -1.0, 0.25])
    ...     sim.tip_position().round(4)[[0, 2]]
    array([-0.1351,  0.0896])
    """

    def __init__(self, params: RCMParams | None = None, camera: PinholeCamera | CameraSpec | None = None,
                 seed: int = 0, scene: Scene | None = None):
        self.params = default(params, RCMParams, "params", "RCMSim")
        instance(camera, (PinholeCamera, CameraSpec, type(None)), "camera", "RCMSim")
        if camera is None or isinstance(camera, CameraSpec):
            camera = PinholeCamera.from_spec(camera)
        self.camera = camera
        seed = integer(seed, "seed", "RCMSim")
        self.scene = default_scene(seed) if scene is None else instance(scene, Scene, "scene", "RCMSim")
        self._client, self.robot_id = _world_with_robot(self.params)
        self._finalizer = weakref.finalize(self, _disconnect, self._client)
        links, joints = {}, {}
        for j in range(pybullet.getNumJoints(self.robot_id, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.robot_id, j, physicsClientId=self.client)
            joints[info[1].decode()] = j
            links[info[12].decode()] = j
        self.joint_indices = tuple(joints[name] for name in JOINT_NAMES)
        self.link_indices = {name: links.get(name, -1) for name in LINK_NAMES}
        self.tip_link = self.link_indices["tip"]
        self.camera_link = self.link_indices["camera"]
        self.table_id = self._add_body(self.scene.table)
        self.target_ids = tuple(self._add_body(t) for t in self.scene.targets)
        self.names = {self.robot_id: "robot", self.table_id: "table"}
        self.names.update({i: t.name for i, t in zip(self.target_ids, self.scene.targets, strict=True)})
        self.set_robot_collisions(True)
        self.reset(self.params.home)

    @property
    def client(self) -> int:
        """The PyBullet client id; :class:`~rcm_edu.errors.SimClosedError` once the sim is closed.

        PyBullet reuses a freed id for the next world it connects, so a closed sim must not hand
        its old id out: every method that talks to PyBullet goes through this check.
        """
        if not self._finalizer.alive:
            raise SimClosedError(f"this RCMSim is closed (it was PyBullet client {self._client}): make a new one")
        return self._client

    def _add_body(self, shape: Box | Sphere) -> int:
        """A static body (mass 0: nothing pushes it) with the shape's exact geometry and colour."""
        cid = self.client
        if isinstance(shape, Box):
            col = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=shape.half_extents, physicsClientId=cid)
            vis = pybullet.createVisualShape(
                pybullet.GEOM_BOX, halfExtents=shape.half_extents, rgbaColor=shape.rgba, physicsClientId=cid
            )
            orientation = (0.0, 0.0, math.sin(shape.yaw / 2), math.cos(shape.yaw / 2))
        elif isinstance(shape, Sphere):
            col = pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=shape.radius, physicsClientId=cid)
            vis = pybullet.createVisualShape(
                pybullet.GEOM_SPHERE, radius=shape.radius, rgbaColor=shape.rgba, physicsClientId=cid
            )
            orientation = (0.0, 0.0, 0.0, 1.0)
        else:
            raise InputError(f"scene shapes must be Box or Sphere, got {type(shape).__name__}")
        return pybullet.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis, basePosition=shape.center,
            baseOrientation=orientation, physicsClientId=cid,
        )

    # --- state ----------------------------------------------------------------------------

    def reset(self, q) -> None:
        """Put the joints at ``q = (theta1, theta2, d)`` (rad, rad, m) at rest, without physics.

        Raises :class:`~rcm_edu.errors.JointLimitError` outside the limits and
        :class:`~rcm_edu.errors.InputError` for NaN or a shape other than (3,).
        """
        q = self.params.check_q(q)
        if q.shape != (3,):
            raise InputError(f"reset takes one pose q of shape (3,), got shape {q.shape}")
        for j, value in zip(self.joint_indices, q, strict=True):
            pybullet.resetJointState(self.robot_id, j, float(value), 0.0, physicsClientId=self.client)

    @property
    def q(self) -> np.ndarray:
        """The joint values ``(theta1, theta2, d)`` read from PyBullet (rad, rad, m), where motions start.

        A joint at most its :data:`LIMIT_TOLERANCE` past a limit reads as at the limit: PyBullet's servos
        leave a joint stopped at a limit microradians (or micrometres) past it, a pose nothing may be asked to start
        from (every plan and view checks its poses against the limits). The logs of :meth:`run` keep
        PyBullet's own values.
        """
        states = pybullet.getJointStates(self.robot_id, self.joint_indices, physicsClientId=self.client)
        q = np.array([s[0] for s in states])
        inside = np.clip(q, self.params.limits[:, 0], self.params.limits[:, 1])
        return np.where(np.abs(q - inside) <= np.array(LIMIT_TOLERANCE), inside, q)

    @property
    def qd(self) -> np.ndarray:
        """The joint velocities read from PyBullet (rad/s, rad/s, m/s)."""
        states = pybullet.getJointStates(self.robot_id, self.joint_indices, physicsClientId=self.client)
        return np.array([s[1] for s in states])

    def link_pose(self, link: int) -> np.ndarray:
        """``W_link T`` (4x4) of a robot link's URDF frame, as PyBullet computes it now (``link`` a joint index,
        0 to the robot's number of joints - 1; the fixed base has no link frame here)."""
        cid = self.client
        link = integer(link, "link", "RCMSim.link_pose", low=0,
                       high=pybullet.getNumJoints(self.robot_id, physicsClientId=cid) - 1)
        state = pybullet.getLinkState(self.robot_id, link, computeForwardKinematics=True, physicsClientId=cid)
        T = np.eye(4)
        T[:3, :3] = np.reshape(pybullet.getMatrixFromQuaternion(state[5]), (3, 3))
        T[:3, 3] = state[4]
        return T

    def tip_position(self) -> np.ndarray:
        """The needle tip in the world (m), read from PyBullet's tip link."""
        return self.link_pose(self.tip_link)[:3, 3]

    def camera_pose(self) -> np.ndarray:
        """``W_cam T``, the optical frame in the world (4x4), read from PyBullet's camera link."""
        return self.link_pose(self.camera_link)

    # --- contacts and rays ------------------------------------------------------------------

    def set_robot_collisions(self, enabled: bool) -> None:
        """Whether the robot's links touch the table and the targets (on, PyBullet's way, by default).

        Off, the needle passes through the scene: touching a target neither pushes it (targets
        are static anyway) nor makes the needle bounce off or stop short, so the tip can rest on
        a surface. The click app turns them off and plans approaches that keep the needle out of
        the objects (:meth:`scene_hit`). Collision filter groups: :data:`SCENE_GROUP`,
        :data:`ROBOT_GROUP` (by default PyBullet lets a pair collide only when each body's group is in the other's
        mask, ``(groupA & maskB) and (groupB & maskA)``; both masks change, so either rule gives
        the same result).
        """
        enabled = flag(enabled, "enabled", "RCMSim.set_robot_collisions")
        cid = self.client
        for link in range(-1, pybullet.getNumJoints(self.robot_id, physicsClientId=cid)):
            pybullet.setCollisionFilterGroupMask(self.robot_id, link, ROBOT_GROUP, SCENE_GROUP if enabled else 0,
                                                 physicsClientId=cid)
        for body in (self.table_id, *self.target_ids):
            mask = SCENE_GROUP | (ROBOT_GROUP if enabled else 0)
            pybullet.setCollisionFilterGroupMask(body, -1, SCENE_GROUP, mask, physicsClientId=cid)
            # The fixed base and the static scene never move: no contacts between them, as by default.
            pybullet.setCollisionFilterPair(self.robot_id, body, -1, -1, 0, physicsClientId=cid)

    def scene_hit(self, start, end) -> tuple[int, np.ndarray] | None:
        """The first table or target surface on the segment ``start -> end`` (world, m), or None.

        Returns ``(body id, world point)``: exact, from the scene's geometry
        (:func:`rcm_edu.scene.cast_rays`), not from PyBullet (its ``rayTest`` is off by about a
        millimetre on small boxes and spheres, ``notebooks/03_camera.ipynb``). The robot's links are
        not part of the scene. A segment that starts inside a body, or on its surface heading in, meets
        it at ``start`` (``rayTest`` misses a body it starts deep inside); one leaving a surface does
        not meet that body; an empty segment (``start == end``) meets nothing.
        """
        a, b = as_vectors(start, "start", where="RCMSim.scene_hit"), as_vectors(end, "end", where="RCMSim.scene_hit")
        if a.shape != (3,) or b.shape != (3,):
            raise InputError(f"scene_hit takes two points of shape (3,), got {a.shape} and {b.shape}")
        self.client  # noqa: B018 -- a closed sim raises SimClosedError, though the cast needs no PyBullet
        if np.array_equal(a, b):
            return None
        index, t = cast_rays(self.scene, a, b - a)
        if index < 0 or t > 1.0:
            return None
        return (self.table_id, *self.target_ids)[int(index)], a + float(t) * (b - a)

    # --- the camera -------------------------------------------------------------------------

    def render(self, camera: PinholeCamera | CameraSpec | None = None) -> Frame:
        """Render the eye-in-hand camera (TinyRenderer): colour, metric depth and body ids.

        ``camera`` renders another camera model from the same pose (e.g. a small live preview);
        by default the sim's own :attr:`camera`, the one a click is measured on. The view and
        projection matrices come from :mod:`rcm_edu.frustum`.

        >>> with RCMSim(camera=PinholeCamera.from_spec(CameraSpec(160, 90))) as sim:
        ...     frame = sim.render()
        >>> abs(float(frame.pixel_to_world(10, 45)[2])) < 1e-5  # a pixel on the table top, z = 0
        True
        """
        instance(camera, (PinholeCamera, CameraSpec, type(None)), "camera", "RCMSim.render")
        cam = self.camera if camera is None else camera
        if isinstance(cam, CameraSpec):
            cam = PinholeCamera.from_spec(cam)
        T = self.camera_pose()
        _, _, rgba, buffer, seg = pybullet.getCameraImage(
            cam.width, cam.height, view_matrix(T), projection_matrix(cam),
            renderer=pybullet.ER_TINY_RENDERER, physicsClientId=self.client,
        )
        shape = (cam.height, cam.width)
        rgb = np.ascontiguousarray(np.reshape(rgba, (*shape, 4))[..., :3], dtype=np.uint8)
        depth = linearize_depth(np.reshape(buffer, shape), cam.near, cam.far)
        return Frame(rgb, depth, np.reshape(seg, shape).astype(np.int32), cam, T, self.q)

    # --- control (rcm_edu.control): trajectories under the controllers, in simulated time --

    @property
    def model(self) -> RobotModel:
        """The controllers' model of the robot: the nominal URDF in a PyBullet client of its own.

        It is never stepped and never given a payload, so a payload set with :meth:`set_payload`
        is a disturbance the controllers do not know of.
        """
        self.client  # noqa: B018 -- a closed sim has no model (SimClosedError), not even the closed one it had
        if getattr(self, "_model", None) is None:
            self._model = RobotModel(self.params)
        return self._model

    def set_payload(self, mass: float) -> None:
        """Add ``mass`` (kg) at the needle tip (the tip link), in the simulated robot only; 0 removes it."""
        mass = real(mass, "mass", "RCMSim.set_payload", low=0.0, unit="kg")
        if getattr(self, "_tip_mass", None) is None:
            self._tip_mass = pybullet.getDynamicsInfo(self.robot_id, self.tip_link, physicsClientId=self.client)[0]
        pybullet.changeDynamics(self.robot_id, self.tip_link, mass=self._tip_mass + mass, physicsClientId=self.client)

    @property
    def payload(self) -> float:
        """The mass added at the tip by :meth:`set_payload`, kg."""
        mass = pybullet.getDynamicsInfo(self.robot_id, self.tip_link, physicsClientId=self.client)[0]
        return 0.0 if getattr(self, "_tip_mass", None) is None else mass - self._tip_mass

    def run(self, trajectory, controller, hold: float = 0.3, time_step: float = CONTROL_TIME_STEP,
            effort_limits=None) -> control.Response:
        """Follow ``trajectory`` under ``controller`` to its end: :meth:`run_steps` run to completion."""
        motion = self._motion(trajectory, controller, hold, time_step, effort_limits, 50, "RCMSim.run")
        return _run_to_end(self._run_steps(*motion))

    def run_steps(self, trajectory, controller, hold: float = 0.3, time_step: float = CONTROL_TIME_STEP,
                  effort_limits=None, chunk: int = 50):
        """Follow ``trajectory`` from the current state under ``controller`` for its duration plus ``hold`` (s).

        ``controller`` is any :class:`~rcm_edu.control.Controller`: its ``reset()`` runs once, then its
        ``command(step)`` once per physics step of ``time_step`` (s, simulated time; PyBullet's previous step
        is restored afterwards), given a :class:`~rcm_edu.control.ControlStep` (the joints read now, the
        trajectory's reference, :attr:`model` and the effort limits). A
        :class:`~rcm_edu.control.JointEfforts` command is clipped to ``effort_limits`` (default
        :func:`rcm_edu.control.effort_limits`) and applied in TORQUE_CONTROL, with PyBullet's motors
        switched off (VELOCITY_CONTROL with force 0); a :class:`~rcm_edu.control.PositionTarget`
        runs PyBullet's POSITION_CONTROL with those limits as its maximum forces. Afterwards the joints hold
        the final pose with POSITION_CONTROL. :class:`~rcm_edu.control.PDGravity` and
        :class:`~rcm_edu.control.ComputedTorque` command efforts (their integral of the error stops while an
        effort saturates), :class:`~rcm_edu.control.BuiltinPosition` a position target.

        Every command sent is stepped: the log's last state gets none (PyBullet would add a torque
        sent after the last step to the next motion's first step), and its ``tau`` row repeats the
        effort of the step that led to it.

        Returns a generator, so that a caller (the click app) can render or serve events between
        chunks: it yields the simulated time (s) every ``chunk`` physics steps, just before the
        step's command is sent, starting at t = 0, and returns the :class:`~rcm_edu.control.Response`.
        Closing it early stops the motion where it is (the joints then hold that pose).

        Bounded work: ``time_step`` lies in [1e-4, 0.01] s and the motion, ``trajectory.duration + hold``,
        lasts at most :data:`~rcm_edu.validation.MAX_MOTION_TIME` s. Bad arguments raise
        :class:`~rcm_edu.errors.InputError` here, when it is called, not at the generator's first step.
        """
        return self._run_steps(*self._motion(trajectory, controller, hold, time_step, effort_limits, chunk,
                                             "RCMSim.run_steps"))

    def _motion(self, trajectory, controller, hold, time_step, effort_limits, chunk, where: str) -> tuple:
        """The arguments of :meth:`run_steps` checked, for :meth:`_run_steps`: errors name ``where``."""
        self.client  # noqa: B018 -- a closed sim raises SimClosedError when called, not at the first step
        chunk = integer(chunk, "chunk", where, low=1, unit="physics steps")
        control.check_controller(controller, "controller", where)
        if not callable(trajectory) or not hasattr(trajectory, "duration"):
            raise InputTypeError(f"{where}: trajectory must be a rcm_edu.control trajectory, got "
                                 f"{type(trajectory).__name__}")
        duration = motion_time(trajectory.duration, "trajectory.duration", where)
        hold = motion_time(hold, "hold", where)
        motion_time(duration + hold, "trajectory.duration + hold", where)
        limits = (control.effort_limits() if effort_limits is None
                  else as_vectors(effort_limits, "effort_limits", where=where))
        if limits.shape != (3,) or (limits <= 0).any():
            raise InputError(f"{where}: effort_limits must be 3 values > 0, got {limits}")
        dt = real(time_step, "time_step", where, low=1e-4, high=0.01, unit="s")
        return trajectory, controller, hold, dt, limits, chunk, where

    def _run_steps(self, trajectory, controller, hold: float, dt: float, limits: np.ndarray, chunk: int, where: str):
        """The generator of :meth:`run_steps`, on checked arguments (``dt`` is the time step, s); errors name
        ``where``."""
        cid, body, joints = self.client, self.robot_id, list(self.joint_indices)
        n = int(math.ceil((trajectory.duration + hold) / dt - 1e-9))
        t = dt * np.arange(n + 1)
        q_ref, qd_ref, qdd_ref = trajectory(t)
        log = {k: np.empty((n + 1, 3)) for k in ("q", "qd", "tau", "tip")}
        model = self.model
        previous_step = pybullet.getPhysicsEngineParameters(physicsClientId=cid)["fixedTimeStep"]
        pybullet.setPhysicsEngineParameter(fixedTimeStep=dt, physicsClientId=cid)
        motors_on = True  # PyBullet's motors (the hold's servo): TORQUE_CONTROL adds to them unless switched off
        try:
            controller.reset()
            for k in range(n + 1):
                states = pybullet.getJointStates(body, joints, physicsClientId=cid)
                q = np.array([s[0] for s in states])
                qd = np.array([s[1] for s in states])
                log["q"][k], log["qd"][k] = q, qd
                log["tip"][k] = pybullet.getLinkState(body, self.tip_link, computeForwardKinematics=True,
                                                      physicsClientId=cid)[4]
                if k % chunk == 0:  # before this step's command: closed here, the motion leaves none pending
                    yield float(t[k])
                if k == n:  # no step follows the last state, so no command: PyBullet would apply it later
                    log["tau"][k] = log["tau"][k - 1] if k else 0.0
                    break
                command = controller.command(
                    control.ControlStep(float(t[k]), dt, q, qd, q_ref[k], qd_ref[k], qdd_ref[k], model, limits))
                if isinstance(command, control.JointEfforts):
                    if motors_on:  # off: VELOCITY_CONTROL with force 0
                        pybullet.setJointMotorControlArray(body, joints, pybullet.VELOCITY_CONTROL,
                                                           forces=[0.0] * 3, physicsClientId=cid)
                        motors_on = False
                    tau = np.minimum(np.maximum(command.tau, -limits), limits)  # np.clip, in a third of the time
                    pybullet.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL,
                                                       forces=tau.tolist(), physicsClientId=cid)
                elif isinstance(command, control.PositionTarget):
                    motors_on = True
                    pybullet.setJointMotorControlArray(
                        body, joints, pybullet.POSITION_CONTROL, targetPositions=command.q.tolist(),
                        targetVelocities=command.qd.tolist(), forces=limits.tolist(),
                        positionGains=[command.position_gain] * 3, velocityGains=[command.velocity_gain] * 3,
                        physicsClientId=cid,
                    )
                    tau = None
                else:
                    raise InputTypeError(f"{where}: {controller.name}'s command(step) returned "
                                         f"{type(command).__name__}, not a rcm_edu.control.JointEfforts or "
                                         "PositionTarget")
                pybullet.stepSimulation(physicsClientId=cid)
                if tau is None:  # the effort the position motors applied over that step
                    states = pybullet.getJointStates(body, joints, physicsClientId=cid)
                    tau = np.array([s[3] for s in states])
                log["tau"][k] = tau
        finally:
            pybullet.setPhysicsEngineParameter(fixedTimeStep=previous_step, physicsClientId=cid)
            self.hold()
        return control.Response(t, log["q"], log["qd"], q_ref, log["tau"], log["tip"], controller.name, limits)

    def hold(self, q=None) -> None:
        """Hold the joints at ``q`` (default: where they are) with POSITION_CONTROL at the actuator limits."""
        q = self.q if q is None else self.params.check_q(q)
        pybullet.setJointMotorControlArray(
            self.robot_id, list(self.joint_indices), pybullet.POSITION_CONTROL, targetPositions=q.tolist(),
            targetVelocities=[0.0] * 3, forces=control.effort_limits().tolist(), physicsClientId=self.client,
        )

    def default_controller(self) -> control.ComputedTorque:
        """The controller :meth:`move_tip_to` uses: computed torque with integral action.

        Gains per unit inertia from :func:`rcm_edu.control.spec_gains` for :data:`rcm_edu.control.SPEC`
        with :data:`rcm_edu.control.MOVE_TIME_BUDGET` for the trajectory, critically damped, the
        integral pole at half the natural frequency (it removes the error of an unmodelled payload).
        """
        gains = control.spec_gains(control.SPEC, np.ones(3), control.MOVE_TIME_BUDGET, integral_ratio=0.5)
        return control.ComputedTorque(*gains, name="computed torque + integral")

    def move_tip_to(self, p, controller=None, duration: float | None = None, path: str = "joint",
                    hold: float = 0.3) -> control.MoveResult:
        """Move the tip to ``p`` (world, m) under physics: :meth:`move_tip_steps` run to completion."""
        return _run_to_end(self._move_tip_steps(*self._move(p, controller, duration, path, hold, 50,
                                                            "RCMSim.move_tip_to")))

    def move_tip_steps(self, p, controller=None, duration: float | None = None, path: str = "joint",
                       hold: float = 0.3, chunk: int = 50):
        """Move the tip to ``p`` (world, m) under physics and return what happened.

        Plans ``ik(p, q_ref=q)`` from the current pose ``q``, then a quintic trajectory: in joint
        space (``path="joint"``) or along the straight tip line (``path="line"``), lasting
        ``duration`` (s) or, by default, the shortest within :func:`rcm_edu.control.velocity_limits`
        and :meth:`acceleration_limits`. Runs it with :meth:`run` under ``controller`` (default
        :meth:`default_controller`) and logs ``hold`` s more.

        An unreachable target (or a line that leaves the workspace) gives ``ok=False``, the reason
        in ``message`` and the robot unmoved; bad input (NaN, a wrong shape, a
        ``duration`` or ``hold`` beyond :data:`~rcm_edu.validation.MAX_MOTION_TIME`) raises
        :class:`~rcm_edu.errors.InputError` here, when it is called. ``ok`` is True when the tip
        ends within ``SPEC.tolerance`` of ``p``.

        Returns a generator like :meth:`run_steps` (it yields the simulated time every ``chunk``
        physics steps, planning from the pose where it starts) that returns the
        :class:`~rcm_edu.control.MoveResult`; :meth:`move_tip_to` runs it to the end.
        """
        return self._move_tip_steps(*self._move(p, controller, duration, path, hold, chunk, "RCMSim.move_tip_steps"))

    def _move(self, p, controller, duration, path, hold, chunk, where: str) -> tuple:
        """The arguments of :meth:`move_tip_steps` checked, for :meth:`_move_tip_steps`: errors name ``where``."""
        self.client  # noqa: B018 -- a closed sim raises SimClosedError when called, not at the first step
        p = as_vectors(p, "p", where=where)
        if p.shape != (3,):
            raise InputError(f"{where} takes one target p of shape (3,), got shape {p.shape}")
        choice(path, ("joint", "line"), "path", where)
        if duration is not None:
            duration = motion_time(duration, "duration", where, allow_zero=False)
        hold = motion_time(hold, "hold", where)
        chunk = integer(chunk, "chunk", where, low=1, unit="physics steps")
        if controller is not None and getattr(controller, "mode", None) not in ("torque", "position"):
            raise InputTypeError(f"{where}: controller must be a rcm_edu.control controller, got "
                                 f"{type(controller).__name__}")
        return p, controller, duration, path, hold, chunk, where

    def _move_tip_steps(self, p, controller, duration, path, hold, chunk, where):
        """The generator of :meth:`move_tip_steps`, on checked arguments."""
        controller = controller or self.default_controller()
        q0 = self.q
        try:
            q1 = ik(p, self.params, q_ref=q0)
            if path == "line":
                traj = control.cartesian_line(q0, p, duration, control.velocity_limits(), self.acceleration_limits(),
                                              self.params)
            else:
                traj = control.quintic(q0, q1, duration, control.velocity_limits(), self.acceleration_limits(),
                                       self.params)
        except (UnreachableError, JointLimitError) as exc:
            tip = self.tip_position()
            return control.MoveResult(False, str(exc), q0, tip, float(np.linalg.norm(tip - p)), p)
        motion = self._motion(traj, controller, hold, CONTROL_TIME_STEP, None, chunk, where)
        response = yield from self._run_steps(*motion)
        tip = self.tip_position()
        error = float(np.linalg.norm(tip - p))
        ok = error <= control.SPEC.tolerance
        message = (f"tip reached {1e3 * error:.3f} mm from the target in {traj.duration:.3f} s + {hold:.3f} s"
                   + ("" if ok else f" (more than {1e3 * control.SPEC.tolerance:.1f} mm)"))
        return control.MoveResult(ok, message, self.q, tip, error, p, response)

    def acceleration_limits(self, samples: int = 256, share: float = 0.5) -> np.ndarray:
        """Joint accelerations (rad/s^2, rad/s^2, m/s^2) that use ``share`` of each actuator's effort.

        ``share * (effort limit - largest gravity load) / largest effective inertia``, both taken
        over ``samples`` poses of the workspace (seeded) on the controllers' :attr:`model`; the rest
        of the effort is left for feedback.
        """
        self.client  # noqa: B018 -- a closed sim raises SimClosedError, cached limits or not
        samples = integer(samples, "samples", "RCMSim.acceleration_limits", low=1, high=100_000)
        share = real(share, "share", "RCMSim.acceleration_limits", low=0.0, high=1.0, low_open=True)
        cache = self.__dict__.setdefault("_acceleration_limits", {})
        if (samples, share) not in cache:
            rng = np.random.default_rng(0)
            lim = self.params.limits
            poses = rng.uniform(lim[:, 0], lim[:, 1], size=(samples, 3))
            inertia = np.array([np.diag(self.model.mass_matrix(q)) for q in poses]).max(axis=0)
            gravity = np.abs([self.model.gravity(q) for q in poses]).max(axis=0)
            cache[samples, share] = share * (control.effort_limits() - gravity) / inertia
        return cache[samples, share]

    # --- lifetime ---------------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the PyBullet client, and the controllers' model if one was made (also done when
        the sim is garbage collected)."""
        if getattr(self, "_model", None) is not None:
            self._model.close()
        self._finalizer()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return not self._finalizer.alive

    def __enter__(self) -> RCMSim:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else f"client {self._client}, q = {np.round(self.q, 4).tolist()}"
        return f"<RCMSim {state}, {len(self.target_ids)} targets>"


class RobotModel:
    """The nominal robot as a model for controllers: PyBullet's rigid-body algorithms on a copy.

    The copy lives in its own ``DIRECT`` client (gravity :data:`GRAVITY`) and is never stepped;
    :meth:`inverse_dynamics` is ``pybullet.calculateInverseDynamics`` (``M qdd + C qd + g``) and
    :meth:`mass_matrix` is ``pybullet.calculateMassMatrix``. Efforts in (N m, N m, N).

    >>> model = RobotModel()
    >>> bool(np.allclose(model.inverse_dynamics([0, -1, 0.2], [0, 0, 0], [1, 0, 0])[0],
    ...                  model.mass_matrix([0, -1, 0.2])[0, 0]))
    True
    """

    def __init__(self, params: RCMParams | None = None):
        self.params = default(params, RCMParams, "params", "RobotModel")
        self._client, self.robot_id = _world_with_robot(self.params)
        self._finalizer = weakref.finalize(self, _disconnect, self._client)

    @property
    def client(self) -> int:
        """The PyBullet client id; :class:`~rcm_edu.errors.ClosedError` once the model is closed (PyBullet
        reuses a freed id for the next world it connects)."""
        if not self._finalizer.alive:
            raise ClosedError(f"this RobotModel is closed (it was PyBullet client {self._client}): make a new one")
        return self._client

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return not self._finalizer.alive

    @staticmethod
    def _list(x, name: str) -> list[float]:
        x = as_vectors(x, name, where="RobotModel")
        if x.shape != (3,):
            raise InputError(f"{name} must have shape (3,), got {x.shape}")
        return x.tolist()

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """``M(q) qdd + C(q, qd) qd + g(q)``: the efforts that give ``qdd`` at ``(q, qd)``."""
        return np.array(pybullet.calculateInverseDynamics(
            self.robot_id, self._list(q, "q"), self._list(qd, "qd"), self._list(qdd, "qdd"),
            physicsClientId=self.client,
        ))

    def mass_matrix(self, q) -> np.ndarray:
        """The joint-space inertia matrix ``M(q)``, (3, 3): kg m^2, kg m and kg."""
        return np.array(pybullet.calculateMassMatrix(self.robot_id, self._list(q, "q"), physicsClientId=self.client))

    def gravity(self, q) -> np.ndarray:
        """``g(q)``: the efforts that hold the robot still at ``q`` against gravity."""
        return self.inverse_dynamics(q, np.zeros(3), np.zeros(3))

    def close(self) -> None:
        """Disconnect the model's PyBullet client."""
        self._finalizer()
