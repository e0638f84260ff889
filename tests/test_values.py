"""Tests of reinforce_edu.values: V, Q, the Bellman backup, policy evaluation and value iteration."""

from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.sparse as sp
import torch
from helpers import random_mdp, random_policy
from hypothesis import assume, given, settings

from reinforce_edu.gridworld import (
    LEFT,
    RIGHT,
    UP,
    GridWorld,
    corridor_world,
    figure1_world,
    maze_world,
    slippery_world,
)
from reinforce_edu.mdp import TabularMDP
from reinforce_edu.objective import expected_return
from reinforce_edu.occupancy import expected_visits
from reinforce_edu.policies import deterministic_policy, epsilon_greedy, uniform_policy
from reinforce_edu.sampling import sample_trajectory
from reinforce_edu.solvers import value_iteration
from reinforce_edu.strategies import grid_worlds
from reinforce_edu.values import (
    action_values,
    bellman_backup,
    bellman_operator,
    check_terminates,
    greedy_actions,
    greedy_policy,
    iterative_policy_evaluation,
    policy_evaluation,
    q_from_v,
    solvable_states,
    solve_policy_system,
    v_from_q,
)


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
    loop = r"from state \(0,0\) \(index 0\) the policy can loop forever: \(0,0\) --←--> \(0,0\)"
    with pytest.raises(ValueError, match=loop):
        policy_evaluation(world, always_left)
    with pytest.raises(ValueError, match=r"^policy_evaluation with gamma = 1 and no horizon needs every episode"):
        policy_evaluation(world, always_left)  # the first sentence chapter 4 prints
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
    loop = r"from state \(3,3\) \(index 15\) the policy can loop forever: \(3,3\) --→--> \(3,3\)"
    with pytest.raises(ValueError, match=loop):
        policy_evaluation(mdp, only_corner)


def test_iterative_evaluation_of_a_looping_policy_stops_without_converging():
    world = figure1_world()
    always_left = deterministic_policy(world, [LEFT] * 16)
    result = iterative_policy_evaluation(world, always_left, max_sweeps=50)
    assert not result.converged and result.sweeps == 50
    assert result.values[0] == -50.0
    with pytest.raises(ValueError, match="max_sweeps must be a positive integer, got 0"):
        iterative_policy_evaluation(world, always_left, max_sweeps=0)


def test_policy_evaluation_rejects_bad_input():
    world = figure1_world()
    with pytest.raises(ValueError, match=r"row of state \(0,0\) \(index 0\) sums to 0\.5"):
        policy_evaluation(world, np.full((16, 4), 0.125))
    with pytest.raises(ValueError, match="horizon must be non-negative, got -1"):
        policy_evaluation(world, uniform_policy(world), horizon=-1)
    with pytest.raises(TypeError, match="horizon must be an integer or None, got 2.0"):
        policy_evaluation(world, uniform_policy(world), horizon=2.0)


# ------------------------------------------------------------------ one solver: tensors, every step, chosen states
@pytest.mark.parametrize("horizon", [None, 0, 5])
def test_a_tensor_policy_gives_the_array_values_as_a_differentiable_tensor(horizon):
    mdp = slippery_world(gamma=0.9).to_mdp()
    policy = random_policy(mdp, seed=3)
    tensor = torch.tensor(policy, requires_grad=True)
    values = policy_evaluation(mdp, tensor, horizon)
    assert isinstance(values, torch.Tensor) and values.shape == (16,)
    np.testing.assert_allclose(values.detach().numpy(), policy_evaluation(mdp, policy, horizon), rtol=0, atol=1e-12)
    if horizon != 0:
        values.sum().backward()
        assert tensor.grad is not None and torch.isfinite(tensor.grad).all() and tensor.grad.abs().max() > 0


def test_a_tensor_policy_is_checked_like_an_array():
    world = figure1_world()
    bad = torch.tensor(uniform_policy(world))
    bad[2, 1] = float("nan")
    with pytest.raises(ValueError, match=r"policy\[2, 1\] = pi\(↑ \| \(2,0\)\) = nan"):
        policy_evaluation(world, bad)


def test_every_step_stacks_the_finite_horizon_values():
    mdp = slippery_world(gamma=0.9).to_mdp()
    policy = random_policy(mdp, seed=6)
    stack = policy_evaluation(mdp, policy, horizon=7, every_step=True)
    assert stack.shape == (8, 16)
    for h in range(8):
        np.testing.assert_array_equal(stack[h], policy_evaluation(mdp, policy, horizon=h))
    with pytest.raises(ValueError, match="every_step=True needs a finite horizon"):
        policy_evaluation(mdp, policy, every_step=True)


