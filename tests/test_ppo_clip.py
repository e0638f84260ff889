"""Several steps on one batch (PPO's ratio and clip) and the KL penalty, exactly (reinforce_edu.ppo_clip)."""

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from reinforce_edu.group_analysis import answer_table, exact_group_analysis
from reinforce_edu.group_estimators import ESTIMATORS, group_advantages
from reinforce_edu.policies import softmax_policy
from reinforce_edu.ppo_clip import (
    KL_PENALTIES,
    exact_clipped_update,
    exact_kl_moments,
    k3_kl_estimate,
    kl_penalty_gradients,
    ratio_k3_derivative,
    ratio_k3_estimate,
    sequence_kl,
)
from reinforce_edu.sequences import EOS, SequenceTask, addition_prompts, arithmetic_task, two_prompt_task


def small_task(verifier="partial"):
    return SequenceTask(addition_prompts([(5, 7)]), ("1", "2", EOS), max_length=3, verifier=verifier)


# ------------------------------------------------------------- ratio and clipping
def _clipped_by_autograd(task, logits, old_logits, estimator, group_size, clip_epsilon, ratio):
    """Brute force: every group of K answers from the old policy, the gradient of TRL-style clipped surrogate."""
    estimator = ESTIMATORS[estimator]
    answers, old_p, rewards, lengths, _ = answer_table(task, old_logits)
    theta = torch.tensor(logits, dtype=torch.float64, requires_grad=True)
    log_policy = torch.log_softmax(theta, dim=1)
    old_log = np.log(softmax_policy(old_logits))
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
    reference = softmax_policy(rng.normal(size=(task.n_states, 3)))
    policy = softmax_policy(np.log(reference) + 0.3 * rng.normal(size=reference.shape))
    moments = exact_kl_moments(task, policy, reference)
    assert moments.kl == pytest.approx(_kl_by_visits(task, policy, reference), abs=1e-13)
    assert moments.k1_mean == pytest.approx(moments.kl, abs=1e-13)
    assert moments.k3_mean == pytest.approx(moments.kl, abs=1e-13)
    assert 0 < moments.k3_variance < moments.k1_variance  # close policies: k3 has the smaller variance
    same = exact_kl_moments(task, policy, policy)
    assert same.kl == 0 and same.k3_variance == 0
    two = two_prompt_task()
    tables = softmax_policy(rng.normal(size=(two.n_states, 3))), softmax_policy(rng.normal(size=(two.n_states, 3)))
    halves = sequence_kl(two, *tables, 0) + sequence_kl(two, *tables, 1)
    assert sequence_kl(two, *tables) == pytest.approx(0.5 * halves)




# ------------------------------------------------------------- what each KL penalty does to the gradient
def _visits(task, policy, prompt_id=0):
    """The probability of visiting each prefix state of the prompt under ``policy`` (held fixed)."""
    visits = np.zeros(task.n_states)
    for state, (x, prefix) in enumerate(task.prefixes):
        if x == prompt_id:
            visits[state] = np.prod([policy[task.state_index(x, prefix[:t]), prefix[t]] for t in range(len(prefix))])
    return visits


def _penalty_setting(seed=1, scale=1.0):
    task = arithmetic_task(verifier="partial")
    logits = scale * np.random.default_rng(seed).normal(size=(task.n_states, task.n_actions))
    return task, logits, np.zeros_like(logits)


def test_the_kl_gradient_is_the_derivative_of_the_exact_kl():
    task, logits, ref = _penalty_setting()
    (row,) = kl_penalty_gradients(task, logits, ref, penalties=("k1",))
    reference = softmax_policy(ref)
    h = 1e-6
    flat = logits.ravel()

    def kl(theta):
        return sequence_kl(task, softmax_policy(theta.reshape(logits.shape)), reference, 0)

    numeric = np.array([(kl(flat + h * e) - kl(flat - h * e)) / (2 * h) for e in np.eye(flat.size)])
    np.testing.assert_allclose(row.gradient, numeric, atol=1e-8)
    assert row.kl == pytest.approx(kl(flat), abs=1e-14)


