"""The student version of the notebooks and the exercises they hold."""

import ast
import json
import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from rcm_edu.course import (
    IGNORE_OUTPUT,
    SOLUTION_TAG,
    cell_points,
    cell_source,
    close_when_testing,
    defined_names,
    graded_points,
    is_checker_call,
    nbgrader_notebook,
    points_disagreement,
    stated_points,
    strip_hidden_tests,
    student_notebook,
    write_student_version,
)
from rcm_edu.errors import InputError

NOTEBOOK_DIR = Path(__file__).parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
#: ``NNx_*.ipynb`` notebooks are optional appendices (03x_renderer: the renderer's forensics), with 0 to 4 exercises.
APPENDIX = re.compile(r"^\d\dx_")


def is_appendix(path):
    return bool(APPENDIX.match(path.name))


def load(path):
    return json.loads(path.read_text())


def solution_cells(nb):
    return [c for c in nb["cells"] if SOLUTION_TAG in c.get("metadata", {}).get("tags", [])]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_notebook_has_exercises_whose_answers_the_student_version_removes(path):
    nb = load(path)
    answers = solution_cells(nb)
    assert (0 if is_appendix(path) else 2) <= len(answers) <= 4, f"{path.name}: {len(answers)} exercise cells"
    student = student_notebook(nb)
    for original, stripped in zip(answers, solution_cells(student), strict=True):
        source = "".join(original["source"])
        assert "# BEGIN SOLUTION" in source and "# END SOLUTION" in source
        answer = source.split("# BEGIN SOLUTION")[1].split("# END SOLUTION")[0]
        assert answer.strip() and answer not in stripped["source"]
        assert 'raise NotImplementedError("your code here")' in stripped["source"]
    assert all(not c.get("outputs") for c in student["cells"] if c["cell_type"] == "code")


KERNEL = {"name": "python3", "display_name": "Python 3", "language": "python"}


def test_the_student_version_drops_widget_state_and_keeps_the_pictures_of_the_widgets():
    widget_state = {"application/vnd.jupyter.widget-state+json": {"state": {"abc": {"model_name": "VBoxModel"}}}}
    view = {"output_type": "display_data", "metadata": {},
            "data": {"application/vnd.jupyter.widget-view+json": {"model_id": "abc", "version_major": 2}}}
    picture = {"app.png": {"image/png": "iVBORw0KGgo="}}
    nb = nbformat.v4.new_notebook(metadata={"widgets": widget_state, "kernelspec": KERNEL}, cells=[
        nbformat.v4.new_markdown_cell("![the app](attachment:app.png)", attachments=picture),
        nbformat.v4.new_code_cell("app.widget", outputs=[nbformat.from_dict(view)], execution_count=4),
    ])
    student = student_notebook(json.loads(nbformat.writes(nb)))
    assert "widgets" not in student["metadata"] and student["metadata"]["kernelspec"] == KERNEL
    assert student["cells"][0]["attachments"] == picture
    assert student["cells"][1]["outputs"] == [] and student["cells"][1]["execution_count"] is None
    nbformat.validate(nbformat.from_dict(student))


class Closable:
    closed = False

    def close(self):
        self.closed = True


def test_close_when_testing_closes_only_under_the_test_suite(monkeypatch):
    from rcm_edu.course import TEST_MODE_VARIABLE

    things = Closable(), Closable()
    monkeypatch.delenv(TEST_MODE_VARIABLE)
    close_when_testing(*things)
    assert not any(t.closed for t in things)  # a student's run: still live
    monkeypatch.setenv(TEST_MODE_VARIABLE, "1")
    close_when_testing(*things)
    assert all(t.closed for t in things)


def checked_functions(nb):
    """For each checker cell, the answer function it checks (its first argument, where an answer defines it)."""
    answers = set().union(*(defined_names(cell_source(c)) for c in solution_cells(nb)))
    checked = []
    for cell in nb["cells"]:
        source = cell_source(cell)
        if cell["cell_type"] == "code" and is_checker_call(source):
            call = ast.parse(strip_hidden_tests(source)).body[-1].value
            first = call.args[0].id if call.args and isinstance(call.args[0], ast.Name) else None
            checked.append(first if first in answers else None)
    return checked


