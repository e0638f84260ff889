r"""How a batch or an official grade contains student code: bubblewrap, or a weaker mode asked for by name.

**Official mode** (root: instructor batches, the Gradescope bundle) is
``bwrap ... -- setpriv --reuid U --regid G --clear-groups --no-new-privs ... python -I -S child.py CONFIG``:
a read-only file system made only of what Python needs (``/usr``, ``/etc``,
the interpreter, its site-packages and the library, wherever they live: each
folder on the way is made 0755, so an interpreter under ``/root`` works; the
grader's exercise modules hidden), the student's private copy read-only at
``/submission``, an empty private ``/tmp`` and ``/dev/shm``, new PID, IPC,
network and UTS namespaces, a new session, ``--die-with-parent``, and the
account ``reinforce-edu-student`` with no groups, capabilities or new
privileges.  Nothing else exists in it: no ``tests/``, no other submission,
no earlier grade.  When the sandbox ends its PID namespace dies with its first
process, taking everything the student started; with private ``/tmp``,
``/dev/shm`` and IPC nothing else survives.  Without bubblewrap official mode
**refuses** with the command that installs it (:data:`INSTALL`), unless
``--weak-sandbox`` asks for the weaker mode (the account and hard limits,
``unshare``'s namespaces where allowed, a uid sweep, files protected by their
permissions only), which every report names.

**Practice batches** (not root) use bubblewrap with ``--unshare-user`` (the
same view, as the grader's own user), or with ``--weak-sandbox`` a seccomp
filter and hard limits, with ``-S``, ``-B`` and an unwritable
``pycache_prefix`` so that no student's ``.pth`` or ``.pyc`` reaches a later
process.  A single practice file is forked (:mod:`reinforce_edu.grading.sandbox`).
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import os
import pwd
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Callable

from .confinement import prctl

#: The account that runs student code in official mode (``REINFORCE_EDU_STUDENT_USER`` may name another one whose
#: name starts like it: two graders on one machine, two test runs for example, each need their own).
STUDENT_USER = "reinforce-edu-student"
#: The command that installs bubblewrap on Debian and Ubuntu.
INSTALL = "apt-get install -y bubblewrap"
#: Where the student's own files appear inside bubblewrap.
SUBMISSION = "/submission"
#: Size of the private /tmp and /dev/shm in bubblewrap.
TMPFS_BYTES = 64 << 20
#: The report's line in practice mode.
PRACTICE_LINE = "practice mode: not an official grade (your code ran as you, in a separate process)"
_SYSTEM = ("/usr", "/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32", "/etc")
#: What ``readlink /proc/self/ns/pid`` gives: the only namespace name a sandbox may report and the sweep accepts.
PID_NAMESPACE = re.compile(r"pid:\[\d+\]")


@dataclass(frozen=True)
class Sandboxing:
    """How student code is contained.

    Attributes
    ----------
    tool : str
        ``"bwrap"``, ``"unshare"`` (weak official mode) or ``"none"`` (weak: no namespaces).
    uid, gid : int, optional
        The student account (official mode); ``None``: the grader's own user (a practice batch).
    weak : bool
        The weaker mode, asked for with ``--weak-sandbox``.
    hidden : tuple of str
        Folders that must stay out of sight even where they lie under a folder the sandbox shows.
    practice : bool
        A practice grade run as root (``reinforce-edu grade FILE``): the official sandbox, without its secret.
    """

    tool: str
    uid: int | None = None
    gid: int | None = None
    user: str = STUDENT_USER
    weak: bool = False
    hidden: tuple[str, ...] = ()
    practice: bool = False

    @property
    def official(self) -> bool:
        return self.uid is not None

    @property
    def for_credit(self) -> bool:
        """Official mode proper (not a practice grade run as root): its hidden inputs come from a secret."""
        return self.official and not self.practice

    @property
    def seccomp(self) -> bool:
        """A practice child without bubblewrap's PID namespace gets the seccomp filter."""
        return not self.official and self.tool != "bwrap"

    def line(self) -> str:
        """The report's line about the mode."""
        who = f"as user {self.user} (uid {self.uid})" if self.official else "as the grader's own user"
        name = "practice mode" if self.practice else "official mode" if self.official else "practice batch"
        if self.tool == "bwrap":
            return (f"{name}: your code ran {who} in bubblewrap (read-only system, private /tmp, no network, its own "
                    "PID and IPC namespaces, hard limits)")
        if self.official:
            where = "unshare's PID, IPC and network namespaces" if self.tool == "unshare" else "no namespaces"
            return (f"{name}, WEAKER SANDBOX (no bubblewrap): your code ran {who} with hard limits and {where}; "
                    "files were protected by their permissions only")
        return (f"practice batch, WEAKER SANDBOX (--weak-sandbox): your code ran {who} with hard limits and a "
                "seccomp filter only; it could read and change that user's files")

    def inside(self, root: str, path: str) -> str:
        """Where the file ``path`` of the student's folder ``root`` is, as the sandbox sees it."""
        if self.tool != "bwrap":
            return path
        return os.path.join(SUBMISSION, os.path.relpath(path, root))

    def site_paths(self) -> list[str]:
        """The grader's site-packages folders: the child's ``sys.path`` beyond the standard library (``-S``)."""
        return [p for p in dict.fromkeys(sys.path) if p and os.path.isdir(p) and re.search(r"(site|dist)-packages", p)]

    def package_parent(self) -> str:
        """The folder that holds this ``reinforce_edu`` package (the child imports the library from there)."""
        return os.path.dirname(_package())

    def python(self, *arguments: str) -> list[str]:
        """``python -I -S`` (and, weak practice, no bytecode read or written) with ``arguments``."""
        flags = ["-I", "-S"] + (["-B", "-X", "pycache_prefix=/dev/null/pycache"] if self.seccomp else [])
        return [sys.executable or "python3", *flags, *arguments]

    def command(self, child_path: str, config: str, root: str) -> list[str]:
        """The command line that starts the child ``child_path CONFIG`` on the student's folder ``root``."""
        python = self.python(child_path, config)
        account = [] if not self.official else [
            shutil.which("setpriv") or "setpriv", f"--reuid={self.uid}", f"--regid={self.gid}", "--clear-groups",
            "--no-new-privs", "--inh-caps=-all", "--bounding-set=-all", "--"]
        if self.tool == "unshare":  # no --kill-child (util-linux 2.38 fails it at random): the group kill ends it
            return [shutil.which("unshare") or "unshare", "--pid", "--ipc", "--net", "--uts", "--fork",
                    "--mount-proc", *account, *python]
        if self.tool != "bwrap":
            return account + python
        argv = [shutil.which("bwrap") or "bwrap", "--unshare-pid", "--unshare-net", "--unshare-ipc", "--unshare-uts",
                "--die-with-parent", "--new-session"] + ([] if self.official else ["--unshare-user"])
        argv += ["--proc", "/proc", "--dev", "/dev"]
        for path in ("/tmp", "/dev/shm"):  # first: what the sandbox shows may lie under /tmp (a venv there)
            argv += ["--perms", "1777", "--size", str(TMPFS_BYTES), "--tmpfs", path]
        shown: list[str] = []
        for path in _SYSTEM:
            if os.path.islink(path):
                argv += ["--symlink", os.readlink(path), path]
            elif os.path.isdir(path):
                argv += ["--ro-bind", path, path]
                shown.append(path)
        made = {"/tmp", "/dev", "/dev/shm", "/proc"}
        for path in self._shown():
            if any(_within(path, top) for top in shown):
                continue
            for parent in _parents(path):
                if parent not in made and not any(_within(parent, top) for top in shown):
                    argv += ["--perms", "0755", "--dir", parent]
                    made.add(parent)
            argv += ["--ro-bind", path, path]
            shown.append(path)
        for path in self.hidden:  # the grader's exercise modules (references), solutions, ... even under a shown path
            if any(_within(path, top) for top in shown) and os.path.exists(path):
                argv += ["--tmpfs", path] if os.path.isdir(path) else ["--ro-bind", "/dev/null", path]
        argv += ["--ro-bind", root, SUBMISSION, "--chdir", SUBMISSION, "--remount-ro", "/", "--"]
        return argv + account + python

    def _shown(self) -> list[str]:
        """What of the grader's environment the sandbox shows: the interpreter, its site-packages, the library."""
        venv = os.path.dirname(os.path.dirname(os.path.abspath(sys.executable or "python3")))
        found = [sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix, *self.site_paths()]
        found += [venv] if os.path.isfile(os.path.join(venv, "pyvenv.cfg")) else []  # under -S, sys.prefix is not it
        parent = self.package_parent()
        found.append(parent if parent in self.site_paths() else _package())  # never a repository root
        return [p for p in dict.fromkeys(os.path.abspath(p) for p in found) if os.path.isdir(p)]

    def sweep(self, namespace: str | None = None, timeout: float = 2.0) -> int:
        """Kill what is left of a sandbox; the number of processes still alive after ``timeout`` s (0 normally).

        With ``namespace`` (``"pid:[inode]"``, read by the sandbox before the student's code ran), every process
        in that PID namespace: precise, so two graders on one machine never touch each other's students.  Where
        there is no PID namespace (``"none"``), every process of the student account (only the dedicated
        account, never root or the grader's uids); in the weaker modes also what that account left in ``/tmp``,
        ``/var/tmp`` and ``/dev/shm``.  The grader's own namespace, its parent's and pid 1's are refused, and
        each process is checked again through a pidfd just before the signal.
        """
        if namespace is not None and not _namespace_allowed(namespace):
            namespace = None  # the grader's own namespace (it was never made): never "every process in it"
        tests = [functools.partial(_in_namespace, namespace=namespace)] if namespace is not None else []
        if self.official and self.tool == "none" and _sweepable_uid(self.uid):  # no PID namespace to end it
            tests.append(functools.partial(_has_uid, uid=self.uid))
        give_up, alive = time.monotonic() + timeout, []
        while tests:
            alive = [(pid, test) for test in tests for pid in _processes(test)]
            for pid, test in alive:
                kill_checked(pid, test)
            if not alive or time.monotonic() > give_up:
                break
            time.sleep(0.01)
        if self.official and self.tool != "bwrap" and _sweepable_uid(self.uid):
            _remove_files_of(self.uid)
        return len({pid for pid, _ in alive})


