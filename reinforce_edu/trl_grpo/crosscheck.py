r"""The library's formula for TRL's loss (:func:`library_loss`), checked against TRL's own on fixed batches.

The per-token loss, with advantages :math:`A_i`, ratios :math:`\rho_{i,t} = \exp(\log\pi_\theta -
\log\pi_{\text{old}})` and the k3 term :math:`k_{i,t} = e^{x_{i,t}} - x_{i,t} - 1`,
:math:`x_{i,t} = \log\pi_{\text{ref}} - \log\pi_\theta`, is (:data:`TOKEN_LOSS`)

.. math::

    \ell_{i,t} = -\min\big(\rho_{i,t} A_i,\ \mathrm{clip}(\rho_{i,t}, 1 - \epsilon_{\text{low}},
    1 + \epsilon_{\text{high}}) A_i\big) + \beta\, \rho_{i,t}\, k_{i,t},

with the token's ratio :math:`\rho_{i,t}` in the clipped term (``importance_sampling_level="token"``), or there the
geometric mean :math:`\tilde\rho_i = \exp\big(\frac{1}{|o_i|}\sum_t \log\rho_{i,t}\big)` of the answer's token
ratios (``"sequence"``), and the ratio :math:`\rho_{i,t}` on the KL term differentiable (TRL's
``use_bias_correction_kl=True``; without it the term is :math:`\beta k_{i,t}`).  Each ``loss_type`` sums
:math:`\ell` over the completion tokens of a micro-batch and divides as :data:`LOSS_AGGREGATIONS` says.  The
letters are chapter 17's (:mod:`~reinforce_edu.trl_grpo.scale_out`): :math:`D` processes, :math:`M` accumulation
steps, :math:`S` steps per generation, :math:`B` answers and :math:`n` completion tokens in the generation batch
on all processes; a micro-batch holds :math:`B/(DS)` answers and :math:`n_c` tokens.

:func:`trl_loss_on_batch` drives TRL's own ``_generate_and_score_completions`` (completions supplied through TRL's
``rollout_func`` hook) and ``compute_loss``.  :func:`cross_check` compares the two losses and every parameter's
gradient; :func:`estimator_table` decides, numerically, which of the book's estimators each TRL setting is.
"""

from __future__ import annotations

import copy
import os
import tempfile
import warnings
from dataclasses import dataclass

import numpy as np
import torch

from ..group_estimators import ESTIMATORS, get_estimator, group_advantages
from ..loss_aggregation import aggregate_token_losses, dapo_divisor
from ..sequences import SequenceTask, two_prompt_task
from ..validation import check_choice, check_positive_int
from .model import (
    LOSS_TYPES,
    SCALE_REWARDS,
    STD_EPS,
    make_model,
    make_tokenizer,
    prompt_token_ids,
    sequence_log_probs,
    trainable_parameters,
)
from .train import grpo_config, make_trainer, save_reference


@dataclass(frozen=True)
class FixedBatch:
    """Prompts and completions of one batch: row ``i`` answers prompt ``prompt_rows[i]``; rows come in groups."""

    prompt_rows: tuple[int, ...]
    completions: tuple[tuple[int, ...], ...]
    group_size: int


def fixed_batch(task: SequenceTask, group_size: int = 4, seed: int = 0) -> FixedBatch:
    """One group per prompt: ``group_size`` distinct answers drawn uniformly, at least one reward differing."""
    rng = np.random.default_rng(seed)
    rows, completions = [], []
    for prompt_id in range(len(task.prompts)):
        answers = task.answers(prompt_id)
        rewards = np.array([task.reward(prompt_id, a) for a in answers])
        best = int(np.argmax(rewards))
        others = [i for i in range(len(answers)) if i != best]
        picks = [best] + list(rng.choice(others, size=group_size - 1, replace=False))
        rng.shuffle(picks)
        rows += [prompt_id] * group_size
        completions += [tuple(answers[i]) for i in picks]
    return FixedBatch(tuple(rows), tuple(completions), group_size)


