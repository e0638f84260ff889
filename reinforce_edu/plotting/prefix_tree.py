"""The prefix tree of a token task: every answer to a prompt is one path from the prompt to a leaf.

Each node is a prefix (the prompt and the tokens written so far); each edge is one token, labelled with its
probability under the given policy; each leaf is a finished answer (ended by ``<eos>`` or cut at
``max_length``), coloured by the verifier's reward and labelled with the answer's probability.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from ..sequences import SequenceTask
from ._axes import new_or_given_ax
from .description import describe, number

__all__ = ["prefix_tree_layout", "plot_prefix_tree"]


def prefix_tree_layout(task: SequenceTask, prompt_id: int = 0):
    """Positions of the prefix tree: ``(nodes, edges)``.

    ``nodes`` maps a token tuple (the prefix; a finished answer for a leaf) to ``(x, depth, is_leaf)``, the leaves
    in the order of :meth:`SequenceTask.answers` sorted by their tokens, at x = 0, 1, 2, ...; an inner node sits at
    the mean x of its children.  ``edges`` lists ``(parent, child, token)``.
    """
    leaves = sorted(task.answers(prompt_id))
    nodes: dict[tuple[int, ...], tuple[float, int, bool]] = {}
    for x, answer in enumerate(leaves):
        nodes[answer] = (float(x), len(answer), True)
    edges = []
    inner = sorted({answer[:t] for answer in leaves for t in range(len(answer))}, key=len, reverse=True)
    for prefix in inner:
        children = [c for c in nodes if len(c) == len(prefix) + 1 and c[:len(prefix)] == prefix]
        nodes[prefix] = (float(np.mean([nodes[c][0] for c in children])), len(prefix), False)
        edges.extend((prefix, c, c[-1]) for c in children)
    return nodes, edges


def plot_prefix_tree(task: SequenceTask, policy=None, prompt_id: int = 0, ax=None, title: str | None = None):
    """Draw the prefix tree of one prompt; with ``policy`` (an (S, V) table) label edges and leaves by probability.

    Returns the figure.  Leaves are green when the reward is 1, grey when 0, in between for partial credit.
    """
    nodes, edges = prefix_tree_layout(task, prompt_id)
    width = max(6.0, 0.45 * sum(1 for n in nodes.values() if n[2]))
    ax = new_or_given_ax(ax, (width, 1.3 * (task.max_length + 1.5)))
    policy = None if policy is None else np.asarray(policy, dtype=float)
    if policy is not None and policy.shape != (task.n_states, task.n_actions):
        raise ValueError(f"policy must have shape (S, V) = ({task.n_states}, {task.n_actions}), got {policy.shape}")
    cmap = plt.get_cmap("RdYlGn")
    for parent, child, token in edges:
        (x0, y0, _), (x1, y1, _) = nodes[parent], nodes[child]
        ax.plot([x0, x1], [-y0, -y1], color="0.6", lw=0.8, zorder=1, gid="edge")
        label = task.vocabulary[token].replace("<eos>", "eos")
        if policy is not None:
            label += f"\n{policy[task.state_index(prompt_id, parent), token]:.2f}"
        ax.text((x0 + x1) / 2, -(y0 + y1) / 2, label, fontsize=6, ha="center", va="center",
                bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.8), zorder=3)
    for tokens, (x, depth, leaf) in nodes.items():
        if leaf:
            reward = task.reward(prompt_id, tokens)
            ax.scatter([x], [-depth], s=60, color=cmap(0.15 + 0.7 * reward), edgecolor="black", zorder=4, gid="leaf")
            text = task.decode(tokens) or "(empty)"
            if policy is not None:
                states = task.answer_states(prompt_id, tokens)
                text += f"\n{np.prod([policy[s, a] for s, a in zip(states, tokens)]):.3f}"
            ax.text(x, -depth - 0.35, text, fontsize=6, ha="center", va="top", rotation=0, zorder=4)
        else:
            ax.scatter([x], [-depth], s=30, color="white", edgecolor="black", zorder=4, gid="prefix")
    root = nodes[()]
    ax.text(root[0], 0.35, task.prompts[prompt_id].text, ha="center", va="bottom", fontsize=9, weight="bold")
    ax.set_ylim(-task.max_length - 1.2, 0.9)
    ax.set_axis_off()
    ax.set_title(title or f"Every answer to {task.prompts[prompt_id].text} is one path of the prefix tree")
    answers = [tokens for tokens, (_, _, leaf) in nodes.items() if leaf]
    rewarded_answers = [a for a in answers if task.reward(prompt_id, a) >= 1.0]
    rewarded = [f'"{task.decode(a)}"' if task.decode(a) else "the empty answer" for a in rewarded_answers]
    count = {0: "no answer", 1: "one answer"}.get(len(rewarded), f"{len(rewarded)} answers")
    listed = f", {', '.join(rewarded[:4])}{', ...' if len(rewarded) > 4 else ''}," if rewarded else ""
    text = (f"Prefix tree of the prompt {task.prompts[prompt_id].text}: {len(answers)} answers of at most "
            f"{task.max_length} tokens, each a path from the prompt to a leaf; {count}{listed} "
            f"earn{'s' if len(rewarded) == 1 else ''} the full reward of 1.")
    if policy is not None:
        probability = {a: float(np.prod([policy[s, t] for s, t in zip(task.answer_states(prompt_id, a), a)]))
                       for a in answers}
        likeliest = max(answers, key=lambda a: probability[a])
        correct = sum(probability[a] for a in rewarded_answers)
        name = f'"{task.decode(likeliest)}"' if task.decode(likeliest) else "the empty one"
        text += (f" Under the policy each edge carries its token's probability: the likeliest answer is {name} "
                 f"({number(probability[likeliest], 3)}), and "
                 + (f"the full reward's answer has probability {number(correct, 3)}." if len(rewarded) == 1 else
                    f"the fully rewarded answers have probability {number(correct, 3)} together."))
    describe(ax, text)
    return ax.figure
