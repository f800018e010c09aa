"""The scene: targets inside their region, apart from one another, and a clear refusal when they cannot fit;
the exact ray caster against closed-form points on faces and spheres, signed distances and PyBullet's rayTest."""

import itertools
import math

import numpy as np
import pybullet
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from oracles import signed_distance

from rcm_edu import CameraSpec, InputError
from rcm_edu.scene import TARGET_REGION, Box, Scene, Sphere, cast_rays, default_scene


def footprint(target):
    """(x, y, radius) of a target's footprint on the table, from its own shape (not the placer's list)."""
    if isinstance(target, Sphere):
        return target.center[0], target.center[1], target.radius
    hx, hy, _ = target.half_extents
    return target.center[0], target.center[1], math.hypot(hx, hy)


@pytest.mark.parametrize("seed", range(5))
def test_targets_stand_inside_the_region_apart_and_on_the_table(seed):
    scene = default_scene(seed=seed, n_targets=6)
    assert len(scene.targets) == 6
    (x0, x1), (y0, y1) = TARGET_REGION
    for t in scene.targets:
        x, y, r = footprint(t)
        assert x0 + r <= x <= x1 - r and y0 + r <= y <= y1 - r
        bottom = t.center[2] - (t.radius if isinstance(t, Sphere) else t.half_extents[2])
        assert abs(bottom) < 1e-15  # standing on the table top, z = 0
    for a, b in itertools.combinations(scene.targets, 2):
        (xa, ya, ra), (xb, yb, rb) = footprint(a), footprint(b)
        assert math.hypot(xa - xb, ya - yb) >= ra + rb + 0.015


@pytest.mark.timeout(30)
def test_too_many_targets_is_refused_saying_how_many_fitted():
    with pytest.raises(InputError, match=r"placed only \d+ of 40 targets") as err:
        default_scene(n_targets=40)
    fitted = int(str(err.value).split("placed only ")[1].split()[0])
    assert 6 <= fitted < 40


def test_a_negative_number_of_targets_is_refused():
    with pytest.raises(InputError, match="n_targets must be an integer >= 0, got -1"):
        default_scene(n_targets=-1)
    assert default_scene(n_targets=0).targets == ()
    np.testing.assert_equal(len(default_scene(seed=2).targets), 5)


# --- the exact caster, against oracles that do not cast rays ---------------------------------------------

TABLE = default_scene(0).table
FAR_TABLE = Box("table", (0.0, 0.0, -10.0), (0.1, 0.1, 0.01), TABLE.rgba)  # out of the way of every ray below


def unit(rng_vector):
    v = np.asarray(rng_vector, float)
    return v / np.linalg.norm(v)


boxes = st.builds(
    lambda c, h, yaw: Box("box", tuple(c), tuple(h), (1.0, 0.0, 0.0, 1.0), yaw),
    st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3), st.lists(st.floats(0.002, 0.05), min_size=3, max_size=3),
    st.floats(-math.pi, math.pi),
)
directions = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(lambda d: np.linalg.norm(d) > 0.1)


@settings(max_examples=300, deadline=None)
@given(boxes, st.integers(0, 5), st.lists(st.floats(-0.98, 0.98), min_size=2, max_size=2), directions,
       st.floats(1e-3, 1.0))
def test_a_ray_aimed_at_a_point_of_a_box_face_meets_the_box_there(box, face, where, d, distance):
    """Closed form: a point on a face (box frame), a ray arriving from beyond that face's plane: nothing before it."""
    axis, sign = face // 2, (-1.0, 1.0)[face % 2]
    h = np.array(box.half_extents)
    local = np.zeros(3)
    local[axis] = sign * h[axis]
    local[[i for i in range(3) if i != axis]] = np.array(where) * np.delete(h, axis)
    normal = np.zeros(3)
    normal[axis] = sign
    d_local = unit(d)
    assume(d_local @ normal < -0.05)  # heading in through that face, not grazing it
    T = box.pose
    p, direction = T[:3, :3] @ local + T[:3, 3], T[:3, :3] @ d_local
    origin = p - distance * direction  # on the outer side of the face's plane: outside the box all the way
    index, t = cast_rays(Scene(FAR_TABLE, (box,)), origin, direction)
    assert index == 1
    assert t == pytest.approx(distance, abs=1e-12)
    assert abs(signed_distance(box, origin + t * direction)) < 1e-12


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3), st.floats(0.002, 0.05), directions, directions,
       st.floats(1e-3, 1.0), st.floats(0.1, 3.0))
def test_a_ray_aimed_at_a_point_of_a_sphere_meets_it_there(centre, radius, n, d, distance, length):
    """Closed form: p = c + r n; a ray arriving with d . n < 0 is outside the sphere until p (|p - s d - c| > r)."""
    sphere = Sphere("ball", tuple(centre), radius, (1.0, 1.0, 0.0, 1.0))
    n, d = unit(n), length * unit(d)  # directions need not be unit vectors: t scales with 1 / |d|
    assume(unit(d) @ n < -0.05)
    p = np.array(centre) + radius * n
    index, t = cast_rays(Scene(FAR_TABLE, (sphere,)), p - distance * d, d)
    assert index == 1
    assert t == pytest.approx(distance, rel=1e-9, abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.3, 0.0), st.floats(-0.1, 0.1), st.floats(0.01, 0.5), st.floats(-0.4, 0.4), st.floats(-0.4, 0.4))
