r"""Exact rational Bellman values: policy evaluation, action values, value iteration and the optimum.

The exact twins of :mod:`reinforce_edu.values`: :func:`exact_policy_values`
solves :math:`(I - \gamma P_\pi) V = r_\pi` by an exact LU solve (or iterates a
finite horizon), :func:`exact_value_iteration` sweeps in fractions, and
:func:`exact_optimal_values` runs exact policy iteration and certifies the
Bellman optimality equation in rationals.  :func:`exact_expected_return` and
:func:`expected_return_expr` give :math:`J` exactly, by dynamic programming and
by enumeration.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Sequence

import sympy as sp

try:
    from sympy.matrices.exceptions import NonInvertibleMatrixError
except ImportError:  # pragma: no cover - older SymPy
    NonInvertibleMatrixError = ValueError

from ..solvers import value_iteration
from .policies import as_symbolic_policy
from .trajectories import enumerate_symbolic_trajectories
from .worlds import SymbolicMDP, as_symbolic_mdp


def _policy_table(mdp: SymbolicMDP, policy: Any) -> sp.ImmutableMatrix:
    return as_symbolic_policy(mdp, policy).table


def _policy_reward_and_transition(mdp: SymbolicMDP, table):
    r"""Exact :math:`r_\pi(s)` and :math:`P_\pi(s, s')` (zero rows for terminals)."""
    S = mdp.n_states
    reward_pi = [sp.Integer(0)] * S
    transition_pi = [[sp.Integer(0)] * S for _ in range(S)]
    for s in mdp.live_states:
        for a in range(mdp.n_actions):
            pi = table[s, a]
            if pi == 0:
                continue
            for k, p in mdp.outcomes(s, a):
                reward_pi[s] += pi * p * mdp.rewards[s][a][k]  # r_pi(s) = sum_a pi(a|s) sum_s' P R
                transition_pi[s][k] += pi * p  # P_pi(s, s') = sum_a pi(a|s) P(s'|s,a)
    return reward_pi, transition_pi


def exact_policy_values(mdp: Any, policy: Any, horizon: int | None = None) -> sp.Matrix:
    r"""Exact :math:`V^\pi` as a column Matrix, shape (S, 1): rationals, or expressions in the symbols.

    Equation ``eq-bellman-general`` of the book.

    Without a horizon, solves :math:`(I - \gamma P_\pi) V = r_\pi` over the
    non-terminal states (SymPy's exact LU solve); with one, iterates
    :math:`V_h = r_\pi + \gamma P_\pi V_{h-1}` from :math:`V_0 = 0`.  The
    floating-point twin is :func:`reinforce_edu.values.policy_evaluation`.

    Raises
    ------
    ValueError
        When the system is singular (with :math:`\gamma = 1`, a policy that can loop forever).
    """
    mdp = as_symbolic_mdp(mdp)
    table = _policy_table(mdp, policy)
    reward_pi, transition_pi = _policy_reward_and_transition(mdp, table)
    S, gamma = mdp.n_states, mdp.gamma
    if horizon is not None:
        values = [sp.Integer(0)] * S
        for _ in range(int(horizon)):
            values = [sp.expand(reward_pi[s] + gamma * sum(transition_pi[s][k] * values[k] for k in range(S)))
                      if not mdp.terminal[s] else sp.Integer(0) for s in range(S)]
        return sp.Matrix(values)
    live = list(mdp.live_states)
    # Solve (I - gamma P_pi) V = r_pi on the non-terminal states; V = 0 on terminals.
    system = sp.Matrix(len(live), len(live),
                       lambda i, j: (1 if i == j else 0) - gamma * transition_pi[live[i]][live[j]])
    rhs = sp.Matrix([reward_pi[s] for s in live])
    try:
        solution = system.LUsolve(rhs)
    except (ValueError, ZeroDivisionError, NonInvertibleMatrixError) as error:
        raise ValueError(
            f"the Bellman system (I - gamma P_pi) V = r_pi is singular ({error}); "
            "with gamma = 1 this means the policy can "
            "loop forever from some state. Use gamma < 1, a horizon, or a policy that reaches a terminal"
        ) from None
    values = [sp.Integer(0)] * S
    for i, s in enumerate(live):
        values[s] = sp.cancel(solution[i]) if solution[i].free_symbols else solution[i]
    return sp.Matrix(values)


def exact_action_values(mdp: Any, values: Any) -> sp.Matrix:
    r"""Exact :math:`Q(s, a) = \sum_{s'} P(s' \mid s, a)[R(s, a, s') + \gamma V(s')]`, shape (S, A).

    Equation ``eq-q-from-v`` of the book.

    Terminal rows are zero.
    """
    mdp = as_symbolic_mdp(mdp)
    values = list(values)
    Q = sp.zeros(mdp.n_states, mdp.n_actions)
    for s in mdp.live_states:
        for a in range(mdp.n_actions):
            Q[s, a] = sp.Add(*[p * (mdp.rewards[s][a][k] + mdp.gamma * values[k]) for k, p in mdp.outcomes(s, a)])
    return Q


def exact_expected_return(mdp: Any, policy: Any, horizon: int | None = None) -> sp.Expr:
    r"""Exact :math:`J = \sum_s \rho_0(s) V^\pi(s)`.

    Equation ``eq-expected-return`` of the book.
    """
    mdp = as_symbolic_mdp(mdp)
    values = exact_policy_values(mdp, policy, horizon)
    return sp.Add(*[rho * values[s] for s, rho in enumerate(mdp.initial)])


def expected_return_expr(mdp: Any, policy: Any = "softmax", horizon: int = 2) -> sp.Expr:
    r""":math:`J = \sum_\tau P(\tau \mid \theta) G_0(\tau)` by symbolic enumeration (tiny worlds only).

    Equation ``eq-expected-return`` of the book.
    """
    mdp = as_symbolic_mdp(mdp)
    return sp.Add(*[p * t.total_return(mdp.gamma) for t, p in enumerate_symbolic_trajectories(mdp, policy, horizon)])


def exact_value_iteration(mdp: Any, sweeps: int | None = None, max_sweeps: int = 1000) -> list[sp.Matrix]:
    r"""Value iteration in exact rationals: the list :math:`[V_0 = 0, V_1, \ldots]`.

    Equation ``eq-bellman-value-iteration`` of the book.

    Sweep :math:`V_{k+1}(s) = \max_a \sum_{s'} P(s' \mid s, a)[R + \gamma V_k(s')]`.
    With ``sweeps`` it runs exactly that many; without, until two sweeps are
    exactly equal (which happens in finitely many sweeps on deterministic
    worlds, never with slip and :math:`\gamma = 1`), raising ``ValueError``
    after ``max_sweeps``.  The entries must be numbers.
    """
    mdp = as_symbolic_mdp(mdp)
    if mdp.parameters:
        raise ValueError(
            f"exact_value_iteration needs numbers; substitute the symbols {[str(s) for s in mdp.parameters]} first"
        )
    # Fractions: the same exact arithmetic as SymPy's Rational, much faster in a loop.
    frac = lambda x: Fraction(int(sp.numer(x)), int(sp.denom(x)))  # noqa: E731
    gamma = frac(mdp.gamma)
    options = {s: [[(k, frac(p), frac(mdp.rewards[s][a][k])) for k, p in mdp.outcomes(s, a)]
                   for a in range(mdp.n_actions)]
               for s in mdp.live_states}
    values = [Fraction(0)] * mdp.n_states
    history = [values]
    limit = sweeps if sweeps is not None else max_sweeps
    for _ in range(int(limit)):
        new = list(values)
        for s, actions in options.items():
            # V_{k+1}(s) = max_a Q_k(s, a)
            new[s] = max(sum(p * (r + gamma * values[k]) for k, p, r in outcomes) for outcomes in actions)
        if sweeps is None and new == values:
            break
        values = new
        history.append(values)
    else:
        if sweeps is None:
            raise ValueError(
                f"exact value iteration did not reach a fixed point in {max_sweeps} sweeps "
                "(slip with gamma = 1 converges only in the limit)"
            )
    return [sp.Matrix([sp.Rational(v.numerator, v.denominator) for v in h]) for h in history]


@dataclass(frozen=True)
class ExactOptimum:
    r"""Result of :func:`exact_optimal_values`.

    Attributes
    ----------
    values : sympy.Matrix, shape (S, 1)
        :math:`V^*` in exact rationals.
    action_values : sympy.Matrix, shape (S, A)
        :math:`Q^*`.
    actions : tuple of int
        A greedy action per state (terminals: 0).
    certified : bool
        :math:`V^*(s) = \max_a Q^*(s, a)` holds exactly for every state: the
        Bellman optimality equation, checked in rationals.
    iterations : int
        Policy-iteration steps taken.
    """

    values: sp.Matrix
    action_values: sp.Matrix
    actions: tuple[int, ...]
    certified: bool
    iterations: int


def exact_optimal_values(
    mdp: Any, start_actions: Sequence[int] | None = None, max_iterations: int = 100,
) -> ExactOptimum:
    r"""The optimal values :math:`V^*` in exact rationals, by exact policy iteration.

    Evaluates a deterministic policy exactly (:func:`exact_policy_values`),
    switches each state to an action with a strictly larger exact
    :math:`Q`, and repeats until nothing changes; then certifies the Bellman
    optimality equation :math:`V = \max_a Q(V)` exactly.  ``start_actions``
    default: the greedy policy of the floating-point
    :func:`~reinforce_edu.solvers.value_iteration` (a proper policy, so the
    :math:`\gamma = 1` systems are regular).
    """
    mdp = as_symbolic_mdp(mdp)
    if start_actions is None:
        start_actions = value_iteration(mdp.to_mdp()).greedy_actions
    actions = [int(a) for a in start_actions]
    for iteration in range(1, max_iterations + 1):
        table = [[1 if a == actions[s] else 0 for a in range(mdp.n_actions)] for s in range(mdp.n_states)]
        values = exact_policy_values(mdp, table)
        Q = exact_action_values(mdp, values)
        changed = False
        for s in mdp.live_states:
            best = max(range(mdp.n_actions), key=lambda a: (Q[s, a], a == actions[s]))
            if Q[s, best] > Q[s, actions[s]]:
                actions[s], changed = best, True
        if not changed:
            certified = (all(values[s] == max(Q.row(s)) for s in mdp.live_states)
                         and all(values[s] == 0 for s in range(mdp.n_states) if mdp.terminal[s]))
            return ExactOptimum(values, Q, tuple(actions), certified, iteration)
    raise ValueError(f"exact policy iteration did not settle in {max_iterations} iterations")




__all__ = [
    "ExactOptimum", "exact_action_values", "exact_expected_return", "exact_optimal_values", "exact_policy_values",
    "exact_value_iteration", "expected_return_expr",
]
