r"""A class at once: one folder per student, one fresh grader process each, the reports written once.

**A batch** (:func:`grade_class`): every student folder is graded by a fresh
grader process (``python -I -S`` with an explicit ``sys.path``: the working
folder is never on it, and no ``.pth`` file runs) on a private copy of the
student's ``.py`` files, so their own helper files import as in their folder.
A student whose code kills, stops or crashes that process loses only their
own grade.  The grader writes, once every student is graded: ``grades.csv``
(per student a column per exercise asked, total, maximum, status and flags;
no cell can be a formula; a grader error leaves the cell empty, never 0),
``summary.csv`` (per check: how many passed, failed, did not submit, met a
grader error), ``grades.json``, one ``<student>.json`` (hidden checks in full)
and ``feedback/<student>.json`` and ``.txt``, safe to hand back (hidden inputs
left out).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
import shutil
import signal
import subprocess
from typing import Callable, Iterable, Sequence

from .engine import GradeSettings
from .exercises import EXERCISES, get
from .files import JUNK_FOLDERS, Discovery, batch_folder, discover, private_copy
from .flags import scan_submission
from .grader import grade_file, missing_report
from .official import Sandboxing, batch_mode, fingerprint, lock_down_grader, submission_secret
from .report import InstructorSummary, Report, clean_text, gradescope_results, write_json
from .spec import Exercise


def student_folders(root: str) -> list[tuple[str, str]]:
    """``(student, folder)`` for every sub-folder of ``root`` (symbolic links included, to be refused), by name.

    ``student`` is the folder's name as text: a name that is not UTF-8 (an LMS zip can make one) shows its odd
    bytes as ``\\xff``, so that every report, the CSV and the JSON can hold it, and no two students share one.
    """
    if not os.path.isdir(root):
        raise ValueError(f"the submissions folder {root!r} does not exist")
    folders, taken = [], set()
    for name in sorted(os.listdir(root)):
        if not os.path.isdir(os.path.join(root, name)) or name in JUNK_FOLDERS:  # ".x" is a student's: graded
            continue
        student = base = os.fsencode(name).decode("utf-8", "backslashreplace")
        while student in taken:  # a real name that looks like an escaped one
            student = f"{base} ({len(taken)})"
        taken.add(student)
        folders.append((student, os.path.join(root, name)))
    if not folders:
        raise ValueError(f"{root!r} has no sub-folders; instructor mode expects one folder per student")
    return folders


def grade_class(root: str, out: str, exercises: Iterable[Exercise | str] | None = None,
                settings: GradeSettings | None = None, progress: Callable[[str], None] | None = None,
                official: bool | None = None, weak: bool = False, student_timeout: float | None = None,
                mode: Sandboxing | None = None) -> InstructorSummary:
    """Grade every student's folder under ``root`` into ``out`` (see the module); returns the summary.

    ``official``: ``None`` means official mode when root, ``True`` requires it, ``False`` a practice batch.
    ``weak`` allows the weaker sandbox where bubblewrap does not work.  Official mode without a secret in
    ``settings`` draws a fresh one for this run (said in the summary).
    """
    settings = settings or GradeSettings(show_hidden=True)
    mode = mode or batch_mode(official, weak)
    line = mode.line()
    if mode.for_credit and settings.secret is None:
        settings = dataclasses.replace(settings, secret=os.urandom(32))
        line += f"\nhidden inputs: a fresh secret for this run (fingerprint {fingerprint(settings.secret)}, not kept)"
    elif settings.secret is not None:
        line += (f"\nhidden inputs: the course secret (fingerprint {fingerprint(settings.secret)}), keyed by each "
                 "student's folder name")
    folders = student_folders(root)
    if exercises is None:
        found = {e for _, folder in folders if not os.path.islink(folder) for e in discover(folder, EXERCISES).files}
        chosen = [e for e in EXERCISES if e.id in found]
    else:
        chosen = [get(e) if isinstance(e, str) else e for e in exercises]
    if not chosen:
        raise ValueError(f"no exercise files (named like {EXERCISES[0].filename}) were found under {root!r}")
    summary = InstructorSummary(out, chosen, line)
    names = report_names([student for student, _ in folders])
    timeout = student_timeout or _student_timeout(chosen, settings)
    work = batch_folder()
    documents, feedback = {}, {}
    try:
        for number, (student, folder) in enumerate(folders):
            if progress is not None:
                progress(f"{clean_text(student).replace(chr(10), ' ')} ({number + 1} of {len(folders)})")
            if os.path.islink(folder):
                found, result = None, _no_result(chosen, "not graded: the folder is a symbolic link (not followed)")
            else:
                found = discover(folder, chosen)
                own = settings if settings.secret is None else dataclasses.replace(
                    settings, secret=submission_secret(settings.secret, student))  # inputs of this submission only
                result = grade_student(folder, found, chosen, own, mode, work, number, timeout)
            flags = [f"{e.id}: {f}" for e in chosen if found and e.id in found.files  # as the report's own say them
                     for f in scan_submission(found.files[e.id], e)]
            summary.flags[student] = list(dict.fromkeys(flags + result["flags"]))
            summary.scores[student], summary.statuses[student] = result["scores"], result["status"]
            summary.maxima.update(result["maxima"])
            summary.record(student, result["checks"])
            summary.json_paths[student] = os.path.join(out, f"{names[student]}.json")
            documents[student], feedback[student] = result["instructor"], result["student"]
            if summary.flags[student]:
                documents[student]["output"] += "\n\nFlagged for the instructor:\n" + "\n".join(
                    f"- {flag}" for flag in summary.flags[student])
    finally:
        shutil.rmtree(work, ignore_errors=True)
    summary.write(documents, feedback)  # only now, after all grading, and each file atomically
    return summary


def report_names(students: Sequence[str]) -> dict[str, str]:
    """A report file name for each student: never two alike, even for names differing only in punctuation or case."""
    names: dict[str, str] = {}
    taken: set[str] = set()
    for student in students:
        safe = "".join(c if c.isascii() and (c.isalnum() or c in "._-") else "_" for c in student).strip("._")
        safe = safe or "student"
        if safe != student or safe.lower() in taken:
            safe = f"{safe}-{hashlib.sha256(student.encode('utf-8', 'surrogateescape')).hexdigest()[:10]}"
        base, extra = safe, 1
        while safe.lower() in taken or safe.lower() in ("grades", "summary", "feedback"):
            extra += 1
            safe = f"{base}-{extra}"
        taken.add(safe.lower())
        names[student] = safe
    return names


def grade_student(folder: str, found: Discovery, exercises: Sequence[Exercise], settings: GradeSettings,
                  mode: Sandboxing, work: str, number: int, timeout: float) -> dict:
    """Grade one student's folder on a private copy, in a fresh grader process; the result (see :func:`_worker`)."""
    private = os.path.join(work, "private")
    copy = os.path.join(work, f"student{number}")
    try:
        private_copy(folder, copy, found.files.values(), found.notes)
    except OSError as error:
        shutil.rmtree(copy, ignore_errors=True)
        return _no_result(exercises, f"grader error: the grader could not read the submission ({error})", error=True)
    jobs = [(e.id, os.path.join(copy, os.path.relpath(found.files[e.id], folder)) if e.id in found.files else None,
             found.refused.get(e.id)) for e in exercises]
    job_path, result_path = os.path.join(private, f"job{number}.pickle"), os.path.join(private, f"result{number}.json")
    with open(job_path, "xb") as stream:  # the grader's own data, read back only by the grader's own worker
        pickle.dump({"jobs": jobs, "settings": settings, "mode": mode, "copy": copy, "notes": found.notes}, stream)
    paths = [mode.package_parent(), *mode.site_paths()]
    command = mode.python("-c", _WORKER, json.dumps(paths), job_path, result_path)
    with open(os.path.join(private, f"log{number}.txt"), "wb") as log:
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=log, cwd=private,
                                   start_new_session=True)
        try:
            code = process.wait(timeout=timeout)
            status = "graded" if code == 0 else _describe_exit(code)
        except subprocess.TimeoutExpired:
            status = f"timed out (its grading took more than {timeout:g} s; stopped)"
        finally:
            for kill in (lambda: os.killpg(process.pid, signal.SIGKILL), process.kill):
                try:
                    kill()
                except OSError:
                    pass
            process.wait()
            mode.sweep()
            shutil.rmtree(copy, ignore_errors=True)
    if status != "graded":
        return _no_result(exercises, status, error=True)
    try:
        with open(result_path, encoding="utf-8") as stream:
            result = json.load(stream)
        if not isinstance(result, dict) or not isinstance(result.get("instructor", {}).get("tests"), list):
            raise ValueError("not a results document")
    except (OSError, ValueError) as error:
        return _no_result(exercises, f"grader error: the grader process wrote no results ({type(error).__name__})",
                          error=True)
    return result


