"""Reference solution of exercises/ex11_log_softmax_gradient.py (teachers only: see exercises/README.md)."""

import numpy as np


def log_softmax_gradient(logits, action):
    z = np.asarray(logits, dtype=float)
    e = np.exp(z - z.max())
    probs = e / e.sum()
    gradient = -probs
    gradient[action] += 1.0  # onehot(a) - softmax(z)
    return gradient
