"""The server transport of :class:`rcm_edu.viz.Viewer`: meshcat's page on 127.0.0.1, for scripts.

:class:`ServerTransport` is what a viewer in server mode talks through: the process's meshcat server (its
port, its page's URL, why it moved off the port asked for) and the window meshcat-python sends its commands
to. The server: one per Python process (kernel), shared by its viewers and stopped when the last one closes,
at interpreter exit, or when the process dies (the server checks that its parent is alive). It is our own
small module, :mod:`rcm_edu._meshcat_server`, which runs meshcat's bridge with both its web and ZMQ sockets on
127.0.0.1 (meshcat 0.3.2's own server listens on every interface) and refuses a request whose Host or Origin
is not local. All viewers of a process share that server and so one scene: a new viewer clears and redraws it.

A dead server (exited, or not answering within :data:`REPLY_TIMEOUT_MS`) is noticed at the next drawing call
without waiting when its process has exited (the wait for a reply checks the process every :data:`POLL_MS`):
the transport logs one warning, :attr:`ServerTransport.offline` says why, and from then on its commands are
dropped, so a script or the click app carries on without the 3-D view. A new viewer starts a new server.
"""

from __future__ import annotations

import atexit
import contextlib
import html
import logging
import os
import selectors
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import zmq

with warnings.catch_warnings():
    # meshcat 0.3.2 imports zmq.eventloop.ioloop, which pyzmq >= 17 deprecates (harmless).
    warnings.filterwarnings("ignore", "zmq.eventloop.ioloop is deprecated", DeprecationWarning)
    import umsgpack
    from meshcat.visualizer import ViewerWindow

log = logging.getLogger(__name__)

#: The first web port tried (meshcat's usual one); the server moves up from it when it is taken.
DEFAULT_PORT = 7000
#: How long (s) to wait for the server to report that it listens (generous: a loaded machine).
START_TIMEOUT_S = 60.0
#: How long (ms) to wait for the server to answer one command.
REPLY_TIMEOUT_MS = 20_000
#: How often (ms) a wait for a reply checks that the server process still runs.
POLL_MS = 100


def behind_a_hub() -> bool:
    """True in a JupyterHub or Binder session, where the browser is not on the kernel's machine."""
    return bool(os.environ.get("JUPYTERHUB_SERVICE_PREFIX") or os.environ.get("BINDER_SERVICE_HOST"))


class ServerTransport:
    """A viewer's connection to the process's meshcat server (started if none runs, on ``port`` or above).

    Its :attr:`window` takes meshcat-python's commands; :attr:`url` is the page that shows them. Close it
    with :meth:`close`: the server stops with the process's last open transport.
    """

    widget = None  # what a notebook displays: none here, the page is at url

    def __init__(self, port: int):
        self.server = _acquire_server(port)
        try:
            self.window = _Window(self.server)
        except BaseException:
            _release_server(self.server)
            raise

    @property
    def port(self) -> int:
        """The server's web port (127.0.0.1)."""
        return self.server.port

    @property
    def port_note(self) -> str:
        """Why the server is not on the port asked for ("" when it is)."""
        return self.server.note

    @property
    def url(self) -> str:
        """The viewer's page, ``http://127.0.0.1:PORT/static/``."""
        return self.server.web_url

    @property
    def pid(self) -> int:
        """The server's process id."""
        return self.server.pid

    @property
    def offline(self) -> str:
        """Why the view is off ("" while the server answers): the server exited or stopped answering."""
        return self.window.gone

    def batch(self):
        """Commands go one by one (each awaits the server's reply): no batching."""
        return contextlib.nullcontext()

    def static_by_default(self) -> bool:
        """Whether a cell shows a snapshot rather than the live page: behind a hub the page is out of reach."""
        return behind_a_hub()

    def live_cell(self, height: int):
        """An iframe of the live page, ``height`` px high (with :attr:`port_note` above it), or why it is off."""
        from IPython.display import HTML, IFrame

        if self.offline:
            return HTML(f"<p>The 3-D view is off: {html.escape(self.offline)}.</p>")
        if self.port_note:
            frame = f'<iframe src="{self.url}" style="width: 100%; height: {int(height)}px; border: 0"></iframe>'
            return HTML(f"<div><p>{html.escape(self.port_note)}</p>{frame}</div>")
        return IFrame(self.url, width="100%", height=int(height))

    def close(self) -> None:
        """Disconnect; the server stops with its last transport."""
        self.window.close()
        _release_server(self.server)


# --------------------------------------------------------------------------------------------
# The server: one per process, reference-counted.


