"""The app server (``make app``): memory of one page's kernel, and of the whole server after 50 GETs.

Memory is PSS (proportional set size: shared pages split between the processes that map them), summed
over the server and its descendants (kernels and their meshcat servers), read with psutil.
"""

import os
import selectors
import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

import psutil

from rcm_edu.serve import MAX_KERNELS

from .harness import Row

GETS = 50
READY = "rcm_edu app: open "


def pss_mb(proc: psutil.Process) -> float:
    """PSS of ``proc`` and its descendants, MB."""
    total = 0
    for p in [proc, *proc.children(recursive=True)]:
        try:
            total += p.memory_full_info().pss
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    return total / 1e6


def get(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=300) as answer:
            answer.read()
            return answer.status
    except urllib.error.HTTPError as exc:
        with exc:
            return exc.code


def rows():
    home = tempfile.mkdtemp(prefix="rcm_edu-bench-serve-")
    proc = subprocess.Popen([sys.executable, "-m", "rcm_edu", "app", "--port", "0"], cwd=home,
                            env={**os.environ, "HOME": home}, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        line, deadline = "", time.monotonic() + 120
        with selectors.DefaultSelector() as selector:
            selector.register(proc.stdout, selectors.EVENT_READ)
            while not line.startswith(READY) and time.monotonic() < deadline and proc.poll() is None:
                if selector.select(timeout=0.5):
                    line = proc.stdout.readline()
        if not line.startswith(READY):
            raise RuntimeError("the app server did not start")
        url = line[len(READY):].strip()  # http://127.0.0.1:PORT/app?token=...
        server = psutil.Process(proc.pid)
        idle = pss_mb(server)
        codes = [get(url)]  # the default page: 1280x720 with its 3-D view
        one = pss_mb(server) - idle
        codes += [get(url) for _ in range(GETS - 1)]
        after = pss_mb(server)
        kernels = sum("ipykernel" in " ".join(p.cmdline()) for p in server.children())
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
        proc.stdout.close()
    served, refused = codes.count(200), codes.count(503)
    return [
        Row("serve", "memory of one page's kernel at 1280x720 (kernel + its meshcat server, PSS)", "memory", one,
            "MB", note=f"the server alone: {idle:.0f} MB"),
        Row("serve", f"memory after {GETS} GETs of /app (server + kernels, PSS)", "memory", after, "MB",
            note=f"{served} served, {refused} refused (503, the cap of {MAX_KERNELS}); {kernels} kernels alive"),
    ]
