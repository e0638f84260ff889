"""Tests of reinforce_edu.symbolic.exact: exact rational Bellman values, value iteration and expected return."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from reinforce_edu import symbolic as S
from reinforce_edu.gridworld import figure1_world
from reinforce_edu.objective import (
    expected_return,
)
from reinforce_edu.solvers import value_iteration
from reinforce_edu.values import policy_evaluation

FIFTH, HALF = sp.Rational(1, 5), sp.Rational(1, 2)


def test_exact_values_are_rationals_with_the_notes_numbers():
    exact = S.SymbolicMDP.from_grid(figure1_world())
    optimum = S.exact_optimal_values(exact)
    start = figure1_world().state_index((0, 0))
    assert optimum.values[start] == 2  # the notes' 5 - 3
    assert all(isinstance(v, sp.Rational) for v in optimum.values)
    sweeps = S.exact_value_iteration(exact)  # deterministic: reaches the fixed point exactly
    assert sweeps[-1] == optimum.values


def test_exact_bellman_negative_checks():
    slippery = S.SymbolicMDP.from_grid(figure1_world(), slip=FIFTH)
    optimum = S.exact_optimal_values(slippery)
    # The slippery optimum is not the deterministic world's (a wrong model is caught).
    float_optimum = value_iteration(figure1_world().to_mdp()).values
    assert np.max(np.abs(np.array([float(v) for v in optimum.values]) - float_optimum)) > 0.1
    # A value a millionth off breaks the exact Bellman optimality equation.
    start = figure1_world().state_index((0, 0))
    perturbed = optimum.values.copy()
    perturbed[start] += sp.Rational(1, 10**6)
    q = S.exact_action_values(slippery, perturbed)
    assert perturbed[start] != max(q.row(start))
    with pytest.raises(ValueError, match="did not reach a fixed point"):
        S.exact_value_iteration(slippery, max_sweeps=30)


def test_exact_policy_values_symbolic_and_against_enumeration():
    mdp = S.tiny_world()
    policy = S.probability_policy(mdp)
    by_dp = S.exact_expected_return(mdp, policy, horizon=3)
    by_enumeration = S.expected_return_expr(mdp, policy, horizon=3)
    assert S.is_zero(by_dp - by_enumeration)
    # Infinite horizon: V solves the Bellman expectation equation identically in epsilon, gamma and pi.
    values = S.exact_policy_values(mdp, policy)
    q = S.exact_action_values(mdp, values)
    for s in mdp.live_states:
        assert S.is_zero(values[s] - sum(policy.table[s, a] * q[s, a] for a in range(mdp.n_actions)))
    # And numerically it is policy_evaluation's answer.
    point = {S.EPSILON: FIFTH, S.GAMMA: sp.Rational(9, 10),
             **dict(zip(policy.parameters, [sp.Rational(2, 3), sp.Rational(1, 4)]))}
    floats = mdp.to_mdp({S.EPSILON: FIFTH, S.GAMMA: sp.Rational(9, 10)})
    table = np.array(policy.table.xreplace(point).evalf(), dtype=float)
    assert np.allclose([float(v.xreplace(point)) for v in values], policy_evaluation(floats, table), atol=1e-12)
    assert abs(float(by_dp.xreplace(point)) - expected_return(floats, table, horizon=3)) < 1e-12


def test_exact_policy_values_refuse_a_policy_that_loops_forever():
    mdp = S.tiny_world(slip=0, gamma=1)
    with pytest.raises(ValueError, match="singular"):
        S.exact_policy_values(mdp, [[0, 1], [1, 0], [HALF, HALF]])  # ← at the start bumps forever
