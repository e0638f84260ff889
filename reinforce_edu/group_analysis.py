r"""The exact bias and variance of a group estimator, for one prompt and across prompts.

A group estimator (:mod:`reinforce_edu.group_estimators`) turns :math:`K` sampled answers into the update
:math:`u = \frac1K \sum_i A_i w_i s_i` with scores :math:`s_i = \nabla_\theta \log \pi_\theta(o_i)` (equation
``eq-group-update``).  On the book's token tasks every answer can be listed, so :math:`\mathbb{E}[u]` and
:math:`\mathrm{Var}[u]` are finite sums, computed here exactly for a tabular softmax policy over the prefixes.

*Exchangeability.*  The answers of a group are drawn independently from the same policy, so their joint
distribution does not change when they are put in another order; every answer plays the same part, and
:math:`\mathbb{E}[u] = \mathbb{E}[A_1 w_1 s_1]`.  The advantage :math:`A_1` depends on the other answers only
through their rewards, so the expectation needs the answers of one draw (enumerated) and the reward *values* of
the other :math:`K - 1` draws (their distribution enumerated): exact and cheap.  The variance needs pairs.

* :func:`answer_table`: every answer with its probability, reward, length and score.
* :func:`exact_group_analysis` -> :class:`GroupAnalysis` (one prompt); :func:`sample_group_update`, its Monte
  Carlo counterpart; :func:`bias_variance_table`, one row per estimator.
* :func:`exact_task_analysis` -> :class:`TaskAnalysis` (one group per prompt, summed with the prompts' weights):
  the difficulty bias of the std divisor (Liu et al., 2025); :func:`difficulty_bias_table`.
* :class:`UpdateGeometry`: bias, angle, best scale and residual bias of an expected update against a gradient,
  shared by every exact analysis of the package (also :class:`reinforce_edu.ppo_clip.ClippedUpdate` and
  :class:`reinforce_edu.trl_grpo.SettingAnalysis`); :class:`ExactMoments` adds the variance.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .group_estimators import (
    ESTIMATORS,
    GroupEstimator,
    answer_weights,
    estimator_name,
    get_estimator,
    group_advantages,
)
from .policies import softmax_policy, softmax_score
from .sequences import SequenceTask
from .validation import check_positive_int

#: The largest number of reward-value tuples the exact analyses enumerate before they refuse.
ENUMERATION_LIMIT = 2_000_000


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
    probabilities : ndarray (n,)
    rewards : ndarray (n,)
    lengths : ndarray (n,)
    scores : ndarray (n, S * V)
        :math:`\nabla_\theta \log \pi_\theta(o) = \sum_t \nabla_\theta \log \pi_\theta(o_t \mid o_{<t})`, flattened:
        the tabular softmax score :func:`reinforce_edu.softmax.softmax_score` of each token, summed.
    """
    logits = np.asarray(logits, dtype=np.float64)
    if logits.shape != (task.n_states, task.n_actions):
        raise ValueError(f"logits must have shape (S, V) = ({task.n_states}, {task.n_actions}), got {logits.shape}")
    policy = softmax_policy(logits)
    answers = task.answers(prompt_id)
    probabilities, rewards, lengths, scores = [], [], [], []
    for tokens in answers:
        states = np.array(task.answer_states(prompt_id, tokens), dtype=np.int64)
        actions = np.array(tokens, dtype=np.int64)
        probabilities.append(float(np.prod(policy[states, actions])))  # eq-sequence-log-prob
        rewards.append(task.reward(prompt_id, tokens))
        lengths.append(len(tokens))
        scores.append(softmax_score(policy, states, actions).sum(axis=0).ravel())
    return answers, np.array(probabilities), np.array(rewards), np.array(lengths, dtype=float), np.array(scores)


class UpdateGeometry:
    """Bias, angle and scale of an ``expected_update`` against a ``gradient`` (both flattened vectors).

    A mixin: a record with the attributes ``expected_update`` and ``gradient`` gets these properties.
    """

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


class ExactMoments(UpdateGeometry):
    """:class:`UpdateGeometry` plus the per-parameter ``variance`` of the update and its sum (a mixin)."""

    variance: np.ndarray

    @property
    def total_variance(self) -> float:
        r""":math:`\mathbb{E}\lVert u - \mathbb{E}[u] \rVert^2`, the sum of the per-parameter variances."""
        return float(self.variance.sum())


