"""Group estimators: the formulas, exact bias and variance, and Monte Carlo agreement.

Statistical bound used here (Bernstein's inequality).  For i.i.d. X_1..X_N with
|X - E X| <= M and variance sigma^2 (exact, from enumeration),
P(|mean - E X| >= t) <= 2 exp(-N t^2 / (2 sigma^2 + 2 M t / 3)).  Solving for
the t that makes the right side delta gives the radius below.  It is a proven
bound (no normal approximation), so with delta = 1e-6 / (number of
parameters) and a union bound over parameters a correct implementation fails a
test with probability below 1e-6; the seeds are fixed, so the tests are
deterministic.
"""

import math

import numpy as np
import pytest
import torch
from hypothesis import assume, find, given, settings, strategies as st

from reinforce_edu import expected_return_gradient
from reinforce_edu.group_estimators import (
    ESTIMATORS,
    GroupEstimator,
    answer_table,
    bias_variance_table,
    exact_group_analysis,
    group_advantages,
    grpo_advantages,
    rloo_advantages,
    sample_group_update,
)
from reinforce_edu.sequences import EOS, SequenceTask, addition_prompts, arithmetic_task

FALSE_FAILURE = 1e-6


def bernstein_radius(variance, bound, n, delta):
    """Half-width t with P(|mean - mu| >= t) <= delta for n i.i.d. samples with |X - mu| <= bound."""
    log_term = math.log(2.0 / delta)
    linear = bound * log_term / (3.0 * n)
    return linear + np.sqrt(linear ** 2 + 2.0 * np.asarray(variance) * log_term / n)


def small_task(verifier="partial"):
    return SequenceTask(addition_prompts([(5, 7)]), ("1", "2", EOS), max_length=3, verifier=verifier)


logit_tables = st.integers(min_value=0, max_value=10_000).map(
    lambda seed: np.random.default_rng(seed).normal(scale=1.5, size=(small_task().n_states, 3))
)


# ---------------------------------------------------------------- the formulas
def test_rloo_advantage_is_reward_minus_mean_of_the_others():
    rewards = np.array([1.0, 0.0, 0.0, 1.0])
    expected = [1 - 1 / 3, 0 - 2 / 3, 0 - 2 / 3, 1 - 1 / 3]
    np.testing.assert_allclose(rloo_advantages(rewards), expected)
    # Equivalently G / (G - 1) times the batch-mean advantage.
    np.testing.assert_allclose(rloo_advantages(rewards), 4 / 3 * group_advantages(rewards, "batch_mean"))


def test_grpo_advantage_uses_the_sample_standard_deviation():
    rewards = np.array([1.0, 0.0, 0.0, 0.0])
    centred = rewards - 0.25
    np.testing.assert_allclose(grpo_advantages(rewards), centred / (np.std(rewards, ddof=1) + 1e-4))
    # A group where every answer scores the same carries no signal.
    np.testing.assert_array_equal(grpo_advantages(np.ones(5)), np.zeros(5))


