"""Control: metrics against closed-form responses, trajectories' boundary conditions and limits.

Oracles: the second-order step in closed form (overshoot exactly, crossing times by bisection
and dense evaluation of the closed form, never by the metric code), finite differences of the
trajectories, fk of the trajectories' joints, the roots of the characteristic polynomial.
"""

import dataclasses
import functools
import math

import numpy as np
import pybullet
import pytest

from benchmarks.bench_control import CommandOnly
from rcm_edu import (
    InputError,
    JointLimitError,
    RCMParams,
    RCMSim,
    UnreachableError,
    axis_distance_to_remote_centre,
    fk,
    ik,
    tip_position,
)
from rcm_edu import control as c
from rcm_edu.robot import MASSES
from rcm_edu.scene import Scene, default_scene

P = RCMParams()


# ---------------------------------------------------------------- closed-form second order


def second_order_step(t, wn, zeta):
    """Unit step of wn^2 / (s^2 + 2 zeta wn s + wn^2) from rest, 0 < zeta <= 1 (closed form)."""
    t = np.asarray(t, dtype=float)
    if zeta == 1.0:
        return 1 - (1 + wn * t) * np.exp(-wn * t)
    wd = wn * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))


def bisect(f, lo, hi, tol=1e-13):
    """Root of f on [lo, hi] with f(lo) and f(hi) of opposite signs."""
    flo = f(lo)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if (f(mid) > 0) == (flo > 0):
            lo, flo = mid, f(mid)
        else:
            hi = mid
    return 0.5 * (lo + hi)


def first_crossing(wn, zeta, level):
    """First time the closed form reaches ``level`` (< 1): y increases on (0, first peak)."""
    t_end = math.pi / (wn * math.sqrt(1 - zeta**2)) if zeta < 1 else 50 / wn
    return bisect(lambda t: second_order_step(t, wn, zeta) - level, 0.0, t_end)


def settling_by_dense_evaluation(wn, zeta, band, t_end):
    """Last time |y - 1| = band, from the closed form on a 1 us grid, refined by bisection."""
    t = np.arange(0.0, t_end, 1e-6)
    outside = np.nonzero(np.abs(second_order_step(t, wn, zeta) - 1) > band)[0]
    i = int(outside[-1])
    return bisect(lambda s: abs(second_order_step(s, wn, zeta) - 1) - band, t[i], t[i + 1])


CASES = [(5.0, 0.2), (10.0, 0.5), (20.0, 0.7797), (8.0, 1.0)]


@pytest.mark.parametrize("wn, zeta", CASES)
def test_step_metrics_of_a_second_order_step(wn, zeta):
    dt = 1e-4
    t_end = 12.0 / (zeta * wn)
    t = np.arange(0.0, t_end, dt)
    m = c.step_metrics(t, second_order_step(t, wn, zeta), 1.0)
    exact_overshoot = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)) if zeta < 1 else 0.0
    # sampling the peak misses it by at most |y''| (dt/2)^2 / 2 <= wn^2 dt^2 / 8
    assert m.overshoot == pytest.approx(exact_overshoot, abs=wn**2 * dt**2 / 8 + 1e-12)
    rise = first_crossing(wn, zeta, 0.9) - first_crossing(wn, zeta, 0.1)
    assert m.rise_time == pytest.approx(rise, abs=1e-6)
    # within a tenth of the sample interval (the band is left near a peak for zeta = 0.7797: flat)
    assert m.settling_time == pytest.approx(settling_by_dense_evaluation(wn, zeta, 0.02, t_end), abs=dt / 10)
    assert m.steady_state_error == pytest.approx(1 - second_order_step(t[-1], wn, zeta), abs=1e-15)


def test_metrics_do_not_depend_on_the_step_direction_or_offset():
    t = np.arange(0.0, 3.0, 1e-3)
    y = second_order_step(t, 10.0, 0.4)
    up = c.step_metrics(t, y, 1.0)
    down = c.step_metrics(t, 5.0 - 2.0 * y, 3.0)  # from 5 down to 3
    assert down.rise_time == pytest.approx(up.rise_time, abs=1e-12)
    assert down.overshoot == pytest.approx(up.overshoot, abs=1e-12)
    assert down.settling_time == pytest.approx(up.settling_time, abs=1e-9)
    assert down.step == -2.0


def test_a_steady_state_error_means_no_settling():
    t = np.arange(0.0, 10.0, 1e-3)
    m = c.step_metrics(t, 0.9 * (1 - np.exp(-t)), 1.0)
    assert m.steady_state_error == pytest.approx(0.1 + 0.9 * math.exp(-t[-1]), abs=1e-12)
    assert m.settling_time == math.inf
    assert m.overshoot == 0.0


def test_settling_with_an_absolute_tolerance():
    t = np.arange(0.0, 2.0, 1e-4)
    wn, zeta = 15.0, 0.6
    y = 0.1 * second_order_step(t, wn, zeta)  # a 0.1 m step, settle into +-0.1 mm
    m = c.step_metrics(t, y, 0.1, tol=1e-4)
    assert m.settling_time == pytest.approx(settling_by_dense_evaluation(wn, zeta, 1e-3, 2.0), abs=1e-6)


