"""The click-to-target app, driven through the same handler the page's image calls.

Oracles: the exact first hit of the clicked pixel's ray with the scene geometry (slab method,
``tests/oracles.py``), PyBullet's own tip link and contact points, and point-in-box tests of
the logged needle against the scene's boxes.
"""

import asyncio
import html
import io
import math
from pathlib import Path

import numpy as np
import pybullet
import pytest
from clock import VirtualClockLoop
from oracles import exact_points, ray_hits
from PIL import Image

from rcm_edu import CameraSpec, RCMParams, RCMSim, camera_pose, fk, ik, tip_position
from rcm_edu.app import LIVE_PERIOD, LIVE_WIDTH, ClickApp
from rcm_edu.pipeline import APPROACH_DEPTH, CHUNK_STEPS, approach_waypoints, centre_pixel, css_to_pixel
from rcm_edu.scene import Box, Scene, default_scene
from rcm_edu.sim import CONTROL_TIME_STEP

P = RCMParams()
APP_NOTEBOOK = Path(__file__).parent.parent / "apps" / "click_app.ipynb"
SMALL = CameraSpec(640, 360)
DISPLAYED = (1000.0, 562.5)  # CSS px: the image shown smaller than its 1280x720 pixels
LEFT, TOP = 17.0, 219.25  # where the page put it


def click_event(u, v, camera, displayed=DISPLAYED):
    """The browser's click event (ipyevents' fields) for image pixel (u, v) of an image shown at ``displayed``."""
    w, h = displayed
    x, y = (u + 0.5) * w / camera.width, (v + 0.5) * h / camera.height
    return {"type": "click", "clientX": LEFT + x, "clientY": TOP + y, "boundingRectLeft": LEFT,
            "boundingRectTop": TOP, "boundingRectWidth": w, "boundingRectHeight": h}


def status_field(app, name):
    """The text of one field of the status panel, as the page shows it."""
    value = app.status.value
    start = value.index(f'data-field="{name}"')
    return html.unescape(value[value.index(">", start) + 1:value.index("</td>", start)])


def needle_points(q, n=60):
    """Points along the needle from the remote centre to the tip (world, m), for each pose (..., n, 3)."""
    tip = tip_position(q, P)
    s = np.linspace(0.0, 1.0, n)[:, None]
    return P.remote_centre + s * (tip[..., None, :] - P.remote_centre)


def inside(shape, points, margin=5e-4):
    """Which points lie inside ``shape`` by more than ``margin`` (m)."""
    if isinstance(shape, Box):
        T = shape.pose
        local = (points - T[:3, 3]) @ T[:3, :3]
        return (np.abs(local) < np.array(shape.half_extents) - margin).all(axis=-1)
    return np.linalg.norm(points - np.array(shape.center), axis=-1) < shape.radius - margin


@pytest.fixture(scope="module")
def app():
    with ClickApp(viewer=False, speed=math.inf, live=False) as a:
        yield a


@pytest.fixture
def small_app():
    with ClickApp(viewer=False, camera=SMALL, speed=math.inf, live=False) as a:
        yield a


# --- the pure steps ------------------------------------------------------------------------------


@pytest.mark.parametrize("displayed", [(1280.0, 720.0), (640.0, 360.0), (1000.0, 562.5), (1250.0, 703.125)])
def test_css_to_pixel_puts_css_pixel_centres_on_image_pixels(displayed):
    w, h = displayed
    # At 1:1 the centre of CSS pixel k is image pixel k; at any size the image's edges are -1/2 and W - 1/2.
    np.testing.assert_allclose(css_to_pixel(0.0, 0.0, w, h, 1280, 720), [-0.5, -0.5])
    np.testing.assert_allclose(css_to_pixel(w, h, w, h, 1280, 720), [1279.5, 719.5])
    k = np.arange(0, 1280, 97)
    got = np.array([css_to_pixel((i + 0.5) * w / 1280, (i % 720 + 0.5) * h / 720, w, h, 1280, 720) for i in k])
    np.testing.assert_allclose(got, np.stack([k, k % 720], axis=-1), atol=1e-9)


def test_css_to_pixel_rejects_a_zero_size_and_nan():
    with pytest.raises(ValueError, match="size > 0"):
        css_to_pixel(1, 1, 0, 10, 640, 360)
    with pytest.raises(ValueError, match="finite"):
        css_to_pixel(float("nan"), 1, 10, 10, 640, 360)


