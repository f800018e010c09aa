"""Click-to-target: click a point in the camera image and the needle tip goes there, under physics.

:class:`ClickApp` is the interface the seed planned in PyQt, as ipywidgets: the eye-in-hand
camera image (RGB, depth or segmentation), the meshcat view of :class:`rcm_edu.viz.Viewer`, a
status panel and controls (home, new targets, speed, resolution). Introduced in
``notebooks/04_sim_click.ipynb``; ``make app`` serves it alone with Voilà (``apps/click_app.ipynb``).

The app is the widget shell around the headless pipeline of :mod:`rcm_edu.pipeline`:

1. the click's CSS position on the displayed image becomes an image pixel (:func:`css_to_pixel`);
2. :func:`~rcm_edu.pipeline.plan_click` reads it in the frame that was on screen
   (:attr:`ClickApp.frame`, not a new render): the camera point and world point (its metric depth,
   intrinsics and camera pose), ``ik(point, q_ref=current q)`` (the app's ``ik``, default
   :func:`rcm_edu.ik`), the line check and the approach's joint waypoints;
3. the needle retracts to :data:`APPROACH_DEPTH`, re-aims about the remote centre and inserts along
   its final line (:func:`approach_waypoints`), the waypoints run as joint values by
   :meth:`rcm_edu.RCMSim.move_joints_steps` under physics (computed torque at 1 kHz), the image and
   the 3-D view refreshing as it moves (:class:`~rcm_edu.pipeline.ClickSession`);
4. the tip (read from PyBullet) is compared with the clicked point.

Collisions: the app turns the robot's contacts with the table and targets off
(:meth:`RCMSim.set_robot_collisions`), so the needle neither pushes a target (targets are static
anyway) nor bounces off it, and its tip rests *on* the clicked surface. Instead of contacts the
approach keeps the needle out of the objects: with the tip retracted to a few centimetres below
the remote centre (far above every target) the needle re-aims, and the last leg is a pure insertion
along the line from the remote centre to the point, which is checked free of other objects first
(:meth:`RCMSim.scene_hit`); a blocked line is refused. A teleop attached to the app
(:func:`rcm_edu.teleop.attach`) casts the tip's path of every jog step against the targets the same
way and stops it :data:`rcm_edu.jog.SCENE_CLEARANCE` short of a surface.

The camera rides on the needle, so after a move it sees little more than the target reached.
While the needle rests, **look from home** (:meth:`ClickApp.look_from_home`) shows the frame the
camera would see from the home pose, the needle staying where it is; a click on that frame is
read from it (its depth and camera pose) like any other, so the next target can be any target.

A click while the needle moves is **refused** (a :class:`ClickResult` with ``ok=False`` says so;
click again once it stopped): the motion in progress is never replaced half-way. In a kernel the
click handler starts the motion as an asyncio task on the kernel's event loop, stepping physics in
chunks and yielding between them, so the page stays live; :meth:`ClickApp.click` runs the same
pipeline and returns when the move has ended.

**The frame a click reads** is :attr:`ClickApp.frame`, the full-resolution frame on screen: the camera's
at the robot's pose when it last came to rest (or, after look from home, the home pose's). A full
1280x720 TinyRenderer frame takes 0.2 to 0.4 s and holds the GIL, so where the page asks for one (the
end of a motion started in the page, the buttons and menus) it is rendered off the event loop, in a
:class:`~rcm_edu.render_worker.RenderWorker` process mirroring the sim's world and joints, and shown when it
arrives; meanwhile the page stays live, the image shows the last live preview, the status says the frame
is being rendered, and a click is **refused** (the preview is not a frame clicks are read from: click again
once the frame is shown). A frame that arrives after the robot has moved again is dropped and asked for
anew. The live previews of the page's motions come from the worker too, once it has booted (it starts with
the first motion or control used in the page). Where no worker can start, frames render on the loop as
before and the status panel says so. The methods a script calls (:meth:`ClickApp.click`,
:meth:`~ClickApp.refresh`, ...) render in the kernel and return once the frame is on screen.
"""

from __future__ import annotations

import asyncio
import html
import math
import time
from dataclasses import replace

import ipywidgets as widgets
import numpy as np
from ipyevents import Event

from . import kinematics
from .camera import PinholeCamera, world_to_camera
from .errors import ClosedError, InputError, InputTypeError
from .frame import Frame
from .params import CameraSpec
from .pictures import depth_image, jpeg, mark_pixel, render_from, segmentation_image
from .pipeline import (
    ClickPlan,
    ClickResult,
    ClickSession,
    check_speed,
    event_pixel,
    plan_fields,
)
from .query import RESOLUTIONS
from .render_worker import RenderWorker, WorkerError
from .sim import RCMSim
from .validation import check_image_size, describe, flag, instance, integer

__all__ = ["AIM_HINT", "LIVE_PERIOD", "PENDING_MESSAGE", "SPEEDS", "VIEWS", "ClickApp", "ClickView", "status_html"]

