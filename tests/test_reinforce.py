"""Tests of reinforce_edu.reinforce: the notes' loop learns the Figure 1 world, reproducibly, and checks its input."""

import inspect

import numpy as np
import pytest
import torch

from reinforce_edu import discounted_returns, expected_return, figure1_world
from reinforce_edu.loss import reinforce_loss
from reinforce_edu.policy_models import PolicyNetwork, TabularSoftmaxPolicy
from reinforce_edu.reinforce import FIGURE1_EPISODES_TO_1_PERCENT, NotesLoopConfig, train_notes_loop


@pytest.fixture(scope="module")
def notes_result():
    """The notes' loop, seed 0, for at most the documented number of episodes (it stops once within 1%)."""
    return train_notes_loop("figure1", num_episodes=FIGURE1_EPISODES_TO_1_PERCENT, seed=0, stop_within=0.01)


def test_notes_loop_reaches_one_percent_within_the_documented_episodes(notes_result):
    result = notes_result
    world = figure1_world()
    assert result.trainer == "notes"
    assert result.final_return >= 0.99 * 2.0  # J* = 2 with the world's gamma = 1
    assert result.final_discounted_return >= 0.99 * result.optimal_discounted_return  # and with gamma = 0.99
    episodes = result.episodes_to_within(0.01)
    assert episodes is not None and episodes <= FIGURE1_EPISODES_TO_1_PERCENT
    path = result.greedy_path()
    assert len(path) == 5 and world.cell(path[-1]) == (3, 1)  # a shortest path to +5
    np.testing.assert_allclose(result.final_return, expected_return(world, result.policy), rtol=1e-12)
    assert result.config.episodes_per_update == 1 and result.config.learning_rate == 1e-3
    assert result.config.gamma == 0.99


def test_history_of_the_notes_loop(notes_result):
    history = notes_result.history
    k = len(history)
    np.testing.assert_array_equal(history.episodes, np.arange(k))
    evaluated = np.isfinite(history.exact_return)
    np.testing.assert_array_equal(np.flatnonzero(evaluated), np.arange(0, k, 50))  # evaluate_every = 50
    assert np.isfinite(history.tables[evaluated]).all() and np.isnan(history.tables[~evaluated]).all()
    assert np.isfinite(history.mean_return).all() and np.isfinite(history.grad_norm).all()
    assert (history.steps[1:] > history.steps[:-1]).all()  # every episode takes at least one step
    # Row k's sampled return is one episode's G_0; on average late episodes earn about J* = 2.
    assert abs(history.mean_return[-200:].mean() - 2.0) < 0.3


def test_same_seed_same_result_twice():
    first = train_notes_loop("figure1", num_episodes=60, seed=3, evaluate_every=20)
    second = train_notes_loop("figure1", num_episodes=60, seed=3, evaluate_every=20)
    np.testing.assert_array_equal(first.policy, second.policy)
    np.testing.assert_array_equal(first.history.mean_return, second.history.mean_return)
    np.testing.assert_array_equal(first.history.steps, second.history.steps)
    other = train_notes_loop("figure1", num_episodes=60, seed=4, evaluate_every=20)
    assert not np.array_equal(first.policy, other.policy)


def test_one_notes_step_is_the_batched_loss_with_one_episode():
    """The notes' per-step loss and the trainer's reinforce_loss give the same gradient on the same episode."""
    world = figure1_world()
    trajectory = world.walk("↑↑→→→↓")  # (0,0) up twice, right three times, then down into +5
    gamma = 0.99
    policy = PolicyNetwork(world, seed=0)
    returns = discounted_returns(list(trajectory.rewards), gamma)
    notes_loss = 0
    for s_t, a_t, G_t in zip(trajectory.states[:-1], trajectory.actions, returns):
        notes_loss = notes_loss - G_t * torch.log_softmax(policy(s_t), dim=-1)[a_t]
    log_probs = policy.log_prob(np.array([trajectory.states[:-1]]), np.array([trajectory.actions]))
    batched = reinforce_loss(log_probs, np.array([trajectory.rewards]), np.ones((1, 6), dtype=bool), gamma)
    for ours, theirs in zip(torch.autograd.grad(batched, list(policy.parameters())),
                            torch.autograd.grad(notes_loss, list(policy.parameters()))):
        np.testing.assert_allclose(ours.numpy(), theirs.numpy(), rtol=1e-10, atol=1e-14)


def test_the_loop_the_book_shows_is_the_notes_loop():
    source = inspect.getsource(train_notes_loop)
    for line in ("# 1. Roll out a trajectory", "env.step(action)", "terminated or truncated",
                 "for r in reversed(rewards):", "G = r + gamma * G", "loss = loss - G_t * log_probs[a_t]",
                 "optimizer.zero_grad()", "loss.backward()", "optimizer.step()",
                 "torch.optim.Adam(policy.parameters(), lr=learning_rate)"):
        assert line in source
    signature = inspect.signature(train_notes_loop)
    assert signature.parameters["config"].default is None  # None means NotesLoopConfig(): the notes' settings
    defaults = NotesLoopConfig()
    assert defaults.learning_rate == 1e-3
    assert defaults.gamma == 0.99
    assert defaults.num_episodes == 10_000


def test_a_tabular_policy_can_be_passed_in():
    policy = TabularSoftmaxPolicy(figure1_world())
    result = train_notes_loop("figure1", num_episodes=30, policy=policy, evaluate_every=10)
    assert result.model is policy and result.config.model == "tabular"
    assert not np.allclose(policy.table(), 0.25)


def test_diverging_notes_loop_names_the_episode():
    with pytest.raises(ValueError, match=r"training diverged at episode \d+.*lower learning_rate \(now 1e\+308\)"):
        train_notes_loop("figure1", num_episodes=50, learning_rate=1e308, evaluate_every=1)


@pytest.mark.parametrize(
    "options, error, message",
    [
        (dict(num_episodes=0), ValueError, "num_episodes must be a positive integer, got 0"),
        (dict(learning_rate=float("nan")), ValueError, "learning_rate must be finite, got nan"),
        (dict(learning_rate=-1e-3), ValueError, "learning_rate must be positive"),
        (dict(learning_rate=None), TypeError, "learning_rate must be a number, got None"),
        (dict(gamma=-0.1), ValueError, r"gamma must lie in \[0, 1\]"),
        (dict(max_steps=0), ValueError, "max_steps must be a positive integer, got 0"),
        (dict(world="figure3"), ValueError, r"unknown world 'figure3'; valid worlds are \['figure1'"),
        (dict(policy=TabularSoftmaxPolicy(3, 4)), ValueError, r"the policy has \(S, A\) = \(3, 4\)"),
    ],
)
def test_bad_input(options, error, message):
    world = options.pop("world", "figure1")
    with pytest.raises(error, match=message):
        train_notes_loop(world, num_episodes=options.pop("num_episodes", 5), **options)


