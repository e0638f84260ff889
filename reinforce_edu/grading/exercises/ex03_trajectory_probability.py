r"""Exercise 3, the probability of a trajectory: ``trajectory_probability(mdp, policy, trajectory)``; the reference is
:func:`reinforce_edu.trajectories.trajectory_probability`; the mistakes leave out one factor or another."""

from __future__ import annotations

import numpy as np

from ...trajectories import trajectory_log_probability, trajectory_probability
from ..domains import FIGURE1, SLIPS, any_world, grid_spec, tabular_spec, trajectory_case
from ..outputs import Number, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import WORLD_COUNT, contract


def _product(mdp, policy, trajectory, *, start=True, moves=True, steps=None, floor=0.0):
    """The factors of P(tau) multiplied, with one mistake: rho_0, P(s'|s,a), the last step or small factors left out."""
    policy = np.asarray(policy, dtype=np.float64)
    p = float(mdp.initial[trajectory.states[0]]) if start else 1.0
    actions = trajectory.actions[:steps] if steps is not None else trajectory.actions
    for t, a in enumerate(actions):
        s, s_next = trajectory.states[t], trajectory.states[t + 1]
        for factor in (policy[s, a], mdp.transitions[s, a, s_next] if moves else 1.0):
            p *= factor if factor >= floor else 0.0
    return p


def _variant(**switches):
    return lambda mdp, policy, trajectory: _product(mdp, policy, trajectory, **switches)


TRAJECTORY_PROBABILITY = FunctionSpec(
    "trajectory_probability", "trajectory_probability(mdp, policy, trajectory)",
    (Param("mdp", "world", key="world"), Param("policy", "policy"), Param("trajectory", "trajectory", key="states")),
    trajectory_probability, Number(name="P(tau)", rtol=1e-7, atol=1e-12), Returns("float"),
    mistakes=(
        Mistake("missing_slip_branch", "the factor P(s_{t+1} | s_t, a_t) is missing (the slip branch is ignored): in a "
                "slippery world the move itself is random, and every step multiplies by "
                "pi(a_t|s_t) * P(s_{t+1}|s_t,a_t)", _variant(moves=False)),
        Mistake("missing_start_probability", "rho_0(s_0) is missing: the product starts with the probability that the "
                "episode starts in s_0", _variant(start=False)),
        Mistake("skipped_last_step", "the last step is missing (off by one): there is one factor per action, "
                "t = 0, ..., T-1", lambda mdp, policy, t: _product(mdp, policy, t, steps=len(t.actions) - 1)),
        Mistake("log_probability", "this is log P(tau); the task asks for P(tau) itself", trajectory_log_probability),
        Mistake("dropped_small_probabilities", "a factor below 0.01 was treated as 0: every factor counts, however "
                "small (pi(a|s) = 0.001 is a possible action)", _variant(floor=0.01)),
    ),
)

_P_TAU = "P(tau) = rho_0(s_0) * prod_{t=0}^{T-1} pi(a_t | s_t) * P(s_{t+1} | s_t, a_t)."

_NOTES_POLICY = [[0.25, 0.25, 0.25, 0.25] for _ in range(16)]
_NOTES_POLICY[0] = [0.4, 0.2, 0.2, 0.2]     # pi(→ | (0,0)) = 0.4
_NOTES_POLICY[1] = [0.2, 0.3, 0.25, 0.25]   # pi(↑ | (1,0)) = 0.3
_NOTES_POLICY[5] = [0.5, 0.2, 0.2, 0.1]     # pi(→ | (1,1)) = 0.5
_NOTES_POLICY[6] = [0.7, 0.1, 0.1, 0.1]     # pi(→ | (2,1)) = 0.7
_NOTES_PATH = {"states": [0, 1, 5, 6, 7], "actions": [0, 1, 0, 0]}
_RARE = [[1, 999, 0, 0]] + [[1, 1, 1, 1]] * 15  # pi(→ | (0,0)) = 0.001
#: Two states, the start either with probability 1/2; action 0 moves 0 -> 1 (terminal), action 1 stays.
_HALF_START = {"kind": "tabular", "transitions": [[[0, 1], [1, 0]], [[0, 1], [0, 1]]],
               "rewards": [[[0, 0], [0, 0]]] * 2, "initial": [1, 1], "terminal": [False, True], "gamma": 1.0}