def test_tip_metrics_of_a_second_order_move_in_3d():
    t = np.arange(0.0, 2.0, 1e-4)
    wn, zeta = 12.0, 0.5
    p0, p1 = np.array([-0.1, 0.0, 0.12]), np.array([-0.04, 0.08, 0.12])  # 0.1 m apart
    tip = p0 + np.outer(second_order_step(t, wn, zeta), p1 - p0)
    m = c.tip_metrics(t, tip, p1, tol=1e-4)
    assert m.step == pytest.approx(0.1, abs=1e-15)
    assert m.overshoot == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), abs=wn**2 * 1e-8)
    assert m.settling_time == pytest.approx(settling_by_dense_evaluation(wn, zeta, 1e-3, 2.0), abs=1e-6)


def test_joint_metrics_per_joint():
    t = np.arange(0.0, 2.0, 1e-4)
    y = second_order_step(t, 10.0, 0.5)
    q0, q1 = np.array([0.0, -1.0, 0.2]), np.array([0.3, -1.0, 0.15])
    q = q0 + np.outer(y, q1 - q0)
    m = c.joint_metrics(t, q, q1)
    assert m[1] is None
    single = c.step_metrics(t, y, 1.0)
    for j in (0, 2):
        assert m[j].overshoot == pytest.approx(single.overshoot, abs=1e-12)
        assert m[j].settling_time == pytest.approx(single.settling_time, abs=1e-9)


@pytest.mark.parametrize(
    "t, y, target",
    [([0.0, 1.0, 1.0], [0, 1, 1], 1.0), ([0.0, 1.0], [0.0, float("nan")], 1.0), ([0.0, 1.0], [1.0, 1.0], 1.0),
     ([0.0, 1.0, 2.0], [0.0, 1.0], 1.0)],
)
def test_metrics_reject_bad_logs(t, y, target):
    with pytest.raises(InputError):
        c.step_metrics(t, y, target)


# ---------------------------------------------------------------- gain design


@pytest.mark.parametrize("overshoot", [0.005, 0.02, 0.1, 0.4])
def test_damping_for_overshoot_gives_that_overshoot(overshoot):
    zeta = c.damping_for_overshoot(overshoot)
    t = np.linspace(0.0, 20.0, 400_001)
    assert second_order_step(t, 2.0, zeta).max() - 1 == pytest.approx(overshoot, abs=1e-8)


@pytest.mark.parametrize("zeta", [0.5, 0.7797, 1.0])
def test_natural_frequency_for_settling_meets_the_settling_time(zeta):
    ts = 0.3
    wn = c.natural_frequency_for_settling(ts, zeta)
    actual = settling_by_dense_evaluation(wn, zeta, 0.02, 5 * ts)
    if zeta == 1.0:
        assert actual == pytest.approx(ts, abs=1e-6)  # exact for critical damping
    else:
        assert 0.5 * ts < actual <= ts  # the envelope is an upper bound


def test_pd_gains_place_the_poles():
    m, wn, zeta = np.array([0.004, 0.03, 0.12]), 25.0, 0.8
    kp, kd = c.pd_gains(m, wn, zeta)
    for j in range(3):
        poles = np.roots([m[j], kd[j], kp[j]])  # m s^2 + kd s + kp
        assert np.abs(poles) == pytest.approx(wn, rel=1e-12)
        assert -poles.real / np.abs(poles) == pytest.approx(zeta, rel=1e-12)
    with pytest.raises(InputError):
        c.pd_gains([0.0, 1.0, 1.0], wn, zeta)


class DiagonalModel:
    """A toy plant: M qdd + g = tau, M constant diagonal, g constant."""

    m = np.array([0.01, 0.02, 0.2])
    g = np.array([0.0, 0.3, -1.5])

    def inverse_dynamics(self, q, qd, qdd):
        return self.m * np.asarray(qdd) + self.g


@pytest.mark.parametrize("kind", ["pd", "ct"])
def test_controllers_close_the_loop_as_designed(kind):
    """Both laws make the toy plant a second-order system: its step equals the closed form."""
    model, wn, zeta = DiagonalModel(), 20.0, 0.6
    if kind == "pd":
        ctrl = c.PDGravity(*c.pd_gains(model.m, wn, zeta))
    else:
        ctrl = c.ComputedTorque(*c.pd_gains(np.ones(3), wn, zeta))
    q_ref = np.array([0.2, -0.1, 0.05])
    zero = np.zeros(3)

    def f(x):
        q, qd = x[:3], x[3:]
        tau = ctrl.effort(q, qd, q_ref, zero, zero, model)
        return np.concatenate([qd, (tau - model.g) / model.m])

    dt, x, out = 1e-4, np.zeros(6), []
    for _ in range(5000):  # RK4
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x[:3])
    t = dt * np.arange(1, 5001)
    expected = np.outer(second_order_step(t, wn, zeta), q_ref)
    np.testing.assert_allclose(np.array(out), expected, atol=1e-9)


# ---------------------------------------------------------------- actuators


def test_actuator_limits_follow_from_the_motor_data():
    m = c.MOTOR_C
    force = 2 * math.pi * m.screw_efficiency * m.torque_limit / m.lead
    assert m.effort_limit == pytest.approx(force, rel=1e-12)
    # torque-speed line: at the torque limit the speed drops in proportion
    assert m.velocity_limit == pytest.approx(m.no_load_speed * (1 - m.torque_limit / m.stall_torque)
                                             * m.lead / (2 * math.pi), rel=1e-12)
    a = c.MOTOR_A
    assert a.effort_limit == a.torque_limit < a.stall_torque
    assert c.effort_limits().shape == c.velocity_limits().shape == (3,)


