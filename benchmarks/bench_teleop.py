"""Teleoperation benchmarks: how well a jog step follows its command, and how fast the loop runs.

Accuracy: over seeded poses and stick commands, the angle between the tip's measured
displacement over one 50 ms step (PyBullet's tip link) and the commanded world direction, and the
measured speed against the commanded one (both against the second step's own command, from the
camera pose at its start; a step a limit shortened is not counted). Timing: one loop step
(resolved rate + 50 physics steps under the servo) against 50 bare ``stepSimulation`` calls in
the same run; the live preview render.
"""

import math

import numpy as np
import pybullet

from rcm_edu import RCMParams, RCMSim, camera_pose, jog
from rcm_edu import teleop as tp
from rcm_edu.camera import PinholeCamera
from rcm_edu.pictures import jpeg

from .harness import Row, accuracy_row, timing_row

P = RCMParams()
POSES = 40


def accuracy_rows() -> list[Row]:
    rng = np.random.default_rng(7)
    lim = P.limits
    angles, speed_errors = [], []
    with RCMSim(P, camera=PinholeCamera.from_spec(tp.PREVIEW)) as sim:
        stepper = jog.JogStepper(sim)
        n = 0
        while n < POSES:
            # Away from the vertical needle (damping on) and the table: where the tip should follow exactly.
            q0 = rng.uniform(lim[:, 0] + [0.2, 0.2, 0.05], lim[:, 1] - [0.2, 0.05, 0.05])
            if np.cos(q0[1]) * q0[2] < jog.DAMPING_THRESHOLD or sim.params.l1 + q0[2] * np.sin(q0[1]) < 0.03:
                continue
            sim.reset(q0)
            u = jog.limit_norm(rng.uniform(-1, 1, 3))
            v = jog.camera_velocity(u, camera_pose(q0, P), tp.DEFAULT_SPEED)
            first = stepper.step(v, tp.TICK)  # the first step: from rest, the servo's start-up included
            before = sim.tip_position()
            v2 = jog.camera_velocity(u, camera_pose(first.q_ref, P), tp.DEFAULT_SPEED)  # the second step's command
            if stepper.step(v2, tp.TICK).limited:  # a limit, the table or a target shortened it: not a tracking error
                continue
            moved = sim.tip_position() - before
            angles.append(math.degrees(math.acos(np.clip(moved @ v2 / (np.linalg.norm(moved) * np.linalg.norm(v2)),
                                                         -1, 1))))
            speed_errors.append(abs(np.linalg.norm(moved) / tp.TICK - np.linalg.norm(v2)))
            n += 1
    group = "teleop: one 50 ms jog step"
    return [
        accuracy_row(group, "tip direction against the commanded one", angles, unit_scale=1.0, unit="deg",
                     note=f"{POSES} seeded poses off the singular set; tip from PyBullet's tip link"),
        accuracy_row(group, "tip speed against the commanded one", speed_errors, unit_scale=1e3, unit="mm/s",
                     note=f"commanded {1e3 * tp.DEFAULT_SPEED:.0f} mm/s times |u|"),
    ]


def timing_rows() -> list[Row]:
    with RCMSim(P, camera=PinholeCamera.from_spec(tp.PREVIEW)) as sim:
        stepper = jog.JogStepper(sim)
        v = np.array([0.0, 0.01, 0.0])
        sign = [1.0]

        def jog_step():
            sign[0] = -sign[0]  # back and forth: stays in the workspace
            stepper.step(sign[0] * v, tp.TICK)

        def bare():
            for _ in range(int(round(tp.TICK / 1e-3))):
                pybullet.stepSimulation(physicsClientId=sim.client)

        def preview():  # what the teleop's preview does after every step
            return jpeg(sim.render(tp.PREVIEW).rgb, quality=85)

        rows = [timing_row("teleop: loop", "one jog step (resolved rate + 50 physics steps, 50 ms simulated)",
                           jog_step, "50 bare stepSimulation calls", bare, unit_scale=1e3, unit="ms", repeat=15,
                           number=5, note="the live loop's budget is 50 ms of wall time per step")]
        rows.append(timing_row("teleop: loop", "preview render (320x180 TinyRenderer + JPEG)", preview,
                               "one jog step", jog_step, unit_scale=1e3, unit="ms", repeat=7, number=3))
    return rows


def rows() -> list[Row]:
    return accuracy_rows() + timing_rows()
