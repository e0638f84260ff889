"""Tests of reinforce_edu.occupancy against exact enumeration and against sampling.

Statistical checks use bounds from the EXACT variance (enumeration or the DP
second moment) with a z large enough that a correct implementation fails with
probability below 1e-6 per test (union bound over the comparisons stated at
each test); the seeds are fixed, so the tests are deterministic.
"""

import math

import numpy as np
import pytest
import torch
from helpers import random_policy

from reinforce_edu.gridworld import GridWorld, corridor_world, figure1_world, slippery_world
from reinforce_edu.monte_carlo import estimate_expected_return
from reinforce_edu.objective import return_moments, trajectory_moments
from reinforce_edu.occupancy import (
    expected_visits,
    final_state_distribution,
    final_state_frequencies,
    observed_transitions,
    return_variance,
    visit_frequencies,
)
from reinforce_edu.policies import uniform_policy
from reinforce_edu.sampling import rollout_batch
from reinforce_edu.trajectories import enumerate_trajectories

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


def enumerated(world, policy, horizon):
    return list(enumerate_trajectories(world, policy, horizon))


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


@pytest.mark.parametrize("world_index", range(4))
@pytest.mark.parametrize("discount", [1.0, 0.9, 0.5])
def test_discounted_visits_equal_enumeration_and_the_dense_solve(world_index, discount):
    """eta(s) = sum_t w^t d_t(s): by enumeration (each visit at time t weighs w^t), and without a horizon the dense
    textbook solve eta^T (I - w P_pi) = rho_0^T on the live states (what gradient_variance.discounted_visits did)."""
    world = tiny_worlds()[world_index]
    mdp = world.to_mdp()
    policy = random_policy(world, 30 + world_index)
    for horizon in (0, 1, 4):
        visits = np.zeros(mdp.n_states)
        for trajectory, probability in enumerated(world, policy, horizon):
            for t, s in enumerate(trajectory.states[:-1]):
                visits[s] += probability * discount ** t
        np.testing.assert_allclose(expected_visits(world, policy, horizon, discount), visits, atol=1e-12)
        rows = expected_visits(world, policy, horizon, discount, every_step=True)
        assert rows.shape == (horizon, mdp.n_states)
        np.testing.assert_allclose(rows.sum(axis=0), visits, atol=1e-12)
    live = ~mdp.terminal
    transition_pi = np.einsum("sa,sak->sk", policy, mdp.transitions)[np.ix_(live, live)]
    dense = np.zeros(mdp.n_states)
    dense[live] = np.linalg.solve((np.eye(live.sum()) - discount * transition_pi).T, mdp.initial[live])
    np.testing.assert_allclose(expected_visits(world, policy, discount=discount), dense, rtol=1e-12, atol=1e-14)


def test_expected_visits_of_a_tensor_policy_are_differentiable_and_equal_the_numpy_ones():
    world = tiny_worlds()[2]
    policy = random_policy(world, 3)
    tensor = torch.tensor(policy, requires_grad=True)
    for horizon in (None, 3):
        for discount in (1.0, 0.9):
            visits = expected_visits(world, tensor, horizon, discount)
            np.testing.assert_allclose(visits.detach().numpy(), expected_visits(world, policy, horizon, discount),
                                       rtol=1e-12, atol=1e-14)
            (gradient,) = torch.autograd.grad(visits.sum(), tensor)  # d E[T] / d pi exists
            assert torch.isfinite(gradient).all() and gradient.abs().sum() > 0


def test_discounted_visits_need_no_termination_and_reject_a_bad_discount():
    world = figure1_world()
    stuck = np.zeros((16, 4))
    stuck[:, 2] = 1.0  # always left: (0, 0) bumps forever, so 1 + w + w^2 + ... = 1 / (1 - w) visits there
    assert expected_visits(world, stuck, discount=0.5)[world.state_index((0, 0))] == pytest.approx(2.0, abs=1e-12)
    with pytest.raises(ValueError, match=r"discount must lie in \[0, 1\], got 1.5"):
        expected_visits(world, stuck, discount=1.5)
    with pytest.raises(ValueError, match="every_step=True needs a finite horizon"):
        expected_visits(world, stuck, discount=0.5, every_step=True)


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
        refusal = r"can loop forever: \(0,0\) --←--> \(0,0\)\. Its value would be undefined or infinite\. Pass a finite"
        with pytest.raises(ValueError, match=refusal):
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
        bound = Z * math.sqrt(moments.variance / n) + 1e-12
        assert abs(visit_frequencies(batch, mdp.n_states)[s] - moments.mean) <= bound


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
