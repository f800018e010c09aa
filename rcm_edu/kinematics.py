"""Numeric forward and inverse kinematics, vectorised over leading axes.

The formulas come from :mod:`rcm_edu.symbolic` through the generated module
``rcm_edu._generated``; this module adds input checks, the joint limits and the choice of
solution (``q_ref``). Units: m and rad. Introduced in ``notebooks/01_fk.ipynb`` and
``notebooks/02_ik.ipynb``.
"""

from __future__ import annotations

import numpy as np

from . import _generated
from .errors import InputError, UnreachableError
from .params import RCMParams
from .validation import as_poses, as_vectors, default

#: Below this horizontal distance from the remote centre's vertical (m) the target counts as
#: straight below it: the needle is vertical and theta1 is free (it is taken from ``q_ref``).
SINGULAR_RADIUS = 1e-12
#: Tolerance on the joint limits for a target that lands on a limit up to rounding (rad or m).
LIMIT_TOLERANCE = 1e-9


def _joints(q, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = as_vectors(q, "q", where=where)
    return q[..., 0], q[..., 1], q[..., 2]


def fk(q, params: RCMParams | None = None) -> np.ndarray:
    """``W_C T``: the pose of the tip frame C in the world, shape (..., 4, 4).

    ``q = (theta1, theta2, d)`` in (rad, rad, m), shape (..., 3). Frame C sits at the tip;
    its z axis points along the needle, away from the remote centre. The joint limits are
    not checked here (use ``params.check_q``); NaN, infinity and wrong shapes raise.

    >>> fk([0.0, -np.pi / 2, 0.2]).round(6)[:3, 3]
    array([-0. , -0. ,  0.1])
    """
    params = default(params, RCMParams, "params", "fk")
    return _generated.fk(*_joints(q, "fk"), params.l1)


def tip_position(q, params: RCMParams | None = None) -> np.ndarray:
    """The needle tip in the world frame, m, shape (..., 3): ``(-d c1 c2, -d s1 c2, l1 + d s2)``.

    >>> tip_position([np.pi / 2, -np.pi / 3, 0.2]).round(4)
    array([-0.    , -0.1   ,  0.1268])
    """
    params = default(params, RCMParams, "params", "tip_position")
    return _generated.tip(*_joints(q, "tip_position"), params.l1)


def jacobian(q, params: RCMParams | None = None) -> np.ndarray:
    """The tip Jacobian ``d tip / d q``, shape (..., 3, 3); ``det J = d^2 cos(theta2)``.

    Columns: m/rad for theta1 and theta2, m/m for d. World frame.

    >>> bool(np.isclose(np.linalg.det(jacobian([0.3, -0.5, 0.2])), 0.2**2 * np.cos(-0.5)))
    True
    """
    params = default(params, RCMParams, "params", "jacobian")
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
    params = default(params, RCMParams, "params", "camera_pose")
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
    params = default(params, RCMParams, "params", "ik")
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
        index = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
        v, miss_under, miss_over = float(value[index]), float(under[index]), float(over[index])
        miss, way = (miss_under, words[0]) if miss_under > 0 else (miss_over, words[1])
        target = p[index]
        where = "" if p.ndim == 1 else f" at index {index[0] if len(index) == 1 else index}"
        count = int(bad.sum())
        more = "" if count == 1 else f" ({count} of {bad.size} targets are unreachable)"
        reason = template.format(
            value=v, low=low, high=high, miss=miss, way=way, deg=np.degrees(v), low_deg=np.degrees(low),
            high_deg=np.degrees(high), miss_deg=np.degrees(miss),
        )
        shown = ", ".join(f"{x:.3f}" if abs(x) < 1e6 else f"{x:.3g}" for x in target)  # 1e+300, not 301 digits
        raise UnreachableError(f"target ({shown}) m{where} {reason}{more}")
