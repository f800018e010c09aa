"""Course plumbing: the test-mode flag the notebooks read, and the student version of the notebooks.

A committed notebook holds no widget state: a widget shows only once its cell has run, and a
picture attached to the markdown cell above it shows what it will look like
(``scripts/widget_pictures.py``). The student version drops widget state too.

Exercise cells carry the cell tag ``solution`` and hold the answer between the lines
``# BEGIN SOLUTION`` and ``# END SOLUTION``. The student version keeps everything else and
puts ``raise NotImplementedError`` in place of each answer; the checkers in
:mod:`rcm_edu.exercises` report a function that raises instead of raising themselves, so a
student notebook runs from top to bottom and shows which exercises are still open. It also
drops the test suite's scaffolding: each ``# NBVAL_IGNORE_OUTPUT`` line with the reason line after
it, and any ``### BEGIN HIDDEN TESTS`` ... ``### END HIDDEN TESTS`` block.

The same notebooks are the instructor's nbgrader source (:func:`nbgrader_notebook`,
:func:`write_nbgrader_source`, ``make release``): the cell right after an answer that holds only
imports and one ``check_*`` call, tagged ``points-N``, becomes a locked autograder cell worth N
points (``assert outcome.ok``, then hidden tests: more cases where the checker counts them, and
that the answer does not hand its work to rcm_edu); every other cell is locked. The notebook's
first markdown cell states the points per exercise (``Points: 1.1 (2) · 1.2 (3)``). This module
does not import nbgrader: the student's install has none.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import os
import re
import shutil
from pathlib import Path

from .errors import InputError

#: Environment variable that tells notebooks they run under the test suite (nbval).
TEST_MODE_VARIABLE = "RCM_EDU_TEST_MODE"
SOLUTION_TAG = "solution"
_BLOCK = re.compile(
    r"^(?P<indent>[ \t]*)# BEGIN SOLUTION[ \t]*\r?\n.*?^[ \t]*# END SOLUTION[ \t]*(\r?\n|$)", re.M | re.S
)
_HIDDEN = re.compile(
    r"^[ \t]*### BEGIN HIDDEN TESTS[ \t]*\r?\n.*?^[ \t]*### END HIDDEN TESTS[ \t]*(\r?\n|$)", re.M | re.S
)
#: nbval's marker: the cell's output is not compared (alone on its line; the next line, a comment, says why).
IGNORE_OUTPUT = "# NBVAL_IGNORE_OUTPUT"
_POINTS_TAG = re.compile(r"^points-(\d+)$")
#: The line of a notebook's first markdown cell that states the points, ``Points: 1.1 (2) · 1.2 (3)``.
_POINTS_LINE = re.compile(r"^[*_ ]*Points[*_ ]*:[*_ ]*(?P<items>.*)$", re.M)
_POINTS_ITEM = re.compile(r"(?P<label>[\w.]+)\s*\((?P<points>\d+)\)")
#: A markdown heading that opens an exercise, ``### Exercise 2.1 — the IK in numpy``.
_EXERCISE_HEADING = re.compile(r"^#+.*?\bExercise (?P<label>\w+\.\w+)", re.M | re.I)
#: A checker's parameters that count its cases (the hidden tests multiply them) and that seed them (changed).
_COUNT_PARAMETER = re.compile(r"^(n|n_\w+|per_\w+)$")
HIDDEN_FACTOR = 5
SEED_OFFSET = 1000


def in_test_mode() -> bool:
    """True when the notebook runs under the test suite (``conftest.py`` sets the variable).

    Notebooks use it to skip only what cannot run headless (waiting for a browser, endless
    live loops); every number a compared output shows is computed the same way either way.
    """
    return os.environ.get(TEST_MODE_VARIABLE) == "1"


def close_when_testing(*things) -> None:
    """Close each of ``things`` (apps, teleops, viewers, sims: anything with ``close()``) under the test suite only.

    A notebook's last cell calls it on its live widgets: under nbval nobody drives them, so they
    and their servers are freed; for a student (and "Run All Cells") they stay live, and the text
    says how to free them by hand (``app.close()``; shutting the kernel down does it too).
    It returns None, so a cell that ends with it shows no result.
    """
    if in_test_mode():
        for thing in things:
            thing.close()


def strip_solutions(source: str) -> str:
    """Replace every ``# BEGIN SOLUTION`` ... ``# END SOLUTION`` block by ``raise NotImplementedError``.

    >>> print(strip_solutions("def f(x):\\n    # BEGIN SOLUTION\\n    return 2 * x\\n    # END SOLUTION\\n"))
    def f(x):
        raise NotImplementedError("your code here")
    <BLANKLINE>
    """
    return _BLOCK.sub(lambda m: f'{m["indent"]}raise NotImplementedError("your code here")\n', source)


def cell_source(cell: dict) -> str:
    """A cell's source as one string (nbformat allows a list of lines)."""
    return "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]


