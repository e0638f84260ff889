r"""How TRL's ``loss_type`` turns a micro-batch's token losses into one number, in numpy or torch.

A GRPO trainer computes one loss :math:`\ell_{i,t}` per completion token (chapter 16: the clipped surrogate plus
the KL term) in an array of shape (B, T): ``per_token_loss[i, t]`` is the loss of token ``t`` of answer ``i`` of a
*micro-batch* of B answers, padded to the longest one.  ``mask[i, t]`` is 1 on an answer's tokens and 0 on the
padding after it, so answer ``i`` has :math:`\lvert o_i\rvert = \sum_t m_{i,t}` tokens (possibly 0).  Each
``loss_type`` sums :math:`\ell` over the real tokens and divides by something else (Hugging Face TRL's
``GRPOTrainer.compute_loss``, read from TRL 1.14.2 and 1.20.0; :mod:`reinforce_edu.trl_grpo` checks it against
the installed TRL, loss and gradient):

==========  ===================================================================================
loss_type   loss of the micro-batch
==========  ===================================================================================
grpo        :math:`\frac1B \sum_i \frac{1}{\max(\lvert o_i\rvert, 1)} \sum_t m_{i,t}\ell_{i,t}`
bnpo        :math:`\sum_{i,t} m_{i,t}\ell_{i,t} / \max(\sum_i\lvert o_i\rvert, 1)`
dr_grpo     :math:`\sum_{i,t} m_{i,t}\ell_{i,t} / (B H)`, :math:`H` = ``max_completion_length``
dapo        :math:`\sum_{i,t} m_{i,t}\ell_{i,t} / \nu`, :math:`\nu = \max(n, 1)\, M / (S D)`
==========  ===================================================================================

An answer's token weighs :math:`1/(B\lvert o_i\rvert)` under ``grpo`` (a short answer's tokens weigh more), the same
for every token of the micro-batch under ``bnpo``, a constant under ``dr_grpo``, and the same for every token of
the generation batch under ``dapo``.

Here :math:`n` is the number of completion tokens of the whole *generation batch* (all its
micro-batches, on all processes), :math:`S` = ``steps_per_generation`` (the micro-batches one generation is cut
into), :math:`M` = ``gradient_accumulation_steps`` and :math:`D` the number of processes
(:func:`dapo_divisor`).  ``grpo``, ``bnpo`` and ``dr_grpo`` are also divided by :math:`M`.  An empty answer (a row
of zeros in the mask) adds nothing to the sum and still counts in :math:`B` (``grpo``, ``dr_grpo``); a micro-batch
with no token at all has loss 0.  ``bnpo`` and ``dapo`` agree while one generation batch is one micro-batch on one
process (:math:`S = M = D = 1`).

:func:`aggregate_token_losses` is written once for numpy arrays and torch tensors alike (with tensors the result is
a differentiable tensor: the trainer's loss; with numpy arrays a float: the graded exercise ex18), and imports no
torch.

Examples
--------
Two answers of one and three tokens, every token loss 1, :math:`H = 3`:

>>> import numpy as np
>>> mask = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
>>> [round(aggregate_token_losses(mask, mask, t, 3), 4) for t in LOSS_TYPES]
[1.0, 1.0, 0.6667, 1.0]
>>> dapo_divisor(generation_tokens=10, steps_per_generation=2)
5.0
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .arrays import as_numpy, is_tensor
from .validation import check_choice, check_non_negative_int, check_positive_int

#: The loss types of TRL's ``GRPOTrainer`` that the book explains and checks (TRL 1.x accepts more: cispo, sapo,
#: luspo, vespo).
LOSS_TYPES = ("grpo", "bnpo", "dr_grpo", "dapo")


def dapo_divisor(generation_tokens: int, steps_per_generation: int = 1, gradient_accumulation_steps: int = 1,
                 num_processes: int = 1) -> float:
    r"""``dapo``'s divisor :math:`\nu = \max(n, 1)\, M / (S D)`, as TRL computes it (chapter 17's letters).

    Parameters
    ----------
    generation_tokens : int >= 0
        :math:`n`, the completion tokens of the whole generation batch (every micro-batch, every
        process).  TRL clamps it at 1 *before* dividing, so that a generation batch without tokens does not divide
        by 0; a generation batch of one token cut into two micro-batches divides by 1/2.
    steps_per_generation : int >= 1
        :math:`S`, the micro-batches (optimizer steps, without accumulation) one generation serves.
    gradient_accumulation_steps : int >= 1
        :math:`M`.
    num_processes : int >= 1
        :math:`D`.

    Examples
    --------
    >>> dapo_divisor(0), dapo_divisor(1, steps_per_generation=2), dapo_divisor(12, 2, 2, 3)
    (1.0, 0.5, 4.0)
    """
    tokens = check_non_negative_int(generation_tokens, "generation_tokens")
    steps = check_positive_int(steps_per_generation, "steps_per_generation")
    accumulation = check_positive_int(gradient_accumulation_steps, "gradient_accumulation_steps")
    processes = check_positive_int(num_processes, "num_processes")
    return max(tokens, 1) * accumulation / (steps * processes)


def _at_least_one(counts):
    """``max(counts, 1)`` elementwise, for a numpy array or a tensor (TRL's ``clamp(min=1.0)``)."""
    return counts.clamp(min=1.0) if is_tensor(counts) else np.maximum(counts, 1.0)


def _checked(per_token_loss, mask):
    """The two arrays as floats of one kind (numpy float64, or tensors of the loss's dtype), shapes checked."""
    if is_tensor(per_token_loss):
        mask = mask.to(per_token_loss.dtype)
    else:
        per_token_loss = np.asarray(per_token_loss, dtype=np.float64)
        mask = np.asarray(mask, dtype=np.float64)
    if per_token_loss.ndim != 2:
        raise ValueError(f"per_token_loss must have shape (B, T), got shape {tuple(per_token_loss.shape)}")
    if tuple(mask.shape) != tuple(per_token_loss.shape):
        raise ValueError(f"mask must have the shape of per_token_loss {tuple(per_token_loss.shape)}, "
                         f"got {tuple(mask.shape)}")
    if per_token_loss.shape[0] == 0:
        raise ValueError("a micro-batch needs at least one answer (B >= 1), got B = 0")
    off = as_numpy((mask != 0) & (mask != 1))
    if off.any():
        i, t = (int(k) for k in np.argwhere(off)[0])
        raise ValueError(f"mask must hold 0 (padding) or 1 (a completion token); mask[{i}, {t}] = {float(mask[i, t])}")
    return per_token_loss, mask


def aggregate_token_losses(per_token_loss, mask, loss_type: str, max_completion_length: int | None = None,
                           gradient_accumulation_steps: int = 1, dapo_tokens: float | None = None) -> Any:
    r"""The loss of one micro-batch under ``loss_type``: the table of the module docstring.

    Parameters
    ----------
    per_token_loss : ndarray or tensor, shape (B, T), B >= 1
        :math:`\ell_{i,t}`; entries where ``mask`` is 0 are padding and are never read into the result (any finite
        number).
    mask : ndarray or tensor, shape (B, T)
        1 on the completion tokens, 0 on the padding.
    loss_type : {"grpo", "bnpo", "dr_grpo", "dapo"}
    max_completion_length : int, optional
        :math:`H`, the longest answer the sampler may write (needed by ``dr_grpo``; it may exceed T).
    gradient_accumulation_steps : int
        :math:`M`: ``grpo``, ``bnpo`` and ``dr_grpo`` are divided by it (``dapo``'s divisor already holds it).
    dapo_tokens : float, optional
        ``dapo``'s divisor :math:`\nu` (:func:`dapo_divisor`); by default ``max(mask.sum(), 1)``, the micro-batch's
        own tokens: one micro-batch is the whole generation batch.

    Returns
    -------
    float for numpy arrays; a 0-d tensor (differentiable in ``per_token_loss``) for tensors.
    """
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    accumulation = check_positive_int(gradient_accumulation_steps, "gradient_accumulation_steps")
    per_token_loss, mask = _checked(per_token_loss, mask)
    masked = per_token_loss * mask  # padding holds finite numbers: 0 * x = 0 keeps them out of every sum
    total = masked.sum()
    if loss_type == "dapo":
        if dapo_tokens is not None and not dapo_tokens > 0:
            raise ValueError(f"dapo_tokens must be positive (dapo_divisor clamps the tokens at 1), got {dapo_tokens}")
        divisor = _at_least_one(mask.sum()) if dapo_tokens is None else float(dapo_tokens)
        loss = total / divisor
    elif loss_type == "grpo":  # each answer's mean over its own tokens, then the mean over the B answers
        loss = (masked.sum(-1) / _at_least_one(mask.sum(-1))).mean() / accumulation
    elif loss_type == "bnpo":  # the mean over every token of the micro-batch
        loss = total / _at_least_one(mask.sum()) / accumulation
    else:  # dr_grpo: a constant divisor, B H
        if max_completion_length is None:
            raise ValueError("loss_type='dr_grpo' divides by max_completion_length: pass it")
        length = check_positive_int(max_completion_length, "max_completion_length")
        loss = total / (per_token_loss.shape[0] * length) / accumulation
    return loss if is_tensor(loss) else float(loss)


def trl_token_loss(per_token_loss, mask, loss_type: str, max_completion_length: int,
                   generation_tokens: int | None = None, steps_per_generation: int = 1) -> float:
    r"""TRL's loss of one micro-batch on one process without gradient accumulation (:math:`M = D = 1`).

    :func:`aggregate_token_losses` with ``dapo``'s divisor :math:`\max(n, 1) / S` from
    ``generation_tokens`` (:math:`n`; ``None``: the micro-batch's own tokens, the micro-batch being
    the whole generation batch) and ``steps_per_generation`` (:math:`S`).  The reference of the graded exercise
    ``exercises/ex18_trl_token_loss.py``.

    Examples
    --------
    The answers of the module's example, with the one-token answer's loss doubled:

    >>> import numpy as np
    >>> mask = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    >>> losses = mask * np.array([[2.0], [1.0]])
    >>> trl_token_loss(losses, mask, "grpo", 3), trl_token_loss(losses, mask, "dapo", 3, 10, 2)
    (1.5, 1.0)
    """
    steps = check_positive_int(steps_per_generation, "steps_per_generation")
    if generation_tokens is None:
        if steps != 1:
            raise ValueError(f"generation_tokens=None means the micro-batch is the whole generation batch, so "
                             f"steps_per_generation must be 1, got {steps}")
        generation_tokens = int(round(float(np.asarray(mask, dtype=np.float64).sum())))
    return aggregate_token_losses(per_token_loss, mask, loss_type, max_completion_length,
                                  dapo_tokens=dapo_divisor(generation_tokens, steps))
