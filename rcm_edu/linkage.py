"""The double-parallelogram linkage that realises motor B's pitch about the remote centre.

PyBullet and :mod:`rcm_edu.kinematics` model the robot as the RRP chain of the seed: a
revolute pitch joint *at* the remote centre. A real RCM robot cannot put a joint there (the
patient is there), so it pivots the needle about that point with two parallelograms: the
needle holder stays parallel to a crank that motor B turns about a pivot A away from the
remote centre, and the geometry keeps the holder's axis through the remote centre O.
:mod:`rcm_edu.viz` draws this linkage; the tests check that it keeps the needle axis of
``fk(q)`` through O for every theta2.

The linkage lies in the pitch plane of motor A (the plane through world z at yaw theta1).
Plane coordinates ``(u, w)`` are metres from O: ``u`` horizontal, along the needle's horizontal
direction, ``w`` up. The needle direction is ``e = (cos theta2, sin theta2)``.
``L, c = params.link_lengths`` (upper link, crank). The pivots at theta2 = -90 deg (needle
straight down; the links B-C-E and C'-E' and the line A-D-O rise at 40 deg)::

        w (up, m)
        ^
   0.24 |             E'       holder E'-E (length c) carries the needle's slide
   0.18 |        C'   |        coupler C'-E' (L/2), parallel to the upper link
   0.12 |        |    E        upper link B-C-E (L), parallel to the base link
   0.06 |        C    :        rocker D-C-C' (2c), parallel to the crank
   0.00 |   B    |    O        the remote centre: no joint, no link
  -0.06 |   |    D    |        base link A-D (L/2), fixed in the yaw link; |A O| = L
  -0.13 |   A         |        crank A-B (c), turned by motor B about A
        +-------------+-------> u (m, towards the tip)
      -0.15  -0.08    0

A, D are fixed in the yaw link; B, C, E, C', E' move. ABCD and CEE'C' are parallelograms
(closed here by intersecting the link circles, in the open assembly mode), so the holder stays
parallel to the crank, ``E - E' = c e``; and as ``A O`` has the length and direction of the
upper link, ABEO is a parallelogram too, with no link along E O: the holder's axis passes
through O, the remote centre no joint sits on. The base link direction ``f`` (from A to O) is
perpendicular to the needle's mid-range direction, so over the whole theta2 range the crank
stays at least ``90 deg - range/2`` away from folding onto it (50 deg for the defaults).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import RCMParams
from .validation import default


@dataclass(frozen=True)
class LinkagePose:
    """The pivots of the double parallelogram, world frame, m; each of shape (..., 3).

    ``motor_pivot`` A and ``base_pin`` D are fixed in the yaw link; ``crank_pin`` B,
    ``middle_pin`` C, ``holder_front`` E, ``rocker_pin`` C' and ``holder_back`` E' move with
    theta2 (see the module's drawing).
    """

    motor_pivot: np.ndarray
    base_pin: np.ndarray
    crank_pin: np.ndarray
    middle_pin: np.ndarray
    holder_front: np.ndarray
    rocker_pin: np.ndarray
    holder_back: np.ndarray


def base_link_direction(params: RCMParams | None = None) -> np.ndarray:
    """Unit vector ``f`` from motor B's pivot A towards the remote centre, pitch plane ``(u, w)``.

    Perpendicular to the needle's direction at mid-range theta2, turned towards the back of the
    robot: for the default limits (-90 to -10 deg) it points 40 deg above the horizontal.

    >>> np.degrees(np.arctan2(*base_link_direction()[::-1])).round(6)
    np.float64(40.0)
    """
    params = default(params, RCMParams, "params", "base_link_direction")
    angle = np.mean(params.theta2_limits) + np.pi / 2
    return np.array([np.cos(angle), np.sin(angle)])


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _close_loop(p, r_p, q, r_q, base, crank):
    """Close a four-bar loop: the point x at ``r_p`` from p and ``r_q`` from q (plane, (..., 2)).

    Of the two intersections of the circles, the one in the open assembly mode: ``x - q`` lies
    on the same side of the loop's ``base`` vector as its other ``crank`` vector.
    """
    delta = q - p
    dist = np.linalg.norm(delta, axis=-1, keepdims=True)
    along = (dist**2 + r_p**2 - r_q**2) / (2 * dist)
    across = np.sqrt(np.maximum(r_p**2 - along**2, 0.0))
    unit = delta / dist
    normal = np.stack([-unit[..., 1], unit[..., 0]], axis=-1)
    first = p + along * unit + across * normal
    second = p + along * unit - across * normal
    same_side = np.sign(_cross(base, first - q)) == np.sign(_cross(base, crank))
    return np.where(same_side[..., None], first, second)


def plane_pivots(theta2, params: RCMParams | None = None) -> dict[str, np.ndarray]:
    """The pivots in the pitch plane, ``(u, w)`` in m from the remote centre, each (..., 2).

    Solved from the link lengths, as the mechanism closes its loops: B from the crank angle,
    C where the circles about B (radius L/2) and D (radius c) meet, E and C' at the far ends of
    the rigid upper link and rocker, E' where the circles about E (c) and C' (L/2) meet. Both
    loops take the open assembly mode (the two cranks of a loop on the same side of the link
    they hang from). Keys as in :class:`LinkagePose`.

    >>> pivots = plane_pivots(-np.pi / 2)
    >>> np.allclose(pivots["holder_front"], [0.0, 0.12]), np.allclose(pivots["holder_back"], [0.0, 0.24])
    (True, True)
    """
    params = default(params, RCMParams, "params", "plane_pivots")
    upper, crank = params.link_lengths
    theta2 = np.asarray(theta2, dtype=float)
    f = base_link_direction(params)
    needle = np.stack([np.cos(theta2), np.sin(theta2)], axis=-1)
    a = np.broadcast_to(-upper * f, needle.shape)
    d = np.broadcast_to(-upper / 2 * f, needle.shape)
    b = a - crank * needle  # motor B turns the crank to point back along the needle
    c = _close_loop(b, upper / 2, d, crank, base=d - a, crank=b - a)  # loop A B C D
    e = b + 2 * (c - b)  # the far end of the rigid upper link B-C-E
    c2 = d + 2 * (c - d)  # the far end of the rigid rocker D-C-C'
    e2 = _close_loop(c2, upper / 2, e, crank, base=e - c, crank=c2 - c)  # loop C E E' C'
    return {"motor_pivot": a, "base_pin": d, "crank_pin": b, "middle_pin": c, "holder_front": e,
            "rocker_pin": c2, "holder_back": e2}


def plane_to_world(points, theta1, params: RCMParams | None = None) -> np.ndarray:
    """Map pitch-plane points ``(u, w)`` (..., 2) to the world frame (..., 3), m, at yaw theta1.

    ``(u, w)`` lies at ``Rz(theta1) (-u, 0, l1 + w)``: frame A's x axis points away from the
    needle's horizontal direction (the tip is at ``u = d cos theta2``).

    >>> plane_to_world([0.1, -0.05], np.pi / 2).round(6)
    array([-0.  , -0.1 ,  0.25])
    """
    params = default(params, RCMParams, "params", "plane_to_world")
    points = np.asarray(points, dtype=float)
    theta1 = np.asarray(theta1, dtype=float)
    c1, s1 = np.cos(theta1), np.sin(theta1)
    u, w = points[..., 0], points[..., 1]
    return np.stack([-c1 * u, -s1 * u, params.l1 + w], axis=-1)


def linkage_pose(q, params: RCMParams | None = None) -> LinkagePose:
    """The linkage's pivots in the world frame, m, for ``q = (theta1, theta2, d)`` (..., 3).

    d does not move the linkage (the insertion slides along the holder). The joint limits are
    not checked here.

    >>> pose = linkage_pose([0.0, -np.pi / 3, 0.2])
    >>> holder = pose.holder_front - pose.holder_back
    >>> np.allclose(holder / np.linalg.norm(holder), [-0.5, 0.0, -np.sqrt(3) / 2])
    True
    """
    params = default(params, RCMParams, "params", "linkage_pose")
    q = np.asarray(q, dtype=float)
    pivots = plane_pivots(q[..., 1], params)
    return LinkagePose(**{name: plane_to_world(p, q[..., 0], params) for name, p in pivots.items()})
