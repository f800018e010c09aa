"""Numeric kinematics: round trips, invariants and bad input (hypothesis property tests)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcm_edu import (
    InputError,
    JointLimitError,
    RCMParams,
    UnreachableError,
    axis_distance_to_remote_centre,
    camera_pose,
    fk,
    ik,
    jacobian,
    tip_position,
)

P = RCMParams()
LIM = P.limits


def joint(i, margin=0.0):
    return st.floats(LIM[i, 0] + margin, LIM[i, 1] - margin, allow_nan=False)


poses = st.tuples(joint(0), joint(1), joint(2)).map(np.array)


@st.composite
def reachable_points(draw):
    """A point of the workspace drawn in spherical coordinates about the remote centre."""
    t1, t2, dist = draw(joint(0)), draw(joint(1)), draw(joint(2))
    rel = dist * np.array([np.cos(t2) * np.cos(t1), np.cos(t2) * np.sin(t1), np.sin(t2)])
    return P.remote_centre + rel


@settings(max_examples=400, deadline=None)
@given(reachable_points())
def test_tip_of_ik_reaches_every_reachable_point(p):
    assert np.linalg.norm(tip_position(ik(p)) - p) < 1e-9


@settings(max_examples=400, deadline=None)
@given(st.tuples(joint(0), st.floats(LIM[1, 0] + 1e-3, LIM[1, 1]), joint(2)).map(np.array))
def test_ik_of_fk_recovers_q_away_from_the_singular_set(q):
    got = ik(tip_position(q), q_ref=q)
    assert np.abs(got - q).max() < 1e-9


@settings(max_examples=200, deadline=None)
@given(poses)
def test_needle_axis_passes_through_the_remote_centre(q):
    assert axis_distance_to_remote_centre(fk(q)) < 1e-12
    assert np.isclose(np.linalg.norm(tip_position(q) - P.remote_centre), q[2], atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(poses)
def test_fk_is_a_rigid_transform_whose_origin_is_the_tip(q):
    T = fk(q)
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])
    np.testing.assert_allclose(T[:3, 3], tip_position(q), atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(poses)
def test_jacobian_matches_central_differences(q):
    h = 1e-6
    cols = [(tip_position(q + h * e) - tip_position(q - h * e)) / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(jacobian(q), np.stack(cols, axis=-1), atol=1e-8)
    assert np.isclose(np.linalg.det(jacobian(q)), q[2] ** 2 * np.cos(q[1]), atol=1e-12)


def test_camera_pose_is_fk_times_the_seed_camera_offset():
    q = np.array([0.4, -0.9, 0.25])
    C_cam = np.eye(4)
    C_cam[:3, 3] = [0.0, -P.b, -P.a]
    np.testing.assert_allclose(camera_pose(q), fk(q) @ C_cam, atol=1e-15)


def test_functions_broadcast_over_leading_axes():
    rng = np.random.default_rng(3)
    q = rng.uniform(LIM[:, 0], LIM[:, 1], size=(4, 5, 3))
    assert fk(q).shape == (4, 5, 4, 4)
    assert jacobian(q).shape == (4, 5, 3, 3)
    assert camera_pose(q).shape == (4, 5, 4, 4)
    tips = tip_position(q)
    assert tips.shape == (4, 5, 3)
    np.testing.assert_allclose(tips[2, 3], tip_position(q[2, 3]))
    np.testing.assert_allclose(ik(tips, q_ref=q), q, atol=1e-9)


def test_seed_atan_formula_misses_where_atan2_does_not():
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(-3, 3, 2000), rng.uniform(*P.theta2_limits, 2000),
                         rng.uniform(*P.d_limits, 2000)])
    p = tip_position(q)
    seed = q.copy()
    seed[:, 0] = np.arctan(p[:, 1] / p[:, 0])
    miss_seed = np.linalg.norm(tip_position(seed) - p, axis=1)
    miss_ours = np.linalg.norm(tip_position(ik(p)) - p, axis=1)
    assert miss_ours.max() < 1e-12
    # atan(y/x) is off by pi exactly when the tip's x is positive (the tip lands mirrored
    # through the vertical axis, 2 * rho away): about half of the poses.
    np.testing.assert_array_equal(miss_seed > 1e-9, p[:, 0] > 0)
    rho = np.hypot(p[:, 0], p[:, 1])
    np.testing.assert_allclose(miss_seed[p[:, 0] > 0], 2 * rho[p[:, 0] > 0], rtol=1e-9)
    assert 0.4 < (miss_seed > 1e-3).mean() < 0.6


def test_singular_pose_keeps_the_reference_theta1():
    below = P.remote_centre - [0.0, 0.0, 0.2]
    np.testing.assert_allclose(ik(below), [0.0, -np.pi / 2, 0.2])
    np.testing.assert_allclose(ik(below, q_ref=[1.3, -1.0, 0.1]), [1.3, -np.pi / 2, 0.2])
    np.testing.assert_allclose(tip_position(ik(below, q_ref=[1.3, -1.0, 0.1])), below, atol=1e-15)


def test_q_ref_picks_the_turn_of_theta1_nearest_it():
    q = np.array([np.pi - 1e-3, -1.0, 0.2])
    p = tip_position(q)
    assert np.isclose(ik(p, q_ref=q)[0], q[0])
    wrapped = ik(tip_position([-np.pi + 1e-3, -1.0, 0.2]), q_ref=q)[0]
    assert np.isclose(wrapped, -np.pi + 1e-3)  # the other turn, pi + 1e-3, is past the limit


@pytest.mark.parametrize(
    ("target", "words"),
    [
        ([0.0, 0.0, 0.8], ["0.500 m from the remote centre", "0.050 m too far"]),
        ([0.0, 0.0, 0.28], ["0.020 m from the remote centre", "0.030 m too near"]),
        ([-0.3, 0.0, 0.35], ["theta2 = 9.46 deg", "19.46 deg too high"]),
    ],
)
def test_unreachable_targets_say_why_and_by_how_much(target, words):
    with pytest.raises(UnreachableError) as err:
        ik(target)
    for w in words:
        assert w in str(err.value)
    assert isinstance(err.value, ValueError)


def test_batch_error_names_the_first_bad_index_and_the_count():
    p = tip_position(np.array([P.home] * 5))
    p[2] = [0.0, 0.0, 0.9]
    p[4] = [0.0, 0.0, 0.9]
    with pytest.raises(UnreachableError, match=r"at index 2 .*\(2 of 5 targets are unreachable\)"):
        ik(p)


@pytest.mark.parametrize("bad", [[0.0, np.nan, 0.1], [np.inf, 0, 0], [1.0, 2.0], [[1.0, 2.0, 3.0, 4.0]], "abc"])
def test_bad_input_is_an_input_error_never_a_nan(bad):
    for f in (fk, tip_position, jacobian, camera_pose, ik):
        with pytest.raises(InputError):
            f(bad)


def test_check_q_reports_the_joint_and_the_excess():
    with pytest.raises(JointLimitError, match=r"theta2 = 0\.1000 rad is outside .* by 0\.2745 rad"):
        P.check_q([0.0, 0.1, 0.2])
    np.testing.assert_allclose(P.check_q(P.home), P.home)


def test_home_pose_is_inside_the_limits_and_not_singular():
    q = np.array(P.home)
    assert np.all((LIM[:, 0] < q) & (q < LIM[:, 1]))
    assert abs(np.linalg.det(jacobian(q))) > 1e-3
    assert tip_position(q)[2] > 0  # above the table top (z = 0)


@pytest.mark.parametrize("theta1", [0.3, 3.5, 5.0, 2 * np.pi - 1e-3])
def test_ik_without_q_ref_picks_the_turn_of_theta1_inside_shifted_limits(theta1):
    params = RCMParams(theta1_limits=(0.0, 2 * np.pi))
    q = np.array([theta1, -0.8, 0.25])
    got = ik(tip_position(q, params), params)
    # Oracle: the pose fk was given, which lies inside the shifted limits.
    np.testing.assert_allclose(got, q, atol=1e-12)
    np.testing.assert_allclose(ik(tip_position(q, params), params, q_ref=q), q, atol=1e-12)


def test_ik_with_limits_beyond_one_turn_picks_the_turn_nearest_q_ref():
    params = RCMParams(theta1_limits=(-3 * np.pi, 3 * np.pi))
    p = tip_position([1.0, -0.8, 0.25], params)
    for k in (-1, 0, 1):
        assert np.isclose(ik(p, params, q_ref=[1.0 + 2 * np.pi * k + 0.2, -0.8, 0.25])[0], 1.0 + 2 * np.pi * k)
    assert np.isclose(ik(p, params)[0], 1.0)  # atan2's value is inside the limits: kept


def test_ik_straight_below_the_remote_centre_keeps_theta1_inside_the_limits():
    params = RCMParams(theta1_limits=(0.5, 1.0), home=(0.7, -1.0, 0.2))
    q = ik(params.remote_centre - [0.0, 0.0, 0.2], params)
    assert 0.5 <= q[0] <= 1.0
    np.testing.assert_allclose(tip_position(q, params), params.remote_centre - [0.0, 0.0, 0.2], atol=1e-15)


def test_q_ref_with_more_leading_axes_than_p_is_an_input_error():
    p = tip_position(np.array([P.home] * 2))
    with pytest.raises(InputError, match=r"q_ref.*\(4, 2, 3\).*p.*\(2, 3\)"):
        ik(p, q_ref=np.zeros((4, 2, 3)))
    with pytest.raises(InputError, match=r"q_ref.*\(3, 3\)"):
        ik(p, q_ref=np.zeros((3, 3)))
    # One q_ref for many targets still broadcasts.
    np.testing.assert_allclose(ik(p, q_ref=P.home), [P.home] * 2, atol=1e-12)


@pytest.mark.parametrize(
    ("T", "match"),
    [
        (np.eye(3), r"T_world_C must have shape \(\.\.\., 4, 4\), got shape \(3, 3\)"),
        (np.full((4, 4), np.nan), r"T_world_C must be finite; T_world_C\[0, 0\] is nan"),
        (np.zeros(4), r"T_world_C must have shape \(\.\.\., 4, 4\), got shape \(4,\)"),
    ],
)
def test_axis_distance_rejects_a_bad_pose(T, match):
    with pytest.raises(InputError, match=match):
        axis_distance_to_remote_centre(T)


# -- one pose or point: the generated *_one functions on floats must give what the array path gives --------


def _one_point_cases(rng, n):
    """Random joint poses inside the default limits and the tip points they reach, as plain lists."""
    limits = RCMParams().limits
    q = rng.uniform(limits[:, 0], limits[:, 1], size=(n, 3))
    return q, tip_position(q)


def test_one_pose_functions_equal_the_array_path():
    """fk, tip_position, jacobian and camera_pose of one pose (list, tuple, array) equal the (1, 3) batch's row,
    to the last bits math's and numpy's sin and cos may differ by."""
    rng = np.random.default_rng(3)
    q, _ = _one_point_cases(rng, 200)
    for f in (fk, tip_position, jacobian, camera_pose):
        batch = f(q)
        for i, row in enumerate(q):
            for form in (row.tolist(), tuple(row.tolist()), row):
                one = f(form)
                assert one.shape == batch[i].shape and one.dtype == np.float64
                np.testing.assert_allclose(one, batch[i], rtol=0, atol=4e-16, err_msg=f.__name__)


def test_one_point_ik_takes_the_fast_path_and_equals_the_array_path():
    """ik of one point equals the batch of one, with and without q_ref; the fast path is taken for
    points strictly inside the limits, so the comparison is not vacuous."""
    from rcm_edu import kinematics

    rng = np.random.default_rng(4)
    params = RCMParams()
    _, points = _one_point_cases(rng, 300)
    q_ref = np.asarray(params.home)
    fast = 0
    for p in points:
        fast += kinematics._ik_one(p.tolist(), params, None) is not None
        np.testing.assert_allclose(ik(p.tolist()), ik(p[None])[0], rtol=0, atol=4e-16)
        np.testing.assert_allclose(ik(p, q_ref=q_ref.tolist()), ik(p[None], q_ref=q_ref)[0], rtol=0, atol=4e-16)
    assert fast >= 290  # all but points within rounding of a limit


@pytest.mark.parametrize("p, q_ref", [
    ([0.0, 0.0, 0.1], None),  # straight below the remote centre: theta1 free, from q_ref
    ([0.0, 0.0, 0.1], [2.0, -1.2, 0.2]),
    ([-0.1, -0.0, 0.1268], None),  # theta1 = atan2(+0.0, 0.1) or -0.0: the array path returns +0.0
    ([-0.1, 0.0, 0.1268], [0.0, -1.0, 0.2]),
    ([0.1, 1e-18, 0.2], None),  # theta1 within rounding of pi: on the limit
])
def test_one_point_ik_edge_cases_equal_the_array_path(p, q_ref):
    batch = ik(np.array([p]), q_ref=None if q_ref is None else np.array([q_ref]))[0]
    one = ik(p, q_ref=q_ref)
    np.testing.assert_array_equal(one, batch)
    assert np.signbit(one).tolist() == np.signbit(batch).tolist()


@pytest.mark.parametrize("bad", [[True, 0.0, 0.1], [0.0, 0.0, float("nan")], [0.0, 0.0, 10**400], (1.0, 2.0),
                                 np.array([0.0, 0.0, 0.1], dtype=np.float32)])
def test_one_point_forms_the_fast_path_does_not_read_go_through_the_checks(bad):
    """A bool, NaN, an int too large, a wrong length: the same error as before; float32 is read, not refused."""
    if isinstance(bad, np.ndarray):
        np.testing.assert_allclose(tip_position(bad), tip_position(bad.astype(float)))
        return
    with pytest.raises(InputError):
        tip_position(bad)
    with pytest.raises(InputError):
        ik(bad)
