"""Argument checks shared by the whole package: one rule, one message, one exception type per rule.

Every check takes ``(value, name)``, returns the value converted to its plain Python type, and raises

* ``TypeError`` when the value is not of the right kind at all (a string where a number belongs, a
  float or a bool where an integer belongs), and
* ``ValueError`` when it is of the right kind but outside the allowed range.

The message names the argument and the offending value, e.g. ``"horizon must be non-negative, got -1"``.
"""

from __future__ import annotations

import math
from typing import Any, Collection, TypeVar

import numpy as np

T = TypeVar("T")


def _is_integer(value: Any) -> bool:
    """True for Python and numpy integers, but not for ``bool`` (``True`` is not a count)."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, np.integer))


def check_unit_interval(value: Any, name: str) -> float:
    """``value`` as a float in [0, 1].

    Raises
    ------
    TypeError
        ``value`` is not a number.
    ValueError
        ``value`` lies outside [0, 1] or is NaN.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None
    if not 0.0 <= number <= 1.0:  # also rejects NaN
        raise ValueError(f"{name} must lie in [0, 1], got {value}")
    return number


def check_gamma(value: Any, name: str = "gamma") -> float:
    r"""A discount factor :math:`\gamma \in [0, 1]` as a float (``gamma = 1`` is allowed: the notes' returns
    are undiscounted); raises as :func:`check_unit_interval` does."""
    return check_unit_interval(value, name)


def _check_int_at_least(value: Any, name: str, minimum: int, kind: str, rule: str) -> int:
    """``value`` as an int >= ``minimum``: ``TypeError`` "``name`` must be ``kind``" for a non-integer (a float
    or a bool is not one), ``ValueError`` "``name`` must be ``rule``" below ``minimum``."""
    if not _is_integer(value):
        raise TypeError(f"{name} must be {kind}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be {rule}, got {value}")
    return int(value)


def check_positive_int(value: Any, name: str) -> int:
    """``value`` as an int >= 1: ``TypeError`` for a non-integer (a float or a bool is not one), ``ValueError`` < 1."""
    return _check_int_at_least(value, name, 1, "a positive integer", "a positive integer")


def check_non_negative_int(value: Any, name: str) -> int:
    """``value`` as an int >= 0: ``TypeError`` for a non-integer (a float or a bool is not one), ``ValueError`` < 0."""
    return _check_int_at_least(value, name, 0, "an integer", "non-negative")


def check_int_at_least(value: Any, name: str, minimum: int, reason: str = "") -> int:
    """``value`` as an int >= ``minimum``: ``TypeError`` for a non-integer (a float or a bool is not one),
    ``ValueError`` below ``minimum``; ``reason`` (e.g. ``"a leave-one-out baseline needs another episode"``) is
    added to that message in brackets.

    >>> check_int_at_least(4, "group_size", 2)
    4
    >>> check_int_at_least(1, "group_size", 2, "a leave-one-out baseline needs another episode")
    Traceback (most recent call last):
    ...
    ValueError: group_size must be at least 2 (a leave-one-out baseline needs another episode), got 1
    """
    rule = f"at least {minimum}" + (f" ({reason})" if reason else "")
    return _check_int_at_least(value, name, minimum, "an integer", rule)


def check_horizon(value: Any, name: str = "horizon") -> int | None:
    """A horizon: ``None`` (run until the episode terminates) or a non-negative int.

    Raises
    ------
    TypeError
        ``value`` is neither ``None`` nor an integer.
    ValueError
        ``value`` < 0.
    """
    if value is None:
        return None
    if not _is_integer(value):
        raise TypeError(f"{name} must be an integer or None, got {value!r}")
    return check_non_negative_int(value, name)


def check_positive_float(value: Any, name: str) -> float:
    """``value`` as a finite float > 0 (a learning rate, a step size, a temperature).

    Raises
    ------
    TypeError
        ``value`` is not a number, or is a bool.
    ValueError
        ``value`` is not finite, or is <= 0.
    """
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {number}")
    if number <= 0:
        raise ValueError(f"{name} must be positive, got {number}")
    return number


def check_choice(value: T, name: str, choices: Collection[Any]) -> T:
    """``value`` unchanged when it is one of ``choices``.

    Raises
    ------
    ValueError
        ``value`` is not one of ``choices``; the message lists them,
        e.g. ``"unknown backend 'gpu'; valid backends are ('vector', 'loop', 'table')"``.
    """
    try:
        known = value in choices
    except TypeError:  # an unhashable value is in no set or dict of choices
        known = False
    if not known:
        raise ValueError(f"unknown {name} {value!r}; valid {name}s are {choices}")
    return value
