"""Motion under physics: the control loop of an :class:`~rcm_edu.sim.RCMSim`, and the moves planned on it.

Functions of a sim, which :class:`~rcm_edu.sim.RCMSim`'s methods of the same names call (``sim.run_steps(...)``
is ``run_steps(sim, ...)``): :func:`run_steps` follows a trajectory under any
:class:`~rcm_edu.control.Controller` in PyBullet's physics and logs it; :func:`move_tip_steps` and
:func:`move_joints_steps` plan quintic moves from where the robot is and run them; :func:`acceleration_limits`
is what the plans may ask of the actuators. Each checks its arguments when called and returns a generator that
yields the simulated time every ``chunk`` physics steps, so a caller can render or serve events between chunks;
:func:`run_to_end` runs one to its end. Joint order ``q = (theta1, theta2, d)`` in (rad, rad, m), efforts in
(N m, N m, N), world frame, simulated time in s. Introduced in ``notebooks/05_control.ipynb``.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import control
from ._pybullet import pybullet
from .errors import InputError, InputTypeError, JointLimitError, UnreachableError
from .kinematics import ik, tip_position
from .validation import as_vectors, choice, describe, integer, motion_time, real, real_array

if TYPE_CHECKING:
    from .sim import RCMSim

#: Physics and control step of :func:`run_steps` by default, s of simulated time (1 kHz).
CONTROL_TIME_STEP = 1e-3
#: The most waypoints :func:`move_joints_steps` takes in one call.
MAX_WAYPOINTS = 16


def run_to_end(steps):
    """Run a motion generator (:func:`run_steps`, :func:`move_tip_steps`, ...) to its end; its return value."""
    while True:
        try:
            next(steps)
        except StopIteration as stop:
            return stop.value


@dataclass(frozen=True, eq=False)
class SimResponse(control.Response):
    """A :class:`~rcm_edu.control.Response` as :func:`run_steps` logs it: the tip computed from the logged joints,
    and PyBullet's own tip link sampled to check it.

    ``tip`` (n, 3) is ``rcm_edu.tip_position(q)`` of each logged pose (the symbolic model's forward kinematics),
    computed after the motion: reading PyBullet's tip link at every step would cost more than the controllers'
    inverse dynamics. PyBullet's tip link is read where the log is sampled, the independent check that the
    joints PyBullet reports and the model's kinematics agree (within 1e-8 m on the benchmark's moves: PyBullet's
    rounding; ``notebooks/05_control.ipynb`` checks 1e-7 m).

    Attributes
    ----------
    tip_steps : ndarray (m,) of int
        The rows of the log where PyBullet's tip link was read: every ``chunk``-th step (where the generator
        yields) and the last.
    tip_measured : ndarray (m, 3)
        PyBullet's tip link there (``pybullet.getLinkState``), world, m.
    """

    tip_steps: np.ndarray
    tip_measured: np.ndarray

    def __post_init__(self):
        super().__post_init__()
        for name in ("tip_steps", "tip_measured"):
            frozen = np.array(getattr(self, name))
            frozen.flags.writeable = False
            object.__setattr__(self, name, frozen)


# --------------------------------------------------------------------------------------------
# The control loop
# --------------------------------------------------------------------------------------------


def run_steps(sim: RCMSim, trajectory, controller, hold: float = 0.3, time_step: float = CONTROL_TIME_STEP,
              effort_limits=None, chunk: int = 50, where: str = "motion.run_steps"):
    """Follow ``trajectory`` from the current state under ``controller`` for its duration plus ``hold`` (s).

    ``controller`` is any :class:`~rcm_edu.control.Controller`: its ``reset()`` runs once, then its
    ``command(step)`` once per physics step of ``time_step`` (s, simulated time; PyBullet's previous step
    is restored afterwards), given a :class:`~rcm_edu.control.ControlStep` (the joints read now, the
    trajectory's reference, ``sim.model`` and the effort limits); a controller that also has
    ``command_on_floats`` (the package's torque controllers) is asked through that instead, the same command on
    Python floats (:meth:`rcm_edu.control.ComputedTorque.command_on_floats`). A
    :class:`~rcm_edu.control.JointEfforts` command is clipped to ``effort_limits`` (default
    :func:`rcm_edu.control.effort_limits`) and applied in TORQUE_CONTROL, with PyBullet's motors
    switched off (VELOCITY_CONTROL with force 0); a :class:`~rcm_edu.control.PositionTarget`
    runs PyBullet's POSITION_CONTROL with those limits as its maximum forces. Afterwards the joints hold
    the final pose with POSITION_CONTROL (``sim.hold()``). :class:`~rcm_edu.control.PDGravity` and
    :class:`~rcm_edu.control.ComputedTorque` command efforts (their integral of the error stops while an
    effort saturates), :class:`~rcm_edu.control.BuiltinPosition` a position target.

    Every command sent is stepped: the log's last state gets none (PyBullet would add a torque
    sent after the last step to the next motion's first step), and its ``tau`` row repeats the
    effort of the step that led to it. The log is a :class:`SimResponse`: the joints and efforts as PyBullet
    reports them at every step, the tip computed from those joints, and PyBullet's tip link read every
    ``chunk`` steps and at the end to check that tip.

    Returns a generator, so that a caller (the click app) can render or serve events between
    chunks: it yields the simulated time (s) every ``chunk`` physics steps, just before the
    step's command is sent, starting at t = 0, and returns the :class:`SimResponse`.
    Closing it early stops the motion where it is (the joints then hold that pose).

    Bounded work: ``time_step`` lies in [1e-4, 0.01] s and the motion, ``trajectory.duration + hold``,
    lasts at most :data:`~rcm_edu.validation.MAX_MOTION_TIME` s. Bad arguments raise
    :class:`~rcm_edu.errors.InputError` here, when it is called, not at the generator's first step; their
    messages name ``where``. The trajectory is evaluated here too, at every step time of the motion at once, and
    checked (finite, one row per step): the loop checks nothing per step but what a controller's command is.

    >>> from rcm_edu import CameraSpec, RCMSim
    >>> with RCMSim(camera=CameraSpec(160, 90)) as sim:
    ...     r = run_to_end(run_steps(sim, control.quintic(sim.q, [0.2, -1.0, 0.25], 0.3), control.BuiltinPosition()))
    >>> r.tip_steps[:3].tolist(), bool(abs(r.tip_measured - r.tip[r.tip_steps]).max() < 1e-6)
    ([0, 50, 100], True)
    """
    sim.client  # noqa: B018 -- a closed sim raises SimClosedError when called, not at the first step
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
    t = dt * np.arange(int(math.ceil((duration + hold) / dt - 1e-9)) + 1)
    return _steps(sim, t, _reference(trajectory, t, where), controller, dt, limits, chunk, where)


def _reference(trajectory, t: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``trajectory(t)`` at every step time ``t`` (s) of the motion, checked once, before it: ``(q_ref, qd_ref,
    qdd_ref)``, each a finite float array of shape ``(len(t), 3)``, else :class:`~rcm_edu.errors.InputError`."""
    reference = trajectory(t)
    try:
        q, qd, qdd = reference
    except (TypeError, ValueError):
        raise InputTypeError(f"{where}: trajectory(t) must return (q, qd, qdd), got {describe(reference)}") from None
    checked = []
    for name, x in (("q", q), ("qd", qd), ("qdd", qdd)):
        x = as_vectors(x, f"trajectory(t)'s {name}", where=where)
        if x.shape != (len(t), 3):
            raise InputError(f"{where}: trajectory(t)'s {name} must have shape ({len(t)}, 3) for the {len(t)} step "
                             f"times t, got shape {x.shape}")
        checked.append(x)
    return tuple(checked)


def _inverse_dynamics_on_floats(model):
    """``model.inverse_dynamics`` (a :class:`~rcm_edu.sim.RobotModel`) on 3 Python floats each, without its
    per-call checks: PyBullet's ``calculateInverseDynamics`` on the model's body. For a loop whose inputs are
    checked already (the trajectory before the motion, the joints as PyBullet reads them)."""
    return functools.partial(pybullet.calculateInverseDynamics, model.robot_id, physicsClientId=model.client)


def _steps(sim: RCMSim, t: np.ndarray, reference, controller, dt: float, limits: np.ndarray, chunk: int,
           where: str):
    """The generator of :func:`run_steps`, on checked arguments: ``t`` the step times (s), ``reference`` the
    trajectory there (checked), ``dt`` the time step (s).

    The loop does per step only what the physics needs: read the joints, ask the controller, apply its
    command, step. A controller with ``command_on_floats`` (:meth:`rcm_edu.control.ComputedTorque.command_on_floats`,
    :class:`~rcm_edu.control.PDGravity`'s too) is asked on Python floats, the reference taken from lists made
    once: no :class:`~rcm_edu.control.ControlStep` or :class:`~rcm_edu.control.JointEfforts` to build and check
    at every step. Any other controller gets ``command(ControlStep)``. The joints' states kept as Python floats
    and turned into arrays once, after the motion; the tip computed from them then.
    """
    cid, body, joints, tip_link = sim.client, sim.robot_id, list(sim.joint_indices), sim.tip_link
    get_states, send, step = pybullet.getJointStates, pybullet.setJointMotorControlArray, pybullet.stepSimulation
    torque_control = pybullet.TORQUE_CONTROL
    n, times, high = len(t) - 1, t.tolist(), limits.tolist()
    q_ref, qd_ref, qdd_ref = reference
    qs, qds, applied = [], [], []  # per step: the joints and their velocities as PyBullet reads them, the efforts
    tip_steps, tip_measured = [], []
    previous_step = pybullet.getPhysicsEngineParameters(physicsClientId=cid)["fixedTimeStep"]
    pybullet.setPhysicsEngineParameter(fixedTimeStep=dt, physicsClientId=cid)
    try:
        controller.reset()
        on_floats = getattr(controller, "command_on_floats", None)
        fast = None if on_floats is None else on_floats(_inverse_dynamics_on_floats(sim.model), dt, high)
        if fast is not None:
            r_q, r_qd, r_qdd = q_ref.tolist(), qd_ref.tolist(), qdd_ref.tolist()
        # PyBullet's motors (the hold's servo): TORQUE_CONTROL adds to them unless switched off (VELOCITY_CONTROL
        # with force 0); a PositionTarget switches them on again
        motors_on = _motors_off(sim) if fast is not None else True
        for k in range(n + 1):
            s0, s1, s2 = get_states(body, joints, physicsClientId=cid)
            q, qd = (s0[0], s1[0], s2[0]), (s0[1], s1[1], s2[1])
            qs.append(q)
            qds.append(qd)
            if k % chunk == 0 or k == n:
                tip_steps.append(k)
                tip_measured.append(pybullet.getLinkState(body, tip_link, computeForwardKinematics=True,
                                                          physicsClientId=cid)[4])
                if k % chunk == 0:  # before this step's command: closed here, the motion leaves none pending
                    yield times[k]
                if k == n:  # no step follows the last state, so no command: PyBullet would apply it later
                    applied.append(applied[-1] if k else (0.0, 0.0, 0.0))
                    break
            if fast is not None:
                tau = fast(q, qd, r_q[k], r_qd[k], r_qdd[k])
                send(body, joints, torque_control, forces=tau, physicsClientId=cid)
                step(physicsClientId=cid)
            else:
                command = controller.command(control.ControlStep(
                    times[k], dt, np.array(q), np.array(qd), q_ref[k], qd_ref[k], qdd_ref[k], sim.model, limits))
                tau, motors_on = _apply(sim, command, motors_on, high, controller.name, where)
            applied.append(tau)
    finally:
        pybullet.setPhysicsEngineParameter(fixedTimeStep=previous_step, physicsClientId=cid)
        sim.hold()
    q = _rows(qs)
    return SimResponse(t, q, _rows(qds), q_ref, _rows(applied), tip_position(q, sim.params), controller.name,
                       limits, np.array(tip_steps), np.array(tip_measured))


def _rows(log: list) -> np.ndarray:
    """A log of rows of 3 floats as an array (n, 3): ``np.array(log)``, from the chained floats (``np.array`` of a
    list of tuples inspects each tuple, several times the cost of reading the floats).

    >>> _rows([(1.0, 2.0, 3.0), [4.0, 5.0, 6.0]])
    array([[1., 2., 3.],
           [4., 5., 6.]])
    """
    return np.fromiter(itertools.chain.from_iterable(log), dtype=float, count=3 * len(log)).reshape(len(log), 3)


def _motors_off(sim: RCMSim) -> bool:
    """Switch PyBullet's motors off (VELOCITY_CONTROL with force 0), so that TORQUE_CONTROL alone drives the
    joints; False (the motors' state)."""
    pybullet.setJointMotorControlArray(sim.robot_id, list(sim.joint_indices), pybullet.VELOCITY_CONTROL,
                                       forces=[0.0] * 3, physicsClientId=sim.client)
    return False


def _apply(sim: RCMSim, command, motors_on: bool, high: list[float], name: str, where: str):
    """Send a controller's ``command(step)`` for one step and step: ``(tau, motors_on)``, the efforts applied
    over the step (N m, N m, N) and whether PyBullet's motors are on after it."""
    cid, body, joints = sim.client, sim.robot_id, list(sim.joint_indices)
    if isinstance(command, control.JointEfforts):
        if motors_on:
            motors_on = _motors_off(sim)
        e0, e1, e2 = command.tau.tolist()
        h0, h1, h2 = high
        tau = [min(max(e0, -h0), h0), min(max(e1, -h1), h1), min(max(e2, -h2), h2)]  # np.clip, in floats
        pybullet.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL, forces=tau, physicsClientId=cid)
        pybullet.stepSimulation(physicsClientId=cid)
        return tau, motors_on
    if isinstance(command, control.PositionTarget):
        pybullet.setJointMotorControlArray(
            body, joints, pybullet.POSITION_CONTROL, targetPositions=command.q.tolist(),
            targetVelocities=command.qd.tolist(), forces=high,
            positionGains=[command.position_gain] * 3, velocityGains=[command.velocity_gain] * 3,
            physicsClientId=cid,
        )
        pybullet.stepSimulation(physicsClientId=cid)  # then the effort the motors applied over that step:
        return [s[3] for s in pybullet.getJointStates(body, joints, physicsClientId=cid)], True
    raise InputTypeError(f"{where}: {name}'s command(step) returned {type(command).__name__}, not a "
                         "rcm_edu.control.JointEfforts or PositionTarget")


def hold(sim: RCMSim, q) -> None:
    """Hold the joints at ``q`` (rad, rad, m; checked) with PyBullet's POSITION_CONTROL at the actuator limits."""
    pybullet.setJointMotorControlArray(
        sim.robot_id, list(sim.joint_indices), pybullet.POSITION_CONTROL, targetPositions=q.tolist(),
        targetVelocities=[0.0] * 3, forces=control.effort_limits().tolist(), physicsClientId=sim.client,
    )


def default_controller() -> control.ComputedTorque:
    """The controller :func:`move_tip_steps` and :func:`move_joints_steps` use: computed torque with integral action.

    Gains per unit inertia from :func:`rcm_edu.control.spec_gains` for :data:`rcm_edu.control.SPEC`
    with :data:`rcm_edu.control.MOVE_TIME_BUDGET` for the trajectory, critically damped, the
    integral pole at half the natural frequency (it removes the error of an unmodelled payload).
    """
    gains = control.spec_gains(control.SPEC, np.ones(3), control.MOVE_TIME_BUDGET, integral_ratio=0.5)
    return control.ComputedTorque(*gains, name="computed torque + integral")


def acceleration_limits(model, samples: int = 256, share: float = 0.5,
                        where: str = "motion.acceleration_limits") -> np.ndarray:
    """Joint accelerations (rad/s^2, rad/s^2, m/s^2) that use ``share`` of each actuator's effort.

    ``share * (effort limit - largest gravity load) / largest effective inertia``, both taken
    over ``samples`` poses of the workspace of ``model.params`` (seeded) on ``model`` (a
    :class:`~rcm_edu.sim.RobotModel`: ``mass_matrix(q)`` and ``gravity(q)``); the rest of the effort is left
    for feedback. The plans of :func:`move_tip_steps` and :func:`move_joints_steps` stay within them
    (``sim.acceleration_limits()``, these on ``sim.model``, computed once per sim).
    """
    samples = integer(samples, "samples", where, low=1, high=100_000)
    share = real(share, "share", where, low=0.0, high=1.0, low_open=True)
    lim = model.params.limits
    poses = np.random.default_rng(0).uniform(lim[:, 0], lim[:, 1], size=(samples, 3))
    inertia = np.array([np.diag(model.mass_matrix(q)) for q in poses]).max(axis=0)
    gravity = np.abs([model.gravity(q) for q in poses]).max(axis=0)
    return share * (control.effort_limits() - gravity) / inertia


# --------------------------------------------------------------------------------------------
# Moves: planned from where the robot is, then run
# --------------------------------------------------------------------------------------------


def move_tip_steps(sim: RCMSim, p, controller=None, duration: float | None = None, path: str = "joint",
                   hold: float = 0.3, chunk: int = 50, where: str = "motion.move_tip_steps"):
    """Move the tip to ``p`` (world, m) under physics and return what happened.

    Plans ``ik(p, q_ref=q)`` from the current pose ``q``, then a quintic trajectory: in joint
    space (``path="joint"``) or along the straight tip line (``path="line"``), lasting
    ``duration`` (s) or, by default, the shortest within :func:`rcm_edu.control.velocity_limits`
    and ``sim.acceleration_limits()``. Runs it with :func:`run_steps` under ``controller`` (any
    :class:`~rcm_edu.control.Controller`; default :func:`default_controller`) and logs ``hold`` s more.

    An unreachable target (or a line that leaves the workspace) gives ``ok=False``, the reason
    in ``message`` and the robot unmoved; bad input (NaN, a wrong shape, a
    ``duration`` or ``hold`` beyond :data:`~rcm_edu.validation.MAX_MOTION_TIME`) raises
    :class:`~rcm_edu.errors.InputError` here, when it is called, naming ``where``. ``ok`` is True when
    PyBullet's tip link ends within ``SPEC.tolerance`` of ``p``.

    Returns a generator like :func:`run_steps` (it yields the simulated time every ``chunk``
    physics steps, planning from the pose where it starts) that returns the
    :class:`~rcm_edu.control.MoveResult`; ``sim.move_tip_to(p)`` runs it to the end.
    """
    sim.client  # noqa: B018 -- a closed sim raises SimClosedError when called, not at the first step
    p = as_vectors(p, "p", where=where)
    if p.shape != (3,):
        raise InputError(f"{where} takes one target p of shape (3,), got shape {p.shape}")
    choice(path, ("joint", "line"), "path", where)
    if duration is not None:
        duration = motion_time(duration, "duration", where, allow_zero=False)
    hold = motion_time(hold, "hold", where)
    chunk = integer(chunk, "chunk", where, low=1, unit="physics steps")
    if controller is not None:
        control.check_controller(controller, "controller", where)
    return _move_tip(sim, p, controller or sim.default_controller(), duration, path, hold, chunk, where)


def _move_tip(sim: RCMSim, p, controller, duration, path, hold, chunk, where):
    """The generator of :func:`move_tip_steps`, on checked arguments."""
    q0 = sim.q
    try:
        q1 = ik(p, sim.params, q_ref=q0)
        if path == "line":
            traj = control.cartesian_line(q0, p, duration, control.velocity_limits(), sim.acceleration_limits(),
                                          sim.params)
        else:
            traj = control.quintic(q0, q1, duration, control.velocity_limits(), sim.acceleration_limits(), sim.params)
    except (UnreachableError, JointLimitError) as exc:
        tip = sim.tip_position()
        return control.MoveResult(False, str(exc), q0, tip, float(np.linalg.norm(tip - p)), p)
    response = yield from run_steps(sim, traj, controller, hold, CONTROL_TIME_STEP, None, chunk, where)
    return _move_result(sim, p, response, f"from the target in {traj.duration:.3f} s + {hold:.3f} s")


def _move_result(sim: RCMSim, target, response, how: str) -> control.MoveResult:
    """The :class:`~rcm_edu.control.MoveResult` of a move that ran: ``ok`` when PyBullet's tip link ends within
    ``SPEC.tolerance`` of ``target``; ``how`` completes "tip reached ... mm"."""
    tip = sim.tip_position()
    error = float(np.linalg.norm(tip - target))
    ok = error <= control.SPEC.tolerance
    message = (f"tip reached {1e3 * error:.3f} mm {how}"
               + ("" if ok else f" (more than {1e3 * control.SPEC.tolerance:.1f} mm)"))
    return control.MoveResult(ok, message, sim.q, tip, error, target, response)


def move_joints_steps(sim: RCMSim, waypoints, controller=None, duration=None, hold=0.3, chunk: int = 50,
                      where: str = "motion.move_joints_steps"):
    """Move the joints through ``waypoints`` (k, 3) under physics, one quintic leg to each, in order.

    The waypoints are joint values ``(theta1, theta2, d)`` (rad, rad, m), run as they are: no
    ``ik`` turns them into tip targets and back (which would choose theta1 again near the
    vertical, where it is free, and undo the planner's choice). Each leg is a quintic from the
    pose where the leg starts to its waypoint, lasting ``duration`` (s; one value or one per
    leg) or by default the shortest within :func:`rcm_edu.control.velocity_limits` and
    ``sim.acceleration_limits()``, run with :func:`run_steps` under ``controller`` (any
    :class:`~rcm_edu.control.Controller`, reset at each leg; default :func:`default_controller`), then held
    ``hold`` s (one value or one per leg).

    Returns a generator that yields the simulated time since the first leg began (s) every
    ``chunk`` physics steps of each leg and returns one :class:`~rcm_edu.control.MoveResult` per
    waypoint; its ``target`` is the waypoint's tip (``tip_position``), ``ok`` when PyBullet's tip
    ends within ``SPEC.tolerance`` of it. Closing it early stops the motion where it is.

    Bad input raises here, when it is called, naming ``where``: :class:`~rcm_edu.errors.InputError` for NaN, a
    wrong shape, more than :data:`MAX_WAYPOINTS` waypoints or a motion beyond
    :data:`~rcm_edu.validation.MAX_MOTION_TIME` s in all; :class:`~rcm_edu.errors.JointLimitError`
    for a waypoint outside the limits.

    >>> from rcm_edu import CameraSpec, RCMSim
    >>> with RCMSim(camera=CameraSpec(160, 90)) as sim:
    ...     moves = run_to_end(sim.move_joints_steps([[0.5, -1.0, 0.2], [0.5, -1.2, 0.25]]))
    ...     [m.ok for m in moves], bool(abs(sim.q - [0.5, -1.2, 0.25]).max() < 1e-4)
    ([True, True], True)
    """
    sim.client  # noqa: B018 -- a closed sim raises SimClosedError when called, not at the first step
    waypoints = sim.params.check_q(as_vectors(waypoints, "waypoints", where=where), name="waypoints")
    waypoints = waypoints[None] if waypoints.shape == (3,) else waypoints
    if waypoints.ndim != 2 or not 1 <= len(waypoints) <= MAX_WAYPOINTS:
        raise InputError(f"{where} takes 1 to {MAX_WAYPOINTS} waypoints of shape (3,), as an array (k, 3); "
                         f"got shape {waypoints.shape}")
    k = len(waypoints)
    holds = _per_leg(hold, k, "hold", where)
    durations = [None] * k if duration is None else _per_leg(duration, k, "duration", where, positive=True)
    chunk = integer(chunk, "chunk", where, low=1, unit="physics steps")
    if controller is not None:
        control.check_controller(controller, "controller", where)
    starts = np.concatenate([sim.q[None], waypoints[:-1]])
    legs = [_joint_leg(sim, q0, q1, T) for q0, q1, T in zip(starts, waypoints, durations, strict=True)]
    motion_time(sum(leg.duration for leg in legs) + sum(holds), "the legs' durations + holds", where)
    return _move_joints(sim, waypoints, controller or sim.default_controller(), durations, holds, chunk, where)


def _per_leg(value, k: int, name: str, where: str, positive: bool = False) -> list[float]:
    """``value`` (one duration in s, or one per leg) as ``k`` checked durations."""
    if isinstance(value, (list, tuple, np.ndarray)):
        values = real_array(value, name, where)
        if values.shape != (k,):
            raise InputError(f"{where}: {name} must be one value or {k} (one per waypoint), "
                             f"got shape {values.shape}")
    else:
        values = [value] * k
    return [motion_time(x, f"{name}[{i}]", where, allow_zero=not positive) for i, x in enumerate(values)]


def _joint_leg(sim: RCMSim, q0, q1, duration) -> control.JointTrajectory:
    """The quintic of one leg: ``duration`` s, or the shortest within the velocity and acceleration limits."""
    return control.quintic(q0, q1, duration, control.velocity_limits(), sim.acceleration_limits(), sim.params)


def _move_joints(sim: RCMSim, waypoints, controller, durations, holds, chunk, where):
    """The generator of :func:`move_joints_steps`, on checked arguments: each leg planned from where it starts."""
    moves, elapsed = [], 0.0
    for q1, duration, hold in zip(waypoints, durations, holds, strict=True):
        traj = _joint_leg(sim, sim.q, q1, duration)
        steps = run_steps(sim, traj, controller, hold, CONTROL_TIME_STEP, None, chunk, where)
        try:
            while True:
                try:
                    t = next(steps)
                except StopIteration as stop:
                    response = stop.value
                    break
                yield elapsed + t
        finally:
            steps.close()  # closed early: the leg's motion ends at once (its joints held)
        elapsed += float(response.t[-1])
        moves.append(_move_result(sim, tip_position(q1, sim.params), response,
                                  f"from the waypoint's tip in {traj.duration:.3f} s + {hold:.3f} s"))
    return tuple(moves)
