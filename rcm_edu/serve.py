"""``make app``: the click app (``apps/click_app.ipynb``) served by Voilà inside a Jupyter server on 127.0.0.1.

``python -m rcm_edu app [--port 8866] [--max-kernels 6] [--idle-timeout 600]`` runs :func:`serve_app`.
Standalone Voilà 0.5 has no token and hard-codes ``allow_remote_access=True``; here Voilà is a
jupyter_server extension (:class:`AppServer`), so the server's own protections apply:

- **a token**: the page, the REST API and the kernel websockets need it; the server prints the
  URL with it (``http://127.0.0.1:8866/app?token=...``), as ``make lab`` does;
- **foreign Host refused** (``allow_remote_access=False``): a request whose ``Host`` header is
  not a loopback address or ``localhost`` gets 403, the shape of a DNS-rebinding attack;
- **idle kernels culled**: a kernel that no page is connected to is shut down after
  :data:`IDLE_TIMEOUT_S` of inactivity (a curl GET, a page closed without Voilà's unload call);
- **at most** :data:`MAX_KERNELS` **kernels** (:class:`CappedKernelManager`): each page holds a kernel
  of about 200 MB at 1280x720 (its sim, renderer buffers and meshcat server: 196 MB PSS measured by
  ``make bench``), so 6 are about 1.1 GB, what a course laptop spares next to its browser, and more
  than one student's tabs need; the next page gets a clear 503 page;
- **the query checked first** (:class:`AppPageHandler`): a bad ``?resolution=`` gets the app's
  message (400) before any kernel starts; Voilà's own route ``/voila/render/click_app.ipynb``
  (:class:`CappedVoilaHandler`) checks the token and the cap too, and leaves the query to the notebook;
- **the port**: 1024 to 65535 (or 0: any free one); taken, the server fails with a message; it never
  moves to another one;
- only the extensions named here are loaded (no terminals, no JupyterLab).

The page is ``/app``; ``/`` redirects to it.
"""

from __future__ import annotations

import errno
import html
import os
import socket
import sys
from pathlib import Path

import tornado.web
from jupyter_server.serverapp import ServerApp
from jupyter_server.services.kernels.kernelmanager import AsyncMappingKernelManager
from jupyter_server.utils import url_path_join
from traitlets import Integer
from voila import server_extension as voila_extension
from voila.configuration import VoilaConfiguration
from voila.paths import collect_template_paths
from voila.tornado.handler import TornadoVoilaHandler

from .errors import InputError
from .query import bad_query_html, parse_query

HOST = "127.0.0.1"
DEFAULT_PORT = 8866
#: The ports the app may be given (besides 0, any free one): unprivileged, as for :class:`rcm_edu.viz.Viewer`.
PORT_RANGE = (1024, 65535)
#: How many kernels (open pages) may run at once: about 200 MB each at 1280x720.
MAX_KERNELS = 6
#: A kernel no page is connected to is shut down after this long idle, s; checked every CULL_INTERVAL_S.
IDLE_TIMEOUT_S = 600
CULL_INTERVAL_S = 60
#: The folder served and the app's notebook in it.
APPS_DIR = Path(__file__).resolve().parent.parent / "apps"
APP_NOTEBOOK = "click_app.ipynb"
#: The app's page.
APP_PATH = "/app"


class KernelLimitError(tornado.web.HTTPError):
    """A new kernel is refused: :attr:`CappedKernelManager.max_kernels` already run (HTTP 503)."""

    def __init__(self, limit: int, idle_timeout: int):
        super().__init__(503, f"{limit} kernels run already, the limit of this server", reason="Too many kernels")
        self.limit, self.idle_timeout = limit, idle_timeout


class CappedKernelManager(AsyncMappingKernelManager):
    """The server's kernel manager: it refuses to start a kernel once :attr:`max_kernels` run or are starting."""

    max_kernels = Integer(MAX_KERNELS, config=True, help="How many kernels may run at once (>= 1).")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._starting: set[str] = set()

    @property
    def full(self) -> bool:
        """Whether a new kernel would be refused now."""
        return len(set(self.list_kernel_ids()) | self._starting) >= self.max_kernels

    async def start_kernel(self, *, kernel_id: str | None = None, **kwargs) -> str:
        """Start a kernel as jupyter_server does, unless :attr:`full` (then :class:`KernelLimitError`)."""
        if kernel_id is not None and kernel_id in self:
            return await super().start_kernel(kernel_id=kernel_id, **kwargs)
        if self.full:
            self.log.warning("Refusing a new kernel: %d run already (the limit)", self.max_kernels)
            raise KernelLimitError(self.max_kernels, self.cull_idle_timeout)
        kernel_id = kernel_id or self.new_kernel_id()
        self._starting.add(kernel_id)  # counted from now on, before the first await
        try:
            return await super().start_kernel(kernel_id=kernel_id, **kwargs)
        finally:
            self._starting.discard(kernel_id)