def test_approach_retracts_re_aims_high_above_the_table_then_inserts_along_the_final_line():
    rng = np.random.default_rng(5)
    lim = P.limits
    for q_now, q_target in rng.uniform(lim[:, 0], lim[:, 1], size=(50, 2, 3)):
        w = approach_waypoints(q_now, q_target, P)
        d_aim = min(q_now[2], APPROACH_DEPTH)
        np.testing.assert_allclose(w[0], [q_now[0], q_now[1], d_aim])
        np.testing.assert_allclose(w[1], [q_target[0], q_target[1], d_aim])
        np.testing.assert_allclose(w[2], q_target)
        # Retracted, the whole needle up to the tip is at least l1 - APPROACH_DEPTH above the table.
        assert (tip_position(w[:2], P)[:, 2] >= P.l1 - APPROACH_DEPTH - 1e-12).all()
        # The insertion keeps the needle's direction: only d changes on the last leg.
        np.testing.assert_allclose(fk(w[1], P)[:3, 2], fk(w[2], P)[:3, 2], atol=1e-12)


# --- the sim additions the app relies on -----------------------------------------------------------


def test_without_robot_collisions_the_tip_rests_on_a_box_and_with_them_it_does_not():
    box = default_scene(0).targets[0]
    top = np.array(box.center) + [0, 0, box.half_extents[2]]
    errors, contacts = {}, {}
    for enabled in (True, False):
        with RCMSim(camera=SMALL) as sim:
            sim.set_robot_collisions(enabled)
            result = sim.move_tip_to(top)
            errors[enabled] = result.error
            contacts[enabled] = pybullet.getContactPoints(bodyA=sim.robot_id, physicsClientId=sim.client)
            position = pybullet.getBasePositionAndOrientation(sim.target_ids[0], physicsClientId=sim.client)[0]
            np.testing.assert_allclose(position, box.center, atol=1e-12)  # static: never pushed
    assert contacts[True] and errors[True] > 5e-4  # the needle stops short on the box
    assert not contacts[False] and errors[False] < 1e-4


def test_scene_hit_sees_the_scene_not_the_robot():
    box = default_scene(0).targets[0]
    with RCMSim(camera=SMALL) as sim:
        above = np.array(box.center) + [0, 0, 0.2]
        body, point = sim.scene_hit(above, np.array(box.center))
        assert body == sim.target_ids[0]
        assert abs(point[2] - 2 * box.half_extents[2]) < 1e-3
        # Straight down from the remote centre the ray passes the robot's post and meets the table.
        body, point = sim.scene_hit(P.remote_centre, [0.0, 0.0, -0.5])
        assert body == sim.table_id and abs(point[2]) < 1e-6
        assert sim.scene_hit([0.0, 0.0, 0.5], [0.0, 0.0, 0.35]) is None


# --- clicks that reach ------------------------------------------------------------------------------


def test_every_box_target_clicked_in_the_page_ends_on_the_exact_surface_under_the_pixel(app):
    """At 1280x720, shown at 1000x562.5 CSS px, a sub-pixel click on each box."""
    sim = app.sim
    boxes = [(b, t) for b, t in zip(sim.target_ids, sim.scene.targets, strict=True) if isinstance(t, Box)]
    assert len(boxes) == 4
    for body, box in boxes:
        app.home()
        frame = app.frame
        assert frame.camera.width == 1280
        u, v = centre_pixel(frame, body) + [0.3, -0.2]
        result = app.handle_event(click_event(u, v, frame.camera))
        assert result.ok, result.message
        np.testing.assert_allclose(result.pixel, [u, v], atol=1e-9)
        exact, who = exact_points(frame, sim.scene, np.array([u]), np.array([v]))
        assert who[0] == sim.scene.targets.index(box) + 1
        tip = sim.link_pose(sim.tip_link)[:3, 3]  # PyBullet's tip link
        assert np.linalg.norm(tip - exact[0]) < 1e-3, box.name
        assert np.linalg.norm(result.p_world - exact[0]) < 1e-4  # the clicked point is on the surface
        assert result.error < 1e-4
        np.testing.assert_allclose(result.q_target, ik(exact[0], P, q_ref=result.q_start), atol=1e-3)
        # The status panel shows what the result says.
        assert status_field(app, "message") == result.message
        assert status_field(app, "pixel") == f"{u:.2f}, {v:.2f}"
        assert status_field(app, "error") == f"{1e3 * result.error:.3f}"
        # No contact and no object pushed; the logged needle never entered another object, and the
        # clicked box only within 2 mm of the clicked point (it ends on its surface).
        assert not pybullet.getContactPoints(bodyA=sim.robot_id, physicsClientId=sim.client)
        logged = np.concatenate([m.response.q for m in result.moves])
        assert [len(m.response.q) > 0 for m in result.moves] == [True, True, True]
        points = needle_points(logged).reshape(-1, 3)
        for shape in sim.scene.targets:
            into = inside(shape, points)
            if shape is box:
                assert (np.linalg.norm(points[into] - exact[0], axis=-1) < 2e-3).all(), shape.name
            else:
                assert not into.any(), f"the needle went through the {shape.name} on the way to the {box.name}"
        assert (points[:, 2] > -5e-4).all()  # nor into the table