def strip_ignore_output(source: str) -> str:
    """Drop each ``# NBVAL_IGNORE_OUTPUT`` line and the comment after it that says why (scaffolding of the tests).

    >>> print(strip_ignore_output("# NBVAL_IGNORE_OUTPUT\\n# (a live widget)\\n# The 3-D view\\nviewer.cell()"))
    # The 3-D view
    viewer.cell()
    """
    lines = source.splitlines(keepends=True)
    kept, i = [], 0
    while i < len(lines):
        if lines[i].strip() == IGNORE_OUTPUT:
            i += 2 if i + 1 < len(lines) and lines[i + 1].lstrip().startswith("#") else 1
            continue
        kept.append(lines[i])
        i += 1
    return "".join(kept).lstrip("\n")


def strip_hidden_tests(source: str) -> str:
    """Drop every ``### BEGIN HIDDEN TESTS`` ... ``### END HIDDEN TESTS`` block (nbgrader's hidden test cases).

    >>> strip_hidden_tests("assert f(1) == 2\\n### BEGIN HIDDEN TESTS\\nassert f(5) == 10\\n### END HIDDEN TESTS\\n")
    'assert f(1) == 2\\n'
    """
    return _HIDDEN.sub("", source)


def student_notebook(notebook: dict) -> dict:
    """The student version of a notebook (nbformat JSON as a dict): answers removed, outputs and widget state cleared,
    the test scaffolding (``# NBVAL_IGNORE_OUTPUT`` and its reason, hidden tests) dropped.

    Markdown cells are kept as they are, with their attachments (the pictures of the widgets).
    """
    cells = []
    for cell in notebook["cells"]:
        cell = dict(cell)
        if cell["cell_type"] == "code":
            source = strip_hidden_tests(strip_ignore_output(cell_source(cell)))
            if SOLUTION_TAG in cell.get("metadata", {}).get("tags", []):
                source = strip_solutions(source)
            cell.update(source=source, outputs=[], execution_count=None)
        cells.append(cell)
    metadata = {key: value for key, value in notebook.get("metadata", {}).items() if key != "widgets"}
    return {**notebook, "metadata": metadata, "cells": cells}


def write_student_version(source_dir: Path, out_dir: Path, overwrite: bool = False) -> dict[Path, bool]:
    """Write the student version of every ``*.ipynb`` in ``source_dir`` into ``out_dir``.

    A notebook already in ``out_dir`` is the student's own work: it is kept unless
    ``overwrite``. Returns each target path with True where it was written, False where kept.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {}
    for path in sorted(Path(source_dir).glob("*.ipynb")):
        target = out_dir / path.name
        if target.exists() and not overwrite:
            written[target] = False
            continue
        notebook = json.loads(path.read_text(encoding="utf-8"))
        target.write_text(json.dumps(student_notebook(notebook), indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
        written[target] = True
    return written


# --- The nbgrader source ------------------------------------------------------------------------------------------


def cell_points(cell: dict) -> int | None:
    """The points of a check cell (its tag ``points-N``), None for a cell without one."""
    points = [int(m[1]) for tag in cell.get("metadata", {}).get("tags", []) if (m := _POINTS_TAG.match(tag))]
    if len(points) > 1:
        raise InputError(f"a cell carries {len(points)} points tags ({points}), one at most:\n{cell_source(cell)}")
    return points[0] if points else None


def stated_points(notebook: dict) -> list[tuple[str, int]] | None:
    """The points per exercise that the notebook's first markdown cell states (its line ``Points: 1.1 (2) · ...``).

    None when the first markdown cell has no such line.

    >>> stated_points({"cells": [{"cell_type": "markdown", "source": "# 01\\nPoints: 1.1 (2) · 1.2 (3)"}]})
    [('1.1', 2), ('1.2', 3)]
    """
    first = next((c for c in notebook["cells"] if c["cell_type"] == "markdown"), None)
    match = first and _POINTS_LINE.search(cell_source(first))
    if not match:
        return None
    return [(m["label"], int(m["points"])) for m in _POINTS_ITEM.finditer(match["items"])]


def graded_points(notebook: dict) -> list[tuple[str | None, int]]:
    """Each ``points-N`` cell's exercise (the last ``Exercise X.Y`` heading above it, None before any) and points."""
    label, graded = None, []
    for cell in notebook["cells"]:
        if cell["cell_type"] == "markdown":
            label = ([m["label"] for m in _EXERCISE_HEADING.finditer(cell_source(cell))] or [label])[-1]
        elif (points := cell_points(cell)) is not None:
            graded.append((label, points))
    return graded


