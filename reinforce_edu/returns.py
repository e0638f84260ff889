r"""Discounted returns :math:`G_t`.

The return from time :math:`t` is

.. math:: G_t = r_t + \gamma r_{t+1} + \gamma^2 r_{t+2} + \cdots = \sum_{k \ge 0} \gamma^k r_{t+k},

(equation ``eq-return`` of the book).  It satisfies the recursion
:math:`G_t = r_t + \gamma G_{t+1}` with :math:`G_T = 0` past the last reward, so
one backward pass computes every :math:`G_t` in :math:`O(T)`.

Time indexing, once for the whole project: ``rewards[t]`` is :math:`r_t`, the
reward paid for the action taken at time ``t`` (the move from ``states[t]`` to
``states[t + 1]``); ``returns[t]`` is :math:`G_t`.  A trajectory with ``T``
actions has ``T`` rewards, ``T`` returns and ``T + 1`` states.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .arrays import is_tensor
from .validation import check_gamma, check_non_negative_int


def discounted_returns(rewards: Any, gamma: float = 1.0):
    r"""Every return :math:`G_t` of one reward sequence, computed backward.

    Equations ``eq-return`` and ``eq-returns-recursion``.

    Parameters
    ----------
    rewards : list, tuple, numpy.ndarray or torch.Tensor, shape (T,)
        ``rewards[t]`` is :math:`r_t`.
    gamma : float
        Discount factor in [0, 1].

    Returns
    -------
    returns : same family as ``rewards``
        ``returns[t]`` is :math:`G_t`.  A list or tuple gives a list of floats,
        an ndarray a float64 ndarray, a tensor a tensor of the same dtype and
        device (differentiable: it is built from the input by the recursion).

    Examples
    --------
    >>> discounted_returns([-1, -1, -1, 5])
    [2.0, 3.0, 4.0, 5.0]
    """
    gamma = check_gamma(gamma)
    if is_tensor(rewards):
        import torch  # only a tensor input needs torch: import reinforce_edu stays torch-free

        if rewards.ndim != 1:
            raise ValueError(
                f"rewards must be one-dimensional, got shape {tuple(rewards.shape)}; use discounted_returns_batch"
            )
        out = []
        running = torch.zeros((), dtype=rewards.dtype, device=rewards.device)
        for t in range(rewards.shape[0] - 1, -1, -1):
            running = rewards[t] + gamma * running  # G_t = r_t + gamma G_{t+1}
            out.append(running)
        return torch.stack(out[::-1]) if out else rewards.new_zeros(0)
    array = np.asarray(rewards, dtype=np.float64)
    if array.ndim != 1:
        raise ValueError(f"rewards must be one-dimensional, got shape {array.shape}; use discounted_returns_batch")
    bad = ~np.isfinite(array)
    if bad.any():
        t = int(np.argmax(bad))
        raise ValueError(f"rewards must be finite, but rewards[{t}] = {array[t]}")
    returns = np.zeros_like(array)
    running = 0.0
    for t in range(len(array) - 1, -1, -1):
        running = array[t] + gamma * running  # G_t = r_t + gamma G_{t+1}
        returns[t] = running
    if isinstance(rewards, np.ndarray):
        return returns
    return [float(g) for g in returns]


def discounted_returns_batch(rewards: Any, mask: Any = None, gamma: float = 1.0):
    r"""Returns for a padded batch of episodes, time second: ``rewards[i, t]``.

    Equation ``eq-return``.

    Parameters
    ----------
    rewards : numpy.ndarray or torch.Tensor, shape (N, T)
        Rewards of ``N`` episodes padded to ``T`` steps.
    mask : array of bool or 0/1, shape (N, T), optional
        ``mask[i, t]`` is true where step ``t`` of episode ``i`` really happened.
        Padded steps must come after the real ones; their rewards are ignored
        and their returns are zero.
    gamma : float
        Discount factor in [0, 1].

    Returns
    -------
    returns : same family as ``rewards``, shape (N, T)
        ``returns[i, t]`` is :math:`G_t` of episode ``i`` (zero on padding).

    The loop runs over time only (``T`` vectorised steps over the batch); it is
    tested equal to :func:`discounted_returns` episode by episode.

    Examples
    --------
    The notes' walk and a shorter episode (two real steps, then padding), in one batch:

    >>> import numpy as np
    >>> rewards = np.array([[-1.0, -1.0, -1.0, 5.0], [-1.0, 5.0, 0.0, 0.0]])
    >>> mask = np.array([[True, True, True, True], [True, True, False, False]])
    >>> discounted_returns_batch(rewards, mask).tolist()
    [[2.0, 3.0, 4.0, 5.0], [4.0, 5.0, 0.0, 0.0]]
    """
    gamma = check_gamma(gamma)
    tensor = is_tensor(rewards)
    if tensor:
        import torch  # only a tensor input needs torch: import reinforce_edu stays torch-free

        r = rewards
        m = torch.ones_like(r, dtype=torch.bool) if mask is None else torch.as_tensor(mask, device=r.device).bool()
    else:
        r = np.asarray(rewards, dtype=np.float64)
        m = np.ones(r.shape, dtype=bool) if mask is None else np.asarray(mask).astype(bool)
    if r.ndim != 2:
        raise ValueError(f"rewards must have shape (N, T), got {tuple(r.shape)}")
    if tuple(m.shape) != tuple(r.shape):
        raise ValueError(f"mask must have the shape of rewards {tuple(r.shape)}, got {tuple(m.shape)}")
    m_np = m.cpu().numpy() if tensor else m
    if m_np.shape[1] > 1:
        gaps = (~m_np[:, :-1]) & m_np[:, 1:]
        if gaps.any():
            i, t = (int(v) for v in np.argwhere(gaps)[0])
            raise ValueError(
                f"mask must be true on a prefix of each row, but episode {i} has a real step at t = {t + 1} "
                f"after padding at t = {t}"
            )
    if tensor:
        r = torch.where(m, r, torch.zeros_like(r))
        columns = []
        running = torch.zeros_like(r[:, 0]) if r.shape[1] else r.new_zeros(r.shape[0])
        for t in range(r.shape[1] - 1, -1, -1):
            running = r[:, t] + gamma * running
            columns.append(running)
        return torch.stack(columns[::-1], dim=1) if columns else r.clone()
    r = np.where(m, r, 0.0)
    bad = ~np.isfinite(r)
    if bad.any():
        i, t = (int(v) for v in np.argwhere(bad)[0])
        raise ValueError(f"rewards must be finite, but rewards[{i}, {t}] = {r[i, t]}")
    returns = np.zeros_like(r)
    running = np.zeros(r.shape[0])
    for t in range(r.shape[1] - 1, -1, -1):
        running = r[:, t] + gamma * running  # G_t = r_t + gamma G_{t+1}, all episodes at once
        returns[:, t] = running
    return returns


def discount_powers(length: int, gamma: float) -> np.ndarray:
    r"""``[1, gamma, gamma^2, ..., gamma^(length-1)]``: the weights :math:`\gamma^k` of a return.

    Equation ``eq-return``.

    Examples
    --------
    >>> discount_powers(4, 0.9).tolist()
    [1.0, 0.9, 0.81, 0.7290000000000001]
    """
    gamma = check_gamma(gamma)
    return gamma ** np.arange(int(length), dtype=np.float64)


def net_return(reward: float, steps: int, step_cost: float = -1.0, gamma: float = 1.0) -> float:
    r"""Return of a path that pays ``step_cost`` on ``steps`` moves, then ``reward`` on entering the goal.

    Equation ``eq-returns-undiscounted``.

    The notes compare a 3-step and a 10-step path to the +5: counting one unit
    of fuel per step, they net ``5 - 3 = 2`` and ``5 - 10 = -5``.  In the grid
    world's bookkeeping (entering a terminal pays its reward instead of the
    step cost) that is ``steps`` paid moves followed by the move into the goal,
    :math:`\sum_{k<n} \gamma^k c + \gamma^{n} R` with ``n = steps``, cost
    ``c`` and reward ``R``; the Figure 1 path (3 paid moves, then +5) is
    ``net_return(5, 3) == 2``.

    Examples
    --------
    The notes' two paths to the +5: three paid moves net 2, ten net -5:

    >>> net_return(5, 3), net_return(5, 10)
    (2.0, -5.0)
    """
    steps = check_non_negative_int(steps, "steps")
    rewards = [float(step_cost)] * steps + [float(reward)]
    weights = discount_powers(len(rewards), gamma)
    return float(np.dot(weights, rewards))
