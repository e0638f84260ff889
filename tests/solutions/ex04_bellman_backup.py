"""Reference solution of exercises/ex04_bellman_backup.py (teachers only: see exercises/README.md)."""


def bellman_backup(mdp, values, state, action):
    total = 0.0
    for s_next in range(mdp.n_states):
        p = mdp.transitions[state, action, s_next]
        if p > 0:
            total += p * (mdp.rewards[state, action, s_next] + mdp.gamma * values[s_next])
    return float(total)
