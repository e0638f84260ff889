"""Hypothesis properties of issue 3, run against the real library.

The property functions live in ``properties.py`` (so that
``test_properties_catch_bugs.py`` runs the very same ones against broken
implementations); here they are driven by the strategies of
``strategies.py``.  Statistical properties use Bernstein or Chernoff bounds
with the exact moments from enumeration; their false-failure probability is
below 1e-6 per test in every profile (see the docstring of
``properties.py``), and under the derandomized ``ci`` profile every run draws
the same examples and seeds.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import two_state_chain
from hypothesis import given, settings
from hypothesis import strategies as st
from properties import (
    DELTA_PER_EXAMPLE,
    EXAMPLE_BUDGET,
    bernstein_z,
    check_enumeration_matches_dp,
    check_gradient_unbiased,
    check_mc_error_rate,
    check_mc_estimate,
    check_probabilities_sum_to_one,
    check_v_is_sum_pi_q,
    check_value_iteration_beats_every_deterministic_policy,
    check_variance_reduction,
    enumerate_arrays,
    estimate_surrogate,
    per_trajectory_gradients,
)

from reinforce_edu import corridor_world, figure1_world, slippery_world, symbolic
from reinforce_edu.mdp import TabularMDP
from reinforce_edu.objective import expected_return
from reinforce_edu.strategies import Problem, problems, small_worlds_for_brute_force

seeds = st.integers(0, 2**32 - 1)


def scaled(fraction: float) -> settings:
    """The loaded profile with ``fraction`` of its examples (at least 3), for expensive properties."""
    return settings(max_examples=max(3, int(settings.default.max_examples * fraction)))


def test_the_bernstein_multiplier_is_what_the_docstring_says():
    # delta = 1e-6 per test over at most 1000 examples: z = sqrt(2 ln(2 / 1e-9)) = 6.545
    assert abs(DELTA_PER_EXAMPLE - 1e-9) < 1e-24
    assert abs(bernstein_z(DELTA_PER_EXAMPLE) - 6.5447) < 1e-3
    # The budget covers every registered profile, so the 1e-6 per test holds under "thorough" too.
    for name in ("ci", "thorough"):
        assert settings.get_profile(name).max_examples <= EXAMPLE_BUDGET


# ------------------------------------------------------------------ exact agreement
@given(problems())
def test_trajectory_probabilities_sum_to_one(problem):
    check_probabilities_sum_to_one(problem)


@given(problems())
def test_enumeration_agrees_with_dynamic_programming(problem):
    check_enumeration_matches_dp(problem)


@scaled(0.5)
@given(problems(max_trajectories=300, max_horizon=4))
def test_enumeration_dp_and_symbolic_evaluation_agree(problem):
    mdp, policy, horizon = problem.mdp, problem.policy, problem.horizon
    exact_mdp = symbolic.SymbolicMDP.from_mdp(mdp)
    exact_policy = symbolic.constant_policy(exact_mdp, policy)
    by_rational_dp = symbolic.exact_expected_return(exact_mdp, exact_policy, horizon)
    by_symbolic_enumeration = symbolic.expected_return_expr(exact_mdp, exact_policy, horizon)
    assert by_rational_dp == by_symbolic_enumeration  # two exact computations: equal as rationals
    float_dp = expected_return(mdp, policy, horizon)
    assert abs(float(by_rational_dp) - float_dp) <= 1e-9 * (1 + abs(float_dp))
    # The symbolic trajectory probabilities sum to exactly 1.
    pairs = symbolic.enumerate_symbolic_trajectories(exact_mdp, exact_policy, horizon)
    assert sum(p for _, p in pairs) == 1


@given(problems())
def test_v_is_the_policy_average_of_q(problem):
    check_v_is_sum_pi_q(problem)


@scaled(0.5)
@given(small_worlds_for_brute_force())
def test_value_iteration_is_at_least_as_good_as_every_deterministic_policy(mdp):
    check_value_iteration_beats_every_deterministic_policy(mdp)


# ------------------------------------------------------------------ Monte Carlo
@given(problems(), seeds)
def test_monte_carlo_expected_return_is_within_the_bernstein_radius(problem, seed):
    check_mc_estimate(problem, seed)


@given(problems(), seeds)
def test_monte_carlo_surrogate_is_within_the_bernstein_radius(problem, seed):
    check_mc_estimate(problem, seed, estimator=estimate_surrogate, statistic="surrogate")


@scaled(0.15)
@given(problems(gamma=1.0, max_trajectories=2000), seeds)
def test_monte_carlo_error_shrinks_like_one_over_sqrt_n(problem, seed):
    result = check_mc_error_rate(problem, seed, n=16, factor=16, seeds=2000)
    if np.isfinite(result["ratio"]):
        print(f"RMSE(N=16) / RMSE(N=256) = {result['ratio']:.3f}, rigorous interval {result['ratio_interval']}")


FIXED_PROBLEMS = {
    # name: (world, logits builder, horizon); every one has at most 5000 trajectories.
    "Figure 1, uniform, H = 6": (figure1_world(), lambda m: np.zeros((m.n_states, m.n_actions)), 6),
    "Figure 1, gamma 0.99, toward +5, H = 6": (figure1_world(gamma=0.99),
                                               lambda m: np.tile([1.0, 0.5, 0.0, 0.0], (m.n_states, 1)), 6),
    "Figure 1, slip 0.2, uniform, H = 3": (slippery_world(0.2), lambda m: np.zeros((m.n_states, m.n_actions)), 3),
    "corridor 1x4, slip 0.2, cost -1, H = 4": (corridor_world(4, reward=5, step_cost=-1, slip=0.2),
                                               lambda m: np.zeros((m.n_states, m.n_actions)), 4),
}


def fixed_problem(name):
    world, logits, horizon = FIXED_PROBLEMS[name]
    mdp = world.to_mdp()
    return Problem(mdp, logits(mdp), horizon, world)


@pytest.mark.parametrize("name", sorted(FIXED_PROBLEMS))
def test_monte_carlo_and_gradient_on_fixed_worlds(name):
    problem = fixed_problem(name)
    assert problem.count <= 5000
    check_mc_estimate(problem, seed=11)
    check_mc_estimate(problem, seed=12, estimator=estimate_surrogate, statistic="surrogate")
    check_gradient_unbiased(problem, seed=13)


def test_report_variance_ratios_on_fixed_worlds(capsys):
    """Exact total-variance ratios of the gradient estimators (printed for the book and the report)."""
    lines = []
    for name in sorted(FIXED_PROBLEMS):
        ratios = check_variance_reduction(fixed_problem(name))
        # Guaranteed by the algebra of the optimal constant baseline (checked per parameter inside the property).
        assert ratios["optimal constant / full"] <= 1 + 1e-9 and ratios["optimal constant / to_go"] <= 1 + 1e-9
        lines.append(f"{name:<42} " + "  ".join(f"{k} = {v:.3f}" for k, v in ratios.items()))
    with capsys.disabled():
        print("\nexact variance ratios (sum over parameters):\n" + "\n".join(lines))


# ------------------------------------------------------------------ gradients
@given(problems(), seeds)
def test_reinforce_gradient_with_reward_to_go_is_unbiased(problem, seed):
    check_gradient_unbiased(problem, seed, reward_to_go=True)


@scaled(0.5)
@given(problems(), seeds)
def test_reinforce_gradient_with_the_full_return_is_unbiased(problem, seed):
    check_gradient_unbiased(problem, seed, reward_to_go=False)


@scaled(0.5)
@given(problems(), seeds)
def test_reinforce_gradient_with_a_value_baseline_is_unbiased(problem, seed):
    check_gradient_unbiased(problem, seed, reward_to_go=True, use_baseline=True)


@given(problems())
def test_baselines_and_reward_to_go_keep_the_mean_and_the_optimal_baseline_never_adds_variance(problem):
    check_variance_reduction(problem)


@scaled(0.5)
@given(problems(kind="grid", world_options={"step_costs": st.just(0.0)}))
def test_with_rewards_only_on_entering_a_terminal_reward_to_go_changes_nothing(problem):
    # Only the last reward is non-zero, so gamma^t G_t = gamma^(T-1) r_(T-1) = G_0 for every t: the same estimator.
    enumerated = enumerate_arrays(problem.mdp, problem.policy, problem.horizon)
    full = per_trajectory_gradients(enumerated, problem.policy, problem.gamma, reward_to_go=False)
    to_go = per_trajectory_gradients(enumerated, problem.policy, problem.gamma, reward_to_go=True)
    assert np.allclose(full, to_go, rtol=0, atol=1e-12)


def _one_step_bandit():
    # From s1 (probability 1/2) action a1 pays +1; s0 is terminal (the other half of the starts); H = 1;
    # logits (0, 1) in s1.
    transitions = np.zeros((3, 2, 3))
    transitions[:, :, 0] = 1.0
    rewards = np.zeros((3, 2, 3))
    rewards[1, 1, 0] = 1.0
    return TabularMDP(transitions, rewards, 1.0, [0.5, 0.5, 0.0], [True, False, False])


def test_reward_to_go_and_a_value_baseline_can_increase_the_variance():
    """No theorem says they always reduce it; ``hypothesis.find`` found these two (kept as fixed cases).

    The means stay exactly the gradient (checked); only the optimal baseline is guaranteed never to add variance.
    """
    chain = Problem(two_state_chain(), np.zeros((2, 2)), 2)
    ratios = check_variance_reduction(chain)
    assert abs(ratios["to_go / full"] - 9 / 7) < 1e-12  # reward-to-go is worse here
    bandit = Problem(_one_step_bandit(), np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]]), 1)
    ratios = check_variance_reduction(bandit)
    assert ratios["value baseline / to_go"] > 1.8  # b = V(s) is worse than no baseline here
    assert ratios["optimal constant / to_go"] <= 1.0
