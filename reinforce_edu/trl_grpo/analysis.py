"""The exact expected update and variance of each TRL setting on one prompt, by enumerating answer classes."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import torch

from ..group_analysis import ExactMoments, check_enumeration
from ..sequences import SequenceTask
from ..validation import check_choice, check_positive_int
from .crosscheck import _default_task
from .model import (
    LOSS_TYPES,
    SCALE_REWARDS,
    STD_EPS,
    answer_probabilities,
    answer_scores,
    make_model,
    make_tokenizer,
    prompt_token_ids,
)


def trl_coefficients(rewards, lengths, loss_type: str, scale_rewards: str, max_completion_length: int):
    r"""The coefficient :math:`c_i` of :math:`\nabla \log \pi_\theta(o_i)` in TRL's on-policy update
    :math:`u = -\nabla \text{loss} = \sum_i c_i \nabla \log \pi_\theta(o_i)` (ratio 1, ``beta = 0``).

    ``rewards`` and ``lengths`` have shape (..., B): one batch of B answers on the last axis, which is also the
    group (one prompt per batch), so ``scale_rewards="batch"`` equals ``"group"`` here.
    """
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    check_choice(scale_rewards, "scale_rewards", SCALE_REWARDS)
    r = np.asarray(rewards, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    advantages = r - r.mean(axis=-1, keepdims=True)
    if scale_rewards != "none":
        advantages = advantages / (r.std(axis=-1, ddof=1, keepdims=True) + STD_EPS)
    size = r.shape[-1]
    if loss_type == "grpo":
        return advantages / (size * lengths)
    if loss_type in ("bnpo", "dapo"):
        return advantages / lengths.sum(axis=-1, keepdims=True)
    return advantages / (size * max_completion_length)


@dataclass(frozen=True)
class SettingAnalysis(ExactMoments):
    r"""Exact :math:`J`, :math:`\nabla J`, :math:`\mathbb{E}[u]` and per-parameter :math:`\mathrm{Var}[u]` of one
    TRL setting on one prompt; bias, angle, best scale, residual bias and total variance from
    :class:`reinforce_edu.group_analysis.ExactMoments`."""

    loss_type: str
    scale_rewards: str
    group_size: int
    expected_reward: float
    gradient: np.ndarray
    expected_update: np.ndarray
    variance: np.ndarray


def exact_setting_analysis(model, tokenizer, task: SequenceTask, loss_type: str, scale_rewards: str,
                           group_size: int = 4, prompt_id: int = 0, table=None) -> SettingAnalysis:
    r"""Exact expected update and variance of TRL's on-policy update for one group of ``group_size`` answers.

    By exchangeability :math:`\mathbb{E}[u] = K\,\mathbb{E}[c_1 s_1]`, and :math:`c_1` depends on the answers
    only through their (reward, length) *classes*; so, with :math:`S_k = \sum_{o \in k} P(o) s_o` and
    :math:`T_k = \sum_{o \in k} P(o) s_o^2`,

    .. math::

        \mathbb{E}[u] = K \sum_k m_k S_k, \qquad
        \mathbb{E}[u_d^2] = K \sum_k m^{(2)}_k T_{k,d} + K (K-1) \sum_{k,l} M_{kl} S_{k,d} S_{l,d},

    with :math:`m_k = \mathbb{E}[c_1 \mid k_1 = k]`, :math:`m^{(2)}_k = \mathbb{E}[c_1^2 \mid k_1 = k]` and
    :math:`M_{kl} = \mathbb{E}[c_1 c_2 \mid k_1 = k, k_2 = l]`, each enumerated over the other answers' classes
    (as :func:`reinforce_edu.group_analysis.exact_group_analysis` does over reward values).  ``table`` is
    :func:`answer_scores` of the model and prompt (float64), when already computed.
    """
    group_size = check_positive_int(group_size, "group_size")
    if group_size < 2:
        raise ValueError(f"a TRL group needs at least 2 answers, got group_size = {group_size}")
    table = answer_scores(model, tokenizer, task, prompt_id) if table is None else table
    probabilities, rewards, lengths, scores = table
    keys = sorted(set(zip(rewards.tolist(), lengths.tolist())))
    inverse = np.array([keys.index(k) for k in zip(rewards.tolist(), lengths.tolist())])
    class_reward = np.array([k[0] for k in keys])
    class_length = np.array([k[1] for k in keys])
    class_prob = np.bincount(inverse, weights=probabilities, minlength=len(keys))
    check_enumeration(len(keys), group_size, "answer classes")

    def moments(head):
        """E over the other answers' classes of c_1 (and c_1 c_2), the first len(head) classes fixed."""
        n_rest = group_size - len(head)
        if n_rest == 0:
            rest = np.zeros((1, 0), dtype=int)
        else:
            rest = np.array(list(itertools.product(range(len(keys)), repeat=n_rest)), dtype=int)
        weight = np.prod(class_prob[rest], axis=1)
        groups = np.concatenate([np.tile(head, (len(rest), 1)), rest], axis=1)
        c = trl_coefficients(class_reward[groups], class_length[groups], loss_type, scale_rewards, task.max_length)
        return weight, c

    m1, m2 = np.zeros(len(keys)), np.zeros(len(keys))
    for k in range(len(keys)):
        weight, c = moments([k])
        m1[k], m2[k] = weight @ c[:, 0], weight @ c[:, 0] ** 2
    cross = np.zeros((len(keys), len(keys)))
    for k in range(len(keys)):
        for j in range(len(keys)):
            weight, c = moments([k, j])
            cross[k, j] = weight @ (c[:, 0] * c[:, 1])
    S = np.stack([(probabilities * (inverse == k)) @ scores for k in range(len(keys))])
    T = np.stack([(probabilities * (inverse == k)) @ scores ** 2 for k in range(len(keys))])
    mean = group_size * (m1 @ S)
    second = group_size * (m2 @ T) + group_size * (group_size - 1) * np.einsum("kl,kd,ld->d", cross, S, S)
    gradient = (probabilities * rewards) @ scores
    return SettingAnalysis(loss_type, scale_rewards, group_size, float(probabilities @ rewards), gradient, mean,
                           np.maximum(second - mean ** 2, 0.0))


