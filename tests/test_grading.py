"""The nbgrader round trip, from a fresh course directory: release, autograde, the marks stated in advance.

It needs nbgrader, which the course and test installs leave out (installed, it turns on instructor extensions in
every Jupyter server of the environment): ``make test-grading`` makes .venv-grade (``pip install -e ".[grade]"``)
and runs this file; set RCM_EDU_GRADE_VENV to use another venv. nbgrader runs as a subprocess of that venv, with
its bin first on PATH (``nbgrader db`` and the kernels it starts are found by name there).
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).parent.parent
GRADING = REPO / "grading"
GRADE_VENV = Path(os.environ.get("RCM_EDU_GRADE_VENV", REPO / ".venv-grade")).resolve()
ASSIGNMENT = "rcm_sample"

#: The marks of grading/README.md, stated before the run: the seed's formulas pass exactly what they get right
#: (the tip's x and y, targets with x < 0, the shape of K).
EXPECTED = {
    "right": {"test_fk_tip_xy": 1, "test_fk_tip_z": 1, "test_fk_pose": 2, "test_ik_front": 2, "test_ik_all": 2,
              "test_K_shape": 1, "test_K_focal": 1, "test_K_centre": 1, "test_K_cameras": 1},
    "seed": {"test_fk_tip_xy": 1, "test_fk_tip_z": 0, "test_fk_pose": 0, "test_ik_front": 2, "test_ik_all": 0,
             "test_K_shape": 1, "test_K_focal": 0, "test_K_centre": 0, "test_K_cameras": 0},
}
EXPECTED["blank"] = dict.fromkeys(EXPECTED["right"], 0)
# The package's own functions as answers: every visible case passes, the hidden "your own answer" checks do not.
EXPECTED["borrowed"] = {**EXPECTED["right"], "test_fk_pose": 0, "test_ik_all": 0, "test_K_cameras": 0}
EXPECTED["tampered"] = EXPECTED["seed"]  # the test cells emptied: nbgrader grades with its own copy

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module", autouse=True)
def nbgrader_installed():
    """Skip without nbgrader's venv (``make test-slow`` and ``make test-grading`` make it); under CI (CI=true) fail."""
    if not (GRADE_VENV / "bin" / "nbgrader").exists():
        message = f"no nbgrader in {GRADE_VENV}: `make test-grading` makes .venv-grade and runs this"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)