def _deterministic_moves(d):
    """A random MDP whose moves are deterministic but whose start is random."""
    spec = tabular_spec(d)
    n = len(spec["terminal"])
    for s, rows in enumerate(spec["transitions"]):
        if not spec["terminal"][s]:
            targets = [d.integer(0, n - 1) for _ in rows]
            spec["transitions"][s] = [[int(k == target) for k in range(n)] for target in targets]
    return trajectory_case(d, spec)


def _anything(d):
    """Any world of the domain, possible or impossible trajectories, tiny and zero probabilities."""
    return trajectory_case(d, any_world(d), possible=d.boolean(), weights=(0, 1, 2, 999))


EX03 = Exercise(
    3, "trajectory_probability", "trajectory_probability", "The probability of a trajectory", (CH[10],),
    (TRAJECTORY_PROBABILITY,),
    (
        Check("notes_path", "the notes' path →↑→→ on the Figure 1 world", 2, TRAJECTORY_PROBABILITY,
              "In a deterministic world with a fixed start, P(tau) is the product of pi(a_t | s_t) along the path: "
              "0.4 * 0.3 * 0.5 * 0.7 = 0.042.", CH[10],
              examples=({"world": FIGURE1, "policy": _NOTES_POLICY, **_NOTES_PATH},
                        {"world": FIGURE1, "policy": [[1, 1, 1, 1]] * 16, **_NOTES_PATH})),
        Check("deterministic_worlds", "random trajectories of deterministic grid worlds", 3, TRAJECTORY_PROBABILITY,
              _P_TAU, CH[10], generator=lambda d: trajectory_case(d, grid_spec(d)), count=WORLD_COUNT),
        Check("slippery_worlds", "random trajectories of slippery grid worlds (P(s'|s,a) < 1)", 3,
              TRAJECTORY_PROBABILITY, _P_TAU + " With slip, P(s_{t+1} | s_t, a_t) is not 1.", CH[10],
              generator=lambda d: trajectory_case(d, grid_spec(d, slip=SLIPS)), count=WORLD_COUNT),
        Check("start_distribution", "MDPs with a random start distribution rho_0", 1, TRAJECTORY_PROBABILITY,
              _P_TAU + " The first factor is rho_0(s_0).", CH[10], generator=_deterministic_moves,
              examples=({"world": _HALF_START, "policy": [[1, 1], [1, 1]], "states": [0, 1], "actions": [0]},),
              count=WORLD_COUNT),
        Check("impossible_trajectories", "trajectories with a step of probability 0", 1, TRAJECTORY_PROBABILITY,
              "An impossible step or start makes P(tau) = 0.", CH[10], hidden=True,
              generator=lambda d: trajectory_case(d, grid_spec(d, slip=SLIPS), possible=False), count=WORLD_COUNT),
        Check("domain", "the whole domain: grids, random MDPs and Figure 1, empty and long trajectories, "
              "probabilities of 0 and of 0.001", 2, TRAJECTORY_PROBABILITY, _P_TAU, CH[10],
              examples=({"world": FIGURE1, "policy": _RARE, "states": [0, 1, 5, 6, 7], "actions": [0, 1, 0, 0]},
                        {"world": FIGURE1, "policy": _RARE, "states": [0], "actions": []},
                        {"world": FIGURE1, "policy": _RARE, "states": [0, 0], "actions": [2]}),
              generator=_anything, count=2 * WORLD_COUNT),
        contract(TRAJECTORY_PROBABILITY, CH[10], count=WORLD_COUNT,
                 generator=lambda d: trajectory_case(d, any_world(d))),
    ),
)
