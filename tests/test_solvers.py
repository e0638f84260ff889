"""Tests of reinforce_edu.solvers: policy iteration, modified policy iteration and value iteration.

Answers only (never times): the same V* and policies from every method, V* against policy_evaluation of the
policy found, the stated bound, gamma = 1 on episodic worlds, gamma = 0.999, the tie-break, dense against sparse.
"""

from __future__ import annotations

import copy
from collections import deque

import numpy as np
import pytest
import scipy.sparse as sp
from helpers import random_mdp, random_policy

from reinforce_edu import solver_kernel, solvers
from reinforce_edu.gridworld import (
    FIGURE1_LAYOUT,
    FIGURE1_REWARDS,
    RIGHT,
    UP,
    GridWorld,
    corridor_world,
    figure1_world,
    maze_world,
    open_grid_world,
    slippery_world,
)
from reinforce_edu.mdp import TabularMDP
from reinforce_edu.policies import deterministic_policy
from reinforce_edu.solvers import METHODS, optimal_return, solve, value_iteration
from reinforce_edu.values import check_terminates, greedy_policy, policy_evaluation, q_from_v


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


def dense_random_mdp(n_states, n_actions, gamma, seed=0):
    """Every next state possible, no terminals: the benchmark's random MDP."""
    rng = np.random.default_rng(seed)
    transitions = rng.random((n_states, n_actions, n_states))
    transitions /= transitions.sum(axis=2, keepdims=True)
    rewards = rng.random((n_states, n_actions))
    return TabularMDP(transitions, rewards, gamma, np.full(n_states, 1.0 / n_states), np.zeros(n_states, bool))


def open_grid(size, slip=0.2, gamma=0.99):
    rows = ["." * size for _ in range(size)]
    rows[0] = "." * (size - 1) + "G"
    rows[-1] = "S" + "." * (size - 1)
    return GridWorld(tuple(rows), {"G": 10.0}, step_cost=-1.0, slip=slip, gamma=gamma)


WORLDS = {
    "figure1": lambda: figure1_world(),
    "figure1 gamma 0.9": lambda: figure1_world(gamma=0.9),
    "slippery": lambda: slippery_world(),
    "slippery gamma 0.9": lambda: slippery_world(gamma=0.9),
    "maze slip 0.1 gamma 0.95": lambda: maze_world(slip=0.1, gamma=0.95),
    "maze": lambda: maze_world(),
    "free figure1 (no step cost)": lambda: GridWorld(FIGURE1_LAYOUT, FIGURE1_REWARDS, step_cost=0.0),
    "open grid 12x12": lambda: open_grid(12),
    "random mdp gamma 0.7": lambda: random_mdp(3, 7, 3, 0.7),
    "random mdp gamma 1": lambda: random_mdp(4, 6, 2, 1.0),
    "random mdp gamma 0": lambda: random_mdp(5, 6, 3, 0.0),
    "dense gamma 0.99": lambda: dense_random_mdp(30, 3, 0.99),
}


# ------------------------------------------------------------------ every method, the same answer
@pytest.mark.parametrize("name", WORLDS)
def test_every_method_finds_the_same_optimum_and_the_policy_achieves_it(name):
    world = WORLDS[name]()
    mdp = world if isinstance(world, TabularMDP) else world.to_mdp()
    results = {method: solve(mdp, method, epsilon=1e-11, max_iterations=10**6) for method in METHODS}
    exact = results["policy_iteration"]
    # with gamma = 1 the sweeping methods' stopping rule bounds no error: a looser check for them
    tolerance = 1e-9 if mdp.gamma < 1 else 1e-7 * max(1.0, float(np.max(np.abs(exact.values))))
    for method, result in results.items():
        assert result.method == method and result.converged
        np.testing.assert_allclose(result.values, exact.values, atol=tolerance, rtol=0)
        np.testing.assert_array_equal(result.values[mdp.terminal], 0.0)
        # the Bellman optimality equation, and Q* is one backup of V*
        np.testing.assert_allclose(result.action_values, q_from_v(mdp, result.values), atol=1e-12)
        np.testing.assert_allclose(result.values[~mdp.terminal], result.action_values[~mdp.terminal].max(axis=1),
                                   atol=tolerance)
        # the greedy policy achieves V* (policy_evaluation is an independent linear solve)
        np.testing.assert_allclose(policy_evaluation(mdp, result.policy), exact.values, atol=1e-8)
        np.testing.assert_array_equal(result.policy, exact.policy)
        np.testing.assert_array_equal(result.policy[mdp.terminal], 1.0 / mdp.n_actions)
        assert set(np.unique(result.policy[~mdp.terminal])) <= {0.0, 1.0}
        assert result.history is None
    for seed in range(3):  # V* beats other policies
        policy = random_policy(mdp, seed)
        if mdp.gamma == 1.0:
            check_terminates(mdp, policy, "test")
        assert (policy_evaluation(mdp, policy) <= exact.values + 1e-9).all()


