"""Tests of reinforce_edu.loss: the per-step weights and the REINFORCE loss whose gradient is the estimate."""

import numpy as np
import pytest
import torch

from reinforce_edu import discounted_returns, figure1_world, slippery_world
from reinforce_edu.baselines import StateValueBaseline
from reinforce_edu.loss import (
    EstimatorOptions,
    baseline_targets,
    batch_baseline,
    batch_weights,
    reinforce_loss,
    step_weights,
)
from reinforce_edu.policy_models import PolicyNetwork
from reinforce_edu.sampling import rollout_batch
from reinforce_edu.trainer import make_config


def test_step_weights_reward_to_go_full_return_and_gamma_t():
    rewards = np.array([[-1.0, -1.0, 5.0], [-1.0, 0.0, 0.0]])
    mask = np.array([[True, True, True], [True, False, False]])
    gamma = 0.5
    to_go = step_weights(rewards, mask, gamma)
    np.testing.assert_allclose(to_go, [[-1 - 0.5 + 1.25, -1 + 2.5, 5.0], [-1.0, 0.0, 0.0]])
    full = step_weights(rewards, mask, gamma, reward_to_go=False)
    np.testing.assert_allclose(full, [[-0.25, -0.25, -0.25], [-1.0, 0.0, 0.0]])
    discounted = step_weights(rewards, mask, gamma, gamma_t=True)
    np.testing.assert_allclose(discounted, to_go * np.array([1.0, 0.5, 0.25]))
    baselined = step_weights(rewards, mask, gamma, baseline=np.array([1.0, 2.0]))
    np.testing.assert_allclose(baselined, np.where(mask, to_go - np.array([[1.0], [2.0]]), 0.0))
    normalized = step_weights(rewards, mask, gamma, normalize=True)
    assert normalized[mask].mean() == pytest.approx(0.0, abs=1e-12)
    assert normalized[mask].std() == pytest.approx(1.0, rel=1e-6)
    assert (normalized[~mask] == 0).all()


def test_reinforce_loss_with_one_episode_is_the_notes_loss():
    """N = 1, reward-to-go, no baseline: -sum_t G_t log pi(a_t|s_t), as in the notes' loop."""
    world = figure1_world()
    policy = PolicyNetwork(world, seed=3)
    trajectory = world.walk("→↑→→")
    gamma = 0.99
    returns = discounted_returns(list(trajectory.rewards), gamma)  # G_t, computed backward
    notes_loss = 0
    for s_t, a_t, G_t in zip(trajectory.states[:-1], trajectory.actions, returns):
        notes_loss = notes_loss - G_t * torch.log_softmax(policy(s_t), dim=-1)[a_t]
    states = np.array([trajectory.states[:-1]])
    loss = reinforce_loss(policy.log_prob(states, np.array([trajectory.actions])), np.array([trajectory.rewards]),
                          np.ones((1, 4), dtype=bool), gamma)
    assert loss.item() == pytest.approx(notes_loss.item(), rel=1e-12)
    grads = torch.autograd.grad(loss, list(policy.parameters()))
    notes_grads = torch.autograd.grad(notes_loss, list(policy.parameters()))
    for ours, theirs in zip(grads, notes_grads):
        np.testing.assert_allclose(ours.numpy(), theirs.numpy(), rtol=1e-10, atol=1e-14)


def test_loss_is_a_mean_over_episodes_and_a_sum_over_time():
    log_probs = torch.tensor([[-1.0, -2.0], [-0.5, 0.0]], dtype=torch.float64)
    rewards = np.array([[1.0, 1.0], [3.0, 0.0]])
    mask = np.array([[True, True], [True, False]])
    # weights (gamma = 1): episode 0: G = (2, 1); episode 1: G = (3,)
    expected = -((2 * -1.0 + 1 * -2.0) + 3 * -0.5) / 2
    assert float(reinforce_loss(log_probs, rewards, mask, 1.0)) == pytest.approx(expected)


# ------------------------------------------- baseline_targets and batch_baseline, against plain loops
def slippery_batch(n: int = 6):
    """Episodes of different lengths (the slippery world, a random policy), so the padding matters."""
    world = slippery_world()
    policy = np.random.default_rng(2).dirichlet(np.ones(4), size=world.n_states)
    return world, rollout_batch(world, policy, n, seed=3, horizon=12)


def loop_targets(batch, gamma: float, reward_to_go: bool) -> np.ndarray:
    """R_t episode by episode, step by step: G_t = sum_{k >= t} gamma^(k - t) r_k, or G_0 on every step."""
    targets = np.zeros(batch.rewards.shape)
    for i in range(batch.n):
        length = int(batch.mask[i].sum())
        for t in range(length):
            start = t if reward_to_go else 0
            targets[i, t] = sum(gamma ** (k - start) * batch.rewards[i, k] for k in range(start, length))
    return targets


