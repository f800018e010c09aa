"""The checkers of notebooks 04-06 that grade by what an answer achieves: each passes a right answer and a valid
alternative, and fails the seed's or a plausible wrong answer with a message that names the mistake."""

import numpy as np
import pytest

from rcm_edu import control as ctl
from rcm_edu import exercises, jog
from rcm_edu.exercises.nb06_learn import KS_LIMIT, ks_distance

# -- 4b.1: the resolved-rate jog step with joint-limit clamping


def dls_clamped(q, v, J, limits, dt):
    """Damped least squares (the package's schedule), each joint stopped on its limit."""
    q_next = np.clip(q + jog.damped_rate(J, v) * dt, limits[:, 0], limits[:, 1])
    return (q_next - q) / dt


def other_schedule(q, v, J, limits, dt):
    """A valid alternative: a lighter damping that starts at 10 mm/rad; the clamp written joint by joint."""
    sigma = np.linalg.svd(J, compute_uv=False)[-1]
    lam = 0.005 if sigma < 0.01 else 0.0
    qd = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(3), v)
    for j in range(3):
        low, high = limits[j]
        if q[j] + qd[j] * dt > high:
            qd[j] = (high - q[j]) / dt
        elif q[j] + qd[j] * dt < low:
            qd[j] = (low - q[j]) / dt
    return qd


def test_jog_rate_passes_damped_least_squares_with_any_reasonable_schedule():
    assert exercises.check_jog_rate(dls_clamped).ok
    assert exercises.check_jog_rate(other_schedule).ok
    assert exercises.check_jog_rate(exercises.ANSWERS["check_jog_rate"]).ok


def test_jog_rate_names_the_plain_inverse_at_the_vertical_needle():
    def plain(q, v, J, limits, dt):
        return np.clip(q + np.linalg.solve(J, v) * dt, limits[:, 0], limits[:, 1]) / dt - q / dt

    result = exercises.check_jog_rate(plain)
    assert not result.ok
    assert all("vertical needle" in f for f in result.failures)
    assert any("the plain inverse near the vertical needle; damp there" in f for f in result.failures)
    assert any(f.startswith("vertical needle 0:") for f in result.failures)  # on the vertical itself


def test_jog_rate_names_damping_everywhere():
    def always_damped(q, v, J, limits, dt):
        qd = J.T @ np.linalg.solve(J @ J.T + 0.02**2 * np.eye(3), v)
        return np.clip(q + qd * dt, limits[:, 0], limits[:, 1]) / dt - q / dt

    result = exercises.check_jog_rate(always_damped)
    assert any(f.startswith("free step") and "damp only near the vertical needle" in f for f in result.failures)


def test_jog_rate_names_a_missing_clamp_a_step_that_stops_short_and_a_step_stopped_whole():
    no_clamp = exercises.check_jog_rate(lambda q, v, J, limits, dt: jog.damped_rate(J, v))
    assert any("past theta1's limit" in f for f in no_clamp.failures)
    assert any("past d's limit" in f for f in no_clamp.failures)

    def drop_the_joint(q, v, J, limits, dt):  # a joint that would pass its limit does not move at all
        qd = jog.damped_rate(J, v)
        q_next = q + qd * dt
        return np.where((q_next < limits[:, 0]) | (q_next > limits[:, 1]), 0.0, qd)

    short = exercises.check_jog_rate(drop_the_joint)
    assert short.failures and all("short of its limit" in f for f in short.failures)

    def scale_the_step(q, v, J, limits, dt):  # the whole step scaled until the first joint meets its limit
        qd = jog.damped_rate(J, v)
        q_next = q + qd * dt
        past = (q_next < limits[:, 0]) | (q_next > limits[:, 1])
        bounds = np.where(q_next < limits[:, 0], limits[:, 0], limits[:, 1])
        shares = [(bounds[j] - q[j]) / (qd[j] * dt) for j in range(3) if past[j]]
        return qd * min([1.0, *shares])

    whole = exercises.check_jog_rate(scale_the_step)
    assert whole.failures and all("clamp only the joint at its limit" in f for f in whole.failures)


# -- 5.2: a controller judged by the specification, under physics, with and without the payload


def stiff_computed_torque():
    return ctl.ComputedTorque(*ctl.pid_gains(1.0, 150.0, 1.0, 75.0))


class WrittenOut:
    """A valid alternative: the computed-torque law with integral action written out, wn = 100 rad/s, wi = wn."""

    name = "computed torque, by hand"

    def __init__(self):
        wn, wi = 100.0, 100.0
        self.kp, self.kd, self.ki = wn**2 + 2 * wn * wi, 2 * wn + wi, wn**2 * wi
        self.integral = np.zeros(3)

    def reset(self):
        self.integral[:] = 0.0

    def command(self, step):
        e, ed = step.q_ref - step.q, step.qd_ref - step.qd
        qdd = step.qdd_ref + self.kd * ed + self.kp * e + self.ki * self.integral
        self.integral += e * step.dt
        return ctl.JointEfforts(step.model.inverse_dynamics(step.q, step.qd, qdd))


def test_payload_controller_passes_stiff_computed_torque_with_integral_action():
    assert exercises.check_payload_controller(stiff_computed_torque).ok
    assert exercises.check_payload_controller(WrittenOut).ok
    assert exercises.check_payload_controller(exercises.ANSWERS["check_payload_controller"]).ok