#: While the needle moves the camera image is a live preview of this size (px, width; the height keeps the
#: camera's aspect ratio), rendered after a physics chunk once :data:`LIVE_PERIOD` s of wall time have passed
#: since the last preview began; at rest the full-size frame, the one clicks are read from, is rendered once.
LIVE_WIDTH = 320
#: The shortest wall time between the starts of two live previews, s (at most 50 frames/s; the chunks of
#: :data:`rcm_edu.pipeline.CHUNK_STEPS` allow 40 at 1x).
LIVE_PERIOD = 0.02
#: The playback speeds offered: simulated seconds per wall second (inf: as fast as the machine goes).
SPEEDS = {"0.25×": 0.25, "0.5×": 0.5, "1× (real time)": 1.0, "fastest": math.inf}
VIEWS = ("RGB", "depth", "segmentation")
#: How long the app waits for a frame from its render worker before it stops the worker and renders in the
#: kernel, s (a 1280x720 frame takes 0.2 to 0.6 s on a busy 2-core machine): a worker that hangs never leaves the
#: page without a frame, or its clicks refused, for longer.
WORKER_TIMEOUT = 30.0
#: The refusal of a click while the full-resolution frame is being rendered (the image shows the live preview).
PENDING_MESSAGE = ("click refused: the camera's full-resolution frame is still being rendered (the image shows the "
                   "last live preview, which clicks are not read from); click again once it is shown")
#: The note beside the image: the camera rides on the needle, so after a move it sees what the needle reached.
AIM_HINT = ("The camera rides on the needle: after a move it sees only what the needle reached. To aim at another "
            "target, press <b>look from home</b> (the view from the home pose; the needle stays where it is and the "
            "next click is read from that view) or <b>home</b> (the needle goes back).")


