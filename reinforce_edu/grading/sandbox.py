r"""Running student code in a separate, limited process that the grader does not trust.

Design
------
One submission gets one child process, made with ``os.fork()``, that serves
every call of every check of that submission (a fork is a few milliseconds; a
fresh interpreter that imports numpy and torch would be seconds).  The child

* runs under a small "nanny" process that starts a new session and process
  group (``os.setsid``), so the grader can kill the child together with
  anything it started, terminal signals do not reach it, and a child that
  kills its parent only kills the nanny;
* gets a memory limit (``RLIMIT_AS``: its current size plus ``memory_mb``), a
  file-size limit (``RLIMIT_FSIZE``), no core dumps and a CPU-time backstop;
* has its stdin on ``/dev/null`` and its stdout and stderr in a temporary file
  that the grader reads at the end and shows, truncated and prefixed with
  ``|``, as "output of your code" -- nothing it prints reaches the grader's
  stdout, its report or its results file;
* closes every other file descriptor it inherited, keeping only two private
  pipes: requests from the grader (pickled arguments: the grader trusts its
  own data), and replies to the grader, one JSON line each.

The grader never unpickles anything from the child.  It reads replies with a
deadline (``select``), rejects lines that are too long or not the JSON it
expects, and treats silence past the per-call time limit as a timeout: the
child's process group is killed (``SIGKILL``) and a fresh child is forked for
the next check.  A child that dies (``os._exit``, a crash, the memory limit)
is reported with the input it was running, and is restarted the same way.

The expected values are computed by the grader's own process; they are never
sent to the child.  The child only ever sends *plain data* (see
:func:`to_plain`), which :mod:`reinforce_edu.grading.outputs` validates and
converts to floats in the grader's process before anything is compared.

A fork, rather than pickling, is also what lets a notebook's ``check(key, f)``
grade a function defined in a cell: the child inherits ``f`` itself, with its
globals, closures and helper functions; nothing has to be serialised.  (If
torch already ran parallel work in the grader's process, the forked child
first sets torch to one thread: forked OpenMP thread pools otherwise hang.)

In practice mode (above) this is process isolation, not an operating-system
security boundary: the child runs as the same user.  In **official mode**
(``Sandbox(..., official=...)``, see :mod:`reinforce_edu.grading.official`)
the child is instead a fresh interpreter started by bubblewrap or ``unshare``
in its own PID namespace, running this file (which imports only the standard
library) as ``__reinforce_edu_sandbox__``: it first imports numpy and the
library (what unpickling the grader's arguments needs; the grader allows
:data:`BOOT_TIMEOUT` for that and says ``booted``), then drops to the student
account (no groups, no new privileges, ``RLIMIT_NPROC``) before it loads the
submission.  Any reply the grader cannot read, whatever the exception,
costs only that call's check and kills the child; deadlines are re-checked
after every read.  POSIX only: ``os.fork`` and ``resource`` do not exist on
native Windows (use WSL).
"""

from __future__ import annotations

import importlib.util
import io
import json
import os
import pickle
import re
import select
import signal
import struct
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

#: Seconds the official sandbox may take to start (the grader's own imports, before the student's code runs).
BOOT_TIMEOUT = 120.0
#: How the official child starts: a fresh interpreter runs this file (which imports only the standard library).
_BOOTSTRAP = "import runpy, sys; runpy.run_path(sys.argv[1], run_name='__reinforce_edu_sandbox__')"
#: Largest reply (bytes) the grader accepts from a child.
MAX_REPLY_BYTES = 4_000_000
#: Elements a return value may have (nested lists counted); more is reported as an unsupported output.
MAX_ELEMENTS = 200_000
#: Bytes of the child's stdout/stderr that the grader reads back.
MAX_OUTPUT_BYTES = 65_536
#: Bytes one child may print through sys.stdout and sys.stderr (the rest is dropped).
MAX_CHILD_OUTPUT_BYTES = 262_144
#: Address space (MB) added to the memory limit when torch is installed but not yet imported (see _set_limits).
TORCH_ALLOWANCE_MB = 768
#: Libraries the grader imports before the student's import clock starts, when the submission imports them.
_HEAVY = ("torch",)
_LENGTH = struct.Struct(">Q")
_PIDNS = re.compile(r"pid:\[\d+\]")


