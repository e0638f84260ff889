r"""Exercise 15, Dr. GRPO's loss of one group: ``dr_grpo_loss(rewards, token_log_probs, mask, max_length)``.

The reference is :func:`reinforce_edu.group_estimators.dr_grpo_loss`; the known mistakes are GRPO's per-answer
length, the token mean of the batch (BNPO/DAPO), the array width for :math:`L`, the std divisor, no centring, no
:math:`L`, the sign and the mask.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...group_estimators import dr_grpo_loss as library_dr_grpo_loss
from ...strategies import Arg, draw_container, draw_element, draw_length, draw_scalar, log_probabilities, small_ints
from ..cases import lit
from ..outputs import Number
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake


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
    log_probs = np.asarray(token_log_probs, dtype=np.float64)
    m = np.asarray(mask, dtype=np.float64) if use_mask else np.ones_like(log_probs)
    advantages = r - r.mean() if centre else r.copy()
    if std:
        advantages = advantages / (r.std(ddof=1) + 1e-4)
    sums = (log_probs * m).sum(axis=1)
    k = len(r)
    if divide == "constant":
        total = (advantages @ sums) / (k * max_length)
    elif divide == "answer":
        total = (advantages @ (sums / np.maximum(m.sum(axis=1), 1))) / k
    elif divide == "tokens":
        total = (advantages @ sums) / max(m.sum(), 1)
    elif divide == "width":
        total = (advantages @ sums) / (k * log_probs.shape[1])
    else:  # "group": no L
        total = (advantages @ sums) / k
    return float(-sign * total)


def variant(**switches):
    """A wrong Dr. GRPO loss: :func:`dr_grpo_loss` with ``switches`` (see ``_loss``)."""

    def wrong(rewards, token_log_probs, mask, max_length):
        return _loss(rewards, token_log_probs, mask, max_length, **switches)

    return wrong


@st.composite
def group_cases(draw, group=(2, 5), padding=False, spare=False, equal=False, one_token=False):
    """A group: rewards, token log-probs padded to the longest answer, the lengths and ``max_length``."""
    k = draw(st.integers(*group))
    width = 1 if one_token else draw(st.integers(2 if padding else 1, 4))
    lengths = [draw(st.integers(1, width - 1)) if padding and (i == 0 or draw(st.booleans())) else width
               for i in range(k)]
    if equal:
        rewards = [draw(small_ints(min_value=0, max_value=1))] * k
    else:
        rewards = draw(st.lists(small_ints(min_value=0, max_value=3), min_size=k, max_size=k)
                       .filter(lambda r: len(set(r)) > 1))
    log_probs = [[draw(log_probabilities()) for _ in range(width)] for _ in range(k)]
    max_length = width + (draw(st.integers(1, 3)) if spare else 0)
    return {"rewards": rewards, "token_log_probs": log_probs, "lengths": lengths, "max_length": max_length}


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("rewards", types=("ndarray", "list"), elements=("int", "float"), lengths=(2, 6), values=(0, 1),
        special=("all_equal", "not_all_equal")),
    Arg("token_log_probs", types=("ndarray", "list"), elements=("float",), lengths=(2, 6), values=(-3.0, 0.0)),
    Arg("max_length", types=("int",), values=(1, 6), boundaries=(1,)),
)


@st.composite
def _domain_cases(draw):
    rewards_arg, log_probs_arg, length_arg = DOMAIN
    k = draw_length(draw, rewards_arg)
    element = draw(st.sampled_from(rewards_arg.elements))
    rewards = [draw_element(draw, rewards_arg, element) for _ in range(k)]
    if draw(st.integers(0, 3)) == 0:
        rewards = [rewards[0]] * k
    max_length = int(draw_scalar(draw, length_arg, choices=(1, 2, 3, 4, 6)))
    width = draw(st.integers(1, max_length))
    lengths = [draw(st.integers(1, width)) for _ in range(k)]
    log_probs = [[draw_element(draw, log_probs_arg, "float") for _ in range(width)] for _ in range(k)]
    return {"rewards": rewards, "token_log_probs": log_probs, "lengths": lengths, "max_length": max_length,
            "types": {"rewards": draw_container(draw, rewards_arg),
                      "token_log_probs": draw_container(draw, log_probs_arg)}}


def _mask(case):
    width = len(case["token_log_probs"][0])
    return np.array([[1.0 if t < length else 0.0 for t in range(width)] for length in case["lengths"]])


def _typed(case, name):
    kind = case.get("types", {}).get(name, "list" if case.get("list") else "ndarray")
    return np.array(case[name]) if kind == "ndarray" else [list(x) if isinstance(x, list) else x for x in case[name]]


def loss_build(case):
    args = (_typed(case, "rewards"), _typed(case, "token_log_probs"), _mask(case), case["max_length"])
    return args, {}


def _loss_code(case):
    kinds = case.get("types", {})
    default = "list" if case.get("list") else "ndarray"
    lines = ["import numpy as np"] + [
        f"{name} = {lit(case[name])}" if kinds.get(name, default) == "list" else f"{name} = np.array({lit(case[name])})"
        for name in ("rewards", "token_log_probs")]
    lines.append(f"mask = np.array({lit(_mask(case).tolist())})")
    lines.append(f"dr_grpo_loss(rewards, token_log_probs, mask, max_length={case['max_length']})")
    return lines


DR_GRPO_LOSS = FunctionSpec(
    name="dr_grpo_loss",
    signature="dr_grpo_loss(rewards, token_log_probs, mask, max_length)",
    build=loss_build,
    code=_loss_code,
    reference=dr_grpo_loss,
    output=Number(name="the loss"),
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

_LOSS = ("loss = -(1 / (K * max_length)) * sum_i (r_i - mean(r)) * sum_t mask[i, t] * token_log_probs[i, t], "
         "with K the number of answers in the group.")

EX15 = Exercise(
    15, "dr_grpo_loss", "dr_grpo_loss", "Dr. GRPO's loss of a group", (CH[15],), (DR_GRPO_LOSS,),
    (
        Check("worked_example", "two answers of one and two tokens, rewards (1, 0), max_length 2", 2, DR_GRPO_LOSS,
              "Advantages (1/2, -1/2); sums of log-probs (-0.5, -1.5); loss = -(1/(2*2)) (-0.25 + 0.75) = -0.125.",
              CH[15], examples=({"rewards": [1.0, 0.0], "token_log_probs": [[-0.5, -9.0], [-1.0, -0.5]],
                                 "lengths": [1, 2], "max_length": 2},)),
        Check("full_length", "groups whose answers all have max_length tokens (no padding)", 3, DR_GRPO_LOSS, _LOSS,
              CH[15], strategy=group_cases()),
        Check("padding", "answers of different lengths, padded to the longest (mask)", 3, DR_GRPO_LOSS,
              _LOSS + " Padded entries hold garbage; ignore them.", CH[15], strategy=group_cases(padding=True)),
        Check("longer_limit", "max_length larger than the longest answer in the group", 2, DR_GRPO_LOSS,
              _LOSS + " L is max_length, not the width of the array.", CH[15], strategy=group_cases(spare=True)),
        Check("all_equal", "groups where every answer has the same reward (the loss is 0)", 1, DR_GRPO_LOSS, _LOSS,
              CH[15], strategy=group_cases(equal=True, padding=True)),
        Check("list_input", "rewards and log-probs given as Python lists", 1, DR_GRPO_LOSS,
              "The arguments may be lists.", CH[15], hidden=True,
              strategy=group_cases(padding=True, spare=True).map(lambda c: {**c, "list": True})),
        Check("domain", "the whole declared domain: arrays and lists, int rewards, one-token answers, equal rewards",
              2, DR_GRPO_LOSS, _LOSS, CH[15], strategy=_domain_cases(), max_examples=60),
    ),
)
