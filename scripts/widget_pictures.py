"""Take the pictures of the live widgets that the notebooks show in their markdown, in a real JupyterLab.

    .venv/bin/python scripts/widget_pictures.py                          # every notebook with picture cells
    .venv/bin/python scripts/widget_pictures.py notebooks/04_sim_click.ipynb

A committed notebook holds no widget state (scripts/execute_notebooks.py strips it), so a live
widget shows only once its cell has run. Above each one a *picture cell* shows what it will
look like: a markdown cell that displays an attachment named ``live-*.jpg``. Its picture is the
output of the next code cell, as a student sees it right after running the cells from the top
down to that one.

This script copies each notebook into a temporary folder, opens it in JupyterLab (started here
on 127.0.0.1, a free port, a token; headless Debian Chromium through Playwright, the helpers of
tests/browser.py), runs its cells one by one, and after each code cell under a picture cell
waits for the output to settle (images loaded, the 3-D views painted), screenshots it, scales
it to at most WIDTH CSS px and stores it as a JPEG attachment of the picture cell in the
notebook under notebooks/. Nothing else in the notebook changes, so it needs no re-execution.
"""

from __future__ import annotations

import argparse
import base64
import io
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from PIL import Image, ImageChops

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from browser import browser_page, lab_server, open_in_lab, require_chromium, run_cell_in_lab, wait_for  # noqa: E402

#: A picture cell's reference to its attachment.
PICTURE = re.compile(r"\(attachment:(live-[\w-]+\.jpg)\)")
#: The stored pictures' width at most, px, and their JPEG quality: tens of KB each.
WIDTH, QUALITY = 720, 80
VIEWPORT = (1400, 1800)  # tall enough for the tallest output (the app with its teleop panel)
#: How long three.js gets to draw a meshcat view once its canvas exists, s (a picture, not a test).
DRAW_TIME = 4.0


def picture_cells(notebook) -> dict[int, tuple[int, str]]:
    """``{code cell index: (picture cell index, attachment name)}`` for every picture cell of ``notebook``."""
    found = {}
    for i, cell in enumerate(notebook.cells):
        match = PICTURE.search(cell.source) if cell.cell_type == "markdown" else None
        if match is None:
            continue
        target = next((k for k in range(i + 1, len(notebook.cells)) if notebook.cells[k].cell_type == "code"), None)
        if target is None:
            raise SystemExit(f"picture cell {i} ({match[1]}) has no code cell after it")
        found[target] = (i, match[1])
    return found


def settle(page, index: int) -> None:
    """Wait until the output of cell ``index`` has loaded its images, its widget 3-D views have painted the scene
    (``.rcm-edu-view3d[data-painted-seq]``) and its meshcat frames (server mode) have drawn."""
    images = """(i) => [...window.jupyterapp.shell.currentWidget.content.widgets[i].node.querySelectorAll(
                    '.jp-OutputArea img')].every(img => img.complete && img.naturalWidth > 0)"""
    wait_for(lambda: page.evaluate(images, index), timeout=60, message=f"the images of cell {index}")
    views = """(i) => { const out = window.jupyterapp.shell.currentWidget.content.widgets[i].node;
                        const all = out.querySelectorAll('.rcm-edu-view3d');
                        return [all.length, out.querySelectorAll('.rcm-edu-view3d[data-painted-seq]').length]; }"""
    wait_for(lambda: (counts := page.evaluate(views, index))[0] == counts[1], timeout=120,
             message=f"the 3-D views of cell {index} to paint")
    frames = [f for f in page.frames if re.match(r"https?://127\.0\.0\.1:\d+/static/", f.url)]
    for frame in frames:
        wait_for(lambda f=frame: f.evaluate("() => !!document.querySelector('canvas')"), timeout=60,
                 message="a meshcat canvas")
    three_d = frames or page.evaluate(views, index)[0]
    time.sleep(DRAW_TIME if three_d else 1.0)


def shoot(page, index: int) -> bytes:
    """A JPEG of the last output of cell ``index`` (the cell's own, not one nested in a widget), at most
    :data:`WIDTH` px wide."""
    page.evaluate("""(i) => { document.querySelectorAll('[data-rcm-picture]').forEach(e => e.removeAttribute(
                                'data-rcm-picture'));
                            const area = window.jupyterapp.shell.currentWidget.content.widgets[i].outputArea.node;
                            const outs = area.querySelectorAll(':scope > .jp-OutputArea-child > .jp-OutputArea-output');
                            outs[outs.length - 1].setAttribute('data-rcm-picture', '1'); }""", index)
    target = page.locator("[data-rcm-picture]")
    target.scroll_into_view_if_needed()
    page.mouse.move(0, 0)  # no hover highlight in the picture
    image = Image.open(io.BytesIO(target.screenshot())).convert("RGB")
    content = ImageChops.difference(image, Image.new("RGB", image.size, "white")).getbbox()
    if content is not None:  # trim the page's white margins (a widget narrower than the page)
        left, top, right, bottom = content
        image = image.crop((max(left - 8, 0), max(top - 8, 0), min(right + 8, image.width),
                            min(bottom + 8, image.height)))
    if image.width > WIDTH:
        image = image.resize((WIDTH, round(image.height * WIDTH / image.width)), Image.LANCZOS)
    out = io.BytesIO()
    image.save(out, format="JPEG", quality=QUALITY, optimize=True)
    return out.getvalue()


def take_pictures(page, lab_url: str, name: str, notebook) -> dict[int, tuple[str, bytes]]:
    """Run ``name`` cell by cell in Lab; ``{picture cell index: (attachment name, JPEG)}``."""
    wanted = picture_cells(notebook)
    open_in_lab(page, lab_url, name)
    page.evaluate("() => window.jupyterapp.shell.collapseLeft()")  # the notebook as wide as the page
    pictures = {}
    for index in range(max(wanted) + 1):
        run_cell_in_lab(page, index)
        if index in wanted:
            settle(page, index)
            cell, attachment = wanted[index]
            pictures[cell] = (attachment, shoot(page, index))
    page.evaluate("() => window.jupyterapp.shell.currentWidget.sessionContext.shutdown()")
    return pictures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", type=Path, help="default: notebooks/*.ipynb")
    args = parser.parse_args(argv)
    paths = [p.resolve() for p in args.notebooks] or sorted((ROOT / "notebooks").glob("*.ipynb"))
    notebooks = {p: nbformat.read(p, as_version=4) for p in paths}
    notebooks = {p: nb for p, nb in notebooks.items() if picture_cells(nb)}
    require_chromium()
    work = Path(tempfile.mkdtemp(prefix="rcm_edu-pictures-"))
    try:
        for path in notebooks:
            shutil.copy(path, work / path.name)
        with lab_server(work, work) as url, browser_page(viewport=VIEWPORT) as page:
            for path, notebook in notebooks.items():
                start = time.perf_counter()
                for cell, (attachment, jpeg) in take_pictures(page, url, path.name, notebook).items():
                    notebook.cells[cell].attachments = {attachment: {"image/jpeg": base64.b64encode(jpeg).decode()}}
                    print(f"{path.name}: cell {cell} {attachment} {len(jpeg) / 1024:.0f} KB")
                nbformat.write(notebook, path)
                print(f"{path.name}: done in {time.perf_counter() - start:.0f} s", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
