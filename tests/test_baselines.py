"""Tests of reinforce_edu.baselines, and the measured variance reduction of the learned baseline.

The variance test is exact where it can be: on the Figure 1 world with episodes
truncated at a horizon of H = 6 steps, every trajectory can be enumerated with
its probability, so the mean and the variance of the single-episode gradient
estimate, with and without the learned baseline, are known exactly.  The
measured (sampled) comparison is then checked with Bernstein's inequality,
using the exact variance and the exact range of the per-episode statistic, at
a false-failure probability of at most 1e-6.
"""

import math

import numpy as np
import pytest
import torch

from reinforce_edu import discounted_returns_batch, figure1_world, rollout_batch
from reinforce_edu.baselines import (
    BASELINES,
    StateValueBaseline,
    batch_mean_baseline,
    overall_mean_baseline,
    rloo_advantages,
    rloo_baseline,
    rloo_group_advantages,
)
from reinforce_edu.loss import reinforce_loss
from reinforce_edu.policy_models import PolicyNetwork, TabularSoftmaxPolicy
from reinforce_edu.trajectories import enumerate_trajectories


# ----------------------------------------------------------------- RLOO
def test_rloo_advantages_of_a_worked_group():
    # R = (1, 2, 6): episode 0 is compared with (2 + 6) / 2 = 4, episode 1 with 3.5, episode 2 with 1.5.
    np.testing.assert_allclose(rloo_advantages([1.0, 2.0, 6.0]), [-3.0, -1.5, 4.5])


def test_rloo_advantages_equal_the_formula_and_its_rescaled_form():
    rng = np.random.default_rng(0)
    for size in (2, 3, 8):
        returns = rng.normal(size=size)
        advantages = rloo_advantages(returns)
        others_mean = np.array([np.delete(returns, i).mean() for i in range(size)])
        np.testing.assert_allclose(advantages, returns - others_mean, rtol=1e-12)
        np.testing.assert_allclose(advantages, size / (size - 1) * (returns - returns.mean()), rtol=1e-12, atol=1e-14)
        assert abs(advantages.sum()) < 1e-12


def test_grouped_rloo_equals_the_loop_group_by_group():
    returns = np.random.default_rng(1).normal(size=12)
    grouped = rloo_group_advantages(returns, group_size=4)
    expected = np.concatenate([rloo_advantages(returns[k:k + 4]) for k in (0, 4, 8)])
    np.testing.assert_allclose(grouped, expected, rtol=1e-12)
    np.testing.assert_allclose(rloo_group_advantages(returns), rloo_advantages(returns), rtol=1e-12)


