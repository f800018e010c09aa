"""Numeric forward and inverse kinematics, vectorised over leading axes.

The formulas come from :mod:`rcm_edu.symbolic` through the generated module
``rcm_edu._generated``; this module adds input checks, the joint limits and the choice of
solution (``q_ref``). Units: m and rad. Introduced in ``notebooks/01_fk.ipynb`` and
``notebooks/02_ik.ipynb``.

One pose or point (a list, tuple or 1-D array of three finite floats) takes the generated
``*_one`` functions on Python floats, a few microseconds instead of numpy's ~100 on 3-vectors;
anything else, and every case that needs a choice or an error message, takes the array path.
Both evaluate the same generated expressions (``tests/test_kinematics.py`` compares them).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import _generated
from .errors import InputError, UnreachableError
from .params import RCMParams
from .validation import as_poses, as_vectors, default, first_bad

#: Below this horizontal distance from the remote centre's vertical (m) the target counts as
#: straight below it: the needle is vertical and theta1 is free (it is taken from ``q_ref``).
SINGULAR_RADIUS = 1e-12
#: Tolerance on the joint limits for a target that lands on a limit up to rounding (rad or m).
LIMIT_TOLERANCE = 1e-9


#: The element types a one-vector fast path reads as they are (``bool`` is not one: it is refused).
_PLAIN_REALS = (float, int, np.float64)


def _joints(q, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = as_vectors(q, "q", where=where)
    return q[..., 0], q[..., 1], q[..., 2]


@functools.cache
def _default_params() -> RCMParams:
    return RCMParams()


def _params(params, where: str) -> RCMParams:
    """``params``, or the default :class:`RCMParams` (made once: it is immutable)."""
    return _default_params() if params is None else default(params, RCMParams, "params", where)


def _one_vector(x) -> tuple[float, float, float] | None:
    """``x`` as three Python floats when it is plainly one finite real 3-vector (a list or tuple of floats
    or ints, or a float array of shape (3,)), else None: the array path then validates ``x`` and says
    what is wrong with it."""
    if type(x) is np.ndarray:
        if x.shape != (3,) or x.dtype != np.float64:
            return None
        a, b, c = x.tolist()
    elif type(x) in (list, tuple) and len(x) == 3:
        a, b, c = x
        if not (type(a) in _PLAIN_REALS and type(b) in _PLAIN_REALS and type(c) in _PLAIN_REALS):
            return None
    else:
        return None
    try:
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
            return None
    except OverflowError:  # an int too large for a float
        return None
    return float(a), float(b), float(c)


def fk(q, params: RCMParams | None = None) -> np.ndarray:
    """``W_C T``: the pose of the tip frame C in the world, shape (..., 4, 4).

    ``q = (theta1, theta2, d)`` in (rad, rad, m), shape (..., 3). Frame C sits at the tip;
    its z axis points along the needle, away from the remote centre. The joint limits are
    not checked here (use ``params.check_q``); NaN, infinity and wrong shapes raise.

    >>> fk([0.0, -np.pi / 2, 0.2]).round(6)[:3, 3]
    array([-0. , -0. ,  0.1])
    """
    params = _params(params, "fk")
    one = _one_vector(q)
    if one is not None:
        return np.array(_generated.fk_one(*one, params.l1)).reshape(4, 4)
    return _generated.fk(*_joints(q, "fk"), params.l1)


def tip_position(q, params: RCMParams | None = None) -> np.ndarray:
    """The needle tip in the world frame, m, shape (..., 3): ``(-d c1 c2, -d s1 c2, l1 + d s2)``.

    >>> tip_position([np.pi / 2, -np.pi / 3, 0.2]).round(4)
    array([-0.    , -0.1   ,  0.1268])
    """
    params = _params(params, "tip_position")
    one = _one_vector(q)
    if one is not None:
        return np.array(_generated.tip_one(*one, params.l1))
    return _generated.tip(*_joints(q, "tip_position"), params.l1)


def jacobian(q, params: RCMParams | None = None) -> np.ndarray:
    """The tip Jacobian ``d tip / d q``, shape (..., 3, 3); ``det J = d^2 cos(theta2)``.

    Columns: m/rad for theta1 and theta2, m/m for d. World frame.

    >>> bool(np.isclose(np.linalg.det(jacobian([0.3, -0.5, 0.2])), 0.2**2 * np.cos(-0.5)))
    True
    """
    _params(params, "jacobian")
    one = _one_vector(q)
    if one is not None:
        return np.array(_generated.jacobian_one(*one)).reshape(3, 3)
    return _generated.jacobian(*_joints(q, "jacobian"))


def camera_pose(q, params: RCMParams | None = None) -> np.ndarray:
    """``W_cam T = fk(q) . C_cam T``: the camera's optical frame in the world, shape (..., 4, 4).

    The optical frame has x right in the image, y down and z along the needle; its origin is
    ``a`` behind the tip along the needle and ``b`` along frame C's -y.

    >>> p = RCMParams()
    >>> np.allclose(camera_pose(p.home, p)[:3, 3], tip_position(p.home, p) - p.a * fk(p.home, p)[:3, 2]
    ...             - p.b * fk(p.home, p)[:3, 1])
    True
    """
    params = _params(params, "camera_pose")
    one = _one_vector(q)
    if one is not None:
        return np.array(_generated.camera_pose_one(*one, params.l1, params.a, params.b)).reshape(4, 4)
    return _generated.camera_pose(*_joints(q, "camera_pose"), params.l1, params.a, params.b)


def axis_distance_to_remote_centre(T_world_C, params: RCMParams | None = None) -> np.ndarray:
    """Distance (m) from the remote centre to the line through frame C's origin along its z axis.

    The RCM invariant: zero for every pose ``fk(q)``. Shape (...,) for ``T_world_C`` (..., 4, 4);
    NaN, infinity and other shapes raise :class:`~rcm_edu.errors.InputError`.

    >>> float(axis_distance_to_remote_centre(fk([1.0, -0.7, 0.3]))) < 1e-15
    True
    """
    params = default(params, RCMParams, "params", "axis_distance_to_remote_centre")
    T = as_poses(T_world_C, "T_world_C", where="axis_distance_to_remote_centre")
    origin, axis = T[..., :3, 3], T[..., :3, 2]
    offset = params.remote_centre - origin
    along = np.sum(offset * axis, axis=-1, keepdims=True) * axis
    return np.linalg.norm(offset - along, axis=-1)


def ik(p, params: RCMParams | None = None, q_ref=None) -> np.ndarray:
    """Joint values ``(theta1, theta2, d)`` that put the tip at ``p`` (world frame, m), shape (..., 3).

    Solves on the branch ``cos(theta2) >= 0`` (the only one the default limits allow):
    ``theta1 = atan2(-y, -x)``, ``theta2 = atan2(z - l1, rho)``, ``d = |p - (0, 0, l1)|``
    with ``rho = sqrt(x^2 + y^2)``. Straight below the remote centre (``rho`` under
    :data:`SINGULAR_RADIUS`) theta1 is free: it is ``q_ref``'s theta1, or 0 without one
    (moved inside the limits if it is not). Of the turns ``theta1 + 2 pi k`` within the limits,
    ik returns the one nearest ``q_ref``'s theta1 (``q_ref`` broadcasts against ``p``); without
    ``q_ref``, atan2's value when it is within them, else the nearest turn that is.

    Raises
    ------
    InputError
        ``p`` or ``q_ref`` is NaN, infinite or of the wrong shape.
    UnreachableError
        A target lies outside the stroke or needs a joint past its limit; the message says
        which target, what it needs and by how much it misses.

    >>> q = ik([-0.1, 0.0, 0.1268], q_ref=[0.0, -1.0, 0.2])
    >>> q.round(4)
    array([ 0.    , -1.0472,  0.2   ])
    >>> ik([0.0, 0.0, 0.8])
    Traceback (most recent call last):
    ...
    rcm_edu.errors.UnreachableError: target (0.000, 0.000, 0.800) m is 0.500 m from the remote centre; \