@dataclass(frozen=True)
class Limits:
    """Resource limits of the student's process.

    Attributes
    ----------
    timeout : float
        Seconds one call may take (the parent enforces it, so it holds for
        infinite loops in C code too).
    import_timeout : float
        Seconds importing the submission may take.
    memory_mb : int
        Address space the child may add to what it inherited (``RLIMIT_AS``).
    file_mb : int
        Largest file the child may write (its captured output included).
    cpu_seconds : int
        CPU-time backstop (``RLIMIT_CPU``) in case the grader itself dies.
    max_restarts : int
        Children forked for one submission before the grader gives up on it.
    """

    timeout: float = 2.0
    import_timeout: float = 10.0
    memory_mb: int = 512
    file_mb: int = 16
    cpu_seconds: int = 600
    max_restarts: int = 25


@dataclass(frozen=True)
class FileTarget:
    """A submission file, imported by the child."""

    path: str


@dataclass(frozen=True)
class FunctionsTarget:
    """Function objects (a notebook's), inherited by the forked child."""

    functions: dict[str, Callable]


@dataclass
class CallResult:
    """What one call in the child produced, as seen by the grader.

    ``status`` is one of ``"ok"`` (``value`` is plain data), ``"error"`` (the
    function raised; ``error`` and ``traceback`` say what), ``"timeout"``,
    ``"crashed"`` (the process died; ``error`` says how), ``"protocol"`` (the
    child sent something that is not a valid reply) and ``"unavailable"``
    (the submission cannot be imported or has been restarted too often).
    """

    status: str
    value: Any = None
    error: str = ""
    error_type: str = ""
    traceback: str = ""
    seconds: float = 0.0
    #: The returned value's type as the child saw it (:func:`value_kind`), and the arguments named by ``echo``
    #: as plain data after the call (the grader compares them with what it sent: input mutation).
    kind: Any = None
    after: Any = None


@dataclass
class ImportProblem:
    """Why the submission could not be loaded: ``kind`` is ``"error"``, ``"timeout"`` or ``"crashed"``."""

    kind: str
    message: str
    traceback: str = ""


class _Timeout(Exception):
    pass


class _Died(Exception):
    pass


class _Garbled(Exception):
    pass


