"""The README's shell commands, run as written in a fresh shell: servers started, probed and stopped.

Each command runs with ``bash -c`` in a scratch copy of the repository's tracked files (mtimes kept,
``.venv`` linked, so make does not reinstall and nothing is written into this checkout), with no
virtualenv on ``PATH`` and its own ``HOME``. A README command this module does not run fails
:func:`test_every_command_of_the_readme_is_run_here`, so a new command cannot go untested.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from browser import free_port, wait_for_http

pytestmark = pytest.mark.slow  # servers and whole commands: `make test-slow`

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: Commands run elsewhere: the test targets are what CI runs; `make bench` and `make bench-readme` take minutes (the
#: second writes the README's table: run by hand before a release); `make generate` rewrites rcm_edu/_generated.py,
#: which tests/test_symbolic.py checks is exactly what the sympy model prints.
RUN_ELSEWHERE = {"make test", "make test-slow", "make test-numerics", "make test-core", "make bench",
                 "make bench-readme", "make generate",
                 # nbgrader's: tests/test_grading.py runs the same commands on a fresh course directory
                 "make release", "make autograde", "make grade-venv", "make test-grading"}
SERVER_START_S = 90


def readme_commands() -> set[str]:
    """Every ``make ...`` (target only) and ``.venv/bin/...`` command the README shows in code."""
    text = README.read_text(encoding="utf-8")
    found = set(re.findall(r"(?m)^(make [a-z-]+)", "\n".join(re.findall(r"```bash\n(.*?)```", text, re.S))))
    found |= set(re.findall(r"`(make [a-z-]+)", text))
    return found


@pytest.fixture(scope="module")
def checkout(tmp_path_factory) -> Path:
    """A copy of the tracked files with their mtimes, and this checkout's installed .venv linked in."""
    stale = subprocess.run(["make", "-q", ".venv/.installed"], cwd=ROOT, capture_output=True).returncode
    if stale:  # make in the copy would reinstall, and point this .venv's editable install at the copy
        pytest.fail("pyproject.toml or constraints.txt is newer than .venv/.installed: run `make install` first")
    copy = tmp_path_factory.mktemp("clone")
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True).stdout
    for name in files.decode().split("\0"):
        if name and (ROOT / name).is_file():
            (copy / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, copy / name)
    (copy / ".venv").symlink_to(Path(sys.prefix))
    return copy


@pytest.fixture
def no_student_copy(checkout):
    """The scratch copy without student/ before and after the test (the student's copy is made by commands)."""
    shutil.rmtree(checkout / "student", ignore_errors=True)
    yield
    shutil.rmtree(checkout / "student", ignore_errors=True)


def fresh_shell_env(home: Path) -> dict[str, str]:
    """This process's environment as a new login would have it: no virtualenv, its own HOME, no browser."""
    venv_bin = str(Path(sys.prefix) / "bin")
    path = os.pathsep.join(p for p in os.environ["PATH"].split(os.pathsep) if p != venv_bin)
    env = {k: v for k, v in os.environ.items() if k not in {"VIRTUAL_ENV", "PYTHONPATH", "JUPYTER_PLATFORM_DIRS"}}
    # BROWSER: Python's webbrowser runs this instead of opening a browser (a test machine may have chromium).
    return {**env, "PATH": path, "HOME": str(home), "BROWSER": "true"}


def get(url: str, headers: dict | None = None) -> tuple[int, str, str]:
    """(status, final URL, body) of a GET on loopback."""
    request = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(request, timeout=10) as reply:
            return reply.status, reply.url, reply.read().decode(errors="replace")
    except urllib.error.HTTPError as exc:
        return exc.code, url, exc.read().decode(errors="replace")


@contextlib.contextmanager
def started(command: str, cwd: Path, home: Path, pattern: str):
    """Run ``command`` in a fresh shell; yield the first match of ``pattern`` in its output; stop it on exit."""
    log_path = home / "command.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(["bash", "-c", command], cwd=cwd, env=fresh_shell_env(home), stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + SERVER_START_S
        while not (match := re.search(pattern, log_path.read_text(errors="replace"))):
            assert proc.poll() is None, f"{command!r} exited with {proc.returncode}:\n{log_path.read_text()[-3000:]}"
            assert time.monotonic() < deadline, f"{command!r} printed no {pattern!r}:\n{log_path.read_text()[-3000:]}"
            time.sleep(0.2)
        yield match
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)  # one SIGTERM: Jupyter shuts its kernels down
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_every_command_of_the_readme_is_run_here():
    tested = {"make lab", "make lab-student", "make demo", "make student", "make app"}
    untested = readme_commands() - tested - RUN_ELSEWHERE
    assert not untested, f"README commands with no test in {Path(__file__).name}: {sorted(untested)}"
    assert {"make lab", "make lab-student", "make test"} <= readme_commands()


