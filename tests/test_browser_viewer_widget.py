"""The widget transport in a real browser: JupyterLab under a hub-like prefix, meshcat's viewer in a widget.

The kernel's viewer (``rcm_edu.Viewer()``, "auto") is a widget: its canvas draws the scene with WebGL,
follows ``show(q)``, the kernel opens no port beyond its connection file's and starts no meshcat server,
and a page reload shows the same scene (the kernel replays it). In Voilà, a notebook's view shows what was drawn before
the page loaded, and the click app's view (``apps/click_app.ipynb`` as it is) draws, follows a click, and its kernel
opens no port and starts no server. Under CI these tests must run.
"""

import json
from pathlib import Path

import nbformat
import numpy as np
import psutil
import pytest
from browser import (
    browser_page,
    count_near,
    lab_server_under_prefix,
    open_in_lab,
    require_chromium,
    run_cell_in_lab,
    screenshot,
    voila_server,
    wait_for,
)
from test_browser_viz import drawn, rgb255

import rcm_edu
from rcm_edu import viewer_drawing

pytestmark = pytest.mark.slow  # a real browser and JupyterLab: `make test-slow`

VIEWPORT = (1200, 900)
PREFIX = "/user/student/"
POSE = [2.0, -0.4, 0.40]
MARK = [0.0, 0.0, 0.03]
POSE_2 = [-1.0, -1.2, 0.30]
CELLS = [
    "import json, os, ipykernel\n"
    "print(json.dumps({'pid': os.getpid(), 'connection_file': ipykernel.get_connection_file()}))",
    "import rcm_edu\nviewer = rcm_edu.Viewer()\nprint(json.dumps({'transport': viewer.transport, 'url': viewer.url}))",
    "viewer.widget",
    f"viewer.show({POSE})",
    f"viewer.mark_point({MARK})",
    # More commands than a page keeps in its log before it asks for the scene again, then a second view.
    "import numpy as np\nfor t in np.linspace(0, 1, 600):\n"
    f"    viewer.show(np.array({POSE}) + t * (np.array({POSE_2}) - np.array({POSE})))",
    "viewer.widget",
]
CANVAS = ".rcm-edu-view3d canvas"

#: JavaScript: the text a cell printed (its stream outputs).
CELL_TEXT = """(i) => window.jupyterapp.shell.currentWidget.content.widgets[i].model.outputs.toJSON()
    .filter(o => o.output_type === "stream").map(o => o.text).join("")"""
#: JavaScript: whether the current notebook has unsaved changes.
DIRTY = "() => window.jupyterapp.shell.currentWidget.context.model.dirty"


def changed_share(a: np.ndarray, b: np.ndarray) -> float:
    """The share of pixels whose colour differs by more than 40 (of 255) in some channel."""
    return float((np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > 40).mean())


def marker_pixels(image: np.ndarray) -> int:
    return count_near(image, rgb255(viewer_drawing.MARKER_RGBA), tol=30)


def kernel_listening_ports(pid: int) -> set[int]:
    """The TCP/UDP ports the kernel process or any of its descendants listens on (or has bound, for UDP)."""
    ports = set()
    for proc in [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]:
        for c in proc.net_connections(kind="inet"):
            if c.status == psutil.CONN_LISTEN or (c.status == psutil.CONN_NONE and not c.raddr):
                ports.add(c.laddr.port)
    return ports


@pytest.fixture
def lab(tmp_path):
    require_chromium()
    root = tmp_path / "root"
    root.mkdir()
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in CELLS])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, root / "view.ipynb")
    with lab_server_under_prefix(root, tmp_path, base_url=PREFIX) as url:
        yield url


