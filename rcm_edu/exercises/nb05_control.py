"""Checkers for ``notebooks/05_control.ipynb``: control: settling time, PD gains.

Each takes the student's function and returns a :class:`~rcm_edu.exercises.CheckResult` (see :mod:`rcm_edu.exercises`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..control import pd_gains, step_metrics
from ..params import RCMParams
from .core import CheckResult, run_cases


def _second_order_step(t: np.ndarray, wn: float, zeta: float) -> np.ndarray:
    """The unit step response of ``e'' + 2 zeta wn e' + wn^2 e = wn^2``, ``0 < zeta <= 1``, from rest."""
    if zeta == 1:
        return 1 - (1 + wn * t) * np.exp(-wn * t)
    wd = wn * np.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))


def _step_cases(n: int, seed: int) -> list[tuple[str, np.ndarray, np.ndarray, float, float, float, float]]:
    """Seeded logged steps ``(label, t, y, target, band, wn, zeta)``, sampled every 1 ms from t = 0.

    Most are closed-form second-order steps (``zeta`` from 0.15 to 1) from ``y0`` to the
    target, logged until well after they settle. Every tenth case never settles within the log:
    odd ones stop 10 % short of the target (a steady-state error), even ones end too early.
    """
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        wn = float(rng.uniform(5.0, 40.0))
        zeta = 1.0 if i % 7 == 3 else float(rng.uniform(0.15, 0.95))
        y0 = float(rng.uniform(-1.0, 1.0))
        step = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.5))
        band = 0.05 if i % 5 == 4 else 0.02
        envelope = 6.0 / wn if zeta == 1 else np.log(1 / (band * np.sqrt(1 - zeta**2))) / (zeta * wn)
        duration = 1.5 * envelope + 0.1
        reach = 1.0
        if i % 10 == 9:
            if (i // 10) % 2 == 0:
                duration = 0.2 * envelope
            else:
                reach = 0.9
        t = np.arange(0.0, duration, 1e-3)
        y = y0 + reach * step * _second_order_step(t, wn, zeta)
        label = f"wn = {wn:.3g} rad/s, zeta = {zeta:.3g}, {y0:+.3f} -> {y0 + step:+.3f}, band {100 * band:.0f} %"
        out.append((label, t, y, y0 + step, band, wn, zeta))
    return out


def _settling_readings(t: np.ndarray, y: np.ndarray, target: float, band: float) -> list[tuple[float, str]]:
    """Settling times (s) that common misreadings of the definition give for one log, each with what it reads."""
    step = abs(target - y[0])
    inside = np.abs(y - target) <= band * step

    def last_entry(inside):
        if not inside[-1]:
            return np.inf
        outside = np.nonzero(~inside)[0]
        return float(t[outside[-1] + 1] - t[0]) if outside.size else 0.0

    readings = [(float(t[np.argmax(inside)] - t[0]) if inside.any() else np.inf,
                 "the first entry into the band; the settling time is the last one, after which the response "
                 "stays inside")]
    if target != 0:
        readings.append((last_entry(np.abs(y - target) <= band * abs(target)),
                         "the band taken as a share of the target value; it is a share of the step, "
                         "band * |target - y[0]|"))
    readings.append((last_entry(np.abs(y - target) <= band),
                     "the band taken in the signal's units; it is a share of the step, band * |target - y[0]|"))
    return readings


def check_settling_time(student_settling_time: Callable[[np.ndarray, np.ndarray, float, float], float],
                        n: int = 40) -> CheckResult:
    """Exercise 5.1: ``student_settling_time(t, y, target, band)`` returns the settling time (s, from
    ``t[0]``) of a logged step from ``y[0]`` to ``target``: the time after which ``|y - target|``
    stays within ``band * |target - y[0]|`` (its last entry into the band); ``inf`` if the log ends
    outside the band.

    Cases: closed-form second-order steps (:func:`_step_cases`), logged every 1 ms; an
    answer passes within one sample (1 ms) of :func:`rcm_edu.control.step_metrics`'s. A failure
    gives both times in ms and names the misreading it matches (the first entry into the band, a
    band not scaled by the step, an answer in ms, a finite time for a log that never settles).

    >>> from rcm_edu.control import settling_time
    >>> check_settling_time(lambda t, y, target, band: settling_time(t, y - target, band * abs(target - y[0])))
    PASS check_settling_time: all 40 cases within 1 ms (one sample)
    >>> first_entry = lambda t, y, target, band: t[np.argmax(np.abs(y - target) <= band * abs(target - y[0]))]
    >>> print(check_settling_time(first_entry).failures[0].split(": ", 1)[1])
    answered 56.0 ms, should be 221.4 ms (165.4 ms early): that is the first entry into the band; the settling \
time is the last one, after which the response stays inside
    """
    def case(t, y, target, band):
        want = step_metrics(t, y, target, band=band).settling_time
        got = float(np.asarray(student_settling_time(t.copy(), y.copy(), target, band), dtype=float))
        if want == np.inf:
            if got == np.inf:
                return None
            short = abs(target - y[-1]) / abs(target - y[0])
            return (f"answered {1e3 * got:.1f} ms, should be inf: the log ends {100 * short:.1f} % of the step from "
                    f"the target, outside the {100 * band:.0f} % band, so the response has not settled (a steady-state "
                    f"error, or a log too short)")
        if abs(got - want) <= 1e-3:
            return None
        if got == np.inf:
            return (f"answered inf, should be {1e3 * want:.1f} ms: the response enters the band for the last time "
                    f"there and stays inside to the end of the log")
        if want > 0 and abs(got - 1e3 * want) <= 1.0:
            return f"answered {got:.4g}, should be {want:.4g} s: that is the time in ms; answer in seconds"
        early = f"{abs(got - want) * 1e3:.1f} ms {'early' if got < want else 'late'}"
        text = f"answered {1e3 * got:.1f} ms, should be {1e3 * want:.1f} ms ({early})"
        for reading, what in _settling_readings(t, y, target, band):
            if abs(got - reading) <= 1e-3 and abs(reading - want) > 3e-3:  # a misreading this log tells apart
                return f"{text}: that is {what}"
        return f"{text}; one 1-ms sample is allowed"

    cases = [(label, lambda t=t, y=y, g=g, b=b: case(t, y, g, b)) for label, t, y, g, b, *_ in _step_cases(n, seed=51)]
    return run_cases("check_settling_time", cases, "1 ms (one sample)")


def check_pd_gains(student_pd_gains: Callable[[float, float, float], tuple[float, float]], n: int = 100) -> CheckResult:
    """Exercise 5.2: ``student_pd_gains(m, wn, zeta)`` returns ``(Kp, Kd)`` for a joint of effective inertia
    ``m`` (kg m^2 or kg) so that ``m e'' + Kd e' + Kp e = 0`` has natural frequency ``wn`` (rad/s)
    and damping ratio ``zeta``.

    Cases: inertias from 1e-4 to 1 (the links of this robot are near the low end), ``wn``
    from 5 to 100 rad/s, ``zeta`` from 0.5 to 1.5. A failure says what your gains do instead.

    >>> check_pd_gains(lambda m, wn, zeta: (m * wn**2, 2 * zeta * wn * m))
    PASS check_pd_gains: all 100 cases within relative 1e-09
    >>> kd_without_mass = check_pd_gains(lambda m, wn, zeta: (m * wn**2, 2 * zeta * wn))
    >>> print(kd_without_mass.failures[0].split("): ")[-1])
    your loop has wn = 59.6 rad/s, zeta = 35.1
    """
    rng = np.random.default_rng(52)

    def case(m, wn, zeta):
        kp_want, kd_want = (float(g) for g in pd_gains(m, wn, zeta))
        kp, kd = (float(g) for g in student_pd_gains(m, wn, zeta))
        if abs(kp - kp_want) <= 1e-9 * kp_want and abs(kd - kd_want) <= 1e-9 * kd_want:
            return None
        text = f"Kp = {kp:.3g}, Kd = {kd:.3g} (should be {kp_want:.3g}, {kd_want:.3g})"
        if kp > 0:
            text += f": your loop has wn = {np.sqrt(kp / m):.3g} rad/s, zeta = {kd / (2 * np.sqrt(kp * m)):.3g}"
        return text

    cases = []
    for i in range(n):
        m, wn, zeta = 10 ** rng.uniform(-4, 0), rng.uniform(5, 100), rng.uniform(0.5, 1.5)
        label = f"case {i}: m = {m:.3g}, wn = {wn:.3g} rad/s, zeta = {zeta:.3g}"
        cases.append((label, lambda m=float(m), w=float(wn), z=float(zeta): case(m, w, z)))
    return run_cases("check_pd_gains", cases, "relative 1e-09")


#: The payloads (kg at the tip, unknown to the controllers' model) :func:`check_payload_controller` runs each move with.
PAYLOADS = (0.0, 0.02)
#: How many seeded 0.1 m moves (:func:`rcm_edu.control.random_moves`, seed 2026) :func:`check_payload_controller` runs.
PAYLOAD_MOVES = 4


def _diagnose(spec_result, payload: float, command_kind: str) -> str:
    """What a failed move says about the controller: the spec's verdict, then the concept it points to."""
    text = spec_result.message.replace("fails the specification: ", "")
    if command_kind != "JointEfforts":
        return (f"{text}, but command(step) returned {command_kind}: write the control law as joint efforts "
                "(ctl.JointEfforts(tau)); PyBullet's own servo (ctl.PositionTarget) is not a controller you build")
    if spec_result.peak_effort_ratio > 1.0 - 1e-9:
        return (f"{text}: an effort sits at its actuator's limit, so the loop is no longer the linear one the gains "
                "were designed for (gains too stiff for these motors?)")
    if payload == 0.0 and spec_result.overshoot > 0.02:
        return (f"{text}: with the exact model and no payload a computed-torque loop follows the reference; an "
                "overshoot here means the feed-forward qdd_ref is missing (that is PD) or the damping is too low "
                "(zeta >= 0.78 for 2 %)")
    if spec_result.settling_time == np.inf and spec_result.tip_error > 1e-4:
        if payload:
            return (f"{text}: the tip stops {1e3 * spec_result.tip_error:.3f} mm short: the payload is a constant "
                    "load the model does not know, so an error is left where Kp e balances it; only integral action "
                    "(Ki times the integral of e) removes it")
        return (f"{text}: the tip stops {1e3 * spec_result.tip_error:.3f} mm short without any payload: is the "
                "model's inverse dynamics (its gravity) in the law?")
    if payload:
        return (f"{text}: the payload sags the tip at the start and the integral overshoots catching up: a stiffer "
                "loop (higher wn) or a faster integral pole (higher Ki) reacts before the error grows")
    return f"{text}: too slow: raise wn (Kp = wn^2, Kd = 2 zeta wn per unit inertia)"


class _Recording:
    """The student's controller, remembering the kind of command it last returned (for the diagnosis)."""

    def __init__(self, controller):
        self.controller, self.name, self.kind = controller, controller.name, "JointEfforts"

    def reset(self):
        self.controller.reset()

    def command(self, step):
        command = self.controller.command(step)
        self.kind = type(command).__name__
        return command


def check_payload_controller(student_controller: Callable[[], object]) -> CheckResult:
    """Exercise 5.2: ``student_controller()`` makes a controller (the :class:`rcm_edu.control.Controller` protocol:
    ``name``, ``reset()``, ``command(step)`` returning :class:`~rcm_edu.control.JointEfforts`) that meets
    :data:`rcm_edu.control.SPEC` on seeded 0.1 m moves with and without a 20 g payload at the tip.

    Graded by what it achieves, not by its formula: each of :data:`PAYLOAD_MOVES` moves
    (:func:`rcm_edu.control.random_moves`, seed 2026, each a shortest quintic within the motors' limits, held 0.6 s)
    runs under PyBullet's physics with each of :data:`PAYLOADS` (the controllers' model does not know the payload),
    and :meth:`rcm_edu.control.Specification.check` judges it: settling time, overshoot, effort limits, joint limits.
    Many gains pass. One controller object runs every case, so ``reset()`` must clear its state. A failure gives the
    spec's verdict and the concept it points to (no integral action, no feed-forward, gains too soft or too stiff).

    >>> from rcm_edu import control as ctl
    >>> check_payload_controller(lambda: ctl.ComputedTorque(*ctl.pid_gains(1.0, 150.0, 1.0, 75.0)))
    PASS check_payload_controller: all 8 cases within SPEC (0.6 s to 0.1 mm, 2 % overshoot, effort limits)
    >>> no_integral = check_payload_controller(lambda: ctl.ComputedTorque(*ctl.pd_gains(1.0, 150.0, 1.0)))
    >>> print(no_integral.failures[0].split("short: ")[1][:49])
    the payload is a constant load the model does not
    >>> print(check_payload_controller(ctl.BuiltinPosition).failures[0].split(", but ")[1][:56])
    command(step) returned PositionTarget: write the control
    """
    from .. import control
    from ..kinematics import ik, tip_position
    from ..scene import Scene, default_scene
    from ..sim import RCMSim

    params = RCMParams()
    tolerance = "SPEC (0.6 s to 0.1 mm, 2 % overshoot, effort limits)"
    made = []
    first = run_cases("check_payload_controller", [("making your controller", lambda: made.append(
        control.check_controller(student_controller(), "your controller", "check_payload_controller")))], tolerance)
    if not first.ok:
        return first
    recording = _Recording(made[0])
    moves = control.random_moves(PAYLOAD_MOVES, seed=2026, params=params)
    with RCMSim(params, scene=Scene(default_scene().table, ())) as sim:
        v_lim, a_lim = control.velocity_limits(), sim.acceleration_limits()

        def case(q0, p1, payload):
            sim.set_payload(payload)
            sim.reset(q0)
            trajectory = control.quintic(q0, ik(p1, params, q_ref=q0), v_max=v_lim, a_max=a_lim)
            result = control.SPEC.check(sim.run(trajectory, recording, hold=0.6), p1, tip_position(q0, params), params)
            if result.ok and recording.kind == "JointEfforts":
                return None
            return _diagnose(result, payload, recording.kind)

        cases = [(f"move {k}{' with 20 g at the tip' if payload else ''}",
                  lambda q0=q0, p1=p1, m=payload: case(q0, p1, m))
                 for payload in PAYLOADS for k, (q0, p1) in enumerate(moves)]
        return run_cases("check_payload_controller", cases, tolerance)


# -- the package's answers, with the exercises' signatures


def _settling_answer(t, y, target, band):
    from ..control import settling_time

    return settling_time(t, np.asarray(y) - target, band * abs(target - y[0]))


def _payload_controller_answer():
    """Computed torque with integral action, stiffer than the package's default (which the payload case fails):
    wn = 150 rad/s, critically damped, the integral pole at wn / 2."""
    from ..control import ComputedTorque, pid_gains

    return ComputedTorque(*pid_gains(1.0, 150.0, 1.0, 75.0), name="computed torque, wn = 150 rad/s")


#: For each checker here, the package's answer with the exercise's signature.
ANSWERS: dict[str, Callable] = {
    "check_settling_time": _settling_answer,
    "check_pd_gains": lambda m, wn, zeta: tuple(float(g) for g in pd_gains(m, wn, zeta)),
    "check_payload_controller": _payload_controller_answer,
}

__all__ = ["check_payload_controller", "check_pd_gains", "check_settling_time"]