def test_a_ray_from_above_meets_the_table_top_where_the_plane_says(x, y, height, dx, dy):
    """The table top is the plane z = 0: ``t = -o_z / d_z`` (the rays land well inside the table's extent)."""
    origin, d = np.array([x, y, height]), np.array([dx, dy, -1.0])
    index, t = cast_rays(Scene(TABLE, ()), origin, d)
    assert index == 0 and t == pytest.approx(height, rel=1e-12)


def test_rays_heading_away_miss_a_shape_and_rays_starting_inside_or_entering_from_its_surface_meet_it_at_0():
    rng = np.random.default_rng(0)
    scene = default_scene(0)
    for shape in scene.shapes:
        centre = np.array(shape.center)
        reach = shape.radius if isinstance(shape, Sphere) else np.linalg.norm(shape.half_extents)
        # Outside the bounding sphere, heading away from the centre: the ray never comes nearer.
        out = rng.normal(size=(200, 3))
        origins = centre + (reach + rng.uniform(1e-4, 0.1, (200, 1))) * out / np.linalg.norm(out, axis=1, keepdims=True)
        away = rng.normal(size=(200, 3))
        away *= np.sign(np.sum(away * (origins - centre), axis=1, keepdims=True))
        index, t = cast_rays(Scene(shape, ()), origins, away)
        assert (index == -1).all() and np.isinf(t).all(), shape.name
        # Inside (the signed distance says so), any direction: the ray is in the solid at once, t = 0.
        half = shape.radius / 2 if isinstance(shape, Sphere) else np.array(shape.half_extents) / 2
        inside = centre + rng.uniform(-1, 1, (200, 3)) * half @ (np.eye(3) if isinstance(shape, Sphere)
                                                                else shape.pose[:3, :3].T)
        assert (signed_distance(shape, inside) < 0).all()
        index, t = cast_rays(Scene(shape, ()), inside, rng.normal(size=(200, 3)))
        assert (index == 0).all() and (t == 0).all(), shape.name
        # On the top of the shape, heading down into it: met at t = 0; heading up, out of it: missed.
        top = centre + [0.0, 0.0, shape.radius if isinstance(shape, Sphere) else shape.half_extents[2]]
        index, t = cast_rays(Scene(shape, ()), top, [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
        assert index.tolist() == [0, -1] and t[0] == 0.0, shape.name


def test_camera_rays_meet_the_first_surface_on_their_way():
    """Every camera ray of the home pose: its point lies on the shape it names (signed distance 0), and no shape
    contains any point before it on the ray (sampled); a ray that misses stays outside every shape."""
    from rcm_edu import PinholeCamera, RCMParams, camera_pose

    scene = default_scene(0)
    cam = PinholeCamera.from_spec(CameraSpec(160, 90))
    T = camera_pose(RCMParams().home)
    v, u = np.mgrid[0:90, 0:160].reshape(2, -1)
    directions = cam.pixel_to_camera(u, v, 1.0) @ T[:3, :3].T
    origin = T[:3, 3]
    index, t = cast_rays(scene, origin, directions)
    hit = index >= 0
    assert hit.mean() > 0.9 and set(index[hit]) == set(range(len(scene.shapes)))  # every shape is seen
    points = origin + t[hit, None] * directions[hit]
    on_surface = np.array([signed_distance(scene.shapes[k], p) for k, p in zip(index[hit], points, strict=True)])
    assert np.abs(on_surface).max() < 1e-12
    span = np.where(hit, t, 3.0)  # misses: checked out to 3 depths (m), beyond the far plane
    samples = origin + (np.linspace(0.0, 1.0, 200, endpoint=False)[:, None] * span)[..., None] * directions
    clearance = np.min([signed_distance(shape, samples) for shape in scene.shapes], axis=0)
    assert (clearance > 0).all()


def test_cast_rays_agrees_with_pybullets_ray_test_within_its_known_error():
    """rayTest (Bullet's iterative convex cast) is off by up to a millimetre or so on small shapes
    (``notebooks/03x_renderer.ipynb``); on the table it is exact."""
    from rcm_edu import RCMSim

    rng = np.random.default_rng(1)
    with RCMSim(camera=CameraSpec(160, 90), seed=0) as sim:
        scene = sim.scene
        ids = np.array([sim.table_id, *sim.target_ids])
        aims = np.array([t.center for t in scene.targets])[rng.integers(0, len(scene.targets), 2000)]
        aims += rng.normal(0.0, 0.02, aims.shape)
        starts = aims + unit([0.3, 0.1, 1.0]) * 0.3 + rng.normal(0.0, 0.1, aims.shape) * [1, 1, 0]
        ends = starts + 1.5 * (aims - starts)
        index, t = cast_rays(scene, starts, ends - starts)
        hits = pybullet.rayTestBatch(starts.tolist(), ends.tolist(), collisionFilterMask=1, physicsClientId=sim.client)
    body = np.array([h[0] for h in hits])
    point = np.array([h[3] for h in hits])
    exact = np.where(index >= 0, ids[np.maximum(index, 0)], -1)
    seen = (t <= 1.0) & (index >= 0)
    exact = np.where(seen, exact, -1)
    agree = body == exact
    assert agree.mean() > 0.97  # disagreements: rays grazing an edge or a silhouette
    both = agree & seen
    gap = np.linalg.norm(point[both] - (starts + t[:, None] * (ends - starts))[both], axis=-1)
    on_table = index[both] == 0
    assert both.sum() > 1000 and on_table.any() and (~on_table).sum() > 500
    assert gap[on_table].max() < 1e-6
    assert np.median(gap[~on_table]) < 1e-4 and np.percentile(gap[~on_table], 90) < 2e-3
