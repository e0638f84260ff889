r"""The student's process: confined, watched, loading the submission and answering the grader's calls.

Everything here runs in the process that runs student code and imports only
the standard library, so the sandbox can run this file by path (``python -I -S
child.py CONFIG``, :func:`main`) without importing the grading package, whose
exercise modules hold the reference implementations; a forked practice child
(``reinforce-edu grade FILE``, a notebook's ``check()``) calls :func:`serve`.
Before the student's code runs the process is confined (:func:`confine`): hard
limits (soft = hard: memory, file size, CPU time, processes, open files, no
core dumps), in practice mode a seccomp filter refusing ``kill(-1)``, signals to
process groups, ``setsid`` and ``setpgid`` (so everything the student starts
stays in the group the grader kills), and in a sandbox the :class:`Guard`.

The protocol is JSON lines, requests on fd 3 and replies on fd 4 (fd 0 is
``/dev/null``, 1 and 2 the capture file).  Requests: ``import`` (the grader's
own imports, which unpickling its arguments needs) and ``call`` (``payload``:
base64 of a pickle of ``(args, kwargs)``).  Replies: ``booted`` (confined, the
student's code not yet run), ``grader_error``, ``import_error``, ``ready``,
``imported``, ``result`` (plain data only, :func:`to_plain`; the returned
type, and the arguments the call changed) and ``flag``.
"""

import base64
import encodings.latin_1  # noqa: F401 - unpickling numpy arrays needs it, and as the student it may be unreadable
import importlib.machinery
import importlib.util
import io
import json
import os
import pickle
import signal
import sys
import time
import traceback
from dataclasses import dataclass

#: Elements a return value may have (nested lists counted); more is reported as an unsupported output.
MAX_ELEMENTS = 200_000
#: Bytes one child may print through sys.stdout and sys.stderr (the rest is dropped).
MAX_CHILD_OUTPUT_BYTES = 262_144
#: Address space (MB) added to the memory limit of a notebook's functions when torch is installed, not yet imported.
TORCH_ALLOWANCE_MB = 768


@dataclass(frozen=True)
class Limits:
    """Limits of the student's process; all but the two times are hard limits (``setrlimit``, soft = hard).

    Attributes
    ----------
    timeout : float
        Seconds one call may take (the grader enforces it, so it holds for loops in C code too).
    import_timeout : float
        Seconds importing the submission may take.
    memory_mb : int
        Address space the child may add to what it has when it starts (``RLIMIT_AS``).
    file_mb : int
        Largest file the child may write, its captured output included (``RLIMIT_FSIZE``).
    cpu_seconds : int
        CPU-time backstop of one child (``RLIMIT_CPU``).
    processes : int
        Processes and threads the child may add to those of its user (``RLIMIT_NPROC``).
    open_files : int
        File descriptors one process may hold (``RLIMIT_NOFILE``).
    max_restarts : int
        Children started for one submission before the grader gives up on it.
    """

    timeout: float = 2.0
    import_timeout: float = 10.0
    memory_mb: int = 512
    file_mb: int = 16
    cpu_seconds: int = 600
    processes: int = 64
    open_files: int = 256
    max_restarts: int = 25


