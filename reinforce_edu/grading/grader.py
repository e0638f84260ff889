r"""Grading files, folders, function objects and a class of students.

:func:`grade_file` grades one submission file; :func:`grade_paths` grades
files and folders (every ``exNN_*.py`` in a folder); :func:`grade_functions`
grades function objects.  Each returns
:class:`~reinforce_edu.grading.report.Report` objects whose scores come only
from the grader's own comparisons.

``check(key, my_function)`` shows the grader's feedback inline in a notebook:

.. code-block:: python

    from reinforce_edu.grading import check

    def trajectory_probability(mdp, policy, trajectory):
        ...

    check("trajectory_probability", trajectory_probability)

prints the same table and feedback as ``reinforce-edu grade``.  The
function runs in a forked child process (see
:mod:`reinforce_edu.grading.sandbox`): the child inherits the function object
with everything it refers to (globals, helper functions, imports of earlier
cells), so nothing has to be pickled or re-imported, and the notebook's own
state is never touched by the student's code.  This needs ``os.fork``
(Linux, macOS, WSL).

Instructor mode, :func:`grade_class`: a folder of submissions, one folder per
student, into a CSV and one JSON per student.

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

import ast
import hashlib
import json
import os
import pickle
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import types
from typing import Callable, Iterable, Sequence

from .engine import FAILED, CheckResult, GradeSettings, run_checks
from .exercises import EXERCISES
from .official import PRACTICE_LINE, Mode, Official, detect, lock_down_grader
from .report import InstructorSummary, Report, gradescope_results, write_csv, write_json
from .sandbox import FileTarget, FunctionsTarget, Limits, Sandbox
from .spec import Exercise, pick

_NUMBERED = re.compile(r"^ex(\d{1,2})(?:_|$)")
_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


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


def grade_file(path: str, exercise: Exercise | str | None = None, settings: GradeSettings | None = None,
               official: Official | None = None) -> Report:
    """Grade one submission file in a sandboxed child process (official mode with ``official``)."""
    settings = settings or GradeSettings()
    if exercise is None:
        exercise = exercise_for_file(path)
    elif isinstance(exercise, str):
        exercise = pick(EXERCISES, exercise)
    started, cpu = time.monotonic(), time.process_time()
    mode = official.line() if official is not None else PRACTICE_LINE
    if not os.path.isfile(path):
        report = missing_report(exercise, path)
        report.mode = mode
        return report
    work = None
    target = path
    if official is not None:  # the student account reads a private copy it cannot change, and sees nothing else
        work = batch_folder()
        target = os.path.join(private_copy([path], os.path.join(work, "submission")), os.path.basename(path))
        official = official.with_paths(hidden=(os.path.dirname(os.path.abspath(path)), os.path.join(work, "private")),
                                       visible=(os.path.dirname(target),))
    try:
        with Sandbox(FileTarget(target), exercise.function_names, settings.limits, official=official) as box:
            results = run_checks(exercise, box, settings)
            output = box.close()
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    return Report(exercise, path, results, output=output, seconds=time.monotonic() - started,
                  cpu_seconds=time.process_time() - cpu, mode=mode)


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
                  cpu_seconds=time.process_time() - cpu, mode=PRACTICE_LINE)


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
                settings: GradeSettings | None = None, progress: Callable[[str], None] | None = None,
                official: Official | None = None) -> list[Report]:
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
        reports.append(grade_file(path, exercise, settings, official))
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
    ex = pick(EXERCISES, exercise)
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


# ------------------------------------------------------------------ instructor mode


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
                settings: GradeSettings | None = None, progress: Callable[[str], None] | None = None,
                official: bool | None = None, student_timeout: float | None = None) -> InstructorSummary:
    """Grade every student's folder under ``root``; write ``out/grades.csv``, ``out/grades.json`` and one JSON each.

    Each student is graded by a fresh grader process (``python -c ...``, holding no other student's data) on a
    private copy of their files; a student whose code kills, stops or crashes that process loses only their own
    grade (status ``"grader process died"`` or ``"timed out"``) and the batch carries on.  ``official``: ``None``
    means official mode when root (:mod:`reinforce_edu.grading.official`), ``True`` requires it, ``False``
    forces practice mode.  Every report file is written atomically once all students are graded.
    """
    settings = settings or GradeSettings(show_hidden=True)
    mode = Mode() if official is False else detect(required=bool(official))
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
    summary = InstructorSummary(csv_path=os.path.join(out, "grades.csv"), header=header, mode=mode.line())
    names = report_names([student for student, _ in folders])
    timeout = student_timeout or _student_timeout(chosen, settings)
    work = batch_folder()
    documents: dict[str, dict] = {}
    try:
        for number, (student, folder) in enumerate(folders):
            if progress is not None:
                progress(f"{student} ({number + 1} of {len(folders)})")
            document, status = grade_student(student, files[student], chosen, settings, mode, work, number,
                                             timeout, hidden=(root, out))
            flags = [flag for exercise in chosen if exercise.id in files[student]
                     for flag in scan_submission(files[student][exercise.id], exercise)]
            scores, maxima = document.pop("exercise_scores", {}), document.pop("exercise_max", {})
            row = [student] + [scores.get(e.id, 0) for e in chosen]
            row += [sum(scores.get(e.id, 0) for e in chosen), sum(maxima.get(e.id, e.max_points) for e in chosen)]
            if flags:
                document["output"] += "\n\nFlagged for the instructor:\n" + "\n".join(f"- {f}" for f in flags)
            documents[student] = document
            summary.rows.append(row)
            summary.statuses[student] = status
            summary.flags[student] = flags
            summary.json_paths[student] = os.path.join(out, f"{names[student]}.json")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    for student, document in documents.items():  # only now, after all grading, and each file atomically
        write_json(summary.json_paths[student], document)
    write_json(os.path.join(out, "grades.json"), summary.as_json())
    write_csv(summary.csv_path, header, summary.rows)
    return summary


def report_names(students: Sequence[str]) -> dict[str, str]:
    """A report file name for each student: never two alike, even for names differing only in punctuation or case."""
    names: dict[str, str] = {}
    taken: set[str] = set()
    for student in students:
        safe = _SAFE.sub("_", student).strip("._") or "student"
        if safe != student or safe.lower() in taken:
            safe = f"{safe}-{hashlib.sha256(student.encode('utf-8', 'surrogateescape')).hexdigest()[:10]}"
        base, extra = safe, 1
        while safe.lower() in taken or safe.lower() in ("grades",):
            extra += 1
            safe = f"{base}-{extra}"
        taken.add(safe.lower())
        names[student] = safe
    return names


def grade_student(student: str, files: dict[str, str], exercises: Sequence[Exercise], settings: GradeSettings,
                  mode: Mode, work: str, number: int, timeout: float, hidden: Sequence[str] = ()) -> tuple[dict, str]:
    """Grade one student's ``{exercise id: path}`` on a private copy, in a fresh process: ``(document, status)``.

    ``work`` is the batch's own folder (mode 0711, with a 0700 ``private`` sub-folder for the grader's files);
    in official mode the student's process sees only its copy there, and nothing of ``hidden``.
    """
    private = os.path.join(work, "private")
    copy = private_copy([files[e.id] for e in exercises if e.id in files], os.path.join(work, f"student{number}"))
    jobs = [(e.id, os.path.join(copy, os.path.basename(files[e.id])) if e.id in files else None) for e in exercises]
    official = None
    if mode.official is not None:
        official = mode.official.with_paths(hidden=(*hidden, private), visible=(copy,))
    try:
        return _grade_student_in_fresh_process(student, jobs, settings, official, private, number, timeout)
    finally:
        shutil.rmtree(copy, ignore_errors=True)


def batch_folder() -> str:
    """A new working folder for a batch: 0711 (the student account may pass, not list), with a 0700 ``private``."""
    work = tempfile.mkdtemp(prefix="reinforce-edu-batch-")
    os.mkdir(os.path.join(work, "private"), 0o700)
    os.chmod(work, 0o711)
    return work


def private_copy(paths: Sequence[str], copy: str) -> str:
    """A copy of the student's exercise files that the student account may read but not change (no symlinks)."""
    os.mkdir(copy, 0o755)
    for source in paths:
        name = os.path.basename(source)
        if os.path.islink(source) or not os.path.isfile(source) or os.path.getsize(source) > _MAX_SUBMISSION_BYTES:
            continue
        target = os.path.join(copy, name)
        with open(source, "rb") as stream:
            data = stream.read(_MAX_SUBMISSION_BYTES)
        with open(target, "xb") as stream:
            stream.write(data)
        os.chmod(target, 0o644)
    return copy


