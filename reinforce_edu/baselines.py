r"""Baselines: what to subtract from the return before it weights :math:`\nabla \log \pi`.

REINFORCE weights the score :math:`\nabla_\theta \log \pi_\theta(a_t \mid s_t)` of
each step by a return :math:`G_t` (chapter 11).  Subtracting a baseline
:math:`b_t` that does not depend on the action :math:`a_t` leaves the expected
gradient unchanged, because :math:`\mathbb{E}_{a \sim \pi}[\nabla \log \pi(a|s)] = 0`,
but it can shrink the variance a lot (chapter 13):

.. math::

    \hat g = \frac1N \sum_{i=1}^N \sum_t \big(G^{(i)}_t - b^{(i)}_t\big)\,
    \nabla_\theta \log \pi_\theta(a^{(i)}_t \mid s^{(i)}_t)

(equation ``eq-baseline``).

The baselines here, for a padded batch ``returns[i, t]`` with ``mask[i, t]``
(episode ``i``, time ``t``; see :class:`~reinforce_edu.trajectories.TrajectoryBatch`):

``"none"``
    :math:`b = 0`: the notes' loop.
``"mean"`` (:func:`batch_mean_baseline`)
    Per time step: :math:`b_t = ` the mean of ``returns[:, t]`` over the
    episodes still running at ``t``.  Per step because :math:`G_t` shrinks in
    scale as fewer steps remain, so one number for all ``t`` fits badly.  It
    includes episode ``i`` itself, which biases the estimate by a factor
    :math:`1 - 1/n_t` on each step's own term (small for large batches; the
    leave-one-out baseline below removes it).
``"mean-overall"`` (:func:`overall_mean_baseline`)
    One number for the whole batch: the mean of every real entry of ``returns``.
``"learned"`` (:class:`StateValueBaseline`)
    A learned state value :math:`b_t = \hat V(s_t)`, a table fitted by
    regression on the returns of *earlier* batches, so it is independent of the
    batch it is used on and the gradient stays unbiased.
``"rloo"`` (:func:`rloo_advantages`, :func:`leave_one_out_advantages`, :func:`rloo_baseline`)
    REINFORCE leave-one-out, the group baseline used to train language models
    (Kool, van Hoof and Welling, 2019; Ahmadian et al., 2024): with a group of
    :math:`K` episodes from the same start, episode :math:`i` is compared with
    the mean of the *other* :math:`K - 1`,

    .. math:: A_i = R_i - \frac{1}{K - 1} \sum_{j \ne i} R_j = \frac{K}{K - 1}\Big(R_i - \frac1K \sum_j R_j\Big),

    unbiased because the other episodes are independent of episode ``i``.

These names are the one vocabulary of baselines: the trainer's ``baseline``
option (:data:`BASELINES`), the group estimators of language-model training
(:mod:`reinforce_edu.group_estimators`, which use ``"none"``, ``"mean"`` and
``"rloo"``) and the exact gradient statistics (:mod:`reinforce_edu.gradient_variance`,
which also knows ``"value"``, the true :math:`V^\pi(s_t)`: :data:`EXACT_BASELINES`,
:data:`GROUP_BASELINES`).  The leave-one-out advantages are written here once,
as a plain loop (:func:`rloo_advantages`) and vectorised
(:func:`leave_one_out_advantages`, tested equal); every other module calls them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .validation import check_int_at_least, check_positive_int

#: Valid baseline names (the trainer's ``baseline`` option and the command line's ``--baseline``).
BASELINES = ("none", "mean", "mean-overall", "rloo", "learned")
#: The baselines of the exact single-trajectory statistics: none, or the true state value :math:`V^\pi(s_t)`.
EXACT_BASELINES = ("none", "value")
#: The baselines of a group of ``K`` episodes: the group mean (episode ``i`` included) or leave-one-out.
GROUP_BASELINES = ("mean", "rloo")



def _check_batch(returns: Any, mask: Any) -> tuple[np.ndarray, np.ndarray]:
    returns = np.asarray(returns, dtype=np.float64)
    if returns.ndim != 2:
        raise ValueError(f"returns must have shape (N, T), got {returns.shape}")
    mask = np.ones(returns.shape, dtype=bool) if mask is None else np.asarray(mask).astype(bool)
    if mask.shape != returns.shape:
        raise ValueError(f"mask must have the shape of returns {returns.shape}, got {mask.shape}")
    return returns, mask


def batch_mean_baseline(returns: Any, mask: Any = None) -> np.ndarray:
    r"""Per-time-step batch mean :math:`b_t = \frac{1}{n_t} \sum_{i\,:\,t < T_i} G^{(i)}_t`, shape (N, T).

    Equation ``eq-baseline``.

    Parameters
    ----------
    returns : array_like, shape (N, T)
        ``returns[i, t]``, the weight of step ``t`` of episode ``i``.
    mask : array_like of bool, shape (N, T), optional
        Real steps; a column where no episode runs gets baseline 0.

    Returns
    -------
    baseline : ndarray, shape (N, T)
        The same :math:`b_t` in every row, zero on padding.
    """
    returns, mask = _check_batch(returns, mask)
    alive = mask.sum(axis=0)  # n_t
    column_mean = np.where(mask, returns, 0.0).sum(axis=0) / np.maximum(alive, 1)
    return np.where(mask, column_mean[None, :], 0.0)


def overall_mean_baseline(returns: Any, mask: Any = None) -> np.ndarray:
    """One baseline for the whole batch: the mean of every real entry of ``returns``, shape (N, T).

    Equation ``eq-baseline``.
    """
    returns, mask = _check_batch(returns, mask)
    count = mask.sum()
    mean = float(np.where(mask, returns, 0.0).sum() / count) if count else 0.0
    return np.where(mask, mean, 0.0)


def rloo_advantages(returns: Any) -> np.ndarray:
    r"""Leave-one-out advantages of one group, :math:`A_i = R_i - \frac{1}{K-1}\sum_{j \ne i} R_j`, shape (K,).

    Equation ``eq-group-update``.

    The reference implementation: a plain loop over the group, one term per
    episode, exactly as the formula reads.

    Parameters
    ----------
    returns : array_like, shape (K,)
        :math:`R_i`, the return of each of the :math:`K \ge 2` episodes of the group.

    Examples
    --------
    >>> rloo_advantages([1.0, 2.0, 6.0])
    array([-3. , -1.5,  4.5])
    """
    returns = np.asarray(returns, dtype=np.float64)
    if returns.ndim != 1:
        raise ValueError(
            f"returns must be one-dimensional (one return per episode of the group), got shape {returns.shape}"
        )
    size = len(returns)
    _check_group_of_two(size)
    if not np.isfinite(returns).all():
        i = int(np.argmax(~np.isfinite(returns)))
        raise ValueError(f"returns must be finite, but returns[{i}] = {returns[i]}")
    advantages = np.zeros(size)
    for i in range(size):
        others = [returns[j] for j in range(size) if j != i]
        advantages[i] = returns[i] - sum(others) / (size - 1)  # A_i = R_i - mean of the others
    return advantages


def _groups(n: int, group_size: int | None) -> int:
    if group_size is None:
        return n
    check_int_at_least(group_size, "group_size", 2, "or None for the whole batch")
    if n % group_size:
        raise ValueError(f"the number of episodes ({n}) must be a multiple of group_size ({group_size})")
    return int(group_size)


def _check_group_of_two(size: int) -> None:
    if size < 2:
        raise ValueError(f"a leave-one-out baseline needs a group of at least 2 episodes, got {size}")


def leave_one_out_advantages(returns: Any) -> np.ndarray:
    r"""Vectorised :func:`rloo_advantages` over the last axis (tested equal to it), shape (..., K).

    Equation ``eq-group-update``.

    With group sum :math:`S = \sum_j R_j`, :math:`A_i = R_i - (S - R_i)/(K - 1)`.

    Parameters
    ----------
    returns : array_like, shape (..., K)
        :math:`R_i` along the last axis, one group per row; :math:`K \ge 2`.
    """
    returns = np.asarray(returns, dtype=np.float64)
    _check_group_of_two(returns.shape[-1] if returns.ndim else 0)
    # mean of the others: (sum - R_i) / (K - 1)
    return returns - (returns.sum(axis=-1, keepdims=True) - returns) / (returns.shape[-1] - 1)


def rloo_group_advantages(returns: Any, group_size: int | None = None) -> np.ndarray:
    r"""Leave-one-out advantages for consecutive groups of a batch of episode returns, shape (N,).

    Equation ``eq-group-update``.

    :func:`leave_one_out_advantages` on each group of ``group_size`` consecutive episodes.

    Parameters
    ----------
    returns : array_like, shape (N,)
        One return per episode (the language-model form: the whole episode's
        return, every step of episode ``i`` then gets the same :math:`A_i`).
    group_size : int, optional
        Episodes ``[k K, (k + 1) K)`` form group ``k``; default the whole batch.
    """
    returns = np.asarray(returns, dtype=np.float64)
    if returns.ndim != 1:
        raise ValueError(f"returns must have shape (N,), got {returns.shape}")
    size = _groups(len(returns), group_size)
    return leave_one_out_advantages(returns.reshape(-1, size)).reshape(-1)


def rloo_baseline(returns: Any, mask: Any = None, group_size: int | None = None) -> np.ndarray:
    r"""Per-time-step leave-one-out baseline, shape (N, T).

    Equation ``eq-baseline``.

    :math:`b^{(i)}_t` is the mean of ``returns[j, t]`` over the *other* episodes
    ``j`` of episode ``i``'s group that are still running at ``t`` (0 when there
    is none).  It is the reward-to-go version of the RLOO baseline: unbiased,
    because it uses only episodes independent of episode ``i``.

    Parameters
    ----------
    returns : array_like, shape (N, T)
    mask : array_like of bool, shape (N, T), optional
    group_size : int, optional
        Consecutive groups of this many episodes; default the whole batch.
    """
    returns, mask = _check_batch(returns, mask)
    n, horizon = returns.shape
    size = _groups(n, group_size)
    values = np.where(mask, returns, 0.0).reshape(-1, size, horizon)
    alive = mask.reshape(-1, size, horizon)
    sums = values.sum(axis=1, keepdims=True)
    counts = alive.sum(axis=1, keepdims=True)
    others = counts - alive  # live episodes other than i at step t
    baseline = np.where(others > 0, (sums - values) / np.maximum(others, 1), 0.0)
    return np.where(mask, baseline.reshape(n, horizon), 0.0)


class StateValueBaseline:
    r"""A learned state-value baseline :math:`b_t = \hat V(s_t)`, a table with one entry per state.

    Equation ``eq-baseline``.

    Fitted by regression: :meth:`fit` takes one gradient step on the per-state
    mean squared error :math:`\frac12 \sum_{s} \overline{(\hat V(s) - G)^2}_s`
    (the average over the batch's visits to ``s``), which for a table is

    .. math:: \hat V(s) \leftarrow \hat V(s) + \alpha \big(\bar G(s) - \hat V(s)\big),

    with :math:`\bar G(s)` the batch mean of the targets at the visits to ``s``
    (unvisited states keep their value).  With :math:`\alpha = 1` the table is
    the least-squares fit to the last batch; smaller :math:`\alpha` averages
    over batches.  The trainer uses the table *before* fitting it on the current
    batch, so the baseline never depends on the episodes it is subtracted from.

    Parameters
    ----------
    n_states : int
    learning_rate : float
        :math:`\alpha \in (0, 1]`.
    """

    def __init__(self, n_states: int, learning_rate: float = 0.5):
        check_positive_int(n_states, "n_states")
        learning_rate = float(learning_rate)
        if not (0.0 < learning_rate <= 1.0):
            raise ValueError(f"learning_rate of the value baseline must lie in (0, 1], got {learning_rate}")
        self.learning_rate = learning_rate
        self.values = np.zeros(int(n_states))

    def __call__(self, states: Any, mask: Any = None) -> np.ndarray:
        """The baseline ``values[states]`` (zero where ``mask`` is false), shape of ``states``."""
        states = np.asarray(states)
        baseline = self.values[states]
        return baseline if mask is None else np.where(np.asarray(mask, dtype=bool), baseline, 0.0)

    def fit(self, states: Any, targets: Any, mask: Any = None) -> np.ndarray:
        r"""One regression step toward the batch's per-state mean target; returns the new ``values`` (S,).

        Parameters
        ----------
        states : array_like of int, shape (N, T)
            :math:`s_t` of each step (``batch.states[:, :-1]``).
        targets : array_like, shape (N, T)
            The returns the baseline should predict.
        mask : array_like of bool, shape (N, T), optional
        """
        states = np.asarray(states)
        targets = np.asarray(targets, dtype=np.float64)
        mask = np.ones(states.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if targets.shape != states.shape or mask.shape != states.shape:
            raise ValueError(
                f"states, targets and mask must share a shape, got {states.shape}, {targets.shape}, {mask.shape}"
            )
        n_states = len(self.values)
        counts = np.bincount(states[mask], minlength=n_states)
        sums = np.bincount(states[mask], weights=targets[mask], minlength=n_states)
        visited = counts > 0
        batch_mean = sums[visited] / counts[visited]  # \bar G(s)
        self.values[visited] += self.learning_rate * (batch_mean - self.values[visited])
        return self.values.copy()

    def __repr__(self) -> str:
        return f"StateValueBaseline(n_states={len(self.values)}, learning_rate={self.learning_rate})"