def test_advantages_work_on_batches_of_groups():
    rewards = np.array([[1.0, 0.0, 0.5], [0.0, 0.0, 1.0]])
    for name in ESTIMATORS:
        batched = group_advantages(rewards, name)
        for row in range(2):
            np.testing.assert_allclose(batched[row], group_advantages(rewards[row], name))


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: group_advantages([1.0], "rloo"), "at least 2 answers"),
        (lambda: group_advantages([1.0, float("nan")], "rloo"), r"rewards\[1\] = nan"),
        (lambda: group_advantages([1.0, 0.0], "ppo"), "valid estimators are"),
        (lambda: GroupEstimator("median"), "valid baselines are"),
        (lambda: exact_group_analysis(small_task(), np.zeros((2, 3)), "rloo", 2), "logits must have shape"),
        (lambda: exact_group_analysis(small_task(), np.zeros((small_task().n_states, 3)), "rloo", 0), "group_size"),
    ],
)
def test_bad_input_is_refused(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# ------------------------------------------------------------ exact analysis
def test_exact_gradient_matches_autograd_through_the_dynamic_programme():
    task = arithmetic_task(verifier="partial")
    logits = np.random.default_rng(4).normal(size=(task.n_states, task.n_actions))
    analysis = exact_group_analysis(task, logits, "reinforce", 3)
    through_dp = expected_return_gradient(task.to_mdp(), torch.as_tensor(logits)).numpy().ravel()
    np.testing.assert_allclose(analysis.gradient, through_dp, atol=1e-12)
    _, probabilities, rewards, _, _ = answer_table(task, logits)
    assert analysis.expected_reward == pytest.approx(float(probabilities @ rewards))
    assert probabilities.sum() == pytest.approx(1.0)


@settings(max_examples=25)
@given(logits=logit_tables, group_size=st.integers(min_value=2, max_value=5), verifier=st.sampled_from(["exact", "partial"]))
def test_rloo_and_plain_reinforce_are_unbiased(logits, group_size, verifier):
    task = small_task(verifier)
    for name in ("rloo", "reinforce"):
        analysis = exact_group_analysis(task, logits, name, group_size)
        np.testing.assert_allclose(analysis.expected_update, analysis.gradient, atol=1e-12)


@settings(max_examples=25)
@given(logits=logit_tables, group_size=st.integers(min_value=2, max_value=5))
def test_batch_mean_is_unbiased_for_a_shrunk_gradient(logits, group_size):
    analysis = exact_group_analysis(small_task(), logits, "batch_mean", group_size)
    np.testing.assert_allclose(analysis.expected_update, (group_size - 1) / group_size * analysis.gradient, atol=1e-12)


def test_grpo_is_not_unbiased_and_hypothesis_finds_a_small_counterexample():
    """GRPO's std-normalised update is not even a rescaled gradient in general (partial credit)."""
    task = small_task("partial")

    def distorted(logits):
        return exact_group_analysis(task, logits, "grpo_no_length", 3).residual_bias > 0.01

    counterexample = find(logit_tables, distorted, settings=settings(database=None, derandomize=True, max_examples=200))
    analysis = exact_group_analysis(task, counterexample, "grpo_no_length", 3)
    print("GRPO counterexample: residual bias", analysis.residual_bias, "cosine", analysis.cosine)
    assert analysis.residual_bias > 0.01
    assert analysis.cosine < 1 - 1e-6


def test_with_binary_rewards_std_normalisation_only_rescales_the_gradient():
    """With a 0/1 verifier, E[A_1 | r_1] takes two values and E[s] = 0, so any group advantage is a rescaling."""
    task = small_task("exact")
    logits = np.random.default_rng(7).normal(size=(task.n_states, 3))
    analysis = exact_group_analysis(task, logits, "grpo_no_length", 4)
    assert analysis.residual_bias < 1e-10
    assert analysis.best_scale != pytest.approx(1.0)


def test_length_normalisation_biases_the_direction():
    task = small_task("partial")
    logits = np.random.default_rng(11).normal(size=(task.n_states, 3))
    assert exact_group_analysis(task, logits, "grpo_no_std", 4).residual_bias > 1e-3


@pytest.mark.parametrize("name", list(ESTIMATORS))
@pytest.mark.parametrize("group_size", [2, 3])
def test_exact_analysis_equals_brute_force_enumeration_of_every_group(name, group_size):
    """The reward-value shortcut of exact_group_analysis against summing over all K^G groups of answers."""
    import itertools

    task = small_task("partial")
    logits = np.random.default_rng(5).normal(size=(task.n_states, 3))
    estimator = ESTIMATORS[name]
    _, probabilities, rewards, lengths, scores = answer_table(task, logits)
    mean = np.zeros(scores.shape[1])
    second = np.zeros(scores.shape[1])
    for group in itertools.product(range(len(probabilities)), repeat=group_size):
        group = list(group)
        weight = np.prod(probabilities[group])
        advantages = group_advantages(rewards[group], estimator)
        w = 1.0 / lengths[group] if estimator.length_normalise else np.ones(group_size)
        update = (advantages * w) @ scores[group] / group_size
        mean += weight * update
        second += weight * update ** 2
    analysis = exact_group_analysis(task, logits, name, group_size)
    np.testing.assert_allclose(analysis.expected_update, mean, atol=1e-12)
    np.testing.assert_allclose(analysis.variance, second - mean ** 2, atol=1e-12)


def test_bias_variance_table_has_a_row_per_estimator():
    task = small_task()
    rows = bias_variance_table(task, np.zeros((task.n_states, 3)), 4)
    assert [row["estimator"] for row in rows] == list(ESTIMATORS)
    by_name = {row["estimator"]: row for row in rows}
    assert by_name["rloo"]["relative bias"] < 1e-12
    assert by_name["batch_mean"]["best scale"] == pytest.approx(3 / 4)
    # A baseline lowers the variance of plain REINFORCE here (rewards all >= 0).
    assert by_name["batch_mean"]["total variance"] < by_name["reinforce"]["total variance"]


# ------------------------------------------------------------- Monte Carlo
@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_monte_carlo_mean_of_sampled_updates_converges_to_the_exact_expectation(name):
    task = small_task("partial")
    group_size, n = 4, 4000
    logits = np.random.default_rng(2).normal(size=(task.n_states, 3))
    analysis = exact_group_analysis(task, logits, name, group_size)
    rng = np.random.default_rng(123)
    samples = np.array([sample_group_update(task, logits, name, group_size, rng) for _ in range(n)])
    estimator = ESTIMATORS[name]
    # |A_i| <= 1 for rewards in [0, 1] without std normalisation; with it, |r_i - mean| / s <= (G - 1) / sqrt(G).
    max_advantage = (group_size - 1) / math.sqrt(group_size) if estimator.std_normalise else 1.0
    # Each answer visits a prefix state at most once, so every score coordinate lies in [-1, 1]; weights <= 1.
    bound = 2 * max_advantage
    delta = FALSE_FAILURE / samples.shape[1]  # union bound over parameters
    radius = bernstein_radius(analysis.variance, bound, n, delta)
    error = np.abs(samples.mean(axis=0) - analysis.expected_update)
    assert (error <= radius).all(), f"parameter {int(np.argmax(error - radius))}: error {error.max():.3g}"


@given(st.lists(st.floats(min_value=-10, max_value=10), min_size=2, max_size=8))
def test_vectorised_rloo_equals_the_plain_loop_of_the_baselines_module(rewards):
    from reinforce_edu.baselines import rloo_advantages as plain_loop

    np.testing.assert_allclose(rloo_advantages(np.array(rewards)), plain_loop(rewards), atol=1e-9)