class ClickApp:
    """The click-to-target app: the camera image, the 3-D view, a status panel and controls.

    Parameters
    ----------
    sim : RCMSim, optional
        The world to drive; default a new ``RCMSim(camera=camera, seed=seed)``. The app turns its
        robot's contacts with the scene off (see the module docstring).
    viewer : rcm_edu.Viewer or False, optional
        The 3-D view; default a new ``Viewer`` of the same robot, scene and camera. ``False``:
        no 3-D view (and no meshcat server), for scripts and tests.
    camera : PinholeCamera or CameraSpec, optional
        The camera of the sim the app makes (default 1280x720, as in the seed).
    seed : int
        The scene's seed when the app makes its own sim; "new targets" moves to the next seed.
    speed : float
        Playback speed, simulated seconds per wall second (``math.inf``: as fast as possible).
        It paces the display only: the physics and so the result of a click do not depend on it.
    live : bool
        Show a live preview of the camera (:data:`LIVE_WIDTH` px wide, at most every :data:`LIVE_PERIOD` s of
        wall time) and update the 3-D view while the needle moves. The final frame is rendered either way.
    ik : callable
        The inverse kinematics clicks are planned with (:func:`rcm_edu.pipeline.plan_click`),
        default :func:`rcm_edu.ik`: a student's IK with the same signature drives the app.
    worker : bool
        Render the full frames the page asks for in a :class:`~rcm_edu.render_worker.RenderWorker` process, off
        the event loop (:class:`CameraFrames`; started with the first motion or control used in a kernel). False,
        or where none can start: on the loop.
    camera_model : rcm_edu.pipeline.CameraModel, optional
        Read clicks through this model instead of the simulator's truth, e.g.
        ``rcm_edu.calibration.CalibratedCamera.from_result(estimate_camera(sim))``: the image of the
        imperfect camera, a robust measured depth, and in each result the honest tip error (``true_error``).
        Its frames are rendered on the loop (no worker: the worker renders the sim's own camera).

    Attributes
    ----------
    sim : RCMSim
    session : rcm_edu.pipeline.ClickSession
        The headless pipeline the app shows: its sim, frame, results and motion.
    frame : Frame
        The frame on screen: clicks are read from it. The camera's frame at the robot's pose, or
        after :meth:`look_from_home` the one from the home pose.
    widget : ipywidgets.VBox
        What a notebook displays; ``status`` its status panel (HTML).
    view : ClickView
        Its widgets (``view.image``, ``view.mode``, ``view.home_button``, ...) and what they show.
    results : collections.deque of ClickResult
        The last :data:`RESULTS_KEPT` clicks and home moves, refused ones included, oldest first.
    clicks : int
        How many clicks and home moves so far, refused ones included.
    frames : CameraFrames
        Where full frames come from: its ``pending`` frame, ``worker`` and ``note`` (why frames render on the loop).

    Examples
    --------
    >>> app = ClickApp(viewer=False, speed=math.inf, live=False)
    >>> result = app.click(-3, 10)
    >>> result.ok, result.message
    (False, 'pixel (-3, 10) is outside the 1280x720 image: click on the picture')
    >>> app.close()
    """

    def __init__(self, sim: RCMSim | None = None, viewer=None, *, camera=None, seed: int = 0, speed: float = 1.0,
                 live: bool = True, ik=kinematics.ik, worker: bool = True, camera_model=None):
        where = "ClickApp"
        instance(sim, (RCMSim, type(None)), "sim", where)
        if sim is not None and sim.closed:
            raise ClosedError(f"{where}: sim is a closed RCMSim: give an open one (or none)")
        if viewer is not None and viewer is not False and not callable(getattr(viewer, "show", None)):
            raise InputTypeError(f"{where}: viewer must be a rcm_edu.Viewer, None or False, got {describe(viewer)}")
        self.seed = integer(seed, "seed", where)
        speed = check_speed(speed, where)
        self.live = flag(live, "live", where)
        use_worker = flag(worker, "worker", where)
        if not callable(ik):
            raise InputTypeError(f"{where}: ik must be a function like rcm_edu.ik, got {describe(ik)}")
        self._closed = False
        self._own_sim = sim is None
        sim = RCMSim(camera=camera, seed=seed) if sim is None else sim
        sim.set_robot_collisions(False)
        self.frames = CameraFrames(self, use_worker and camera_model is None)  # a worker renders the sim's camera
        self.session = ClickSession(sim, ik=ik, camera_model=camera_model, speed=speed, on_finish=self.frames.at_rest)
        self._own_viewer = viewer is None
        if viewer is None:
            from .viz import Viewer

            viewer = Viewer(sim.params, sim.scene, sim.camera)
        self.viewer = viewer or None
        self._panels: list = []  # panels added with add_panel (e.g. rcm_edu.teleop.attach): closed with the app
        self.view = ClickView(self)  # it follows the session from now on
        self.widget, self.status = self.view.widget, self.view.status  # what a page and tests read
        self.refresh()
        self.view.show_status()  # the panel and its labels from the start: the layout does not move later

    # -- public -------------------------------------------------------------------------------

    sim = property(lambda self: self.session.sim, doc="The world the app drives (:class:`RCMSim`).")
    results = property(lambda self: self.session.results, doc="The last results, oldest first.")
    clicks = property(lambda self: self.session.clicks, doc="How many clicks and home moves so far.")
    busy = property(lambda self: self.session.busy, doc="Whether the needle is moving (a click now is refused).")
    home_view = property(lambda self: self.view.home_view, doc="Whether the image shows the frame from the home pose "
                                                           "(:meth:`look_from_home`), not the camera's now.")

    @property
    def frame(self) -> Frame | None:
        """The full-resolution frame on screen: clicks are read from it (while one is pending, the last one shown)."""
        return self.session.frame

    @property
    def speed(self) -> float:
        """Playback speed, simulated s per wall s (``math.inf``: as fast as possible)."""
        return self.session.speed

    @speed.setter
    def speed(self, speed) -> None:
        self.session.speed = check_speed(speed, "ClickApp")

    def refresh(self) -> Frame:
        """Render the camera, show the frame (it becomes :attr:`frame`) and the robot in the 3-D view.

        This is the live view: it ends a :meth:`look_from_home`.
        """
        self._check_open("refresh")
        self.frames.show(home_view=False, wait=True)
        if self.viewer is not None:
            self.viewer.show(self.frame.q)
        return self.frame

    def look_from_home(self, wait: bool = True) -> ClickResult:
        """Show the frame the camera would see from ``params.home``, the needle staying where it rests.

        The robot is put at home for one render and back at once, its joint positions and velocities
        restored exactly (no physics step runs in between), so nothing moves. The frame becomes
        :attr:`frame`: the next click is read from it (its depth, intrinsics and camera pose) and the
        needle goes from where it is to the clicked point. :meth:`refresh` (or any motion) returns to
        the live view. Returns a :class:`~rcm_edu.pipeline.ClickResult` saying what the image shows;
        ``ok=False`` (and nothing changes) while the needle moves. ``wait=False`` (the page's toggle): the frame
        is rendered off the event loop and shown once rendered (:meth:`CameraFrames.show`).
        """
        self._check_open("look_from_home")
        refused = self._refusal_while_moving("look from home")
        if refused is not None:
            self.view.set_home_view(False)
            return refused
        self.frames.show(home_view=True, wait=wait)
        return self._done("the image shows the view from the home pose (the needle has not moved): click any "
                          "target in it")

    def click(self, u, v) -> ClickResult:
        """Click image pixel ``(u, v)`` of :attr:`frame` and return when the move has ended.

        The same pipeline as a click in the page (a script's or a test's way in). Bad clicks, a
        ``u`` or ``v`` that is not a real number included, return ``ok=False`` with the reason and
        leave the robot where it is. ``timings`` holds wall times in s: those of
        :class:`~rcm_edu.pipeline.ClickResult`.

        Raises :class:`~rcm_edu.errors.ClosedError` once the app or its sim is closed (the app stays idle).
        """
        self._check_open("click")
        return self._click(u, v, time.perf_counter(), wait=True)

    def handle_event(self, event: dict) -> ClickResult | asyncio.Task:
        """The image's click handler (ipyevents calls it with the browser's event).

        Maps the event's CSS position to an image pixel and starts the click: as an asyncio task
        when an event loop runs (a kernel; returns the task), otherwise to its end (returns the
        :class:`ClickResult`). A click refused before anything moves (busy, outside, unreachable,
        ...) returns its :class:`ClickResult` at once; an event that is not a click is refused too,
        and not counted.
        """
        start = time.perf_counter()
        instance(event, dict, "event", "ClickApp.handle_event")
        self._check_open("handle_event")
        if event.get("type") != "click":
            return self.session.refused(f"a {describe(event.get('type'))} event is not a click: ignored")
        try:
            u, v = event_pixel(event, self.frame.camera.width, self.frame.camera.height)
        except InputError as exc:
            return self.session.record(self.session.refused(f"could not read the click's position from the browser "
                                                            f"({exc})"))
        return self._click(u, v, start, wait=False)

    def home(self) -> ClickResult:
        """Move to ``params.home`` (retract, re-aim, insert) and return when the move has ended.

        The home button does the same as a task on the kernel's loop, like a click in the page.
        """
        self._check_open("home")
        return self.session.home(wait=True)

    def new_targets(self, seed: int | None = None, wait: bool = True) -> ClickResult:
        """Rebuild the world with the scene of ``seed`` (default: the next seed), the robot where it is.

        Returns a :class:`~rcm_edu.pipeline.ClickResult` naming the new targets; ``ok=False`` (and nothing
        changes) while the needle moves. ``wait=False``: as in :meth:`look_from_home`."""
        self._check_open("new_targets")
        if seed is not None:
            seed = integer(seed, "seed", "ClickApp.new_targets")
        refused = self._refusal_while_moving("new targets")
        if refused is not None:
            return refused
        self.seed = self.seed + 1 if seed is None else seed
        old = self.session.new_scene(self.seed)
        if self._own_sim:
            old.close()
        self._own_sim = True
        self.view.new_scene()
        self.frames.show(home_view=False, wait=wait)
        names = ", ".join(t.name for t in self.sim.scene.targets)
        return self._done(f"new targets (scene seed {self.seed}): {names}")

    def set_resolution(self, width: int, height: int, wait: bool = True) -> ClickResult:
        """Render at ``width`` x ``height`` pixels from now on (same field of view); shows a new frame.

        The size is checked (:func:`rcm_edu.validation.check_image_size`) before anything is rendered.
        Returns a :class:`~rcm_edu.pipeline.ClickResult`; ``ok=False`` (and nothing changes) while the needle moves.
        ``wait=False``: as in :meth:`look_from_home`.
        """
        self._check_open("set_resolution")
        check_image_size(width, height, "ClickApp.set_resolution")
        refused = self._refusal_while_moving("resolution")
        if refused is not None:
            return refused
        cam = self.sim.camera
        self.sim.camera = PinholeCamera.from_spec(CameraSpec(width, height, cam.fov_x_deg, cam.near, cam.far))
        self.frames.show(home_view=False, wait=wait)
        return self._done(f"camera at {width}x{height} px, f = {self.sim.camera.fx:.1f} px")

    def add_panel(self, panel) -> None:
        """Show ``panel.panel`` (a widget) below the app and close ``panel`` with the app.

        :func:`rcm_edu.teleop.attach` adds a :class:`rcm_edu.Teleop` this way; any object with a
        ``panel`` widget and a ``close()`` method will do.
        """
        self._check_open("add_panel")
        if not isinstance(getattr(panel, "panel", None), widgets.Widget) or not callable(getattr(panel, "close", None)):
            raise InputTypeError(f"ClickApp.add_panel: panel must have a `panel` widget and a close() method, "
                                 f"got {describe(panel)}")
        self._panels.append(panel)
        self.widget.children = (*self.widget.children, panel.panel)

    def close(self) -> None:
        """Stop a motion in progress, close the widgets, an attached teleop and what the app made itself
        (its sim, its viewer, its render worker: the process exits).

        The motion stops at once (:meth:`ClickSession.stop <rcm_edu.pipeline.ClickSession.stop>`), before
        the sim goes, so the cancelled task has nothing left to do with PyBullet. Idempotent; afterwards
        every method but :meth:`close` raises :class:`~rcm_edu.errors.ClosedError`.
        """
        if self._closed:
            return
        self._closed = True
        self.session.stop()
        self.frames.close()
        for panel in self._panels:
            panel.close()
        self._panels = []
        self.view.close()
        if self._own_viewer and self.viewer is not None:
            self.viewer.close()
        if self._own_sim:
            self.sim.close()

    def __enter__(self) -> ClickApp:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- private ------------------------------------------------------------------------------

    def _click(self, u, v, start: float, wait: bool):
        if self.frames.pending is not None:  # the image shows a preview: no frame to read the click from yet
            return self.session.record(self.session.refused(PENDING_MESSAGE))
        try:
            return self.session.click(u, v, wait=wait, start=start)
        except InputError as exc:  # in the UI a malformed click is refused like any other, the robot where it is
            return self.session.record(self.session.refused(str(exc).removeprefix("plan_click: ")))

    def _refusal_while_moving(self, what: str) -> ClickResult | None:
        """The refusal of ``what`` while the needle moves (the status shows it); None while it rests."""
        if not self.busy:
            return None
        return self._done(f"{what}: refused, the needle is moving; try again once it has stopped", ok=False)

    def _done(self, message: str, ok: bool = True) -> ClickResult:
        """What a request other than a click did (or why it was refused): the status shows ``message``."""
        self.view.set_message(message)
        return ClickResult(ok, message)

    def _check_open(self, method: str) -> None:
        if self._closed:
            raise ClosedError(f"ClickApp.{method}: this ClickApp is closed: make a new one")
        if self.sim.closed:
            message = f"ClickApp.{method}: the app's RCMSim is closed: make a new app (or give it an open sim)"
            self.view.set_message(message)  # a button or a click in the page raises into the kernel's log: say it here
            raise ClosedError(message)


