"""Reference solution of exercises/ex06_q_and_v.py (teachers only: see exercises/README.md)."""

import numpy as np


def q_from_v(mdp, values):
    action_values = np.zeros((mdp.n_states, mdp.n_actions))
    for s in range(mdp.n_states):
        if mdp.terminal[s]:
            continue  # terminal rows stay 0
        for a in range(mdp.n_actions):  # sum over s' of P(s'|s,a) [R(s,a,s') + gamma V(s')]
            action_values[s, a] = mdp.transitions[s, a] @ (mdp.rewards[s, a] + mdp.gamma * values)
    return action_values


def v_from_q(policy, action_values):
    policy = np.asarray(policy, dtype=float)
    action_values = np.asarray(action_values, dtype=float)
    return (policy * action_values).sum(axis=1)  # V(s) = sum_a pi(a|s) Q(s, a)
