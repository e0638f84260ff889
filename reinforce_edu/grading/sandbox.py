r"""The grader's side of the student's process: start it, call it within a deadline, kill it, read what it printed.

One submission gets one child process (see :mod:`reinforce_edu.grading.child`)
that serves every call of every check of that submission.  The child is

* **forked** from the grader in practice mode (a fork is a few milliseconds,
  and it is what lets a notebook's ``check(key, f)`` grade a function defined in
  a cell: the child inherits ``f`` with its globals and closures).  A small
  *nanny* process sits between the grader and the child: it starts a new
  session and process group (the group the grader kills), so a child that
  kills its parent kills only the nanny, and when the grader dies the nanny
  kills the group (``PR_SET_PDEATHSIG``).  As root, the child drops to the
  student account before it loads anything;
* a **fresh interpreter** in a sandbox otherwise (official mode, batches):
  ``mode.command(...)`` of :mod:`reinforce_edu.grading.official` says how.

The grader never unpickles anything from the child.  It reads one JSON line
per reply with a deadline (``select``), re-checked after every read, rejects
lines that are too long or not the JSON it expects, and treats silence past
the per-call time limit as a timeout: the child is killed with everything it
started (its process group; in a sandbox, its PID namespace) and a fresh one
is started for the next check.  A child that dies is reported with the input
it was running.  Anything that goes wrong *before* the child says ``booted``
(the sandbox did not start, the interpreter could not import numpy, the
limits could not be set) is a **grader error**, never the student's fault:
:attr:`Sandbox.grader_error` says what.  POSIX only (``os.fork``, ``resource``).
"""

from __future__ import annotations

import base64
import importlib
import io
import json
import os
import pickle
import re
import select
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

from . import child
from .confinement import Limits, prctl
from .official import PID_NAMESPACE
from .wire import to_plain  # noqa: F401 - re-exported: the tests use it from here

#: Seconds the sandbox may take to start and to import what the grader's arguments need (not the student's time).
BOOT_TIMEOUT = 120.0
#: Largest reply (bytes) the grader accepts from a child.
MAX_REPLY_BYTES = 4_000_000
#: Bytes of the child's stdout/stderr that the grader reads back.
MAX_OUTPUT_BYTES = 65_536
#: Slow-to-import libraries a submission may import at its top level: loaded before its import clock starts.
HEAVY = ("torch",)


@dataclass(frozen=True)
class FileTarget:
    """A submission file; ``root`` is the folder the child sees as the student's (default: the file's folder)."""

    path: str
    root: str | None = None


@dataclass(frozen=True)
class FunctionsTarget:
    """Function objects (a notebook's), inherited by the forked child."""

    functions: dict[str, Callable]


@dataclass
class CallResult:
    """What one call in the child produced, as seen by the grader.

    ``status`` is ``"ok"`` (``value`` is plain data, ``kind`` the type of the
    returned object, ``mutated`` the arguments the call changed), ``"error"``
    (the function raised), ``"timeout"``, ``"crashed"``, ``"protocol"`` (not a
    valid reply) or ``"unavailable"`` (the submission cannot be loaded).
    """

    status: str
    value: Any = None
    error: str = ""
    error_type: str = ""
    traceback: str = ""
    seconds: float = 0.0
    kind: dict = field(default_factory=dict)
    mutated: tuple[str, ...] = ()


