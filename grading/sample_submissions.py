"""Write sample submissions of the sample assignment into a course directory, for a trial run of the autograder.

    python grading/sample_submissions.py COURSE_DIR

COURSE_DIR holds nbgrader_config.py, source/rcm_sample/ and (after ``nbgrader generate_assignment rcm_sample``)
release/rcm_sample/. This writes ``submitted/<student>/rcm_sample/rcm_sample.ipynb`` for five students:

- ``right``: the instructor's answers, taken from source/ (the lines between the solution markers);
- ``seed``: the seed's formulas, as the seed prints them (its A_B T, ``atan(y/x)``, ``f = 277`` and (640, 360));
- ``borrowed``: answers that call rcm_edu's own functions (right on every case, not the student's work);
- ``blank``: the release as handed out, nothing answered;
- ``tampered``: the seed's answers with every test cell emptied (``nbgrader autograde`` grades its own copy of the
  test cells, so this scores what ``seed`` scores).

What each should score is in grading/README.md; tests/test_grading.py checks it. Standard library only.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ASSIGNMENT = "rcm_sample"

#: The seed's answers (SEED-EN.md), by the grade_id of the answer cell.
SEED_ANSWERS = {
    "my_fk": '''def my_fk(q, l1):
    t1, t2, d = q
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    W_A = np.array([[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    A_B = np.array([[c2, -s2, 0, 0], [0, 0, 2, 0], [-s1, -c2, 0, l1], [0, 0, 0, 1]])  # as printed
    B_C = np.array([[0, 0, -1, -d], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    return W_A @ A_B @ B_C''',
    "my_ik": '''def my_ik(p, l1):
    x, y, z = p
    return np.array([np.arctan(y / x), np.arctan((z - l1) / np.sqrt(x**2 + y**2)),
                     np.sqrt(x**2 + y**2 + (z - l1) ** 2)])''',
    "my_intrinsics": '''def my_intrinsics(width, height, fov_x_deg):
    return np.array([[277.0, 0.0, 640.0], [0.0, 277.0, 360.0], [0.0, 0.0, 1.0]])''',
}


#: Answers that hand the work to the package: the checkers pass them, the graded hidden tests do not.
BORROWED_ANSWERS = {
    "my_fk": "def my_fk(q, l1):\n    return fk(q, RCMParams(l1=l1))",
    "my_ik": "from rcm_edu import ik\n\n\ndef my_ik(p, l1):\n    return ik(p, RCMParams(l1=l1))",
    "my_intrinsics": "from rcm_edu import CameraSpec, PinholeCamera\n\n\ndef my_intrinsics(width, height, fov_x_deg):\n"
                     "    return PinholeCamera.from_spec(CameraSpec(width, height, fov_x_deg)).K",
}


def _nbgrader(cell: dict) -> dict:
    return cell.get("metadata", {}).get("nbgrader", {})


def _source(cell: dict) -> str:
    return "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]


def instructor_answers(source: dict) -> dict[str, str]:
    """The answer cells of the instructor's notebook with the solution markers' lines removed, by grade_id."""
    return {_nbgrader(c)["grade_id"]: "\n".join(line for line in _source(c).split("\n")
                                                  if "BEGIN SOLUTION" not in line and "END SOLUTION" not in line)
            for c in source["cells"] if _nbgrader(c).get("solution")}


def submission(release: dict, answers: dict[str, str], empty_tests: bool = False) -> dict:
    """The release with each answer cell's source replaced from ``answers`` (and the test cells emptied if asked)."""
    cells = []
    for cell in release["cells"]:
        cell = dict(cell)
        meta = _nbgrader(cell)
        if meta.get("solution") and meta["grade_id"] in answers:
            cell["source"] = answers[meta["grade_id"]]
        elif empty_tests and meta.get("grade") and cell["cell_type"] == "code":
            cell["source"] = "pass"
        cells.append(cell)
    return {**release, "cells": cells}


def write_samples(course: Path) -> dict[str, Path]:
    """Write the five sample submissions into ``course/submitted``; return each student's notebook path."""
    name = f"{ASSIGNMENT}.ipynb"
    source = json.loads((course / "source" / ASSIGNMENT / name).read_text(encoding="utf-8"))
    release = json.loads((course / "release" / ASSIGNMENT / name).read_text(encoding="utf-8"))
    notebooks = {
        "right": submission(release, instructor_answers(source)),
        "seed": submission(release, SEED_ANSWERS),
        "borrowed": submission(release, BORROWED_ANSWERS),
        "blank": release,
        "tampered": submission(release, SEED_ANSWERS, empty_tests=True),
    }
    written = {}
    for student, notebook in notebooks.items():
        path = course / "submitted" / student / ASSIGNMENT / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(notebook, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
        written[student] = path
    return written


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    for student, path in write_samples(Path(sys.argv[1])).items():
        print(f"{student}: {path}")