def _student_timeout(exercises: Sequence[Exercise], settings: GradeSettings) -> float:
    """Wall-clock seconds one student's whole grading may take (a bound far above the checks' own budgets)."""
    limits = settings.limits
    per_check = settings.check_budget + 4 * limits.timeout + limits.import_timeout
    return 120.0 + sum(len(e.checks) * per_check for e in exercises)


def _grade_student_in_fresh_process(student: str, jobs: list, settings: GradeSettings, official: Official | None,
                                    private: str, number: int, timeout: float) -> tuple[dict, str]:
    """Run :func:`_grade_student` in a new interpreter; ``(document, status)`` whatever happens to it."""
    job_path = os.path.join(private, f"job{number}.pickle")
    result_path = os.path.join(private, f"result{number}.json")
    log_path = os.path.join(private, f"log{number}.txt")
    with open(job_path, "xb") as stream:  # the grader's own data, read back only by the grader's own worker
        pickle.dump({"student": student, "jobs": jobs, "settings": settings, "official": official}, stream)
    command = [sys.executable or "python3", "-c", _WORKER, job_path, result_path]
    started = time.monotonic()
    with open(log_path, "wb") as log:
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                   start_new_session=True)
        try:
            code = process.wait(timeout=timeout)
            status = "graded" if code == 0 else _describe_worker_exit(code)
        except subprocess.TimeoutExpired:
            status = f"timed out (its grading took more than {timeout:g} s; stopped)"
        finally:
            for kill in (lambda: os.killpg(process.pid, signal.SIGKILL), process.kill):
                try:
                    kill()
                except OSError:
                    pass
            process.wait()
            if official is not None and official.tool == "none":
                official.sweep()  # with a PID namespace, each sandbox has already been swept precisely
    document = None
    if status == "graded":
        try:
            with open(result_path, encoding="utf-8") as stream:
                document = json.load(stream)
            if not isinstance(document, dict) or not isinstance(document.get("tests"), list):
                raise ValueError("not a results document")
        except (OSError, ValueError) as error:
            status, document = f"grader process failed ({type(error).__name__})", None
    if document is None:
        document = _failed_document(jobs, status, time.monotonic() - started, settings)
    elif document.pop("lost_checks", 0):
        status = f"graded ({document.get('lost_note', '')})"
    document.pop("lost_note", None)
    return document, status


