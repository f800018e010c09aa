"""The course's widget policy, on the committed notebooks: no widget state, and a picture above each live widget.

A committed notebook stores no widget state, no widget view and no frame of a loopback server
(``scripts/execute_notebooks.py`` strips them; they are blank or reprs until the cell runs).
Each picture cell (markdown showing ``attachment:live-*.jpg``, taken by
``scripts/widget_pictures.py``) holds its JPEG, small, and the code cell it pictures is one nbval
does not compare.
"""

import base64
import io
import json
from pathlib import Path

import pytest
from PIL import Image
from project_scripts import script

ROOT = Path(__file__).parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb")) + sorted((ROOT / "apps").glob("*.ipynb"))
MAX_PICTURE_BYTES = 80_000


execute_notebooks = script("execute_notebooks")
widget_pictures = script("widget_pictures")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_no_widget_state_no_widget_view_and_no_live_frame_is_committed(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert "widgets" not in nb["metadata"], f"{path.name} stores widget state"
    for index, cell in enumerate(nb["cells"]):
        for output in cell.get("outputs", []):
            assert not execute_notebooks.shows_a_widget(output), f"{path.name} cell {index}: a widget view"
            assert not execute_notebooks.frames_a_live_server(output), f"{path.name} cell {index}: a loopback frame"


def test_every_picture_cell_holds_a_small_jpeg_above_a_cell_nbval_does_not_compare():
    import nbformat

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
