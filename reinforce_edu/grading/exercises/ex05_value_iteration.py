r"""Exercise 5, value iteration: ``value_iteration(mdp, tol=1e-10)``.

The reference is :func:`reinforce_edu.solvers.value_iteration`; the known mistakes are gamma forgotten, a mean
over actions, the slip branch dropped.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...policies import uniform_policy
from ...solvers import value_iteration
from ...strategies import Arg, build_world, grid_specs, tabular_specs
from ...values import policy_evaluation
from ..cases import preamble, world_code, world_imports
from ..outputs import Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import domain_worlds, most_likely_mdp


def value_iteration_undiscounted(mdp, tol=1e-10):
    return value_iteration(mdp.with_gamma(1.0), tol=tol).values


def value_iteration_mean_over_actions(mdp, tol=1e-10):
    """Averages over actions instead of maximising (that evaluates the uniform policy)."""
    return policy_evaluation(mdp, uniform_policy(mdp))


def value_iteration_most_likely(mdp, tol=1e-10):
    """Value iteration that only follows the most likely next state (the slip ignored)."""
    return value_iteration(most_likely_mdp(mdp), tol=tol).values


def value_iteration_current_state_value(mdp, tol=1e-10):
    """Sweeps that use V(s) of the current state where V(s') of the next state is meant."""
    values = np.zeros(mdp.n_states)
    for _ in range(10_000):
        q = np.einsum("sat,sat->sa", mdp.transitions, mdp.rewards) + mdp.gamma * values[:, None]
        new = np.where(mdp.terminal, 0.0, q.max(axis=1))
        if np.max(np.abs(new - values)) <= tol:
            return new
        values = new
    return values


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("world", types=("world",), fields=(("kind", ("grid", "tabular", "figure1")), ("gamma", (0.0, 1.0)))),
)


def _vi_build(case):
    return (build_world(case["world"]),), {}


def _vi_code(case):
    numpy = case["world"]["kind"] == "tabular"
    return preamble(world_imports(case["world"]), numpy=numpy) + world_code(case["world"]) + ["value_iteration(mdp)"]


VALUE_ITERATION = FunctionSpec(
    name="value_iteration",
    signature="value_iteration(mdp, tol=1e-10)",
    build=_vi_build,
    code=_vi_code,
    reference=lambda mdp, tol=1e-10: value_iteration(mdp).values,
    output=Vector(name="the values", element="values[{0}]", rtol=1e-6, atol=1e-6, length_rule="one V(s) per state"),
    mistakes=(
        Mistake("forgotten_gamma", "gamma was forgotten: V(s) = max_a sum_{s'} P(s'|s,a) [R + gamma V(s')]",
                value_iteration_undiscounted),
        Mistake("mean_over_actions", "the actions were averaged instead of maximised (that evaluates the uniform "
                "policy); value iteration takes max_a", value_iteration_mean_over_actions),
        Mistake("missing_slip_branch", "only the most likely next state was followed (the slip branch is missing)",
                value_iteration_most_likely),
        Mistake("current_state_value", "V(s) was used where V(s') is meant: each backup looks at the next state, "
                "R(s, a, s') + gamma V(s')", value_iteration_current_state_value),
    ),
)

_VI = ("Sweep V_{k+1}(s) = max_a sum_{s'} P(s'|s,a) [R(s,a,s') + gamma V_k(s')] from V_0 = 0 "
       "until no value moves by more than tol.")

EX05 = Exercise(
    5, "value_iteration", "value_iteration", "Value iteration", (CH[4],), (VALUE_ITERATION,),
    (
        Check("figure1", "the Figure 1 world (gamma = 1)", 2, VALUE_ITERATION,
              "On the Figure 1 world V*((0,0)) = 2: three steps of -1, then +5.", CH[4],
              examples=({"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0}},)),
        Check("deterministic", "deterministic grid worlds, gamma = 1", 2, VALUE_ITERATION, _VI, CH[4],
              strategy=st.fixed_dictionaries({"world": grid_specs()})),
        Check("discounted", "deterministic grid worlds, gamma < 1", 2, VALUE_ITERATION, _VI, CH[4],
              strategy=st.fixed_dictionaries({"world": grid_specs(discounted=True)})),
        Check("slippery", "slippery grid worlds, gamma = 1", 2, VALUE_ITERATION, _VI, CH[5],
              strategy=st.fixed_dictionaries({"world": grid_specs(slip=True)})),
        Check("random_mdps", "random MDPs that always terminate", 2, VALUE_ITERATION, _VI, CH[4], hidden=True,
              strategy=st.fixed_dictionaries({"world": tabular_specs(max_states=4, gammas=(1.0, 0.9), acyclic=True)})),
        Check("domain", "the whole declared domain: grids, random MDPs and Figure 1, gamma = 0 and 1", 2,
              VALUE_ITERATION, _VI, CH[4], strategy=st.fixed_dictionaries({"world": domain_worlds(DOMAIN[0],
                                                                                               acyclic=True)})),
    ),
)
