"""The checkers added for notebooks 01-03 in course v2: a right answer passes, a valid alternative passes, and the
plausible wrong answers fail with a message that names the mistake."""

import numpy as np
import pytest

from rcm_edu import RCMParams, exercises, ik, tip_position


def wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


def both_branches(p, l1, limits):
    """By hand: cos theta2 = +rho/d or -rho/d; theta1 from (x, y) = -d cos theta2 (cos theta1, sin theta1)."""
    x, y, z = p
    rho, d = np.hypot(x, y), np.linalg.norm(np.asarray(p) - [0, 0, l1])
    rows = []
    for sign in (1, -1):
        q = np.array([np.arctan2(-sign * y, -sign * x), np.arctan2(z - l1, sign * rho), d])
        if np.all(q >= limits[:, 0]) and np.all(q <= limits[:, 1]):
            rows.append(q)
    return np.array(rows).reshape(-1, 3)


def by_symmetry(p, l1, limits):
    """A valid alternative: the usual branch, then its mirror (theta1 + 180 deg, -180 deg - theta2), as a list of
    tuples in the opposite order, with theta1 wrapped by hand."""
    x, y, z = p
    d = float(np.linalg.norm(np.asarray(p) - [0, 0, l1]))
    if not limits[2, 0] <= d <= limits[2, 1]:
        return []
    t1, t2 = np.arctan2(-y, -x), np.arctan2(z - l1, np.hypot(x, y))
    mirror = (float(wrap(t1 + np.pi)), float(-np.pi - t2), d)
    rows = [mirror, (float(t1), float(t2), d)]
    return [r for r in rows if limits[1, 0] <= r[1] <= limits[1, 1]]


def test_branches_right_answer_and_a_valid_alternative_pass():
    assert exercises.check_ik_branches(both_branches).ok
    assert exercises.check_ik_branches(by_symmetry).ok
    assert exercises.check_ik_branches(exercises.ANSWERS["check_ik_branches"]).ok


def test_the_answer_reaches_every_target_within_the_limits_and_finds_both_branches_on_the_wide_limits():
    # The checker's own count, against an independent oracle: sample joint space on the wide limits densely and see
    # that each target's solutions are the ones the answer returns (tip reached, limits respected).
    limits = RCMParams().limits
    limits[1] = exercises.nb02_ik.WIDE_THETA2_LIMITS
    rng = np.random.default_rng(5)
    q = rng.uniform(limits[:, 0], limits[:, 1], size=(200, 3))
    q[:, 1] = np.where(np.abs(q[:, 1] + np.pi / 2) < 0.02, -1.0, q[:, 1])  # off the vertical
    for qi, p in zip(q, tip_position(q), strict=True):
        rows = exercises.ANSWERS["check_ik_branches"](p, 0.3, limits)
        assert np.allclose(tip_position(rows), p, atol=1e-12)
        assert np.all(rows >= limits[:, 0] - 1e-12) and np.all(rows <= limits[:, 1] + 1e-12)
        assert any(np.allclose([wrap(r[0] - qi[0]), r[1] - qi[1], r[2] - qi[2]], 0, atol=1e-9) for r in rows)
        mirror_inside = limits[1, 0] <= -np.pi - qi[1] <= limits[1, 1]
        assert len(rows) == 1 + mirror_inside


def package_branch_only(p, l1, limits):
    return [ik(p, RCMParams(l1=l1))]


def no_wrap(p, l1, limits):
    q = ik(p, RCMParams(l1=l1))
    return [q, [q[0] + np.pi, -np.pi - q[1], q[2]]]


def ignores_limits(p, l1, limits):
    q = ik(p, RCMParams(l1=l1))
    return [q, [wrap(q[0] + np.pi), -np.pi - q[1], q[2]]]


def twice(p, l1, limits):
    q = both_branches(p, l1, limits)
    return np.vstack([q, q[:1]])


def reflected_theta2(p, l1, limits):
    """theta2 -> 180 deg - theta2 (a turn away from the allowed -180 deg - theta2)."""
    q = ik(p, RCMParams(l1=l1))
    return [q, [wrap(q[0] + np.pi), np.pi - q[1], q[2]]]


@pytest.mark.parametrize(("wrong", "named"), [
    (package_branch_only, "found 1 of the 2 solutions: missing"),
    (no_wrap, "wrap theta1 + 180 deg back into [-180, 180] deg"),
    (ignores_limits, "return only the branches the limits allow"),
    (twice, "comes twice"),
    (reflected_theta2, "a turn away: wrap it"),
])
def test_branches_wrong_answers_fail_naming_the_mistake(wrong, named):
    result = exercises.check_ik_branches(wrong)
    assert not result.ok
    assert any(named in f for f in result.failures), result.message