def test_each_penalty_against_an_independent_autograd_computation():
    """k1: zero; k1 as a reward: the KL's gradient; k3: the per-token *forward* KL at the visited prefixes;
    ratio-weighted k3 and the exact token KL: the per-token reverse KL, the prefix distribution held fixed."""
    task, logits, ref = _penalty_setting()
    rows = {r.penalty: r for r in kl_penalty_gradients(task, logits, ref)}
    assert set(rows) == set(KL_PENALTIES)
    np.testing.assert_allclose(rows["k1"].expected_update, 0.0, atol=1e-15)
    np.testing.assert_allclose(rows["k1_reward"].expected_update, rows["k1"].gradient, atol=1e-14)
    visits = _visits(task, softmax_policy(logits))
    reference = torch.as_tensor(softmax_policy(ref))
    theta = torch.tensor(logits, requires_grad=True)
    log_pi = torch.log_softmax(theta, dim=1)
    live = torch.as_tensor(visits)
    forward = (live[:, None] * reference * (torch.log(reference) - log_pi)).sum()  # sum_s d(s) KL(ref || pi)
    reverse = (live[:, None] * log_pi.exp() * (log_pi - torch.log(reference))).sum()  # sum_s d(s) KL(pi || ref)
    (g_forward,) = torch.autograd.grad(forward, theta, retain_graph=True)
    (g_reverse,) = torch.autograd.grad(reverse, theta, retain_graph=True)
    np.testing.assert_allclose(rows["k3"].expected_update, g_forward.numpy().ravel(), atol=1e-13)
    np.testing.assert_allclose(rows["ratio_k3"].expected_update, g_reverse.numpy().ravel(), atol=1e-13)
    np.testing.assert_allclose(rows["token_kl"].expected_update, g_reverse.numpy().ravel(), atol=1e-13)
    # k2: E[sum_t k1_t s_t], checked against autograd of 1/2 (log pi - log ref)^2 at the enumerated answers
    total = torch.zeros((), dtype=torch.float64)
    for tokens in task.answers(0):
        states = task.answer_states(0, tokens)
        log_p = torch.stack([log_pi[s, a] for s, a in zip(states, tokens)])
        log_r = torch.log(reference[states, list(tokens)])
        total = total + float(torch.exp(log_p.sum()).detach()) * (0.5 * (log_p - log_r) ** 2).sum()
    (g_k2,) = torch.autograd.grad(total, theta)
    np.testing.assert_allclose(rows["k2"].expected_update, g_k2.numpy().ravel(), atol=1e-13)


def test_no_penalty_held_fixed_follows_the_kl_gradient_the_referees_setting():
    """The setting of the second referee's G16 (partial credit, logits 1.0 x default_rng(1).normal, uniform ref)."""
    task, logits, ref = _penalty_setting()
    rows = {r.penalty: r for r in kl_penalty_gradients(task, logits, ref)}
    assert rows["k1"].kl == pytest.approx(0.2285, abs=1e-4)
    assert round(rows["k3"].angle_degrees, 1) == 33.7 and round(rows["k3"].relative_bias, 2) == 0.59
    assert round(rows["ratio_k3"].angle_degrees, 1) == 28.9 and round(rows["ratio_k3"].relative_bias, 2) == 0.48
    assert rows["k1_reward"].relative_bias < 1e-12
    for name in ("k2", "k3", "ratio_k3", "token_kl"):
        assert rows[name].relative_bias > 0.1


def test_a_penalty_name_is_checked():
    task, logits, ref = _penalty_setting()
    with pytest.raises(ValueError, match="valid penalty"):
        kl_penalty_gradients(task, logits, ref, penalties=("k4",))


# ------------------------------------------------------------- k3 times the ratio (TRL's KL term) and its derivative
def _ratio_k3_cases():
    rng = np.random.default_rng(3)
    log_probs = -rng.uniform(0, 6, size=40)
    return log_probs, log_probs + rng.uniform(-3, 3, size=40), log_probs + rng.uniform(-4, 4, size=40)


def test_ratio_k3_is_k3_at_ratio_one_and_rho_times_k3_otherwise():
    log_probs, old, ref = _ratio_k3_cases()
    np.testing.assert_array_equal(ratio_k3_estimate(log_probs, log_probs, ref), k3_kl_estimate(log_probs, ref))
    np.testing.assert_allclose(ratio_k3_estimate(log_probs, old, ref),
                               np.exp(log_probs - old) * k3_kl_estimate(log_probs, ref), rtol=1e-15)
    with pytest.raises(ValueError, match=r"old_log_probs must have the shape of log_probs \(40,\)"):
        ratio_k3_estimate(log_probs, old[:3], ref)


def test_ratio_k3_derivative_is_autograds_derivative_of_rho_k3():
    log_probs, old, ref = _ratio_k3_cases()
    y = torch.tensor(log_probs, requires_grad=True)
    x = torch.tensor(ref) - y
    value = torch.exp(y - torch.tensor(old)) * (torch.exp(x) - x - 1)  # rho * k3, as TRL writes it
    (derivative,) = torch.autograd.grad(value.sum(), y)
    np.testing.assert_allclose(ratio_k3_derivative(log_probs, old, ref), derivative.numpy(), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(value.detach().numpy(), ratio_k3_estimate(log_probs, old, ref), rtol=1e-12)


def test_ratio_k3_derivative_keeps_its_digits_where_the_formula_as_written_loses_them():
    """At x = 40, k3 + 1 - e^x as written is a difference of two numbers near 2.4e17 (a spacing of 32 there): the
    simplified rho (log pi - log pi_ref) is exact."""
    log_probs, old, ref = np.array([-40.0]), np.array([-40.0]), np.array([0.0])
    assert ratio_k3_derivative(log_probs, old, ref)[0] == -40.0
    x = ref - log_probs
    as_written = (np.exp(x) - x - 1) + 1 - np.exp(x)
    assert abs(as_written[0] - (-40.0)) > 1.0
