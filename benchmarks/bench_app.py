"""Click app benchmarks: click-to-command latency, the camera refresh rate in the app against bare rendering, the
live view during a click at 1x as the student sees it, and click-to-tip accuracy over 200 random object pixels
against the exact surface."""

import asyncio
import math
import time

import numpy as np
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


def live_rows():
    """Clicks at 1x with the live view on and the 3-D view live (a script has no widget frontend: the meshcat
    server transport): the preview frames that reached the image widget during each motion, the motion's pace,
    and the end of the motion to the full-resolution frame on screen, against bare renders timed in the same run."""
    with ClickApp(camera=CameraSpec(1280, 720), speed=1.0, live=True) as app:
        sim, shown = app.sim, []
        app.view.image.observe(lambda change: shown.append(time.perf_counter()), names="value")
        rates, paces, finals = [], [], []
        for body in sim.target_ids[:4]:
            app.home()
            frame = app.frame
            event = _click_event(frame, *centre_pixel(frame, body))

            async def one(event=event):
                start = time.perf_counter()
                result = await app.handle_event(event)
                return result, start

            shown.clear()
            result, start = asyncio.run(one())
            if not result.ok:
                continue
            final = result.timings["final view"]
            moving = [t for t in shown[:-1] if t > start]  # the last frame shown is the full-resolution one
            wall = shown[-1] - final - start  # from the click to the end of the motion
            rates.append(len(moving) / wall)
            paces.append(result.timings["simulated"] / wall)
            finals.append(final)
        preview = app.view.preview_camera()
        view = view_matrix(sim.camera_pose())

        def bare(cam):
            return lambda: pybullet.getCameraImage(cam.width, cam.height, view, projection_matrix(cam),
                                                   renderer=pybullet.ER_TINY_RENDERER, physicsClientId=sim.client)

        t_preview, t_full = median_time(bare(preview), repeat=7), median_time(bare(sim.camera), repeat=5)
    rate, final = float(np.median(rates)), float(np.median(finals))
    clicks = f"{len(rates)} clicks on targets from home"
    return [
        Row("app", f"live frames reaching the image widget during a click at 1x ({LIVE_WIDTH}x{preview.height} "
            "preview, 1280x720 camera, 3-D view live)", "rate", rate, "frames/s",
            baseline=f"bare getCameraImage at {preview.width}x{preview.height}", ratio=rate * t_preview,
            p5=float(np.percentile(rates, 5)), p95=float(np.percentile(rates, 95)),
            note=f"goal >= 30 frames/s; {clicks}; ratio = live rate / bare render rate"),
        Row("app", "pace of the motion during a click at 1x with the live view", "rate", float(np.median(paces)),
            "sim s / wall s", baseline="real time", ratio=float(np.median(paces)),
            p5=float(np.percentile(paces, 5)), p95=float(np.percentile(paces, 95)), note=f"goal >= 0.95; {clicks}"),
        Row("app", "end of the motion to the 1280x720 frame on screen (render, JPEG, widget)", "timing",
            final * 1e3, "ms", baseline="bare getCameraImage at 1280x720", ratio=final / t_full,
            p5=float(np.percentile(finals, 5)) * 1e3, p95=float(np.percentile(finals, 95)) * 1e3,
            note="goal: ratio <= 1.3"),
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
                     note="the sphere is rendered as a polyhedron inside it (notebook 03)"),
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