# ====================================================================== confinement
def confine(limits: Limits, seccomp: bool = False, drop: tuple[int, int] | None = None, torch: bool = False) -> None:
    """Confine this process for good; raises ``OSError`` if a promise cannot be kept on Linux.

    ``torch``: functions whose source the grader cannot read (a notebook's) may import torch, so they get
    :data:`TORCH_ALLOWANCE_MB` more address space for torch's own mappings; a file that mentions torch has it
    imported by the grader before this, and no allowance.
    """
    import resource  # POSIX-only: reached only in the student's process

    mb, linux = 1 << 20, sys.platform.startswith("linux")
    processes = _tasks(drop[0] if drop else os.getuid()) + limits.processes
    rules = {"RLIMIT_CORE": 0, "RLIMIT_FSIZE": limits.file_mb * mb, "RLIMIT_CPU": limits.cpu_seconds,
             "RLIMIT_NOFILE": limits.open_files, "RLIMIT_NPROC": processes}
    size = _address_space()
    if size:  # torch maps ~500 MB of address space on import: a student who imports it keeps memory_mb for data
        allowance = TORCH_ALLOWANCE_MB if torch and "torch" not in sys.modules and _installed("torch") else 0
        rules["RLIMIT_AS"] = size + (limits.memory_mb + allowance) * mb
    for name, value in rules.items():
        rule = getattr(resource, name, None)
        try:
            hard = resource.getrlimit(rule)[1]
            value = value if hard == resource.RLIM_INFINITY else min(value, hard)
            resource.setrlimit(rule, (value, value))
        except (OSError, ValueError, TypeError):
            if linux:
                raise OSError(f"could not set the hard limit {name}") from None
    if drop is not None:
        os.setgroups([])
        os.setresgid(drop[1], drop[1], drop[1])
        os.setresuid(drop[0], drop[0], drop[0])
        if 0 in os.getresuid() + os.getresgid():
            raise OSError("still root after dropping to the student account")
    if seccomp or drop is not None:
        _prctl(38, 1)  # PR_SET_NO_NEW_PRIVS: no setuid program can give the privileges back
    if seccomp:
        _seccomp()


def _prctl(option: int, value: int) -> None:
    import ctypes  # Linux-only prctl

    if ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), f"prctl({option}) failed")


#: Per architecture: the audit arch, the numbers of kill, setsid and setpgid, and whether x32 numbers exist.
_SYSCALLS = {"x86_64": (0xC000003E, 62, 112, 109, True), "aarch64": (0xC00000B7, 129, 157, 154, False)}


def _seccomp() -> None:
    """Refuse (EPERM) ``kill`` of a pid < 0 (``kill(-1)``, any process group) and ``setsid``/``setpgid``."""
    import ctypes  # Linux-only

    machine = os.uname().machine
    if machine not in _SYSCALLS:
        raise OSError(f"no seccomp filter for the {machine} architecture")
    arch, kill, setsid, setpgid, x32 = _SYSCALLS[machine]
    load, jeq, jge, jset, ret = 0x20, 0x15, 0x35, 0x45, 0x06
    allow, deny = 0x7FFF0000, 0x00050000 | 1  # SECCOMP_RET_ALLOW, SECCOMP_RET_ERRNO | EPERM
    program = [(load, 0, 0, 4), (jeq, 1, 0, arch), (ret, 0, 0, deny), (load, 0, 0, 0)]  # foreign arch: refused
    checks = ([(jge, "deny", 0, 0x40000000)] if x32 else []) + [(jeq, "deny", 0, setsid), (jeq, "deny", 0, setpgid)]
    program += checks + [(jeq, 1, 0, kill), (ret, 0, 0, allow), (load, 0, 0, 16), (jset, "deny", 0, 0x80000000),
                         (ret, 0, 0, allow), (ret, 0, 0, deny)]
    last = len(program) - 1
    program = [(op, last - i - 1 if jt == "deny" else jt, jf, k) for i, (op, jt, jf, k) in enumerate(program)]

    class Instruction(ctypes.Structure):
        _fields_ = [("code", ctypes.c_ushort), ("jt", ctypes.c_ubyte), ("jf", ctypes.c_ubyte), ("k", ctypes.c_uint)]

    class Program(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.POINTER(Instruction))]

    instructions = (Instruction * len(program))(*[Instruction(*row) for row in program])
    if ctypes.CDLL(None, use_errno=True).prctl(22, 2, ctypes.byref(Program(len(program), instructions)), 0, 0):
        raise OSError(ctypes.get_errno(), "the seccomp filter could not be installed")


def _tasks(uid: int) -> int:
    """Processes and threads of ``uid`` now (what ``RLIMIT_NPROC`` counts), from /proc; 0 where unknown."""
    count = 0
    try:
        names = [name for name in os.listdir("/proc") if name.isdigit()]
    except OSError:
        return 0
    for name in names:
        try:
            with open(f"/proc/{name}/status") as status:
                fields = dict(line.split(":", 1) for line in status if ":" in line)
            if int(fields["Uid"].split()[0]) == uid:
                count += int(fields.get("Threads", "1"))
        except (OSError, ValueError, KeyError):
            continue
    return count


