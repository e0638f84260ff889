"""Reference solution of exercises/ex13_rloo_baseline.py (teachers only: see exercises/README.md)."""

import numpy as np


def rloo_advantages(rewards):
    rewards = np.asarray(rewards, dtype=float)
    size = len(rewards)
    advantages = np.zeros(size)
    for i in range(size):
        others = rewards.sum() - rewards[i]
        advantages[i] = rewards[i] - others / (size - 1)  # compare with the mean of the others
    return advantages