def test_saturate_clips_and_checks():
    lim = c.effort_limits()
    tau = np.array([[2.0, -3.0, 40.0], [0.1, -0.2, 1.0]])
    out = c.saturate(tau)
    assert (np.abs(out) <= lim).all()
    np.testing.assert_array_equal(out[1], tau[1])
    np.testing.assert_array_equal(out[0], np.sign(tau[0]) * lim)
    with pytest.raises(InputError):
        c.saturate([np.nan, 0.0, 0.0])
    with pytest.raises(InputError):
        c.saturate([0.0, 0.0, 0.0], limits=[1.0, 0.0, 1.0])


# ---------------------------------------------------------------- trajectories

Q0 = np.array([0.2, -1.1, 0.22])
Q1 = np.array([-0.4, -0.6, 0.15])
V = np.array([2.0, 1.5, 0.3])
A = np.array([20.0, 12.0, 3.0])


def finite_difference(f, t, h=1e-6):
    return (f(t + h) - f(t - h)) / (2 * h)


def check_boundaries_and_derivatives(traj, q0, q1):
    T = traj.duration
    q, qd, qdd = traj(np.array([0.0, T]))
    np.testing.assert_allclose(q, [q0, q1], atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, atol=1e-9)
    t = np.linspace(0.01 * T, 0.99 * T, 37)
    np.testing.assert_allclose(finite_difference(lambda s: traj(s)[0], t), traj(t)[1], atol=1e-6)
    np.testing.assert_allclose(finite_difference(lambda s: traj(s)[1], t), traj(t)[2], atol=2e-4)
    # held at the ends outside [0, T]
    q_out, qd_out, _ = traj(np.array([-1.0, T + 1.0]))
    np.testing.assert_allclose(q_out, [q0, q1], atol=1e-12)
    np.testing.assert_allclose(qd_out, 0.0, atol=1e-12)


def test_quintic_boundaries_and_limits():
    traj = c.quintic(Q0, Q1, v_max=V, a_max=A)
    check_boundaries_and_derivatives(traj, Q0, Q1)
    np.testing.assert_allclose(traj(np.array([0.0, traj.duration]))[2], 0.0, atol=1e-9)  # quintic: qdd too
    qd, qdd = c.peak_rates(traj, samples=20001)
    ratio = np.maximum(qd / V, qdd / A)
    assert ratio.max() == pytest.approx(1.0, abs=1e-6)  # the shortest: one joint at one of its limits
    assert (ratio <= 1 + 1e-9).all()


def test_quintic_with_a_given_duration():
    traj = c.quintic(Q0, Q1, duration=0.8)
    check_boundaries_and_derivatives(traj, Q0, Q1)
    qd, _ = c.peak_rates(traj, samples=20001)
    np.testing.assert_allclose(qd, 15 / 8 * np.abs(Q1 - Q0) / 0.8, rtol=1e-7)


@pytest.mark.parametrize("duration", [None, 2.0])
def test_trapezoidal_is_synchronised_and_within_its_limits(duration):
    traj = c.trapezoidal(Q0, Q1, V, A, duration=duration)
    check_boundaries_and_derivatives(traj, Q0, Q1)
    t = np.linspace(0.0, traj.duration, 20001)
    q, qd, qdd = traj(t)
    assert (np.abs(qd) <= V * (1 + 1e-12)).all()
    assert (np.abs(qdd) <= A * (1 + 1e-12)).all()
    # one straight line in joint space: every joint the same fraction of its way at all times
    frac = (q - Q0) / (Q1 - Q0)
    np.testing.assert_allclose(frac, frac[:, :1].repeat(3, axis=1), atol=1e-12)
    if duration is None:
        ratio = np.maximum(np.abs(qd).max(axis=0) / V, np.abs(qdd).max(axis=0) / A)
        assert ratio.max() == pytest.approx(1.0, abs=1e-9)
    else:
        assert traj.duration == 2.0


def test_trapezoidal_durations_in_closed_form():
    q0 = np.array([0.0, -1.0, 0.2])
    # trapezoid: D / v + v / a
    traj = c.trapezoidal(q0, q0 + [1.0, 0, 0], v_max=2.0, a_max=8.0)
    assert traj.duration == pytest.approx(1 / 2 + 2 / 8, rel=1e-12)
    # triangle (v_max never reached): 2 sqrt(D / a)
    traj = c.trapezoidal(q0, q0 + [1.0, 0, 0], v_max=10.0, a_max=4.0)
    assert traj.duration == pytest.approx(2 * math.sqrt(1 / 4), rel=1e-12)
    with pytest.raises(InputError, match="shorter than"):
        c.trapezoidal(q0, q0 + [1.0, 0, 0], v_max=2.0, a_max=8.0, duration=0.7)


def test_trajectories_check_their_input():
    with pytest.raises(JointLimitError):
        c.quintic(Q0, [0.0, 0.0, 0.2], duration=1.0)
    with pytest.raises(InputError):
        c.quintic(Q0, Q1)
    with pytest.raises(InputError):
        c.trapezoidal(Q0, Q1, v_max=[1.0, -1.0, 1.0], a_max=A)
    with pytest.raises(InputError):
        c.quintic(Q0, Q1, duration=float("nan"))


