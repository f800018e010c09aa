"""Controllers, the protocol they implement, and their gains from a specification.

A :class:`Controller` owns its state and has two methods: :meth:`~Controller.reset`, called by
:meth:`rcm_edu.RCMSim.run_steps` once before a motion, and :meth:`~Controller.command`, called once per
physics step with what the sensors read and the trajectory asks (a :class:`ControlStep`). It returns
the command for the step that follows: :class:`JointEfforts` (the sim saturates them to the actuator
limits and applies them in PyBullet's TORQUE_CONTROL) or a :class:`PositionTarget` (PyBullet's own
POSITION_CONTROL servo). A new controller, stateful or not, is a new class; the sim's loop stays as it is.

Three implementations: :class:`PDGravity` and :class:`ComputedTorque` (efforts, with the integral of the
error and its anti-windup in the controller) and :class:`BuiltinPosition` (the servo). The two torque
controllers write their law once, on Python floats (:meth:`ComputedTorque.law`), and also offer
:meth:`~ComputedTorque.command_on_floats`, the same command without a :class:`ControlStep`, which the sim's
loop calls instead of :meth:`~Controller.command` (a thousand steps per simulated second). Joint order
``q = (theta1, theta2, d)`` in (rad, rad, m); efforts ``tau`` in (N m, N m, N).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..errors import InputError, InputTypeError
from ..validation import as_vector, check_finite, describe, instance, integer, real, real_array
from .specification import SPEC, Specification
from .trajectories import Trajectory

# --------------------------------------------------------------------------------------------
# Gain design
# --------------------------------------------------------------------------------------------


def damping_for_overshoot(overshoot: float) -> float:
    """The damping ratio whose second-order step overshoots by ``overshoot`` (a fraction, 0..1).

    Inverts ``overshoot = exp(-zeta pi / sqrt(1 - zeta^2))``:
    ``zeta = -ln(Mp) / sqrt(pi^2 + ln(Mp)^2)``.

    >>> round(damping_for_overshoot(0.02), 4)
    0.7797
    """
    mp = real(overshoot, "overshoot", "damping_for_overshoot")
    if not 0 < mp < 1:
        raise InputError(f"overshoot must be a fraction in (0, 1), got {overshoot!r}")
    log = math.log(mp)
    return -log / math.sqrt(math.pi**2 + log**2)


def natural_frequency_for_settling(settling_time: float, zeta: float, band: float = 0.02) -> float:
    """Natural frequency (rad/s) for which a second-order step settles into ``+-band`` by ``settling_time`` (s).

    For ``zeta < 1`` from the envelope ``exp(-zeta wn t) / sqrt(1 - zeta^2) = band`` (an upper
    bound on the true settling time, so the answer is on the safe side); for ``zeta = 1`` from
    the exact ``(1 + wn t) exp(-wn t) = band``.

    >>> round(natural_frequency_for_settling(0.2, 1.0), 2)
    29.17
    """
    ts = real(settling_time, "settling_time", low=0.0, low_open=True, unit="s")
    zeta = real(zeta, "zeta", "natural_frequency_for_settling")
    band = real(band, "band", "natural_frequency_for_settling")
    if not 0 < zeta <= 1:
        raise InputError(f"zeta must lie in (0, 1], got {zeta!r}")
    if not 0 < band < 1:
        raise InputError(f"band must be a fraction in (0, 1), got {band!r}")
    if zeta < 1:
        return math.log(1 / (band * math.sqrt(1 - zeta**2))) / (zeta * ts)
    x = -math.log(band)  # Newton on f(x) = (1 + x) exp(-x) - band, f' = -x exp(-x)
    for _ in range(50):
        x_new = x + ((1 + x) * math.exp(-x) - band) / (x * math.exp(-x))
        if abs(x_new - x) < 1e-14:
            break
        x = x_new
    return x / ts


def pd_gains(inertia, wn, zeta) -> tuple[np.ndarray, np.ndarray]:
    """``Kp = m wn^2`` and ``Kd = 2 zeta wn m`` for joints of effective inertia ``m``.

    ``m`` in kg m^2 (revolute) or kg (prismatic), ``wn`` in rad/s: then ``m e'' + Kd e' + Kp e = 0``
    has natural frequency ``wn`` and damping ratio ``zeta``. Use ``m = 1`` for the
    acceleration-level gains of computed torque. Shapes broadcast.

    >>> kp, kd = pd_gains([0.01, 0.02, 0.1], 30.0, 1.0)
    >>> kp.round(3), kd.round(3)
    (array([ 9., 18., 90.]), array([0.6, 1.2, 6. ]))
    """
    m = real_array(inertia, "inertia", "pd_gains")
    wn, zeta = check_finite(wn, "wn", "pd_gains"), check_finite(zeta, "zeta", "pd_gains")
    if not (np.isfinite(m).all() and (m > 0).all()):
        raise InputError(f"inertia must be finite and > 0, got {m}")
    if not ((wn > 0).all() and (zeta > 0).all()):
        raise InputError(f"wn and zeta must be > 0, got wn={wn}, zeta={zeta}")
    return m * wn**2, 2 * zeta * wn * m


def pid_gains(inertia, wn, zeta, wi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PID gains that place the closed-loop poles at ``s^2 + 2 zeta wn s + wn^2 = 0`` and ``s = -wi``.

    ``m s^3 + Kd s^2 + Kp s + Ki = m (s^2 + 2 zeta wn s + wn^2)(s + wi)``: ``Kd = m (2 zeta wn + wi)``,
    ``Kp = m (wn^2 + 2 zeta wn wi)``, ``Ki = m wn^2 wi``. The integral removes the steady-state error a
    constant unmodelled load (a payload) leaves; ``wi`` (rad/s) sets how fast.

    >>> [float(g) for g in pid_gains(1.0, 10.0, 1.0, 5.0)]
    [200.0, 25.0, 500.0]
    """
    kp, kd = pd_gains(inertia, wn, zeta)
    m = real_array(inertia, "inertia", "pid_gains")
    wi = check_finite(wi, "wi", "pid_gains")
    if not (wi > 0).all():
        raise InputError(f"wi must be > 0 rad/s, got {wi}")
    return kp + kd * wi, kd + m * wi, kp * wi


