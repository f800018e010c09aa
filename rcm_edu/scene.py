"""The world around the robot, as plain geometry: a table and a few coloured targets.

One source of numbers for every consumer: :mod:`rcm_edu.sim` builds PyBullet bodies from
it and :mod:`rcm_edu.viz` draws the same shapes in meshcat. :func:`cast_rays` intersects
rays with it exactly (``notebooks/03x_renderer.ipynb`` derives it). World frame {W}, metres; the
table top is the plane z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .validation import as_vectors, broadcast_shape, first_bad, instance

#: Named colours (RGBA, 0..1) for the targets, in the order they are used.
TARGET_COLOURS = {
    "red": (0.85, 0.15, 0.15, 1.0),
    "green": (0.15, 0.65, 0.25, 1.0),
    "blue": (0.15, 0.35, 0.85, 1.0),
    "yellow": (0.95, 0.80, 0.10, 1.0),
    "magenta": (0.80, 0.20, 0.75, 1.0),
    "cyan": (0.10, 0.75, 0.80, 1.0),
}
TABLE_COLOUR = (0.82, 0.74, 0.62, 1.0)


@dataclass(frozen=True)
class Box:
    """A box: ``center`` (m, world), ``half_extents`` (m, in its own frame), turned by ``yaw`` (rad) about z."""

    name: str
    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    yaw: float = 0.0

    @property
    def pose(self) -> np.ndarray:
        """``W_box T``, the box's frame in the world (4x4)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        T[:3, 3] = self.center
        return T


@dataclass(frozen=True)
class Sphere:
    """A sphere of ``radius`` (m) at ``center`` (m, world)."""

    name: str
    center: tuple[float, float, float]
    radius: float
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Scene:
    """The table and the targets on it."""

    table: Box
    targets: tuple[Box | Sphere, ...]

    @property
    def shapes(self) -> tuple[Box | Sphere, ...]:
        """The table, then the targets: what an index of :func:`cast_rays` counts."""
        return (self.table, *self.targets)