the needle reaches 0.050 to 0.450 m (0.050 m too far)
    """
    params = _params(params, "ik")
    q = _ik_one(p, params, q_ref)
    if q is not None:
        return q
    p = as_vectors(p, "p", where="ik")
    with np.errstate(over="ignore", invalid="ignore"):  # a target ~1e155 m away: d = inf, unreachable below
        q = _generated.ik(p[..., 0], p[..., 1], p[..., 2], params.l1)
    theta1, theta2, d = q[..., 0], q[..., 1], q[..., 2]
    singular = np.hypot(p[..., 0], p[..., 1]) < SINGULAR_RADIUS
    if q_ref is None:
        ref1 = np.where(singular, 0.0, theta1)
    else:
        q_ref = as_vectors(q_ref, "q_ref", where="ik")
        try:
            shape = np.broadcast_shapes(q_ref.shape[:-1], theta1.shape)
        except ValueError:
            shape = None
        if shape != theta1.shape:
            raise InputError(
                f"q_ref of shape {q_ref.shape} does not broadcast to the targets p of shape {p.shape}: "
                f"its leading axes {q_ref.shape[:-1]} must fit {p.shape[:-1]}"
            ) from None
        ref1 = np.broadcast_to(q_ref[..., 0], theta1.shape)
    theta1 = _nearest_turn(np.where(singular, ref1, theta1), ref1, params.theta1_limits)
    low1, high1 = params.theta1_limits
    theta1 = np.where(singular, np.clip(theta1, low1, high1), theta1)  # free there: any value inside
    _check_reachable(p, theta1, theta2, d, params)
    limits = params.limits
    return np.clip(np.stack([theta1, theta2, d], axis=-1), limits[:, 0], limits[:, 1])


def _ik_one(p, params: RCMParams, q_ref) -> np.ndarray | None:
    """``ik`` of one plain point on the fast path, or None where the array path must decide.

    Taken only where the array path has nothing to choose and nothing to report: the point is off
    the vertical, every joint is strictly inside its limits, and ``theta1`` is the only one of its
    turns ``theta1 + 2 pi k`` within the limits (so ``q_ref``, checked, does not change the answer).
    """
    one = _one_vector(p)
    if one is None or (q_ref is not None and _one_vector(q_ref) is None):
        return None
    x, y, z = one
    try:
        theta1, theta2, d = _generated.ik_one(x, y, z, params.l1)
    except OverflowError:  # a target ~1e155 m away: the array path reports it unreachable
        return None
    (low1, high1), (low2, high2), (low_d, high_d) = params.theta1_limits, params.theta2_limits, params.d_limits
    if not (math.hypot(x, y) >= SINGULAR_RADIUS and low1 < theta1 < high1 and low2 < theta2 < high2
            and low_d < d < high_d):
        return None
    k_low = math.ceil((low1 - LIMIT_TOLERANCE - theta1) / (2 * math.pi))
    k_high = math.floor((high1 + LIMIT_TOLERANCE - theta1) / (2 * math.pi))
    if k_low != k_high:
        return None
    return np.array([theta1 + 2 * math.pi * k_low, theta2, d])  # + 0.0 as on the array path: no -0.0


def _nearest_turn(theta1: np.ndarray, ref: np.ndarray, limits: tuple[float, float]) -> np.ndarray:
    """The value among ``theta1 + 2 pi k`` within the limits nearest to ``ref``; ``theta1`` if none is."""
    low, high = limits
    k_low = np.ceil((low - LIMIT_TOLERANCE - theta1) / (2 * np.pi))
    k_high = np.floor((high + LIMIT_TOLERANCE - theta1) / (2 * np.pi))
    k = np.clip(np.round((ref - theta1) / (2 * np.pi)), k_low, k_high)  # |theta1 + 2 pi k - ref| is convex in k
    return np.where(k_low <= k_high, theta1 + 2 * np.pi * k, theta1)


def _check_reachable(p, theta1, theta2, d, params: RCMParams) -> None:
    """Raise :class:`UnreachableError` naming the first target that misses the workspace."""
    checks = [
        (d, params.d_limits, "is {value:.3f} m from the remote centre; the needle reaches "
         "{low:.3f} to {high:.3f} m ({miss:.3f} m too {way})", ("near", "far")),
        (theta2, params.theta2_limits, "needs theta2 = {deg:.2f} deg; motor B allows "
         "{low_deg:.2f} to {high_deg:.2f} deg ({miss_deg:.2f} deg too {way})", ("low", "high")),
        (theta1, params.theta1_limits, "needs theta1 = {deg:.2f} deg; motor A allows "
         "{low_deg:.2f} to {high_deg:.2f} deg ({miss_deg:.2f} deg too {way})", ("low", "high")),
    ]
    for value, (low, high), template, words in checks:
        under = low - value
        over = value - high
        bad = (under > LIMIT_TOLERANCE) | (over > LIMIT_TOLERANCE)
        if not bad.any():
            continue
        index, where = first_bad(bad)
        v, miss_under, miss_over = float(value[index]), float(under[index]), float(over[index])
        miss, way = (miss_under, words[0]) if miss_under > 0 else (miss_over, words[1])
        target = p[index]
        count = int(bad.sum())
        more = "" if count == 1 else f" ({count} of {bad.size} targets are unreachable)"
        reason = template.format(
            value=v, low=low, high=high, miss=miss, way=way, deg=np.degrees(v), low_deg=np.degrees(low),
            high_deg=np.degrees(high), miss_deg=np.degrees(miss),
        )
        shown = ", ".join(f"{x:.3f}" if abs(x) < 1e6 else f"{x:.3g}" for x in target)  # 1e+300, not 301 digits
        raise UnreachableError(f"target ({shown}) m{where} {reason}{more}")
