r"""Grading files, folders and function objects.

:func:`grade_file` grades one submission file; :func:`grade_paths` grades
files and folders (every ``exNN_*.py`` in a folder); :func:`grade_functions`
grades function objects (what a notebook's ``check`` does).  Each returns
:class:`~reinforce_edu.grading.report.Report` objects whose scores come only
from the grader's own comparisons.
"""

from __future__ import annotations

import os
import re
import time
from typing import Callable, Iterable, Sequence

from .engine import FAILED, CheckResult, GradeSettings, run_checks
from .exercises import EXERCISES
from .report import Report
from .sandbox import FileTarget, FunctionsTarget, Sandbox
from .spec import Exercise, pick

_NUMBERED = re.compile(r"^ex(\d{1,2})(?:_|$)")


def exercise_for_file(path: str) -> Exercise:
    """The exercise a file belongs to, from its name.

    ``ex03_trajectory_probability.py``, ``ex03.py``, ``ex3_mine.py`` and
    ``trajectory_probability.py`` all name exercise 3.
    """
    stem = os.path.splitext(os.path.basename(path))[0]
    match = _NUMBERED.match(stem)
    if match:
        number = int(match.group(1))
        for exercise in EXERCISES:
            if exercise.number == number:
                return exercise
    try:
        return pick(EXERCISES, stem)
    except ValueError:
        pass
    names = ", ".join(e.filename for e in EXERCISES)
    raise ValueError(f"cannot tell which exercise {path!r} is from its name; name it like the starter files ({names}) "
                     "or pass --exercise")


def grade_file(path: str, exercise: Exercise | str | None = None, settings: GradeSettings | None = None) -> Report:
    """Grade one submission file in a sandboxed child process."""
    settings = settings or GradeSettings()
    if exercise is None:
        exercise = exercise_for_file(path)
    elif isinstance(exercise, str):
        exercise = pick(EXERCISES, exercise)
    started, cpu = time.monotonic(), time.process_time()
    if not os.path.isfile(path):
        return missing_report(exercise, path)
    with Sandbox(FileTarget(path), exercise.function_names, settings.limits) as box:
        results = run_checks(exercise, box, settings)
        output = box.close()
    return Report(exercise, path, results, output=output, seconds=time.monotonic() - started,
                  cpu_seconds=time.process_time() - cpu)


def grade_functions(exercise: Exercise | str, functions: dict[str, Callable], settings: GradeSettings | None = None,
                    source: str = "your functions") -> Report:
    """Grade function objects (inherited by a forked child, so notebook functions work)."""
    settings = settings or GradeSettings()
    if isinstance(exercise, str):
        exercise = pick(EXERCISES, exercise)
    started, cpu = time.monotonic(), time.process_time()
    with Sandbox(FunctionsTarget(dict(functions)), exercise.function_names, settings.limits) as box:
        results = run_checks(exercise, box, settings)
        output = box.close()
    return Report(exercise, source, results, output=output, seconds=time.monotonic() - started,
                  cpu_seconds=time.process_time() - cpu)


def missing_report(exercise: Exercise, path: str) -> Report:
    """A report with every check failed because the file does not exist."""
    results = [CheckResult(exercise.id, c.name, c.title, c.points, 0, c.hidden, FAILED, "missing_file",
                           f"no file {os.path.basename(path)} was submitted") for c in exercise.checks]
    return Report(exercise, path, results, missing=True)


def exercise_files(folder: str) -> list[tuple[str, Exercise]]:
    """The files of ``folder`` (not recursive) that name an exercise, in exercise order."""
    found = []
    for name in sorted(os.listdir(folder)):
        path = os.path.join(folder, name)
        if not name.endswith(".py") or not os.path.isfile(path) or name.startswith("_"):
            continue
        try:
            found.append((path, exercise_for_file(path)))
        except ValueError:
            continue
    found.sort(key=lambda item: (item[1].number, item[0]))
    return found


def grade_paths(paths: Sequence[str], exercises: Iterable[Exercise | str] | None = None,
                settings: GradeSettings | None = None, progress: Callable[[str], None] | None = None) -> list[Report]:
    """Grade files and folders.

    A folder contributes every file named like an exercise.  With
    ``exercises``, only those exercises are graded and any that has no file
    gets a report of zeros (what a course wants: a missing file scores 0).
    """
    settings = settings or GradeSettings()
    wanted = None if exercises is None else [pick(EXERCISES, e) if isinstance(e, str) else e for e in exercises]
    jobs: list[tuple[str, Exercise]] = []
    for path in paths:
        if os.path.isdir(path):
            jobs.extend(exercise_files(path))
        elif wanted is not None and len(wanted) == 1 and len(paths) == 1:
            jobs.append((path, wanted[0]))
        else:
            jobs.append((path, exercise_for_file(path)))
    if wanted is not None:
        jobs = [(path, exercise) for path, exercise in jobs if exercise in wanted]
        graded = {exercise.id for _, exercise in jobs}
        folder = next((p for p in paths if os.path.isdir(p)), os.path.dirname(paths[0]) if paths else ".")
        for exercise in wanted:
            if exercise.id not in graded:
                jobs.append((os.path.join(folder, exercise.filename), exercise))
        jobs.sort(key=lambda item: item[1].number)
    reports = []
    for path, exercise in jobs:
        if progress is not None:
            progress(path)
        reports.append(grade_file(path, exercise, settings))
    return reports
