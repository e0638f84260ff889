r"""Group estimators of the policy gradient -- REINFORCE, RLOO, GRPO, Dr. GRPO: their vocabulary and formulas.

For one prompt, draw a *group* of ``group_size`` (:math:`K`) answers :math:`o_1, \ldots, o_K` from
the policy, score them :math:`r_i = R(o_i)`, and form the update

.. math::

    u = \frac{1}{K} \sum_{i=1}^{K} A_i \, w_i \, \nabla_\theta \log \pi_\theta(o_i),
    \qquad \log \pi_\theta(o_i) = \sum_t \log \pi_\theta(o_{i,t} \mid o_{i,<t}),

(equation ``eq-group-update`` of chapter 15), with an *advantage* :math:`A_i`
and a per-answer weight :math:`w_i`:

==================  =======================================================  ==================
estimator           advantage :math:`A_i`                                    weight :math:`w_i`
==================  =======================================================  ==================
``reinforce``       :math:`r_i`                                              1
``batch_mean``      :math:`r_i - \bar r`                                     1
``rloo``            :math:`r_i - \frac{1}{K-1}\sum_{j \ne i} r_j`              1
``grpo``            :math:`(r_i - \bar r) / (\mathrm{std}(r) + \epsilon)`      :math:`1/|o_i|`
``grpo_no_std``     :math:`r_i - \bar r`                                     :math:`1/|o_i|`
``grpo_no_length``  :math:`(r_i - \bar r) / (\mathrm{std}(r) + \epsilon)`      1
``dr_grpo``         :math:`r_i - \bar r`                                     :math:`1/H`
==================  =======================================================  ==================

``dr_grpo`` (:data:`DR_GRPO`, Liu et al., 2025) removes both the std divisor and the per-answer length, dividing
every answer by the same constant :math:`H` (the longest possible answer, ``task.max_length``): it is the batch
mean divided by :math:`H`, so unbiased for :math:`\frac{K-1}{K H}\nabla J`.  It is not in :data:`ESTIMATORS`
(the trainers of :mod:`reinforce_edu.sequence_training` weight by ``normalize_length`` only);
:func:`get_estimator` knows its name.

``std`` is the sample standard deviation of the group (``ddof = 1``, as in
common GRPO code) and :math:`\epsilon = 10^{-4}`; :math:`|o_i|` counts the
answer's tokens, the end token included.

The gradient of the expected reward :math:`J = \mathbb{E}_{o \sim \pi_\theta}[R(o)]`
is :math:`\nabla J = \mathbb{E}[R(o) \nabla \log \pi_\theta(o)]`.  RLOO is
unbiased for it; the batch mean (which includes :math:`r_i` in its own
baseline) is unbiased for :math:`\frac{K-1}{K}\nabla J`; dividing by the
group's standard deviation or by the answer length changes the expectation in
ways that are not a rescaling of :math:`\nabla J` in general (Liu et al.,
2025, "Understanding R1-Zero-Like Training: A Critical Perspective").

This module holds the vocabulary (:class:`GroupEstimator`, :data:`ESTIMATORS`, :data:`DR_GRPO`), the
advantages (:func:`group_advantages`, :func:`grpo_advantages`), the weights (:func:`answer_weights`) and Dr.
GRPO's loss of one group (:func:`dr_grpo_loss`).  The exact bias and variance of each estimator, for one prompt
and across prompts, are in :mod:`reinforce_edu.group_analysis`; several steps on one batch (PPO's ratio and
clip) and the KL penalty (k1, k3) in :mod:`reinforce_edu.ppo_clip`.

The baselines are those of :mod:`reinforce_edu.baselines` (``"none"`` and its
:data:`~reinforce_edu.baselines.GROUP_BASELINES`, ``"mean"`` and ``"rloo"``); the leave-one-out advantages are
computed there (:func:`~reinforce_edu.baselines.leave_one_out_advantages`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .baselines import GROUP_BASELINES, leave_one_out_advantages
from .validation import check_choice, check_positive_int

#: The baselines a group estimator may subtract: none, or one of the group baselines of :mod:`reinforce_edu.baselines`.
GROUP_ESTIMATOR_BASELINES = ("none",) + GROUP_BASELINES

#: :math:`\epsilon_{\mathrm{std}}`, added to a group's standard deviation (as in TRL and common GRPO code).
STD_EPS = 1e-4


@dataclass(frozen=True)
class GroupEstimator:
    """How a group's rewards become advantages and weights.

    Attributes
    ----------
    baseline : {"none", "mean", "rloo"}
        Subtract nothing, the group mean, or the mean of the *other* answers
        (the names of :mod:`reinforce_edu.baselines`).
    normalize_std : bool
        Divide by the group's sample standard deviation plus ``eps``.
    normalize_length : bool
        Weight each answer by one over its number of tokens.
    constant_length : bool
        Weight every answer by one over the same constant, the task's ``max_length`` (Dr. GRPO).
    eps : float
        Added to the standard deviation.
    """

    baseline: str = "none"
    normalize_std: bool = False
    normalize_length: bool = False
    eps: float = STD_EPS
    constant_length: bool = False

    def __post_init__(self) -> None:
        check_choice(self.baseline, "baseline", GROUP_ESTIMATOR_BASELINES)
        if self.normalize_length and self.constant_length:
            raise ValueError("normalize_length and constant_length exclude each other: pick one length weight")
        if not (self.eps >= 0 and math.isfinite(self.eps)):
            raise ValueError(f"eps must be a finite non-negative number, got {self.eps}")


ESTIMATORS: dict[str, GroupEstimator] = {
    "reinforce": GroupEstimator("none"),
    "batch_mean": GroupEstimator("mean"),
    "rloo": GroupEstimator("rloo"),
    "grpo": GroupEstimator("mean", normalize_std=True, normalize_length=True),
    "grpo_no_std": GroupEstimator("mean", normalize_std=False, normalize_length=True),
    "grpo_no_length": GroupEstimator("mean", normalize_std=True, normalize_length=False),
}


#: Dr. GRPO (Liu et al., 2025): the group mean subtracted, no std, every answer divided by the same constant.
DR_GRPO = GroupEstimator("mean", constant_length=True)

#: Every named estimator: :data:`ESTIMATORS` and ``"dr_grpo"``.
NAMED_ESTIMATORS: dict[str, GroupEstimator] = {**ESTIMATORS, "dr_grpo": DR_GRPO}


def get_estimator(estimator: str | GroupEstimator) -> GroupEstimator:
    """The :class:`GroupEstimator` itself, or the one :data:`NAMED_ESTIMATORS` names."""
    if isinstance(estimator, GroupEstimator):
        return estimator
    if estimator not in NAMED_ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; valid estimators are {sorted(NAMED_ESTIMATORS)}")
    return NAMED_ESTIMATORS[estimator]


def estimator_name(estimator: str | GroupEstimator) -> str:
    """The name of a named estimator, ``"custom"`` for a :class:`GroupEstimator` given directly."""
    return estimator if isinstance(estimator, str) else "custom"


def answer_weights(estimator: str | GroupEstimator, lengths, max_length: int) -> np.ndarray:
    r"""The per-answer weights :math:`w_i` of equation ``eq-group-update``: 1, :math:`1/|o_i|` or :math:`1/H`."""
    estimator = get_estimator(estimator)
    lengths = np.asarray(lengths, dtype=np.float64)
    if estimator.normalize_length:
        return 1.0 / lengths
    if estimator.constant_length:
        return np.full_like(lengths, 1.0 / check_positive_int(max_length, "max_length"))
    return np.ones_like(lengths)


def grpo_advantages(rewards, eps: float = STD_EPS) -> np.ndarray:
    r"""GRPO advantages :math:`(r_i - \bar r) / (\mathrm{std}(r) + \epsilon)` (sample std, ``ddof = 1``), last axis."""
    return group_advantages(rewards, GroupEstimator("mean", normalize_std=True, normalize_length=True, eps=eps))


def group_advantages(rewards, estimator: str | GroupEstimator = "rloo") -> np.ndarray:
    """Advantages of a group of rewards, shape (..., K) -> (..., K), with K = ``group_size``.

    ``group_advantages(r, "rloo")`` is the leave-one-out advantage :math:`r_i - \\frac{1}{K-1}\\sum_{j \\ne i} r_j`
    (:func:`reinforce_edu.baselines.leave_one_out_advantages` after the checks here).
    """
    estimator = get_estimator(estimator)
    r = np.asarray(rewards, dtype=np.float64)
    if r.ndim == 0 or r.shape[-1] < 1:
        raise ValueError(f"rewards must have a last axis of group size K >= 1, got shape {r.shape}")
    if not np.isfinite(r).all():
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(r))[0])
        raise ValueError(f"rewards must be finite, but rewards[{', '.join(map(str, index))}] = {r[index]}")
    group_size = r.shape[-1]
    if estimator.baseline == "none":
        advantages = r.copy()
    elif estimator.baseline == "mean":
        advantages = r - r.mean(axis=-1, keepdims=True)
    else:
        advantages = leave_one_out_advantages(r)  # r_i - mean of the others
    if estimator.normalize_std:
        if group_size < 2:
            raise ValueError(f"std normalisation needs a group of at least 2 answers, got K = {group_size}")
        advantages = advantages / (r.std(axis=-1, ddof=1, keepdims=True) + estimator.eps)
    return advantages


# ------------------------------------------------------------------ Dr. GRPO's loss of one group
def dr_grpo_loss(rewards, token_log_probs, mask, max_length: int) -> float:
    r"""Dr. GRPO's loss of one group (on-policy, no KL): :math:`-\frac{1}{K H}\sum_i (r_i - \bar r)\sum_t m_{i,t}
    \log \pi_\theta(o_{i,t} \mid o_{i,<t})`.

    Parameters
    ----------
    rewards : array (K,)
        The verifier's rewards of the group's answers.
    token_log_probs : array (K, T)
        :math:`\log \pi_\theta(o_{i,t} \mid o_{i,<t})`, padded after each answer's end.
    mask : array (K, T) of 0/1
        1 on the answer's tokens, 0 on padding.
    max_length : int
        :math:`H`, the constant every answer is divided by (the longest possible answer, ``max_completion_length``).

    Its gradient is the ``dr_grpo`` update of equation ``eq-group-update`` (advantage :math:`r_i - \bar r`, weight
    :math:`1/H`), with a minus sign because an optimiser minimises a loss.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    token_log_probs = np.asarray(token_log_probs, dtype=np.float64)
    mask = np.asarray(mask, dtype=np.float64)
    if rewards.ndim != 1 or token_log_probs.ndim != 2 or token_log_probs.shape[0] != rewards.shape[0]:
        raise ValueError(f"rewards must be (K,) and token_log_probs (K, T), got {rewards.shape} and "
                         f"{token_log_probs.shape}")
    if mask.shape != token_log_probs.shape:
        raise ValueError(f"mask must have the shape of token_log_probs {token_log_probs.shape}, got {mask.shape}")
    max_length = check_positive_int(max_length, "max_length")
    advantages = group_advantages(rewards, "batch_mean")
    sequence_log_probs = (token_log_probs * mask).sum(axis=1)
    return float(-(advantages @ sequence_log_probs) / (len(rewards) * max_length))