def test_states_restrict_the_solve_to_the_states_the_policy_reaches():
    world = figure1_world()
    path = {(0, 0): RIGHT, (1, 0): UP, (1, 1): RIGHT, (2, 1): RIGHT}
    actions = {world.state_index(c): a for c, a in path.items()}
    actions[world.state_index((3, 3))] = RIGHT  # bumps forever, but the walk never goes there
    policy = deterministic_policy(world, actions)
    reached = solvable_states(world, policy, "this test")
    np.testing.assert_array_equal(reached, sorted(world.state_index(c) for c in path))
    values = policy_evaluation(world, policy, states=reached)
    assert [values[world.state_index(c)] for c in path] == pytest.approx([2.0, 3.0, 4.0, 5.0])
    np.testing.assert_array_equal(np.delete(values, reached), 0.0)
    # on a policy that ends from everywhere, the restricted solve agrees with the full one where it solves
    mdp = random_mdp(2, gamma=1.0)
    full = policy_evaluation(mdp, random_policy(mdp, seed=2))
    some = solvable_states(mdp, random_policy(mdp, seed=2))
    restricted = policy_evaluation(mdp, random_policy(mdp, seed=2), states=some)
    np.testing.assert_allclose(restricted[some], full[some], atol=1e-12)


def test_the_one_termination_message():
    world = figure1_world()
    always_left = deterministic_policy(world, [LEFT] * 16)
    message = (
        "expected_visits without a horizon needs every episode to end with probability 1, but from state (0,0) "
        "(index 0) the policy can loop forever: (0,0) --←--> (0,0). Its value would be undefined or infinite. "
        "Pass a finite horizon=, use a policy that reaches a terminal state, or (where gamma = 1 requires it) "
        "use gamma < 1"
    )
    with pytest.raises(ValueError) as error:
        check_terminates(world, always_left, "expected_visits without a horizon")
    assert str(error.value) == message
    check_terminates(world, always_left, "unused", states=[world.state_index((3, 1))])  # a terminal: nothing loops
    with pytest.raises(ValueError, match=r"^x needs every episode.*from state \(1,0\) \(index 1\)"):
        check_terminates(world, always_left, "x", states=[1, 2])
    with pytest.raises(ValueError, match=r"^solvable needs every episode .* \(0,0\) --←--> \(0,0\)\."):
        solvable_states(world, always_left, "solvable")
    np.testing.assert_array_equal(solvable_states(world, always_left), [0])  # without `what`, no check