class CameraFrames:
    """Where a :class:`ClickApp`'s full-resolution frames come from: rendered in the kernel, or, for the page, in a
    :class:`~rcm_edu.render_worker.RenderWorker` off the event loop and shown once they arrive (the module
    docstring says what the page shows meanwhile).

    Attributes: ``note`` (why full frames render on the loop: the worker could not start or stopped; None
    otherwise), ``worker`` (the worker, once started), ``serving`` (it has booted and answered: live previews
    come from it too), ``pending`` (below).
    """

    def __init__(self, app: ClickApp, use_worker: bool):
        self.app, self.note, self.serving = app, None, False
        self._wanted, self.worker = use_worker, None  # the worker: started where the page first needs it
        self._pending: asyncio.Task | None = None  # showing the frame the page waits for

    @property
    def pending(self) -> asyncio.Task | None:
        """The task that shows the frame the page waits for, rendered off the event loop (None when none is
        pending). Await it for the :class:`Frame` shown; a newer frame or a motion cancels it."""
        return self._pending if self._pending is not None and not self._pending.done() else None

    def show(self, home_view: bool, wait: bool) -> None:
        """Show the camera's frame now (``home_view``: the one from the home pose): rendered here when ``wait``, or
        where no event loop runs or no worker serves; otherwise asked of the worker and shown once rendered
        (:attr:`pending`). Either way it supersedes a frame still pending."""
        superseded = self.supersede()
        worker = None if wait else self.page_worker()
        if worker is None:
            self.app.view.show(_render_here(self.app.sim, home_view), home_view)
            if superseded:
                self.app.view.show_status()  # no longer "being rendered"
            return
        self._pending = asyncio.ensure_future(self._show_rendered(worker, home_view))
        self.app.view.show_status()  # the image row says the frame is being rendered

    async def _show_rendered(self, worker: RenderWorker, home_view: bool) -> Frame | None:
        """Ask ``worker`` for the frame and show it: again if the robot has moved meanwhile (the frame shown is
        the one at the robot's pose), here if the worker has stopped; the picture encoded off the loop too."""
        sim, view = self.app.sim, self.app.view
        try:
            while True:
                try:
                    frame = await asyncio.wait_for(
                        asyncio.wrap_future(worker.render(sim, sim.params.home if home_view else None)), WORKER_TIMEOUT)
                except (TimeoutError, WorkerError) as exc:
                    self._failed(exc if isinstance(exc, WorkerError) else WorkerError(
                        f"the render worker (process {worker.pid}) did not answer within {WORKER_TIMEOUT:g} s"))
                    frame = _render_here(sim, home_view)
                    break
                if home_view or np.array_equal(frame.q, sim.q):
                    break
            mode = view.mode.value
            picture = await asyncio.to_thread(view.picture, frame)
        except (InputError, ClosedError) as exc:  # e.g. the sim closed by its owner meanwhile: say so, no traceback
            self._pending = None
            view.set_message(f"the camera's frame could not be shown: {exc}")
            return None
        self._pending = None
        view.show(frame, home_view, picture if view.mode.value == mode else None)  # re-encoded if the mode changed
        view.show_status()  # no longer "being rendered"
        return frame

    def page_worker(self) -> RenderWorker | None:
        """The worker for the page's frames, started if need be; None where no event loop runs, with
        ``worker=False``, or once it could not start or has stopped (:attr:`note` says why)."""
        if not self._wanted or _running_loop() is None:
            return None
        if self.worker is None:
            try:
                self.worker = RenderWorker()
            except WorkerError as exc:
                self._failed(exc)
                return None
            # A tiny first frame: the worker boots and builds its world meanwhile; previews render here until then.
            warm = self.worker.render(self.app.sim, camera=PinholeCamera.from_spec(CameraSpec(16, 9)))
            warm.add_done_callback(lambda done: setattr(self, "serving", not done.cancelled() and
                                                        done.exception() is None))
        return self.worker

    def _failed(self, exc: WorkerError) -> None:
        """From now on full frames render on the loop; the status panel says why."""
        self._wanted = self.serving = False
        if self.worker is not None:
            self.worker.close()
            self.worker = None
        self.note = f"full frames render on the kernel's event loop (the page freezes while one renders): {exc}"
        self.app.view.show_status()

    def supersede(self) -> bool:
        """Cancel the frame pending, if any (a newer frame or a motion replaces it); whether one was."""
        task, self._pending = self._pending, None
        if task is None or task.done():
            return False
        if not task.get_loop().is_closed():
            task.cancel()
        return True

    def at_rest(self) -> None:
        """A motion has ended (the session's ``on_finish``): the 3-D view and the camera's frame at rest, the one
        the next click reads; off the loop when the motion ran as a task on it (the page's), else here."""
        app, task = self.app, self.app.session.task
        self.show(home_view=False, wait=task is None or task is not _current_task())  # first: it renders meanwhile
        if app.viewer is not None:
            app.viewer.show(app.sim.q)

    def motion_starts(self) -> None:
        """A motion begins: a frame still pending would show a pose the needle is leaving (cancelled); where an
        event loop runs (a kernel), the worker is started now if need be, so that it boots while the needle moves
        (a page that is never clicked costs no process)."""
        self.supersede()
        self.page_worker()

    def close(self) -> None:
        """Cancel a frame pending and stop the worker (its process exits)."""
        self.supersede()
        if self.worker is not None:
            self.worker.close()
            self.worker = None


