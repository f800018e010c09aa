"""The live camera during a click, seen in a real browser (headless Debian Chromium) on the page ``make app`` serves.

While the needle moves, the app sends a 320-px-wide live preview after each physics chunk (at most every
``LIVE_PERIOD`` s); at rest it sends the full 1280x720 frame clicks are read from. The page counts every image it
loads, with its width: previews are exactly the frames shown during the motion, so their count is the number of
live frames that reached the page between the first and the last physics chunk (a count, not a rate: the
machine is shared). The full frame is rendered off the kernel's event loop, by the kernel's render worker (a
process below the kernel), which exits with the kernel. Under CI (CI=true) the test must run: a missing Chromium
fails it instead of skipping.
"""

import time

import psutil
import pytest
from browser import browser_page, require_chromium, wait_for
from test_serve import app_server

from rcm_edu import CameraSpec, RCMSim
from rcm_edu.app import LIVE_WIDTH
from rcm_edu.pipeline import centre_pixel

pytestmark = pytest.mark.slow  # a real browser and server: `make test-slow`

SIZE = (1280, 720)
#: Records (time, naturalWidth) of every image the camera element loads, from the moment it is installed.
COUNT_LOADS = """e => { window.rcmLoads = []; e.addEventListener('load', () =>
    window.rcmLoads.push([performance.now(), e.naturalWidth])); }"""


def field(page, name: str) -> str:
    return page.locator(f'[data-field="{name}"]').inner_text()


def exited(proc: psutil.Process) -> bool:
    """Whether ``proc`` has exited (a zombie not reaped yet counts)."""
    try:
        return proc.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def render_workers() -> list[psutil.Process]:
    """The rcm_edu render workers below this test process (the server's kernels' workers)."""
    found = []
    for proc in psutil.Process().children(recursive=True):
        try:
            if "rcm_edu.render_worker" in " ".join(proc.cmdline()) and proc.status() != psutil.STATUS_ZOMBIE:
                found.append(proc)
        except (psutil.NoSuchProcess, psutil.ZombieProcess):
            continue
    return found


def test_live_frames_reach_the_page_while_the_needle_moves_and_the_full_frame_at_rest(tmp_path):
    require_chromium()
    with RCMSim(camera=CameraSpec(*SIZE), seed=0) as sim:  # the page's world, as the kernel builds it
        frame = sim.render()
    aim = centre_pixel(frame, sim.target_ids[0])
    with app_server(tmp_path) as server, browser_page(viewport=(1280, 1000)) as page:
        page.goto(server.url("/app", f"resolution={SIZE[0]}x{SIZE[1]}"), timeout=90_000)
        image = page.locator(".rcm-camera")
        image.wait_for(state="visible", timeout=60_000)
        wait_for(lambda: image.evaluate("e => e.complete && e.naturalWidth") == SIZE[0], timeout=60,
                 message="the camera image in the page")
        image.scroll_into_view_if_needed()
        image.evaluate(COUNT_LOADS)
        box = image.bounding_box()
        page.mouse.click(box["x"] + (aim[0] + 0.5) * box["width"] / SIZE[0],
                         box["y"] + (aim[1] + 0.5) * box["height"] / SIZE[1])
        wait_for(lambda: field(page, "clicks") == "1" and field(page, "state") == "idle", timeout=90,
                 message="the kernel to report the click's move")
        wait_for(lambda: image.evaluate("e => e.naturalWidth") == SIZE[0], timeout=30,
                 message="the full-resolution frame at rest")
        loads = page.evaluate("window.rcmLoads")
        message = field(page, "message")
        workers = render_workers()
        assert workers, "the kernel renders its full frames in a render worker process"
        assert 'data-field="renderer"' not in page.locator(".rcm-status").inner_html()  # no note: the worker serves
    deadline = time.monotonic() + 60
    while not all(map(exited, workers)):
        assert time.monotonic() < deadline, "render workers outlived their kernel"
        time.sleep(0.1)
    assert message.startswith("reached the red box"), message
    widths = [width for _, width in loads]
    previews = [t for t, width in loads if width == LIVE_WIDTH]
    assert set(widths) <= {LIVE_WIDTH, SIZE[0]}, widths
    assert widths[-1] == SIZE[0], "the last image is the full frame the next click is read from"
    # At 1x this click moves for about 1.5 s (retract, re-aim, insert: over 1 s in tests/test_app.py), one preview
    # per 25 ms chunk at most: a loaded 2-core machine still shows several a second, spread over the motion.
    assert len(previews) >= 6, widths
    assert previews[-1] - previews[0] >= 500, previews  # ms of the page's clock: not bunched at one end
