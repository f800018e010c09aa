"""Independent oracles shared by the tests: the exact first hit of camera rays with the scene.

The scene's geometry (``rcm_edu.scene``) is intersected in closed form, boxes by the slab method
in each box's frame and spheres by the quadratic, with no renderer and no depth buffer involved.
"""

import numpy as np

from rcm_edu.scene import Box


def ray_hits(scene, origin, directions):
    """Exact first hit of rays ``origin + t * direction`` with the scene: (t, index of the shape).

    Boxes by the slab method in each box's frame, the sphere in closed form; index 0 is the
    table, i + 1 is ``scene.targets[i]``; t = inf and index -1 for a miss.
    """
    best = np.full(directions.shape[:-1], np.inf)
    who = np.full(directions.shape[:-1], -1)
    for k, shape in enumerate((scene.table, *scene.targets)):
        if isinstance(shape, Box):
            T = shape.pose
            o, dirs = (origin - T[:3, 3]) @ T[:3, :3], directions @ T[:3, :3]
            h = np.array(shape.half_extents)
            with np.errstate(divide="ignore", invalid="ignore"):
                t_a, t_b = (-h - o) / dirs, (h - o) / dirs
            t_in, t_out = np.minimum(t_a, t_b).max(axis=-1), np.maximum(t_a, t_b).min(axis=-1)
            t = np.where((t_in <= t_out) & (t_in > 0), t_in, np.inf)
        else:
            oc = origin - np.array(shape.center)
            a, b = np.sum(directions**2, axis=-1), 2 * directions @ oc
            disc = b * b - 4 * a * (oc @ oc - shape.radius**2)
            t = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
        nearer = t < best
        best, who = np.where(nearer, t, best), np.where(nearer, k, who)
    return best, who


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
