r"""Reading a student's return value as plain numbers, and comparing it with the reference.

The student's process never hands the grader an object: it sends JSON (lists,
numbers, ``true``/``false``, ``null``; anything else arrives as a small
``{"__unsupported__": type name, "repr": ...}`` record).  The grader's process
then checks the *type and shape* of that plain data here and converts it to
floats or integers before any comparison.  So an object whose ``__eq__`` always
says ``True`` cannot pass a check: by the time anything is compared it is a
float that the grader built itself.

Each :class:`Output` answers three questions: is this plain value the kind of
thing the task asks for (:meth:`Output.read`, which raises :class:`WrongOutput`
with a message a student can act on), does it agree with the reference
(:meth:`Output.disagreement`, ``None`` when it does), and how to print it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np


class WrongOutput(Exception):
    """The returned value is not of the type or shape the task asks for."""


def describe_plain(value: Any) -> str:
    """A short description of a plain (JSON-decoded) value for messages."""
    if isinstance(value, dict) and "__unsupported__" in value:
        return f"an object of type {value['__unsupported__']} ({str(value.get('repr', ''))[:80]})"
    if value is None:
        return "None (did you forget `return`?)"
    if isinstance(value, bool):
        return f"the bool {value}"
    if isinstance(value, (int, float)):
        return f"the number {format_number(value)}"
    if isinstance(value, list):
        return f"a sequence of length {len(value)}"
    if isinstance(value, str):
        return f"the string {value[:40]!r}"
    return f"a {type(value).__name__}"


def describe_result(value: Any) -> str:
    """A returned plain value for the "got:" line: the numbers themselves (nan included), else what it is."""
    return format_value(value) if _numeric(value) else describe_plain(value)


def _numeric(value: Any, depth: int = 0) -> bool:
    if isinstance(value, list):
        return depth < 4 and all(_numeric(v, depth + 1) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def format_number(x: float) -> str:
    """Up to 10 significant digits; integers without a decimal point; zero without a sign."""
    if isinstance(x, bool):
        return str(x)
    if x == 0:
        return "0" if isinstance(x, int) else "0.0"
    if isinstance(x, int) or (isinstance(x, float) and x.is_integer() and abs(x) < 1e15):
        return str(int(x)) if isinstance(x, int) else f"{x:.1f}"
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return f"{x:.10g}"


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise WrongOutput(f"{what} must be a number, got {describe_plain(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise WrongOutput(f"{what} is an integer too large to be a float") from None
    if math.isnan(number):
        raise WrongOutput(f"{what} is nan (not a number): "
                          "somewhere a 0/0, inf - inf or log of a negative number happened")
    return number


def _integer(value: Any, what: str) -> int:
    if isinstance(value, bool):
        raise WrongOutput(f"{what} must be an integer, got {describe_plain(value)}")
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if not isinstance(value, int):
        raise WrongOutput(f"{what} must be an integer, got {describe_plain(value)}")
    return value


def _flat_numbers(value: Any, what: str) -> np.ndarray:
    if not isinstance(value, list):
        raise WrongOutput(f"{what} must be a sequence of numbers (list, tuple or 1-d array), "
                          f"got {describe_plain(value)}")
    numbers = []
    for i, item in enumerate(value):
        if isinstance(item, list):
            raise WrongOutput(f"{what} must be one-dimensional, but element [{i}] is itself a sequence")
        numbers.append(_number(item, f"{what}[{i}]"))
    return np.array(numbers, dtype=np.float64)


@dataclass(frozen=True)
class Output(ABC):
    """Base class: how one kind of return value is read, compared and shown."""

    rtol: float = 1e-7
    atol: float = 1e-9

    @abstractmethod
    def read(self, plain: Any, expected: Any) -> Any:
        """The plain value as the grader's own numbers; raises :class:`WrongOutput` when it is the wrong kind."""

    @abstractmethod
    def disagreement(self, expected: Any, got: Any) -> str | None:
        """``None`` when ``got`` agrees with ``expected``, else where and how they differ."""

    def show(self, value: Any) -> str:
        return format_value(value)

    def agrees(self, expected: Any, got: Any) -> bool:
        return self.disagreement(expected, got) is None

    def _close(self, expected: float, got: float) -> bool:
        return bool(np.isclose(got, expected, rtol=self.rtol, atol=self.atol))


