"""Full frames rendered off the event loop: the render worker and the app's contract around a pending frame.

Oracles: the in-process renderer (:meth:`rcm_edu.RCMSim.render`, :func:`rcm_edu.pictures.render_from`) at the same
pose, array for array; the process table (psutil: children, sockets, exit); and the app's own sim at the moment
a frame is shown. These tests run on a real asyncio loop (a virtual clock cannot wait for a process), at
``speed=math.inf`` so that nothing depends on how fast the machine is; every wait is bounded.
"""

import asyncio
import io
import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import psutil
import pytest
from PIL import Image

from rcm_edu import CameraSpec, RCMSim
from rcm_edu import app as app_module
from rcm_edu.app import LIVE_WIDTH, PENDING_MESSAGE, ClickApp
from rcm_edu.errors import ClosedError, InputError, InputTypeError, JointLimitError, SimClosedError
from rcm_edu.pictures import render_from
from rcm_edu.pipeline import centre_pixel
from rcm_edu.render_worker import RenderWorker, WorkerError

SMALL = CameraSpec(640, 360)
FIELDS = ("rgb", "depth", "seg", "T_world_cam", "q")
WAIT = 120.0  # s: the most any one wait here may take (a worker boots in about a second on a busy machine)
WORKER_MODULE = "rcm_edu.render_worker"


def worker_processes() -> list[psutil.Process]:
    """The render workers below this test process."""
    found = []
    for proc in psutil.Process().children(recursive=True):
        try:
            if WORKER_MODULE in " ".join(proc.cmdline()) and proc.status() != psutil.STATUS_ZOMBIE:
                found.append(proc)
        except (psutil.NoSuchProcess, psutil.ZombieProcess):
            continue
    return found


@pytest.fixture(autouse=True)
def no_worker_outlives_a_test():
    """Every test closes what it started: no render worker may remain below this process after it."""
    yield
    _, alive = psutil.wait_procs(worker_processes(), timeout=10)
    for proc in alive:
        proc.kill()
    assert not alive, f"render workers outlived the test: {[p.pid for p in alive]}"


def gone(pid: int) -> bool:
    """Whether process ``pid`` has exited (a zombie not reaped yet counts: it runs nothing)."""
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def wait_gone(pid: int, timeout: float = 60.0) -> None:
    """Wait until process ``pid`` has exited, without reaping it (its parent's Popen reads its exit code)."""
    deadline = time.monotonic() + timeout
    while not gone(pid):
        assert time.monotonic() < deadline, f"process {pid} still runs after {timeout:g} s"
        time.sleep(0.02)


def assert_same_frame(got, expected):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(got, name), getattr(expected, name), err_msg=name)
    assert got.camera == expected.camera


def click_event(u, v, camera, width=700.0):
    height = width * camera.height / camera.width
    return {"type": "click", "clientX": (u + 0.5) * width / camera.width, "clientY": (v + 0.5) * height / camera.height,
            "boundingRectLeft": 0.0, "boundingRectTop": 0.0, "boundingRectWidth": width, "boundingRectHeight": height}


def shown_width(app) -> int:
    return Image.open(io.BytesIO(app.view.image.value)).size[0]


def status_field(app, name):
    value = app.status.value
    start = value.index(f'data-field="{name}"')
    return value[value.index(">", start) + 1:value.index("</td>", start)]


# --- the worker alone ------------------------------------------------------------------------------------------


def test_the_workers_frames_are_the_in_process_renders_pixel_for_pixel():
    """After physics moves, from another pose, at another size and in another scene (the world rebuilt): every
    array of the worker's frame equals the in-process render's exactly (TinyRenderer is deterministic and the
    worker's world is built by the same code)."""
    with RCMSim(camera=SMALL, seed=0) as sim, RCMSim(camera=SMALL, seed=3) as other, RenderWorker() as worker:
        assert_same_frame(worker.render(sim).result(WAIT), sim.render())
        sim.move_tip_to([-0.15, 0.05, 0.03])  # physics stepped: PyBullet's joint positions, not a reset pose
        assert_same_frame(worker.render(sim).result(WAIT), sim.render())
        q = sim.q
        assert_same_frame(worker.render(sim, q=sim.params.home).result(WAIT), render_from(sim, sim.params.home))
        np.testing.assert_array_equal(sim.q, q)  # the sim itself was not touched
        small = CameraSpec(320, 180)
        assert_same_frame(worker.render(sim, camera=small).result(WAIT), sim.render(small))
        big = CameraSpec(1280, 720)  # larger than the memory shared so far: it grows
        assert_same_frame(worker.render(sim, camera=big).result(WAIT), sim.render(big))
        theirs = worker.render(other).result(WAIT)  # another scene: the worker's world is rebuilt
        assert_same_frame(theirs, other.render())
        assert not np.array_equal(theirs.rgb, render_from(sim, other.q).rgb)  # a stale world would have shown this
        assert_same_frame(worker.render(sim).result(WAIT), sim.render())  # and back


