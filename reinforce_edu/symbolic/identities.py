r"""Deciding identities exactly, and the record a derivation returns.

The ground floor of :mod:`reinforce_edu.symbolic`: the symbols every
derivation shares (:data:`EPSILON`, :data:`GAMMA`), exact numbers from floats
(``0.2 -> 1/5``), the decision procedure :func:`is_zero` ("the difference
simplifies to exactly zero"), the record :class:`Derivation` with its LaTeX,
Markdown and text forms, and :func:`verify_identity` to check an identity of
one's own.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Iterable, Mapping

import numpy as np
import sympy as sp

#: A symbolic slip probability :math:`\eta` (the book's letter for the slip; see :meth:`SymbolicMDP.from_grid`).
EPSILON = sp.Symbol("eta", positive=True)  # named eta: the book keeps epsilon for epsilon-greedy
#: A symbolic discount factor :math:`\gamma`.
GAMMA = sp.Symbol("gamma", positive=True)

#: LaTeX of the symbols this module creates (SymPy's own rendering of ``theta_{0,1}`` drops the backslash).
_LATEX_NAMES: dict[sp.Symbol, str] = {EPSILON: r"\eta", GAMMA: r"\gamma"}

_ARROW_LATEX = {"→": r"\rightarrow", "↑": r"\uparrow", "←": r"\leftarrow", "↓": r"\downarrow"}



def _symbol(name: str, latex: str, **assumptions) -> sp.Symbol:
    symbol = sp.Symbol(name, **assumptions)
    _LATEX_NAMES[symbol] = latex
    return symbol


def to_latex(expr: Any) -> str:
    """LaTeX of a SymPy expression with this module's symbol names (``\\theta_{s,a}``, ``\\pi(a \\mid s)``)."""
    return sp.latex(expr, symbol_names=_LATEX_NAMES)


def _action_latex(name: str) -> str:
    return _ARROW_LATEX.get(name, r"\mathrm{" + name + "}")


def _state_latex(name: str) -> str:
    return name if name.startswith("(") else r"\mathrm{" + name + "}"


def _rational(value: Any) -> sp.Expr:
    """An exact SymPy number: ``0.2 -> 1/5`` when a small denominator reproduces the float exactly.

    Otherwise the float's exact binary value.
    """
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, Fraction):
        return sp.Rational(value.numerator, value.denominator)
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"expected a number, got the boolean {value!r}")
    if isinstance(value, (int, np.integer)):
        return sp.Integer(int(value))
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"expected a number or a SymPy expression, got {type(value).__name__}: {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"an exact number must be finite, got {x}")
    nice = Fraction(x).limit_denominator(10**6)
    exact = nice if float(nice) == x else Fraction(x)
    return sp.Rational(exact.numerator, exact.denominator)


# ------------------------------------------------------------------- deciding identities
def _random_point(symbols: Iterable[sp.Symbol], rng: random.Random) -> dict:
    """Exact rational values in (0, 1) for every symbol (slips, discounts, probabilities and exp-logits alike)."""
    return {s: sp.Rational(rng.randint(1, 97), 101) for s in symbols}


def _definitely_nonzero(expr: sp.Expr, tries: int = 2) -> bool:
    """True when ``expr`` evaluates, at an exact random point, to a number that is certainly not zero."""
    expr = sp.sympify(expr)
    rng = random.Random(20240601)  # a fixed point: the decision is deterministic
    for _ in range(tries):
        value = expr.xreplace(_random_point(sorted(expr.free_symbols, key=str), rng))
        try:
            number = sp.N(value, 40)
        except (TypeError, ValueError, ZeroDivisionError):
            continue
        if number.is_real and number.is_finite and abs(number) > 1e-25:
            return True
    return False


def is_zero(expr: Any) -> bool:
    """Decide, exactly, that a SymPy expression is identically zero.

    First a quick disproof (an exact random point where it is not zero); then
    the proof: the numerator over a common denominator expands to 0, or
    ``cancel`` of the rational function, or ``simplify`` gives 0.  Returns
    True only when SymPy reduced it to the number 0.
    """
    expr = sp.sympify(expr)
    if expr == 0:
        return True
    if _definitely_nonzero(expr):
        return False
    reductions = (lambda e: sp.expand(sp.fraction(sp.together(e))[0]), lambda e: sp.cancel(sp.together(e)), sp.simplify)
    for reduce in reductions:
        if reduce(expr) == 0:
            return True
    return False