def distinct_length_batches(task: SequenceTask, group_size: int = 4, n: int = 2) -> list[FixedBatch]:
    """The first ``n`` of :func:`fixed_batch` (seed 0, 1, ...) whose total numbers of completion tokens differ."""
    batches, totals = [], set()
    for seed in range(1000):
        batch = fixed_batch(task, group_size, seed)
        total = sum(len(c) for c in batch.completions)
        if total not in totals:
            batches.append(batch)
            totals.add(total)
        if len(batches) == n:
            return batches
    raise ValueError(f"fewer than {n} distinct total lengths among 1000 batches of this task")


def uneven_batch(task: SequenceTask, group_size: int = 4, parts: int = 2) -> FixedBatch:
    """The first :func:`fixed_batch` (seed 0, 1, ...) whose ``parts`` equal micro-batches do not all have the same
    number of completion tokens (so that ``bnpo`` and ``dapo`` can differ on it)."""
    for seed in range(1000):
        batch = fixed_batch(task, group_size, seed)
        size = len(batch.completions) // parts
        counts = {sum(len(c) for c in batch.completions[k * size:(k + 1) * size]) for k in range(parts)}
        if len(counts) > 1:
            return batch
    raise ValueError(f"no batch among 1000 whose {parts} micro-batches differ in their numbers of tokens")


def batch_rewards(task: SequenceTask, batch: FixedBatch) -> np.ndarray:
    return np.array([task.reward(p, c) for p, c in zip(batch.prompt_rows, batch.completions)])


def batch_advantages(rewards, group_size: int, scale_rewards: str) -> np.ndarray:
    """The advantages of a batch made of consecutive groups: the book's group estimators, or the batch std."""
    check_choice(scale_rewards, "scale_rewards", SCALE_REWARDS)
    groups = np.asarray(rewards, dtype=np.float64).reshape(-1, group_size)
    if scale_rewards == "group":
        return group_advantages(groups, "grpo_no_length").ravel()  # (r - mean) / (std + eps), std per group
    centred = group_advantages(groups, "batch_mean").ravel()  # r - group mean
    if scale_rewards == "none":
        return centred
    return centred / (np.std(groups, ddof=1) + STD_EPS)


#: The per-token loss that every ``loss_type`` aggregates (LaTeX; the module docstring defines the symbols).
TOKEN_LOSS = (r"\ell_{i,t} = -\min\big(\rho_{i,t} A_i,\ \operatorname{clip}(\rho_{i,t},\, 1-\epsilon_{\mathrm{low}},\, "
              r"1+\epsilon_{\mathrm{high}})\, A_i\big) + \beta\, \rho_{i,t}\, k_{3,i,t}")

#: How each loss type of :data:`LOSS_TYPES` turns the token losses of a micro-batch into the loss (LaTeX, in
#: chapter 17's letters: :math:`M` is ``gradient_accumulation_steps``, :math:`S` ``steps_per_generation``,
#: :math:`D` the number of processes, :math:`B` and :math:`n` the answers and the completion tokens of the whole
#: generation batch on all processes, so that a micro-batch holds :math:`B/(DS)` answers; :math:`n_c` its tokens).
LOSS_AGGREGATIONS = {
    "grpo": r"\frac{1}{M}\cdot\frac{DS}{B}\sum_i \frac{1}{\lvert o_i\rvert}\sum_t \ell_{i,t}",
    "bnpo": r"\frac{1}{M}\cdot\frac{\sum_{i,t} \ell_{i,t}}{n_c}",
    "dr_grpo": r"\frac{1}{M}\cdot\frac{DS\,\sum_{i,t} \ell_{i,t}}{B\, H}",
    "dapo": r"\frac{\sum_{i,t} \ell_{i,t}}{\max(n, 1)\, M / (S D)}",
}

#: TRL's ``importance_sampling_level`` values: one ratio per token, or the geometric mean over the answer's tokens.
IMPORTANCE_SAMPLING_LEVELS = ("token", "sequence")


