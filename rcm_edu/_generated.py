"""Numeric kinematics generated from ``rcm_edu.symbolic``: do not edit by hand.

Regenerate with ``python -m rcm_edu.symbolic``; ``tests/test_symbolic.py`` proves this file
matches the sympy model. Every function broadcasts over the leading axes of its arguments
and returns an array of shape ``(..., *shape)``; its ``*_one`` twin takes Python floats (one
pose or point) and returns the same entries as a flat tuple, row by row. Units: m and rad.
"""

import math

import numpy


def _assemble(entries, shape, *args):
    """Stack scalar expressions (arrays or constants) into an array of shape (..., *shape)."""
    lead = numpy.broadcast(*args).shape
    columns = [numpy.broadcast_to(numpy.asarray(e, dtype=float), lead) for e in entries]
    return numpy.stack(columns, axis=-1).reshape(lead + shape)


def fk(theta1, theta2, d, l1):
    """W_C T, the tip frame C in the world (..., 4, 4)."""
    _t0 = numpy.sin(theta1)
    _t1 = numpy.sin(theta2)
    _t2 = numpy.cos(theta1)
    _t3 = numpy.cos(theta2)
    _t4 = _t2*_t3
    _t5 = _t0*_t3
    return _assemble([-_t0, -_t1*_t2, -_t4, -_t4*d, _t2, -_t0*_t1, -_t5, -_t5*d, 0, -_t3, _t1, _t1*d + l1, 0, 0, 0, 1], (4, 4), theta1, theta2, d, l1)


def fk_one(theta1, theta2, d, l1):
    """W_C T, the tip frame C in the world (..., 4, 4). One pose, floats: a flat tuple."""
    _t0 = math.sin(theta1)
    _t1 = math.sin(theta2)
    _t2 = math.cos(theta1)
    _t3 = math.cos(theta2)
    _t4 = _t2*_t3
    _t5 = _t0*_t3
    return (-_t0, -_t1*_t2, -_t4, -_t4*d, _t2, -_t0*_t1, -_t5, -_t5*d, 0.0, -_t3, _t1, _t1*d + l1, 0.0, 0.0, 0.0, 1.0,)


def tip(theta1, theta2, d, l1):
    """The tip position in the world frame, m (..., 3)."""
    _t0 = d*numpy.cos(theta2)
    return _assemble([-_t0*numpy.cos(theta1), -_t0*numpy.sin(theta1), d*numpy.sin(theta2) + l1], (3,), theta1, theta2, d, l1)


def tip_one(theta1, theta2, d, l1):
    """The tip position in the world frame, m (..., 3). One pose, floats: a flat tuple."""
    _t0 = d*math.cos(theta2)
    return (-_t0*math.cos(theta1), -_t0*math.sin(theta1), d*math.sin(theta2) + l1,)


def jacobian(theta1, theta2, d):
    """d tip / d q (..., 3, 3)."""
    _t0 = numpy.sin(theta1)
    _t1 = numpy.cos(theta2)
    _t2 = _t0*_t1
    _t3 = numpy.cos(theta1)
    _t4 = numpy.sin(theta2)
    _t5 = _t4*d
    _t6 = _t1*_t3
    return _assemble([_t2*d, _t3*_t5, -_t6, -_t6*d, _t0*_t5, -_t2, 0, _t1*d, _t4], (3, 3), theta1, theta2, d)


def jacobian_one(theta1, theta2, d):
    """d tip / d q (..., 3, 3). One pose, floats: a flat tuple."""
    _t0 = math.sin(theta1)
    _t1 = math.cos(theta2)
    _t2 = _t0*_t1
    _t3 = math.cos(theta1)
    _t4 = math.sin(theta2)
    _t5 = _t4*d
    _t6 = _t1*_t3
    return (_t2*d, _t3*_t5, -_t6, -_t6*d, _t0*_t5, -_t2, 0.0, _t1*d, _t4,)


def ik(x, y, z, l1):
    """(theta1, theta2, d) for the tip (x, y, z) (..., 3)."""
    _t0 = -l1 + z
    _t1 = x**2 + y**2
    return _assemble([numpy.arctan2(-y, -x), numpy.arctan2(_t0, numpy.sqrt(_t1)), numpy.sqrt(_t0**2 + _t1)], (3,), x, y, z, l1)


def ik_one(x, y, z, l1):
    """(theta1, theta2, d) for the tip (x, y, z) (..., 3). One pose, floats: a flat tuple."""
    _t0 = -l1 + z
    _t1 = x**2 + y**2
    return (math.atan2(-y, -x), math.atan2(_t0, math.sqrt(_t1)), math.sqrt(_t0**2 + _t1),)


def camera_pose(theta1, theta2, d, l1, a, b):
    """W_cam T, the camera's optical frame in the world (..., 4, 4)."""
    _t0 = numpy.sin(theta1)
    _t1 = numpy.sin(theta2)
    _t2 = numpy.cos(theta1)
    _t3 = numpy.cos(theta2)
    _t4 = _t1*b + _t3*a - _t3*d
    return _assemble([-_t0, -_t1*_t2, -_t2*_t3, _t2*_t4, _t2, -_t0*_t1, -_t0*_t3, _t0*_t4, 0, -_t3, _t1, -_t1*a + _t1*d + _t3*b + l1, 0, 0, 0, 1], (4, 4), theta1, theta2, d, l1, a, b)


def camera_pose_one(theta1, theta2, d, l1, a, b):
    """W_cam T, the camera's optical frame in the world (..., 4, 4). One pose, floats: a flat tuple."""
    _t0 = math.sin(theta1)
    _t1 = math.sin(theta2)
    _t2 = math.cos(theta1)
    _t3 = math.cos(theta2)
    _t4 = _t1*b + _t3*a - _t3*d
    return (-_t0, -_t1*_t2, -_t2*_t3, _t2*_t4, _t2, -_t0*_t1, -_t0*_t3, _t0*_t4, 0.0, -_t3, _t1, -_t1*a + _t1*d + _t3*b + l1, 0.0, 0.0, 0.0, 1.0,)
