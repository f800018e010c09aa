"""Teleoperation: drive the needle tip with a gamepad, the keyboard or on-screen buttons (the panel and its loop).

The seed's Xbox-joystick option, for a notebook: the gamepad is on the student's side, in the
browser, read by an ``ipywidgets.Controller`` (the browser's Gamepad API, "standard" mapping);
the kernel turns stick deflections into a tip velocity and the tip velocity into joint rates
through the Jacobian of ``notebooks/02_ik.ipynb``. Introduced in ``notebooks/04b_teleop.ipynb``.

The maths has no widgets and lives in :mod:`rcm_edu.jog`: the input clean-up and the camera-view
mapping, damped least squares near the vertical needle, and :class:`rcm_edu.jog.JogStepper`, which
moves the robot one step (limits, clearance) and returns a :class:`rcm_edu.jog.JogResult`. This
module is the panel around it: the widgets, the gamepad and keyboard input, and the loop.

Inputs
------
Gamepad "standard" mapping: the left stick (axes 0, 1) moves the tip in the image plane; right
moves it toward what the image shows on its right, up (axis 1 = -1) toward the image's top; the
right trigger (button 7, 0..1) inserts (along the needle), the left trigger (button 6) retracts, the
right stick's vertical (axis 3) does the same, up = insert; button 0 (A): home; button 3 (Y):
switch between tip (Cartesian) and joint jogging.

Joint jogging uses the same ``u = (right, down, in)``: ``qd = (-u_right w1, -u_down w2, u_in w3)``
with ``w = JOINT_SPEEDS``, signs chosen so a stick direction moves the tip the same way in both
modes at the home pose (image right is -theta1, image up is +theta2).

Keyboard fallback (:class:`Teleop`'s key pad, via ipyevents; hover it; :meth:`Teleop.press` and
:meth:`Teleop.release` from code): arrow keys = left stick, W / S (or PageUp / PageDown) = insert /
retract, H = home, M = mode. The on-screen buttons jog for :data:`NUDGE_TIME` of simulated time
each click, and clicks add up. All three go through the same velocity command.

The loop
--------
A held stick sends no new widget messages, so a task on the kernel's asyncio event loop (not a
thread racing PyBullet) advances the motion every :data:`TICK` s while any input is deflected,
one :meth:`Teleop.step` of ``TICK`` s of simulated time each; when everything is released or
the gamepad disconnects it runs one last segment at zero velocity (the robot stops where the
reference is, no jump) and ends. A step that took longer (a render) is followed by steps back to
back until the simulated time has caught up with the wall clock (:data:`CATCH_UP_LIMIT`), so a held
input moves the tip about as far as its hold time says; a button click jogs its
:data:`NUDGE_TIME` of simulated time whatever the wall time.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import deque
from collections.abc import Callable

import ipywidgets as widgets
import numpy as np

from .camera import PinholeCamera
from .errors import ClosedError, InputTypeError
from .jog import SPEED_LIMIT, JogResult, JogStepper, camera_velocity, check_dt, clean_axis, gamepad_input, limit_norm
from .kinematics import axis_distance_to_remote_centre, camera_pose
from .params import CameraSpec, RCMParams
from .pictures import jpeg
from .sim import CONTROL_TIME_STEP, RCMSim
from .validation import as_vector, choice, describe, flag, instance, real

#: The tip speed at full deflection unless the student sets another, m/s.
DEFAULT_SPEED = 0.02
#: Joint rates at full deflection in joint jogging (rad/s, rad/s, m/s).
JOINT_SPEEDS = (0.25, 0.25, 0.02)
#: Simulated (and, live, wall-clock) time per step of the jogging loop, s.
TICK = 0.05
#: How long one click of an on-screen button jogs, s of simulated time.
NUDGE_TIME = 0.25
#: At most this much button jogging waits its turn, s of simulated time (8 clicks); a click beyond it is ignored.
NUDGE_QUEUE_LIMIT = 2.0
#: A key with no keydown (auto-repeat) for this long (s, wall clock) counts as released.
KEY_TIMEOUT = 1.0
#: When a step took long (a render on a busy machine), the live loop runs its next steps back to back until
#: the simulated time has caught up with the wall clock; it stays at most this far behind (s): a longer
#: stall of the kernel is not made up for.
CATCH_UP_LIMIT = 0.5
#: Keyboard keys (``KeyboardEvent.key``) and the input ``u = (right, down, in)`` each gives.
KEYMAP = {
    "ArrowRight": (1.0, 0.0, 0.0), "ArrowLeft": (-1.0, 0.0, 0.0),
    "ArrowDown": (0.0, 1.0, 0.0), "ArrowUp": (0.0, -1.0, 0.0),
    "w": (0.0, 0.0, 1.0), "W": (0.0, 0.0, 1.0), "PageUp": (0.0, 0.0, 1.0),
    "s": (0.0, 0.0, -1.0), "S": (0.0, 0.0, -1.0), "PageDown": (0.0, 0.0, -1.0),
}
#: The camera the live preview renders (small, so it keeps up with the loop).
PREVIEW = CameraSpec(320, 180)


class _Inputs:
    """What the student holds, as one normalised command ``u = (right, down, in)`` per loop step. No widgets.

    The jog keys held (each with the wall time of its last keydown: a key with no keydown for
    :data:`KEY_TIMEOUT` s counts as released, its keyup lost), the button clicks waiting their turn
    (each jogs :data:`NUDGE_TIME` s of simulated time) and a latch set by a pause (:func:`attach`):
    after it, input held through the pause is ignored until it has read zero once, while a new press
    or a click counts at once. :class:`Teleop` feeds it from its key pad, buttons and gamepad.
    """

    def __init__(self):
        self.keys: dict[str, float] = {}
        self.nudges: deque[tuple[np.ndarray, float]] = deque()  # button clicks: (u, simulated time left)
        self.await_release = False

    def press(self, key: str, repeat: bool = False) -> None:
        """A keydown of a :data:`KEYMAP` key; ``repeat`` (the browser's auto-repeat) does not lift the latch."""
        self.keys[key] = _wall_clock()
        if not repeat:  # a new press, not a key held through a pause: it counts
            self.await_release = False

    def release(self, key: str | None = None) -> None:
        """A keyup; None releases every key."""
        if key is None:
            self.keys.clear()
        else:
            self.keys.pop(key, None)

    def nudge(self, u: np.ndarray) -> str:
        """Queue a click jogging ``u`` for :data:`NUDGE_TIME` s; "" or, beyond :data:`NUDGE_QUEUE_LIMIT`, why not."""
        waiting = sum(left for _, left in self.nudges)
        if waiting + NUDGE_TIME > NUDGE_QUEUE_LIMIT + 1e-9:
            return f"click ignored: {waiting:.2f} s of button jogging still to go"
        self.nudges.append((u, NUDGE_TIME))
        return ""

    def held(self, pad) -> np.ndarray:
        """The gamepad's command ``pad`` plus the held keys', before clipping (expired keys are dropped)."""
        u = np.array(pad, dtype=float)
        now = _wall_clock()
        for key, pressed_at in list(self.keys.items()):
            if now - pressed_at > KEY_TIMEOUT:
                del self.keys[key]
            else:
                u += KEYMAP[key]
        return u

    def with_nudge(self, held: np.ndarray) -> np.ndarray:
        """``held`` plus the first waiting click's command, clipped to [-1, 1] and to norm 1."""
        return limit_norm(np.clip(held + (self.nudges[0][0] if self.nudges else 0.0), -1.0, 1.0))

    def take(self, held: np.ndarray, dt: float) -> tuple[np.ndarray, float]:
        """The command for the next step of ``dt`` s and that step's length: the latch applied to ``held``, the
        first click added and its time used up (a step ends with its click, so a click jogs exactly its time)."""
        if self.await_release:  # after a pause, inputs held through it count only once released
            if np.any(held != 0.0):  # still held: ignored, but a click (new input) jogs all the same
                held = np.zeros(3)
            else:
                self.await_release = False
        u = self.with_nudge(held)
        if self.nudges:
            u_click, left = self.nudges.popleft()
            dt = max(min(dt, left), CONTROL_TIME_STEP)
            if left - dt > 1e-9:
                self.nudges.appendleft((u_click, left - dt))
        return u, dt

    def clear(self) -> None:
        """Forget the held keys and the waiting clicks."""
        self.keys.clear()
        self.nudges.clear()

    def pause(self) -> None:
        """Another motion owns the robot: forget the keys and clicks and set the latch."""
        self.clear()
        self.await_release = True


class _TickLoop:
    """Call ``step()`` every ``period()`` s of the running event loop's clock while it returns True: an asyncio task.

    A step that took longer is followed by steps back to back until the loop has caught up with the
    clock, at most :data:`CATCH_UP_LIMIT` s behind. An exception in ``step`` ends the loop and goes to
    ``on_error(exc)``: the UI never dies of it.
    """

    def __init__(self, step: Callable[[], bool], period: Callable[[], float], on_error: Callable[[Exception], None]):
        self._step, self._period, self._on_error = step, period, on_error
        self._task: asyncio.Task | None = None

    @property
    def running(self) -> bool:
        """Whether the task runs."""
        return self._task is not None and not self._task.done()

    def wake(self) -> bool:
        """Start the task on the running event loop unless it runs; False when no event loop runs."""
        if self.running:
            return True
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            return False
        self._task = loop.create_task(self._drive())
        return True

    def cancel(self) -> None:
        """Cancel the task (a step in progress finishes first: steps are synchronous)."""
        if self.running:
            self._task.cancel()

    async def _drive(self) -> None:
        loop = asyncio.get_running_loop()
        next_time = loop.time()
        while True:
            try:
                moving = self._step()
            except Exception as exc:  # never let the UI die: stop, say why
                self._on_error(exc)
                return
            if not moving:
                return
            next_time = max(next_time + self._period(), loop.time() - CATCH_UP_LIMIT)
            await asyncio.sleep(max(0.0, next_time - loop.time()))


class Teleop:
    """Jog the robot of ``sim`` with a gamepad, the keyboard or on-screen buttons (resolved-rate control).

    Parameters
    ----------
    sim : rcm_edu.RCMSim
        The simulated robot; every motion runs under its physics and controller, in simulated time.
    viewer : rcm_edu.Viewer, optional
        A meshcat view that follows the motion (shown in :attr:`widget`).
    servo : rcm_edu.control.Controller, optional
        Tracks the integrated joint reference (see :class:`rcm_edu.jog.JogStepper`); default PyBullet's servo.
    speed : float
        Tip speed at full deflection, m/s, at most :data:`rcm_edu.jog.SPEED_LIMIT`.
    tick : float
        Time per loop step, s (simulated; the live loop also waits about this long).
    preview : CameraSpec or None
        The eye-in-hand image shown in :attr:`widget` (None: no image, e.g. when an app shows its own).
    blocked : callable, optional
        Asked before every step; a non-empty string (the reason) means another motion owns the
        robot: the step moves nothing, drops the held inputs' motion and says why (see :func:`attach`).

    Attributes
    ----------
    stepper : rcm_edu.jog.JogStepper
        The resolved-rate stepper that moves the robot (its reference, servo and way home).
    widget, panel : ipywidgets.VBox
        The views (preview image, 3-D view) above the panel; the panel alone (an app shows it under its own).
    controller : ipywidgets.Controller
        The gamepad read (index 0); displayed in :attr:`panel`, where the browser polls it.
    mode_switch, speed_slider, keypad, buttons, home_button, status, image : ipywidgets widgets
        The panel's controls, its status line and the preview image (None without a preview).
    note : str
        The last limit note ("theta2 stopped at its lower limit -90.0 deg"), "" when nothing limits.
    last : rcm_edu.jog.JogResult or None
        The last step commanded.

    >>> from rcm_edu import RCMSim, tip_position
    >>> with RCMSim() as sim:
    ...     teleop = Teleop(sim, preview=None)
    ...     q = teleop.command([0.0, 0.0, -0.01], 0.1)   # 1 mm straight down, world frame
    ...     round(1e3 * float(sim.tip_position()[2] - tip_position(sim.params.home)[2]), 2)
    -1.0
    """

    def __init__(self, sim, viewer=None, *, servo=None, speed: float = DEFAULT_SPEED, tick: float = TICK,
                 preview: CameraSpec | None = PREVIEW, blocked: Callable[[], str | None] | None = None):
        where = "Teleop"
        instance(sim, RCMSim, "sim", where)
        if viewer is not None and not callable(getattr(viewer, "show", None)):
            raise InputTypeError(f"{where}: viewer must be a rcm_edu.Viewer or None, got {type(viewer).__name__}")
        self.stepper = JogStepper(sim, servo=servo, blocked=blocked)  # it checks servo and blocked
        self.viewer = viewer
        self.speed = real(speed, "speed", where, low=0.0, high=SPEED_LIMIT, low_open=True, unit="m/s")
        self.tick = real(tick, "tick", where, low=1e-3, high=0.5, unit="s")
        instance(preview, (CameraSpec, type(None)), "preview", where)
        self._closed = False
        self._mode = "tip"
        self.note = ""
        self.input_note = ""
        self.last: JogResult | None = None
        self._moving = False
        self._inputs = _Inputs()
        self._loop = _TickLoop(self.step, lambda: self.tick, self._on_loop_error)
        self._listeners: list[Callable[[Teleop], None]] = []
        self._controls = controls = _Controls(self, preview)
        self.controller, self.mode_switch, self.speed_slider, self.keypad = (
            controls.controller, controls.mode_switch, controls.speed_slider, controls.keypad)
        self.buttons, self.home_button, self.status, self.image, self.panel, self.widget = (
            controls.buttons, controls.home_button, controls.status, controls.image, controls.panel, controls.widget)
        controls.show_state()

    @property
    def sim(self) -> RCMSim:
        """The simulated robot jogged; after :meth:`follow` (as :func:`attach` does), always the getter's sim."""
        return self.stepper.sim

    @sim.setter
    def sim(self, sim) -> None:
        self.stepper.sim = instance(sim, RCMSim, "sim", "Teleop.sim")

    @property
    def params(self) -> RCMParams:
        """The jogged robot's parameters (its joint limits and home pose)."""
        return self.stepper.params

    def follow(self, getter: Callable[[], RCMSim]) -> None:
        """Jog ``getter()`` from now on, asked at every step, command and home (e.g. ``lambda: app.sim``, so an app
        that builds a new world keeps its teleop): :meth:`rcm_edu.jog.JogStepper.follow`."""
        self._check_open()
        self.stepper.follow(getter)

    # -- commands: one step of the stepper each ----------------------------------------------

    def command(self, v_tip, dt: float) -> np.ndarray:
        """Move the tip with world-frame velocity ``v_tip`` (m/s) for ``dt`` s of simulated time; return q.

        One step of :meth:`rcm_edu.jog.JogStepper.step` (resolved rate within every limit); :attr:`last` is
        its :class:`~rcm_edu.jog.JogResult`, :attr:`note` its message. Returns the measured ``q`` (rad, rad, m).
        Raises :class:`~rcm_edu.errors.InputError` for a bad ``v_tip`` or a ``dt`` outside [0.001, 1] s.
        """
        self._check_open()
        v, dt = as_vector(v_tip, "v_tip", where="Teleop.command"), check_dt(dt, "Teleop.command")
        return self._record(self.stepper.step(v, dt))

    def command_joints(self, qd, dt: float) -> np.ndarray:
        """Jog the joints at rates ``qd`` (rad/s, rad/s, m/s) for ``dt`` s of simulated time; return q.

        The same limits as :meth:`command` (joint rates, joint limits, the table); no Jacobian.
        """
        self._check_open()
        qd, dt = as_vector(qd, "qd", where="Teleop.command_joints"), check_dt(dt, "Teleop.command_joints")
        return self._record(self.stepper.step_joints(qd, dt))

    def _record(self, result: JogResult) -> np.ndarray:
        self.last, self.note = result, result.message
        return result.q

    def joint_rates(self, u) -> np.ndarray:
        """Joint jogging: ``qd = (-u_right w1, -u_down w2, u_in w3)`` (rad/s, rad/s, m/s), ``w = JOINT_SPEEDS``."""
        u = as_vector(u, "u", where="Teleop.joint_rates")
        return np.array([-u[0], -u[1], u[2]]) * np.array(JOINT_SPEEDS)

    def plan_home(self):
        """The quintic joint trajectory from the reference to ``params.home`` within a tenth of the motors'
        speeds and the sim's acceleration limits; the loop (or :meth:`home`) plays it."""
        self._check_open()
        return self.stepper.plan_home()

    def home(self) -> np.ndarray:
        """Go home now, under physics (the whole quintic of :meth:`plan_home`); return the measured q."""
        self._check_open()
        self.note = self.stepper.home(self.tick).message
        self._refresh()
        return self.sim.q

    def start_home(self) -> None:
        """Plan the way home (:meth:`plan_home`) and let the loop play it, a tick at a time (button, A, H)."""
        self.plan_home()
        self.wake()

    # -- inputs ------------------------------------------------------------------------------

    @property
    def mode(self) -> str:
        """``"tip"`` (Cartesian, the camera's view) or ``"joints"``; the panel's switch shows it."""
        return self._mode

    @mode.setter
    def mode(self, mode) -> None:
        self._check_open()
        self._mode = choice(mode, ("tip", "joints"), "mode", "Teleop.mode")
        self._controls.show_mode()

    def press(self, key: str, repeat: bool = False) -> None:
        """A key pressed (``KeyboardEvent.key``): a jog key of :data:`KEYMAP` jogs while held, H goes home, M
        switches :attr:`mode`; other keys are ignored. ``repeat``: the browser's auto-repeat of a held key,
        which keeps it held but, after a pause (:func:`attach`), does not count as pressed anew.

        A key with no keydown for :data:`KEY_TIMEOUT` s counts as released (its keyup was lost)."""
        self._check_open()
        instance(key, str, "key", "Teleop.press")
        repeat = flag(repeat, "repeat", "Teleop.press")
        if key in KEYMAP:
            self._inputs.press(key, repeat)
            self.wake()
        elif key in ("h", "H") and not repeat:
            self.start_home()
        elif key in ("m", "M") and not repeat:
            self.mode = "joints" if self.mode == "tip" else "tip"

    def release(self, key: str | None = None) -> None:
        """A key released (``KeyboardEvent.key``); None releases every key (the pointer left the key pad)."""
        self._check_open()
        self._inputs.release(None if key is None else instance(key, str, "key", "Teleop.release"))

    def nudge(self, u) -> None:
        """Jog with the command ``u = (right, down, in)`` for :data:`NUDGE_TIME` s of simulated time (a button).

        Clicks add up, in order: each waits for the ones before it, so n clicks of one button jog
        ``n * NUDGE_TIME * speed`` however long the loop's steps take in wall time. At most
        :data:`NUDGE_QUEUE_LIMIT` s wait; a click beyond that is ignored and :attr:`note` says so.
        """
        self._check_open()
        ignored = self._inputs.nudge(limit_norm(np.clip(as_vector(u, "u", where="Teleop.nudge"), -1, 1)))
        if ignored:
            self.note = ignored
            self._controls.show_state(render=False)
        else:
            self.wake()

    def input(self) -> np.ndarray:
        """The normalised command ``u = (right, down, in)`` from the gamepad, the held keys and a nudge."""
        self._check_open()
        return self._inputs.with_nudge(self._held_input())

    def _held_input(self) -> np.ndarray:
        """The gamepad's command (bad values cleaned, :attr:`input_note` says which) plus the held keys'."""
        pad, note = self._controls.pad_command()
        if note is not None:
            self.input_note = note
        return self._inputs.held(pad)

    # -- the jogging loop ----------------------------------------------------------------------

    def step(self, dt: float | None = None) -> bool:
        """One step of the jogging loop (``dt`` s of simulated time, default :attr:`tick`); True while moving.

        Reads :meth:`input`; plays a planned home motion (any input cancels it), or jogs in :attr:`mode`,
        or, just after everything was released, runs one segment at zero velocity so the robot comes to
        rest; then updates the views. While ``blocked`` gives a reason it moves nothing and forgets the
        held keys; afterwards input is ignored until it has read zero once, unless it is new: a button
        click or a key pressed anew (not its auto-repeat).
        """
        self._check_open()
        dt = check_dt(self.tick if dt is None else dt, "Teleop.step")
        reason = self.stepper.pause_reason()
        if reason:  # another motion owns the robot: no physics here, nothing to resume
            self._moving = False
            self.stepper.cancel_home()
            self._inputs.pause()
            self.note = f"jogging paused: {reason}"
            self._controls.show_state(render=False)
            return False
        u, dt = self._inputs.take(self._held_input(), dt)
        active = bool(np.any(u != 0.0))
        if self.stepper.homing and not active:
            self.note = self.stepper.play_home(dt).message or self.note  # "home" once arrived
            moved = True
        elif active:
            self.stepper.cancel_home()
            if self.mode == "tip":
                self.command(camera_velocity(u, camera_pose(self.stepper.reference(), self.params), self.speed), dt)
            else:
                self.command_joints(self.joint_rates(u), dt)
            self._moving = moved = True
        elif self._moving:  # everything released: one segment at zero velocity, the robot comes to rest
            self.command_joints(np.zeros(3), dt)
            self._moving = moved = False
        else:
            return False
        self._refresh()
        return moved

    @property
    def moving(self) -> bool:
        """Whether the last loop step jogged (or played the home motion): the robot is under way."""
        return self._moving or self.stepper.homing

    @property
    def running(self) -> bool:
        """Whether the loop task runs on the event loop (started by :meth:`wake`, it ends when the robot rests)."""
        return self._loop.running

    def stop(self) -> None:
        """Forget every input (keys, nudge, a planned home motion); the loop stops the robot and ends."""
        self._inputs.clear()
        self.stepper.cancel_home()

    def wake(self) -> None:
        """Start the loop task on the running event loop (the kernel's) unless it already runs."""
        self._check_open()
        if not self._loop.wake():
            self.input_note = "no running event loop: call step() to move"

    def _on_loop_error(self, exc: Exception) -> None:
        self.stop()
        self.note = f"stopped: {type(exc).__name__}: {exc}"
        self._refresh()

    # -- views and listeners -----------------------------------------------------------------

    def on_motion(self, callback: Callable[[Teleop], None]) -> None:
        """Call ``callback(teleop)`` after every step that moved the robot (e.g. an app redraws its image)."""
        self._check_open()
        if not callable(callback):
            raise InputTypeError(f"Teleop.on_motion: callback must be callable, got {type(callback).__name__}")
        self._listeners.append(callback)

    def _refresh(self) -> None:
        """Show the robot's new state (the 3-D view, the preview, the status line), then call the listeners."""
        self._controls.show_state(viewer=True)
        for callback in self._listeners:
            callback(self)

    def _check_open(self) -> None:
        if self._closed:
            raise ClosedError("this Teleop is closed: make a new one (rcm_edu.teleop.attach for an app)")

    def close(self) -> None:
        """Stop jogging and cancel the loop task (the sim and viewer stay the caller's). Idempotent; afterwards
        every method but :meth:`stop` and :meth:`close` raises :class:`~rcm_edu.errors.ClosedError`."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        self._loop.cancel()
        self._controls.close()


class _Controls:
    """The widgets of a :class:`Teleop`'s panel, wired to its public methods: the gamepad (``ipywidgets.Controller``,
    A = home, Y = mode), the mode switch, the speed slider, the key pad (ipyevents), the jog and home buttons, the
    status line, and the views (the preview image, the 3-D view) above them."""

    def __init__(self, teleop: Teleop, preview: CameraSpec | None):
        import ipyevents

        self.teleop = teleop
        self._preview = None if preview is None else PinholeCamera.from_spec(preview)
        self._watched: list = []
        self.controller = widgets.Controller(index=0)
        self.controller.observe(self._on_pad_layout, names=["axes", "buttons"])
        self.controller.observe(self._on_pad_connected, names=["connected"])
        self.mode_switch = widgets.ToggleButtons(options=[("tip (camera view)", "tip"), ("joints", "joints")],
                                                 value="tip", description="jog")
        self.mode_switch.observe(lambda change: setattr(teleop, "mode", change["new"]), names="value")
        self.speed_slider = widgets.FloatSlider(value=1e3 * teleop.speed, min=1.0, max=1e3 * SPEED_LIMIT, step=1.0,
                                                description="mm/s", continuous_update=False)
        self.speed_slider.observe(lambda change: setattr(teleop, "speed", 1e-3 * change["new"]), names="value")
        self.keypad = widgets.HTML(
            '<div style="padding:6px;border:1px dashed #888;text-align:center">'
            "keyboard: hover here, then arrows = tip in the image, W/S = insert/retract, H = home, M = mode</div>"
        )
        self._key_events = ipyevents.Event(source=self.keypad, watched_events=["keydown", "keyup", "mouseleave"])
        self._key_events.on_dom_event(self._on_key)
        buttons = []
        for label, u in (("\u2190", (-1, 0, 0)), ("\u2192", (1, 0, 0)), ("\u2191", (0, -1, 0)),
                         ("\u2193", (0, 1, 0)), ("insert", (0, 0, 1)), ("retract", (0, 0, -1))):
            b = widgets.Button(description=label, layout=widgets.Layout(width="70px"))
            b.on_click(lambda _b, u=u: teleop.nudge(u))
            buttons.append(b)
        self.home_button = widgets.Button(description="home", button_style="info", layout=widgets.Layout(width="70px"))
        self.home_button.on_click(lambda _b: teleop.start_home())
        self.buttons = widgets.HBox([*buttons, self.home_button])
        self.status = widgets.HTML()
        self.panel = widgets.VBox([self.controller, self.mode_switch, self.speed_slider, self.keypad, self.buttons,
                                   self.status])
        views, self.image = [], None
        if preview is not None:
            self.image = widgets.Image(format="jpeg", layout=widgets.Layout(width=f"{2 * preview.width}px"))
            views.append(self.image)
        if teleop.viewer is not None:
            size = preview or PREVIEW  # the 3-D view as wide as the image beside it
            if teleop.viewer.widget is not None:  # the viewer's own widget, at the viewer's height: it may show
                # elsewhere too (the click app's, when attached), so the panel neither resizes nor closes it
                views.append(widgets.VBox([teleop.viewer.widget], layout=widgets.Layout(width=f"{2 * size.width}px")))
            else:
                views.append(widgets.HTML(f'<iframe src="{teleop.viewer.url}" width="{2 * size.width}" '
                                          f'height="{2 * size.height}" style="border:0"></iframe>'))
        self.widget = widgets.VBox([widgets.HBox(views), self.panel]) if views else self.panel
        boxes = [self.widget, self.panel, self.buttons, *self.buttons.children, *views]
        self._owned = [self._key_events, self.controller, self.mode_switch, self.speed_slider, self.keypad,
                       self.status, *boxes]

    def pad_command(self) -> tuple[np.ndarray, str | None]:
        """The gamepad's command ``u`` (:func:`rcm_edu.jog.gamepad_input`) and a note naming an axis whose bad value
        was cleaned ("" if none); zeros and None when no pad is connected."""
        ctrl = self.controller
        if not ctrl.connected:
            return np.zeros(3), None
        axes = [a.value for a in ctrl.axes]
        bad = [i for i, x in enumerate(axes) if not (isinstance(x, (int, float)) and -1 <= x <= 1)]
        note = f"gamepad axis {bad[0]} sent {axes[bad[0]]!r}: cleaned" if bad else ""
        return gamepad_input(axes, [b.value for b in ctrl.buttons]), note

    def show_state(self, render: bool = True, viewer: bool = False) -> None:
        """The status line from the robot's current state; ``render``: the preview too, ``viewer``: the 3-D view."""
        t = self.teleop
        q = np.clip(t.sim.q, t.params.limits[:, 0], t.params.limits[:, 1])  # PyBullet's may pass a limit by microns
        if viewer and t.viewer is not None:
            t.viewer.show(q)
        if render and self._preview is not None:
            self.image.value = jpeg(t.sim.render(self._preview).rgb, quality=85)
        self.status.value = _status_line(t.sim, q, t.mode, t.moving, t.note, t.input_note)

    def show_mode(self) -> None:
        """The mode switch and the status line after a change of :attr:`Teleop.mode`."""
        if self.mode_switch.value != self.teleop.mode:
            self.mode_switch.value = self.teleop.mode
        self.show_state(render=False)

    def _toggle_mode(self) -> None:
        self.teleop.mode = "joints" if self.teleop.mode == "tip" else "tip"

    def _on_key(self, event: dict) -> None:
        kind, key = event.get("type"), event.get("key")
        if kind == "mouseleave":  # the pointer left the key pad: its keyups will not come
            self.teleop.release()
        elif kind == "keydown" and isinstance(key, str):
            self.teleop.press(key, repeat=bool(event.get("repeat")))
        elif kind == "keyup" and isinstance(key, str):
            self.teleop.release(key)

    def _on_pad_layout(self, change) -> None:
        for widget, handler in self._watched:
            widget.unobserve(handler, names="value")
        self._watched = []
        for axis in self.controller.axes:
            axis.observe(self._on_pad_value, names="value")
            self._watched.append((axis, self._on_pad_value))
        for i, button in enumerate(self.controller.buttons):
            handler = self._on_pad_value if i not in (0, 3) else (lambda change, i=i: self._on_pad_button(i, change))
            button.observe(handler, names="value")
            self._watched.append((button, handler))
        self.teleop.wake()

    def _on_pad_value(self, change) -> None:
        if self.controller.connected:
            self.teleop.wake()

    def _on_pad_button(self, index: int, change) -> None:
        pressed = clean_axis(change["new"], 0, 1) > 0.5 >= clean_axis(change["old"], 0, 1)
        if not (self.controller.connected and pressed):
            return
        if index == 0:
            self.teleop.start_home()
        else:
            self._toggle_mode()

    def _on_pad_connected(self, change) -> None:
        if change["new"]:
            self.teleop.wake()
        # disconnected: the teleop's input now reads zeros, so a running loop stops the robot and ends

    def close(self) -> None:
        for widget, handler in self._watched:
            widget.unobserve(handler, names="value")
        self._watched = []
        for widget in self._owned:
            widget.close()


