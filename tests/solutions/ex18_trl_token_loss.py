"""Reference solution of exercises/ex18_trl_token_loss.py (teachers only: see exercises/README.md)."""

import numpy as np


def trl_token_loss(per_token_loss, mask, loss_type, max_completion_length, generation_tokens=None,
                   steps_per_generation=1):
    mask = np.asarray(mask, dtype=float)
    losses = np.where(mask > 0, per_token_loss, 0.0)  # the padding never enters a sum
    lengths = mask.sum(axis=1)  # |o_i|
    total = losses.sum()
    if loss_type == "grpo":  # each answer's mean, then the mean over the B answers (an empty one counts as 0)
        return float((losses.sum(axis=1) / np.maximum(lengths, 1.0)).mean())
    if loss_type == "bnpo":  # the mean over the micro-batch's tokens
        return float(total / max(lengths.sum(), 1.0))
    if loss_type == "dr_grpo":  # a constant divisor: B times the longest possible answer
        return float(total / (len(lengths) * max_completion_length))
    if generation_tokens is None:  # dapo: this micro-batch is the whole generation batch
        generation_tokens = lengths.sum()
    return float(total / (max(generation_tokens, 1) / steps_per_generation))