def exact_update_table(task: SequenceTask | None = None, model=None, tokenizer=None, group_size: int = 4,
                       prompt_id: int = 0, loss_types=LOSS_TYPES, scale_rewards=("group", "none"),
                       tolerance: float = 1e-9) -> list[dict]:
    r"""One row per TRL setting: exact relative bias, best scale, residual bias, cosine and angle to
    :math:`\nabla J`, total variance and variance / scale²; ``follows grad J`` when the residual bias is below
    ``tolerance`` (the expected update is a positive multiple of :math:`\nabla J`).  ``"batch"`` is left out by
    default: with one prompt per batch it equals ``"group"``."""
    task = _default_task() if task is None else task
    tokenizer = make_tokenizer(task) if tokenizer is None else tokenizer
    model = make_model(task, dtype=torch.float64) if model is None else model
    table = answer_scores(model, tokenizer, task, prompt_id)
    rows = []
    for loss_type in loss_types:
        for scale in scale_rewards:
            a = exact_setting_analysis(model, tokenizer, task, loss_type, scale, group_size, prompt_id, table=table)
            rows.append({
                "loss_type": loss_type, "scale_rewards": scale, "relative bias": a.relative_bias,
                "best scale": a.best_scale, "residual bias": a.residual_bias, "cosine": a.cosine,
                "angle (degrees)": a.angle_degrees, "total variance": a.total_variance,
                "variance / scale²": a.total_variance / a.best_scale ** 2,
                "follows grad J": a.residual_bias < tolerance and a.best_scale > 0,
            })
    return rows


def monte_carlo_reward(model, tokenizer, task: SequenceTask, n: int, seed: int = 0, prompt_id: int = 0) -> float:
    """Mean verifier reward of ``n`` answers sampled with ``model.generate`` (seeded; global RNG untouched)."""
    prompt = torch.tensor([prompt_token_ids(tokenizer, task, prompt_id)] * n)
    with torch.random.fork_rng(devices=[]), torch.no_grad():
        torch.manual_seed(seed)
        out = model.generate(input_ids=prompt, attention_mask=torch.ones_like(prompt), do_sample=True, top_k=0,
                             top_p=1.0, temperature=1.0, max_new_tokens=task.max_length,
                             eos_token_id=tokenizer.eos_token_id, pad_token_id=tokenizer.pad_token_id)
    rewards = []
    for row in out[:, prompt.shape[1]:].tolist():
        answer = []
        for t in row:
            answer.append(t)
            if t == task.eos:
                break
        rewards.append(task.reward(prompt_id, answer))
    return float(np.mean(rewards))


def reward_moments(model, tokenizer, task: SequenceTask, prompt_id: int = 0) -> tuple[float, float]:
    """Exact mean and variance of the reward of one sampled answer to one prompt (float64)."""
    probabilities = answer_probabilities(model, tokenizer, task, prompt_id)
    rewards = np.array([task.reward(prompt_id, a) for a in task.answers(prompt_id)])
    mean = float(probabilities @ rewards)
    return mean, float(probabilities @ (rewards - mean) ** 2)

