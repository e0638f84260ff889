"""Tests of reinforce_edu.returns: G_t by the backward recursion, single and batched."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from reinforce_edu.gridworld import figure1_world
from reinforce_edu.returns import discount_powers, discounted_returns, discounted_returns_batch, net_return


def returns_by_definition(rewards, gamma):
    """G_t = sum_k gamma^k r_{t+k}, straight from the definition (quadratic, for reference)."""
    return [math.fsum(gamma**k * r for k, r in enumerate(rewards[t:])) for t in range(len(rewards))]


# ------------------------------------------------------------------ the notes' numbers
def test_figure1_returns_are_2_3_4_5():
    assert discounted_returns([-1, -1, -1, 5]) == [2.0, 3.0, 4.0, 5.0]
    assert figure1_world().walk("→↑→→").returns(1.0) == [2.0, 3.0, 4.0, 5.0]


def test_the_notes_3_step_and_10_step_nets():
    assert net_return(5, 3) == 2.0
    assert net_return(5, 10) == -5.0
    # the same numbers from the rewards of the Figure 1 walk
    assert net_return(5, 3) == figure1_world().walk("→↑→→").total_return()


def test_the_notes_discounted_reward_of_5_in_3_and_10_steps():
    gamma = 0.9
    # "A reward of 5 received in 3 steps is worth gamma^3 * 5 today; in 10 steps gamma^10 * 5."
    assert net_return(5, 3, step_cost=0.0, gamma=gamma) == pytest.approx(gamma**3 * 5, abs=1e-15)
    assert net_return(5, 10, step_cost=0.0, gamma=gamma) == pytest.approx(gamma**10 * 5, abs=1e-15)
    assert net_return(5, 3, gamma=gamma) == pytest.approx(-1 - gamma - gamma**2 + 5 * gamma**3, abs=1e-15)


def test_net_return_rejects_negative_steps():
    with pytest.raises(ValueError, match="steps must be non-negative, got -1"):
        net_return(5, -1)
    with pytest.raises(TypeError, match="steps must be an integer, got 2.5"):  # validation's one rule for a count
        net_return(5, 2.5)


@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.9, 0.99, 1.0])
def test_discounting_matches_the_sum_of_gamma_k_r(gamma):
    rewards = [-1.0, 2.0, 0.5, -3.0, 4.0, 1.0]
    np.testing.assert_allclose(discounted_returns(rewards, gamma), returns_by_definition(rewards, gamma), atol=1e-12)


def test_gamma_09_by_hand():
    returns = discounted_returns([-1, -1, -1, 5], 0.9)
    assert returns[3] == 5.0
    assert returns[2] == pytest.approx(-1 + 0.9 * 5)
    assert returns[0] == pytest.approx(-1 - 0.9 - 0.81 + 0.729 * 5)


def test_gamma_zero_gives_the_rewards_themselves():
    assert discounted_returns([3.0, -2.0, 7.0], 0.0) == [3.0, -2.0, 7.0]


def test_discount_powers():
    np.testing.assert_allclose(discount_powers(4, 0.5), [1.0, 0.5, 0.25, 0.125])
    assert discount_powers(0, 0.5).shape == (0,)
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\]"):
        discount_powers(3, 1.5)


@given(
    rewards=st.lists(st.floats(-10, 10, allow_nan=False), max_size=12),
    gamma=st.floats(0.0, 1.0),
)
def test_backward_recursion_equals_the_definition(rewards, gamma):
    np.testing.assert_allclose(discounted_returns(rewards, gamma), returns_by_definition(rewards, gamma), atol=1e-9)


# ------------------------------------------------------------------ types
def test_list_and_tuple_give_a_list_of_floats():
    for rewards in ([1, 2, 3], (1, 2, 3)):
        returns = discounted_returns(rewards, 0.5)
        assert type(returns) is list and all(type(g) is float for g in returns)
        assert returns == [2.75, 3.5, 3.0]


def test_ndarray_gives_a_float64_ndarray():
    returns = discounted_returns(np.array([1, 2, 3]), 0.5)
    assert isinstance(returns, np.ndarray) and returns.dtype == np.float64
    np.testing.assert_array_equal(returns, [2.75, 3.5, 3.0])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_tensor_gives_a_tensor_of_the_same_dtype(dtype):
    returns = discounted_returns(torch.tensor([1.0, 2.0, 3.0], dtype=dtype), 0.5)
    assert isinstance(returns, torch.Tensor) and returns.dtype == dtype
    torch.testing.assert_close(returns, torch.tensor([2.75, 3.5, 3.0], dtype=dtype))


def test_empty_rewards():
    assert discounted_returns([]) == []
    assert discounted_returns(np.array([])).shape == (0,)
    assert discounted_returns(torch.zeros(0)).shape == (0,)


def test_tensor_returns_are_differentiable():
    gamma = 0.9
    rewards = torch.tensor([-1.0, -1.0, -1.0, 5.0], dtype=torch.float64, requires_grad=True)
    returns = discounted_returns(rewards, gamma)
    (gradient,) = torch.autograd.grad(returns[0], rewards)
    # dG_0 / dr_k = gamma^k
    torch.testing.assert_close(gradient, torch.tensor([1.0, gamma, gamma**2, gamma**3], dtype=torch.float64))
    (gradient_sum,) = torch.autograd.grad(discounted_returns(rewards, gamma).sum(), rewards)
    # sum_t G_t: r_k appears in G_0..G_k with weights gamma^k, ..., 1
    expected = [sum(gamma**j for j in range(k + 1)) for k in range(4)]
    torch.testing.assert_close(gradient_sum, torch.tensor(expected, dtype=torch.float64))


# ------------------------------------------------------------------ bad input
def test_two_dimensional_rewards_are_rejected():
    message = r"rewards must be one-dimensional, got shape \(2, 2\); use discounted_returns_batch"
    with pytest.raises(ValueError, match=message):
        discounted_returns(np.ones((2, 2)))
    with pytest.raises(ValueError, match=r"one-dimensional, got shape \(2, 2\)"):
        discounted_returns(torch.ones(2, 2))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_rewards_are_rejected(bad):
    with pytest.raises(ValueError, match=rf"rewards must be finite, but rewards\[2\] = {bad}"):
        discounted_returns([1.0, 2.0, bad])


@pytest.mark.parametrize("gamma", [-0.5, 1.01, math.nan])
def test_gamma_outside_unit_interval_is_rejected(gamma):
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\], got"):
        discounted_returns([1.0], gamma)
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\], got"):
        discounted_returns_batch(np.ones((1, 1)), gamma=gamma)


def test_non_numeric_gamma_and_rewards():
    with pytest.raises(TypeError, match="gamma must be a number, got 'x'"):
        discounted_returns([1.0], "x")
    with pytest.raises((TypeError, ValueError)):
        discounted_returns(["a", "b"])


# ------------------------------------------------------------------ batches
def padded_batch():
    episodes = [[-1.0, -1.0, -1.0, 5.0], [2.0], [0.5, -0.5, 3.0], []]
    T = max(len(e) for e in episodes)
    rewards = np.zeros((len(episodes), T))
    mask = np.zeros((len(episodes), T), dtype=bool)
    for i, episode in enumerate(episodes):
        rewards[i, : len(episode)] = episode
        mask[i, : len(episode)] = True
    return episodes, rewards, mask


@pytest.mark.parametrize("gamma", [1.0, 0.9, 0.0])
def test_batch_equals_per_episode_returns(gamma):
    episodes, rewards, mask = padded_batch()
    rewards[~mask] = 123.0  # padding rewards are ignored
    returns = discounted_returns_batch(rewards, mask, gamma)
    assert returns.shape == rewards.shape and returns.dtype == np.float64
    for i, episode in enumerate(episodes):
        np.testing.assert_allclose(returns[i, : len(episode)], discounted_returns(episode, gamma), atol=1e-12)
        np.testing.assert_array_equal(returns[i, len(episode):], 0.0)


def test_batch_mask_may_be_zeros_and_ones_and_nan_padding_is_ignored():
    episodes, rewards, mask = padded_batch()
    rewards[~mask] = math.nan
    returns = discounted_returns_batch(rewards, mask.astype(int), 1.0)
    assert np.isfinite(returns).all()
    np.testing.assert_array_equal(returns[0], [2.0, 3.0, 4.0, 5.0])


def test_batch_without_mask_uses_every_step():
    rewards = np.array([[1.0, 1.0], [0.0, 2.0]])
    np.testing.assert_array_equal(discounted_returns_batch(rewards, gamma=0.5), [[1.5, 1.0], [1.0, 2.0]])


def test_tensor_batch_equals_numpy_batch_and_is_differentiable():
    _, rewards, mask = padded_batch()
    tensor = torch.tensor(rewards, requires_grad=True)
    returns = discounted_returns_batch(tensor, torch.tensor(mask), 0.9)
    assert isinstance(returns, torch.Tensor) and returns.dtype == torch.float64
    np.testing.assert_allclose(returns.detach().numpy(), discounted_returns_batch(rewards, mask, 0.9), atol=1e-12)
    (gradient,) = torch.autograd.grad(returns[:, 0].sum(), tensor)
    expected = np.where(mask, 0.9 ** np.arange(rewards.shape[1])[None, :], 0.0)  # padding gets no gradient
    np.testing.assert_allclose(gradient.numpy(), expected, atol=1e-12)


def test_tensor_batch_with_numpy_mask():
    _, rewards, mask = padded_batch()
    returns = discounted_returns_batch(torch.tensor(rewards, dtype=torch.float32), mask, 1.0)
    assert returns.dtype == torch.float32
    np.testing.assert_allclose(returns.numpy(), discounted_returns_batch(rewards, mask, 1.0), atol=1e-6)


def test_batch_errors():
    with pytest.raises(ValueError, match=r"rewards must have shape \(N, T\), got \(3,\)"):
        discounted_returns_batch(np.ones(3))
    with pytest.raises(ValueError, match=r"mask must have the shape of rewards \(2, 3\), got \(2, 2\)"):
        discounted_returns_batch(np.ones((2, 3)), np.ones((2, 2)))
    message = r"prefix of each row, but episode 1 has a real step at t = 2 after padding at t = 1"
    with pytest.raises(ValueError, match=message):
        discounted_returns_batch(np.ones((2, 3)), np.array([[1, 1, 1], [1, 0, 1]]))
    with pytest.raises(ValueError, match=r"prefix of each row"):
        discounted_returns_batch(torch.ones(2, 3), torch.tensor([[1, 1, 1], [1, 0, 1]]))
    rewards = np.ones((2, 2))
    rewards[1, 0] = math.nan
    with pytest.raises(ValueError, match=r"rewards must be finite, but rewards\[1, 0\] = nan"):
        discounted_returns_batch(rewards)


def test_empty_batch():
    assert discounted_returns_batch(np.zeros((3, 0))).shape == (3, 0)
    assert discounted_returns_batch(torch.zeros(3, 0)).shape == (3, 0)
