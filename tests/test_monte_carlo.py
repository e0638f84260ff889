"""Tests of reinforce_edu.monte_carlo: estimates of J and of the surrogate, and the Monte Carlo study.

False-failure probabilities: each statistical check uses a Bernstein bound (or a normal bound at z = 6) with the
EXACT variance (from enumeration or the DP second moment), at a stated false-failure probability of 1e-6 or less
per test; seeds are fixed, so every run draws the same samples and the tests are deterministic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import random_mdp, random_policy
from properties import bernstein_radius

from reinforce_edu.gridworld import LEFT, corridor_world, figure1_world, slippery_world
from reinforce_edu.monte_carlo import (
    Estimate,
    MonteCarloStudy,
    estimate_expected_return,
    estimate_surrogate_objective,
    monte_carlo_study,
)
from reinforce_edu.objective import expected_return, return_moments, surrogate_objective, trajectory_surrogate
from reinforce_edu.policies import deterministic_policy, uniform_policy
from reinforce_edu.sampling import rollout_batch
from reinforce_edu.trajectories import enumerate_trajectories

# Two-sided normal tail of z = 6 is 2e-9: with at most 100 comparisons per test
# the chance that a correct implementation fails a test is below 1e-6.
Z = 6.0


# ------------------------------------------------------------------ Monte Carlo
# False-failure probabilities: each statistical check below uses a Bernstein bound with the EXACT variance
# (from enumeration) and the exact range of the statistic, at delta = 1e-7 per check; with at most ten checks
# per test (union bound) a test fails by bad luck with probability <= 1e-6.  Seeds are fixed, so every run
# draws the same samples: the tests are deterministic.
DELTA = 1e-7


def exact_distribution(mdp, policy, horizon, statistic):
    values, probabilities = [], []
    for trajectory, probability in enumerate_trajectories(mdp, policy, horizon):
        values.append(statistic(trajectory))
        probabilities.append(probability)
    return np.array(values), np.array(probabilities)


def check_mean_and_standard_error(estimate: Estimate, values: np.ndarray, probabilities: np.ndarray):
    mean = float(probabilities @ values)
    deviation = values - mean
    variance = float(probabilities @ deviation**2)
    bound = float(np.abs(deviation).max())
    n = estimate.n
    # the mean
    radius = bernstein_radius(variance, bound, n, DELTA)
    assert variance > 1e-3  # a statistic with spread, or the check would be empty
    assert abs(estimate.value - mean) <= radius + 1e-12, (estimate, mean, radius)
    # the standard error: s^2 = n/(n-1) [mean of (X - mu)^2 - (mean - mu)^2], each piece bounded by Bernstein
    squared = deviation**2
    variance_of_squared = float(probabilities @ (squared - variance) ** 2)
    radius_squared = bernstein_radius(variance_of_squared, float(np.abs(squared - variance).max()), n, DELTA)
    low = n / (n - 1) * (variance - radius_squared - radius**2)
    high = n / (n - 1) * (variance + radius_squared)
    assert low <= estimate.standard_error**2 * n <= high, (estimate.standard_error**2 * n, low, high)


MONTE_CARLO = [
    ("figure1 uniform", lambda: figure1_world().to_mdp(), uniform_policy, 6),
    ("slippery gamma 0.9", lambda: slippery_world(gamma=0.9).to_mdp(), random_policy, 4),
    ("random mdp", lambda: random_mdp(1), random_policy, 4),
]


@pytest.mark.parametrize("name, make_mdp, make_policy, horizon", MONTE_CARLO, ids=[c[0] for c in MONTE_CARLO])
def test_monte_carlo_expected_return_agrees_with_the_exact_value(name, make_mdp, make_policy, horizon):
    mdp = make_mdp()
    policy = make_policy(mdp)
    estimate = estimate_expected_return(mdp, policy, 20_000, seed=12345, horizon=horizon)
    assert estimate.n == 20_000 and estimate.samples.shape == (20_000,)
    values, probabilities = exact_distribution(mdp, policy, horizon, lambda t: t.total_return(mdp.gamma))
    assert float(probabilities @ values) == pytest.approx(expected_return(mdp, policy, horizon), abs=1e-9)
    check_mean_and_standard_error(estimate, values, probabilities)


@pytest.mark.parametrize("name, make_mdp, make_policy, horizon", MONTE_CARLO, ids=[c[0] for c in MONTE_CARLO])
@pytest.mark.parametrize("gamma_t", [False, True])
def test_monte_carlo_surrogate_agrees_with_the_exact_value(name, make_mdp, make_policy, horizon, gamma_t):
    mdp = make_mdp()
    policy = make_policy(mdp)
    estimate = estimate_surrogate_objective(mdp, policy, 20_000, seed=777, horizon=horizon, gamma_t=gamma_t)
    values, probabilities = exact_distribution(
        mdp, policy, horizon, lambda t: trajectory_surrogate(t, policy, mdp.gamma, gamma_t)
    )
    exact = surrogate_objective(mdp, policy, horizon, gamma_t=gamma_t)
    assert float(probabilities @ values) == pytest.approx(exact, abs=1e-9)
    check_mean_and_standard_error(estimate, values, probabilities)


def test_monte_carlo_samples_are_the_statistics_of_the_sampled_trajectories():
    mdp = slippery_world(gamma=0.9).to_mdp()
    policy = random_policy(mdp)
    trajectories = rollout_batch(mdp, policy, 50, seed=4).to_trajectories()
    returns = estimate_expected_return(mdp, policy, 50, seed=4)
    np.testing.assert_allclose(returns.samples, [t.total_return(0.9) for t in trajectories], atol=1e-12)
    assert returns.value == pytest.approx(float(np.mean(returns.samples)))
    assert returns.standard_error == pytest.approx(float(np.std(returns.samples, ddof=1) / math.sqrt(50)))
    surrogate = estimate_surrogate_objective(mdp, policy, 50, seed=4, gamma_t=True)
    by_trajectory = [trajectory_surrogate(t, policy, 0.9, True) for t in trajectories]
    np.testing.assert_allclose(surrogate.samples, by_trajectory, atol=1e-10)
    # the same seed gives the same estimate; another seed another one
    assert estimate_expected_return(mdp, policy, 50, seed=4).value == returns.value
    assert estimate_expected_return(mdp, policy, 50, seed=5).value != returns.value


def test_estimate_record():
    estimate = Estimate(2.0, 0.5, 10, np.zeros(10))
    assert estimate.interval() == pytest.approx((2.0 - 0.98, 2.0 + 0.98))
    assert estimate.interval(2.0) == pytest.approx((1.0, 3.0))
    assert "Estimate(2 ± 0.5, n=10)" == repr(estimate)
    single = estimate_expected_return(figure1_world(), uniform_policy(figure1_world()), 1, seed=0, horizon=3)
    assert single.n == 1 and math.isnan(single.standard_error)


def test_monte_carlo_of_a_looping_policy_without_horizon_raises():
    world = figure1_world()
    with pytest.raises(ValueError, match=r"did not terminate within max_steps = 100"):
        estimate_expected_return(world, deterministic_policy(world, [LEFT] * 16), 10, seed=0, max_steps=100)


# ---------------------------------------------------------------- monte_carlo_study
def test_monte_carlo_study_records_the_library_estimates_and_the_exact_values():
    world = corridor_world(3, reward=2.0, step_cost=-1.0, slip=0.2)
    policy = random_policy(world, 1)
    study = monte_carlo_study(world, policy, ns=(5, 50), seeds=[3, 4, 9], horizon=4)
    assert isinstance(study, MonteCarloStudy)
    assert study.estimates.shape == study.standard_errors.shape == (2, 3)
    assert study.ns == (5, 50) and study.seeds == (3, 4, 9)
    direct = estimate_expected_return(world, policy, 50, seed=np.random.default_rng([4, 50]), horizon=4)
    assert study.estimates[1, 1] == direct.value and study.standard_errors[1, 1] == direct.standard_error
    moments = return_moments(world, policy, 4)
    assert study.exact == pytest.approx(moments.mean, abs=1e-12)
    assert study.std == pytest.approx(moments.std, rel=1e-10)
    np.testing.assert_allclose(study.predicted_standard_errors, moments.std / np.sqrt([5, 50]))
    np.testing.assert_allclose(study.errors, study.estimates - moments.mean)
    again = monte_carlo_study(world, policy, ns=(5, 50), seeds=[3, 4, 9], horizon=4)
    np.testing.assert_array_equal(again.estimates, study.estimates)  # deterministic


def test_monte_carlo_estimates_centre_on_j_with_spread_sigma_over_root_n():
    world = figure1_world()
    policy = uniform_policy(world)
    study = monte_carlo_study(world, policy, ns=(10, 160), seeds=200)
    assert study.seeds == tuple(range(200))
    assert study.exact == pytest.approx(expected_return(world, policy))
    for i, n in enumerate(study.ns):
        # The mean of 200 independent estimates has standard deviation sigma / sqrt(200 n): 2 comparisons at z = 6.
        assert abs(study.estimates[i].mean() - study.exact) <= Z * study.std / math.sqrt(200 * n)
    # 16 times more samples: the RMS error shrinks by about 4 (the 1/sqrt(N) law).  Each RMS over 200 runs has a
    # relative standard deviation of about sqrt((kurtosis - 1) / (4 * 200)), below 0.06 here (the estimates'
    # kurtosis is about 3.5 at N = 10), so a 40% miss on either is more than 6 of them: probability below 1e-6.
    ratio = study.rms_errors[0] / study.rms_errors[1]
    assert 4 / 1.4 / 1.4 < ratio < 4 * 1.4 * 1.4
    assert np.all(study.fraction_within(2.0) > 0.8)


@pytest.mark.parametrize(
    "ns, seeds, match",
    [((), 3, "ns must be a non-empty sequence"), ((10, 0), 3, r"ns\[1\] must be a positive integer, got 0"),
     ((10,), 0, r"seeds \(a count\) must be a positive integer, got 0"),
     ((10,), [], "seeds must not be empty")],
)
def test_monte_carlo_study_rejects_bad_sizes(ns, seeds, match):
    world = corridor_world(3)
    with pytest.raises(ValueError, match=match):
        monte_carlo_study(world, uniform_policy(world), ns, seeds, horizon=3)


def test_select_keeps_the_chosen_sample_sizes():
    world = corridor_world(3)
    study = monte_carlo_study(world, uniform_policy(world), ns=(2, 4, 8), seeds=3, horizon=3)
    part = study.select([8, 2])
    assert part.ns == (8, 2) and part.seeds == study.seeds
    np.testing.assert_array_equal(part.estimates, study.estimates[[2, 0]])
    np.testing.assert_array_equal(part.standard_errors, study.standard_errors[[2, 0]])
    assert (part.exact, part.std) == (study.exact, study.std)
    with pytest.raises(ValueError, match=r"N = 5 is not one of the study's sample sizes \(2, 4, 8\)"):
        study.select([5])