#: The notebooks whose student version runs in seconds (measured on 2 busy cores: 4 s each); the others (03x 9 s, 04
#: 16 s, 06 37 s, 07 64 s) run under `make test-slow`, and so does every new notebook until it is measured.
QUICK_TO_RUN = {"01_fk.ipynb", "02_ik.ipynb", "03_camera.ipynb", "04b_teleop.ipynb", "05_control.ipynb"}


@pytest.mark.parametrize("name", [pytest.param(p.name, marks=() if p.name in QUICK_TO_RUN else pytest.mark.slow)
                                  for p in NOTEBOOKS])
def test_student_version_runs_to_the_end_and_reports_each_open_exercise(tmp_path, name):
    write_student_version(NOTEBOOK_DIR, tmp_path)
    path = tmp_path / name
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    checkers = [c for c in nb.cells if c.cell_type == "code" and is_checker_call(c.source)]
    reports = ["".join(o.get("data", {}).get("text/plain", "") for o in c.outputs) for c in checkers]
    checked = checked_functions(load(NOTEBOOK_DIR / name))
    assert len(reports) == len(checked) and (any(checked) or not solution_cells(load(NOTEBOOK_DIR / name)))
    for report, function in zip(reports, checked, strict=True):
        if function:  # its answer is the student version's `raise NotImplementedError`
            assert report.startswith("FAIL check_") and "not implemented yet" in report, (function, report)


def test_student_version_keeps_a_students_edited_notebook_unless_forced(tmp_path):
    first = write_student_version(NOTEBOOK_DIR, tmp_path)
    assert all(first.values()) and len(first) == len(NOTEBOOKS)
    mine = tmp_path / NOTEBOOKS[0].name
    mine.write_text("my work")
    again = write_student_version(NOTEBOOK_DIR, tmp_path)
    assert not any(again.values()) and mine.read_text() == "my work"
    forced = write_student_version(NOTEBOOK_DIR, tmp_path, overwrite=True)
    assert all(forced.values()) and mine.read_text() != "my work"


def used_outside_adopt(source, names):
    """The names of ``names`` that ``source`` uses other than as the student's function of an ``adopt`` call."""
    tree = ast.parse(source)
    adopted = {id(call.args[0]) for call in ast.walk(tree) if isinstance(call, ast.Call) and call.args
               and getattr(call.func, "attr", getattr(call.func, "id", None)) == "adopt"}
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and n.id in names and id(n) not in adopted}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_only_checker_calls_and_adopt_use_what_an_answer_defines(path):
    # In the student version an answer cell defines a function that raises; a later cell that used the
    # function (or anything else the cell binds) would crash the notebook before the next exercise. A checker
    # reports the function's NotImplementedError; `exercises.adopt(fn, checker)` falls back to the package's answer.
    cells = [c for c in load(path)["cells"] if c["cell_type"] == "code"]
    sources = [cell_source(c) for c in cells]
    for i, cell in enumerate(cells):
        if SOLUTION_TAG not in cell.get("metadata", {}).get("tags", []):
            continue
        defined = defined_names(sources[i])
        assert defined, f"{path.name}: an exercise cell defines nothing"
        for later in sources[i + 1:]:
            used = used_outside_adopt(later, defined)
            if used:
                assert is_checker_call(later), (
                    f"{path.name}: a cell other than a checker call or an adopt uses {sorted(used)}:\n{later}")


def test_a_cell_may_hand_an_answer_to_adopt_and_use_what_adopt_returns():
    adopt = "ik = exercises.adopt(my_ik, exercises.check_ik)\nq = ik(p)"
    assert used_outside_adopt(adopt, {"my_ik"}) == set()
    assert used_outside_adopt(adopt + "\nmy_ik(p, 0.3)", {"my_ik"}) == {"my_ik"}
    assert used_outside_adopt("from rcm_edu.exercises import adopt\nik = adopt(my_ik, check_ik)", {"my_ik"}) == set()