def load_secret(path: str) -> bytes:
    """The course secret in ``path`` (hex text as ``reinforce-edu gradescope`` writes it, or raw bytes)."""
    with open(path, "rb") as stream:
        data = stream.read(4096)
    try:
        secret = bytes.fromhex(data.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        secret = data
    if len(secret) < 16:
        raise ValueError(f"the secret in {path!r} has {len(secret)} bytes; a course secret needs at least 16")
    return secret


def submission_secret(secret: bytes, submission: str) -> bytes:
    """The secret of one submission's inputs: ``HMAC(course secret, submission id)``.

    Every case seed is a keyed hash of this and the exercise and check (:func:`~reinforce_edu.grading.domains.
    case_seed`), so the official inputs are those of ``HMAC(secret, exercise, check, submission id)``: what one
    submission learns of its inputs (printed, raised, returned) is of no use to the next.  The id is the student's
    folder name in a batch and ``submission_<id>`` on Gradescope (the folder name of Gradescope's export), so an
    instructor batch of that export draws the same inputs and gives the same grade.
    """
    label = b"reinforce-edu submission\x00" + submission.encode("utf-8", "surrogateescape")
    return hmac.new(secret, label, hashlib.sha256).digest()


def fingerprint(secret: bytes) -> str:
    """A short public name of a secret (the first 12 hex digits of its SHA-256), to tell secrets apart."""
    return hashlib.sha256(secret).hexdigest()[:12]


# ------------------------------------------------------------------ choosing the mode
def is_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def batch_mode(official: bool | None = None, weak: bool = False) -> Sandboxing:
    """The sandbox of a batch: official mode when root (``official=None``), else a practice batch.

    As root, student code always runs as the student account in bubblewrap (a practice batch too, without the
    secret).  Raises ``RuntimeError`` with the command to run when official mode is asked for without root, or
    when bubblewrap is missing or does not work here and ``weak`` (``--weak-sandbox``) was not given.
    """
    root = is_root()
    official = root if official is None else official
    if official and not root:
        raise RuntimeError("official mode needs root (run the grader as root, as Gradescope does)")
    hidden = default_hidden()
    if root:
        uid, gid, user = student_account()
        lock_down_grader()
        if _bwrap_works(user_namespace=False) and shutil.which("setpriv"):
            return Sandboxing("bwrap", uid, gid, user, hidden=hidden, practice=not official)
        if not weak:
            raise RuntimeError(f"official mode needs bubblewrap and setpriv, which do not work here: install them "
                               f"({INSTALL} util-linux), or pass --weak-sandbox for the weaker mode (student account "
                               "and hard limits; files protected by their permissions only), said on every report")
        tool = "unshare" if _works(["unshare", "--pid", "--ipc", "--net", "--uts", "--fork", "--mount-proc",
                                    "true"]) else "none"
        return Sandboxing(tool, uid, gid, user, weak=True, hidden=hidden, practice=not official)
    if _bwrap_works(user_namespace=True):
        return Sandboxing("bwrap", hidden=hidden)
    if not weak:
        raise RuntimeError(f"a practice batch runs each student in bubblewrap, which does not work here: install it "
                           f"({INSTALL}; it needs user namespaces), or pass --weak-sandbox for the weaker mode "
                           "(student code runs as you, with hard limits and a seccomp filter only), said on every "
                           "report")
    return Sandboxing("none", weak=True, hidden=hidden)


@functools.lru_cache(maxsize=1)
def root_practice_mode() -> Sandboxing:
    """A practice grade as root never runs student code as root: the student account, in bubblewrap if it works."""
    return batch_mode(False, weak=True)


def student_user() -> str:
    """The name of the student account (see :data:`STUDENT_USER`)."""
    name = os.environ.get("REINFORCE_EDU_STUDENT_USER", STUDENT_USER)
    if not re.fullmatch(re.escape(STUDENT_USER) + r"(-[a-z0-9]{1,9})?", name):
        raise ValueError(f"REINFORCE_EDU_STUDENT_USER must be {STUDENT_USER} or {STUDENT_USER}-<up to 9 lowercase "
                         f"letters or digits>, got {name!r}")
    return name


def student_account() -> tuple[int, int, str]:
    """``(uid, gid, name)`` of the account for student code: created with ``useradd --system`` when absent."""
    name = student_user()
    for attempt in range(2):
        try:
            entry = pwd.getpwnam(name)
            return entry.pw_uid, entry.pw_gid, name
        except KeyError:
            if attempt == 0 and shutil.which("useradd"):
                subprocess.run(["useradd", "--system", "--user-group", "--no-create-home", "--home-dir", "/nonexistent",
                                "--shell", "/usr/sbin/nologin", name], capture_output=True, check=False)
    entry = pwd.getpwnam("nobody")
    return entry.pw_uid, entry.pw_gid, "nobody"


def lock_down_grader() -> None:
    """``prctl(PR_SET_DUMPABLE, 0)``: no ptrace, and /proc/<grader>/mem is closed to other users."""
    try:  # only Linux has prctl
        prctl(4, 0)
    except (OSError, AttributeError, ImportError):
        pass


def default_hidden() -> tuple[str, ...]:
    """What no student process may see: the grader's exercise modules, the repository's tests, the solutions."""
    package = _package()
    candidates = [os.path.join(package, "grading", "exercises"), os.path.join(os.path.dirname(package), "tests"),
                  os.environ.get("REINFORCE_EDU_SOLUTIONS", "")]
    return tuple(dict.fromkeys(os.path.abspath(p) for p in candidates if p and os.path.exists(p)))


@functools.lru_cache(maxsize=None)
def _bwrap_works(user_namespace: bool) -> bool:
    return _works(["bwrap", "--ro-bind", "/", "/", "--proc", "/proc", "--dev", "/dev", "--unshare-pid",
                   "--unshare-net", "--unshare-ipc", "--die-with-parent"]
                  + (["--unshare-user"] if user_namespace else []) + ["--", "true"])


def _works(argv: list[str]) -> bool:
    if shutil.which(argv[0]) is None:
        return False
    try:
        return subprocess.run(argv, capture_output=True, timeout=30, check=False).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


def _package() -> str:
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _parents(path: str) -> list[str]:
    parts = path.strip("/").split("/")[:-1]
    return ["/" + "/".join(parts[: i + 1]) for i in range(len(parts))]


def _within(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip("/") + "/")


# ------------------------------------------------------------------ the sweep
def user_processes(uid: int) -> list[int]:
    """Every live process whose real, effective, saved or file-system uid is ``uid`` (Linux /proc; no zombies)."""
    if uid in _protected_uids():
        raise ValueError(f"refusing to list the processes of uid {uid}: that is the grader's own (or root's) account")
    return _processes(functools.partial(_has_uid, uid=uid))


def namespace_processes(namespace: str) -> list[int]:
    """Every live process in the PID namespace ``namespace`` (as ``/proc/<pid>/ns/pid`` names it; no zombies)."""
    if not _namespace_allowed(namespace):
        raise ValueError(f"refusing to list the PID namespace {namespace} of the grader (or of its parent, or of "
                         "pid 1) as a sandbox's")
    return _processes(functools.partial(_in_namespace, namespace=namespace))


def _processes(belongs: Callable[[int], bool]) -> list[int]:
    return [int(n) for n in os.listdir("/proc") if n.isdigit() and int(n) != os.getpid() and belongs(int(n))]


def kill_checked(pid: int, belongs: Callable[[int], bool]) -> bool:
    """``SIGKILL`` ``pid`` if ``belongs(pid)`` still holds once a pidfd pins the process; whether it was sent.

    Never pid ``<= 1``, never a process group, never the grader or its parent.  The check runs after
    ``pidfd_open``, so a pid reused between the listing and the signal is never hit.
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


def _remove_files_of(uid: int) -> None:
    """The weaker modes share /tmp, /var/tmp and /dev/shm: remove what the student account left there."""
    for folder in ("/tmp", "/var/tmp", "/dev/shm"):
        try:
            entries = list(os.scandir(folder))
        except OSError:
            continue
        for entry in entries:
            try:
                if entry.stat(follow_symlinks=False).st_uid != uid:
                    continue
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path, ignore_errors=True)
                else:
                    os.unlink(entry.path)
            except OSError:
                continue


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
            return stat.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return False


def _namespace_allowed(namespace: str) -> bool:
    """Whether ``namespace`` may be swept: a sandbox's, never the grader's, its parent's or pid 1's."""
    found = set()
    for pid in ("self", str(os.getppid()), "1"):
        try:
            found.add(os.readlink(f"/proc/{pid}/ns/pid"))
        except OSError:
            if pid == "self":
                return False  # cannot tell which namespace is the grader's: sweep none by namespace
    return bool(PID_NAMESPACE.fullmatch(namespace)) and namespace not in found


def _sweepable_uid(uid: int | None) -> bool:
    """Only the dedicated student account is swept by uid (never root, the grader, ``nobody`` or another)."""
    try:
        return uid is not None and uid not in _protected_uids() and pwd.getpwuid(uid).pw_name == student_user()
    except KeyError:
        return False


def _protected_uids() -> set[int]:
    """uids no sweep may touch: root, the grader's own (real, effective, saved), its parent's and pid 1's."""
    found = {0, *os.getresuid()}
    for pid in (os.getppid(), 1):
        try:
            with open(f"/proc/{pid}/status") as status:
                found |= next(({int(v) for v in line.split()[1:]} for line in status if line.startswith("Uid:")), set())
        except (OSError, ValueError):
            continue
    return found