def library_loss(logps, old_logps, ref_logps, mask, advantages, loss_type: str, beta: float = 0.0,
                 epsilon_low: float = 0.2, epsilon_high: float = 0.2, max_completion_length: int | None = None,
                 kl_ratio: bool = True, gradient_accumulation_steps: int = 1, dapo_tokens: float | None = None,
                 importance_sampling_level: str = "token"):
    r"""The loss of the module docstring (:data:`TOKEN_LOSS` aggregated as :data:`LOSS_AGGREGATIONS` says), a tensor.

    ``logps``, ``old_logps``, ``ref_logps`` and ``mask`` have shape (answers, T); ``advantages`` shape (answers,).
    ``kl_ratio`` multiplies the k3 term by the (unclipped, differentiable) per-token ratio :math:`\rho_{i,t}`, as
    TRL's ``use_bias_correction_kl``: the answers were drawn from the old model, so this makes the KL term an
    importance-weighted estimate of the per-token KL of the current one (chapter 15 computes what it does to the
    gradient).  As in TRL, ``grpo``, ``bnpo`` and ``dr_grpo`` are divided by ``gradient_accumulation_steps``;
    ``dapo`` divides the token sum by ``dapo_tokens`` (TRL: the generation batch's tokens x accumulation steps /
    steps per generation / processes), by default this batch's number of tokens, where it equals ``bnpo``.
    ``importance_sampling_level="sequence"`` replaces :math:`\rho_{i,t}` in the clipped term by the geometric mean
    of the answer's token ratios; with a KL term (``beta != 0``) it is refused, because TRL releases inside the
    tested range weight the KL term differently there (by the sequence ratio, or by the token ratio).
    """
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    check_choice(importance_sampling_level, "importance_sampling_level", IMPORTANCE_SAMPLING_LEVELS)
    mask = mask.to(logps.dtype)
    advantages = torch.as_tensor(advantages, dtype=logps.dtype)[:, None]
    ratio = torch.exp(logps - old_logps)
    if importance_sampling_level == "sequence":
        if beta != 0.0:
            raise ValueError("importance_sampling_level='sequence' is checked with beta = 0 only: TRL releases weight "
                             "the KL term by the sequence ratio or by the token ratio there")
        # tilde rho_i = exp(mean_t log rho_{i,t}), one ratio per answer
        weight = torch.exp(((logps - old_logps) * mask).sum(-1, keepdim=True) / mask.sum(-1, keepdim=True).clamp(min=1))
    else:
        weight = ratio
    clipped = torch.clamp(weight, 1 - epsilon_low, 1 + epsilon_high)
    per_token = -torch.min(weight * advantages, clipped * advantages)
    if beta != 0.0:
        k3 = torch.exp(ref_logps - logps) - (ref_logps - logps) - 1
        per_token = per_token + beta * (k3 * ratio if kl_ratio else k3)
    per_token = per_token.expand_as(mask)  # a sequence-level ratio gives one column: the same loss on every token
    return aggregate_token_loss(per_token, mask, loss_type, max_completion_length, gradient_accumulation_steps,
                                dapo_tokens)


#: The aggregation itself is the library's torch-free :func:`reinforce_edu.loss_aggregation.aggregate_token_losses`
#: (written once for tensors and numpy arrays; the graded exercise ex18 uses its numpy form), under the name this
#: module has always given it.
aggregate_token_loss = aggregate_token_losses


def perturb(model, scale: float, seed: int):
    """A copy of ``model`` with Gaussian noise of standard deviation ``scale`` added to its trainable weights."""
    other = copy.deepcopy(model)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in trainable_parameters(other):
            p.add_(scale * torch.randn(p.shape, generator=generator, dtype=p.dtype))
    return other


@dataclass(frozen=True)
class CheckModels:
    """The three parameter values of one cross-check: reference, old (sampling) and current."""

    reference: object
    old: object
    current: object


def check_models(task: SequenceTask, seed: int = 0, old_noise: float = 0.3, step_noise: float = 0.05,
                 dtype=torch.float64) -> CheckModels:
    """Reference = :func:`make_model`; old = reference + noise; current = old + noise (so ratios leave the clip)."""
    reference = make_model(task, seed, dtype=dtype)
    old = perturb(reference, old_noise, seed + 1)
    return CheckModels(reference, old, perturb(old, step_noise, seed + 2))


def _rows(task, tokenizer, batch):
    prompts = [prompt_token_ids(tokenizer, task, p) for p in batch.prompt_rows]
    return prompts, [list(c) for c in batch.completions]


