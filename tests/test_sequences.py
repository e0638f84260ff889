"""The token-sequence task is an MDP of the core library: a tree of prefixes with a reward at the end."""

import math

import numpy as np
import pytest

from reinforce_edu import count_trajectories, enumerate_trajectories, expected_return, uniform_policy, value_iteration
from reinforce_edu.mdp import DENSE_ENTRY_LIMIT
from reinforce_edu.sequences import (
    EOS,
    Prompt,
    SequenceTask,
    addition_prompts,
    arithmetic_task,
    partial_credit_reward,
    reward_table_task,
    two_prompt_task,
)


def test_v3_l4_task_has_31_answers_and_every_one_is_a_trajectory():
    task = arithmetic_task()  # V = 3 (1, 2, <eos>), L = 4
    mdp = task.to_mdp()
    assert task.n_actions == 3 and task.max_length == 4
    assert task.n_answers_per_prompt == 31 == len(task.answers(0))
    pairs = list(enumerate_trajectories(mdp, uniform_policy(mdp), horizon=task.max_length))
    assert len(pairs) == 31 == count_trajectories(mdp, uniform_policy(mdp), task.max_length)
    assert math.isclose(sum(p for _, p in pairs), 1.0, abs_tol=1e-12)
    # The trajectories' actions are exactly the answers.
    assert sorted(t.actions for t, _ in pairs) == sorted(task.answers(0))
    assert all(t.terminated for t, _ in pairs)


def test_reward_only_at_the_end_and_verifier_reads_the_answer():
    task = arithmetic_task()
    mdp = task.to_mdp()
    two, eos = task.vocabulary.index("2"), task.vocabulary.index(EOS)
    start = task.state_index(0, ())
    # "2<eos>" is the right answer to 1+1=
    assert mdp.rewards[start, two, task.state_index(0, (two,))] == 0.0
    assert mdp.rewards[task.state_index(0, (two,)), eos, task.end_state] == 1.0
    assert task.reward(0, (two, eos)) == 1.0
    assert task.reward(0, (two, two, eos)) == 0.0
    # The optimum is certain success; the uniform policy succeeds with probability (1/3)^2.
    assert value_iteration(mdp).values[start] == pytest.approx(1.0)
    assert expected_return(mdp, uniform_policy(mdp)) == pytest.approx(1 / 9)


def test_answer_without_eos_is_cut_at_max_length():
    task = SequenceTask(addition_prompts([(1, 1)]), ("1", "2"), max_length=2)
    assert task.n_answers_per_prompt == 4
    assert task.answers(0) == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_partial_credit_values():
    assert partial_credit_reward("12", "12") == 1.0
    assert partial_credit_reward("12", "1") == 0.5
    assert partial_credit_reward("12", "13") == 0.5
    assert partial_credit_reward("12", "122") == pytest.approx(2 / 3)
    assert partial_credit_reward("12", "") == 0.0


def test_two_prompts_start_uniformly():
    task = two_prompt_task()
    mdp = task.to_mdp()
    assert mdp.initial[task.state_index(0, ())] == 0.5 == mdp.initial[task.state_index(1, ())]
    assert "5+7=" in mdp.state_names[task.state_index(1, ())]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(prompts=()), "at least one prompt"),
        (dict(vocabulary=("1",)), "at least 2 tokens"),
        (dict(vocabulary=("1", "1")), "distinct"),
        (dict(max_length=0), "max_length must be a positive integer"),
        (dict(verifier="fuzzy"), "valid verifiers are"),
        (dict(prompt_weights=(1.0, 2.0)), "prompt_weights must be 1"),
    ],
)
def test_bad_tasks_are_refused(kwargs, message):
    args = dict(prompts=(Prompt("1+1=", "2"),), vocabulary=("1", "2", EOS), max_length=3)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        SequenceTask(**args)




def test_to_mdp_is_sparse_one_entry_a_row_and_equals_the_dense_prefix_tree():
    """Issue 20 item 6: the MDP is built from its sparse form; entry by entry it is the tree written out densely."""
    task = SequenceTask(addition_prompts([(1, 1), (2, 3)]), ("1", "2", "5", EOS), max_length=3, verifier="partial")
    mdp = task.to_mdp()
    n, v = task.n_states, task.n_actions
    assert mdp.is_sparse and mdp.transition_matrix.nnz == n * v  # one next state a (prefix, token)
    transitions, rewards = np.zeros((n, v, n)), np.zeros((n, v, n))
    for s, (prompt_id, prefix) in enumerate(task.prefixes):
        for token in range(v):
            finished = token == task.eos or len(prefix) + 1 == task.max_length
            s_next = task.end_state if finished else task.state_index(prompt_id, prefix + (token,))
            transitions[s, token, s_next] = 1.0
            rewards[s, token, s_next] = task.reward(prompt_id, prefix + (token,)) if finished else 0.0
    transitions[task.end_state, :, task.end_state] = 1.0
    np.testing.assert_array_equal(mdp.transitions, transitions)
    np.testing.assert_array_equal(mdp.rewards, rewards)
    np.testing.assert_array_equal(mdp.initial[[task.state_index(0, ()), task.state_index(1, ())]], [0.5, 0.5])


def test_a_task_too_big_for_dense_arrays_is_built_without_them():
    """3,281 prefix states x 4 tokens: dense (S, V, S) arrays would hold 43 million entries each (0.69 GB for
    the two); the sparse MDP is solved without them, and asking for them is refused."""
    task = SequenceTask(addition_prompts([(1, 2)]), ("1", "2", "3", EOS), max_length=8)
    mdp = task.to_mdp()
    assert mdp.n_states == 3281 and mdp.n_states ** 2 * mdp.n_actions > DENSE_ENTRY_LIMIT
    with pytest.raises(ValueError, match="use mdp.transition_matrix"):
        mdp.transitions
    assert value_iteration(mdp).values[task.state_index(0, ())] == 1.0  # "3<eos>" is right


def test_a_reward_table_task_pays_its_table_and_has_the_prefix_states_of_its_length():
    table = np.arange(8.0).reshape(2, 2, 2)
    task = reward_table_task(table)
    assert task.max_length == 3 and task.n_states == 1 + 2 + 4 + 1 and task.eos is None
    for tokens in task.answers(0):
        assert task.reward(0, tokens) == table[tokens]
    assert task.answer_states(0, (1, 0, 1)) == [0, 2, task.state_index(0, (1, 0))]
    for bad, match in (([1.0], r"V >= 2 tokens, got shape \(1,\)"), ([[1.0, 2.0]], r"shape \(1, 2\)"),
                       ([[0.0, np.nan], [0.0, 0.0]], r"finite, got nan at index \(0, 1\)")):
        with pytest.raises(ValueError, match=match):
            reward_table_task(bad)
