r"""How TRL splits one generation batch over processes, micro-batches and optimizer steps, and how the gradient
after DDP's all-reduce relates to the one-process gradient (chapter 17, equation ``eq-split-relation``).

Symbols as in :mod:`reinforce_edu.trl_grpo.distributed`, which measures what is stated here (:func:`compare_probe`
compares a measurement with the statement).

How TRL 1.x splits a generation batch (``trl/trainer/grpo_trainer.py``)
-----------------------------------------------------------------------
1. **Which rows a process holds.**  TRL's ``RepeatSampler`` lists each prompt :math:`K` times in a row; accelerate's
   ``BatchSamplerShard`` hands process :math:`r` the :math:`r`-th consecutive slice of :math:`B/D` rows.  So rank
   :math:`r` holds rows :math:`[rB/D, (r+1)B/D)` of the generation batch (:func:`rank_rows`), and a group may
   straddle two ranks (with :math:`B = 12`, :math:`K = 6` and :math:`D = 3`, rank 1 holds two answers of each
   prompt).
2. **Rewards are gathered before advantages.**  Each rank generates (or the rollout hook supplies) its rows and
   scores them; ``_calculate_rewards`` then gathers the rewards of all ranks in rank order, the group means and
   standard deviations (or the batch standard deviation for ``scale_rewards="batch"``) are computed on the whole
   generation batch, and each rank keeps its slice of the advantages.  An answer's advantage is therefore the
   one-process advantage whatever :math:`D`, :math:`M` and :math:`S`, for every ``scale_rewards``.  The token count
   :math:`n` (``num_items_in_batch``) is gathered too.
3. **Micro-batches.**  Each rank shuffles its rows, deals them to its :math:`S` slices of :math:`B/(DS)` rows (in
   the order of the optimizer steps, each slice sorted by completion length) and an optimizer step runs :math:`M`
   slices.  DDP sums a rank's :math:`M` gradients locally (``no_sync``) and *averages* over the ranks in its
   all-reduce at the last one.
4. **The loss of a micro-batch** :math:`c` (rows :math:`i \in c`, per-token loss :math:`\ell_{i,t}`):
   ``grpo``: :math:`\frac{DS}{BM}\sum_{i} \frac{1}{|o_i|}\sum_t \ell_{i,t}`;
   ``bnpo``: :math:`\frac{1}{M n_c}\sum_{i,t} \ell_{i,t}`;
   ``dr_grpo``: :math:`\frac{DS}{BHM}\sum_{i,t} \ell_{i,t}`;
   ``dapo``: :math:`\frac{DS}{nM}\sum_{i,t} \ell_{i,t}` (its normaliser is ``num_items_in_batch / D * M / S``).

The relation (:func:`factor`)
-----------------------------
Write :math:`g^{(1)}` for the one-process gradient on the whole batch and :math:`g^{(1)}|_c` for the part of it that
comes from the answers of micro-batch :math:`c`.  Summing step 4 over the :math:`M` micro-steps and averaging over
the :math:`D` ranks, the gradient of one optimizer step after DDP's all-reduce is

.. math::

    g^{(D)} = \sum_{c \in \text{step}} \omega_c \, g^{(1)}|_c, \qquad
    \omega_c = \begin{cases} S / M & \text{grpo, dr\_grpo, dapo} \\ n / (D M n_c) & \text{bnpo.} \end{cases}

With :math:`S = M` (the default: one optimizer step per generation) the step holds every answer and ``grpo``,
``dr_grpo`` and ``dapo`` give :math:`g^{(D)} = g^{(1)}` on any number of processes: ``grpo`` and ``dr_grpo`` divide
by the answers of one rank, :math:`B/D`, which DDP's average over :math:`D` ranks turns into :math:`B`; ``dapo``
divides by the gathered count :math:`n/D`, the same way.  ``bnpo`` divides each micro-batch by its own tokens: it
equals :math:`g^{(1)}` only when every micro-batch holds :math:`n / (DM)` tokens.  With :math:`S > M` a step sees
:math:`M / S` of the generation batch and ``grpo``, ``dr_grpo`` and ``dapo`` are means over that part, hence the
:math:`S/M`; ``bnpo`` and ``dapo`` then differ even on one process (``bnpo / dapo`` = :math:`(n/S) / n_c` per
micro-batch with :math:`D = M = 1`).  None of this depends on ``scale_rewards`` (point 2).

"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import torch

from ..sequences import SequenceTask, two_prompt_task
from ..validation import check_choice, check_positive_int
from .crosscheck import CheckModels, FixedBatch, batch_advantages, batch_rewards, fixed_batch, library_loss
from .model import LOSS_TYPES, make_tokenizer, prompt_token_ids, sequence_log_probs, trainable_parameters
from .ranks import per_device_batch_size

#: Agreement of TRL's measured gradient with the stated relation, relative to the gradient's largest entry.
#: TRL keeps rewards and advantages in float32 and its log-probability kernel accumulates in float32, even for a
#: float64 model, so its gradients differ from the library's float64 formula by a few float32 epsilons (about 1e-7
#: relative; chapter 16's check on one process finds the same).  1e-5 (about 80 epsilons) leaves a margin for the
#: longer sums of a split batch, and the nearest wrong relation of the comparison (:class:`Comparison`, ``naive``) is
#: at least 100 times farther.
TOLERANCE = 1e-5


@dataclass(frozen=True)
class ScaleOut:
    """How one generation batch is split: processes D, gradient accumulation steps M, steps per generation S
    (default M).

    ``optimizer_steps`` = S / M optimizer steps per generation; ``per_device(B)`` = B / (D S) answers per process and
    micro-step.
    """

    num_processes: int = 1
    gradient_accumulation_steps: int = 1
    steps_per_generation: int | None = None

    def __post_init__(self):
        check_positive_int(self.num_processes, "num_processes")
        check_positive_int(self.gradient_accumulation_steps, "gradient_accumulation_steps")
        if self.steps_per_generation is None:
            object.__setattr__(self, "steps_per_generation", self.gradient_accumulation_steps)
        check_positive_int(self.steps_per_generation, "steps_per_generation")
        if self.steps_per_generation % self.gradient_accumulation_steps:
            raise ValueError(f"steps_per_generation ({self.steps_per_generation}) must be a multiple of "
                             f"gradient_accumulation_steps ({self.gradient_accumulation_steps}) here, so that a "
                             "generation batch feeds whole optimizer steps")

    @property
    def optimizer_steps(self) -> int:
        return self.steps_per_generation // self.gradient_accumulation_steps

    def per_device(self, global_batch: int) -> int:
        return per_device_batch_size(global_batch, self.num_processes, self.steps_per_generation)



def rank_rows(global_batch: int, scale_out: ScaleOut, rank: int) -> list[int]:
    """The rows of the generation batch that TRL gives process ``rank``: the ``rank``-th slice of B / D rows."""
    share = scale_out.per_device(global_batch) * scale_out.steps_per_generation
    if not 0 <= rank < scale_out.num_processes:
        raise ValueError(f"rank must be in 0..{scale_out.num_processes - 1}, got {rank}")
    return list(range(rank * share, (rank + 1) * share))


def layout_lines(task: SequenceTask, batch: FixedBatch, scale_out: ScaleOut) -> list[str]:
    """One line per rank: its rows, and which answers of which group (prompt) they are."""
    lines = []
    for rank in range(scale_out.num_processes):
        rows = rank_rows(len(batch.prompt_rows), scale_out, rank)
        parts = []
        for group in sorted({row // batch.group_size for row in rows}):
            mine = [row % batch.group_size + 1 for row in rows if row // batch.group_size == group]
            prompt = task.prompts[batch.prompt_rows[group * batch.group_size]].text
            parts.append(f"group {group} ({prompt}) answers {mine[0]}-{mine[-1]} of {batch.group_size}")
        tokens = sum(len(batch.completions[row]) for row in rows)
        lines.append(f"rank {rank}: rows {rows[0]}-{rows[-1]}, {tokens} tokens: " + "; ".join(parts))
    return lines


def uneven_batch(task: SequenceTask | None = None, group_size: int = 6,
                 process_counts=(2, 3)) -> FixedBatch:
    """The first :func:`~.crosscheck.fixed_batch` (seed 0, 1, ...) whose ranks hold different numbers of tokens
    for every count in ``process_counts``: so that a per-rank token normalisation shows."""
    task = two_prompt_task() if task is None else task
    for seed in range(1000):
        batch = fixed_batch(task, group_size, seed)
        size = len(batch.prompt_rows)
        if any(size % n for n in process_counts):
            raise ValueError(f"a batch of {size} answers does not split over {process_counts} processes")
        counts_differ = all(
            len({sum(len(batch.completions[row]) for row in rank_rows(size, ScaleOut(n), r)) for r in range(n)}) == n
            for n in process_counts)
        if counts_differ:
            return batch
    raise ValueError(f"no batch among 1000 seeds gives every rank a different token count for {process_counts}")


# ------------------------------------------------------------------------------------------- the relation
#: The stated relation of each loss type (module docstring), in words.
RELATIONS = {
    "grpo": "S/M x g1 on the step's answers (= g1 when S = M)",
    "dr_grpo": "S/M x g1 on the step's answers (= g1 when S = M)",
    "dapo": "S/M x g1 on the step's answers (= g1 when S = M)",
    "bnpo": "n/(D M n_c) x g1 on micro-batch c's answers",
}


def factor(loss_type: str, scale_out: ScaleOut, total_tokens: int, micro_tokens: int) -> Fraction:
    r"""The factor :math:`\omega_c` of micro-batch :math:`c` (``micro_tokens`` = :math:`n_c`) in
    :math:`g^{(D)} = \sum_c \omega_c g^{(1)}|_c`: :math:`S/M` for grpo, dr_grpo and dapo, :math:`n / (D M n_c)`
    for bnpo (equation ``eq-split-relation``, module docstring)."""
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    if loss_type == "bnpo":
        return Fraction(total_tokens, scale_out.num_processes * scale_out.gradient_accumulation_steps * micro_tokens)
    return Fraction(scale_out.steps_per_generation, scale_out.gradient_accumulation_steps)


def one_process_part(models: CheckModels, tokenizer, task: SequenceTask, batch: FixedBatch, loss_type: str,
                     scale_rewards: str, beta: float, rows) -> np.ndarray:
    r""":math:`g^{(1)}|_c`: the gradient of the one-process loss on the whole batch, counting only the tokens of
    ``rows`` (float64, on-policy: old = current).  Built from :func:`~.crosscheck.library_loss` with the other rows
    masked out and the whole batch's normaliser kept (``grpo``: :math:`1/B` per answer; ``dr_grpo``: :math:`1/(BH)`;
    ``bnpo`` and ``dapo``: :math:`1/n`)."""
    prompts = [prompt_token_ids(tokenizer, task, p) for p in batch.prompt_rows]
    logps, mask = sequence_log_probs(models.current, prompts, [list(c) for c in batch.completions],
                                     tokenizer.pad_token_id)
    with torch.no_grad():
        ref = sequence_log_probs(models.reference, prompts, [list(c) for c in batch.completions],
                                 tokenizer.pad_token_id)[0]
    advantages = batch_advantages(batch_rewards(task, batch), batch.group_size, scale_rewards)
    keep = torch.zeros(len(batch.prompt_rows), 1, dtype=mask.dtype)
    keep[list(rows)] = 1
    kind, tokens = ("dapo", float(mask.sum())) if loss_type in ("bnpo", "dapo") else (loss_type, None)
    loss = library_loss(logps, logps.detach(), ref, mask * keep, advantages, kind, beta,
                        max_completion_length=task.max_length, dapo_tokens=tokens)
    grads = torch.autograd.grad(loss, trainable_parameters(models.current))
    return torch.cat([g.reshape(-1) for g in grads]).double().numpy()


# ------------------------------------------------------------------------------------------- measured vs stated
@dataclass(frozen=True)
class Comparison:
    """One row of the comparison: a TRL setting on one scale-out, against the stated relation.

    ``predicted``/``measured``: the factors :math:`\\omega_c` of every micro-batch of every optimizer step (stated,
    and fitted by least squares to TRL's gradient); ``error``: :math:`\\max |g - \\sum_c \\omega_c g^{(1)}|_c| /
    \\max |g|` over the steps with the stated factors; ``naive``: the same with every :math:`\\omega_c = 1` (the
    belief "the split changes nothing"); ``advantage_error``: the largest difference between TRL's advantages and
    the one-process ones.
    """

    loss_type: str
    scale_rewards: str
    scale_out: ScaleOut
    predicted: tuple[Fraction, ...]
    measured: tuple[float, ...]
    micro_tokens: tuple[int, ...]
    total_tokens: int
    error: float
    factor_error: float
    naive: float
    advantage_error: float
    rank_spread: float

    @property
    def holds(self) -> bool:
        return self.error <= TOLERANCE and self.advantage_error <= TOLERANCE and self.rank_spread == 0.0

    def as_row(self) -> dict:
        return {"loss_type": self.loss_type, "scale_rewards": self.scale_rewards,
                "D": self.scale_out.num_processes, "M": self.scale_out.gradient_accumulation_steps,
                "S": self.scale_out.steps_per_generation, "relation": RELATIONS[self.loss_type],
                "tokens n_c": ", ".join(map(str, self.micro_tokens)),
                "stated ω_c": ", ".join(str(f) for f in self.predicted),
                "measured ω_c": ", ".join(f"{f:.6f}" for f in self.measured),
                "error": self.error, "naive": self.naive, "holds": self.holds}


def compare_probe(task: SequenceTask, batch: FixedBatch, models: CheckModels, measured,
                  beta: float = 0.04, tokenizer=None, parts: dict | None = None) -> Comparison:
    """Measured (a :class:`~reinforce_edu.trl_grpo.distributed.Probe`) against the stated relation
    :math:`g^{(D)} = \\sum_c \\omega_c g^{(1)}|_c`, per optimizer step.

    ``parts`` (optional) keeps the :math:`g^{(1)}|_c` already computed, by (loss_type, scale_rewards, rows).
    """
    tokenizer = make_tokenizer(task) if tokenizer is None else tokenizer
    parts = {} if parts is None else parts

    def part(rows):
        key = (measured.loss_type, measured.scale_rewards, tuple(sorted(rows)))
        if key not in parts:
            parts[key] = one_process_part(models, tokenizer, task, batch, measured.loss_type, measured.scale_rewards,
                                          beta, rows)
        return parts[key]

    total = sum(len(c) for c in batch.completions)
    if measured.total_tokens != total:
        raise RuntimeError(f"TRL counted {measured.total_tokens} tokens in the batch, the batch has {total}")
    one = batch_advantages(batch_rewards(task, batch), batch.group_size, measured.scale_rewards)
    predicted, fitted, tokens, errors, naive = [], [], [], [], []
    for step, gradient in enumerate(measured.gradients):
        cells = [m for m in measured.micro_batches if m.step == step]
        pieces = np.stack([part(m.rows) for m in cells], axis=1)
        n_c = [sum(len(batch.completions[i]) for i in m.rows) for m in cells]
        f = [factor(measured.loss_type, measured.scale_out, total, n) for n in n_c]
        scale = np.max(np.abs(gradient))
        errors.append(np.max(np.abs(gradient - pieces @ np.array([float(x) for x in f]))) / scale)
        naive.append(np.max(np.abs(gradient - pieces.sum(axis=1))) / scale)
        fitted += list(np.linalg.lstsq(pieces, gradient, rcond=None)[0])
        predicted += f
        tokens += n_c
    factor_error = max(abs(a - float(b)) / float(b) for a, b in zip(fitted, predicted))
    return Comparison(measured.loss_type, measured.scale_rewards, measured.scale_out, tuple(predicted),
                      tuple(float(x) for x in fitted), tuple(tokens), total, float(max(errors)), float(factor_error),
                      float(max(naive)), float(np.max(np.abs(measured.advantages - one))), measured.rank_spread)


def comparison_rows(task: SequenceTask, batch: FixedBatch, models: CheckModels, probes, beta: float = 0.04):
    """:func:`compare_probe` for each probe, as :class:`Comparison` records."""
    tokenizer, parts = make_tokenizer(task), {}
    return [compare_probe(task, batch, models, p, beta, tokenizer, parts) for p in probes]


def comparison_markdown(comparisons, collapse_scale_rewards: bool = False) -> str:
    """A Markdown table of :class:`Comparison` rows: one per setting, or, with ``collapse_scale_rewards``, one per
    loss type and scale-out (no ``scale_rewards`` column), with the largest ``error`` and the smallest ``naive``
    over its ``scale_rewards``."""
    groups: dict = {}
    for c in comparisons:
        key = (c.loss_type, c.scale_out) if collapse_scale_rewards else (c.loss_type, c.scale_out, c.scale_rewards)
        groups.setdefault(key, []).append(c)
    head = ["loss_type", *([] if collapse_scale_rewards else ["scale_rewards"]), "D", "M", "S", "tokens n_c",
            "stated ω_c", "measured ω_c", "error", "naive"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cs in groups.values():
        c = max(cs, key=lambda x: x.error)
        so = c.scale_out
        cells = [c.loss_type, *([] if collapse_scale_rewards else [c.scale_rewards]), so.num_processes,
                 so.gradient_accumulation_steps, so.steps_per_generation, ", ".join(map(str, c.micro_tokens)),
                 ", ".join(str(f) for f in c.predicted), ", ".join(f"{f:.6f}" for f in c.measured),
                 f"{max(x.error for x in cs):.1e}", f"{min(x.naive for x in cs):.1e}"]
        lines.append("| " + " | ".join(str(x).replace("_", "\\_") if i == 0 else str(x)
                                      for i, x in enumerate(cells)) + " |")
    return "\n".join(lines)
