"""Deliberately broken implementations, to show that the property tests can fail.

Each one has the signature of the real implementation it imitates, so the
same ``check_*`` function of ``properties.py`` runs on both; the real one
passes (``test_properties*.py``), these are falsified
(``test_properties_catch_bugs.py``).

Each broken implementation, its bug, and what catches it:

:func:`returns_forgetting_gamma`
    ``G_t = r_t + G_{t+1}`` whatever gamma; caught by enumeration vs DP, and by Monte Carlo vs exact.
:func:`enumerate_dropping_slip`
    follows only the most likely next state; caught by "probabilities sum to 1", and by enumeration vs DP.
:func:`gradient_with_sign_flipped`
    returns the loss gradient, not ∇J; caught by the gradient estimate vs the exact gradient.
:func:`estimate_reusing_one_sample`
    samples once and copies it N times; caught by Monte Carlo vs exact, and by the 1/sqrt(N) rate.
"""

from __future__ import annotations

import numpy as np
from properties import reinforce_gradient

from reinforce_edu.mdp import as_mdp
from reinforce_edu.monte_carlo import estimate_expected_return
from reinforce_edu.returns import discounted_returns
from reinforce_edu.trajectories import Trajectory


def returns_forgetting_gamma(rewards, gamma: float = 1.0):
    """Returns computed backward but without the discount: ``G_t = r_t + G_{t+1}``."""
    return discounted_returns(rewards, 1.0)


def enumerate_dropping_slip(world, policy, horizon: int, limit: int = 1_000_000):
    """An enumerator that follows only the most likely next state of each move (the slip branches are dropped)."""
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    options = []
    for s in range(mdp.n_states):
        row = []
        for a in range(mdp.n_actions):
            if policy[s, a] > 0:
                s_next = int(np.argmax(mdp.transitions[s, a]))  # the intended move only
                row.append((a, s_next, policy[s, a] * mdp.transitions[s, a, s_next], float(mdp.rewards[s, a, s_next])))
        options.append(row)

    def extend(states, actions, rewards, probability):
        state = states[-1]
        if mdp.terminal[state] or len(actions) == horizon:
            terminated = bool(mdp.terminal[state])
            yield Trajectory(tuple(states), tuple(actions), tuple(rewards), terminated, not terminated), probability
            return
        for a, s_next, p, r in options[state]:
            yield from extend(states + [s_next], actions + [a], rewards + [r], probability * p)

    for s0 in np.flatnonzero(mdp.initial > 0):
        yield from extend([int(s0)], [], [], float(mdp.initial[s0]))


def gradient_with_sign_flipped(mdp, logits, n, seed, horizon, reward_to_go: bool = True, baseline=None) -> np.ndarray:
    """The REINFORCE estimate with the sign flipped (the gradient of the loss -J instead of J)."""
    return -reinforce_gradient(mdp, logits, n, seed, horizon, reward_to_go=reward_to_go, baseline=baseline)


def estimate_reusing_one_sample(mdp, policy, n, seed, horizon) -> float:
    """A Monte Carlo estimate of J that samples one trajectory and counts it ``n`` times."""
    one = estimate_expected_return(mdp, policy, 1, seed=seed, horizon=horizon).samples[0]
    return float(np.mean(np.full(n, one)))