def test_per_step_rloo_baseline_is_the_mean_of_the_other_live_episodes():
    rng = np.random.default_rng(2)
    returns = rng.normal(size=(6, 5))
    lengths = np.array([5, 3, 1, 4, 5, 2])
    mask = np.arange(5)[None, :] < lengths[:, None]
    baseline = rloo_baseline(returns, mask, group_size=3)
    for i in range(6):
        group = range(3 * (i // 3), 3 * (i // 3) + 3)
        for t in range(5):
            others = [returns[j, t] for j in group if j != i and mask[j, t]]
            expected = np.mean(others) if (others and mask[i, t]) else 0.0
            assert baseline[i, t] == pytest.approx(expected, abs=1e-12)


def test_batch_mean_baselines():
    returns = np.array([[3.0, 2.0, 1.0], [5.0, 0.0, 0.0]])
    mask = np.array([[True, True, True], [True, False, False]])
    np.testing.assert_allclose(batch_mean_baseline(returns, mask), [[4.0, 2.0, 1.0], [4.0, 0.0, 0.0]])
    np.testing.assert_allclose(overall_mean_baseline(returns, mask), [[2.75, 2.75, 2.75], [2.75, 0.0, 0.0]])


def test_state_value_baseline_regression_step():
    baseline = StateValueBaseline(3, learning_rate=1.0)
    states = np.array([[0, 1, 1], [0, 2, 0]])
    targets = np.array([[4.0, 2.0, 6.0], [2.0, 9.0, 9.0]])
    mask = np.array([[True, True, True], [True, False, False]])
    np.testing.assert_allclose(baseline.fit(states, targets, mask), [3.0, 4.0, 0.0])  # per-state means; state 2 unseen
    np.testing.assert_allclose(baseline(states, mask), [[3.0, 4.0, 4.0], [3.0, 0.0, 0.0]])
    half = StateValueBaseline(3, learning_rate=0.5)
    half.values[:] = [1.0, 0.0, 7.0]
    np.testing.assert_allclose(half.fit(states, targets, mask), [2.0, 2.0, 7.0])  # halfway to the batch means


def test_bad_inputs():
    with pytest.raises(ValueError, match="at least 2 episodes, got 1"):
        rloo_advantages([1.0])
    with pytest.raises(ValueError, match=r"returns must be finite, but returns\[1\] = nan"):
        rloo_advantages([1.0, float("nan")])
    with pytest.raises(ValueError, match=r"must be a multiple of group_size \(4\)"):
        rloo_group_advantages(np.zeros(6), group_size=4)
    with pytest.raises(ValueError, match=r"group_size must be at least 2 \(or None for the whole batch\), got 1"):
        rloo_baseline(np.zeros((4, 2)), group_size=1)
    with pytest.raises(ValueError, match=r"mask must have the shape of returns \(2, 3\)"):
        batch_mean_baseline(np.zeros((2, 3)), np.ones((2, 2), dtype=bool))
    with pytest.raises(ValueError, match=r"learning_rate of the value baseline must lie in \(0, 1\]"):
        StateValueBaseline(4, learning_rate=1.5)
    assert BASELINES == ("none", "mean", "mean-overall", "rloo", "learned")


# ------------------------------------------------ variance of the gradient
HORIZON = 6
GAMMA = 0.99


def _padded(trajectories):
    """Arrays (states, actions, rewards, mask) of a list of Trajectory objects."""
    n, horizon = len(trajectories), max(len(t.actions) for t in trajectories)
    states = np.zeros((n, horizon + 1), dtype=np.int64)
    actions = np.zeros((n, horizon), dtype=np.int64)
    rewards = np.zeros((n, horizon))
    mask = np.zeros((n, horizon), dtype=bool)
    for i, trajectory in enumerate(trajectories):
        length = len(trajectory.actions)
        states[i, : length + 1] = trajectory.states
        states[i, length + 1:] = trajectory.states[-1]
        actions[i, :length], rewards[i, :length], mask[i, :length] = trajectory.actions, trajectory.rewards, True
    return states, actions, rewards, mask


def _closed_form_gradients(table, states, actions, rewards, mask, values):
    r"""Per-episode :math:`\sum_t (G_t - b(s_t)) \nabla_\theta \log \pi(a_t|s_t)` w.r.t. the logits table, (N, S*A).

    For a tabular softmax, :math:`\nabla_{\theta_s} \log \pi(a|s) = \mathrm{onehot}(a) - \pi(\cdot|s)`.
    """
    n, horizon = rewards.shape
    psi = np.where(mask, discounted_returns_batch(rewards, mask, GAMMA) - values[states[:, :-1]], 0.0)
    gradients = np.zeros((n,) + table.shape)
    rows = np.arange(n)
    for t in range(horizon):
        score = -table[states[:, t]]
        score[rows, actions[:, t]] += 1.0
        np.add.at(gradients, (rows, states[:, t]), psi[:, t, None] * score)
    return gradients.reshape(n, -1)


def _trainer_gradient(policy, batch, baseline_values):
    """The gradient the trainer ascends for one batch: minus the gradient of its loss, flattened."""
    policy.zero_grad()
    log_probs = policy.log_prob(batch.states[:, :-1], batch.actions)
    loss = reinforce_loss(log_probs, batch.rewards, batch.mask, GAMMA, baseline=baseline_values[batch.states[:, :-1]])
    loss.backward()
    return -policy.theta.grad.numpy().reshape(-1).copy()


@pytest.fixture(scope="module")
def variance_setup():
    world = figure1_world(gamma=GAMMA)
    mdp = world.to_mdp()
    table = PolicyNetwork(world, seed=0).table()  # a fixed policy: the notes' network at initialisation
    policy = TabularSoftmaxPolicy(world)
    with torch.no_grad():
        policy.theta.copy_(torch.as_tensor(np.log(table)))  # the same policy as a logits table
    # The learned baseline, fitted exactly as the trainer does: regression steps on sampled batches.
    learned = StateValueBaseline(mdp.n_states, learning_rate=0.5)
    rng = np.random.default_rng(1)
    for _ in range(20):
        batch = rollout_batch(mdp, table, 256, seed=rng, horizon=HORIZON)
        learned.fit(batch.states[:, :-1], batch.returns(GAMMA), batch.mask)
    pairs = list(enumerate_trajectories(mdp, table, HORIZON))
    probabilities = np.array([p for _, p in pairs])
    arrays = _padded([t for t, _ in pairs])
    return dict(mdp=mdp, table=table, policy=policy, learned=learned.values.copy(), probabilities=probabilities,
                arrays=arrays)


def test_closed_form_gradient_is_the_trainers_gradient(variance_setup):
    s = variance_setup
    for seed in range(3):
        batch = rollout_batch(s["mdp"], s["table"], 1, seed=seed, horizon=HORIZON)
        closed = _closed_form_gradients(s["table"], batch.states, batch.actions, batch.rewards, batch.mask,
                                        s["learned"])
        np.testing.assert_allclose(_trainer_gradient(s["policy"], batch, s["learned"]), closed[0],
                                   rtol=1e-10, atol=1e-12)


def test_learned_baseline_keeps_the_mean_and_reduces_the_exact_variance(variance_setup):
    s = variance_setup
    p = s["probabilities"]
    assert abs(p.sum() - 1.0) < 1e-12
    plain = _closed_form_gradients(s["table"], *s["arrays"], np.zeros(16))
    learned = _closed_form_gradients(s["table"], *s["arrays"], s["learned"])
    mean_plain, mean_learned = p @ plain, p @ learned
    np.testing.assert_allclose(mean_learned, mean_plain, rtol=0, atol=1e-12)  # unbiased: same expected gradient
    variance_plain = p @ ((plain - mean_plain) ** 2).sum(axis=1)  # trace of the covariance
    variance_learned = p @ ((learned - mean_plain) ** 2).sum(axis=1)
    assert variance_learned < 0.5 * variance_plain  # measured exactly: about 0.29 of the variance


def test_learned_baseline_reduces_the_measured_gradient_variance_over_many_seeds(variance_setup):
    """Sampled comparison, with a bound from the exact distribution (Bernstein, false-failure probability <= 1e-6).

    For seed k, one episode is sampled and the single-episode gradient estimate
    computed with and without the learned baseline (the closed form, which is
    the trainer's gradient: see the test above); D_k = |g_k - mu|^2 -
    |g_k^b - mu|^2 (mu the exact mean gradient) has mean Delta = the exact
    variance reduction.  The mean of D over M seeds is within
    sqrt(2 Var[D] L / M) + 2 c L / (3 M) of Delta with probability at least
    1 - 2 exp(-L), L = ln(2e6), c = max |D - Delta| (all exact, by enumeration).
    """
    s = variance_setup
    p = s["probabilities"]
    plain = _closed_form_gradients(s["table"], *s["arrays"], np.zeros(16))
    learned = _closed_form_gradients(s["table"], *s["arrays"], s["learned"])
    mu = p @ plain
    difference = ((plain - mu) ** 2).sum(axis=1) - ((learned - mu) ** 2).sum(axis=1)
    delta = p @ difference
    variance = p @ (difference - delta) ** 2
    spread = np.abs(difference - delta).max()
    log_term = math.log(2e6)

    seeds = 600
    measured = []
    for seed in range(seeds):  # the trainer's estimate (equal to the closed form, tested above) for each seed
        batch = rollout_batch(s["mdp"], s["table"], 1, seed=seed, horizon=HORIZON)
        arrays = (batch.states, batch.actions, batch.rewards, batch.mask)
        g_plain = _closed_form_gradients(s["table"], *arrays, np.zeros(16))[0]
        g_learned = _closed_form_gradients(s["table"], *arrays, s["learned"])[0]
        measured.append(((g_plain - mu) ** 2).sum() - ((g_learned - mu) ** 2).sum())
    bound = math.sqrt(2 * variance * log_term / seeds) + 2 * spread * log_term / (3 * seeds)
    assert bound < delta  # the design: M seeds are enough to see the reduction at this confidence
    assert abs(np.mean(measured) - delta) <= bound
    assert np.mean(measured) > 0  # the measured variance is smaller with the learned baseline
