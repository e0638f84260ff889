"""Reference solution of exercises/ex12_reinforce_loss.py (teachers only: see exercises/README.md)."""

import numpy as np


def reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None):
    log_probs = np.asarray(log_probs, dtype=float)
    rewards = np.asarray(rewards, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    n_episodes = rewards.shape[0]
    total = 0.0
    for i in range(n_episodes):
        length = int(mask[i].sum())
        returns = np.zeros(length)
        running = 0.0
        for t in range(length - 1, -1, -1):
            running = rewards[i, t] + gamma * running
            returns[t] = running
        for t in range(length):
            psi = returns[t] if reward_to_go else returns[0]
            if baseline is not None:
                psi = psi - baseline[i][t]
            total += psi * log_probs[i, t]
    return -total / n_episodes
