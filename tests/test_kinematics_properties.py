"""Numeric kinematics, property tests: round trips and invariants on poses and targets hypothesis draws.

They need hypothesis (the ``[test]`` extra); the example-based tests of ``test_kinematics.py`` need only
numpy and pytest, and run in ``make test-core``.
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rcm_edu import RCMParams, axis_distance_to_remote_centre, fk, ik, jacobian, tip_position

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