def format_value(value: Any) -> str:
    """Numbers, tuples and arrays printed compactly (10 significant digits)."""
    if isinstance(value, np.ndarray):
        return format_value(value.tolist())
    if isinstance(value, tuple):
        return "(" + ", ".join(format_value(v) for v in value) + ("," if len(value) == 1 else "") + ")"
    if isinstance(value, list):
        if len(value) > 12:  # a long episode: its ends
            return ("[" + ", ".join(format_value(v) for v in value[:6]) + ", ..., "
                    + ", ".join(format_value(v) for v in value[-3:]) + f"] ({len(value)} entries)")
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return format_number(float(value))
    return repr(value)


@dataclass(frozen=True)
class Number(Output):
    """A single float (a probability, a value, a loss)."""

    name: str = "the result"

    def read(self, plain: Any, expected: Any) -> float:
        if isinstance(plain, list):
            raise WrongOutput(f"{self.name} must be a single number, got {describe_plain(plain)}")
        return _number(plain, self.name)

    def disagreement(self, expected: float, got: float) -> str | None:
        if self._close(float(expected), float(got)):
            return None
        return f"expected {format_number(float(expected))}, got {format_number(float(got))}"


@dataclass(frozen=True)
class Vector(Output):
    """A one-dimensional sequence of floats whose length is the reference's."""

    name: str = "the result"
    element: str = "[{}]"
    length_rule: str = ""

    def read(self, plain: Any, expected: Any) -> np.ndarray:
        values = _flat_numbers(plain, self.name)
        n = len(np.asarray(expected))
        if len(values) != n:
            rule = f" ({self.length_rule})" if self.length_rule else ""
            raise WrongOutput(f"{self.name} must have {n} entries{rule}, got {len(values)}")
        return values

    def disagreement(self, expected: Any, got: np.ndarray) -> str | None:
        expected = np.asarray(expected, dtype=np.float64)
        close = np.isclose(got, expected, rtol=self.rtol, atol=self.atol)
        if close.all():
            return None
        i = int(np.argmin(close))
        where = self.element.format(i)
        return f"{where}: expected {format_number(float(expected[i]))}, got {format_number(float(got[i]))}"


@dataclass(frozen=True)
class Matrix(Output):
    """A two-dimensional array of floats with the reference's shape."""

    name: str = "the result"
    element: str = "[{}, {}]"

    def read(self, plain: Any, expected: Any) -> np.ndarray:
        shape = np.asarray(expected).shape
        if not isinstance(plain, list):
            raise WrongOutput(f"{self.name} must be an array of shape {shape}, got {describe_plain(plain)}")
        rows = []
        for i, row in enumerate(plain):
            if not isinstance(row, list):
                raise WrongOutput(f"{self.name} must be two-dimensional with shape {shape}, "
                                  f"but row {i} is {describe_plain(row)}")
            rows.append(_flat_numbers(row, f"{self.name}[{i}]"))
        if len(rows) != shape[0] or any(len(row) != shape[1] for row in rows):
            got_shape = (len(rows), len(rows[0]) if rows else 0) if len({len(r) for r in rows}) <= 1 else "ragged"
            raise WrongOutput(f"{self.name} must have shape {shape}, got {got_shape}")
        return np.array(rows, dtype=np.float64).reshape(shape)

    def disagreement(self, expected: Any, got: np.ndarray) -> str | None:
        expected = np.asarray(expected, dtype=np.float64)
        close = np.isclose(got, expected, rtol=self.rtol, atol=self.atol)
        if close.all():
            return None
        i, j = (int(k) for k in np.argwhere(~close)[0])
        return (f"{self.element.format(i, j)}: expected {format_number(float(expected[i, j]))}, "
                f"got {format_number(float(got[i, j]))}")


@dataclass(frozen=True)
class Cell(Output):
    """A grid cell ``(x, y)``: two integers."""

    name: str = "the next cell"

    def read(self, plain: Any, expected: Any) -> tuple[int, int]:
        if not isinstance(plain, list) or len(plain) != 2:
            raise WrongOutput(f"{self.name} must be a pair (x, y) of two integers, got {describe_plain(plain)}")
        return (_integer(plain[0], f"{self.name}[0] (x)"), _integer(plain[1], f"{self.name}[1] (y)"))

    def disagreement(self, expected: Any, got: tuple[int, int]) -> str | None:
        expected = (int(expected[0]), int(expected[1]))
        if tuple(got) == expected:
            return None
        return f"expected {expected}, got {tuple(got)}"


