"""Course plumbing: the test-mode flag the notebooks read, and the student version of the notebooks.

A committed notebook holds no widget state: a widget shows only once its cell has run, and a
picture attached to the markdown cell above it shows what it will look like
(``scripts/widget_pictures.py``). The student version drops widget state too.

Exercise cells carry the cell tag ``solution`` and hold the answer between the lines
``# BEGIN SOLUTION`` and ``# END SOLUTION``. The student version keeps everything else and
puts ``raise NotImplementedError`` in place of each answer; the checkers in
:mod:`rcm_edu.exercises` report a function that raises instead of raising themselves, so a
student notebook runs from top to bottom and shows which exercises are still open.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

#: Environment variable that tells notebooks they run under the test suite (nbval).
TEST_MODE_VARIABLE = "RCM_EDU_TEST_MODE"
SOLUTION_TAG = "solution"
_BLOCK = re.compile(
    r"^(?P<indent>[ \t]*)# BEGIN SOLUTION[ \t]*\r?\n.*?^[ \t]*# END SOLUTION[ \t]*(\r?\n|$)", re.M | re.S
)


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


def student_notebook(notebook: dict) -> dict:
    """The student version of a notebook (nbformat JSON as a dict): answers removed, outputs and widget state cleared.

    Markdown cells are kept as they are, with their attachments (the pictures of the widgets).
    """
    cells = []
    for cell in notebook["cells"]:
        cell = dict(cell)
        if cell["cell_type"] == "code":
            source = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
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
