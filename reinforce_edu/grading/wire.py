r"""The wire between the grader and the child: JSON lines, and a student's values and errors as plain data.

Requests arrive on fd 3 and replies leave on fd 4 (:func:`receive`, :func:`send`).  Requests: ``import`` (the
grader's own imports, which unpickling its arguments needs) and ``call`` (``payload``: base64 of a pickle of
``(args, kwargs)``).  Replies: ``booted`` (confined, the student's code not yet run), ``grader_error``,
``import_error``, ``ready``, ``imported``, ``result`` (plain data only, :func:`to_plain`; the returned type,
:func:`describe_type`, and the arguments the call changed) and ``flag``.  Standard library only: the sandbox
loads this file beside ``child.py`` without importing the grading package.
"""

import json
import os
import sys
import traceback

#: Elements a return value may have (nested lists counted); more is reported as an unsupported output.
MAX_ELEMENTS = 200_000

#: The files of the child's parts beside child.py: a student's traceback leaves out their frames, as it does child.py's.
_PART_FILES = tuple(os.path.join(os.path.dirname(__file__), f"{name}.py") for name in ("confinement", "guard", "wire"))
#: Types by the name they claim (``"numpy.ndarray"``), filled in the sealed copy: a look-alike class is told apart.
_KNOWN: dict = {}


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
                  if not frame.filename.endswith(os.sep + "child.py") and frame.filename not in _PART_FILES
                  and "importlib._bootstrap" not in frame.filename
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