def spec_gains(spec: Specification, inertia, trajectory_time: float = 0.0, zeta: float = 1.0,
               integral_ratio: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Kp, Kd, Ki)`` from a specification, for joints of effective inertia ``inertia``.

    The damping ratio ``zeta`` (default 1: no overshoot) must be at least
    ``damping_for_overshoot(spec.overshoot)``. The natural frequency ``wn`` is the one at which
    even a pure step of the whole ``spec.move`` settles into ``spec.tolerance`` in the time the
    trajectory leaves, ``spec.settling_time - trajectory_time``: whatever error the trajectory
    leaves, the loop removes it in time. ``integral_ratio > 0`` adds an integral pole at
    ``integral_ratio * wn`` (:func:`pid_gains`), against constant unmodelled loads.

    >>> kp, kd, ki = spec_gains(SPEC, 1.0, trajectory_time=0.3)
    >>> round(float(np.sqrt(kp)), 2), float(ki)   # wn (rad/s) for a 0.1 % step in 0.3 s, no integral
    (30.78, 0.0)
    """
    where = "spec_gains"
    instance(spec, Specification, "spec", where)
    zeta = real(zeta, "zeta", where)
    trajectory_time = real(trajectory_time, "trajectory_time", where, unit="s")
    integral_ratio = real(integral_ratio, "integral_ratio", where, low=0.0)
    zeta_min = damping_for_overshoot(spec.overshoot)
    if zeta < zeta_min:
        raise InputError(f"zeta = {zeta:.3f} overshoots more than {100 * spec.overshoot:.1f} %: "
                         f"it needs zeta >= {zeta_min:.3f}")
    time_left = spec.settling_time - float(trajectory_time)
    if not time_left > 0:
        raise InputError(f"trajectory_time {trajectory_time!r} s leaves no time to settle within "
                         f"{spec.settling_time} s")
    wn = natural_frequency_for_settling(time_left, zeta, spec.tolerance / spec.move)
    if integral_ratio == 0:
        kp, kd = pd_gains(inertia, wn, zeta)
        return kp, kd, np.zeros_like(kp)
    return pid_gains(inertia, wn, zeta, integral_ratio * wn)


#: The trajectory time :func:`spec_gains` budgets for a specified move by default, s: the
#: shortest quintic for 0.1 m is 0.28 s in d alone (15 * 0.1 / (8 * 0.667 m/s)).
MOVE_TIME_BUDGET = 0.3


class MassMatrixModel(Protocol):
    """A model that gives the joint-space inertia matrix ``M(q)``, (3, 3) in kg m^2, kg m and kg
    (:class:`rcm_edu.RobotModel` is one)."""

    def mass_matrix(self, q) -> np.ndarray: ...


def gains_for_move(trajectory: Trajectory, model: MassMatrixModel, spec: Specification = SPEC,
                   trajectory_time: float = MOVE_TIME_BUDGET, zeta: float = 1.0, integral_ratio: float = 0.0,
                   samples: int = 20) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Kp, Kd, Ki)`` of a joint PD (:class:`PDGravity`) for one move: :func:`spec_gains` on the largest
    effective inertia along it.

    The effective inertia of joint i is ``M_ii(q)``, the diagonal of ``model.mass_matrix(q)``; here its
    largest value over ``samples`` poses of ``trajectory`` evenly spaced in time from 0 to its duration.
    Where the inertia is smaller the joint is only more damped. ``spec``, ``trajectory_time``, ``zeta`` and
    ``integral_ratio`` are those of :func:`spec_gains`. Computed torque needs no such search: its gains are
    per unit inertia, ``spec_gains(spec, 1.0, ...)``.

    >>> class Model:   # M_11 grows with theta1, the others stay put
    ...     def mass_matrix(self, q): return np.diag([1.0 + q[0], 2.0, 3.0])
    >>> from rcm_edu.control import quintic
    >>> kp, kd, ki = gains_for_move(quintic([0, -1, 0.2], [1, -1, 0.2], duration=1.0), Model())
    >>> bool(np.allclose(kp, spec_gains(SPEC, [2.0, 2.0, 3.0], MOVE_TIME_BUDGET)[0]))
    True
    """
    where = "gains_for_move"
    if not callable(trajectory) or not hasattr(trajectory, "duration"):
        raise InputTypeError(f"{where}: trajectory must be a rcm_edu.control trajectory, got {describe(trajectory)}")
    if not callable(getattr(model, "mass_matrix", None)):
        raise InputTypeError(f"{where}: model must have a mass_matrix(q) method (a rcm_edu.RobotModel), "
                             f"got {describe(model)}")
    samples = integer(samples, "samples", where, low=2, high=100_000, unit="poses")
    poses = trajectory(np.linspace(0.0, trajectory.duration, samples))[0]
    inertia = np.array([np.diag(model.mass_matrix(q)) for q in poses]).max(axis=0)
    return spec_gains(spec, inertia, trajectory_time, zeta, integral_ratio)