def _address_space() -> int:
    """Bytes of virtual memory this process has (Linux: /proc/self/status VmSize); 0 where unknown."""
    try:
        with open("/proc/self/status") as status:
            return next((int(line.split()[1]) * 1024 for line in status if line.startswith("VmSize:")), 0)
    except OSError:
        return 0


def _installed(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


# ====================================================================== the guard (fresh interpreters only)
class Guard:
    """Keeps the library's own implementation of the functions to write out of the student's reach, and tells.

    ``targets`` maps a library module to the names it defines that the
    submission must write itself (``{"reinforce_edu.returns":
    ["discounted_returns"]}``).  A meta-path finder, first on ``sys.meta_path``
    before anything of the library is imported, replaces each of those
    functions by a *tripwire* as soon as its module has run, whoever imported
    it (the grader's unpickling or the student), so the original is never held
    by the process.  Calling a tripwire raises and flags.  An audit hook, which
    cannot be removed, flags what goes around the finder: importing a library
    module with the finder removed, reading a target module's source or
    bytecode, and walking the interpreter's objects with ``gc``.
    """

    def __init__(self, targets: dict, files: list, package_parent: str | None):
        self.targets = {module: set(names) for module, names in targets.items()}
        self.stems = {os.path.splitext(os.path.basename(path))[0] for path in files}
        self.package_parent, self.ours, self.seen = package_parent, 0, set()
        self.inodes = set()  # the target files and their bytecode, by inode: whatever path reaches them
        for path in files:
            folder = os.path.join(os.path.dirname(path), "__pycache__")
            stem = os.path.splitext(os.path.basename(path))[0]
            cached = [os.path.join(folder, name) for name in (os.listdir(folder) if os.path.isdir(folder) else ())
                      if name.split(".")[0] == stem]
            for item in [path, *cached]:
                try:
                    found = os.stat(item)
                    self.inodes.add((found.st_dev, found.st_ino))
                except OSError:
                    continue

    def install(self) -> None:
        guard = self

        class Finder:
            @staticmethod
            def find_spec(name, path=None, target=None):
                if name.split(".")[0] != "reinforce_edu":
                    return None
                if name == "reinforce_edu" and guard.package_parent:
                    spec = importlib.machinery.PathFinder.find_spec(name, [guard.package_parent])
                else:
                    spec = next((s for f in sys.meta_path if f is not Finder and hasattr(f, "find_spec")
                                 for s in [f.find_spec(name, path, target)] if s is not None), None)
                if spec is not None and spec.loader is not None and name in guard.targets:
                    spec.loader = _ScrubbingLoader(spec.loader, guard)
                return spec

        self.finder, self._send = Finder, send  # bound now, before the student's code
        sys.meta_path.insert(0, Finder)
        sys.addaudithook(self._audit)

    def flag(self, text: str) -> None:
        if text not in self.seen and len(self.seen) < 20:
            self.seen.add(text)
            self._send({"type": "flag", "text": text})

    def scrub(self, module) -> None:
        for name in self.targets.get(module.__name__, ()):
            if callable(module.__dict__.get(name)):
                module.__dict__[name] = self._tripwire(module.__name__, name)

    def _tripwire(self, module: str, name: str):
        def tripwire(*args, **kwargs):
            self.flag(f"called the library's own {name} ({module}), the function it had to write")
            raise RuntimeError(f"the library's own {name} ({module}) is not available while this exercise is "
                               f"graded: write {name} yourself")

        tripwire.__name__ = tripwire.__qualname__ = name
        tripwire.__module__ = module
        return tripwire

    def _audit(self, event: str, args: tuple) -> None:
        if self.ours:
            return
        try:
            if event == "import" and args[0] in self.targets and sys.meta_path[:1] != [self.finder]:
                self.flag(f"imported {args[0]} after removing the grader's import guard")
            elif event in ("gc.get_objects", "gc.get_referrers", "gc.get_referents"):
                self.flag(f"searched the interpreter's objects ({event})")
            elif event in ("open", "subprocess.Popen", "os.exec", "os.posix_spawn", "os.system"):
                folder = args[2] if event == "subprocess.Popen" and len(args) > 2 and args[2] else None  # its cwd
                for item in (args[:1] if event == "open" else args[:2]):
                    for text in (item if isinstance(item, (list, tuple)) else [item]):
                        seen = [text] + ([os.path.join(os.fsdecode(folder), os.fsdecode(text))]
                                         if folder is not None and isinstance(text, (str, bytes)) else [])
                        if any(self._is_target_file(path) for path in seen):
                            how = "read" if event == "open" else "ran a program on"
                            self.flag(f"{how} the library's own source of a function it had to write ({text})")
        except Exception:
            pass

    def _is_target_file(self, item) -> bool:
        """A target's source or bytecode: by its path, or by its inode (relative paths, symbolic links, an fd)."""
        text = os.fsdecode(item) if isinstance(item, (str, bytes, os.PathLike)) else ""
        if "reinforce_edu" in text and os.path.basename(text).split(".")[0] in self.stems:
            return True
        try:
            found = os.stat(item) if text else os.fstat(item) if isinstance(item, int) else None
        except (OSError, ValueError, TypeError):
            return False
        return found is not None and (found.st_dev, found.st_ino) in self.inodes


class _ScrubbingLoader:
    """A loader that runs the real one (as the grader's own work), then replaces the target functions."""

    def __init__(self, loader, guard: Guard):
        self.loader, self.guard = loader, guard

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module) -> None:
        self.guard.ours += 1
        try:
            self.loader.exec_module(module)
        finally:
            self.guard.ours -= 1
        self.guard.scrub(module)

    def __getattr__(self, name):
        return getattr(self.loader, name)