def _all_zero(exprs: Iterable[Any]) -> bool:
    return all(is_zero(e) for e in exprs)


def _entries(x: Any) -> list:
    if isinstance(x, sp.MatrixBase):
        return list(x)
    if isinstance(x, (list, tuple)):
        return [e for item in x for e in _entries(item)]
    return [x]


# ------------------------------------------------------------------------ the result record
@dataclass(frozen=True)
class Derivation:
    r"""A checked identity: both sides, whether it holds, and a short derivation to print.

    Attributes
    ----------
    title : str
        What is being shown, in words.
    claim : str
        The identity in LaTeX (without ``$``).
    lhs, rhs : sympy expression or Matrix
        The two sides as computed (a gradient is a column Matrix).
    holds : bool
        True when SymPy proved the claim: ``lhs - rhs`` simplified to exactly
        zero (for a claim that two sides *differ*, an exact point where they
        differ was found as well -- see ``notes``).
    steps : tuple of str
        LaTeX lines of an ``aligned`` environment (each with one ``&``).
    notes : tuple of str
        Plain-text remarks (what was checked, counts, numbers).
    details : dict
        Intermediate expressions and numbers, for the book and the tests.
    """

    title: str
    claim: str
    lhs: Any
    rhs: Any
    holds: bool
    steps: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    details: Mapping[str, Any] = field(default_factory=dict)

    def latex(self) -> str:
        """The derivation as one LaTeX ``aligned`` block (give it to ``IPython.display.Math``)."""
        mark = r"\quad\checkmark" if self.holds else r"\quad\text{(does not hold)}"
        lines = list(self.steps) or [self.claim.replace("=", "&=", 1)]
        lines[-1] = lines[-1] + mark
        return "\\begin{aligned}\n" + " \\\\\n".join(lines) + "\n\\end{aligned}"

    def _repr_latex_(self) -> str:
        return "$$" + self.latex() + "$$"

    def markdown(self) -> str:
        """A bold title, the notes as a list, and the derivation as display math (``$$ ... $$``)."""
        items = "".join(f"- {note}\n" for note in self.notes)
        return f"**{self.title}** ({'holds' if self.holds else 'does not hold'})\n\n{items}\n$$\n{self.latex()}\n$$\n"

    def __str__(self) -> str:
        lines = [f"{self.title}: {'holds' if self.holds else 'DOES NOT HOLD'}", f"  claim: {self.claim}"]
        lines += [f"  - {note}" for note in self.notes]
        return "\n".join(lines)


def _line(left: str, right: str, comment: str | None = None, math: str | None = None) -> str:
    """One ``aligned`` row ``left &= right``, with an optional text ``comment`` or ``math`` remark after ``&&``."""
    remark = rf" && \text{{{comment}}}" if comment else (f" && {math}" if math else "")
    return f"{left} &= {right}" + remark


def _short(expr: Any, max_chars: int = 160) -> str:
    """LaTeX of ``expr``, or a placeholder naming its size when it is too long for a page."""
    text = to_latex(expr)
    if len(text) <= max_chars:
        return text
    terms = len(sp.Add.make_args(sp.sympify(expr))) if not isinstance(expr, sp.MatrixBase) else len(expr)
    return r"\underbrace{\cdots}_{\text{" + f"{terms} terms" + "}}"


def verify_identity(lhs: Any, rhs: Any, title: str = "identity", claim: str = "") -> Derivation:
    """Check ``lhs == rhs`` exactly (entrywise for matrices) and wrap the answer in a :class:`Derivation`.

    Use it to test an identity of one's own -- including a wrong one, whose
    ``holds`` is then False.
    """
    left, right = _entries(lhs), _entries(rhs)
    if len(left) != len(right):
        raise ValueError(f"the two sides have different sizes: {len(left)} and {len(right)} entries")
    holds = _all_zero(a - b for a, b in zip(left, right))
    claim = claim or f"{_short(lhs)} = {_short(rhs)}"
    return Derivation(title, claim, lhs, rhs, holds, steps=(_line(_short(lhs), _short(rhs)),))



__all__ = ["EPSILON", "GAMMA", "Derivation", "is_zero", "to_latex", "verify_identity"]
