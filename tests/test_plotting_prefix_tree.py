"""The prefix-tree figure of chapter 15."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from reinforce_edu.plotting import plot_prefix_tree, prefix_tree_layout
from reinforce_edu.policies import softmax_policy
from reinforce_edu.sequences import arithmetic_task, two_prompt_task


@pytest.mark.parametrize("max_length", [2, 3, 4])
def test_layout_has_one_leaf_per_answer_and_a_tree_of_edges(max_length):
    task = arithmetic_task(max_length=max_length)
    nodes, edges = prefix_tree_layout(task)
    leaves = [tokens for tokens, (_, _, leaf) in nodes.items() if leaf]
    assert sorted(leaves) == sorted(task.answers(0))
    assert len(edges) == len(nodes) - 1  # a tree
    inner = [tokens for tokens, (_, _, leaf) in nodes.items() if not leaf]
    assert len(inner) == task.n_states - 1  # every prefix state of the prompt, END excluded
    for parent, child, token in edges:
        assert child[:-1] == parent and child[-1] == token


def test_figure_draws_every_leaf_and_labels_edges_with_probabilities():
    task = two_prompt_task(max_length=2)
    policy = softmax_policy(np.random.default_rng(0).normal(size=(task.n_states, task.n_actions)))
    figure = plot_prefix_tree(task, policy, prompt_id=1)
    ax = figure.axes[0]
    leaves = [c for c in ax.collections if c.get_gid() == "leaf"]
    assert len(leaves) == task.n_answers_per_prompt
    texts = [t.get_text() for t in ax.texts]
    first = task.state_index(1, ())
    assert f"1\n{policy[first, 0]:.2f}" in texts
    with pytest.raises(ValueError, match="policy must have shape"):
        plot_prefix_tree(task, policy[:2])
