"""Control benchmarks: the specification per controller over seeded 0.1 m moves, and the speed
of a controlled move in simulated seconds per wall second against a bare stepSimulation loop."""

import time

import numpy as np
import pybullet

from rcm_edu import RCMParams, RCMSim, ik
from rcm_edu import control as c
from rcm_edu.scene import Scene, default_scene

from .harness import Row, accuracy_row

P = RCMParams()
MOVES = 20
HOLD = 0.6  # s logged after each trajectory, so that "settled" means it stayed settled
LOG_END = 0.9  # s: a settling time reported for a move that never settled (every log is longer)


def controllers(sim, q0, p1):
    """The four controllers, PD's gains on the largest effective inertia along this move."""
    q1 = ik(p1, P, q_ref=q0)
    traj = c.quintic(q0, q1, None, c.velocity_limits(), sim.acceleration_limits())
    return [
        c.PDGravity(*c.gains_for_move(traj, sim.model)),
        c.ComputedTorque(*c.spec_gains(c.SPEC, np.ones(3), c.MOVE_TIME_BUDGET)),
        sim.default_controller(),
        c.BuiltinPosition(),
    ]


def spec_rows(sim, payload=0.0):
    checks = {}
    for q0, p1 in c.random_moves(MOVES, seed=2026, params=P):
        sim.set_payload(payload)
        for ctrl in controllers(sim, q0, p1):
            sim.reset(q0)
            result = sim.move_tip_to(p1, controller=ctrl, hold=HOLD)
            checks.setdefault(ctrl.name, []).append(c.SPEC.check(result.response, p1, params=P))
    sim.set_payload(0.0)
    rows = []
    tag = f", {1e3 * payload:.0f} g payload" if payload else ""
    for name, cs in checks.items():
        passed = sum(ch.ok for ch in cs)
        note = f"{passed}/{len(cs)} moves meet the spec"
        group = f"control: {name}{tag}"
        settle = np.array([ch.settling_time for ch in cs])
        never = int(np.isinf(settle).sum())
        if never:
            note += f"; {never} never settled within the log, counted as {LOG_END} s"
        rows += [
            accuracy_row(group, "settling time into 0.1 mm (spec <= 0.6 s)", np.minimum(settle, LOG_END),
                         unit_scale=1.0, unit="s", note=note),
            accuracy_row(group, "overshoot along the move (spec <= 2 %)", [ch.overshoot for ch in cs],
                         unit_scale=100.0, unit="%"),
            accuracy_row(group, "final tip error against the target", [ch.tip_error for ch in cs],
                         note="ground truth: the target; tip: fk of PyBullet's joints (its tip link within 1e-8 m "
                              "at the sampled steps)"),
            accuracy_row(group, "peak effort / actuator limit", [ch.peak_effort_ratio for ch in cs],
                         unit_scale=1.0, unit="ratio"),
        ]
    return rows


class CommandOnly:
    """The default controller behind the protocol's ``command(step)`` alone, as a controller of one's own is: the
    loop's general path (a ``ControlStep`` and a ``JointEfforts`` per step)."""

    def __init__(self, inner):
        self.inner, self.name = inner, inner.name

    def reset(self):
        self.inner.reset()

    def command(self, step):
        return self.inner.command(step)


def rate_rows(sim):
    """The controlled move's rate against a bare stepSimulation loop of as many steps, timed alternately (same load).

    Both loops step the same world at 1 kHz; the move adds what a student's ``move_tip_to`` costs: planning, the
    controller (asked on Python floats: ``command_on_floats``, the trajectory checked once before the loop), the
    log (the joints and efforts at every step, the tip computed from the logged joints afterwards, PyBullet's tip
    link read every 50 steps, where the motion yields, as the check of it). Issue 18's goal: a ratio >= 0.43.
    The same move under the same law through ``command(step)`` alone (:class:`CommandOnly`) is the second row.
    """
    q0, p1 = c.random_moves(1, seed=1, params=P)[0]
    ctrl = sim.default_controller()

    def move(controller):
        sim.reset(q0)
        return sim.move_tip_to(p1, controller=controller, hold=HOLD).response

    def bare(n):
        pybullet.setPhysicsEngineParameter(fixedTimeStep=1e-3, physicsClientId=sim.client)
        sim.hold(q0)
        for _ in range(n):
            pybullet.stepSimulation(physicsClientId=sim.client)

    response = move(ctrl)
    simulated, steps = float(response.t[-1]), len(response.t) - 1  # one stepSimulation per logged row but the last
    gap = float(np.abs(response.tip_measured - response.tip[response.tip_steps]).max())
    timed = {"lean": lambda: move(ctrl), "general": lambda: move(CommandOnly(ctrl)), "bare": lambda: bare(steps)}
    rates, cpu = {name: [] for name in timed}, {name: [] for name in timed}  # cpu: this thread's CPU seconds
    for _ in range(15):
        for name, run in timed.items():
            start, start_cpu = time.perf_counter(), time.thread_time()
            run()
            rates[name].append(simulated / (time.perf_counter() - start))
            cpu[name].append(time.thread_time() - start_cpu)
    bare_rate = float(np.median(rates["bare"]))
    rows = []
    for name, how in (("lean", "computed torque + integral, logged"),
                      ("general", "the same law through command(step) alone, logged")):
        rate = float(np.median(rates[name]))
        p5, p95 = (float(v) for v in np.percentile(rates[name], [5, 95]))
        pair5, pair95 = (float(v) for v in np.percentile(np.divide(rates[name], rates["bare"]), [5, 95]))
        cpu_ratio = float(np.median(cpu["bare"]) / np.median(cpu[name]))
        note = (f"bare loop: {bare_rate:.0f} sim s / wall s (median of 15 alternated runs; the ratio of each "
                f"pair: p5 {pair5:.2f}, p95 {pair95:.2f}; on this thread's CPU time, which other processes do not "
                f"take: {cpu_ratio:.2f})")
        if name == "lean":
            note += (f"; PyBullet's tip link within {gap:.0e} m of the tip logged from q at the "
                     f"{len(response.tip_steps)} sampled steps")
        rows.append(Row("control", f"controlled move ({simulated:.2f} s simulated, {steps} steps at 1 kHz, {how})",
                        "rate", rate, "sim s / wall s", f"bare stepSimulation loop, same {steps} steps",
                        rate / bare_rate, p5=p5, p95=p95, note=note))
    return rows


def rows():
    with RCMSim(scene=Scene(default_scene().table, ())) as sim:
        return spec_rows(sim) + spec_rows(sim, payload=0.02) + rate_rows(sim)