def test_solve_policy_system_solves_a_block_and_leaves_zeros_elsewhere():
    rng = np.random.default_rng(0)
    transition = 0.1 * rng.normal(size=(5, 5))
    rhs = rng.normal(size=5)
    states = np.array([0, 2, 3])
    for discount in (1.0, 0.5):
        block = np.eye(3) - discount * transition[np.ix_(states, states)]  # (I - gamma M)[states, states]
        for transpose in (False, True):
            x = solve_policy_system(transition, rhs, states, discount, transpose)
            np.testing.assert_allclose((block.T if transpose else block) @ x[states], rhs[states], atol=1e-12)
            np.testing.assert_array_equal(x[[1, 4]], 0.0)
            tensor = solve_policy_system(torch.tensor(transition), torch.tensor(rhs), states, discount, transpose)
            np.testing.assert_allclose(tensor.numpy(), x, atol=1e-12)
            for sparse_form in (sp.csr_array(transition), sp.csc_array(transition)):
                np.testing.assert_allclose(solve_policy_system(sparse_form, rhs, states, discount, transpose), x,
                                           rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(solve_policy_system(transition, rhs, np.array([], dtype=int)), 0.0)
    kept = transition.copy()
    solve_policy_system(transition, rhs)
    np.testing.assert_array_equal(transition, kept)  # not overwritten unless asked


def test_solve_policy_system_refuses_a_singular_block_and_a_bad_discount():
    loop = np.array([[1.0, 0.0], [0.0, 1.0]])  # two states that stay put: I - 1 * M is zero
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        solve_policy_system(loop, np.ones(2), discount=1.0)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        solve_policy_system(sp.csr_array(np.eye(200)), np.ones(200), discount=1.0)  # the sparse LU path
    with pytest.raises(ValueError, match=r"discount must lie in \[0, 1\], got 1.5"):
        solve_policy_system(loop, np.ones(2), discount=1.5)


def test_greedy_policy_without_a_model_breaks_ties_toward_the_lower_action():
    q = np.array([[1.0, 3.0, 3.0, 0.0], [5.0, 5.0, 5.0, 5.0], [0.0, 0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(greedy_policy(q), [[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    np.testing.assert_array_equal(greedy_policy(q, [False, True, False])[1], 0.25)  # a terminal mask
    assert greedy_policy(np.array([[1.0, 1.0 + 1e-12]]))[0, 0] == 1.0  # within atol counts as a tie


def g_to_s_corridor(length: int = 4, gamma: float = 1.0) -> GridWorld:
    """The review's corridor ``G..S``: the goal on the left, the start on the right, no step cost."""
    return GridWorld(("G" + "." * (length - 2) + "S",), {"G": 1.0}, step_cost=0.0, gamma=gamma)


def test_on_the_g_to_s_corridor_both_greedy_policies_walk_into_the_goal():
    """With gamma = 1 and no step cost every action of Q* is worth 1, bumping into the right border included;
    the one tie-break takes the fewest expected steps, so both greedy policies end with J = 1 (the first best
    action, pushing right, would never end)."""
    corridor = g_to_s_corridor()
    solved = value_iteration(corridor)
    np.testing.assert_array_equal(solved.action_values[1:], 1.0)  # every action ties
    from_q = greedy_policy(solved.action_values, corridor)
    np.testing.assert_array_equal(from_q, solved.policy)
    for policy in (from_q, solved.policy):
        assert expected_return(corridor, policy) == 1.0
        assert sample_trajectory(corridor, policy, rng=0).length == 3  # straight left
    np.testing.assert_array_equal(bellman_operator(corridor, solved.values)[1], [0, LEFT, LEFT, LEFT])
    with pytest.raises(ValueError, match="can loop forever"):  # what the rule's second key alone would do
        expected_return(corridor, greedy_policy(solved.action_values))


def test_the_tie_break_prefers_the_fewest_expected_steps_then_the_lowest_index():
    # 1 x 5 with goals at both ends and the start in the middle: left and right both take two steps.
    world = GridWorld(("G.S.G",), {"G": 1.0}, step_cost=0.0)
    actions = greedy_actions(world, value_iteration(world).action_values)
    assert actions.tolist() == [0, LEFT, RIGHT, RIGHT, 0]  # the middle: a tie in steps too, the lower index
    # Slippery (a slip bumps up or down and stays put): every action still ties at 1, and "left" takes
    # 1 / 0.8 = 1.25 expected steps a cell; no tied action of any cell is faster than the chosen one.
    world = GridWorld(("G..S",), {"G": 1.0}, step_cost=0.0, slip=0.2)
    mdp = world.to_mdp()
    q = value_iteration(world).action_values
    actions = greedy_actions(world, q)
    assert actions[1:].tolist() == [LEFT, LEFT, LEFT]
    policy = deterministic_policy(world, actions)
    steps = np.array([0.0] + [expected_visits(mdp.with_initial(s), policy).sum() for s in range(1, 4)])
    np.testing.assert_allclose(steps, [0.0, 1.25, 2.5, 3.75], rtol=1e-12)
    per_action = 1.0 + (mdp.transition_matrix @ steps).reshape(4, 4)
    assert (per_action[1:] >= steps[1:, None] - 1e-12).all()


@settings(max_examples=60, deadline=None)
@given(grid_worlds())
def test_greedy_policy_of_q_star_is_the_solvers_policy_on_every_drawn_grid(world):
    """Issue 20: ``greedy_policy(value_iteration(w).action_values, w) == value_iteration(w).policy``."""
    try:
        solved = value_iteration(world)
    except ValueError:  # gamma = 1 with no reachable end and a step cost: value iteration diverges, as it says
        assume(False)
    np.testing.assert_array_equal(greedy_policy(solved.action_values, world), solved.policy)
    backed_up, actions = bellman_operator(world, solved.values)
    np.testing.assert_array_equal(actions, solved.greedy_actions)
    np.testing.assert_allclose(backed_up, solved.values, atol=1e-9 * max(1.0, np.abs(solved.values).max()))


def test_bellman_operator_is_t_and_its_greedy_step_on_the_figure1_world():
    world = figure1_world()
    mdp = world.to_mdp()
    values = np.random.default_rng(3).normal(size=16)
    values[mdp.terminal] = 0.0
    backed_up, actions = bellman_operator(world, values)
    for s in range(16):  # (T V)(s) = max_a of the single-pair backup
        targets = [bellman_backup(world, values, s, a) for a in range(4)]
        assert backed_up[s] == pytest.approx(max(targets), abs=1e-12)
        if not mdp.terminal[s]:
            assert targets[actions[s]] == pytest.approx(max(targets), abs=1e-12)
    with pytest.raises(ValueError, match=r"values must have shape \(S,\) = \(16,\), got \(3,\)"):
        bellman_operator(world, np.zeros(3))
    with pytest.raises(ValueError, match=r"action_values must have shape \(S, A\) = \(16, 4\), got \(16,\)"):
        greedy_actions(world, np.zeros(16))


def test_epsilon_greedy_values_lie_between_uniform_and_optimal():
    mdp = corridor_world(5, step_cost=-1.0, reward=3.0).to_mdp()
    optimum = value_iteration(mdp).policy
    values = [policy_evaluation(mdp, epsilon_greedy(optimum, e))[0] for e in (0.0, 0.3, 0.7, 1.0)]
    assert values == sorted(values, reverse=True)
    assert values[0] == pytest.approx(3.0 - 3.0)