@dataclass(frozen=True)
class CheckSettings:
    """The TRL settings of one cross-check (each is passed to ``GRPOConfig`` explicitly).

    ``steps_per_generation > 1`` makes the fixed batch a *generation* batch of that many micro-batches (TRL
    generates once and trains on the micro-batches in turn); the loss is compared on micro-batch ``part``.
    """

    loss_type: str
    scale_rewards: str
    num_iterations: int = 1
    beta: float = 0.04
    epsilon: float = 0.2
    kl_ratio: bool = True
    importance_sampling_level: str = "token"
    steps_per_generation: int = 1
    part: int = 0

    def __post_init__(self) -> None:
        check_choice(self.loss_type, "loss_type", LOSS_TYPES)
        check_choice(self.scale_rewards, "scale_rewards", SCALE_REWARDS)
        check_choice(self.importance_sampling_level, "importance_sampling_level", IMPORTANCE_SAMPLING_LEVELS)
        check_positive_int(self.num_iterations, "num_iterations")
        check_positive_int(self.steps_per_generation, "steps_per_generation")
        if not 0 <= self.part < self.steps_per_generation:
            raise ValueError(f"part must be in [0, steps_per_generation = {self.steps_per_generation}), "
                             f"got {self.part}")


def _micro_batch(batch: FixedBatch, settings: CheckSettings) -> slice:
    size, rest = divmod(len(batch.completions), settings.steps_per_generation)
    if rest:
        raise ValueError(f"a generation batch of {len(batch.completions)} answers does not split into "
                         f"steps_per_generation = {settings.steps_per_generation} equal micro-batches")
    return slice(settings.part * size, (settings.part + 1) * size)


def library_loss_on_batch(models: CheckModels, tokenizer, task: SequenceTask, batch: FixedBatch,
                          settings: CheckSettings):
    """The library's loss on the batch at ``models.current`` (old = current when ``num_iterations == 1``).

    The advantages come from the whole (generation) batch; the loss is that of micro-batch ``settings.part``,
    with ``dapo``'s divisor from the whole generation batch's tokens (:func:`library_loss`).
    """
    prompts, completions = _rows(task, tokenizer, batch)
    rows = _micro_batch(batch, settings)
    pad = tokenizer.pad_token_id
    logps, mask = sequence_log_probs(models.current, prompts[rows], completions[rows], pad)
    with torch.no_grad():
        if settings.num_iterations == 1 and settings.part == 0:  # the step right after the generation: ratio 1
            old = logps.detach()
        else:
            old = sequence_log_probs(models.old, prompts[rows], completions[rows], pad)[0]
        ref = sequence_log_probs(models.reference, prompts[rows], completions[rows], pad)[0]
    advantages = batch_advantages(batch_rewards(task, batch), batch.group_size, settings.scale_rewards)[rows]
    generation_tokens = sum(len(c) for c in completions)
    # One process, gradient_accumulation_steps = 1: dapo divides by max(n, 1) / steps_per_generation.
    return library_loss(logps, old, ref, mask, advantages, settings.loss_type, settings.beta, settings.epsilon,
                        settings.epsilon, task.max_length, settings.kl_ratio,
                        dapo_tokens=dapo_divisor(generation_tokens, settings.steps_per_generation),
                        importance_sampling_level=settings.importance_sampling_level)


