r"""The Gradescope autograder bundle: ``reinforce-edu gradescope EXERCISE... --out autograder.zip``.

The zip holds what Gradescope's autograder expects at its top level:

``setup.sh``
    run once, as root, when Gradescope builds the image: installs bubblewrap
    (for official mode), CPU-only torch, then the package from the wheel in
    the zip, and creates the ``reinforce-edu-student`` account;
``run_autograder``
    run for every submission, as root: grades ``/autograder/submission`` in
    official mode (see :mod:`reinforce_edu.grading.official`) and writes
    ``/autograder/results/results.json``;
``reinforce_edu-<version>-py3-none-any.whl``
    the package (the grader and the library; never the reference solutions of
    ``tests/solutions``);
``reinforce_edu_autograder.json``
    the exercises to grade and the limits.

``run_autograder`` reads ``AUTOGRADER_ROOT`` (default ``/autograder``) and
``REINFORCE_EDU_PYTHON`` (default ``python3``), so the bundle can be tested in
a temporary folder laid out like Gradescope's.  The student's process never
sees the results folder, the submission folder or the source folder (empty
folders are mounted over them), and ``results.json`` is written once, by the
grader, after every check has run.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import importlib.metadata
import io
import json
import os
import shutil
import stat
import sys
import time
import zipfile
from typing import Sequence

from .engine import GradeSettings
from .exercises import EXERCISES
from .grader import _student_timeout, batch_folder, grade_student
from .official import detect
from .report import write_json
from .sandbox import Limits
from .spec import Exercise, pick

CONFIG_NAME = "reinforce_edu_autograder.json"
DISTRIBUTION = "reinforce-edu"

SETUP_SH = r"""#!/usr/bin/env bash
# Gradescope runs this once, as root, when it builds the autograder image.
set -euo pipefail
cd "$(dirname "$0")"
# bubblewrap gives student code its own PID namespace and file-system view (official mode); without it the
# grader falls back to unshare from util-linux.
if command -v apt-get >/dev/null; then
    apt-get update -qq && apt-get install -y -qq bubblewrap util-linux python3-pip \
        || echo "could not install bubblewrap: official mode will use unshare"
fi
pip_install() { python3 -m pip install "$@" || python3 -m pip install --break-system-packages "$@"; }
# torch first, and the CPU-only build (the default wheel pulls several GB of CUDA libraries). On a machine whose
# package index serves a local CPU build, set REINFORCE_EDU_TORCH_INDEX="" and, for example,
# REINFORCE_EDU_TORCH="torch==2.13.0" (the version this project is developed with).
TORCH_INDEX="${REINFORCE_EDU_TORCH_INDEX-https://download.pytorch.org/whl/cpu}"
if [ -n "$TORCH_INDEX" ]; then
    pip_install --index-url "$TORCH_INDEX" "${REINFORCE_EDU_TORCH:-torch>=2.2}"
else
    pip_install "${REINFORCE_EDU_TORCH:-torch>=2.2}"
fi
pip_install ./reinforce_edu-*.whl
id reinforce-edu-student >/dev/null 2>&1 || useradd --system --user-group --no-create-home \
    --home-dir /nonexistent --shell /usr/sbin/nologin reinforce-edu-student
"""

RUN_AUTOGRADER = r"""#!/usr/bin/env bash
# Gradescope runs this for every submission, as root: official mode, then results/results.json.
ROOT="${AUTOGRADER_ROOT:-/autograder}"
mkdir -p "$ROOT/results"
exec "${REINFORCE_EDU_PYTHON:-python3}" -m reinforce_edu.grading.gradescope run --root "$ROOT" \
    --config "$(cd "$(dirname "$0")" && pwd)/reinforce_edu_autograder.json"
