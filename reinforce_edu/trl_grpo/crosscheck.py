"""The library's formula for TRL's loss (:func:`library_loss`), checked against TRL's own on fixed batches.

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
from ..sequences import SequenceTask, two_prompt_task
from ..validation import check_choice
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


def library_loss(logps, old_logps, ref_logps, mask, advantages, loss_type: str, beta: float = 0.0,
                 epsilon_low: float = 0.2, epsilon_high: float = 0.2, max_completion_length: int | None = None,
                 kl_ratio: bool = True, gradient_accumulation_steps: int = 1, dapo_tokens: float | None = None):
    r"""The clipped-ratio loss with the k3 KL term and ``loss_type``'s averaging (module docstring), a tensor.

    ``logps``, ``old_logps``, ``ref_logps`` and ``mask`` have shape (B, T); ``advantages`` shape (B,).
    ``kl_ratio`` multiplies the k3 term by the (unclipped) ratio :math:`\rho_{i,t}`, as TRL's
    ``use_bias_correction_kl`` (on by default in TRL 1.x): the answers were drawn from the old model, so this
    makes the KL term an importance-weighted estimate of the KL of the current one.  As in TRL, ``grpo``, ``bnpo``
    and ``dr_grpo`` are divided by ``gradient_accumulation_steps``; ``dapo`` divides the token sum by
    ``dapo_tokens`` (TRL: the generation batch's tokens x accumulation steps / steps per generation / processes),
    by default this batch's number of tokens, where it equals ``bnpo``.
    """
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    mask = mask.to(logps.dtype)
    advantages = torch.as_tensor(advantages, dtype=logps.dtype)[:, None]
    ratio = torch.exp(logps - old_logps)
    clipped = torch.clamp(ratio, 1 - epsilon_low, 1 + epsilon_high)
    per_token = -torch.min(ratio * advantages, clipped * advantages)
    if beta != 0.0:
        k3 = torch.exp(ref_logps - logps) - (ref_logps - logps) - 1
        per_token = per_token + beta * (k3 * ratio if kl_ratio else k3)
    if loss_type == "dapo":
        tokens = mask.sum().clamp(min=1.0) if dapo_tokens is None else max(float(dapo_tokens), 1.0)
        return (per_token * mask).sum() / tokens
    if loss_type == "grpo":
        loss = ((per_token * mask).sum(-1) / mask.sum(-1).clamp(min=1.0)).mean()
    elif loss_type == "bnpo":
        loss = (per_token * mask).sum() / mask.sum().clamp(min=1.0)
    else:
        loss = (per_token * mask).sum() / (logps.shape[0] * max_completion_length)
    return loss / gradient_accumulation_steps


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


def library_loss_on_batch(models: CheckModels, tokenizer, task: SequenceTask, batch: FixedBatch, loss_type: str,
                          scale_rewards: str, num_iterations: int, beta: float, epsilon: float = 0.2):
    """The library's loss on the batch at ``models.current`` (old = current when ``num_iterations == 1``)."""
    prompts, completions = _rows(task, tokenizer, batch)
    pad = tokenizer.pad_token_id
    logps, mask = sequence_log_probs(models.current, prompts, completions, pad)
    with torch.no_grad():
        old = logps.detach() if num_iterations == 1 else sequence_log_probs(models.old, prompts, completions, pad)[0]
        ref = sequence_log_probs(models.reference, prompts, completions, pad)[0]
    advantages = batch_advantages(batch_rewards(task, batch), batch.group_size, scale_rewards)
    return library_loss(logps, old, ref, mask, advantages, loss_type, beta, epsilon, epsilon, task.max_length)


def trl_loss_on_batch(models: CheckModels, tokenizer, task: SequenceTask, batch: FixedBatch, loss_type: str,
                      scale_rewards: str, num_iterations: int, beta: float, epsilon: float = 0.2):
    """TRL's loss on the batch: ``GRPOTrainer`` scores the completions (rewards, advantages, old log-probs at
    ``models.old``, reference log-probs from ``models.reference``) and ``compute_loss`` runs at ``models.current``.

    The completions enter through TRL's ``rollout_func`` hook; the trainer's model is a copy of ``models.old``
    whose weights are set to ``models.current`` between scoring and the loss (as after one optimizer step).
    Returns ``(loss, model)`` with the gradient left in the model's ``.grad``.
    """
    prompts, completions = _rows(task, tokenizer, batch)

    def rollout(prompt_texts, trainer):
        return {"prompt_ids": prompts, "completion_ids": completions, "logprobs": None}

    model = copy.deepcopy(models.old if num_iterations > 1 else models.current)
    with tempfile.TemporaryDirectory() as directory:
        if beta != 0.0:
            save_reference(models.reference, os.path.join(directory, "reference"))
            model.config._name_or_path = models.reference.config._name_or_path
        args = grpo_config(task, directory, loss_type=loss_type, scale_rewards=scale_rewards,
                           group_size=batch.group_size, prompts_per_step=len(batch.prompt_rows) // batch.group_size,
                           beta=beta, num_iterations=num_iterations, epsilon=epsilon, steps=1)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*rollout_func.*")  # TRL calls the hook experimental
            trainer = make_trainer(model, tokenizer, task, args, rollout_func=rollout)
        if beta != 0.0:
            trainer.ref_model.to(models.reference.dtype)
        model.train()
        rows = [{"prompt": task.prompts[p].text, "prompt_id": p} for p in batch.prompt_rows]
        inputs = trainer._generate_and_score_completions(rows)
        if num_iterations > 1:
            if "old_per_token_logps" not in inputs:
                raise RuntimeError("TRL did not keep old log-probabilities for num_iterations > 1")
            model.load_state_dict(models.current.state_dict())
        model.zero_grad()
        trainer.current_gradient_accumulation_steps = args.gradient_accumulation_steps  # as its training loop does
        loss = trainer.compute_loss(model, inputs)
        loss.backward()
    return loss.detach(), model


@dataclass(frozen=True)
class CrossCheck:
    """TRL's loss and the library's on one batch, and their largest differences (loss, any gradient entry)."""

    loss_type: str
    scale_rewards: str
    num_iterations: int
    beta: float
    trl_loss: float
    library_loss: float
    loss_difference: float
    gradient_difference: float
    gradient_norm: float
    clipped_fraction: float

    def as_row(self) -> dict:
        return {"loss_type": self.loss_type, "scale_rewards": self.scale_rewards,
                "num_iterations": self.num_iterations, "beta": self.beta, "TRL loss": self.trl_loss,
                "library loss": self.library_loss, "|loss diff|": self.loss_difference,
                "max |grad diff|": self.gradient_difference, "|grad|": self.gradient_norm,
                "clipped tokens": self.clipped_fraction}


def _flat_grad(model) -> torch.Tensor:
    return torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1)
                      for p in trainable_parameters(model)])


