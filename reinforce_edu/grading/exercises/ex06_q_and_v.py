r"""Exercise 6, ``q_from_v(mdp, values)`` and ``v_from_q(policy, action_values)``; the references are
:func:`reinforce_edu.values.q_from_v` and :func:`~reinforce_edu.values.v_from_q`."""

from __future__ import annotations

import numpy as np

from ...values import q_from_v, v_from_q
from ..domains import DISCOUNTS, FIGURE1, SLIPS, any_world, build_world, grid_spec, policy_weights, tabular_spec
from ..outputs import Matrix, Returns, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import FIGURE1_VALUES, WORLD_COUNT, contract


def _q(mdp, values, *, gamma=True, reward=True, next_value=True, terminal_rows=True):
    """Q from V with one mistake switched off: gamma, the reward, V at s' (not s), terminal rows zeroed."""
    values = np.asarray(values, dtype=np.float64)
    future = mdp.transitions @ values if next_value else values[:, None]
    q = np.einsum("sat,sat->sa", mdp.transitions, mdp.rewards) * reward + (mdp.gamma if gamma else 1.0) * future
    if terminal_rows:
        q[mdp.terminal] = 0.0
    return q


def _variant(**switches):
    return lambda mdp, values: _q(mdp, values, **switches)


Q_FROM_V = FunctionSpec(
    "q_from_v", "q_from_v(mdp, values)", (Param("mdp", "world", key="world"), Param("values", "array")),
    q_from_v, Matrix(name="the action values", element="action_values[{}, {}]"), Returns("array"),
    mistakes=(
        Mistake("forgotten_gamma", "gamma was forgotten: Q(s, a) = sum_{s'} P(s'|s,a) [R(s,a,s') + gamma V(s')]",
                _variant(gamma=False)),
        Mistake("missing_reward", "the reward R(s, a, s') is missing from the backup", _variant(reward=False)),
        Mistake("current_state_value", "V(s) was used where V(s') is meant: Q(s, a) = sum_{s'} P(s'|s,a) "
                "[R(s,a,s') + gamma V(s')] looks at the next state", _variant(next_value=False)),
        Mistake("terminal_rows", "the rows of terminal states are not 0: an episode is over there, so no action has "
                "a value, whatever values[s] holds", _variant(terminal_rows=False)),
    ),
)

V_FROM_Q = FunctionSpec(
    "v_from_q", "v_from_q(policy, action_values)", (Param("policy", "policy"), Param("action_values", "array")),
    v_from_q, Vector(name="the values", element="values[{0}]", length_rule="one V(s) per state"), Returns("array"),
    mistakes=(
        Mistake("greedy", "this is max_a Q(s, a), the value of the greedy policy; V^pi(s) = sum_a pi(a|s) Q(s, a)",
                lambda policy, action_values: np.asarray(action_values, dtype=np.float64).max(axis=1)),
        Mistake("unweighted_mean", "the actions were averaged with equal weights; weight each Q(s, a) by pi(a|s)",
                lambda policy, action_values: np.asarray(action_values, dtype=np.float64).mean(axis=1)),
    ),
)


def _q_cases(d, *, world=grid_spec, terminal_values=False):
    """A world and values (0 at terminals; anything there with ``terminal_values``, as the task allows)."""
    spec = world(d)
    mdp = build_world(spec)
    values = [0.0 if mdp.terminal[s] and not terminal_values else d.integer(-3, 5) * 1.0 for s in range(mdp.n_states)]
    return {"world": spec, "values": values}


def _v_cases(d, *, weights=(0, 1, 2, 3)):
    """A policy (integer weights per state) and a table Q (S, A) of small numbers."""
    n_states, n_actions = d.integer(1, 4), d.integer(1, 4)
    return {"policy": policy_weights(d, n_states, n_actions, weights=weights),
            "action_values": [d.numbers(n_actions, -12, 20, 0.25) for _ in range(n_states)]}


_QV = "Q(s, a) = sum_{s'} P(s' | s, a) [R(s, a, s') + gamma V(s')], and Q(s, .) = 0 at a terminal state s."
_V = "V^pi(s) = sum_a pi(a | s) Q(s, a): the policy's average of Q over actions."
_TERMINAL_VALUES = [3.0] * 16  # a V whose terminal entries are not 0: Q's terminal rows are 0 all the same

EX06 = Exercise(
    6, "q_and_v", "q_and_v", "Q from V and V from Q", (CH[6],), (Q_FROM_V, V_FROM_Q),
    (
        Check("q_figure1", "Q* of the Figure 1 world from V*", 1, Q_FROM_V,
              "From (0,0), → leads to (1,0) with V* = 3, so Q*((0,0), →) = -1 + 3 = 2.", CH[6],
              examples=({"world": FIGURE1, "values": FIGURE1_VALUES},)),
        Check("q_deterministic", "q_from_v on deterministic grid worlds, gamma = 1", 2, Q_FROM_V, _QV, CH[6],
              generator=_q_cases, count=WORLD_COUNT),
        Check("q_discounted", "q_from_v with gamma < 1", 2, Q_FROM_V, _QV, CH[6],
              generator=lambda d: _q_cases(d, world=lambda d: grid_spec(d, gammas=DISCOUNTS)), count=WORLD_COUNT),
        Check("q_slippery", "q_from_v on slippery grid worlds", 2, Q_FROM_V, _QV, CH[6],
              generator=lambda d: _q_cases(d, world=lambda d: grid_spec(d, slip=SLIPS)), count=WORLD_COUNT),
        Check("v_from_q", "v_from_q for random policies", 2, V_FROM_Q, _V, CH[6], generator=_v_cases,
              count=WORLD_COUNT),
        Check("q_random_mdps", "q_from_v on random MDPs with rewards depending on s'", 1, Q_FROM_V, _QV, CH[6],
              hidden=True, generator=lambda d: _q_cases(d, world=lambda d: tabular_spec(d, gammas=(1.0, 0.9))),
              count=WORLD_COUNT),
        Check("q_domain", "q_from_v on the whole domain: grids, random MDPs and Figure 1, gamma = 0 and 1, values that "
              "are not 0 at terminal states", 2, Q_FROM_V, _QV, CH[6],
              examples=({"world": FIGURE1, "values": _TERMINAL_VALUES},
                        {"world": {**FIGURE1, "gamma": 0.0}, "values": FIGURE1_VALUES}),
              generator=lambda d: _q_cases(d, world=lambda d: any_world(d, gammas=(0.0, 1.0, 0.9)),
                                           terminal_values=True), count=WORLD_COUNT),
        Check("v_domain", "v_from_q on the whole domain: one state or one action, actions of probability 0 and of "
              "0.001, values that cancel", 1, V_FROM_Q, _V, CH[6],
              examples=({"policy": [[1]], "action_values": [[-2.5]]},
                        {"policy": [[1, 9]], "action_values": [[9e6, -1e6]]}),
              generator=lambda d: _v_cases(d, weights=(0, 1, 999)), count=WORLD_COUNT),
        contract(Q_FROM_V, CH[6], count=WORLD_COUNT, name="q_contract",
                 generator=lambda d: _q_cases(d, world=any_world, terminal_values=True)),
        contract(V_FROM_Q, CH[6], count=WORLD_COUNT, name="v_contract", generator=_v_cases),
    ),
)