class ClickView:
    """What a :class:`ClickApp` shows: its widgets, wired to the app's methods and laid out in :attr:`widget`,
    the frame on screen and the status panel, kept up to date by the app's session (the ``on_*`` callbacks
    of :class:`~rcm_edu.pipeline.ClickSession`).

    Attributes: ``image`` (the camera, its clicks go to :meth:`ClickApp.handle_event`), ``mode`` (RGB,
    depth or segmentation), ``home_view_toggle``, ``home_button``, ``targets_button``, ``speed_menu``,
    ``resolution_menu``, ``status`` (the panel's HTML), ``view3d`` (the 3-D view when the app has one: a box
    holding the viewer's widget, or in server mode an Output holding its page's iframe),
    ``home_view`` (the frame on screen is the home pose's), ``marker`` (the clicked point shown, world, m).
    """

    def __init__(self, app: ClickApp):
        self.app, self.session = app, app.session
        self.session.on_start, self.session.on_chunk = self.on_start, self.on_chunk
        self.session.on_idle, self.session.on_result = lambda: self.enable(True), self.on_result
        self.home_view, self.marker = False, None
        self._last: ClickResult | None = None  # the result the status shows
        self._next_live = -math.inf  # the runner's clock before which no live preview starts
        self._motion = 0  # counts the motions: a preview from the worker is shown only during its own
        self._preview_asked = False  # a preview is being rendered by the worker (one at a time)
        # No margin: a 100 % wide image with ipywidgets' 2 px margins overflows its pane, which the browser then
        # scrolls by 2 px when the image is clicked or brought into view (and the "view" label loses its "v").
        self.image = widgets.Image(format="jpeg", layout=widgets.Layout(width="100%", height="auto", margin="0"))
        self.image.add_class("rcm-camera")
        self.events = Event(source=self.image, watched_events=["click"], prevent_default_action=True)
        self.events.on_dom_event(app.handle_event)
        self.mode = widgets.ToggleButtons(options=VIEWS, value="RGB", style={"button_width": "auto"})
        self.mode.observe(lambda change: self.show_picture(), names="value")
        self.home_view_toggle = widgets.ToggleButton(
            value=False, description="look from home", icon="eye",
            tooltip="show the camera's view from the home pose (the needle stays): then click any target")
        self.home_view_toggle.observe(self._on_toggle, names="value")
        view_label = widgets.Label("view", layout=widgets.Layout(flex="0 0 auto", margin="0 0.5em 0 0"))
        view_row = widgets.HBox([view_label, self.mode, self.home_view_toggle],
                                layout=widgets.Layout(flex_flow="row wrap", align_items="center"))
        hint = widgets.HTML(f'<div style="font-size:90%;line-height:1.35;color:#555">{AIM_HINT}</div>')
        self.home_button = widgets.Button(description="home", icon="home", tooltip="move the needle to its home pose")
        self.home_button.on_click(lambda _: app.session.home(wait=False))
        self.targets_button = widgets.Button(description="new targets", tooltip="a new scene (the next seed)")
        self.targets_button.on_click(lambda _: app.new_targets(wait=False))
        self.speed_menu = widgets.Dropdown(options=_offered(SPEEDS, app.speed, f"{app.speed:g}×"),
                                           value=app.speed, description="speed")
        self.speed_menu.observe(lambda change: setattr(app, "speed", change["new"]), names="value")
        size = (app.sim.camera.width, app.sim.camera.height)
        self.resolution_menu = widgets.Dropdown(options=_offered(RESOLUTIONS, size, f"{size[0]}×{size[1]}"),
                                                value=size, description="camera")
        self.resolution_menu.observe(lambda change: app.set_resolution(*change["new"], wait=False), names="value")
        self.status = widgets.HTML()
        self.status.add_class("rcm-status")
        left = widgets.VBox([view_row, self.image, hint], layout=widgets.Layout(width="58%", overflow="hidden"))
        panes = [left]
        self.view3d, self._view_off_shown = None, False
        if app.viewer is not None:
            view = app.viewer.cell(height=420)
            if app.viewer.widget is not None:  # widget mode: the viewer's own widget, on the page's connection
                self.view3d = widgets.VBox([view], layout=widgets.Layout(width="42%"))  # a column: it fills the width
            else:  # server mode: an iframe of its page in an Output (into the widget, not the cell)
                self.view3d = widgets.Output(layout=widgets.Layout(width="42%"))
                self.view3d.append_display_data(view)
            panes.append(self.view3d)
        controls = widgets.HBox([self.home_button, self.targets_button, self.speed_menu, self.resolution_menu])
        title = widgets.HTML("<b>Click a target in the camera image: the needle tip goes there.</b>")
        self.widget = widgets.VBox([title, widgets.HBox(panes), controls, self.status])
        self._owned = [self.events, self.image, self.mode, self.home_view_toggle, view_label, view_row, hint,
                       self.home_button, self.targets_button, self.speed_menu, self.resolution_menu, self.status,
                       title, controls, left, *panes[1:], self.widget.children[1], self.widget]

    def new_scene(self) -> None:
        """The app's sim has new targets: no clicked point marked; the 3-D view shows them, without the old trail."""
        self.marker = None
        if self.app.viewer is not None:
            self.app.viewer.set_targets(self.session.sim.scene.targets)
            self.app.viewer.clear_mark()
            self.app.viewer.clear_trail()

    def enable(self, enabled: bool) -> None:
        """Enable the controls that would change the world (off while the needle moves)."""
        for control in (self.home_button, self.targets_button, self.resolution_menu, self.home_view_toggle):
            control.disabled = not enabled

    def set_home_view(self, on: bool) -> None:
        """Record whether the home pose's frame is on screen and show it on the toggle, without running its handler."""
        self.home_view = on
        if self.home_view_toggle.value != on:
            self.home_view_toggle.unobserve(self._on_toggle, names="value")
            self.home_view_toggle.value = on
            self.home_view_toggle.observe(self._on_toggle, names="value")

    def show(self, frame: Frame, home_view: bool, picture: bytes | None = None) -> None:
        """Put ``frame`` on screen (``picture``: its JPEG in the chosen mode, if made already): it becomes the
        session's frame, the one clicks are read from."""
        self.session.frame = frame
        self.set_home_view(home_view)
        if picture is None:
            self.show_picture()
        else:
            self.image.value = picture

    def picture(self, frame: Frame) -> bytes:
        """``frame`` as a JPEG in the chosen mode, :attr:`marker` (the clicked point) marked."""
        return jpeg(_picture(frame, self.mode.value, self.session.sim, self.marker))

    def show_picture(self) -> None:
        """Show the frame on screen in the chosen mode (not while a new one is pending: the preview stays)."""
        if self.session.frame is not None and self.app.frames.pending is None:
            self.image.value = self.picture(self.session.frame)

    def set_message(self, message: str) -> None:
        """Show ``message`` in the status, the other fields as they are."""
        self.show_status(replace(self._last or ClickResult(False, message), message=message))

    def show_status(self, result: ClickResult | None = None) -> None:
        """Show ``result`` (default: the last one shown) and the session's state in the status panel."""
        self._last = result or self._last
        viewer, session = self.app.viewer, self.session
        offline = viewer.offline if viewer is not None else None
        self.status.value = status_html(self._last or ClickResult(True, "click a target in the camera image"),
                                        session.state if session.busy else None, self.home_view, session.clicks,
                                        session.frame, offline, pending=self.app.frames.pending is not None,
                                        render_note=self.app.frames.note)
        if offline and not self._view_off_shown:  # the 3-D view's server found dead: its note instead, once
            self._view_off_shown = True
            self.view3d.outputs = ()
            self.view3d.append_display_data(viewer.cell())

    # -- the session's callbacks ----------------------------------------------------------------

    def _on_toggle(self, change) -> None:
        if change["new"]:
            self.app.look_from_home(wait=False)
        else:
            self.app.frames.show(home_view=False, wait=False)
            self.set_message("the image shows the camera's view now")

    def on_start(self, plan: ClickPlan | None) -> None:
        """A motion begins: mark the clicked point, show what moves, disable the controls, the live view on."""
        if plan is not None:
            self.marker = plan.p_world
            if self.app.viewer is not None:
                self.app.viewer.mark_point(plan.p_world)
        known = {"q_start": self.session.sim.q} if plan is None else plan_fields(plan)
        self.show_status(ClickResult(False, f"{self.session.state} ...", **known))
        self.enable(False)
        self.app.frames.motion_starts()
        self.set_home_view(False)  # the frames shown while moving are live ones
        self._next_live, self._motion, self._preview_asked = -math.inf, self._motion + 1, False

    def on_chunk(self, clock) -> None:
        """Between physics chunks: the 3-D view follows the needle, and the camera shows a live preview once
        ``clock()`` (the runner's wall clock, s) has reached :data:`LIVE_PERIOD` after the start of the last one.

        In the page's motion (a task on the loop) the preview is rendered by the render worker, one at a time
        (frames are dropped, never queued) and shown when it arrives if the needle still moves; the 3-D view is
        updated in a callback of its own (meshcat's round trip takes 4 to 10 ms): no one callback holds the loop
        for physics, a render and the 3-D view. Elsewhere (a script, no worker) the preview renders here, and one
        that took longer than the period (a busy machine) waits a quarter as long again after its end, so the
        physics keeps at least a fifth of the wall time: frames are dropped, the motion is not slowed. A preview
        is never the session's frame: clicks are refused while the needle moves, and the full-size frame is
        rendered at rest (``on_finish``).
        """
        if not self.app.live:
            return
        task, sim = self.session.task, self.session.sim
        in_page = task is not None and task is _current_task()  # the page's motion, a task on the loop
        if self.app.viewer is not None:
            if in_page:
                task.get_loop().call_soon(self._show_3d, sim.q)
            else:
                self.app.viewer.show(sim.q)
        start = clock()
        if start < self._next_live or self._preview_asked:
            return
        worker = self.app.frames.page_worker() if in_page else None
        if worker is not None and self.app.frames.serving:
            self._preview_asked, self._next_live = True, start + LIVE_PERIOD
            preview = asyncio.wrap_future(worker.render(sim, camera=self.preview_camera()))
            preview.add_done_callback(lambda done, motion=self._motion: self._show_preview(done, motion))
            return
        self.image.value = jpeg(_picture(sim.render(self.preview_camera()), self.mode.value, sim, self.marker))
        took = clock() - start
        self._next_live = start + max(LIVE_PERIOD, 1.25 * took)

    def _show_preview(self, done: asyncio.Future, motion: int) -> None:
        """A preview from the worker has arrived: shown if its motion still runs (a failed one is dropped: the
        frame at rest finds a stopped worker and says so)."""
        if motion != self._motion:
            return
        self._preview_asked = False
        if done.cancelled() or done.exception() is not None or not self.session.busy or self.image.comm is None:
            return
        self.image.value = jpeg(_picture(done.result(), self.mode.value, self.session.sim, self.marker))

    def _show_3d(self, q: np.ndarray) -> None:
        """The 3-D view at ``q``, unless the app has closed meanwhile."""
        if self.image.comm is not None:  # the widgets are closed with the app (and its viewer)
            self.app.viewer.show(q)

    def preview_camera(self) -> PinholeCamera:
        """The live preview's camera: the sim's, scaled to :data:`LIVE_WIDTH` px wide (never enlarged)."""
        cam = self.session.sim.camera
        if cam.width <= LIVE_WIDTH:
            return cam
        scale = LIVE_WIDTH / cam.width
        return PinholeCamera(LIVE_WIDTH, max(1, round(cam.height * scale)), cam.fx * scale, cam.fy * scale,
                             (cam.cx + 0.5) * scale - 0.5, (cam.cy + 0.5) * scale - 0.5, cam.near, cam.far)

    def on_result(self, result: ClickResult) -> None:
        """A result recorded: the status shows it (refused during a motion: only its message)."""
        if self.session.busy and self._last is not None:
            self.set_message(result.message)
        else:
            self.show_status(result)

    def close(self) -> None:
        """Close every widget (and the click listener)."""
        for widget in self._owned:
            widget.close()