def test_policy_iteration_beats_every_deterministic_policy_of_a_small_mdp():
    mdp = random_mdp(7, 4, 3, 0.9)
    best = solve(mdp)
    live = np.flatnonzero(~mdp.terminal)
    for code in range(3 ** len(live)):
        actions = np.zeros(mdp.n_states, dtype=int)
        for i, s in enumerate(live):
            actions[s] = (code // 3**i) % 3
        assert (policy_evaluation(mdp, deterministic_policy(mdp, actions)) <= best.values + 1e-12).all()


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
@pytest.mark.parametrize("epsilon", [1e-2, 1e-5, 1e-9])
def test_value_iteration_and_modified_policy_iteration_keep_their_bound(gamma, epsilon):
    for mdp in (random_mdp(11, 8, 3, gamma), dense_random_mdp(20, 3, gamma, seed=2), open_grid(6, gamma=gamma)):
        mdp = mdp if isinstance(mdp, TabularMDP) else mdp.to_mdp()
        exact = solve(mdp).values
        for method in ("value_iteration", "modified_policy_iteration"):
            result = solve(mdp, method, epsilon=epsilon)
            assert result.bound <= epsilon
            assert np.max(np.abs(result.values - exact)) <= result.bound + 1e-12


def test_gamma_0999_is_solved_by_every_method():
    # 400 states x 4 actions at gamma = 0.999: value iteration used to stop after 10,000 sweeps unconverged.
    mdp = dense_random_mdp(400, 4, 0.999, seed=1)
    exact = solve(mdp)
    assert exact.bound <= 1e-9 * np.max(np.abs(exact.values))
    for method in ("value_iteration", "modified_policy_iteration"):
        result = solve(mdp, method, epsilon=1e-8)
        assert result.converged and result.bound <= 1e-8
        assert np.max(np.abs(result.values - exact.values)) <= 1e-8
        np.testing.assert_array_equal(result.policy, exact.policy)
    np.testing.assert_allclose(policy_evaluation(mdp, exact.policy), exact.values, rtol=1e-10)


def test_policy_iteration_is_exact_and_counts_its_evaluations():
    result = solve(figure1_world(gamma=0.9))
    assert result.bound == pytest.approx(0.0, abs=1e-12) and result.iterations == len(result.deltas) >= 1
    history = solve(figure1_world(gamma=0.9), keep_history=True).history
    assert history.shape == (result.iterations + 1, 16)
    np.testing.assert_array_equal(history[-1], result.values)


def test_gamma_1_bound_is_not_a_number_for_the_sweeping_methods():
    for method in ("value_iteration", "modified_policy_iteration"):
        assert np.isnan(solve(figure1_world(), method).bound)
    assert solve(figure1_world()).bound == 0.0


# ------------------------------------------------------------------ gamma = 1: loops
def test_gamma_1_with_a_loop_that_pays_gives_the_termination_error():
    paid_to_wander = GridWorld(("S.G",), {"G": 1.0}, step_cost=1.0)  # +1 per step for ever beats the goal
    with pytest.raises(ValueError, match="needs every episode to end with probability 1.*loop forever"):
        solve(paid_to_wander)
    with pytest.raises(ValueError, match="did not converge in 40 sweeps"):
        solve(paid_to_wander, "value_iteration", max_iterations=40)
    with pytest.raises(ValueError, match=r"did not converge in 40 iterations \(last change 21 > epsilon"):
        solve(paid_to_wander, "modified_policy_iteration", max_iterations=40)
    no_exit = GridWorld(("S.",), {}, step_cost=-1.0)  # no terminal at all
    with pytest.raises(ValueError, match="needs every episode to end with probability 1"):
        solve(no_exit)


# ------------------------------------------------------------------ the tie-break
def test_ties_break_toward_ending_soonest_with_gamma_1_and_no_step_cost():
    free = GridWorld(FIGURE1_LAYOUT, FIGURE1_REWARDS, step_cost=0.0)  # every way to the +5 is worth 5
    for method in METHODS:
        result = solve(free, method)
        path = follow_greedy(free, result)
        assert path[-1] == (3, 1) and len(path) - 1 == 4  # the shortest way, not a bump for ever


def expected_steps_reference(mdp, allowed, sweeps=20_000):
    """Fewest expected steps to a terminal using only ``allowed`` actions: plain value iteration (test-side)."""
    steps = np.zeros(mdp.n_states)
    for _ in range(sweeps):
        per_action = np.where(allowed, 1.0 + mdp.transitions @ steps, np.inf)
        steps = np.where(mdp.terminal, 0.0, np.minimum(per_action.min(axis=1), 1e6))
    return np.where(allowed, 1.0 + mdp.transitions @ steps, np.inf)


def test_the_tie_break_takes_the_fewest_expected_steps_on_a_slippery_world():
    world = GridWorld(FIGURE1_LAYOUT, {"G": 5.0, "F": 5.0, "P": 5.0}, step_cost=0.0, slip=0.2)
    mdp = world.to_mdp()
    result = solve(mdp)
    best = result.action_values >= result.action_values.max(axis=1, keepdims=True) - 1e-9
    assert (best.sum(axis=1)[~mdp.terminal] > 1).any()  # there are ties to break
    steps = expected_steps_reference(mdp, best)
    chosen = steps[np.arange(mdp.n_states), result.greedy_actions]
    live = ~mdp.terminal
    np.testing.assert_allclose(chosen[live], steps.min(axis=1)[live], rtol=1e-9)
    check_terminates(mdp, result.policy, "the tie-broken policy")


def test_without_terminals_the_tie_break_is_the_first_best_action():
    mdp = TabularMDP(np.full((3, 2, 3), 1 / 3), np.zeros((3, 2)), 0.9, np.full(3, 1 / 3), np.zeros(3, bool))
    for method in METHODS:
        np.testing.assert_array_equal(solve(mdp, method).greedy_actions, 0)
    dense = dense_random_mdp(15, 3, 0.9)
    result = solve(dense)
    np.testing.assert_array_equal(result.policy, greedy_policy(result.action_values))


# ------------------------------------------------------------------ dense and sparse, the same numbers
def test_dense_and_sparse_forms_and_both_kernels_give_the_same_answers(monkeypatch):
    for world in (slippery_world(gamma=0.95), maze_world(slip=0.1), random_mdp(2, 8, 3, 0.8)):
        dense = world if isinstance(world, TabularMDP) else world.to_mdp()
        dense = TabularMDP(dense.transitions, dense.rewards, dense.gamma, dense.initial, dense.terminal)
        sparse = TabularMDP.from_sparse(
            sp.csr_array(dense.transitions.reshape(-1, dense.n_states)), dense.expected_rewards, dense.gamma,
            dense.initial, dense.terminal,
        )
        answers = []
        for fraction in (0.0, 2.0):  # every MDP through the dense kernel, then through the sparse one
            monkeypatch.setattr(solver_kernel, "DENSE_FRACTION", fraction)
            for mdp in (dense, sparse):
                mdp = copy.deepcopy(mdp)  # a fresh cache: the kernel is built (and kept) on the first solve
                answers += [solve(mdp, method, epsilon=1e-11) for method in METHODS]
                assert solver_kernel.kernel_of(mdp).dense == (fraction == 0.0)
        for result in answers[1:]:
            np.testing.assert_allclose(result.values, answers[0].values, atol=1e-9)
            np.testing.assert_array_equal(result.policy, answers[0].policy)


def test_a_second_solve_reuses_the_kernel_and_gives_the_same_answers():
    mdp = open_grid(10).to_mdp()  # sparse: its kernel is kept
    first = [solve(mdp, method, epsilon=1e-11) for method in METHODS]
    kernel = solver_kernel.kernel_of(mdp)
    again = [solve(mdp, method, epsilon=1e-11) for method in METHODS]
    assert solver_kernel.kernel_of(mdp) is kernel
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a.values, b.values)
        np.testing.assert_array_equal(a.policy, b.policy)
        np.testing.assert_array_equal(a.action_values, b.action_values)