def test_bad_requests_raise_clear_errors_before_anything_is_sent_and_the_worker_serves_on():
    with RCMSim(camera=CameraSpec(160, 90)) as sim, RenderWorker() as worker:
        cases = [
            (lambda: worker.render(sim, q=[float("nan"), 0.0, 0.2]), InputError, "q[0] is nan"),
            (lambda: worker.render(sim, q=[0.0, 3.0, 0.2]), JointLimitError, "theta2"),
            (lambda: worker.render(sim, q=[[0.0, -1.0, 0.2]] * 2), InputError, "shape (3,)"),
            (lambda: worker.render(sim, camera="640x360"), InputTypeError, "camera"),
            (lambda: worker.render("a sim"), InputTypeError, "sim"),
        ]
        for do, error, words in cases:
            with pytest.raises(error) as caught:
                do()
            assert words in str(caught.value), str(caught.value)
        assert_same_frame(worker.render(sim).result(WAIT), sim.render())
        closed = RCMSim(camera=CameraSpec(160, 90))
        closed.close()
        with pytest.raises(SimClosedError):
            worker.render(closed)
    with pytest.raises(ClosedError, match="RenderWorker is closed"):
        worker.render(sim)


def test_a_request_to_a_worker_that_has_died_fails_with_a_worker_error_that_says_so():
    with RCMSim(camera=CameraSpec(160, 90)) as sim, RenderWorker() as worker:
        worker.render(sim).result(WAIT)
        os.kill(worker.pid, signal.SIGKILL)
        wait_gone(worker.pid)
        with pytest.raises(WorkerError, match=rf"process {worker.pid}\) has exited \(code -9\)"):
            worker.render(sim).result(WAIT)


def test_the_worker_holds_no_port_and_exits_when_closed():
    with RCMSim(camera=CameraSpec(160, 90)) as sim:
        worker = RenderWorker()
        worker.render(sim).result(WAIT)  # booted, world built, one frame served
        proc = psutil.Process(worker.pid)
        assert proc.ppid() == os.getpid()
        assert proc.net_connections(kind="inet") == []  # TCP and UDP, IPv4 and IPv6: none
        assert WORKER_MODULE in " ".join(proc.cmdline())
        worker.close()
        worker.close()  # idempotent
        assert gone(proc.pid)
        assert worker_processes() == []


