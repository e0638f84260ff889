"""Tests of reinforce_edu.mdp: the TabularMDP record, its validation, and the Gymnasium import."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

from reinforce_edu.gridworld import LEFT, RIGHT, corridor_world, figure1_world
from reinforce_edu.mdp import (
    PROBABILITY_TOLERANCE,
    TabularMDP,
    as_mdp,
    describe_loop,
    non_terminating_states,
    reachable_states,
)
from reinforce_edu.objective import expected_return
from reinforce_edu.policies import deterministic_policy, uniform_policy
from reinforce_edu.solvers import value_iteration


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


# ------------------------------------------------------------------ from_gymnasium
def frozen_lake_mdp(slippery: bool, gamma: float):
    env = gymnasium.make("FrozenLake-v1", is_slippery=slippery)
    return env, TabularMDP.from_gymnasium(env, gamma=gamma)


def plain_value_iteration(table, n_states, n_actions, gamma, tol=1e-13):
    """Value iteration straight on Gymnasium's ``P[s][a]`` lists (independent of the library's conversion)."""
    values = [0.0] * n_states
    while True:
        new = [
            max(
                sum(p * (r + (0.0 if done else gamma * values[s2])) for p, s2, r, done in table[s][a])
                for a in range(n_actions)
            )
            for s in range(n_states)
        ]
        if max(abs(x - y) for x, y in zip(new, values)) <= tol:
            return new
        values = new


@pytest.mark.parametrize("slippery", [False, True])
def test_frozen_lake_table_has_the_right_shape_and_structure(slippery):
    env, mdp = frozen_lake_mdp(slippery, gamma=1.0)
    assert mdp.transitions.shape == (16, 4, 16) and mdp.rewards.shape == (16, 4, 16)
    np.testing.assert_allclose(mdp.transitions.sum(axis=2), 1.0, atol=1e-12)
    # holes H at 5, 7, 11, 12 and the goal G at 15 are terminal, absorbing, reward-free
    assert np.flatnonzero(mdp.terminal).tolist() == [5, 7, 11, 12, 15]
    for s in np.flatnonzero(mdp.terminal):
        np.testing.assert_array_equal(mdp.transitions[s, :, s], 1.0)
        np.testing.assert_array_equal(mdp.rewards[s], 0.0)
    assert mdp.initial.tolist() == [1.0] + [0.0] * 15
    # the only reward: +1 for entering the goal (15), e.g. moving right (2) from 14
    assert mdp.rewards[14, 2, 15] == 1.0
    paid = np.argwhere((mdp.rewards != 0) & (mdp.transitions > 0))
    assert set(paid[:, 2].tolist()) == {15} and np.all(mdp.rewards[mdp.rewards != 0] == 1.0)
    assert mdp.is_deterministic == (not slippery)


def test_frozen_lake_duplicate_outcomes_are_merged():
    _, mdp = frozen_lake_mdp(True, gamma=1.0)
    # From the corner 0, "left" (0) slips down (to 4) or bumps twice (left, up): 2/3 stay, 1/3 down.
    np.testing.assert_allclose(mdp.transitions[0, 0, [0, 4]], [2 / 3, 1 / 3], atol=1e-12)
    assert np.count_nonzero(mdp.transitions[0, 0]) == 2


def test_deterministic_frozen_lake_is_solved_with_success_probability_one():
    _, mdp = frozen_lake_mdp(False, gamma=1.0)
    assert value_iteration(mdp).values[0] == pytest.approx(1.0, abs=1e-12)
    # With gamma = 1 and no step cost every safe action ties, so follow the greedy policy of gamma = 0.99,
    # which prefers the shortest way: it must reach the goal.
    result = value_iteration(mdp.with_gamma(0.99))
    state, steps = 0, 0
    while not mdp.terminal[state] and steps <= 16:
        state = int(np.argmax(mdp.transitions[state, result.greedy_actions[state]]))
        steps += 1
    assert state == 15 and steps == 6  # the shortest safe path in the 4x4 map has 6 moves
    assert result.values[0] == pytest.approx(0.99**5)


def test_greedy_policy_of_gamma_one_without_step_cost_still_reaches_the_goal():
    """Every safe action ties at gamma = 1; the tie-break must not pick a bump that loops forever."""
    _, mdp = frozen_lake_mdp(False, gamma=1.0)
    result = value_iteration(mdp)
    assert not non_terminating_states(mdp, result.policy).any()
    assert expected_return(mdp, result.policy) == pytest.approx(1.0, abs=1e-12)
    state, steps = 0, 0
    while not mdp.terminal[state] and steps <= 16:
        state = int(np.argmax(mdp.transitions[state, result.greedy_actions[state]]))
        steps += 1
    assert state == 15 and steps == 6  # the fewest expected steps among optimal actions: a shortest path


def test_slippery_frozen_lake_optimum_matches_independent_value_iteration():
    env, mdp = frozen_lake_mdp(True, gamma=0.99)
    reference = plain_value_iteration(env.unwrapped.P, 16, 4, 0.99)
    result = value_iteration(mdp, tol=1e-13)
    np.testing.assert_allclose(result.values, reference, atol=1e-9)
    assert result.values[0] == pytest.approx(0.542, abs=5e-4)


def test_cliff_walking_table_and_optimum():
    env = gymnasium.make("CliffWalking-v1")
    mdp = TabularMDP.from_gymnasium(env)
    assert mdp.transitions.shape == (48, 4, 48)
    np.testing.assert_allclose(mdp.transitions.sum(axis=2), 1.0, atol=1e-12)
    assert np.flatnonzero(mdp.terminal).tolist() == [47]  # the goal; the cliff sends you back to 36, not terminal
    np.testing.assert_array_equal(mdp.transitions[47, :, 47], 1.0)  # Gymnasium's raw goal row moves; ours absorbs
    np.testing.assert_array_equal(mdp.rewards[47], 0.0)
    assert mdp.initial[36] == 1.0
    assert mdp.rewards[36, 1, 36] == -100.0  # stepping right from the start falls off the cliff
    result = value_iteration(mdp)
    reference = plain_value_iteration(env.unwrapped.P, 48, 4, 1.0)
    np.testing.assert_allclose(result.values[~mdp.terminal], np.array(reference)[~mdp.terminal], atol=1e-9)
    assert result.values[36] == pytest.approx(-13.0, abs=1e-12)  # up, 11 x right, down


class _FakeSpace:
    def __init__(self, n):
        self.n = n


class _FakeToyText:
    """Just enough of a toy-text environment: spaces, ``P`` and ``initial_state_distrib``."""

    def __init__(self, table, n_states, n_actions, initial=None):
        self.P = table
        self.observation_space = _FakeSpace(n_states)
        self.action_space = _FakeSpace(n_actions)
        if initial is not None:
            self.initial_state_distrib = initial


def test_from_gymnasium_merges_duplicates_with_weighted_mean_reward_and_makes_terminals_absorbing():
    table = {
        0: {0: [(0.25, 1, 2.0, False), (0.25, 1, 4.0, False), (0.5, 2, 1.0, True)]},
        1: {0: [(1.0, 2, 0.0, True)]},
        2: {0: [(1.0, 0, 7.0, False)]},  # a terminal whose own row moves on: it must be made absorbing
    }
    mdp = TabularMDP.from_gymnasium(_FakeToyText(table, 3, 1, initial=np.array([2.0, 0.0, 0.0])), gamma=0.5)
    np.testing.assert_allclose(mdp.transitions[0, 0], [0.0, 0.5, 0.5])
    assert mdp.rewards[0, 0, 1] == pytest.approx(3.0)  # (0.25 * 2 + 0.25 * 4) / 0.5
    assert mdp.terminal.tolist() == [False, False, True]
    np.testing.assert_array_equal(mdp.transitions[2, 0], [0.0, 0.0, 1.0])
    assert mdp.rewards[2, 0, 0] == 0.0
    assert mdp.initial.tolist() == [1.0, 0.0, 0.0]  # normalised
    assert mdp.gamma == 0.5


def test_from_gymnasium_errors():
    with pytest.raises(TypeError, match="has no transition table 'P'"):
        TabularMDP.from_gymnasium(object())
    table = {0: {0: [(1.0, 0, 0.0, False)]}}
    with pytest.raises(ValueError, match=r"no initial_state_distrib; pass initial= \(shape \(1,\)\)"):
        TabularMDP.from_gymnasium(_FakeToyText(table, 1, 1))
    mdp = TabularMDP.from_gymnasium(_FakeToyText(table, 1, 1), gamma=0.5, initial=[1.0])
    assert mdp.n_states == 1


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