def test_cartesian_line_keeps_the_tip_on_the_line():
    p1 = tip_position(Q0, P) + np.array([0.06, -0.07, 0.03])
    traj = c.cartesian_line(Q0, p1, v_max=V, a_max=A)
    p0 = tip_position(Q0, P)
    t = np.linspace(0.0, traj.duration, 501)
    q, qd, qdd = traj(t)
    tip = tip_position(q, P)  # fk of the trajectory's joints
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    off_line = np.linalg.norm((tip - p0) - np.outer((tip - p0) @ u, u), axis=1)
    assert off_line.max() < 1e-12
    s = (t / traj.duration) ** 3 * (10 - 15 * t / traj.duration + 6 * (t / traj.duration) ** 2)
    np.testing.assert_allclose((tip - p0) @ u, s * np.linalg.norm(p1 - p0), atol=1e-12)
    np.testing.assert_allclose(q[0], Q0, atol=1e-12)
    np.testing.assert_allclose(tip[-1], p1, atol=1e-12)
    check_boundaries_and_derivatives(traj, Q0, q[-1])
    # the shortest duration puts one joint on one of its limits
    qd_peak, qdd_peak = c.peak_rates(traj, samples=c.CHAIN_SAMPLES)
    assert np.maximum(qd_peak / V, qdd_peak / A).max() == pytest.approx(1.0, abs=1e-9)


def test_cartesian_line_refuses_paths_outside_the_workspace():
    # both ends 6 cm from the remote centre, the line between them 2 cm from it (d_min is 5 cm)
    q0 = np.array([0.0, math.radians(-20.0), 0.06])
    with pytest.raises(UnreachableError, match="leaves the workspace"):
        c.cartesian_line(q0, tip_position(q0, P) * [-1, 1, 1], duration=1.0)
    # a line straight under the remote centre: theta1 would flip by half a turn
    q_a = np.array([0.0, -1.2, 0.2])
    p_a = tip_position(q_a, P)
    p_b = p_a * [-1, 1, 1]
    with pytest.raises(UnreachableError, match="vertical"):
        c.cartesian_line(q_a, p_b, duration=1.0)
    with pytest.raises(JointLimitError):
        c.cartesian_line([0.0, 0.0, 0.2], p_a, duration=1.0)


# ---------------------------------------------------------------- under PyBullet physics

@pytest.fixture(scope="module")
def sim():
    """A sim with the table only: the moves below stay above it and touch nothing."""
    with RCMSim(scene=Scene(default_scene().table, ())) as s:
        yield s


def spec_moves(n, seed):
    """``n`` seeded 0.1 m tip moves (start pose, target) inside the workspace, above the table."""
    return c.random_moves(n, seed, params=P)


@pytest.mark.parametrize("q0, p1", spec_moves(6, seed=7))
def test_the_default_controller_meets_the_specification(sim, q0, p1):
    sim.reset(q0)
    result = sim.move_tip_to(p1, hold=0.6)
    check = c.SPEC.check(result.response, p1, params=P)
    assert result.ok, result.message
    assert check.ok and check.message == "meets the specification", check.message
    assert check.settling_time <= c.SPEC.settling_time
    assert check.overshoot <= c.SPEC.overshoot
    assert check.peak_effort_ratio < 1.0
    assert check.joint_limit_excess <= 0.0
    # PyBullet's tip link against fk of its joints: they agree to about 1e-8 m (PyBullet's rounding)
    assert result.error == pytest.approx(np.linalg.norm(tip_position(sim.q, P) - p1), abs=1e-7)


def test_the_logged_motion_keeps_the_needle_through_the_remote_centre(sim):
    q0, p1 = spec_moves(1, seed=11)[0]
    sim.reset(q0)
    r = sim.move_tip_to(p1, path="line").response
    # PyBullet's tip link, sampled where the motion yields, against fk of the logged joints there
    np.testing.assert_allclose(r.tip_measured, tip_position(r.q[r.tip_steps], P), atol=1e-7)
    assert axis_distance_to_remote_centre(fk(r.q, P), P).max() < 1e-9
    # along a straight-line plan the tip stays near the line (tracking error only)
    p0 = r.tip[0]
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    off = np.linalg.norm((r.tip - p0) - np.outer((r.tip - p0) @ u, u), axis=1)
    assert off.max() < 2e-4
    assert r.t[1] - r.t[0] == pytest.approx(1e-3)  # the fixed control step, simulated time


def test_unreachable_targets_leave_the_robot_where_it_is(sim):
    sim.reset(P.home)
    q_before = sim.q
    for target in ([0.0, 0.0, 0.9], [0.2, 0.0, 0.35]):  # beyond the stroke; above the needle's cone
        result = sim.move_tip_to(target)
        assert not result.ok
        assert "target" in result.message
        assert result.response is None
        np.testing.assert_array_equal(sim.q, q_before)
        np.testing.assert_array_equal(result.q, q_before)
    with pytest.raises(InputError):
        sim.move_tip_to([np.nan, 0.0, 0.1])
    with pytest.raises(InputError):
        sim.move_tip_to([0.0, 0.1])
    with pytest.raises(InputError):
        sim.move_tip_to(tip_position(P.home, P), path="curve")
    with pytest.raises(InputError):
        sim.move_tip_to(tip_position(P.home, P), controller="computed torque")


