r"""The REINFORCE loss: a loss whose gradient, for the right data, is minus the policy-gradient estimate.

For a padded batch of ``N`` episodes (``rewards[i, t]``, ``mask[i, t]``; see
:class:`~reinforce_edu.trajectories.TrajectoryBatch`)

.. math::

    L(\theta) = -\frac1N \sum_{i=1}^N \sum_{t=0}^{T_i - 1} w_t\, \Psi^{(i)}_t \log \pi_\theta(a^{(i)}_t \mid s^{(i)}_t),
    \qquad \Psi^{(i)}_t = R^{(i)}_t - b^{(i)}_t,

with :math:`R_t = G_t` (reward-to-go, equation ``eq-reward-to-go``) or :math:`R_t = G_0`
(the full return on every step), a baseline :math:`b_t` (equation ``eq-baseline``;
:mod:`reinforce_edu.baselines`) and :math:`w_t = \gamma^t` or 1.  With ``N = 1``,
reward-to-go, no baseline and :math:`w_t = 1` it is the notes' loss (equation
``eq-reinforce-loss``).

The pieces, each computed once per batch:

1. :func:`step_returns` -- :math:`R_t`, from one backward pass over the rewards;
2. :func:`batch_baseline` -- :math:`b_t` for the estimator's ``baseline`` option,
   from those returns;
3. :func:`weights_from_returns` -- :math:`w_t \Psi_t` (optionally standardised);
4. :func:`weighted_loss` -- the loss from the weights and :math:`\log \pi`: the package's one loss formula,
   used by every trainer (the grid trainers, :mod:`reinforce_edu.sequence_training` with the weights of
   :func:`reinforce_edu.group_estimators.answer_weights`).

:class:`EstimatorOptions` holds the estimator's choices (:math:`\gamma`, :math:`G_t` or :math:`G_0`, the baseline,
its group size, :math:`\gamma^t`, standardising); the trainer's config hands its own over
(:attr:`reinforce_edu.trainer.TrainerConfig.estimator_options`).  :func:`step_weights` (1 and 3) and
:func:`reinforce_loss` (1, 3 and 4) are the same computation from the rewards, for a caller that has no returns
at hand; :func:`reinforce_loss` keeps the exercise's signature (exercise 12).

Only :func:`weighted_loss` and :func:`reinforce_loss` need torch (they take a tensor of log-probabilities); the
weights are numpy, so that the exact gradient statistics (:mod:`reinforce_edu.gradient_variance`) share them
without torch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .arrays import as_numpy
from .baselines import (
    BASELINES,
    StateValueBaseline,
    batch_mean_baseline,
    overall_mean_baseline,
    rloo_baseline,
    rloo_group_advantages,
)
from .extras import require
from .returns import discounted_returns_batch
from .trajectories import TrajectoryBatch
from .validation import check_choice, check_gamma, check_int_at_least


@dataclass(frozen=True)
class EstimatorOptions:
    r"""The choices of the REINFORCE estimator, one field each: what weights :math:`w_t \Psi_t` a batch gets.

    Examples
    --------
    >>> EstimatorOptions(gamma=0.9, baseline="rloo", group_size=4)
    EstimatorOptions(gamma=0.9, reward_to_go=True, baseline='rloo', group_size=4, gamma_t=False, normalize=False)
    """

    gamma: float = 1.0
    r"""Discount of the returns :math:`G_t` (and of the :math:`\gamma^t` factor), in [0, 1]."""

    reward_to_go: bool = True
    """Weight step ``t`` by :math:`G_t` (reward-to-go) instead of the full return :math:`G_0`."""

    baseline: str = "none"
    """What to subtract from the returns: one of :data:`reinforce_edu.baselines.BASELINES`."""

    group_size: int | None = None
    """Group size of the ``"rloo"`` baseline (at least 2); ``None`` is one group of the whole batch."""

    gamma_t: bool = False
    r"""Multiply step ``t``'s weight by :math:`\gamma^t`."""

    normalize: bool = False
    r"""Standardise :math:`\Psi` over the batch before the :math:`\gamma^t` factor."""

    def __post_init__(self) -> None:
        check_gamma(self.gamma)
        check_choice(self.baseline, "baseline", BASELINES)
        if self.baseline == "rloo" and self.group_size is not None:
            check_int_at_least(self.group_size, "group_size", 2, "a leave-one-out group needs another episode")


