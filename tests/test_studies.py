"""Tests of reinforce_edu.studies against exact enumeration and against sampling.

Statistical checks use bounds from the EXACT variance (enumeration or the DP
second moment) with a z large enough that a correct implementation fails with
probability below 1e-6 per test (union bound over the comparisons stated at
each test); the seeds are fixed, so the tests are deterministic.
"""

import math

import numpy as np
import pytest

from reinforce_edu import (
    GridWorld,
    TabularMDP,
    corridor_world,
    enumerate_trajectories,
    estimate_expected_return,
    expected_return,
    figure1_world,
    return_moments,
    rollout_batch,
    slippery_world,
    softmax_policy,
    trajectory_moments,
    uniform_policy,
)
from reinforce_edu.studies import (
    MonteCarloStudy,
    expected_visits,
    final_state_distribution,
    final_state_frequencies,
    monte_carlo_study,
    observed_transitions,
    policy_with_probabilities,
    return_variance,
    sample_action,
    visit_frequencies,
    with_start,
)

# Two-sided normal tail of z = 6 is 2e-9: with at most 100 comparisons per test
# the chance that a correct implementation fails a test is below 1e-6.
Z = 6.0


def tiny_worlds():
    """Small worlds with slip, step costs, discounting and an extra terminal."""
    two_goals = GridWorld(("G.", "SP"), {"G": 3.0, "P": -2.0}, step_cost=-0.5, slip=0.3, gamma=0.9)
    return [
        corridor_world(3, reward=2.0, step_cost=-1.0, slip=0.2),
        corridor_world(2, reward=1.0, step_cost=0.0, gamma=0.5),
        two_goals,
        GridWorld(("..G", "S.."), {"G": 1.0}, slip=0.2, slip_rule="veer_left", gamma=0.95),
    ]


def random_policy(world, seed):
    mdp = world.to_mdp()
    return softmax_policy(np.random.default_rng(seed).normal(size=(mdp.n_states, mdp.n_actions)))


def enumerated(world, policy, horizon):
    return list(enumerate_trajectories(world, policy, horizon))


# ------------------------------------------------------------------ sample_action
def test_sample_action_cuts_the_unit_interval_into_pieces_of_the_probabilities():
    probs = [0.4, 0.3, 0.2, 0.1]  # cumulative 0.4, 0.7, 0.9, 1.0
    assert [sample_action(probs, u) for u in (0.0, 0.39, 0.4, 0.69, 0.7, 0.89, 0.9, 0.999)] == [0, 0, 1, 1, 2, 2, 3, 3]


def test_sample_action_never_returns_an_action_of_probability_zero():
    assert sample_action([0.0, 1.0, 0.0], 0.0) == 1
    assert sample_action([0.5, 0.0, 0.5], 0.5) == 2


def test_sample_action_frequencies_match_the_probabilities():
    probs = np.array([0.4, 0.3, 0.2, 0.1])
    u = np.random.default_rng(0).random(20_000)
    counts = np.bincount([sample_action(probs, x) for x in u], minlength=4)
    bound = Z * np.sqrt(probs * (1 - probs) / len(u))  # 4 comparisons
    assert np.all(np.abs(counts / len(u) - probs) <= bound)


@pytest.mark.parametrize(
    "probs, u, match",
    [
        ([0.5, 0.6], 0.1, "must sum to 1"),
        ([1.2, -0.2], 0.1, r"probs\[1\] = -0.2"),
        ([[0.5, 0.5]], 0.1, "1-D distribution"),
        ([0.5, 0.5], 1.0, r"u must lie in \[0, 1\), got 1.0"),
        ([0.5, 0.5], -0.1, r"u must lie in \[0, 1\)"),
    ],
)
def test_sample_action_rejects_bad_input(probs, u, match):
    with pytest.raises(ValueError, match=match):
        sample_action(probs, u)


# --------------------------------------------------------- with_start, policies
def test_with_start_moves_rho_0_and_keeps_the_dynamics():
    world = figure1_world()
    mdp = world.to_mdp()
    moved = with_start(world, (2, 3))
    s = world.state_index((2, 3))
    assert moved.initial[s] == 1.0 and moved.initial.sum() == 1.0
    np.testing.assert_array_equal(moved.transitions, mdp.transitions)
    np.testing.assert_array_equal(moved.rewards, mdp.rewards)
    np.testing.assert_array_equal(with_start(mdp, s).initial, moved.initial)


def test_with_start_rejects_bad_starts():
    with pytest.raises(ValueError, match=r"start must be a state index in \[0, 16\), got 16"):
        with_start(figure1_world(), 16)
    with pytest.raises(TypeError, match="needs a grid world"):
        with_start(figure1_world().to_mdp(), (0, 0))