def test_the_model_is_the_nominal_robot_in_closed_form(sim):
    """Gravity on the insertion joint and its inertia, from the URDF masses by hand."""
    moving = MASSES["needle"] + MASSES["tip"] + MASSES["camera"]
    for q in ([0.3, -1.2, 0.2], [-2.0, -0.4, 0.4]):
        assert sim.model.gravity(q)[2] == pytest.approx(moving * 9.81 * np.sin(q[1]), rel=1e-9)
        assert sim.model.mass_matrix(q)[2, 2] == pytest.approx(moving, rel=1e-9)
    # a payload changes the simulated robot, not the controllers' model
    sim.set_payload(0.02)
    try:
        assert sim.payload == pytest.approx(0.02)
        assert sim.model.mass_matrix(P.home)[2, 2] == pytest.approx(moving, rel=1e-9)
    finally:
        sim.set_payload(0.0)


def test_computed_torque_tracks_better_than_pd(sim):
    q0, p1 = spec_moves(1, seed=3)[0]
    q1 = ik(p1, P, q_ref=q0)
    traj = c.quintic(q0, q1, None, c.velocity_limits(), sim.acceleration_limits())
    errors = {}
    for ctrl in (c.PDGravity(*c.gains_for_move(traj, sim.model)),
                 c.ComputedTorque(*c.spec_gains(c.SPEC, np.ones(3), c.MOVE_TIME_BUDGET))):
        sim.reset(q0)
        r = sim.run(traj, ctrl, hold=0.0)
        errors[ctrl.name] = np.abs(r.q - r.q_ref).max()
    assert errors["computed torque"] < 0.1 * errors["PD + gravity"]


def test_integral_action_removes_the_payload_error(sim):
    q0, p1 = spec_moves(1, seed=5)[0]
    gains = c.spec_gains(c.SPEC, np.ones(3), c.MOVE_TIME_BUDGET)
    final = {}
    sim.set_payload(0.02)  # 20 g at the tip, unknown to the model
    try:
        for name, ctrl in (("pd", c.ComputedTorque(*gains)), ("pid", sim.default_controller())):
            sim.reset(q0)
            final[name] = sim.move_tip_to(p1, controller=ctrl, hold=0.8).error
    finally:
        sim.set_payload(0.0)
    assert final["pd"] > 1e-3  # the unmodelled weight sags the tip by millimetres
    assert final["pid"] < c.SPEC.tolerance


def test_builtin_position_control_runs_within_the_limits_and_restores_the_step(sim):
    step = pybullet_step(sim)
    q0, p1 = spec_moves(1, seed=9)[0]
    sim.reset(q0)
    result = sim.move_tip_to(p1, controller=c.BuiltinPosition())
    assert result.error < c.SPEC.tolerance
    assert result.response.peak_effort_ratio.max() <= 1.0 + 1e-9
    assert pybullet_step(sim) == step


def pybullet_step(sim):
    return pybullet.getPhysicsEngineParameters(physicsClientId=sim.client)["fixedTimeStep"]


def test_the_urdf_carries_the_motor_limits(sim):
    for j, index in enumerate(sim.joint_indices):
        info = pybullet.getJointInfo(sim.robot_id, index, physicsClientId=sim.client)
        assert info[10] == pytest.approx(c.effort_limits()[j], rel=1e-12)  # jointMaxForce
        assert info[11] == pytest.approx(c.velocity_limits()[j], rel=1e-12)  # jointMaxVelocity


@pytest.mark.timeout(30)
def test_random_moves_refuses_a_move_longer_than_the_workspace():
    # The tip stays within 0.45 m of the remote centre, so no move is longer than 0.9 m.
    with pytest.raises(InputError, match=r"found only 0 of 1 moves of length 2\.000 m"):
        c.random_moves(1, 0, length=2.0)


def test_a_response_that_never_reaches_ten_percent_has_an_infinite_rise_time():
    t = np.linspace(0.0, 1.0, 101)
    y = 0.05 * (1 - np.exp(-5 * t))  # creeps to 5 % of the unit step and stays there
    m = c.step_metrics(t, y, 1.0, 0.0)
    assert m.rise_time == math.inf and m.settling_time == math.inf
    tip = np.outer(y, [0.1, 0.0, 0.0]) + [-0.1, 0.0, 0.2]
    assert c.tip_metrics(t, tip, [0.0, 0.0, 0.2]).rise_time == math.inf
    # Moving away from the target: no crossing of 10 % either.
    assert c.step_metrics(t, -t, 1.0, 0.0).rise_time == math.inf


def test_response_copies_the_callers_arrays_before_freezing_them():
    n = 4
    arrays = {k: np.zeros((n, 3)) for k in ("q", "qd", "q_ref", "tau", "tip")}
    t, limits = np.linspace(0.0, 0.3, n), np.ones(3)
    r = c.Response(t=t, controller="test", effort_limits=limits, **arrays)
    for a in (t, limits, *arrays.values()):
        assert a.flags.writeable  # the caller's arrays stay theirs
    arrays["q"][0, 0] = 1.0
    assert r.q[0, 0] == 0.0  # and changing them later does not change the log
    with pytest.raises(ValueError, match="read-only"):
        r.q[0, 0] = 2.0


def test_the_two_torque_controllers_check_their_gains_alike():
    for cls in (c.PDGravity, c.ComputedTorque):
        with pytest.raises(InputError, match="gain kd must be 3 finite values >= 0"):
            cls(kp=[1.0, 1.0, 1.0], kd=[1.0, -1.0, 1.0])
        ctrl = cls(kp=[1.0, 2.0, 3.0], kd=2.0)
        np.testing.assert_array_equal(ctrl.kd, [2.0, 2.0, 2.0])
        np.testing.assert_array_equal(ctrl.ki, [0.0, 0.0, 0.0])


