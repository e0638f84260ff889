r"""Instructor mode: a folder of submissions, one folder per student, into a CSV and one JSON per student.

.. code-block:: text

    submissions/
        alice/ex02_returns.py  alice/ex03_trajectory_probability.py
        bob/ex02_returns.py
    reinforce-edu grade --instructor submissions/ --out grades/
    ->  grades/grades.csv   (student, one column per exercise, total, max)
        grades/alice.json   grades/bob.json   (Gradescope format, hidden checks in full)

The exercises graded are those given with ``--exercise`` or, by default,
every exercise that at least one student submitted; a student without a file
for one of them scores 0 on it.  Every student's files are graded in their
own sandboxed processes, and each JSON file is written by the grader itself.
"""

from __future__ import annotations

import os
import re
import time
from typing import Callable, Iterable

from .engine import GradeSettings
from .exercises import EXERCISES
from .grader import exercise_files, grade_file, missing_report
from .report import InstructorSummary, Report, gradescope_results, write_csv, write_json
from .spec import Exercise, pick

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def student_folders(root: str) -> list[tuple[str, str]]:
    """``(student, folder)`` for every sub-folder of ``root``, sorted by name."""
    if not os.path.isdir(root):
        raise ValueError(f"the submissions folder {root!r} does not exist")
    folders = [(name, os.path.join(root, name)) for name in sorted(os.listdir(root))
               if os.path.isdir(os.path.join(root, name)) and not name.startswith(".")]
    if not folders:
        raise ValueError(f"{root!r} has no sub-folders; instructor mode expects one folder per student")
    return folders


def grade_class(root: str, out: str, exercises: Iterable[Exercise | str] | None = None,
                settings: GradeSettings | None = None, progress: Callable[[str], None] | None = None) -> InstructorSummary:
    """Grade every student's folder under ``root``; write ``out/grades.csv`` and ``out/<student>.json``."""
    settings = settings or GradeSettings(show_hidden=True)
    folders = student_folders(root)
    files = {student: {e.id: path for path, e in exercise_files(folder)} for student, folder in folders}
    if exercises is None:
        submitted = {exercise_id for found in files.values() for exercise_id in found}
        chosen = [e for e in EXERCISES if e.id in submitted]
    else:
        chosen = [pick(EXERCISES, e) if isinstance(e, str) else e for e in exercises]
    if not chosen:
        raise ValueError(f"no exercise files (named like {EXERCISES[0].filename}) were found under {root!r}")
    header = ["student"] + [e.id for e in chosen] + ["total", "max"]
    summary = InstructorSummary(csv_path=os.path.join(out, "grades.csv"), header=header)
    for student, folder in folders:
        started = time.monotonic()
        reports: list[Report] = []
        for exercise in chosen:
            path = files[student].get(exercise.id)
            if progress is not None:
                progress(f"{student}: {exercise.filename}")
            if path is None:
                reports.append(missing_report(exercise, os.path.join(folder, exercise.filename)))
            else:
                reports.append(grade_file(path, exercise, settings))
        document = gradescope_results(reports, show_hidden=True, seconds=time.monotonic() - started)
        json_path = os.path.join(out, f"{_SAFE.sub('_', student)}.json")
        write_json(json_path, document)
        summary.json_paths[student] = json_path
        summary.rows.append([student] + [r.score for r in reports] + [sum(r.score for r in reports),
                                                                      sum(r.max_score for r in reports)])
    write_csv(summary.csv_path, header, summary.rows)
    return summary