@pytest.mark.parametrize(("target", "folder"), [("lab", "notebooks"), ("lab-student", "student")])
@pytest.mark.usefixtures("no_student_copy")
def test_make_lab_serves_the_course_on_loopback_with_a_token_and_opens_its_folder(checkout, tmp_path, target, folder):
    port = free_port()
    url = r"http://127\.0\.0\.1:(\d+)(/lab\S*)\?token=(\w+)"
    with started(f"make {target} PORT={port}", checkout, tmp_path, url) as match:
        served, path, token = int(match[1]), match[2], match[3]
        assert served == port, f"asked for port {port}, JupyterLab serves {served} (the port was taken meanwhile?)"
        assert path == f"/lab/tree/{folder}", f"the printed URL opens {path}"
        base = f"http://127.0.0.1:{port}"
        wait_for_http(base)  # Jupyter Server prints its URL before its IOLoop binds the port (jupyter_server 2.21)
        status, final, _ = get(f"{base}/?token={token}")
        assert status == 200 and final.split("?")[0] == f"{base}/lab/tree/{folder}", final
        status, _, body = get(f"{base}/api/contents/{folder}?token={token}")
        assert status == 200 and "01_fk.ipynb" in {item["name"] for item in json.loads(body)["content"]}
        assert get(f"{base}/api/contents/{folder}")[0] == 403, "answered without the token"
        status, _, _ = get(f"{base}/api/contents/{folder}?token={token}", {"Host": f"evil.example:{port}"})
        assert status == 403, "a foreign Host header was answered"
    assert (checkout / "student" / "01_fk.ipynb").exists() == (target == "lab-student")


def test_make_app_serves_the_app_with_a_token_on_the_port_asked_and_a_second_one_fails_loudly(checkout, tmp_path):
    port = free_port()
    url = r"rcm_edu app: open http://127\.0\.0\.1:(\d+)/app\?token=(\w+)"
    with started(f"make app APP_PORT={port}", checkout, tmp_path, url) as match:
        served, token = int(match[1]), match[2]
        assert served == port, f"asked for port {port}, the app serves {served} (the port was taken meanwhile?)"
        base = f"http://127.0.0.1:{port}"
        status, _, body = get(f"{base}/app?token={token}&resolution=999999x999999")
        assert status == 400 and 'class="rcm-bad-query"' in body
        assert get(f"{base}/app?resolution=640x360")[0] == 403, "answered without the token"
        status, _, _ = get(f"{base}/api/kernels?token={token}", {"Host": f"evil.example:{port}"})
        assert status == 403, "a foreign Host header was answered"
        second = subprocess.run(["bash", "-c", f"make app APP_PORT={port}"], cwd=checkout,
                                env=fresh_shell_env(tmp_path), capture_output=True, text=True, timeout=120)
        assert second.returncode != 0 and f"port {port} on 127.0.0.1 is in use" in second.stderr
        assert "rcm_edu app: open" not in second.stdout


@pytest.mark.usefixtures("no_student_copy")
def test_make_student_writes_the_student_copy_and_keeps_it(checkout, tmp_path):
    env = fresh_shell_env(tmp_path)
    run = subprocess.run(["bash", "-c", "make student"], cwd=checkout, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    written = checkout / "student" / "01_fk.ipynb"
    assert "wrote student/01_fk.ipynb" in run.stdout and written.exists()
    written.write_text("my work")
    again = subprocess.run(["bash", "-c", "make student"], cwd=checkout, env=env, capture_output=True, text=True)
    assert again.returncode == 0 and "kept student/01_fk.ipynb" in again.stdout and written.read_text() == "my work"


def test_make_demo_prints_the_table_and_writes_the_picture(checkout, tmp_path):
    run = subprocess.run(["bash", "-c", "make demo"], cwd=checkout, env=fresh_shell_env(tmp_path),
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "tip error" in run.stdout and (checkout / "click_demo.png").stat().st_size > 10_000