def test_policy_with_probabilities_sets_the_chosen_entries_and_spreads_the_rest():
    world = figure1_world()
    s = world.state_index((0, 0))
    policy = policy_with_probabilities(world, {s: (0, 0.4)})
    np.testing.assert_allclose(policy[s], [0.4, 0.2, 0.2, 0.2])
    np.testing.assert_allclose(np.delete(policy, s, axis=0), 0.25)
    base = softmax_policy(np.arange(64.0).reshape(16, 4) / 10)
    np.testing.assert_allclose(np.delete(policy_with_probabilities(world, {s: (1, 1.0)}, base=base), s, axis=0),
                               np.delete(base, s, axis=0))


@pytest.mark.parametrize(
    "choices, match",
    [({16: (0, 0.5)}, "state 16 is not a state index"), ({0: (4, 0.5)}, "action 4 of state 0"),
     ({0: (0, 1.5)}, r"must lie in \[0, 1\], got 1.5")],
)
def test_policy_with_probabilities_rejects_bad_choices(choices, match):
    with pytest.raises(ValueError, match=match):
        policy_with_probabilities(figure1_world(), choices)


# ------------------------------------------------------- exact: against enumeration
@pytest.mark.parametrize("world_index", range(4))
@pytest.mark.parametrize("horizon", [0, 1, 2, 4])
def test_expected_visits_and_final_states_equal_enumeration(world_index, horizon):
    world = tiny_worlds()[world_index]
    mdp = world.to_mdp()
    policy = random_policy(world, world_index)
    visits = np.zeros(mdp.n_states)
    final = np.zeros(mdp.n_states)
    for trajectory, probability in enumerated(world, policy, horizon):
        for s in trajectory.states[:-1]:
            visits[s] += probability
        final[trajectory.states[-1]] += probability
    np.testing.assert_allclose(expected_visits(world, policy, horizon), visits, atol=1e-12)
    np.testing.assert_allclose(final_state_distribution(world, policy, horizon), final, atol=1e-12)
    assert math.isclose(final_state_distribution(world, policy, horizon).sum(), 1.0, abs_tol=1e-12)


@pytest.mark.parametrize("world_index", range(4))
@pytest.mark.parametrize("horizon", [0, 1, 3, 5])
def test_return_variance_equals_enumeration(world_index, horizon):
    world = tiny_worlds()[world_index]
    policy = random_policy(world, 10 + world_index)
    moments = return_moments(world, policy, horizon)
    assert math.isclose(return_variance(world, policy, horizon), moments.variance, rel_tol=1e-10, abs_tol=1e-12)


@pytest.mark.parametrize("world_index", range(4))
def test_without_horizon_is_the_limit_of_long_horizons(world_index):
    world = tiny_worlds()[world_index]
    policy = random_policy(world, 20 + world_index)
    np.testing.assert_allclose(expected_visits(world, policy), expected_visits(world, policy, 600), rtol=1e-9)
    np.testing.assert_allclose(final_state_distribution(world, policy), final_state_distribution(world, policy, 600),
                               atol=1e-9)
    assert math.isclose(return_variance(world, policy), return_variance(world, policy, 600), rel_tol=1e-8)


def test_expected_visits_sum_to_the_expected_length():
    world = figure1_world()
    policy = uniform_policy(world)
    mean_length = trajectory_moments(world, policy, 5, lambda t: t.length).mean
    assert math.isclose(expected_visits(world, policy, 5).sum(), mean_length, rel_tol=1e-12)


def test_a_deterministic_policy_puts_all_final_mass_on_its_terminal():
    world = figure1_world()
    walk = world.walk("→↑→→")
    policy = np.full((16, 4), 0.25)
    for s, a in zip(walk.states[:-1], walk.actions):
        policy[s] = np.eye(4)[a]
    final = final_state_distribution(world, policy)
    assert final[world.state_index((3, 1))] == pytest.approx(1.0, abs=1e-12)
    assert return_variance(world, policy) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(expected_visits(world, policy)[list(walk.states[:-1])], 1.0)


def test_no_horizon_refuses_a_policy_that_can_loop_forever():
    world = figure1_world()
    stuck = np.zeros((16, 4))
    stuck[:, 2] = 1.0  # always left: bumps at (0, 0) forever
    for function in (expected_visits, final_state_distribution, return_variance):
        with pytest.raises(ValueError, match=r"can loop forever: \(0,0\) --←--> \(0,0\). Pass a finite horizon="):
            function(world, stuck)
    assert expected_visits(world, stuck, 7)[world.state_index((0, 0))] == 7.0