# --------------------------------------------------------------------------------------------
# The controller protocol
# --------------------------------------------------------------------------------------------


class Dynamics(Protocol):
    """The rigid-body model a controller uses (the simulator supplies one from PyBullet).

    ``inverse_dynamics(q, qd, qdd) = M(q) qdd + C(q, qd) qd + g(q)``, efforts in (N m, N m, N).
    It is the controller's belief about the robot: a payload it does not know of is a disturbance.
    """

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray: ...


@dataclass(frozen=True, eq=False)
class ControlStep:
    """What a controller is given at one physics step.

    Attributes
    ----------
    t : float
        Simulated time since the motion started, s.
    dt : float
        The physics step the command will act over, s.
    q, qd : ndarray (3,)
        The joints as the simulator reads them now (rad, rad, m; rad/s, rad/s, m/s).
    q_ref, qd_ref, qdd_ref : ndarray (3,)
        The trajectory at ``t``.
    model : Dynamics
        The controllers' model of the robot (:attr:`rcm_edu.RCMSim.model`).
    effort_limits : ndarray (3,)
        The actuators' limits (N m, N m, N): efforts beyond them are clipped to them.
    """

    t: float
    dt: float
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    model: Dynamics
    effort_limits: np.ndarray


@dataclass(frozen=True, eq=False)
class JointEfforts:
    """A command: these joint efforts ``tau`` (N m, N m, N) over the next step, in PyBullet's TORQUE_CONTROL
    (the sim clips them to the effort limits first).

    >>> JointEfforts([0.1, 0.0, np.nan])
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: JointEfforts: tau must be finite; tau[2] is nan
    """

    tau: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "tau", _joint_vector(self.tau, "tau", "JointEfforts"))


