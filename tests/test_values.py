"""Tests of reinforce_edu.values: V, Q, the Bellman backup, policy evaluation and value iteration."""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import pytest

from reinforce_edu import (
    GridWorld,
    TabularMDP,
    action_values,
    bellman_backup,
    corridor_world,
    figure1_world,
    greedy_policy,
    iterative_policy_evaluation,
    maze_world,
    optimal_return,
    policy_evaluation,
    q_from_v,
    slippery_world,
    softmax_policy,
    uniform_policy,
    v_from_q,
    value_iteration,
)
from reinforce_edu.gridworld import FIGURE1_LAYOUT, FIGURE1_REWARDS, LEFT, RIGHT, UP
from reinforce_edu.policies import deterministic_policy, epsilon_greedy


def random_policy(mdp, seed: int = 1):
    return softmax_policy(np.random.default_rng(seed).normal(size=(mdp.n_states, mdp.n_actions)))


def follow_greedy(world, result, start=None, limit=100):
    """Cells visited by the greedy policy of a deterministic world, from ``start`` until a terminal."""
    mdp = world.to_mdp()
    s = world.state_index(world.start if start is None else start)
    cells = [world.cell(s)]
    while not mdp.terminal[s] and len(cells) <= limit:
        s = int(np.argmax(mdp.transitions[s, result.greedy_actions[s]]))
        cells.append(world.cell(s))
    return cells


def shortest_distance(world, goal):
    """Breadth-first distance (in moves) from every cell to ``goal``, not passing through other terminals."""
    distance = {goal: 0}
    queue = deque([goal])
    while queue:
        cell = queue.popleft()
        for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)):
            neighbour = (cell[0] + dx, cell[1] + dy)
            if neighbour in world.cells and neighbour not in distance and not world.is_terminal(neighbour):
                distance[neighbour] = distance[cell] + 1
                queue.append(neighbour)
    return distance


# ------------------------------------------------------------------ the Bellman backup
def test_the_notes_80_20_slip_backup():
    gamma = 0.9
    world = figure1_world(slip=0.2, slip_rule="veer_left", gamma=gamma)
    values = np.random.default_rng(0).normal(size=16) * 3  # any V
    values[world.to_mdp().terminal] = 0.0
    s = world.state_index((1, 1))
    s1, s2 = world.state_index((2, 1)), world.state_index((1, 2))  # right lands in s'_1, the slip up in s'_2
    expected = 0.8 * (-1 + gamma * values[s1]) + 0.2 * (-1 + gamma * values[s2])
    assert bellman_backup(world, values, s, RIGHT) == pytest.approx(expected, abs=1e-12)


def test_the_80_20_backup_on_a_hand_built_mdp():
    # s --a--> s'_1 with 0.8, s'_2 with 0.2, both reward -1; s'_1 and s'_2 lead on to a terminal.
    transitions = np.zeros((4, 1, 4))
    transitions[0, 0, [1, 2]] = [0.8, 0.2]
    transitions[1, 0, 3] = transitions[2, 0, 3] = transitions[3, 0, 3] = 1.0
    rewards = np.zeros((4, 1, 4))
    rewards[0, 0, [1, 2]] = -1.0
    rewards[1, 0, 3], rewards[2, 0, 3] = 7.0, -3.0
    for gamma in (1.0, 0.5):
        mdp = TabularMDP(transitions, rewards, gamma, [1, 0, 0, 0], [False, False, False, True])
        values = np.array([123.0, 2.5, -4.0, 0.0])
        assert bellman_backup(mdp, values, 0, 0) == pytest.approx(0.8 * (-1 + gamma * 2.5) + 0.2 * (-1 + gamma * -4.0))
        v = policy_evaluation(mdp, np.ones((4, 1)))
        np.testing.assert_allclose(v, [0.8 * (-1 + gamma * 7) + 0.2 * (-1 - gamma * 3), 7.0, -3.0, 0.0])