@pytest.mark.timeout(600)
def test_the_widget_view_draws_follows_show_opens_no_port_and_survives_a_reload(lab):
    assert f"127.0.0.1:{lab.split(':')[2].split('/')[0]}{PREFIX}lab?" in lab
    with browser_page(VIEWPORT) as page:
        open_in_lab(page, lab, "view.ipynb")
        run_cell_in_lab(page, 0)
        kernel = json.loads(page.evaluate(CELL_TEXT, 0))
        # Before rcm_edu: the kernel's own ports (its connection file's, and ipykernel's IOPub pipe on loopback).
        before_rcm_edu = kernel_listening_ports(kernel["pid"])
        run_cell_in_lab(page, 1)
        viewer = json.loads(page.evaluate(CELL_TEXT, 1))
        assert viewer == {"transport": "widget", "url": None}
        run_cell_in_lab(page, 2)
        canvas = page.locator(CANVAS).first
        canvas.wait_for(state="visible", timeout=120_000)
        canvas.scroll_into_view_if_needed()
        home = wait_for(lambda: shot if drawn(shot := screenshot(canvas)) else None,
                        timeout=120, interval=0.5, message="the scene's colours on the widget's canvas")

        # (c) No server: the kernel starts no process, and listens on no port it did not before rcm_edu came.
        assert [p.cmdline() for p in psutil.Process(kernel["pid"]).children(recursive=True)] == []
        assert not [p.pid for p in psutil.process_iter(["cmdline"]) if "meshcat" in " ".join(p.info["cmdline"] or ())]
        with open(kernel["connection_file"]) as f:
            connection = json.load(f)
        ports = {connection[k] for k in ("shell_port", "iopub_port", "stdin_port", "control_port", "hb_port")}
        assert ports <= before_rcm_edu and len(before_rcm_edu - ports) <= 1  # the IOPub pipe
        assert kernel_listening_ports(kernel["pid"]) <= before_rcm_edu

        # (b) The view follows show(q) from the kernel: the robot moves.
        run_cell_in_lab(page, 3)
        moved = wait_for(lambda: shot if changed_share(shot := screenshot(canvas), home) > 0.002 and drawn(shot)
                         else None, timeout=60, interval=0.3, message="the canvas to show the new pose")
        assert marker_pixels(moved) < 3  # the marker is hidden until mark_point
        run_cell_in_lab(page, 4)
        before = wait_for(lambda: shot if marker_pixels(shot := screenshot(canvas)) >= 3 else None,
                          timeout=60, interval=0.3, message="the orange marker")

        # (d) A reload (the notebook saved, so the output holding the widget comes back) shows the same scene.
        page.evaluate("() => window.jupyterapp.commands.execute('docmanager:save')")
        wait_for(lambda: not page.evaluate(DIRTY), timeout=60, interval=0.3, message="the notebook to be saved")
        page.reload()
        page.wait_for_function("() => window.jupyterapp && window.jupyterapp.shell.currentWidget", timeout=120_000)
        canvas = page.locator(CANVAS).first
        canvas.wait_for(state="visible", timeout=120_000)
        canvas.scroll_into_view_if_needed()
        after = wait_for(lambda: shot if (drawn(shot := screenshot(canvas)) and marker_pixels(shot) >= 3
                                          and shot.shape == before.shape and changed_share(shot, before) < 0.002)
                         else None, timeout=120, interval=0.5, message="the reloaded page to show the same scene")
        # The comparison can fail: the home pose differs from the scene shown before the reload.
        assert changed_share(after, home) > 0.002

        # A second view of the same widget, after the page has compacted its log, shows what the first shows.
        run_cell_in_lab(page, 5)
        first = wait_for(lambda: shot if changed_share(shot := screenshot(canvas), after) > 0.002 else None,
                         timeout=60, interval=0.3, message="the first view to show the last pose")
        run_cell_in_lab(page, 6)
        second = page.locator(CANVAS).nth(1)
        second.wait_for(state="visible", timeout=60_000)
        second.scroll_into_view_if_needed()
        wait_for(lambda: (shot := screenshot(second)).shape == first.shape and changed_share(shot, first) < 0.002,
                 timeout=60, interval=0.3, message="the second view to show the same scene as the first")


