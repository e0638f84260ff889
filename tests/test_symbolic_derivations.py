"""Tests of reinforce_edu.symbolic.derivations: every derivation holds, a wrong variant of each does not, and the
numbers agree with the float library."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
import torch

from reinforce_edu import symbolic as S
from reinforce_edu.gridworld import GridWorld
from reinforce_edu.objective import (
    expected_return_gradient,
    surrogate_gradient_fixed_sampling,
    surrogate_objective,
)

FIFTH, HALF = sp.Rational(1, 5), sp.Rational(1, 2)


@pytest.mark.parametrize("policy", ["probabilities", "softmax"])
@pytest.mark.parametrize("horizon", [1, 2, 3])
def test_trajectory_probabilities_sum_to_exactly_one_with_a_symbolic_slip(policy, horizon):
    d = S.sum_of_trajectory_probabilities(S.tiny_world(), policy, horizon)
    assert d.holds and d.details["count"] == S.count_symbolic_trajectories(S.tiny_world(), policy, horizon)
    assert S.EPSILON in d.lhs.free_symbols or horizon == 0  # the sum really involves the slip before simplifying


def test_trajectory_probabilities_sum_to_one_on_a_slippery_2x2_grid_and_deterministic_worlds():
    grid = S.SymbolicMDP.from_grid(GridWorld((".G", "S."), {"G": 5.0}), slip=S.EPSILON)
    assert S.sum_of_trajectory_probabilities(grid, "probabilities", 2).holds
    assert S.sum_of_trajectory_probabilities(S.tiny_world(slip=0), "probabilities", 3).holds


def test_dropping_the_slip_branches_breaks_the_sum():
    d = S.sum_of_trajectory_probabilities(S.tiny_world(), "probabilities", 2)
    without_slip = sum(p for _, p in d.details["trajectories"] if p.subs(S.EPSILON, 0) != 0)
    assert not S.verify_identity(without_slip, 1).holds


def test_without_slip_the_probability_is_the_product_of_the_policy_terms():
    d = S.deterministic_trajectory_probability(S.tiny_world(slip=0), "probabilities", 3)
    assert d.holds
    grid = S.SymbolicMDP.from_grid(GridWorld((".G", "S."), {"G": 5.0}))
    assert S.deterministic_trajectory_probability(grid, "softmax", 2).holds
    # With slip the dynamics factors stay: the claim fails.
    assert not S.deterministic_trajectory_probability(S.tiny_world(), "probabilities", 2).holds


@pytest.mark.parametrize("policy", ["softmax", "probabilities"])
def test_log_derivative_trick_holds_and_the_dynamics_drop_out(policy):
    d = S.log_derivative_trick(S.tiny_world(), policy, 2)
    assert d.holds and d.details["trick_holds"] and d.details["policy_terms_only"] and d.details["free_of_dynamics"]
    for gradient in d.details["grad_log_probability"]:
        assert S.EPSILON not in gradient.free_symbols


def test_log_derivative_negative_checks():
    d = S.log_derivative_trick(S.tiny_world(), "softmax", 2)
    # The dynamics matter to log P -- just not to its theta-gradient.
    assert not S.is_zero(d.details["dynamics_derivative"]["eta"])
    # Forgetting the weight R(tau) gives a different (zero-mean) vector, not the gradient.
    policy = d.details["policy"]
    unweighted = sp.zeros(len(policy.parameters), 1)
    for (_, p), g in zip(d.details["trajectories"], d.details["grad_log_probability"]):
        unweighted += p * g
    assert not S.verify_identity(d.lhs, unweighted).holds


@pytest.mark.parametrize("n_actions", [2, 3, 4])
def test_softmax_log_derivative(n_actions):
    assert S.softmax_log_derivative(n_actions).holds


def test_softmax_log_derivative_wrong_formula_fails():
    d = S.softmax_log_derivative(3)
    softmax = d.details["softmax"]
    wrong = sp.Matrix(3, 3, lambda a, b: (1 if a == b else 0) - softmax[a])  # softmax_a instead of softmax_b
    assert not S.verify_identity(d.lhs, wrong).holds


@pytest.mark.parametrize("action", [0, 2])
def test_softmax_loss_gradient_matches_torch(action):
    d = S.softmax_loss_gradient(4, action)
    assert d.holds
    z_values, g_value = [0.3, -1.2, 0.7, 0.0], 2.5
    point = {**dict(zip(d.details["logits"], z_values)), d.details["G"]: g_value}
    z = torch.tensor(z_values, dtype=torch.float64, requires_grad=True)
    (-g_value * torch.log_softmax(z, 0)[action]).backward()
    assert np.allclose([float(x) for x in d.lhs.xreplace(point)], z.grad.numpy(), atol=1e-12)
    softmax = d.details["softmax"]
    flipped = sp.Matrix([d.details["G"] * ((1 if b == action else 0) - softmax[b]) for b in range(4)])
    assert not S.verify_identity(d.lhs, flipped).holds


def test_reward_to_go_with_symbolic_gamma_and_slip():
    d = S.reward_to_go(S.tiny_world(), "softmax", 2)
    assert d.holds
    assert S.verify_identity(d.details["full_return"], d.details["true_gradient"]).holds


def test_reward_to_go_longer_horizon_and_probability_policy():
    assert S.reward_to_go(S.tiny_world(), "probabilities", 3).holds


def test_reward_to_go_without_the_discount_weight_fails_for_symbolic_gamma():
    d = S.reward_to_go(S.tiny_world(), "softmax", 2)
    pairs, policy = d.details["trajectories"], d.details["policy"]
    notes = sp.zeros(len(policy.parameters), 1)
    for t, p in pairs:
        returns = t.returns(S.GAMMA)
        for k, (s, a) in enumerate(zip(t.states, t.actions)):
            notes += p * returns[k] * policy.grad(policy.log(s, a))
    assert not S.verify_identity(notes, d.details["true_gradient"]).holds


def test_state_baseline_has_zero_mean_and_an_action_baseline_does_not():
    assert S.baseline_has_zero_mean(S.tiny_world(), "softmax", 2).holds
    assert S.baseline_has_zero_mean(S.tiny_world(), "probabilities", 3).holds
    assert not S.baseline_has_zero_mean(S.tiny_world(), "softmax", 2, depends_on_action=True).holds


def test_missing_discount_weight_is_exact_only_at_gamma_one_and_matches_the_dp():
    d = S.missing_discount_weight(S.tiny_world(), "softmax", 2)
    assert d.holds and d.details["equal_at_gamma_one"] and d.details["differs_below_one"]
    # Cross-check with the float DP of the same world (slip 1/5, gamma 1/2, theta = 0).
    floats = S.tiny_world(slip=FIFTH, gamma=HALF).to_mdp()
    logits = np.zeros((3, 2))
    gap = (surrogate_gradient_fixed_sampling(floats, logits, horizon=2, gamma_t=False)
           - expected_return_gradient(floats, logits, horizon=2)).numpy()
    policy = d.details["policy"]
    expected = np.array([gap[s, a] for s, a in policy.cells])
    assert np.allclose([float(x) for x in d.details["difference_at_point"]], expected, atol=1e-12)
    with pytest.raises(ValueError, match="symbolic discount"):
        S.missing_discount_weight(S.tiny_world(gamma=1))


def test_figure1_discount_gap_numbers():
    report = S.figure1_discount_gap(gamma=0.99)
    assert len(report.rows) == 4 and "cosine" in str(report) and report.markdown().startswith("| policy")
    for row in report.rows:
        assert row.check_error < 1e-10  # the gamma^t-weighted fixed-sample gradient is grad J
        assert row.relative_difference > 1e-3 and row.cosine < 1  # dropping gamma^t changes the update
    uniform = report.rows[0]
    assert abs(uniform.true_norm - 5.6055) < 1e-3 and abs(uniform.notes_norm - 6.3689) < 1e-3
    at_one = S.figure1_discount_gap(gamma=1.0, logits={"uniform": np.zeros((16, 4))})
    assert at_one.rows[0].relative_difference < 1e-10


def test_surrogate_fixed_sample_gradient_is_the_policy_gradient_but_its_total_gradient_is_not():
    d = S.surrogate_gradient(S.tiny_world(gamma=1), "softmax", 2)
    assert d.holds and d.details["fixed_equals_true"] and d.details["total_differs"]
    # Cross-check the printed numbers with torch through the float DPs (slip 1/5, theta = 0).
    floats = S.tiny_world(slip=FIFTH, gamma=1).to_mdp()
    theta = torch.zeros((3, 2), dtype=torch.float64, requires_grad=True)
    (total,) = torch.autograd.grad(surrogate_objective(floats, torch.softmax(theta, 1), horizon=2), theta)
    true = expected_return_gradient(floats, np.zeros((3, 2)), horizon=2)
    fixed = surrogate_gradient_fixed_sampling(floats, np.zeros((3, 2)), horizon=2, gamma_t=False)
    cells = d.details["policy"].cells
    assert np.allclose([float(x) for x in d.details["total_gradient_at_point"]], [total[c].item() for c in cells],
                       atol=1e-12)
    assert np.allclose([float(x) for x in d.details["true_gradient_at_point"]], [true[c].item() for c in cells],
                       atol=1e-12)
    assert np.allclose(fixed.numpy(), true.numpy(), atol=1e-12)


def test_surrogate_with_symbolic_gamma_needs_the_discount_weight():
    assert not S.surrogate_gradient(S.tiny_world(), "softmax", 2).details["fixed_equals_true"]
    assert S.surrogate_gradient(S.tiny_world(), "softmax", 2, gamma_t=True).details["fixed_equals_true"]


def test_surrogate_counterexample_at_another_point():
    d = S.surrogate_gradient(S.tiny_world(gamma=1), "probabilities", 2, at=[sp.Rational(1, 3), sp.Rational(3, 4)])
    assert d.holds


@pytest.mark.parametrize("slip, gamma", [(0, 1), (FIFTH, 1), (FIFTH, sp.Rational(99, 100)), (0, sp.Rational(99, 100))])
def test_exact_bellman_values_match_the_float_solvers_on_figure1(slip, gamma):
    d = S.bellman_check(slip=slip, gamma=gamma)
    assert d.holds, str(d)
    assert d.details["optimum"].certified
    assert max(d.details["policy_difference"], d.details["optimal_difference"], d.details["sweep_difference"]) <= 1e-12
