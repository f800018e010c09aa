"""Print an assignment's scores from a course directory's gradebook (after ``nbgrader autograde``).

    python grading/scores.py COURSE_DIR ASSIGNMENT [--json]

One line per student: the total, then each graded cell's score (``grade_id score/max``). With ``--json``, a JSON
object ``{student: {"score": s, "max_score": m, "cells": {grade_id: s}}}``. Runs where nbgrader is installed
(``make grade-venv``: .venv-grade/bin/python).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from nbgrader.api import Gradebook


def scores(course: Path, assignment: str) -> dict[str, dict]:
    """Each student's total, maximum and score per graded cell of ``assignment``."""
    out = {}
    with Gradebook(f"sqlite:///{Path(course).resolve() / 'gradebook.db'}") as gradebook:
        for submission in gradebook.assignment_submissions(assignment):
            cells = {grade.name: grade.score for notebook in submission.notebooks for grade in notebook.grades}
            out[submission.student.id] = {"score": submission.score, "max_score": submission.max_score,
                                          "cells": cells}
    return out


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--json"]
    if len(args) != 2:
        sys.exit(__doc__)
    table = scores(Path(args[0]), args[1])
    if "--json" in sys.argv:
        print(json.dumps(table, indent=1, sort_keys=True))
    else:
        for student, row in sorted(table.items()):
            cells = "  ".join(f"{name} {score:g}" for name, score in row["cells"].items())
            print(f"{student:12s} {row['score']:g}/{row['max_score']:g}   {cells}")