def test_a_grid_of_2500_states_is_solved_in_its_sparse_form():
    mdp = open_grid(50).to_mdp()
    assert mdp.is_sparse
    exact = solve(mdp)
    mpi = solve(mdp, "modified_policy_iteration", epsilon=1e-8)
    assert np.max(np.abs(mpi.values - exact.values)) <= 1e-8
    assert mdp.is_sparse  # no dense (S, A, S) array was built
    # the start is 98 moves from the goal; with slip the optimum is a little worse than the straight walk
    start = mdp.initial.argmax()
    walk = -sum(0.99**t for t in range(97)) + 10 * 0.99**97
    assert -100 < exact.values[start] < walk


# ------------------------------------------------------------------ input checks
def test_solve_rejects_bad_arguments():
    with pytest.raises(ValueError, match="method"):
        solve(figure1_world(), "simplex")
    with pytest.raises(ValueError, match="epsilon must be positive, got 0.0"):
        solve(figure1_world(), "value_iteration", epsilon=0)
    with pytest.raises(ValueError, match="epsilon must be finite, got inf"):
        solve(figure1_world(), "value_iteration", epsilon=float("inf"))
    with pytest.raises(ValueError, match="max_iterations must be a positive integer, got 0"):
        solve(figure1_world(), max_iterations=0)
    with pytest.raises(TypeError, match="max_iterations must be a positive integer, got 2.5"):
        solve(figure1_world(), max_iterations=2.5)
    with pytest.raises(ValueError, match="evaluation_sweeps"):
        solve(figure1_world(), "modified_policy_iteration", evaluation_sweeps=0)
    with pytest.raises(TypeError):
        solve("figure1")


