r"""Group estimators of the policy gradient -- REINFORCE, RLOO, GRPO -- and their exact bias and variance.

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
``dr_grpo``         :math:`r_i - \bar r`                                     :math:`1/L`
==================  =======================================================  ==================

``dr_grpo`` (:data:`DR_GRPO`, Liu et al., 2025) removes both the std divisor and the per-answer length, dividing
every answer by the same constant :math:`L` (the longest possible answer, ``task.max_length``): it is the batch
mean divided by :math:`L`, so unbiased for :math:`\frac{K-1}{K L}\nabla J`.  It is not in :data:`ESTIMATORS`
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

Exact analysis.  By exchangeability :math:`\mathbb{E}[u] = \mathbb{E}[A_1 w_1 s_1]`
with :math:`s_i = \nabla \log \pi_\theta(o_i)`, and :math:`A_1` depends on the
other answers only through their rewards.  So the expectation needs the
answers of a single draw (enumerated) and the reward *values* of the other
``K - 1`` draws (their distribution enumerated), which keeps it exact and
cheap; the variance needs pairs.  See :func:`exact_group_analysis`.

Beyond one on-policy step.  GRPO (Shao et al., 2024, DeepSeekMath) takes several gradient steps on one batch
drawn from :math:`\pi_{\text{old}}`, with PPO's per-token importance ratio and clipping;
:func:`exact_clipped_update` is the exact expected update at a policy :math:`\theta \ne \theta_{\text{old}}`.
Its KL penalty uses the k3 estimator (:func:`k3_kl_estimate`); :func:`exact_kl_moments` gives its exact mean and
variance against the exact KL.  Across prompts, :func:`exact_task_analysis` sums one group per prompt: there the
std divisor reweights each prompt by a factor that depends on its success rate (Liu et al.'s difficulty bias).

The baselines are those of :mod:`reinforce_edu.baselines` (``"none"``,
``"mean"``, ``"rloo"``); the leave-one-out advantages are computed there
(:func:`~reinforce_edu.baselines.leave_one_out_advantages`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .baselines import leave_one_out_advantages
from .sequences import SequenceTask
from .validation import check_choice, check_positive_int

#: The baselines a group estimator may subtract (names of :mod:`reinforce_edu.baselines`).
GROUP_ESTIMATOR_BASELINES = ("none", "mean", "rloo")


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
    eps: float = 1e-4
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


def answer_weights(estimator: str | GroupEstimator, lengths, max_length: int) -> np.ndarray:
    r"""The per-answer weights :math:`w_i` of equation ``eq-group-update``: 1, :math:`1/|o_i|` or :math:`1/L`."""
    estimator = get_estimator(estimator)
    lengths = np.asarray(lengths, dtype=np.float64)
    if estimator.normalize_length:
        return 1.0 / lengths
    if estimator.constant_length:
        return np.full_like(lengths, 1.0 / check_positive_int(max_length, "max_length"))
    return np.ones_like(lengths)


def rloo_advantages(rewards) -> np.ndarray:
    r"""Leave-one-out advantages :math:`A_i = r_i - \frac{1}{K-1}\sum_{j \ne i} r_j` over the last axis (K >= 2).

    :func:`group_advantages` with the ``"rloo"`` estimator, i.e.
    :func:`reinforce_edu.baselines.leave_one_out_advantages` after the checks.
    """
    return group_advantages(rewards, "rloo")


def grpo_advantages(rewards, eps: float = 1e-4) -> np.ndarray:
    r"""GRPO advantages :math:`(r_i - \bar r) / (\mathrm{std}(r) + \epsilon)` (sample std, ``ddof = 1``), last axis."""
    return group_advantages(rewards, GroupEstimator("mean", normalize_std=True, normalize_length=True, eps=eps))


def group_advantages(rewards, estimator: str | GroupEstimator = "rloo") -> np.ndarray:
    """Advantages of a group of rewards, shape (..., K) -> (..., K), with K = ``group_size``."""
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


# ------------------------------------------------------------------ exact analysis
def answer_table(task: SequenceTask, logits: np.ndarray, prompt_id: int = 0):
    r"""Every answer to a prompt with its probability, reward, length and score vector.

    Parameters
    ----------
    task : SequenceTask
    logits : ndarray, shape (S, V)
        Tabular softmax logits :math:`\theta`, one row per prefix state.

    Returns
    -------
    answers : list of token tuples
    probabilities : ndarray (K,)
    rewards : ndarray (K,)
    lengths : ndarray (K,)
    scores : ndarray (K, S * V)
        :math:`\nabla_\theta \log \pi_\theta(o)`, flattened: for a softmax row,
        :math:`\partial \log \pi(a \mid s) / \partial \theta_{s,b} = [a = b] - \pi(b \mid s)`.
    """
    logits = np.asarray(logits, dtype=np.float64)
    if logits.shape != (task.n_states, task.n_actions):
        raise ValueError(f"logits must have shape (S, V) = ({task.n_states}, {task.n_actions}), got {logits.shape}")
    z = logits - logits.max(axis=1, keepdims=True)
    policy = np.exp(z) / np.exp(z).sum(axis=1, keepdims=True)
    answers = task.answers(prompt_id)
    probabilities, rewards, lengths, scores = [], [], [], []
    for tokens in answers:
        states = task.answer_states(prompt_id, tokens)
        score = np.zeros_like(policy)
        probability = 1.0
        for s, a in zip(states, tokens):
            probability *= policy[s, a]
            score[s] -= policy[s]
            score[s, a] += 1.0
        probabilities.append(probability)
        rewards.append(task.reward(prompt_id, tokens))
        lengths.append(len(tokens))
        scores.append(score.ravel())
    return answers, np.array(probabilities), np.array(rewards), np.array(lengths, dtype=float), np.array(scores)


class _UpdateGeometry:
    """Bias, angle and scale of an ``expected_update`` against a ``gradient`` (both flattened)."""

    expected_update: np.ndarray
    gradient: np.ndarray

    @property
    def bias(self) -> np.ndarray:
        return self.expected_update - self.gradient

    @property
    def relative_bias(self) -> float:
        r""":math:`\|\mathbb{E}[u] - \nabla J\| / \|\nabla J\|`."""
        norm = np.linalg.norm(self.gradient)
        return float(np.linalg.norm(self.bias) / norm) if norm > 0 else float(np.linalg.norm(self.bias))

    @property
    def cosine(self) -> float:
        """Cosine of the angle between the expected update and the true gradient."""
        a, b = np.linalg.norm(self.expected_update), np.linalg.norm(self.gradient)
        return float(self.expected_update @ self.gradient / (a * b)) if a > 0 and b > 0 else float("nan")

    @property
    def angle_degrees(self) -> float:
        """The angle between the expected update and the true gradient, in degrees."""
        return float(np.degrees(np.arccos(np.clip(self.cosine, -1.0, 1.0))))

    @property
    def best_scale(self) -> float:
        r"""The :math:`c` minimising :math:`\|\mathbb{E}[u] - c \nabla J\|`: how much of the bias is a rescaling."""
        g2 = float(self.gradient @ self.gradient)
        return float(self.expected_update @ self.gradient / g2) if g2 > 0 else float("nan")

    @property
    def residual_bias(self) -> float:
        r"""Relative size of the part of :math:`\mathbb{E}[u]` that no rescaling of :math:`\nabla J` explains."""
        norm = np.linalg.norm(self.gradient)
        if norm == 0:
            return float(np.linalg.norm(self.expected_update))
        return float(np.linalg.norm(self.expected_update - self.best_scale * self.gradient) / norm)


@dataclass(frozen=True)
class GroupAnalysis(_UpdateGeometry):
    r"""Exact properties of one estimator at one policy.

    Attributes
    ----------
    expected_reward : float
        :math:`J = \mathbb{E}[R(o)]`.
    gradient : ndarray (S * V,)
        :math:`\nabla_\theta J`.
    expected_update : ndarray (S * V,)
        :math:`\mathbb{E}[u]`.
    variance : ndarray (S * V,)
        Per-parameter variance of :math:`u`.
    """

    estimator: str
    group_size: int
    expected_reward: float
    gradient: np.ndarray
    expected_update: np.ndarray
    variance: np.ndarray

    @property
    def total_variance(self) -> float:
        return float(self.variance.sum())


def _conditional_moments(values, probs, estimator: GroupEstimator, group_size: int):
    """E[A_1 | r_1], E[A_1^2 | r_1] (vectors over reward values) and E[A_1 A_2 | r_1, r_2] (matrix).

    The other answers' rewards are enumerated over the distinct reward values
    (all ``k^(K-1)`` tuples at once, as one array of groups, ``K = group_size``).
    """
    k = len(values)

    def others(n):
        """All n-tuples of reward-value indices, with their probabilities."""
        if n == 0:
            return np.zeros((1, 0), dtype=int), np.ones(1)
        tuples = np.array(list(itertools.product(range(k), repeat=n)), dtype=int)
        return tuples, np.prod(probs[tuples], axis=1)

    rest, weight = others(group_size - 1)
    m1, m2 = np.zeros(k), np.zeros(k)
    for i in range(k):
        groups = np.concatenate([np.full((len(rest), 1), values[i]), values[rest]], axis=1)
        first = group_advantages(groups, estimator)[:, 0]
        m1[i], m2[i] = weight @ first, weight @ first ** 2
    cross = np.zeros((k, k))
    if group_size >= 2:
        rest, weight = others(group_size - 2)
        for i in range(k):
            for j in range(k):
                head = np.tile([values[i], values[j]], (len(rest), 1))
                advantages = group_advantages(np.concatenate([head, values[rest]], axis=1), estimator)
                cross[i, j] = weight @ (advantages[:, 0] * advantages[:, 1])
    return m1, m2, cross


def exact_group_analysis(
    task: SequenceTask, logits, estimator: str | GroupEstimator, group_size: int, prompt_id: int = 0
) -> GroupAnalysis:
    r"""Exact :math:`J`, :math:`\nabla J`, :math:`\mathbb{E}[u]` and per-parameter :math:`\mathrm{Var}[u]`, one prompt.

    With :math:`c_i = A_i w_i` and scores :math:`s_i`,

    .. math::

        \mathbb{E}[u] = \sum_k m_k S_k, \qquad
        \mathbb{E}[u_d^2] = \tfrac{1}{K} \sum_k m^{(2)}_k T_{k,d} + \tfrac{K-1}{K} \sum_{k,l} M_{kl} S_{k,d} S_{l,d},

    where :math:`k` runs over reward values, :math:`S_k = \sum_{o: R(o) = v_k} P(o) w_o s_o`,
    :math:`T_{k,d} = \sum_{o: R(o)=v_k} P(o) w_o^2 s_{o,d}^2`, and
    :math:`m_k, m^{(2)}_k, M_{kl}` are the conditional moments of the advantages
    given the rewards (enumerated over the other answers' reward values), and
    :math:`K` = ``group_size`` (equation ``eq-group-update``).
    """
    name = estimator if isinstance(estimator, str) else "custom"
    estimator = get_estimator(estimator)
    group_size = check_positive_int(group_size, "group_size")
    _, probabilities, rewards, lengths, scores = answer_table(task, logits, prompt_id)
    values, inverse = np.unique(rewards, return_inverse=True)
    value_probs = np.bincount(inverse, weights=probabilities, minlength=len(values))
    if len(values) ** max(group_size - 1, 0) > 2_000_000:
        raise ValueError(
            f"{len(values)} reward values and group_size = {group_size} need {len(values) ** (group_size - 1):,} "
            "terms; use a smaller group"
        )
    weights = answer_weights(estimator, lengths, task.max_length)
    m1, m2, cross = _conditional_moments(values, value_probs, estimator, group_size)
    gradient = (probabilities * rewards) @ scores  # grad J = E[R s]
    S = np.stack([(probabilities * weights * (inverse == k)) @ scores for k in range(len(values))])
    T = np.stack([(probabilities * weights ** 2 * (inverse == k)) @ scores ** 2 for k in range(len(values))])
    mean = m1 @ S
    second = (m2 @ T) / group_size + (group_size - 1) / group_size * np.einsum("kl,kd,ld->d", cross, S, S)
    variance = np.maximum(second - mean ** 2, 0.0)
    return GroupAnalysis(name, group_size, float(probabilities @ rewards), gradient, mean, variance)


def sample_group_update(
    task: SequenceTask, logits, estimator: str | GroupEstimator, group_size: int, rng, prompt_id: int = 0,
) -> np.ndarray:
    r"""One sampled update :math:`u` (flattened, S * V) from ``group_size`` answers (equation ``eq-group-update``).

    The Monte Carlo counterpart of :func:`exact_group_analysis`.
    """
    estimator = get_estimator(estimator)
    rng = np.random.default_rng(rng)
    answers, probabilities, rewards, lengths, scores = answer_table(task, logits, prompt_id)
    picks = rng.choice(len(answers), size=int(group_size), p=probabilities / probabilities.sum())
    advantages = group_advantages(rewards[picks], estimator)
    weights = answer_weights(estimator, lengths[picks], task.max_length)
    return (advantages * weights) @ scores[picks] / len(picks)


def bias_variance_table(
    task: SequenceTask, logits, group_size: int, estimators=None, prompt_id: int = 0,
) -> list[dict]:
    """Rows (one per estimator): relative bias, best scale, residual bias, cosine with the true gradient, total
    variance, and the variance divided by the squared best scale (so that estimators that merely shrink the step
    are compared fairly)."""
    rows = []
    for name in estimators or ESTIMATORS:
        analysis = exact_group_analysis(task, logits, name, group_size, prompt_id)
        rows.append({
            "estimator": name,
            "relative bias": analysis.relative_bias,
            "best scale": analysis.best_scale,
            "residual bias": analysis.residual_bias,
            "cosine": analysis.cosine,
            "total variance": analysis.total_variance,
            # Variance per unit of useful signal: an update scaled by c has variance c^2 times larger.
            "variance / scale²": (analysis.total_variance / analysis.best_scale ** 2 if analysis.best_scale
                                  else float("inf")),
        })
    return rows


# ------------------------------------------------------------------ across prompts: the difficulty bias
@dataclass(frozen=True)
class TaskAnalysis(_UpdateGeometry):
    r"""One group per prompt, the updates summed with the prompts' weights :math:`p_x`.

    ``expected_update`` is :math:`\sum_x p_x \mathbb{E}[u_x]`, ``gradient`` is
    :math:`\nabla J = \sum_x p_x \nabla J_x`, ``variance`` is :math:`\sum_x p_x^2 \mathrm{Var}[u_x]`
    (the groups are independent), and ``prompts`` holds each prompt's :class:`GroupAnalysis`.
    """

    estimator: str
    group_size: int
    expected_reward: float
    gradient: np.ndarray
    expected_update: np.ndarray
    variance: np.ndarray
    prompts: tuple[GroupAnalysis, ...]

    @property
    def total_variance(self) -> float:
        return float(self.variance.sum())

    @property
    def prompt_scales(self) -> tuple[float, ...]:
        """Each prompt's best scale (its expected update over its own gradient, when that is a rescaling)."""
        return tuple(p.best_scale for p in self.prompts)


def prompt_weights(task: SequenceTask) -> np.ndarray:
    """The start distribution over the task's prompts (uniform unless ``prompt_weights`` says otherwise)."""
    weights = np.ones(len(task.prompts)) if task.prompt_weights is None else np.asarray(task.prompt_weights, float)
    return weights / weights.sum()


def exact_task_analysis(task: SequenceTask, logits, estimator: str | GroupEstimator, group_size: int) -> TaskAnalysis:
    r"""Exact expected update of one group per prompt, summed over prompts, against :math:`\nabla J` of the task.

    Within a prompt with a 0/1 verifier, std normalisation only rescales that prompt's gradient; the scale
    depends on the prompt's success rate, so across prompts the sum is bent away from :math:`\nabla J`
    (Liu et al., 2025: the difficulty bias).
    """
    name = estimator if isinstance(estimator, str) else "custom"
    weights = prompt_weights(task)
    prompts = tuple(exact_group_analysis(task, logits, estimator, group_size, x) for x in range(len(task.prompts)))
    return TaskAnalysis(
        name, int(group_size),
        float(sum(w * p.expected_reward for w, p in zip(weights, prompts))),
        sum(w * p.gradient for w, p in zip(weights, prompts)),
        sum(w * p.expected_update for w, p in zip(weights, prompts)),
        sum(w ** 2 * p.variance for w, p in zip(weights, prompts)),
        prompts,
    )


def difficulty_bias_table(task: SequenceTask, logits, group_sizes=(4, 8, 16), estimator="grpo_no_length") -> list[dict]:
    """Rows (one per group size): each prompt's J and scale, and the angle between the summed update and grad J."""
    rows = []
    for group_size in group_sizes:
        analysis = exact_task_analysis(task, logits, estimator, group_size)
        rows.append({
            "group size": int(group_size),
            "J per prompt": tuple(p.expected_reward for p in analysis.prompts),
            "scale per prompt": analysis.prompt_scales,
            "angle (degrees)": analysis.angle_degrees,
            "residual bias": analysis.residual_bias,
        })
    return rows


# ------------------------------------------------------------------ more than one step per batch: ratio and clip
def softmax_rows(logits) -> np.ndarray:
    """Row-wise softmax of a (S, V) logit table (a tabular policy)."""
    z = np.asarray(logits, dtype=np.float64)
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


@dataclass(frozen=True)
class ClippedUpdate(_UpdateGeometry):
    r"""The exact expected clipped update at :math:`\theta` from groups drawn at :math:`\theta_{\text{old}}`.

    Attributes
    ----------
    expected_reward : float
        :math:`J(\theta)`.
    gradient : ndarray (S * V,)
        :math:`\nabla J(\theta)`.
    expected_update : ndarray (S * V,)
        :math:`\mathbb{E}_{\text{groups} \sim \pi_{\text{old}}}[u]`.
    clipped_probability : float
        The share of the terms' :math:`|A|`-weighted mass (under :math:`\pi_{\text{old}}`) whose gradient the clip
        removes.
    """

    estimator: str
    group_size: int
    ratio: str
    clip_epsilon: float
    expected_reward: float
    gradient: np.ndarray
    expected_update: np.ndarray
    clipped_probability: float


#: Where the importance ratio is taken: per token (PPO, GRPO, TRL) or per answer (one ratio for the sequence).
RATIO_LEVELS = ("token", "sequence")


def _signed_conditional_means(values, probs, estimator: GroupEstimator, group_size: int):
    """E[max(A_1, 0) | r_1] and E[min(A_1, 0) | r_1] over reward values (the other answers enumerated)."""
    k = len(values)
    rest = np.array(list(itertools.product(range(k), repeat=group_size - 1)), dtype=int).reshape(-1, group_size - 1)
    weight = np.prod(probs[rest], axis=1) if group_size > 1 else np.ones(1)
    positive, negative = np.zeros(k), np.zeros(k)
    for i in range(k):
        groups = np.concatenate([np.full((len(rest), 1), values[i]), values[rest]], axis=1)
        first = group_advantages(groups, estimator)[:, 0]
        positive[i], negative[i] = weight @ np.maximum(first, 0.0), weight @ np.minimum(first, 0.0)
    return positive, negative


def exact_clipped_update(
    task: SequenceTask, logits, old_logits, estimator: str | GroupEstimator, group_size: int,
    clip_epsilon: float | None = 0.2, ratio: str = "token", prompt_id: int = 0,
) -> ClippedUpdate:
    r"""Exact expected update of PPO's clipped objective at :math:`\theta` = ``logits``, groups from ``old_logits``.

    GRPO (Shao et al., 2024) draws a group from :math:`\pi_{\text{old}}` and takes several gradient steps on

    .. math::

        \frac{1}{K}\sum_i w_i \sum_t \min\big(\rho_{i,t} A_i,\ \mathrm{clip}(\rho_{i,t}, 1-\epsilon, 1+\epsilon)
        A_i\big), \qquad \rho_{i,t} = \frac{\pi_\theta(o_{i,t} \mid o_{i,<t})}{\pi_{\text{old}}(o_{i,t} \mid o_{i,<t})},

    whose gradient in one term is :math:`A_i \rho_{i,t} \nabla \log \pi_\theta(o_{i,t} \mid o_{i,<t})` unless the
    clip is active (:math:`A_i > 0, \rho > 1 + \epsilon` or :math:`A_i < 0, \rho < 1 - \epsilon`), where it is 0.
    The first step (:math:`\theta = \theta_{\text{old}}`, every ratio 1) is :func:`exact_group_analysis`; a later
    step is at a :math:`\theta` the earlier steps moved to.  Here :math:`\theta` is given (held fixed, not a
    function of the batch), and the expectation is over the groups.  ``ratio="sequence"`` uses one ratio
    :math:`\pi_\theta(o_i)/\pi_{\text{old}}(o_i)` per answer and the answer's score; without clipping
    (``clip_epsilon=None``) and with a baseline that ignores :math:`o_i` (``reinforce``, ``rloo``) that is exact
    importance sampling and unbiased for :math:`\nabla J(\theta)`.  The per-token ratio corrects only the last
    token's distribution, not the prefix's, so it is biased even without clipping once :math:`\theta \ne
    \theta_{\text{old}}`.
    """
    name = estimator if isinstance(estimator, str) else "custom"
    estimator = get_estimator(estimator)
    group_size = check_positive_int(group_size, "group_size")
    ratio = check_choice(ratio, "ratio", RATIO_LEVELS)
    if clip_epsilon is not None and not (0 < clip_epsilon < 1):
        raise ValueError(f"clip_epsilon must be None or in (0, 1), got {clip_epsilon}")
    upper = math.inf if clip_epsilon is None else 1.0 + clip_epsilon
    lower = -math.inf if clip_epsilon is None else 1.0 - clip_epsilon
    policy = softmax_rows(logits)
    answers, old_probabilities, rewards, lengths, _ = answer_table(task, old_logits, prompt_id)
    _, probabilities, _, _, scores = answer_table(task, logits, prompt_id)
    values, inverse = np.unique(rewards, return_inverse=True)
    value_probs = np.bincount(inverse, weights=old_probabilities, minlength=len(values))
    if len(values) ** max(group_size - 1, 0) > 2_000_000:
        raise ValueError(f"{len(values)} reward values and group_size = {group_size} are too many; use a smaller group")
    positive, negative = _signed_conditional_means(values, value_probs, estimator, group_size)
    old_policy = softmax_rows(old_logits)
    weights = answer_weights(estimator, lengths, task.max_length)
    expected = np.zeros(policy.size)
    clipped, terms = 0.0, 0.0  # |A|-weighted mass of the clipped terms, and of all terms
    for o, tokens in enumerate(answers):
        k = inverse[o]
        mass = old_probabilities[o] * weights[o]
        if ratio == "sequence":
            pairs = [(probabilities[o] / old_probabilities[o], scores[o])]
        else:
            pairs = []
            for s, a in zip(task.answer_states(prompt_id, tokens), tokens):
                token_score = np.zeros_like(policy)
                token_score[s] -= policy[s]
                token_score[s, a] += 1.0
                pairs.append((policy[s, a] / old_policy[s, a], token_score.ravel()))
        for rho, score in pairs:
            keep_pos, keep_neg = rho <= upper, rho >= lower
            expected += mass * rho * (positive[k] * keep_pos + negative[k] * keep_neg) * score
            clipped += old_probabilities[o] * (abs(positive[k]) * (not keep_pos) + abs(negative[k]) * (not keep_neg))
            terms += old_probabilities[o] * (abs(positive[k]) + abs(negative[k]))
    gradient = (probabilities * rewards) @ scores
    return ClippedUpdate(name, group_size, ratio, clip_epsilon if clip_epsilon is not None else float("inf"),
                         float(probabilities @ rewards), gradient, expected, clipped / terms if terms > 0 else 0.0)


# ------------------------------------------------------------------ the KL penalty: k1 and k3 against the exact KL
def k3_kl_estimate(log_probs, ref_log_probs) -> np.ndarray:
    r"""The k3 estimator of :math:`\mathrm{KL}(\pi_\theta \| \pi_{\text{ref}})`, per sampled token.

    With :math:`x = \log \pi_{\text{ref}}(o_t \mid o_{<t}) - \log \pi_\theta(o_t \mid o_{<t})` for a token drawn
    from :math:`\pi_\theta`, :math:`k_3 = e^{x} - x - 1 \ge 0` (used by GRPO, Shao et al., 2024; the estimator is
    Schulman's, 2020).  Its mean over the token is :math:`\sum_a \pi_\theta(a)(\pi_{\text{ref}}(a)/\pi_\theta(a)
    - 1) + \mathrm{KL} = \mathrm{KL}`: unbiased.  Elementwise; shapes must agree.
    """
    log_probs = np.asarray(log_probs, dtype=np.float64)
    ref_log_probs = np.asarray(ref_log_probs, dtype=np.float64)
    if log_probs.shape != ref_log_probs.shape:
        raise ValueError(f"log_probs and ref_log_probs must have the same shape, got {log_probs.shape} and "
                         f"{ref_log_probs.shape}")
    x = ref_log_probs - log_probs
    return np.expm1(x) - x


@dataclass(frozen=True)
class KLMoments:
    r"""The exact KL of the answers' distribution and the exact mean and variance of two estimators of it.

    ``k1`` is :math:`\sum_t (\log\pi_\theta - \log\pi_{\text{ref}})` over a sampled answer's tokens, ``k3`` the sum
    of :func:`k3_kl_estimate` over them; both are unbiased for ``kl``.
    """

    kl: float
    k1_mean: float
    k1_variance: float
    k3_mean: float
    k3_variance: float


def sequence_kl(task: SequenceTask, policy, reference, prompt_id: int | None = None) -> float:
    r"""Exact :math:`\mathrm{KL}(\pi \| \pi_{\text{ref}})` of the answers' distributions, by enumerating answers.

    ``policy`` and ``reference`` are (S, V) tables of next-token probabilities.  With ``prompt_id=None`` the
    prompts' KLs are averaged with the prompts' weights.
    """
    if prompt_id is None:
        return float(sum(w * sequence_kl(task, policy, reference, x) for x, w in enumerate(prompt_weights(task))))
    return exact_kl_moments(task, policy, reference, prompt_id).kl


def exact_kl_moments(task: SequenceTask, policy, reference, prompt_id: int = 0) -> KLMoments:
    r"""Exact KL from enumerating every answer :math:`o`, and the exact moments of k1 and k3 under :math:`\pi`.

    :math:`\mathrm{KL} = \sum_o \pi(o) \log(\pi(o) / \pi_{\text{ref}}(o))` with the answers' probabilities
    (products over tokens, equation ``eq-sequence-log-prob``).
    """
    policy = np.asarray(policy, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    for label, table in (("policy", policy), ("reference", reference)):
        if table.shape != (task.n_states, task.n_actions):
            raise ValueError(f"{label} must have shape (S, V) = ({task.n_states}, {task.n_actions}), "
                             f"got {table.shape}")
    probabilities, kl_terms, k1, k3 = [], [], [], []
    for tokens in task.answers(prompt_id):
        states = task.answer_states(prompt_id, tokens)
        log_p = np.log(np.array([policy[s, a] for s, a in zip(states, tokens)]))
        log_ref = np.log(np.array([reference[s, a] for s, a in zip(states, tokens)]))
        probabilities.append(math.exp(log_p.sum()))
        k1.append(float((log_p - log_ref).sum()))
        k3.append(float(k3_kl_estimate(log_p, log_ref).sum()))
        kl_terms.append(log_p.sum() - log_ref.sum())
    p, k1, k3 = np.array(probabilities), np.array(k1), np.array(k3)
    kl = float(p @ np.array(kl_terms))
    return KLMoments(kl, float(p @ k1), float(p @ (k1 - p @ k1) ** 2), float(p @ k3), float(p @ (k3 - p @ k3) ** 2))


# ------------------------------------------------------------------ Dr. GRPO's loss of one group
def dr_grpo_loss(rewards, token_log_probs, mask, max_length: int) -> float:
    r"""Dr. GRPO's loss of one group (on-policy, no KL): :math:`-\frac{1}{K L}\sum_i (r_i - \bar r)\sum_t m_{i,t}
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
        :math:`L`, the constant every answer is divided by (the longest possible answer, ``max_completion_length``).

    Its gradient is the ``dr_grpo`` update of equation ``eq-group-update`` (advantage :math:`r_i - \bar r`, weight
    :math:`1/L`), with a minus sign because an optimiser minimises a loss.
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