# ---------------------------------------------------------------- gains for a move


class RampModel:
    """A toy mass matrix: M_11 rises from 1 to 2 half way along theta1's move from 0 to 1 rad and falls back."""

    def mass_matrix(self, q):
        return np.diag([1.0 + 4.0 * q[0] * (1.0 - q[0]), 2.0, 3.0])


@pytest.mark.parametrize(("samples", "largest"), [(2, 1.0), (21, 2.0)])
def test_gains_for_move_use_the_largest_inertia_at_the_sampled_poses(samples, largest):
    """A quintic passes half way at T/2 (its symmetry), which 21 samples hit and 2 (the ends) do not; the
    gains are those of a joint with that inertia: Kp = m wn^2, Kd = 2 zeta wn m (wn from the specification)."""
    traj = c.quintic([0.0, -1.0, 0.2], [1.0, -1.0, 0.2], duration=0.4)
    kp, kd, ki = c.gains_for_move(traj, RampModel(), samples=samples)
    wn = c.natural_frequency_for_settling(c.SPEC.settling_time - c.MOVE_TIME_BUDGET, 1.0,
                                          c.SPEC.tolerance / c.SPEC.move)
    m = np.array([largest, 2.0, 3.0])
    np.testing.assert_allclose(kp, m * wn**2, rtol=1e-12)
    np.testing.assert_allclose(kd, 2 * wn * m, rtol=1e-12)
    np.testing.assert_array_equal(ki, 0.0)
    with pytest.raises(InputError, match="model must have a mass_matrix"):
        c.gains_for_move(traj, object())


def test_gains_for_move_on_the_robot_give_the_insertion_joint_its_sliding_mass(sim):
    """On the robot the insertion joint's inertia is the mass that slides (needle, tip, camera) at every pose."""
    traj = c.quintic([0.3, -1.2, 0.15], [-0.2, -0.8, 0.22], duration=0.5)
    moving = MASSES["needle"] + MASSES["tip"] + MASSES["camera"]
    kp, kd, _ = c.gains_for_move(traj, sim.model)
    kp_unit, kd_unit, _ = c.spec_gains(c.SPEC, 1.0, c.MOVE_TIME_BUDGET)
    assert kp[2] == pytest.approx(moving * kp_unit, rel=1e-9)
    assert kd[2] == pytest.approx(moving * kd_unit, rel=1e-9)


# ---------------------------------------------------------------- the Controller protocol


def a_step(q, q_ref, limits, dt=1e-3):
    zero = np.zeros(3)
    return c.ControlStep(0.0, dt, np.asarray(q, float), zero, np.asarray(q_ref, float), zero, zero, DiagonalModel(),
                         np.asarray(limits, float))


@pytest.mark.parametrize("cls", [c.PDGravity, c.ComputedTorque])
def test_the_torque_controllers_integrate_the_error_only_where_the_effort_did_not_saturate(cls):
    ctrl = cls(kp=[1.0, 1.0, 1.0], kd=0.0, ki=1.0)
    limits = [1e-6, 100.0, 100.0]  # joint 1 saturates at once, the others never
    first = ctrl.command(a_step([0.0, 0.0, 0.0], [0.1, 0.2, 0.3], limits))
    assert first.tau[0] == 1e-6  # clipped to the limit
    np.testing.assert_allclose(ctrl.integral, [0.0, 0.2e-3, 0.3e-3], rtol=1e-12)  # error x dt, joint 1 frozen
    ctrl.command(a_step([0.0, 0.0, 0.0], [0.1, 0.2, 0.3], limits))
    np.testing.assert_allclose(ctrl.integral, [0.0, 0.4e-3, 0.6e-3], rtol=1e-12)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.integral, 0.0)


class PIOnInsertion:
    """A controller written here, with state of its own: PD + gravity on every joint (the model's g(q)) and
    an integral of the insertion error that it keeps and resets itself."""

    name = "PI on d (a test's own controller)"

    def __init__(self, kp, kd, ki_d):
        self.kp, self.kd, self.ki_d = np.asarray(kp), np.asarray(kd), ki_d
        self.integral_d, self.resets = 0.0, 0

    def reset(self):
        self.integral_d = 0.0
        self.resets += 1

    def command(self, step):
        error = step.q_ref - step.q
        self.integral_d += error[2] * step.dt
        tau = self.kp * error + self.kd * (step.qd_ref - step.qd) + step.model.inverse_dynamics(step.q, [0, 0, 0],
                                                                                                [0, 0, 0])
        tau[2] += self.ki_d * self.integral_d
        return c.JointEfforts(tau)