def _render_here(sim: RCMSim, home_view: bool) -> Frame:
    """The camera's frame rendered in this process: from the home pose (``home_view``) or where the robot is."""
    return render_from(sim, sim.params.home) if home_view else sim.render()


def _running_loop() -> asyncio.AbstractEventLoop | None:
    """The event loop running in this thread (a kernel's, Voila's), or None (a script)."""
    try:
        return asyncio.get_running_loop()
    except RuntimeError:
        return None


def _current_task() -> asyncio.Task | None:
    """The asyncio task running now, or None (no task, or no event loop)."""
    return asyncio.current_task() if _running_loop() is not None else None


def _offered(options: dict, value, label: str) -> dict:
    """A menu's options: ``options``, with ``value`` first under ``label`` when it is not one of them."""
    return dict(options) if value in options.values() else {label: value, **options}


def _picture(frame: Frame, mode: str, sim: RCMSim, marker: np.ndarray | None) -> np.ndarray:
    """``frame`` as the chosen view (RGB, depth or segmentation), the world point ``marker`` marked."""
    if mode == "depth":
        picture = depth_image(frame)
    elif mode == "segmentation":
        picture = segmentation_image(frame, sim)
    else:
        picture = np.array(frame.rgb)
    if marker is not None:
        p_cam = world_to_camera(marker, frame.T_world_cam)
        if p_cam[2] > frame.camera.near:
            picture = mark_pixel(picture, *frame.camera.camera_to_pixel(p_cam))
    return picture