def test_backup_of_a_terminal_is_zero_and_bad_pairs_are_rejected():
    world = figure1_world()
    goal = world.state_index((3, 1))
    assert bellman_backup(world, np.ones(16) * 9, goal, 0) == 0.0
    with pytest.raises(ValueError, match=r"\(state, action\) = \(16, 0\) is outside \(16, 4\)"):
        bellman_backup(world, np.zeros(16), 16, 0)
    with pytest.raises(ValueError, match=r"\(state, action\) = \(0, 4\) is outside"):
        bellman_backup(world, np.zeros(16), 0, 4)


def test_q_from_v_is_the_backup_of_every_pair():
    world = slippery_world(gamma=0.9)
    mdp = world.to_mdp()
    values = np.random.default_rng(1).normal(size=16)
    q = q_from_v(mdp, values)
    assert q.shape == (16, 4)
    for s in range(16):
        for a in range(4):
            assert q[s, a] == pytest.approx(bellman_backup(mdp, values, s, a), abs=1e-12)
    np.testing.assert_array_equal(q[mdp.terminal], 0.0)
    with pytest.raises(ValueError, match=r"values must have shape \(S,\) = \(16,\), got \(15,\)"):
        q_from_v(mdp, np.zeros(15))


def test_v_from_q():
    policy = np.array([[0.25, 0.75], [1.0, 0.0]])
    q = np.array([[4.0, 8.0], [-1.0, 100.0]])
    np.testing.assert_allclose(v_from_q(policy, q), [7.0, -1.0])
    with pytest.raises(ValueError, match=r"both have shape \(S, A\), got \(2, 2\) and \(2, 3\)"):
        v_from_q(policy, np.zeros((2, 3)))


# ------------------------------------------------------------------ policy evaluation
WORLDS = [
    ("figure1", lambda: figure1_world().to_mdp()),
    ("figure1, gamma 0.9", lambda: figure1_world(gamma=0.9).to_mdp()),
    ("slippery", lambda: slippery_world().to_mdp()),
    ("slippery veer left, gamma 0.95", lambda: figure1_world(slip=0.2, slip_rule="veer_left", gamma=0.95).to_mdp()),
    ("maze slip 0.1, gamma 0.97", lambda: maze_world(slip=0.1, gamma=0.97).to_mdp()),
]


@pytest.mark.parametrize("name, make", WORLDS, ids=[w[0] for w in WORLDS])
def test_v_is_the_policy_average_of_q(name, make):
    mdp = make()
    for policy in (uniform_policy(mdp), random_policy(mdp)):
        values = policy_evaluation(mdp, policy)
        np.testing.assert_allclose(v_from_q(policy, q_from_v(mdp, values)), values, atol=1e-9)
        q = action_values(mdp, policy)
        np.testing.assert_allclose(q, q_from_v(mdp, values), atol=1e-12)
        np.testing.assert_allclose(v_from_q(policy, q), values, atol=1e-9)
        np.testing.assert_array_equal(values[mdp.terminal], 0.0)


@pytest.mark.parametrize("name, make", WORLDS, ids=[w[0] for w in WORLDS])
def test_exact_iterative_and_long_horizon_evaluation_agree(name, make):
    mdp = make()
    policy = random_policy(mdp, seed=4)
    exact = policy_evaluation(mdp, policy)
    sweeps = iterative_policy_evaluation(mdp, policy, tol=1e-13)
    assert sweeps.converged
    np.testing.assert_allclose(sweeps.values, exact, atol=1e-9)
    np.testing.assert_allclose(policy_evaluation(mdp, policy, horizon=3000), exact, atol=1e-9)


def test_finite_horizon_values_are_the_sweeps_of_iterative_evaluation():
    mdp = slippery_world(gamma=0.9).to_mdp()
    policy = random_policy(mdp, seed=2)
    result = iterative_policy_evaluation(mdp, policy, tol=1e-6)
    np.testing.assert_array_equal(result.history[0], 0.0)
    assert result.sweeps == len(result.deltas) == len(result.history) - 1
    for k in (0, 1, 2, 5, 17):
        np.testing.assert_allclose(result.history[k], policy_evaluation(mdp, policy, horizon=k), atol=1e-12)
    np.testing.assert_allclose(result.deltas, np.abs(np.diff(result.history, axis=0)).max(axis=1))
    assert result.deltas[-1] <= 1e-6 < result.deltas[-2]