def test_branches_a_target_out_of_reach_wants_no_row():
    def no_reach_check(p, l1, limits):
        x, y, z = p
        t1, t2 = np.arctan2(-y, -x), np.arctan2(z - l1, np.hypot(x, y))
        return [[t1, t2, np.linalg.norm(np.asarray(p) - [0, 0, l1])]] if limits[1, 0] <= t2 <= limits[1, 1] else []

    result = exercises.check_ik_branches(no_reach_check)
    assert any("out of the needle's reach" in f for f in result.failures), result.message


# -- exercise 3.1: graded by what the point achieves (its depth, its pixel), the mistake named


def right_pixel_to_camera(u, v, z, K):
    return z * np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])


def inverse_k_pixel_to_camera(u, v, z, K):
    """A valid alternative: the inverse of K applied to the homogeneous pixel."""
    return z * (np.linalg.inv(K) @ np.array([u, v, 1.0]))


def test_pixel_to_camera_right_and_by_the_inverse_of_k_pass():
    assert exercises.check_pixel_to_camera(right_pixel_to_camera).ok
    assert exercises.check_pixel_to_camera(inverse_k_pixel_to_camera).ok


def along_the_ray(u, v, z, K):
    ray = right_pixel_to_camera(u, v, 1.0, K)
    return z * ray / np.linalg.norm(ray)


def y_up(u, v, z, K):
    return right_pixel_to_camera(u, v, z, K) * [1, -1, 1]


def u_v_swapped(u, v, z, K):
    return z * np.array([(v - K[0, 2]) / K[0, 0], (u - K[1, 2]) / K[1, 1], 1.0])


def seed_typed_in(u, v, z, K):
    return z * np.array([(u - 640) / 277, (v - 360) / 277, 1.0])


@pytest.mark.parametrize(("wrong", "named"), [
    (along_the_ray, "the depth was taken as the distance along the pixel's ray"),
    (y_up, "y is flipped"),
    (u_v_swapped, "u and v are swapped"),
    (seed_typed_in, "the depth is right, but the point images at"),
])
def test_pixel_to_camera_wrong_answers_fail_naming_what_the_point_misses(wrong, named):
    result = exercises.check_pixel_to_camera(wrong)
    assert not result.ok
    assert named in result.failures[0], result.message


def test_pixel_to_camera_report_gives_the_pixel_the_wrong_point_images_at():
    # An independent oracle for the reported pixel: project the wrong point with the camera's own projection.
    from rcm_edu import PinholeCamera

    cam = PinholeCamera.from_spec()
    text = exercises.nb03_camera._what_the_point_misses(seed_typed_in(847.0, 131.0, 0.3, cam.K), 847.0, 131.0, 0.3,
                                                         cam)
    u_seen, v_seen = cam.camera_to_pixel(seed_typed_in(847.0, 131.0, 0.3, cam.K))
    assert f"({u_seen:.2f}, {v_seen:.2f}) px" in text


# -- exercise 1.2: a failure says which part of W_C T is wrong


def geometric_fk(q, l1):
    """A valid alternative: the frame built from the needle's direction, no matrix chain. z along the needle (the
    spherical coordinates of notebook 01), x horizontal, y = z x x; the tip d along z from the remote centre."""
    t1, t2, d = q
    z = np.array([-np.cos(t1) * np.cos(t2), -np.sin(t1) * np.cos(t2), np.sin(t2)])
    x = np.array([-np.sin(t1), np.cos(t1), 0.0])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = [0.0, 0.0, l1] + d * z
    return T


def seed_printed_fk(q, l1):
    t1, t2, d = q
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    W_A = np.array([[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    A_B = np.array([[c2, -s2, 0, 0], [0, 0, 2, 0], [-s1, -c2, 0, l1], [0, 0, 0, 1]])  # as transcribed
    B_C = np.array([[0, 0, -1, -d], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    return W_A @ A_B @ B_C


def frame_c_turned(q, l1):
    """The tip right, frame C turned half a turn about its z axis (x and y negated)."""
    T = geometric_fk(q, l1)
    T[:3, :2] *= -1
    return T


def test_fk_a_geometric_construction_passes():
    assert exercises.check_fk(geometric_fk).ok


@pytest.mark.parametrize(("wrong", "named"), [
    (seed_printed_fk, "its rotation block is no rotation"),
    (frame_c_turned, "the tip is right, the orientation is not"),
    (lambda q, l1: geometric_fk(q, 0.0), "the orientation is right, the tip is 300.0 mm off"),  # l1 forgotten
])
def test_fk_wrong_answers_fail_naming_the_wrong_part(wrong, named):
    result = exercises.check_fk(wrong)
    assert not result.ok and all(named in f for f in result.failures), result.message
