r"""Exercise 5, value iteration: ``value_iteration(mdp, tol=1e-10)``; the reference is
:func:`reinforce_edu.solvers.value_iteration`; the mistakes drop gamma, the max, the slip, or stop too early."""

from __future__ import annotations

import numpy as np

from ...policies import uniform_policy
from ...solvers import value_iteration
from ...values import policy_evaluation
from ..domains import DISCOUNTS, FIGURE1, SLIPS, grid_spec, tabular_spec
from ..outputs import Returns, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, NoDefiniteAnswer, Param
from ._common import WORLD_COUNT, contract, most_likely_mdp


def sweeps(mdp, tol=1e-10, *, next_value=True, limit=1_000_000, definite=False):
    """Synchronous sweeps from V_0 = 0 until no value moves by more than ``tol`` (or ``limit`` sweeps); with
    ``next_value=False`` each backup uses V(s) of the current state (a classic mistake).  With ``definite``, sweeps
    that have not converged after ``limit`` raise :class:`NoDefiniteAnswer`: what a submission returns there is
    wherever its own loop stopped."""
    values = np.zeros(mdp.n_states)
    expected = np.einsum("sat,sat->sa", mdp.transitions, mdp.rewards)
    for _ in range(limit):
        future = mdp.transitions @ values if next_value else values[:, None]
        new = np.where(mdp.terminal, 0.0, (expected + mdp.gamma * future).max(axis=1))
        if np.max(np.abs(new - values)) <= tol:
            return new
        values = new
    if definite:
        raise NoDefiniteAnswer(f"the sweeps had not converged after {limit}")
    return values


VALUE_ITERATION = FunctionSpec(
    "value_iteration", "value_iteration(mdp, tol=1e-10)", (Param("mdp", "world", key="world"),),
    lambda mdp, tol=1e-10: value_iteration(mdp).values,
    Vector(name="the values", element="values[{0}]", rtol=1e-6, atol=1e-6, length_rule="one V(s) per state"),
    Returns("array"),
    mistakes=(
        Mistake("forgotten_gamma", "gamma was forgotten: V(s) = max_a sum_{s'} P(s'|s,a) [R + gamma V(s')]",
                lambda mdp, tol=1e-10: sweeps(mdp.with_gamma(1.0), tol, limit=10_000, definite=True)),
        Mistake("mean_over_actions", "the actions were averaged instead of maximised (that evaluates the uniform "
                "policy); value iteration takes max_a",
                lambda mdp, tol=1e-10: policy_evaluation(mdp, uniform_policy(mdp))),
        Mistake("missing_slip_branch", "only the most likely next state was followed (the slip branch is missing)",
                lambda mdp, tol=1e-10: value_iteration(most_likely_mdp(mdp), tol=tol).values),
        Mistake("current_state_value", "V(s) was used where V(s') is meant: each backup looks at the next state, "
                "R(s, a, s') + gamma V(s')", lambda mdp, tol=1e-10: sweeps(mdp, tol, next_value=False, limit=10_000)),
        Mistake("capped_sweeps", "the sweeps stopped after 1000 (a fixed cap) before the values had converged: with "
                "gamma near 1 value iteration needs many more; sweep until no value moves by more than tol",
                lambda mdp, tol=1e-10: sweeps(mdp, tol, limit=1000)),
    ),
)

_VI = ("Sweep V_{k+1}(s) = max_a sum_{s'} P(s'|s,a) [R(s,a,s') + gamma V_k(s')] from V_0 = 0 "
       "until no value moves by more than tol.")
#: Two states that hand the agent back and forth (reward 1) until it stops (reward 0): slow to converge.
_RING = {"kind": "tabular", "transitions": [[[0, 1, 0], [0, 0, 1]], [[1, 0, 0], [0, 0, 1]], [[0, 0, 1], [0, 0, 1]]],
         "rewards": [[[0, 1, 0], [0, 0, 0]], [[1, 0, 0], [0, 0, 0]], [[0, 0, 0], [0, 0, 0]]], "initial": [1, 0, 0],
         "terminal": [False, False, True]}


def _worlds(d):
    """A world of the domain: gamma 0 to 1 (1 only where every episode ends), slow (gamma 0.99) random MDPs too."""
    gammas = (1.0, 0.0, 0.5, 0.9)
    world = d.choice((lambda: tabular_spec(d, gammas=(0.99,)), lambda: tabular_spec(d, gammas=gammas, acyclic=True),
                      lambda: grid_spec(d, slip=(0.0, *SLIPS), gammas=gammas, max_side=2),
                      lambda: {**FIGURE1, "gamma": d.choice(gammas)}))
    return {"world": world()}


EX05 = Exercise(
    5, "value_iteration", "value_iteration", "Value iteration", (CH[4],), (VALUE_ITERATION,),
    (
        Check("figure1", "the Figure 1 world (gamma = 1)", 2, VALUE_ITERATION,
              "On the Figure 1 world V*((0,0)) = 2: three steps of -1, then +5.", CH[4],
              examples=({"world": FIGURE1},)),
        Check("deterministic", "deterministic grid worlds, gamma = 1", 2, VALUE_ITERATION, _VI, CH[4],
              generator=lambda d: {"world": grid_spec(d)}, count=WORLD_COUNT),
        Check("discounted", "deterministic grid worlds, gamma < 1", 2, VALUE_ITERATION, _VI, CH[4],
              generator=lambda d: {"world": grid_spec(d, gammas=DISCOUNTS)}, count=WORLD_COUNT),
        Check("slippery", "slippery grid worlds, gamma = 1", 2, VALUE_ITERATION, _VI, CH[5],
              generator=lambda d: {"world": grid_spec(d, slip=SLIPS, max_side=2)}, count=WORLD_COUNT),
        Check("random_mdps", "random MDPs that always terminate", 2, VALUE_ITERATION, _VI, CH[4], hidden=True,
              generator=lambda d: {"world": tabular_spec(d, max_states=4, gammas=(1.0, 0.9), acyclic=True)},
              count=WORLD_COUNT),
        Check("domain", "the whole domain: grids, random MDPs and Figure 1, gamma = 0 and 1, gamma = 0.99 "
              "(thousands of sweeps)", 2, VALUE_ITERATION, _VI, CH[4],
              examples=({"world": {**_RING, "gamma": 0.99}}, {"world": {**FIGURE1, "gamma": 0.0}}), generator=_worlds,
              count=WORLD_COUNT),
        contract(VALUE_ITERATION, CH[4], count=WORLD_COUNT,
                 generator=lambda d: {"world": grid_spec(d, gammas=DISCOUNTS)}),
    ),
)
