r"""Several steps on one batch (PPO's importance ratio and clip) and the KL penalty (k1, k2, k3), exactly.

GRPO (Shao et al., 2024, DeepSeekMath) draws a group from :math:`\pi_{\text{old}}` and takes several gradient
steps on it, with PPO's per-token importance ratio and clip (equation ``eq-clipped-surrogate`` of chapter 15) and a
penalty :math:`\beta\,\mathrm{KL}(\pi_\theta \,\|\, \pi_{\text{ref}})` estimated from the sampled tokens.  On the
book's token tasks every answer can be listed, so each of these is computed exactly here, for a tabular softmax
policy over the prefixes (:func:`reinforce_edu.group_analysis.answer_table`):

* :func:`exact_clipped_update` -> :class:`ClippedUpdate`: the expected update at :math:`\theta \ne
  \theta_{\text{old}}` over groups drawn at :math:`\theta_{\text{old}}`, per-token or per-answer ratio, clipped or
  not.
* :func:`k3_kl_estimate`: Schulman's k3 estimator of the KL, token by token; :func:`ratio_k3_estimate` and
  :func:`ratio_k3_derivative`: the k3 term times the importance ratio (TRL's), and its derivative in
  :math:`\log\pi_\theta`;
  :func:`exact_kl_moments` -> :class:`KLMoments`: the exact KL and the exact mean and variance of k1 and k3;
  :func:`sequence_kl`: the exact KL of the answers' distributions.
* :func:`kl_penalty_gradients` -> :class:`PenaltyGradient` per penalty: what each way of putting the KL into a
  loss does to the *gradient* (the sampled answers held fixed), against the gradient of the KL itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .group_analysis import (
    UpdateGeometry,
    advantages_given_rewards,
    answer_table,
    check_enumeration,
    prompt_weights,
    reward_value_distribution,
)
from .group_estimators import GroupEstimator, answer_weights, estimator_name, get_estimator
from .policies import softmax_policy, softmax_score
from .sequences import SequenceTask
from .validation import check_choice, check_positive_int


# ------------------------------------------------------------------ more than one step per batch: ratio and clip
@dataclass(frozen=True)
class ClippedUpdate(UpdateGeometry):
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
    weight, first = advantages_given_rewards(values, probs, estimator, group_size)
    return np.maximum(first[:, :, 0], 0.0) @ weight, np.minimum(first[:, :, 0], 0.0) @ weight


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
    The first step (:math:`\theta = \theta_{\text{old}}`, every ratio 1) is
    :func:`~reinforce_edu.group_analysis.exact_group_analysis`; a later step is at a :math:`\theta` the earlier
    steps moved to.  Here :math:`\theta` is given (held fixed, not a function of the batch), and the expectation is
    over the groups.  ``ratio="sequence"`` uses one ratio :math:`\pi_\theta(o_i)/\pi_{\text{old}}(o_i)` per answer
    and the answer's score; without clipping (``clip_epsilon=None``) and with a baseline that ignores :math:`o_i`
    (``reinforce``, ``rloo``) that is exact importance sampling and unbiased for :math:`\nabla J(\theta)`.  The
    per-token ratio corrects only the last token's distribution, not the prefix's, so it is biased even without
    clipping once :math:`\theta \ne \theta_{\text{old}}`.
    """
    name = estimator_name(estimator)
    estimator = get_estimator(estimator)
    group_size = check_positive_int(group_size, "group_size")
    ratio = check_choice(ratio, "ratio", RATIO_LEVELS)
    if clip_epsilon is not None and not (0 < clip_epsilon < 1):
        raise ValueError(f"clip_epsilon must be None or in (0, 1), got {clip_epsilon}")
    upper = math.inf if clip_epsilon is None else 1.0 + clip_epsilon
    lower = -math.inf if clip_epsilon is None else 1.0 - clip_epsilon
    policy, old_policy = softmax_policy(logits), softmax_policy(old_logits)
    answers, old_probabilities, rewards, lengths, _ = answer_table(task, old_logits, prompt_id)
    _, probabilities, _, _, scores = answer_table(task, logits, prompt_id)
    values, inverse, value_probs = reward_value_distribution(rewards, old_probabilities)
    check_enumeration(len(values), group_size)
    positive, negative = _signed_conditional_means(values, value_probs, estimator, group_size)
    weights = answer_weights(estimator, lengths, task.max_length)
    expected = np.zeros(policy.size)
    clipped, terms = 0.0, 0.0  # |A|-weighted mass of the clipped terms, and of all terms
    for o, tokens in enumerate(answers):
        k = inverse[o]
        mass = old_probabilities[o] * weights[o]
        if ratio == "sequence":
            pairs = [(probabilities[o] / old_probabilities[o], scores[o])]
        else:
            states = np.array(task.answer_states(prompt_id, tokens), dtype=np.int64)
            actions = np.array(tokens, dtype=np.int64)
            token_scores = softmax_score(policy, states, actions).reshape(len(tokens), -1)
            pairs = list(zip(policy[states, actions] / old_policy[states, actions], token_scores))
        for rho, score in pairs:
            # The clip removes the positive part of A where rho > 1 + eps and the negative part where rho < 1 - eps.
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


