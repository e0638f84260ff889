"""The exact bias and variance of group estimators (reinforce_edu.group_analysis), and Monte Carlo agreement.

Statistical bound used here (Bernstein's inequality, tests/properties.bernstein_radius).  For i.i.d. X_1..X_N with
|X - E X| <= b and variance sigma^2 (exact, from enumeration), |mean - E X| <= sqrt(2 sigma^2 L / N) + 2 b L / (3 N)
with probability at least 1 - delta, L = ln(2 / delta).  It is a proven bound (no normal approximation), so with
delta = 1e-6 / (number of parameters) and a union bound over parameters a correct implementation fails a test with
probability below 1e-6; the seeds are fixed, so the tests are deterministic.
"""

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import find, given, settings
from hypothesis import strategies as st
from properties import bernstein_radius

from reinforce_edu import expected_return_gradient, group_analysis
from reinforce_edu.group_analysis import (
    ENUMERATION_LIMIT,
    UpdateGeometry,
    answer_table,
    bias_variance_table,
    difficulty_bias_table,
    exact_group_analysis,
    exact_task_analysis,
    sample_group_update,
)
from reinforce_edu.group_estimators import ESTIMATORS, group_advantages
from reinforce_edu.sequences import EOS, SequenceTask, addition_prompts, arithmetic_task, two_prompt_task

FALSE_FAILURE = 1e-6


def small_task(verifier="partial"):
    return SequenceTask(addition_prompts([(5, 7)]), ("1", "2", EOS), max_length=3, verifier=verifier)


logit_tables = st.integers(min_value=0, max_value=10_000).map(
    lambda seed: np.random.default_rng(seed).normal(scale=1.5, size=(small_task().n_states, 3))
)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: exact_group_analysis(small_task(), np.zeros((2, 3)), "rloo", 2), "logits must have shape"),
        (lambda: exact_group_analysis(small_task(), np.zeros((small_task().n_states, 3)), "rloo", 0), "group_size"),
        (lambda: exact_group_analysis(small_task(), np.zeros((small_task().n_states, 3)), "rloo", 40),
         "more than 2,000,000"),
    ],
)
def test_bad_input_is_refused(call, message):
    with pytest.raises(ValueError, match=message):
        call()
    assert ENUMERATION_LIMIT == 2_000_000


def test_answer_table_scores_are_the_sum_of_the_token_scores_by_autograd():
    task = small_task()
    logits = np.random.default_rng(1).normal(size=(task.n_states, 3))
    answers, probabilities, _, lengths, scores = answer_table(task, logits)
    theta = torch.tensor(logits, requires_grad=True)
    for o, tokens in enumerate(answers):
        states = task.answer_states(0, tokens)
        log_p = sum(torch.log_softmax(theta, dim=1)[s, a] for s, a in zip(states, tokens))
        (grad,) = torch.autograd.grad(log_p, theta)
        np.testing.assert_allclose(scores[o], grad.numpy().ravel(), atol=1e-12)
        assert probabilities[o] == pytest.approx(float(torch.exp(log_p.detach())), rel=1e-12)
        assert lengths[o] == len(tokens)


def test_update_geometry_on_known_vectors():
    class Pair(UpdateGeometry):
        def __init__(self, update, gradient):
            self.expected_update, self.gradient = np.asarray(update, float), np.asarray(gradient, float)

    half = Pair([0.5, 0.0], [1.0, 0.0])
    assert half.best_scale == 0.5 and half.residual_bias == 0 and half.angle_degrees == 0
    assert half.relative_bias == pytest.approx(0.5)
    turned = Pair([0.0, 2.0], [1.0, 0.0])
    assert turned.angle_degrees == pytest.approx(90.0) and turned.residual_bias == pytest.approx(2.0)
    assert Pair([-1.0, 0.0], [1.0, 0.0]).angle_degrees == pytest.approx(180.0)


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
@given(logits=logit_tables, group_size=st.integers(min_value=2, max_value=5),
       verifier=st.sampled_from(["exact", "partial"]))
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
    """The reward-value shortcut of exact_group_analysis against summing over every group of K answers."""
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
        w = 1.0 / lengths[group] if estimator.normalize_length else np.ones(group_size)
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
def test_monte_carlo_mean_of_sampled_updates_converges_to_the_exact_expectation(name, monkeypatch):
    task = small_task("partial")
    group_size, n = 4, 4000
    logits = np.random.default_rng(2).normal(size=(task.n_states, 3))
    analysis = exact_group_analysis(task, logits, name, group_size)
    first = sample_group_update(task, logits, name, group_size, np.random.default_rng(123))
    # Each call of sample_group_update enumerates every answer again (answer_table: deterministic, and about
    # 80% of a call's time); the n calls below get that one table, computed once by the library, so the samples
    # are the same, bit for bit, as with n enumerations (the first is checked against an unpatched call).
    table = group_analysis.answer_table(task, logits)
    monkeypatch.setattr(group_analysis, "answer_table", lambda *args: table)
    rng = np.random.default_rng(123)
    samples = np.array([sample_group_update(task, logits, name, group_size, rng) for _ in range(n)])
    np.testing.assert_array_equal(samples[0], first)
    estimator = ESTIMATORS[name]
    # |A_i| <= 1 for rewards in [0, 1] without std normalisation; with it, |r_i - mean| / s <= (K - 1) / sqrt(K)
    # (K = group_size).
    max_advantage = (group_size - 1) / math.sqrt(group_size) if estimator.normalize_std else 1.0
    # Each answer visits a prefix state at most once, so every score coordinate lies in [-1, 1]; weights <= 1.
    bound = 2 * max_advantage
    delta = FALSE_FAILURE / samples.shape[1]  # union bound over parameters
    radius = np.array([bernstein_radius(v, bound, n, delta) for v in analysis.variance])
    error = np.abs(samples.mean(axis=0) - analysis.expected_update)
    assert (error <= radius).all(), f"parameter {int(np.argmax(error - radius))}: error {error.max():.3g}"



