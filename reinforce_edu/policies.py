r"""Tabular policies as arrays: ``policy[s, a]`` is :math:`\pi(a \mid s)`, shape (S, A).

These are the plain-numpy policies the exact solvers take; the softmax policy and its score, which need no
world, are in :mod:`reinforce_edu.softmax` (and importable from here).  The trainable torch
policies (a logits table, the notes' ``PolicyNetwork``) live in
:mod:`reinforce_edu.policy_models` and turn into such an array with
``.table(world)``.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .mdp import as_mdp
from .softmax import softmax, softmax_policy, softmax_score  # noqa: F401 - re-exported: the book's policies.softmax
from .validation import check_unit_interval


def uniform_policy(world) -> np.ndarray:
    """Every action equally likely in every state.

    Examples
    --------
    >>> import reinforce_edu as rl
    >>> uniform_policy(rl.figure1_world())[0].tolist()
    [0.25, 0.25, 0.25, 0.25]
    """
    mdp = as_mdp(world)
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def deterministic_policy(world, actions: Sequence[int] | Mapping[int, int]) -> np.ndarray:
    """The one-hot policy that takes ``actions[s]`` in state ``s``.

    ``actions`` is a sequence of length S, or a mapping from state to action
    (states left out take action 0).

    Examples
    --------
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> deterministic_policy(world, {world.state_index((0, 0)): rl.UP})[0].tolist()  # others take action 0
    [0.0, 1.0, 0.0, 0.0]
    """
    mdp = as_mdp(world)
    if isinstance(actions, Mapping):
        chosen = np.zeros(mdp.n_states, dtype=int)
        for s, a in actions.items():
            if not 0 <= int(s) < mdp.n_states:  # a negative key would silently index from the end
                raise ValueError(f"state {s} in actions is not a state index in [0, {mdp.n_states})")
            chosen[int(s)] = int(a)
    else:
        chosen = np.asarray(actions, dtype=int)
        if chosen.shape != (mdp.n_states,):
            raise ValueError(f"actions must have one entry per state ({mdp.n_states}), got shape {chosen.shape}")
    bad = (chosen < 0) | (chosen >= mdp.n_actions)
    if bad.any():
        s = int(np.argmax(bad))
        raise ValueError(f"actions[{s}] = {chosen[s]} is not an action index in [0, {mdp.n_actions})")
    policy = np.zeros((mdp.n_states, mdp.n_actions))
    policy[np.arange(mdp.n_states), chosen] = 1.0
    return policy


def policy_with_probabilities(world, choices: Mapping[int, tuple[int, float]], base=None) -> np.ndarray:
    r"""A policy that gives chosen actions chosen probabilities, spreading the rest evenly.

    For each ``state: (action, probability)`` in ``choices`` the row becomes
    :math:`\pi(\text{action} \mid \text{state}) = p` and :math:`(1 - p) / (A - 1)`
    on every other action.  Rows not in ``choices`` come from ``base``
    (default: uniform).  Used to set up the notes' worked example, where only
    the probabilities of the actions actually taken are given.

    Returns
    -------
    ndarray, shape (S, A)
    """
    mdp = as_mdp(world)
    policy = uniform_policy(mdp) if base is None else mdp.check_policy(base).copy()
    for state, (action, probability) in choices.items():
        state, action, probability = int(state), int(action), float(probability)
        if not 0 <= state < mdp.n_states:
            raise ValueError(f"choices: state {state} is not a state index in [0, {mdp.n_states})")
        if not 0 <= action < mdp.n_actions:
            raise ValueError(
                f"choices: action {action} of state {state} is not an action index in [0, {mdp.n_actions})"
            )
        if not 0.0 <= probability <= 1.0:
            raise ValueError(
                f"choices: the probability of action {action} in state {state} must lie in [0, 1], got {probability}"
            )
        policy[state] = (1.0 - probability) / (mdp.n_actions - 1)
        policy[state, action] = probability
    return mdp.check_policy(policy)


def epsilon_greedy(policy, epsilon: float) -> np.ndarray:
    """Mix a policy with the uniform one: ``(1 - epsilon) * policy + epsilon / A``.

    Equation ``eq-epsilon-greedy``.
    """
    policy = np.asarray(policy, dtype=np.float64)
    epsilon = check_unit_interval(epsilon, "epsilon")
    return (1.0 - epsilon) * policy + epsilon / policy.shape[1]


def policy_entropy(policy) -> np.ndarray:
    r""":math:`H(\pi(\cdot \mid s)) = -\sum_a \pi(a|s) \log \pi(a|s)` per state, shape (S,)."""
    policy = np.asarray(policy, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(policy > 0, policy * np.log(np.where(policy > 0, policy, 1.0)), 0.0)
    return -terms.sum(axis=1)