def _box_entry(box: Box, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The first ray parameter t >= 0 where each ray is in ``box`` (slab method, in the box's frame); inf if never."""
    T = box.pose
    o, d = (origins - T[:3, 3]) @ T[:3, :3], directions @ T[:3, :3]  # into the box frame: R^T (p - c)
    h = np.array(box.half_extents)
    # d_i = 0 (or subnormal): the ray is parallel to slab i, t = +-inf (nan for a ray in the slab's boundary plane).
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t_a, t_b = (-h - o) / d, (h - o) / d
    t_in, t_out = np.minimum(t_a, t_b).max(axis=-1), np.maximum(t_a, t_b).min(axis=-1)
    return np.where((t_in <= t_out) & (t_out > 0), np.maximum(t_in, 0.0), np.inf)


def _sphere_entry(sphere: Sphere, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The first ray parameter t >= 0 where each ray is in ``sphere`` (the quadratic's roots); inf if never."""
    oc = origins - np.array(sphere.center)
    a = np.sum(directions**2, axis=-1)
    b = 2 * np.sum(directions * oc, axis=-1)
    c = np.sum(oc**2, axis=-1) - sphere.radius**2
    disc = b * b - 4 * a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    t_in, t_out = (-b - root) / (2 * a), (-b + root) / (2 * a)
    return np.where((disc >= 0) & (t_out > 0), np.maximum(t_in, 0.0), np.inf)


def cast_rays(scene: Scene, origins, directions) -> tuple[np.ndarray, np.ndarray]:
    """Where each ray ``origin + t * direction`` (t >= 0) first meets ``scene``: ``(index, t)``, exactly.

    ``origins`` and ``directions`` (world, m) have shape (..., 3) and broadcast (one camera origin,
    many directions); a direction need not be a unit vector, but must not be zero. ``index`` (int)
    is the shape met in :attr:`Scene.shapes` (0 the table, ``i + 1`` the target
    ``scene.targets[i]``), -1 for a ray that meets nothing; ``t`` is the ray parameter there (inf
    for a miss): the distance in m for unit directions, the metric depth for camera rays whose
    optical-frame z is 1. The point met is ``origin + t * direction``.

    Closed form, no renderer: a box is the intersection of three slabs in its own frame (the ray
    is inside between the largest entry and the smallest exit), a sphere a quadratic in t. The
    shapes are solids: a ray meets one at the first t >= 0 where it is inside, so a ray starting
    inside a shape, or on its surface and heading in, meets it at t = 0 (PyBullet's ``rayTest``
    misses a shape it starts deep inside); one leaving a surface does not meet that shape, and a
    ray lying in the plane of a box face meets that face nowhere.

    >>> scene = Scene(Box("table", (0.0, 0.0, -0.01), (0.4, 0.4, 0.01), TABLE_COLOUR), ())
    >>> index, t = cast_rays(scene, [0.0, 0.0, 0.3], [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    >>> index.tolist(), t.tolist()
    ([0, -1], [0.3, inf])
    """
    scene = instance(scene, Scene, "scene", "cast_rays")
    o = as_vectors(origins, "origins", where="cast_rays")
    d = as_vectors(directions, "directions", where="cast_rays")
    shape = broadcast_shape({"origins[..., 0]": o.shape[:-1], "directions[..., 0]": d.shape[:-1]}, "cast_rays")
    scale = np.abs(d).max(axis=-1)
    if (scale == 0).any():
        where = first_bad(scale == 0, "directions")[1]
        raise InputError(f"cast_rays: {where} is the zero vector; a ray needs a direction")
    # Cast along d / max|d_i| (a length in [1, sqrt(3)]: no overflow or underflow in |d|^2), then rescale t.
    o, d = np.broadcast_to(o, (*shape, 3)), np.broadcast_to(d / scale[..., None], (*shape, 3))
    best, index = np.full(shape, np.inf), np.full(shape, -1)
    for k, body in enumerate(scene.shapes):
        t = _box_entry(body, o, d) if isinstance(body, Box) else _sphere_entry(body, o, d)
        nearer = t < best
        best, index = np.where(nearer, t, best), np.where(nearer, k, index)
    with np.errstate(over="ignore"):  # a direction of 1e-300 m takes t = inf to get anywhere
        return index, best / np.broadcast_to(scale, shape)


#: The patch of table the camera sees from the home pose (world x, y ranges, m), where targets go.
TARGET_REGION = ((-0.27, -0.12), (-0.10, 0.10))
#: How many random spots :func:`default_scene` tries for one target before it gives up.
TRIES_PER_TARGET = 10_000


def default_scene(seed: int = 0, n_targets: int = 5) -> Scene:
    """A table and ``n_targets`` targets (boxes, and one sphere when there are four or more).

    Targets stand on the table top (z = 0) inside :data:`TARGET_REGION`, at least 1.5 cm apart,
    placed by ``seed`` (the same seed gives the same scene). Sizes are 2 to 4 cm. The region
    suits the default ``RCMParams`` and camera: every target is reachable and seen from home.
    Raises :class:`~rcm_edu.errors.InputError` when a target finds no free spot in
    :data:`TRIES_PER_TARGET` tries (the region holds about six to eight).

    >>> scene = default_scene(seed=1)
    >>> [t.name for t in scene.targets]
    ['red box', 'green box', 'blue box', 'yellow sphere', 'magenta box']
    >>> default_scene(seed=1) == scene
    True
    """
    if not (int(n_targets) == n_targets >= 0):
        raise InputError(f"n_targets must be an integer >= 0, got {n_targets!r}")
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = TARGET_REGION
    table = Box("table", (-0.15, 0.0, -0.01), (0.40, 0.35, 0.01), TABLE_COLOUR)
    targets: list[Box | Sphere] = []
    footprints: list[tuple[float, float, float]] = []  # (x, y, radius of the footprint)
    colours = list(TARGET_COLOURS.items())
    misses = 0
    while len(targets) < n_targets:
        if misses == TRIES_PER_TARGET:
            raise InputError(
                f"default_scene placed only {len(targets)} of {n_targets} targets in TARGET_REGION "
                f"({x1 - x0:.2f} m x {y1 - y0:.2f} m): target {len(targets) + 1} found no spot 1.5 cm clear of "
                f"the others in {TRIES_PER_TARGET} tries; ask for fewer targets"
            )
        colour_name, rgba = colours[len(targets) % len(colours)]
        is_sphere = len(targets) == 3
        size = rng.uniform(0.010, 0.020, size=3)
        radius = float(size[0]) if is_sphere else float(np.hypot(size[0], size[1]))
        cx, cy = rng.uniform(x0 + radius, x1 - radius), rng.uniform(y0 + radius, y1 - radius)
        if any(math.hypot(cx - x, cy - y) < radius + r + 0.015 for x, y, r in footprints):
            misses += 1
            continue
        misses = 0
        footprints.append((cx, cy, radius))
        if is_sphere:
            targets.append(Sphere(f"{colour_name} sphere", (cx, cy, radius), radius, rgba))
        else:
            hx, hy, hz = (float(v) for v in size)
            yaw = float(rng.uniform(-math.pi / 4, math.pi / 4))
            targets.append(Box(f"{colour_name} box", (cx, cy, hz), (hx, hy, hz), rgba, yaw))
    return Scene(table, tuple(targets))
