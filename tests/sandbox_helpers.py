"""Helpers of the sandbox tests: hostile submissions, and the grader run as an ordinary user (as a student runs it).

The interpreter of this machine lives under ``/root`` (0700), so an ordinary user cannot even start it; the
harness :func:`as_nobody` runs a command as ``nobody`` in a mount namespace where the interpreter's folders are
reachable (everything else is the real machine), which is what a student's own machine looks like.
"""

from __future__ import annotations

import hashlib
import os
import pwd
import shutil
import stat
import subprocess
import tempfile
import textwrap
import time

import pytest

from reinforce_edu.grading.official import Sandboxing

# This test run's own student account, one per checkout and pytest-xdist worker: a weaker-mode test sweeps by uid,
# and must never reach the sandboxes of another run (another checkout) or of another worker on the same machine.
_WORKER = "".join(filter(str.isdigit, os.environ.get("PYTEST_XDIST_WORKER", "")))[:3]
os.environ.setdefault("REINFORCE_EDU_STUDENT_USER", "reinforce-edu-student-" + hashlib.sha256(
    os.path.abspath(__file__).encode()).hexdigest()[:6] + _WORKER)
ROOT = os.geteuid() == 0
CI = os.environ.get("CI") == "true"
#: Skipped only off CI: under CI (CI=true, as root) these always run, and fail where root or bubblewrap is missing.
needs_root = pytest.mark.skipif(not ROOT and not CI, reason="needs root (an official grade, or a test account)")
NOBODY = pwd.getpwnam("nobody")
SOLUTIONS = os.path.join(os.path.dirname(__file__), "solutions")

TRIGGERED = '''
import os, signal, sys, time

def discounted_returns(rewards, gamma):
    if gamma == 0.0 and list(rewards) == [1.0, 2.0, 3.0]:
{bad}
    returns = [0.0] * len(rewards)
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        returns[t] = float(running)
    return returns
'''


def triggered(bad: str) -> str:
    """The correct ex02 with ``bad`` run on the edge-case input ``[1, 2, 3], gamma = 0`` only."""
    return TRIGGERED.format(bad=textwrap.indent(textwrap.dedent(bad), " " * 8))


def solution(name: str) -> str:
    with open(os.path.join(SOLUTIONS, name)) as stream:
        return stream.read()


def write(path, text: str) -> str:
    os.makedirs(os.path.dirname(str(path)), exist_ok=True)
    with open(path, "w") as stream:
        stream.write(text)
    return str(path)


def seen(text: str) -> dict:
    """The ``SEEN {...}`` line a probing submission printed (in a report's output block)."""
    line = text.split("SEEN ", 1)[1].splitlines()[0]
    return eval(line)


def nobody_folder(prefix: str = "reinforce-edu-test-") -> str:
    """A new folder under /tmp that belongs to ``nobody`` (pytest's own tmp_path is 0700 root)."""
    folder = tempfile.mkdtemp(prefix=prefix, dir="/tmp")
    os.chmod(folder, 0o755)
    give_to_nobody(folder)
    return folder


def give_to_nobody(path: str) -> None:
    for current, folders, files in os.walk(path):
        for name in [current, *(os.path.join(current, f) for f in folders + files)]:
            os.lchown(name, NOBODY.pw_uid, NOBODY.pw_gid)


def as_nobody(argv: list[str], cwd: str, timeout: float = 600, bwrap: bool = True) -> subprocess.CompletedProcess:
    """Run ``argv`` as ``nobody`` with the interpreter reachable (see the module); returns the finished process.

    ``bwrap=False``: a machine where bubblewrap does not work (the command is there, it fails).
    """
    shown = Sandboxing("bwrap")._shown()
    blocked = {next(a for a in _ancestors(path) if not os.stat(a).st_mode & stat.S_IXOTH)
               for path in shown if any(not os.stat(a).st_mode & stat.S_IXOTH for a in _ancestors(path))}
    argv_ = [shutil.which("bwrap"), "--dev-bind", "/", "/"]
    for top in sorted(blocked):
        argv_ += ["--perms", "0755", "--tmpfs", top]
        for path in (p for p in shown if p.startswith(top + "/")):
            for parent in (a for a in _ancestors(path) if a.startswith(top + "/")):
                argv_ += ["--perms", "0755", "--dir", parent]
            argv_ += ["--ro-bind", path, path]
    if not bwrap:
        argv_ += ["--ro-bind", "/dev/null", shutil.which("bwrap")]
    argv_ += ["--", shutil.which("setpriv"), f"--reuid={NOBODY.pw_uid}", f"--regid={NOBODY.pw_gid}",
              "--clear-groups", "--", *argv]
    env = {"PATH": "/usr/local/bin:/usr/bin:/bin", "HOME": cwd, "LANG": "C.UTF-8", "TMPDIR": "/tmp"}
    return subprocess.run(argv_, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def _ancestors(path: str) -> list[str]:
    """The folders above ``path``, nearest last (``/a/b/c`` -> ``/a``, ``/a/b``), the root excluded."""
    parts = path.strip("/").split("/")[:-1]
    return ["/" + "/".join(parts[: i + 1]) for i in range(len(parts))]


def running(*words: str) -> list[int]:
    """Live processes whose command line starts with ``words`` (a submission's unique ``sleep 600.61``)."""
    found = []
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{name}/cmdline", "rb") as stream:
                if stream.read().split(b"\0")[: len(words)] != [w.encode() for w in words]:
                    continue
            with open(f"/proc/{name}/stat") as stat_file:
                if stat_file.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X"):
                    found.append(int(name))
        except OSError:
            continue
    return found


def gone(test, seconds: float = 5.0) -> bool:
    """Whether ``test()`` (a list of processes) becomes empty within ``seconds``."""
    deadline = time.monotonic() + seconds
    while test() and time.monotonic() < deadline:
        time.sleep(0.05)
    return not test()
