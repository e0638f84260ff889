"""Reference solution of exercises/ex02_returns.py (teachers only: see exercises/README.md)."""


def discounted_returns(rewards, gamma):
    returns = [0.0] * len(rewards)
    running = 0.0  # G_T = 0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running  # G_t = r_t + gamma G_{t+1}
        returns[t] = float(running)
    return returns