def points_disagreement(notebook: dict) -> str | None:
    """Why the points the first markdown cell states are not those the ``points-N`` cells carry, or None if they are.

    Matched by exercise where every check cell sits under its own ``Exercise X.Y`` heading (the exercises may come in
    another order than their numbers), else in order.
    """
    stated, graded = stated_points(notebook), graded_points(notebook)
    if stated is None:
        return None if not graded else (f"the points-N cells carry {graded}, the first markdown cell states none "
                                        "(a line `Points: 1.1 (2) · 1.2 (3)`)")
    labels = [label for label, _ in graded]
    by_label = None not in labels and len(set(labels)) == len(labels)
    if (sorted(stated) == sorted(graded)) if by_label else ([n for _, n in stated] == [n for _, n in graded]):
        return None
    return f"the first markdown cell states the points {stated}, the points-N cells under their exercises {graded}"


def _checker_call(source: str) -> ast.Call | None:
    """The ``module.check_something(...)`` call of a cell that holds imports and that call only, else None."""
    try:
        body = ast.parse(source).body
    except SyntaxError:
        return None
    *before, last = body or [None]
    if not all(isinstance(s, ast.Import | ast.ImportFrom) for s in before):
        return None
    if not isinstance(last, ast.Expr) or not isinstance(last.value, ast.Call):
        return None
    func = last.value.func
    return last.value if isinstance(func, ast.Attribute) and func.attr.startswith("check_") else None


def is_checker_call(source: str) -> bool:
    r"""Whether a cell is imports, then one call of a checker (``module.check_something(...)``).

    >>> is_checker_call("import rcm_edu\nexercises.check_ik(my_ik)"), is_checker_call("cal.check_pivot(f)")
    (True, True)
    >>> is_checker_call("exercises.check_ik(my_ik)\nq = my_ik(p)"), is_checker_call("my_ik(p)")
    (False, False)
    """
    return _checker_call(strip_hidden_tests(source)) is not None


def defined_names(source: str) -> set[str]:
    """Names a cell binds at top level (functions, classes, assignments, imports).

    >>> sorted(defined_names("import numpy as np\\ndef f(x):\\n    y = x\\n    return y\\nk = 2"))
    ['f', 'k', 'np']
    """
    names = set()
    for node in ast.parse(source).body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        else:
            names.update(n.id for n in ast.walk(node) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store))
    return names


def _package_bindings(sources: list[str]) -> dict[str, str]:
    """The names the notebook binds to rcm_edu: its modules by import (name -> module path), and ``exercises.adopt``'s
    results (name -> "") which are the package's answer until the student's passes."""
    bound = {}
    for source in sources:
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.split(".")[0] == "rcm_edu":
                        bound[a.asname or "rcm_edu"] = a.name if a.asname else "rcm_edu"
            elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "rcm_edu" and not node.level:
                for a in node.names:
                    bound[a.asname or a.name] = f"{node.module}.{a.name}"
            elif (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call)
                  and isinstance(node.value.func, ast.Attribute) and node.value.func.attr == "adopt"):
                bound.update((t.id, "") for t in node.targets if isinstance(t, ast.Name))
    return bound


