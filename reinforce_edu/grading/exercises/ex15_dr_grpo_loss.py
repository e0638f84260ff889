r"""Exercise 15, Dr. GRPO's loss of one group: ``dr_grpo_loss(rewards, token_log_probs, mask, max_length)``; the
reference is :func:`reinforce_edu.group_estimators.dr_grpo_loss`; the mistakes are the other estimators' divisors."""

from __future__ import annotations

import numpy as np

from ...group_estimators import dr_grpo_loss as library_dr_grpo_loss
from ..domains import log_probs
from ..outputs import Number, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import PADDING, contract, given_as


def dr_grpo_loss(rewards, token_log_probs, mask, max_length):
    r"""Dr. GRPO's loss :math:`-\frac{1}{K L}\sum_i (r_i - \bar r)\sum_t m_{i,t} \log\pi(o_{i,t} \mid o_{i,<t})`.

    The library's implementation, :func:`reinforce_edu.group_estimators.dr_grpo_loss`.
    """
    return library_dr_grpo_loss(np.asarray(rewards, dtype=float), np.asarray(token_log_probs, dtype=float),
                                np.asarray(mask, dtype=float), int(max_length))


def _loss(rewards, token_log_probs, mask, max_length, *, divide="constant", std=False, centre=True, sign=1.0,
          use_mask=True):
    """The loss with switches for each classic mistake (the defaults give the right loss)."""
    r = np.asarray(rewards, dtype=np.float64)
    lp = np.asarray(token_log_probs, dtype=np.float64)
    m = np.asarray(mask, dtype=np.float64) if use_mask else np.ones_like(lp)
    advantages = r - r.mean() if centre else r.copy()
    if std:
        advantages = advantages / (r.std(ddof=1) + 1e-4)
    sums = np.where(m > 0, lp, 0.0).sum(axis=1)
    k, tokens = len(r), m.sum(axis=1)
    divisor = {"constant": k * max_length, "tokens": max(m.sum(), 1), "width": k * lp.shape[1], "group": k}
    if divide == "answer":
        return float(-sign * (advantages @ (sums / np.maximum(tokens, 1))) / k)
    return float(-sign * (advantages @ sums) / divisor[divide])


def variant(**switches):
    """A wrong Dr. GRPO loss: :func:`dr_grpo_loss` with ``switches`` (see ``_loss``)."""
    return lambda rewards, token_log_probs, mask, max_length: _loss(rewards, token_log_probs, mask, max_length,
                                                                    **switches)


DR_GRPO_LOSS = FunctionSpec(
    "dr_grpo_loss", "dr_grpo_loss(rewards, token_log_probs, mask, max_length)",
    (Param("rewards", "array", containers=("ndarray", "list")),
     Param("token_log_probs", "array", containers=("ndarray", "list")), Param("mask", "array"), Param("max_length")),
    dr_grpo_loss, Number(name="the loss"), Returns("float"),
    mistakes=(  # array_width first: without padding, the per-answer length and the token mean equal it
        Mistake("array_width", "the sum was divided by K times the width of token_log_probs; L is max_length, the "
                "longest possible answer, which can exceed the longest answer in the group", variant(divide="width")),
        Mistake("per_answer_length", "each answer was divided by its own number of tokens (GRPO's 1/|o_i|, the "
                "length bias); Dr. GRPO divides every answer by the same constant max_length",
                variant(divide="answer")),
        Mistake("token_mean", "the sum was divided by the number of tokens in the group (the token mean of BNPO and "
                "DAPO); Dr. GRPO divides by K * max_length, a constant", variant(divide="tokens")),
        Mistake("forgot_max_length", "the division by max_length is missing: the loss is divided by K * L",
                variant(divide="group")),
        Mistake("std_normalised", "the advantages were divided by the group's standard deviation (that is GRPO's "
                "advantage; Dr. GRPO removes it)", variant(std=True)),
        Mistake("not_centred", "the group mean was not subtracted: the advantage is r_i - mean(r)",
                variant(centre=False)),
        Mistake("sign", "the sign is flipped: an optimiser minimises the loss, so it is minus the advantage-weighted "
                "sum of log-probabilities", variant(sign=-1.0)),
        Mistake("ignores_mask", "the padded entries (mask 0) were included: only tokens with mask 1 belong to an "
                "answer", variant(use_mask=False)),
    ),
)


