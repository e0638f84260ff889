"""Tests of reinforce_edu.mdp: the TabularMDP record and its validation (reinforce_edu.mdp_rules)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reinforce_edu.gridworld import LEFT, RIGHT, corridor_world, figure1_world
from reinforce_edu.mdp import TabularMDP, as_mdp
from reinforce_edu.mdp_rules import PROBABILITY_TOLERANCE
from reinforce_edu.policies import deterministic_policy, uniform_policy
from reinforce_edu.reachability import describe_loop, non_terminating_states, reachable_states


def chain_arrays():
    """A valid 3-state, 2-action MDP: s0 -> s1 -> s2 (terminal); action a1 in s0 stays with probability 0.5."""
    transitions = np.zeros((3, 2, 3))
    transitions[0, 0, 1] = 1.0
    transitions[0, 1, 0] = 0.5
    transitions[0, 1, 1] = 0.5
    transitions[1, 0, 2] = 1.0
    transitions[1, 1, 0] = 1.0
    transitions[2, :, 2] = 1.0
    rewards = np.zeros((3, 2, 3))
    rewards[0, :, :] = -1.0
    rewards[1, 0, 2] = 10.0
    rewards[1, 1, 0] = -2.0
    return {
        "transitions": transitions,
        "rewards": rewards,
        "gamma": 0.9,
        "initial": np.array([1.0, 0.0, 0.0]),
        "terminal": np.array([False, False, True]),
    }


def build(**changes) -> TabularMDP:
    arrays = chain_arrays()
    arrays.update(changes)
    return TabularMDP(**arrays)


# ------------------------------------------------------------------ a valid MDP
def test_valid_mdp_sizes_and_derived_quantities():
    mdp = build()
    assert (mdp.n_states, mdp.n_actions) == (3, 2)
    assert mdp.gamma == 0.9
    assert mdp.state_names == ("s0", "s1", "s2") and mdp.action_names == ("a0", "a1")
    # expected_rewards[s, a] = sum_s' P(s'|s,a) R(s,a,s')
    expected = np.array([[-1.0, -1.0], [10.0, -2.0], [0.0, 0.0]])
    np.testing.assert_allclose(mdp.expected_rewards, expected)
    assert not mdp.is_deterministic  # the 50/50 row of (s0, a1)
    assert figure1_world().to_mdp().is_deterministic


def test_arrays_are_stored_read_only_and_copied():
    arrays = chain_arrays()
    mdp = TabularMDP(**arrays)
    with pytest.raises(ValueError):
        mdp.transitions[0, 0, 0] = 1.0
    arrays["rewards"][1, 0, 2] = 99.0  # changing the caller's array afterwards must not change the MDP
    assert mdp.rewards[1, 0, 2] == 10.0


def test_state_action_rewards_are_broadcast_over_next_states():
    rewards_sa = np.array([[-1.0, -3.0], [10.0, -2.0], [0.0, 0.0]])
    mdp = build(rewards=rewards_sa)
    assert mdp.rewards.shape == (3, 2, 3)
    for s_next in range(3):
        np.testing.assert_array_equal(mdp.rewards[:, :, s_next], rewards_sa)


def test_with_gamma_keeps_everything_else():
    mdp = build()
    other = mdp.with_gamma(1.0)
    assert other.gamma == 1.0 and mdp.gamma == 0.9
    np.testing.assert_array_equal(other.transitions, mdp.transitions)
    np.testing.assert_array_equal(other.rewards, mdp.rewards)
    assert other.state_names == mdp.state_names


def test_gamma_bounds_are_inclusive():
    assert build(gamma=0.0).gamma == 0.0
    assert build(gamma=1.0).gamma == 1.0


def test_row_sums_within_tolerance_are_accepted():
    transitions = chain_arrays()["transitions"]
    transitions[0, 0, 1] = 1.0 - PROBABILITY_TOLERANCE / 10
    assert build(transitions=transitions).n_states == 3


def test_repr_names_terminals():
    assert "terminal=['s2']" in repr(build())


# ------------------------------------------------------------------ validation
def test_row_not_summing_to_one_names_state_action_and_sum():
    transitions = chain_arrays()["transitions"]
    transitions[0, 1] = [0.5, 0.4, 0.0]
    with pytest.raises(ValueError, match=r"sum to 1.*state s0 \(index 0\), action a1 \(index 1\) sums to 0\.9"):
        build(transitions=transitions)


def test_row_off_by_more_than_tolerance_is_rejected():
    transitions = chain_arrays()["transitions"]
    transitions[1, 0, 2] = 1.0 + 1e-8  # ten times the tolerance
    with pytest.raises(ValueError, match=r"state s1 \(index 1\), action a0 \(index 0\) sums to 1\.00000001"):
        build(transitions=transitions)


def test_negative_probability_is_rejected_even_if_the_row_sums_to_one():
    transitions = chain_arrays()["transitions"]
    transitions[0, 0] = [-0.5, 1.5, 0.0]
    with pytest.raises(ValueError, match=r"non-negative.*transitions\[0, 0, 0\] = -0\.5"):
        build(transitions=transitions)


@pytest.mark.parametrize(
    "name, index",
    [("transitions", (0, 0, 1)), ("rewards", (1, 0, 2)), ("initial", (0,))],
)
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_entries_are_rejected(name, index, bad):
    array = chain_arrays()[name].copy()
    array[index] = bad
    written = ", ".join(map(str, index))
    with pytest.raises(ValueError, match=rf"{name} must be finite, but {name}\[{written}\] = {bad}"):
        build(**{name: array})


def test_nan_gamma_is_rejected():
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\], got nan"):
        build(gamma=math.nan)


@pytest.mark.parametrize("gamma", [-0.1, 1.0 + 1e-12, 2.0, math.inf])
def test_gamma_outside_unit_interval_is_rejected(gamma):
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\], got"):
        build(gamma=gamma)


def test_non_numeric_gamma_is_a_type_error():
    with pytest.raises(TypeError, match="gamma must be a number"):
        build(gamma="high")


@pytest.mark.parametrize(
    "transitions",
    [np.full((3, 3), 1 / 3), np.full((3, 2, 4), 0.25), np.full((3, 2, 3, 1), 1 / 3)],
)
def test_transitions_of_wrong_shape_are_rejected(transitions):
    with pytest.raises(ValueError, match=r"transitions must have shape \(S, A, S\), got"):
        build(transitions=transitions)


def test_transitions_with_no_actions_are_rejected():
    with pytest.raises(ValueError, match="at least one state and one action"):
        build(transitions=np.zeros((3, 0, 3)), rewards=np.zeros((3, 0, 3)))


@pytest.mark.parametrize("shape", [(3, 3), (2, 2, 3), (3, 2, 2), (3,)])
def test_rewards_of_wrong_shape_are_rejected(shape):
    message = r"rewards must have shape \(S, A, S\) = \(3, 2, 3\) or \(S, A\) = \(3, 2\), got"
    with pytest.raises(ValueError, match=message):
        build(rewards=np.zeros(shape))


@pytest.mark.parametrize("initial", [[1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [[1.0, 0.0, 0.0]]])
def test_initial_of_wrong_shape_is_rejected(initial):
    with pytest.raises(ValueError, match=r"initial must have shape \(S,\) = \(3,\), got"):
        build(initial=np.array(initial))


@pytest.mark.parametrize("terminal", [[False, True], [False, False, True, False]])
def test_terminal_of_wrong_shape_is_rejected(terminal):
    with pytest.raises(ValueError, match=r"terminal must have shape \(S,\) = \(3,\), got"):
        build(terminal=np.array(terminal))


def test_terminal_mask_must_be_boolean():
    with pytest.raises(TypeError, match="terminal must be a boolean mask"):
        build(terminal=np.array([0.0, 0.5, 1.0]))
    # 0/1 integers are an acceptable spelling of a mask
    assert build(terminal=np.array([0, 0, 1])).terminal.tolist() == [False, False, True]


def test_non_numeric_transitions_are_a_type_error():
    with pytest.raises(TypeError, match="transitions must be an array of numbers"):
        build(transitions=[["a", "b"]])


def test_terminal_state_that_is_not_absorbing_is_rejected():
    transitions = chain_arrays()["transitions"]
    transitions[2, 1] = [0.0, 0.25, 0.75]
    with pytest.raises(
        ValueError,
        match=r"terminal state must be absorbing.*terminal state s2 \(index 2\) under action a1 \(index 1\) "
        r"stays with probability 0\.75 and moves to s1 with probability 0\.25",
    ):
        build(transitions=transitions)


def test_terminal_state_with_a_reward_is_rejected():
    rewards = chain_arrays()["rewards"]
    rewards[2, 0, 2] = 1.0
    with pytest.raises(ValueError, match=r"terminal state must pay zero reward.*rewards\[2, 0, 2\].*is 1\.0"):
        build(rewards=rewards)


def test_empty_initial_distribution_is_rejected():
    with pytest.raises(ValueError, match="initial distribution is empty"):
        build(initial=np.zeros(3))


def test_initial_distribution_not_summing_to_one_is_rejected():
    with pytest.raises(ValueError, match=r"initial must sum to 1.*got a sum of 0\.5"):
        build(initial=np.array([0.25, 0.25, 0.0]))


def test_negative_initial_probability_is_rejected():
    message = r"initial probabilities must be non-negative, but initial\[1\] \(s1\) = -0\.5"
    with pytest.raises(ValueError, match=message):
        build(initial=np.array([1.5, -0.5, 0.0]))


def test_names_must_match_the_sizes():
    with pytest.raises(ValueError, match="state_names must have 3 entries, got 2"):
        build(state_names=("a", "b"))
    with pytest.raises(ValueError, match="action_names must have 2 entries, got 3"):
        build(action_names=("x", "y", "z"))


def test_names_appear_in_validation_messages():
    transitions = chain_arrays()["transitions"]
    transitions[1, 1] = [0.3, 0.3, 0.3]
    with pytest.raises(ValueError, match=r"state middle \(index 1\), action back \(index 1\)"):
        build(transitions=transitions, state_names=("start", "middle", "end"), action_names=("forward", "back"))


# ------------------------------------------------------------------ check_policy
def test_check_policy_returns_a_float_array():
    mdp = build()
    policy = mdp.check_policy([[1, 0], [0.5, 0.5], [0, 0]])  # terminal rows are not used and may be anything >= 0
    assert policy.dtype == np.float64 and policy.shape == (3, 2)


def test_check_policy_rejects_wrong_shape():
    with pytest.raises(ValueError, match=r"policy must have shape \(S, A\) = \(3, 2\), got \(2, 3\)"):
        build().check_policy(np.full((2, 3), 0.5))


def test_check_policy_rejects_nan():
    policy = np.full((3, 2), 0.5)
    policy[1, 0] = math.nan
    with pytest.raises(ValueError, match=r"policy must be finite, but policy\[1, 0\] = pi\(a0 \| s1\) = nan"):
        build().check_policy(policy)


def test_check_policy_rejects_negative_probabilities():
    policy = np.full((3, 2), 0.5)
    policy[0] = [1.25, -0.25]
    with pytest.raises(ValueError, match=r"non-negative, but pi\(a1 \| s0\) = policy\[0, 1\] = -0\.25"):
        build().check_policy(policy)


def test_check_policy_rejects_rows_not_summing_to_one_and_names_the_state():
    policy = np.full((3, 2), 0.5)
    policy[1] = [0.5, 0.25]
    with pytest.raises(ValueError, match=r"row of state s1 \(index 1\) sums to 0\.75"):
        build().check_policy(policy)


def test_check_policy_uses_the_given_name():
    with pytest.raises(ValueError, match=r"behaviour must have shape"):
        build().check_policy(np.ones((1, 2)), name="behaviour")


def test_check_policy_rejects_non_numbers():
    with pytest.raises(TypeError, match="policy must be an array of numbers"):
        build().check_policy([["x", "y"]] * 3)


# ------------------------------------------------------------------ reachability helpers
def test_as_mdp_accepts_worlds_and_mdps_only():
    mdp = build()
    assert as_mdp(mdp) is mdp
    assert as_mdp(figure1_world()).n_states == 16
    with pytest.raises(TypeError, match="expected a TabularMDP or a GridWorld, got list"):
        as_mdp([1, 2, 3])


def test_reachable_states_follow_only_actions_the_policy_takes():
    mdp = build()
    only_forward = np.array([[1.0, 0.0], [1.0, 0.0], [0.5, 0.5]])
    assert reachable_states(mdp, only_forward).tolist() == [True, True, True]
    stay = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 0.5]])  # (s0, a1) can still move to s1
    assert reachable_states(mdp, stay).tolist() == [True, True, True]
    assert reachable_states(mdp, only_forward, sources=[2]).tolist() == [False, False, True]


def test_non_terminating_states_and_the_loop_description():
    world = figure1_world()
    mdp = world.to_mdp()
    # Always left: every cell ends up against the left wall and bumps forever, except (2, 3) and (3, 3),
    # whose way left runs into the +4 at (1, 3).
    always_left = deterministic_policy(mdp, [LEFT] * mdp.n_states)
    doomed = {world.cell(s) for s in np.flatnonzero(non_terminating_states(mdp, always_left))}
    ordinary = {world.cell(s) for s in np.flatnonzero(~mdp.terminal)}
    assert doomed == ordinary - {(2, 3), (3, 3)}
    start = world.state_index((0, 0))
    assert describe_loop(mdp, always_left, start) == "(0,0) --←--> (0,0)"
    # The uniform policy reaches a terminal from everywhere.
    assert not non_terminating_states(mdp, uniform_policy(mdp)).any()
    # Always right loops only where right is a bump into the east wall at a non-terminal cell.
    always_right = deterministic_policy(mdp, [RIGHT] * mdp.n_states)
    stuck = {world.cell(s) for s in np.flatnonzero(non_terminating_states(mdp, always_right))}
    assert stuck == {(0, 0), (1, 0), (2, 0), (3, 0), (0, 2), (1, 2), (2, 2), (3, 2), (2, 3), (3, 3)}


# ------------------------------------------------------------------ with_initial (was studies.with_start)
def test_with_initial_moves_rho_0_and_keeps_the_dynamics():
    world = figure1_world()
    mdp = world.to_mdp()
    moved = world.with_start((2, 3))
    s = world.state_index((2, 3))
    assert moved.initial[s] == 1.0 and moved.initial.sum() == 1.0
    np.testing.assert_array_equal(moved.transitions, mdp.transitions)
    np.testing.assert_array_equal(moved.rewards, mdp.rewards)
    np.testing.assert_array_equal(mdp.with_initial(s).initial, moved.initial)
    assert (moved.gamma, moved.state_names, moved.action_names) == (mdp.gamma, mdp.state_names, mdp.action_names)
    np.testing.assert_array_equal(moved.terminal, mdp.terminal)


def test_with_initial_takes_a_whole_start_distribution():
    mdp = figure1_world().to_mdp()
    initial = np.zeros(16)
    initial[:4] = [0.4, 0.3, 0.2, 0.1]
    np.testing.assert_array_equal(mdp.with_initial(initial).initial, initial)
    np.testing.assert_array_equal(mdp.with_initial(list(initial)).initial, initial)
    with pytest.raises(ValueError, match=r"initial must sum to 1"):
        mdp.with_initial(initial / 2)


def test_with_initial_rejects_bad_starts():
    with pytest.raises(ValueError, match=r"start must be a state index in \[0, 16\), got 16"):
        figure1_world().to_mdp().with_initial(16)
    with pytest.raises(TypeError, match="needs a grid world"):
        figure1_world().to_mdp().with_initial((0, 0))
    with pytest.raises(ValueError, match=r"cell \(4, 0\) is not a cell of this grid"):
        figure1_world().with_start((4, 0))


def test_with_initial_mdp_is_a_valid_tabular_mdp():
    assert isinstance(corridor_world(3).to_mdp().with_initial(1), TabularMDP)
