r"""Grading files, folders and function objects.

:func:`grade_file` grades one submission file; :func:`grade_paths` grades
files and folders (every ``exNN_*.py`` in a folder); :func:`grade_functions`
grades function objects.  Each returns
:class:`~reinforce_edu.grading.report.Report` objects whose scores come only
from the grader's own comparisons.

In a notebook, :func:`check` (``check("trajectory_probability", my_function)``, the package's example) prints
the same table and feedback as ``reinforce-edu grade``.  The function runs in a forked child, which inherits it
with everything it refers to (globals, helpers, the imports of earlier cells): nothing is pickled, and the
notebook's own state is never touched (:mod:`~reinforce_edu.grading.sandbox`; ``os.fork``: Linux, macOS, WSL).

Batches (one folder per student, the Gradescope bundle) are in
:mod:`reinforce_edu.grading.batch`; a folder given here is read by the same
discovery rule (:func:`~reinforce_edu.grading.files.discover`).
"""

from __future__ import annotations

import functools
import os
import shutil
import time
import types
from typing import Callable, Iterable, Sequence

from .domains import generate
from .engine import FAILED, CheckResult, GradeSettings, run_checks, with_types
from .exercises import EXERCISES, get
from .files import batch_folder, discover, exercise_for_file, private_copy
from .flags import library_targets, scan_submission
from .official import PRACTICE_LINE, Sandboxing, fingerprint, is_root, root_practice_mode, student_account
from .report import Report
from .sandbox import FileTarget, FunctionsTarget, Limits, Sandbox, modules_of
from .spec import Exercise


def grade_file(path: str, exercise: Exercise | str | None = None, settings: GradeSettings | None = None,
               mode: Sandboxing | None = None, root: str | None = None, trusted: bool = False) -> Report:
    """Grade one submission file: forked in practice mode, in the sandbox ``mode`` otherwise.

    As root, practice mode never runs the file as root: it grades in the sandbox as the student account, unless
    ``trusted`` says the code is trusted (the project's own reference solutions, in its tests).  ``root`` is the
    student's folder when it is already a private copy made by the grader (a batch); otherwise the file's folder
    is copied first wherever the student's process must not see the original.  A failure of the grader itself
    (the sandbox did not start, the file could not be read) is a grader error: no score, and why.
    """
    settings = settings or GradeSettings()
    exercise = exercise_for_file(path) if exercise is None else get(exercise) if isinstance(
        exercise, str) else exercise
    started, cpu = time.monotonic(), time.process_time()
    notes = [f"hidden inputs: drawn from a secret (fingerprint {fingerprint(settings.secret)})"] if settings.secret \
        else []
    line = mode.line() if mode is not None else PRACTICE_LINE
    if not os.path.isfile(path):
        report = missing_report(exercise, path)
        report.mode, report.notes = line, notes
        return report
    if mode is None and is_root() and not trusted:
        mode = root_practice_mode()
    work, box, source = None, None, path if root is None else os.path.relpath(path, root)
    try:
        if root is None and mode is not None:
            work = batch_folder()
            root = private_copy(os.path.dirname(os.path.abspath(path)), os.path.join(work, "submission"), [path], notes)
            path = os.path.join(root, os.path.basename(path))
        targets, files = library_targets(exercise) if mode is not None else ({}, ())
        with Sandbox(FileTarget(path, root), exercise.function_names, settings.limits, mode=mode, targets=targets,
                     target_files=files, preload=argument_modules(exercise.id) if mode is not None else ()) as box:
            results = run_checks(exercise, box, settings)
            output = box.close()
        error = box.grader_error or (f"{box.survivors} process(es) of the student account survived the sandbox"
                                     if box.survivors else "") or _internal_error(results)
    except OSError as failure:
        results, output, error = [], "", f"the grader could not read the submission ({failure})"
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    report = Report(exercise, source, results, output=output, seconds=time.monotonic() - started,
                    cpu_seconds=time.process_time() - cpu, mode=mode.line() if mode else line, notes=notes)
    if mode is not None:
        report.flags = list(dict.fromkeys(scan_submission(path, exercise) + (box.flags if box else [])))
        report.private_output = mode.for_credit
    if error:
        report.grader_error = error
        report.results = [CheckResult(exercise.id, c.name, c.title, c.points, 0, c.hidden, FAILED, "grader_error",
                                      f"grader error: {error}; no grade") for c in exercise.checks]
    return report


