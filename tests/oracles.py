"""Oracles shared by the tests: the exact first hit of camera rays with the scene, and geometry checks.

The exact scene is the package's own closed-form caster, :func:`rcm_edu.scene.cast_rays` (boxes by
the slab method in each box's frame, spheres by the quadratic; no renderer, no depth buffer).
``tests/test_scene.py`` checks it against independent oracles (points on faces and spheres in
closed form, signed distances, PyBullet's ``rayTest``), so it can serve as one for the renderer
and the click pipeline.
"""

import numpy as np

from rcm_edu.scene import Sphere, cast_rays


def ray_hits(scene, origin, directions):
    """Exact first hit of rays ``origin + t * direction`` with the scene: ``(t, index of the shape)``.

    :func:`rcm_edu.scene.cast_rays` in the order these tests use: index 0 is the table, i + 1 is
    ``scene.targets[i]``; t = inf and index -1 for a miss.
    """
    index, t = cast_rays(scene, origin, directions)
    return t, index


def signed_distance(shape, p):
    """Distance (m) from points ``p`` (..., 3) to a scene shape's surface, < 0 inside: the usual box and sphere
    signed distance functions, an oracle for casters that involves no ray."""
    if isinstance(shape, Sphere):
        return np.linalg.norm(p - shape.center, axis=-1) - shape.radius
    T = shape.pose
    q = np.abs((p - T[:3, 3]) @ T[:3, :3]) - shape.half_extents
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def exact_points(frame, scene, u, v):
    """World points where the rays through pixel centres (u, v) first meet the scene, and the shape index."""
    rays_cam = np.linalg.solve(frame.camera.K, np.stack([u, v, np.ones_like(u)]).astype(float)).T
    R, origin = frame.T_world_cam[:3, :3], frame.T_world_cam[:3, 3]
    directions = rays_cam @ R.T
    t, who = ray_hits(scene, origin, directions)
    return origin + t[:, None] * directions, who


def well_conditioned(frame, ids):
    """Pixels (v, u) whose 3x3 neighbourhood sees one body of ``ids`` with depth varying under 1 %."""
    seg, depth = frame.seg, frame.depth
    H, W = seg.shape
    centre = seg[1:-1, 1:-1]
    same = np.isin(centre, ids)
    z = depth[1:-1, 1:-1]
    lo, hi = z.copy(), z.copy()
    for dv in (-1, 0, 1):
        for du in (-1, 0, 1):
            same &= seg[1 + dv:H - 1 + dv, 1 + du:W - 1 + du] == centre
            neighbour = depth[1 + dv:H - 1 + dv, 1 + du:W - 1 + du]
            lo, hi = np.minimum(lo, neighbour), np.maximum(hi, neighbour)
    good = same & ((hi - lo) < 0.01 * z)
    v, u = np.nonzero(good)
    return v + 1, u + 1


def arc_about_the_z_axis(a, b) -> tuple[float, float, float]:
    """From point ``a`` to point ``b`` (world, m): the horizontal circular arc about the world z axis.

    Returns the arc's length at ``a``'s radius between the two azimuths, and how far ``b`` lies off
    that circle, radially and vertically (m). A pure yaw (theta1) moves the tip along such an arc.

    >>> [round(x, 6) for x in arc_about_the_z_axis([1.0, 0.0, 0.5], [0.0, 1.0, 0.5])]
    [1.570796, 0.0, 0.0]
    """
    radius = float(np.hypot(a[0], a[1]))
    turn = float(np.angle(complex(b[0], b[1]) / complex(a[0], a[1])))
    return radius * abs(turn), float(np.hypot(b[0], b[1])) - radius, float(b[2] - a[2])
