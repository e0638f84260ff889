"""Reference solution of exercises/ex08_single_trajectory_objective.py (teachers only: see exercises/README.md)."""


def trajectory_objective(rewards, log_probs, gamma):
    returns = [0.0] * len(rewards)
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        returns[t] = running
    total = 0.0
    for t in range(len(rewards)):
        total += returns[t] * log_probs[t]  # G_t log pi(a_t | s_t)
    return total