def test_solution_markers_with_trailing_spaces_or_crlf_are_stripped_too():
    from rcm_edu.course import strip_solutions

    source = "def f():\r\n    # BEGIN SOLUTION  \r\n    return 42\r\n    # END SOLUTION \r\n"
    stripped = strip_solutions(source)
    assert "42" not in stripped and 'raise NotImplementedError("your code here")' in stripped


SCAFFOLDING = {"nbval's marker": re.escape(IGNORE_OUTPUT), "hidden tests": "HIDDEN TESTS",
               "the test-mode flag": "in_test_mode", "a + 0.0 against -0": r"\+\s*0\.0(?![\d.])"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_student_version_shows_no_test_scaffolding(path):
    student = student_notebook(load(path))
    for cell in student["cells"]:
        if cell["cell_type"] == "code":
            shown = [what for what, pattern in SCAFFOLDING.items() if re.search(pattern, cell_source(cell))]
            assert not shown, f"{path.name}: the student sees {shown}:\n{cell_source(cell)}"


def test_the_scaffolding_patterns_find_a_plus_zero_and_not_a_small_number():
    found = [bool(re.search(SCAFFOLDING["a + 0.0 against -0"], text)) for text in
             ("print(x + 0.0)", "q = q+0.0", "v = 0.04 * a + 0.01 * b", "y = x + 0.05")]
    assert found == [True, True, False, False]


def test_the_student_version_drops_nbvals_marker_with_its_reason_and_the_hidden_tests():
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_code_cell("# NBVAL_IGNORE_OUTPUT\n# (a live widget)\n# The 3-D view\nviewer.cell()"),
        nbformat.v4.new_code_cell("x = 1\n# NBVAL_IGNORE_OUTPUT\nprint(x)"),
        nbformat.v4.new_code_cell("exercises.check_fk(my_fk)\n### BEGIN HIDDEN TESTS\nassert 1 == 2\n"
                                  "### END HIDDEN TESTS\n"),
    ])
    cells = [c["source"] for c in student_notebook(json.loads(nbformat.writes(nb)))["cells"]]
    assert cells == ["# The 3-D view\nviewer.cell()", "x = 1\nprint(x)", "exercises.check_fk(my_fk)\n"]


# --- The points stated up front and the nbgrader source -------------------------------------------------------------


def points_problems(nb) -> list[str]:
    """What is wrong with a notebook's points: each exercise's check cell tagged points-N, the first markdown cell
    stating the same points in the same order."""
    problems = []
    tagged = [(cell_source(c), cell_points(c)) for c in nb["cells"] if cell_points(c) is not None]
    problems += [f"a points-{n} cell is not imports and one check_*() call:\n{src}"
                 for src, n in tagged if not is_checker_call(src)]
    if stated_points(nb) is None:
        problems.append("the first markdown cell states no points (a line `Points: 1.1 (2) · 1.2 (3)`)")
    elif points_disagreement(nb):
        problems.append(points_disagreement(nb))
    # Each answer is graded: a points-N cell between it and the next answer.
    graded, pending = 0, False
    for cell in nb["cells"]:
        if SOLUTION_TAG in cell.get("metadata", {}).get("tags", []):
            graded += pending
            pending = True
        elif cell_points(cell) is not None:
            pending = False
    if pending or graded:
        problems.append(f"{graded + pending} answer(s) with no points-N check cell after them")
    return problems


GRADED = [p for p in NOTEBOOKS if solution_cells(load(p))]


@pytest.mark.parametrize("path", GRADED, ids=[p.stem for p in GRADED])
def test_the_points_stated_up_front_are_the_points_of_the_check_cells(path):
    nb = load(path)
    assert points_problems(nb) == [], path.name
    graded = [c for c in nbgrader_notebook(nb, path.name)["cells"] if c["metadata"]["nbgrader"]["grade"]]
    assert [c["metadata"]["nbgrader"]["points"] for c in graded] == [n for _, n in graded_points(nb)]
    assert sum(n for _, n in graded_points(nb)) == sum(n for _, n in stated_points(nb))