def trl_loss_on_batch(models: CheckModels, tokenizer, task: SequenceTask, batch: FixedBatch,
                      settings: CheckSettings):
    """TRL's loss on the batch: ``GRPOTrainer`` scores the completions (rewards, advantages, old log-probs at
    ``models.old``, reference log-probs from ``models.reference``) and ``compute_loss`` runs at ``models.current``.

    The completions enter through TRL's ``rollout_func`` hook; the trainer's model is a copy of ``models.old``
    whose weights are set to ``models.current`` between scoring and the loss (as after one optimizer step).  With
    ``steps_per_generation > 1`` TRL scores the whole generation batch and the loss is computed on the rows of
    micro-batch ``settings.part`` (TRL's training loop cuts the generation batch into such micro-batches).
    Returns ``(loss, model, args)`` with the gradient left in the model's ``.grad``.
    """
    prompts, completions = _rows(task, tokenizer, batch)

    def rollout(prompt_texts, trainer):
        return {"prompt_ids": prompts, "completion_ids": completions, "logprobs": None}

    later_step = settings.num_iterations > 1 or settings.part > 0  # the model has moved since the generation
    model = copy.deepcopy(models.old if later_step else models.current)
    micro = len(batch.prompt_rows) // settings.steps_per_generation
    with tempfile.TemporaryDirectory() as directory:
        if settings.beta != 0.0:
            save_reference(models.reference, os.path.join(directory, "reference"))
            model.config._name_or_path = models.reference.config._name_or_path
        # The generation batch holds every row; each micro-batch (one process) holds `micro` of them.
        args = grpo_config(task, directory, loss_type=settings.loss_type, scale_rewards=settings.scale_rewards,
                           group_size=batch.group_size, prompts_per_step=len(batch.prompt_rows) // batch.group_size,
                           beta=settings.beta, num_iterations=settings.num_iterations, epsilon=settings.epsilon,
                           kl_ratio=settings.kl_ratio, importance_sampling_level=settings.importance_sampling_level,
                           steps_per_generation=settings.steps_per_generation, per_device_train_batch_size=micro,
                           steps=1)
        if micro % batch.group_size:
            raise ValueError(f"a micro-batch of {micro} answers does not hold whole groups of {batch.group_size}")
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*rollout_func.*")  # TRL calls the hook experimental
            trainer = make_trainer(model, tokenizer, task, args, rollout_func=rollout)
        if settings.beta != 0.0:
            trainer.ref_model.to(models.reference.dtype)
        model.train()
        rows = [{"prompt": task.prompts[p].text, "prompt_id": p} for p in batch.prompt_rows]
        inputs = trainer._generate_and_score_completions(rows)
        if later_step:
            if "old_per_token_logps" not in inputs or inputs["old_per_token_logps"] is None:
                raise RuntimeError("TRL did not keep old log-probabilities for a later step on the generation batch")
            model.load_state_dict(models.current.state_dict())
        part = _micro_batch(batch, settings)
        # The micro-batch's rows of every per-answer tensor; scalars (num_items_in_batch) stay whole.
        inputs = {key: value[part] if isinstance(value, (torch.Tensor, list)) and getattr(value, "ndim", 1) > 0
                  else value for key, value in inputs.items()}
        model.zero_grad()
        trainer.current_gradient_accumulation_steps = args.gradient_accumulation_steps  # as its training loop does
        loss = trainer.compute_loss(model, inputs)
        loss.backward()
    return loss.detach(), model, args


@dataclass(frozen=True)
class CrossCheck:
    """TRL's loss and the library's on one batch, and their largest differences (loss, any gradient entry)."""

    settings: CheckSettings
    trl_loss: float
    library_loss: float
    loss_difference: float
    gradient_difference: float
    gradient_norm: float
    clipped_fraction: float
    trl_settings: dict

    def as_row(self) -> dict:
        s = self.settings
        return {"loss_type": s.loss_type, "scale_rewards": s.scale_rewards, "num_iterations": s.num_iterations,
                "beta": s.beta, "use_bias_correction_kl": s.kl_ratio,
                "importance_sampling_level": s.importance_sampling_level,
                "steps_per_generation": s.steps_per_generation, "micro-batch": s.part, "TRL loss": self.trl_loss,
                "library loss": self.library_loss, "|loss diff|": self.loss_difference,
                "max |grad diff|": self.gradient_difference, "|grad|": self.gradient_norm,
                "clipped tokens": self.clipped_fraction, "group size": self.trl_settings["num_generations"],
                "batch size": self.trl_settings["per_device_train_batch_size"],
                "TRL loss dtype": self.trl_settings["loss dtype"]}


def _flat_grad(model) -> torch.Tensor:
    return torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1)
                      for p in trainable_parameters(model)])


