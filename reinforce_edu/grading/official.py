r"""Official mode: student code contained by the operating system, when the grader runs as root.

In an instructor batch (``reinforce-edu grade --instructor``) and in the
Gradescope bundle, a grader running as root grades in **official mode**.  The
student's process is not forked from the grader: it is a fresh interpreter
started inside a sandbox by a well-kept tool,

* bubblewrap (``bwrap --unshare-pid --unshare-net --unshare-ipc --die-with-parent
  --new-session --proc /proc``): its own PID namespace, no network, its own
  ``/proc`` (the grader's processes are not even visible), the whole file
  system read-only, a private ``/tmp``, and empty folders mounted over the
  results and output folders, the other students' submissions and the
  reference solutions; or, without bubblewrap,
* ``unshare --pid --fork --kill-child --mount-proc`` from util-linux (its own
  PID namespace and ``/proc``; the files are then protected by their
  permissions only);

and, before it loads the submission, the child drops to an unprivileged
account (``reinforce-edu-student``, created with ``useradd --system`` when
absent; ``nobody`` if that fails), with no supplementary groups, no new
privileges (``PR_SET_NO_NEW_PRIVS``) and a process limit (``RLIMIT_NPROC``).
When a check ends badly the grader kills the sandbox's process group; the
PID namespace dies with its first process, taking every process the student
started with it, whatever session or group they moved to; the grader then
also kills every process left with the student account's uid, and checks that
none is left.

The grader itself is not dumpable (``prctl(PR_SET_DUMPABLE, 0)``) and runs as
another user, so ``ptrace`` and ``/proc/<grader>/mem`` are closed to the child
even without the namespace.  Deadlines are the parent's (``time.monotonic``),
re-checked after every read; see :mod:`reinforce_edu.grading.sandbox`.

When the grader is not root (a student's own machine) it runs in **practice
mode** (a forked child under the same user) and says so in one line.
"""

from __future__ import annotations

import functools
import os
import pwd
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

#: The account that runs student code in official mode.
STUDENT_USER = "reinforce-edu-student"
#: Processes (threads included) the student account may have at once.
PROCESS_LIMIT = 64
#: How the report says which mode graded it (one line).
PRACTICE_LINE = ("practice mode: your code ran as this user in a forked process, not in an operating-system "
                 "sandbox (an official grade runs the grader as root)")
_PR_SET_DUMPABLE = 4
_PIDNS = re.compile(r"pid:\[\d+\]")