def test_a_stateful_controller_written_outside_the_package_runs_through_the_sim(sim):
    """No edit of run_steps: the test's PI reaches the target against a payload the model does not know of.

    Oracles: PyBullet's joint state at the end, and the closed-form steady-state error of the same law
    without its integral: the payload's weight along the needle, ``dm g sin(theta2)``, over ``Kp_d``."""
    q_start = np.array([0.3, -0.9, 0.2])
    q_target = q_start + [0.0, 0.0, 0.05]
    traj = c.quintic(q_start, q_target, duration=0.3)
    kp, kd, ki = c.pid_gains(sim.model.mass_matrix(q_start).diagonal(), 30.0, 1.0, 10.0)
    payload = 0.02
    final = {}
    sim.set_payload(payload)
    try:
        for ki_d in (0.0, ki[2]):
            ctrl = PIOnInsertion(kp, kd, ki_d)
            sim.reset(q_start)
            response = sim.run(traj, ctrl, hold=1.5)
            assert ctrl.resets == 1 and response.controller == ctrl.name
            final[ki_d] = sim.q
    finally:
        sim.set_payload(0.0)
    sag = payload * 9.81 * np.sin(final[0.0][1]) / kp[2]  # < 0: the weight pulls the needle in further
    assert abs(sag) > 2e-3
    assert q_target[2] - final[0.0][2] == pytest.approx(sag, rel=0.01)
    assert abs(q_target[2] - final[ki[2]][2]) < 1e-7  # the integral removed it


def test_run_calls_reset_before_every_motion_so_a_motion_does_not_inherit_the_last_ones_state(sim):
    traj = c.quintic([0.3, -0.9, 0.2], [0.3, -0.9, 0.25], duration=0.2)
    kp, kd, ki = c.pid_gains(sim.model.mass_matrix(traj.q0).diagonal(), 30.0, 1.0, 10.0)
    ctrl = PIOnInsertion(kp, kd, ki[2])
    logs = []
    for _ in range(2):
        sim.reset(traj.q0)
        logs.append(sim.run(traj, ctrl, hold=0.1))
    assert ctrl.resets == 2
    for name in ("q", "qd", "tau"):  # the second started with the integral at zero again
        np.testing.assert_array_equal(getattr(logs[1], name), getattr(logs[0], name))


class Constant:
    """A controller whose command is fixed: efforts far past the limits, or something that is no command."""

    name = "constant"

    def __init__(self, command):
        self.fixed = command

    def reset(self):
        pass

    def command(self, step):
        return self.fixed


def test_the_sim_clips_efforts_to_the_limits_and_refuses_what_is_not_a_command(sim):
    traj = c.quintic(P.home, P.home, duration=0.02)
    step = pybullet_step(sim)
    sim.reset(P.home)
    r = sim.run(traj, Constant(c.JointEfforts(-10 * c.effort_limits())), hold=0.0)
    np.testing.assert_array_equal(r.tau, np.tile(-c.effort_limits(), (len(r.t), 1)))
    sim.reset(P.home)
    with pytest.raises(InputError, match=r"RCMSim.run: constant's command\(step\) returned tuple, not a rcm_edu"):
        sim.run(traj, Constant((0.0, 0.0, 0.0)), hold=0.0)
    assert pybullet_step(sim) == step  # restored
    with pytest.raises(InputError, match=r"tau must be finite; tau\[1\] is inf"):
        c.JointEfforts([0.0, np.inf, 0.0])


# ---------------------------------------------------------------- the loop's path on floats


def written_law(cls, kp, kd, ki, q, qd, q_ref, qd_ref, qdd_ref, e_int, inverse_dynamics):
    """The two laws as their docstrings write them, in numpy: the efforts before saturation."""
    e, ed, zero = q_ref - q, qd_ref - qd, np.zeros(3)
    if cls is c.PDGravity:
        return kp * e + kd * ed + ki * e_int + inverse_dynamics(q, zero, zero)
    return inverse_dynamics(q, qd, qdd_ref + kd * ed + kp * e + ki * e_int)