# ------------------------------------------------------------------ value iteration (moved from test_values.py)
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
    assert value_iteration(mdp).history is None  # kept only when asked for
    result = value_iteration(mdp, keep_history=True)
    np.testing.assert_array_equal(result.history[0], 0.0)
    # the last sweep, moved by the span rule's midpoint shift (one constant on the live states; 0 on terminals)
    shift = result.values - result.history[-1]
    live = ~mdp.terminal
    np.testing.assert_allclose(shift[live], shift[live][0], atol=1e-15)
    np.testing.assert_array_equal(shift[mdp.terminal], 0.0)
    np.testing.assert_allclose(result.deltas, np.abs(np.diff(result.history, axis=0)).max(axis=1))
    # a gamma-contraction: the change never grows from one sweep to the next
    assert np.all(np.diff(result.deltas) <= 1e-12)
    assert result.greedy_actions.shape == (16,)
    np.testing.assert_array_equal(result.policy[mdp.terminal], 0.25)
    undiscounted = value_iteration(figure1_world(), keep_history=True)  # gamma = 1: no shift
    np.testing.assert_array_equal(undiscounted.history[-1], undiscounted.values)
    assert undiscounted.sweeps == 5 and undiscounted.deltas[-1] == 0.0


def test_value_iteration_without_a_fixed_point_raises():
    paid_to_wander = GridWorld(("S.",), {}, step_cost=1.0)  # +1 forever, gamma = 1: values grow without bound
    with pytest.raises(ValueError, match=r"did not converge in 50 sweeps \(last change 1 > tol = 1e-10\)"):
        value_iteration(paid_to_wander, max_sweeps=50)
    with pytest.raises(ValueError, match="max_sweeps must be a positive integer, got 0"):
        value_iteration(figure1_world(), max_sweeps=0)
    assert value_iteration(GridWorld(("S.",), {}, step_cost=1.0, gamma=0.5)).values == pytest.approx([2.0, 2.0])


def test_optimal_return_is_the_start_average_of_v_star():
    world = corridor_world(5, step_cost=-1.0, reward=3.0)
    assert optimal_return(world) == pytest.approx(3.0 - 3.0)
    mdp = random_mdp(9, 6, 3, 0.9)
    assert optimal_return(mdp) == pytest.approx(float(mdp.initial @ solve(mdp, "value_iteration").values), abs=1e-9)


# ------------------------------------------------ modified policy iteration: partial evaluations that stop early
@pytest.mark.parametrize("dense", [True, False])
def test_a_partial_evaluation_stops_at_the_first_checked_sweep_whose_span_is_small_enough(dense):
    """sweep_policy with span_stop equals plain sweeps up to the first power-of-two sweep whose change has a span
    <= span_stop (terminals counted with change 0), and stops there; without span_stop it runs every sweep."""
    mdp = random_mdp(3, n_states=30, gamma=0.9) if dense else open_grid_world(10, gamma=0.9).to_mdp()
    kernel = solver_kernel.Kernel(mdp)
    assert kernel.dense == dense
    actions = np.zeros(kernel.n_live, dtype=np.intp)
    operator = kernel.policy_operator(actions)
    start = np.zeros(kernel.n_live)
    iterates, values = [start], start
    for _ in range(20):
        values = kernel.sweep_policy(operator, values, 1)
        iterates.append(values)
    spans = []
    for k in range(1, 21):
        change = iterates[k] - iterates[k - 1]
        high, low = change.max(), change.min()
        if kernel.has_terminals:
            high, low = max(high, 0.0), min(low, 0.0)
        spans.append(high - low)
    for stop in (spans[0] * 1.01, spans[1] * 1.01, spans[2] * 1.01, spans[3] * 1.01, spans[5] * 1.01, spans[7], 0.0):
        checked = [k for k in (1, 2, 4, 8, 16) if spans[k - 1] <= stop]
        expected_sweeps = checked[0] if checked else 20
        got = kernel.sweep_policy(operator, start, 20, stop, kernel.has_terminals)
        np.testing.assert_allclose(got, iterates[expected_sweeps], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(kernel.sweep_policy(operator, start, 20), iterates[20], rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.95, 0.999])
