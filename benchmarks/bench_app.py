"""Click app benchmarks: click-to-command latency, the camera refresh rate in the app against bare rendering, the
live view during a click at 1x as the student sees it, and click-to-tip accuracy over 200 random object pixels
against the exact surface."""

import asyncio
import contextlib
import math
import time

import numpy as np
import psutil
import pybullet

from rcm_edu import CameraSpec, PinholeCamera, RCMParams, ik
from rcm_edu.app import LIVE_WIDTH, ClickApp
from rcm_edu.frustum import projection_matrix, view_matrix
from rcm_edu.pipeline import approach_waypoints, centre_pixel
from rcm_edu.scene import Box, Sphere
from tests.oracles import exact_points, well_conditioned

from .harness import Row, accuracy_row, median_time

P = RCMParams()
ACCURACY_CLICKS = 200


def latency_rows(app):
    """Handler entry to the first physics command, in the kernel's way (an asyncio task)."""
    frame = app.frame
    body = app.sim.target_ids[0]
    v, u = np.argwhere(frame.seg == body)[len(np.argwhere(frame.seg == body)) // 2]
    w, h = 725.0, 725.0 * frame.camera.height / frame.camera.width
    event = {"type": "click", "clientX": (u + 0.5) * w / frame.camera.width, "clientY": (v + 0.5) * h /
             frame.camera.height, "boundingRectLeft": 0.0, "boundingRectTop": 0.0, "boundingRectWidth": w,
             "boundingRectHeight": h}
    latencies = []

    async def one():
        task = app.handle_event(event)
        return await task

    for _ in range(7):
        app.home()
        result = asyncio.run(one())
        latencies.append(result.timings["to first command"])

    def bare():  # the same computation outside the app: deproject, ik, plan the first leg
        p = frame.pixel_to_world(u, v)
        q = ik(p, P, q_ref=frame.q)
        return approach_waypoints(frame.q, q, P)

    t_bare = median_time(bare, repeat=7, number=20)
    t = float(np.median(latencies))
    return [Row("app", "click to first physics command (handler -> task -> pixel, world point, ik, line check, plan)",
                "timing", t * 1e3, "ms", baseline="deprojection + ik + waypoints alone", ratio=t / t_bare,
                note="asyncio task on the loop, 1280x720 frame on screen, no 3-D view")]


def refresh_rows():
    out = []
    for width, height in ((1280, 720), (640, 360)):
        with ClickApp(viewer=False, camera=CameraSpec(width, height), speed=math.inf) as app:
            app_times, bare_times = [], []
            for _ in range(7):  # alternately, so that both see the same load
                app_times.append(median_time(app.refresh, repeat=1))
                bare_times.append(median_time(app.sim.render, repeat=1))
            t_app, t_bare = float(np.median(app_times)), float(np.median(bare_times))
        out.append(Row("app", f"camera refresh in the app at {width}x{height} (render + JPEG + widget)", "rate",
                       1 / t_app, "frames/s", baseline="bare RCMSim.render()", ratio=t_bare / t_app,
                       note="ratio = app rate / bare rate; the app adds the JPEG encoding and the widget update"))
    return out


def _click_event(frame, u, v, width=725.0):
    height = width * frame.camera.height / frame.camera.width
    return {"type": "click", "clientX": (u + 0.5) * width / frame.camera.width,
            "clientY": (v + 0.5) * height / frame.camera.height, "boundingRectLeft": 0.0, "boundingRectTop": 0.0,
            "boundingRectWidth": width, "boundingRectHeight": height}


#: The heartbeat task's sleep, s: it measures the longest wait between two of its ticks.
HEARTBEAT = 0.001


@contextlib.contextmanager
def loop_callbacks(durations: list):
    """Time every callback asyncio's loops run meanwhile (a task's step, a timer, an I/O callback): append
    ``(wall s, CPU s of the loop's thread)`` of each to ``durations``. The longest is the longest time the loop
    could not serve anything else; its CPU time leaves out the time the process waited for a core on a shared
    machine. (A heartbeat with a 1 ms sleep misses every other callback of a task that is behind time: its timer
    is not due yet when the task's next step runs, so its gaps span two steps.)"""
    run = asyncio.events.Handle._run

    def timed(handle):
        wall, cpu = time.perf_counter(), time.thread_time()
        try:
            return run(handle)
        finally:
            durations.append((time.perf_counter() - wall, time.thread_time() - cpu))

    asyncio.events.Handle._run = timed
    try:
        yield durations
    finally:
        asyncio.events.Handle._run = run


def _warm(app):
    """Start the app's render worker and build its world (as a kernel does while the student looks at the page)."""

    async def warm():
        app.look_from_home(wait=False)
        if app.frames.pending is not None:
            await app.frames.pending

    asyncio.run(warm())
    app.refresh()


def _click_at_1x(app, body, shown):
    """One click on ``body``'s centre from home, in the kernel's way (an asyncio task), until the full-resolution
    frame is on screen: the result, the click's time, the end of the motion, the longest wait between two ticks
    of a heartbeat task, and the longest callback of the loop (wall and CPU time, :func:`loop_callbacks`).
    ``shown`` collects the times of the image widget's updates."""
    app.home()
    frame = app.frame
    event = _click_event(frame, *centre_pixel(frame, body))
    ends, at_rest = [], app.session.on_finish
    app.session.on_finish = lambda: (ends.append(time.perf_counter()), at_rest())
    callbacks = []

    async def one():
        gaps = []

        async def heartbeat():
            last = time.perf_counter()
            while True:
                await asyncio.sleep(HEARTBEAT)
                now = time.perf_counter()
                gaps.append(now - last)
                last = now

        beat = asyncio.ensure_future(heartbeat())
        await asyncio.sleep(0.05)
        shown.clear()
        gaps.clear()
        with loop_callbacks(callbacks):
            start = time.perf_counter()
            result = await app.handle_event(event)
            if app.frames.pending is not None:  # the full frame, rendered off the loop
                await app.frames.pending
        await asyncio.sleep(10 * HEARTBEAT)  # the heartbeat's tick after the last block (else cancelled first)
        beat.cancel()
        return result, start, max(gaps)

    try:
        result, start, gap = asyncio.run(one())
    finally:
        app.session.on_finish = at_rest
    wall, cpu = np.max(callbacks, axis=0)
    return result, {"start": start, "end": ends[-1], "gap": gap, "wall": float(wall), "cpu": float(cpu)}


def live_rows():
    """Clicks at 1x with the live view on and the 3-D view live (a script has no widget frontend: the meshcat
    server transport), alternately in an app whose previews and full frames render in its worker process (the
    page's way, the worker booted first) and in one that renders them on the loop (``worker=False``, as
    before): the preview frames that reached the image widget during each motion, the motion's pace, the loop's
    longest callback and a heartbeat's longest gap, and the end of the motion to the full-resolution frame on
    screen, against bare renders timed in the same run."""
    apps = {"worker": ClickApp(camera=CameraSpec(1280, 720), speed=1.0, live=True),
            "loop": ClickApp(camera=CameraSpec(1280, 720), speed=1.0, live=True, worker=False)}
    try:
        _warm(apps["worker"])
        shown = {name: [] for name in apps}
        for name, app in apps.items():
            app.view.image.observe(lambda change, seen=shown[name]: seen.append(time.perf_counter()), names="value")
        stats = {name: {"rate": [], "pace": [], "final": [], "gap": [], "wall": [], "cpu": []} for name in apps}
        sim = apps["worker"].sim
        preview = apps["worker"].view.preview_camera()
        view = view_matrix(sim.camera_pose())

        def bare(cam, view=view):
            return lambda: pybullet.getCameraImage(cam.width, cam.height, view, projection_matrix(cam),
                                                   renderer=pybullet.ER_TINY_RENDERER, physicsClientId=sim.client)

        bare_full = []
        for body in sim.target_ids[:4]:
            for name, app in apps.items():  # alternately, so that both see the same load
                result, times = _click_at_1x(app, body, shown[name])
                if not result.ok:
                    continue
                start, end = times["start"], times["end"]
                wall = end - start  # from the click to the end of the motion
                stats[name]["rate"].append(len([t for t in shown[name] if start < t <= end]) / wall)
                stats[name]["pace"].append(result.timings["simulated"] / wall)
                stats[name]["final"].append(shown[name][-1] - end)  # the last image is the full frame
                for key in ("gap", "wall", "cpu"):
                    stats[name][key].append(times[key])
            # at the pose the final frames were rendered from (both apps clicked the same target): the same picture
            bare_full.append(median_time(bare(sim.camera, view_matrix(sim.camera_pose())), repeat=1))
        t_preview, t_full = median_time(bare(preview), repeat=7), float(np.median(bare_full))
        pss = psutil.Process(apps["worker"].frames.worker.pid).memory_full_info().pss
    finally:
        for app in apps.values():
            app.close()
    after, before = stats["worker"], stats["loop"]

    def spread(values, scale=1.0):
        return {"p5": float(np.percentile(values, 5)) * scale, "p95": float(np.percentile(values, 95)) * scale}

    rate, pace, final, gap, wall, cpu = (float(np.median(after[k])) for k in ("rate", "pace", "final", "gap", "wall",
                                                                             "cpu"))
    final_before, gap_before, wall_before, cpu_before = (float(np.median(before[k])) for k in ("final", "gap", "wall",
                                                                                              "cpu"))
    clicks = f"{len(after['rate'])} clicks on targets from home"
    return [
        Row("app", f"live frames reaching the image widget during a click at 1x ({LIVE_WIDTH}x{preview.height} "
            "preview, 1280x720 camera, 3-D view live)", "rate", rate, "frames/s",
            baseline=f"bare getCameraImage at {preview.width}x{preview.height}", ratio=rate * t_preview,
            **spread(after["rate"]), note=f"goal >= 30 frames/s; {clicks}; ratio = live rate / bare render rate"),
        Row("app", "pace of the motion during a click at 1x with the live view", "rate", pace, "sim s / wall s",
            baseline="real time", ratio=pace, **spread(after["pace"]), note=f"goal >= 0.95; {clicks}"),
        Row("app", "longest event-loop callback during a click at 1x, to the full frame on screen, CPU time (full "
            "frame in the render worker)", "timing", cpu * 1e3, "ms", baseline="the same, full frame rendered on the "
            f"loop (worker=False: {cpu_before * 1e3:.0f} ms)", ratio=cpu / cpu_before, **spread(after["cpu"], 1e3),
            note=f"goal <= 25 ms; every callback the loop ran timed; wall time {wall * 1e3:.0f} ms (worker=False: "
                 f"{wall_before * 1e3:.0f} ms) on this shared machine; {clicks}"),
        Row("app", "longest wait between two ticks of a heartbeat task during a click at 1x (full frame in the "
            "render worker)", "timing", gap * 1e3, "ms", baseline=f"the same, full frame rendered on the loop "
            f"(worker=False: {gap_before * 1e3:.0f} ms)", ratio=gap / gap_before, **spread(after["gap"], 1e3),
            note=f"a {HEARTBEAT * 1e3:g} ms sleep; wall time: it counts waits for a core, and spans two steps of a "
                 "motion that is behind time"),
        Row("app", "end of the motion to the 1280x720 frame on screen (worker render, shared memory, JPEG, widget)",
            "timing", final * 1e3, "ms", baseline="bare getCameraImage at 1280x720, same pose", ratio=final / t_full,
            **spread(after["final"], 1e3), note=f"goal: ratio <= 1.3; rendered on the loop (worker=False): "
                                                 f"{final_before * 1e3:.0f} ms, ratio {final_before / t_full:.2f}"),
        Row("app", "render worker's memory (PSS), 1280x720 frames", "memory", pss / 2**20, "MB",
            note="its own interpreter, numpy, PyBullet and world; the frame's shared memory counted half"),
    ]


def accuracy_rows(app):
    """Clicks on random well-conditioned object pixels, from home every 4th click and from wherever the
    needle is otherwise; the tip (PyBullet) against the exact ray-box or ray-sphere hit."""
    rng = np.random.default_rng(7)
    sim = app.sim
    box_err, sphere_err, clicked_err, refused = [], [], [], 0
    for i in range(ACCURACY_CLICKS):
        if i % 4 == 0:
            app.home()
        frame = app.frame
        v, u = well_conditioned(frame, list(sim.target_ids))
        if u.size == 0:
            app.home()
            frame = app.frame
            v, u = well_conditioned(frame, list(sim.target_ids))
        k = rng.integers(u.size)
        uu, vv = u[k] + rng.uniform(-0.5, 0.5), v[k] + rng.uniform(-0.5, 0.5)
        result = app.click(uu, vv)
        if result.error is None:
            refused += 1
            continue
        exact, who = exact_points(frame, sim.scene, np.array([uu]), np.array([vv]))
        shape = sim.scene.targets[who[0] - 1] if who[0] > 0 else None
        error = float(np.linalg.norm(sim.tip_position() - exact[0]))
        clicked_err.append(result.error)
        if isinstance(shape, Box):
            box_err.append(error)
        elif isinstance(shape, Sphere):
            sphere_err.append(error)
    note = (f"{ACCURACY_CLICKS} clicks at 1280x720, sub-pixel, on pixels whose 3x3 neighbourhood sees one target"
            f"; {refused} refused (blocked line or out of reach)")
    return [
        accuracy_row("app", f"click-to-tip vs exact box surface ({len(box_err)} box clicks)", box_err, note=note),
        accuracy_row("app", f"click-to-tip vs true sphere ({len(sphere_err)} sphere clicks)", sphere_err,
                     note="the sphere is rendered as a polyhedron inside it (notebook 03x)"),
        accuracy_row("app", "click-to-tip vs the clicked (rendered) point, all clicks", clicked_err,
                     note="the controller's share of the error"),
    ]


def rows():
    start = time.perf_counter()
    out = refresh_rows() + live_rows()
    with ClickApp(viewer=False, camera=PinholeCamera.from_spec(CameraSpec()), speed=math.inf, live=False) as app:
        out += latency_rows(app)
        out += accuracy_rows(app)
    print(f"  bench_app: {time.perf_counter() - start:.0f} s")
    return out