def _status_line(sim: RCMSim, q, mode: str, moving: bool, note: str = "", input_note: str = "") -> str:
    """The teleop's status line: ``q`` (shown clipped) and, measured in PyBullet, the tip link and its axis's
    distance to the remote centre (not ``fk(q)``, where that distance is 0 by construction).

    Its ``rcm-teleop-state`` span carries ``data-state`` (q, then the tip, SI units), ``data-rcm`` (m) and
    ``data-moving`` for tests and browsers; ``note`` (a limit, or "jogging paused: ...") and ``input_note``
    (a bad gamepad value) follow it.
    """
    T_tip = sim.link_pose(sim.tip_link)
    tip = T_tip[:3, 3]
    rcm = float(axis_distance_to_remote_centre(T_tip, sim.params))
    shown = note if note.startswith("jogging paused") else f"limit: {note}"
    note_html = f'<br><span style="color:#c60">{shown}</span>' if note and note != "home" else ""
    warn = f'<br><span style="color:#c00">{input_note}</span>' if input_note else ""
    data = " ".join(f"{x:.9g}" for x in (*q, *tip))
    return (
        f'<span class="rcm-teleop-state" data-state="{data}" data-rcm="{rcm:.3g}" data-moving="{int(moving)}">'
        f"mode <b>{mode}</b> &middot; q = ({math.degrees(q[0]):.1f}&deg;, {math.degrees(q[1]):.1f}&deg;, "
        f"{1e3 * q[2]:.1f} mm) &middot; tip = ({1e3 * tip[0]:.1f}, {1e3 * tip[1]:.1f}, {1e3 * tip[2]:.1f}) mm"
        f" &middot; needle to remote centre {1e3 * rcm:.1e} mm</span>{note_html}{warn}"
    )