def tag_like_the_course(nb, points: int = 2) -> dict:
    """A copy of ``nb`` tagged as the conventions say: each checker cell after an answer worth ``points``, the first
    markdown cell stating them."""
    nb = json.loads(json.dumps(nb))
    answered = False
    for cell in nb["cells"]:
        tags = [t for t in cell.get("metadata", {}).get("tags", []) if not t.startswith("points-")]
        if SOLUTION_TAG in tags:
            answered = True
        elif answered and cell["cell_type"] == "code" and is_checker_call(cell_source(cell)):
            tags.append(f"points-{points}")
            answered = False
        cell.setdefault("metadata", {})["tags"] = tags
    first = next(c for c in nb["cells"] if c["cell_type"] == "markdown")
    text = re.sub(r"(?m)^.*Points.*:.*$", "", cell_source(first))
    first["source"] = text.rstrip() + "\n\nPoints: " + " · ".join(f"{label} ({n})" for label, n in graded_points(nb))
    return nb


def test_points_match_by_exercise_heading_when_the_exercises_come_out_of_their_numbers_order():
    def notebook(*cells):
        return {"cells": [{"cell_type": "code", "source": "exercises.check_x(f)", "metadata": {"tags": [c]}}
                          if c.startswith("points-") else {"cell_type": "markdown", "source": c, "metadata": {}}
                          for c in cells]}

    stated = "# 02\n\nPoints: 2.1 (3) · 2.2 (3) · 2.3 (4)"
    out_of_order = notebook(stated, "### Exercise 2.1", "points-3", "### Exercise 2.3", "points-4",
                            "### Exercise 2.2 — by hand", "points-3")
    assert points_disagreement(out_of_order) is None
    swapped = notebook(stated, "### Exercise 2.1", "points-3", "### Exercise 2.3", "points-3",
                       "### Exercise 2.2", "points-4")
    assert "2.3" in points_disagreement(swapped)
    without_headings = notebook(stated, "points-3", "points-4", "points-3")  # then in order
    assert points_disagreement(without_headings) is not None
    assert points_disagreement(notebook(stated, "points-3", "points-3", "points-4")) is None
    assert "states none" in points_disagreement(notebook("# 02", "points-3"))


def test_the_points_check_passes_a_notebook_tagged_like_the_course_and_refuses_a_mismatch():
    nb = tag_like_the_course(load(NOTEBOOK_DIR / "01_fk.ipynb"))
    assert points_problems(nb) == []
    assert sum(cell_points(c) is not None for c in nb["cells"]) == len(solution_cells(nb))
    first = next(c for c in nb["cells"] if c["cell_type"] == "markdown")
    first["source"] = first["source"].replace("(2)", "(3)", 1)
    assert points_problems(nb) and "states" in points_problems(nb)[0]
    with pytest.raises(InputError, match="points"):
        nbgrader_notebook(nb)
    untagged = load(NOTEBOOK_DIR / "01_fk.ipynb")
    for cell in untagged["cells"]:
        cell.get("metadata", {})["tags"] = [t for t in cell.get("metadata", {}).get("tags", [])
                                            if not t.startswith("points-")]
    assert "answer(s) with no points-N check cell" in points_problems(untagged)[-1]


OWN_FK = """def my_fk(q, l1):
    # BEGIN SOLUTION
    t1, t2, dd = q
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    W_A_T = np.array([[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    A_B_T = np.array([[c2, -s2, 0, 0], [0, 0, 1, 0], [-s2, -c2, 0, l1], [0, 0, 0, 1]])
    B_C_T = np.array([[0, 0, -1, -dd], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    return W_A_T @ A_B_T @ B_C_T
    # END SOLUTION"""
