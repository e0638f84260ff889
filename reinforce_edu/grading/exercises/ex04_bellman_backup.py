r"""Exercise 4, one Bellman backup: ``bellman_backup(mdp, values, state, action)``; the reference is
:func:`reinforce_edu.values.bellman_backup`; the mistakes drop the slip branch, gamma, or look at the wrong V."""

from __future__ import annotations

import numpy as np

from ...values import bellman_backup
from ..domains import DISCOUNTS, SLIPS, any_world, build_world, grid_spec, tabular_spec
from ..outputs import Number, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import FIGURE1_VALUES, WORLD_COUNT, contract


def _backup(mdp, values, state, action, *, next_value="expected", reward="expected", gamma=True):
    """The backup with one mistake: V at the most likely s' or at s, R of the most likely s', gamma forgotten."""
    values = np.asarray(values, dtype=np.float64)
    p = mdp.transitions[state, action]
    likely = int(np.argmax(p))
    g = mdp.gamma if gamma else 1.0
    future = {"expected": p @ values, "likely": values[likely], "current": values[state]}[next_value]
    now = p @ mdp.rewards[state, action] if reward == "expected" else mdp.rewards[state, action, likely]
    return float(now + g * future)


def _variant(**switches):
    return lambda mdp, values, state, action: _backup(mdp, values, state, action, **switches)


BELLMAN_BACKUP = FunctionSpec(
    "bellman_backup", "bellman_backup(mdp, values, state, action)",
    (Param("mdp", "world", key="world"), Param("values", "array"), Param("state"), Param("action")),
    bellman_backup, Number(name="the backup"), Returns("float"),
    mistakes=(
        Mistake("missing_slip_branch", "only the most likely next state was used (the slip branch is missing): the "
                "expectation sums over every s' weighted by P(s' | s, a)", _variant(next_value="likely", reward="")),
        Mistake("forgotten_gamma", "gamma was forgotten: the target is R(s, a, s') + gamma V(s')",
                _variant(gamma=False)),
        Mistake("reward_of_most_likely", "the expected reward is right but V(s') was taken at the most likely s' only",
                _variant(next_value="likely")),
        Mistake("current_state_value", "V(s) was used where V(s') is meant: the target is R(s, a, s') + gamma V(s') "
                "at the next state s'", _variant(next_value="current")),
    ),
)


def _cases(d, *, world=grid_spec, big=False):
    """A live state, an action and values (0 at terminals, as the task says; as large as 1e6 with ``big``)."""
    spec = world(d)
    mdp = build_world(spec)
    scale = d.choice((1.0, 1e6)) if big else 1.0
    values = [0.0 if mdp.terminal[s] else d.integer(-3, 5) * scale for s in range(mdp.n_states)]
    live = [s for s in range(mdp.n_states) if not mdp.terminal[s]]
    return {"world": spec, "values": values, "state": d.choice(live), "action": d.integer(0, mdp.n_actions - 1)}


_BACKUP = "E[r + gamma V(s') | s, a] = sum_{s'} P(s' | s, a) [R(s, a, s') + gamma V(s')]."
_VEER = {"kind": "figure1", "slip": 0.2, "slip_rule": "veer_left", "gamma": 1.0}

EX04 = Exercise(
    4, "bellman_backup", "bellman_backup", "One Bellman backup", (CH[5],), (BELLMAN_BACKUP,),
    (
        Check("notes_80_20", "the notes' 80/20 example: → goes right with 0.8, slips up with 0.2", 2, BELLMAN_BACKUP,
              "0.8 * (-1 + gamma V(s'_1)) + 0.2 * (-1 + gamma V(s'_2)): each outcome weighted by its probability.",
              CH[5], examples=({"world": _VEER, "values": FIGURE1_VALUES, "state": 5, "action": 0},
                               {"world": _VEER, "values": FIGURE1_VALUES, "state": 10, "action": 1})),
        Check("deterministic", "deterministic grid worlds, gamma = 1", 2, BELLMAN_BACKUP,
              "In a deterministic world the sum has one term: R(s, a, s'_a) + gamma V(s'_a).", CH[5], generator=_cases,
              count=WORLD_COUNT),
        Check("slippery", "slippery grid worlds, gamma = 1", 3, BELLMAN_BACKUP, _BACKUP, CH[5],
              generator=lambda d: _cases(d, world=lambda d: grid_spec(d, slip=SLIPS)), count=WORLD_COUNT),
        Check("discounted", "deterministic grid worlds, gamma < 1", 2, BELLMAN_BACKUP, _BACKUP, CH[5],
              generator=lambda d: _cases(d, world=lambda d: grid_spec(d, gammas=DISCOUNTS)), count=WORLD_COUNT),
        Check("next_state_rewards", "random MDPs whose reward depends on s'", 1, BELLMAN_BACKUP, _BACKUP, CH[5],
              hidden=True, generator=lambda d: _cases(d, world=lambda d: tabular_spec(d, gammas=(1.0, 0.9))),
              count=WORLD_COUNT),
        Check("domain", "the whole domain: grids, random MDPs and Figure 1, gamma = 0 and 1, next states of "
              "probability 0 and of 0.001, values up to 1e6", 2, BELLMAN_BACKUP, _BACKUP, CH[5],
              examples=({"world": {**_VEER, "gamma": 0.0}, "values": FIGURE1_VALUES, "state": 5, "action": 0},),
              generator=lambda d: _cases(d, big=True, world=lambda d: d.choice((any_world, _rare))(d)),
              count=2 * WORLD_COUNT),
        contract(BELLMAN_BACKUP, CH[5], count=WORLD_COUNT, generator=lambda d: _cases(d, world=any_world)),
    ),
)


def _rare(d):
    """A random MDP with transition probabilities of 0 and of 0.001 (weights 0, 1 and 999)."""
    return tabular_spec(d, gammas=(0.0, 1.0, 0.9), weights=(0, 1, 999))