def _clipped_fraction(models, tokenizer, task, batch, settings: CheckSettings):
    if settings.num_iterations == 1 and settings.part == 0:
        return 0.0
    prompts, completions = _rows(task, tokenizer, batch)
    rows = _micro_batch(batch, settings)
    with torch.no_grad():
        now, mask = sequence_log_probs(models.current, prompts[rows], completions[rows], tokenizer.pad_token_id)
        old, _ = sequence_log_probs(models.old, prompts[rows], completions[rows], tokenizer.pad_token_id)
    ratio = torch.exp(now - old)
    if settings.importance_sampling_level == "sequence":
        ratio = torch.exp(((now - old) * mask).sum(-1, keepdim=True) / mask.sum(-1, keepdim=True)).expand_as(now)
    outside = ((ratio < 1 - settings.epsilon) | (ratio > 1 + settings.epsilon)) & mask.bool()
    return float(outside.sum() / mask.sum())


def cross_check(task: SequenceTask, loss_type: str, scale_rewards: str, num_iterations: int = 1, beta: float = 0.04,
                batch: FixedBatch | None = None, models: CheckModels | None = None, tokenizer=None,
                epsilon: float = 0.2, **options) -> CrossCheck:
    """TRL's loss and gradient against :func:`library_loss` on one fixed batch (float64 models).

    ``options`` are the other fields of :class:`CheckSettings` (``kl_ratio``, ``importance_sampling_level``,
    ``steps_per_generation``, ``part``).
    """
    settings = CheckSettings(loss_type, scale_rewards, num_iterations, beta, epsilon, **options)
    tokenizer = make_tokenizer(task) if tokenizer is None else tokenizer
    batch = fixed_batch(task) if batch is None else batch
    models = check_models(task) if models is None else models
    mine_model = copy.deepcopy(models.current)
    mine_models = CheckModels(models.reference, models.old, mine_model)
    mine = library_loss_on_batch(mine_models, tokenizer, task, batch, settings)
    mine_model.zero_grad()
    mine.backward()
    mine = mine.detach()
    theirs, trl_model, args = trl_loss_on_batch(models, tokenizer, task, batch, settings)
    g_mine, g_trl = _flat_grad(mine_model), _flat_grad(trl_model)
    ran = {"num_generations": args.num_generations, "per_device_train_batch_size": args.per_device_train_batch_size,
           "steps_per_generation": args.steps_per_generation, "use_bias_correction_kl": args.use_bias_correction_kl,
           "loss dtype": str(theirs.dtype).replace("torch.", ""), "model dtype": str(models.current.dtype)}
    return CrossCheck(settings, float(theirs), float(mine), abs(float(theirs) - float(mine)),
                      float((g_trl - g_mine).abs().max()), float(g_mine.norm()),
                      _clipped_fraction(models, tokenizer, task, batch, settings), ran)


def cross_check_table(task: SequenceTask | None = None, beta: float = 0.04, num_iterations=(1, 2),
                      loss_types=LOSS_TYPES, scale_rewards=SCALE_REWARDS, group_size: int = 4,
                      seed: int = 0) -> list[dict]:
    """:func:`cross_check` for every ``loss_type`` x ``scale_rewards`` x ``num_iterations`` on ONE fixed batch."""
    task = _default_task() if task is None else task
    tokenizer, batch, models = make_tokenizer(task), fixed_batch(task, group_size, seed), check_models(task, seed)
    return [cross_check(task, lt, sr, n, beta, batch, models, tokenizer).as_row()
            for lt in loss_types for sr in scale_rewards for n in num_iterations]


def special_cases_table(task: SequenceTask | None = None, group_size: int = 4, seed: int = 0) -> list[dict]:
    """:func:`cross_check` rows of the settings chapter 16 discusses beyond the main table.

    * the k3 term without the ratio (``use_bias_correction_kl=False``), against the library with ``kl_ratio=False``;
    * TRL's sequence-level ratio (``importance_sampling_level="sequence"``, ``beta = 0``), against the geometric mean;
    * one generation batch of two micro-batches (``steps_per_generation = 2``), micro-batch 0 and micro-batch 1
      (a later optimizer step on the same generation: ratios differ from 1 with ``num_iterations = 1``), for
      ``bnpo`` and ``dapo``, on :func:`uneven_batch` (micro-batches with different numbers of tokens).
    """
    task = _default_task() if task is None else task
    tokenizer, batch, models = make_tokenizer(task), fixed_batch(task, group_size, seed), check_models(task, seed)
    split = uneven_batch(task, group_size)
    cases = [(batch, dict(loss_type="grpo", scale_rewards="group", num_iterations=2, kl_ratio=False)),
             (batch, dict(loss_type="grpo", scale_rewards="group", num_iterations=2, beta=0.0,
                          importance_sampling_level="sequence"))]
    cases += [(split, dict(loss_type=lt, scale_rewards="none", steps_per_generation=2, part=part))
              for lt in ("bnpo", "dapo") for part in (0, 1)]
    rows = []
    for case_batch, case in cases:
        case = {"beta": 0.04, **case}
        rows.append(cross_check(task, batch=case_batch, models=models, tokenizer=tokenizer, **case).as_row())
    return rows


