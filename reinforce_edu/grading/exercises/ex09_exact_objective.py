r"""Exercise 9, the exact objective by enumeration: ``exact_expected_return(mdp, policy, horizon)``; the reference is
:func:`reinforce_edu.objective.expected_return` (the DP); the mistakes miscount steps, branches or gamma."""

from __future__ import annotations

import math

from ...objective import expected_return
from ...trajectories import enumerate_trajectories
from ..domains import DISCOUNTS, FIGURE1, SLIPS, any_world, build_world, grid_spec, policy_weights, tabular_spec
from ..outputs import Number, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import WORLD_COUNT, contract, most_likely_mdp


def exact_expected_return(mdp, policy, horizon):
    r""":math:`J = \sum_\tau P(\tau) G_0(\tau)` over trajectories of at most ``horizon`` steps (by the DP)."""
    return expected_return(mdp, policy, horizon)


def _enumerated(mdp, policy, horizon, *, keep=lambda trajectory, policy: True):
    return math.fsum(p * t.total_return(mdp.gamma) for t, p in enumerate_trajectories(mdp, policy, horizon)
                     if keep(t, policy))


def _likely(trajectory, policy):
    return all(policy[s, a] >= 0.01 for s, a in zip(trajectory.states, trajectory.actions))


EXACT_RETURN = FunctionSpec(
    "exact_expected_return", "exact_expected_return(mdp, policy, horizon)",
    (Param("mdp", "world", key="world"), Param("policy", "policy"), Param("horizon")),
    exact_expected_return, Number(name="J", rtol=1e-7, atol=1e-9), Returns("float"),
    mistakes=(
        Mistake("horizon_minus_one", "one step too few (off by one in the horizon): trajectories have up to horizon "
                "actions", lambda mdp, policy, horizon: expected_return(mdp, policy, max(horizon - 1, 0))),
        Mistake("horizon_plus_one", "one step too many (off by one in the horizon): trajectories have at most horizon "
                "actions", lambda mdp, policy, horizon: expected_return(mdp, policy, horizon + 1)),
        Mistake("forgotten_gamma", "gamma was forgotten: G_0 = sum_t gamma^t r_t",
                lambda mdp, policy, horizon: expected_return(mdp.with_gamma(1.0), policy, horizon)),
        Mistake("missing_slip_branch", "only the most likely next state was enumerated (the slip branch is missing): "
                "enumerate every s' with P(s'|s,a) > 0",
                lambda mdp, policy, horizon: expected_return(most_likely_mdp(mdp), policy, horizon)),
        Mistake("dropped_truncated", "trajectories cut by the horizon were dropped; they are part of the sum too",
                lambda mdp, policy, horizon: _enumerated(mdp, policy, horizon, keep=lambda t, p: t.terminated)),
        Mistake("gamma_power_plus_one", "gamma^(t+1) was used where gamma^t is meant: the reward of step t is "
                "discounted by gamma^t, so r_0 is not discounted at all",
                lambda mdp, policy, horizon: mdp.gamma * expected_return(mdp, policy, horizon)),
        Mistake("dropped_unlikely_branches", "branches whose action has a probability below 0.01 were skipped: every "
                "action with pi(a|s) > 0 counts, however small",
                lambda mdp, policy, horizon: _enumerated(mdp, policy, horizon, keep=_likely)),
    ),
)


def _cases(d, *, world=grid_spec, horizons=(1, 4), weights=(0, 1, 2, 3)):
    spec = world(d)
    mdp = build_world(spec)
    return {"world": spec, "policy": policy_weights(d, mdp.n_states, mdp.n_actions, weights=weights),
            "horizon": d.integer(*horizons)}


def _anything(d):
    """A world of the domain with a policy (probabilities of 0 and 0.001 too) and a horizon from 0."""
    return _cases(d, world=lambda d: any_world(d, gammas=(1.0, 0.0, 0.5, 0.9)), horizons=(0, 3), weights=(0, 1, 999))


_EXACT = ("J = sum_tau P(tau) G_0(tau) over every trajectory of at most `horizon` actions (stopping early at a "
          "terminal state); enumerate every action with pi(a|s) > 0, however small, and every next state with "
          "P(s'|s,a) > 0.")
_SHORTEST = [[1, 0, 0, 0] for _ in range(16)]
_SHORTEST[1] = [0, 1, 0, 0]  # (1, 0): up
_RARE = [[1, 999, 0, 0]] + [[1, 0, 0, 0]] * 15  # pi(→ | (0,0)) = 0.001, then → everywhere
_CORRIDOR = {"kind": "grid", "layout": ["S" + "." * 10 + "G"], "terminal_rewards": {"G": 5.0}, "step_cost": -1.0,
             "slip": 0.0, "gamma": 0.9}

EX09 = Exercise(
    9, "exact_objective", "exact_objective", "The exact objective by enumeration", (CH[10],), (EXACT_RETURN,),
    (
        Check("worked_examples", "the Figure 1 world with the notes' path as a policy, horizons 3, 4 and 6", 2,
              EXACT_RETURN,
              "Following →↑→→ the episode ends after 4 actions with G_0 = 2; cut at horizon 3 it has G_0 = -3.", CH[10],
              examples=tuple({"world": FIGURE1, "policy": _SHORTEST, "horizon": h} for h in (4, 3, 6))),
        Check("deterministic", "deterministic grid worlds, gamma = 1", 2, EXACT_RETURN, _EXACT, CH[10],
              generator=_cases, count=WORLD_COUNT),
        Check("discounted", "deterministic grid worlds, gamma < 1", 2, EXACT_RETURN, _EXACT, CH[10],
              generator=lambda d: _cases(d, world=lambda d: grid_spec(d, gammas=DISCOUNTS)), count=WORLD_COUNT),
        Check("slippery", "slippery grid worlds, gamma = 1", 2, EXACT_RETURN, _EXACT, CH[10],
              generator=lambda d: _cases(d, world=lambda d: grid_spec(d, slip=SLIPS), horizons=(1, 3)),
              count=WORLD_COUNT),
        Check("random_mdps", "random MDPs, gamma = 1 or 0.9", 2, EXACT_RETURN, _EXACT, CH[10], hidden=True,
              generator=lambda d: _cases(d, world=lambda d: tabular_spec(d, gammas=(1.0, 0.9)), horizons=(1, 3)),
              count=WORLD_COUNT),
        Check("domain", "the whole domain: grids, random MDPs and Figure 1, gamma = 0 and 1, horizon 0, 1 and 15, "
              "actions of probability 0.001", 2, EXACT_RETURN, _EXACT, CH[10],
              examples=({"world": FIGURE1, "policy": _RARE, "horizon": 6}, {"world": FIGURE1, "policy": _RARE,
                                                                             "horizon": 0},
                        {"world": _CORRIDOR, "policy": [[1, 0, 0, 0]] * 12, "horizon": 15}),
              generator=_anything, count=2 * WORLD_COUNT),
        contract(EXACT_RETURN, CH[10], count=WORLD_COUNT,
                 generator=lambda d: _cases(d, world=any_world, horizons=(1, 3))),
    ),
)