@dataclass(frozen=True)
class Official:
    """How official mode contains a student's process.

    Attributes
    ----------
    uid, gid : int
        The unprivileged account the child switches to.
    tool : str
        ``"bwrap"`` or ``"unshare"``: what gives the child its own PID namespace; ``"none"`` where the
        container forbids namespaces (the account, the process limit and the uid sweep still hold).
    hidden : tuple of str
        Folders the child must not see (bubblewrap mounts an empty folder over each).
    visible : tuple of str
        Folders under a hidden one that the child needs (read-only), such as its private copy.
    process_limit : int
        ``RLIMIT_NPROC`` of the child (processes and threads of the student account).
    """

    uid: int
    gid: int
    tool: str
    hidden: tuple[str, ...] = ()
    visible: tuple[str, ...] = ()
    process_limit: int = PROCESS_LIMIT
    user: str = STUDENT_USER

    def line(self) -> str:
        """The report's one line about the mode."""
        if self.tool == "none":
            return (f"official mode: your code ran as user {self.user} (uid {self.uid}), with at most "
                    f"{self.process_limit} processes (no PID namespace here: leftover processes are killed by uid)")
        where = {"bwrap": "bubblewrap", "unshare": "unshare (util-linux)"}.get(self.tool, self.tool)
        return (f"official mode: your code ran as user {self.user} (uid {self.uid}) in its own PID namespace "
                f"({where}), with at most {self.process_limit} processes")

    def with_paths(self, hidden=(), visible=()) -> "Official":
        """A copy that also hides ``hidden`` and shows ``visible`` (read-only)."""
        return Official(self.uid, self.gid, self.tool, _unique(self.hidden + tuple(map(_real, hidden))),
                        _unique(self.visible + tuple(map(_real, visible))), self.process_limit, self.user)

    def with_visible(self, *paths: str) -> "Official":
        """A copy that also shows ``paths`` (read-only), for example the folder of the file graded."""
        return self.with_paths(visible=paths)

    def command(self, python: str, bootstrap: list[str]) -> list[str]:
        """The command line that starts ``python bootstrap...`` inside the sandbox."""
        if self.tool == "bwrap":
            argv = [shutil.which("bwrap") or "bwrap", "--ro-bind", "/", "/", "--dev", "/dev", "--proc", "/proc",
                    "--unshare-pid", "--unshare-net", "--unshare-ipc",
                    "--unshare-uts", "--die-with-parent", "--new-session"]
            hidden = _unique(("/tmp", "/dev/shm") + self.hidden)  # a private, empty /tmp too
            mounts = [(path, ["--tmpfs", path]) for path in hidden if os.path.isdir(path)]
            mounts += [(path, ["--ro-bind", path, path]) for path in self.visible
                       if os.path.exists(path) and any(_under(path, folder) for folder in hidden)]
            for _, mount in sorted(mounts, key=lambda item: item[0].rstrip("/").count("/")):  # outer folders first
                argv += mount
            return argv + ["--chdir", "/tmp", "--", python, *bootstrap]
        if self.tool == "unshare":
            return [shutil.which("unshare") or "unshare", "--pid", "--fork", "--kill-child", "--mount-proc",
                    python, *bootstrap]
        return [python, *bootstrap]  # "none": the child still drops to the student account before it loads code

    def sweep(self, namespace: str | None = None, timeout: float = 2.0) -> int:
        """Kill what is left of a sandbox; the number of processes still alive after ``timeout`` s (0 normally).

        With ``namespace`` (``"pid:[inode]"``, read by the sandbox before the student's code ran), every process
        in that PID namespace: precise, so two graders on one machine never touch each other's students.  Without
        it (tool ``"none"``), every process of the student account -- only the dedicated account: processes of
        ``nobody`` are counted, never killed.  Nothing outside the sandbox can be signalled: the grader's own
        namespace and those of its parent and of pid 1 are refused, so are uid 0 and the grader's uids, and each
        process is checked again through a pidfd (which cannot be reused) just before the signal.
        """
        if namespace is None and self.tool != "none":
            return 0  # the sandbox never reached the student's code; nothing of it can be left
        if namespace is not None and not _namespace_allowed(namespace):
            # The "sandbox" reported the grader's own PID namespace (or an ancestor's): its PID namespace was never
            # made. Killing "every process in it" would kill every process on the machine: the uid sweep instead.
            namespace = None
        if namespace is None and not _sweepable_uid(self.uid):
            return len(user_processes(self.uid)) if self.uid not in _protected_uids() else 0
        give_up = time.monotonic() + timeout
        while True:
            if namespace is not None:
                alive = namespace_processes(namespace)
                belongs = functools.partial(_in_namespace, namespace=namespace)
            else:
                alive = user_processes(self.uid)
                belongs = functools.partial(_has_uid, uid=self.uid)
            for pid in alive:
                kill_checked(pid, belongs)
            if not alive or time.monotonic() > give_up:
                return len(alive)
            time.sleep(0.01)


@dataclass
class Mode:
    """The grading mode of a run: ``official`` is ``None`` in practice mode."""

    official: Official | None = None
    notes: list[str] = field(default_factory=list)

    def line(self) -> str:
        return self.official.line() if self.official is not None else PRACTICE_LINE