def _resolve_checker(call: ast.Call, bindings: dict[str, str], where: str):
    """The checker function a check cell calls (``exercises.check_fk`` -> rcm_edu.exercises.check_fk)."""
    first, *rest = ast.unparse(call.func.value).split(".")  # exercises, cal, rcm_edu.exercises, ...
    path = ".".join([bindings.get(first, ""), *rest])
    try:
        return getattr(importlib.import_module(path), call.func.attr)
    except (ImportError, AttributeError, ValueError) as exc:
        raise InputError(f"{where}: cannot find the checker {ast.unparse(call.func)} through the notebook's imports "
                         f"of rcm_edu ({exc})") from None


def hidden_keywords(checker, given: dict | None = None) -> dict[str, int]:
    """The keyword arguments with which a graded cell's hidden part runs ``checker`` again: HIDDEN_FACTOR times each
    count of cases it takes (``n``, ``n_*``, ``per_*``) and another ``seed``; ``given`` holds the values the visible
    call passes (else the defaults count). Empty when the checker takes neither.

    >>> from rcm_edu.exercises import check_fk, check_intrinsics
    >>> hidden_keywords(check_fk), hidden_keywords(check_fk, {"n": 10}), hidden_keywords(check_intrinsics)
    ({'n': 1000}, {'n': 50}, {})
    """
    given, out = given or {}, {}
    for name, parameter in list(inspect.signature(checker).parameters.items())[1:]:
        value = given.get(name, parameter.default)
        if not isinstance(value, int) or isinstance(value, bool):
            continue
        if _COUNT_PARAMETER.match(name):
            out[name] = HIDDEN_FACTOR * value
        elif name == "seed":
            out[name] = value + SEED_OFFSET
    return out


def _more_cases(call: ast.Call, checker) -> str | None:
    """The same checker call with :func:`hidden_keywords`, or None if the checker takes no count and no seed."""
    given = {k.arg: k.value.value for k in call.keywords if isinstance(k.value, ast.Constant)}
    more = hidden_keywords(checker, given)
    if not more:
        return None
    keywords = {k.arg: k.value for k in call.keywords} | {name: ast.Constant(v) for name, v in more.items()}
    return ast.unparse(ast.Call(call.func, call.args, [ast.keyword(k, v) for k, v in keywords.items()]))


def _package_names_used(source: str, bindings: dict[str, str]) -> set[str]:
    """The names bound to rcm_edu (``bindings``) that a cell's code refers to, as a name or an attribute."""
    tree = ast.parse(source)
    referred = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    referred |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    return referred & set(bindings)


#: The name a graded cell binds to the checker's result (no course notebook uses it for anything else).
GRADED_RESULT = "outcome"


def _autograder_source(source: str, answers: dict[str, str], bindings: dict[str, str], where: str) -> tuple[str, str]:
    """A check cell's source for nbgrader (the call asserted, then the hidden tests, kept and added) and the checker's
    name."""
    visible = strip_hidden_tests(source)
    call = _checker_call(visible)
    if call is None:
        raise InputError(f"{where}: a points-N cell holds imports and one check_*() call, nothing else:\n{source}")
    body = ast.parse(visible).body
    lines = [ast.get_source_segment(visible, s) for s in body[:-1]]
    lines += [""] if lines else []
    lines += [f"{GRADED_RESULT} = {ast.get_source_segment(visible, call)}",
              f"assert {GRADED_RESULT}.ok, {GRADED_RESULT}.message"]
    hidden = [block.strip("\n").splitlines()[1:-1] for block in (m[0] for m in _HIDDEN.finditer(source))]
    hidden = [line for block in hidden for line in block]
    more = _more_cases(call, _resolve_checker(call, bindings, where))
    if more:
        hidden += [f"{GRADED_RESULT} = {more}", f"assert {GRADED_RESULT}.ok, {GRADED_RESULT}.message"]
    fn = call.args[0].id if call.args and isinstance(call.args[0], ast.Name) else None
    if fn in answers and not _package_names_used(answers[fn], bindings):
        used = f"exercises.package_functions_used({fn})"
        hidden = ["from rcm_edu import exercises", *hidden,
                  f'assert {used} == (), f"{fn} calls rcm_edu\'s {{{used}}}: write it yourself"']
    if hidden:
        lines += ["### BEGIN HIDDEN TESTS", *hidden, "### END HIDDEN TESTS"]
    return "\n".join(lines), call.func.attr


def _nbgrader_metadata(grade_id: str, points: int | None = None, solution: bool = False) -> dict:
    meta = {"grade": points is not None, "solution": solution, "locked": not solution, "task": False,
            "grade_id": grade_id, "schema_version": 3}
    if points is not None:
        meta["points"] = points
    return meta