@pytest.mark.parametrize("cls", [c.PDGravity, c.ComputedTorque])
def test_command_on_floats_and_command_give_the_written_law_on_random_states(sim, cls):
    """What the sim's loop calls (command_on_floats, on PyBullet's inverse dynamics on floats) and command(ControlStep)
    (on sim.model) against the law written here on pybullet.calculateInverseDynamics, clipped with np.clip, and its
    conditional integral: 300 random states in a row, the efforts and the integral step by step, some saturating."""
    model, rng, dt = sim.model, np.random.default_rng(18), 1e-3

    def pybullet_id(q, qd, qdd):
        return np.array(pybullet.calculateInverseDynamics(model.robot_id, list(q), list(qd), list(qdd),
                                                          physicsClientId=model.client))

    kp, kd, ki = rng.uniform(0.0, 300.0, 3), rng.uniform(0.0, 40.0, 3), rng.uniform(0.0, 3000.0, 3)
    states = [(q, rng.normal(0.0, [1.0, 1.0, 0.2]), q + rng.normal(0.0, 0.05, 3), rng.normal(0.0, [1.0, 1.0, 0.2]),
               rng.normal(0.0, [20.0, 20.0, 4.0])) for q in rng.uniform(P.limits[:, 0], P.limits[:, 1], (300, 3))]
    # limits that clip about half the efforts the law asks for at these states (with no integral)
    limits = np.median([np.abs(written_law(cls, kp, kd, ki, *x, 0.0, pybullet_id)) for x in states], axis=0)
    fast_ctrl, slow_ctrl = cls(kp, kd, ki), cls(kp, kd, ki)
    fast = fast_ctrl.command_on_floats(functools.partial(pybullet.calculateInverseDynamics, model.robot_id,
                                                         physicsClientId=model.client), dt, limits.tolist())
    e_int, saturated = np.zeros(3), np.zeros(3, dtype=int)
    for q, qd, q_ref, qd_ref, qdd_ref in states:
        wanted = written_law(cls, kp, kd, ki, q, qd, q_ref, qd_ref, qdd_ref, e_int, pybullet_id)
        expected = np.clip(wanted, -limits, limits)
        e_int = e_int + np.where(expected == wanted, q_ref - q, 0.0) * dt
        saturated += expected != wanted
        tau_fast = fast(q.tolist(), qd.tolist(), q_ref.tolist(), qd_ref.tolist(), qdd_ref.tolist())
        tau_slow = slow_ctrl.command(c.ControlStep(0.0, dt, q, qd, q_ref, qd_ref, qdd_ref, model, limits)).tau
        np.testing.assert_allclose(tau_fast, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(tau_slow, tau_fast)
        np.testing.assert_allclose(fast_ctrl.integral, e_int, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(slow_ctrl.integral, fast_ctrl.integral)
    assert ((saturated > 50) & (saturated < 250)).all()  # each joint both clipped and followed the law


def test_the_loop_on_floats_logs_what_the_general_path_logs(sim):
    """One move under a payload (the integral at work), with the default controller and with PD + gravity: the
    package's controllers, which the loop asks on floats, and the same controllers through command(step) alone
    (CommandOnly, the benchmark's: a ControlStep per step) give the same log, bit for bit; PyBullet's tip link
    agrees with it."""
    q0, p1 = spec_moves(1, seed=13)[0]
    traj = c.quintic(q0, ik(p1, P, q_ref=q0), None, c.velocity_limits(), sim.acceleration_limits())
    sim.set_payload(0.02)
    try:
        for ctrl in (sim.default_controller(), c.PDGravity(*c.gains_for_move(traj, sim.model, integral_ratio=0.5))):
            logs = []
            for controller in (ctrl, CommandOnly(ctrl)):
                sim.reset(q0)
                logs.append(sim.run(traj, controller, hold=0.3))
            assert logs[1].controller == ctrl.name
            for name in ("q", "qd", "tau", "tip_measured"):
                np.testing.assert_array_equal(getattr(logs[0], name), getattr(logs[1], name))
            np.testing.assert_allclose(logs[0].tip_measured, tip_position(logs[0].q[logs[0].tip_steps], P), atol=1e-7)
    finally:
        sim.set_payload(0.0)


def test_a_subclass_that_overrides_command_runs_through_its_command(sim):
    """The loop asks command_on_floats only of a controller whose command it stands for."""

    @dataclasses.dataclass(frozen=True, eq=False)
    class Halved(c.ComputedTorque):
        name: str = "half computed torque"

        def command(self, step):
            return c.JointEfforts(0.5 * super().command(step).tau)

    traj = c.quintic(P.home, np.add(P.home, [0.0, 0.0, 0.02]), duration=0.1)
    gains = c.spec_gains(c.SPEC, np.ones(3), c.MOVE_TIME_BUDGET)
    assert Halved(*gains).command_on_floats is None
    sim.reset(P.home)
    r = sim.run(traj, Halved(*gains), hold=0.0)
    # steps 0 and 1, where the integral is still 0: the robot starts on the reference (q_ref - q = 0 at step 0)
    tau = np.array([np.clip(written_law(c.ComputedTorque, *gains, r.q[k], r.qd[k], *(x[k] for x in traj(r.t)), 0.0,
                                        sim.model.inverse_dynamics), -c.effort_limits(), c.effort_limits())
                    for k in range(2)])
    np.testing.assert_allclose(r.tau[:2], 0.5 * tau, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("bad", "match"), [
    (lambda q, qd, qdd: (q.copy(), qd, np.where(np.arange(len(qdd))[:, None] == 7, np.nan, qdd)),
     r"RCMSim.run_steps: trajectory\(t\)'s qdd must be finite; trajectory\(t\)'s qdd\[7, 0\] is nan"),
    (lambda q, qd, qdd: (q[:-1], qd, qdd), r"trajectory\(t\)'s q must have shape \(21, 3\) for the 21 step times"),
    (lambda q, qd, qdd: q, r"trajectory\(t\) must return \(q, qd, qdd\), got ndarray"),
])
def test_the_trajectory_is_checked_once_when_the_motion_is_asked_for(sim, bad, match):
    """Before the first step, not in the loop: run_steps raises when called, the robot unmoved."""
    good = c.quintic(P.home, np.add(P.home, [0.0, 0.0, 0.02]), duration=0.02)

    class Bad:
        duration = good.duration

        def __call__(self, t):
            return bad(*good(t))

    sim.reset(P.home)
    with pytest.raises(InputError, match=match):
        sim.run_steps(Bad(), sim.default_controller(), hold=0.0)
    np.testing.assert_array_equal(sim.q, P.home)


def test_spec_result_names_what_fails():
    t = np.linspace(0.0, 1.0, 1001)
    along = 1 - np.exp(-3 * t) * np.cos(12 * t)  # overshoots by about 0.45 and settles late
    tip = np.outer(0.1 * along, [1.0, 0.0, 0.0]) + [-0.2, 0.0, 0.1]
    q = np.tile(P.home, (len(t), 1))
    r = c.Response(t, q, 0 * q, q, 0.5 * np.ones_like(q), tip, "test", np.ones(3))
    result = c.SPEC.check(r, [-0.1, 0.0, 0.1], params=P)
    assert not result.ok
    assert result.message.startswith("fails the specification: settles in ")
    assert f"overshoots by {100 * result.overshoot:.2f} %, more than 2 %" in result.message
    assert "effort" not in result.message and "joint" not in result.message  # half the limits, at home
