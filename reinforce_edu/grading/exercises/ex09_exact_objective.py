r"""Exercise 9, the exact objective by enumeration: ``exact_expected_return(mdp, policy, horizon)``.

The reference is :func:`reinforce_edu.objective.expected_return` (the DP); the known mistakes are the horizon
off by one, gamma forgotten, the slip branch or the truncated trajectories dropped.  Then the checks, each
worth points.
"""

from __future__ import annotations

import math

from hypothesis import strategies as st

from ...objective import expected_return
from ...strategies import (
    Arg,
    build_world,
    draw_container,
    draw_scalar,
    grid_specs,
    policy_from_weights,
    tabular_specs,
    worlds_with_policy,
)
from ...trajectories import enumerate_trajectories
from ..cases import policy_code, preamble, world_code, world_imports
from ..outputs import Number
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import domain_worlds, most_likely_mdp


def exact_expected_return(mdp, policy, horizon):
    r""":math:`J = \sum_\tau P(\tau) G_0(\tau)` over trajectories of at most ``horizon`` steps (by the DP)."""
    return expected_return(mdp, policy, horizon)


def exact_return_horizon_minus_one(mdp, policy, horizon):
    return expected_return(mdp, policy, max(horizon - 1, 0))


def exact_return_horizon_plus_one(mdp, policy, horizon):
    return expected_return(mdp, policy, horizon + 1)


def exact_return_undiscounted(mdp, policy, horizon):
    return expected_return(mdp.with_gamma(1.0), policy, horizon)


def exact_return_terminated_only(mdp, policy, horizon):
    """Only the trajectories that reach a terminal state are counted (the truncated ones dropped)."""
    return math.fsum(p * t.total_return(mdp.gamma) for t, p in enumerate_trajectories(mdp, policy, horizon)
                     if t.terminated)


def exact_return_most_likely(mdp, policy, horizon):
    """Enumeration that follows only the most likely next state (the slip branch missing)."""
    return expected_return(most_likely_mdp(mdp), policy, horizon)


@st.composite
def _objective_world_cases(draw, worlds, max_horizon):
    spec, weights = draw(worlds_with_policy(worlds))
    return {"world": spec, "policy": weights, "horizon": draw(st.integers(1, max_horizon))}


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("world", types=("world",), fields=(("kind", ("grid", "tabular", "figure1")), ("gamma", (0.0, 1.0)))),
    Arg("policy", types=("ndarray", "list")),
    Arg("horizon", types=("int",), values=(0, 4), boundaries=(0, 1)),
)


@st.composite
def _domain_cases(draw):
    spec, weights = draw(worlds_with_policy(domain_worlds(DOMAIN[0])))
    limit = 3 if spec.get("slip") or spec["kind"] == "tabular" else 4
    return {"world": spec, "policy": weights, "horizon": draw_scalar(draw, DOMAIN[2], choices=range(limit + 1)),
            "types": {"policy": draw_container(draw, DOMAIN[1])}}


def exact_return_discount_from_one(mdp, policy, horizon):
    """The reward of step t discounted by gamma^(t+1) instead of gamma^t."""
    return mdp.gamma * expected_return(mdp, policy, horizon)


def _policy(case):
    policy = policy_from_weights(case["policy"])
    return policy.tolist() if case.get("types", {}).get("policy") == "list" else policy


def _exact_build(case):
    return (build_world(case["world"]), _policy(case), case["horizon"]), {}


def _exact_code(case):
    return (preamble(world_imports(case["world"])) + world_code(case["world"]) + policy_code(case["policy"])
            + [f"exact_expected_return(mdp, policy, horizon={case['horizon']})"])


EXACT_RETURN = FunctionSpec(
    name="exact_expected_return",
    signature="exact_expected_return(mdp, policy, horizon)",
    build=_exact_build,
    code=_exact_code,
    reference=exact_expected_return,
    output=Number(name="J", rtol=1e-7, atol=1e-9),
    mistakes=(
        Mistake("horizon_minus_one", "one step too few (off by one in the horizon): trajectories have up to horizon "
                "actions", exact_return_horizon_minus_one),
        Mistake("horizon_plus_one", "one step too many (off by one in the horizon): trajectories have at most horizon "
                "actions", exact_return_horizon_plus_one),
        Mistake("forgotten_gamma", "gamma was forgotten: G_0 = sum_t gamma^t r_t", exact_return_undiscounted),
        Mistake("missing_slip_branch", "only the most likely next state was enumerated (the slip branch is missing): "
                "enumerate every s' with P(s'|s,a) > 0", exact_return_most_likely),
        Mistake("dropped_truncated", "trajectories cut by the horizon were dropped; they are part of the sum too",
                exact_return_terminated_only),
        Mistake("gamma_power_plus_one", "gamma^(t+1) was used where gamma^t is meant: the reward of step t is "
                "discounted by gamma^t, so r_0 is not discounted at all", exact_return_discount_from_one),
    ),
)

_EXACT = ("J = sum_tau P(tau) G_0(tau) over every trajectory of at most `horizon` actions (stopping early at a "
          "terminal state); enumerate every action with pi(a|s) > 0 and every next state with P(s'|s,a) > 0.")
_SHORTEST = [[1, 0, 0, 0] for _ in range(16)]
_SHORTEST[1] = [0, 1, 0, 0]  # (1, 0): up

EX09 = Exercise(
    9, "exact_objective", "exact_objective", "The exact objective by enumeration", (CH[10],), (EXACT_RETURN,),
    (
        Check("worked_examples", "the Figure 1 world with the notes' path as a policy, horizons 3, 4 and 6", 2,
              EXACT_RETURN,
              "Following →↑→→ the episode ends after 4 actions with G_0 = 2; cut at horizon 3 it has G_0 = -3.", CH[10],
              examples=tuple({"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0}, "policy": _SHORTEST,
                              "horizon": h} for h in (4, 3, 6))),
        Check("deterministic", "deterministic grid worlds, gamma = 1", 2, EXACT_RETURN, _EXACT, CH[10],
              strategy=_objective_world_cases(grid_specs(), 4)),
        Check("discounted", "deterministic grid worlds, gamma < 1", 2, EXACT_RETURN, _EXACT, CH[10],
              strategy=_objective_world_cases(grid_specs(discounted=True), 4)),
        Check("slippery", "slippery grid worlds, gamma = 1", 2, EXACT_RETURN, _EXACT, CH[10],
              strategy=_objective_world_cases(grid_specs(slip=True), 3)),
        Check("random_mdps", "random MDPs, gamma = 1 or 0.9", 2, EXACT_RETURN, _EXACT, CH[10], hidden=True,
              strategy=_objective_world_cases(tabular_specs(max_states=3, gammas=(1.0, 0.9)), 3)),
        Check("domain", "the whole declared domain: grids, random MDPs and Figure 1, gamma = 0 and 1, horizon 0 and 1, "
              "the policy as a list or an array", 2, EXACT_RETURN, _EXACT, CH[10], strategy=_domain_cases(),
              max_examples=60),
    ),
)
