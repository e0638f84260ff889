"""Reference solution of exercises/ex15_dr_grpo_loss.py (teachers only: see exercises/README.md)."""

import numpy as np


def dr_grpo_loss(rewards, token_log_probs, mask, max_length):
    rewards = np.asarray(rewards, dtype=float)
    log_probs = np.asarray(token_log_probs, dtype=float)
    mask = np.asarray(mask, dtype=float)
    advantages = rewards - rewards.mean()  # compare each answer with the group; no std
    answer_log_probs = (log_probs * mask).sum(axis=1)  # log pi(o_i): the real tokens only
    total = (advantages * answer_log_probs).sum()
    return -total / (len(rewards) * max_length)  # one constant for every answer
