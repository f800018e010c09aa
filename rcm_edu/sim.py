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

from . import control, motion
from ._pybullet import pybullet
from .camera import PinholeCamera, linearize_depth
from .errors import ClosedError, InputError, SimClosedError
from .frame import Frame
from .frustum import projection_matrix, view_matrix
from .motion import CONTROL_TIME_STEP, run_to_end
from .params import CameraSpec, RCMParams
from .robot import JOINT_NAMES, LINK_NAMES, urdf
from .scene import Box, Scene, Sphere, cast_rays, default_scene
from .validation import as_vectors, default, flag, instance, integer, real

#: Gravity in the world frame, m/s^2.
GRAVITY = (0.0, 0.0, -9.81)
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


def _add_body(client: int, shape: Box | Sphere) -> int:
    """A static body (mass 0: nothing pushes it) with the shape's exact geometry and colour."""
    if isinstance(shape, Box):
        col = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=shape.half_extents, physicsClientId=client)
        vis = pybullet.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=shape.half_extents, rgbaColor=shape.rgba, physicsClientId=client
        )
        orientation = (0.0, 0.0, math.sin(shape.yaw / 2), math.cos(shape.yaw / 2))
    elif isinstance(shape, Sphere):
        col = pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=shape.radius, physicsClientId=client)
        vis = pybullet.createVisualShape(
            pybullet.GEOM_SPHERE, radius=shape.radius, rgbaColor=shape.rgba, physicsClientId=client
        )
        orientation = (0.0, 0.0, 0.0, 1.0)
    else:
        raise InputError(f"scene shapes must be Box or Sphere, got {type(shape).__name__}")
    return pybullet.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis, basePosition=shape.center,
        baseOrientation=orientation, physicsClientId=client,
    )


def _joints_and_links(client: int, robot: int) -> tuple[dict[str, int], dict[str, int]]:
    """The robot's joint indices by joint name and link indices by link name (a link's index is its joint's)."""
    joints, links = {}, {}
    for j in range(pybullet.getNumJoints(robot, physicsClientId=client)):
        info = pybullet.getJointInfo(robot, j, physicsClientId=client)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    return joints, links


def _pinhole(camera, default_camera, where: str) -> PinholeCamera:
    """``camera`` as a :class:`PinholeCamera` (a :class:`CameraSpec` made into one); None is ``default_camera``,
    or the default spec's camera when that is None too."""
    instance(camera, (PinholeCamera, CameraSpec, type(None)), "camera", where)
    if camera is None and default_camera is not None:
        return default_camera
    return camera if isinstance(camera, PinholeCamera) else PinholeCamera.from_spec(camera)


def _camera_image(client: int, cam: PinholeCamera, T_world_cam: np.ndarray) -> tuple[np.ndarray, ...]:
    """TinyRenderer's image of ``cam`` at ``T_world_cam``: colour (h, w, 3) uint8, metric depth (m) and body ids,
    through the view and projection matrices of :mod:`rcm_edu.frustum`."""
    _, _, rgba, buffer, seg = pybullet.getCameraImage(
        cam.width, cam.height, view_matrix(T_world_cam), projection_matrix(cam),
        renderer=pybullet.ER_TINY_RENDERER, physicsClientId=client,
    )
    shape = (cam.height, cam.width)
    rgb = np.ascontiguousarray(np.reshape(rgba, (*shape, 4))[..., :3], dtype=np.uint8)
    depth = linearize_depth(np.reshape(buffer, shape), cam.near, cam.far)
    return rgb, depth, np.reshape(seg, shape).astype(np.int32)


