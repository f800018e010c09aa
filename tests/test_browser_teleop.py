"""A fake gamepad, the arrow keys and the buttons in a real page (Voilà, headless Debian Chromium) move the tip.

The page runs a small notebook with a :class:`rcm_edu.Teleop`; an init script replaces
``navigator.getGamepads`` with a pad whose values the test sets (its ``timestamp`` changes only
when a value does, as a real pad's). The state the page shows (``data-state``: q and the tip,
from PyBullet) is read from the DOM; the expected direction comes from ``rcm_edu.camera_pose``
in this process. Under CI (CI=true) these tests must run: a missing Chromium fails them.
"""

import math
import time

import nbformat
import numpy as np
import pytest
from browser import browser_page, require_chromium, voila_server, wait_for
from oracles import arc_about_the_z_axis

import rcm_edu
from rcm_edu import control
from rcm_edu import teleop as tp

pytestmark = pytest.mark.slow  # a real browser and server: `make test-slow`

NOTEBOOK = """\
import rcm_edu
from rcm_edu.params import CameraSpec

sim = rcm_edu.RCMSim(camera=CameraSpec(160, 90))
teleop = rcm_edu.Teleop(sim, preview=CameraSpec(160, 90))
teleop.widget
"""

FAKE_PAD = """
(() => {
  const pad = {id: "Fake Xbox pad (STANDARD GAMEPAD)", index: 0, connected: true, mapping: "standard",
               timestamp: 1, axes: [0, 0, 0, 0],
               buttons: Array.from({length: 17}, () => ({pressed: false, touched: false, value: 0}))};
  let present = true;
  window.__setAxis = (i, v) => { pad.axes = pad.axes.slice(); pad.axes[i] = v; pad.timestamp += 1; };
  window.__unplug = () => { present = false; };
  navigator.getGamepads = () => [present ? pad : null, null, null, null];
})();
"""


#: The teleop panel inside the click app, as notebook 04b shows it: a 1280x720 camera, the 3-D view.
IN_THE_APP = """\
import rcm_edu
from rcm_edu import teleop as tp

app = rcm_edu.ClickApp()
app_teleop = tp.attach(app)
app.widget
"""


def served(source, tmp_path):
    """Voilà serving a one-cell notebook of ``source``: its URL."""
    require_chromium()
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source)])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    path = tmp_path / "teleop_page.ipynb"
    nbformat.write(nb, path)
    return voila_server(path, tmp_path, cwd=tmp_path)


@pytest.fixture
def voila_url(tmp_path):
    with served(NOTEBOOK, tmp_path) as url:
        yield url


@pytest.fixture
def app_url(tmp_path):
    with served(IN_THE_APP, tmp_path) as url:
        yield url


def read_state(page):
    text = page.locator(".rcm-teleop-state").first.get_attribute("data-state")
    values = np.array(text.split(), dtype=float)
    return values[:3], values[3:]


def moving(page) -> bool:
    return page.locator(".rcm-teleop-state").first.get_attribute("data-moving") == "1"


def settled(page, wait=0.6):
    """The state once the page says the loop has stopped the robot and it has not changed for ``wait`` s."""
    def still():
        if moving(page):
            return None
        before = read_state(page)[1]
        time.sleep(wait)
        after = read_state(page)
        return after if np.array_equal(after[1], before) and not moving(page) else None

    return wait_for(still, timeout=30, interval=0.1, message="the tip to come to rest")


def test_a_fake_gamepad_moves_the_tip_in_the_page_unplugging_stops_it_and_the_arrow_keys_work(voila_url):
    with browser_page(viewport=(900, 900), init_script=FAKE_PAD) as page:
        page.goto(voila_url, timeout=90_000)
        page.locator(".rcm-teleop-state").first.wait_for(timeout=90_000)
        q0, tip0 = read_state(page)
        # The page shows PyBullet's tip link (an independent oracle for fk), not tip_position(q) itself.
        np.testing.assert_allclose(tip0, rcm_edu.tip_position(q0), atol=1e-6)
        x_cam = rcm_edu.camera_pose(q0)[:3, 0]  # the image's right, as the camera saw it at the start

        page.evaluate("window.__setAxis(0, 1.0)")  # left stick right, held: one message
        wait_for(lambda: bool(np.linalg.norm(read_state(page)[1] - tip0) > 0.004), timeout=20,
                 message="the tip to move 4 mm")
        page.evaluate("window.__setAxis(0, 0.0)")
        q1, tip1 = settled(page)
        moved = tip1 - tip0
        angle = math.degrees(math.acos(np.dot(moved, x_cam) / np.linalg.norm(moved)))
        assert angle < 5.0
        rcm = page.locator(".rcm-teleop-state").first.get_attribute("data-rcm")
        assert float(rcm) < 1e-6  # PyBullet's needle axis, measured in the kernel, through the remote centre

        page.evaluate("window.__setAxis(1, -1.0)")  # left stick up, then the pad is unplugged mid-motion
        wait_for(lambda: bool(np.linalg.norm(read_state(page)[1] - tip1) > 0.002), timeout=20,
                 message="the tip to move up in the image")
        page.evaluate("window.__unplug()")
        _, tip2 = settled(page)
        y_cam = rcm_edu.camera_pose(q1)[:3, 1]
        assert np.dot(tip2 - tip1, -y_cam) > 0.9 * np.linalg.norm(tip2 - tip1)  # toward the image's top
        time.sleep(1.5)
        np.testing.assert_array_equal(read_state(page)[1], tip2)  # stopped, and stays stopped
        assert not moving(page)

        # The keyboard fallback: hover the key pad (ipyevents listens while the pointer is over it).
        q2 = read_state(page)[0]
        page.get_by_text("keyboard: hover here").hover()
        page.keyboard.down("ArrowRight")
        wait_for(lambda: bool(np.linalg.norm(read_state(page)[1] - tip2) > 0.003), timeout=20,
                 message="the arrow key to move the tip")
        page.keyboard.up("ArrowRight")
        _, tip3 = settled(page)
        moved = tip3 - tip2
        assert math.degrees(math.acos(np.dot(moved, rcm_edu.camera_pose(q2)[:3, 0]) / np.linalg.norm(moved))) < 5.0


def test_four_clicks_on_the_right_button_inside_the_app_jog_the_tip_20_mm(app_url):
    """Notebook 04b: each click jogs NUDGE_TIME = 0.25 s of simulated time at 20 mm/s, so four quick clicks move
    the tip 20 mm, however slowly the kernel (rendering the app's 1280x720 camera on 2 cores) runs the loop.
    At home image right is -theta1, so the tip runs along a horizontal circle about the z axis."""
    tol = control.SPEC.tolerance
    expected = 4 * tp.NUDGE_TIME * tp.DEFAULT_SPEED
    with browser_page(viewport=(1400, 1400)) as page:
        page.goto(app_url, timeout=90_000)
        page.locator(".rcm-teleop-state").first.wait_for(timeout=90_000)
        _, tip0 = read_state(page)
        right = page.get_by_role("button", name="\u2192", exact=True)
        for _ in range(4):
            right.click()
        wait_for(lambda: arc_about_the_z_axis(tip0, read_state(page)[1])[0] > expected - tol, timeout=60,
                 message="the tip to jog four clicks' worth")
        _, tip = settled(page)
    arc, off_radius, off_height = arc_about_the_z_axis(tip0, tip)
    assert arc == pytest.approx(expected, abs=tol)
    assert max(abs(off_radius), abs(off_height)) < tol and tip[1] > tip0[1]  # right: toward +y at home