# ------------------------------------------------------------- Dr. GRPO
@pytest.mark.parametrize("group_size", [2, 4])
def test_dr_grpo_is_the_batch_mean_divided_by_the_longest_answer(group_size):
    task = small_task("partial")
    logits = np.random.default_rng(8).normal(size=(task.n_states, 3))
    dr = exact_group_analysis(task, logits, "dr_grpo", group_size)
    batch_mean = exact_group_analysis(task, logits, "batch_mean", group_size)
    np.testing.assert_allclose(dr.expected_update, batch_mean.expected_update / task.max_length, atol=1e-15)
    np.testing.assert_allclose(dr.variance, batch_mean.variance / task.max_length ** 2, atol=1e-15)
    assert dr.best_scale == pytest.approx((group_size - 1) / (group_size * task.max_length), abs=1e-12)
    assert dr.residual_bias < 1e-12
    assert exact_group_analysis(task, logits, "grpo", group_size).residual_bias > 1e-3



# ------------------------------------------------------------- across prompts: the difficulty bias
def _easy_and_hard_logits(task):
    """Logits under which 1+1= is mostly answered right and 5+7= mostly wrong."""
    logits = np.zeros((task.n_states, task.n_actions))
    for prompt_id, tokens, strength in ((0, (1, 2), 2.5), (1, (0, 1, 2), -0.5)):
        for t, token in enumerate(tokens):
            logits[task.state_index(prompt_id, tokens[:t]), token] += strength
    return logits


def test_std_normalisation_rescales_each_prompt_but_bends_the_sum_across_prompts():
    task = two_prompt_task(verifier="exact")
    logits = _easy_and_hard_logits(task)
    analysis = exact_task_analysis(task, logits, "grpo_no_length", 8)
    assert all(p.residual_bias < 1e-10 for p in analysis.prompts)  # within a prompt: a rescaling
    scales = analysis.prompt_scales
    assert abs(scales[0] - scales[1]) > 0.3  # different factors for the easy and the hard prompt
    assert analysis.angle_degrees > 1.0 and analysis.residual_bias > 0.03
    unbiased = exact_task_analysis(task, logits, "rloo", 8)
    assert unbiased.relative_bias < 1e-12
    # The task-level sums are the prompt-weighted sums of the per-prompt analyses.
    np.testing.assert_allclose(analysis.gradient, 0.5 * sum(p.gradient for p in analysis.prompts), atol=1e-15)
    rows = difficulty_bias_table(task, logits, (4, 8))
    assert rows[0]["angle (degrees)"] < rows[1]["angle (degrees)"]


def test_equal_success_rates_leave_no_difficulty_bias():
    """With the same policy on two prompts of the same answer length, the scales agree and the sum is unbiased
    up to scale (so the bend really comes from the difference in success rates)."""
    task = SequenceTask(addition_prompts([(1, 1), (0, 2)]), ("1", "2", EOS), max_length=3, verifier="exact")
    logits = np.random.default_rng(0).normal(size=(task.n_states, 3))
    half = (task.n_states - 1) // 2
    logits[half:2 * half] = logits[:half]  # both prompts share the policy (both answers are "2")
    analysis = exact_task_analysis(task, logits, "grpo_no_length", 8)
    assert analysis.prompt_scales[0] == pytest.approx(analysis.prompt_scales[1], abs=1e-12)
    assert analysis.residual_bias < 1e-10