def test_finite_horizon_action_values_back_up_one_step_less():
    mdp = slippery_world().to_mdp()
    policy = random_policy(mdp, seed=5)
    np.testing.assert_array_equal(action_values(mdp, policy, horizon=0), 0.0)
    for horizon in (1, 2, 6):
        q = action_values(mdp, policy, horizon)
        np.testing.assert_allclose(q, q_from_v(mdp, policy_evaluation(mdp, policy, horizon - 1)), atol=1e-12)
        np.testing.assert_allclose(v_from_q(policy, q), policy_evaluation(mdp, policy, horizon), atol=1e-12)


def test_the_notes_walk_has_value_2_and_its_cells_have_the_returns():
    world = figure1_world()
    path = {(0, 0): RIGHT, (1, 0): UP, (1, 1): RIGHT, (2, 1): RIGHT}
    policy = uniform_policy(world)
    for cell, action in path.items():
        policy[world.state_index(cell)] = np.eye(4)[action]
    # the path's cells have values G_0..G_3 only if the policy is deterministic everywhere on it
    values = policy_evaluation(world, policy)
    assert [values[world.state_index(c)] for c in path] == pytest.approx([2.0, 3.0, 4.0, 5.0])


def test_uniform_policy_on_figure1_satisfies_the_bellman_equation():
    mdp = figure1_world().to_mdp()
    policy = uniform_policy(mdp)
    values = policy_evaluation(mdp, policy)
    for s in np.flatnonzero(~mdp.terminal):
        assert values[s] == pytest.approx(sum(0.25 * bellman_backup(mdp, values, s, a) for a in range(4)), abs=1e-9)
    assert values[0] < -5  # a random walk pays a lot of fuel


def test_evaluating_a_looping_policy_with_gamma_1_raises_and_names_a_state():
    world = figure1_world()
    always_left = deterministic_policy(world, [LEFT] * 16)
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"from state \(0,0\) \(index 0\) the policy can loop forever: \(0,0\) --←--> \(0,0\)"):
        policy_evaluation(world, always_left)
    assert time.perf_counter() - start < 1.0
    # With discounting the same policy has a finite value: -1 forever, -1 / (1 - gamma).
    discounted = policy_evaluation(world.to_mdp().with_gamma(0.9), always_left)
    assert discounted[0] == pytest.approx(-10.0)
    assert np.isfinite(discounted).all()
    # And with a horizon it is the fuel of H steps.
    assert policy_evaluation(world, always_left, horizon=7)[0] == -7.0


def test_a_loop_anywhere_blocks_policy_evaluation_even_off_the_start_path():
    world = figure1_world()
    mdp = world.to_mdp()
    policy = uniform_policy(mdp)
    corner = world.state_index((3, 3))
    policy[corner] = np.eye(4)[RIGHT]  # bumps into the east wall forever
    # (3,3) is reachable from every cell under this policy, so every cell can get stuck: the first one is named.
    with pytest.raises(ValueError, match=r"state \(0,0\) \(index 0\) the policy can loop forever"):
        policy_evaluation(mdp, policy)
    # Everyone walks up into the top row's terminals, (2,3) goes left into +4, (3,2) down into +5,
    # and only the corner (3,3) is stuck.
    only_corner = np.zeros((16, 4))
    only_corner[:, UP] = 1.0
    only_corner[world.state_index((2, 3))] = np.eye(4)[LEFT]
    only_corner[world.state_index((3, 2))] = np.eye(4)[3]
    only_corner[corner] = np.eye(4)[RIGHT]
    with pytest.raises(ValueError, match=r"from state \(3,3\) \(index 15\) the policy can loop forever: \(3,3\) --→--> \(3,3\)"):
        policy_evaluation(mdp, only_corner)