def _set_collisions(client: int, robot: int, scene_bodies: tuple[int, ...], enabled: bool) -> None:
    """Whether the robot's links and the (static) scene bodies collide, by their filter groups and masks."""
    for link in range(-1, pybullet.getNumJoints(robot, physicsClientId=client)):
        pybullet.setCollisionFilterGroupMask(robot, link, ROBOT_GROUP, SCENE_GROUP if enabled else 0,
                                             physicsClientId=client)
    for body in scene_bodies:
        mask = SCENE_GROUP | (ROBOT_GROUP if enabled else 0)
        pybullet.setCollisionFilterGroupMask(body, -1, SCENE_GROUP, mask, physicsClientId=client)
        # The fixed base and the static scene never move: no contacts between them, as by default.
        pybullet.setCollisionFilterPair(robot, body, -1, -1, 0, physicsClientId=client)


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
        self.camera = _pinhole(camera, None, "RCMSim")
        seed = integer(seed, "seed", "RCMSim")
        self.scene = default_scene(seed) if scene is None else instance(scene, Scene, "scene", "RCMSim")
        self._client, self.robot_id = _world_with_robot(self.params)
        self._finalizer = weakref.finalize(self, _disconnect, self._client)
        self._model, self._tip_mass, self._acceleration_limits = None, None, {}  # made when first asked for
        joints, links = _joints_and_links(self._client, self.robot_id)
        self.joint_indices = tuple(joints[name] for name in JOINT_NAMES)
        self.link_indices = {name: links.get(name, -1) for name in LINK_NAMES}
        self.tip_link = self.link_indices["tip"]
        self.camera_link = self.link_indices["camera"]
        self.table_id = _add_body(self._client, self.scene.table)
        self.target_ids = tuple(_add_body(self._client, t) for t in self.scene.targets)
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
        _set_collisions(self.client, self.robot_id, (self.table_id, *self.target_ids), enabled)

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
        cam = _pinhole(camera, self.camera, "RCMSim.render")
        T = self.camera_pose()
        return Frame(*_camera_image(self.client, cam, T), cam, T, self.q)

    # --- motion under physics: rcm_edu.motion runs it; the controllers' model and the payload are the sim's --

    @property
    def model(self) -> RobotModel:
        """The controllers' model of the robot: the nominal URDF in a PyBullet client of its own.

        It is never stepped and never given a payload, so a payload set with :meth:`set_payload`
        is a disturbance the controllers do not know of.
        """
        self.client  # noqa: B018 -- a closed sim has no model (SimClosedError), not even the closed one it had
        if self._model is None:
            self._model = RobotModel(self.params)
        return self._model

    def set_payload(self, mass: float) -> None:
        """Add ``mass`` (kg) at the needle tip (the tip link), in the simulated robot only; 0 removes it."""
        mass = real(mass, "mass", "RCMSim.set_payload", low=0.0, unit="kg")
        if self._tip_mass is None:
            self._tip_mass = pybullet.getDynamicsInfo(self.robot_id, self.tip_link, physicsClientId=self.client)[0]
        pybullet.changeDynamics(self.robot_id, self.tip_link, mass=self._tip_mass + mass, physicsClientId=self.client)

    @property
    def payload(self) -> float:
        """The mass added at the tip by :meth:`set_payload`, kg."""
        mass = pybullet.getDynamicsInfo(self.robot_id, self.tip_link, physicsClientId=self.client)[0]
        return 0.0 if self._tip_mass is None else mass - self._tip_mass

    def run(self, trajectory, controller, hold: float = 0.3, time_step: float = CONTROL_TIME_STEP,
            effort_limits=None) -> control.Response:
        """Follow ``trajectory`` under ``controller`` to its end: :meth:`run_steps` run to completion."""
        return run_to_end(motion.run_steps(self, trajectory, controller, hold, time_step, effort_limits, 50,
                                           "RCMSim.run"))

    def run_steps(self, trajectory, controller, hold: float = 0.3, time_step: float = CONTROL_TIME_STEP,
                  effort_limits=None, chunk: int = 50):
        """Follow ``trajectory`` from the current state under ``controller`` (any
        :class:`~rcm_edu.control.Controller`) for its duration plus ``hold`` (s), in steps of ``time_step`` (s).

        A generator of the simulated time every ``chunk`` physics steps that returns the logged
        :class:`~rcm_edu.motion.SimResponse`: :func:`rcm_edu.motion.run_steps` says how.
        """
        return motion.run_steps(self, trajectory, controller, hold, time_step, effort_limits, chunk,
                                "RCMSim.run_steps")

    def hold(self, q=None) -> None:
        """Hold the joints at ``q`` (default: where they are) with POSITION_CONTROL at the actuator limits."""
        motion.hold(self, self.q if q is None else self.params.check_q(q))

    def default_controller(self) -> control.ComputedTorque:
        """The moves' controller: computed torque with integral action (:func:`rcm_edu.motion.default_controller`)."""
        return motion.default_controller()

    def move_tip_to(self, p, controller=None, duration: float | None = None, path: str = "joint",
                    hold: float = 0.3) -> control.MoveResult:
        """Move the tip to ``p`` (world, m) under physics: :meth:`move_tip_steps` run to completion."""
        return run_to_end(motion.move_tip_steps(self, p, controller, duration, path, hold, 50, "RCMSim.move_tip_to"))

    def move_tip_steps(self, p, controller=None, duration: float | None = None, path: str = "joint",
                       hold: float = 0.3, chunk: int = 50):
        """Move the tip to ``p`` (world, m) under physics, planned from where it is (``path`` "joint" or "line").

        A generator like :meth:`run_steps` that returns the :class:`~rcm_edu.control.MoveResult` (``ok=False`` and the
        robot unmoved for an unreachable target): :func:`rcm_edu.motion.move_tip_steps` says how.
        """
        return motion.move_tip_steps(self, p, controller, duration, path, hold, chunk, "RCMSim.move_tip_steps")

    def move_joints_steps(self, waypoints, controller=None, duration=None, hold=0.3, chunk: int = 50):
        """Move the joints through ``waypoints`` (k, 3) (rad, rad, m) under physics, one quintic leg to each.

        A generator like :meth:`run_steps` that returns one :class:`~rcm_edu.control.MoveResult` per waypoint:
        :func:`rcm_edu.motion.move_joints_steps` says how.
        """
        return motion.move_joints_steps(self, waypoints, controller, duration, hold, chunk, "RCMSim.move_joints_steps")

    def acceleration_limits(self, samples: int = 256, share: float = 0.5) -> np.ndarray:
        """Joint accelerations (rad/s^2, rad/s^2, m/s^2) that use ``share`` of each actuator's effort, the rest left
        for feedback: :func:`rcm_edu.motion.acceleration_limits` on :attr:`model`, computed once per argument pair."""
        where = "RCMSim.acceleration_limits"
        self.client  # noqa: B018 -- a closed sim raises SimClosedError, cached limits or not
        key = (integer(samples, "samples", where, low=1, high=100_000),
               real(share, "share", where, low=0.0, high=1.0, low_open=True))
        if key not in self._acceleration_limits:
            self._acceleration_limits[key] = motion.acceleration_limits(self.model, *key, where=where)
        return self._acceleration_limits[key]

    # --- lifetime ---------------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the PyBullet client, and the controllers' model if one was made (also done when
        the sim is garbage collected)."""
        if self._model is not None:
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
        """``x`` as 3 finite floats; a float array of shape (3,), what controllers pass at every step, is checked
        fast (the full check costs several times PyBullet's inverse dynamics)."""
        if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (3,):
            values = x.tolist()
            if all(map(math.isfinite, values)):
                return values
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
