"""Reference solution of exercises/ex07_softmax_policy.py (teachers only: see exercises/README.md)."""

import numpy as np


def softmax(logits):
    z = np.asarray(logits, dtype=float)
    e = np.exp(z - z.max())  # subtracting the max changes nothing but avoids overflow
    return e / e.sum()


def sample_action(probs, u):
    cumulative = 0.0
    for action, p in enumerate(probs):
        cumulative += p
        if u < cumulative:
            return action
    # rounding left the total at or below u (it may be just below 1): the last action that can happen
    return max(action for action, p in enumerate(probs) if p > 0)
