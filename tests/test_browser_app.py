"""The click app served by Voilà, clicked in a real browser (headless Debian Chromium).

The page is ``apps/click_app.ipynb`` served as ``make app`` serves it (``python -m rcm_edu app``: a
Jupyter server with a token, the page at ``/app``) at 640x360 with its meshcat view.
The test aims at a box target's centre pixel from the image element's bounding box, clicks it
with the mouse, and reads what the kernel did from the status panel in the page: the pixel it
received, and the tip read from PyBullet after the move. Its oracle runs here, not in the
kernel: the same deterministic world (seed 0, home pose) and the exact ray-box intersection.
Under CI (CI=true) the test must run: a missing Chromium fails it instead of skipping.
"""


import numpy as np
import pytest
from browser import browser_page, require_chromium, wait_for
from oracles import exact_points
from test_serve import app_server

from rcm_edu import CameraSpec, RCMSim
from rcm_edu.pipeline import centre_pixel

pytestmark = pytest.mark.slow  # a real browser and server: `make test-slow`

SIZE = (640, 360)


@pytest.fixture
def voila_url(tmp_path):
    require_chromium()
    with app_server(tmp_path) as server:
        yield server.url("/app", f"resolution={SIZE[0]}x{SIZE[1]}")


def field(page, name: str) -> str:
    return page.locator(f'[data-field="{name}"]').inner_text()


def numbers(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.replace("°", "").replace("mm", "").split(",")])


def test_a_mouse_click_on_a_box_in_the_page_puts_the_tip_on_the_exact_surface_under_it(voila_url):
    with RCMSim(camera=CameraSpec(*SIZE), seed=0) as sim:  # the page's world, as the kernel builds it
        frame = sim.render()
    body = sim.target_ids[0]
    aim = centre_pixel(frame, body) + [0.25, -0.25]
    with browser_page(viewport=(1280, 1000)) as page:
        page.goto(voila_url, timeout=90_000)
        image = page.locator(".rcm-camera")
        image.wait_for(state="visible", timeout=60_000)
        wait_for(lambda: image.evaluate("e => e.complete && e.naturalWidth") == SIZE[0], timeout=60,
                 message="the camera image in the page")
        image.scroll_into_view_if_needed()
        box = image.bounding_box()
        css_px = SIZE[0] / box["width"]  # one CSS pixel, in image pixels
        x = box["x"] + (aim[0] + 0.5) * box["width"] / SIZE[0]
        y = box["y"] + (aim[1] + 0.5) * box["height"] / SIZE[1]
        page.mouse.click(x, y)
        wait_for(lambda: field(page, "clicks") == "1" and field(page, "state") == "idle", timeout=60,
                 message="the kernel to report the click's move")
        message = field(page, "message")
        got = numbers(field(page, "pixel"))
        tip = numbers(field(page, "tip")) / 1e3
        body_seen = field(page, "body")
    assert message.startswith("reached the red box"), message
    assert body_seen == "red box"
    assert np.abs(got - aim).max() <= css_px, (got, aim, css_px)
    exact, who = exact_points(frame, sim.scene, got[:1], got[1:])
    assert who[0] == 1
    assert np.linalg.norm(tip - exact[0]) < 1e-3
