"""Reference solution of exercises/ex20_clipped_group_update.py (teachers only: see exercises/README.md)."""

import itertools

import numpy as np


def softmax_rows(z):
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def expected_clipped_update(logits, old_logits, rewards, group_size, clip_epsilon):
    pi, pi_old = softmax_rows(np.asarray(logits, dtype=float)), softmax_rows(np.asarray(old_logits, dtype=float))
    v = rewards.shape[0]
    answers = [(a, b) for a in range(v) for b in range(v)]
    low, high = (-np.inf, np.inf) if clip_epsilon is None else (1 - clip_epsilon, 1 + clip_epsilon)
    update = np.zeros(pi.shape)
    for group in itertools.product(answers, repeat=group_size):  # every ordered group, drawn from pi_old
        probability = np.prod([pi_old[0, a] * pi_old[1 + a, b] for a, b in group])
        r = np.array([rewards[a, b] for a, b in group])
        advantages = r - (r.sum() - r) / (group_size - 1)  # RLOO: the mean of the other answers' rewards
        for (a, b), advantage in zip(group, advantages):
            for state, token in ((0, a), (1 + a, b)):  # the answer's two tokens and their prefixes
                rho = pi[state, token] / pi_old[state, token]
                # min(rho A, clip(rho) A) is the constant clip(rho) A where the clip binds: gradient 0 there
                if (advantage > 0 and rho > high) or (advantage < 0 and rho < low):
                    continue
                score = -pi[state]
                score[token] += 1  # grad of log softmax: onehot(token) - pi(.|state)
                update[state] += probability * advantage * rho * score / group_size
    return update
