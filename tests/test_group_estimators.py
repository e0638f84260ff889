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

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import find, given, settings
from hypothesis import strategies as st
from properties import bernstein_radius

from reinforce_edu import expected_return_gradient
from reinforce_edu.baselines import rloo_advantages as plain_loop
from reinforce_edu.group_estimators import (
    DR_GRPO,
    ESTIMATORS,
    GroupEstimator,
    answer_table,
    answer_weights,
    bias_variance_table,
    difficulty_bias_table,
    dr_grpo_loss,
    exact_clipped_update,
    exact_group_analysis,
    exact_kl_moments,
    exact_task_analysis,
    group_advantages,
    grpo_advantages,
    k3_kl_estimate,
    rloo_advantages,
    sample_group_update,
    sequence_kl,
    softmax_rows,
)
from reinforce_edu.sequences import EOS, SequenceTask, addition_prompts, arithmetic_task, two_prompt_task

FALSE_FAILURE = 1e-6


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
    # Equivalently K / (K - 1) times the batch-mean advantage (K = 4 answers).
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
        (lambda: group_advantages([1.0], "rloo"), "at least 2 episodes"),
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
def test_monte_carlo_mean_of_sampled_updates_converges_to_the_exact_expectation(name):
    task = small_task("partial")
    group_size, n = 4, 4000
    logits = np.random.default_rng(2).normal(size=(task.n_states, 3))
    analysis = exact_group_analysis(task, logits, name, group_size)
    rng = np.random.default_rng(123)
    samples = np.array([sample_group_update(task, logits, name, group_size, rng) for _ in range(n)])
    estimator = ESTIMATORS[name]
    # |A_i| <= 1 for rewards in [0, 1] without std normalisation; with it, |r_i - mean| / s <= (K - 1) / sqrt(K)
    # (K = group_size).
    max_advantage = (group_size - 1) / math.sqrt(group_size) if estimator.normalize_std else 1.0
    # Each answer visits a prefix state at most once, so every score coordinate lies in [-1, 1]; weights <= 1.
    bound = 2 * max_advantage
    delta = FALSE_FAILURE / samples.shape[1]  # union bound over parameters
    radius = bernstein_radius(analysis.variance, bound, n, delta)
    error = np.abs(samples.mean(axis=0) - analysis.expected_update)
    assert (error <= radius).all(), f"parameter {int(np.argmax(error - radius))}: error {error.max():.3g}"


@given(st.lists(st.floats(min_value=-10, max_value=10), min_size=2, max_size=8))
def test_vectorised_rloo_equals_the_plain_loop_of_the_baselines_module(rewards):
    np.testing.assert_allclose(rloo_advantages(np.array(rewards)), plain_loop(rewards), atol=1e-9)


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


def test_dr_grpo_weights_every_answer_by_the_same_constant_and_excludes_length_normalisation():
    np.testing.assert_allclose(answer_weights(DR_GRPO, [1, 2, 3], 3), [1 / 3] * 3)
    np.testing.assert_allclose(answer_weights("grpo", [1, 2, 4], 4), [1, 1 / 2, 1 / 4])
    np.testing.assert_allclose(answer_weights("rloo", [1, 2], 4), [1, 1])
    with pytest.raises(ValueError, match="exclude each other"):
        GroupEstimator("mean", normalize_length=True, constant_length=True)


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


# ------------------------------------------------------------- ratio and clipping
def _clipped_by_autograd(task, logits, old_logits, estimator, group_size, clip_epsilon, ratio):
    """Brute force: every group of K answers from the old policy, the gradient of TRL-style clipped surrogate."""
    estimator = ESTIMATORS[estimator]
    answers, old_p, rewards, lengths, _ = answer_table(task, old_logits)
    theta = torch.tensor(logits, dtype=torch.float64, requires_grad=True)
    log_policy = torch.log_softmax(theta, dim=1)
    old_log = np.log(softmax_rows(old_logits))
    eps = math.inf if clip_epsilon is None else clip_epsilon
    per_answer = []  # the log-prob terms of each answer, for the surrogate
    for tokens in answers:
        states = task.answer_states(0, tokens)
        new = torch.stack([log_policy[s, a] for s, a in zip(states, tokens)])
        old = torch.tensor([old_log[s, a] for s, a in zip(states, tokens)], dtype=torch.float64)
        per_answer.append((new, old))
    surrogate = torch.zeros((), dtype=torch.float64)
    for group in itertools.product(range(len(answers)), repeat=group_size):
        group = list(group)
        weight = float(np.prod(old_p[group]))
        advantages = group_advantages(rewards[group], estimator)
        w = 1.0 / lengths[group] if estimator.normalize_length else np.ones(group_size)
        for i, o in enumerate(group):
            new, old = per_answer[o]
            rho = torch.exp(new - old) if ratio == "token" else torch.exp((new - old).sum()).reshape(1)
            a = float(advantages[i])
            term = torch.minimum(rho * a, torch.clamp(rho, 1 - eps, 1 + eps) * a).sum()
            surrogate = surrogate + weight * w[i] * term / group_size
    surrogate.backward()
    return theta.grad.numpy().ravel()


