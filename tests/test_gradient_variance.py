"""Tests of reinforce_edu.gradient_variance: the exact statistics of the REINFORCE gradient estimator."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from helpers import random_logits

from reinforce_edu import gradient_variance
from reinforce_edu.gridworld import corridor_world, figure1_world
from reinforce_edu.objective import expected_return_gradient, surrogate_gradient_fixed_sampling, surrogate_objective
from reinforce_edu.policies import softmax_policy
from reinforce_edu.sampling import rollout_batch
from reinforce_edu.trajectories import enumerate_trajectories
from reinforce_edu.values import policy_evaluation

OPTIONS = [
    dict(reward_to_go=rtg, gamma_t=gt, baseline=b)
    for rtg in (True, False) for gt in (True, False) for b in (None, "value")
]


def autograd_surrogate_gradient(logits, trajectory, gamma, reward_to_go=True, gamma_t=False, baseline=None):
    """Reference: torch autograd of sum_t w_t (Psi_t - b_t(s_t)) log softmax(theta)[s_t, a_t]."""
    theta = torch.tensor(logits, dtype=torch.float64, requires_grad=True)
    log_policy = torch.log_softmax(theta, dim=1)
    returns = trajectory.returns(gamma)
    total = torch.zeros((), dtype=torch.float64)
    for t, (s, a) in enumerate(zip(trajectory.states[:-1], trajectory.actions)):
        psi = returns[t] if reward_to_go else returns[0]
        if baseline is not None:
            psi -= baseline[t, s]
        total = total + (gamma ** t if gamma_t else 1.0) * psi * log_policy[s, a]
    (gradient,) = torch.autograd.grad(total, theta)
    return gradient.numpy()


# ----------------------------------------------------------------- one trajectory
def test_log_softmax_gradients_match_autograd():
    world = figure1_world()
    logits = random_logits(world, 1)
    trajectory = world.walk("→↑→→")
    scores = gradient_variance.log_softmax_gradients(logits, trajectory)
    assert scores.shape == (4, 16, 4)
    for t, (s, a) in enumerate(zip(trajectory.states[:-1], trajectory.actions)):
        theta = torch.tensor(logits, requires_grad=True)
        (grad,) = torch.autograd.grad(torch.log_softmax(theta, dim=1)[s, a], theta)
        np.testing.assert_allclose(scores[t], grad.numpy(), atol=1e-12)


def test_figure1_example_logit_gradient_is_g_times_pi_minus_onehot():
    # The notes' policy at (2, 3): (0.4, 0.3, 0.2, 0.1); the gradient of -G log pi(→) at the logits is G (pi - onehot).
    world = figure1_world()
    logits = np.zeros((16, 4))
    s = world.state_index((2, 3))
    logits[s] = np.log([0.4, 0.3, 0.2, 0.1])
    trajectory = world.walk("→↓↓", start=(2, 3))
    scores = gradient_variance.log_softmax_gradients(logits, trajectory)
    np.testing.assert_allclose(-2.0 * scores[0, s], 2.0 * (np.array([0.4, 0.3, 0.2, 0.1]) - np.eye(4)[0]), atol=1e-12)


@pytest.mark.parametrize("options", OPTIONS)
def test_trajectory_gradient_matches_autograd(options):
    world = figure1_world(gamma=0.9)
    logits = random_logits(world, 2)
    horizon = 7
    table = gradient_variance.baseline_table(world, logits, options["baseline"], horizon)
    for trajectory in rollout_batch(world, softmax_policy(logits), 5, seed=3, horizon=horizon).to_trajectories():
        got = gradient_variance.trajectory_gradient(world, logits, trajectory, horizon=horizon, **options)
        want = autograd_surrogate_gradient(logits, trajectory, 0.9, options["reward_to_go"], options["gamma_t"], table)
        np.testing.assert_allclose(got, want, atol=1e-10)


@pytest.mark.parametrize("options", OPTIONS)
def test_batch_gradients_equal_the_per_trajectory_loop(options):
    world = figure1_world(gamma=0.95)
    logits = random_logits(world, 4)
    batch = rollout_batch(world, softmax_policy(logits), 40, seed=5, horizon=9)
    got = gradient_variance.batch_gradients(world, logits, batch, horizon=9, **options)
    for i, trajectory in enumerate(batch.to_trajectories()):
        one = gradient_variance.trajectory_gradient(world, logits, trajectory, horizon=9, **options)
        np.testing.assert_allclose(got[i], one, atol=1e-10)


def test_value_baseline_is_the_value_of_the_remaining_steps():
    world = figure1_world()
    logits = random_logits(world, 6)
    table = gradient_variance.baseline_table(world, logits, "value", horizon=5)
    assert table.shape == (5, 16)
    for t in range(5):
        np.testing.assert_allclose(table[t], policy_evaluation(world, softmax_policy(logits), horizon=5 - t))
    untruncated = gradient_variance.baseline_table(world, logits, "value", None, length=3)
    np.testing.assert_allclose(untruncated[2], policy_evaluation(world, softmax_policy(logits)))


def test_batch_of_round_trips_a_rollout():
    world = figure1_world()
    batch = rollout_batch(world, softmax_policy(random_logits(world, 7)), 12, seed=8)
    again = gradient_variance.batch_of(batch.to_trajectories())
    for name in ("states", "actions", "rewards", "mask", "terminated", "lengths"):
        np.testing.assert_array_equal(getattr(again, name), getattr(batch, name))


# ------------------------------------------------------------------- exact moments
@pytest.mark.parametrize("baseline", [None, "value"])
@pytest.mark.parametrize("reward_to_go", [True, False])
def test_exact_mean_is_the_exact_gradient(baseline, reward_to_go):
    world = figure1_world(gamma=0.9)
    logits = random_logits(world, 9)
    # Unbiased forms: gamma^t G_t (reward-to-go) and G_0 on every step without gamma^t (full return).
    moments = gradient_variance.gradient_moments(world, logits, 5, reward_to_go=reward_to_go, gamma_t=reward_to_go,
                                                 baseline=baseline)
    np.testing.assert_allclose(moments.mean, expected_return_gradient(world, logits, 5).numpy(), atol=1e-12)


def test_exact_mean_without_gamma_t_is_the_notes_expected_update():
    world = figure1_world(gamma=0.9)
    logits = random_logits(world, 10)
    moments = gradient_variance.gradient_moments(world, logits, 5, gamma_t=False)
    want = surrogate_gradient_fixed_sampling(world, logits, horizon=5, gamma_t=False).numpy()
    np.testing.assert_allclose(moments.mean, want, atol=1e-12)
    true = expected_return_gradient(world, logits, 5).numpy()
    assert np.abs(moments.mean - true).max() > 1e-3  # gamma < 1: not the gradient


def test_moments_match_a_direct_sum_over_trajectories():
    world = corridor_world(3, reward=1.0, step_cost=-0.5, gamma=0.9)
    logits = random_logits(world, 11)
    pairs = list(enumerate_trajectories(world, softmax_policy(logits), 4))
    values = np.array([gradient_variance.trajectory_gradient(world, logits, t).ravel() for t, _ in pairs])
    p = np.array([q for _, q in pairs])
    moments = gradient_variance.gradient_moments(world, logits, 4)
    np.testing.assert_allclose(moments.mean.ravel(), p @ values, atol=1e-14)
    np.testing.assert_allclose(moments.variance.ravel(), p @ (values - p @ values) ** 2, atol=1e-14)
    assert moments.count == len(pairs)
    assert math.isclose(moments.total_variance, float(moments.variance.sum()))


def test_reward_to_go_and_value_baseline_reduce_variance_on_figure1():
    world = figure1_world()
    logits = random_logits(world, 0)
    full = gradient_variance.gradient_moments(world, logits, 6, reward_to_go=False).total_variance
    to_go = gradient_variance.gradient_moments(world, logits, 6).total_variance
    value = gradient_variance.gradient_moments(world, logits, 6, baseline="value").total_variance
    assert value < to_go < full


def _brute_force_group(world, logits, horizon, k, group_baseline, reward_to_go, gamma_t):
    """Reference: the exact moments of the group estimator as a sum over every ordered group of k trajectories."""
    mdp = world.to_mdp()
    pairs = list(enumerate_trajectories(world, softmax_policy(logits), horizon))
    # Per trajectory: weighted scores z[t] = w_t grad log pi(a_t|s_t) (log_softmax_gradients is checked against
    # autograd above) and Psi_t (G_t, zero after the end, or G_0 on every step).
    scores, psis = [], []
    for trajectory, _ in pairs:
        z = np.zeros((horizon, logits.size))
        x = gradient_variance.log_softmax_gradients(logits, trajectory).reshape(trajectory.length, -1)
        for t in range(trajectory.length):
            z[t] = (mdp.gamma ** t if gamma_t else 1.0) * x[t]
        psi = np.zeros(horizon)
        returns = trajectory.returns(mdp.gamma)
        if reward_to_go:
            psi[: len(returns)] = returns
        else:
            psi[:] = returns[0]
        scores.append(z)
        psis.append(psi)
    scores, psis = np.array(scores), np.array(psis)
    probabilities = np.array([p for _, p in pairs])
    estimates, weights = [], []
    for combo in itertools.product(range(len(pairs)), repeat=k):
        group = psis[list(combo)]
        total = np.zeros(logits.size)
        for i, index in enumerate(combo):
            b = (group.sum(0) - group[i]) / (k - 1) if group_baseline == "rloo" else group.mean(0)
            total += np.einsum("t,td->d", psis[index] - b, scores[index])
        estimates.append(total / k)
        weights.append(np.prod(probabilities[list(combo)]))
    estimates, weights = np.array(estimates), np.array(weights)
    mean = weights @ estimates
    return mean, weights @ (estimates - mean) ** 2


@pytest.mark.parametrize("group_baseline", gradient_variance.GROUP_BASELINES)
@pytest.mark.parametrize("reward_to_go,gamma_t,k", [(True, False, 2), (False, True, 2), (True, True, 3)])
def test_group_moments_match_brute_force_over_every_group(group_baseline, reward_to_go, gamma_t, k):
    world = corridor_world(3, reward=1.0, step_cost=-0.5, gamma=0.9)
    logits = random_logits(world, 12)
    horizon = 2 if k == 3 else 3
    moments = gradient_variance.group_gradient_moments(world, logits, horizon, k, group_baseline,
                                                       reward_to_go=reward_to_go, gamma_t=gamma_t)
    mean, variance = _brute_force_group(world, logits, horizon, k, group_baseline, reward_to_go, gamma_t)
    np.testing.assert_allclose(moments.mean.ravel(), mean, atol=1e-13)
    np.testing.assert_allclose(moments.variance.ravel(), variance, atol=1e-13)


def test_leave_one_out_is_unbiased_and_the_batch_mean_is_scaled():
    world = figure1_world()
    logits = random_logits(world, 13)
    exact = expected_return_gradient(world, logits, 4).numpy()
    loo = gradient_variance.group_gradient_moments(world, logits, 4, 4, "rloo", reward_to_go=False)
    mean = gradient_variance.group_gradient_moments(world, logits, 4, 4, "mean", reward_to_go=False)
    np.testing.assert_allclose(loo.mean, exact, atol=1e-12)
    # Full return, gamma = 1: the batch mean is (K - 1)/K times the leave-one-out estimator.
    np.testing.assert_allclose(mean.mean, 0.75 * exact, atol=1e-12)
    assert math.isclose(mean.total_variance, 0.75 ** 2 * loo.total_variance, rel_tol=1e-9)


# ------------------------------------------------------------------- Monte Carlo
def test_monte_carlo_gradient_is_within_six_standard_errors_of_the_exact_mean():
    # Exact per-component variance by enumeration; |mean - exact| <= 6 sigma / sqrt(N) per component.
    # For a normal mean P(|Z| > 6) = 2e-9, so over 64 components a correct estimator fails with
    # probability below 1.3e-7 (the CLT is accurate here: N = 4000 bounded summands).  Fixed seed.
    world = figure1_world()
    logits = random_logits(world, 14)
    horizon, n = 6, 4000
    exact = gradient_variance.gradient_moments(world, logits, horizon)
    estimate = gradient_variance.estimate_gradient(world, logits, n, seed=15, horizon=horizon)
    bound = 6.0 * np.sqrt(exact.variance / n) + 1e-12
    assert np.all(np.abs(estimate.mean - exact.mean) <= bound)
    assert estimate.samples.shape == (n, 16, 4)
    np.testing.assert_allclose(estimate.mean, estimate.samples.mean(axis=0))


def test_monte_carlo_catches_a_flipped_sign():
    world = figure1_world()
    logits = random_logits(world, 14)
    exact = gradient_variance.gradient_moments(world, logits, 6)
    estimate = gradient_variance.estimate_gradient(world, logits, 4000, seed=15, horizon=6)
    bound = 6.0 * np.sqrt(exact.variance / 4000) + 1e-12
    assert not np.all(np.abs(-estimate.mean - exact.mean) <= bound)


def test_z_scores():
    world = figure1_world()
    logits = random_logits(world, 16)
    estimate = gradient_variance.estimate_gradient(world, logits, 50, seed=1, horizon=5)
    z = estimate.z_scores(estimate.mean)
    np.testing.assert_array_equal(z, np.zeros_like(z))


# ------------------------------------------------------------------ the update field
def test_update_field_with_gamma_t_is_the_gradient_and_its_jacobian_is_symmetric():
    world = corridor_world(3, reward=1.0, step_cost=-0.2, gamma=0.8)
    logits = random_logits(world, 17)
    np.testing.assert_allclose(gradient_variance.update_field(world, logits, gamma_t=True),
                               gradient_variance.exact_gradient(world, logits), atol=1e-12)
    hessian = gradient_variance.update_field_jacobian(world, logits, gamma_t=True)
    assert gradient_variance.asymmetry(hessian) < 1e-6


def test_notes_update_field_is_not_a_gradient_below_gamma_one():
    world = corridor_world(3, reward=1.0, step_cost=-0.2, gamma=0.8)
    logits = random_logits(world, 17)
    assert gradient_variance.asymmetry(gradient_variance.update_field_jacobian(world, logits, gamma_t=False)) > 1e-3
    at_one = corridor_world(3, reward=1.0, step_cost=-0.2, gamma=1.0)
    assert gradient_variance.asymmetry(gradient_variance.update_field_jacobian(at_one, logits, gamma_t=False)) < 1e-6


def test_fixed_sample_surrogate_value_and_gradient_at_the_sampling_point():
    world = figure1_world(gamma=0.9)
    logits = random_logits(world, 18)
    value = gradient_variance.fixed_sample_surrogate_of_logits(world, logits, logits)
    assert math.isclose(value, surrogate_objective(world, softmax_policy(logits)), rel_tol=1e-10)
    theta = torch.tensor(logits, requires_grad=True)
    (gradient,) = torch.autograd.grad(gradient_variance.fixed_sample_surrogate_of_logits(world, logits, theta), theta)
    want = surrogate_gradient_fixed_sampling(world, logits, gamma_t=False).numpy()
    np.testing.assert_allclose(gradient.numpy(), want, atol=1e-10)
    other = random_logits(world, 19)
    assert gradient_variance.fixed_sample_surrogate_of_logits(world, logits, other) != value


def test_compare_directions():
    comparison = gradient_variance.compare_directions([1.0, 0.0], [1.0, 1.0])
    assert math.isclose(comparison.angle_degrees, 45.0)
    assert math.isclose(comparison.difference_norm, 1.0)
    assert math.isclose(comparison.relative_difference, 1.0)
    assert math.isclose(comparison.norm_b, math.sqrt(2))


# --------------------------------------------------------------------- bad input
def test_bad_input_messages():
    world = figure1_world()
    trajectory = world.walk("→↑→→")
    with pytest.raises(ValueError, match=r"logits must have shape \(S, A\) = \(16, 4\), got \(3, 4\)"):
        gradient_variance.trajectory_gradient(world, np.zeros((3, 4)), trajectory)
    bad = np.zeros((16, 4))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"logits\[2, 1\] = nan"):
        gradient_variance.gradient_moments(world, bad, 3)
    with pytest.raises(ValueError, match=r"unknown baseline 'mean'; valid baselines are \('none', 'value'\)"):
        gradient_variance.trajectory_gradient(world, np.zeros((16, 4)), trajectory, baseline="mean")
    with pytest.raises(ValueError, match=r"baseline array must have shape \(S,\) = \(16,\)"):
        gradient_variance.trajectory_gradient(world, np.zeros((16, 4)), trajectory, baseline=np.zeros(5))
    with pytest.raises(ValueError, match="group_size must be at least 2"):
        gradient_variance.group_gradient_moments(world, np.zeros((16, 4)), 3, 1)
    with pytest.raises(TypeError, match="group_size must be an integer"):
        gradient_variance.group_gradient_moments(world, np.zeros((16, 4)), 3, 2.5)
    message = r"unknown group_baseline 'median'; valid group_baselines are \('mean', 'rloo'\)"
    with pytest.raises(ValueError, match=message):
        gradient_variance.group_gradient_moments(world, np.zeros((16, 4)), 3, 2, "median")
    with pytest.raises(ValueError, match="the same number of entries, got 2 and 3"):
        gradient_variance.compare_directions([1, 2], [1, 2, 3])
    with pytest.raises(ValueError, match="the baseline table has 2 rows"):
        gradient_variance.trajectory_gradient(world, np.zeros((16, 4)), trajectory, baseline=np.zeros((2, 16)))
    with pytest.raises(ValueError, match="at least one trajectory"):
        gradient_variance.batch_of([])
