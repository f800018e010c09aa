"""Helpers for tests that drive a real browser: Debian's Chromium through Playwright's sync API.

Nothing is downloaded: Playwright launches ``/usr/bin/chromium`` (``executable_path``) with
the flags that work headless without a GPU (``../shared/design/BROWSER-TESTING.md``), and
with its own ``HOME`` in a temporary folder so it writes nothing into the real one.

Typical use::

    require_chromium()                      # skip (or fail under CI=true) without chromium
    with browser_page(viewport=(640, 480)) as page:
        page.goto(url)
        image = wait_for(lambda: shot if enough(shot := screenshot(page)) else None, timeout=30)

Servers a test starts bind 127.0.0.1 on :func:`free_port`. :func:`lab_server` starts JupyterLab
with a token and :func:`run_all_in_lab` opens a notebook in it and runs all its cells, as a
student's "Run All Cells" does (``scripts/widget_pictures.py`` uses both too).
"""

from __future__ import annotations

import contextlib
import io
import os
import secrets
import shutil
import socket
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest

CHROMIUM = "/usr/bin/chromium"
#: Launch flags that work for headless Chromium on a machine with no GPU and no display
#: (WebGL runs on SwiftShader with these).
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
)

T = TypeVar("T")


def in_ci() -> bool:
    """Whether the tests run under CI (``CI=true``), where browser tests must run."""
    return os.environ.get("CI", "").lower() == "true"


def chromium_available() -> bool:
    return os.access(CHROMIUM, os.X_OK)


