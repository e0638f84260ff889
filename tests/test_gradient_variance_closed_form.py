"""The closed-form tabular-softmax gradient and the total surrogate gradient (reinforce_edu.gradient_variance),
checked against independent computations (chapters 12 and 14)."""

import numpy as np
import pytest

import reinforce_edu as rl
from reinforce_edu import gradient_variance
from reinforce_edu.occupancy import expected_visits


def _logits(world, seed):
    mdp = world.to_mdp()
    return np.random.default_rng(seed).normal(size=(mdp.n_states, mdp.n_actions))


@pytest.mark.parametrize("gamma", [1.0, 0.9])
@pytest.mark.parametrize("seed", [0, 1])
def test_closed_form_equals_autograd_through_the_dp(gamma, seed):
    world = rl.figure1_world(gamma=gamma)
    logits = _logits(world, seed)
    closed = gradient_variance.tabular_softmax_gradient(world, logits)
    assert np.allclose(closed, gradient_variance.exact_gradient(world, logits), atol=1e-10)


def test_discounted_visits_at_gamma_one_are_the_expected_visits():
    world = rl.figure1_world()
    logits = _logits(world, 2)

    assert np.allclose(
        gradient_variance.discounted_visits(world, logits), expected_visits(world, rl.softmax_policy(logits))
    )


def test_discounted_visits_sum_to_expected_discounted_episode_weight():
    # sum_s eta_gamma(s) = E[sum_{t<T} gamma^t], the expected return of a world paying 1 per step
    world = rl.figure1_world(gamma=0.9)
    mdp = world.to_mdp()
    logits = _logits(world, 3)
    per_step = np.where(mdp.terminal[:, None, None], 0.0, np.ones_like(mdp.rewards))  # 1 for every step taken
    ones = rl.TabularMDP(mdp.transitions, per_step, mdp.gamma, mdp.initial, mdp.terminal)
    assert np.isclose(
        gradient_variance.discounted_visits(world, logits).sum(), rl.expected_return(ones, rl.softmax_policy(logits))
    )


def test_total_surrogate_gradient_matches_finite_differences():
    world = rl.figure1_world()
    mdp = world.to_mdp()
    logits = _logits(world, 4)
    total = gradient_variance.total_surrogate_gradient(world, logits)
    step = 1e-6
    for s, a in [(0, 0), (5, 2), (9, 1)]:
        up, down = logits.copy(), logits.copy()
        up[s, a] += step
        down[s, a] -= step
        numeric = (
            rl.surrogate_objective(mdp, rl.softmax_policy(up)) - rl.surrogate_objective(mdp, rl.softmax_policy(down))
        ) / (2 * step)
        assert abs(total[s, a] - numeric) < 1e-5 * max(1.0, abs(numeric))


def test_bad_logits_are_refused_with_the_shape():
    world = rl.figure1_world()
    with pytest.raises(ValueError, match="logits must have shape"):
        gradient_variance.tabular_softmax_gradient(world, np.zeros((3, 4)))
    with pytest.raises(ValueError, match="logits must have shape"):
        gradient_variance.total_surrogate_gradient(world, np.zeros((3, 4)))
