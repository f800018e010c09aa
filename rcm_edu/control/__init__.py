"""Control: actuator limits, trajectories, controllers and their gains, step-response metrics, the
specification.

Pure numpy: no simulator here. :mod:`rcm_edu.sim` runs the controllers under PyBullet's physics;
this package holds what a controller is (a :class:`Controller`: ``reset()`` and ``command(step)``)
and how to judge its response. Joint order ``q = (theta1, theta2, d)`` in (rad, rad, m); efforts
``tau`` in (N m, N m, N). Introduced in ``notebooks/05_control.ipynb``.

Modules
-------
actuators
    The motors behind joints A, B and C (:data:`rcm_edu.params.MOTORS`): effort and velocity limits, saturation.
trajectories
    Time scalings and trajectories: quintic, trapezoidal velocity, Cartesian straight line.
controllers
    The :class:`Controller` protocol; PD with gravity compensation, computed torque, PyBullet's position
    servo; gains from a specification (natural frequency, damping ratio), :func:`gains_for_move`.
metrics
    Step-response metrics from logged ``(t, y)``; the logged :class:`Response` and :class:`MoveResult`.
specification
    The :class:`Specification` a move is judged by (:data:`SPEC`), its :class:`SpecResult`, seeded moves.

Every public name of these modules is also a name of this package: ``control.ComputedTorque``.
"""

from .actuators import MOTOR_A, MOTOR_B, MOTOR_C, MOTORS, Motor, effort_limits, saturate, velocity_limits
from .controllers import (
    MOVE_TIME_BUDGET,
    BuiltinPosition,
    ComputedTorque,
    Controller,
    ControlStep,
    Dynamics,
    JointEfforts,
    MassMatrixModel,
    PDGravity,
    PositionTarget,
    check_controller,
    damping_for_overshoot,
    gains_for_move,
    natural_frequency_for_settling,
    pd_gains,
    pid_gains,
    spec_gains,
)
from .metrics import MoveResult, Response, StepMetrics, joint_metrics, settling_time, step_metrics, tip_metrics
from .specification import MOVE_TRIES, SPEC, Specification, SpecResult, random_moves
from .trajectories import (
    CHAIN_SAMPLES,
    CartesianTrajectory,
    JointTrajectory,
    QuinticScaling,
    Trajectory,
    TrapezoidalScaling,
    cartesian_line,
    peak_rates,
    quintic,
    trapezoidal,
)

__all__ = [
    "CHAIN_SAMPLES",
    "MOTORS",
    "MOTOR_A",
    "MOTOR_B",
    "MOTOR_C",
    "MOVE_TIME_BUDGET",
    "MOVE_TRIES",
    "SPEC",
    "BuiltinPosition",
    "CartesianTrajectory",
    "ComputedTorque",
    "ControlStep",
    "Controller",
    "Dynamics",
    "JointEfforts",
    "JointTrajectory",
    "MassMatrixModel",
    "Motor",
    "MoveResult",
    "PDGravity",
    "PositionTarget",
    "QuinticScaling",
    "Response",
    "SpecResult",
    "Specification",
    "StepMetrics",
    "Trajectory",
    "TrapezoidalScaling",
    "cartesian_line",
    "check_controller",
    "damping_for_overshoot",
    "effort_limits",
    "gains_for_move",
    "joint_metrics",
    "natural_frequency_for_settling",
    "pd_gains",
    "peak_rates",
    "pid_gains",
    "quintic",
    "random_moves",
    "saturate",
    "settling_time",
    "spec_gains",
    "step_metrics",
    "tip_metrics",
    "trapezoidal",
    "velocity_limits",
]