def status_html(r: ClickResult, moving: str | None, home_view: bool, clicks: int, frame: Frame | None,
                view_off: str | None, pending: bool = False, render_note: str | None = None) -> str:
    """The status panel: a table of ``r``'s fields, the state (``moving``: what the motion does, None: idle),
    which frame is on screen (``pending``: a new one is being rendered), the click count, ``view_off`` (why the
    3-D view is off, or None) and ``render_note`` (why full frames render on the kernel's loop, or None)."""

    def mm(p):
        return "" if p is None else ", ".join(f"{1e3 * x:.3f}" for x in p)

    rows = [
        ("state", "state", "moving" if moving else "idle", moving or ""),
        ("image", "image", "being rendered" if pending else "from the home pose" if home_view else "the camera now",
         "the live preview until the full-resolution frame is shown; clicks wait for it" if pending else
         "the needle rests elsewhere; clicks are read from this view" if home_view else ""),
        ("clicks", "clicks", str(clicks), "clicks and home moves so far, refused ones included"),
        ("pixel", "clicked pixel (u, v)", "" if r.pixel is None else f"{r.pixel[0]:.2f}, {r.pixel[1]:.2f}",
         f"px of the {frame.camera.width}x{frame.camera.height} frame on screen" if frame else ""),
        ("body", "seen there", r.body or "", ""),
        ("depth", "depth z", "" if r.depth is None else f"{1e3 * r.depth:.3f}", "mm (optical axis)"),
        ("p_cam", "camera point", mm(r.p_cam), "mm, optical frame"),
        ("p_world", "world point", mm(r.p_world), "mm, world frame"),
        ("q_target", "IK joints", "" if r.q_target is None else
         f"{math.degrees(r.q_target[0]):.3f}°, {math.degrees(r.q_target[1]):.3f}°, {1e3 * r.q_target[2]:.3f} mm",
         "theta1, theta2, d"),
        ("tip", "tip (PyBullet)", mm(r.tip), "mm, world frame, after the move"),
        ("error", "tip error", "" if r.error is None else f"{1e3 * r.error:.3f}", "mm, |tip - clicked point|"),
        ("message", "message", r.message, ""),
    ]
    if view_off:
        rows.append(("view3d", "3-D view", "off", view_off))
    if render_note:
        rows.append(("renderer", "full frames", "in the kernel", render_note))
    body = "".join(
        f'<tr><th style="text-align:left;padding-right:1em;vertical-align:top">{html.escape(label)}</th>'
        f'<td data-field="{key}" style="padding-right:1em;overflow-wrap:anywhere">{html.escape(value)}</td>'
        f'<td style="color:#666">{html.escape(unit)}</td></tr>'
        for key, label, value, unit in rows
    )
    # Fixed column widths: what the cells hold never moves the layout.
    columns = '<colgroup><col style="width:13em"><col style="width:50%"><col></colgroup>'
    return (f'<table class="rcm-status-table" style="font-size:90%;line-height:1.3;width:100%;'
            f'table-layout:fixed">{columns}{body}</table>')
