"""A real browser (headless Debian Chromium) loads the viewer and its WebGL canvas draws the scene.

Under CI (CI=true) these tests must run: a missing Chromium is a failure there, not a skip.
"""

import numpy as np
import psutil
import pytest
from browser import browser_page, count_near, require_chromium, screenshot, wait_for

import rcm_edu
from rcm_edu import viewer_drawing, viz
from rcm_edu.scene import TABLE_COLOUR, default_scene

pytestmark = pytest.mark.slow  # a real browser and server: `make test-slow`

VIEWPORT = (800, 600)


def rgb255(rgba):
    return np.array(rgba[:3]) * 255


def scene_colours(image: np.ndarray) -> dict[str, int]:
    """How many pixels show the table, the red remote centre and each target's colour."""
    counts = {"table": count_near(image, rgb255(TABLE_COLOUR), tol=25),
              "remote centre": count_near(image, rgb255(viewer_drawing.REMOTE_CENTRE_RGBA), tol=25)}
    for t in default_scene().targets:
        counts[t.name] = count_near(image, rgb255(t.rgba), tol=25)
    return counts


def drawn(image: np.ndarray) -> bool:
    counts = scene_colours(image)
    table_share = counts.pop("table") / (image.shape[0] * image.shape[1])
    return table_share > 0.01 and min(counts.values()) >= 3


@pytest.fixture
def page():
    require_chromium()
    with browser_page(VIEWPORT) as page:
        yield page


def test_the_canvas_shows_the_scene_and_follows_show(page):
    with rcm_edu.Viewer() as viewer:
        page.goto(viewer.url)
        canvas = page.locator("canvas").first
        canvas.wait_for(state="visible", timeout=60_000)
        image = wait_for(lambda: shot if drawn(shot := screenshot(canvas)) else None,
                         timeout=60, interval=0.25, message="the scene's colours on the canvas")
        assert image.shape[:2] == (VIEWPORT[1], VIEWPORT[0])
        # With the page connected (its websocket), every socket of the server is still on loopback.
        connections = psutil.Process(viewer.server_pid).net_connections(kind="inet")
        assert any(c.status == psutil.CONN_ESTABLISHED for c in connections)
        assert {c.laddr.ip for c in connections} | {c.raddr.ip for c in connections if c.raddr} == {"127.0.0.1"}
        # The viewer is live: a new pose changes the picture (the robot moves).
        viewer.show([2.0, -0.4, 0.40])

        def moved():
            now = screenshot(canvas)
            changed = (np.abs(now.astype(int) - image.astype(int)).max(axis=-1) > 40).sum()
            return bool(changed > 500 and drawn(now))

        wait_for(moved, timeout=60, interval=0.25, message="the canvas to show the new pose")
        # The colour check can fail: with our part of the scene deleted, meshcat's empty page is "not drawn".
        viewer._vis[viz.ROOT].delete()
        wait_for(lambda: not drawn(screenshot(canvas)), timeout=60, interval=0.25, message="an empty canvas")
