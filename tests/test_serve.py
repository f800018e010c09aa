"""``make app`` (``python -m rcm_edu app``, :mod:`rcm_edu.serve`) against a real server on 127.0.0.1.

Each server is started here with ``--port 0`` (the system picks a free port; the server prints its
URL with the token) and its own ``HOME``, and stopped with one SIGTERM. Requests go to 127.0.0.1
only, a bounded number, each with a timeout. Tests that start a server are marked ``slow``
(``make test`` leaves them out); the port checks are quick.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import selectors
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pytest
from browser import log_tail, wait_for
from test_app_query import BAD_QUERIES
from test_viz_server import status

from rcm_edu.serve import PortTakenError, check_port_free

START_TIMEOUT_S = 90
READY = "rcm_edu app: open "


@dataclass
class Server:
    base: str  # http://127.0.0.1:PORT
    token: str
    port: int
    log: Path

    def url(self, path: str, query: str = "", token: bool = True) -> str:
        fields = ([f"token={self.token}"] if token else []) + ([query] if query else [])
        return f"{self.base}{path}" + (f"?{'&'.join(fields)}" if fields else "")


def request(url: str, method: str = "GET", headers: dict | None = None, timeout: float = 120) -> tuple[int, str]:
    """One request to 127.0.0.1: (status, body)."""
    assert url.startswith("http://127.0.0.1:")
    req = urllib.request.Request(url, method=method, headers=headers or {}, data=b"{}" if method == "POST" else None)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as answer:
            return answer.status, answer.read().decode()
    except urllib.error.HTTPError as exc:
        with exc:
            return exc.code, exc.read().decode()


@contextlib.contextmanager
def app_server(workdir: Path, *options: str):
    """``python -m rcm_edu app --port 0 OPTIONS`` with ``HOME=workdir``; yields its :class:`Server`."""
    log = workdir / "server.log"
    env = {**os.environ, "HOME": str(workdir)}
    with open(log, "wb") as err:
        proc = subprocess.Popen([sys.executable, "-m", "rcm_edu", "app", "--port", "0", *options], cwd=workdir,
                                env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=err, text=True)
    try:
        line = ""
        deadline = time.monotonic() + START_TIMEOUT_S
        with selectors.DefaultSelector() as selector:
            selector.register(proc.stdout, selectors.EVENT_READ)
            while not line.startswith(READY) and time.monotonic() < deadline and proc.poll() is None:
                if selector.select(timeout=0.5):
                    line = proc.stdout.readline()
        assert line.startswith(READY), f"the server did not start; its log:\n{log_tail(log)}"
        url = line[len(READY):].strip()
        base, token = url.split("/app?token=")
        yield Server(base, token, int(base.rsplit(":", 1)[1]), log)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)  # one SIGTERM: the server shuts its kernels down
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        proc.stdout.close()
        print(f"--- tail of {log}:\n{log_tail(log)}")


def kernels(server: Server) -> list[dict]:
    code, body = request(server.url("/api/kernels"))
    assert code == 200, body
    return json.loads(body)


def start_kernel(server: Server) -> str:
    code, body = request(server.url("/api/kernels"), "POST")
    assert code == 201, body
    return json.loads(body)["id"]


def stop_kernels(server: Server) -> None:
    for kernel in kernels(server):
        code, _ = request(server.url(f"/api/kernels/{kernel['id']}"), "DELETE")
        assert code == 204
    assert kernels(server) == []


@contextlib.contextmanager
def full(server: Server, cap: int = 2):
    """The server with ``cap`` kernels running (its ``--max-kernels``), all stopped on exit."""
    try:
        for _ in range(cap):
            start_kernel(server)
        yield
    finally:
        stop_kernels(server)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """One server for the module: at most 2 kernels, no culling within the tests' time."""
    with app_server(tmp_path_factory.mktemp("app"), "--max-kernels", "2", "--idle-timeout", "3600") as s:
        yield s


# --- quick: the port ----------------------------------------------------------------------------


@pytest.fixture
def taken_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s.getsockname()[1]


def test_check_port_free_refuses_a_port_in_use(taken_port):
    with pytest.raises(PortTakenError, match=rf"port {taken_port} on 127\.0\.0\.1 is in use"):
        check_port_free(taken_port)


def test_a_taken_port_fails_loudly_before_anything_starts(taken_port, capsys):
    from rcm_edu.cli import main

    assert main(["app", "--port", str(taken_port)]) == 2  # returns: no server ran, on this port or another
    out = capsys.readouterr()
    assert f"port {taken_port} on 127.0.0.1 is in use" in out.err and "APP_PORT=" in out.err
    assert "rcm_edu app: open" not in out.out


@pytest.mark.parametrize("option", [("--port", "-1"), ("--port", "70000"), ("--port", "1"), ("--port", "80"),
                                    ("--port", "1023"), ("--max-kernels", "0"), ("--idle-timeout", "0")])
def test_bad_server_options_are_refused_before_anything_starts(option, capsys):
    from rcm_edu.cli import main

    assert main(["app", *option]) == 2
    out = capsys.readouterr()
    assert f"{option[0][2:].replace('-', '_')} must be an integer in" in out.err
    assert "rcm_edu app: open" not in out.out


# --- slow: a real server --------------------------------------------------------------------------