def test_save_html_of_a_widget_viewer_draws_the_scene_in_a_browser(tmp_path):
    require_chromium()
    with rcm_edu.Viewer(transport="widget") as viewer:
        viewer.mark_point(MARK)
        home = viewer.save_html(tmp_path / "home.html")
        viewer.show(POSE)
        moved = viewer.save_html(tmp_path / "moved.html")
    with browser_page((800, 600)) as page:
        shots = []
        for path in (home, moved):
            page.goto(path.as_uri())
            canvas = page.locator("canvas").first
            canvas.wait_for(state="visible", timeout=60_000)
            shots.append(wait_for(lambda c=canvas: shot if drawn(shot := screenshot(c)) and marker_pixels(shot) >= 3
                                  else None, timeout=60, interval=0.3, message=f"{path.name} to draw the scene"))
    assert changed_share(*shots) > 0.002  # each page shows its own pose


@pytest.mark.timeout(300)
def test_in_voila_the_widget_view_shows_what_was_drawn_before_the_page_loaded(tmp_path):
    """Voilà runs every cell before it sends the page: the marker and pose come from the kernel's replay."""
    require_chromium()
    notebook = tmp_path / "view.ipynb"
    cells = ["import rcm_edu\nviewer = rcm_edu.Viewer()\nassert viewer.transport == 'widget'\n"
             f"viewer.show({POSE})\nviewer.mark_point({MARK})\nviewer.widget"]
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, notebook)
    with voila_server(notebook, tmp_path) as url, browser_page(VIEWPORT) as page:
        page.goto(url, timeout=120_000)
        canvas = page.locator(CANVAS).first
        canvas.wait_for(state="visible", timeout=120_000)
        wait_for(lambda: drawn(shot := screenshot(canvas)) and marker_pixels(shot) >= 3, timeout=120, interval=0.5,
                 message="the scene and the marker in Voilà")


#: The click app's page at this camera size (small: the page renders faster on a loaded machine).
APP_SIZE = (640, 360)
#: JavaScript: the last command batch the app's 3-D view painted (-1 before its first paint).
PAINTED_SEQ = "() => Number((document.querySelector('.rcm-edu-view3d') || {dataset: {}}).dataset.paintedSeq ?? -1)"
#: JavaScript: record (page time in ms, painted seq) at every animation frame, into window.__rcm_samples.
RECORD_PAINTS = """() => { window.__rcm_samples = [];
  const tick = () => { const pane = document.querySelector('.rcm-edu-view3d');
                       window.__rcm_samples.push([performance.now(), Number(pane.dataset.paintedSeq ?? -1)]);
                       window.__rcm_tick = requestAnimationFrame(tick); };
  tick(); }"""
#: The first cell of the app notebook the test serves: the kernel's own ports before rcm_edu comes, to a file.
RECORD_KERNEL = """import json, os, ipykernel, psutil
_me = psutil.Process()
_ports = sorted({c.laddr.port for c in _me.net_connections(kind="inet")
                 if c.status == psutil.CONN_LISTEN or (c.status == psutil.CONN_NONE and not c.raddr)})
with open("kernel.json", "w") as _f:
    json.dump({"pid": os.getpid(), "connection_file": ipykernel.get_connection_file(), "before": _ports}, _f)"""


def app_field(page, name: str) -> str:
    return page.locator(f'[data-field="{name}"]').inner_text()


