"""The committed notebooks print no rounding noise, and nothing can hide it.

A stored output that prints a number whose digits are set by rounding (a residual of 1e-16, the
float32 noise of the renderer) differs between CPUs and BLAS kernels, so nbval fails on a machine
other than the one that executed the notebook. These tests read the stored outputs (no kernel) and
fail on such a number, naming the notebook, the cell and the line. A printed *measured* number is at
rounding level when

- rule A: its magnitude is 1e-10 or below and it is not zero (double-precision residuals of the
  course's values, 1e-17 to 1e-13, however many digits they are printed with);
- rule B: its magnitude is below 1e-6 and it is printed with two or more significant digits.
  float32 holds about 7 significant digits (eps = 1.2e-7), so float32 noise on values of order 0.01
  to 10 (metres, matrix entries, the depth buffer) lands between 1e-9 and 1e-6: ``8.1e-08`` is one.
  A meaningful quantity that small is printed in scaled units (µm, mm) in this course, so an unscaled
  figure with two digits there is a residual. (A rule on "more digits than float32 holds" would miss
  ``8.1e-08`` and flag honest float64 figures such as ``1108.5125``.)

A printed number is a bound, not a measurement, and passes when it

- equals a numeric literal of its own cell's source (``print(f"... < {1e-12}")``, ``tol = 1e-9``);
- follows a comparison sign or "within" (``< 1e-12 m: True``, ``≤ 5e-13``, ``within 1e-12``: the
  tolerances the package's exercise checkers print).

A one-digit power of ten is no bound by its looks: a residual printed with ``:.0e`` reads ``1e-16``.

Cells marked ``# NBVAL_IGNORE_OUTPUT`` are scanned too: their stored output is what a student reads.
Each such marker stands alone on its line (nbval reads nothing else as the marker: which lines are
markers is nbval's own reader's answer, through ``scripts/execute_notebooks.py``) and the comment
line after it says why the output is not compared.
"""

from __future__ import annotations

import configparser
import json
import re
from dataclasses import dataclass
from pathlib import Path

import pytest
from project_scripts import script

ignores_output = script("execute_notebooks").ignores_output

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb")) + sorted((ROOT / "apps").rglob("*.ipynb"))
FIXTURE = Path(__file__).parent / "fixtures" / "noise.ipynb"
SANITIZE_FILE = ROOT / "notebooks" / "nbval_sanitize.cfg"

ROUNDING_LEVEL = 1e-10
FLOAT32_NOISE_LEVEL = 1e-6
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\d.])")  # units may follow: 8e-8m
BOUND_SIGN = re.compile(r"(?:<|>|<=|>=|≤|≥|\bwithin)\s*$")
#: A comment that mentions the marker: nbval's reader (``ignores_output``) says whether it is one.
MENTIONS_MARKER = re.compile(r"#.*NBVAL_IGNORE_OUTPUT")
REASON = re.compile(r"^\s*#\s*\S")


@dataclass(frozen=True)
class Finding:
    """One printed number at rounding level: where it is and the line that prints it."""

    notebook: str
    cell: int
    number: str
    line: str

    def __str__(self) -> str:
        return f"{self.notebook} cell {self.cell}: {self.number!r} in {self.line.strip()!r}"


def significant_digits(number: str) -> int:
    """How many significant digits a printed number shows: ``"8.1e-08"`` -> 2, ``"0.00035"`` -> 2."""
    mantissa = re.split(r"[eE]", number.lstrip("+-"))[0].replace(".", "")
    return len(mantissa.lstrip("0")) or 1


def is_rounding_level(number: str) -> bool:
    """True if a printed number is at rounding level by rule A or rule B (see the module docstring)."""
    size = abs(float(number))
    if size == 0.0:
        return False
    return size <= ROUNDING_LEVEL or (size < FLOAT32_NOISE_LEVEL and significant_digits(number) >= 2)


def source_literals(source: str) -> set[float]:
    """The values of the numeric literals in a cell's source."""
    return {float(match.group()) for match in NUMBER.finditer(source)}


def output_texts(cell: dict) -> list[str]:
    """The text a cell's stored outputs show: streams, plain-text results and errors (not images)."""
    texts = []
    for output in cell.get("outputs", []):
        if output["output_type"] == "stream":
            texts.append("".join(output["text"]))
        elif output["output_type"] == "error":
            texts.append(f"{output['ename']}: {output['evalue']}")
        elif "text/plain" in output.get("data", {}):
            texts.append("".join(output["data"]["text/plain"]))
    return texts


def rounding_noise(path: Path) -> list[Finding]:
    """Every printed measured number at rounding level in the stored outputs of one notebook."""
    notebook = json.loads(path.read_text(encoding="utf-8"))
    name = path.relative_to(ROOT).as_posix()
    findings = []
    for index, cell in enumerate(notebook["cells"]):
        if cell["cell_type"] != "code":
            continue
        literals = source_literals("".join(cell["source"]))
        for line in "\n".join(output_texts(cell)).splitlines():
            for match in NUMBER.finditer(line):
                number = match.group()
                if not is_rounding_level(number) or float(number) in literals:
                    continue
                if BOUND_SIGN.search(line[: match.start()]):
                    continue
                findings.append(Finding(name, index, number, line))
    return findings