"""


def build_bundle(exercises: Sequence[Exercise | str], out: str, settings: GradeSettings | None = None) -> str:
    """Write the autograder zip for ``exercises`` to ``out``; returns ``out``."""
    chosen = [pick(EXERCISES, e) if isinstance(e, str) else e for e in exercises]
    if not chosen:
        raise ValueError("name at least one exercise for the bundle (for example ex02 ex13)")
    settings = settings or GradeSettings()
    config = {"exercises": [e.id for e in chosen], "timeout": settings.limits.timeout,
              "memory_mb": settings.limits.memory_mb, "budget": settings.check_budget}
    wheel_name, wheel = build_wheel()
    directory = os.path.dirname(os.path.abspath(out))
    os.makedirs(directory, exist_ok=True)
    temporary = f"{out}.tmp{os.getpid()}"
    with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as bundle:
        for name, text in (("setup.sh", SETUP_SH), ("run_autograder", RUN_AUTOGRADER)):
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.external_attr = (stat.S_IFREG | 0o755) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            bundle.writestr(info, text)
        bundle.writestr(CONFIG_NAME, json.dumps(config, indent=2) + "\n")
        bundle.writestr(wheel_name, wheel)
    os.replace(temporary, out)
    return out


def build_wheel() -> tuple[str, bytes]:
    """A pure-Python wheel of the installed package, built from its files and metadata: ``(file name, bytes)``."""
    try:
        distribution = importlib.metadata.distribution(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        raise ValueError(f"the {DISTRIBUTION} distribution is not installed (pip install -e .)") from None
    version = distribution.version
    package = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    root = os.path.join(package, "reinforce_edu")
    info = f"reinforce_edu-{version}.dist-info"
    entries: list[tuple[str, bytes]] = []
    for folder, subfolders, names in os.walk(root):
        subfolders[:] = sorted(d for d in subfolders if d != "__pycache__" and not d.startswith("."))
        for name in sorted(names):
            if name.endswith((".pyc", ".pyo")) or name.startswith("."):
                continue
            path = os.path.join(folder, name)
            with open(path, "rb") as stream:
                entries.append((os.path.relpath(path, package).replace(os.sep, "/"), stream.read()))
    metadata = distribution.read_text("METADATA") or f"Metadata-Version: 2.1\nName: {DISTRIBUTION}\nVersion: {version}"
    entries.append((f"{info}/METADATA", metadata.encode()))
    entries.append((f"{info}/WHEEL", b"Wheel-Version: 1.0\nGenerator: reinforce-edu gradescope\n"
                                     b"Root-Is-Purelib: true\nTag: py3-none-any\n"))
    entry_points = distribution.read_text("entry_points.txt")
    if entry_points:
        entries.append((f"{info}/entry_points.txt", entry_points.encode()))
    record = [f"{name},sha256={_digest(data)},{len(data)}" for name, data in entries] + [f"{info}/RECORD,,"]
    entries.append((f"{info}/RECORD", ("\n".join(record) + "\n").encode()))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as wheel:
        for name, data in entries:
            wheel.writestr(zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0)), data, zipfile.ZIP_DEFLATED)
    return f"reinforce_edu-{version}-py3-none-any.whl", buffer.getvalue()


def run(root: str, config_path: str) -> dict:
    """Grade ``root/submission`` (official mode when root) into ``root/results/results.json``; returns the document."""
    started = time.monotonic()
    with open(config_path, encoding="utf-8") as stream:
        config = json.load(stream)
    chosen = [pick(EXERCISES, key) for key in config["exercises"]]
    limits = Limits(timeout=float(config.get("timeout", 2.0)), memory_mb=int(config.get("memory_mb", 512)))
    settings = GradeSettings(limits=limits, check_budget=float(config.get("budget", 20.0)), show_hidden=True)
    submission = os.path.join(root, "submission")
    results = os.path.join(root, "results", "results.json")
    mode = detect()
    files = find_submission_files(submission, chosen)
    work = batch_folder()
    try:
        document, status = grade_student("submission", files, chosen, settings, mode, work, 0,
                                         _student_timeout(chosen, settings),
                                         hidden=(root, os.path.dirname(os.path.abspath(config_path))))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    document.pop("exercise_scores", None)
    document.pop("exercise_max", None)
    if status != "graded":
        document["output"] = f"status: {status}\n" + document["output"]
    document["execution_time"] = round(time.monotonic() - started, 3)
    write_json(results, document)  # once, atomically, after every check
    return document


def find_submission_files(submission: str, exercises: Sequence[Exercise]) -> dict[str, str]:
    """``{exercise id: path}``: each exercise's file by its starter's name, at the top or in a sub-folder."""
    found: dict[str, str] = {}
    if not os.path.isdir(submission):
        return found
    wanted = {e.filename: e.id for e in exercises}
    for folder, subfolders, names in os.walk(submission):
        subfolders[:] = sorted(d for d in subfolders if not d.startswith((".", "__")))
        for name in sorted(names):
            path = os.path.join(folder, name)
            if name in wanted and wanted[name] not in found and not os.path.islink(path) and os.path.isfile(path):
                found[wanted[name]] = path
    return found


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``gradescope`` on the subparsers of the ``reinforce-edu`` command."""
    parser = subparsers.add_parser("gradescope", help="write a Gradescope autograder zip (see exercises/README.md)",
                                   description="Write the zip to upload as a Gradescope programming assignment's "
                                               "autograder: setup.sh, run_autograder, the package's wheel.")
    parser.add_argument("exercises", nargs="+", metavar="EXERCISE", help="exercises to grade (id, key or file name)")
    parser.add_argument("--out", default="autograder.zip", help="the zip to write (default: autograder.zip)")
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds one call may take (default 2)")
    parser.add_argument("--memory-mb", type=int, default=512, help="memory the student's process may add")
    parser.set_defaults(func=_command)
    return parser


def _command(args) -> int:
    settings = GradeSettings(limits=Limits(timeout=args.timeout, memory_mb=args.memory_mb))
    out = build_bundle(args.exercises, args.out, settings)
    print(f"wrote {out}: upload it as the autograder of a Gradescope programming assignment "
          f"(exercises {', '.join(pick(EXERCISES, e).id for e in args.exercises)})")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m reinforce_edu.grading.gradescope run --root R --config C`` (what run_autograder calls)."""
    parser = argparse.ArgumentParser(prog="python -m reinforce_edu.grading.gradescope")
    commands = parser.add_subparsers(dest="command", required=True)
    grade = commands.add_parser("run", help="grade ROOT/submission into ROOT/results/results.json")
    grade.add_argument("--root", default=os.environ.get("AUTOGRADER_ROOT", "/autograder"))
    grade.add_argument("--config", required=True)
    add_parser(commands)
    args = parser.parse_args(argv)
    if args.command == "run":
        document = run(args.root, args.config)
        print(document["output"].splitlines()[0])
        return 0
    return args.func(args)


def _digest(data: bytes) -> str:
    return base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


if __name__ == "__main__":
    sys.exit(main())
