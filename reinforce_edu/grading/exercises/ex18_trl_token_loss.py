r"""Exercise 18, TRL's normalisation of the token losses: ``trl_token_loss(per_token_loss, mask, loss_type,
max_completion_length, generation_tokens=None, steps_per_generation=1)``; the reference is
:func:`reinforce_edu.loss_aggregation.trl_token_loss` (the aggregation that ``reinforce_edu.trl_grpo`` checks
against TRL itself); the mistakes are the other loss types' divisors, padding counted, the batch's own longest
answer for ``dr_grpo`` and ``dapo`` without its micro-batches."""

from __future__ import annotations

import numpy as np

from ...loss_aggregation import LOSS_TYPES, trl_token_loss
from ..outputs import Number, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import PADDING, contract


def _loss(per_token_loss, mask, loss_type, max_completion_length, generation_tokens=None, steps_per_generation=1,
          *, grpo="answers", bnpo="tokens", dr_grpo="constant", dapo="generation", padding=False):
    """The loss with one rule switched to a classic mistake (the defaults give the right loss)."""
    losses = np.asarray(per_token_loss, dtype=np.float64)
    m = np.ones_like(losses) if padding else np.asarray(mask, dtype=np.float64)
    rows = np.where(m > 0, losses, 0.0).sum(axis=1)
    lengths = m.sum(axis=1)
    total, tokens, answers = rows.sum(), lengths.sum(), len(rows)
    own = int(round(float(m.sum())))  # n's default: the micro-batch's tokens (all entries when padding counts)
    n_gen = own if generation_tokens is None else int(generation_tokens)
    s = int(steps_per_generation)
    rule = {"grpo": grpo, "bnpo": bnpo, "dr_grpo": dr_grpo, "dapo": dapo}[loss_type]
    if rule == "answers":  # each answer's mean over its tokens, then the mean over the answers
        return float((rows / np.maximum(lengths, 1.0)).mean())
    if rule == "non_empty":  # the mean over the answers that have a token
        kept = lengths > 0
        return float((rows[kept] / lengths[kept]).mean()) if kept.any() else 0.0
    divisor = {"tokens": max(tokens, 1.0), "constant": answers * max_completion_length,
               "width": answers * losses.shape[1], "longest": answers * max(lengths.max(), 1.0),
               "generation": max(n_gen, 1) / s, "generation_only": max(n_gen, 1),
               "clamped_after": max(n_gen / s, 1.0)}[rule]
    return float(total / divisor)


def _variant(**switches):
    """A wrong TRL loss: :func:`_loss` with ``switches``."""
    return lambda *args, **kwargs: _loss(*args, **kwargs, **switches)