def test_the_sphere_and_the_table_can_be_clicked_too(small_app):
    """Away from boxes: the table is exact (a plane); the sphere is rendered tessellated, so its
    clicked point is on the rendered surface, within about a millimetre of the true sphere."""
    sim = small_app.sim
    for body, name, tolerance in ((sim.target_ids[3], "yellow sphere", 2e-3), (sim.table_id, "table", 1e-3)):
        small_app.home()
        frame = small_app.frame
        u, v = centre_pixel(frame, body) if body != sim.table_id else (320.0, 60.0)
        result = small_app.click(u, v)
        assert result.ok and result.body == name, result.message
        exact, who = exact_points(frame, sim.scene, np.array([u]), np.array([v]))
        assert (who[0] == 0) == (name == "table")
        assert np.linalg.norm(sim.tip_position() - exact[0]) < tolerance, name


# --- bad clicks ----------------------------------------------------------------------------------------


def assert_refused(app, result, words):
    assert not result.ok
    assert words in result.message, result.message
    assert status_field(app, "message") == result.message
    assert "Traceback" not in result.message


def test_bad_clicks_say_why_and_leave_the_robot_where_it_is(small_app):
    app, sim = small_app, small_app.sim
    looking_far = (0.0, -0.35, 0.3)  # the needle 20 degrees down: the camera sees past the table
    sim.reset(looking_far)
    frame = app.refresh()
    seg = frame.seg
    background = np.argwhere(seg == -1)
    robot = np.argwhere(seg == sim.robot_id)
    assert len(background) and len(robot)
    table = np.argwhere(seg == sim.table_id)
    far = [(v, u) for v, u in table[:: max(1, len(table) // 2000)]
           if np.linalg.norm(frame.pixel_to_world(u, v) - P.remote_centre) > P.d_limits[1] + 0.01]
    assert far
    cases = [
        ("background", lambda: app.click(*background[len(background) // 2][::-1]), "sees no surface"),
        ("the robot", lambda: app.click(*robot[len(robot) // 2][::-1]), "on the robot itself"),
        ("out of reach", lambda: app.click(*far[len(far) // 2][::-1]), "out of reach"),
        ("outside, pixels", lambda: app.click(640, 10), "outside the 640x360 image"),
        ("outside, in the page", lambda: app.handle_event(
            {**click_event(10, 10, frame.camera), "clientX": LEFT - 3.0}), "outside the 640x360 image"),
        ("not a number", lambda: app.click(float("nan"), 3), "not finite"),
        ("no position", lambda: app.handle_event({"type": "click"}), "could not read the click's position"),
    ]
    for label, do, words in cases:
        q, tip = sim.q, sim.tip_position()
        result = do()
        assert_refused(app, result, words)
        assert np.array_equal(sim.q, q) and np.array_equal(sim.tip_position(), tip), label
        np.testing.assert_allclose(result.q, q, atol=0)


def blocked_scene():
    """A target box and a bar hung across the line from the remote centre to the box's top."""
    target = Box("red box", (-0.20, 0.0, 0.015), (0.015, 0.015, 0.015), (0.85, 0.15, 0.15, 1.0))
    top = np.array([-0.20, 0.0, 0.03])
    middle = P.remote_centre + 0.55 * (top - P.remote_centre)
    bar = Box("grey bar", tuple(middle), (0.004, 0.04, 0.004), (0.5, 0.5, 0.5, 1.0))
    return Scene(default_scene(0).table, (target, bar))


def test_a_click_whose_insertion_line_is_blocked_is_refused():
    scene = blocked_scene()
    with RCMSim(camera=SMALL, scene=scene) as sim, ClickApp(sim, viewer=False, speed=math.inf) as app:
        frame = app.frame
        pixels = np.argwhere(frame.seg == sim.target_ids[0])
        assert len(pixels)
        # Oracle: a pixel of the box whose exact surface point the bar hides from the remote centre.
        blocked = None
        for v, u in pixels[:: max(1, len(pixels) // 300)]:
            exact, who = exact_points(frame, scene, np.array([u]), np.array([v]))
            if who[0] != 1:
                continue
            direction = exact[0] - P.remote_centre
            t, hit = ray_hits(Scene(scene.table, (scene.targets[1],)), P.remote_centre, direction[None])
            if hit[0] == 1 and t[0] < 0.95:
                blocked = (u, v)
                break
        assert blocked is not None
        q = sim.q
        result = app.click(*blocked)
        assert_refused(app, result, "passes through the grey bar")
        assert np.array_equal(sim.q, q)


# --- the page stays live while the needle moves ----------------------------------------------------------


def test_the_motion_runs_as_a_task_paced_to_real_time_a_second_click_is_refused_and_the_view_follows_the_needle():
    """On a virtual clock: the motion's task waits for the loop's clock between chunks (the wall time it took is
    its simulated time, within one chunk), other coroutines run all along, and a live preview LIVE_WIDTH px
    wide is rendered after every chunk but at most every LIVE_PERIOD s while the needle moves. A virtual clock
    cannot wait for a process: the full frame renders in the kernel here (worker=False, the fallback);
    tests/test_app_render.py runs the render worker on a real loop."""
    loop = VirtualClockLoop()
    with ClickApp(viewer=False, camera=SMALL, speed=1.0, live=True, worker=False) as app:
        sim = app.sim
        renders = []  # (virtual time, q) of each camera render
        render = sim.render

        def counting_render(*args, **kwargs):
            frame = render(*args, **kwargs)
            renders.append((loop.time(), frame.q, frame.camera.width))
            return frame

        sim.render = counting_render
        first = app.frame
        u, v = centre_pixel(first, sim.target_ids[0])
        exact, _ = exact_points(first, sim.scene, np.array([u]), np.array([v]))
        ticks = []

        async def ticker():
            while True:
                ticks.append(loop.time())
                await asyncio.sleep(0.01)

        async def scenario():
            ticking = asyncio.ensure_future(ticker())
            start = loop.time()
            task = app.handle_event(click_event(u, v, first.camera, (700.0, 393.75)))
            assert isinstance(task, asyncio.Task) and app.busy
            await asyncio.sleep(0.2)
            assert app.busy and not task.done()
            second = app.handle_event(click_event(*centre_pixel(first, sim.target_ids[1]), first.camera))
            result = await task
            end = loop.time()
            ticking.cancel()
            return result, second, start, end

        result, second, start, end = loop.run_scenario(scenario())
        assert result.ok, result.message
        assert not second.ok and "still moving" in second.message and "not queued" in second.message
        assert np.linalg.norm(sim.tip_position() - exact[0]) < 1e-3  # the first click's point, not the second's
        simulated = result.timings["simulated"]
        assert simulated > 1.0
        # Paced: the last chunk's simulated time has passed on the clock; the steps after it are not waited for.
        assert simulated - CHUNK_STEPS * CONTROL_TIME_STEP - 1e-9 <= end - start <= simulated + 1e-9
        during = [t for t in ticks if start <= t <= end]
        assert len(during) >= int((end - start) / 0.01) - 1  # the loop ran the ticker all along
        moving = [(t, q, width) for t, q, width in renders if start < t < end]
        times = np.array([t for t, _, _ in moving])
        chunk_time = CHUNK_STEPS * CONTROL_TIME_STEP  # > LIVE_PERIOD: one preview per chunk on this virtual clock
        assert len(moving) >= int(simulated / max(LIVE_PERIOD, chunk_time)) - 2
        assert (np.diff(times) >= LIVE_PERIOD - 1e-9).all()
        assert {width for _, _, width in moving} == {LIVE_WIDTH}  # previews; the final frame is full size
        assert renders[-1][2] == SMALL.width
        assert np.ptp(np.array([q for _, q, _ in moving]), axis=0).max() > 0.05  # the eye-in-hand view moved


def test_a_render_slower_than_the_live_period_still_leaves_the_physics_that_long_between_two_renders():
    """Each render takes 0.5 s of the virtual clock (a busy machine): the next preview waits a quarter as long
    again after its end, so previews start at least 0.625 s apart and the physics keeps a fifth of the wall time,
    not one preview per chunk. The final frame renders in the kernel (worker=False: a virtual clock)."""
    loop = VirtualClockLoop()
    with ClickApp(viewer=False, camera=SMALL, speed=1.0, live=True, worker=False) as app:
        render = app.sim.render
        starts = []

        def slow_render(*args, **kwargs):
            starts.append(loop.time())
            loop.now += 0.5
            return render(*args, **kwargs)

        app.sim.render = slow_render
        u, v = centre_pixel(app.frame, app.sim.target_ids[0])

        async def scenario():
            return await app.handle_event(click_event(u, v, app.frame.camera))

        result = loop.run_scenario(scenario())
        assert result.ok, result.message
        chunks = sum(math.ceil(len(m.response.t) / CHUNK_STEPS) for m in result.moves)
        moving = starts[:-1]  # the last is the final view
        assert 2 <= len(moving) < chunks / 3
        assert (np.diff(moving) >= 1.25 * 0.5 - 1e-9).all()


def test_closing_the_app_during_a_motion_stops_it_cleanly_and_closes_its_widgets_and_teleop():
    from rcm_edu.teleop import attach

    loop = VirtualClockLoop()
    app = ClickApp(viewer=False, camera=SMALL, speed=1.0, live=True)
    teleop = attach(app)
    sim = app.sim
    first = app.frame
    u, v = centre_pixel(first, sim.target_ids[0])

    async def scenario():
        before = asyncio.all_tasks()  # this one and the loop's wait_for
        task = app.handle_event(click_event(u, v, first.camera))
        await asyncio.sleep(0.3)  # virtual seconds: the motion, longer than a second, is under way
        assert app.busy and not task.done()
        q = sim.q
        app.close()  # raises nothing
        assert not app.busy
        await asyncio.sleep(0.05)
        return task, asyncio.all_tasks() - before, q

    task, others, q = loop.run_scenario(scenario())
    assert task.cancelled()  # not ended on pybullet.error "Not connected"
    assert not others  # no task left running
    assert sim.closed
    assert np.abs(q - P.home).max() > 1e-3  # it had moved
    assert all(w.comm is None for w in (app.widget, app.view.image, app.status, app.view.home_button,
                                        teleop.panel, teleop.controller))
    assert app.view.events.comm is None  # the ipyevents listener too


# --- the controls ---------------------------------------------------------------------------------------


def decode(jpeg):
    return np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB"))


def test_controls_home_new_targets_resolution_and_views(small_app):
    app = small_app
    app.click(*centre_pixel(app.frame, app.sim.target_ids[0]))
    app.view.home_button.click()
    np.testing.assert_allclose(app.sim.tip_position(), tip_position(P.home, P), atol=1e-4)
    q = app.sim.q
    old = app.sim
    app.view.targets_button.click()
    assert app.seed == 1 and app.sim is not old and old.closed
    assert app.sim.scene == default_scene(1)
    np.testing.assert_allclose(app.sim.q, q, atol=1e-12)
    assert app.frame.q is not None and set(app.sim.target_ids) <= set(np.unique(app.frame.seg))
    app.view.resolution_menu.value = (1280, 720)
    assert app.frame.rgb.shape == (720, 1280, 3) and decode(app.view.image.value).shape == (720, 1280, 3)
    app.view.resolution_menu.value = (640, 360)
    rgb = decode(app.view.image.value)
    app.view.mode.value = "depth"
    depth = decode(app.view.image.value).astype(int)
    assert np.abs(depth[..., 0] - depth[..., 2]).max() < 16  # grey (JPEG keeps it nearly so)
    near = np.unravel_index(np.argmin(app.frame.depth), app.frame.depth.shape)
    far = np.unravel_index(np.argmax(np.where(app.frame.surface, app.frame.depth, 0)), app.frame.depth.shape)
    assert depth[near][0] > depth[far][0] + 100  # near is bright
    app.view.mode.value = "segmentation"
    seg = decode(app.view.image.value).astype(int)
    u, v = centre_pixel(app.frame, app.sim.target_ids[0]).astype(int)
    assert np.abs(seg[v, u] - 255 * np.array(app.sim.scene.targets[0].rgba[:3])).max() < 40
    app.view.mode.value = "RGB"
    assert np.abs(decode(app.view.image.value).astype(int) - rgb).mean() < 2


STATUS_FIELDS = ("state", "image", "clicks", "pixel", "body", "depth", "p_cam", "p_world", "q_target", "tip", "error",
                 "message")


def test_the_status_panel_shows_every_field_and_label_before_the_first_click(small_app):
    app = small_app
    assert len(app.results) == 0
    for name in STATUS_FIELDS:
        status_field(app, name)  # raises when the field is missing
    for label in ("clicked pixel (u, v)", "world point", "tip (PyBullet)", "tip error"):
        assert f">{label}</th>" in app.status.value
    assert status_field(app, "state") == "idle" and status_field(app, "clicks") == "0"
    assert status_field(app, "pixel") == "" and status_field(app, "tip") == ""


def test_look_from_home_shows_the_home_view_without_moving_the_needle_and_a_click_on_it_reaches_any_target(small_app):
    app = small_app
    red, blue = app.sim.target_ids[0], app.sim.target_ids[2]
    assert app.click(*centre_pixel(app.frame, red)).ok
    assert blue not in app.frame.seg  # after the move the camera no longer sees the blue box
    q, qd = app.sim.q, app.sim.qd
    app.view.home_view_toggle.value = True  # the button in the page
    assert app.home_view and status_field(app, "image") == "from the home pose"
    np.testing.assert_array_equal(app.sim.q, q)  # the needle has not moved, not even its velocities
    np.testing.assert_array_equal(app.sim.qd, qd)
    frame = app.frame
    np.testing.assert_allclose(frame.T_world_cam, camera_pose(P.home, P), atol=1e-6)  # PyBullet's camera link vs fk
    u, v = centre_pixel(frame, blue)
    exact, who = exact_points(frame, app.sim.scene, np.array([u]), np.array([v]))
    assert who[0] == 3  # shape 0 is the table, then the targets in order
    result = app.handle_event(click_event(u, v, frame.camera, displayed=(640.0, 360.0)))
    assert result.ok and result.body == "blue box", result.message
    np.testing.assert_allclose(result.q_start, q)  # it started from where the needle rested
    assert np.linalg.norm(app.sim.tip_position() - exact[0]) < 1e-3
    assert not app.home_view and not app.view.home_view_toggle.value  # the live view again
    assert status_field(app, "image") == "the camera now"
    app.view.home_view_toggle.value = True
    app.view.home_view_toggle.value = False  # back to the live view by hand
    assert not app.home_view and app.frame.T_world_cam == pytest.approx(app.sim.camera_pose(), abs=1e-12)


# --- the headless demo -----------------------------------------------------------------------------------


def test_demo_command_prints_the_table_and_writes_the_marked_view(tmp_path, capsys):
    from rcm_edu.cli import main

    out = tmp_path / "demo.png"
    assert main(["demo", "--out", str(out), "--resolution", "640x360"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line for line in lines if line.split()[-1] == "ok"]
    assert len(rows) == 5  # every target reached
    assert all(float(row.split()[-2]) < 1.0 for row in rows)  # tip error, mm
    picture = np.asarray(Image.open(out).convert("RGB"))
    assert picture.shape == (360, 640, 3)
    marker = (np.abs(picture.astype(int) - [255, 140, 0]).max(axis=-1) < 30).sum()
    assert marker > 5 * 20  # the five orange click marks
    assert main(["demo", "--out", str(out), "--resolution", "640by360"]) == 2


@pytest.mark.parametrize("query, says", [("resolution=abc", "?resolution=abc is not a size the app offers"),
                                         ("resolution=640x360x2", "?resolution=640x360x2 is not a size"),
                                         ("resolution=0x360", "?resolution=0x360 is not a size"),
                                         ("resolution=70000x10", "?resolution=70000x10 is not a size"),
                                         ("resolution=99999999999999999999x1", "?resolution=99999999999999999999x1 is"),
                                         ("resolution=640x360&resolution=1280x720", "?resolution= is given twice"),
                                         ("seed=three", "?seed=three is not a scene seed")])
def test_the_voila_app_shows_a_message_not_a_traceback_for_a_bad_query(monkeypatch, query, says):
    import nbformat

    source = nbformat.read(APP_NOTEBOOK, as_version=4).cells[1].source
    monkeypatch.setenv("QUERY_STRING", query)
    namespace = {}
    exec(compile(source, str(APP_NOTEBOOK), "exec"), namespace)  # the app's cell, as Voila runs it
    page = namespace["page"]._repr_html_()  # plain HTML: in the page Voila sends, no widget needed
    assert "The app did not start" in page and html.escape(says) in page
    assert "app" not in namespace  # refused before the app (and its camera) exists


def test_the_app_plans_with_the_ik_it_is_given_and_shows_its_refusal():
    """A student's IK drives the app: its joints are planned (its calls are seen), its refusal is the click's."""
    from rcm_edu.errors import UnreachableError

    calls = []

    def student_ik(p, params=None, q_ref=None):
        calls.append(np.array(p))
        if len(calls) > 1:
            raise UnreachableError("my ik gives up on the second click")
        return ik(p, params, q_ref=q_ref)

    with ClickApp(viewer=False, camera=SMALL, speed=math.inf, live=False, ik=student_ik) as app:
        red, blue = app.sim.target_ids[0], app.sim.target_ids[2]
        first = app.click(*centre_pixel(app.frame, red))
        assert first.ok, first.message
        np.testing.assert_array_equal(calls[0], first.p_world)
        app.look_from_home()
        q = app.sim.q
        second = app.click(*centre_pixel(app.frame, blue))
        assert_refused(app, second, "my ik gives up on the second click")
        np.testing.assert_array_equal(app.sim.q, q)


def test_an_event_that_is_not_a_click_is_refused_as_a_result_and_not_counted(small_app):
    result = small_app.handle_event({"type": "mousemove", "clientX": 3.0})
    assert not result.ok and "is not a click" in result.message
    assert small_app.clicks == 0 and len(small_app.results) == 0


def test_the_live_preview_sees_what_the_full_frame_sees_at_a_quarter_of_the_pixels():
    """The preview camera is the sim's scaled about pixel corners: a world point projects to the same place in
    both images (``(u + 0.5) s - 0.5``), and a rendered preview shows the same body there."""
    with ClickApp(viewer=False, camera=CameraSpec(1280, 720), live=True) as app:
        full, small = app.sim.camera, app.view.preview_camera()
        assert (small.width, small.height) == (LIVE_WIDTH, 180)
        p_cam = np.array([[0.03, -0.02, 0.3], [-0.1, 0.05, 0.5]])
        s = LIVE_WIDTH / full.width
        np.testing.assert_allclose(small.camera_to_pixel(p_cam), (full.camera_to_pixel(p_cam) + 0.5) * s - 0.5,
                                   atol=1e-12)
        preview = app.sim.render(small)
        u, v = centre_pixel(app.frame, app.sim.target_ids[0])
        us, vs = np.rint((np.array([u, v]) + 0.5) * s - 0.5).astype(int)
        assert preview.seg[vs, us] == app.frame.seg[int(round(v)), int(round(u))]


def test_requests_other_than_clicks_while_the_needle_moves_are_refused_as_results_and_change_nothing():
    """new targets, a new resolution and look from home, asked while a click's motion runs: each returns a
    ClickResult with ok=False saying why (never None, never only a status text), and the world, the camera and
    the frame on screen stay as they were; at rest the same requests succeed with ok=True."""
    loop = VirtualClockLoop()
    with ClickApp(viewer=False, camera=SMALL, speed=1.0, live=False, worker=False) as app:
        frame, camera, seed = app.frame, app.sim.camera, app.seed
        u, v = centre_pixel(frame, app.sim.target_ids[0])

        async def scenario():
            task = app.handle_event(click_event(u, v, frame.camera))
            await asyncio.sleep(0.1)
            answers = [app.new_targets(), app.set_resolution(320, 180), app.look_from_home()]
            return answers, await task

        answers, result = loop.run_scenario(scenario())
        assert result.ok, result.message
        for answer in answers:
            assert not answer.ok and "refused, the needle is moving" in answer.message, answer
        assert app.seed == seed and app.sim.camera is camera and not app.view.home_view
        assert app.set_resolution(320, 180).ok and app.frame.camera.width == 320
        assert app.look_from_home().ok and app.view.home_view
        assert app.new_targets().ok and app.seed == seed + 1
