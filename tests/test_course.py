"""The student version of the notebooks and the exercises they hold."""

import ast
import json
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from rcm_edu.course import SOLUTION_TAG, close_when_testing, student_notebook, write_student_version

NOTEBOOK_DIR = Path(__file__).parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))


def load(path):
    return json.loads(path.read_text())


def solution_cells(nb):
    return [c for c in nb["cells"] if SOLUTION_TAG in c.get("metadata", {}).get("tags", [])]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_notebook_has_exercises_whose_answers_the_student_version_removes(path):
    nb = load(path)
    answers = solution_cells(nb)
    assert 2 <= len(answers) <= 4, f"{path.name}: {len(answers)} exercise cells"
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


# 03 and 06 also run to the end (checked once: 28 s and 23 s on 2 busy cores); the test below guards them cheaply.
@pytest.mark.parametrize("name", ["01_fk.ipynb", "02_ik.ipynb", "05_control.ipynb"])
def test_student_version_runs_to_the_end_and_reports_each_open_exercise(tmp_path, name):
    write_student_version(NOTEBOOK_DIR, tmp_path)
    path = tmp_path / name
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    reports = [o.get("data", {}).get("text/plain", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    open_exercises = [r for r in reports if r.startswith("FAIL check_") and "not implemented yet" in r]
    assert len(open_exercises) == len(solution_cells(load(path)))


def test_student_version_keeps_a_students_edited_notebook_unless_forced(tmp_path):
    first = write_student_version(NOTEBOOK_DIR, tmp_path)
    assert all(first.values()) and len(first) == len(NOTEBOOKS)
    mine = tmp_path / NOTEBOOKS[0].name
    mine.write_text("my work")
    again = write_student_version(NOTEBOOK_DIR, tmp_path)
    assert not any(again.values()) and mine.read_text() == "my work"
    forced = write_student_version(NOTEBOOK_DIR, tmp_path, overwrite=True)
    assert all(forced.values()) and mine.read_text() != "my work"


def top_level_names(source):
    """Names a cell binds at top level (functions, classes, assignments, imports)."""
    names = set()
    for node in ast.parse(source).body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        else:
            names.update(n.id for n in ast.walk(node) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store))
    return names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_only_checker_calls_use_what_an_answer_defines(path):
    # In the student version an answer cell defines a function that raises; a later cell that used the
    # function (or anything else the cell binds) would crash the notebook before the next exercise.
    cells = [c for c in load(path)["cells"] if c["cell_type"] == "code"]
    sources = ["".join(c["source"]) for c in cells]
    for i, cell in enumerate(cells):
        if SOLUTION_TAG not in cell.get("metadata", {}).get("tags", []):
            continue
        defined = top_level_names(sources[i])
        assert defined, f"{path.name}: an exercise cell defines nothing"
        for later in sources[i + 1:]:
            used = {n.id for n in ast.walk(ast.parse(later)) if isinstance(n, ast.Name)} & defined
            if used:
                assert is_checker_call(later), (
                    f"{path.name}: a cell other than the checker call uses {sorted(used)}:\n{later}")


def is_checker_call(source: str) -> bool:
    r"""Whether a cell is imports, then one call of a checker (``module.check_something(...)``).

    >>> is_checker_call("import rcm_edu\nexercises.check_ik(my_ik)"), is_checker_call("cal.check_pivot(f)")
    (True, True)
    >>> is_checker_call("exercises.check_ik(my_ik)\nq = my_ik(p)"), is_checker_call("my_ik(p)")
    (False, False)
    """
    *before, last = ast.parse(source).body or [None]
    if not all(isinstance(s, (ast.Import, ast.ImportFrom)) for s in before):
        return False
    if not isinstance(last, ast.Expr) or not isinstance(last.value, ast.Call):
        return False
    func = last.value.func
    return isinstance(func, ast.Attribute) and func.attr.startswith("check_")


def test_solution_markers_with_trailing_spaces_or_crlf_are_stripped_too():
    from rcm_edu.course import strip_solutions

    source = "def f():\r\n    # BEGIN SOLUTION  \r\n    return 42\r\n    # END SOLUTION \r\n"
    stripped = strip_solutions(source)
    assert "42" not in stripped and 'raise NotImplementedError("your code here")' in stripped