@pytest.mark.slow
def test_the_page_the_api_and_the_kernel_websocket_need_the_token(server):
    code, body = request(server.url("/app", "resolution=640x360", token=False))
    assert code == 403 and 'class="rcm-no-token"' in body
    code, body = request(f"{server.base}/app?token=wrong{server.token[:8]}&resolution=640x360")
    assert code == 403 and 'class="rcm-no-token"' in body
    assert request(server.url("/api/kernels", token=False))[0] == 403
    assert request(server.url("/api/kernels"))[0] == 200  # the control: with the token
    kernel = start_kernel(server)
    try:
        channels = f"/api/kernels/{kernel}/channels"
        assert status(server.url(channels, token=False), websocket=True) == 403
        assert status(f"{server.base}{channels}?token=nottheone", websocket=True) == 403
        assert status(server.url(channels), websocket=True) == 101  # the control
        # With the token but under a foreign name (DNS rebinding): refused too. (A foreign Origin that
        # carries the token is let in by jupyter_server: whoever holds the token may connect anyway.)
        assert status(server.url(channels), {"Host": f"evil.example:{server.port}"}, websocket=True) == 403
    finally:
        stop_kernels(server)


@pytest.mark.slow
@pytest.mark.parametrize("host", ["evil.example:8866", "evil.example:{port}", "localhost.evil.example:{port}"])
def test_a_foreign_host_is_refused(server, host):
    headers = {"Host": host.format(port=server.port)}
    assert request(server.url("/app", "resolution=640x360"), headers=headers)[0] == 403
    assert request(server.url("/api/kernels"), headers=headers)[0] == 403
    assert request(server.url("/api/kernels"), headers={"Host": f"localhost:{server.port}"})[0] == 200  # control
    assert kernels(server) == []


@pytest.mark.slow
def test_every_bad_resolution_query_gets_the_apps_message_and_starts_no_kernel(server):
    for query in BAD_QUERIES:
        code, body = request(server.url("/app", query))
        assert code == 400 and 'class="rcm-bad-query"' in body, (query, code, body[:300])
        assert "Traceback" not in body
    assert kernels(server) == []


@pytest.mark.slow
def test_a_good_query_gets_the_app_and_the_notebook_checks_the_query_itself(server):
    try:
        code, body = request(server.url("/app", "resolution=640x360&viewer=off"))
        assert code == 200 and "application/vnd.jupyter.widget-view+json" in body
        assert "rcm-bad-query" not in body and "Traceback" not in body
        # Voila's own route skips the server's check: the notebook refuses the query itself, before a camera exists.
        code, body = request(server.url("/voila/render/click_app.ipynb", "resolution=70000x10"))
        assert code == 200 and "rcm-bad-query" in body and "70000x10 is not a size the app offers" in body
    finally:
        stop_kernels(server)


@pytest.mark.slow
def test_the_kernel_past_the_cap_gets_a_clear_page(server):
    with full(server):
        code, body = request(server.url("/app", "resolution=640x360&viewer=off"))
        assert code == 503 and 'class="rcm-server-full"' in body and "2 pages of it are open" in body
        code, body = request(server.url("/api/kernels"), "POST")
        assert code == 503 and "2 kernels run already" in body
        assert len(kernels(server)) == 2
    assert start_kernel(server)  # room again
    stop_kernels(server)


@pytest.mark.slow
def test_voilas_own_render_route_past_the_cap_gets_the_same_clear_page(server):
    """``/voila/render/click_app.ipynb`` starts a kernel for the app as ``/app`` does: refused, it says why."""
    with full(server):
        code, body = request(server.url("/voila/render/click_app.ipynb", "resolution=640x360&viewer=off"))
        assert code == 503 and 'class="rcm-server-full"' in body and "2 pages of it are open" in body, (code, body)
        code, body = request(server.url("/voila/render/click_app.ipynb", token=False))
        assert code == 403 and 'class="rcm-no-token"' in body
        assert len(kernels(server)) == 2


@pytest.mark.slow
def test_of_three_pages_asked_at_once_the_cap_serves_two_and_refuses_one_clearly(server):
    from concurrent.futures import ThreadPoolExecutor

    try:
        with ThreadPoolExecutor(3) as pool:
            answers = list(pool.map(lambda _: request(server.url("/app", "resolution=640x360&viewer=off")), range(3)))
        codes = sorted(code for code, _ in answers)
        assert codes == [200, 200, 503], codes
        refused = next(body for code, body in answers if code == 503)
        assert 'class="rcm-server-full"' in refused
    finally:
        stop_kernels(server)


@pytest.mark.slow
def test_the_root_redirects_to_the_app(server):
    request_ = urllib.request.Request(server.url("/", token=False))
    opener = urllib.request.build_opener(NoRedirect)
    with pytest.raises(urllib.error.HTTPError) as caught:
        opener.open(request_, timeout=30)
    with caught.value as answer:
        assert answer.code in (301, 302)
        assert urllib.parse.urlsplit(answer.headers["Location"]).path == "/app"


class NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *args, **kwargs):
        return None


@pytest.mark.slow
def test_idle_kernels_are_culled_after_the_timeout(tmp_path):
    with app_server(tmp_path, "--idle-timeout", "3", "--cull-interval", "1") as server:
        kernel = start_kernel(server)
        assert [k["id"] for k in kernels(server)] == [kernel]
        wait_for(lambda: kernels(server) == [], timeout=60, interval=0.5, message="the idle kernel to be culled")
        assert re.search(rf"Culling '\w+' kernel .*\({kernel}\).* due to \d+ seconds of inactivity",
                         server.log.read_text())