# ====================================================================== serving calls
class _CappedStream(io.TextIOBase):
    """``sys.stdout`` / ``sys.stderr`` of the child: unbuffered, silent after a shared byte budget."""

    def __init__(self, fd: int, budget: list):
        self._fd, self._budget = fd, budget

    def write(self, text) -> int:
        if not isinstance(text, str):
            raise TypeError(f"write() argument must be str, not {type(text).__name__}")
        data = text.encode("utf-8", errors="replace")[: max(self._budget[0], 0)]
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

    @property
    def encoding(self) -> str:
        return "utf-8"


def serve(request_fd: int, reply_fd: int, output_fd: int, load, names, limits: Limits, *, seccomp: bool = False,
          drop: tuple[int, int] | None = None, guard: Guard | None = None, torch: bool = False) -> None:
    """Confine this process, say ``booted``, load the submission (``load()``: name -> object) and serve calls.

    The serving runs in copies of this module's functions made now, before the student's code, that look names up
    in a private copy of the module's globals, with ``pickle``, ``json``, ``os``, ``base64`` and ``time`` as they
    are now (:func:`_sealed`): a submission that rebinds ``_changed``, ``describe_type`` or ``pickle.dumps`` in the
    process changes none of the verdicts.  What the copies still share (the json encoder's insides, the classes
    here) is compared after every call (:func:`_watch`): a change fails the call and is flagged.  The child is the
    student's process, so this makes tampering fail and visible rather than impossible; the grader itself trusts
    only plain data from it and checks the values again.
    """
    scope = _sealed()
    if guard is not None:
        guard._send = scope["send"]
    scope["_tampered"] = _watch(guard)
    scope["_serve"](request_fd, reply_fd, output_fd, load, names, limits, seccomp=seccomp, drop=drop, guard=guard,
                    torch=torch)


