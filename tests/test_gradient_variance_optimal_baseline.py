"""The variance-optimal constant-per-state baseline ``gradient_variance.optimal_baseline`` (chapter 13)."""

import numpy as np
import pytest
from helpers import two_state_chain

import reinforce_edu as rl
from reinforce_edu import gradient_variance as gv
from reinforce_edu.gridworld import RIGHT, UP
from reinforce_edu.mdp import TabularMDP
from reinforce_edu.policies import softmax, softmax_policy
from reinforce_edu.values import policy_evaluation

H = 6


@pytest.fixture(scope="module")
def figure1():
    world = rl.figure1_world()
    logits = np.zeros((world.to_mdp().n_states, 4))
    logits[:, RIGHT], logits[:, UP] = 1.0, 0.5  # the policy of chapter 13
    return world, logits, gv.optimal_baseline(world, logits, H)


def _variance(world, logits, baseline, horizon=H):
    return gv.gradient_moments(world, logits, horizon, baseline=baseline).total_variance


def _bandit(rewards):
    # One live state (1), one step to the terminal 0; action a pays rewards[a].
    n = len(rewards)
    transitions = np.zeros((2, n, 2))
    transitions[:, :, 0] = 1.0
    reward_table = np.zeros((2, n, 2))
    reward_table[1, :, 0] = rewards
    return TabularMDP(transitions, reward_table, 1.0, [0.0, 1.0], [True, False])


def test_no_perturbation_of_the_optimal_baseline_lowers_the_exact_variance(figure1):
    world, logits, best = figure1
    at_best = _variance(world, logits, best)
    rng = np.random.default_rng(0)
    for _ in range(8):
        perturbed = best + rng.normal(scale=0.5, size=best.shape)
        assert _variance(world, logits, perturbed) >= at_best - 1e-9 * at_best
    # One state at a time, both directions.  Var(b* + d e_s) - Var(b*) = a_s d^2 + c_s d exactly (a_s = E|Y_s|^2,
    # c_s = 0 at the true optimum): a wrong b* (c_s != 0) that a step of +-1 shows (|c_s| > a_s + tol) is shown by
    # +-1e-2 as well whenever a_s > 100 tol, and on this world every a_s is 0 (a state the baseline cannot touch:
    # c_s = 0 too) or above 5e5 tol (tol = 1e-9 Var(b*)); so the steps of +-1 this loop also took showed nothing
    # more (they were 32 of its 72 exact variances).  The random perturbations above take large steps in all states.
    for s in range(len(best)):
        for step in (-1e-2, 1e-2):
            shifted = best.copy()
            shifted[s] += step
            assert _variance(world, logits, shifted) >= at_best - 1e-9 * at_best


def test_the_variance_is_a_quadratic_with_its_minimum_at_the_optimal_baseline(figure1):
    # Var(b* + d e_s) - Var(b*) = d^2 E|Y_s|^2 >= 0, and symmetric in d: a strict check that b* is the minimiser.
    world, logits, best = figure1
    at_best = _variance(world, logits, best)
    for s in (0, 1, 4):
        up, down = best.copy(), best.copy()
        up[s] += 0.3
        down[s] -= 0.3
        rise_up, rise_down = _variance(world, logits, up) - at_best, _variance(world, logits, down) - at_best
        assert rise_up > 0 and abs(rise_up - rise_down) < 1e-9 * at_best


def test_the_optimal_baseline_beats_the_state_value_and_no_baseline_and_keeps_the_mean(figure1):
    world, logits, best = figure1
    values = policy_evaluation(world.to_mdp(), softmax_policy(logits))
    at_best = _variance(world, logits, best)
    assert at_best < _variance(world, logits, values) < _variance(world, logits, None)
    moments = gv.gradient_moments(world, logits, H, baseline=best)
    assert np.allclose(moments.mean, gv.exact_gradient(world, logits, horizon=H), atol=1e-12)
    assert not np.allclose(best, values, atol=0.5)  # b* is not V^pi here


def test_with_revisits_the_textbook_formula_is_not_the_minimiser_but_is_close(figure1):
    world, logits, best = figure1
    formula = gv.optimal_baseline(world, logits, H, cross_terms=False)
    assert np.abs(formula - best).max() > 1e-3
    assert _variance(world, logits, best) < _variance(world, logits, formula) < 1.01 * _variance(world, logits, best)


@pytest.mark.parametrize("rewards, logits", [([1.0, 0.0, 3.0], [0.0, 1.0, -0.5]), ([2.0, -1.0], [0.3, 0.0])])
def test_on_a_one_step_bandit_it_is_the_score_weighted_mean_of_the_rewards(rewards, logits):
    mdp = _bandit(rewards)
    table = np.zeros((2, len(rewards)))
    table[1] = logits
    pi = softmax(np.array(logits))
    weight = pi * ((np.eye(len(pi)) - pi) ** 2).sum(axis=1)  # pi(a) |onehot(a) - pi|^2
    expected = float(weight @ np.array(rewards) / weight.sum())
    for cross in (True, False):
        best = gv.optimal_baseline(mdp, table, 1, cross_terms=cross)
        assert best[1] == pytest.approx(expected, rel=1e-12) and best[0] == 0.0
    assert expected != pytest.approx(float(pi @ np.array(rewards)))  # not the value V = sum_a pi(a) r(a)


def test_without_revisits_both_forms_agree_on_the_chain():
    mdp = two_state_chain()
    logits = np.array([[0.2, -0.4], [0.5, 0.0]])
    best = gv.optimal_baseline(mdp, logits, 2)
    np.testing.assert_allclose(gv.optimal_baseline(mdp, logits, 2, cross_terms=False), best, rtol=1e-12)
    assert _variance(mdp, logits, best, 2) <= _variance(mdp, logits, best + [0.1, -0.1], 2)


def test_bad_logits_are_refused():
    with pytest.raises(ValueError, match="logits must have shape"):
        gv.optimal_baseline(rl.figure1_world(), np.zeros((3, 4)), 2)
