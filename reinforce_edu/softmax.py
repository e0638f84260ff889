r"""The softmax and the tabular softmax policy, with its score: world-free numpy, no MDP needed.

:func:`softmax` is equation ``eq-softmax``, :func:`softmax_policy` applies it to each state's row of logits,
and :func:`softmax_score` is :math:`\nabla_\theta \log \pi_\theta(a \mid s)` (``eq-softmax-gradient``).  They live
apart from :mod:`reinforce_edu.policies` (which re-exports them) because they need neither a world nor scipy:
the grader's exercises on the softmax import them without loading the MDP.
"""

from __future__ import annotations

import numpy as np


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
