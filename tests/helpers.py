"""Small random objects shared by the test modules (one copy of each, imported as ``from helpers import ...``).

Every helper takes a seed, so a test that uses it is deterministic.  A ``world`` argument may be a
grid world or a :class:`~reinforce_edu.mdp.TabularMDP` (anything :func:`~reinforce_edu.mdp.as_mdp` accepts).
"""

from __future__ import annotations

import ast
import inspect

import numpy as np

from reinforce_edu.mdp import TabularMDP, as_mdp
from reinforce_edu.policies import softmax_policy


def random_logits(world, seed: int = 1, scale: float = 1.0) -> np.ndarray:
    """Standard normal logits ``theta[s, a]`` (times ``scale``), shape (S, A)."""
    mdp = as_mdp(world)
    return np.random.default_rng(seed).normal(size=(mdp.n_states, mdp.n_actions)) * scale


def random_policy(world, seed: int = 1) -> np.ndarray:
    """The softmax policy of :func:`random_logits`: every action has positive probability, shape (S, A)."""
    return softmax_policy(random_logits(world, seed))


def random_mdp(seed: int = 0, n_states: int = 5, n_actions: int = 3, gamma: float = 0.7) -> TabularMDP:
    """A small random MDP: each (s, a) has two next states; the last state is terminal; the start is random,
    and may be the terminal state itself (a zero-length episode)."""
    rng = np.random.default_rng(seed)
    transitions = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states - 1):
        for a in range(n_actions):
            targets = rng.choice(n_states, size=2, replace=False)
            transitions[s, a, targets] = rng.dirichlet([1.0, 1.0])
    transitions[-1, :, -1] = 1.0
    rewards = rng.normal(size=(n_states, n_actions, n_states))
    rewards[-1] = 0.0
    initial = rng.dirichlet(np.ones(n_states))
    terminal = np.zeros(n_states, dtype=bool)
    terminal[-1] = True
    return TabularMDP(transitions, rewards, gamma, initial, terminal)


def wide_mdp(seed: int = 0, n_states: int = 14, n_actions: int = 11) -> TabularMDP:
    """A random MDP with many actions (A - 1 > 8) and wide next-state supports (K up to S): both binary-search paths."""
    rng = np.random.default_rng(seed)
    transitions = rng.random((n_states, n_actions, n_states)) * (rng.random((n_states, n_actions, n_states)) < 0.7)
    transitions[:, :, 0] += 1e-3  # every row reaches the terminal state 0
    transitions /= transitions.sum(axis=2, keepdims=True)
    transitions[0] = 0.0
    transitions[0, :, 0] = 1.0
    rewards = rng.normal(size=(n_states, n_actions, n_states))
    rewards[0] = 0.0
    initial = rng.dirichlet(np.ones(n_states))
    return TabularMDP(transitions, rewards, 1.0, initial, np.arange(n_states) == 0)


def sparse_policy(mdp, seed: int) -> np.ndarray:
    """A random policy with some zero-probability actions (ties in the cumulative sums)."""
    policy = random_policy(mdp, seed=seed)
    policy[np.random.default_rng(seed).random(policy.shape) < 0.3] = 0.0
    policy[:, 0] += 1e-3
    return policy / policy.sum(axis=1, keepdims=True)


def two_state_chain() -> TabularMDP:
    """``s1 --any--> s0 --any--> s0``: ``r = -1`` for action 1 in ``s1``, ``r = +2`` for action 0 in ``s0``; the
    start is ``s1``, no state is terminal; used at horizon 2 (the chain where reward-to-go raises the variance of
    the gradient estimate by 9/7)."""
    transitions = np.zeros((2, 2, 2))
    transitions[:, :, 0] = 1.0
    rewards = np.zeros((2, 2, 2))
    rewards[0, 0, 0], rewards[1, 1, 0] = 2.0, -1.0
    return TabularMDP(transitions, rewards, 1.0, [0.0, 1.0], [False, False])


def documented_fields(config_class) -> set[str]:
    """The fields of a dataclass that have a docstring (a string right after the field, as in CleanRL)."""
    tree = ast.parse(inspect.getsource(config_class))
    body = tree.body[0].body
    return {
        node.target.id for node, following in zip(body, body[1:])
        if isinstance(node, ast.AnnAssign) and isinstance(following, ast.Expr)
        and isinstance(following.value, ast.Constant)
    }
