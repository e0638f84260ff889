"""Reference solution of exercises/ex05_value_iteration.py (teachers only: see exercises/README.md)."""

import numpy as np


def value_iteration(mdp, tol=1e-10):
    values = np.zeros(mdp.n_states)
    for _ in range(100_000):
        new = np.zeros(mdp.n_states)
        for s in range(mdp.n_states):
            if mdp.terminal[s]:
                continue
            best = -np.inf
            for a in range(mdp.n_actions):
                q = 0.0
                for s_next in range(mdp.n_states):
                    p = mdp.transitions[s, a, s_next]
                    q += p * (mdp.rewards[s, a, s_next] + mdp.gamma * values[s_next])
                best = max(best, q)
            new[s] = best
        change = np.max(np.abs(new - values))
        values = new
        if change <= tol:
            break
    return values