def is_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def detect(required: bool = False) -> Mode:
    """Official mode when root, else practice mode (``required``: raise ``RuntimeError`` instead).

    The sandbox tool is bubblewrap if it works here, else ``unshare``, else
    ``"none"`` (a container that forbids namespaces), said in ``notes``.
    """
    if not is_root():
        if required:
            raise RuntimeError("official mode needs root (run the grader as root, as Gradescope does)")
        return Mode()
    notes = []
    tool = "bwrap" if _works(["bwrap", "--ro-bind", "/", "/", "--proc", "/proc", "--dev", "/dev", "--unshare-pid",
                              "--unshare-net", "--die-with-parent", "--", "true"]) else ""
    if not tool:
        notes.append("bubblewrap is missing or does not work here (apt-get install bubblewrap); using unshare")
        if _works(["unshare", "--pid", "--fork", "--kill-child", "--mount-proc", "true"]):
            tool = "unshare"
    if not tool:  # a container that forbids namespaces: still another user, a process limit, and the uid sweep
        notes.append("neither bwrap nor unshare can create a PID namespace here (apt-get install bubblewrap "
                     "util-linux, or allow namespaces in the container); student code runs as another user only")
        tool = "none"
    uid, gid, user = student_account()
    lock_down_grader()
    return Mode(Official(uid, gid, tool, hidden=default_hidden(), visible=default_visible(), user=user), notes)


def student_account() -> tuple[int, int, str]:
    """``(uid, gid, name)`` of the account for student code: created with ``useradd --system`` when absent."""
    for attempt in range(2):
        try:
            entry = pwd.getpwnam(STUDENT_USER)
            return entry.pw_uid, entry.pw_gid, STUDENT_USER
        except KeyError:
            if attempt == 0 and shutil.which("useradd"):
                subprocess.run(["useradd", "--system", "--user-group", "--no-create-home", "--home-dir", "/nonexistent",
                                "--shell", "/usr/sbin/nologin", STUDENT_USER], capture_output=True, check=False)
    entry = pwd.getpwnam("nobody")
    return entry.pw_uid, entry.pw_gid, "nobody"


def lock_down_grader() -> None:
    """``prctl(PR_SET_DUMPABLE, 0)``: no ptrace, and /proc/<grader>/mem is closed to other users."""
    try:
        import ctypes  # optional: only Linux has prctl; elsewhere the grader cannot be locked this way

        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_DUMPABLE, 0, 0, 0, 0)
    except (OSError, AttributeError, ImportError):
        pass


def default_hidden() -> tuple[str, ...]:
    """Folders no student process should see: the repository's tests (reference solutions) and the grader."""
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    candidates = [os.path.join(os.path.dirname(package), "tests"), os.path.join(os.path.dirname(__file__), "exercises"),
                  os.environ.get("REINFORCE_EDU_SOLUTIONS", ""), "/root", "/autograder/results",
                  "/autograder/submission", "/autograder/source"]
    return _unique(tuple(_real(path) for path in candidates if path and os.path.isdir(path)))


def default_visible() -> tuple[str, ...]:
    """What the child needs even under a hidden folder: the interpreter, its environment and the library."""
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return _unique(tuple(_real(path) for path in (sys.base_prefix, sys.prefix, package) if path))


def user_processes(uid: int) -> list[int]:
    """Every live process whose real, effective, saved or file-system uid is ``uid`` (Linux /proc; no zombies)."""
    if uid in _protected_uids():
        raise ValueError(f"refusing to list the processes of uid {uid}: that is the grader's own (or root's) account")
    return [int(name) for name in os.listdir("/proc")
            if name.isdigit() and int(name) != os.getpid() and _has_uid(int(name), uid)]


def namespace_processes(namespace: str) -> list[int]:
    """Every live process in the PID namespace ``namespace`` (as ``/proc/<pid>/ns/pid`` names it; no zombies)."""
    if not _namespace_allowed(namespace):
        raise ValueError(f"refusing to list the PID namespace {namespace} of the grader (or of its parent, or of "
                         "pid 1) as a sandbox's")
    return [int(name) for name in os.listdir("/proc")
            if name.isdigit() and int(name) != os.getpid() and _in_namespace(int(name), namespace)]