def nbgrader_notebook(notebook: dict, name: str = "notebook") -> dict:
    """The nbgrader source of a course notebook (nbformat JSON as a dict); ``name`` says where in messages.

    - a ``solution`` cell becomes an answer cell (grade_id ``answer-<the function it defines>``);
    - a ``points-N`` cell (imports and one ``check_*`` call) becomes a locked autograder cell worth N points
      (grade_id the checker's name): the call bound to ``outcome`` and asserted, then between
      ``### BEGIN HIDDEN TESTS`` and ``### END HIDDEN TESTS`` the checker again with 5 times its cases and another
      seed where it takes them, and, where the instructor's answer uses nothing of rcm_edu, that the student's does
      not either (``exercises.package_functions_used(answer) == ()``: the answer must be the student's own);
    - every other cell is locked (grade_id ``cell-<its id>``).

    Outputs and widget state are cleared and ``# NBVAL_IGNORE_OUTPUT`` lines dropped. A notebook whose first
    markdown cell states other points than its tags carry is refused (:class:`~rcm_edu.errors.InputError`).
    """
    cells = notebook["cells"]
    disagreement = points_disagreement(notebook)
    if disagreement:
        raise InputError(f"{name}: {disagreement}: make them agree")
    sources = [cell_source(c) for c in cells]
    code = [s for c, s in zip(cells, sources, strict=True) if c["cell_type"] == "code"]
    if any(GRADED_RESULT in defined_names(s) for s in code):
        raise InputError(f"{name}: a cell binds {GRADED_RESULT!r}, the name graded cells give the checker's result")
    bindings = _package_bindings(code)
    answers, grade_ids, converted = {}, set(), []
    for index, (cell, source) in enumerate(zip(cells, sources, strict=True)):
        cell = {key: value for key, value in cell.items() if key not in ("outputs", "execution_count")}
        where = f"{name} cell {index}"
        points = cell_points(cell)
        if cell["cell_type"] == "code":
            source = strip_ignore_output(source)
            cell.update(outputs=[], execution_count=None)
        if SOLUTION_TAG in cell.get("metadata", {}).get("tags", []):
            defined = ast.parse(source).body
            functions = [n.name for n in defined if isinstance(n, ast.FunctionDef)] or sorted(defined_names(source))
            answers.update(dict.fromkeys(defined_names(source), source))
            grade_id, meta = f"answer-{functions[0] if functions else index}", {"solution": True}
        elif points is not None:
            source, grade_id = _autograder_source(source, answers, bindings, where)
            meta = {"points": points}
        else:
            grade_id, meta = f"cell-{cell.get('id', index)}", {}
        unique, n = grade_id, 1
        while unique in grade_ids:
            n += 1
            unique = f"{grade_id}-{n}"
        grade_ids.add(unique)
        metadata = {**cell.get("metadata", {}), "nbgrader": _nbgrader_metadata(unique, **meta)}
        converted.append({**cell, "source": source, "metadata": metadata})
    metadata = {key: value for key, value in notebook.get("metadata", {}).items() if key != "widgets"}
    return {**notebook, "metadata": metadata, "cells": converted}


def graded_notebooks(source_dir: Path) -> list[Path]:
    """The notebooks of ``source_dir`` with at least one graded exercise (a ``points-N`` cell), sorted."""
    return [path for path in sorted(Path(source_dir).glob("*.ipynb"))
            if any(cell_points(c) is not None for c in json.loads(path.read_text(encoding="utf-8"))["cells"])]


def write_nbgrader_source(source_dir: Path, course_dir: Path) -> dict[str, Path]:
    """Write the nbgrader source of every graded notebook of ``source_dir`` into the course directory ``course_dir``.

    One assignment per notebook, named after it (``01_fk.ipynb`` -> ``source/01_fk/01_fk.ipynb``); an assignment's
    folder is replaced. Returns each assignment's name and the notebook written.
    """
    written = {}
    for path in graded_notebooks(source_dir):
        notebook = nbgrader_notebook(json.loads(path.read_text(encoding="utf-8")), name=path.name)
        folder = Path(course_dir) / "source" / path.stem
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        target = folder / path.name
        target.write_text(json.dumps(notebook, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
        written[path.stem] = target
    return written