TRL_TOKEN_LOSS = FunctionSpec(
    "trl_token_loss", "trl_token_loss(per_token_loss, mask, loss_type, max_completion_length, generation_tokens=None, "
    "steps_per_generation=1)",
    (Param("per_token_loss", "array"), Param("mask", "array"), Param("loss_type"), Param("max_completion_length"),
     Param("generation_tokens", keyword=True), Param("steps_per_generation", keyword=True)),
    trl_token_loss, Number(name="the loss"), Returns("float"),
    mistakes=(
        Mistake("padding_counted", "the padded entries (mask 0) were counted: only the tokens with mask 1 belong to "
                "an answer, in the sum and in every count of tokens", _variant(padding=True)),
        Mistake("grpo_as_bnpo", "for grpo the micro-batch's token mean was used (that is bnpo): grpo averages each "
                "answer over its own tokens first, then averages the B answers", _variant(grpo="tokens")),
        Mistake("empty_answers_dropped", "for grpo the empty answers (no token) were left out of the mean over the "
                "answers: each still counts in B, with a loss of 0 (its length is clamped at 1)",
                _variant(grpo="non_empty")),
        Mistake("bnpo_as_grpo", "for bnpo each answer was averaged over its own tokens (that is grpo): bnpo "
                "divides the sum over all the micro-batch's tokens by their number", _variant(bnpo="answers")),
        Mistake("dr_grpo_longest_answer", "for dr_grpo the sum was divided by B times the longest answer of the "
                "batch: dr_grpo's divisor is the constant B * max_completion_length, whatever the answers' lengths",
                _variant(dr_grpo="longest")),
        Mistake("dr_grpo_array_width", "for dr_grpo the sum was divided by B times the width T of the array: the "
                "divisor is B * max_completion_length (H may exceed T)", _variant(dr_grpo="width")),
        Mistake("dr_grpo_token_mean", "for dr_grpo the sum was divided by the number of tokens (that is bnpo): "
                "dr_grpo divides by the constant B * max_completion_length", _variant(dr_grpo="tokens")),
        Mistake("dapo_own_tokens", "for dapo the sum was divided by this micro-batch's own tokens (that is bnpo): "
                "dapo divides by the whole generation batch's tokens over steps_per_generation, "
                "max(generation_tokens, 1) / steps_per_generation", _variant(dapo="tokens")),
        Mistake("dapo_ignores_steps_per_generation", "for dapo the sum was divided by generation_tokens alone: the "
                "generation batch serves steps_per_generation micro-batches, so the divisor is "
                "max(generation_tokens, 1) / steps_per_generation", _variant(dapo="generation_only")),
        Mistake("dapo_clamped_after_dividing", "for dapo the divisor was clamped at 1 after dividing by "
                "steps_per_generation: TRL clamps the token count first, max(generation_tokens, 1) / "
                "steps_per_generation (a generation batch of one token cut into two micro-batches divides by 1/2)",
                _variant(dapo="clamped_after")),
    ),
)


def batch_case(d, *, loss_types=LOSS_TYPES, empty=False, split=None, spare=None, garbage=(-9.0, 0.0, 1.5),
               sizes=(1, 4), widths=(1, 4)):
    """A micro-batch: token losses (quarters) padded to width T (padding holds ``garbage``), the mask (ones, then
    zeros), a loss type, H >= T and, for a micro-batch of a generation batch cut in ``steps_per_generation``, the
    generation batch's tokens."""
    b, width = d.integer(*sizes), d.integer(*widths)
    low = 0 if empty else 1
    lengths = [d.integer(low, width) if width > low else width for _ in range(b)]
    if empty and 0 not in lengths:
        lengths[d.integer(0, b - 1)] = 0
    losses = [[d.integer(-12, 12) / 4 if t < n else d.choice(garbage) for t in range(width)] for n in lengths]
    mask = [[1.0 if t < n else 0.0 for t in range(width)] for n in lengths]
    spare = d.boolean() if spare is None else spare
    split = d.boolean() if split is None else split
    own = sum(lengths)
    if split:  # this micro-batch and s - 1 others of the same generation batch
        steps = d.integer(2, 4)
        generation = own + sum(d.integer(0, b * width) for _ in range(steps - 1))
    else:
        steps, generation = 1, (own if d.integer(0, 3) == 0 else None)
    return {"per_token_loss": losses, "mask": mask, "loss_type": d.choice(loss_types),
            "max_completion_length": width + (d.integer(1, 3) if spare else 0), "generation_tokens": generation,
            "steps_per_generation": steps}


def _one(loss_type, **options):
    return lambda d: batch_case(d, loss_types=(loss_type,), **options)


def _anything(d):
    return batch_case(d, empty=d.integer(0, 2) == 0, garbage=PADDING, sizes=(1, 6), widths=(1, 6))


_AGGREGATION = ("With the mask m (1 on an answer's tokens), |o_i| = sum_t m[i, t] and B answers: grpo = (1/B) "
                "sum_i (sum_t m l)[i] / max(|o_i|, 1); bnpo = sum m l / max(sum |o_i|, 1); dr_grpo = sum m l / "
                "(B * max_completion_length); dapo = sum m l / (max(n, 1) / steps_per_generation), n = "
                "generation_tokens (None: this micro-batch's tokens).")
_TWO = [[1.0, 0.0, 0.0], [1.0, 1.0, 1.0]]
_EXAMPLES = tuple({"per_token_loss": [[first, 9.0, -9.0], [1.0, 1.0, 1.0]], "mask": _TWO, "loss_type": loss_type,
                   "max_completion_length": 3, "generation_tokens": None, "steps_per_generation": 1}
                  for first in (1.0, 2.0) for loss_type in LOSS_TYPES)