def test_payload_controller_fails_the_packages_default_gains_on_the_payload_only():
    # The default of move_tip_to (wn = 30.8 rad/s, the integral pole at wn / 2) meets SPEC without the payload.
    default = exercises.check_payload_controller(lambda: ctl.ComputedTorque(
        *ctl.spec_gains(ctl.SPEC, np.ones(3), ctl.MOVE_TIME_BUDGET, integral_ratio=0.5)))
    assert default.failures and all("with 20 g at the tip" in f for f in default.failures)
    assert all("a stiffer loop (higher wn)" in f for f in default.failures)


def test_payload_controller_names_the_missing_integral_and_the_servo():
    no_integral = exercises.check_payload_controller(lambda: ctl.ComputedTorque(*ctl.pd_gains(1.0, 150.0, 1.0)))
    assert no_integral.failures and all("only integral action" in f and "with 20 g" in f
                                        for f in no_integral.failures)
    servo = exercises.check_payload_controller(ctl.BuiltinPosition)  # meets SPEC, but is not a controller you build
    assert len(servo.failures) == servo.n_cases == 8
    assert all("returned PositionTarget" in f for f in servo.failures)


def test_payload_controller_names_pd_without_feed_forward():
    class PDOnly(WrittenOut):  # the same gains with no reference acceleration fed forward: it lags and overshoots
        def command(self, step):
            e, ed = step.q_ref - step.q, step.qd_ref - step.qd
            qdd = 0.2 * (self.kd * ed + self.kp * e)
            return ctl.JointEfforts(step.model.inverse_dynamics(step.q, step.qd, qdd))

    result = exercises.check_payload_controller(PDOnly)
    assert not result.ok
    assert any("move 0:" in f for f in result.failures)  # fails without the payload already


def test_payload_controller_reports_an_open_exercise_and_a_broken_class():
    def not_yet():
        raise NotImplementedError

    result = exercises.check_payload_controller(not_yet)
    assert result.message.startswith("FAIL check_payload_controller") and "not implemented yet" in result.message
    broken = exercises.check_payload_controller(ctl.ComputedTorque)  # the class needs its gains
    assert "making your controller: raised TypeError" in broken.failures[0]


# -- 6.1: the workspace sampler


def inverse_cdf(n, limits, rng):
    (a1, b1), (a2, b2), (a3, b3) = limits
    return np.column_stack([rng.uniform(a1, b1, n), np.arcsin(rng.uniform(np.sin(a2), np.sin(b2), n)),
                            np.cbrt(rng.uniform(a3**3, b3**3, n))])


def rejection(n, limits, rng):
    """A valid alternative: points uniform in a box about the remote centre, kept when reachable."""
    reach, kept = limits[2, 1], []
    while sum(len(k) for k in kept) < n:
        rel = rng.uniform([-reach, -reach, -reach], [reach, reach, 0.0], size=(4 * n, 3))
        d = np.linalg.norm(rel, axis=1)
        theta2 = np.arcsin(rel[:, 2] / np.maximum(d, 1e-12))
        ok = (d >= limits[2, 0]) & (d <= limits[2, 1]) & (theta2 >= limits[1, 0]) & (theta2 <= limits[1, 1])
        kept.append(np.column_stack([np.arctan2(-rel[:, 1], -rel[:, 0]), theta2, d])[ok])
    return np.concatenate(kept)[:n]


def test_workspace_sampler_passes_the_inverse_cdf_and_rejection_sampling():
    assert exercises.check_workspace_sampler(inverse_cdf).ok
    assert exercises.check_workspace_sampler(rejection).ok
    assert exercises.check_workspace_sampler(exercises.ANSWERS["check_workspace_sampler"]).ok


@pytest.mark.parametrize(("coordinate", "mistake", "named"), [
    (2, lambda rng, a, b, n: rng.uniform(a, b, n), "d uniform between its limits"),
    (2, lambda rng, a, b, n: np.sqrt(rng.uniform(a**2, b**2, n)), "d^2 uniform"),
    (1, lambda rng, a, b, n: rng.uniform(a, b, n), "theta2 uniform between its limits"),
])
def test_workspace_sampler_names_each_wrong_density(coordinate, mistake, named):
    def wrong(n, limits, rng):
        q = inverse_cdf(n, limits, rng)
        q[:, coordinate] = mistake(rng, *limits[coordinate], n)
        return q

    result = exercises.check_workspace_sampler(wrong)
    assert len(result.failures) == 1 and named in result.failures[0]


def test_workspace_sampler_names_the_joint_uniform_set_one_draw_reused_and_poses_out_of_reach():
    joints = exercises.check_workspace_sampler(lambda n, limits, rng: rng.uniform(limits[:, 0], limits[:, 1], (n, 3)))
    assert [f.split(":")[0] for f in joints.failures] == ["theta2", "d"]

    def one_draw(n, limits, rng):
        u = rng.uniform(size=n)
        (a1, b1), (a2, b2), (a3, b3) = limits
        return np.column_stack([a1 + (b1 - a1) * u, np.arcsin(np.sin(a2) + (np.sin(b2) - np.sin(a2)) * u),
                                np.cbrt(a3**3 + (b3**3 - a3**3) * u)])

    reused = exercises.check_workspace_sampler(one_draw)
    assert len(reused.failures) == 1 and "not independent" in reused.failures[0]
    beyond = exercises.check_workspace_sampler(lambda n, limits, rng: inverse_cdf(n, limits, rng) * [1, 1, 1.2])
    assert "d leaves its limits" in beyond.failures[0]


def test_ks_distance_against_scipy():
    stats = pytest.importorskip("scipy.stats")
    u = np.random.default_rng(5).uniform(size=500) ** 1.1
    assert abs(ks_distance(u) - stats.kstest(u, "uniform").statistic) < 1e-12
    assert KS_LIMIT == pytest.approx(stats.kstwo.isf(1e-4, 20_000), rel=0.01)
