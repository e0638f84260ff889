"""Group estimators, the formulas: advantages, weights, the vocabulary of estimators and Dr. GRPO's loss.

The exact bias and variance of the estimators are tested in test_group_analysis.py, several steps on one batch
and the KL penalty in test_ppo_clip.py.
"""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from reinforce_edu.baselines import GROUP_BASELINES
from reinforce_edu.baselines import rloo_advantages as plain_loop
from reinforce_edu.group_analysis import answer_table
from reinforce_edu.group_estimators import (
    DR_GRPO,
    ESTIMATORS,
    GROUP_ESTIMATOR_BASELINES,
    NAMED_ESTIMATORS,
    GroupEstimator,
    answer_weights,
    dr_grpo_loss,
    get_estimator,
    group_advantages,
    grpo_advantages,
)
from reinforce_edu.policies import softmax_policy
from reinforce_edu.sequences import EOS, SequenceTask, addition_prompts


def small_task(verifier="partial"):
    return SequenceTask(addition_prompts([(5, 7)]), ("1", "2", EOS), max_length=3, verifier=verifier)


# ---------------------------------------------------------------- the vocabulary
def test_one_vocabulary_of_baselines_with_the_baselines_module():
    assert GROUP_ESTIMATOR_BASELINES == ("none",) + GROUP_BASELINES
    assert {e.baseline for e in NAMED_ESTIMATORS.values()} == set(GROUP_ESTIMATOR_BASELINES)
    assert get_estimator("dr_grpo") is DR_GRPO and get_estimator(DR_GRPO) is DR_GRPO


def test_the_second_rloo_function_is_gone():
    import reinforce_edu.group_estimators as module

    assert not hasattr(module, "rloo_advantages")  # callers use group_advantages(r, "rloo")


# ---------------------------------------------------------------- the formulas
def test_rloo_advantage_is_reward_minus_mean_of_the_others():
    rewards = np.array([1.0, 0.0, 0.0, 1.0])
    expected = [1 - 1 / 3, 0 - 2 / 3, 0 - 2 / 3, 1 - 1 / 3]
    np.testing.assert_allclose(group_advantages(rewards, "rloo"), expected)
    # Equivalently K / (K - 1) times the batch-mean advantage (K = 4 answers).
    np.testing.assert_allclose(group_advantages(rewards, "rloo"), 4 / 3 * group_advantages(rewards, "batch_mean"))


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
        (lambda: answer_weights(DR_GRPO, [1, 2], 0), "max_length"),
    ],
)
def test_bad_input_is_refused(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@given(st.lists(st.floats(min_value=-10, max_value=10), min_size=2, max_size=8))
def test_vectorised_rloo_equals_the_plain_loop_of_the_baselines_module(rewards):
    np.testing.assert_allclose(group_advantages(np.array(rewards), "rloo"), plain_loop(rewards), atol=1e-9)



# ------------------------------------------------------------- Dr. GRPO
def test_dr_grpo_weights_every_answer_by_the_same_constant_and_excludes_length_normalisation():
    np.testing.assert_allclose(answer_weights(DR_GRPO, [1, 2, 3], 3), [1 / 3] * 3)
    np.testing.assert_allclose(answer_weights("grpo", [1, 2, 4], 4), [1, 1 / 2, 1 / 4])
    np.testing.assert_allclose(answer_weights("rloo", [1, 2], 4), [1, 1])
    with pytest.raises(ValueError, match="exclude each other"):
        GroupEstimator("mean", normalize_length=True, constant_length=True)



def test_dr_grpo_loss_is_minus_the_dr_grpo_update_in_gradient():
    """Central differences of dr_grpo_loss in the logits equal minus the dr_grpo update of the same group."""
    task = small_task("partial")
    logits = np.random.default_rng(12).normal(size=(task.n_states, 3))
    answers, _, rewards, lengths, scores = answer_table(task, logits)
    group = [0, 5, 9, 14]

    def loss(theta):
        policy = softmax_policy(theta.reshape(logits.shape))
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
