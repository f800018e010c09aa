"""Actuators: the joint effort and velocity limits that the motors of :data:`rcm_edu.params.MOTORS` give,
and saturation.

Joint order ``q = (theta1, theta2, d)``; efforts in (N m, N m, N), speeds in (rad/s, rad/s, m/s).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..params import MOTOR_A, MOTOR_B, MOTOR_C, MOTORS, Motor
from ..validation import as_vectors

__all__ = ["MOTORS", "MOTOR_A", "MOTOR_B", "MOTOR_C", "Motor", "effort_limits", "saturate", "velocity_limits"]


def effort_limits(motors=MOTORS) -> np.ndarray:
    """Joint effort limits (N m, N m, N), shape (3,), from the motors.

    >>> effort_limits().round(3)
    array([0.981, 0.981, 9.628])
    """
    return np.array([m.effort_limit for m in motors])


def velocity_limits(motors=MOTORS) -> np.ndarray:
    """Joint velocity limits (rad/s, rad/s, m/s), shape (3,), from the motors' torque-speed lines.

    >>> velocity_limits().round(3)
    array([10.971, 10.971,  0.667])
    """
    return np.array([m.velocity_limit for m in motors])


def saturate(tau, limits=None) -> np.ndarray:
    """Clip the commanded efforts ``tau`` (..., 3) to ``+-limits`` (default :func:`effort_limits`).

    What a motor driver does when asked for more than it gives: the effort stops at the limit,
    so the closed loop loses its linear behaviour (slower, larger overshoot) while saturated.

    >>> saturate([2.0, -0.5, -20.0]).round(3)
    array([ 0.981, -0.5  , -9.628])
    """
    limits = effort_limits() if limits is None else as_vectors(limits, "limits")
    if (limits <= 0).any():
        raise InputError(f"effort limits must be > 0, got {limits}")
    return np.clip(as_vectors(tau, "tau"), -limits, limits)