def test_iterative_evaluation_of_a_looping_policy_stops_without_converging():
    world = figure1_world()
    always_left = deterministic_policy(world, [LEFT] * 16)
    result = iterative_policy_evaluation(world, always_left, max_sweeps=50)
    assert not result.converged and result.sweeps == 50
    assert result.values[0] == -50.0
    with pytest.raises(ValueError, match="max_sweeps must be at least 1, got 0"):
        iterative_policy_evaluation(world, always_left, max_sweeps=0)


def test_policy_evaluation_rejects_bad_input():
    world = figure1_world()
    with pytest.raises(ValueError, match=r"row of state \(0,0\) \(index 0\) sums to 0\.5"):
        policy_evaluation(world, np.full((16, 4), 0.125))
    with pytest.raises(ValueError, match="horizon must be non-negative, got -1"):
        policy_evaluation(world, uniform_policy(world), horizon=-1)
    with pytest.raises(TypeError, match="horizon must be an integer or None, got 2.0"):
        policy_evaluation(world, uniform_policy(world), horizon=2.0)


# ------------------------------------------------------------------ value iteration
def test_value_iteration_on_figure1_walks_a_shortest_path_to_plus_5():
    world = figure1_world()
    result = value_iteration(world)
    assert result.converged
    start = world.state_index((0, 0))
    assert result.values[start] == pytest.approx(2.0, abs=1e-12)
    path = follow_greedy(world, result)
    assert path[-1] == (3, 1) and len(path) - 1 == 4
    # every step of the greedy path moves one cell closer (Manhattan) to the +5
    distances = [abs(3 - x) + abs(1 - y) for x, y in path]
    assert distances == [4, 3, 2, 1, 0]
    assert optimal_return(world) == pytest.approx(2.0, abs=1e-12)


def test_value_iteration_on_figure1_with_gamma_099_also_goes_to_plus_5():
    gamma = 0.99
    world = figure1_world(gamma=gamma)
    result = value_iteration(world)
    path = follow_greedy(world, result)
    assert path[-1] == (3, 1) and len(path) - 1 == 4
    assert result.values[world.state_index((0, 0))] == pytest.approx(-1 - gamma - gamma**2 + 5 * gamma**3, abs=1e-12)


def test_every_cell_of_figure1_has_the_value_of_its_best_terminal():
    # V*(cell) = max over terminals of (reward - (distance - 1)), with distance the number of moves to it.
    world = figure1_world()
    values = value_iteration(world).values
    best = {}
    for goal, reward in world.terminal_cells.items():
        for cell, d in shortest_distance(world, goal).items():
            if cell != goal:
                best[cell] = max(best.get(cell, -np.inf), reward - (d - 1))
    for cell, value in best.items():
        assert values[world.state_index(cell)] == pytest.approx(value, abs=1e-12), cell


@pytest.mark.parametrize("gamma", [1.0, 0.99])
def test_plus_4_is_a_strictly_worse_goal_than_plus_5_from_the_start(gamma):
    with_goal = value_iteration(figure1_world(gamma=gamma)).values[0]
    # The same world with the +5 removed: the best the agent can then do is the +4 (or the -1).
    layout = tuple(row.replace("G", ".") for row in FIGURE1_LAYOUT)
    without = GridWorld(layout, FIGURE1_REWARDS, gamma=gamma)
    result = value_iteration(without)
    assert follow_greedy(without, result)[-1] == (1, 3)  # it heads for the +4 ...
    assert result.values[0] < with_goal - 0.5  # ... which is worth strictly less
    if gamma == 1.0:
        assert (with_goal, result.values[0]) == pytest.approx((2.0, 1.0))


