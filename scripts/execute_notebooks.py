"""Execute the course notebooks in place, the one way their stored outputs are made.

    .venv/bin/python scripts/execute_notebooks.py                 # every notebook in notebooks/
    .venv/bin/python scripts/execute_notebooks.py notebooks/03_camera.ipynb

Each notebook runs top to bottom in a fresh kernel of this environment, in its own folder,
with the test-mode flag set as nbval sets it (so the stored outputs are the ones nbval
compares). Then what is volatile or machine-bound is removed before the notebook is written:

- execution timestamps in cell metadata (they change every run);
- the widget state in the notebook's metadata and the widget views in cell outputs: a
  committed notebook holds no widget state (a picture in the markdown above each live widget
  shows what the cell will display). A cell that displays a widget must carry
  ``# NBVAL_IGNORE_OUTPUT`` (alone on its line, as nbval reads it) and the reason on the next line,
  since its stored output is then empty.

Consecutive prints to one stream are merged into one output. Execution counts come out
1, 2, 3, ... since every cell runs once, in order.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from rcm_edu.course import TEST_MODE_VARIABLE

ROOT = Path(__file__).resolve().parent.parent

WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
IGNORE_MARKER = "NBVAL_IGNORE_OUTPUT"
CELL_TIMEOUT_S = 600


def shows_a_widget(output: dict) -> bool:
    """True for a display or result output that is a widget view."""
    return WIDGET_VIEW in output.get("data", {})


def is_marked_ignore_output(source: str) -> bool:
    """True if nbval ignores the cell's output: a comment line that is exactly the marker (nbval 0.11 reads
    ``# NBVAL_IGNORE_OUTPUT: why`` as no marker)."""
    return any(line.strip().lstrip("#").strip() == IGNORE_MARKER for line in source.splitlines())


def coalesce_streams(outputs: list) -> list:
    """Merge consecutive stream outputs of the same name (the kernel may split one print in several)."""
    merged = []
    for output in outputs:
        previous = merged[-1] if merged else None
        if output.output_type == "stream" and previous is not None and previous.output_type == "stream" \
                and previous.name == output.name:
            previous.text += output.text
        else:
            merged.append(output)
    return merged


def strip_volatile(notebook: nbformat.NotebookNode) -> list[str]:
    """Remove timestamps, widget state and widget views in place; return the problems found.

    A problem is a cell whose widget output was removed but which nbval would still compare
    (no ``# NBVAL_IGNORE_OUTPUT`` in its source).
    """
    problems = []
    notebook.metadata.pop("widgets", None)
    for index, cell in enumerate(notebook.cells):
        cell.metadata.pop("execution", None)
        if cell.cell_type != "code":
            continue
        kept = [output for output in cell.outputs if not shows_a_widget(output)]
        if len(kept) != len(cell.outputs) and not is_marked_ignore_output(cell.source):
            problems.append(f"cell {index} displays a widget but has no '# {IGNORE_MARKER}' line (alone on its line, "
                            "the reason on the next)")
        cell.outputs = coalesce_streams(kept)
    return problems


def execute(path: Path) -> list[str]:
    """Execute one notebook in place; return the problems :func:`strip_volatile` found."""
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(
        notebook,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        record_timing=False,
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()
    problems = strip_volatile(notebook)
    nbformat.write(notebook, path)
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", type=Path, help="notebooks to execute (default: notebooks/*.ipynb)")
    args = parser.parse_args(argv)
    paths = args.notebooks or sorted((ROOT / "notebooks").glob("*.ipynb"))
    os.environ[TEST_MODE_VARIABLE] = "1"
    failed = False
    for path in paths:
        start = time.perf_counter()
        problems = execute(path.resolve())
        print(f"{path}: executed in {time.perf_counter() - start:.0f} s", flush=True)
        for problem in problems:
            print(f"  {path}: {problem}", file=sys.stderr)
            failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
