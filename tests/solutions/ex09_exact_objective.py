"""Reference solution of exercises/ex09_exact_objective.py (teachers only: see exercises/README.md)."""


def exact_expected_return(mdp, policy, horizon):
    total = 0.0

    def extend(state, steps, probability, discounted_return, discount):
        nonlocal total
        if mdp.terminal[state] or steps == horizon:
            total += probability * discounted_return  # one finished trajectory: P(tau) G_0(tau)
            return
        for a in range(mdp.n_actions):
            if policy[state][a] == 0:
                continue
            for s_next in range(mdp.n_states):
                p = mdp.transitions[state, a, s_next]
                if p == 0:
                    continue
                reward = mdp.rewards[state, a, s_next]
                extend(s_next, steps + 1, probability * policy[state][a] * p,
                       discounted_return + discount * reward, discount * mdp.gamma)

    for s0 in range(mdp.n_states):
        if mdp.initial[s0] > 0:
            extend(s0, 0, mdp.initial[s0], 0.0, 1.0)
    return float(total)