_WORKER = ("import json, sys; sys.path[:0] = json.loads(sys.argv[1]); "
           "from reinforce_edu.grading.batch import _worker; sys.exit(_worker(sys.argv[2], sys.argv[3]))")


def _worker(job_path: str, result_path: str) -> int:
    """Body of a student's fresh grading process: grade their copy, write one JSON result, exit."""
    with open(job_path, "rb") as stream:
        job = pickle.load(stream)  # written by the batch grader itself, in its private folder
    if job["mode"].official:
        lock_down_grader()
    reports = []
    for exercise_id, path, refused in job["jobs"]:
        exercise = get(exercise_id)
        if path is None:
            report = missing_report(exercise, exercise.filename, refused)
            report.mode = job["mode"].line()
        else:
            report = grade_file(path, exercise, job["settings"], mode=job["mode"], root=job["copy"])
        reports.append(report)
    if reports:
        reports[0].notes += job["notes"]
    write_json(result_path, _result(reports))
    return 0


def _result(reports: list[Report]) -> dict:
    """One student's result: documents for the instructor and the student, scores, status, per-check outcomes."""
    errors = [f"{r.exercise.id}: {r.grader_error}" for r in reports if r.grader_error]
    lost = sum(r.reason in ("timeout", "crashed", "protocol", "unavailable") for rep in reports for r in rep.results)
    status = f"grader error ({'; '.join(errors)})" if errors else "graded"
    if lost:
        status += f" ({lost} check(s) lost to timeouts, crashes or protocol violations)"
    refused = [r.exercise.id for r in reports if any(c.reason == "refused" for c in r.results)]
    if refused:
        status += f"; refused: {', '.join(refused)} (see the report)"
    unused = sum(note.startswith(("not graded", "not followed", "not searched", "not copied")) for r in reports
                 for note in r.notes)
    if unused:
        status += f"; {unused} file(s) not graded (see the report)"
    student = gradescope_results(reports, show_hidden=False)
    student["text"] = "\n\n".join(r.text(show_hidden=False) for r in reports)
    return {"instructor": gradescope_results(reports, show_hidden=True), "student": student, "status": status,
            "scores": {r.exercise.id: None if r.grader_error else r.score for r in reports},
            "maxima": {r.exercise.id: r.max_score for r in reports},
            "flags": [f"{r.exercise.id}: {flag}" for r in reports for flag in r.flags],
            "checks": {r.exercise.id: [(c.name, c.points, "grader error" if r.grader_error else "not submitted"
                                        if c.reason == "missing_file" else c.passed) for c in r.results]
                       for r in reports}}


def _no_result(exercises: Sequence[Exercise], status: str, error: bool = False) -> dict:
    """The result of a student who could not be graded: no score (a grader error) or 0, and why."""
    reports = []
    for exercise in exercises:
        report = missing_report(exercise, exercise.filename, status)
        report.grader_error = status if error else ""
        reports.append(report)
    result = _result(reports)
    result["status"] = status
    return result


def _describe_exit(code: int) -> str:
    if code < 0:
        name = signal.Signals(-code).name if -code in signal.Signals._value2member_map_ else str(-code)
        return f"grader error: the grader process died (killed by {name}); no grade"
    return f"grader error: the grader process died (exit code {code}); no grade"


def _student_timeout(exercises: Sequence[Exercise], settings: GradeSettings) -> float:
    """Wall-clock seconds one student's whole grading may take (a bound far above the checks' own budgets)."""
    limits = settings.limits
    per_check = settings.check_budget + 4 * limits.timeout + limits.import_timeout
    return 120.0 + sum(len(e.checks) * per_check for e in exercises)