@dataclass
class Sandbox:
    """The child process of one submission.

    Use as a context manager; :meth:`call` runs one function call, starting
    (or restarting) the child when needed.
    """

    target: FileTarget | FunctionsTarget
    function_names: tuple[str, ...]
    limits: Limits = field(default_factory=Limits)
    #: Official mode (:class:`reinforce_edu.grading.official.Official`); ``None``: practice mode (a fork).
    official: Any = None

    def __post_init__(self) -> None:
        self._output = tempfile.TemporaryFile()
        self._pid: int | None = None
        self._request_fd: int | None = None
        self._reply_fd: int | None = None
        self._buffer = b""
        self._process: subprocess.Popen | None = None
        self._namespace: str | None = None
        self._counter = 0
        self.starts = 0
        self.survivors = 0
        self.import_problem: ImportProblem | None = None
        self.functions: dict[str, str] = {}

    # --------------------------------------------------------------- lifecycle
    def __enter__(self) -> "Sandbox":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> ImportProblem | None:
        """Fork the child and wait until it has loaded the submission; ``None`` when it is ready."""
        if self._pid is not None:
            return None
        if self.import_problem is not None:
            return self.import_problem
        if self.starts >= self.limits.max_restarts:
            self.import_problem = ImportProblem(
                "crashed",
                f"the grader restarted your code {self.starts} times (after timeouts or crashes) and gave up")
            return self.import_problem
        self.starts += 1
        request_read, request_write = os.pipe()
        reply_read, reply_write = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        if self.official is not None and isinstance(self.target, FileTarget):
            try:
                pid = self._spawn_official(request_read, reply_write)
            except OSError as error:
                for fd in (request_read, request_write, reply_read, reply_write):
                    os.close(fd)
                self.import_problem = ImportProblem("crashed", f"the grader could not start the sandbox ({error})")
                return self.import_problem
        else:
            if isinstance(self.target, FileTarget):  # torch is the grader's to load (once), not the student's time
                _preload(_heavy_imports(self.target.path))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)  # "fork in a multi-threaded process" (3.12+)
                pid = os.fork()
            if pid == 0:  # the nanny: never returns
                _nanny(request_read, reply_write, self._output.fileno(), self.target, self.function_names, self.limits)
        os.close(request_read)
        os.close(reply_write)
        self._pid, self._request_fd, self._reply_fd, self._buffer = pid, request_write, reply_read, b""
        os.set_blocking(request_write, False)
        try:
            if self._process is not None:  # the grader's own imports first (not the student's time), then theirs
                message = self._read(time.monotonic() + BOOT_TIMEOUT)
                if message.get("type") != "booted":
                    raise _Garbled("not the sandbox's first message")
                namespace = message.get("pidns")  # sent before the student's code ran: trusted
                self._namespace = namespace if isinstance(namespace, str) and _PIDNS.fullmatch(namespace) else None
            deadline = time.monotonic() + self.limits.import_timeout
            message = self._read(deadline)
        except _Timeout:
            self._kill()
            self.import_problem = ImportProblem("timeout",
                                                f"importing your file took more than {self.limits.import_timeout:g} s "
                                                "(is there an infinite loop or a long computation at module level?)")
            return self.import_problem
        except _Died:
            how = self._reap()
            self.import_problem = ImportProblem("crashed",
                                                f"the process ended while your file was being imported ({how})")
            return self.import_problem
        except (_Garbled, Exception) as error:  # any failure to read the reply: this submission's start failed
            self._kill()
            self.import_problem = ImportProblem("crashed", f"the grader could not read your process's reply ({error})")
            return self.import_problem
        if message.get("type") == "import_error":
            self._kill()
            self.import_problem = ImportProblem("error", _text(message.get("error")), _text(message.get("traceback")))
            return self.import_problem
        functions = message.get("functions")
        if message.get("type") != "ready" or not isinstance(functions, dict):
            self._kill()
            self.import_problem = ImportProblem("crashed", "the grader could not read your process's first reply")
            return self.import_problem
        self.functions = {name: _text(functions.get(name, "missing")) for name in self.function_names}
        return None

    def call(self, function: str, args: tuple, kwargs: dict, echo: tuple = ()) -> CallResult:
        """Call ``function(*args, **kwargs)`` in the child, within the time limit.

        ``echo`` names arguments (positions, or keyword names) that the child sends back after the call.
        """
        problem = self.start()
        if problem is not None:
            return CallResult("unavailable", error=problem.message)
        self._counter += 1
        request = pickle.dumps({"id": self._counter, "function": function, "args": args, "kwargs": kwargs,
                                "echo": list(echo)}, protocol=pickle.HIGHEST_PROTOCOL)
        started = time.monotonic()
        deadline = started + self.limits.timeout
        try:
            self._write(_LENGTH.pack(len(request)) + request, deadline)
            reply = self._read(deadline)
        except _Timeout:
            self._kill()
            return CallResult("timeout", error=f"no answer within the time limit of {self.limits.timeout:g} s",
                              seconds=time.monotonic() - started)
        except _Died:
            how = self._reap()
            return CallResult("crashed", error=f"the process ended during the call ({how})",
                              seconds=time.monotonic() - started)
        except Exception as error:  # _Garbled, or anything else: only this check is lost, the sandbox restarts clean
            self._kill()
            return CallResult("protocol", error=f"your process sent something that is not a grader reply ({error})",
                              seconds=time.monotonic() - started)
        seconds = time.monotonic() - started
        if reply.get("type") != "result" or reply.get("id") != self._counter or not isinstance(reply.get("ok"), bool) \
                or not _is_plain(reply.get("value")):
            self._kill()
            return CallResult("protocol", error="your process sent a reply the grader did not ask for", seconds=seconds)
        if reply["ok"]:
            kind, after = reply.get("kind"), reply.get("after")
            return CallResult("ok", value=reply.get("value"), seconds=seconds,
                              kind=kind if _is_plain(kind) else None, after=after if _is_plain(after) else None)
        return CallResult("error", error=_text(reply.get("error")), error_type=_text(reply.get("error_type")),
                          traceback=_text(reply.get("traceback")), seconds=seconds)

    def close(self) -> str:
        """Kill the child (if any) and return what it printed (at most :data:`MAX_OUTPUT_BYTES`)."""
        self._kill()
        try:
            self._output.seek(0)
            data = self._output.read(MAX_OUTPUT_BYTES)
            self._output.close()
        except (OSError, ValueError):
            data = b""
        self.captured = data.decode("utf-8", errors="replace")
        return self.captured

    # ---------------------------------------------------------------- plumbing
    def _write(self, data: bytes, deadline: float) -> None:
        view = memoryview(data)
        while view:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise _Timeout
            _, writable, _ = select.select([], [self._request_fd], [], remaining)
            if not writable:
                raise _Timeout
            try:
                written = os.write(self._request_fd, view)
            except BlockingIOError:
                continue
            except (BrokenPipeError, OSError):
                raise _Died from None
            view = view[written:]

    def _read(self, deadline: float) -> dict:
        while b"\n" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise _Timeout
            readable, _, _ = select.select([self._reply_fd], [], [], remaining)
            if not readable:
                raise _Timeout
            chunk = os.read(self._reply_fd, 1 << 16)
            if not chunk:
                raise _Died
            if time.monotonic() > deadline:  # re-checked after every read: stopping the grader gains no time
                raise _Timeout
            self._buffer += chunk
            if len(self._buffer) > MAX_REPLY_BYTES:
                raise _Garbled(f"a reply longer than {MAX_REPLY_BYTES} bytes")
        line, _, self._buffer = self._buffer.partition(b"\n")
        try:
            message = json.loads(line.decode("utf-8"))
        except Exception as error:  # ValueError, RecursionError (deep nesting), MemoryError, ...: not a reply
            raise _Garbled(f"not JSON: {type(error).__name__}") from None
        if not isinstance(message, dict):
            raise _Garbled("not a JSON object")
        return message

    def _reap(self) -> str:
        """After the reply pipe closed: collect the child's exit status from its nanny; describe it."""
        pid = self._pid
        self._close_pipes()
        self._pid = None
        if pid is None:
            return "unknown"
        status = None
        give_up = time.monotonic() + 0.5
        while status is None and time.monotonic() < give_up:
            try:
                done, raw = os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                return "unknown exit status"
            if done:
                status = raw
            else:
                time.sleep(0.005)
        try:
            os.killpg(pid, signal.SIGKILL)  # anything the child started; the group lives until the nanny is reaped
        except OSError:
            pass
        if status is None:  # the child closed the pipe but kept running
            os.waitpid(pid, 0)
            self._sweep()
            return "it closed the grader's pipe"
        self._sweep()
        code = os.waitstatus_to_exitcode(status)
        if code < 0:
            return "its supervising process was killed"
        if code < 128:
            return f"exit code {code}: a call to os._exit(), or a crash in native code"
        number = code - 128
        name = signal.Signals(number).name if number in signal.Signals._value2member_map_ else str(number)
        if number == signal.SIGKILL:
            return f"killed by {name}: it may have run out of memory"
        if number == signal.SIGXCPU:
            return f"killed by {name}: CPU time limit"
        return f"killed by signal {name}"

    def _kill(self) -> None:
        pid = self._pid
        self._close_pipes()
        self._pid = None
        if pid is None:
            return
        for kill in (lambda: os.killpg(pid, signal.SIGKILL), lambda: os.kill(pid, signal.SIGKILL)):
            try:
                kill()
            except OSError:
                pass
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass
        self._sweep()

    def _sweep(self) -> None:
        """Official mode: the PID namespace is gone with its first process; kill anything left of the student's uid."""
        if self._process is not None:
            self._process.returncode = 0  # reaped above with os.waitpid (Popen must not wait for it again)
            self._process = None
        if self.official is not None:
            self.survivors += self.official.sweep(self._namespace)  # 0 unless something outlived SIGKILL for 2 s
            self._namespace = None

    def _spawn_official(self, request_fd: int, reply_fd: int) -> int:
        """Start a fresh interpreter inside the official sandbox (see :mod:`reinforce_edu.grading.official`)."""
        official, output_fd = self.official, self._output.fileno()
        config = {"path": os.path.abspath(self.target.path), "names": list(self.function_names),
                  "limits": {name: getattr(self.limits, name) for name in Limits.__dataclass_fields__},
                  "uid": official.uid, "gid": official.gid, "nproc": official.process_limit,
                  "fds": [request_fd, reply_fd, output_fd], "preload": _heavy_imports(self.target.path)}
        argv = official.command(sys.executable or "python3",
                                ["-I", "-c", _BOOTSTRAP, os.path.abspath(__file__), json.dumps(config)])
        env = {"PATH": "/usr/local/bin:/usr/bin:/bin", "HOME": "/tmp", "LANG": "C.UTF-8", "TMPDIR": "/tmp",
               "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        self._process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=output_fd, stderr=output_fd, env=env,
                                         pass_fds=(request_fd, reply_fd, output_fd), start_new_session=True)
        return self._process.pid

    def _close_pipes(self) -> None:
        for fd in (self._request_fd, self._reply_fd):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._request_fd = self._reply_fd = None
        self._buffer = b""


