r"""The student's process: loading the submission and serving the grader's calls, sealed and watched.

Everything here runs in the process that runs student code and imports only
the standard library, so the sandbox can run this file by path (``python -I -S
child.py CONFIG``, :func:`main`) without importing the grading package, whose
exercise modules hold the reference implementations; a forked practice child
(``reinforce-edu grade FILE``, a notebook's ``check()``) calls :func:`serve`.
Its parts lie beside it, as standard-library-only as it is: the confinement
(:mod:`~reinforce_edu.grading.confinement`, before the student's code runs),
the import guard (:mod:`~reinforce_edu.grading.guard`, in a sandbox) and the
wire format (:mod:`~reinforce_edu.grading.wire`: JSON lines, requests on fd 3
and replies on fd 4; fd 0 is ``/dev/null``, 1 and 2 the capture file).  Run by
path, the child imports them from its own folder under a private package name
(``_grading_child``), never through ``reinforce_edu.grading``.
"""

import base64
import encodings.latin_1  # noqa: F401 - unpickling numpy arrays needs it, and as the student it may be unreadable
import importlib.util
import io
import json
import os
import pickle
import signal
import sys
import time

if not __package__:  # run by path (python -I -S child.py): its parts from its own folder, not the grading package
    sys.modules["_grading_child"] = type(sys)("_grading_child")
    sys.modules["_grading_child"].__path__ = [os.path.dirname(os.path.abspath(__file__))]
    __package__ = "_grading_child"

from .confinement import Limits, confine  # noqa: E402 - after the package of a child run by path
from .guard import Guard, _ScrubbingLoader  # noqa: E402
from .wire import _type_name, describe_error, describe_type, receive, send, student_traceback, to_plain  # noqa: E402

#: The modules of the child's own parts, whose functions :func:`serve` seals and watches with this module's.
_PARTS = tuple(sys.modules[f"{__package__}.{name}"] for name in ("confinement", "guard", "wire"))
#: Bytes one child may print through sys.stdout and sys.stderr (the rest is dropped).
MAX_CHILD_OUTPUT_BYTES = 262_144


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
    student's process, so this makes tampering through the modules fail and visible rather than impossible; code
    that walks frames, globals or closures to the sealed scope itself is not seen (exercises/README.md says what
    that gains: the contract point and no flag).  The grader itself trusts only plain data from it and checks the
    values again.
    """
    scope = _sealed()
    if guard is not None:
        guard._send = scope["send"]
    scope["_tampered"] = _watch(guard)
    scope["_serve"](request_fd, reply_fd, output_fd, load, names, limits, seccomp=seccomp, drop=drop, guard=guard,
                    torch=torch)


def _sealed() -> dict:
    """A private copy of the globals of this module and its parts, taken now: their functions are copies that look
    names up in it."""
    scope = {}
    for part in _PARTS:
        scope.update(vars(part))
    scope.update(globals())
    for name, module in (("pickle", pickle), ("json", json), ("os", os), ("base64", base64), ("time", time)):
        scope[name] = type(sys)(module.__name__)
        scope[name].__dict__.update(vars(module))
    for name, value in list(scope.items()):
        if isinstance(value, type(_sealed)) and value.__module__ in {__name__, *(part.__name__ for part in _PARTS)}:
            scope[name] = type(value)(value.__code__, scope, value.__name__, value.__defaults__, value.__closure__)
            scope[name].__kwdefaults__ = value.__kwdefaults__
    modules = [sys.modules[name] for name in ("builtins", "numpy", "torch") if name in sys.modules]
    scope["_KNOWN"] = {f"{kind.__module__}.{kind.__qualname__}": kind for module in modules
                       for kind in vars(module).values() if isinstance(kind, type)}
    return scope


#: What the serving loop's copy asks after every call (:func:`_watch`); nothing outside :func:`serve`.
def _tampered() -> list[str]:
    return []


def _watch(guard: Guard | None):
    """What the copies of :func:`_sealed` still share, as it is now; the function returned names what changed."""
    encoder = json.encoder
    places = [("", globals()), *(("", vars(part)) for part in _PARTS), ("pickle.", pickle.__dict__),
              ("json.", json.__dict__), ("json.encoder.", encoder.__dict__),
              ("json.JSONEncoder.", json.JSONEncoder.__dict__), ("guard.", vars(guard) if guard is not None else {})]
    places += [(f"{kind.__name__}.", kind.__dict__) for kind in (Guard, _ScrubbingLoader, _CappedStream)]
    keys = {"pickle.": ("dumps", "loads"), "json.": ("dumps", "loads", "JSONEncoder", "_default_encoder"),
            "guard.": ("_send", "targets", "stems", "finder", "package_parent")}
    before = [(where, place, name, place[name]) for where, place in places
              for name in keys.get(where, list(place)) if name in place]

    def tampered() -> list[str]:
        return list(dict.fromkeys(where + name for where, place, name, value in before if place.get(name) is not value))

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



def main(config_text: str) -> None:
    """A fresh interpreter in the sandbox: guard, the grader's imports, confine, then load and serve."""
    config = json.loads(config_text)
    request_fd, reply_fd = config["fds"]
    try:
        sys.path.extend(path for path in config["sys_path"] if path not in sys.path)
        guard = Guard(config["targets"], config["target_files"], config["package_parent"])
        guard.install(send)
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
          Limits(**config["limits"]), seccomp=config["seccomp"], guard=guard)


if __name__ == "__main__":
    main(sys.argv[1])
    os._exit(0)
