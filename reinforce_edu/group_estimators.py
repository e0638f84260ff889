r"""Group estimators of the policy gradient -- REINFORCE, RLOO, GRPO -- and their exact bias and variance.

For one prompt, draw a *group* of ``G`` answers :math:`o_1, \ldots, o_G` from
the policy, score them :math:`r_i = R(o_i)`, and form the update

.. math::

    u = \frac{1}{G} \sum_{i=1}^{G} A_i \, w_i \, \nabla_\theta \log \pi_\theta(o_i),
    \qquad \log \pi_\theta(o_i) = \sum_t \log \pi_\theta(o_{i,t} \mid o_{i,<t}),

(equation ``eq-group-update`` of chapter 15), with an *advantage* :math:`A_i`
and a per-answer weight :math:`w_i`:

==================  =======================================================  ==================
estimator           advantage :math:`A_i`                                    weight :math:`w_i`
==================  =======================================================  ==================
``reinforce``       :math:`r_i`                                              1
``batch_mean``      :math:`r_i - \bar r`                                     1
``rloo``            :math:`r_i - \frac{1}{G-1}\sum_{j \ne i} r_j`              1
``grpo``            :math:`(r_i - \bar r) / (\mathrm{std}(r) + \epsilon)`      :math:`1/|o_i|`
``grpo_no_std``     :math:`r_i - \bar r`                                     :math:`1/|o_i|`
``grpo_no_length``  :math:`(r_i - \bar r) / (\mathrm{std}(r) + \epsilon)`      1
==================  =======================================================  ==================

``std`` is the sample standard deviation of the group (``ddof = 1``, as in
common GRPO code) and :math:`\epsilon = 10^{-4}`; :math:`|o_i|` counts the
answer's tokens, the end token included.

The gradient of the expected reward :math:`J = \mathbb{E}_{o \sim \pi_\theta}[R(o)]`
is :math:`\nabla J = \mathbb{E}[R(o) \nabla \log \pi_\theta(o)]`.  RLOO is
unbiased for it; the batch mean (which includes :math:`r_i` in its own
baseline) is unbiased for :math:`\frac{G-1}{G}\nabla J`; dividing by the
group's standard deviation or by the answer length changes the expectation in
ways that are not a rescaling of :math:`\nabla J` in general (Liu et al.,
2025, "Understanding R1-Zero-Like Training: A Critical Perspective").

Exact analysis.  By exchangeability :math:`\mathbb{E}[u] = \mathbb{E}[A_1 w_1 s_1]`
with :math:`s_i = \nabla \log \pi_\theta(o_i)`, and :math:`A_1` depends on the
other answers only through their rewards.  So the expectation needs the
answers of a single draw (enumerated) and the reward *values* of the other
``G - 1`` draws (their distribution enumerated), which keeps it exact and
cheap; the variance needs pairs.  See :func:`exact_group_analysis`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .sequences import SequenceTask


@dataclass(frozen=True)
class GroupEstimator:
    """How a group's rewards become advantages and weights.

    Attributes
    ----------
    baseline : {"none", "mean", "loo"}
        Subtract nothing, the group mean, or the mean of the *other* answers.
    std_normalise : bool
        Divide by the group's sample standard deviation plus ``eps``.
    length_normalise : bool
        Weight each answer by one over its number of tokens.
    eps : float
        Added to the standard deviation.
    """

    baseline: str = "none"
    std_normalise: bool = False
    length_normalise: bool = False
    eps: float = 1e-4

    def __post_init__(self) -> None:
        if self.baseline not in ("none", "mean", "loo"):
            raise ValueError(f"unknown baseline {self.baseline!r}; valid baselines are 'none', 'mean', 'loo'")
        if not (self.eps >= 0 and math.isfinite(self.eps)):
            raise ValueError(f"eps must be a finite non-negative number, got {self.eps}")


ESTIMATORS: dict[str, GroupEstimator] = {
    "reinforce": GroupEstimator("none"),
    "batch_mean": GroupEstimator("mean"),
    "rloo": GroupEstimator("loo"),
    "grpo": GroupEstimator("mean", std_normalise=True, length_normalise=True),
    "grpo_no_std": GroupEstimator("mean", std_normalise=False, length_normalise=True),
    "grpo_no_length": GroupEstimator("mean", std_normalise=True, length_normalise=False),
}


def get_estimator(estimator: str | GroupEstimator) -> GroupEstimator:
    if isinstance(estimator, GroupEstimator):
        return estimator
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; valid estimators are {sorted(ESTIMATORS)}")
    return ESTIMATORS[estimator]


def rloo_advantages(rewards) -> np.ndarray:
    r"""Leave-one-out advantages :math:`A_i = r_i - \frac{1}{G-1}\sum_{j \ne i} r_j` over the last axis (G >= 2)."""
    return group_advantages(rewards, "rloo")


def grpo_advantages(rewards, eps: float = 1e-4) -> np.ndarray:
    r"""GRPO advantages :math:`(r_i - \bar r) / (\mathrm{std}(r) + \epsilon)` (sample std, ``ddof = 1``) over the last axis."""
    return group_advantages(rewards, GroupEstimator("mean", std_normalise=True, length_normalise=True, eps=eps))


def group_advantages(rewards, estimator: str | GroupEstimator = "rloo") -> np.ndarray:
    """Advantages of a group of rewards, shape (..., G) -> (..., G)."""
    estimator = get_estimator(estimator)
    r = np.asarray(rewards, dtype=np.float64)
    if r.ndim == 0 or r.shape[-1] < 1:
        raise ValueError(f"rewards must have a last axis of group size G >= 1, got shape {r.shape}")
    if not np.isfinite(r).all():
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(r))[0])
        raise ValueError(f"rewards must be finite, but rewards[{', '.join(map(str, index))}] = {r[index]}")
    G = r.shape[-1]
    if estimator.baseline == "none":
        advantages = r.copy()
    elif estimator.baseline == "mean":
        advantages = r - r.mean(axis=-1, keepdims=True)
    else:
        if G < 2:
            raise ValueError(f"the leave-one-out baseline needs a group of at least 2 answers, got G = {G}")
        # mean of the others: (sum - r_i) / (G - 1)
        advantages = r - (r.sum(axis=-1, keepdims=True) - r) / (G - 1)
    if estimator.std_normalise:
        if G < 2:
            raise ValueError(f"std normalisation needs a group of at least 2 answers, got G = {G}")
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


@dataclass(frozen=True)
class GroupAnalysis:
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
    def total_variance(self) -> float:
        return float(self.variance.sum())

    @property
    def best_scale(self) -> float:
        r"""The :math:`c` minimising :math:`\|\mathbb{E}[u] - c \nabla J\|`: how much of the bias is a mere rescaling."""
        g2 = float(self.gradient @ self.gradient)
        return float(self.expected_update @ self.gradient / g2) if g2 > 0 else float("nan")

    @property
    def residual_bias(self) -> float:
        r"""Relative size of the part of :math:`\mathbb{E}[u]` that no rescaling of :math:`\nabla J` explains."""
        norm = np.linalg.norm(self.gradient)
        if norm == 0:
            return float(np.linalg.norm(self.expected_update))
        return float(np.linalg.norm(self.expected_update - self.best_scale * self.gradient) / norm)


def _conditional_moments(values, probs, estimator: GroupEstimator, G: int):
    """E[A_1 | r_1], E[A_1^2 | r_1] (vectors over reward values) and E[A_1 A_2 | r_1, r_2] (matrix).

    The other answers' rewards are enumerated over the distinct reward values
    (all ``k^(G-1)`` tuples at once, as one array of groups).
    """
    k = len(values)

    def others(n):
        """All n-tuples of reward-value indices, with their probabilities."""
        if n == 0:
            return np.zeros((1, 0), dtype=int), np.ones(1)
        tuples = np.array(list(itertools.product(range(k), repeat=n)), dtype=int)
        return tuples, np.prod(probs[tuples], axis=1)

    rest, weight = others(G - 1)
    m1, m2 = np.zeros(k), np.zeros(k)
    for i in range(k):
        groups = np.concatenate([np.full((len(rest), 1), values[i]), values[rest]], axis=1)
        first = group_advantages(groups, estimator)[:, 0]
        m1[i], m2[i] = weight @ first, weight @ first ** 2
    cross = np.zeros((k, k))
    if G >= 2:
        rest, weight = others(G - 2)
        for i in range(k):
            for j in range(k):
                head = np.tile([values[i], values[j]], (len(rest), 1))
                advantages = group_advantages(np.concatenate([head, values[rest]], axis=1), estimator)
                cross[i, j] = weight @ (advantages[:, 0] * advantages[:, 1])
    return m1, m2, cross


def exact_group_analysis(
    task: SequenceTask, logits, estimator: str | GroupEstimator, group_size: int, prompt_id: int = 0
) -> GroupAnalysis:
    r"""Exact :math:`J`, :math:`\nabla J`, :math:`\mathbb{E}[u]` and per-parameter :math:`\mathrm{Var}[u]` for one prompt.

    With :math:`c_i = A_i w_i` and scores :math:`s_i`,

    .. math::

        \mathbb{E}[u] = \sum_k m_k S_k, \qquad
        \mathbb{E}[u_d^2] = \tfrac{1}{G} \sum_k m^{(2)}_k T_{k,d} + \tfrac{G-1}{G} \sum_{k,l} M_{kl} S_{k,d} S_{l,d},

    where :math:`k` runs over reward values, :math:`S_k = \sum_{o: R(o) = v_k} P(o) w_o s_o`,
    :math:`T_{k,d} = \sum_{o: R(o)=v_k} P(o) w_o^2 s_{o,d}^2`, and
    :math:`m_k, m^{(2)}_k, M_{kl}` are the conditional moments of the advantages
    given the rewards (enumerated over the other answers' reward values).
    """
    name = estimator if isinstance(estimator, str) else "custom"
    estimator = get_estimator(estimator)
    if isinstance(group_size, bool) or not isinstance(group_size, (int, np.integer)) or group_size < 1:
        raise ValueError(f"group_size must be a positive integer, got {group_size!r}")
    G = int(group_size)
    _, probabilities, rewards, lengths, scores = answer_table(task, logits, prompt_id)
    values, inverse = np.unique(rewards, return_inverse=True)
    value_probs = np.bincount(inverse, weights=probabilities, minlength=len(values))
    if len(values) ** max(G - 1, 0) > 2_000_000:
        raise ValueError(f"{len(values)} reward values and G = {G} need {len(values) ** (G - 1):,} terms; use a smaller group")
    weights = 1.0 / lengths if estimator.length_normalise else np.ones_like(lengths)
    m1, m2, cross = _conditional_moments(values, value_probs, estimator, G)
    gradient = (probabilities * rewards) @ scores  # grad J = E[R s]
    S = np.stack([(probabilities * weights * (inverse == k)) @ scores for k in range(len(values))])
    T = np.stack([(probabilities * weights ** 2 * (inverse == k)) @ scores ** 2 for k in range(len(values))])
    mean = m1 @ S
    second = (m2 @ T) / G + (G - 1) / G * np.einsum("kl,kd,ld->d", cross, S, S)
    variance = np.maximum(second - mean ** 2, 0.0)
    return GroupAnalysis(name, G, float(probabilities @ rewards), gradient, mean, variance)


def sample_group_update(task: SequenceTask, logits, estimator: str | GroupEstimator, group_size: int, rng, prompt_id: int = 0) -> np.ndarray:
    r"""One sampled update :math:`u` (flattened, S * V), drawing ``group_size`` answers -- the Monte Carlo counterpart of :func:`exact_group_analysis`."""
    estimator = get_estimator(estimator)
    rng = np.random.default_rng(rng)
    answers, probabilities, rewards, lengths, scores = answer_table(task, logits, prompt_id)
    picks = rng.choice(len(answers), size=int(group_size), p=probabilities / probabilities.sum())
    advantages = group_advantages(rewards[picks], estimator)
    weights = 1.0 / lengths[picks] if estimator.length_normalise else np.ones(len(picks))
    return (advantages * weights) @ scores[picks] / len(picks)


def bias_variance_table(task: SequenceTask, logits, group_size: int, estimators=None, prompt_id: int = 0) -> list[dict]:
    """Rows (one per estimator): relative bias, best scale, residual bias, cosine with the true gradient, total variance,
    and the variance divided by the squared best scale (so that estimators that merely shrink the step are compared fairly)."""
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
            "variance / scale²": analysis.total_variance / analysis.best_scale ** 2 if analysis.best_scale else float("inf"),
        })
    return rows