@dataclass
class ImportProblem:
    """Why the submission could not be loaded: ``kind`` is ``"error"``, ``"timeout"``, ``"crashed"`` or
    ``"grader_error"`` (the sandbox failed before the student's code ran)."""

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
    """The child process of one submission; :meth:`call` runs one call, starting (or restarting) the child.

    ``mode`` (a :class:`reinforce_edu.grading.official.Sandboxing`) runs the child as a fresh interpreter in a
    sandbox; without it the child is forked.  ``targets`` (module -> names, and ``target_files``) are the
    library's own implementations of the functions to write, which the fresh child's guard keeps away; ``drop``
    is the ``(uid, gid)`` a forked child switches to (when the grader runs as root).
    """

    target: FileTarget | FunctionsTarget
    function_names: tuple[str, ...]
    limits: Limits = field(default_factory=Limits)
    mode: Any = None
    targets: dict = field(default_factory=dict)
    target_files: tuple[str, ...] = ()
    drop: tuple[int, int] | None = None
    #: Modules the grader's arguments need: a sandbox imports them before the student's code (failing: grader error).
    preload: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self._output = tempfile.TemporaryFile()
        self._pid: int | None = None
        self._process: subprocess.Popen | None = None
        self._request_fd = self._reply_fd = None
        self._buffer, self._namespace, self._counter = b"", None, 0
        self._imported: set[str] = set()
        self.starts = self.survivors = 0
        self.import_problem: ImportProblem | None = None
        self.grader_error: str | None = None
        self.functions: dict[str, str] = {}
        self.flags: list[str] = []
        self.captured = ""

    def __enter__(self) -> "Sandbox":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --------------------------------------------------------------- lifecycle
    def start(self) -> ImportProblem | None:
        """Start the child and wait until it has loaded the submission; ``None`` when it is ready."""
        if self._pid is not None or self.import_problem is not None:
            return self.import_problem
        if self.starts >= self.limits.max_restarts:
            return self._problem("crashed", f"the grader restarted your code {self.starts} times (after timeouts "
                                            "or crashes) and gave up")
        self.starts += 1
        request_read, request_write = os.pipe()
        reply_read, reply_write = os.pipe()
        try:
            self._pid = self._spawn(request_read, reply_write) if self.mode else self._fork(request_read, reply_write)
        except OSError as error:
            for fd in (request_write, reply_read):
                os.close(fd)
            return self._fail(f"the sandbox could not be started ({error})")
        finally:
            os.close(request_read)
            os.close(reply_write)
        self._request_fd, self._reply_fd, self._buffer = request_write, reply_read, b""
        self._imported = set(self.preload) if self.mode else set()
        os.set_blocking(request_write, False)
        try:  # until "booted", every failure is the grader's; after it, the student's
            message = self._read(time.monotonic() + BOOT_TIMEOUT)
            if message.get("type") != "booted":
                self._kill()
                return self._fail(_text(message.get("error")) or "the sandbox's first message was not 'booted'")
            namespace = message.get("pidns")  # sent before the student's code ran: trusted
            self._namespace = namespace if isinstance(namespace, str) and PID_NAMESPACE.fullmatch(namespace) else None
        except Exception as error:
            self._kill()
            printed = self._printed().strip().splitlines()[-3:]
            return self._fail(f"the sandbox did not start ({type(error).__name__.strip('_').lower() or 'error'}"
                              + (f": {' / '.join(printed)}" if printed else "") + ")")
        try:
            message = self._read(time.monotonic() + self.limits.import_timeout)
        except _Timeout:
            self._kill()
            return self._problem("timeout", f"importing your file took more than {self.limits.import_timeout:g} s "
                                            "(is there an infinite loop or a long computation at module level?)")
        except _Died:
            return self._problem("crashed", f"the process ended while your file was being imported ({self._reap()})")
        except Exception as error:
            self._kill()
            return self._problem("crashed", f"the grader could not read your process's reply ({error})")
        if message.get("type") == "import_error":
            self._kill()
            return self._problem("error", _text(message.get("error")), _text(message.get("traceback")))
        functions = message.get("functions")
        if message.get("type") != "ready" or not isinstance(functions, dict):
            self._kill()
            return self._problem("crashed", "the grader could not read your process's first reply")
        self.functions = {name: _text(functions.get(name, "missing")) for name in self.function_names}
        return None

    def call(self, function: str, args: tuple, kwargs: dict) -> CallResult:
        """Call ``function(*args, **kwargs)`` in the child, within the time limit."""
        problem = self.start()
        if problem is not None:
            return CallResult("unavailable", error=problem.message)
        payload = pickle.dumps((args, kwargs), protocol=2)  # protocol 2: every module it needs is a GLOBAL opcode
        modules = _modules(payload) - self._imported
        if modules:  # the grader's own imports (unpickling needs them): not the student's time, never their fault
            try:
                self._write(_line({"type": "import", "modules": sorted(modules)}), time.monotonic() + BOOT_TIMEOUT)
                reply = self._read(time.monotonic() + BOOT_TIMEOUT)
            except Exception as error:
                reply = {"error": f"{type(error).__name__}: the sandbox did not answer"}
            if reply.get("type") != "imported":  # after the student's code ran: theirs (the sandbox booted sound)
                self._kill()
                return CallResult("crashed", error=f"your process could not import {', '.join(sorted(modules))}, "
                                                   f"which the grader's arguments need ({_text(reply.get('error'))})")
            self._imported |= modules
        self._counter += 1
        request = {"type": "call", "id": self._counter, "function": function,
                   "payload": base64.b64encode(payload).decode("ascii")}
        started = time.monotonic()
        deadline = started + self.limits.timeout
        try:
            self._write(_line(request), deadline)
            reply = self._read(deadline)
        except _Timeout:
            self._kill()
            return CallResult("timeout", error=f"no answer within the time limit of {self.limits.timeout:g} s",
                              seconds=time.monotonic() - started)
        except _Died:
            return CallResult("crashed", error=f"the process ended during the call ({self._reap()})",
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
            kind, mutated = reply.get("kind"), reply.get("mutated")
            if not _is_kind(kind) or not isinstance(mutated, list) or not all(isinstance(m, str) for m in mutated):
                self._kill()  # what to_plain and describe_type send, or the student's process broke the protocol
                return CallResult("protocol", error="your process sent a type description the grader cannot read",
                                  seconds=seconds)
            kind = {key: value if key == "shape" else _text(value, 80) for key, value in kind.items()}
            mutated = tuple(_text(m, 40) for m in mutated[:20])
            return CallResult("ok", value=reply.get("value"), seconds=seconds, kind=kind, mutated=mutated)
        return CallResult("error", error=_text(reply.get("error")), error_type=_text(reply.get("error_type")),
                          traceback=_text(reply.get("traceback")), seconds=seconds)

    def close(self) -> str:
        """Kill the child (if any) and return what it printed (at most :data:`MAX_OUTPUT_BYTES`)."""
        self._kill()
        self.captured = self._printed()
        try:
            self._output.close()
        except OSError:
            pass
        return self.captured

    # ---------------------------------------------------------------- starting
    def _fork(self, request_fd: int, reply_fd: int) -> int:
        if isinstance(self.target, FileTarget):  # torch is the grader's to load (once), not the student's time
            for name in _heavy_imports(self.target.path):
                try:
                    importlib.import_module(name)
                except Exception:  # optional: without torch the student's own import fails as usual
                    pass
        sys.stdout.flush()
        sys.stderr.flush()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # "fork in a multi-threaded process" (3.12+)
            pid = os.fork()
        if pid == 0:
            _nanny(request_fd, reply_fd, self._output.fileno(), self)  # never returns
        return pid

    def _spawn(self, request_fd: int, reply_fd: int) -> int:
        target = self.target
        if not isinstance(target, FileTarget):
            raise OSError("a sandbox grades files; function objects are graded in a forked child")
        root = os.path.abspath(target.root or os.path.dirname(target.path))
        config = {"path": self.mode.inside(root, os.path.abspath(target.path)), "names": list(self.function_names),
                  "limits": asdict(self.limits), "fds": [request_fd, reply_fd], "preload": list(self.preload),
                  "optional": _heavy_imports(target.path),
                  "targets": {m: sorted(n) for m, n in self.targets.items()}, "target_files": list(self.target_files),
                  "sys_path": self.mode.site_paths(), "package_parent": self.mode.package_parent(),
                  "seccomp": self.mode.seccomp}
        argv = self.mode.command(os.path.abspath(child.__file__), json.dumps(config), root)
        env = {"PATH": "/usr/local/bin:/usr/bin:/bin", "HOME": "/tmp", "LANG": "C.UTF-8", "TMPDIR": "/tmp",
               "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        self._process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=self._output, stderr=self._output,
                                         env=env, pass_fds=(request_fd, reply_fd), start_new_session=True)
        return self._process.pid

    def _fail(self, message: str) -> ImportProblem:
        self.grader_error = self.grader_error or message
        return self._problem("grader_error", message)

    def _problem(self, kind: str, message: str, trace: str = "") -> ImportProblem:
        self.import_problem = ImportProblem(kind, message, trace)
        return self.import_problem

    # ---------------------------------------------------------------- plumbing
    def _write(self, data: bytes, deadline: float) -> None:
        view = memoryview(data)
        while view:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([], [self._request_fd], [], remaining)[1]:
                raise _Timeout
            try:
                view = view[os.write(self._request_fd, view):]
            except BlockingIOError:
                continue
            except OSError:
                raise _Died from None

    def _read(self, deadline: float) -> dict:
        """The next reply (flags are collected on the way), read with ``deadline`` re-checked after every read."""
        while True:
            while b"\n" not in self._buffer:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not select.select([self._reply_fd], [], [], remaining)[0]:
                    raise _Timeout
                chunk = os.read(self._reply_fd, 1 << 16)
                if not chunk:
                    raise _Died
                if time.monotonic() > deadline:  # stopping the grader gains no time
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
            if message.get("type") != "flag":
                return message
            if len(self.flags) < 20 and _text(message.get("text"), 300) not in self.flags:
                self.flags.append(_text(message.get("text"), 300))

    def _reap(self) -> str:
        """After the reply pipe closed: the child's exit status (from its nanny, or the sandbox); described."""
        pid, self._pid = self._pid, None
        self._close_pipes()
        if pid is None:
            return "unknown"
        status, give_up = None, time.monotonic() + 0.5
        while status is None and time.monotonic() < give_up:
            try:
                done, raw = os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                break
            status = raw if done else None
            if not done:
                time.sleep(0.005)
        self._kill_group(pid)
        if status is None:
            return "it closed the grader's pipe"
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
        pid, self._pid = self._pid, None
        self._close_pipes()
        if pid is not None:
            self._kill_group(pid)

    def _kill_group(self, pid: int) -> None:
        """SIGKILL the child's group (its nanny's or the sandbox launcher's), reap it, sweep what is left."""
        for kill in (lambda: os.killpg(pid, signal.SIGKILL), lambda: os.kill(pid, signal.SIGKILL)):
            try:
                kill()
            except OSError:
                pass
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass
        if self._process is not None:
            self._process.returncode = 0  # reaped above (Popen must not wait for it again)
            self._process = None
        if self.mode is not None:
            self.survivors += self.mode.sweep(self._namespace)  # 0 unless something outlived SIGKILL for 2 s
            self._namespace = None

    def _close_pipes(self) -> None:
        for fd in (self._request_fd, self._reply_fd):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._request_fd = self._reply_fd = None
        self._buffer = b""

    def _printed(self) -> str:
        try:
            self._output.seek(0)
            return self._output.read(MAX_OUTPUT_BYTES).decode("utf-8", errors="replace")
        except (OSError, ValueError):
            return ""


def _nanny(request_fd: int, reply_fd: int, output_fd: int, box: Sandbox) -> None:
    """Between the grader and a forked child: a new session and process group, the child's parent, its exit status.

    The grader kills the whole group (``killpg`` on the nanny's pid, which cannot be reused before the grader
    reaps the nanny); the child cannot leave the group (its seccomp filter refuses ``setsid``/``setpgid``).  The
    nanny exits with the child's exit code, or 128 + the signal that killed it; if the grader dies first, the
    nanny kills the group.
    """
    try:
        os.setsid()
        signal.signal(signal.SIGTERM, lambda *_: os.killpg(0, signal.SIGKILL))
        _parent_death_signal(signal.SIGTERM)
        pid = os.fork()
        if pid == 0:
            try:
                _parent_death_signal(signal.SIGKILL)
                target = box.target
                load = (lambda: dict(target.functions)) if isinstance(target, FunctionsTarget) else (
                    lambda: child.load_file(target.path, box.function_names))
                child.serve(request_fd, reply_fd, output_fd, load, box.function_names, box.limits, seccomp=True,
                            drop=box.drop, torch=not isinstance(target, FileTarget))
            finally:
                os._exit(0)
        os.closerange(3, 1 << 16)  # keep no pipe end open: EOF must mean the child is gone
        while True:
            try:
                status = os.waitpid(pid, 0)[1]
                break
            except InterruptedError:
                continue
        code = os.waitstatus_to_exitcode(status)
        os._exit(code if code >= 0 else 128 - code)
    except BaseException:
        os._exit(127)


def _parent_death_signal(number: int) -> None:
    try:  # Linux-only prctl: elsewhere a dead grader's child lives until its CPU limit
        prctl(1, int(number))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def modules_of(args: tuple, kwargs: dict) -> set[str]:
    """The modules unpickling ``(args, kwargs)`` needs."""
    return _modules(pickle.dumps((args, kwargs), protocol=2))


class _GlobalsSeen(pickle.Unpickler):
    """Unpickles one of the grader's own payloads, noting the module of every global it names (its GLOBAL
    opcodes, as Python 2 spells them: ``__builtin__``, ``copy_reg``); the C unpickler does it in microseconds."""

    def __init__(self, payload: bytes):
        super().__init__(io.BytesIO(payload))
        self.modules: set[str] = set()

    def find_class(self, module: str, name: str):
        self.modules.add(module)
        return super().find_class(module, name)


def _modules(payload: bytes) -> set[str]:
    """The modules a protocol-2 pickle that the grader made needs, top-level packages included."""
    reader = _GlobalsSeen(payload)
    reader.load()
    found = {".".join(module.split(".")[: i + 1]) for module in reader.modules for i in range(module.count(".") + 1)}
    return found - {"builtins", "copyreg", "__builtin__", "copy_reg"}


def _heavy_imports(path: str) -> list[str]:
    """The slow-to-import libraries (torch) a submission mentions anywhere: the grader loads them first, before the
    limits, so the memory limit is the same ``memory_mb`` for everyone (a mention costs only the import's time)."""
    try:
        with open(path, "rb") as stream:
            source = stream.read(1 << 20).decode("utf-8", errors="replace")
    except OSError:
        return []
    return [name for name in HEAVY if re.search(rf"\b{name}\b", source)]


def _line(message: dict) -> bytes:
    return (json.dumps(message) + "\n").encode("utf-8")


def _is_plain(value: Any, depth: int = 0) -> bool:
    """Whether a decoded reply value is what :func:`to_plain` sends (anything else is a protocol violation)."""
    if value is None or isinstance(value, (bool, str, int, float)):
        return True
    if isinstance(value, list):
        return depth < 8 and all(_is_plain(item, depth + 1) for item in value)
    if isinstance(value, dict):
        return set(value) <= {"__unsupported__", "repr"} and all(isinstance(v, str) for v in value.values())
    return False


def _is_kind(kind: Any) -> bool:
    """Whether a reply's type description is what :func:`~reinforce_edu.grading.wire.describe_type` sends."""
    return (isinstance(kind, dict) and set(kind) <= {"type", "dtype", "shape"} and isinstance(kind.get("type"), str)
            and isinstance(kind.get("dtype", ""), str) and isinstance(kind.get("shape", []), list)
            and len(kind.get("shape", [])) <= 32
            and all(type(n) is int for n in kind.get("shape", [])))


def _text(value: Any, limit: int = 4000) -> str:
    """A string from the child, bounded in length (anything else becomes its repr)."""
    text = value if isinstance(value, str) else ("" if value is None else repr(value))
    return text[:limit]