@pytest.mark.parametrize("ratio", ["token", "sequence"])
@pytest.mark.parametrize("clip_epsilon", [None, 0.2])
@pytest.mark.parametrize("name", ["rloo", "grpo"])
def test_exact_clipped_update_equals_brute_force_autograd_over_every_group(ratio, clip_epsilon, name):
    task = small_task("partial")
    rng = np.random.default_rng(3)
    old = rng.normal(size=(task.n_states, 3))
    new = old + 0.4 * rng.normal(size=old.shape)  # far enough for the clip to act
    exact = exact_clipped_update(task, new, old, name, 2, clip_epsilon, ratio)
    brute = _clipped_by_autograd(task, new, old, name, 2, clip_epsilon, ratio)
    np.testing.assert_allclose(exact.expected_update, brute, atol=1e-12)
    if clip_epsilon is not None:
        assert exact.clipped_probability > 0.01
    else:
        assert exact.clipped_probability == 0


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_the_first_step_on_a_batch_is_the_on_policy_update(name):
    task = small_task("partial")
    logits = np.random.default_rng(6).normal(size=(task.n_states, 3))
    clipped = exact_clipped_update(task, logits, logits, name, 3, 0.2, "token")
    np.testing.assert_allclose(clipped.expected_update, exact_group_analysis(task, logits, name, 3).expected_update,
                               atol=1e-13)
    assert clipped.clipped_probability == 0


def test_sequence_ratio_without_clip_is_unbiased_and_the_token_ratio_is_not():
    task = small_task("partial")
    rng = np.random.default_rng(7)
    old = rng.normal(size=(task.n_states, 3))
    new = old + 0.3 * rng.normal(size=old.shape)
    assert exact_clipped_update(task, new, old, "rloo", 4, None, "sequence").relative_bias < 1e-12
    assert exact_clipped_update(task, new, old, "rloo", 4, None, "token").relative_bias > 1e-3
    assert exact_clipped_update(task, new, old, "rloo", 4, 0.2, "sequence").relative_bias > 1e-3


# ------------------------------------------------------------- the k3 KL estimator
@given(st.lists(st.floats(min_value=-20, max_value=5), min_size=1, max_size=6),
       st.lists(st.floats(min_value=-20, max_value=5), min_size=1, max_size=6))
def test_k3_is_non_negative_and_zero_only_where_the_log_probs_agree(a, b):
    n = min(len(a), len(b))
    values = k3_kl_estimate(a[:n], b[:n])
    assert (values >= 0).all()
    np.testing.assert_allclose(k3_kl_estimate(a[:n], a[:n]), 0.0, atol=0)


def test_k3_is_unbiased_for_the_kl_of_one_next_token_distribution():
    p = np.array([0.7, 0.2, 0.1])
    q = np.array([0.2, 0.5, 0.3])
    kl = float(p @ np.log(p / q))
    assert float(p @ k3_kl_estimate(np.log(p), np.log(q))) == pytest.approx(kl, abs=1e-15)
    with pytest.raises(ValueError, match="same shape"):
        k3_kl_estimate([0.0, 0.0], [0.0])


def _kl_by_visits(task, policy, reference, prompt_id=0):
    """sum_t E[KL(pi(.|s_t) || ref(.|s_t))] from each prefix state's probability of being visited."""
    kl_rows = (policy * np.log(policy / reference)).sum(axis=1)
    total = 0.0
    for state, (x, prefix) in enumerate(task.prefixes):
        if x != prompt_id:
            continue
        visit = np.prod([policy[task.state_index(x, prefix[:t]), prefix[t]] for t in range(len(prefix))])
        total += visit * kl_rows[state]
    return total


def test_exact_kl_moments_k1_and_k3_have_the_exact_kl_as_mean():
    task = small_task("partial")
    rng = np.random.default_rng(9)
    reference = softmax_rows(rng.normal(size=(task.n_states, 3)))
    policy = softmax_rows(np.log(reference) + 0.3 * rng.normal(size=reference.shape))
    moments = exact_kl_moments(task, policy, reference)
    assert moments.kl == pytest.approx(_kl_by_visits(task, policy, reference), abs=1e-13)
    assert moments.k1_mean == pytest.approx(moments.kl, abs=1e-13)
    assert moments.k3_mean == pytest.approx(moments.kl, abs=1e-13)
    assert 0 < moments.k3_variance < moments.k1_variance  # close policies: k3 has the smaller variance
    same = exact_kl_moments(task, policy, policy)
    assert same.kl == 0 and same.k3_variance == 0
    two = two_prompt_task()
    tables = softmax_rows(rng.normal(size=(two.n_states, 3))), softmax_rows(rng.normal(size=(two.n_states, 3)))
    halves = sequence_kl(two, *tables, 0) + sequence_kl(two, *tables, 1)
    assert sequence_kl(two, *tables) == pytest.approx(0.5 * halves)


def test_dr_grpo_loss_is_minus_the_dr_grpo_update_in_gradient():
    """Central differences of dr_grpo_loss in the logits equal minus the dr_grpo update of the same group."""
    task = small_task("partial")
    logits = np.random.default_rng(12).normal(size=(task.n_states, 3))
    answers, _, rewards, lengths, scores = answer_table(task, logits)
    group = [0, 5, 9, 14]

    def loss(theta):
        policy = softmax_rows(theta.reshape(logits.shape))
        log_probs = np.zeros((len(group), task.max_length))
        mask = np.zeros_like(log_probs)
        for i, o in enumerate(group):
            for t, (s, a) in enumerate(zip(task.answer_states(0, answers[o]), answers[o])):
                log_probs[i, t], mask[i, t] = np.log(policy[s, a]), 1.0
        return dr_grpo_loss(rewards[group], log_probs, mask, task.max_length)

    update = (group_advantages(rewards[group], "dr_grpo") * answer_weights("dr_grpo", lengths[group], 3)) \
        @ scores[group] / len(group)
    h = 1e-6
    flat = logits.ravel()
    numeric = np.array([(loss(flat + h * e) - loss(flat - h * e)) / (2 * h) for e in np.eye(flat.size)])
    np.testing.assert_allclose(numeric, -update, atol=1e-8)
    assert update.any()
    with pytest.raises(ValueError, match="mask must have the shape"):
        dr_grpo_loss([1.0, 0.0], np.zeros((2, 3)), np.zeros((2, 2)), 3)
