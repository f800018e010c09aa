"""Finding the helper processes this test session started (meshcat servers, render workers), wherever they now hang.

A notebook kernel's server is re-parented when the kernel exits, so a search below the test
process would miss it. Every process this session starts inherits ``SESSION_MARKER`` in its
environment (set by ``tests/conftest.py`` before anything starts), and that is what we look for.
Setting the marker needs only the standard library; psutil (the ``[test]`` extra) is imported by the search.
"""

from __future__ import annotations

import os
import uuid
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import psutil

SERVER_MODULE = "rcm_edu._meshcat_server"
WORKER_MODULE = "rcm_edu.render_worker"
SESSION_VARIABLE = "RCM_EDU_TEST_SESSION"
SESSION_MARKER = os.environ.setdefault(SESSION_VARIABLE, uuid.uuid4().hex)


def meshcat_servers(root: psutil.Process | None = None) -> list[psutil.Process]:
    """rcm_edu meshcat servers below ``root``, or, without one, all those started by this session."""
    return session_processes(SERVER_MODULE, root)


def render_workers(root: psutil.Process | None = None) -> list[psutil.Process]:
    """rcm_edu render workers (``python -m rcm_edu.render_worker``) below ``root``, or all this session started."""
    return session_processes(WORKER_MODULE, root)


def session_processes(module: str, root: psutil.Process | None = None) -> list[psutil.Process]:
    """Processes running ``module`` below ``root``, or, without one, all those started by this session."""
    import psutil

    candidates = root.children(recursive=True) if root else psutil.process_iter()
    found = []
    for proc in candidates:
        try:
            if module not in " ".join(proc.cmdline()):
                continue
            if root or proc.environ().get(SESSION_VARIABLE) == SESSION_MARKER:
                found.append(proc)
        except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
            continue
    return found
