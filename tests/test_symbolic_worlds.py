"""Tests of reinforce_edu.symbolic.worlds: symbolic MDPs, policies and trajectories agree with the float library."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp

from reinforce_edu import symbolic as S
from reinforce_edu.gridworld import figure1_world
from reinforce_edu.trajectories import enumerate_trajectories, trajectory_probability

FIFTH, HALF = sp.Rational(1, 5), sp.Rational(1, 2)


@pytest.mark.parametrize("slip_rule", ["perpendicular", "veer_left"])
@pytest.mark.parametrize("slip", [0, FIFTH, sp.Rational(1, 2)])
def test_from_grid_reproduces_the_float_grid_world(slip, slip_rule):
    world = figure1_world(slip=float(slip), slip_rule=slip_rule)
    exact = S.SymbolicMDP.from_grid(world, slip=slip).to_mdp()
    floats = world.to_mdp()
    assert np.allclose(exact.transitions, floats.transitions, atol=1e-15, rtol=0)
    assert np.array_equal(exact.rewards, floats.rewards)
    assert np.array_equal(exact.initial, floats.initial) and np.array_equal(exact.terminal, floats.terminal)


def test_tiny_world_has_a_symbolic_slip_and_two_actions():
    mdp = S.tiny_world()
    assert (mdp.n_states, mdp.n_actions) == (3, 2)
    assert set(mdp.parameters) == {S.EPSILON, S.GAMMA} and mdp.dynamics_parameters == (S.EPSILON,)
    # From the start, → moves with probability 1 - epsilon and slips into the wall (stays) with epsilon.
    assert mdp.transitions[0][0][1] == 1 - S.EPSILON and mdp.transitions[0][0][0] == S.EPSILON
    assert not mdp.is_deterministic and S.tiny_world(slip=0).is_deterministic


def test_symbolic_mdp_rejects_rows_that_do_not_sum_to_one():
    mdp = S.tiny_world()
    bad = [[list(e) for e in row] for row in mdp.transitions]
    bad[0][0][1] = 1 - 2 * S.EPSILON
    with pytest.raises(ValueError, match=r"must sum to exactly 1.*state \(0,0\) \(index 0\), action → \(index 0\)"):
        dataclasses.replace(mdp, transitions=bad)
    with pytest.raises(ValueError, match="give values for the symbols"):
        mdp.to_mdp()
    with pytest.raises(ValueError, match="non-empty subset of 0-3"):
        S.SymbolicMDP.from_grid(figure1_world(), actions=(5,))


def test_policy_kinds_and_errors():
    mdp = S.tiny_world()
    softmax = S.symbolic_softmax_policy(mdp)
    assert len(softmax.parameters) == 4 and softmax.cells == ((0, 0), (0, 1), (1, 0), (1, 1))
    assert np.allclose(softmax.numeric(), 0.5)
    assert np.allclose(softmax.numeric({softmax.parameters[0]: np.log(3.0)})[0], [0.75, 0.25])
    probabilities = S.probability_policy(mdp)
    assert all(S.is_zero(sum(probabilities.table.row(s)) - 1) for s in mdp.live_states)
    with pytest.raises(ValueError, match="valid kinds are"):
        S.sum_of_trajectory_probabilities(mdp, policy="greedy")
    with pytest.raises(ValueError, match="must sum to 1"):
        S.constant_policy(mdp, [[0.5, 0.4], [0.5, 0.5], [0.5, 0.5]])
    with pytest.raises(ValueError, match="more than limit"):
        S.enumerate_symbolic_trajectories(S.SymbolicMDP.from_grid(figure1_world()), "softmax", horizon=8)


def test_trajectory_probability_expr_matches_the_float_library():
    exact = S.tiny_world(slip=FIFTH, gamma=1)
    policy = S.constant_policy(exact,
                               [[sp.Rational(2, 3), sp.Rational(1, 3)], [sp.Rational(1, 4), sp.Rational(3, 4)],
                                [HALF, HALF]])
    floats = exact.to_mdp()
    table = np.array(policy.table.evalf(), dtype=float)
    listed = {(t.states, t.actions): p for t, p in enumerate_trajectories(floats, table, 3)}
    symbolic = S.enumerate_symbolic_trajectories(exact, policy, 3)
    assert len(symbolic) == len(listed)
    for trajectory, probability in symbolic:
        assert probability == S.trajectory_probability_expr(exact, policy, trajectory)
        assert abs(float(probability) - listed[trajectory.states, trajectory.actions]) < 1e-15
        assert abs(float(probability) - trajectory_probability(floats, table, trajectory.to_trajectory())) < 1e-15