def _clipped_fraction(models, tokenizer, task, batch, num_iterations, epsilon):
    if num_iterations == 1:
        return 0.0
    prompts, completions = _rows(task, tokenizer, batch)
    with torch.no_grad():
        now, mask = sequence_log_probs(models.current, prompts, completions, tokenizer.pad_token_id)
        old, _ = sequence_log_probs(models.old, prompts, completions, tokenizer.pad_token_id)
    ratio = torch.exp(now - old)
    outside = ((ratio < 1 - epsilon) | (ratio > 1 + epsilon)) & mask.bool()
    return float(outside.sum() / mask.sum())


def cross_check(task: SequenceTask, loss_type: str, scale_rewards: str, num_iterations: int = 1, beta: float = 0.04,
                batch: FixedBatch | None = None, models: CheckModels | None = None, tokenizer=None,
                epsilon: float = 0.2) -> CrossCheck:
    """TRL's loss and gradient against :func:`library_loss` on one fixed batch (float64 models)."""
    tokenizer = make_tokenizer(task) if tokenizer is None else tokenizer
    batch = fixed_batch(task) if batch is None else batch
    models = check_models(task) if models is None else models
    mine_model = copy.deepcopy(models.current)
    mine_models = CheckModels(models.reference, models.old, mine_model)
    mine = library_loss_on_batch(mine_models, tokenizer, task, batch, loss_type, scale_rewards, num_iterations, beta,
                                 epsilon)
    mine_model.zero_grad()
    mine.backward()
    mine = mine.detach()
    theirs, trl_model = trl_loss_on_batch(models, tokenizer, task, batch, loss_type, scale_rewards, num_iterations,
                                          beta, epsilon)
    g_mine, g_trl = _flat_grad(mine_model), _flat_grad(trl_model)
    return CrossCheck(loss_type, scale_rewards, num_iterations, beta, float(theirs), float(mine),
                      abs(float(theirs) - float(mine)), float((g_trl - g_mine).abs().max()),
                      float(g_mine.norm()), _clipped_fraction(models, tokenizer, task, batch, num_iterations, epsilon))


def cross_check_table(task: SequenceTask | None = None, beta: float = 0.04, num_iterations=(1, 2),
                      loss_types=LOSS_TYPES, scale_rewards=SCALE_REWARDS, group_size: int = 4,
                      seed: int = 0) -> list[dict]:
    """:func:`cross_check` for every ``loss_type`` x ``scale_rewards`` x ``num_iterations`` on ONE fixed batch."""
    task = _default_task() if task is None else task
    tokenizer, batch, models = make_tokenizer(task), fixed_batch(task, group_size, seed), check_models(task, seed)
    return [cross_check(task, lt, sr, n, beta, batch, models, tokenizer).as_row()
            for lt in loss_types for sr in scale_rewards for n in num_iterations]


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
                _, trl_model = trl_loss_on_batch(models, tokenizer, task, b, loss_type, scale, 1, 0.0)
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


