r"""Symbolic trajectories: :class:`SymbolicTrajectory`, a trajectory with exact rewards, and
:func:`enumerate_symbolic_trajectories`, every trajectory of a tiny world with its exact probability
:math:`P(\tau \mid \theta)` (equation ``eq-trajectory-probability``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sympy as sp

from ..trajectories import Trajectory
from ..validation import check_non_negative_int
from .identities import (
    to_latex,
)
from .policies import SymbolicPolicy, as_symbolic_policy
from .worlds import SymbolicMDP, as_symbolic_mdp

#: Refusal threshold of :func:`enumerate_symbolic_trajectories` (symbolic sums are slow past a few thousand terms).
SYMBOLIC_ENUMERATION_LIMIT = 5_000


# ------------------------------------------------------------------------ trajectories
@dataclass(frozen=True)
class SymbolicTrajectory:
    """A trajectory with exact rewards: ``states`` (T + 1), ``actions`` (T), ``rewards`` (T, SymPy)."""

    states: tuple[int, ...]
    actions: tuple[int, ...]
    rewards: tuple
    terminated: bool

    @property
    def length(self) -> int:
        return len(self.actions)

    def returns(self, gamma: Any) -> list:
        r""":math:`G_t = r_t + \gamma G_{t+1}`, computed backward, exactly.

        Equation ``eq-returns-recursion`` of the book.
        """
        out, running = [], sp.Integer(0)
        for reward in reversed(self.rewards):
            running = reward + gamma * running  # G_t = r_t + gamma G_{t+1}
            out.append(running)
        return out[::-1]

    def total_return(self, gamma: Any) -> sp.Expr:
        """:math:`G_0` (0 for an empty trajectory)."""
        returns = self.returns(gamma)
        return sp.expand(returns[0]) if returns else sp.Integer(0)

    def to_trajectory(self):
        """The float :class:`~reinforce_edu.trajectories.Trajectory` (rewards must be numbers)."""
        return Trajectory(self.states, self.actions, tuple(float(r) for r in self.rewards),
                          terminated=self.terminated, truncated=not self.terminated)

    def describe(self, mdp: SymbolicMDP) -> str:
        parts = [f"{mdp.state_names[s]} {mdp.action_names[a]}" for s, a in zip(self.states, self.actions)]
        return " ".join(parts + [mdp.state_names[self.states[-1]]])


def _branches(mdp: SymbolicMDP, policy: SymbolicPolicy, state: int) -> list[tuple[int, int, sp.Expr, sp.Expr]]:
    return [
        (a, k, p, mdp.rewards[state][a][k])
        for a in range(mdp.n_actions) if policy.table[state, a] != 0
        for k, p in mdp.outcomes(state, a)
    ]


def count_symbolic_trajectories(mdp: Any, policy: Any = None, horizon: int = 2) -> int:
    """How many trajectories :func:`enumerate_symbolic_trajectories` would list (dynamic programme over time)."""
    mdp = as_symbolic_mdp(mdp)
    policy = as_symbolic_policy(mdp, policy)
    branches = [[k for _, k, _, _ in _branches(mdp, policy, s)] if not mdp.terminal[s] else []
                for s in range(mdp.n_states)]
    alive = [1 if p != 0 else 0 for p in mdp.initial]
    finished = 0
    for _ in range(int(horizon)):
        new = [0] * mdp.n_states
        for s, count in enumerate(alive):
            if count and mdp.terminal[s]:
                finished += count
            elif count:
                for k in branches[s]:
                    new[k] += count
        alive = new
    return finished + sum(alive)


def enumerate_symbolic_trajectories(
    mdp: Any, policy: Any = None, horizon: int = 2, limit: int = SYMBOLIC_ENUMERATION_LIMIT,
) -> list[tuple[SymbolicTrajectory, sp.Expr]]:
    r"""Every trajectory of at most ``horizon`` steps with its exact probability :math:`P(\tau \mid \theta)`.

    Branches whose probability is not identically zero are followed (a
    symbolic slip keeps every slip branch).  Trajectories end on entering a
    terminal or after ``horizon`` actions, exactly as in
    :func:`reinforce_edu.trajectories.enumerate_trajectories`.

    Raises
    ------
    ValueError
        When more than ``limit`` trajectories would be listed.
    """
    mdp = as_symbolic_mdp(mdp)
    policy = as_symbolic_policy(mdp, policy)
    check_non_negative_int(horizon, "horizon")
    count = count_symbolic_trajectories(mdp, policy, horizon)
    if count > limit:
        raise ValueError(
            f"a symbolic enumeration would list {count:,} trajectories, more than limit = {limit:,}; "
            "use a smaller horizon or world, or exact_policy_values (linear algebra) instead"
        )
    options = [_branches(mdp, policy, s) for s in range(mdp.n_states)]
    out: list[tuple[SymbolicTrajectory, sp.Expr]] = []

    def extend(states, actions, rewards, probability):
        state = states[-1]
        if mdp.terminal[state] or len(actions) == horizon:
            trajectory = SymbolicTrajectory(tuple(states), tuple(actions), tuple(rewards), bool(mdp.terminal[state]))
            out.append((trajectory, probability))
            return
        for a, k, p, r in options[state]:
            # P(tau) = rho_0(s_0) prod_t pi(a_t|s_t) P(s_{t+1}|s_t,a_t)
            extend(states + [k], actions + [a], rewards + [r], probability * policy.table[state, a] * p)

    for s0, rho in enumerate(mdp.initial):
        if rho != 0:
            extend([s0], [], [], rho)
    return out


def trajectory_probability_expr(
    mdp: Any, policy: Any, trajectory: SymbolicTrajectory | Any, factored: bool = False,
) -> sp.Expr:
    r""":math:`P(\tau \mid \theta) = \rho_0(s_0) \prod_t \pi_\theta(a_t \mid s_t) P(s_{t+1} \mid s_t, a_t)`, exactly.

    Equation ``eq-trajectory-probability`` of the book.

    Parameters
    ----------
    mdp : SymbolicMDP, GridWorld or TabularMDP
    policy : SymbolicPolicy, "softmax", "probabilities" or an (S, A) table
    trajectory : SymbolicTrajectory or Trajectory
        Only ``states`` and ``actions`` are used.
    factored : bool
        Keep the product unevaluated (one factor per term of the formula), for printing.

    A trajectory that continues past a terminal state has probability 0.
    """
    mdp = as_symbolic_mdp(mdp)
    policy = as_symbolic_policy(mdp, policy)
    states, actions = tuple(trajectory.states), tuple(trajectory.actions)
    if len(states) != len(actions) + 1:
        raise ValueError(f"a trajectory has one more state than actions, got {len(states)} and {len(actions)}")
    factors = [mdp.initial[states[0]]]  # rho_0(s_0)
    for t, a in enumerate(actions):
        s, k = states[t], states[t + 1]
        if mdp.terminal[s]:
            return sp.Integer(0)
        factors += [policy.table[s, a], mdp.transitions[s][a][k]]  # pi(a_t|s_t) P(s_{t+1}|s_t,a_t)
    if factored:
        return sp.Mul(*[policy.display(f) for f in factors], evaluate=False)
    return sp.Mul(*factors)


def probability_latex(mdp: SymbolicMDP, policy: SymbolicPolicy, trajectory: SymbolicTrajectory) -> str:
    """The factored probability of one trajectory, one bracket per step."""
    parts = [to_latex(mdp.initial[trajectory.states[0]])]
    for t, a in enumerate(trajectory.actions):
        s, k = trajectory.states[t], trajectory.states[t + 1]
        pi = to_latex(policy.display(policy.table[s, a]))
        parts.append(r"\left(" + pi + r"\right)\left(" + to_latex(mdp.transitions[s][a][k]) + r"\right)")
    return r" \cdot ".join(parts)


__all__ = [
    "SYMBOLIC_ENUMERATION_LIMIT", "SymbolicTrajectory", "count_symbolic_trajectories",
    "enumerate_symbolic_trajectories", "trajectory_probability_expr",
]
