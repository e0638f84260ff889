"""Tests of reinforce_edu.policy_models: the torch policies and their exact (S, A) tables."""

import numpy as np
import pytest
import torch

from reinforce_edu import (
    expected_return,
    expected_return_gradient,
    figure1_world,
    maze_world,
    softmax_policy,
    value_iteration,
)
from reinforce_edu.gridworld import RIGHT, UP, open_grid_world
from reinforce_edu.policy_models import (
    DTYPE,
    PolicyNetwork,
    TabularSoftmaxPolicy,
    greedy_path,
    make_generator,
    make_policy,
    state_features,
)


@pytest.fixture
def world():
    return figure1_world()


@pytest.mark.parametrize("kind", ["network", "tabular"])
def test_table_is_a_policy_array(world, kind):
    policy = make_policy(world, kind, seed=3)
    table = policy.table()
    assert table.shape == (16, 4)
    assert table.dtype == np.float64
    np.testing.assert_allclose(table.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    world.to_mdp().check_policy(table)
    assert expected_return(world, table) < 0  # a random policy pays more fuel than it earns


@pytest.mark.parametrize("kind", ["network", "tabular"])
def test_probs_log_prob_and_table_agree(world, kind):
    policy = make_policy(world, kind, seed=1)
    if kind == "tabular":
        with torch.no_grad():
            policy.theta.normal_(0.0, 1.0, generator=make_generator(7))
    table = policy.table()
    states = np.array([[0, 5, 9], [3, 3, 14]])
    actions = np.array([[1, 0, 3], [2, 2, 0]])
    np.testing.assert_allclose(policy.probs(states).detach().numpy(), table[states], rtol=1e-12)
    np.testing.assert_allclose(policy.log_prob(states, actions).detach().numpy(), np.log(table[states, actions]),
                               rtol=1e-12)
    np.testing.assert_allclose(policy.probs(5).detach().numpy(), table[5], rtol=1e-12)
    entropy = -(table * np.log(table)).sum(axis=1)
    np.testing.assert_allclose(policy.entropy(np.arange(16)).detach().numpy(), entropy, rtol=1e-12)
    assert policy.logits(states).dtype == DTYPE


def test_tabular_policy_is_the_softmax_of_its_logits_table(world):
    policy = TabularSoftmaxPolicy(world)
    np.testing.assert_allclose(policy.table(), 0.25)  # zero logits: the uniform policy
    policy = TabularSoftmaxPolicy(world, init_std=1.0, seed=4)
    np.testing.assert_allclose(policy.table(), softmax_policy(policy.theta.detach().numpy()), rtol=1e-12)
    assert TabularSoftmaxPolicy(16, 4).table().shape == (16, 4)


def test_log_prob_gradient_is_onehot_minus_pi(world):
    """d log softmax(theta_s)_a / d theta_s = onehot(a) - pi(.|s): the chapter 12 identity, through torch."""
    policy = TabularSoftmaxPolicy(world, init_std=0.5, seed=2)
    policy.log_prob(6, 2).backward()
    expected = np.zeros((16, 4))
    expected[6] = -policy.table()[6]
    expected[6, 2] += 1.0
    np.testing.assert_allclose(policy.theta.grad.numpy(), expected, rtol=1e-12, atol=1e-15)


def test_autograd_through_the_table_is_the_exact_policy_gradient(world):
    """probs() is differentiable: autograd of the exact J through it equals the core's exact gradient."""
    mdp = world.to_mdp().with_gamma(0.99)
    policy = TabularSoftmaxPolicy(world, init_std=0.3, seed=5)
    value = expected_return(mdp, policy.probs(torch.arange(16)))
    value.backward()
    exact = expected_return_gradient(mdp, policy.theta.detach().numpy())
    np.testing.assert_allclose(policy.theta.grad.numpy(), exact.numpy(), rtol=1e-9, atol=1e-12)


def test_network_is_seeded_and_leaves_global_rng_alone(world):
    before = torch.random.get_rng_state()
    first, again, other = PolicyNetwork(world, seed=11), PolicyNetwork(world, seed=11), PolicyNetwork(world, seed=12)
    assert torch.equal(torch.random.get_rng_state(), before)
    np.testing.assert_array_equal(first.table(), again.table())
    assert not np.allclose(first.table(), other.table())
    generator = torch.Generator().manual_seed(11)
    np.testing.assert_array_equal(PolicyNetwork(world, seed=generator).table(), first.table())


def test_network_shape_and_parameters(world):
    network = PolicyNetwork(world, hidden_sizes=(8, 6), activation="relu", seed=0)
    shapes = [tuple(p.shape) for p in network.parameters()]
    assert shapes == [(8, 18), (8,), (6, 8), (6,), (4, 6), (4,)]
    assert all(p.dtype == DTYPE for p in network.parameters())
    assert "hidden_sizes=(8, 6)" in repr(network)


def test_state_features_of_a_grid(world):
    features = state_features(world)
    assert features.shape == (16, 18)
    np.testing.assert_array_equal(features[:, :16], np.eye(16))
    np.testing.assert_array_equal(features[world.state_index((0, 0)), 16:], [0.0, 0.0])
    np.testing.assert_array_equal(features[world.state_index((3, 3)), 16:], [1.0, 1.0])
    np.testing.assert_allclose(features[world.state_index((2, 1)), 16:], [2 / 3, 1 / 3])
    maze = maze_world()
    assert state_features(maze).shape == (maze.n_states, maze.n_states + 2)


def test_state_features_of_a_plain_mdp_are_one_hot(world):
    np.testing.assert_array_equal(state_features(world.to_mdp()), np.eye(16))
    with pytest.raises(ValueError, match=r"coordinates must have shape \(S, 2\) = \(16, 2\)"):
        state_features(world.to_mdp(), coordinates=np.zeros((3, 2)))


def test_greedy_path_of_the_optimal_policy_is_a_shortest_path_to_plus_five(world):
    path = greedy_path(world, value_iteration(world).policy)
    assert len(path) == 5  # four moves
    assert world.cell(path[-1]) == (3, 1)
    assert greedy_path(world, TabularSoftmaxPolicy(world))[:2] == [0, 1]  # ties go to the first action, right


def test_greedy_path_on_a_sparse_world_too_big_for_dense_arrays():
    world = open_grid_world(50)  # 2,500 states: the dense (S, A, S) arrays would have 2.5e7 entries
    policy = np.zeros((world.n_states, 4))
    for s in range(world.n_states):
        x, _ = world.cell(s)
        policy[s, RIGHT if x < 49 else UP] = 1.0  # along the bottom row, then up the right edge
    path = greedy_path(world, policy, max_steps=200)
    assert len(path) == 99  # 98 moves, the shortest path from (0, 0) to the goal at (49, 49)
    assert [world.cell(s) for s in path[:2]] == [(0, 0), (1, 0)]
    assert world.cell(path[49]) == (49, 0) and world.cell(path[-1]) == (49, 49)
    with pytest.raises(ValueError, match="DENSE_ENTRY_LIMIT"):
        world.to_mdp().transitions  # noqa: B018 - never built, so greedy_path cannot have read it


def test_bad_inputs(world):
    policy = TabularSoftmaxPolicy(world)
    with pytest.raises(ValueError, match=r"state indices must lie in \[0, 16\), got 16"):
        policy.probs(16)
    with pytest.raises(ValueError, match=r"state indices must lie in \[0, 16\), got -1"):
        policy.probs(np.array([0, -1]))
    with pytest.raises(TypeError, match="integer state indices"):
        policy.probs(np.array([0.5]))
    with pytest.raises(ValueError, match=r"actions must lie in \[0, 4\), got 4"):
        policy.log_prob([0], [4])
    with pytest.raises(ValueError, match="actions must have the shape of states"):
        policy.log_prob([0, 1], [0])
    with pytest.raises(ValueError, match=r"unknown activation 'sigmoid'; valid activations are \['relu', 'tanh'\]"):
        PolicyNetwork(world, activation="sigmoid")
    with pytest.raises(ValueError, match=r"hidden_sizes\[1\] must be a positive integer, got 0"):
        PolicyNetwork(world, hidden_sizes=(4, 0))
    with pytest.raises(ValueError, match=r"unknown policy kind 'linear'; valid policy kinds are \('network', 'tab"):
        make_policy(world, "linear")
    with pytest.raises(ValueError, match="init_std must be a finite non-negative number"):
        TabularSoftmaxPolicy(world, init_std=-1.0)
    with pytest.raises(TypeError, match="give n_actions"):
        TabularSoftmaxPolicy(16)
    with pytest.raises(TypeError, match="seed must be an integer or a torch.Generator"):
        make_generator("0")