@pytest.mark.parametrize("reward_to_go", [True, False])
def test_baseline_targets_are_the_returns_of_a_plain_loop(reward_to_go):
    _, batch = slippery_batch()
    lengths = batch.mask.sum(axis=1)
    assert len(set(lengths.tolist())) > 1  # ragged: some steps are padding
    options = make_config(gamma=0.9, reward_to_go=reward_to_go).estimator_options
    np.testing.assert_allclose(baseline_targets(options, batch), loop_targets(batch, 0.9, reward_to_go), atol=1e-12)


@pytest.mark.parametrize("reward_to_go", [True, False])
def test_batch_baseline_is_each_named_baseline_of_a_plain_loop(reward_to_go):
    world, batch = slippery_batch()
    n, horizon = batch.rewards.shape
    returns = loop_targets(batch, 0.9, reward_to_go)
    mask = batch.mask

    def config(name, **options):
        return make_config(gamma=0.9, reward_to_go=reward_to_go, baseline=name, episodes_per_update=n,
                           **options).estimator_options

    assert batch_baseline(config("none"), batch, None) is None
    mean = np.zeros((n, horizon))  # b_t: the mean of R_t over the episodes still running at t
    overall = np.zeros((n, horizon))  # one mean of every real R_t
    every = [returns[i, t] for i in range(n) for t in range(horizon) if mask[i, t]]
    rloo = np.zeros((n, horizon))  # leave-one-out within groups of 3
    for i in range(n):
        group = [j for j in range(n) if j // 3 == i // 3 and j != i]
        for t in range(horizon):
            if not mask[i, t]:
                continue
            mean[i, t] = np.mean([returns[j, t] for j in range(n) if mask[j, t]])
            overall[i, t] = np.mean(every)
            if reward_to_go:  # the others of the group still running at t (0 if none)
                others = [returns[j, t] for j in group if mask[j, t]]
                rloo[i, t] = np.mean(others) if others else 0.0
            else:  # the language-model form: the mean G_0 of the other episodes of the group, on every step
                rloo[i, t] = np.mean([returns[j, 0] for j in group])
    np.testing.assert_allclose(batch_baseline(config("mean"), batch, None), mean, atol=1e-12)
    np.testing.assert_allclose(batch_baseline(config("mean-overall"), batch, None), overall, atol=1e-12)
    np.testing.assert_allclose(batch_baseline(config("rloo", group_size=3), batch, None), rloo, atol=1e-12)
    # the precomputed returns are used as they are
    np.testing.assert_allclose(batch_baseline(config("mean"), batch, None, returns=2 * returns), 2 * mean, atol=1e-12)

    learned = StateValueBaseline(world.n_states)
    learned.values[:] = np.arange(world.n_states) * 1.5  # V(s) = 1.5 s: b_t = V(s_t) on real steps
    table = np.array([[1.5 * batch.states[i, t] if mask[i, t] else 0.0 for t in range(horizon)] for i in range(n)])
    np.testing.assert_allclose(batch_baseline(config("learned"), batch, learned), table, atol=1e-12)
    with pytest.raises(ValueError, match="needs a StateValueBaseline"):
        batch_baseline(config("learned"), batch, None)


def test_estimator_options_check_their_rules_and_are_the_trainer_configs():
    assert make_config(gamma=0.5, baseline="rloo", group_size=4, normalize=True).estimator_options == \
        EstimatorOptions(gamma=0.5, baseline="rloo", group_size=4, normalize=True)
    with pytest.raises(ValueError, match=r"unknown baseline 'median'; valid baselines are"):
        EstimatorOptions(baseline="median")
    with pytest.raises(ValueError, match=r"group_size must be at least 2 \(a leave-one-out group needs another"):
        EstimatorOptions(baseline="rloo", group_size=1)
    with pytest.raises(TypeError, match="group_size must be an integer, got True"):
        EstimatorOptions(baseline="rloo", group_size=True)
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\], got 1.5"):
        EstimatorOptions(gamma=1.5)


def test_batch_weights_are_the_weights_of_the_named_baseline():
    _, batch = slippery_batch()
    options = EstimatorOptions(gamma=0.9, baseline="mean", gamma_t=True)
    returns, weights = batch_weights(options, batch)
    baseline = batch_baseline(options, batch, None, returns)
    np.testing.assert_allclose(returns, loop_targets(batch, 0.9, True), atol=1e-12)
    np.testing.assert_allclose(weights, step_weights(batch.rewards, batch.mask, 0.9, baseline=baseline, gamma_t=True),
                               atol=1e-12)