#: An instructor's answer that uses the package (the exercise is about something else): the student's may too.
PACKAGE_IK = """def my_ik(p, l1):
    # BEGIN SOLUTION
    return rcm_edu.ik(p, rcm_edu.RCMParams(l1=l1))
    # END SOLUTION"""


def course_notebook():
    def cell(kind, source, tags=()):
        new = nbformat.v4.new_code_cell if kind == "code" else nbformat.v4.new_markdown_cell
        return new(source, metadata={"tags": list(tags)} if tags else {})

    nb = nbformat.v4.new_notebook(cells=[
        cell("md", "# 09 · A test\n\nPoints: 9.1 (2) · 9.2 (1)"),
        cell("code", "import numpy as np\n\nimport rcm_edu\nfrom rcm_edu import exercises"),
        cell("code", OWN_FK, ["solution"]),
        cell("code", "exercises.check_fk(my_fk)", ["points-2"]),
        cell("code", "# NBVAL_IGNORE_OUTPUT\n# (why)\nprint('not compared')"),
        cell("code", PACKAGE_IK, ["solution"]),
        cell("code", "from rcm_edu import exercises\n\nexercises.check_ik(my_ik)\n### BEGIN HIDDEN TESTS\n"
                     "assert my_ik([0.0, 0.0, 0.2], 0.3).shape == (3,)\n### END HIDDEN TESTS", ["points-1"]),
        cell("md", "The end."),
    ])
    return json.loads(nbformat.writes(nb))


def run_cells(cells, replace: dict[str, str] | None = None) -> dict:
    """Run the code cells in one namespace, an answer cell's source replaced where ``replace`` names its grade_id;
    returns the AssertionError message (or None) of each graded cell."""
    namespace, failures = {}, {}
    for cell in cells:
        meta = cell["metadata"]["nbgrader"]
        if cell["cell_type"] != "code":
            continue
        source = (replace or {}).get(meta["grade_id"], cell["source"])
        try:
            exec(compile(source, meta["grade_id"], "exec"), namespace)
        except AssertionError as exc:
            failures[meta["grade_id"]] = str(exc)
            continue
        if meta["grade"]:
            failures[meta["grade_id"]] = None
    return failures


def test_the_nbgrader_source_has_answer_cells_autograder_cells_and_locked_cells():
    converted = nbgrader_notebook(course_notebook(), "09_test")["cells"]
    meta = [c["metadata"]["nbgrader"] for c in converted]
    assert all(m["schema_version"] == 3 for m in meta)
    assert [m["grade_id"] for m in meta if m["solution"]] == ["answer-my_fk", "answer-my_ik"]
    assert [(m["grade_id"], m["points"]) for m in meta if m["grade"]] == [("check_fk", 2), ("check_ik", 1)]
    assert all(m["locked"] for m in meta if not m["solution"]) and not any(m["locked"] for m in meta if m["solution"])
    assert len({m["grade_id"] for m in meta}) == len(meta)
    fk_test = converted[3]["source"]
    assert fk_test.startswith("outcome = exercises.check_fk(my_fk)\nassert outcome.ok, outcome.message\n")
    hidden = fk_test.split("### BEGIN HIDDEN TESTS\n")[1].split("### END HIDDEN TESTS")[0]
    assert "check_fk(my_fk, n=1000)" in hidden and "package_functions_used(my_fk) == ()" in hidden
    ik_hidden = converted[6]["source"].split("### BEGIN HIDDEN TESTS")[1]
    assert "check_ik(my_ik, n=2000)" in ik_hidden and "package_functions_used" not in ik_hidden
    assert "assert my_ik([0.0, 0.0, 0.2], 0.3).shape == (3,)" in ik_hidden  # the notebook's own hidden test kept
    assert converted[4]["source"] == "print('not compared')"


