r"""The Gradescope autograder bundle: ``reinforce-edu gradescope EXERCISE... --out autograder.zip``.

The zip holds what Gradescope's autograder expects at its top level:

``setup.sh``
    run once, as root, when Gradescope builds the image: installs bubblewrap
    and util-linux (official mode needs them: the script fails without them),
    CPU-only torch, then the package from the wheel in the zip, and creates the
    ``reinforce-edu-student`` account;
``run_autograder``
    run for every submission, as root: grades ``/autograder/submission`` in
    official mode (see :mod:`reinforce_edu.grading.official`) by the discovery
    rule of :mod:`reinforce_edu.grading.batch` and writes
    ``/autograder/results/results.json``;
``reinforce_edu-<version>-py3-none-any.whl``
    the package (the grader and the library; never the reference solutions of
    ``tests/solutions``);
``reinforce_edu_autograder.json``
    the exercises to grade, the limits, and whether the weaker sandbox is allowed;
``reinforce_edu_secret.txt``
    the course secret the hidden inputs are drawn from (made when the bundle is
    built, unless ``--secret-file`` names one), also written beside the zip
    (``autograder.secret``) so that an instructor batch with ``--secret-file``
    draws the same hidden inputs and gives a folder the same grade.

``run_autograder`` reads ``AUTOGRADER_ROOT`` (default ``/autograder``) and
``REINFORCE_EDU_PYTHON`` (default ``python3``), so the bundle can be tested in
a temporary folder laid out like Gradescope's.  The student's process never
sees the results folder, the submission folder or the source folder (empty
folders are mounted over them), and ``results.json`` is written once, by the
grader, after every check has run.  A grader error (the sandbox cannot run
there, the submission cannot be read) is never a 0: ``run_autograder`` writes
no ``results.json``, prints "grader error" and why, and exits with 1, so
Gradescope records no score and shows that the autograder failed (the
instructor reruns it).  The hidden inputs are keyed by the course secret and
the submission's id (:func:`~reinforce_edu.grading.official.submission_secret`).
In an official grade the student's printed output is only in a hidden test.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import importlib.metadata
import io
import json
import os
import secrets
import shutil
import stat
import sys
import time
import zipfile
from typing import Sequence

from .batch import _student_timeout, grade_student
from .cli import check_limit_flags
from .engine import GradeSettings
from .exercises import get
from .files import Discovery, batch_folder, discover
from .official import batch_mode, fingerprint, load_secret, submission_secret
from .report import remove_results, write_json
from .sandbox import Limits
from .spec import Exercise

CONFIG_NAME = "reinforce_edu_autograder.json"
SECRET_NAME = "reinforce_edu_secret.txt"
DISTRIBUTION = "reinforce-edu"

SETUP_SH = r"""#!/usr/bin/env bash
# Gradescope runs this once, as root, when it builds the autograder image.
set -euo pipefail
cd "$(dirname "$0")"
# bubblewrap (and setpriv from util-linux) make the official sandbox: without them run_autograder refuses to grade.
if command -v apt-get >/dev/null; then
    apt-get update -qq
    apt-get install -y -qq bubblewrap util-linux python3-pip
fi
command -v bwrap >/dev/null || { echo "setup.sh: bubblewrap is missing (apt-get install -y bubblewrap)" >&2; exit 1; }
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
exec "${REINFORCE_EDU_PYTHON:-python3}" -I -m reinforce_edu.grading.gradescope run --root "$ROOT" \
    --config "$(cd "$(dirname "$0")" && pwd)/reinforce_edu_autograder.json"