def _sealed() -> dict:
    """A private copy of this module's globals, taken now: its functions are copies that look names up in it."""
    scope = dict(globals())
    for name, module in (("pickle", pickle), ("json", json), ("os", os), ("base64", base64), ("time", time)):
        scope[name] = type(sys)(module.__name__)
        scope[name].__dict__.update(vars(module))
    for name, value in list(scope.items()):
        if isinstance(value, type(_sealed)) and value.__module__ == __name__:
            scope[name] = type(value)(value.__code__, scope, value.__name__, value.__defaults__, value.__closure__)
            scope[name].__kwdefaults__ = value.__kwdefaults__
    modules = [sys.modules[name] for name in ("builtins", "numpy", "torch") if name in sys.modules]
    scope["_KNOWN"] = {f"{kind.__module__}.{kind.__qualname__}": kind for module in modules
                       for kind in vars(module).values() if isinstance(kind, type)}
    return scope


#: What the serving loop's copy asks after every call (:func:`_watch`); nothing outside :func:`serve`.
def _tampered() -> list[str]:
    return []


#: Types by the name they claim (``"numpy.ndarray"``), filled in the sealed copy: a look-alike class is told apart.
_KNOWN: dict = {}


def _watch(guard: Guard | None):
    """What the copies of :func:`_sealed` still share, as it is now; the function returned names what changed."""
    encoder = json.encoder
    places = {"": globals(), "pickle.": pickle.__dict__, "json.": json.__dict__, "json.encoder.": encoder.__dict__,
              "json.JSONEncoder.": json.JSONEncoder.__dict__, "guard.": vars(guard) if guard is not None else {}}
    places.update({f"{kind.__name__}.": kind.__dict__ for kind in (Guard, _ScrubbingLoader, _CappedStream)})
    keys = {"pickle.": ("dumps", "loads"), "json.": ("dumps", "loads", "JSONEncoder", "_default_encoder"),
            "guard.": ("_send", "targets", "stems", "finder", "package_parent")}
    before = {(where, name): places[where][name] for where in places
              for name in keys.get(where, list(places[where])) if name in places[where]}

    def tampered() -> list[str]:
        return [where + name for (where, name), value in before.items() if places[where].get(name) is not value]

    return tampered
def _serve(request_fd: int, reply_fd: int, output_fd: int, load, names, limits: Limits, *, seccomp: bool = False,
           drop: tuple[int, int] | None = None, guard: Guard | None = None, torch: bool = False) -> None:
    for name in ("SIGINT", "SIGTERM", "SIGALRM", "SIGHUP", "SIGPIPE", "SIGCHLD"):
        try:
            signal.signal(getattr(signal, name), signal.default_int_handler if name == "SIGINT" else signal.SIG_DFL)
        except (AttributeError, OSError, ValueError):
            pass
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the file limit raises OSError instead
    import fcntl  # POSIX-only

    # fds: 0 = /dev/null, 1 and 2 = the capture file, 3 = requests, 4 = replies; nothing else.
    output_fd, request_fd, reply_fd = (fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (output_fd, request_fd, reply_fd))
    for target, source in ((0, os.open(os.devnull, os.O_RDONLY)), (1, output_fd), (2, output_fd), (3, request_fd),
                           (4, reply_fd)):
        os.dup2(source, target, inheritable=target < 3)
    os.closerange(5, 1 << 16)
    os.lseek(1, 0, os.SEEK_END)
    try:
        confine(limits, seccomp, drop, torch)
        namespace = os.readlink("/proc/self/ns/pid") if os.path.exists("/proc/self/ns/pid") else None
    except BaseException as error:  # never run student code unconfined
        send({"type": "grader_error", "error": f"the sandbox could not confine the student's process ({error})"})
        os._exit(0)
    send({"type": "booted", "pidns": namespace})
    if "torch" in sys.modules:  # forked OpenMP pools hang unless torch goes single-threaded
        try:
            sys.modules["torch"].set_num_threads(1)
        except Exception:
            pass
    sys.stdin = sys.__stdin__ = open(0, "r", closefd=False)
    budget = [MAX_CHILD_OUTPUT_BYTES]
    sys.stdout = sys.__stdout__ = _CappedStream(1, budget)
    sys.stderr = sys.__stderr__ = _CappedStream(2, budget)
    try:
        functions = load()
    except BaseException as error:  # SyntaxError, SystemExit, KeyboardInterrupt, ...
        send({"type": "import_error", "error": describe_error(error), "traceback": student_traceback(error)})
        return
    send({"type": "ready", "functions": {name: ("ok" if callable(functions.get(name)) else "not callable"
                                               if name in functions else "missing") for name in names}})
    while True:
        request = receive()
        if request is None:
            return
        if request.get("type") == "import":
            send(_import(request.get("modules", []), guard))
            continue
        started = time.perf_counter()
        try:
            args, kwargs = pickle.loads(base64.b64decode(request["payload"]))  # the grader's own data
            before = _snapshot(args, kwargs)
            value = functions[request["function"]](*args, **kwargs)
            reply = {"type": "result", "id": request["id"], "ok": True, "value": to_plain(value),
                     "kind": describe_type(value), "mutated": _changed(before, _snapshot(args, kwargs))}
            replaced = _tampered()
            if replaced:
                if guard is not None:
                    guard.flag(f"replaced the grader's own functions in its process ({', '.join(replaced[:5])})")
                raise RuntimeError(f"your code replaced part of the grader in its process ({', '.join(replaced[:5])})"
                                   "; calls are not graded after that")
        except BaseException as error:  # everything, SystemExit and KeyboardInterrupt included
            reply = {"type": "result", "id": request.get("id"), "ok": False, "error_type": _type_name(error),
                     "error": describe_error(error), "traceback": student_traceback(error)}
        reply["seconds"] = time.perf_counter() - started
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:
            pass
        send(reply)


