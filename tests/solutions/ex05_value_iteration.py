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
                # sum over s' of P(s'|s,a) [R(s,a,s') + gamma V(s')]: one dot product
                q = mdp.transitions[s, a] @ (mdp.rewards[s, a] + mdp.gamma * values)
                best = max(best, q)
            new[s] = best
        change = np.max(np.abs(new - values))
        values = new
        if change <= tol:
            break
    return values
