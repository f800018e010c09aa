"""The course's widget policy, on the committed notebooks: no widget state, and a picture above each live widget.

A committed notebook stores no widget state, no widget view and no frame of a loopback server
(``scripts/execute_notebooks.py`` strips them; they are blank or reprs until the cell runs).
Each picture cell (markdown showing ``attachment:live-*.jpg``, taken by
``scripts/widget_pictures.py``) holds its JPEG, small, and the code cell it pictures is one nbval
does not compare. Every code cell that shows a live widget or 3-D view has its picture cell right
above it, and every picture cell pictures such a cell.
"""

import ast
import base64
import io
import json
from pathlib import Path

import nbformat
import pytest
from IPython.core.inputtransformer2 import TransformerManager
from PIL import Image
from project_scripts import script

ROOT = Path(__file__).parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb")) + sorted((ROOT / "apps").glob("*.ipynb"))
MAX_PICTURE_BYTES = 80_000


execute_notebooks = script("execute_notebooks")
widget_pictures = script("widget_pictures")
#: The ipywidgets functions that display a widget wherever they are called.
INTERACT = {"interact", "interact_manual"}


def _is_live(node: ast.expr) -> bool:
    """``x.widget`` (a ClickApp's, a Teleop's) or ``x.cell(...)`` (a Viewer's live 3-D view)."""
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
        return node.func.attr == "cell"
    return isinstance(node, ast.Attribute) and node.attr == "widget"


def _calls(node: ast.expr, names: set[str]) -> bool:
    return isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in names


def shows_a_live_widget(source: str) -> bool:
    """Whether a code cell displays a live widget or 3-D view when it runs (read from its source, since the
    committed output is stripped): its last statement is ``x.widget`` or ``x.cell(...)``, or a top-level
    statement calls ``display`` on one, calls ``interact(...)`` or decorates a function with ``@interact``.

    >>> shows_a_live_widget("app = ClickApp()\\napp.widget"), shows_a_live_widget("display(app.widget)\\nx = 1")
    (True, True)
    >>> shows_a_live_widget("interact(f, x=(0, 1));"), shows_a_live_widget("app.widget\\nx = 1")
    (True, False)
    >>> shows_a_live_widget("viewer.cell(height=380)"), shows_a_live_widget("print(app.widget)")
    (True, False)
    >>> shows_a_live_widget("@interact(x=(0, 1))\\ndef f(x):\\n    print(x)")
    True
    """
    body = ast.parse(TransformerManager().transform_cell(source)).body
    if body and isinstance(body[-1], ast.Expr) and _is_live(body[-1].value):
        return True
    for statement in body:
        if isinstance(statement, ast.Expr) and (_calls(statement.value, INTERACT) or (
                _calls(statement.value, {"display"}) and any(map(_is_live, statement.value.args)))):
            return True
        decorators = getattr(statement, "decorator_list", [])
        if any(isinstance(d, ast.Name) and d.id in INTERACT or _calls(d, INTERACT) for d in decorators):
            return True
    return False


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_no_widget_state_no_widget_view_and_no_live_frame_is_committed(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert "widgets" not in nb["metadata"], f"{path.name} stores widget state"
    for index, cell in enumerate(nb["cells"]):
        for output in cell.get("outputs", []):
            assert not execute_notebooks.shows_a_widget(output), f"{path.name} cell {index}: a widget view"
            assert not execute_notebooks.frames_a_live_server(output), f"{path.name} cell {index}: a loopback frame"


def test_every_picture_cell_holds_a_small_jpeg_above_a_cell_nbval_does_not_compare():
    seen = 0
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        for code, (index, name) in widget_pictures.picture_cells(nb).items():
            jpeg = base64.b64decode(nb.cells[index].attachments[name]["image/jpeg"])
            assert len(jpeg) <= MAX_PICTURE_BYTES, f"{path.name} cell {index}: {name} is {len(jpeg)} bytes"
            image = Image.open(io.BytesIO(jpeg))
            assert image.format == "JPEG" and min(image.size) >= 100
            assert execute_notebooks.ignores_output(nb.cells[code].source), f"{path.name} cell {code}"
            seen += 1
    assert seen >= 8  # 01 and 02: the 3-D view and the sliders; 04: the app twice; 04b: the panel and the app


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_cell_that_shows_a_live_widget_has_its_picture_right_above(path):
    nb = nbformat.read(path, as_version=4)
    live = {i for i, cell in enumerate(nb.cells) if cell.cell_type == "code" and shows_a_live_widget(cell.source)}
    pictured = widget_pictures.picture_cells(nb)
    without = sorted(i for i in live if pictured.get(i, (None,))[0] != i - 1)
    assert not without, f"{path.name}: cells {without} show a live widget without a picture cell right above"
    assert set(pictured) <= live, f"{path.name}: picture cells above cells {sorted(set(pictured) - live)}, which " \
                                  "show no live widget"
