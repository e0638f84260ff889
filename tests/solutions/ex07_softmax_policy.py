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
    return len(probs) - 1  # rounding: the total may be just below 1