def _is_plain(value: Any, depth: int = 0) -> bool:
    """Whether a decoded reply value is what :func:`to_plain` sends (anything else is a protocol violation)."""
    if value is None or isinstance(value, (bool, str)):
        return True
    if isinstance(value, (int, float)):  # a huge int is the student's mistake ("too large"), not the protocol's
        return True
    if isinstance(value, list):
        return depth < 8 and all(_is_plain(item, depth + 1) for item in value)
    if isinstance(value, dict):
        return set(value) <= {"__unsupported__", "repr"} and all(isinstance(v, str) for v in value.values())
    return False


def _text(value: Any, limit: int = 4000) -> str:
    """A string from the child, bounded in length (anything else becomes its repr)."""
    text = value if isinstance(value, str) else ("" if value is None else repr(value))
    return text[:limit]


_CONTROL = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|[\x00-\x08\x0b-\x1f\x7f]")


def clean_output(text: str, max_lines: int = 30, max_chars: int = 3000) -> str:
    """The child's output made safe to show: escape codes removed, truncated, each line prefixed ``| ``."""
    text = _CONTROL.sub("", text.replace("\r\n", "\n").replace("\r", "\n"))
    lines = []
    for line in text.splitlines():  # runs of one repeated line shown once, with a count
        if lines and line == lines[-1][0]:
            lines[-1][1] += 1
        else:
            lines.append([line, 1])
    lines = [line if count == 1 else f"{line}   [printed {count} times in a row]" for line, count in lines]
    truncated = len(lines) > max_lines or len(text) > max_chars
    shown, size = [], 0
    for line in lines[:max_lines]:
        line = line[:200]
        size += len(line)
        if size > max_chars:
            break
        shown.append("| " + line)
    if truncated:
        shown.append(f"| ... (output truncated; {len(lines)} line{'' if len(lines) == 1 else 's'} in all)")
    return "\n".join(shown)