@dataclass(frozen=True)
class GroupAnalysis(ExactMoments):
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


def reward_value_distribution(rewards, probabilities):
    """The distinct reward values, the index of each answer's value, and the probability of each value."""
    values, inverse = np.unique(rewards, return_inverse=True)
    return values, inverse, np.bincount(inverse, weights=probabilities, minlength=len(values))


def check_enumeration(n_values: int, group_size: int, what: str = "reward values") -> None:
    """Refuse up front when the other answers' value tuples are more than :data:`ENUMERATION_LIMIT`."""
    count = n_values ** max(group_size - 1, 0)
    if count > ENUMERATION_LIMIT:
        raise ValueError(f"{n_values} {what} and group_size = {group_size} need {count:,} terms "
                         f"(more than {ENUMERATION_LIMIT:,}); use a smaller group")


def advantages_given_rewards(values, probs, estimator: GroupEstimator, group_size: int, head: int = 1):
    r"""The distribution of the first ``head`` advantages given the first ``head`` rewards.

    Returns ``(weight, advantages)``: ``weight[n]`` is the probability of the ``n``-th tuple of the other
    ``group_size - head`` answers' reward values (all ``k^(K - head)`` tuples, enumerated), and
    ``advantages[index + (n, j)]`` is :math:`A_{j+1}` when the first rewards are ``values[index]`` and the others
    are the ``n``-th tuple (``index`` has ``head`` entries).  Conditional moments are sums over ``n`` with
    ``weight``: :math:`\mathbb{E}[A_1 \mid r_1 = v_i]` is ``advantages[i, :, 0] @ weight``.
    """
    k = len(values)
    rest_size = group_size - head
    if rest_size == 0:
        rest, weight = np.zeros((1, 0), dtype=int), np.ones(1)
    else:
        rest = np.array(list(itertools.product(range(k), repeat=rest_size)), dtype=int)
        weight = np.prod(probs[rest], axis=1)
    out = np.zeros((k,) * head + (len(rest), head))
    for index in itertools.product(range(k), repeat=head):
        first = np.tile(values[list(index)], (len(rest), 1))
        out[index] = group_advantages(np.concatenate([first, values[rest]], axis=1), estimator)[:, :head]
    return weight, out


def _conditional_moments(values, probs, estimator: GroupEstimator, group_size: int):
    """E[A_1 | r_1], E[A_1^2 | r_1] (vectors over reward values) and E[A_1 A_2 | r_1, r_2] (matrix)."""
    weight, first = advantages_given_rewards(values, probs, estimator, group_size)
    m1, m2 = first[:, :, 0] @ weight, first[:, :, 0] ** 2 @ weight
    cross = np.zeros((len(values), len(values)))
    if group_size >= 2:
        weight, pair = advantages_given_rewards(values, probs, estimator, group_size, head=2)
        cross = (pair[..., 0] * pair[..., 1]) @ weight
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
    given the rewards (:func:`advantages_given_rewards`), and
    :math:`K` = ``group_size`` (equation ``eq-group-update``).
    """
    name = estimator_name(estimator)
    estimator = get_estimator(estimator)
    group_size = check_positive_int(group_size, "group_size")
    _, probabilities, rewards, lengths, scores = answer_table(task, logits, prompt_id)
    values, inverse, value_probs = reward_value_distribution(rewards, probabilities)
    check_enumeration(len(values), group_size)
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
class TaskAnalysis(GroupAnalysis):
    r"""One group per prompt, the updates summed with the prompts' weights :math:`p_x`.

    ``expected_update`` is :math:`\sum_x p_x \mathbb{E}[u_x]`, ``gradient`` is
    :math:`\nabla J = \sum_x p_x \nabla J_x`, ``variance`` is :math:`\sum_x p_x^2 \mathrm{Var}[u_x]`
    (the groups are independent), and ``prompts`` holds each prompt's :class:`GroupAnalysis`.
    """

    prompts: tuple[GroupAnalysis, ...] = ()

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
    weights = prompt_weights(task)
    prompts = tuple(exact_group_analysis(task, logits, estimator, group_size, x) for x in range(len(task.prompts)))
    return TaskAnalysis(
        estimator_name(estimator), int(group_size),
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