def step_returns(rewards: Any, mask: Any, gamma: float, reward_to_go: bool = True) -> np.ndarray:
    r"""``returns[i, t]`` :math:`= R_t`: :math:`G_t` (reward-to-go) or :math:`G_0` on every step, shape (N, T).

    :math:`G_t = r_t + \gamma G_{t+1}` is computed backward once
    (:func:`~reinforce_edu.returns.discounted_returns_batch`, equation ``eq-return``).

    Parameters
    ----------
    rewards : array_like, shape (N, T)
        ``rewards[i, t]`` of a padded batch.
    mask : array_like of bool, shape (N, T)
        Real steps (a prefix of each row).
    gamma : float
        Discount of the returns.
    reward_to_go : bool
        :math:`G_t` (True) or :math:`G_0` on every step (False).

    Returns
    -------
    returns : ndarray, shape (N, T)
        Zero on padding.
    """
    rewards = np.asarray(as_numpy(rewards), dtype=np.float64)
    mask = np.asarray(as_numpy(mask)).astype(bool)
    returns = discounted_returns_batch(rewards, mask, gamma)  # G_t, computed backward
    if not reward_to_go:
        first = returns[:, :1] if returns.shape[1] else np.zeros((returns.shape[0], 1))
        returns = np.where(mask, first, 0.0)  # G_0 on every step
    return returns


def weights_from_returns(
    returns: Any, mask: Any, gamma: float, baseline: Any = None, gamma_t: bool = False, normalize: bool = False,
) -> np.ndarray:
    r"""The weight :math:`w_t \Psi_t = w_t (R_t - b_t)` of every :math:`\log \pi(a_t|s_t)`, shape (N, T).

    Equations ``eq-reward-to-go``, ``eq-baseline`` and ``eq-policy-gradient``.

    Parameters
    ----------
    returns : array_like, shape (N, T)
        :math:`R_t` from :func:`step_returns`.
    mask : array_like of bool, shape (N, T)
    gamma : float
        For :math:`w_t = \gamma^t`.
    baseline : None, float, or array_like of shape (N,) or (N, T)
        :math:`b`: one number, one per episode, or one per step.
    gamma_t : bool
        Multiply by :math:`\gamma^t`.
    normalize : bool
        Standardise :math:`\Psi` over the real steps (mean 0, standard deviation 1), before :math:`\gamma^t`.

    Returns
    -------
    weights : ndarray, shape (N, T)
        Zero on padding.
    """
    returns = np.asarray(returns, dtype=np.float64)
    mask = np.asarray(as_numpy(mask)).astype(bool)
    psi = returns
    if baseline is not None:
        b = np.asarray(as_numpy(baseline), dtype=np.float64)
        if b.ndim == 1:
            if b.shape != (returns.shape[0],):
                raise ValueError(
                    f"a per-episode baseline must have shape (N,) = ({returns.shape[0]},), got {b.shape}"
                )
            b = b[:, None]
        elif b.ndim == 2 and b.shape != returns.shape:
            raise ValueError(f"a per-step baseline must have shape (N, T) = {returns.shape}, got {b.shape}")
        elif b.ndim > 2:
            raise ValueError(f"baseline must be a number, shape (N,) or (N, T), got shape {b.shape}")
        psi = returns - b  # Psi_t = R_t - b_t
    if normalize and mask.any():
        real = psi[mask]
        psi = (psi - real.mean()) / (real.std() + 1e-8)
    if gamma_t:
        psi = psi * gamma ** np.arange(psi.shape[1])[None, :]  # w_t = gamma^t
    return np.where(mask, psi, 0.0)


def step_weights(
    rewards: Any,
    mask: Any,
    gamma: float,
    reward_to_go: bool = True,
    baseline: Any = None,
    gamma_t: bool = False,
    normalize: bool = False,
) -> np.ndarray:
    r"""The weight :math:`w_t \Psi_t` of every :math:`\log \pi(a_t|s_t)` in the loss, from the rewards, shape (N, T).

    .. math:: \Psi^{(i)}_t = R^{(i)}_t - b^{(i)}_t, \qquad R_t = G_t \text{ (reward-to-go) or } G_0,

    optionally standardised over the batch, then multiplied by
    :math:`w_t = \gamma^t` when ``gamma_t`` (equations ``eq-reward-to-go`` and ``eq-baseline``):
    :func:`step_returns` followed by :func:`weights_from_returns`.

    Parameters
    ----------
    rewards, mask, gamma, reward_to_go
        As for :func:`step_returns`.
    baseline, gamma_t, normalize
        As for :func:`weights_from_returns`.

    Returns
    -------
    weights : ndarray, shape (N, T)
        Zero on padding.
    """
    returns = step_returns(rewards, mask, gamma, reward_to_go)
    return weights_from_returns(returns, mask, gamma, baseline, gamma_t, normalize)


def weighted_loss(log_probs: Any, weights: np.ndarray, mask: Any) -> Any:
    r""":math:`-\frac1N \sum_i \sum_t \text{weights}[i, t] \log \pi(a^{(i)}_t|s^{(i)}_t)` over the real steps.

    Equation ``eq-reinforce-loss``.

    Parameters
    ----------
    log_probs : torch.Tensor, shape (N, T)
        ``log_probs[i, t]`` :math:`= \log \pi_\theta(a_t \mid s_t)` (differentiable).
    weights : ndarray, shape (N, T)
        From :func:`weights_from_returns`.
    mask : array_like of bool, shape (N, T)
    """
    torch = require("torch", "torch")  # log_probs is a tensor: torch is there
    if tuple(log_probs.shape) != weights.shape:
        raise ValueError(f"log_probs must have the shape of rewards {weights.shape}, got {tuple(log_probs.shape)}")
    weights_t = torch.as_tensor(weights, dtype=log_probs.dtype)
    mask_t = torch.as_tensor(np.asarray(as_numpy(mask)).astype(bool))
    terms = torch.where(mask_t, weights_t * log_probs, torch.zeros_like(log_probs))
    return -terms.sum() / max(log_probs.shape[0], 1)