# ====================================================================== child
def _nanny(request_fd: int, reply_fd: int, output_fd: int, target, function_names, limits: Limits) -> None:
    """Between the grader and the child: a new session and process group, the child's parent, its exit status.

    The grader kills the whole group (``killpg`` on the nanny's pid, which
    cannot be reused before the grader reaps the nanny), and a child that
    kills its parent (``os.kill(os.getppid(), ...)``) kills only the nanny.
    The nanny exits with the child's exit code, or 128 + the signal that killed it.
    """
    try:
        os.setsid()
        child = os.fork()
        if child == 0:
            try:
                _child(request_fd, reply_fd, output_fd, target, function_names, limits)
            finally:
                os._exit(0)
        os.closerange(3, _max_fd())  # keep no pipe end open: EOF must mean the child is gone
        while True:
            try:
                _, status = os.waitpid(child, 0)
                break
            except InterruptedError:
                continue
        code = os.waitstatus_to_exitcode(status)
        os._exit(code if code >= 0 else 128 - code)
    except BaseException:
        os._exit(127)


def _child(request_fd: int, reply_fd: int, output_fd: int, target, function_names, limits: Limits,
           drop: Callable[[], None] | None = None) -> None:
    """Body of the forked process: isolate, load the submission, serve calls until the grader hangs up."""
    for name in ("SIGINT", "SIGTERM", "SIGALRM", "SIGHUP", "SIGPIPE", "SIGCHLD"):
        if hasattr(signal, name):
            try:
                signal.signal(getattr(signal, name), signal.default_int_handler if name == "SIGINT" else signal.SIG_DFL)
            except (OSError, ValueError):
                pass
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the file limit raise OSError instead
    # File descriptors: 0 = /dev/null, 1 and 2 = the capture file, 3 = requests, 4 = replies; nothing else.
    import fcntl  # POSIX-only module: imported in the forked child only, so the package still imports elsewhere

    # Move the three descriptors we keep above 10 first, so that no dup2 below overwrites one of them.
    output_fd, request_fd, reply_fd = (fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (output_fd, request_fd, reply_fd))
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.dup2(output_fd, 1)
    os.dup2(output_fd, 2)
    os.dup2(request_fd, 3)
    os.dup2(reply_fd, 4)
    os.closerange(5, _max_fd())
    os.set_inheritable(3, False)
    os.set_inheritable(4, False)
    os.lseek(1, 0, os.SEEK_END)
    _set_limits(limits)
    if drop is not None:
        drop()
    if "torch" in sys.modules:  # forked OpenMP pools hang unless torch goes single-threaded
        try:
            sys.modules["torch"].set_num_threads(1)
        except Exception:
            pass
    sys.stdin = open(0, "r", closefd=False)
    budget = [MAX_CHILD_OUTPUT_BYTES]
    sys.stdout, sys.stderr = _CappedStream(1, budget), _CappedStream(2, budget)
    sys.__stdout__, sys.__stderr__, sys.__stdin__ = sys.stdout, sys.stderr, sys.stdin
    functions = _load(target, function_names)
    if functions is None:
        return
    _send({"type": "ready", "functions": {name: ("ok" if callable(functions.get(name)) else
                                                 "not callable" if name in functions else "missing")
                                          for name in function_names}})
    while True:
        request = _receive()
        if request is None:
            return
        started = time.perf_counter()
        try:
            value = functions[request["function"]](*request["args"], **request["kwargs"])
            reply = {"type": "result", "id": request["id"], "ok": True, "value": to_plain(value),
                     "kind": value_kind(value), "after": echoed(request)}
        except BaseException as error:  # everything, SystemExit and KeyboardInterrupt included
            reply = _error_reply(request["id"], error)
        reply["seconds"] = time.perf_counter() - started
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:
            pass
        _send(reply)


