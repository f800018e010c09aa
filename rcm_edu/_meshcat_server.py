"""The meshcat server process of :mod:`rcm_edu.viewer_server`, listening on 127.0.0.1 only.

Run as ``python -m rcm_edu._meshcat_server --port P --parent-pid PID``; :mod:`rcm_edu.viewer_server`
starts it, one per kernel. meshcat-python 0.3.2's ``ZMQWebSocketBridge`` binds its ZMQ socket
on the host it is given, but its web server calls tornado's ``Application.listen(port)``
without an address, which listens on every interface. :class:`LoopbackBridge` builds the same
tornado application (same handlers) from :class:`LoopbackApplication`, whose ``listen`` binds
127.0.0.1, so both sockets are loopback-only.

Loopback is not enough against a web page: a page from a foreign site can make the browser reach
127.0.0.1 under a name of its own (DNS rebinding). The page and the websocket therefore refuse a
request whose ``Host`` is not ``127.0.0.1`` or ``localhost``, or whose ``Origin`` (sent by browsers)
names another host (:func:`local_request`), with 403. The ZMQ socket takes no such check: any
process of this machine may connect to it (see the README's section on the 3-D view).

Protocol: once both sockets listen, the process prints one line on stdout,
``ready web_url=... zmq_url=... skipped=7000,7001`` (the ports it found in use), then writes
nothing more there. It exits when its parent process is gone (checked twice a second), or on
SIGTERM.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
import urllib.parse
import warnings

import tornado.ioloop
import tornado.web
import zmq

with warnings.catch_warnings():
    # meshcat 0.3.2 imports zmq.eventloop.ioloop, which pyzmq >= 17 deprecates (harmless).
    warnings.filterwarnings("ignore", "zmq.eventloop.ioloop is deprecated", DeprecationWarning)
    from meshcat.servers.zmqserver import (
        VIEWER_HTML,
        VIEWER_ROOT,
        StaticFileHandlerNoCache,
        WebSocketHandler,
        ZMQWebSocketBridge,
    )

HOST = "127.0.0.1"
#: The host names a request may carry in its Host and Origin headers.
LOCAL_NAMES = ("127.0.0.1", "localhost")
#: How many ports upward from the requested one are tried before giving up.
PORT_ATTEMPTS = 100
#: How often (s) the server checks that its parent is alive.
PARENT_POLL_S = 0.5


def local_request(host: str, origin: str | None) -> bool:
    """Whether a request with ``Host: host`` and ``Origin: origin`` (None: absent) comes from a local page.

    >>> local_request("127.0.0.1:7000", "http://127.0.0.1:7000"), local_request("evil.example:7000", None)
    (True, False)
    """
    name = urllib.parse.urlsplit(f"//{host}").hostname
    if name not in LOCAL_NAMES:
        return False
    return origin is None or urllib.parse.urlsplit(origin).hostname in LOCAL_NAMES


class LocalStaticFileHandler(StaticFileHandlerNoCache):
    """meshcat's page and its scripts, for local requests only (403 otherwise)."""

    def prepare(self):
        if not local_request(self.request.host, self.request.headers.get("Origin")):
            raise tornado.web.HTTPError(403, "foreign Host or Origin")
        return super().prepare()


class LocalWebSocketHandler(WebSocketHandler):
    """meshcat's scene websocket, for local pages only: a foreign Host or Origin gets 403 before the upgrade."""

    def prepare(self):
        if not local_request(self.request.host, self.request.headers.get("Origin")):
            raise tornado.web.HTTPError(403, "foreign Host or Origin")
        return super().prepare()

    def check_origin(self, origin: str) -> bool:
        return local_request(self.request.host, origin) and super().check_origin(origin)


class LoopbackApplication(tornado.web.Application):
    """A tornado application whose ``listen`` binds 127.0.0.1, whatever address it is given."""

    def listen(self, port, address=None, **kwargs):
        return super().listen(port, address=HOST, **kwargs)


class LoopbackBridge(ZMQWebSocketBridge):
    """meshcat's ZMQ-to-websocket bridge with its web server on 127.0.0.1 (ZMQ too: ``host``)."""

    def __init__(self, port: int):
        try:
            super().__init__(zmq_url=f"tcp://{HOST}:*", host=HOST, port=port)
        except OSError:
            # The web port is taken; the ZMQ socket was bound first: release it.
            if hasattr(self, "zmq_stream"):
                self.zmq_stream.close(linger=0)
            raise
        # The ZMQ port is the one the system chose for "*".
        self.zmq_url = self.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)

    def make_app(self):
        # The handlers of ZMQWebSocketBridge.make_app (meshcat 0.3.2), checked for local requests; a test
        # checks they match.
        return LoopbackApplication([
            (r"/static/(.*)", LocalStaticFileHandler, {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}),
            (r"/", LocalWebSocketHandler, {"bridge": self}),
        ])


def serve(first_port: int, parent_pid: int) -> None:
    """Start the bridge on the first free port from ``first_port`` up, report it, serve until orphaned."""
    skipped = []
    for port in range(first_port, first_port + PORT_ATTEMPTS):
        try:
            bridge = LoopbackBridge(port)
            break
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE:
                raise
            skipped.append(port)
    else:
        raise SystemExit(f"no free port on {HOST} in [{first_port}, {first_port + PORT_ATTEMPTS})")
    print(f"ready web_url={bridge.web_url} zmq_url={bridge.zmq_url} skipped={','.join(map(str, skipped))}",
          flush=True)
    # meshcat prints on stdout later (errors); send that to stderr, which the parent logs to a file.
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())

    def stop_if_orphaned():
        if os.getppid() != parent_pid:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(stop_if_orphaned, PARENT_POLL_S * 1000).start()
    bridge.run()


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, required=True, help="first web port to try (127.0.0.1)")
    parser.add_argument("--parent-pid", type=int, required=True, help="exit when this process is gone")
    args = parser.parse_args(argv)
    serve(args.port, args.parent_pid)


if __name__ == "__main__":
    main()