def _import(modules, guard: Guard | None) -> dict:
    """The grader's own imports (what unpickling its arguments needs), as the grader's work, not the student's."""
    if guard is not None:
        guard.ours += 1
    try:
        for module in modules:
            __import__(module)
        return {"type": "imported"}
    except BaseException as error:
        return {"type": "import_failed", "error": describe_error(error)}
    finally:
        if guard is not None:
            guard.ours -= 1


def _snapshot(args, kwargs) -> dict:
    named = {str(i): value for i, value in enumerate(args)} | {str(k): v for k, v in kwargs.items()}
    shots = {}
    for name, value in named.items():
        try:
            shots[name] = pickle.dumps(value, protocol=2)
        except BaseException:
            shots[name] = None
    return shots


def _changed(before: dict, after: dict) -> list[str]:
    """The arguments (positions ``"0"``, ``"1"``, ... or keyword names) whose value the call changed."""
    return [name for name, shot in before.items() if shot is None or after.get(name) != shot]


def load_file(path: str, names) -> dict:
    """Import the submission at ``path`` as module ``submission``, its folder first on ``sys.path``."""
    path = os.path.abspath(path)
    if os.path.dirname(path) not in sys.path:
        sys.path.insert(0, os.path.dirname(path))
    spec = importlib.util.spec_from_file_location("submission", path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules["submission"] = module
    spec.loader.exec_module(module)
    return {name: getattr(module, name) for name in names if hasattr(module, name)}


def send(message: dict) -> None:
    data = (json.dumps(message, allow_nan=True) + "\n").encode("utf-8")
    while data:
        try:
            data = data[os.write(4, data):]
        except OSError:
            os._exit(0)


def receive() -> dict | None:
    """The next request line from the grader (``None``: the grader hung up)."""
    chunks = []
    while True:
        try:
            chunk = os.read(3, 1 << 16)
        except OSError:
            return None
        if not chunk:
            return None
        chunks.append(chunk)
        if chunk.endswith(b"\n"):
            return json.loads(b"".join(chunks))


def to_plain(value, _depth: int = 0, _budget: list | None = None):
    """A return value as plain JSON data: numbers, bools, strings, ``None`` and (nested) lists.

    numpy arrays and scalars and torch tensors become lists and numbers;
    anything else becomes ``{"__unsupported__": type name, "repr": ...}``,
    which the grader reports as the wrong type.  Runs in the child; the
    grader validates the result again, so nothing here has to be trusted.
    """
    budget = [MAX_ELEMENTS] if _budget is None else _budget
    budget[0] -= 1
    if budget[0] < 0 or _depth > 6:
        return {"__unsupported__": "oversized output", "repr": "too many elements or nesting levels"}
    if value is None or type(value) in (bool, int, str, float):
        return value
    numpy = sys.modules.get("numpy")
    if numpy is not None:
        if isinstance(value, numpy.ndarray):
            if value.dtype.kind == "O":
                return [to_plain(v, _depth + 1, budget) for v in value.tolist()]
            if value.dtype.kind not in "biuf":
                return {"__unsupported__": f"numpy array of dtype {value.dtype}", "repr": ""}
            if value.size > MAX_ELEMENTS:
                return {"__unsupported__": "oversized output", "repr": f"array of shape {value.shape}"}
            return to_plain(value.tolist(), _depth, budget)
        if isinstance(value, numpy.bool_):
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
    for kind in (bool, int):
        if isinstance(value, kind):
            return kind(value)
    if isinstance(value, float):
        return float.__float__(value)
    try:
        shown = repr(value)[:120]
    except BaseException:
        shown = "<repr failed>"
    return {"__unsupported__": _type_name(value)[:80], "repr": shown}


def describe_type(value) -> dict:
    """The Python type of a return value (``{"type": "numpy.ndarray", "dtype": "float64", "shape": [3]}``)."""
    try:
        kind = type(value)
        name = kind.__name__ if kind.__module__ == "builtins" else f"{kind.__module__}.{kind.__qualname__}"
        if _KNOWN.get(f"builtins.{name}" if kind.__module__ == "builtins" else name, kind) is not kind:
            name = f"a class of the submission that calls itself {name}"
        found = {"type": name}
        for name in ("dtype", "shape"):
            attribute = getattr(value, name, None)
            if attribute is not None and not callable(attribute):
                found[name] = list(attribute) if name == "shape" else str(attribute)
        return {key: (text[:80] if isinstance(text, str) else text) for key, text in found.items()}
    except BaseException:
        return {"type": "unknown"}


def describe_error(error: BaseException) -> str:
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
    return f"{_type_name(error)}: {message}"[:2000]


def student_traceback(error: BaseException) -> str:
    """The traceback without the grader's own frames (at most 8 frames)."""
    try:
        frames = [frame for frame in traceback.extract_tb(error.__traceback__)
                  if not frame.filename.endswith(os.sep + "child.py") and "importlib._bootstrap" not in frame.filename
                  and "<frozen" not in frame.filename]
        return "".join(traceback.format_list(frames[-8:]))[-3000:]
    except BaseException:
        return ""


def _type_name(value) -> str:
    """The name of ``value``'s type, printable characters only (a class can be named with newlines and escapes)."""
    try:
        return "".join(c for c in str(type(value).__name__)[:100] if c.isprintable()) or "?"
    except BaseException:
        return "BaseException"


def main(config_text: str) -> None:
    """A fresh interpreter in the sandbox: guard, the grader's imports, confine, then load and serve."""
    config = json.loads(config_text)
    request_fd, reply_fd = config["fds"]
    try:
        sys.path.extend(path for path in config["sys_path"] if path not in sys.path)
        guard = Guard(config["targets"], config["target_files"], config["package_parent"])
        guard.install()
        guard.ours += 1
        for module in ["numpy", *config["preload"]]:  # what the grader's arguments need: failing, a grader error
            __import__(module)
        for module in config["optional"]:  # torch, if the submission imports it: before the import clock
            try:
                __import__(module)
            except ImportError:
                pass
        guard.ours -= 1
        os.chdir(os.path.dirname(config["path"]))
    except BaseException as error:
        message = {"type": "grader_error",
                   "error": f"the sandbox's interpreter could not start ({describe_error(error)})"}
        os.write(reply_fd, (json.dumps(message) + "\n").encode())
        os._exit(0)
    serve(request_fd, reply_fd, 1, lambda: load_file(config["path"], config["names"]), config["names"],
          Limits(**config["limits"]), seccomp=config["seccomp"], guard=guard, torch=config["torch"])


if __name__ == "__main__":
    main(sys.argv[1])
    os._exit(0)