def message_page(title: str, body: str) -> str:
    """A small HTML page around the fragment ``body``."""
    return (f'<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title></head>'
            f'<body style="font-family: sans-serif; margin: 2em; max-width: 50em">{body}</body></html>')


def limit_html(limit: int, idle_timeout: int) -> str:
    """The message of the page refused a kernel."""
    return ('<div class="rcm-server-full"><p style="color:#c00"><b>The app is full:</b> '
            f"{limit} pages of it are open already, the most this server runs at once "
            "(each holds a Python kernel of about 200 MB).</p>"
            "<p>Close a tab of the app you no longer use and reload this page. A kernel no page is connected "
            f"to is shut down after {idle_timeout / 60:g} min idle.</p></div>")


def token_html() -> str:
    """The message of the page asked for without the server's token."""
    return ('<div class="rcm-no-token"><p style="color:#c00"><b>This app needs its token:</b> open the URL that '
            "<code>make app</code> printed when it started (it ends in <code>?token=...</code>).</p></div>")


class CappedVoilaHandler(TornadoVoilaHandler):
    """Voilà's render route ``/voila/render/...``: the token and the kernel cap checked before Voilà starts a
    kernel, so a page refused one says why (Voilà's own handler would show its generic error page)."""

    async def get(self, path=None):
        refusal = self._refusal()
        if refusal is not None:
            return self._finish_page(*refusal)
        await super().get(path)

    def _refusal(self) -> tuple[int, str, str] | None:
        """The (status, title, message) of the page to answer instead of the notebook, or None to render it."""
        if not self.current_user:
            return 403, "token needed", token_html()
        manager = self.kernel_manager
        if getattr(manager, "full", False):
            return 503, "the app is full", limit_html(manager.max_kernels, manager.cull_idle_timeout)
        return None

    def write_error(self, status_code: int, **kwargs) -> None:
        exc = kwargs.get("exc_info", (None, None, None))[1]
        if isinstance(exc, KernelLimitError):  # the cap reached between the check above and the start
            self.finish(message_page("the app is full", limit_html(exc.limit, exc.idle_timeout)))
            return
        super().write_error(status_code, **kwargs)

    def _finish_page(self, status: int, title: str, body: str) -> None:
        self.set_status(status)
        self.set_header("Content-Type", "text/html; charset=utf-8")
        self.set_header("Cache-Control", "no-store")
        self.finish(message_page(title, body))


class AppPageHandler(CappedVoilaHandler):
    """The app's page: the token and the query are checked, and the kernel cap, before Voilà starts a kernel."""

    def _refusal(self) -> tuple[int, str, str] | None:
        if self.current_user:
            try:
                parse_query(self.request.query)
            except InputError as exc:
                return 400, "bad query", bad_query_html(str(exc))
        return super()._refusal()


def _jupyter_server_extension_points():
    """This module is a jupyter_server extension (``jpserver_extensions``), loaded by :class:`AppServer`."""
    return [{"module": "rcm_edu.serve"}]


def _load_jupyter_server_extension(server_app: ServerApp) -> None:
    """Voilà's handlers, the app's page at :data:`APP_PATH` (Voilà's single-notebook handler, checked) and
    Voilà's render route checked (:class:`CappedVoilaHandler`), registered first so that it is the one matched."""
    configuration = VoilaConfiguration(parent=server_app)
    render_args = {
        "template_paths": collect_template_paths(["voila", "nbconvert"], configuration.template),
        "config": server_app.config,
        "voila_configuration": configuration,
    }
    base_url = server_app.web_app.settings["base_url"]
    server_app.web_app.add_handlers(".*$", [
        (url_path_join(base_url, APP_PATH), AppPageHandler, {**render_args, "notebook_path": APP_NOTEBOOK}),
        (url_path_join(base_url, "/voila/render/(.*)"), CappedVoilaHandler, render_args),
    ])
    voila_extension._load_jupyter_server_extension(server_app)  # its handlers after these: ours are matched first