class _ServerProcess:
    """A running :mod:`rcm_edu._meshcat_server` child: its URLs, its log, how to stop it."""

    def __init__(self, port: int):
        self.owner_pid = os.getpid()
        self.log = tempfile.TemporaryFile(prefix="rcm_edu-meshcat-")
        package_parent = str(Path(__file__).resolve().parent.parent)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (package_parent, env.get("PYTHONPATH")) if p)
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-m", "rcm_edu._meshcat_server", "--port", str(port),
             "--parent-pid", str(self.owner_pid)],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self.log, env=env,
            # Its own session: interrupting a notebook cell (SIGINT to the kernel's process
            # group) must not kill the server; it stops with its last viewer or its parent.
            start_new_session=True,
        )
        try:
            fields = self._read_ready_line()
        except BaseException:
            self.stop()
            raise
        self.web_url = fields["web_url"]
        self.zmq_url = fields["zmq_url"]
        self.skipped = [int(p) for p in fields["skipped"].split(",") if p]
        self.port = int(self.web_url.rsplit(":", 1)[1].split("/", 1)[0])
        self.note = ""
        if self.skipped:
            taken = ", ".join(map(str, self.skipped))
            plural = len(self.skipped) > 1
            self.note = (f"meshcat: port{'s' if plural else ''} {taken} on 127.0.0.1 {'are' if plural else 'is'} "
                         f"in use; the viewer serves on port {self.port} instead")
            # INFO, not WARNING: a warning would land on stderr in whichever notebook cell made the
            # viewer, and change that cell's stored output; the note is shown by Viewer.cell().
            log.info(self.note)

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process.poll() is None

    def _read_ready_line(self) -> dict[str, str]:
        deadline = time.monotonic() + START_TIMEOUT_S
        with selectors.DefaultSelector() as selector:
            selector.register(self.process.stdout, selectors.EVENT_READ)
            while time.monotonic() < deadline:
                if selector.select(timeout=0.2):
                    line = self.process.stdout.readline().decode()
                    if line.startswith("ready "):
                        return dict(item.split("=", 1) for item in line.split()[1:])
                    if not line and self.process.poll() is not None:
                        break
                elif self.process.poll() is not None:
                    break
        self.log.seek(0)
        detail = self.log.read().decode(errors="replace").strip()[-2000:]
        status = self.process.poll()
        what = f"exited with code {status}" if status is not None else f"did not start in {START_TIMEOUT_S:.0f} s"
        raise RuntimeError(f"the meshcat server {what}" + (f":\n{detail}" if detail else ""))

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.process.stdout.close()
        self.log.close()


_lock = threading.Lock()
_server: _ServerProcess | None = None
_users = 0
_atexit_registered = False


def _acquire_server(port: int) -> _ServerProcess:
    """The process's server (started on ``port`` or above if none runs), with one more user."""
    global _server, _users, _atexit_registered
    with _lock:
        if _server is not None and (_server.owner_pid != os.getpid() or not _server.alive()):
            # Inherited through fork (the parent owns it) or dead: forget it, start our own.
            if _server.owner_pid == os.getpid():
                _server.stop()
            _server, _users = None, 0
        if _server is None:
            _server = _ServerProcess(port)
            if not _atexit_registered:
                atexit.register(_stop_server)
                _atexit_registered = True
        _users += 1
        return _server


def _release_server(server: _ServerProcess) -> None:
    """One user fewer; stop the server when none is left."""
    global _server, _users
    with _lock:
        if server is not _server:
            return  # already stopped and replaced
        _users -= 1
        if _users <= 0:
            _stop_server_locked()


def _stop_server_locked() -> None:
    global _server, _users
    if _server is not None and _server.owner_pid == os.getpid():
        _server.stop()
    _server, _users = None, 0


def _stop_server() -> None:
    """Stop the server whatever its users (at interpreter exit)."""
    with _lock:
        _stop_server_locked()


class _Window(ViewerWindow):
    """meshcat's connection to a server we started: no print, a dead server noticed, close().

    Once the server is found dead (:attr:`gone` says why, logged once), commands are dropped.
    """

    def __init__(self, server: _ServerProcess):
        # ViewerWindow.__init__ would start a server or print the URL; we do neither.
        self.server_proc = None
        self.server = server
        self.zmq_url = server.zmq_url
        self.web_url = server.web_url
        self.gone = ""
        self._send_lock = threading.Lock()
        self.connect_zmq()

    def connect_zmq(self):
        super().connect_zmq()
        self.zmq_socket.setsockopt(zmq.SNDTIMEO, REPLY_TIMEOUT_MS)
        self.zmq_socket.setsockopt(zmq.LINGER, 0)

    def send(self, command):
        # The frames of meshcat's ViewerWindow.send; the reply is awaited by _request.
        data = command.lower()
        self._request([data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)])

    def get_scene(self):
        reply = self._request([b"get_scene"])
        if reply is None:
            raise RuntimeError(f"no scene to read: {self.gone}")
        return reply.decode("utf-8")

    def _request(self, frames: list[bytes]) -> bytes | None:
        """Send one request and return the server's reply; None (nothing sent) once the server is gone."""
        with self._send_lock:
            if self.gone:
                return None
            try:
                self._check_running()
                self.zmq_socket.send_multipart(frames)
                deadline = time.monotonic() + REPLY_TIMEOUT_MS / 1000
                while not self.zmq_socket.poll(POLL_MS):
                    self._check_running()
                    if time.monotonic() > deadline:
                        raise _ServerGone(f"the meshcat server at {self.web_url} did not answer within "
                                          f"{REPLY_TIMEOUT_MS / 1000:.0f} s")
                return self.zmq_socket.recv()
            except _ServerGone as exc:
                self._give_up(str(exc))
            except zmq.Again:
                self._give_up(f"the meshcat server at {self.web_url} did not take a command within "
                              f"{REPLY_TIMEOUT_MS / 1000:.0f} s")
            return None

    def _give_up(self, why: str) -> None:
        self.gone = why
        self.zmq_socket.close(linger=0)  # a REQ socket that missed its reply is stuck: never used again
        log.warning("%s: the 3-D view is off from now on (a new Viewer starts a new server)", why)

    def _check_running(self) -> None:
        if self.server.owner_pid != os.getpid():
            return  # inherited through fork: the parent's child, not ours to poll
        code = self.server.process.poll()
        if code is not None:
            raise _ServerGone(f"the meshcat server at {self.web_url} (pid {self.server.pid}) exited with code {code}")

    def close(self):
        self.zmq_socket.close(linger=0)


class _ServerGone(Exception):
    """The meshcat server has exited or stopped answering."""