class _CappedStream(io.TextIOBase):
    """``sys.stdout`` / ``sys.stderr`` of the child: unbuffered, and silent after a shared byte budget.

    Printing never fails and never fills the capture file (the grader shows
    only the first few kilobytes anyway); writes to the raw file descriptors
    are still bounded by ``RLIMIT_FSIZE``.
    """

    def __init__(self, fd: int, budget: list):
        self._fd, self._budget = fd, budget

    def write(self, text) -> int:
        if not isinstance(text, str):
            raise TypeError(f"write() argument must be str, not {type(text).__name__}")
        if self._budget[0] > 0:
            data = text.encode("utf-8", errors="replace")[: self._budget[0]]
            self._budget[0] -= len(data)
            try:
                while data:
                    data = data[os.write(self._fd, data):]
            except OSError:
                self._budget[0] = 0
        return len(text)

    def writable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self._fd

    def isatty(self) -> bool:
        return False

    @property
    def encoding(self) -> str:
        return "utf-8"


def _max_fd() -> int:
    try:
        import resource  # POSIX-only module: imported where it is needed, so the package still imports elsewhere

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
        return soft if 0 < soft < 1 << 20 else 1 << 16
    except Exception:
        return 1 << 16


def _set_limits(limits: Limits) -> None:
    try:
        import resource  # POSIX-only module: a platform without it grades without resource limits
    except ImportError:  # pragma: no cover - not POSIX
        return
    mb = 1 << 20
    rules = [(getattr(resource, "RLIMIT_CORE", None), 0),
             (getattr(resource, "RLIMIT_FSIZE", None), limits.file_mb * mb),
             (getattr(resource, "RLIMIT_CPU", None), limits.cpu_seconds)]
    address_space = _address_space()
    if address_space:
        # Importing torch maps about 500 MB of address space (little of it resident): a student who imports it
        # keeps memory_mb for their own data, whether or not the grader had loaded torch before the fork.
        allowance = TORCH_ALLOWANCE_MB if "torch" not in sys.modules and _installed("torch") else 0
        rules.append((getattr(resource, "RLIMIT_AS", None), address_space + (limits.memory_mb + allowance) * mb))
    for rule, value in rules:
        if rule is None:
            continue
        try:
            soft, hard = resource.getrlimit(rule)
            if hard != resource.RLIM_INFINITY:
                value = min(value, hard)
            resource.setrlimit(rule, (value, hard))
        except (OSError, ValueError):
            pass


def _heavy_imports(path: str) -> list[str]:
    """The slow-to-import libraries (torch) a submission imports at its top level: the grader loads them first."""
    try:
        with open(path, "rb") as stream:
            source = stream.read(1 << 20).decode("utf-8", errors="replace")
    except OSError:
        return []
    return [name for name in _HEAVY if re.search(rf"^\s*(?:import|from)\s+{name}\b", source, re.MULTILINE)]


def _preload(names) -> None:
    for name in names:
        try:
            importlib.import_module(name)  # optional: torch may be absent (then the student's import fails as usual)
        except Exception:
            pass