class AppServer(ServerApp):
    """A Jupyter server with only the extensions it is given (none found in the environment's config)."""

    name = "rcm-edu-app"

    def find_server_extensions(self) -> None:
        """Load no extension enabled in the environment (JupyterLab, terminals, ...): only ``jpserver_extensions``."""

    def start_app(self) -> None:
        super().start_app()
        # The server binds its port in a callback of the loop (initialize queued it): announce after it.
        self.io_loop.add_callback(self._announce)

    def _announce(self) -> None:
        """Print the app's URL with its token on stdout, once the port is bound (a bind failure exits before)."""
        print(f"rcm_edu app: open http://{HOST}:{self.port}{APP_PATH}?token={self.identity_provider.token}",
              flush=True)


class PortTakenError(OSError):
    """The app's port is in use on 127.0.0.1."""


def check_port_free(port: int) -> None:
    """Raise :class:`PortTakenError` when ``port`` cannot be bound on 127.0.0.1 (0: any port, always free)."""
    if port == 0:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as tornado binds: a TIME_WAIT socket is no user
        try:
            s.bind((HOST, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                what = f"port {port} on {HOST} is in use (another app or server?)"
                raise PortTakenError(errno.EADDRINUSE, what) from exc
            raise


def server_arguments(port: int, max_kernels: int, idle_timeout: int, cull_interval: int,
                     root_dir: Path = APPS_DIR) -> list[str]:
    """The command line of :class:`AppServer`: every protection set here, over any config file."""
    args = [
        f"--ServerApp.ip={HOST}", f"--ServerApp.port={port}", "--ServerApp.port_retries=0",
        "--ServerApp.open_browser=False", "--ServerApp.allow_remote_access=False",
        "--ServerApp.local_hostnames=localhost", "--ServerApp.allow_origin=",
        f"--ServerApp.root_dir={root_dir}", f"--ServerApp.default_url={APP_PATH}",
        "--ServerApp.jpserver_extensions", "rcm_edu.serve=True",
        "--ServerApp.kernel_manager_class=rcm_edu.serve.CappedKernelManager",
        f"--CappedKernelManager.max_kernels={max_kernels}",
        f"--MappingKernelManager.cull_idle_timeout={idle_timeout}",
        f"--MappingKernelManager.cull_interval={cull_interval}",
        "--MappingKernelManager.cull_connected=False",
        "--VoilaConfiguration.allow_template_override=NO", "--VoilaConfiguration.allow_theme_override=NO",
    ]
    if os.geteuid() == 0:
        args.append("--ServerApp.allow_root=True")
    return args


def serve_app(port: int = DEFAULT_PORT, max_kernels: int = MAX_KERNELS, idle_timeout: int = IDLE_TIMEOUT_S,
              cull_interval: int = CULL_INTERVAL_S) -> int:
    """Serve the app until interrupted; returns the exit status (2: bad argument or the port taken)."""
    bounds = [(max_kernels, "max_kernels", 1, 1000), (idle_timeout, "idle_timeout", 1, 10**6),
              (cull_interval, "cull_interval", 1, 10**6)]
    if not (isinstance(port, int) and not isinstance(port, bool) and port == 0):  # 0: the system picks a free port
        bounds.insert(0, (port, "port", *PORT_RANGE))
    for value, name, low, high in bounds:
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            also = " or 0 (any free port)" if name == "port" else ""
            print(f"rcm_edu app: {name} must be an integer in [{low}, {high}]{also}, got {value!r}", file=sys.stderr)
            return 2
    if not (APPS_DIR / APP_NOTEBOOK).is_file():
        print(f"rcm_edu app: {APPS_DIR / APP_NOTEBOOK} is missing: run from a clone of the course", file=sys.stderr)
        return 2
    try:
        check_port_free(port)
    except PortTakenError as exc:
        print(f"rcm_edu app: {exc.strerror}. Stop what runs there, or pick another port: "
              f"make app APP_PORT={port + 1} (the URL then changes).", file=sys.stderr)
        return 2
    AppServer.launch_instance(argv=server_arguments(port, max_kernels, idle_timeout, cull_interval))
    return 0