@functools.lru_cache(maxsize=None)
def argument_modules(exercise_id: str) -> tuple[str, ...]:
    """The modules unpickling an exercise's arguments needs (a sandbox imports them before the student's code)."""
    exercise = get(exercise_id)
    found: set[str] = set()
    for check in exercise.checks:
        cases = list(check.examples[:2])
        if check.generator is not None:
            drawn = generate(check.generator, 0, 3)
            cases += [with_types(check.function, case, i) for i, (_, case) in enumerate(drawn)]
        for case in cases:
            try:
                args, kwargs = check.function.build(case)
                found |= modules_of(args, kwargs)
            except Exception:  # a case this way cannot build: the import request at call time covers it
                continue
    return tuple(sorted(found))


def grade_functions(exercise: Exercise | str, functions: dict[str, Callable], settings: GradeSettings | None = None,
                    source: str = "your functions") -> Report:
    """Grade function objects (inherited by a forked child, so notebook functions work; as root, the child runs
    them as the student account)."""
    settings = settings or GradeSettings()
    if isinstance(exercise, str):
        exercise = get(exercise)
    started, cpu = time.monotonic(), time.process_time()
    drop = student_account()[:2] if is_root() else None
    with Sandbox(FunctionsTarget(dict(functions)), exercise.function_names, settings.limits, drop=drop) as box:
        results = run_checks(exercise, box, settings)
        output = box.close()
    report = Report(exercise, source, results, output=output, seconds=time.monotonic() - started,
                    cpu_seconds=time.process_time() - cpu, mode=PRACTICE_LINE)
    report.grader_error = box.grader_error or _internal_error(results)
    return report


def _internal_error(results: Sequence[CheckResult]) -> str:
    """A check the grader's own code failed on: a grader error for the whole exercise (no grade), never a 0."""
    failed = next((r for r in results if r.reason == "internal_error"), None)
    return f"the grader's own code failed on the check {failed.name}: {failed.summary}" if failed else ""


def missing_report(exercise: Exercise, path: str, refused: str | None = None) -> Report:
    """A report with every check failed: no file was submitted, or (``refused``) it was refused, and why."""
    reason, summary = ("refused", refused) if refused else ("missing_file",
                                                           f"no file {os.path.basename(path)} was submitted")
    results = [CheckResult(exercise.id, c.name, c.title, c.points, 0, c.hidden, FAILED, reason, summary)
               for c in exercise.checks]
    return Report(exercise, path, results, missing=True)


def grade_paths(paths: Sequence[str], exercises: Iterable[Exercise | str] | None = None,
                settings: GradeSettings | None = None, progress: Callable[[str], None] | None = None,
                mode: Sandboxing | None = None) -> list[Report]:
    """Grade files and folders (a folder by the discovery rule of :mod:`reinforce_edu.grading.batch`).

    With ``exercises``, only those are graded, and one without a file gets a report of zeros (what a course
    wants: a missing file scores 0).  Files a folder holds but that are not graded are said in the report.
    """
    settings = settings or GradeSettings()
    # every exercise only when a folder is searched: one named file loads its own exercise only
    wanted = None if exercises is None else [get(e) if isinstance(e, str) else e for e in exercises]
    jobs: list[tuple[str, Exercise, str | None, list[str]]] = []
    for path in paths:
        if os.path.isdir(path):
            searched = list(EXERCISES) if wanted is None else wanted
            found = discover(path, searched)
            ids = [e.id for e in searched if e.id in found.files or e.id in found.refused]
            for number, exercise_id in enumerate(ids):
                exercise = get(exercise_id)
                jobs.append((found.files.get(exercise_id, os.path.join(path, exercise.filename)), exercise,
                             found.refused.get(exercise_id), found.notes if number == 0 else []))
            if not ids and found.notes:
                raise ValueError(f"no file in {path!r} is named like a starter: " + "; ".join(found.notes))
        else:
            one = exercises is not None and len(wanted) == 1 and len(paths) == 1
            jobs.append((path, wanted[0] if one else exercise_for_file(path), None, []))
    if exercises is not None:
        graded = {exercise.id for _, exercise, _, _ in jobs}
        jobs = [job for job in jobs if job[1] in wanted]
        folder = next((p for p in paths if os.path.isdir(p)), os.path.dirname(paths[0]) if paths else ".")
        jobs += [(os.path.join(folder, e.filename), e, None, []) for e in wanted if e.id not in graded]
        jobs.sort(key=lambda job: job[1].number)
    reports = []
    for path, exercise, refused, notes in jobs:
        if progress is not None:
            progress(path)
        report = missing_report(exercise, path, refused) if refused else grade_file(path, exercise, settings, mode)
        report.notes += notes
        reports.append(report)
    return reports