def run(args, course: Path, env: dict, timeout: float = 300) -> str:
    done = subprocess.run(args, cwd=course, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{args} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    return done.stdout + done.stderr


def cells(path: Path) -> list[dict]:
    return json.loads(path.read_text(encoding="utf-8"))["cells"]


def source(cell: dict) -> str:
    return "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]


@pytest.fixture(scope="module")
def course(tmp_path_factory):
    """A fresh course directory (the config and the instructor's source only), released and autograded."""
    root = tmp_path_factory.mktemp("course")
    shutil.copy(GRADING / "nbgrader_config.py", root)
    shutil.copytree(GRADING / "source", root / "source")
    home = tmp_path_factory.mktemp("home")  # no user-level Jupyter config or kernels from this machine
    env = {**os.environ, "PATH": f"{GRADE_VENV / 'bin'}{os.pathsep}{os.environ['PATH']}", "HOME": str(home),
           "JUPYTER_CONFIG_DIR": str(home / "config"), "JUPYTER_DATA_DIR": str(home / "data")}
    env.pop("RCM_EDU_TEST_MODE", None)
    nbgrader = str(GRADE_VENV / "bin" / "nbgrader")
    logs = {"validate": run([nbgrader, "validate", f"source/{ASSIGNMENT}/{ASSIGNMENT}.ipynb"], root, env),
            "release": run([nbgrader, "generate_assignment", ASSIGNMENT, "--force"], root, env)}
    run([sys.executable, str(GRADING / "sample_submissions.py"), str(root)], root, env)
    logs["autograde"] = run([nbgrader, "autograde", ASSIGNMENT, "--force"], root, env)
    table = run([str(GRADE_VENV / "bin" / "python"), str(GRADING / "scores.py"), str(root), ASSIGNMENT, "--json"],
                root, env)
    return {"root": root, "logs": logs, "scores": json.loads(table)}


def test_the_instructors_source_passes_its_own_tests(course):
    assert "Success! Your notebook passes all the tests." in course["logs"]["validate"]


def test_the_release_has_no_answers_and_no_hidden_tests(course):
    released = cells(course["root"] / "release" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb")
    original = cells(course["root"] / "source" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb")
    assert len(released) == len(original)
    text = "\n".join(source(c) for c in released)
    for cell in original:
        body = source(cell)
        for begin, end in (("BEGIN SOLUTION", "END SOLUTION"), ("BEGIN HIDDEN TESTS", "END HIDDEN TESTS")):
            if begin in body:
                secret = body.split(begin)[1].split(end)[0].split("\n", 1)[1].rsplit("\n", 1)[0]
                assert secret.strip() and secret not in text
    assert "SOLUTION" not in text and "HIDDEN" not in text
    stubs = [c for c in released if c.get("metadata", {}).get("nbgrader", {}).get("solution")]
    assert len(stubs) == 3 and all('raise NotImplementedError("your code here")' in source(c) for c in stubs)
    assert all(not c.get("outputs") for c in released if c["cell_type"] == "code")


def test_the_points_stated_in_the_notebook_are_the_points_graded(course):
    notebook = cells(course["root"] / "source" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb")
    graded = [c for c in notebook if c.get("metadata", {}).get("nbgrader", {}).get("grade")]
    assert {c["metadata"]["nbgrader"]["grade_id"]: c["metadata"]["nbgrader"]["points"] for c in graded} == \
        EXPECTED["right"]
    for cell in graded:  # each test cell opens with "# Test 1a (1 point): ..."
        stated = int(source(cell).split("\n")[0].split(" (")[1].split(" point")[0])
        assert stated == cell["metadata"]["nbgrader"]["points"], source(cell)
    assert f"**{sum(EXPECTED['right'].values())} in all**" in source(notebook[0])


@pytest.mark.parametrize("student", sorted(EXPECTED))
def test_autograde_gives_each_submission_the_marks_stated_in_advance(course, student):
    row = course["scores"][student]
    assert row["cells"] == EXPECTED[student]
    assert row["score"] == sum(EXPECTED[student].values()) and row["max_score"] == 12


def test_the_seeds_failures_carry_the_checkers_reports(course):
    graded = cells(course["root"] / "autograded" / "seed" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb")
    errors = {c["metadata"]["nbgrader"]["grade_id"]: o["evalue"] for c in graded if c["cell_type"] == "code"
              for o in c.get("outputs", []) if o["output_type"] == "error"}
    assert "FAIL check_ik: 184 of 400 cases fail" in errors["test_ik_all"]
    assert "(640, 360) = (W/2, H/2)" in errors["test_K_centre"]
    assert set(errors) == {name for name, points in EXPECTED["seed"].items() if points == 0}


def test_borrowed_answers_fail_only_on_the_check_that_the_answer_is_the_students(course):
    graded = cells(course["root"] / "autograded" / "borrowed" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb")
    errors = {c["metadata"]["nbgrader"]["grade_id"]: o["evalue"] for c in graded if c["cell_type"] == "code"
              for o in c.get("outputs", []) if o["output_type"] == "error"}
    assert errors == {"test_fk_pose": "my_fk calls rcm_edu's ('fk',): write the matrices yourself",
                      "test_ik_all": "my_ik calls rcm_edu's ('ik',): solve for the joints yourself",
                      "test_K_cameras": "my_intrinsics calls rcm_edu's ('PinholeCamera',): derive K yourself"}
