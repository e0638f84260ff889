"""Tests of reinforce_edu.policies: tabular policies as (S, A) arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from reinforce_edu.gridworld import figure1_world
from reinforce_edu.policies import (
    deterministic_policy,
    epsilon_greedy,
    policy_entropy,
    policy_with_probabilities,
    softmax,
    softmax_policy,
    softmax_score,
    uniform_policy,
)


def test_uniform_policy():
    policy = uniform_policy(figure1_world())
    assert policy.shape == (16, 4)
    np.testing.assert_array_equal(policy, 0.25)
    figure1_world().to_mdp().check_policy(policy)


def test_softmax_values():
    np.testing.assert_allclose(softmax([0.0, 0.0]), [0.5, 0.5])
    np.testing.assert_allclose(softmax([0.0, math.log(3.0)]), [0.25, 0.75])
    e = np.exp([1.0, 2.0, 3.0])
    np.testing.assert_allclose(softmax([1.0, 2.0, 3.0]), e / e.sum(), rtol=1e-15)


def test_softmax_is_stable_for_large_logits_and_shift_invariant():
    np.testing.assert_allclose(softmax([1000.0, 1000.0 + math.log(3.0)]), [0.25, 0.75])
    np.testing.assert_allclose(softmax([-1000.0, 0.0]), [0.0, 1.0])
    z = np.array([0.3, -1.2, 2.0, 0.0])
    np.testing.assert_allclose(softmax(z + 57.0), softmax(z), rtol=1e-14)


def test_softmax_along_an_axis():
    logits = np.array([[0.0, math.log(3.0)], [math.log(4.0), 0.0]])
    np.testing.assert_allclose(softmax(logits, axis=1), [[0.25, 0.75], [0.8, 0.2]])
    np.testing.assert_allclose(softmax(logits, axis=0).sum(axis=0), [1.0, 1.0])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_softmax_rejects_non_finite_logits(bad):
    with pytest.raises(ValueError, match=rf"logits must be finite, but logits\[1, 0\] = {bad}"):
        softmax([[0.0, 1.0], [bad, 0.0]])


@given(st.lists(st.floats(-50, 50), min_size=1, max_size=6))
def test_softmax_gives_a_distribution(logits):
    probs = softmax(logits)
    assert (probs > 0).all() and probs.sum() == pytest.approx(1.0, abs=1e-12)
    weights = [math.exp(z - max(logits)) for z in logits]
    np.testing.assert_allclose(probs, [w / math.fsum(weights) for w in weights], rtol=1e-12)


def test_softmax_policy_is_rowwise():
    logits = np.random.default_rng(0).normal(size=(16, 4))
    policy = softmax_policy(logits)
    for s in range(16):
        np.testing.assert_allclose(policy[s], softmax(logits[s]), rtol=1e-14)
    figure1_world().to_mdp().check_policy(policy)
    with pytest.raises(ValueError, match=r"logits must have shape \(S, A\), got \(4,\)"):
        softmax_policy(np.zeros(4))


def test_deterministic_policy_from_a_sequence_and_a_mapping():
    world = figure1_world()
    policy = deterministic_policy(world, [s % 4 for s in range(16)])
    np.testing.assert_array_equal(policy.argmax(axis=1), [s % 4 for s in range(16)])
    np.testing.assert_array_equal(policy.sum(axis=1), 1.0)
    sparse = deterministic_policy(world, {0: 1, 5: 2})
    assert sparse[0, 1] == sparse[5, 2] == 1.0
    assert sparse[3, 0] == 1.0  # states left out take action 0


def test_deterministic_policy_errors():
    world = figure1_world()
    with pytest.raises(ValueError, match=r"one entry per state \(16\), got shape \(3,\)"):
        deterministic_policy(world, [0, 1, 2])
    with pytest.raises(ValueError, match=r"actions\[2\] = 4 is not an action index in \[0, 4\)"):
        deterministic_policy(world, [0, 0, 4] + [0] * 13)
    with pytest.raises(ValueError, match=r"actions\[7\] = -1 is not an action index"):
        deterministic_policy(world, {7: -1})
    with pytest.raises(ValueError, match=r"state -1 in actions is not a state index in \[0, 16\)"):
        deterministic_policy(world, {-1: 2})  # would silently set the last state
    with pytest.raises(ValueError, match=r"state 16 in actions is not a state index"):
        deterministic_policy(world, {16: 2})


def test_epsilon_greedy_mixes_with_uniform():
    greedy = deterministic_policy(figure1_world(), [1] * 16)
    mixed = epsilon_greedy(greedy, 0.2)
    np.testing.assert_allclose(mixed[0], [0.05, 0.85, 0.05, 0.05])
    np.testing.assert_allclose(mixed.sum(axis=1), 1.0)
    np.testing.assert_array_equal(epsilon_greedy(greedy, 0.0), greedy)
    np.testing.assert_allclose(epsilon_greedy(greedy, 1.0), 0.25)
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match=r"epsilon must lie in \[0, 1\], got"):
            epsilon_greedy(greedy, bad)


def test_policy_entropy():
    policy = np.array([[0.25, 0.25, 0.25, 0.25], [1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0], [0.4, 0.3, 0.2, 0.1]])
    entropy = policy_entropy(policy)
    expected_last = -sum(p * math.log(p) for p in (0.4, 0.3, 0.2, 0.1))
    np.testing.assert_allclose(entropy, [math.log(4), 0.0, math.log(2), expected_last], atol=1e-15)


# ------------------------------------------------------------------ policy_with_probabilities (was studies)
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


# ------------------------------------------------------------------------------- softmax_score
def test_softmax_score_is_the_gradient_of_log_softmax_by_central_differences():
    logits = np.random.default_rng(3).normal(size=(3, 4))
    h = 1e-6
    for s in range(3):
        for a in range(4):
            numeric = np.zeros_like(logits)
            for index in np.ndindex(logits.shape):
                step = np.zeros_like(logits)
                step[index] = h
                numeric[index] = (np.log(softmax_policy(logits + step)[s, a])
                                  - np.log(softmax_policy(logits - step)[s, a])) / (2 * h)
            np.testing.assert_allclose(softmax_score(softmax_policy(logits), s, a), numeric, atol=1e-8)


def test_softmax_score_batches_pairs_of_any_shape():
    policy = softmax_policy(np.random.default_rng(4).normal(size=(3, 2)))
    states, actions = np.array([[0, 2], [2, 1]]), np.array([[1, 0], [1, 1]])
    batched = softmax_score(policy, states, actions)
    assert batched.shape == (2, 2, 3, 2)
    for index in np.ndindex(states.shape):
        np.testing.assert_array_equal(batched[index], softmax_score(policy, states[index], actions[index]))
    assert softmax_score(policy, np.zeros(0, int), np.zeros(0, int)).shape == (0, 3, 2)


@pytest.mark.parametrize("states, actions, error, match", [
    ([0, 3], [0, 0], ValueError, r"states\[1\] = 3 is not an index in \[0, 3\)"),
    ([0, 1], [0, -1], ValueError, r"actions\[1\] = -1 is not an index"),
    ([0, 1], [0], ValueError, "one shape"),
    ([0.0, 1.0], [0, 1], TypeError, "states must be integer indices"),
])
def test_softmax_score_rejects_bad_pairs(states, actions, error, match):
    with pytest.raises(error, match=match):
        softmax_score(np.full((3, 2), 0.5), np.array(states), np.array(actions))