@dataclass(frozen=True, eq=False)
class PositionTarget:
    """A command for PyBullet's POSITION_CONTROL servo: drive the joints toward ``q`` (rad, rad, m) at ``qd``
    (rad/s, rad/s, m/s) over the next step, with at most the actuators' effort limits.

    ``position_gain`` and ``velocity_gain`` (>= 0) are the weights of the solver's constraint
    ``position_gain (q - q_now) + velocity_gain (qd - qd_now) = 0``, not N m/rad (see :class:`BuiltinPosition`).
    """

    q: np.ndarray
    qd: np.ndarray
    position_gain: float
    velocity_gain: float

    def __post_init__(self):
        object.__setattr__(self, "q", _joint_vector(self.q, "q", "PositionTarget"))
        object.__setattr__(self, "qd", _joint_vector(self.qd, "qd", "PositionTarget"))
        for name in ("position_gain", "velocity_gain"):
            gain = getattr(self, name)
            if not (type(gain) is float and 0.0 <= gain < math.inf):  # the common case, checked fast: once a step
                object.__setattr__(self, name, real(gain, name, "PositionTarget", low=0.0))


def _joint_vector(x, name: str, where: str) -> np.ndarray:
    """``x`` as 3 finite floats; a float array of shape (3,), what controllers return, is checked fast."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (3,) and all(map(math.isfinite, x.tolist())):
        return x
    return as_vector(x, name, where=where)


class Controller(Protocol):
    """What :meth:`rcm_edu.RCMSim.run_steps` runs: a ``name``, :meth:`reset` and :meth:`command`.

    The controller owns its state (an integral, a filter, the last command): :meth:`reset` clears it
    before each motion, :meth:`command` updates it. One motion at a time per controller object.

    Optionally also ``command_on_floats(inverse_dynamics, dt, effort_limits)``, the same command as a function
    of one step on Python floats (:meth:`ComputedTorque.command_on_floats`): when a controller has it, the
    sim's loop calls that and not :meth:`command`.
    """

    name: str

    def reset(self) -> None:
        """Forget the previous motion: called once before the first :meth:`command` of every motion."""

    def command(self, step: ControlStep) -> JointEfforts | PositionTarget:
        """The command for the physics step that follows ``step``."""


def check_controller(controller, name: str = "controller", where: str = ""):
    """``controller`` itself when it implements :class:`Controller`; :class:`~rcm_edu.errors.InputTypeError`
    saying what it lacks otherwise.

    >>> check_controller("pd", where="RCMSim.run")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputTypeError: RCMSim.run: controller must be a rcm_edu.control.Controller (a str name, \
reset() and command(step)), got str 'pd': it has no name, reset, command
    """
    at = f"{where}: " if where else ""
    if isinstance(controller, type):
        raise InputTypeError(f"{at}{name} must be a controller object, got the class {controller.__name__}: make one "
                             f"with {controller.__name__}(...)")
    lacks = [] if isinstance(getattr(controller, "name", None), str) else ["name"]
    lacks += [m for m in ("reset", "command") if not callable(getattr(controller, m, None))]
    if lacks:
        raise InputTypeError(f"{at}{name} must be a rcm_edu.control.Controller (a str name, reset() and "
                             f"command(step)), got {describe(controller)}: it has no {', '.join(lacks)}")
    return controller


# --------------------------------------------------------------------------------------------
# Three controllers
# --------------------------------------------------------------------------------------------


def _gain(x, name: str) -> np.ndarray:
    g = np.broadcast_to(np.asarray(x, dtype=float), (3,))
    if not (np.isfinite(g).all() and (g >= 0).all()):
        raise InputError(f"gain {name} must be 3 finite values >= 0, got {g}")
    return g.copy()


#: An inverse dynamics on Python floats: ``(q, qd, qdd) -> tau``, each a sequence of 3 floats (rad, rad, m and their
#: rates; N m, N m, N), as :meth:`Dynamics.inverse_dynamics` without its arrays.
_FloatDynamics = Callable[[Sequence[float], Sequence[float], Sequence[float]], Sequence[float]]
#: A control law on Python floats, ``(q, qd, q_ref, qd_ref, qdd_ref, e_int) -> tau``: the efforts before saturation.
_FloatLaw = Callable[..., Sequence[float]]
#: One physics step of a controller on Python floats, ``(q, qd, q_ref, qd_ref, qdd_ref) -> tau``: the efforts
#: saturated to the limits, the controller's state updated (see :meth:`PDGravity.command_on_floats`).
_FloatCommand = Callable[..., tuple[float, float, float]]


def _on_arrays(dynamics: Dynamics) -> _FloatDynamics:
    """``dynamics.inverse_dynamics`` called with arrays, as the :class:`Dynamics` protocol promises."""
    inverse_dynamics = dynamics.inverse_dynamics
    return lambda q, qd, qdd: inverse_dynamics(np.array(q, dtype=float), np.array(qd, dtype=float),
                                               np.array(qdd, dtype=float))


@dataclass(frozen=True, eq=False)
class _JointFeedback:
    """What the two torque controllers share: the gains, checked, the integral of the error, and the step of a
    control law (:meth:`law`, the one place each formula is written, on Python floats).

    The integral ``int (q_r - q) dt`` runs over the motion's steps so far; a joint whose effort saturated
    over a step adds nothing for that step (conditional integration: no windup while the actuator
    cannot follow the law). :meth:`reset` zeroes it.

    A subclass with another law overrides :meth:`law`: every path follows it. A subclass that overrides
    :meth:`command` and not :meth:`command_on_floats` gets ``command_on_floats = None``, so that the sim's
    loop calls its :meth:`command` (``super().command(step)`` still works).
    """

    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray = 0.0
    name: str = ""
    _integral: list[float] = field(init=False, repr=False)

    def __post_init__(self):
        for k in ("kp", "kd", "ki"):
            object.__setattr__(self, k, _gain(getattr(self, k), k))
        object.__setattr__(self, "_integral", [0.0, 0.0, 0.0])

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "command" in vars(cls) and "command_on_floats" not in vars(cls):
            cls.command_on_floats = None  # the loop then runs the subclass's command(step)

    @property
    def integral(self) -> np.ndarray:
        """``int (q_r - q) dt`` so far in this motion (rad s, rad s, m s), a copy."""
        return np.array(self._integral)

    def reset(self) -> None:
        """Zero the integral of the error."""
        self._integral[:] = (0.0, 0.0, 0.0)

    def law(self, inverse_dynamics: _FloatDynamics) -> _FloatLaw:
        """The control law on Python floats, on this controller's gains as they are now and ``inverse_dynamics``:
        a function ``(q, qd, q_ref, qd_ref, qdd_ref, e_int) -> tau`` of sequences of 3 floats that returns the
        efforts before saturation (``e_int`` is ``int(q_r - q) dt``). :meth:`effort`, :meth:`command` and
        :meth:`command_on_floats` all evaluate it."""
        raise NotImplementedError

    def effort(self, q, qd, q_ref, qd_ref, qdd_ref, dynamics: Dynamics, e_int=0.0) -> np.ndarray:
        """The control law (:meth:`law`) on arrays: the commanded joint efforts (before saturation); ``e_int`` is
        ``int(q_r - q) dt``, ``dynamics`` any :class:`Dynamics`."""
        args = [np.broadcast_to(np.asarray(x, dtype=float), (3,)).tolist() for x in (q, qd, q_ref, qd_ref, qdd_ref,
                                                                                      e_int)]
        return np.array(self.law(_on_arrays(dynamics))(*args), dtype=float)

    def command(self, step: ControlStep) -> JointEfforts:
        """:meth:`effort` with the integral so far, saturated to ``step.effort_limits``; then the integral
        takes this step's error on the joints that did not saturate: :meth:`command_on_floats` on the step's
        arrays (``step.model``'s inverse dynamics called with arrays)."""
        # the base's: a subclass that overrides command has command_on_floats = None
        command = _JointFeedback.command_on_floats(self, _on_arrays(step.model), step.dt, step.effort_limits)
        return JointEfforts(np.array(command(step.q.tolist(), step.qd.tolist(), step.q_ref.tolist(),
                                             step.qd_ref.tolist(), step.qdd_ref.tolist()), dtype=float))

    def command_on_floats(self, inverse_dynamics: _FloatDynamics, dt: float, effort_limits) -> _FloatCommand:
        """:meth:`command` as a function of one step on Python floats, for a loop that runs many steps.

        Returns ``command(q, qd, q_ref, qd_ref, qdd_ref) -> (tau_1, tau_2, tau_3)``, each argument a sequence of
        3 floats: the same efforts as ``command(ControlStep(...)).tau`` (which calls it), saturated to
        ``effort_limits`` (3 floats > 0, N m, N m, N), and the same update of the integral over ``dt`` (s). It
        checks nothing: :meth:`rcm_edu.RCMSim.run_steps` checks the trajectory, ``dt`` and the limits once
        before the motion, the gains were checked when the controller was made, and PyBullet reads finite
        joints. ``inverse_dynamics(q, qd, qdd)`` takes and returns 3 floats each (``pybullet.calculateInverseDynamics``
        on the model's body, say).

        >>> ctrl = ComputedTorque(kp=[100.0] * 3, kd=[20.0] * 3, ki=[1.0] * 3)
        >>> command = ctrl.command_on_floats(lambda q, qd, qdd: qdd, 1e-3, [10.0, 10.0, 0.5])   # unit masses
        >>> command([0.0] * 3, [0.0] * 3, [0.01] * 3, [0.0] * 3, [1.0] * 3)      # the last joint saturates
        (2.0, 2.0, 0.5)
        >>> ctrl.integral.tolist()                                               # 0.01 * 1e-3 where it did not
        [1e-05, 1e-05, 0.0]
        """
        law, e_int = self.law(inverse_dynamics), self._integral
        hi0, hi1, hi2 = (float(x) for x in effort_limits)
        lo0, lo1, lo2 = -hi0, -hi1, -hi2

        def command(q, qd, q_ref, qd_ref, qdd_ref):
            w0, w1, w2 = law(q, qd, q_ref, qd_ref, qdd_ref, e_int)
            tau0 = lo0 if w0 < lo0 else hi0 if w0 > hi0 else w0  # np.clip, in floats
            tau1 = lo1 if w1 < lo1 else hi1 if w1 > hi1 else w1
            tau2 = lo2 if w2 < lo2 else hi2 if w2 > hi2 else w2
            if tau0 == w0:  # integrate where the effort did not saturate
                e_int[0] += (q_ref[0] - q[0]) * dt
            if tau1 == w1:
                e_int[1] += (q_ref[1] - q[1]) * dt
            if tau2 == w2:
                e_int[2] += (q_ref[2] - q[2]) * dt
            return tau0, tau1, tau2

        return command


@dataclass(frozen=True, eq=False)
class PDGravity(_JointFeedback):
    """Joint PD with gravity compensation: ``tau = Kp e + Kd e' + Ki int(e) + g(q)``, ``e = q_r - q``.

    Gains in N m/rad, N m s/rad and N m/(rad s) (N/m, N s/m, N/(m s) for d): design them with
    :func:`gains_for_move`, or :func:`pd_gains` or :func:`pid_gains` on the joint's effective inertia.
    ``g(q)`` is the model's ``inverse_dynamics(q, 0, 0)``. No feed-forward of the reference acceleration,
    so the joint lags a moving reference and the zero of ``Kd s + Kp`` adds overshoot.

    >>> class NoGravity:
    ...     def inverse_dynamics(self, q, qd, qdd): return np.zeros(3)
    >>> PDGravity(kp=[10, 10, 100], kd=[1, 1, 10]).effort(np.zeros(3), np.zeros(3), np.full(3, 0.1),
    ...     np.zeros(3), np.zeros(3), NoGravity())
    array([ 1.,  1., 10.])
    """

    name: str = "PD + gravity"

    def law(self, inverse_dynamics: _FloatDynamics) -> _FloatLaw:
        """``Kp e + Kd e' + Ki int(e) + g(q)`` on Python floats (see :meth:`_JointFeedback.law`)."""
        (kp0, kp1, kp2), (kd0, kd1, kd2), (ki0, ki1, ki2) = self.kp.tolist(), self.kd.tolist(), self.ki.tolist()
        rest = (0.0, 0.0, 0.0)

        def effort(q, qd, q_ref, qd_ref, qdd_ref, e_int):
            g0, g1, g2 = inverse_dynamics(q, rest, rest)
            return (kp0 * (q_ref[0] - q[0]) + kd0 * (qd_ref[0] - qd[0]) + ki0 * e_int[0] + g0,
                    kp1 * (q_ref[1] - q[1]) + kd1 * (qd_ref[1] - qd[1]) + ki1 * e_int[1] + g1,
                    kp2 * (q_ref[2] - q[2]) + kd2 * (qd_ref[2] - qd[2]) + ki2 * e_int[2] + g2)

        return effort


@dataclass(frozen=True, eq=False)
class ComputedTorque(_JointFeedback):
    """Computed torque: ``tau = ID(q, qd, qdd_r + Kd e' + Kp e + Ki int(e))``, ``e = q_r - q``.

    The inverse dynamics ``ID`` cancels inertia, Coriolis and gravity, so with an exact model
    each joint's error obeys ``e'' + Kd e' + Kp e (+ Ki int e) = 0`` whatever the pose: gains per
    unit inertia, from :func:`pd_gains` or :func:`pid_gains` with ``inertia = 1``
    (``Kp = wn^2`` in 1/s^2, ``Kd = 2 zeta wn`` in 1/s).

    >>> class UnitMass:
    ...     def inverse_dynamics(self, q, qd, qdd): return np.asarray(qdd)
    >>> ComputedTorque(kp=[100.0] * 3, kd=[20.0] * 3).effort(np.zeros(3), np.zeros(3), np.full(3, 0.01),
    ...     np.zeros(3), np.ones(3), UnitMass())
    array([2., 2., 2.])
    """

    name: str = "computed torque"

    def law(self, inverse_dynamics: _FloatDynamics) -> _FloatLaw:
        """``ID(q, qd, qdd_r + Kd e' + Kp e + Ki int(e))`` on Python floats (see :meth:`_JointFeedback.law`)."""
        (kp0, kp1, kp2), (kd0, kd1, kd2), (ki0, ki1, ki2) = self.kp.tolist(), self.kd.tolist(), self.ki.tolist()

        def effort(q, qd, q_ref, qd_ref, qdd_ref, e_int):
            return inverse_dynamics(q, qd, (
                qdd_ref[0] + kd0 * (qd_ref[0] - qd[0]) + kp0 * (q_ref[0] - q[0]) + ki0 * e_int[0],
                qdd_ref[1] + kd1 * (qd_ref[1] - qd[1]) + kp1 * (q_ref[1] - q[1]) + ki1 * e_int[1],
                qdd_ref[2] + kd2 * (qd_ref[2] - qd[2]) + kp2 * (q_ref[2] - q[2]) + ki2 * e_int[2]))

        return effort


@dataclass(frozen=True)
class BuiltinPosition:
    """PyBullet's own POSITION_CONTROL motors, for comparison: no model, no feed-forward, no state.

    PyBullet makes each motor a constraint of its solver, which finds the effort (at most the
    ``force`` it is given, here the actuator limit) that drives
    ``position_gain (q_r - q) + velocity_gain (qd_r - qd)`` to zero within the step. The gains
    are solver weights, not N m/rad: an implicit, very stiff servo that no real drive matches.
    """

    position_gain: float = 0.1
    velocity_gain: float = 1.0
    name: str = "PyBullet POSITION_CONTROL"

    def reset(self) -> None:
        """Nothing to forget: the servo's state is PyBullet's."""

    def command(self, step: ControlStep) -> PositionTarget:
        """The trajectory's ``(q_ref, qd_ref)`` as the servo's target, with this servo's gains."""
        return PositionTarget(step.q_ref, step.qd_ref, self.position_gain, self.velocity_gain)