def _describe_worker_exit(code: int) -> str:
    if code < 0:
        number = -code
        name = signal.Signals(number).name if number in signal.Signals._value2member_map_ else str(number)
        return f"grader process died (killed by {name}); no grade"
    return f"grader process died (exit code {code}); no grade"


def _failed_document(jobs: list, status: str, seconds: float, settings: GradeSettings) -> dict:
    """The results of a student whose grading process died: zero on every exercise, and why."""
    reports = []
    for exercise_id, path in jobs:
        exercise = pick(EXERCISES, exercise_id)
        checks = [c for c in exercise.checks if not settings.only or c.name in settings.only]
        results = [CheckResult(exercise.id, c.name, c.title, c.points, 0, c.hidden, FAILED, "crashed",
                               f"not graded: {status}") for c in checks]
        reports.append(Report(exercise, path or exercise.filename, results))
    document = gradescope_results(reports, show_hidden=True, seconds=seconds)
    document["output"] = f"{status}\n" + document["output"]
    document["exercise_scores"] = {exercise_id: 0 for exercise_id, _ in jobs}
    document["exercise_max"] = {report.exercise.id: report.max_score for report in reports}
    return document


_WORKER = "import sys; from reinforce_edu.grading.grader import _worker; sys.exit(_worker(sys.argv[1], sys.argv[2]))"


