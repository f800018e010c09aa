"""Run All Cells in JupyterLab, in a real browser, leaves live widgets: 04's click app and 04b's teleop panel.

The test starts JupyterLab from this environment (127.0.0.1, a free port, a token, its own HOME)
on copies of the notebooks, opens each in headless Debian Chromium and runs all cells as the
menu's "Run All Cells" does. Then it uses the page as a student would: in 04 it clicks a box in
the last view of the app (section 11), checks the tip against the exact surface under the
clicked pixel (the oracle runs here: the same deterministic world, seed 0 at home, and the exact
ray-box intersection), presses "look from home" and reaches a box the camera no longer saw; in
04b it presses "→" in section 5's panel and checks that the tip moved toward the image's right.
It also checks that the course's Lab settings are in force (no news pop-up) and that the app's
layout does not move when the status fills. One SIGTERM to Lab ends it, its kernels and their
meshcat servers. Slow (a minute or two per notebook on 2 cores): ``pytest -m slow``.
"""

import json
import shutil
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from browser import browser_page, lab_server, require_chromium, run_all_in_lab, wait_for
from oracles import exact_points

from rcm_edu import RCMParams, RCMSim, camera_pose
from rcm_edu.app import centre_pixel

pytestmark = pytest.mark.slow

NOTEBOOKS = Path(__file__).parent.parent / "notebooks"
VIEWPORT = (1400, 1000)
NEWS = "Would you like to get notified about official Jupyter news?"


@pytest.fixture
def lab(tmp_path):
    require_chromium()
    root = tmp_path / "course"
    root.mkdir()
    for name in ("04_sim_click.ipynb", "04b_teleop.ipynb"):
        shutil.copy(NOTEBOOKS / name, root / name)
    with lab_server(root, tmp_path) as url:
        yield url


def field(page, name: str) -> str:
    """A field of the status panel in the last view of the app on the page."""
    return page.locator(f'[data-field="{name}"]').last.inner_text()


def numbers(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.replace("°", "").replace("mm", "").split(",")])


def layout(page) -> dict:
    """Where the last camera image sits in its cell's output (CSS px), and whether the 'view' label is clipped."""
    return page.evaluate("""() => {
      const images = document.querySelectorAll('.rcm-camera');
      const image = images[images.length - 1];
      const box = image.getBoundingClientRect();
      const out = image.closest('.jp-OutputArea-output').getBoundingClientRect();
      const label = [...image.closest('.widget-vbox').querySelectorAll('.widget-label')]
                    .find(e => e.textContent === 'view');
      return {x: box.x - out.x, y: box.y - out.y, width: box.width, height: box.height,
              label_clipped: label.scrollWidth > label.clientWidth};
    }""")


def click_pixel(page, pixel, size):
    """Click image pixel ``(u, v)`` of the last camera image, aimed from its bounding box (CSS px)."""
    image = page.locator(".rcm-camera").last
    image.scroll_into_view_if_needed()
    box = image.bounding_box()
    page.mouse.click(box["x"] + (pixel[0] + 0.5) * box["width"] / size[0],
                     box["y"] + (pixel[1] + 0.5) * box["height"] / size[1])
    return size[0] / box["width"]  # one CSS pixel, in image pixels


def wait_for_click(page, before: int) -> str:
    wait_for(lambda: field(page, "clicks") == str(before + 1) and field(page, "state") == "idle", timeout=120,
             message="the kernel to report the click's move")
    return field(page, "message")


def test_run_all_in_04_leaves_a_live_app_a_click_moves_the_tip_and_look_from_home_aims_anywhere(lab):
    base, token = lab.split("/lab?token=")
    with urllib.request.urlopen(f"{base}/lab/api/settings/@jupyterlab/apputils-extension:notification?token={token}",
                                timeout=10) as answer:
        assert json.load(answer)["schema"]["properties"]["fetchNews"]["default"] == "false"  # the course's setting
    with RCMSim(seed=0) as sim:  # the page's world, at home, as the kernel builds it
        frame = sim.render()
        red, blue = sim.target_ids[0], sim.target_ids[2]
    size = (frame.camera.width, frame.camera.height)
    with browser_page(viewport=VIEWPORT) as page:
        run_all_in_lab(page, lab, "04_sim_click.ipynb")
        assert page.locator(".rcm-camera").count() == 2  # section 1 and section 11: one app, two live views
        image = page.locator(".rcm-camera").last
        image.scroll_into_view_if_needed()
        assert image.is_visible() and image.evaluate("e => e.complete && e.naturalWidth") == size[0]
        assert field(page, "message").startswith("home:") and field(page, "state") == "idle"
        assert page.get_by_text(NEWS).count() == 0
        before = layout(page)
        assert not before["label_clipped"]
        clicks = int(field(page, "clicks"))
        css_px = click_pixel(page, centre_pixel(frame, red), size)
        message = wait_for_click(page, clicks)
        got, tip = numbers(field(page, "pixel")), numbers(field(page, "tip")) / 1e3
        assert layout(page) == before  # the status filled in, nothing moved
        assert message.startswith("reached the red box"), message
        assert np.abs(got - centre_pixel(frame, red)).max() <= css_px
        exact, who = exact_points(frame, sim.scene, got[:1], got[1:])
        assert who[0] == 1 and np.linalg.norm(tip - exact[0]) < 1e-3
        page.get_by_role("button", name="look from home").last.click()
        wait_for(lambda: field(page, "image") == "from the home pose", timeout=60, message="the view from home")
        css_px = click_pixel(page, centre_pixel(frame, blue), size)  # the home frame sees the blue box again
        message = wait_for_click(page, clicks + 1)
        got, tip = numbers(field(page, "pixel")), numbers(field(page, "tip")) / 1e3
    assert message.startswith("reached the blue box"), message
    assert np.abs(got - centre_pixel(frame, blue)).max() <= css_px
    exact, who = exact_points(frame, sim.scene, got[:1], got[1:])
    assert who[0] == 3 and np.linalg.norm(tip - exact[0]) < 1e-3


def teleop_tip(page) -> np.ndarray:
    """The tip section 5's panel shows (PyBullet's tip link, m)."""
    return np.array(page.locator(".rcm-teleop-state").first.get_attribute("data-state").split(), dtype=float)[3:]


def test_run_all_in_04b_leaves_section_5s_panel_live_and_a_jog_button_moves_the_tip_to_the_image_right(lab):
    right = camera_pose(RCMParams().home)[:3, 0]  # the image's right at home, world frame
    with browser_page(viewport=VIEWPORT) as page:
        run_all_in_lab(page, lab, "04b_teleop.ipynb")
        panel = page.locator(".rcm-teleop-state").first
        panel.scroll_into_view_if_needed()
        assert panel.is_visible()
        assert page.locator(".rcm-camera").last.is_visible()  # the click app with its own robot, below
        tip0 = teleop_tip(page)
        page.get_by_role("button", name="\u2192").first.click()

        def moved_and_stopped():
            state = page.locator(".rcm-teleop-state").first
            tip = teleop_tip(page)
            return tip if state.get_attribute("data-moving") == "0" and np.linalg.norm(tip - tip0) > 1e-3 else None

        tip = wait_for(moved_and_stopped, timeout=60, message="the tip to move and stop")
    step = tip - tip0
    assert step @ right > 0.95 * np.linalg.norm(step), (step, right)  # toward the image's right