def markers_without_reason(path: Path) -> list[str]:
    """Every ignore marker of a notebook without a reason on the comment line after it, and every comment
    that mentions ``NBVAL_IGNORE_OUTPUT`` but is no marker to nbval.

    nbval's reader decides which lines are markers (``ignores_output``, line by line): a comment line
    that is the marker alone. ``# NBVAL_IGNORE_OUTPUT: why`` or ``x = 1  # NBVAL_IGNORE_OUTPUT`` is not
    one, and the cell's output would be compared.
    """
    name = path.relative_to(ROOT).as_posix()
    notebook = json.loads(path.read_text(encoding="utf-8"))
    bare = []
    for index, cell in enumerate(notebook["cells"]):
        lines = "".join(cell["source"]).splitlines() if cell["cell_type"] == "code" else []
        for number, line in enumerate(lines):
            following = lines[number + 1] if number + 1 < len(lines) else ""
            if ignores_output(line):
                if not REASON.match(following) or MENTIONS_MARKER.search(following):
                    bare.append(f"{name} cell {index}: '{line.strip()}' without a reason on the next line")
            elif MENTIONS_MARKER.search(line):
                bare.append(f"{name} cell {index}: {line.strip()!r} is no marker to nbval "
                            "(write '# NBVAL_IGNORE_OUTPUT' alone, the reason on the next line)")
    return bare


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.relative_to(ROOT).as_posix())
def test_stored_outputs_print_no_rounding_noise(path):
    findings = rounding_noise(path)
    assert not findings, "print the bound and assert the value:\n" + "\n".join(map(str, findings))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.relative_to(ROOT).as_posix())
def test_every_ignored_output_says_why(path):
    bare = markers_without_reason(path)
    assert not bare, "\n".join(bare)


def test_the_scanner_flags_the_noise_of_its_fixture():
    """The fixture prints noise in cells 1, 2 and 9 and bounds in cells 3 to 5 (see its markdown)."""
    found = [(finding.cell, finding.number) for finding in rounding_noise(FIXTURE)]
    assert found == [(1, "1.1e-16"), (2, "9.5e-08"), (9, "1e-16")]
    assert str(rounding_noise(FIXTURE)[0]) == "tests/fixtures/noise.ipynb cell 1: '1.1e-16' in 'e centre: 1.1e-16 m'"


def test_the_marker_check_flags_a_marker_without_reason_and_one_nbval_would_not_see():
    assert markers_without_reason(FIXTURE) == [
        "tests/fixtures/noise.ipynb cell 6: '# NBVAL_IGNORE_OUTPUT' without a reason on the next line",
        "tests/fixtures/noise.ipynb cell 8: '# NBVAL_IGNORE_OUTPUT: a timing (nbval does not read this line as its "
        "marker)' is no marker to nbval (write '# NBVAL_IGNORE_OUTPUT' alone, the reason on the next line)",
        "tests/fixtures/noise.ipynb cell 10: 'print(f\"trained in {4.5:.1f} s\")  # NBVAL_IGNORE_OUTPUT' is no marker "
        "to nbval (write '# NBVAL_IGNORE_OUTPUT' alone, the reason on the next line)",
    ]


@pytest.mark.parametrize(
    ("number", "noise"),
    [("1.1e-16", True), ("-8.3e-17", True), ("2e-13", True), ("0.00000000005", True), ("8.1e-08", True),
     ("0.00000081", True), ("8e-08", False), ("1e-09", False), ("0.00035", False), ("1108.5125", False),
     ("0.0", False), ("-0.", False), ("9.9e-06", False)],
)
def test_rounding_level(number, noise):
    assert is_rounding_level(number) is noise


def test_numbers_are_read_with_units_glued_on_but_not_out_of_names_or_versions():
    text = "error 0.23um, 8.1e-08m, x86_64, pybullet 3.2.7, at 0xADDR"
    assert [match.group() for match in NUMBER.finditer(text)] == ["0.23", "8.1e-08", "0"]


def test_the_sanitize_file_has_no_numeric_rule():
    """No sanitize regex may rewrite a printed number, or noise would pass nbval unseen."""
    config = configparser.ConfigParser()
    config.read(SANITIZE_FILE, encoding="utf-8")
    printed = ["e centre: 1.1e-16 m", "8.3e-17", "largest difference: 8.1e-08", "error 0.23 um", "265.5163 mm",
               "[-100.   -0.  126.8]", "trained in 4.5 s", "1.6e-16 m", "0.9671734"]
    numeric = [f"[{name}] {config[name]['regex']!r} rewrites {text!r}"
               for name in config.sections() for text in printed if re.search(config[name]["regex"], text)]
    assert config.sections() and not numeric, "\n".join(numeric)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.relative_to(ROOT).as_posix())
def test_no_stored_output_shows_pybullets_build_time(path):
    """PyBullet's C code prints "pybullet build time: ..." on import; rcm_edu imports it without that line."""
    notebook = json.loads(path.read_text(encoding="utf-8"))
    shown = [index for index, cell in enumerate(notebook["cells"]) if cell["cell_type"] == "code"
             and any("pybullet build time" in text for text in output_texts(cell))]
    assert not shown, f"{path.name}: cells {shown} show PyBullet's build-time line (import rcm_edu.RCMSim first)"
