"""Reference solution of exercises/ex14_grpo_advantage.py (teachers only: see exercises/README.md)."""

import numpy as np


def grpo_advantages(rewards):
    rewards = np.asarray(rewards, dtype=float)
    centred = rewards - rewards.mean()  # compare each answer with the group
    spread = rewards.std(ddof=1)  # the sample standard deviation of the group
    return centred / (spread + 1e-4)