def test_the_worker_exits_when_its_parent_dies():
    """A parent killed with SIGKILL runs no cleanup: the worker reads end-of-file on its socket and exits."""
    script = textwrap.dedent("""
        import os, signal
        from rcm_edu import CameraSpec, RCMSim
        from rcm_edu.render_worker import RenderWorker
        sim = RCMSim(camera=CameraSpec(160, 90))
        worker = RenderWorker()
        worker.render(sim).result(120)
        print(worker.pid, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=WAIT)
    assert run.returncode == -signal.SIGKILL, run.stderr
    wait_gone(int(run.stdout.split()[0]))  # fails if it still runs after a minute


# --- the app's page: frames off the loop, and the clicks around them ---------------------------------------------


def test_a_click_in_the_page_renders_no_full_frame_in_the_kernel_and_the_frame_shown_is_the_one_at_rest():
    """The motion ends; its full frame is asked of the worker and the loop runs on (a ticker counts) until it is
    shown. Meanwhile the image shows the last live preview and a click on it is refused; then the frame shown
    equals the in-process render at the robot's pose, and a click on it is read from it and runs. The first
    motion starts the worker (previews render in the kernel while it boots); in the next one, at 1x, the live
    previews come from the worker too: nothing at all is rendered in the kernel."""
    with ClickApp(viewer=False, camera=SMALL, speed=math.inf, live=True) as app:
        sim = app.sim
        widths = []  # of every render in the kernel's process
        render = sim.render

        def counting_render(*args, **kwargs):
            frame = render(*args, **kwargs)
            widths.append(frame.camera.width)
            return frame

        sim.render = counting_render
        first = app.frame
        red, blue = centre_pixel(first, sim.target_ids[0]), centre_pixel(first, sim.target_ids[2])

        async def scenario():
            ticks = []

            async def ticker():
                while True:
                    ticks.append(1)
                    await asyncio.sleep(0)

            ticking = asyncio.ensure_future(ticker())
            result = await asyncio.wait_for(app.handle_event(click_event(*red, first.camera)), WAIT)
            pending = app.frames.pending
            seen = {"pending": pending is not None, "preview width": shown_width(app),
                    "image": status_field(app, "image"), "frame": app.frame, "worker": app.frames.worker}
            ticks.clear()
            q = sim.q
            refused = app.handle_event(click_event(*blue, first.camera))
            seen["refused"], seen["unmoved"] = refused, np.array_equal(sim.q, q)
            shown = await asyncio.wait_for(pending, WAIT)
            seen["ticks while pending"] = len(ticks)
            ticking.cancel()
            return result, shown, seen

        result, shown, seen = asyncio.run(scenario())
        assert result.ok, result.message
        assert seen["worker"] is not None and app.frames.note is None
        assert seen["pending"] and seen["image"] == "being rendered"
        assert seen["preview width"] == LIVE_WIDTH  # the last live preview stays until the frame arrives
        assert seen["frame"] is first  # app.frame is still the last frame shown
        assert not seen["refused"].ok and seen["refused"].message == PENDING_MESSAGE and seen["unmoved"]
        assert seen["ticks while pending"] > 0  # the loop ran other tasks while the frame rendered elsewhere
        assert set(widths) <= {LIVE_WIDTH}, widths  # previews at most: no full frame rendered in the kernel
        sim.render = render
        assert app.frame is shown and app.frames.pending is None
        assert_same_frame(shown, sim.render())  # the frame at the robot's pose, exactly
        np.testing.assert_array_equal(shown.T_world_cam, sim.camera_pose())
        assert shown_width(app) == SMALL.width and status_field(app, "image") == "the camera now"
        assert app.frames.serving
        sim.render, app.speed = counting_render, 1.0
        widths.clear()
        images = []
        app.view.image.observe(lambda change: images.append((app.busy, shown_width(app))), names="value")

        async def second_click():  # read from the frame shown: it runs
            result = await asyncio.wait_for(app.handle_event(click_event(*centre_pixel(shown, sim.table_id),
                                                                         shown.camera)), WAIT)
            return result, await asyncio.wait_for(app.frames.pending, WAIT)

        second, at_rest = asyncio.run(second_click())
        assert second.ok, second.message
        assert widths == []  # nothing rendered in the kernel: previews and the full frame came from the worker
        assert (True, LIVE_WIDTH) in images and images[-1] == (False, SMALL.width), images
        sim.render = render
        assert_same_frame(at_rest, sim.render())


def test_a_frame_pending_when_the_robot_moves_is_asked_for_again_and_a_motion_supersedes_it():
    with ClickApp(viewer=False, camera=SMALL, speed=math.inf, live=False) as app:
        sim = app.sim
        elsewhere = np.array([0.4, -0.9, 0.2])

        async def moved_meanwhile():
            app.view.home_view_toggle.value = True  # the page's toggle: the home pose's frame, off the loop
            home = await asyncio.wait_for(app.frames.pending, WAIT)
            app.view.home_view_toggle.value = False  # back to the camera now: pending again
            pending = app.frames.pending
            sim.reset(elsewhere)  # something moves the robot before the frame arrives (the worker read the old pose)
            return home, await asyncio.wait_for(pending, WAIT)

        q = sim.q
        home, now = asyncio.run(moved_meanwhile())
        assert_same_frame(home, render_from(sim, sim.params.home))
        np.testing.assert_allclose(now.q, elsewhere, atol=1e-12)  # not the frame at q, the one where the robot is
        assert_same_frame(now, sim.render()) and not np.allclose(q, elsewhere)

        async def superseded():
            app.view.resolution_menu.value = (1280, 720)  # the page's menu: a new frame pending
            pending = app.frames.pending
            task = app.session.home(wait=False)  # the home button: the motion supersedes it
            await asyncio.wait_for(task, WAIT)
            last = app.frames.pending
            return pending, await asyncio.wait_for(last, WAIT)

        pending, after_home = asyncio.run(superseded())
        assert pending.cancelled()
        np.testing.assert_allclose(after_home.q, sim.params.home, atol=1e-4)
        assert after_home.camera.width == 1280 and app.frame is after_home


def test_the_app_falls_back_to_rendering_in_the_kernel_where_the_worker_cannot_start_and_says_so(monkeypatch):
    """No interpreter to start (the executable is missing), and one that exits at once: either way the click's
    frame is rendered in the kernel, shown, and the status panel says why."""
    for executable, says in (("/nonexistent/python3", "could not start"), ("/bin/false", "has exited")):
        monkeypatch.setattr(sys, "executable", executable)
        with ClickApp(viewer=False, camera=SMALL, speed=math.inf, live=False) as app:
            u, v = centre_pixel(app.frame, app.sim.target_ids[0])

            async def scenario(u=u, v=v, app=app):
                result = await asyncio.wait_for(app.handle_event(click_event(u, v, app.frame.camera)), WAIT)
                if app.frames.pending is not None:
                    await asyncio.wait_for(app.frames.pending, WAIT)
                return result

            result = asyncio.run(scenario())
            assert result.ok, result.message
            assert says in app.frames.note and "kernel's event loop" in app.frames.note, app.frames.note
            assert status_field(app, "renderer") == "in the kernel"
            row = app.status.value[app.status.value.index('data-field="renderer"'):]
            assert says in row[:row.index("</tr>")]  # the reason, in the panel
            assert app.frames.worker is None and app.frames.pending is None
            assert_same_frame(app.frame, app.sim.render())


def test_a_worker_that_dies_is_replaced_by_in_process_rendering_and_the_app_closes_its_worker():
    with ClickApp(viewer=False, camera=SMALL, speed=math.inf, live=False) as app:

        async def start_and_kill():
            app.view.home_view_toggle.value = True
            await asyncio.wait_for(app.frames.pending, WAIT)  # the worker serves
            pid = app.frames.worker.pid
            os.kill(pid, signal.SIGKILL)
            wait_gone(pid)
            app.view.home_view_toggle.value = False
            if app.frames.pending is not None:
                await asyncio.wait_for(app.frames.pending, WAIT)
            return pid

        pid = asyncio.run(start_and_kill())
        assert "has exited (code -9)" in app.frames.note and app.frames.worker is None
        assert_same_frame(app.frame, app.sim.render())
        assert gone(pid)

    async def first_motion_starts_it():  # in a kernel the first motion starts the worker: it boots meanwhile
        with ClickApp(viewer=False, camera=SMALL, speed=math.inf, live=False) as app:
            assert app.frames.worker is None  # a page never clicked costs no process
            task = app.session.home(wait=False)
            pid = app.frames.worker.pid
            await asyncio.wait_for(task, WAIT)
            return pid

    pid = asyncio.run(first_motion_starts_it())
    assert gone(pid)


def test_a_worker_that_hangs_is_stopped_after_the_timeout_and_the_frame_rendered_in_the_kernel(monkeypatch):
    """A worker stopped (SIGSTOP) never answers: after WORKER_TIMEOUT (shortened here) the app stops it and renders
    the frame itself, so the page is never left without a frame, nor its clicks refused, for longer."""
    monkeypatch.setattr(app_module, "WORKER_TIMEOUT", 1.0)
    with ClickApp(viewer=False, camera=SMALL, speed=math.inf, live=False) as app:

        async def hang():
            app.view.home_view_toggle.value = True
            await asyncio.wait_for(app.frames.pending, WAIT)  # the worker serves
            pid = app.frames.worker.pid
            os.kill(pid, signal.SIGSTOP)
            app.view.home_view_toggle.value = False
            shown = await asyncio.wait_for(app.frames.pending, WAIT)
            return pid, shown

        pid, shown = asyncio.run(hang())
        assert "did not answer within 1 s" in app.frames.note, app.frames.note
        assert app.frames.worker is None and app.frame is shown
        assert_same_frame(shown, app.sim.render())
        assert gone(pid)
