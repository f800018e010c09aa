"""Run All Cells in JupyterLab, in a real browser, leaves live widgets: 04's click app and 04b's teleop panel.

The test starts JupyterLab from this environment (127.0.0.1, a free port, a token, its own HOME)
on copies of the notebooks, opens each in headless Debian Chromium and runs all cells as the
menu's "Run All Cells" does. Then it uses the page as a student would: in 04 it clicks a box in
the app's view at the notebook's end ("Your turn"), checks the tip against the exact surface
under the clicked pixel (the oracle runs here: the same deterministic world, seed 0 at home, and
the exact ray-box intersection), presses "look from home" and reaches a box the camera no longer saw; in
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
from rcm_edu.pipeline import centre_pixel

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


def output_of(page, snippet: str):
    """The output area of the code cell whose source contains ``snippet`` (a Playwright locator)."""
    index = page.evaluate("""(snippet) => {
      const cells = window.jupyterapp.shell.currentWidget.content.widgets;
      const i = cells.findIndex(c => c.model.type === 'code' && c.model.sharedModel.getSource().includes(snippet));
      if (i >= 0) cells[i].outputArea.node.setAttribute('data-rcm-output', String(i));
      return i;
    }""", snippet)
    assert index >= 0, f"no code cell holds {snippet!r}"
    return page.locator(f'[data-rcm-output="{index}"]')


def field(app, name: str) -> str:
    """A field of the status panel of the app in ``app`` (a cell's output)."""
    return app.locator(f'[data-field="{name}"]').inner_text()


def numbers(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.replace("°", "").replace("mm", "").split(",")])


def layout(app) -> dict:
    """Where the camera image sits in ``app`` (CSS px from the output's corner); whether its pane overflows
    (then the browser may scroll it) and whether the 'view' label is cut by the pane's edge."""
    return app.evaluate("""(out) => {
      const image = out.querySelector('.rcm-camera'), pane = image.parentElement;
      const box = image.getBoundingClientRect(), corner = out.getBoundingClientRect();
      const label = [...pane.querySelectorAll('.widget-label')].find(e => e.textContent === 'view');
      return {x: box.x - corner.x, y: box.y - corner.y, width: box.width, height: box.height,
              overflows: pane.scrollWidth > pane.clientWidth || pane.scrollLeft !== 0,
              label_cut: label.getBoundingClientRect().left < pane.getBoundingClientRect().left
                         || label.scrollWidth > label.clientWidth};
    }""")


def click_pixel(page, app, pixel, size):
    """Click image pixel ``(u, v)`` of the camera image in ``app``, aimed from its bounding box (CSS px)."""
    image = app.locator(".rcm-camera")
    image.scroll_into_view_if_needed()
    box = image.bounding_box()
    page.mouse.click(box["x"] + (pixel[0] + 0.5) * box["width"] / size[0],
                     box["y"] + (pixel[1] + 0.5) * box["height"] / size[1])
    return size[0] / box["width"]  # one CSS pixel, in image pixels


def wait_for_click(app, before: int) -> str:
    wait_for(lambda: field(app, "clicks") == str(before + 1) and field(app, "state") == "idle", timeout=120,
             message="the kernel to report the click's move")
    return field(app, "message")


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
        app = output_of(page, "display(app.widget)")  # the notebook's last cell
        image = app.locator(".rcm-camera")
        image.wait_for(state="visible", timeout=60_000)
        wait_for(lambda: image.evaluate("e => e.complete && e.naturalWidth") == size[0], timeout=60,
                 message="the camera image")
        assert output_of(page, "app = rcm_edu.ClickApp(").locator(".rcm-camera").is_visible()  # section 1's view
        assert field(app, "message").startswith("home:") and field(app, "state") == "idle"
        assert page.get_by_text(NEWS).count() == 0
        before = layout(app)
        assert not before["overflows"] and not before["label_cut"], before
        clicks = int(field(app, "clicks"))
        css_px = click_pixel(page, app, centre_pixel(frame, red), size)
        message = wait_for_click(app, clicks)
        got, tip = numbers(field(app, "pixel")), numbers(field(app, "tip")) / 1e3
        assert layout(app) == before  # the status filled in and the image was clicked: nothing moved
        assert message.startswith("reached the red box"), message
        assert np.abs(got - centre_pixel(frame, red)).max() <= css_px
        exact, who = exact_points(frame, sim.scene, got[:1], got[1:])
        assert who[0] == 1 and np.linalg.norm(tip - exact[0]) < 1e-3
        app.get_by_role("button", name="look from home").click()
        wait_for(lambda: field(app, "image") == "from the home pose", timeout=60, message="the view from home")
        css_px = click_pixel(page, app, centre_pixel(frame, blue), size)  # the home frame sees the blue box again
        message = wait_for_click(app, clicks + 1)
        got, tip = numbers(field(app, "pixel")), numbers(field(app, "tip")) / 1e3
    assert message.startswith("reached the blue box"), message
    assert np.abs(got - centre_pixel(frame, blue)).max() <= css_px
    exact, who = exact_points(frame, sim.scene, got[:1], got[1:])
    assert who[0] == 3 and np.linalg.norm(tip - exact[0]) < 1e-3


def teleop_tip(panel) -> np.ndarray:
    """The tip a teleop panel shows (PyBullet's tip link, m)."""
    return np.array(panel.locator(".rcm-teleop-state").get_attribute("data-state").split(), dtype=float)[3:]


def test_run_all_in_04b_leaves_section_5s_panel_live_and_a_jog_button_moves_the_tip_to_the_image_right(lab):
    right = camera_pose(RCMParams().home)[:3, 0]  # the image's right at home, world frame
    with browser_page(viewport=VIEWPORT) as page:
        run_all_in_lab(page, lab, "04b_teleop.ipynb")
        panel = output_of(page, "live = rcm_edu.Teleop(")  # section 5, "Drive it yourself"
        state = panel.locator(".rcm-teleop-state")
        state.wait_for(timeout=60_000)
        state.scroll_into_view_if_needed()
        assert state.is_visible()
        assert output_of(page, "tp.attach(app)").locator(".rcm-camera").is_visible()  # the app, with its own robot
        tip0 = teleop_tip(panel)
        panel.get_by_role("button", name="\u2192").click()

        def moved_and_stopped():
            tip = teleop_tip(panel)
            return tip if state.get_attribute("data-moving") == "0" and np.linalg.norm(tip - tip0) > 1e-3 else None

        tip = wait_for(moved_and_stopped, timeout=60, message="the tip to move and stop")
    step = tip - tip0
    assert step @ right > 0.95 * np.linalg.norm(step), (step, right)  # toward the image's right