def test_the_nbgrader_sources_grade_ids_stay_when_cells_are_added():
    nb = course_notebook()
    before = [c["metadata"]["nbgrader"]["grade_id"] for c in nbgrader_notebook(nb)["cells"]]
    nb["cells"].insert(2, json.loads(nbformat.writes(nbformat.v4.new_notebook(
        cells=[nbformat.v4.new_markdown_cell("A new paragraph.")])))["cells"][0])
    after = [c["metadata"]["nbgrader"]["grade_id"] for c in nbgrader_notebook(nb)["cells"]]
    assert after[:2] + after[3:] == before and after[2] not in before


def test_the_autograder_cells_pass_the_right_answers_and_fail_wrong_and_borrowed_ones():
    cells = nbgrader_notebook(course_notebook())["cells"]
    assert run_cells(cells) == {"check_fk": None, "check_ik": None}
    seed = OWN_FK.replace("[0, 0, 1, 0], [-s2", "[0, 0, 2, 0], [-s1")  # the seed's A_B T as printed
    assert run_cells(cells, {"answer-my_fk": seed})["check_fk"].startswith("FAIL check_fk:")
    borrowed = "def my_fk(q, l1):\n    return rcm_edu.fk(q, rcm_edu.RCMParams(l1=l1))"
    assert run_cells(cells, {"answer-my_fk": borrowed}) == {
        "check_fk": "my_fk calls rcm_edu's ('rcm_edu',): write it yourself", "check_ik": None}
    # The visible part alone passes the borrowed answer: only the hidden test catches it.
    visible = [{**c, "source": c["source"].split("### BEGIN HIDDEN TESTS")[0]} for c in cells]
    assert run_cells(visible, {"answer-my_fk": borrowed})["check_fk"] is None
    # An exercise whose instructor's answer uses rcm_edu (planning with its IK, say) grades what the answer
    # achieves only: the student's may call the package too.
    assert run_cells(cells, {"answer-my_ik": "from rcm_edu import ik\n\n\ndef my_ik(p, l1):\n"
                                             "    return ik(p, rcm_edu.RCMParams(l1=l1))"})["check_ik"] is None


def test_the_nbgrader_source_refuses_a_points_cell_that_is_not_a_checker_call():
    nb = course_notebook()
    nb["cells"][3]["source"] = "result = exercises.check_fk(my_fk)\nprint(result)"
    with pytest.raises(InputError, match="one check_\\*\\(\\) call"):
        nbgrader_notebook(nb)


def test_the_command_line_writes_the_nbgrader_source_of_the_graded_notebooks_only(tmp_path, capsys):
    from rcm_edu.cli import main

    notebooks = tmp_path / "notebooks"
    notebooks.mkdir()
    nb = course_notebook()
    (notebooks / "09_test.ipynb").write_text(json.dumps(nb))
    (notebooks / "10_ungraded.ipynb").write_text(json.dumps(load(NOTEBOOK_DIR / "01_fk.ipynb") | {"cells": []}))
    course = tmp_path / "course"
    assert main(["nbgrader-source", str(course), "--notebooks", str(notebooks)]) == 0
    assert sorted(p.relative_to(course).as_posix() for p in course.rglob("*") if p.is_file()) == [
        "nbgrader_config.py", "source/09_test/09_test.ipynb"]
    written = load(course / "source" / "09_test" / "09_test.ipynb")
    assert written == nbgrader_notebook(nb)
    nbformat.validate(nbformat.from_dict(written))
    wrong = nb | {"cells": [nb["cells"][0] | {"source": "# 09\n\nPoints: 9.1 (2) · 9.2 (2)"}, *nb["cells"][1:]]}
    (notebooks / "09_test.ipynb").write_text(json.dumps(wrong))
    capsys.readouterr()
    assert main(["nbgrader-source", str(course), "--notebooks", str(notebooks)]) == 2
    assert "09_test.ipynb: the first markdown cell states the points" in capsys.readouterr().out
    (notebooks / "09_test.ipynb").unlink()
    assert main(["nbgrader-source", str(course), "--notebooks", str(notebooks)]) == 2
    assert "no graded notebook" in capsys.readouterr().out