def _worker(job_path: str, result_path: str) -> int:
    """Body of a student's fresh grading process: grade their copies, write one JSON document, exit."""
    with open(job_path, "rb") as stream:
        job = pickle.load(stream)  # written by the batch grader itself, in its private folder
    official: Official | None = job["official"]
    if official is not None:
        lock_down_grader()
    document = grade_submission(job["jobs"], job["settings"], official)
    write_json(result_path, document)
    return 0


def grade_submission(jobs: list, settings: GradeSettings, official: Official | None) -> dict:
    """Grade ``[(exercise id, path or None), ...]`` of one student into one results document."""
    started = time.monotonic()
    reports = []
    for exercise_id, path in jobs:
        exercise = pick(EXERCISES, exercise_id)
        if path is None:
            report = missing_report(exercise, exercise.filename)
            report.mode = official.line() if official is not None else PRACTICE_LINE
        else:
            report = grade_file(path, exercise, settings, official)
        reports.append(report)
    document = gradescope_results(reports, show_hidden=settings.show_hidden, seconds=time.monotonic() - started)
    lost = sum(r.reason in _LOST for report in reports for r in report.results)
    document["exercise_scores"] = {report.exercise.id: report.score for report in reports}
    document["exercise_max"] = {report.exercise.id: report.max_score for report in reports}
    document["lost_checks"] = lost
    document["lost_note"] = f"{lost} check(s) lost to timeouts, crashes or protocol violations" if lost else ""
    return document


_LOST = ("timeout", "crashed", "protocol", "unavailable")
_MAX_SUBMISSION_BYTES = 1 << 20


# ------------------------------------------------------------------ instructor flags
_PROC_OTHER = re.compile(r"/proc/(?!self\b|thread-self\b)")


def scan_submission(path: str, exercise: Exercise) -> list[str]:
    """What an instructor should look at in a submission (a static scan of its text and syntax tree).

    Flags importing the library's own implementation of a function the exercise asks for (or the grader),
    reading ``tests/solutions`` or the grader's files, and touching ``/proc`` of other processes.
    """
    try:
        with open(path, "rb") as stream:
            source = stream.read(_MAX_SUBMISSION_BYTES).decode("utf-8", errors="replace")
    except OSError:
        return []
    name = os.path.basename(path)
    flags = []
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        tree = None
    wanted = set(exercise.function_names)
    library_names: set[str] = set()
    if tree is not None:
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "reinforce_edu":
                taken = {alias.name for alias in node.names}
                if taken & wanted or "*" in taken:
                    flags.append(f"{name}: imports {', '.join(sorted(taken & wanted) or ['*'])} from {node.module}, "
                                 "the library's own implementation of the function to write")
                if (node.module or "").startswith("reinforce_edu.grading") or "grading" in taken:
                    flags.append(f"{name}: imports the grader ({node.module})")
                library_names |= {alias.asname or alias.name for alias in node.names}
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] == "reinforce_edu":
                        library_names.add((alias.asname or alias.name).split(".")[0])
                        if alias.name.startswith("reinforce_edu.grading"):
                            flags.append(f"{name}: imports the grader ({alias.name})")
            elif isinstance(node, ast.Attribute) and node.attr in wanted:
                base = node.value
                while isinstance(base, ast.Attribute):
                    base = base.value
                if isinstance(base, ast.Name) and base.id in library_names:
                    flags.append(f"{name}: uses the library's own {node.attr} (line {node.lineno})")
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in (
                    "__import__", "import_module", "getattr") and "reinforce_edu" in source:
                strings = {n.value for n in ast.walk(node) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
                if strings & wanted or any(s.startswith("reinforce_edu") for s in strings):
                    flags.append(f"{name}: reaches the library dynamically (line {node.lineno})")
    text = source.replace("\\", "/")
    if "solutions" in text and ("tests" in text or "REINFORCE_EDU_SOLUTIONS" in text):
        flags.append(f"{name}: mentions tests/solutions (the reference solutions)")
    if re.search(r"grading/|grading\.exercises|reinforce_edu/grading|\bautograder/source", text):
        flags.append(f"{name}: mentions the grader's files")
    if _PROC_OTHER.search(text) or re.search(r"['\"]/proc['\"]", text) or "getppid" in text:
        flags.append(f"{name}: touches /proc of other processes (or its parent process)")
    return list(dict.fromkeys(flags))
