"""Reference solution of exercises/ex17_optimal_baseline.py (teachers only: see exercises/README.md)."""

import numpy as np


def optimal_baseline(logits, rewards):
    z = np.asarray(logits, dtype=float)
    rewards = np.asarray(rewards, dtype=float)
    e = np.exp(z - z.max())
    probs = e / e.sum()
    numerator = denominator = 0.0
    for a in range(len(probs)):
        score = -probs.copy()
        score[a] += 1.0  # grad log pi(a) = onehot(a) - pi
        weight = probs[a] * (score @ score)  # pi(a) |grad log pi(a)|^2
        numerator += weight * rewards[a]
        denominator += weight
    return float(numerator / denominator)
