"""Tests of reinforce_edu.gymnasium_grid: Gymnasium's toy-text worlds read from env.unwrapped.P, as MDPs and grids."""

import sys

import gymnasium  # an optional dependency of the package; the test extra installs it
import numpy as np
import pytest

from reinforce_edu import value_iteration
from reinforce_edu.gymnasium_grid import GymnasiumGrid, from_gymnasium, gymnasium_world, require_gymnasium
from reinforce_edu.objective import expected_return
from reinforce_edu.reachability import non_terminating_states


def test_frozen_lake_read_from_P():
    world = gymnasium_world("FrozenLake-v1")
    assert isinstance(world, GymnasiumGrid) and world.shape == (4, 4)
    mdp = world.to_mdp()
    assert mdp.n_states == 16 and mdp.n_actions == 4
    np.testing.assert_array_equal(np.flatnonzero(mdp.terminal), [5, 7, 11, 12, 15])  # the four holes and the goal
    assert world.labels[0] == "S" and world.labels[5] == "H" and world.labels[15] == "G"
    assert world.cells[0] == (0, 3) and world.cells[15] == (3, 0)  # row 0 is the top row
    assert world.action_arrows == ("←", "↓", "→", "↑")
    assert world.render().splitlines()[1].split() == [".", "H", ".", "H"]
    assert 0.82 < value_iteration(mdp).values[0] < 0.83  # the known optimum of 4x4 FrozenLake, gamma = 1


def test_cliff_walking_read_from_P():
    world = gymnasium_world("CliffWalking-v1")
    mdp = world.to_mdp()
    assert world.shape == (4, 12) and mdp.n_states == 48
    assert world.labels.count("C") == 10 and world.labels[36] == "S" and world.labels[47] == "G"
    assert np.flatnonzero(mdp.terminal).tolist() == [47]  # the cliff is not terminal: it sends you back to start
    assert mdp.initial @ value_iteration(mdp).values == pytest.approx(-13.0)


def test_missing_gymnasium_gives_an_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # makes `import gymnasium` fail
    with pytest.raises(ImportError, match=r"pip install 'reinforce-edu\[gym\]'"):
        require_gymnasium()
    with pytest.raises(ImportError, match="optional dependency gymnasium"):
        gymnasium_world("FrozenLake-v1")


def test_unknown_names_list_the_supported_ones():
    message = (r"unknown Gymnasium environment 'Taxi-v3'; "
               r"valid Gymnasium environments are \['CliffWalking-v1', 'FrozenLake-v1'\]")
    with pytest.raises(ValueError, match=message):
        gymnasium_world("Taxi-v3")


# ------------------------------------------------------------------ from_gymnasium
def frozen_lake_mdp(slippery: bool, gamma: float):
    env = gymnasium.make("FrozenLake-v1", is_slippery=slippery)
    return env, from_gymnasium(env, gamma=gamma)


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
    mdp = from_gymnasium(env)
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
    mdp = from_gymnasium(_FakeToyText(table, 3, 1, initial=np.array([2.0, 0.0, 0.0])), gamma=0.5)
    np.testing.assert_allclose(mdp.transitions[0, 0], [0.0, 0.5, 0.5])
    assert mdp.rewards[0, 0, 1] == pytest.approx(3.0)  # (0.25 * 2 + 0.25 * 4) / 0.5
    assert mdp.terminal.tolist() == [False, False, True]
    np.testing.assert_array_equal(mdp.transitions[2, 0], [0.0, 0.0, 1.0])
    assert mdp.rewards[2, 0, 0] == 0.0
    assert mdp.initial.tolist() == [1.0, 0.0, 0.0]  # normalised
    assert mdp.gamma == 0.5


def test_from_gymnasium_errors():
    with pytest.raises(TypeError, match="has no transition table 'P'"):
        from_gymnasium(object())
    table = {0: {0: [(1.0, 0, 0.0, False)]}}
    with pytest.raises(ValueError, match=r"no initial_state_distrib; pass initial= \(shape \(1,\)\)"):
        from_gymnasium(_FakeToyText(table, 1, 1))
    mdp = from_gymnasium(_FakeToyText(table, 1, 1), gamma=0.5, initial=[1.0])
    assert mdp.n_states == 1