#: While jogging inside an app, its camera image is re-rendered once this much wall time (s) has passed since
#: the last render ended (a full-size TinyRenderer frame takes 0.2 to 0.5 s); always once the robot has stopped.
FOLLOW_PERIOD = 0.3


def _wall_clock() -> float:
    """Wall time, s: the running event loop's clock (the kernel's), else ``time.monotonic()``."""
    try:
        return asyncio.get_running_loop().time()
    except RuntimeError:
        return time.monotonic()


def attach(app, **kwargs) -> Teleop:
    """A teleop panel inside a click app's widget (:class:`rcm_edu.ClickApp`), sharing its robot.

    The policy: **a click cancels jogging.** While the app moves the needle to a click (``app.busy``)
    every loop step of the teleop moves nothing and says why; held keys are forgotten and a stick held
    through the click's motion does not resume by itself, not even when it jitters or a key repeats
    (the input must read zero once: release and push again), so the two never fight over the motors;
    a jog button clicked or a key pressed after the motion jogs at once. Between clicks the teleop jogs
    ``app.sim`` (followed to a new sim when the app replaces it), the 3-D view follows every step, and
    the app's camera image (the frame a click is measured on) is re-rendered :data:`FOLLOW_PERIOD` s
    after its last render while moving and once when the robot stops.

    ``app`` needs ``sim``, ``viewer``, ``busy``, ``refresh()`` and ``add_panel()``;
    ``kwargs`` go to :class:`Teleop`. Returns the teleop.
    """
    missing = [name for name in ("sim", "viewer", "busy", "refresh", "add_panel") if not hasattr(app, name)]
    if missing:
        raise InputTypeError(f"attach: app must be a rcm_edu.ClickApp, got {describe(app)} (no {', '.join(missing)})")
    rendered = [-math.inf]

    def blocked() -> str | None:
        return "the needle is moving to a click" if app.busy else None

    def follow(t: Teleop) -> None:
        if not t.moving or _wall_clock() - rendered[0] >= FOLLOW_PERIOD:
            app.refresh()
            rendered[0] = _wall_clock()  # from the render's end: one that takes longer than the period leaves
            # time for the steps after it to catch up with the wall clock

    teleop = Teleop(app.sim, app.viewer, preview=None, blocked=blocked, **kwargs)
    teleop.follow(lambda: app.sim)  # every entry point (command, home, the buttons) drives the app's current sim
    teleop.on_motion(follow)
    app.add_panel(teleop)  # shown below the app, closed with it
    return teleop