def test_modified_policy_iteration_with_early_stops_still_meets_its_bound(gamma):
    for seed in range(3):
        mdp = random_mdp(seed, n_states=25, gamma=gamma)
        exact = solve(mdp, "policy_iteration").values
        epsilon = 1e-10 * max(1.0, np.max(np.abs(exact)))  # above the roundoff floor at gamma = 0.999
        result = solve(mdp, "modified_policy_iteration", epsilon=epsilon)
        assert result.bound <= epsilon
        assert np.max(np.abs(result.values - exact)) <= epsilon * (1 + 1e-6)


# ------------------------------------------------ policy iteration: dense evaluations by sweeps, with their error
def dense_mdp(n_states: int, gamma: float, seed: int = 0, slow: bool = False) -> TabularMDP:
    """Every next state possible (fast mixing), or, with ``slow``, a ring that almost always moves one state on."""
    rng = np.random.default_rng(seed)
    transitions = rng.random((n_states, 3, n_states))
    if slow:
        transitions *= 1e-6
        for s in range(n_states):
            transitions[s, :, (s + 1) % n_states] = 1.0
    transitions /= transitions.sum(axis=2, keepdims=True)
    rewards = rng.random((n_states, 3)) * 10
    return TabularMDP(transitions, rewards, gamma, np.full(n_states, 1 / n_states), np.zeros(n_states, bool))


@pytest.mark.parametrize("gamma", [0.5, 0.95, 0.999])
def test_a_dense_evaluation_by_sweeps_is_within_its_error_of_the_exact_solve(gamma):
    kernel = solver_kernel.Kernel(dense_mdp(120, gamma))
    assert kernel.dense and kernel.n_live >= solvers.SWEEP_EVALUATION_STATES
    for seed in range(3):
        actions = np.random.default_rng(seed).integers(0, 3, kernel.n_live)
        rhs = kernel.policy_rewards(actions)
        exact = kernel.solve(actions, rhs)
        found = solvers._evaluate_by_sweeps(kernel, actions, rhs, None)
        assert found is not None  # every next state possible: the sweeps reach their floor fast
        values, error = found
        assert 0.0 <= error <= 64 * np.finfo(float).eps * np.max(np.abs(values)) * max(1.0, gamma / (1 - gamma)) * 1.01
        assert np.max(np.abs(values - exact)) <= error + 1e-12 * np.max(np.abs(exact))
        assert solvers._evaluate(kernel, actions)[1] == error


def test_a_slowly_mixing_dense_policy_is_solved_exactly_instead():
    mdp = dense_mdp(100, 0.99, slow=True)
    kernel = solver_kernel.Kernel(mdp)
    actions = np.zeros(kernel.n_live, dtype=np.intp)
    rhs = kernel.policy_rewards(actions)
    assert solvers._evaluate_by_sweeps(kernel, actions, rhs, None) is None  # the span shrinks about 1% a sweep
    values, error = solvers._evaluate(kernel, actions)
    assert error == 0.0 and np.array_equal(values, kernel.solve(actions, rhs))


@pytest.mark.parametrize("slow", [False, True])
def test_policy_iteration_on_dense_mdps_agrees_with_value_iteration_and_states_its_error(slow):
    for gamma in (0.9, 0.999):
        mdp = dense_mdp(90, gamma, seed=4, slow=slow)
        exact = solve(mdp, "policy_iteration")
        swept = solve(mdp, "value_iteration", epsilon=1e-9 * np.max(np.abs(exact.values)), max_iterations=100_000)
        assert np.max(np.abs(exact.values - swept.values)) <= exact.bound + swept.bound + 1e-12
        assert exact.bound <= 1e-10 * np.max(np.abs(exact.values))
        assert np.array_equal(exact.greedy_actions, swept.greedy_actions)
