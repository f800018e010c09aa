"""Write sample submissions of the course's first two assignments into a course directory, to try the autograder.

    python grading/sample_submissions.py COURSE_DIR

COURSE_DIR holds nbgrader_config.py, source/01_fk/ and source/02_ik/ (``python -m rcm_edu nbgrader-source``) and,
after ``nbgrader generate_assignment``, release/01_fk/ and release/02_ik/. This writes
``submitted/<student>/<assignment>/<assignment>.ipynb``:

- ``right`` (both): the instructor's notebook as is (its answers, its own copy of the test cells);
- ``blank`` (both): the release as handed out, nothing answered;
- ``seed`` (both): the instructor's answers but one, the seed's formula as the seed prints it: 01's ``my_fk`` with the
  seed's ``A_B T`` (its ``2`` and ``-sin θ1``), 02's ``my_ik`` with ``θ1 = atan(y/x)``, no limits;
- ``borrowed`` (02): the instructor's answers but ``my_ik``, which returns rcm_edu's ``ik`` (right on every case, not
  the student's work);
- ``tampered`` (02): ``seed``'s answers with every test cell emptied (``nbgrader autograde`` grades its own copy of
  the test cells, so this scores what ``seed`` scores).

What each should score is in grading/README.md; tests/test_grading.py checks it. Standard library only.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

#: The seed's answers (SEED-EN.md), by assignment and the grade_id of the answer cell they replace.
SEED_ANSWERS = {
    "01_fk": {"answer-my_fk": '''def my_fk(q, l1):
    t1, t2, d = q
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    W_A = np.array([[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    A_B = np.array([[c2, -s2, 0, 0], [0, 0, 2, 0], [-s1, -c2, 0, l1], [0, 0, 0, 1]])  # as printed
    B_C = np.array([[0, 0, -1, -d], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    return W_A @ A_B @ B_C'''},
    "02_ik": {"answer-my_ik": '''def my_ik(p, l1):
    x, y, z = p
    return np.array([np.arctan(y / x), np.arctan((z - l1) / np.sqrt(x**2 + y**2)),
                     np.sqrt(x**2 + y**2 + (z - l1) ** 2)])'''},
}

#: An answer that hands the work to the package: its checker passes it, the graded hidden test does not.
BORROWED_ANSWERS = {
    "02_ik": {"answer-my_ik": "from rcm_edu import RCMParams, ik\n\n\ndef my_ik(p, l1):\n"
                              "    return ik(p, RCMParams(l1=l1))"},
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


def samples(source: dict, release: dict, assignment: str) -> dict[str, dict]:
    """The sample submissions of ``assignment`` (see the module's docstring), by student."""
    right = instructor_answers(source)
    missing = {grade_id for table in (SEED_ANSWERS, BORROWED_ANSWERS) for grade_id in table.get(assignment, {})
               if grade_id not in right}
    if missing:
        raise SystemExit(f"{assignment}: no answer cell {sorted(missing)} in the instructor's notebook")
    notebooks = {"right": source, "blank": release}
    if assignment in SEED_ANSWERS:
        seed = {**right, **SEED_ANSWERS[assignment]}
        notebooks["seed"] = submission(release, seed)
        if assignment in BORROWED_ANSWERS:
            notebooks["borrowed"] = submission(release, {**right, **BORROWED_ANSWERS[assignment]})
            notebooks["tampered"] = submission(release, seed, empty_tests=True)
    return notebooks


def write_samples(course: Path) -> dict[tuple[str, str], Path]:
    """Write the sample submissions into ``course/submitted``; return each (student, assignment)'s notebook path."""
    written = {}
    for assignment in SEED_ANSWERS:
        name = f"{assignment}.ipynb"
        source, release = (json.loads((course / where / assignment / name).read_text(encoding="utf-8"))
                           for where in ("source", "release"))
        for student, notebook in samples(source, release, assignment).items():
            path = course / "submitted" / student / assignment / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(notebook, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
            written[student, assignment] = path
    return written


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    for (student, assignment), path in write_samples(Path(sys.argv[1])).items():
        print(f"{student} {assignment}: {path}")
