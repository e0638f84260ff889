"""How long a student waits for a grade: `reinforce-edu grade FILE` on a correct solution, against `python -c pass`.

Each command runs as a fresh process, the way a student runs it, interleaved with the others (pass, then each
grading, then pass again, ...) so that they share the machine's load; the table gives the median wall time of
``--repeats`` runs, its range, and the median less that of ``python -c pass`` (the interpreter's own start).  The
load average is printed before and after, and the CPU time (user + system, the command and every process it
started) beside each wall time: on a loaded machine the wall time waits for the other jobs, the CPU time much
less.  The solutions are the correct, torch-free reference solutions of tests/solutions.

Run as root, the gradings run as an unprivileged account instead (``--as-user``, default ``nobody``), as a
student's would: with ``runuser``, inside a private mount namespace in which the interpreter's folders are
reachable by that account when one of their parents is not (here the interpreter lives under /root, mode 0700).
Every command of the table, ``python -c pass`` included, runs the same way, so the wrapper's own cost is in every row.

    .venv/bin/python benchmarks/bench_grade.py                      # ex07 and ex12, 7 runs each
    .venv/bin/python benchmarks/bench_grade.py --all --repeats 5    # every exercise
    .venv/bin/python benchmarks/bench_grade.py --before /tmp/old    # and an older tree's grader, interleaved

``--before PATH`` also times the grader of another tree of the repository (for example ``git archive 7dbce14
reinforce_edu tests/solutions | tar -x -C /tmp/old``), run from the same interpreter with ``PYTHONPATH=PATH`` on
its own solutions, in the same interleaved rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from reinforce_edu.grading.exercises import MODULES

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "tests" / "solutions"
#: The target of issue 20 (item 5): a correct torch-free solution graded within this many seconds.
TARGET = 1.0


def _blocked_parent(path: Path) -> Path | None:
    """The first folder on the way to ``path`` that other accounts cannot enter (mode without o+x), if any."""
    for parent in reversed(path.parents):
        if parent != Path("/") and not os.stat(parent).st_mode & 0o001:
            return parent
    return None


def student_wrapper(user: str) -> tuple[list[str], str]:
    """A command prefix that runs the rest as ``user``, and what it does (empty when not root)."""
    if os.geteuid() != 0:
        return [], f"as this user (uid {os.getuid()}), not root"
    python = Path(os.path.realpath(sys.executable))
    blocked = _blocked_parent(python)
    if blocked is None:
        return ["runuser", "-u", user, "--"], f"as {user}, with runuser"
    inside = blocked / python.relative_to(blocked).parts[0]  # e.g. /root/.pyenv under the 0700 /root
    script = (f'set -e; t=$(mktemp -d); mount --bind "{inside}" "$t"; mount -t tmpfs -o mode=0711 tmpfs "{blocked}"; '
              f'mkdir -p "{inside}"; mount --bind "$t" "{inside}"; exec runuser -u {user} -- "$@"')
    how = (f"as {user}, with runuser, in a private mount namespace where {blocked} (mode "
           f"{oct(os.stat(blocked).st_mode & 0o777)}) is an empty 0711 tmpfs holding only {inside}")
    return ["unshare", "--mount", "--propagation", "private", "sh", "-c", script, "sh"], how


def commands(exercises: list[str], wrapper: list[str], before: Path | None = None) -> dict[str, list[str]]:
    python = sys.executable
    out = {"python -c pass": wrapper + [python, "-c", "pass"]}
    script = Path(python).with_name("reinforce-edu")
    for tree, label in ((before, "before: "), (ROOT, "")) if before is not None else ((ROOT, ""),):
        prefix = ["env", f"PYTHONPATH={tree}"] if tree != ROOT else []
        for exercise in exercises:
            path = str(next((tree / "tests" / "solutions").glob(f"{exercise}_*.py")))
            # -I, as the README says (the module entry refuses the working folder on sys.path); an older tree is
            # found through PYTHONPATH, which -I would ignore, and has no such refusal
            isolated = ["-I"] if tree == ROOT else []
            out[f"{label}python {'-I ' if isolated else ''}-m reinforce_edu.grading {exercise}"] = wrapper + prefix + [
                python, *isolated, "-m", "reinforce_edu.grading", path]
            if script.exists():
                out[f"{label}reinforce-edu grade {exercise}"] = wrapper + prefix + [str(script), "grade", path]
    return out


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def measure(runs: dict[str, list[str]], repeats: int) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Wall and CPU seconds of each command, ``repeats`` interleaved rounds."""
    times: dict[str, list[float]] = {name: [] for name in runs}
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, command in runs.items():
            started, used = time.perf_counter(), _cpu()
            done = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=tempfile.gettempdir())
            times[name].append(time.perf_counter() - started)
            cpu[name].append(_cpu() - used)
            if name != "python -c pass" and (done.returncode != 0 or b"all checks pass" not in done.stdout):
                raise SystemExit(f"{name} did not give full marks (exit {done.returncode}):\n{done.stdout.decode()}")
    return times, cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("exercises", nargs="*", default=["ex07", "ex12"], help="exercise ids (default: ex07 ex12)")
    parser.add_argument("--all", action="store_true", help="every exercise")
    parser.add_argument("--repeats", type=int, default=7, help="runs of each command (default 7)")
    parser.add_argument("--as-user", default="nobody", help="the account the commands run as when root")
    parser.add_argument("--before", metavar="PATH", type=Path, help="also time the grader of this older tree")
    parser.add_argument("--json", metavar="PATH", help="also write every time to a JSON file")
    options = parser.parse_args(argv)
    exercises = [module[:4] for module in MODULES] if options.all else options.exercises
    wrapper, how = student_wrapper(options.as_user)
    if wrapper and not shutil.which(wrapper[0]):
        raise SystemExit(f"{wrapper[0]} is not installed (util-linux)")
    before = os.getloadavg()
    started = time.monotonic()
    times, cpu = measure(commands(exercises, wrapper, options.before), options.repeats)
    after = os.getloadavg()
    floor = statistics.median(times["python -c pass"])
    print(f"{options.repeats} interleaved runs of each command, {how}; load average (1, 5, 15 min) "
          f"{before[0]:.2f} {before[1]:.2f} {before[2]:.2f} before, {after[0]:.2f} {after[1]:.2f} {after[2]:.2f} "
          f"after; {time.monotonic() - started:.0f} s")
    print("| command | median wall s | min | max | median - python -c pass | median CPU s |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"| `{name}` | {median:.3f} | {min(values):.3f} | {max(values):.3f} | {median - floor:+.3f} | "
              f"{statistics.median(cpu[name]):.3f} |")
    gradings = {name: statistics.median(v) for name, v in times.items()
                if name != "python -c pass" and not name.startswith("before")}
    slowest = max(gradings, key=gradings.get)
    print(f"slowest grading: {slowest}, {gradings[slowest]:.3f} s (target {TARGET:g} s: "
          f"{'met' if gradings[slowest] <= TARGET else 'not met'})")
    if options.json:
        Path(options.json).write_text(json.dumps({"how": how, "load_before": before, "load_after": after,
                                                  "times": times, "cpu": cpu}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