def reinforce_loss(
    log_probs: Any,
    rewards: Any,
    mask: Any,
    gamma: float,
    reward_to_go: bool = True,
    baseline: Any = None,
    gamma_t: bool = False,
    normalize: bool = False,
) -> Any:
    r"""The REINFORCE loss of a batch, :math:`L = -\frac1N \sum_i \sum_t w_t \Psi^{(i)}_t \log \pi(a^{(i)}_t|s^{(i)}_t)`

    A loss whose gradient, for episodes sampled from the current policy, is
    minus the policy-gradient estimate: the notes'
    :math:`-\sum_t G_t \log \pi_\theta(a_t|s_t)` (equation ``eq-reinforce-loss``),
    summed over time and averaged over the ``N`` episodes.  With ``N = 1``,
    ``reward_to_go=True``, no baseline and no :math:`\gamma^t` it is exactly the
    notes' loss.

    Parameters
    ----------
    log_probs : torch.Tensor, shape (N, T)
        ``log_probs[i, t]`` :math:`= \log \pi_\theta(a_t \mid s_t)` (differentiable).
    rewards, mask, gamma, reward_to_go, baseline, gamma_t, normalize
        As for :func:`step_weights`.

    Returns
    -------
    loss : torch.Tensor, shape ()
    """
    weights = step_weights(rewards, mask, gamma, reward_to_go, baseline, gamma_t, normalize)
    return weighted_loss(log_probs, weights, mask)


def baseline_targets(options: EstimatorOptions, batch: TrajectoryBatch) -> np.ndarray:
    """The returns a learned baseline regresses on: :math:`G_t` (reward-to-go) or :math:`G_0`, shape (N, T).

    Equations ``eq-return`` and ``eq-reward-to-go``.

    The same :math:`R_t` the loss weights: :func:`step_returns` with ``options.gamma`` and
    ``options.reward_to_go``.
    """
    return step_returns(batch.rewards, batch.mask, options.gamma, options.reward_to_go)


def batch_baseline(
    options: EstimatorOptions, batch: TrajectoryBatch, value_baseline: StateValueBaseline | None,
    returns: Any = None,
) -> np.ndarray | None:
    """The baseline ``options.baseline`` asks for, for one batch: shape (N, T), or None for ``"none"``.

    Equation ``eq-baseline``.

    Parameters
    ----------
    options : EstimatorOptions
        Its ``baseline``, ``gamma``, ``reward_to_go`` and ``group_size``.
    batch : TrajectoryBatch
    value_baseline : StateValueBaseline or None
        The ``"learned"`` table; it is read here and fitted afterwards (see
        :func:`~reinforce_edu.trainer.train`).
    returns : array_like, shape (N, T), optional
        :math:`R_t` of the batch (:func:`baseline_targets`) when already computed.
    """
    name = options.baseline
    if name == "none":
        return None
    returns = baseline_targets(options, batch) if returns is None else np.asarray(returns, dtype=np.float64)
    if name == "mean":
        return batch_mean_baseline(returns, batch.mask)
    if name == "mean-overall":
        return overall_mean_baseline(returns, batch.mask)
    if name == "rloo":
        if options.reward_to_go:
            return rloo_baseline(returns, batch.mask, options.group_size)
        first = returns[:, 0] if returns.shape[1] else np.zeros(batch.n)
        advantages = rloo_group_advantages(first, options.group_size)  # the language-model form on G_0
        return np.where(batch.mask, (first - advantages)[:, None], 0.0)
    if value_baseline is None:  # "learned" is the only name left
        raise ValueError("the 'learned' baseline needs a StateValueBaseline to read")
    return value_baseline(batch.states[:, :-1], batch.mask)


def batch_weights(
    options: EstimatorOptions, batch: TrajectoryBatch, value_baseline: StateValueBaseline | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""``(returns, weights)`` of one batch: :math:`R_t` (:func:`baseline_targets`) and :math:`w_t \Psi_t`
    (:func:`weights_from_returns` with the baseline :func:`batch_baseline` gives), both shape (N, T).

    Equations ``eq-reward-to-go`` and ``eq-baseline``.
    """
    returns = baseline_targets(options, batch)
    baseline = batch_baseline(options, batch, value_baseline, returns)
    weights = weights_from_returns(returns, batch.mask, options.gamma, baseline, options.gamma_t, options.normalize)
    return returns, weights
