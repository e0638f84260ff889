r"""Symbolic policies: :class:`SymbolicPolicy`, a policy table :math:`\pi(a \mid s)` of SymPy expressions
(:func:`symbolic_softmax_policy`, :func:`probability_policy`, :func:`constant_policy`).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Mapping, Sequence

import numpy as np
import sympy as sp

from .identities import (
    _LATEX_NAMES,
    _action_latex,
    _rational,
    _state_latex,
    _symbol,
    is_zero,
)
from .worlds import SymbolicMDP, as_symbolic_mdp, exact_distribution


# ------------------------------------------------------------------------ symbolic policies
@dataclass(frozen=True, eq=False)
class SymbolicPolicy:
    r"""A policy table whose entries are SymPy expressions, and how to differentiate it.

    Attributes
    ----------
    table : sympy.ImmutableMatrix, shape (S, A)
        ``table[s, a]`` is :math:`\pi(a \mid s)`.  Rows of terminal states are
        uniform constants (never used).
    parameters : tuple of Symbol
        What a gradient is taken with respect to: the logits
        :math:`\theta_{s,a}` (softmax) or the free probabilities (probabilities).
    kind : {"softmax", "probabilities", "constant"}
    variables : tuple of Symbol
        The symbols the table is written in: :math:`e^{\theta_{s,a}}` (as
        positive symbols) for a softmax, the parameters themselves otherwise.
    cells : tuple of (int, int)
        ``cells[i] = (s, a)``: the state and action of parameter ``i``.
    """

    table: sp.ImmutableMatrix
    parameters: tuple
    kind: str
    variables: tuple
    cells: tuple = ()

    def log(self, state: int, action: int) -> sp.Expr:
        r""":math:`\log \pi(a \mid s)`."""
        return sp.log(self.table[state, action])

    def grad(self, expr: Any) -> sp.Matrix:
        r"""The column of :math:`\partial\,\mathrm{expr} / \partial \theta_i` over :attr:`parameters`.

        For a softmax the table is written in :math:`u = e^{\theta}`, and the
        chain rule gives :math:`\partial / \partial \theta = u\, \partial / \partial u`.
        """
        expr = sp.sympify(expr)
        if self.kind == "softmax":
            return sp.Matrix([u * sp.diff(expr, u) for u in self.variables])
        return sp.Matrix([sp.diff(expr, p) for p in self.variables])

    def display(self, expr: Any) -> Any:
        r"""``expr`` rewritten in the parameters (:math:`e^{\theta_{s,a}}` instead of the internal symbol)."""
        if self.kind != "softmax":
            return expr
        return sp.sympify(expr).xreplace({u: sp.exp(t) for u, t in zip(self.variables, self.parameters)})

    def point(self, values: Mapping | Sequence | float | None = None) -> dict:
        r"""A substitution for the internal variables from parameter values.

        ``values`` maps parameters to numbers, or is a sequence in the order of
        :attr:`parameters`, or a full (S, A) table (a logits table for a
        softmax, a probability table otherwise; only the parameters' cells are
        read), or one number for all; ``None`` means 0 (the uniform softmax).
        For a softmax :math:`u = e^{\theta}` exactly.
        """
        if values is None:
            values = 0
        if isinstance(values, Mapping):
            chosen = [values.get(p, 0) for p in self.parameters]
        elif isinstance(values, (int, float, sp.Basic, Fraction)) and not isinstance(values, sp.MatrixBase):
            chosen = [values] * len(self.parameters)
        else:
            array = np.asarray(values, dtype=object)
            if array.shape == tuple(self.table.shape) and self.cells:
                chosen = [array[s, a] for s, a in self.cells]
            else:
                chosen = list(array.ravel())
            if len(chosen) != len(self.parameters):
                raise ValueError(
                    f"need {len(self.parameters)} parameter values or an {tuple(self.table.shape)} table, "
                    f"got shape {array.shape}"
                )
        chosen = [_rational(v) for v in chosen]
        if self.kind == "softmax":
            return {u: sp.exp(v) for u, v in zip(self.variables, chosen)}
        return dict(zip(self.variables, chosen))

    def numeric(self, values: Mapping | Sequence | float | None = None) -> np.ndarray:
        """The policy as a float (S, A) array at the given parameter values."""
        point = self.point(values)
        return np.array(self.table.xreplace(point).evalf(), dtype=np.float64)

    def frozen(self, suffix: str = "bar") -> "SymbolicPolicy":
        r"""A copy written in fresh symbols :math:`\bar\theta` (for a sampling distribution held fixed)."""
        if self.kind == "constant":
            return self

        def bar(symbol):
            latex = _LATEX_NAMES.get(symbol, symbol.name)
            if r"\theta" in latex:
                latex = latex.replace(r"\theta", r"\bar\theta", 1)
            else:
                latex = latex.replace(r"\pi", r"\bar\pi", 1)
            return _symbol(symbol.name + suffix, latex, **symbol.assumptions0)

        variables = {v: bar(v) for v in self.variables}
        parameters = tuple(variables[p] if p in variables else bar(p) for p in self.parameters)
        return SymbolicPolicy(self.table.xreplace(variables), parameters, self.kind,
                              tuple(variables[v] for v in self.variables), self.cells)


def _policy_symbol_names(mdp: SymbolicMDP, s: int, a: int) -> tuple[str, str, str]:
    """The plain name and the LaTeX pieces of the state and action.

    The plain name is ``(0,0),→``: the state's and action's names, so that equal names mean equal symbols.
    """
    state, action = mdp.state_names[s], mdp.action_names[a]
    return f"{state},{action}", _state_latex(state), _action_latex(action)


def symbolic_softmax_policy(mdp: Any) -> SymbolicPolicy:
    r"""The tabular softmax policy :math:`\pi_\theta(a \mid s) = e^{\theta_{s,a}} / \sum_b e^{\theta_{s,b}}`.

    Equation ``eq-softmax`` of the book.

    With symbolic logits (the symbolic twin of :func:`reinforce_edu.softmax.softmax_policy`).

    One logit per live state and action; terminal rows are uniform constants.
    """
    mdp = as_symbolic_mdp(mdp)
    rows, parameters, variables, cells = [], [], [], []
    for s in range(mdp.n_states):
        if mdp.terminal[s]:
            rows.append([sp.Rational(1, mdp.n_actions)] * mdp.n_actions)
            continue
        exps = []
        for a in range(mdp.n_actions):
            index, state, action = _policy_symbol_names(mdp, s, a)
            theta = _symbol(f"theta_{{{index}}}", rf"\theta_{{{state},{action}}}", real=True)
            u = _symbol(f"exp_theta_{{{index}}}", rf"e^{{\theta_{{{state},{action}}}}}", positive=True)
            parameters.append(theta)
            variables.append(u)
            cells.append((s, a))
            exps.append(u)
        total = sp.Add(*exps)
        rows.append([u / total for u in exps])  # softmax(theta_s)_a
    return SymbolicPolicy(sp.ImmutableMatrix(rows), tuple(parameters), "softmax", tuple(variables), tuple(cells))


def probability_policy(mdp: Any) -> SymbolicPolicy:
    r"""A policy with one probability symbol :math:`\pi(a \mid s)` per live state and action but the last.

    The last action of each state gets :math:`1 - \sum_{b < A - 1} \pi(b \mid s)`,
    so every row sums to one identically.
    """
    mdp = as_symbolic_mdp(mdp)
    rows, parameters, cells = [], [], []
    for s in range(mdp.n_states):
        if mdp.terminal[s]:
            rows.append([sp.Rational(1, mdp.n_actions)] * mdp.n_actions)
            continue
        row = []
        for a in range(mdp.n_actions - 1):
            index, state, action = _policy_symbol_names(mdp, s, a)
            name = f"pi({mdp.action_names[a]}|{mdp.state_names[s]})"
            p = _symbol(name, rf"\pi({action} \mid {state})", positive=True)
            parameters.append(p)
            cells.append((s, a))
            row.append(p)
        row.append(1 - sp.Add(*row))
        rows.append(row)
    return SymbolicPolicy(sp.ImmutableMatrix(rows), tuple(parameters), "probabilities", tuple(parameters), tuple(cells))


def constant_policy(mdp: Any, policy: Any) -> SymbolicPolicy:
    """An exact policy table from numbers (``0.25 -> 1/4``); it has no parameters.

    Float rows that sum to one up to rounding are repaired as in :meth:`SymbolicMDP.from_mdp`.
    """
    mdp = as_symbolic_mdp(mdp)
    array = np.asarray(policy, dtype=object)
    if array.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"policy must have shape (S, A) = ({mdp.n_states}, {mdp.n_actions}), got {array.shape}")
    table = sp.ImmutableMatrix([exact_distribution(row) if not mdp.terminal[s] else [_rational(x) for x in row]
                                for s, row in enumerate(array)])
    for s in mdp.live_states:
        if not is_zero(sum(table.row(s)) - 1):
            raise ValueError(
                f"each row of a policy must sum to 1, but row {s} ({mdp.state_names[s]}) sums to {sum(table.row(s))}"
            )
    return SymbolicPolicy(table, (), "constant", ())


def as_symbolic_policy(mdp: SymbolicMDP, policy: Any) -> SymbolicPolicy:
    if policy is None:
        return symbolic_softmax_policy(mdp)
    if isinstance(policy, SymbolicPolicy):
        if policy.table.shape != (mdp.n_states, mdp.n_actions):
            raise ValueError(
                f"the policy has shape {policy.table.shape}, the MDP needs ({mdp.n_states}, {mdp.n_actions})"
            )
        return policy
    if isinstance(policy, str):
        options = {"softmax": symbolic_softmax_policy, "probabilities": probability_policy}
        if policy not in options:
            raise ValueError(f"unknown policy kind {policy!r}; valid kinds are {sorted(options)} or a (S, A) table")
        return options[policy](mdp)
    return constant_policy(mdp, policy)


__all__ = [
    "SymbolicPolicy", "constant_policy", "probability_policy", "symbolic_softmax_policy",
]