@dataclass(frozen=True)
class Index(Output):
    """An action index: one integer."""

    name: str = "the action"

    def read(self, plain: Any, expected: Any) -> int:
        if isinstance(plain, list):
            raise WrongOutput(f"{self.name} must be one integer, got {describe_plain(plain)}")
        return _integer(plain, self.name)

    def disagreement(self, expected: Any, got: int) -> str | None:
        if int(got) == int(expected):
            return None
        return f"expected {int(expected)}, got {int(got)}"


@dataclass(frozen=True)
class Pair(Output):
    """Two named floats, e.g. ``(mean, standard_error)``."""

    names: tuple[str, str] = ("first", "second")
    compare: tuple[bool, bool] = (True, True)

    def read(self, plain: Any, expected: Any) -> tuple[float, float]:
        if not isinstance(plain, list) or len(plain) != 2:
            raise WrongOutput(
                f"the result must be a pair ({self.names[0]}, {self.names[1]}) of two numbers, "
                f"got {describe_plain(plain)}"
            )
        return (_number(plain[0], self.names[0]), _number(plain[1], self.names[1]))

    def disagreement(self, expected: Any, got: tuple[float, float]) -> str | None:
        for name, used, e, g in zip(self.names, self.compare, expected, got):
            if used and not self._close(float(e), float(g)):
                return f"{name}: expected {format_number(float(e))}, got {format_number(float(g))}"
        return None


@dataclass(frozen=True)
class Returns:
    """A result's documented type, judged on the child's description of the value it returned.

    ``kind`` is ``"float"`` (a Python float or ``np.float64``; an int is a float too), ``"int"`` (a Python or
    numpy integer), ``"array"`` (a numpy array of float64 with the reference's shape), ``"sequence"`` (a list of
    numbers or a 1-d numpy array of float64), ``"pair"`` (a tuple of two floats) or ``"cell"`` (a tuple of two
    ints).  The description comes from :func:`~reinforce_edu.grading.sandbox.value_kind`, in the child.
    """

    kind: str

    def documented(self, expected: Any = None) -> str:
        """What the task asks for (with the reference's shape when ``expected`` is given)."""
        shape = None if expected is None else np.shape(expected)
        array = "a numpy array of float64" + ("" if shape is None else f" with shape {shape}")
        sequence = "a list of numbers or a 1-d numpy array of float64" + (f", of length {shape[0]}" if shape else "")
        return {"float": "a float", "int": "an int", "array": array, "sequence": sequence,
                "pair": "a tuple of two floats", "cell": "a tuple (x, y) of two ints"}[self.kind]

    def problem(self, kind: Any, plain: Any, expected: Any) -> str | None:
        """``None`` when the returned value has the documented type, else what is wrong and what the task asks.

        ``kind`` is the child's description of the returned object (``{"type": "numpy.ndarray", "dtype":
        "float64", "shape": [3]}``), ``plain`` its value as plain data.
        """
        name = kind.get("type", "") if isinstance(kind, dict) else ""
        shape = list(np.shape(expected))
        integer = name == "int" or name.startswith(("numpy.int", "numpy.uint"))
        array = name == "numpy.ndarray" and kind.get("dtype") == "float64" and kind.get("shape") == shape
        numbers = isinstance(plain, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                  for v in plain)
        good = {"float": integer or name in ("float", "numpy.float64"), "int": integer, "array": array,
                "sequence": array or (name == "list" and numbers and len(plain) == shape[0]),
                "pair": name == "tuple" and numbers and len(plain) == 2,
                "cell": name == "tuple" and numbers and len(plain) == 2 and all(isinstance(v, int) for v in plain),
                }[self.kind]
        if good:
            return None
        return f"the task asks for {self.documented(expected)}; your function returned {_kind_text(kind)}"


def _kind_text(kind: Any) -> str:
    """The child's description of a returned object, in words."""
    name = kind.get("type", "") if isinstance(kind, dict) else ""
    if name == "numpy.ndarray":
        return f"a numpy array of {kind.get('dtype')} with shape {tuple(kind.get('shape') or ())}"
    if name.startswith("torch."):
        return (f"a torch tensor ({kind.get('dtype')}, shape {tuple(kind.get('shape') or ())}): convert it (float(x), "
                "x.item() or x.numpy())")
    if name.startswith("numpy.float"):
        return f"a {name} scalar (compute in float64)"
    return "None (did you forget `return`?)" if name == "NoneType" else f"a {name or 'value of unknown type'}"
