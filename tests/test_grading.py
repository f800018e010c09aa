"""The nbgrader round trip on the course notebooks, from a fresh course directory: the instructor's source written from
notebooks/ (``python -m rcm_edu nbgrader-source``), the release, sample submissions, autograde, the marks stated in
advance in grading/README.md.

It needs nbgrader, which the course and test installs leave out (installed, it turns on instructor extensions in
every Jupyter server of the environment): ``make test-grading`` makes .venv-grade (``pip install -e ".[grade]"``)
and runs this file; set RCM_EDU_GRADE_VENV to use another venv, RCM_EDU_GRADING_NOTEBOOKS to grade another folder
of course notebooks (a tagged copy, say). nbgrader runs as a subprocess of that venv, with its bin first on PATH
(``nbgrader db`` and the kernels it starts are found by name there), outside the test mode, as on a grader's machine.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from rcm_edu.course import IGNORE_OUTPUT, graded_points, stated_points

REPO = Path(__file__).parent.parent
GRADING = REPO / "grading"
GRADE_VENV = Path(os.environ.get("RCM_EDU_GRADE_VENV", REPO / ".venv-grade")).resolve()
NOTEBOOKS = Path(os.environ.get("RCM_EDU_GRADING_NOTEBOOKS", REPO / "notebooks")).resolve()
ASSIGNMENTS = ("01_fk", "02_ik")

#: The marks of grading/README.md, stated before the run, as the graded cells (by grade_id, the checker's name) that
#: score 0; every other graded cell scores its points. The seed's formula fails its exercise's check and nothing
#: else (the cells below it adopt rcm_edu's answer); a borrowed answer passes every visible case and fails the hidden
#: "your own answer" check; emptied test cells change nothing.
EXPECTED_ZEROS = {
    "01_fk": {"right": set(), "seed": {"check_fk"}},
    "02_ik": {"right": set(), "seed": {"check_ik"}, "borrowed": {"check_ik"}, "tampered": {"check_ik"}},
}
BLANK = "every graded cell"  # the release untouched scores 0 everywhere

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module", autouse=True)
def nbgrader_installed():
    """Skip without nbgrader's venv (``make test-slow`` and ``make test-grading`` make it); under CI (CI=true) fail."""
    if not (GRADE_VENV / "bin" / "nbgrader").exists():
        message = f"no nbgrader in {GRADE_VENV}: `make test-grading` makes .venv-grade and runs this"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)


