"""Tests of reinforce_edu.objective: J and the notes' surrogate, by enumeration and by DP.

Their Monte Carlo estimates are tested in test_monte_carlo.py.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import torch
from helpers import random_logits, random_mdp, random_policy

from reinforce_edu.gridworld import LEFT, RIGHT, UP, GridWorld, corridor_world, figure1_world, slippery_world
from reinforce_edu.mdp import TabularMDP
from reinforce_edu.objective import (
    expected_return,
    expected_return_by_enumeration,
    expected_return_gradient,
    fixed_sample_surrogate,
    return_moments,
    surrogate_gradient_fixed_sampling,
    surrogate_moments,
    surrogate_objective,
    surrogate_objective_by_enumeration,
    trajectory_moments,
    trajectory_surrogate,
)
from reinforce_edu.policies import deterministic_policy, policy_with_probabilities, softmax_policy, uniform_policy
from reinforce_edu.trajectories import enumerate_trajectories
from reinforce_edu.values import policy_evaluation


def sparse_policy(mdp):
    """Half of the actions get probability 0 (tests 0 log 0 = 0); the rest share the mass unevenly."""
    policy = np.zeros((mdp.n_states, mdp.n_actions))
    policy[:, 0] = 0.7
    policy[:, 1] = 0.3
    return policy


def die_mdp() -> TabularMDP:
    """One roll of a fair die: from the start, one action, six terminal outcomes paying 1..6."""
    transitions = np.zeros((7, 1, 7))
    transitions[0, 0, 1:] = 1 / 6
    for k in range(1, 7):
        transitions[k, 0, k] = 1.0
    rewards = np.zeros((7, 1, 7))
    rewards[0, 0, 1:] = np.arange(1, 7)
    return TabularMDP(transitions, rewards, 1.0, np.eye(7)[0], np.arange(7) > 0)


# ------------------------------------------------------------------ the notes' numbers
def notes_policy(world):
    """pi = 0.4, 0.3, 0.5, 0.7 on the actions of the Figure 1 walk (the rest of each row shared evenly)."""
    taken = [((0, 0), RIGHT, 0.4), ((1, 0), UP, 0.3), ((1, 1), RIGHT, 0.5), ((2, 1), RIGHT, 0.7)]
    return policy_with_probabilities(world, {world.state_index(cell): (a, p) for cell, a, p in taken})


def test_the_notes_single_trajectory_sum_is_minus_10():
    world = figure1_world()
    walk = world.walk("→↑→→")
    value = trajectory_surrogate(walk, notes_policy(world), gamma=1.0)
    assert value == pytest.approx(-10.0, abs=0.01)
    exact = 2 * math.log(0.4) + 3 * math.log(0.3) + 4 * math.log(0.5) + 5 * math.log(0.7)
    assert value == pytest.approx(exact, abs=1e-12)


def test_single_trajectory_sum_with_discounting_and_gamma_t():
    world = figure1_world()
    walk = world.walk("→↑→→")
    policy = notes_policy(world)
    gamma = 0.9
    returns = [-1 - gamma - gamma**2 + 5 * gamma**3, -1 - gamma + 5 * gamma**2, -1 + 5 * gamma, 5.0]
    logs = [math.log(p) for p in (0.4, 0.3, 0.5, 0.7)]
    plain = sum(g * log for g, log in zip(returns, logs))
    assert trajectory_surrogate(walk, policy, gamma) == pytest.approx(plain, abs=1e-12)
    weighted = sum(gamma**t * g * log for t, (g, log) in enumerate(zip(returns, logs)))
    assert trajectory_surrogate(walk, policy, gamma, gamma_t=True) == pytest.approx(weighted, abs=1e-12)


def test_expected_value_of_a_fair_die_is_3_5():
    mdp = die_mdp()
    policy = np.ones((7, 1))
    assert expected_return(mdp, policy) == 3.5
    assert expected_return(mdp, policy, horizon=1) == 3.5
    assert expected_return_by_enumeration(mdp, policy, 1) == 3.5
    pairs = list(enumerate_trajectories(mdp, policy, 1))
    assert sorted(t.rewards for t, _ in pairs) == [(k,) for k in (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)]
    assert all(p == pytest.approx(1 / 6) for _, p in pairs)
    moments = return_moments(mdp, policy, 1)
    assert (moments.mean, moments.count) == (3.5, 6)
    assert moments.variance == pytest.approx(35 / 12, abs=1e-12)
    assert moments.std == pytest.approx(math.sqrt(35 / 12), abs=1e-12)


def test_expected_return_of_the_notes_walk_policy_is_2():
    world = figure1_world()
    path = {(0, 0): RIGHT, (1, 0): UP, (1, 1): RIGHT, (2, 1): RIGHT}
    policy = deterministic_policy(world, {world.state_index(c): a for c, a in path.items()})
    assert expected_return(world, policy) == pytest.approx(2.0)
    assert expected_return(world, policy, horizon=4) == pytest.approx(2.0)
    assert expected_return(world, policy, horizon=3) == pytest.approx(-3.0)  # cut before the +5
    assert surrogate_objective(world, policy, horizon=10) == 0.0  # log 1 = 0 on every step


# ------------------------------------------------------------------ enumeration = DP
CASES = [
    ("figure1 uniform", lambda: figure1_world().to_mdp(), uniform_policy, 5),
    ("figure1 sparse", lambda: figure1_world().to_mdp(), sparse_policy, 6),
    ("figure1 random gamma 0.9", lambda: figure1_world(gamma=0.9).to_mdp(), random_policy, 4),
    ("slippery random", lambda: slippery_world().to_mdp(), random_policy, 3),
    ("veer left gamma 0.95",
     lambda: figure1_world(slip=0.2, slip_rule="veer_left", gamma=0.95).to_mdp(), random_policy, 3),
    ("slippery corridor gamma 0.8",
     lambda: corridor_world(4, slip=0.3, step_cost=-0.5, gamma=0.8).to_mdp(), random_policy, 4),
    ("random mdp", lambda: random_mdp(0), random_policy, 4),
    ("random mdp gamma 1", lambda: random_mdp(2, gamma=1.0), random_policy, 4),
]
CASE_IDS = [case[0] for case in CASES]


@pytest.mark.parametrize("name, make_mdp, make_policy, horizon", CASES, ids=CASE_IDS)
def test_expected_return_by_dp_equals_enumeration(name, make_mdp, make_policy, horizon):
    mdp = make_mdp()
    policy = make_policy(mdp)
    for h in (0, 1, horizon):
        by_enumeration = expected_return_by_enumeration(mdp, policy, h)
        assert expected_return(mdp, policy, h) == pytest.approx(by_enumeration, abs=1e-9)
        assert float(mdp.initial @ policy_evaluation(mdp, policy, horizon=h)) == pytest.approx(by_enumeration, abs=1e-9)
        assert return_moments(mdp, policy, h).mean == pytest.approx(by_enumeration, abs=1e-9)


@pytest.mark.parametrize("name, make_mdp, make_policy, horizon", CASES, ids=CASE_IDS)
@pytest.mark.parametrize("gamma_t", [False, True])
def test_surrogate_by_dp_equals_enumeration(name, make_mdp, make_policy, horizon, gamma_t):
    mdp = make_mdp()
    policy = make_policy(mdp)
    for h in (1, horizon):
        by_enumeration = surrogate_objective_by_enumeration(mdp, policy, h, gamma_t=gamma_t)
        assert surrogate_objective(mdp, policy, h, gamma_t=gamma_t) == pytest.approx(by_enumeration, abs=1e-9)
        assert surrogate_moments(mdp, policy, h, gamma_t=gamma_t).mean == pytest.approx(by_enumeration, abs=1e-9)
    assert surrogate_objective(mdp, policy, 0, gamma_t=gamma_t) == 0.0


def test_gamma_t_changes_the_surrogate_when_gamma_is_below_1():
    mdp = figure1_world(gamma=0.9).to_mdp()
    policy = random_policy(mdp)
    assert abs(surrogate_objective(mdp, policy, 4) - surrogate_objective(mdp, policy, 4, gamma_t=True)) > 1e-3


INFINITE = [
    ("figure1 uniform", lambda: figure1_world().to_mdp(), uniform_policy),
    ("figure1 random gamma 0.9", lambda: figure1_world(gamma=0.9).to_mdp(), random_policy),
    ("slippery random", lambda: slippery_world().to_mdp(), random_policy),
    ("random mdp gamma 1", lambda: random_mdp(2, gamma=1.0), random_policy),
]


@pytest.mark.parametrize("name, make_mdp, make_policy", INFINITE, ids=[case[0] for case in INFINITE])
def test_infinite_horizon_is_the_limit_of_long_horizons(name, make_mdp, make_policy):
    mdp = make_mdp()
    policy = make_policy(mdp)
    value = expected_return(mdp, policy)
    assert value == pytest.approx(float(mdp.initial @ policy_evaluation(mdp, policy)), abs=1e-9)
    assert value == pytest.approx(expected_return(mdp, policy, 3000), abs=1e-9)
    for gamma_t in (False, True):
        limit = surrogate_objective(mdp, policy, 3000, gamma_t=gamma_t)
        assert surrogate_objective(mdp, policy, gamma_t=gamma_t) == pytest.approx(limit, abs=1e-8)


def test_expected_return_refuses_a_reachable_loop_with_gamma_1():
    world = figure1_world()
    always_left = deterministic_policy(world, [LEFT] * 16)
    start = time.perf_counter()
    refusal = r"expected_return with gamma = 1 and no horizon.*state \(0,0\) \(index 0\).*loop forever"
    with pytest.raises(ValueError, match=refusal):
        expected_return(world, always_left)
    with pytest.raises(ValueError, match=r"surrogate_objective without a horizon.*state \(0,0\).*--←--> \(0,0\)"):
        surrogate_objective(world, always_left)
    assert time.perf_counter() - start < 1.0
    assert expected_return(world, always_left, horizon=5) == -5.0
    assert expected_return(world.to_mdp().with_gamma(0.5), always_left) == pytest.approx(-2.0)


def test_a_loop_the_policy_never_reaches_does_not_matter_to_j():
    world = figure1_world()
    path = {(0, 0): RIGHT, (1, 0): UP, (1, 1): RIGHT, (2, 1): RIGHT}
    actions = {world.state_index(c): a for c, a in path.items()}
    actions[world.state_index((3, 3))] = RIGHT  # bumps forever, but the walk never goes there
    policy = deterministic_policy(world, actions)
    assert expected_return(world, policy) == pytest.approx(2.0)
    assert surrogate_objective(world, policy) == 0.0
    with pytest.raises(ValueError, match="loop forever"):
        policy_evaluation(world, policy)  # it needs V of every state, and (3,3) (among others) has none


def test_objectives_reject_bad_horizons_and_policies():
    world = figure1_world()
    policy = uniform_policy(world)
    with pytest.raises(ValueError, match="horizon must be non-negative, got -1"):
        expected_return(world, policy, -1)
    with pytest.raises(TypeError, match="horizon must be an integer or None, got 1.5"):
        surrogate_objective(world, policy, 1.5)
    bad = policy.copy()
    bad[1] *= 2
    with pytest.raises(ValueError, match=r"row of state \(1,0\) \(index 1\) sums to 2\.0"):
        expected_return(world, bad)
    nan_policy = torch.tensor(policy)
    nan_policy[2, 1] = float("nan")
    with pytest.raises(ValueError, match=r"policy\[2, 1\] = pi\(↑ \| \(2,0\)\) = nan"):
        expected_return(world, nan_policy)


# ------------------------------------------------------------------ torch and gradients
def test_tensor_policies_give_the_same_numbers_as_arrays():
    mdp = slippery_world(gamma=0.9).to_mdp()
    policy = random_policy(mdp)
    tensor = torch.tensor(policy, requires_grad=True)
    for horizon in (None, 5):
        value = expected_return(mdp, tensor, horizon)
        assert isinstance(value, torch.Tensor) and value.requires_grad
        assert value.detach().item() == pytest.approx(expected_return(mdp, policy, horizon), abs=1e-12)
        for gamma_t in (False, True):
            surrogate = surrogate_objective(mdp, tensor, horizon, gamma_t=gamma_t)
            exact = surrogate_objective(mdp, policy, horizon, gamma_t=gamma_t)
            assert surrogate.detach().item() == pytest.approx(exact, abs=1e-10)


def test_surrogate_gradient_is_finite_at_zero_probabilities():
    mdp = figure1_world().to_mdp()
    tensor = torch.tensor(sparse_policy(mdp), requires_grad=True)
    surrogate_objective(mdp, tensor, horizon=6).backward()
    assert torch.isfinite(tensor.grad).all()


@pytest.mark.parametrize("horizon", [None, 5])
def test_expected_return_gradient_matches_finite_differences(horizon):
    mdp = slippery_world(gamma=0.9).to_mdp()
    logits = random_logits(mdp, seed=3)
    gradient = expected_return_gradient(mdp, logits, horizon).numpy()
    assert gradient.shape == logits.shape
    eps = 1e-6
    numeric = np.zeros_like(logits)
    for s in range(mdp.n_states):
        for a in range(mdp.n_actions):
            step = np.zeros_like(logits)
            step[s, a] = eps
            up = expected_return(mdp, softmax_policy(logits + step), horizon)
            down = expected_return(mdp, softmax_policy(logits - step), horizon)
            numeric[s, a] = (up - down) / (2 * eps)
    np.testing.assert_allclose(gradient, numeric, atol=1e-7)
    assert np.abs(gradient).max() > 1e-3


def test_expected_return_gradient_equals_the_score_function_sum_over_trajectories():
    # grad J = sum_tau P(tau) G_0(tau) sum_t grad log pi(a_t|s_t),
    # with grad_theta_s log softmax(theta_s)_a = e_a - pi(.|s)
    mdp = corridor_world(4, slip=0.3, step_cost=-0.5, gamma=0.8).to_mdp()
    logits = random_logits(mdp, seed=5)
    policy = softmax_policy(logits)
    horizon = 4
    expected = np.zeros_like(logits)
    for trajectory, probability in enumerate_trajectories(mdp, policy, horizon):
        score = np.zeros_like(logits)
        for s, a in zip(trajectory.states[:-1], trajectory.actions):
            score[s] += np.eye(mdp.n_actions)[a] - policy[s]
        expected += probability * trajectory.total_return(mdp.gamma) * score
    np.testing.assert_allclose(expected_return_gradient(mdp, logits, horizon).numpy(), expected, atol=1e-10)


@pytest.mark.parametrize("horizon", [None, 6])
def test_fixed_sampling_surrogate_gradient_with_gamma_t_is_the_policy_gradient(horizon):
    mdp = slippery_world(gamma=0.9).to_mdp()
    logits = random_logits(mdp, seed=7)
    true_gradient = expected_return_gradient(mdp, logits, horizon)
    fixed = surrogate_gradient_fixed_sampling(mdp, logits, horizon, gamma_t=True)
    torch.testing.assert_close(fixed, true_gradient, atol=1e-10, rtol=0)
    # Without the gamma^t weights (the notes' loop) it is a different vector when gamma < 1.
    other = surrogate_gradient_fixed_sampling(mdp, logits, horizon, gamma_t=False)
    assert float((other - true_gradient).abs().max()) > 1e-3


def test_fixed_sampling_gradient_with_gamma_1_needs_no_weights():
    mdp = slippery_world().to_mdp()
    logits = random_logits(mdp, seed=8)
    a = surrogate_gradient_fixed_sampling(mdp, logits, None, gamma_t=False)
    torch.testing.assert_close(a, expected_return_gradient(mdp, logits), atol=1e-9, rtol=0)


@pytest.mark.parametrize("horizon", [None, 4])
@pytest.mark.parametrize("gamma_t", [False, True])
def test_fixed_sample_surrogate_at_its_own_sampling_policy_is_the_surrogate(horizon, gamma_t):
    mdp = slippery_world(gamma=0.9).to_mdp()
    policy = random_policy(mdp, seed=9)
    value = fixed_sample_surrogate(mdp, policy, np.log(policy), horizon, gamma_t=gamma_t)
    assert isinstance(value, float)
    assert value == pytest.approx(surrogate_objective(mdp, policy, horizon, gamma_t=gamma_t), abs=1e-12)


@pytest.mark.parametrize("gamma_t", [False, True])
def test_fixed_sample_surrogate_of_another_policy_equals_enumeration(gamma_t):
    mdp = corridor_world(4, slip=0.3, step_cost=-0.5, gamma=0.8).to_mdp()
    sampling, scored = random_policy(mdp, seed=1), random_policy(mdp, seed=2)
    horizon = 4
    by_enumeration = math.fsum(
        p * trajectory_surrogate(t, scored, mdp.gamma, gamma_t)
        for t, p in enumerate_trajectories(mdp, sampling, horizon)
    )
    value = fixed_sample_surrogate(mdp, sampling, np.log(scored), horizon, gamma_t=gamma_t)
    assert value == pytest.approx(by_enumeration, abs=1e-10)
    assert abs(value - surrogate_objective(mdp, scored, horizon, gamma_t=gamma_t)) > 1e-3  # the sampling matters


@pytest.mark.parametrize("horizon", [None, 6])
def test_the_gradient_of_the_fixed_sample_surrogate_is_the_fixed_sampling_gradient(horizon):
    mdp = slippery_world(gamma=0.9).to_mdp()
    logits = random_logits(mdp, seed=7)
    theta = torch.tensor(logits, requires_grad=True)
    value = fixed_sample_surrogate(mdp, softmax_policy(logits), torch.log_softmax(theta, dim=1), horizon, gamma_t=True)
    assert isinstance(value, torch.Tensor)
    value.backward()
    expected = surrogate_gradient_fixed_sampling(mdp, logits, horizon, gamma_t=True)
    torch.testing.assert_close(theta.grad, expected, atol=1e-12, rtol=0)
    # a tensor sampling policy is held fixed: no gradient flows into it
    sampling = torch.tensor(softmax_policy(logits), requires_grad=True)
    held = fixed_sample_surrogate(mdp, sampling, np.log(softmax_policy(logits)), horizon)
    assert isinstance(held, torch.Tensor) and not held.requires_grad
    plain = fixed_sample_surrogate(mdp, softmax_policy(logits), np.log(softmax_policy(logits)), horizon)
    assert held.item() == pytest.approx(plain, abs=1e-12)


def test_fixed_sample_surrogate_rejects_bad_input():
    world = figure1_world()
    policy = uniform_policy(world)
    with pytest.raises(ValueError, match=r"log_policy must have the shape of the policy, \(16, 4\), got \(16, 3\)"):
        fixed_sample_surrogate(world, policy, np.zeros((16, 3)))
    with pytest.raises(ValueError, match=r"fixed_sample_surrogate without a horizon.*loop forever"):
        fixed_sample_surrogate(world, deterministic_policy(world, [LEFT] * 16), np.log(policy))
    with pytest.raises(ValueError, match=r"row of state \(0,0\) \(index 0\) sums to 0\.5"):
        fixed_sample_surrogate(world, policy / 2, np.log(policy))


# ------------------------------------------------------------------ polynomial DP on a big grid
def big_grid(size: int = 20) -> GridWorld:
    rows = [["."] * size for _ in range(size)]
    rows[-1][0] = "S"  # bottom-left (the text's last row is y = 0)
    rows[0][-1] = "G"  # top-right
    rows[size // 2][size // 2] = "P"
    for x in range(2, size - 2):
        rows[size // 3][x] = "#"
    return GridWorld(["".join(row) for row in rows], {"G": 10.0, "P": -10.0}, slip=0.1, gamma=0.99)


def test_dp_is_polynomial_on_a_20x20_grid_with_horizon_100_where_enumeration_is_impossible():
    world = big_grid()
    mdp = world.to_mdp()
    assert mdp.n_states == 400 - 16
    policy = uniform_policy(mdp)
    start = time.perf_counter()
    value = expected_return(mdp, policy, horizon=100)
    surrogate = surrogate_objective(mdp, policy, horizon=100)
    surrogate_t = surrogate_objective(mdp, policy, horizon=100, gamma_t=True)
    elapsed = time.perf_counter() - start
    assert elapsed < 3.0, elapsed
    assert value == pytest.approx(float(mdp.initial @ policy_evaluation(mdp, policy, horizon=100)), abs=1e-9)
    assert np.isfinite([value, surrogate, surrogate_t]).all() and surrogate != surrogate_t
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"would list [\d,]+ trajectories .*more than limit"):
        enumerate_trajectories(mdp, policy, 100)
    assert time.perf_counter() - start < 1.0


def test_trajectory_moments_of_any_statistic():
    world = corridor_world(3)
    moments = trajectory_moments(world, uniform_policy(world), 2, lambda t: float(t.length))
    # "S.G" uniform: reach G in 2 steps with 1/16; otherwise the episode runs 2 steps too; length is always 2
    assert (moments.mean, moments.variance) == (2.0, 0.0)
    terminated = trajectory_moments(world, uniform_policy(world), 2, lambda t: float(t.terminated))
    assert terminated.mean == pytest.approx(1 / 16)
    assert terminated.variance == pytest.approx(1 / 16 * 15 / 16)
