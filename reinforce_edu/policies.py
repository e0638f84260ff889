r"""Tabular policies as arrays: ``policy[s, a]`` is :math:`\pi(a \mid s)`, shape (S, A).

These are the plain-numpy policies the exact solvers take.  The trainable torch
policies (a logits table, the notes' ``PolicyNetwork``) live in
:mod:`reinforce_edu.policy_models` and turn into such an array with
``.table(world)``.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .mdp import as_mdp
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


def softmax(logits, axis: int = -1) -> np.ndarray:
    r""":math:`\mathrm{softmax}(z)_a = e^{z_a} / \sum_b e^{z_b}`, computed stably (the max is subtracted first).

    Equation ``eq-softmax``.
    """
    z = np.asarray(logits, dtype=np.float64)
    if not np.isfinite(z).all():
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(z))[0])
        raise ValueError(f"logits must be finite, but logits[{', '.join(map(str, index))}] = {z[index]}")
    z = z - z.max(axis=axis, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=axis, keepdims=True)


def softmax_policy(logits) -> np.ndarray:
    r"""The tabular softmax policy :math:`\pi_\theta(a \mid s) = \mathrm{softmax}(\theta_s)_a` of logits (S, A).

    Equation ``eq-softmax``, applied to each state's row of logits.

    Examples
    --------
    Logits :math:`\log 4, \log 3, \log 2, \log 1` give the notes' example row at (2, 3):

    >>> import numpy as np
    >>> softmax_policy(np.log([[4.0, 3.0, 2.0, 1.0]])).round(12).tolist()
    [[0.4, 0.3, 0.2, 0.1]]
    """
    logits = np.asarray(logits, dtype=np.float64)
    if logits.ndim != 2:
        raise ValueError(f"logits must have shape (S, A), got {logits.shape}")
    return softmax(logits, axis=1)


def softmax_score(policy, states, actions) -> np.ndarray:
    r"""The score :math:`\nabla_\theta \log \pi_\theta(a \mid s)` of a tabular softmax policy, pair by pair.

    With :math:`\pi_\theta(\cdot \mid s) = \mathrm{softmax}(\theta_s)`, the derivative of
    :math:`\log \pi_\theta(a \mid s)` with respect to :math:`\theta_{s', b}` is
    :math:`[s' = s]\,([a = b] - \pi(b \mid s))` (equation ``eq-softmax-gradient``): row ``s`` of the score is
    ``onehot(a) - policy[s]`` and every other row is zero.

    Parameters
    ----------
    policy : array_like, shape (S, A)
        ``policy[s, a]`` is :math:`\pi_\theta(a \mid s)` (for example ``softmax_policy(logits)``).
    states, actions : array_like of int, one shape ``I`` (a scalar, (T,), (N, T), ...)
        The pairs :math:`(s_i, a_i)`.

    Returns
    -------
    ndarray, shape ``I + (S, A)``
        ``scores[i]`` is the score of the pair ``(states[i], actions[i])``.

    Examples
    --------
    >>> import numpy as np
    >>> softmax_score(np.full((2, 2), 0.5), 1, 0)
    array([[ 0. ,  0. ],
           [ 0.5, -0.5]])
    """
    policy = np.asarray(policy, dtype=np.float64)
    if policy.ndim != 2:
        raise ValueError(f"policy must have shape (S, A), got {policy.shape}")
    n_states, n_actions = policy.shape
    states, actions = np.asarray(states), np.asarray(actions)
    if states.shape != actions.shape:
        raise ValueError(f"states and actions must have one shape, got {states.shape} and {actions.shape}")
    for name, values, size in (("states", states, n_states), ("actions", actions, n_actions)):
        if values.size and not np.issubdtype(values.dtype, np.integer):
            raise TypeError(f"{name} must be integer indices, got dtype {values.dtype}")
        bad = (values < 0) | (values >= size)
        if bad.any():
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(f"{name}{list(index)} = {values[index]} is not an index in [0, {size})")
    scores = np.zeros(states.shape + (n_states, n_actions))
    where = np.indices(states.shape)
    scores[(*where, states)] = -policy[states]  # d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b
    scores[(*where, states, actions)] += 1.0
    return scores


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