def group_case(d, *, group=(2, 5), padding=False, spare=False, equal=False, empty=False, garbage=(-9.0, 0.0, -1.5)):
    """A group: rewards, token log-probs padded to the longest answer (padding holds ``garbage``), the mask, L."""
    k = d.integer(*group)
    width = d.integer(2 if padding or empty else 1, 4)
    lengths = [d.integer(0 if empty else 1, width - 1) if (padding or empty) and (i == 0 or d.boolean()) else width
               for i in range(k)]
    if equal:
        rewards = [d.integer(0, 1)] * k
    else:
        rewards = [d.integer(0, 3) for _ in range(k)]
        if len(set(rewards)) == 1:
            rewards[-1] += 1
    rewards = [float(r) for r in rewards] if d.boolean() else rewards
    rows = [log_probs(d, length) + [d.choice(garbage) for _ in range(width - length)] for length in lengths]
    return {"rewards": rewards, "token_log_probs": rows,
            "mask": [[1.0 if t < length else 0.0 for t in range(width)] for length in lengths],
            "max_length": width + (d.integer(1, 3) if spare else 0)}


def _anything(d):
    return group_case(d, group=(2, 6), padding=d.boolean(), spare=d.boolean(), equal=d.integer(0, 3) == 0,
                      empty=d.integer(0, 3) == 0, garbage=PADDING)


_LOSS = ("loss = -(1 / (K * max_length)) * sum_i (r_i - mean(r)) * sum_t mask[i, t] * token_log_probs[i, t] over the "
         "real tokens, with K the number of answers in the group (an empty answer, no real token, counts in K).")
_EXAMPLE = {"rewards": [1.0, 0.0], "token_log_probs": [[-0.5, -9.0], [-1.0, -0.5]], "mask": [[1.0, 0.0], [1.0, 1.0]],
            "max_length": 2}

EX15 = Exercise(
    15, "dr_grpo_loss", "dr_grpo_loss", "Dr. GRPO's loss of a group", (CH[15],), (DR_GRPO_LOSS,),
    (
        Check("worked_example", "two answers of one and two tokens, rewards (1, 0), max_length 2", 2, DR_GRPO_LOSS,
              "Advantages (1/2, -1/2); sums of log-probs (-0.5, -1.5); loss = -(1/(2*2)) (-0.25 + 0.75) = -0.125.",
              CH[15], examples=(_EXAMPLE,)),
        Check("full_length", "groups whose answers all have max_length tokens (no padding)", 3, DR_GRPO_LOSS, _LOSS,
              CH[15], generator=group_case),
        Check("padding", "answers of different lengths, padded to the longest (mask)", 3, DR_GRPO_LOSS,
              _LOSS + " Padded entries hold arbitrary numbers; ignore them.", CH[15],
              generator=lambda d: group_case(d, padding=True)),
        Check("longer_limit", "max_length larger than the longest answer in the group", 2, DR_GRPO_LOSS,
              _LOSS + " L is max_length, not the width of the array.", CH[15],
              generator=lambda d: group_case(d, spare=True)),
        Check("all_equal", "groups where every answer has the same reward (the loss is 0)", 1, DR_GRPO_LOSS, _LOSS,
              CH[15], generator=lambda d: group_case(d, equal=True, padding=True)),
        given_as("list", DR_GRPO_LOSS, CH[15], lambda d: group_case(d, padding=True, spare=True)),
        Check("domain", "the whole domain: arrays and lists, int rewards, one-token and empty answers, equal rewards, "
              "log-probabilities of 0, padding holding any finite number (1e300 too)", 2, DR_GRPO_LOSS, _LOSS, CH[15],
              examples=({"rewards": [1, 0, 0], "token_log_probs": [[0.0, 1e300], [-1.0, -1e300], [-0.5, 0.0]],
                         "mask": [[1.0, 0.0], [0.0, 0.0], [1.0, 1.0]], "max_length": 3},),
              generator=_anything, count=30),
        contract(DR_GRPO_LOSS, CH[15], generator=lambda d: group_case(d, padding=True)),
    ),
)