def kill_checked(pid: int, belongs: Callable[[int], bool]) -> bool:
    """``SIGKILL`` ``pid`` if ``belongs(pid)`` still holds once a pidfd pins the process; whether it was sent.

    Never pid ``<= 1``, never a process group, never the grader or its parent.  The check runs after
    ``pidfd_open``, so a pid reused between the listing and the signal is never hit: the pidfd names the
    process that was listed, and if that one has gone the signal fails instead of reaching a newcomer.
    """
    if pid <= 1 or pid in (os.getpid(), os.getppid()):
        return False
    try:
        descriptor = os.pidfd_open(pid)
    except (AttributeError, OSError):
        descriptor = None
    try:
        if not belongs(pid):
            return False
        if descriptor is not None:
            signal.pidfd_send_signal(descriptor, signal.SIGKILL)
        else:  # no pidfd (an old kernel): the plain signal, right after the check
            os.kill(pid, signal.SIGKILL)
        return True
    except OSError:
        return False
    finally:
        if descriptor is not None:
            os.close(descriptor)


def _has_uid(pid: int, uid: int) -> bool:
    """Whether ``pid`` is a live (not zombie) process with ``uid`` among its uids."""
    if uid in _protected_uids():
        return False
    try:
        with open(f"/proc/{pid}/status") as status:
            fields = dict(line.split(":", 1) for line in status if ":" in line)
        return fields.get("State", "Z").split()[0] not in ("Z", "X") and uid in {int(v) for v in fields["Uid"].split()}
    except (OSError, ValueError, KeyError, IndexError):
        return False


def _in_namespace(pid: int, namespace: str) -> bool:
    """Whether ``pid`` is a live (not zombie) process in the PID namespace ``namespace``."""
    if not _namespace_allowed(namespace):
        return False
    try:
        if os.readlink(f"/proc/{pid}/ns/pid") != namespace:
            return False
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")  # a zombie is dead: nothing to kill
    except (OSError, IndexError):
        return False


def _protected_namespaces() -> set[str]:
    """PID namespaces no sweep may touch: the grader's own, its parent's and pid 1's (where readable)."""
    found = set()
    for pid in ("self", str(os.getppid()), "1"):
        try:
            found.add(os.readlink(f"/proc/{pid}/ns/pid"))
        except OSError:
            continue
    return found


def _namespace_allowed(namespace: str) -> bool:
    """Whether ``namespace`` may be swept: a sandbox's, never the grader's (unknown: never)."""
    try:
        os.readlink("/proc/self/ns/pid")
    except OSError:
        return False  # cannot tell which namespace is the grader's: sweep none by namespace
    return bool(_PIDNS.fullmatch(namespace)) and namespace not in _protected_namespaces()


def _sweepable_uid(uid: int) -> bool:
    """Only the dedicated student account is swept by uid (never root, the grader, ``nobody`` or another)."""
    try:
        return uid not in _protected_uids() and pwd.getpwuid(uid).pw_name == STUDENT_USER
    except KeyError:
        return False


def _protected_uids() -> set[int]:
    """uids no sweep may touch: root, the grader's own (real, effective, saved), its parent's and pid 1's."""
    found = {0, *os.getresuid()}
    for pid in (os.getppid(), 1):
        try:
            with open(f"/proc/{pid}/status") as status:
                for line in status:
                    if line.startswith("Uid:"):
                        found |= {int(v) for v in line.split()[1:]}
                        break
        except (OSError, ValueError):
            continue
    return found


def _works(argv: list[str]) -> bool:
    if shutil.which(argv[0]) is None:
        return False
    try:
        return subprocess.run(argv, capture_output=True, timeout=30, check=False).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


def _under(path: str, folder: str) -> bool:
    return path != folder and path.startswith(folder.rstrip("/") + "/")


def _real(path: str) -> str:
    return os.path.realpath(os.path.abspath(path))


def _unique(paths: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(paths))


def python_executable() -> str:
    return sys.executable or shutil.which("python3") or "python3"
