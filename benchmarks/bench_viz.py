"""Viewer benchmarks: sustained ``viewer.show(q)`` updates per second against one bare transform.

Timed without a browser and, when Debian's Chromium is installed, with a headless page connected; then the
rate at which the page itself takes ``show()`` calls in and paints the last one, in server mode (meshcat's
page) and in widget mode (the widget in JupyterLab, the kernel sending), measured the same way in the same run.
"""

import json
import tempfile
import time
from pathlib import Path

import nbformat
import numpy as np

from rcm_edu import RCMParams
from rcm_edu.viz import ROOT, Viewer
from tests.browser import (  # Chromium and JupyterLab as the tests launch them
    browser_page,
    chromium_available,
    lab_server,
    open_in_lab,
    run_cell_in_lab,
    wait_for,
)

from .harness import Row

P = RCMParams()
#: Each rate is measured over this many seconds, three times; the median is reported.
SECONDS = 2.0


def sustained_rate(step, seconds: float = SECONDS, runs: int = 3) -> float:
    """Median over ``runs`` of the number of ``step(i)`` calls per second over ``seconds``."""
    step(0)  # warm up
    rates = []
    for _ in range(runs):
        n, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds:
            step(n)
            n += 1
        rates.append(n / elapsed)
    return float(np.median(rates))


def rates(viewer, poses) -> tuple[float, float]:
    """Sustained show(q) rate and the bare one-transform rate, timed one after the other."""
    vis = viewer._vis[f"{ROOT}/bench"]
    transforms = np.tile(np.eye(4), (len(poses), 1, 1))
    transforms[:, :3, 3] = poses
    show_rate = sustained_rate(lambda i: viewer.show(poses[i % len(poses)]))
    bare_rate = sustained_rate(lambda i: vis.set_transform(transforms[i % len(poses)]))
    return show_rate, bare_rate


#: How many show() calls the page-side rates take in (fewer than the widget's page log holds before it compacts).
PAINTED_SHOWS = 400
#: JavaScript: record (time, value of ``getter``) at every animation frame, into window.__rcm_samples.
RECORD = """(getter) => { const get = new Function("return " + getter); window.__rcm_samples = [];
  const tick = () => { window.__rcm_samples.push([performance.now(), get()]);
                       window.__rcm_tick = requestAnimationFrame(tick); };
  tick(); }"""


def painted_rate(page, getter: str, start, shows: int, per_show: float) -> float:
    """show() calls per second the page took in, painted: ``start()`` sends ``shows`` of them; ``getter`` (JavaScript)
    counts what the page has handled, ``per_show`` per call. Page clock, from the first change to the last."""
    base = page.evaluate(f"() => {getter}")
    page.evaluate(RECORD, getter)
    start()
    target = base + shows * per_show
    wait_for(lambda: page.evaluate(f"() => {getter}") >= target, timeout=300, interval=0.2,
             message="the page to take every show() in")
    samples = page.evaluate("() => { cancelAnimationFrame(window.__rcm_tick); return window.__rcm_samples; }")
    first = next(t for t, v in samples if v > base)
    last = next(t for t, v in samples if v >= target)
    return shows / max((last - first) / 1000, 1e-3)


def widget_painted_rate(poses) -> float:
    """The widget in JupyterLab: a cell sends PAINTED_SHOWS show() calls; the page paints command batches."""
    with tempfile.TemporaryDirectory(prefix="rcm_edu-bench-") as tmp:
        root = Path(tmp) / "root"
        root.mkdir()
        cells = ["import numpy as np\nimport rcm_edu\nviewer = rcm_edu.Viewer(trail_length=500)\n"
                 f"poses = np.array({json.dumps(poses[:PAINTED_SHOWS].tolist())})\nviewer.widget",
                 "for q in poses:\n    viewer.show(q)"]
        nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nbformat.write(nb, root / "bench.ipynb")
        with lab_server(root, tmp) as url, browser_page((1200, 900)) as page:
            open_in_lab(page, url, "bench.ipynb")
            run_cell_in_lab(page, 0)
            getter = "Number(document.querySelector('.rcm-edu-view3d').dataset.paintedSeq || -1)"
            wait_for(lambda: page.evaluate(f"() => {getter}") >= 0, timeout=120, interval=0.3,
                     message="the widget's first paint")
            return painted_rate(page, getter, lambda: run_cell_in_lab(page, 1), PAINTED_SHOWS, 1)


def server_painted_rate(viewer, poses) -> float:
    """meshcat's own page from the server: this process sends; the page counts messages, 10 per show()."""
    with browser_page((800, 600)) as page:
        page.goto(viewer.url)
        page.locator("canvas").first.wait_for(state="visible", timeout=60_000)
        viewer.show(poses[-1])
        per_show = 10  # 9 moving transforms and the trail
        return painted_rate(page, "viewer.num_messages_received",
                            lambda: [viewer.show(q) for q in poses[:PAINTED_SHOWS]], PAINTED_SHOWS, per_show)


def rows():
    rng = np.random.default_rng(0)
    poses = rng.uniform(P.limits[:, 0], P.limits[:, 1], size=(4096, 3))
    out = []
    with Viewer(P, trail_length=500) as viewer:
        show_rate, bare_rate = rates(viewer, poses)
        out.append(Row("viz", "viewer.show(q), sustained, no browser (trail of 500 points)", "rate", show_rate,
                       "updates/s", "one bare vis[path].set_transform", show_rate / bare_rate,
                       note="target >= 60/s; a show sends 10 transforms and the trail"))
        if chromium_available():
            with browser_page((800, 600)) as page:
                page.goto(viewer.url)
                page.locator("canvas").first.wait_for(state="visible", timeout=60_000)
                show_rate, bare_rate = rates(viewer, poses)
            out.append(Row("viz", "viewer.show(q), sustained, headless Chromium connected", "rate", show_rate,
                           "updates/s", "one bare vis[path].set_transform", show_rate / bare_rate,
                           note="the server forwards every command to the page's websocket"))
            server_rate = server_painted_rate(viewer, poses)
    with Viewer(P, transport="widget", trail_length=500) as viewer:
        widget_rate = sustained_rate(lambda i: viewer.show(poses[i % len(poses)]))
    out.append(Row("viz", "viewer.show(q), sustained, widget mode, no page (the kernel's cost: tree and message)",
                   "rate", widget_rate, "updates/s", note="one message of 10 commands per call"))
    if chromium_available():
        widget_rate = widget_painted_rate(poses)
        note = f"{PAINTED_SHOWS} calls; page clock, first change to the last call painted"
        out.append(Row("viz", "viewer.show(q) taken in and painted by the page, server mode (meshcat's page)", "rate",
                       server_rate, "updates/s", note=note))
        out.append(Row("viz", "viewer.show(q) taken in and painted by the page, widget mode (JupyterLab)", "rate",
                       widget_rate, "updates/s", "server mode, painted, same run", widget_rate / server_rate,
                       note=f"target >= 60/s; one message per call; {note}"))
    return out