def ratio_k3_estimate(log_probs, old_log_probs, ref_log_probs) -> np.ndarray:
    r"""The k3 term times the importance ratio, :math:`\rho\, k_3`, per sampled token (TRL's
    ``use_bias_correction_kl=True``).

    The token was drawn from :math:`\pi_{\text{old}}`, so :math:`\rho = \pi_\theta / \pi_{\text{old}} =
    e^{\log\pi_\theta - \log\pi_{\text{old}}}` makes :math:`\rho k_3` an importance-weighted estimate of the
    next-token :math:`\mathrm{KL}(\pi_\theta \,\|\, \pi_{\text{ref}})`, with :math:`k_3` of
    :func:`k3_kl_estimate` (equation ``eq-k3``).  At :math:`\rho = 1` (the first step after a generation) it is
    :math:`k_3` in value.  Elementwise; the three arrays have one shape.  Both exponents are computed from the
    log-probabilities (a probability :math:`e^{-1000}` is 0 in floats).

    Examples
    --------
    >>> import numpy as np
    >>> float(ratio_k3_estimate([np.log(0.5)], [np.log(0.25)], [np.log(0.25)])[0])  # 2 * (1/2 + log 2 - 1)
    0.386294...
    """
    log_probs, old_log_probs, ref_log_probs = _same_shape(log_probs, old_log_probs, ref_log_probs)
    return np.exp(log_probs - old_log_probs) * k3_kl_estimate(log_probs, ref_log_probs)


def ratio_k3_derivative(log_probs, old_log_probs, ref_log_probs) -> np.ndarray:
    r""":math:`\partial(\rho\, k_3) / \partial \log\pi_\theta` per token, the old and reference log-probs held fixed.

    With :math:`y = \log\pi_\theta`, :math:`\rho = e^{y - \log\pi_{\text{old}}}` and :math:`x =
    \log\pi_{\text{ref}} - y`: :math:`\partial\rho/\partial y = \rho` and :math:`\partial k_3/\partial y = 1 -
    e^{x}`, so

    .. math:: \frac{\partial(\rho k_3)}{\partial y} = \rho\,(k_3 + 1 - e^{x}) = \rho\,(\log\pi_\theta -
              \log\pi_{\text{ref}}),

    because :math:`k_3 + 1 - e^x = -x` exactly.  The right-hand side is what is computed: the left one subtracts two
    numbers near :math:`e^{x}` and loses every digit once :math:`x` is large.  Times the token's score
    :math:`\nabla_\theta \log\pi_\theta` this is the token's gradient of the penalty (:func:`kl_penalty_gradients`,
    ``"ratio_k3"``, at :math:`\rho = 1`); ``tests/test_ppo_clip.py`` checks it against autograd of
    :math:`\rho k_3`, and ``tests/test_trl_grpo.py`` against autograd through TRL's per-token loss
    (:func:`reinforce_edu.trl_grpo.library_loss`).

    Examples
    --------
    >>> import numpy as np
    >>> float(ratio_k3_derivative([np.log(0.5)], [np.log(0.25)], [np.log(0.25)])[0])  # 2 * log 2
    1.386294...
    """
    log_probs, old_log_probs, ref_log_probs = _same_shape(log_probs, old_log_probs, ref_log_probs)
    return np.exp(log_probs - old_log_probs) * (log_probs - ref_log_probs)


