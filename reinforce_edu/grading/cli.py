r"""The ``grade`` command: ``reinforce-edu grade`` or ``python -m reinforce_edu.grading``.

Examples
--------
.. code-block:: text

    reinforce-edu grade exercises/ex03_trajectory_probability.py    # one exercise
    reinforce-edu grade exercises/                                  # every exercise file in the folder
    reinforce-edu grade exercises/ --json results.json              # and a Gradescope results.json
    reinforce-edu grade exercises/ex03_trajectory_probability.py --check slippery_worlds --seed 123
    reinforce-edu grade --instructor submissions/ --out grades/ --exercise ex02 --exercise ex07
    reinforce-edu grade --instructor submissions/ --secret-file autograder.secret   # Gradescope's hidden inputs
    reinforce-edu grade --list                                      # the exercises and their checks

Exit status: 0 when every check of every graded file passes, 1 when some
check fails, 2 on a usage error (unknown exercise, missing path) or when the
sandbox asked for cannot run here (the message says how to install it).  In
instructor mode, 0 once the CSV and JSON files are written.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

from .batch import grade_class
from .confinement import INTEGER_LIMITS, MAX_SECONDS
from .engine import GradeSettings
from .exercises import EXERCISES, get
from .grader import grade_paths
from .official import batch_mode, fingerprint, load_secret, submission_secret
from .report import gradescope_results, remove_results, summary_table, total_line, write_json
from .sandbox import Limits

DESCRIPTION = ("Grade exercise files with Hypothesis properties and worked examples; student code runs in a "
               "separate process with time and memory limits.")


def configure(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``grade`` options to ``parser`` and make it dispatch to :func:`run`."""
    parser.add_argument("paths", nargs="*", help="exercise files or folders (a folder: every exNN_*.py in it)")
    parser.add_argument("--json", metavar="PATH",
                        help="also write a Gradescope-compatible results.json "
                             "(hidden checks in full only with --show-hidden)")
    parser.add_argument("--exercise", action="append", metavar="KEY",
                        help="grade this exercise (id, key or file name); repeatable; a missing file scores 0")
    parser.add_argument("--check", action="append", metavar="NAME", help="run only this check (repeatable)")
    parser.add_argument("--seed", type=int, help="seed of the checks that run (replays a reported failure)")
    parser.add_argument("--case", metavar="JSON",
                        help="run the --check on this one input (the replay line of an official grade gives it)")
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds one call may take (default 2)")
    parser.add_argument("--memory-mb", type=int, default=512, help="memory the student's process may add (default 512)")
    parser.add_argument("--budget", type=float, default=20.0, help="seconds one check may take in all (default 20)")
    parser.add_argument("--max-examples", type=int, help="generated inputs per property (default: per check, 40-60)")
    parser.add_argument("--show-hidden", action="store_true",
                        help="show hidden checks in full, in the table and in --json (instructors, Gradescope)")
    parser.add_argument("--instructor", action="store_true",
                        help="PATHS is one folder with one sub-folder per student: "
                             "write a CSV and one JSON per student")
    parser.add_argument("--out", default="grades", help="output folder of --instructor (default: grades)")
    parser.add_argument("--mode", choices=("auto", "official", "practice"), default="auto",
                        help="official: student code in bubblewrap as the student account, hidden inputs from a "
                             "secret (needs root); practice: as this user; auto (default): official for "
                             "--instructor when root")
    parser.add_argument("--weak-sandbox", action="store_true",
                        help="where bubblewrap does not work, grade with the weaker sandbox instead of refusing "
                             "(hard limits and the student account or a seccomp filter; said on every report)")
    parser.add_argument("--secret-file", metavar="PATH",
                        help="official mode: draw the hidden inputs from this course secret (for example the "
                             "autograder.secret that `reinforce-edu gradescope` writes); default: a fresh one")
    parser.add_argument("--list", action="store_true", help="list the exercises and their checks, then exit")
    parser.set_defaults(func=run)
    return parser


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``grade`` on the subparsers of the ``reinforce-edu`` command."""
    parser = subparsers.add_parser("grade", help="grade exercise files (see exercises/README.md)",
                                   description=DESCRIPTION)
    return configure(parser)


def check_limit_flags(timeout: float, memory_mb: int) -> None:
    """``--timeout`` and ``--memory-mb`` of ``grade`` and ``gradescope``: a clear error that names the flag."""
    if not 0 < timeout <= MAX_SECONDS:
        raise ValueError(f"--timeout must be a positive number of seconds (at most {MAX_SECONDS:,}), got {timeout}")
    least, most = INTEGER_LIMITS["memory_mb"]
    if not least <= memory_mb <= most:
        raise ValueError(f"--memory-mb must be at least {least} (and at most {most:,}), got {memory_mb}")


def _settings(args) -> GradeSettings:
    check_limit_flags(args.timeout, args.memory_mb)
    if not 0 < args.budget <= MAX_SECONDS:
        raise ValueError(f"--budget must be a positive number of seconds (at most {MAX_SECONDS:,}), got {args.budget}")
    if args.max_examples is not None and args.max_examples < 1:
        raise ValueError(f"--max-examples must be at least 1, got {args.max_examples}")
    import_timeout = min(max(10.0, 2 * args.timeout), MAX_SECONDS)
    limits = Limits(timeout=args.timeout, memory_mb=args.memory_mb, import_timeout=import_timeout)
    return GradeSettings(limits=limits, check_budget=args.budget, max_examples=args.max_examples,
                         only=tuple(args.check) if args.check else None, seed=args.seed,
                         show_hidden=args.show_hidden or args.instructor,
                         secret=load_secret(args.secret_file) if args.secret_file else None, cases=_case(args))


def submission_id(paths) -> str:
    """The submission id of an official single-student grade: the name of the folder that holds the files (a
    folder's own name when a folder is given), the id an ``--instructor`` batch gives that student's folder."""
    folders = {os.path.basename(os.path.abspath(p if os.path.isdir(p) else os.path.dirname(os.path.abspath(p))))
               for p in paths}
    if len(folders) != 1:
        raise ValueError(f"an official grade with --secret-file grades one student's folder at a time (the folder's "
                         f"name keys the hidden inputs); got files of {len(folders)} folders: use --instructor for "
                         "a class")
    return folders.pop()


def _case(args) -> tuple[dict, ...] | None:
    """The input of ``--case`` (a JSON object, for one ``--check``)."""
    if getattr(args, "case", None) is None:
        return None
    if not args.check or len(args.check) != 1:
        raise ValueError("--case needs exactly one --check (the replay line gives both)")
    try:
        case = json.loads(args.case)
    except ValueError as error:
        raise ValueError(f"--case must be a JSON object, as the replay line prints it: {error}") from None
    if not isinstance(case, dict):
        raise ValueError(f"--case must be a JSON object, as the replay line prints it, got {type(case).__name__}")
    return (case,)


def list_exercises() -> str:
    lines = []
    for exercise in EXERCISES:
        chapters = ", ".join(str(c.number) for c in exercise.chapters)
        lines.append(f"{exercise.filename}  (key {exercise.key!r}, chapter {chapters}, {exercise.max_points} points)")
        for check in exercise.checks:
            name = "(hidden check)" if check.hidden else check.name
            lines.append(f"    {check.points:>2}  {name:<32} {'' if check.hidden else check.title}")
    return "\n".join(lines)


def run(args) -> int:
    """Run the ``grade`` command; returns the exit status."""
    if args.list:
        print(list_exercises())
        return 0
    try:
        settings = _settings(args)
        if not args.paths:
            raise ValueError("give exercise files or folders to grade (or --list)")
        for path in args.paths:
            if not os.path.exists(path) and not args.exercise:
                raise ValueError(f"{path!r} does not exist")
        if args.json and os.path.isdir(args.json):  # said now, not after the grading
            raise ValueError(f"--json {args.json!r} is a folder; give the results file's name, e.g. "
                             f"{os.path.join(args.json, 'results.json')!r}")
        exercises = [get(key) for key in args.exercise] if args.exercise else None
        if args.check and (exercises is None or len(exercises) != 1) and not (
                len(args.paths) == 1 and os.path.isfile(args.paths[0])):
            raise ValueError("--check needs one exercise file (or one --exercise)")
        if args.instructor:
            if len(args.paths) != 1 or not os.path.isdir(args.paths[0]):
                raise ValueError("--instructor takes one folder that holds one sub-folder per student")
            if exercises is None:
                print("no --exercise given: grading the exercises found in the folders (pass --exercise for each "
                      "exercise of the assignment, so that a missing one scores 0 for everyone)", file=sys.stderr)
            summary = grade_class(args.paths[0], args.out, exercises, settings,
                                  progress=lambda what: print(f"grading {what}", file=sys.stderr, flush=True),
                                  official={"auto": None, "official": True, "practice": False}[args.mode],
                                  weak=args.weak_sandbox)
            print(summary.table())
            print(f"wrote {summary.csv_path}, summary.csv, grades.json, {len(summary.json_paths)} student files and "
                  f"their feedback/ in {args.out}")
            return 0
        started = time.monotonic()
        mode = batch_mode(True, args.weak_sandbox) if args.mode == "official" else None
        if mode is not None and settings.secret is None:
            settings = dataclasses.replace(settings, secret=os.urandom(32))
            print(f"official mode: hidden inputs from a fresh secret (fingerprint {fingerprint(settings.secret)}, "
                  "not kept)", file=sys.stderr)
        elif mode is not None:  # a course secret: keyed by the submission, as a batch keys it by the student's folder
            submission = submission_id(args.paths)
            settings = dataclasses.replace(settings, secret=submission_secret(settings.secret, submission))
            print(f"official mode: hidden inputs keyed by the course secret and the submission id {submission!r} "
                  "(the name of the folder that holds the files, as in an --instructor batch)", file=sys.stderr)
        reports = grade_paths(args.paths, exercises, settings, mode=mode)
        if not reports:
            raise ValueError(f"no exercise files (named like {EXERCISES[0].filename}) in {', '.join(args.paths)}")
    except (ValueError, RuntimeError, OSError) as error:
        print(f"reinforce-edu grade: error: {error}", file=sys.stderr)
        return 2
    for i, report in enumerate(reports):
        if i:
            print("\n" + "=" * 72 + "\n")
        print(report.text(show_hidden=settings.show_hidden))
    if len(reports) > 1:
        print("\n" + "=" * 72 + "\n\n" + summary_table(reports) + "\n\n" + total_line(reports))
    if args.json and any(r.grader_error for r in reports):
        remove_results(args.json)
        print(f"grader error: no {args.json} written, so that no score is recorded (see the report above)")
    elif args.json:
        write_json(args.json, gradescope_results(reports, show_hidden=settings.show_hidden,
                                                 seconds=time.monotonic() - started))
        print(f"wrote {args.json}")
    return 0 if all(r.passed and not r.grader_error for r in reports) else 1


def main(argv: list[str] | None = None) -> int:
    """``python -m reinforce_edu.grading [grade] PATHS ...``"""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "grade" and not os.path.exists("grade"):
        argv = argv[1:]
    parser = configure(argparse.ArgumentParser(prog="python -m reinforce_edu.grading", description=DESCRIPTION))
    args = parser.parse_args(argv)
    return args.func(args)
