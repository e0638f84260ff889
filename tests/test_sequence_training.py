"""Tests of reinforce_edu.sequence_training: the tiny language model and group-estimator training on a task."""

import math

import numpy as np
import pytest
import torch

from reinforce_edu.sequence_training import (
    SequenceTrainingConfig,
    TinyLanguageModel,
    train_on_task,
)
from reinforce_edu.sequences import arithmetic_task, two_prompt_task


def test_tiny_language_model_sequence_log_prob_is_sum_of_token_log_probs():
    task = arithmetic_task()
    model = TinyLanguageModel(task, seed=3)
    tokens = (1, 0, 2)  # "21<eos>"
    states = task.answer_states(0, tokens)
    token_log_probs = model.log_prob(np.array(states), np.array(tokens))
    table = model.table()
    by_hand = sum(math.log(table[s, a]) for s, a in zip(states, tokens))
    assert float(token_log_probs.sum().detach()) == pytest.approx(by_hand)
    # The model is a function of the prefix: different prefixes, different distributions.
    assert not np.allclose(table[states[0]], table[states[1]])


def test_training_is_seeded_and_improves_the_exact_expected_reward():
    task = arithmetic_task()
    config = SequenceTrainingConfig(estimator="rloo", group_size=8, num_updates=40, learning_rate=0.05,
                                    model="tiny_lm", seed=1)
    first, second = train_on_task(task, config), train_on_task(task, config)
    np.testing.assert_array_equal(first.history.expected_reward, second.history.expected_reward)
    assert first.history.expected_reward[0] < 0.2
    assert first.final_expected_reward > 0.9


def test_kl_penalty_keeps_the_policy_closer_to_the_reference():
    task = two_prompt_task()
    base = dict(estimator="grpo", group_size=8, num_updates=40, learning_rate=0.05, model="tabular", seed=0)
    free = train_on_task(task, SequenceTrainingConfig(**base))
    tied = train_on_task(task, SequenceTrainingConfig(**base, kl_coef=1.0))
    uniform = torch.full((task.n_states, task.n_actions), 1.0 / task.n_actions, dtype=torch.float64)

    def kl_to_uniform(result):
        p = torch.as_tensor(result.policy)
        return float((p * (p.log() - uniform.log())).sum())

    assert kl_to_uniform(tied) < kl_to_uniform(free)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(estimator="ppo"), "valid estimators are"),
        (dict(group_size=0), "group_size must be a positive integer"),
        (dict(learning_rate=float("nan")), "learning_rate must be finite, got nan"),
        (dict(kl_coef=-1.0), "kl_coef must be a finite non-negative number"),
        (dict(model="gpt"), "valid models are"),
    ],
)
def test_bad_training_configs_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SequenceTrainingConfig(**kwargs)


def test_dr_grpo_trains_with_its_one_over_max_length_weight():
    """Dr. GRPO is the batch-mean estimator with every answer weighted 1/L: on the same seed its first update
    samples the same answers and its gradient is batch_mean's divided by L = max_length (a dropped 1/L fails)."""
    task = two_prompt_task()
    gradients = {}
    for name in ("batch_mean", "dr_grpo"):
        config = SequenceTrainingConfig(estimator=name, group_size=4, num_updates=1, model="tabular", seed=2)
        gradients[name] = train_on_task(task, config).history.grad_norm[0]
    assert gradients["batch_mean"] > 0
    assert gradients["dr_grpo"] == pytest.approx(gradients["batch_mean"] / task.max_length, rel=1e-12)