def run(args, course: Path, env: dict, timeout: float = 600) -> str:
    done = subprocess.run(args, cwd=course, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{args} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    return done.stdout + done.stderr


def load(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def source(cell: dict) -> str:
    return "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]


def nbgrader(cell: dict) -> dict:
    return cell.get("metadata", {}).get("nbgrader", {})


@pytest.fixture(scope="module")
def course(tmp_path_factory):
    """A fresh course directory (the config and the source written from the course notebooks), released, the
    sample submissions autograded."""
    root = tmp_path_factory.mktemp("course")
    notebooks = tmp_path_factory.mktemp("notebooks")
    for assignment in ASSIGNMENTS:
        shutil.copy(NOTEBOOKS / f"{assignment}.ipynb", notebooks)
    home = tmp_path_factory.mktemp("home")  # no user-level Jupyter config or kernels from this machine
    env = {**os.environ, "PATH": f"{GRADE_VENV / 'bin'}{os.pathsep}{os.environ['PATH']}", "HOME": str(home),
           "JUPYTER_CONFIG_DIR": str(home / "config"), "JUPYTER_DATA_DIR": str(home / "data")}
    env.pop("RCM_EDU_TEST_MODE", None)
    python, nbgrader_bin = str(GRADE_VENV / "bin" / "python"), str(GRADE_VENV / "bin" / "nbgrader")
    logs = {"source": run([python, "-m", "rcm_edu", "nbgrader-source", str(root), "--notebooks", str(notebooks)],
                          root, env)}
    for assignment in ASSIGNMENTS:
        logs[f"release {assignment}"] = run([nbgrader_bin, "generate_assignment", assignment, "--force"], root, env)
    run([python, str(GRADING / "sample_submissions.py"), str(root)], root, env)
    scores = {}
    for assignment in ASSIGNMENTS:
        logs[f"autograde {assignment}"] = run([nbgrader_bin, "autograde", assignment, "--force"], root, env)
        table = run([python, str(GRADING / "scores.py"), str(root), assignment, "--json"], root, env)
        scores[assignment] = json.loads(table)
    return {"root": root, "logs": logs, "scores": scores}


def points_by_grade_id(course, assignment) -> dict[str, int]:
    notebook = load(course["root"] / "source" / assignment / f"{assignment}.ipynb")
    return {nbgrader(c)["grade_id"]: nbgrader(c)["points"] for c in notebook["cells"] if nbgrader(c).get("grade")}


@pytest.mark.parametrize("assignment", ASSIGNMENTS)
def test_the_release_has_no_answers_no_hidden_tests_and_no_test_scaffolding(course, assignment):
    released = load(course["root"] / "release" / assignment / f"{assignment}.ipynb")["cells"]
    original = load(course["root"] / "source" / assignment / f"{assignment}.ipynb")["cells"]
    assert len(released) == len(original)
    text = "\n".join(source(c) for c in released)
    secrets = 0
    for cell in original:
        body = source(cell)
        for begin, end in (("BEGIN SOLUTION", "END SOLUTION"), ("BEGIN HIDDEN TESTS", "END HIDDEN TESTS")):
            for part in body.split(begin)[1:]:
                secret = part.split(end)[0].split("\n", 1)[1].rsplit("\n", 1)[0]
                assert secret.strip() and secret not in text
                secrets += 1
    assert secrets >= 2 * len(points_by_grade_id(course, assignment))  # each exercise: its answer and its hidden tests
    assert "SOLUTION" not in text and "HIDDEN" not in text and IGNORE_OUTPUT not in text
    stubs = [c for c in released if nbgrader(c).get("solution")]
    assert stubs and all('raise NotImplementedError("your code here")' in source(c) for c in stubs)
    assert all(not c.get("outputs") for c in released if c["cell_type"] == "code")
    assert all(nbgrader(c).get("locked") for c in released if not nbgrader(c).get("solution"))


@pytest.mark.parametrize("assignment", ASSIGNMENTS)
def test_the_points_graded_are_the_points_the_notebook_states(course, assignment):
    notebook = load(NOTEBOOKS / f"{assignment}.ipynb")
    graded = list(points_by_grade_id(course, assignment).values())
    assert graded == [points for _, points in graded_points(notebook)]
    assert sum(graded) == sum(points for _, points in stated_points(notebook))


@pytest.mark.parametrize(("assignment", "student"),
                         [(a, s) for a in ASSIGNMENTS for s in [*EXPECTED_ZEROS[a], "blank"]])
def test_autograde_gives_each_submission_the_marks_stated_in_advance(course, assignment, student):
    points = points_by_grade_id(course, assignment)
    zeros = set(points) if student == "blank" else EXPECTED_ZEROS[assignment][student]
    expected = {grade_id: 0 if grade_id in zeros else p for grade_id, p in points.items()}
    row = course["scores"][assignment][student]
    assert row["cells"] == expected
    assert row["score"] == sum(expected.values()) and row["max_score"] == sum(points.values())


def errors(course, student, assignment) -> dict[str, str]:
    graded = load(course["root"] / "autograded" / student / assignment / f"{assignment}.ipynb")["cells"]
    return {nbgrader(c)["grade_id"]: o["evalue"] for c in graded if nbgrader(c).get("grade")
            for o in c.get("outputs", []) if o["output_type"] == "error"}


def test_the_seeds_failures_carry_the_checkers_reports(course):
    assert errors(course, "seed", "01_fk")["check_fk"].startswith("FAIL check_fk:")
    assert errors(course, "seed", "02_ik")["check_ik"].startswith("FAIL check_ik:")


def test_a_borrowed_answer_fails_only_the_hidden_check_that_the_answer_is_the_students(course):
    assert errors(course, "borrowed", "02_ik") == {"check_ik": "my_ik calls rcm_edu's ('ik',): write it yourself"}