def _installed(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _address_space() -> int:
    """Bytes of virtual memory the process already has (Linux: /proc/self/status VmSize)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _load(target, function_names) -> dict | None:
    """The submission's functions, or ``None`` after sending an ``import_error``."""
    if isinstance(target, FunctionsTarget):
        return dict(target.functions)
    path = os.path.abspath(target.path)
    try:
        directory = os.path.dirname(path)
        if directory not in sys.path:
            sys.path.insert(0, directory)
        spec = importlib.util.spec_from_file_location("submission", path)
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot import {path}")
        module = importlib.util.module_from_spec(spec)
        sys.modules["submission"] = module
        spec.loader.exec_module(module)
    except BaseException as error:  # SyntaxError, SystemExit, KeyboardInterrupt, ...
        _send({"type": "import_error", "error": _describe_error(error), "traceback": _student_traceback(error, path)})
        return None
    return {name: getattr(module, name) for name in function_names if hasattr(module, name)}


def _describe_error(error: BaseException) -> str:
    try:
        if isinstance(error, SyntaxError):
            where = f" (line {error.lineno}" + (f", column {error.offset}" if error.offset else "") + ")"
            text = f"\n    {error.text.rstrip()}" if error.text else ""
            return f"SyntaxError: {error.msg}{where}{text}"
        if isinstance(error, SystemExit):
            return f"SystemExit: your code called sys.exit({error.code!r})"
        if isinstance(error, KeyboardInterrupt):
            return "KeyboardInterrupt raised by your code"
        message = str(error)
    except BaseException:
        message = "<the exception's message could not be printed>"
    return f"{type(error).__name__}: {message}"[:2000]


def _student_traceback(error: BaseException, path: str | None = None) -> str:
    """The traceback without the grader's own frames (at most 20 lines)."""
    try:
        frames = [frame for frame in traceback.extract_tb(error.__traceback__)
                  if os.sep + "grading" + os.sep + "sandbox.py" not in frame.filename
                  and "importlib._bootstrap" not in frame.filename and "<frozen" not in frame.filename]
        lines = traceback.format_list(frames[-8:])
        return "".join(lines)[-3000:]
    except BaseException:
        return ""


def _error_reply(request_id: int, error: BaseException) -> dict:
    return {"type": "result", "id": request_id, "ok": False, "error_type": _safe_type_name(error),
            "error": _describe_error(error), "traceback": _student_traceback(error)}


def _safe_type_name(error: BaseException) -> str:
    try:
        return str(type(error).__name__)[:100]
    except BaseException:
        return "BaseException"


def _send(message: dict) -> None:
    data = (json.dumps(message, allow_nan=True) + "\n").encode("utf-8")
    view = memoryview(data)
    while view:
        try:
            written = os.write(4, view)
        except OSError:
            os._exit(0)
        view = view[written:]


def _receive() -> dict | None:
    header = _read_exactly(_LENGTH.size)
    if header is None:
        return None
    (length,) = _LENGTH.unpack(header)
    payload = _read_exactly(length)
    return None if payload is None else pickle.loads(payload)


def _read_exactly(n: int) -> bytes | None:
    chunks, size = [], 0
    while size < n:
        try:
            chunk = os.read(3, n - size)
        except OSError:
            return None
        if not chunk:
            return None
        chunks.append(chunk)
        size += len(chunk)
    return b"".join(chunks)


def to_plain(value: Any, _depth: int = 0, _budget: list | None = None) -> Any:
    """A return value as plain JSON data: numbers, bools, ``None`` and (nested) lists.

    numpy arrays and scalars and torch tensors become lists and numbers;
    anything else becomes ``{"__unsupported__": type name, "repr": ...}``,
    which the grader reports as the wrong type.  Runs in the child; the
    grader validates the result again, so nothing here has to be trusted.
    """
    budget = [MAX_ELEMENTS] if _budget is None else _budget
    budget[0] -= 1
    if budget[0] < 0 or _depth > 6:
        return {"__unsupported__": "oversized output", "repr": "too many elements or nesting levels"}
    if value is None or type(value) in (bool, int, str):
        return value
    if type(value) is float:
        return value
    numpy = sys.modules.get("numpy")
    if numpy is not None:
        if isinstance(value, numpy.ndarray) and value.dtype.kind in "biuf":
            if value.size > MAX_ELEMENTS:
                return {"__unsupported__": "oversized output", "repr": f"array of shape {value.shape}"}
            return to_plain(numpy.asarray(value).tolist(), _depth, budget)
        if isinstance(value, numpy.ndarray):
            return [to_plain(v, _depth + 1, budget) for v in value.tolist()] if value.dtype.kind == "O" else {
                "__unsupported__": f"numpy array of dtype {value.dtype}", "repr": ""}
        if isinstance(value, (numpy.bool_,)):
            return bool(value)
        if isinstance(value, numpy.integer):
            return int(value)
        if isinstance(value, numpy.floating):
            return float(value)
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(value, torch.Tensor):
        return to_plain(value.detach().cpu().tolist(), _depth, budget)
    if isinstance(value, (list, tuple)):
        return [to_plain(v, _depth + 1, budget) for v in value]
    if isinstance(value, bool):
        return bool(value)
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float.__float__(value)
    try:
        shown = repr(value)[:120]
    except BaseException:
        shown = "<repr failed>"
    return {"__unsupported__": type(value).__name__[:80], "repr": shown}


def value_kind(value: Any) -> list:
    """The type of a return value as plain data: ``[type, detail, shape or item types]``.

    ``["float", "float64", []]``, ``["int", "", []]``, ``["ndarray", "float64", [3]]``, ``["list", "", ["float64"]]``
    (the distinct types of the items), ``["tensor", "torch.float32", [3]]``, ``[type name, "", []]``.  Runs in the
    child (the grader checks a result's documented type with it, :class:`~reinforce_edu.grading.outputs.Returns`).
    """
    numpy, torch = sys.modules.get("numpy"), sys.modules.get("torch")
    try:
        if numpy is not None and isinstance(value, numpy.ndarray):
            return ["ndarray", str(value.dtype), [int(n) for n in value.shape]]
        if torch is not None and isinstance(value, torch.Tensor):
            return ["tensor", str(value.dtype), [int(n) for n in value.shape]]
        if isinstance(value, (list, tuple)):
            items = sorted({_kind_name(item) for item in list(value)[:10_000]})
            return ["tuple" if isinstance(value, tuple) else "list", "", items]
        name = _kind_name(value)
    except BaseException:  # a hostile object: its type is not what any task asks for
        return ["unknown", "", []]
    return ["float", name, []] if name.startswith("float") else [name, "", []]


def _kind_name(value: Any) -> str:
    numpy = sys.modules.get("numpy")
    if value is None or isinstance(value, bool) or (numpy is not None and isinstance(value, numpy.bool_)):
        return "None" if value is None else "bool"
    if isinstance(value, int) or (numpy is not None and isinstance(value, numpy.integer)):
        return "int"
    if isinstance(value, float):  # np.float64 is a float
        return "float64"
    if numpy is not None and isinstance(value, numpy.floating):
        return str(value.dtype)
    return type(value).__name__[:80]


def echoed(request: dict) -> list | None:
    """The arguments a request names in ``echo``, as plain data after the call (``None`` when none are named)."""
    names = request.get("echo") or []
    if not names:
        return None
    try:
        return [to_plain(request["args"][name] if isinstance(name, int) else request["kwargs"][name]) for name in names]
    except BaseException:
        return None


# ====================================================================== official child
def _official_child(config_text: str) -> None:
    """The official sandbox's interpreter: preload, tell the grader, drop to the student account, serve calls."""
    try:
        config = json.loads(config_text)
        request_fd, reply_fd, output_fd = config["fds"]
        # What unpickling the grader's arguments needs, and torch if the submission imports it: before the clock.
        _preload(["numpy", "reinforce_edu", *config.get("preload", [])])
        try:
            namespace = os.readlink("/proc/self/ns/pid")
        except OSError:
            namespace = None
        message = (json.dumps({"type": "booted", "pidns": namespace}) + "\n").encode()
        os.write(reply_fd, message)
        limits = Limits(**config["limits"])
        _child(request_fd, reply_fd, output_fd, FileTarget(config["path"]), tuple(config["names"]), limits,
               drop=lambda: _drop_privileges(config["uid"], config["gid"], config["nproc"]))
    except BaseException:
        os._exit(125)
    os._exit(0)


def _drop_privileges(uid: int, gid: int, process_limit: int) -> None:
    """Become the student account for good: no groups, no capabilities, no new privileges, few processes."""
    try:
        import ctypes  # Linux-only prctl, reached only in the official sandbox (Linux, root)
        import resource  # POSIX-only module, reached only in the official sandbox

        resource.setrlimit(resource.RLIMIT_NPROC, (process_limit, process_limit))
        os.setgroups([])
        os.setresgid(gid, gid, gid)
        os.setresuid(uid, uid, uid)
        ctypes.CDLL(None, use_errno=True).prctl(38, 1, 0, 0, 0)  # PR_SET_NO_NEW_PRIVS
        if 0 in os.getresuid() or 0 in os.getresgid():
            raise PermissionError("still root")
    except BaseException:
        os._exit(126)  # never run student code with the grader's privileges


if __name__ == "__reinforce_edu_sandbox__":
    _official_child(sys.argv[2])
