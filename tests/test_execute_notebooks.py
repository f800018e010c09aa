"""What scripts/execute_notebooks.py strips before a notebook is committed: nothing that only lives with the kernel."""

import nbformat
import pytest
from project_scripts import script

execute_notebooks = script("execute_notebooks")

WIDGET = {"output_type": "execute_result", "execution_count": 1, "metadata": {},
          "data": {"application/vnd.jupyter.widget-view+json": {"model_id": "abc", "version_major": 2,
                                                                   "version_minor": 0},
                   "text/plain": "VBox(children=(HTML(value='<b>Click a target…"}}
IFRAME = {"output_type": "execute_result", "execution_count": 2, "metadata": {},
          "data": {"text/html": '\n        <iframe\n            width="100%"\n            height="380"\n'
                                '            src="http://127.0.0.1:7001/static/"\n        ></iframe>\n        ',
                   "text/plain": "<IPython.lib.display.IFrame at 0x7f>"}}
SNAPSHOT = {"output_type": "display_data", "metadata": {},
            "data": {"text/html": '<div><iframe srcdoc="&lt;html&gt;three.js" style="border: 0"></iframe></div>',
                     "text/plain": "<IPython.core.display.HTML object>"}}
PRINT = {"output_type": "stream", "name": "stdout", "text": "tip within 1 mm: True\n"}


def notebook(marker: str):
    return nbformat.from_dict({
        "nbformat": 4, "nbformat_minor": 5,
        "metadata": {"widgets": {"application/vnd.jupyter.widget-state+json": {"state": {}}}},
        "cells": [
            {"cell_type": "code", "id": "a", "metadata": {"execution": {"iopub.execute_input": "2026"}},
             "execution_count": 1, "source": marker + "app.widget", "outputs": [WIDGET]},
            {"cell_type": "code", "id": "b", "metadata": {}, "execution_count": 2,
             "source": marker + "viewer.cell()", "outputs": [IFRAME]},
            {"cell_type": "code", "id": "c", "metadata": {}, "execution_count": 3,
             "source": "viewer.cell(static=True)\nprint('tip within 1 mm: True')", "outputs": [SNAPSHOT, PRINT]},
        ]})


def test_widget_state_widget_views_and_frames_of_loopback_servers_are_stripped_and_the_rest_kept():
    nb = notebook("# NBVAL_IGNORE_OUTPUT\n# (a live view)\n")
    assert execute_notebooks.strip_volatile(nb) == []
    assert "widgets" not in nb.metadata and "execution" not in nb.cells[0].metadata
    assert nb.cells[0].outputs == [] and nb.cells[1].outputs == []
    assert nb.cells[2].outputs == [SNAPSHOT, PRINT]  # a self-contained snapshot and a print stay
    nbformat.validate(nb)


@pytest.mark.parametrize("marker", ["", "# NBVAL_IGNORE_OUTPUT: a live view (nbval does not read this form)\n"])
def test_a_stripped_cell_nbval_would_still_compare_is_reported(marker):
    problems = execute_notebooks.strip_volatile(notebook(marker))
    assert len(problems) == 2 and problems[0].startswith("cell 0 ") and problems[1].startswith("cell 1 ")
    assert all("NBVAL_IGNORE_OUTPUT" in p for p in problems)
