"""Session-wide checks shared by the test modules.

Only pytest and the standard library are imported here, so that the pure-maths tests run on a bare
``pip install -e . pytest`` (``make test-core``). psutil, which finds the meshcat servers and render workers,
comes with the ``[test]`` extra and is imported where it is used.
"""

import importlib.util

import pytest

# processes sets the session marker before anything starts (see processes.py)
from processes import meshcat_servers, render_workers

# Notebooks that tests read as data (never run): not for nbval.
collect_ignore = ["fixtures"]


@pytest.fixture(scope="session", autouse=True)
def no_meshcat_server_outlives_the_session():
    """At the end of the run no meshcat server this session started (and so no port of one) may remain."""
    yield
    if importlib.util.find_spec("meshcat") is None:
        return  # without meshcat no meshcat server can have started (a core install: numpy, sympy, pytest)
    import psutil

    # A notebook kernel that just shut down leaves its server up to a second to notice.
    _, alive = psutil.wait_procs(meshcat_servers(), timeout=5)
    if alive:
        for proc in alive:
            proc.kill()
        pytest.fail(f"meshcat server processes outlived the test session: {[p.pid for p in alive]}")


@pytest.fixture(scope="session", autouse=True)
def no_render_worker_outlives_the_session():
    """At the end of the run no render worker this session started may remain (each exits with its app or kernel)."""
    yield
    if importlib.util.find_spec("psutil") is None:
        return  # a core install starts no app, so no worker
    import psutil

    _, alive = psutil.wait_procs(render_workers(), timeout=5)  # a worker ends once its socket reads end-of-file
    if alive:
        for proc in alive:
            proc.kill()
        pytest.fail(f"render worker processes outlived the test session: {[p.pid for p in alive]}")