def _same_shape(*arrays):
    """The arrays as float64, refused unless they have one shape."""
    arrays = [np.asarray(a, dtype=np.float64) for a in arrays]
    names = ("log_probs", "old_log_probs", "ref_log_probs")
    for name, a in zip(names[1:], arrays[1:]):
        if a.shape != arrays[0].shape:
            raise ValueError(f"{name} must have the shape of log_probs {arrays[0].shape}, got {a.shape}")
    return arrays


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


def _check_tables(task: SequenceTask, policy, reference):
    policy = np.asarray(policy, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    for label, table in (("policy", policy), ("reference", reference)):
        if table.shape != (task.n_states, task.n_actions):
            raise ValueError(f"{label} must have shape (S, V) = ({task.n_states}, {task.n_actions}), "
                             f"got {table.shape}")
    return policy, reference


def sequence_kl(task: SequenceTask, policy, reference, prompt_id: int | None = None) -> float:
    r"""Exact :math:`\mathrm{KL}(\pi \| \pi_{\text{ref}})` of the answers' distributions, by enumerating answers
    (equation ``eq-kl`` with the answers as outcomes).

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
    policy, reference = _check_tables(task, policy, reference)
    probabilities, k1, k3 = [], [], []
    for tokens in task.answers(prompt_id):
        states = task.answer_states(prompt_id, tokens)
        log_p = np.log(policy[states, list(tokens)])
        log_ref = np.log(reference[states, list(tokens)])
        probabilities.append(math.exp(log_p.sum()))
        k1.append(float((log_p - log_ref).sum()))  # log pi(o) - log pi_ref(o): also the KL's integrand
        k3.append(float(k3_kl_estimate(log_p, log_ref).sum()))
    p, k1, k3 = np.array(probabilities), np.array(k1), np.array(k3)
    return KLMoments(float(p @ k1), float(p @ k1), float(p @ (k1 - p @ k1) ** 2), float(p @ k3),
                     float(p @ (k3 - p @ k3) ** 2))


#: The ways of putting the KL into a loss that :func:`kl_penalty_gradients` compares (see :class:`PenaltyGradient`).
KL_PENALTIES = ("k1", "k2", "k3", "ratio_k3", "token_kl", "k1_reward")


@dataclass(frozen=True)
class PenaltyGradient(UpdateGeometry):
    r"""The expected gradient of one KL penalty with the sampled answers held fixed, against :math:`\nabla\mathrm{KL}`.

    ``penalty`` is one of :data:`KL_PENALTIES`, with :math:`x_t = \log\pi_{\text{ref}}(o_t \mid o_{<t}) -
    \log\pi_\theta(o_t \mid o_{<t})` at the answer's tokens:

    ``"k1"``         :math:`\sum_t -x_t` in the loss;
    ``"k2"``         :math:`\sum_t \tfrac12 x_t^2` (Schulman's k2);
    ``"k3"``         :math:`\sum_t (e^{x_t} - x_t - 1)`, GRPO as Shao et al. write it;
    ``"ratio_k3"``   :math:`\sum_t \rho_t k_{3,t}` with the differentiable ratio :math:`\rho_t` (1 in value, on
                     policy): TRL's ``use_bias_correction_kl=True``;
    ``"token_kl"``   :math:`\sum_t \mathrm{KL}(\pi_\theta(\cdot \mid o_{<t}) \,\|\, \pi_{\text{ref}}(\cdot \mid
                     o_{<t}))`, the exact next-token KL at the visited prefixes (the library's trainer);
    ``"k1_reward"``  :math:`k_1(o) = \sum_t -x_t` as a (negative) reward: :math:`k_1(o)\,\nabla\log\pi_\theta(o)`,
                     the score-function gradient of the KL.

    ``expected_update`` is :math:`\mathbb{E}_{o \sim \pi_\theta}[\nabla_\theta\,\text{penalty}(o)]` with ``o`` held
    fixed (how autograd differentiates a loss on sampled data), ``gradient`` is :math:`\nabla_\theta
    \mathrm{KL}(\pi_\theta \,\|\, \pi_{\text{ref}})` of the answers' distributions; both flattened (S * V,).
    """

    penalty: str
    kl: float
    gradient: np.ndarray
    expected_update: np.ndarray


def kl_penalty_gradients(task: SequenceTask, logits, ref_logits, prompt_id: int = 0,
                         penalties=KL_PENALTIES) -> list[PenaltyGradient]:
    r"""What each KL penalty of :data:`KL_PENALTIES` does to the gradient, exactly, for one prompt (on policy).

    Every answer :math:`o` is enumerated with :math:`\pi_\theta(o)`.  With the token scores :math:`s_t =
    \nabla_\theta \log \pi_\theta(o_t \mid o_{<t})` (equation ``eq-softmax-gradient``) and :math:`q_t =
    \pi_{\text{ref}}(o_t \mid o_{<t}) / \pi_\theta(o_t \mid o_{<t}) = e^{x_t}`, the per-answer gradients are
    :math:`\sum_t s_t` (k1), :math:`\sum_t (-x_t) s_t` (k2), :math:`\sum_t (1 - q_t) s_t` (k3),
    :math:`\sum_t (k_{3,t} + 1 - q_t) s_t` (ratio_k3: :math:`\nabla(\rho k_3) = k_3 \nabla\rho + \rho\nabla k_3`
    at :math:`\rho = 1`), the gradient of each visited prefix's next-token KL (token_kl: row :math:`p` of the
    policy against row :math:`q` of the reference gives :math:`\partial\mathrm{KL}/\partial z_b = p_b(\log p_b -
    \log q_b - \mathrm{KL})`), and :math:`k_1(o) \sum_t s_t` (k1_reward).  The KL's own gradient is
    :math:`\nabla\mathrm{KL} = \sum_o \pi_\theta(o)\, k_1(o)\, \nabla\log\pi_\theta(o)` (the :math:`\sum_o
    \pi_\theta(o) \nabla \log \pi_\theta(o)` term is zero); the tests check it by finite differences.
    """
    for penalty in penalties:
        check_choice(penalty, "penalty", KL_PENALTIES)
    policy, reference = softmax_policy(logits), softmax_policy(ref_logits)
    policy, reference = _check_tables(task, policy, reference)
    shape = policy.shape
    log_ratio_rows = np.log(policy) - np.log(reference)
    row_kl = (policy * log_ratio_rows).sum(axis=1)  # KL of each prefix's next-token distribution
    row_kl_gradient = policy * (log_ratio_rows - row_kl[:, None])  # d KL_s / d z_{s,b}, row s only
    expected = {penalty: np.zeros(policy.size) for penalty in penalties}
    kl, kl_gradient = 0.0, np.zeros(policy.size)
    for tokens in task.answers(prompt_id):
        states = np.array(task.answer_states(prompt_id, tokens), dtype=np.int64)
        actions = np.array(tokens, dtype=np.int64)
        probability = float(np.prod(policy[states, actions]))
        log_pi, log_ref = np.log(policy[states, actions]), np.log(reference[states, actions])
        x = log_ref - log_pi  # log pi_ref - log pi, per token
        scores = softmax_score(policy, states, actions).reshape(len(tokens), -1)  # s_t, (T, S * V)
        k1 = float(-x.sum())
        kl += probability * k1
        kl_gradient += probability * k1 * scores.sum(axis=0)
        token_kl = np.zeros(shape)
        np.add.at(token_kl, states, row_kl_gradient[states])
        per_answer = {
            "k1": scores.sum(axis=0),
            "k2": (-x) @ scores,
            "k3": (1.0 - np.exp(x)) @ scores,
            "ratio_k3": ratio_k3_derivative(log_pi, log_pi, log_ref) @ scores,  # rho = 1 on policy
            "token_kl": token_kl.ravel(),
            "k1_reward": k1 * scores.sum(axis=0),
        }
        for penalty in penalties:
            expected[penalty] += probability * per_answer[penalty]
    return [PenaltyGradient(penalty, kl, kl_gradient, expected[penalty]) for penalty in penalties]