# ------------------------------------------------------------------ notebooks


def check(exercise: str, *functions: Callable | types.ModuleType, only: str | tuple[str, ...] | None = None,
          seed: int | None = None, timeout: float = 2.0, show_hidden: bool = False, quiet: bool = False,
          **named: Callable) -> Report:
    """Grade functions of one exercise and print the feedback.

    Parameters
    ----------
    exercise : str
        The exercise: its key or id (``"trajectory_probability"``, ``"ex03"``,
        ``"3"``) or the name of one of its functions (``"v_from_q"``: then only
        that function's checks run).
    *functions : callable or module
        The functions, in the order the exercise lists them (for ex06:
        ``q_from_v, v_from_q``); or one imported module that defines them
        (``import ex03_trajectory_probability as mine; check("ex03", mine)``).
    only : str or tuple of str, optional
        Run only these checks (the replay hint in a failure gives it with its ``seed``).
    seed : int, optional
        Seed of the checks that run.
    timeout : float
        Seconds one call may take.
    show_hidden : bool
        Show hidden checks in full.
    quiet : bool
        Return the report without printing it.
    **named : callable
        Functions by name (``check("q_and_v", v_from_q=my_v)``).

    Returns
    -------
    Report
        ``report.score``, ``report.max_score``, ``report.passed``, ``report.results``.
    """
    ex = get(exercise)
    mapping: dict[str, Callable] = {}
    module = functions[0] if len(functions) == 1 and isinstance(functions[0], types.ModuleType) else None
    if module is not None:
        mapping = {name: getattr(module, name) for name in ex.function_names if hasattr(module, name)}
    else:
        names = [exercise] if exercise in ex.function_names and len(functions) == 1 else list(ex.function_names)
        if len(functions) > len(names):
            raise TypeError(f"exercise {ex.id} asks for {len(ex.function_names)} function(s) {ex.function_names}, "
                            f"got {len(functions)}")
        mapping = dict(zip(names, functions))
    unknown = set(named) - set(ex.function_names)
    if unknown:
        raise TypeError(f"exercise {ex.id} has no function(s) {sorted(unknown)}; its functions are {ex.function_names}")
    mapping.update(named)
    if not mapping:
        raise TypeError(f"pass the function(s) to grade: check({exercise!r}, {', '.join(ex.function_names)})")
    for name, function in mapping.items():
        if not callable(function):
            raise TypeError(f"{name} must be a function, got {type(function).__name__}")
    selected = (only,) if isinstance(only, str) else tuple(only) if only else None
    if selected is None and set(mapping) != set(ex.function_names):
        selected = tuple(c.name for c in ex.checks if c.function.name in mapping)
    settings = GradeSettings(limits=Limits(timeout=timeout), only=selected, seed=seed, show_hidden=show_hidden)
    shown = ", ".join(mapping)
    where = f"from module {module.__name__}" if module is not None else "from this notebook"
    report = grade_functions(ex, mapping, settings, source=f"{shown} ({where})")
    args = module.__name__ if module is not None else ", ".join(f"{name}={_expression(f)}"
                                                                for name, f in mapping.items())
    report.replay = f"check({exercise!r}, {args}, only={{check!r}}, seed={{seed}})"
    if not quiet:
        print(report.text(show_hidden=show_hidden))
    return report


def _expression(function: Callable) -> str:
    """How the replay hint names a function: its own name in a notebook, ``module.name`` for an imported one."""
    name = getattr(function, "__qualname__", None) or getattr(function, "__name__", "function")
    module = getattr(function, "__module__", None)
    if "<" in name:  # defined inside a function: only its own name can be meant
        return getattr(function, "__name__", name)
    return name if module in (None, "__main__") else f"{module}.{name}"
