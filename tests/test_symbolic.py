"""Tests of reinforce_edu.symbolic: every derivation holds, a wrong variant of each does not, and the numbers agree with the float library."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp
import torch

from reinforce_edu import symbolic as S
from reinforce_edu.gridworld import GridWorld, figure1_world
from reinforce_edu.objective import (
    expected_return,
    expected_return_gradient,
    surrogate_gradient_fixed_sampling,
    surrogate_objective,
)
from reinforce_edu.trajectories import enumerate_trajectories, trajectory_probability
from reinforce_edu.values import policy_evaluation, value_iteration

FIFTH, HALF = sp.Rational(1, 5), sp.Rational(1, 2)


# ------------------------------------------------------------------ the symbolic world
@pytest.mark.parametrize("slip_rule", ["perpendicular", "veer_left"])
@pytest.mark.parametrize("slip", [0, FIFTH, sp.Rational(1, 2)])
def test_from_grid_reproduces_the_float_grid_world(slip, slip_rule):
    world = figure1_world(slip=float(slip), slip_rule=slip_rule)
    exact = S.SymbolicMDP.from_grid(world, slip=slip).to_mdp()
    floats = world.to_mdp()
    assert np.allclose(exact.transitions, floats.transitions, atol=1e-15, rtol=0)
    assert np.array_equal(exact.rewards, floats.rewards)
    assert np.array_equal(exact.initial, floats.initial) and np.array_equal(exact.terminal, floats.terminal)


def test_tiny_world_has_a_symbolic_slip_and_two_actions():
    mdp = S.tiny_world()
    assert (mdp.n_states, mdp.n_actions) == (3, 2)
    assert set(mdp.parameters) == {S.EPSILON, S.GAMMA} and mdp.dynamics_parameters == (S.EPSILON,)
    # From the start, → moves with probability 1 - epsilon and slips into the wall (stays) with epsilon.
    assert mdp.transitions[0][0][1] == 1 - S.EPSILON and mdp.transitions[0][0][0] == S.EPSILON
    assert not mdp.is_deterministic and S.tiny_world(slip=0).is_deterministic


def test_symbolic_mdp_rejects_rows_that_do_not_sum_to_one():
    mdp = S.tiny_world()
    bad = [[list(e) for e in row] for row in mdp.transitions]
    bad[0][0][1] = 1 - 2 * S.EPSILON
    with pytest.raises(ValueError, match=r"must sum to exactly 1.*state \(0,0\) \(index 0\), action → \(index 0\)"):
        dataclasses.replace(mdp, transitions=bad)
    with pytest.raises(ValueError, match="give values for the symbols"):
        mdp.to_mdp()
    with pytest.raises(ValueError, match="non-empty subset of 0-3"):
        S.SymbolicMDP.from_grid(figure1_world(), actions=(5,))


def test_policy_kinds_and_errors():
    mdp = S.tiny_world()
    softmax = S.softmax_policy(mdp)
    assert len(softmax.parameters) == 4 and softmax.cells == ((0, 0), (0, 1), (1, 0), (1, 1))
    assert np.allclose(softmax.numeric(), 0.5)
    assert np.allclose(softmax.numeric({softmax.parameters[0]: np.log(3.0)})[0], [0.75, 0.25])
    probabilities = S.probability_policy(mdp)
    assert all(S.is_zero(sum(probabilities.table.row(s)) - 1) for s in mdp.live_states)
    with pytest.raises(ValueError, match="valid kinds are"):
        S.sum_of_trajectory_probabilities(mdp, policy="greedy")
    with pytest.raises(ValueError, match="must sum to 1"):
        S.constant_policy(mdp, [[0.5, 0.4], [0.5, 0.5], [0.5, 0.5]])
    with pytest.raises(ValueError, match="more than limit"):
        S.enumerate_symbolic_trajectories(S.SymbolicMDP.from_grid(figure1_world()), "softmax", horizon=8)


def test_derivation_prints_as_latex_markdown_and_text():
    d = S.sum_of_trajectory_probabilities()
    latex = d.latex()
    assert latex.startswith("\\begin{aligned}") and latex.endswith("\\end{aligned}") and "\\checkmark" in latex
    assert d._repr_latex_().startswith("$$") and "holds" in str(d) and d.title in d.markdown()
    wrong = S.verify_identity(S.EPSILON, 1 - S.EPSILON, "a wrong identity")
    assert not wrong.holds and "does not hold" in wrong.latex() and "DOES NOT HOLD" in str(wrong)


def test_is_zero_proves_and_disproves():
    x, y = sp.symbols("x y", positive=True)
    assert S.is_zero(x / (x + y) + y / (x + y) - 1)
    assert S.is_zero(sp.log(x * y) - sp.log(x) - sp.log(y))
    assert not S.is_zero(x / (x + y) - 1)
    assert not S.is_zero(sp.Rational(1, 10**30))


# ------------------------------------------------------------------ (1) trajectory probabilities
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


def test_trajectory_probability_expr_matches_the_float_library():
    exact = S.tiny_world(slip=FIFTH, gamma=1)
    policy = S.constant_policy(exact, [[sp.Rational(2, 3), sp.Rational(1, 3)], [sp.Rational(1, 4), sp.Rational(3, 4)], [HALF, HALF]])
    floats = exact.to_mdp()
    table = np.array(policy.table.evalf(), dtype=float)
    listed = {(t.states, t.actions): p for t, p in enumerate_trajectories(floats, table, 3)}
    symbolic = S.enumerate_symbolic_trajectories(exact, policy, 3)
    assert len(symbolic) == len(listed)
    for trajectory, probability in symbolic:
        assert probability == S.trajectory_probability_expr(exact, policy, trajectory)
        assert abs(float(probability) - listed[trajectory.states, trajectory.actions]) < 1e-15
        assert abs(float(probability) - trajectory_probability(floats, table, trajectory.to_trajectory())) < 1e-15


def test_without_slip_the_probability_is_the_product_of_the_policy_terms():
    d = S.deterministic_trajectory_probability(S.tiny_world(slip=0), "probabilities", 3)
    assert d.holds
    grid = S.SymbolicMDP.from_grid(GridWorld((".G", "S."), {"G": 5.0}))
    assert S.deterministic_trajectory_probability(grid, "softmax", 2).holds
    # With slip the dynamics factors stay: the claim fails.
    assert not S.deterministic_trajectory_probability(S.tiny_world(), "probabilities", 2).holds


# ------------------------------------------------------------------ (2) log-derivative trick
@pytest.mark.parametrize("policy", ["softmax", "probabilities"])
def test_log_derivative_trick_holds_and_the_dynamics_drop_out(policy):
    d = S.log_derivative_trick(S.tiny_world(), policy, 2)
    assert d.holds and d.details["trick_holds"] and d.details["policy_terms_only"] and d.details["free_of_dynamics"]
    for gradient in d.details["grad_log_probability"]:
        assert S.EPSILON not in gradient.free_symbols


def test_log_derivative_negative_checks():
    d = S.log_derivative_trick(S.tiny_world(), "softmax", 2)
    # The dynamics matter to log P -- just not to its theta-gradient.
    assert not S.is_zero(d.details["dynamics_derivative"]["epsilon"])
    # Forgetting the weight R(tau) gives a different (zero-mean) vector, not the gradient.
    policy = d.details["policy"]
    unweighted = sp.zeros(len(policy.parameters), 1)
    for (_, p), g in zip(d.details["trajectories"], d.details["grad_log_probability"]):
        unweighted += p * g
    assert not S.verify_identity(d.lhs, unweighted).holds


# ------------------------------------------------------------------ (3) softmax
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


# ------------------------------------------------------------------ (4) causality, baselines, gamma^t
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


# ------------------------------------------------------------------ (5) the surrogate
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
    assert np.allclose([float(x) for x in d.details["total_gradient_at_point"]], [total[c].item() for c in cells], atol=1e-12)
    assert np.allclose([float(x) for x in d.details["true_gradient_at_point"]], [true[c].item() for c in cells], atol=1e-12)
    assert np.allclose(fixed.numpy(), true.numpy(), atol=1e-12)


def test_surrogate_with_symbolic_gamma_needs_the_discount_weight():
    assert not S.surrogate_gradient(S.tiny_world(), "softmax", 2).details["fixed_equals_true"]
    assert S.surrogate_gradient(S.tiny_world(), "softmax", 2, gamma_t=True).details["fixed_equals_true"]


def test_surrogate_counterexample_at_another_point():
    d = S.surrogate_gradient(S.tiny_world(gamma=1), "probabilities", 2, at=[sp.Rational(1, 3), sp.Rational(3, 4)])
    assert d.holds


# ------------------------------------------------------------------ (6) exact Bellman values
@pytest.mark.parametrize("slip, gamma", [(0, 1), (FIFTH, 1), (FIFTH, sp.Rational(99, 100)), (0, sp.Rational(99, 100))])
def test_exact_bellman_values_match_the_float_solvers_on_figure1(slip, gamma):
    d = S.bellman_check(slip=slip, gamma=gamma)
    assert d.holds, str(d)
    assert d.details["optimum"].certified
    assert max(d.details["policy_difference"], d.details["optimal_difference"], d.details["sweep_difference"]) <= 1e-12


def test_exact_values_are_rationals_with_the_notes_numbers():
    exact = S.SymbolicMDP.from_grid(figure1_world())
    optimum = S.exact_optimal_values(exact)
    start = figure1_world().state_index((0, 0))
    assert optimum.values[start] == 2  # the notes' 5 - 3
    assert all(isinstance(v, sp.Rational) for v in optimum.values)
    sweeps = S.exact_value_iteration(exact)  # deterministic: reaches the fixed point exactly
    assert sweeps[-1] == optimum.values


def test_exact_bellman_negative_checks():
    slippery = S.SymbolicMDP.from_grid(figure1_world(), slip=FIFTH)
    optimum = S.exact_optimal_values(slippery)
    # The slippery optimum is not the deterministic world's (a wrong model is caught).
    assert np.max(np.abs(np.array([float(v) for v in optimum.values]) - value_iteration(figure1_world().to_mdp()).values)) > 0.1
    # A value a millionth off breaks the exact Bellman optimality equation.
    start = figure1_world().state_index((0, 0))
    perturbed = optimum.values.copy()
    perturbed[start] += sp.Rational(1, 10**6)
    q = S.exact_action_values(slippery, perturbed)
    assert perturbed[start] != max(q.row(start))
    with pytest.raises(ValueError, match="did not reach a fixed point"):
        S.exact_value_iteration(slippery, max_sweeps=30)


def test_exact_policy_values_symbolic_and_against_enumeration():
    mdp = S.tiny_world()
    policy = S.probability_policy(mdp)
    by_dp = S.exact_expected_return(mdp, policy, horizon=3)
    by_enumeration = S.expected_return_expr(mdp, policy, horizon=3)
    assert S.is_zero(by_dp - by_enumeration)
    # Infinite horizon: V solves the Bellman expectation equation identically in epsilon, gamma and pi.
    values = S.exact_policy_values(mdp, policy)
    q = S.exact_action_values(mdp, values)
    for s in mdp.live_states:
        assert S.is_zero(values[s] - sum(policy.table[s, a] * q[s, a] for a in range(mdp.n_actions)))
    # And numerically it is policy_evaluation's answer.
    point = {S.EPSILON: FIFTH, S.GAMMA: sp.Rational(9, 10), **dict(zip(policy.parameters, [sp.Rational(2, 3), sp.Rational(1, 4)]))}
    floats = mdp.to_mdp({S.EPSILON: FIFTH, S.GAMMA: sp.Rational(9, 10)})
    table = np.array(policy.table.xreplace(point).evalf(), dtype=float)
    assert np.allclose([float(v.xreplace(point)) for v in values], policy_evaluation(floats, table), atol=1e-12)
    assert abs(float(by_dp.xreplace(point)) - expected_return(floats, table, horizon=3)) < 1e-12


def test_exact_policy_values_refuse_a_policy_that_loops_forever():
    mdp = S.tiny_world(slip=0, gamma=1)
    with pytest.raises(ValueError, match="singular"):
        S.exact_policy_values(mdp, [[0, 1], [1, 0], [HALF, HALF]])  # ← at the start bumps forever


def test_every_public_name_is_documented():
    for name in S.__all__:
        obj = getattr(S, name)
        if callable(obj) and not isinstance(obj, sp.Basic):
            assert obj.__doc__, name
    with open(S.__file__, encoding="utf-8") as source:
        text = source.read()
    assert not any(marker in text for marker in ("TODO", "FIXME", "XXX", "NotImplementedError"))