def require_chromium() -> None:
    """Skip the calling test without Chromium, except under CI, where that is a failure."""
    if chromium_available():
        return
    if in_ci():
        pytest.fail(f"{CHROMIUM} is missing; under CI the browser tests must run (apt-get install chromium)")
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)")


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago (bind to port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def wait_for(predicate: Callable[[], T], timeout: float = 30.0, interval: float = 0.1,
             message: str = "condition") -> T:
    """Call ``predicate`` until it returns neither None nor False; return that, or fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value is not None and value is not False:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:.0f} s waiting for {message}")
        time.sleep(interval)


def wait_for_http(url: str, timeout: float = 30.0) -> None:
    """Wait until ``url`` answers HTTP at all (any status counts: the server is up)."""

    wait_for(lambda: _answers(url), timeout, interval=0.2, message=f"{url} to answer")


@contextlib.contextmanager
def browser_page(viewport: tuple[int, int] = (800, 600), device_scale_factor: float = 1.0,
                 init_script: str | None = None) -> Iterator:
    """A Playwright ``Page`` in headless Chromium, closed (browser and all) on exit.

    ``init_script`` (JavaScript) runs in every page before its own scripts, e.g. to fake
    ``navigator.getGamepads``.
    """
    from playwright.sync_api import sync_playwright

    home = tempfile.mkdtemp(prefix="rcm_edu-browser-home-")
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=list(CHROMIUM_ARGS), headless=True,
                                         env={**os.environ, "HOME": home})
            try:
                context = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]},
                                              device_scale_factor=device_scale_factor)
                if init_script:
                    context.add_init_script(init_script)
                yield context.new_page()
            finally:
                browser.close()
    finally:
        shutil.rmtree(home, ignore_errors=True)


def screenshot(target, **kwargs) -> np.ndarray:
    """A screenshot of a Playwright page or locator as an RGB array (H, W, 3) of uint8."""
    from PIL import Image

    png = target.screenshot(**kwargs)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def count_near(image: np.ndarray, rgb, tol: float = 30.0) -> int:
    """How many pixels of ``image`` (H, W, 3) lie within ``tol`` (Euclidean, 0..255) of ``rgb``."""
    diff = image.astype(float) - np.asarray(rgb, dtype=float)
    return int((np.linalg.norm(diff, axis=-1) <= tol).sum())


def log_tail(path, lines: int = 40) -> str:
    """The last ``lines`` lines of a log file ("" when it is missing)."""
    try:
        text = Path(path).read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.splitlines()[-lines:])


@contextlib.contextmanager
def _server(name: str, command: Callable[[int], list[str]], log_path: Path, env: dict, cwd, timeout: float,
            stop_timeout: float) -> Iterator[str]:
    """Start ``command(port)`` on a free port, yield ``http://127.0.0.1:PORT`` once it answers, stop it on exit.

    Output goes to ``log_path``. When the server exits before answering (the :func:`free_port` race:
    another process took the port), it is started once more on a new port. On exit it gets one SIGTERM
    (Jupyter servers then shut their kernels down, and so their meshcat servers), a kill after
    ``stop_timeout`` s; the log's tail is printed, which pytest shows when the test fails. Readiness is
    any HTTP answer from ``/api/kernelspecs``: polling ``/`` would start a kernel.
    """
    import signal
    import subprocess

    proc = None
    try:
        for attempt in (1, 2):
            port = free_port()
            with open(log_path, "ab") as log:
                log.write(f"--- rcm_edu tests: {name} attempt {attempt} on port {port}\n".encode())
                log.flush()
                proc = subprocess.Popen(command(port), cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT)
            url = f"http://127.0.0.1:{port}"
            wait_for(lambda p=proc, u=url: p.poll() is not None or _answers(f"{u}/api/kernelspecs"), timeout,
                     interval=0.2, message=f"{url} to answer")
            if proc.poll() is None:
                break
            if attempt == 2:
                pytest.fail(f"{name} exited with code {proc.returncode} twice; its log:\n{log_tail(log_path)}")
        yield url
    finally:
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=stop_timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        print(f"--- tail of {log_path}:\n{log_tail(log_path)}")


@contextlib.contextmanager
def voila_server(notebook, workdir, query: str = "", cwd=None, timeout: float = 60.0) -> Iterator[str]:
    """Serve ``notebook`` with Voilà on 127.0.0.1 and yield its URL (plus ``query``); stop it on exit.

    Voilà writes to ``workdir/voila.log`` and runs with ``HOME=workdir`` in ``cwd`` (default: this
    process's); see :func:`_server` for the start and the stop.
    """
    import sys

    workdir = Path(workdir)
    voila = Path(sys.executable).with_name("voila")

    def command(port):
        return [str(voila), "--no-browser", "--Voila.ip=127.0.0.1", f"--Voila.port={port}", "--Voila.port_retries=0",
                str(notebook)]

    env = {**os.environ, "HOME": str(workdir)}
    with _server("voila", command, workdir / "voila.log", env, cwd, timeout, stop_timeout=30) as url:
        yield f"{url}/{query}"


@contextlib.contextmanager
def lab_server(root_dir, workdir, timeout: float = 120.0, base_url: str = "/") -> Iterator[str]:
    """Start JupyterLab on 127.0.0.1 serving ``root_dir`` with a token; yield its URL with ``?token=``.

    Lab runs from this environment (so it reads the course's settings, e.g. no news pop-up) with
    ``HOME=workdir`` (its user settings and runtime files go there) and writes ``workdir/lab.log``.
    ``base_url`` serves it under a URL prefix (``--ServerApp.base_url``), as JupyterHub does.
    Its kernels are not in test mode (:func:`rcm_edu.course.in_test_mode`): they run as a student's.
    See :func:`_server` for the start and the stop (one SIGTERM: two SIGINTs would leave its kernels'
    meshcat servers orphaned).
    """
    import sys

    from rcm_edu.course import TEST_MODE_VARIABLE

    workdir = Path(workdir)
    lab = Path(sys.executable).with_name("jupyter-lab")
    token = secrets.token_hex(16)
    root = ["--allow-root"] if os.geteuid() == 0 else []

    def command(port):
        return [str(lab), "--no-browser", "--ip=127.0.0.1", f"--port={port}", "--port-retries=0",
                f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={root_dir}",
                f"--ServerApp.base_url={base_url}", "--LabApp.expose_app_in_browser=True", *root]

    env = {**os.environ, "HOME": str(workdir)}
    env.pop("JUPYTER_CONFIG_DIR", None)
    env.pop(TEST_MODE_VARIABLE, None)  # the kernels run as a student's do, not as under nbval
    with _server("jupyter-lab", command, workdir / "lab.log", env, root_dir, timeout, stop_timeout=60) as url:
        yield f"{url}{base_url.rstrip('/')}/lab?token={token}"


#: JavaScript: whether the current notebook's kernel exists and is idle.
_KERNEL_IDLE = """() => {
  const panel = window.jupyterapp && window.jupyterapp.shell.currentWidget;
  const kernel = panel && panel.sessionContext && panel.sessionContext.session && panel.sessionContext.session.kernel;
  return !!kernel && kernel.connectionStatus === "connected" && panel.sessionContext.kernelDisplayStatus === "idle";
}"""
#: JavaScript: whether every code cell of the current notebook has run (an execution count, none pending).
_ALL_RUN = """() => {
  const panel = window.jupyterapp.shell.currentWidget;
  return panel.content.widgets.every(c => c.model.type !== "code" || (c.model.executionCount !== null
         && !c.node.querySelector(".jp-InputPrompt").textContent.includes("*")));
}"""

#: JavaScript: the first error output of the current notebook ("ename: evalue"), or "".
_FIRST_ERROR = """() => {
  const cells = window.jupyterapp.shell.currentWidget.content.widgets;
  for (const cell of cells) {
    if (cell.model.type !== "code") continue;
    for (const out of cell.model.outputs.toJSON()) {
      if (out.output_type === "error") return `${out.ename}: ${out.evalue}`;
    }
  }
  return "";
}"""


def open_in_lab(page, lab_url: str, notebook: str) -> None:
    """Open ``notebook`` (a path under Lab's root) in ``page`` and wait until its kernel exists and is idle
    (the toolbar can say idle before the kernel exists)."""
    base, query = lab_url.split("/lab?")
    page.goto(f"{base}/lab/tree/{notebook}?{query}&reset", timeout=120_000)
    page.wait_for_function("() => window.jupyterapp && window.jupyterapp.shell.currentWidget", timeout=120_000)
    wait_for(lambda: page.evaluate(_KERNEL_IDLE), timeout=120, interval=0.5, message="the notebook's kernel")


def run_all_in_lab(page, lab_url: str, notebook: str, timeout: float = 600.0) -> None:
    """Open ``notebook`` in ``page``, run all its cells as "Run All Cells" does, and wait until they have run.

    Returns once every code cell has an execution count and the kernel is idle again; fails the
    test on a cell error.
    """
    open_in_lab(page, lab_url, notebook)
    page.evaluate("() => window.jupyterapp.commands.execute('notebook:run-all-cells')")
    wait_for(lambda: page.evaluate(_ALL_RUN) and page.evaluate(_KERNEL_IDLE), timeout=timeout, interval=1.0,
             message=f"every cell of {notebook} to run")
    error = page.evaluate(_FIRST_ERROR)
    if error:
        pytest.fail(f"{notebook}: a cell raised: {error}")


def run_cell_in_lab(page, index: int, timeout: float = 600.0) -> None:
    """Run cell ``index`` of the notebook open in ``page`` (as Shift+Enter without moving on) and wait for it."""
    page.evaluate("""(i) => { const panel = window.jupyterapp.shell.currentWidget;
                             panel.content.activeCellIndex = i;
                             window.jupyterapp.commands.execute('notebook:run-cell'); }""", index)
    done = """(i) => { const cell = window.jupyterapp.shell.currentWidget.content.widgets[i];
                      return cell.model.type !== "code" || (cell.model.executionCount !== null
                             && !cell.node.querySelector(".jp-InputPrompt").textContent.includes("*")); }"""
    wait_for(lambda: page.evaluate(done, index) and page.evaluate(_KERNEL_IDLE), timeout=timeout, interval=0.3,
             message=f"cell {index} to run")
    error = page.evaluate(_FIRST_ERROR)
    if error:
        pytest.fail(f"cell {index} raised: {error}")


def _answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=2):
            return True
    except urllib.error.HTTPError:
        return True
    except OSError:
        return False


@contextlib.contextmanager
def lab_server_under_prefix(root_dir, workdir, base_url: str = "/user/student/",
                            timeout: float = 120.0) -> Iterator[str]:
    """:func:`lab_server` under a hub-like URL prefix: yields ``...PREFIX/lab?token=``.

    JupyterHub serves each user's Lab under such a prefix; a page that assumes the server's root breaks there.
    """
    with lab_server(root_dir, workdir, timeout, base_url=base_url) as url:
        yield url