def _default_task() -> SequenceTask:
    return two_prompt_task()


# --------------------------------------------------------------------- "this book's estimator is TRL's X"
def book_update_on_batch(model, tokenizer, task: SequenceTask, batch: FixedBatch, estimator: str) -> torch.Tensor:
    r"""The book's group update :math:`u = \frac{1}{B}\sum_i A_i w_i \nabla \log \pi_\theta(o_i)` on the batch
    (equation ``eq-group-update``; groups as in :func:`reinforce_edu.group_estimators.group_advantages`)."""
    spec = get_estimator(estimator)
    prompts, completions = _rows(task, tokenizer, batch)
    logps, mask = sequence_log_probs(model, prompts, completions, tokenizer.pad_token_id)
    rewards = batch_rewards(task, batch).reshape(-1, batch.group_size)
    advantages = group_advantages(rewards, spec).ravel()
    lengths = mask.sum(-1).double().numpy()
    weights = 1.0 / lengths if spec.normalize_length else np.ones_like(lengths)
    coefficients = torch.as_tensor(advantages * weights / len(lengths), dtype=logps.dtype)
    params = trainable_parameters(model)
    grads = torch.autograd.grad((coefficients * logps.sum(-1)).sum(), params)
    return torch.cat([g.reshape(-1) for g in grads])


def estimator_table(task: SequenceTask | None = None, group_size: int = 4, n_batches: int = 2,
                    tolerance: float = 1e-6, loss_types=LOSS_TYPES, scale_rewards=SCALE_REWARDS) -> list[dict]:
    r"""Rows "this book's estimator is TRL's setting X", decided on ``n_batches`` fixed batches whose numbers of
    tokens differ (:func:`distinct_length_batches`).

    For each TRL setting (on-policy, ``num_iterations=1``, ``beta=0``), TRL's update :math:`-\nabla` loss is
    compared with every estimator of :data:`reinforce_edu.group_estimators.ESTIMATORS` on each batch: the best
    scale :math:`c` and the relative residual :math:`\|g - c u\| / \|g\|`.  An estimator matches when the residual
    is below ``tolerance`` on every batch; ``constant scale`` says whether :math:`c` is the same on all of them
    (a fixed rescaling, e.g. :math:`1/L_{\max}`) or depends on the batch (e.g. one over its number of tokens).
    """
    task = _default_task() if task is None else task
    tokenizer = make_tokenizer(task)
    models = check_models(task)
    batches = distinct_length_batches(task, group_size, n_batches)
    book = {name: [book_update_on_batch(models.current, tokenizer, task, b, name) for b in batches]
            for name in ESTIMATORS}
    rows = []
    for loss_type in loss_types:
        for scale in scale_rewards:
            trl_updates = []
            for b in batches:
                settings = CheckSettings(loss_type, scale, 1, 0.0)
                _, trl_model, _ = trl_loss_on_batch(models, tokenizer, task, b, settings)
                trl_updates.append(-_flat_grad(trl_model))
            match, scales = None, [float("nan")] * len(batches)
            for name, updates in book.items():
                cs = [float(g @ u / (u @ u)) for g, u in zip(trl_updates, updates)]
                residuals = [float((g - c * u).norm() / g.norm()) for g, u, c in zip(trl_updates, updates, cs)]
                if max(residuals) < tolerance:
                    match, scales = name, cs
                    break
            row = {"loss_type": loss_type, "scale_rewards": scale, "book estimator": match}
            row.update({f"scale (batch {k + 1})": c for k, c in enumerate(scales)})
            row["constant scale"] = bool(match) and max(scales) - min(scales) <= tolerance * abs(scales[0])
            rows.append(row)
    return rows


