"""Reference solution of exercises/ex03_trajectory_probability.py (teachers only: see exercises/README.md)."""


def trajectory_probability(mdp, policy, trajectory):
    states, actions = trajectory.states, trajectory.actions
    probability = mdp.initial[states[0]]  # rho_0(s_0)
    for t in range(len(actions)):
        s, a, s_next = states[t], actions[t], states[t + 1]
        probability *= policy[s][a] * mdp.transitions[s, a, s_next]  # pi(a_t|s_t) P(s_{t+1}|s_t,a_t)
    return float(probability)