def test_horizon_must_be_a_non_negative_integer():
    with pytest.raises(ValueError, match="horizon must be non-negative, got -1"):
        expected_visits(figure1_world(), uniform_policy(figure1_world()), -1)
    with pytest.raises(TypeError, match="horizon must be an integer or None"):
        return_variance(figure1_world(), uniform_policy(figure1_world()), 2.5)


def test_return_variance_of_a_world_too_large_to_enumerate_matches_sampling():
    world = figure1_world(gamma=0.9)
    policy = uniform_policy(world)
    variance = return_variance(world, policy)
    samples = estimate_expected_return(world, policy, 40_000, seed=3).samples
    # The sample variance of n draws has standard deviation about sqrt((m4 - var^2) / n), and the fourth central
    # moment m4 is at most (range of G_0)^4 = 15^4 (G_0 lies in [-10, 5] with gamma = 0.9 and rewards in [-1, 5]).
    # With z = 6 a correct implementation fails with probability below 1e-6.
    assert abs(np.var(samples) - variance) <= Z * math.sqrt(15.0 ** 4 / len(samples))


# --------------------------------------------------------------- sampled counterparts
def test_sampled_final_states_and_visits_agree_with_the_exact_ones():
    world = corridor_world(3, reward=2.0, step_cost=-1.0, slip=0.2)
    mdp = world.to_mdp()
    policy = random_policy(world, 5)
    horizon, n = 4, 20_000
    batch = rollout_batch(world, policy, n, seed=11, horizon=horizon)
    final = final_state_distribution(world, policy, horizon)
    bound = Z * np.sqrt(final * (1 - final) / n)  # 3 comparisons
    assert np.all(np.abs(final_state_frequencies(batch, mdp.n_states) - final) <= bound + 1e-12)
    for s in range(mdp.n_states):  # 3 more comparisons, each with the exact variance of the visit count
        moments = trajectory_moments(world, policy, horizon, lambda t, s=s: sum(x == s for x in t.states[:-1]))
        assert moments.mean == pytest.approx(expected_visits(world, policy, horizon)[s], abs=1e-12)
        assert abs(visit_frequencies(batch, mdp.n_states)[s] - moments.mean) <= Z * math.sqrt(moments.variance / n) + 1e-12


def test_observed_transitions_estimate_p_whatever_the_policy():
    world = slippery_world(0.2)
    mdp = world.to_mdp()
    comparisons = 0
    for seed, policy in enumerate([uniform_policy(world), random_policy(world, 7)]):
        batch = rollout_batch(world, policy, 3_000, seed=seed)
        counts, rewards = observed_transitions(batch, mdp.n_states, mdp.n_actions)
        seen = counts > 0
        np.testing.assert_array_equal(rewards[seen], mdp.rewards[seen])
        assert np.all(mdp.transitions[seen] > 0)  # nothing impossible was observed
        for s, a in zip(*np.nonzero(counts.sum(axis=2) >= 200)):
            total = counts[s, a].sum()
            # Hoeffding: P(|p_hat - p| >= t) <= 2 exp(-2 n t^2) = 1e-9 per outcome; at most 1000 outcomes
            # are compared in this test, so a correct sampler fails it with probability below 1e-6.
            t = math.sqrt(math.log(2 / 1e-9) / (2 * total))
            assert np.all(np.abs(counts[s, a] / total - mdp.transitions[s, a]) <= t)
            comparisons += 1
    assert 10 <= comparisons <= 1000 // 3  # each (s, a) compares at most 3 outcomes


def test_frequency_helpers_reject_a_batch_from_a_larger_world():
    batch = rollout_batch(figure1_world(), uniform_policy(figure1_world()), 5, seed=0)
    with pytest.raises(ValueError, match=r"outside \[0, 3\)"):
        final_state_frequencies(batch, 3)
    with pytest.raises(ValueError, match=r"outside \[0, 3\)"):
        visit_frequencies(batch, 3)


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
    [((), 3, "ns must be a non-empty sequence"), ((10, 0), 3, "positive sample sizes"), ((10,), 0, "seeds must be a positive count"),
     ((10,), [], "seeds must not be empty")],
)
def test_monte_carlo_study_rejects_bad_sizes(ns, seeds, match):
    world = corridor_world(3)
    with pytest.raises(ValueError, match=match):
        monte_carlo_study(world, uniform_policy(world), ns, seeds, horizon=3)


def test_with_start_mdp_is_a_valid_tabular_mdp():
    assert isinstance(with_start(corridor_world(3), 1), TabularMDP)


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
