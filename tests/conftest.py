"""Session-wide checks shared by the test modules."""

import psutil
import pytest
from processes import meshcat_servers

# Notebooks that tests read as data (never run): not for nbval.
collect_ignore = ["fixtures"]


@pytest.fixture(scope="session", autouse=True)
def no_meshcat_server_outlives_the_session():
    """At the end of the run no meshcat server this session started (and so no port of one) may remain."""
    yield
    # A notebook kernel that just shut down leaves its server up to a second to notice.
    _, alive = psutil.wait_procs(meshcat_servers(), timeout=5)
    if alive:
        for proc in alive:
            proc.kill()
        pytest.fail(f"meshcat server processes outlived the test session: {[p.pid for p in alive]}")