EX18 = Exercise(
    18, "trl_token_loss", "trl_token_loss", "TRL's normalisation of the token losses", (CH[16],), (TRL_TOKEN_LOSS,),
    (
        Check("worked_example", "the chapter's batch: answers of one and three tokens, H = 3, every token loss 1, "
              "then the short answer's doubled", 2, TRL_TOKEN_LOSS,
              "Every loss 1: grpo, bnpo and dapo give 1, dr_grpo 4/6; the one-token answer's loss doubled: grpo 3/2, "
              "bnpo and dapo 5/4, dr_grpo 5/6.", CH[16], examples=_EXAMPLES),
        Check("grpo", "loss_type 'grpo': each answer's mean, then the mean over the answers", 2, TRL_TOKEN_LOSS,
              _AGGREGATION, CH[16], generator=_one("grpo")),
        Check("bnpo", "loss_type 'bnpo': the mean over the micro-batch's tokens", 2, TRL_TOKEN_LOSS, _AGGREGATION,
              CH[16], generator=_one("bnpo")),
        Check("dr_grpo", "loss_type 'dr_grpo': the constant divisor B * max_completion_length", 2, TRL_TOKEN_LOSS,
              _AGGREGATION + " H = max_completion_length may exceed the width T, and the answers may all be "
              "shorter than T.", CH[16], generator=_one("dr_grpo", spare=True)),
        Check("dapo", "loss_type 'dapo', one micro-batch per generation", 2, TRL_TOKEN_LOSS, _AGGREGATION, CH[16],
              generator=_one("dapo", split=False)),
        Check("micro_batches", "loss_type 'dapo', a micro-batch of a generation batch cut into "
              "steps_per_generation parts", 2, TRL_TOKEN_LOSS,
              _AGGREGATION + " The generation batch's n tokens serve steps_per_generation micro-batches.",
              CH[16], generator=_one("dapo", split=True)),
        Check("empty_answers", "answers without a token (a row of zeros in the mask), every loss type", 1,
              TRL_TOKEN_LOSS, _AGGREGATION + " An empty answer adds 0 to the sum and still counts in B.", CH[16],
              generator=lambda d: batch_case(d, empty=True)),
        Check("generation_options", "every loss type with generation_tokens and steps_per_generation given", 2,
              TRL_TOKEN_LOSS, _AGGREGATION + " generation_tokens and steps_per_generation change dapo only.",
              CH[16], generator=lambda d: batch_case(d, split=True, garbage=PADDING), hidden=True),
        Check("domain", "the whole domain: B = 1 and one-token widths, empty answers and an empty micro-batch, "
              "n below steps_per_generation, negative losses, padding holding any finite number (1e300 too)", 2,
              TRL_TOKEN_LOSS, _AGGREGATION, CH[16],
              examples=(
                  {"per_token_loss": [[0.5]], "mask": [[1.0]], "loss_type": "dr_grpo", "max_completion_length": 4,
                   "generation_tokens": None, "steps_per_generation": 1},
                  *({"per_token_loss": [[1e300, -1e300], [7.5, 0.0]], "mask": [[0.0, 0.0], [0.0, 0.0]],
                     "loss_type": loss_type, "max_completion_length": 2, "generation_tokens": 0,
                     "steps_per_generation": 2} for loss_type in LOSS_TYPES),
                  {"per_token_loss": [[-1.5, 1e300]], "mask": [[1.0, 0.0]], "loss_type": "dapo",
                   "max_completion_length": 2, "generation_tokens": 1, "steps_per_generation": 2},
                  {"per_token_loss": [[-1.0, 2.0], [1e300, 1e300], [0.5, -1e300]],
                   "mask": [[1.0, 1.0], [0.0, 0.0], [1.0, 0.0]], "loss_type": "grpo", "max_completion_length": 5,
                   "generation_tokens": None, "steps_per_generation": 1}),
              generator=_anything, count=30),
        contract(TRL_TOKEN_LOSS, CH[16], generator=batch_case),
    ),
)
