"""The meshcat server of script mode under hostile requests, and a viewer whose server died.

Requests go to 127.0.0.1 only, a handful per test, each with a timeout.
"""

import logging
import math
import os
import signal
import socket
import urllib.parse

import psutil
import pytest

import rcm_edu
from rcm_edu import CameraSpec
from rcm_edu.app import ClickApp
from rcm_edu.viz import Viewer

Q1 = [0.3, -1.0, 0.25]
WEBSOCKET_KEY = "dGhlIHNhbXBsZSBub25jZQ=="


def status_line(url: str, headers: dict[str, str], websocket: bool = False) -> str:
    """The first line of the server's answer to one GET of ``url`` (127.0.0.1) with ``headers`` set as given."""
    parts = urllib.parse.urlsplit(url)
    assert parts.hostname == "127.0.0.1"
    lines = [f"GET {parts.path or '/'}{'?' + parts.query if parts.query else ''} HTTP/1.1"]
    fields = {"Host": parts.netloc, **headers}
    if websocket:
        fields.update({"Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Key": WEBSOCKET_KEY,
                       "Sec-WebSocket-Version": "13"})
    else:
        fields["Connection"] = "close"
    lines += [f"{k}: {v}" for k, v in fields.items()]
    with socket.create_connection(("127.0.0.1", parts.port), timeout=10) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        with s.makefile("rb") as answer:
            return answer.readline().decode().strip()


def status(url, headers=None, websocket=False) -> int:
    return int(status_line(url, headers or {}, websocket).split()[1])


@pytest.fixture
def viewer():
    with Viewer() as v:
        yield v


def test_the_meshcat_page_and_websocket_answer_local_requests(viewer):
    """The positive control of the refusals below: the same requests with this machine's names pass."""
    port = urllib.parse.urlsplit(viewer.url).port
    root = f"http://127.0.0.1:{port}/"
    assert status(viewer.url) == 200
    assert status(viewer.url, {"Host": f"localhost:{port}"}) == 200
    assert status(root, {"Origin": f"http://127.0.0.1:{port}"}, websocket=True) == 101
    assert status(root, {"Host": f"localhost:{port}", "Origin": f"http://localhost:{port}"}, websocket=True) == 101


@pytest.mark.parametrize("host", ["evil.example:{port}", "evil.example", "127.0.0.1.evil.example:{port}"])
def test_the_meshcat_server_refuses_a_foreign_host_on_its_page_and_websocket(viewer, host):
    port = urllib.parse.urlsplit(viewer.url).port
    host = host.format(port=port)
    assert status(viewer.url, {"Host": host}) == 403
    assert status(f"http://127.0.0.1:{port}/", {"Host": host, "Origin": f"http://{host}"}, websocket=True) == 403


@pytest.mark.parametrize("origin", ["http://evil.example", "http://evil.example:{port}", "null"])
def test_the_meshcat_server_refuses_a_foreign_origin_on_its_page_and_websocket(viewer, origin):
    port = urllib.parse.urlsplit(viewer.url).port
    origin = origin.format(port=port)
    assert status(viewer.url, {"Origin": origin}) == 403
    assert status(f"http://127.0.0.1:{port}/", {"Origin": origin}, websocket=True) == 403


def kill_server(viewer) -> None:
    process = psutil.Process(viewer.server_pid)
    os.kill(viewer.server_pid, signal.SIGKILL)
    process.wait(timeout=10)


@pytest.mark.timeout(120)
def test_a_dead_server_is_said_once_and_the_viewer_carries_on(caplog):
    viewer = Viewer()
    try:
        kill_server(viewer)
        with caplog.at_level(logging.WARNING, logger="rcm_edu.viewer_server"):
            viewer.show(Q1)
            viewer.mark_point([0.0, 0.0, 0.05])
            viewer.show([0.2, -0.9, 0.2])
            viewer.clear_trail()
        assert "exited" in viewer.offline and str(viewer.server_pid) in viewer.offline
        warnings = [r for r in caplog.records if r.name == "rcm_edu.viewer_server" and r.levelno == logging.WARNING]
        assert len(warnings) == 1 and viewer.offline in warnings[0].getMessage()
        assert viewer.q.tolist() == pytest.approx([0.2, -0.9, 0.2])  # the state still follows
        assert "3-D view is off" in viewer.cell().data
        with rcm_edu.Viewer() as fresh:  # a new viewer starts a new server
            assert fresh.server_pid != viewer.server_pid and not fresh.offline
            fresh.show(Q1)
            assert not fresh.offline
    finally:
        viewer.close()


@pytest.mark.timeout(120)
def test_a_click_still_moves_the_robot_when_the_3d_view_has_died(caplog):
    viewer = Viewer(camera=CameraSpec(640, 360))
    try:
        with ClickApp(viewer=viewer, camera=CameraSpec(640, 360), speed=math.inf, live=True) as app:
            from rcm_edu.pipeline import centre_pixel

            kill_server(viewer)
            body = app.sim.target_ids[0]
            q_before = app.sim.q
            with caplog.at_level(logging.WARNING, logger="rcm_edu.viewer_server"):
                result = app.click(*centre_pixel(app.frame, body))
                again = app.home()
            assert result.ok, result.message
            assert abs(result.q - q_before).max() > 1e-3  # the robot moved
            assert again.ok, again.message
            assert viewer.offline
            assert sum(r.name == "rcm_edu.viewer_server" and r.levelno == logging.WARNING for r in caplog.records) == 1
            assert 'data-field="view3d"' in app.status.value and "exited" in app.status.value
    finally:
        viewer.close()


@pytest.mark.timeout(120)
def test_a_server_that_stops_answering_costs_one_timeout_then_the_view_is_off(monkeypatch, caplog):
    monkeypatch.setattr(rcm_edu.viewer_server, "REPLY_TIMEOUT_MS", 1000)
    viewer = Viewer()
    os.kill(viewer.server_pid, signal.SIGSTOP)
    try:
        with caplog.at_level(logging.WARNING, logger="rcm_edu.viewer_server"):
            viewer.show(Q1)
            viewer.show([0.2, -0.9, 0.2])
        assert "did not answer within 1 s" in viewer.offline
        assert sum(r.name == "rcm_edu.viewer_server" for r in caplog.records) == 1
    finally:
        os.kill(viewer.server_pid, signal.SIGCONT)
        viewer.close()