"""


def build_bundle(exercises: Sequence[Exercise | str], out: str, settings: GradeSettings | None = None,
                 secret_file: str | None = None, weak: bool = False) -> tuple[str, str | None]:
    """Write the autograder zip for ``exercises`` to ``out``: ``(out, the secret file written beside it or None)``.

    The course secret is read from ``secret_file``, or made here and written beside the zip (mode 0600).
    """
    chosen = [get(e) if isinstance(e, str) else e for e in exercises]
    if not chosen:
        raise ValueError("name at least one exercise for the bundle (for example ex02 ex13)")
    settings = settings or GradeSettings()
    secret_text = load_secret(secret_file).hex() if secret_file else secrets.token_hex(32)
    config = {"exercises": [e.id for e in chosen], "timeout": settings.limits.timeout,
              "memory_mb": settings.limits.memory_mb, "budget": settings.check_budget, "weak_sandbox": weak}
    wheel_name, wheel = build_wheel()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    temporary = f"{out}.tmp{os.getpid()}"
    with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as bundle:
        for name, text, mode in (("setup.sh", SETUP_SH, 0o755), ("run_autograder", RUN_AUTOGRADER, 0o755),
                                 (CONFIG_NAME, json.dumps(config, indent=2) + "\n", 0o644),
                                 (SECRET_NAME, secret_text + "\n", 0o600), (wheel_name, wheel, 0o644)):
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))  # the same tree, the same zip
            info.external_attr = (stat.S_IFREG | mode) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            bundle.writestr(info, text)
    os.replace(temporary, out)
    written = None
    if not secret_file:
        written = os.path.splitext(out)[0] + ".secret"
        descriptor = os.open(written, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(descriptor, "w") as stream:
            stream.write(secret_text + "\n")
    return out, written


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
    """Grade ``root/submission`` (official mode) into ``root/results/results.json``; returns the document."""
    started = time.monotonic()
    with open(config_path, encoding="utf-8") as stream:
        config = json.load(stream)
    chosen = [get(key) for key in config["exercises"]]
    source = os.path.dirname(os.path.abspath(config_path))
    limits = Limits(timeout=float(config.get("timeout", 2.0)), memory_mb=int(config.get("memory_mb", 512)))
    course = load_secret(os.path.join(source, SECRET_NAME))
    identity = submission_id(root)
    settings = GradeSettings(limits=limits, check_budget=float(config.get("budget", 20.0)), show_hidden=True,
                             secret=submission_secret(course, identity))
    submission = os.path.join(root, "submission")
    results = os.path.join(root, "results", "results.json")
    remove_results(results)  # only this run's results: a grader error leaves none
    try:
        mode = batch_mode(None, weak=bool(config.get("weak_sandbox")))
    except RuntimeError as error:
        return {"grader_error": True, "output": f"grader error: {error}; no grade was given (not your code's fault)"}
    found = discover(submission, chosen) if os.path.isdir(submission) else Discovery()
    work = batch_folder()
    try:
        result = grade_student(submission, found, chosen, settings, mode, work, 0, _student_timeout(chosen, settings))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    document = result["instructor"]
    document["output"] = (f"status: {result['status']}\n" * (result["status"] != "graded") + document["output"]
                          + f"\nhidden inputs: the course secret (fingerprint {fingerprint(course)}), "
                            f"keyed by the submission id ({identity})")
    document["execution_time"] = round(time.monotonic() - started, 3)
    if None in result["scores"].values():  # a grader error: no results.json, so Gradescope records no score
        return {"grader_error": True, "output": document["output"]}
    write_json(results, document)  # once, atomically, after every check
    return document


def submission_id(root: str) -> str:
    """``submission_<id>``: Gradescope's id of this submission (submission_metadata.json), as its export names the
    folder; ``submission`` where there is none."""
    try:
        with open(os.path.join(root, "submission_metadata.json"), encoding="utf-8") as stream:
            number = json.load(stream)["id"]
        return f"submission_{int(number)}"
    except (OSError, ValueError, KeyError, TypeError):
        return "submission"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``gradescope`` on the subparsers of the ``reinforce-edu`` command."""
    parser = subparsers.add_parser("gradescope", help="write a Gradescope autograder zip (see exercises/README.md)",
                                   description="Write the zip to upload as a Gradescope programming assignment's "
                                               "autograder: setup.sh, run_autograder, the package's wheel.")
    parser.add_argument("exercises", nargs="+", metavar="EXERCISE", help="exercises to grade (id, key or file name)")
    parser.add_argument("--out", default="autograder.zip", help="the zip to write (default: autograder.zip)")
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds one call may take (default 2)")
    parser.add_argument("--memory-mb", type=int, default=512, help="memory the student's process may add")
    parser.add_argument("--secret-file", metavar="PATH",
                        help="the course secret of the hidden inputs (default: make one, written beside the zip)")
    parser.add_argument("--weak-sandbox", action="store_true",
                        help="let the bundle grade with the weaker sandbox where bubblewrap does not work there "
                             "(said on every report)")
    parser.set_defaults(func=_command)
    return parser


def _command(args) -> int:
    check_limit_flags(args.timeout, args.memory_mb)
    settings = GradeSettings(limits=Limits(timeout=args.timeout, memory_mb=args.memory_mb))
    out, written = build_bundle(args.exercises, args.out, settings, args.secret_file, args.weak_sandbox)
    print(f"wrote {out}: upload it as the autograder of a Gradescope programming assignment "
          f"(exercises {', '.join(get(e).id for e in args.exercises)})")
    if written:
        print(f"wrote {written}: the course secret (fingerprint {fingerprint(load_secret(written))}); keep it "
              f"private, and grade a batch like the bundle with --secret-file {written}")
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
        if document.get("grader_error"):  # Gradescope shows "the autograder failed to execute": no score recorded
            print(document["output"])
            return 1
        print(document["output"].splitlines()[0])
        return 0
    return args.func(args)


def _digest(data: bytes) -> str:
    return base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


if __name__ == "__main__":
    sys.exit(main())