def test_plus_4_at_0_3_would_tie_at_gamma_1_and_win_at_gamma_099():
    # Why the world puts the +4 at (1, 3): at (0, 3) it would be as good as the +5 (see figure1_world's docstring).
    layout = ("F...", "....", "...G", "S...")
    tie = value_iteration(GridWorld(layout, FIGURE1_REWARDS, gamma=1.0)).action_values[0]
    assert tie[UP] == pytest.approx(tie[RIGHT])
    discounted = value_iteration(GridWorld(layout, FIGURE1_REWARDS, gamma=0.99)).action_values[0]
    assert discounted[UP] > discounted[RIGHT]


def test_value_iteration_satisfies_the_bellman_optimality_equation_on_slippery_worlds():
    for world in (slippery_world(), slippery_world(gamma=0.9), maze_world(slip=0.1, gamma=0.95)):
        mdp = world.to_mdp()
        result = value_iteration(mdp, tol=1e-12)
        q = q_from_v(mdp, result.values)
        np.testing.assert_allclose(result.values, q.max(axis=1), atol=1e-9)
        np.testing.assert_allclose(result.action_values, q, atol=1e-9)
        # the greedy policy achieves V*, and V* beats other policies
        np.testing.assert_allclose(policy_evaluation(mdp, result.policy), result.values, atol=1e-8)
        for seed in range(3):
            assert (policy_evaluation(mdp, random_policy(mdp, seed)) <= result.values + 1e-9).all()


def test_maze_optimum_is_the_shortest_path():
    world = maze_world()
    result = value_iteration(world)
    distance = shortest_distance(world, (7, 7))
    d = distance[world.start]
    assert result.values[world.state_index(world.start)] == pytest.approx(10 - (d - 1))
    path = follow_greedy(world, result)
    assert path[-1] == (7, 7) and len(path) - 1 == d


def test_value_iteration_history_and_deltas():
    mdp = figure1_world(gamma=0.9).to_mdp()
    result = value_iteration(mdp)
    np.testing.assert_array_equal(result.history[0], 0.0)
    np.testing.assert_array_equal(result.history[-1], result.values)
    np.testing.assert_allclose(result.deltas, np.abs(np.diff(result.history, axis=0)).max(axis=1))
    # a gamma-contraction: the change never grows from one sweep to the next
    assert np.all(np.diff(result.deltas) <= 1e-12)
    assert result.greedy_actions.shape == (16,)
    np.testing.assert_array_equal(result.policy[mdp.terminal], 0.25)


def test_value_iteration_without_a_fixed_point_raises():
    paid_to_wander = GridWorld(("S.",), {}, step_cost=1.0)  # +1 forever, gamma = 1: values grow without bound
    with pytest.raises(ValueError, match=r"did not converge in 50 sweeps \(last change 1 > tol = 1e-10\)"):
        value_iteration(paid_to_wander, max_sweeps=50)
    with pytest.raises(ValueError, match="max_sweeps must be at least 1, got 0"):
        value_iteration(figure1_world(), max_sweeps=0)
    assert value_iteration(GridWorld(("S.",), {}, step_cost=1.0, gamma=0.5)).values == pytest.approx([2.0, 2.0])


def test_greedy_policy_breaks_ties_toward_the_lower_action():
    q = np.array([[1.0, 3.0, 3.0, 0.0], [5.0, 5.0, 5.0, 5.0], [0.0, 0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(greedy_policy(q), [[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    np.testing.assert_array_equal(greedy_policy(q, terminal=[False, True, False])[1], 0.25)
    assert greedy_policy(np.array([[1.0, 1.0 + 1e-12]]))[0, 0] == 1.0  # within atol counts as a tie


def test_epsilon_greedy_values_lie_between_uniform_and_optimal():
    mdp = corridor_world(5, step_cost=-1.0, reward=3.0).to_mdp()
    optimum = value_iteration(mdp).policy
    values = [policy_evaluation(mdp, epsilon_greedy(optimum, e))[0] for e in (0.0, 0.3, 0.7, 1.0)]
    assert values == sorted(values, reverse=True)
    assert values[0] == pytest.approx(3.0 - 3.0)