@pytest.mark.timeout(600)
def test_the_click_app_in_voila_draws_its_3d_view_over_the_widget_channel_and_it_follows_a_click(tmp_path):
    """apps/click_app.ipynb under Voilà (its cells as they are, after one that notes the kernel's ports): the 3-D
    view is WebGL on the page's own connection, it paints every physics chunk's show() and ends at the click's
    pose, and the kernel listens on nothing new and starts no meshcat or ZMQ server."""
    require_chromium()
    from rcm_edu import CameraSpec, RCMSim
    from rcm_edu.pipeline import centre_pixel

    app_nb = nbformat.read(Path(__file__).parent.parent / "apps" / "click_app.ipynb", as_version=4)
    app_nb.cells.insert(0, nbformat.v4.new_code_cell(RECORD_KERNEL))
    nbformat.write(app_nb, tmp_path / "click_app.ipynb")
    with RCMSim(camera=CameraSpec(*APP_SIZE), seed=0) as sim:  # the page's world, as the kernel builds it
        aim = centre_pixel(sim.render(), sim.target_ids[0])
    query = f"?resolution={APP_SIZE[0]}x{APP_SIZE[1]}"
    with voila_server(tmp_path / "click_app.ipynb", tmp_path, query=query, cwd=tmp_path) as url, \
            browser_page(VIEWPORT) as page:
        page.goto(url, timeout=120_000)
        canvas = page.locator(CANVAS).first
        canvas.wait_for(state="visible", timeout=120_000)
        canvas.scroll_into_view_if_needed()
        home = wait_for(lambda: shot if drawn(shot := screenshot(canvas)) else None, timeout=120, interval=0.5,
                        message="the app's 3-D view to draw the scene with WebGL")
        assert page.evaluate("() => !!document.querySelector('.rcm-edu-view3d canvas').getContext('webgl2')"
                             " || !!document.querySelector('.rcm-edu-view3d canvas').getContext('webgl')")
        assert not page.locator(".rcm-edu-view3d iframe, iframe").count()  # no meshcat page: the widget

        # (c) The kernel: no child process, no meshcat/ZMQ server anywhere, no port it did not have before rcm_edu.
        kernel = json.loads((tmp_path / "kernel.json").read_text())
        assert [p.cmdline() for p in psutil.Process(kernel["pid"]).children(recursive=True)] == []
        assert not [p.pid for p in psutil.process_iter(["cmdline"])
                    if "meshcat" in " ".join(p.info["cmdline"] or ())]
        with open(kernel["connection_file"]) as f:
            connection = json.load(f)
        own = {connection[k] for k in ("shell_port", "iopub_port", "stdin_port", "control_port", "hb_port")}
        before = set(kernel["before"])
        assert own <= before and len(before - own) <= 1  # the IOPub pipe (ipykernel 7.4)

        # (b) A click: the view paints the motion's show() calls and ends at the pose reached, marker shown.
        image = page.locator(".rcm-camera")
        wait_for(lambda: image.evaluate("e => e.complete && e.naturalWidth") == APP_SIZE[0], timeout=60,
                 message="the camera image in the page")
        image.scroll_into_view_if_needed()
        box = image.bounding_box()
        seq_before = page.evaluate(PAINTED_SEQ)
        page.evaluate(RECORD_PAINTS)
        page.mouse.click(box["x"] + (aim[0] + 0.5) * box["width"] / APP_SIZE[0],
                         box["y"] + (aim[1] + 0.5) * box["height"] / APP_SIZE[1])
        wait_for(lambda: app_field(page, "clicks") == "1" and app_field(page, "state") == "idle", timeout=120,
                 interval=0.2, message="the kernel to report the click's move")
        assert app_field(page, "message").startswith("reached"), app_field(page, "message")
        canvas.scroll_into_view_if_needed()
        moved = wait_for(lambda: shot if changed_share(shot := screenshot(canvas), home) > 0.002
                         and marker_pixels(shot) >= 3 else None, timeout=60, interval=0.3,
                         message="the 3-D view to show the needle moved and the clicked point")
        assert drawn(moved)
        samples = page.evaluate("() => { cancelAnimationFrame(window.__rcm_tick); return window.__rcm_samples; }")
        assert kernel_listening_ports(kernel["pid"]) <= before  # after the click as well
    seqs = [s for _, s in samples]
    changes = [(t, s) for (t, s), (_, prev) in zip(samples[1:], samples[:-1], strict=True) if s != prev]
    assert seqs[-1] > seq_before + 1  # the mark and at least one show() during the motion were painted
    # What was measured (printed; speed is for benchmarks/): how many batches were sent during the motion and how
    # many distinct ones the page painted, over how long.
    if len(changes) >= 2:
        span = (changes[-1][0] - changes[0][0]) / 1000
        print(f"3-D view during the click: batches {seq_before} -> {seqs[-1]} ({seqs[-1] - seq_before} sent), "
              f"{len(changes)} paints seen over {span:.2f} s ({len(changes) / max(span, 1e-3):.1f} paints/s), "
              f"{len(samples)} animation frames")
