r"""The derivations of chapters 10, 12 and 14 checked by SymPy on tiny worlds: trajectory probabilities, the
log-derivative trick, the softmax derivative, the surrogate, the Bellman equation.

Each check returns a :class:`~reinforce_edu.symbolic.identities.Derivation`
whose ``holds`` SymPy proved; see :mod:`reinforce_edu.symbolic` for the table.
Everything is kept small (horizons 2-3, two actions) so that each check runs
in well under a second; the Figure 1 world is handled by exact linear algebra,
never by enumeration.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import sympy as sp

from ..gridworld import GridWorld, figure1_world
from ..solvers import solve, value_iteration
from ..validation import check_positive_int
from ..values import policy_evaluation
from .exact import exact_optimal_values, exact_policy_values, exact_value_iteration
from .identities import (
    Derivation,
    _all_zero,
    _definitely_nonzero,
    _line,
    _rational,
    _short,
    _symbol,
    is_zero,
    to_latex,
)
from .policies import as_symbolic_policy
from .trajectories import enumerate_symbolic_trajectories, probability_latex
from .worlds import SymbolicMDP, as_symbolic_mdp, tiny_world


# ------------------------------------------------------------------- (1) trajectory probabilities
def sum_of_trajectory_probabilities(mdp: Any = None, policy: Any = "probabilities", horizon: int = 2) -> Derivation:
    r"""Show :math:`\sum_\tau P(\tau \mid \theta) = 1` exactly, trajectories truncated at ``horizon``.

    Equation ``eq-trajectory-probability`` of the book.

    Parameters
    ----------
    mdp : SymbolicMDP, GridWorld or TabularMDP, optional
        Default :func:`tiny_world` (symbolic slip :math:`\epsilon`).
    policy : SymbolicPolicy, "probabilities", "softmax" or (S, A) table
    horizon : int

    The sum is a polynomial (or rational function) in the policy symbols and
    the slip; SymPy reduces it to the number 1.
    """
    mdp = tiny_world() if mdp is None else as_symbolic_mdp(mdp)
    policy = as_symbolic_policy(mdp, policy)
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    total = sp.Add(*[p for _, p in pairs])
    holds = is_zero(total - 1)
    dynamics = set(mdp.dynamics_parameters)
    example, _ = max(pairs, key=lambda pair: (len(pair[1].free_symbols & dynamics), pair[0].length))
    steps = (
        _line(r"P(\tau \mid \theta)",
              r"\rho_0(s_0) \prod_{t=0}^{T-1} \pi_\theta(a_t \mid s_t)\, P(s_{t+1} \mid s_t, a_t)"),
        _line(r"P(\tau_{\mathrm{ex}} \mid \theta)", probability_latex(mdp, policy, example),
              f"for the example {example.describe(mdp)}"),
        _line(rf"\sum_{{\tau,\ T \le {horizon}}} P(\tau \mid \theta)", _short(policy.display(total)),
              f"{len(pairs)} trajectories"),
        _line("", "1" if holds else to_latex(policy.display(sp.cancel(sp.together(total))))),
    )
    notes = (
        f"world: {mdp.name}; dynamics symbols: {[str(s) for s in mdp.dynamics_parameters] or 'none'}; "
        f"policy: {policy.kind}",
        f"{len(pairs)} trajectories of at most {horizon} steps (terminated or truncated); their probabilities sum to "
        + ("exactly 1" if holds else f"{sp.cancel(sp.together(total))}, not 1"),
    )
    return Derivation("Trajectory probabilities sum to one", r"\sum_\tau P(\tau \mid \theta) = 1",
                      total, sp.Integer(1), holds,
                      steps, notes, {"trajectories": pairs, "total": total, "count": len(pairs)})


def deterministic_trajectory_probability(
    mdp: Any = None, policy: Any = "probabilities", horizon: int = 2,
) -> Derivation:
    r"""In a deterministic world with a fixed start, :math:`P(\tau \mid \theta) = \prod_t \pi_\theta(a_t \mid s_t)`.

    Checks every trajectory of at most ``horizon`` steps.  In a world with slip
    (or a random start) the claim is false and ``holds`` is False: the
    dynamics factors do not drop out.  Default world: :func:`tiny_world` with
    no slip.
    """
    mdp = tiny_world(slip=0) if mdp is None else as_symbolic_mdp(mdp)
    policy = as_symbolic_policy(mdp, policy)
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    products = [sp.Mul(*[policy.table[s, a] for s, a in zip(t.states, t.actions)]) for t, _ in pairs]
    holds = _all_zero(p - q for (_, p), q in zip(pairs, products))
    fixed_start = sum(1 for x in mdp.initial if x != 0) == 1
    example, probability = max(pairs, key=lambda pair: pair[0].length)
    steps = (
        _line(r"P(\tau \mid \theta)", r"\rho_0(s_0) \prod_t \pi_\theta(a_t \mid s_t)\, P(s_{t+1} \mid s_t, a_t)"),
        _line(r"P(\tau_{\mathrm{ex}} \mid \theta)", probability_latex(mdp, policy, example), example.describe(mdp)),
        _line("", to_latex(policy.display(probability))),
        _line(r"P(\tau \mid \theta)", r"\prod_t \pi_\theta(a_t \mid s_t)", f"for all {len(pairs)} trajectories"),
    )
    notes = (
        f"world: {mdp.name}; deterministic dynamics: {mdp.is_deterministic}; fixed start: {fixed_start}",
        f"checked {len(pairs)} trajectories of at most {horizon} steps",
    )
    return Derivation("Without slip, a trajectory's probability is the product of its policy terms",
                      r"P(\tau \mid \theta) = \prod_t \pi_\theta(a_t \mid s_t)",
                      sp.Matrix([p for _, p in pairs]), sp.Matrix(products), holds, steps, notes,
                      {"trajectories": pairs, "products": products})


# ------------------------------------------------------------------- (2) the log-derivative trick
def log_derivative_trick(mdp: Any = None, policy: Any = "softmax", horizon: int = 2) -> Derivation:
    r"""Show the log-derivative trick on every trajectory of a tiny world.

    Equation ``eq-log-derivative`` of the book.

    .. math:: \nabla_\theta \sum_\tau P(\tau \mid \theta) R(\tau)
              = \sum_\tau P(\tau \mid \theta) R(\tau) \nabla_\theta \log P(\tau \mid \theta).

    With :math:`R(\tau) = G_0(\tau)`.  Also checks, for every trajectory, that
    :math:`\nabla_\theta \log P(\tau \mid \theta) = \sum_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)`
    and that it contains no dynamics symbol (the slip :math:`\epsilon`):
    :math:`\log \rho_0` and :math:`\log P(s_{t+1} \mid s_t, a_t)` do not
    depend on :math:`\theta`.  ``holds`` is True when all three are proved.

    ``details["dynamics_derivative"]`` holds
    :math:`\partial \log P(\tau) / \partial \epsilon` of the example
    trajectory: not zero, so the dynamics do matter -- just not to the
    :math:`\theta`-gradient.
    """
    mdp = tiny_world() if mdp is None else as_symbolic_mdp(mdp)
    policy = as_symbolic_policy(mdp, policy)
    if not policy.parameters:
        raise ValueError("the log-derivative trick needs a parameterised policy ('softmax' or 'probabilities')")
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    returns = [t.total_return(mdp.gamma) for t, _ in pairs]
    objective = sp.Add(*[p * g for (_, p), g in zip(pairs, returns)])  # sum_tau P(tau) R(tau)
    lhs = policy.grad(objective)
    grad_log_p = [policy.grad(sp.log(p)) for _, p in pairs]  # d log P(tau) / d theta, from log of the product
    rhs = sp.zeros(len(policy.parameters), 1)
    for (_, p), g, d in zip(pairs, returns, grad_log_p):
        rhs += p * g * d
    holds_trick = _all_zero(lhs - rhs)
    policy_terms = [sum((policy.grad(policy.log(s, a)) for s, a in zip(t.states, t.actions)),
                        sp.zeros(len(policy.parameters), 1))
                    for t, _ in pairs]
    holds_policy_only = all(_all_zero(d - q) for d, q in zip(grad_log_p, policy_terms))
    dynamics = set(mdp.dynamics_parameters)
    reduced = [sp.Matrix([sp.cancel(x) for x in d]) for d in grad_log_p]
    holds_free = all(not (d.free_symbols & dynamics) for d in reduced)
    example = max(range(len(pairs)), key=lambda i: (len(pairs[i][1].free_symbols & dynamics), pairs[i][0].length))
    example_tau, example_p = pairs[example]
    log_p_ex = sp.expand_log(sp.log(example_p), force=True)
    dynamics_derivative = {str(e): sp.simplify(sp.diff(sp.log(example_p), e)) for e in mdp.dynamics_parameters}
    steps = (
        _line(r"\nabla_\theta \sum_\tau P(\tau \mid \theta) R(\tau)",
              r"\sum_\tau \nabla_\theta P(\tau \mid \theta)\, R(\tau) "
              r"= \sum_\tau P(\tau \mid \theta)\, R(\tau)\, \nabla_\theta \log P(\tau \mid \theta)"),
        _line(r"\log P(\tau \mid \theta)",
              r"\log \rho_0(s_0) + \sum_t \log \pi_\theta(a_t \mid s_t) + \sum_t \log P(s_{t+1} \mid s_t, a_t)"),
        _line(r"\log P(\tau_{\mathrm{ex}} \mid \theta)", _short(policy.display(log_p_ex), 240),
              example_tau.describe(mdp)),
        _line(r"\nabla_\theta \log P(\tau_{\mathrm{ex}} \mid \theta)", _short(policy.display(reduced[example].T), 240)),
        _line(r"\nabla_\theta \log P(\tau \mid \theta)", r"\sum_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)",
              "for every trajectory: no dynamics term"),
    )
    notes = (
        f"world: {mdp.name}; {len(pairs)} trajectories of at most {horizon} steps; "
        f"{len(policy.parameters)} parameters ({policy.kind})",
        f"gradient of the sum equals the log-derivative form: {holds_trick}",
        f"grad log P(tau) equals sum_t grad log pi(a_t|s_t) for every trajectory: {holds_policy_only}",
        f"grad log P(tau) contains no dynamics symbol {sorted(map(str, dynamics))}: {holds_free}",
    )
    return Derivation(
        "The log-derivative trick", r"\nabla_\theta \sum_\tau P R = \sum_\tau P R\, \nabla_\theta \log P,\quad "
        r"\nabla_\theta \log P(\tau \mid \theta) = \sum_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)",
        lhs, rhs, holds_trick and holds_policy_only and holds_free, steps, notes,
        {"trajectories": pairs, "objective": objective, "grad_log_probability": reduced, "policy_terms": policy_terms,
         "trick_holds": holds_trick, "policy_terms_only": holds_policy_only, "free_of_dynamics": holds_free,
         "dynamics_derivative": dynamics_derivative, "policy": policy},
    )


# ------------------------------------------------------------------- (3) the softmax derivative
def _softmax_symbols(n_actions: int):
    check_positive_int(n_actions, "n_actions")
    z = [_symbol(f"z_{b}", f"z_{{{b}}}", real=True) for b in range(n_actions)]
    partition = sp.Add(*[sp.exp(v) for v in z])
    softmax = [sp.exp(v) / partition for v in z]
    return z, softmax


def softmax_log_derivative(n_actions: int = 4) -> Derivation:
    r"""Show :math:`\partial \log \mathrm{softmax}(z)_a / \partial z_b = [a = b] - \mathrm{softmax}(z)_b`.

    Equation ``eq-softmax-gradient`` of the book.

    For every pair ``a, b`` of ``n_actions`` symbolic logits.
    """
    z, softmax = _softmax_symbols(n_actions)
    lhs = sp.Matrix(n_actions, n_actions, lambda a, b: sp.diff(sp.log(softmax[a]), z[b]))
    rhs = sp.Matrix(n_actions, n_actions, lambda a, b: (1 if a == b else 0) - softmax[b])
    holds = _all_zero(lhs - rhs)
    steps = (
        _line(r"\log \mathrm{softmax}(z)_a", r"z_a - \log \sum_c e^{z_c}"),
        _line(r"\frac{\partial}{\partial z_b} \log \mathrm{softmax}(z)_a",
              r"[a = b] - \frac{e^{z_b}}{\sum_c e^{z_c}} = [a = b] - \mathrm{softmax}(z)_b"),
        _line(r"\frac{\partial}{\partial z_1} \log \mathrm{softmax}(z)_0", to_latex(sp.simplify(lhs[0, 1 % n_actions])),
              f"SymPy, A = {n_actions}"),
    )
    notes = (f"all {n_actions * n_actions} pairs (a, b) checked with {n_actions} symbolic logits",)
    return Derivation("The derivative of log-softmax",
                      r"\frac{\partial \log \mathrm{softmax}(z)_a}{\partial z_b} = [a = b] - \mathrm{softmax}(z)_b",
                      lhs, rhs, holds, steps, notes, {"logits": z, "softmax": softmax})


def softmax_loss_gradient(n_actions: int = 4, action: int = 0) -> Derivation:
    r"""Show :math:`\nabla_z \big(-G \log \pi(a \mid s)\big) = G\,(\pi - \mathrm{onehot}(a))`.

    Equation ``eq-reinforce-loss`` of the book.

    With :math:`\pi = \mathrm{softmax}(z)` and a symbolic return :math:`G`.
    """
    z, softmax = _softmax_symbols(n_actions)
    if not 0 <= int(action) < n_actions:
        raise ValueError(f"action must be in [0, {n_actions}), got {action}")
    G = _symbol("G", "G", real=True)
    loss = -G * sp.log(softmax[action])
    lhs = sp.Matrix([sp.diff(loss, v) for v in z])
    rhs = sp.Matrix([G * (softmax[b] - (1 if b == action else 0)) for b in range(n_actions)])
    holds = _all_zero(lhs - rhs)
    steps = (
        _line(r"\frac{\partial}{\partial z_b}\big(-G \log \pi(a \mid s)\big)", r"-G\,([a = b] - \pi(b \mid s))"),
        _line(r"\nabla_z \big(-G \log \pi(a \mid s)\big)", r"G\,\big(\pi(\cdot \mid s) - \mathrm{onehot}(a)\big)"),
    )
    notes = (f"A = {n_actions}, a = {action}: the gradient descent step on the loss raises z_a by G(1 - pi_a) "
             "and lowers the others by G pi_b",)
    return Derivation("The gradient of the REINFORCE loss at the logits",
                      r"\nabla_z(-G \log \pi(a \mid s)) = G(\pi - \mathrm{onehot}(a))",
                      lhs, rhs, holds, steps, notes, {"logits": z, "softmax": softmax, "G": G})


# ------------------------------------------------------------------- (5) the surrogate
def surrogate_gradient(mdp: Any = None, policy: Any = "softmax", horizon: int = 2, at: Any = None,
                       gamma_t: bool = False) -> Derivation:
    r"""The notes' :math:`J(\theta) = \mathbb{E}_{\tau \sim \pi_\theta}[\sum_t G_t \log \pi_\theta(a_t \mid s_t)]`
    is a surrogate.

    Equation ``eq-notes-objective`` of the book.

    Writes the sampling distribution with frozen parameters :math:`\bar\theta`,

    .. math:: \tilde J(\theta; \bar\theta)
              = \sum_\tau P(\tau \mid \bar\theta) \sum_t w_t G_t \log \pi_\theta(a_t \mid s_t),

    (:math:`w_t = 1`, or :math:`\gamma^t` with ``gamma_t``) and shows

    * the fixed-sample gradient :math:`\nabla_\theta \tilde J(\theta; \bar\theta)|_{\bar\theta = \theta}`
      equals :math:`\nabla_\theta \mathbb{E}[G_0]` identically (SymPy);
    * the total gradient :math:`\nabla_\theta \tilde J(\theta; \theta)` does
      not: at the point ``at`` (default all logits 0, the uniform policy) the
      two are printed and differ.

    Default world: :func:`tiny_world` with slip :math:`\epsilon` and
    :math:`\gamma = 1` (without ``gamma_t`` the first claim needs
    :math:`\gamma = 1`, see :func:`missing_discount_weight`).  ``holds`` is
    True when both are proved.
    """
    mdp = tiny_world(gamma=1) if mdp is None else as_symbolic_mdp(mdp)
    policy = as_symbolic_policy(mdp, policy)
    if not policy.parameters:
        raise ValueError("surrogate_gradient needs a parameterised policy ('softmax' or 'probabilities')")
    sampling = policy.frozen()
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    gamma = mdp.gamma

    def inner(t):  # sum_t w_t G_t log pi_theta(a_t|s_t)
        returns = t.returns(gamma)
        return sp.Add(*[(gamma ** k if gamma_t else 1) * returns[k] * policy.log(s, a)
                        for k, (s, a) in enumerate(zip(t.states, t.actions))])

    frozen_probability = [p.xreplace(dict(zip(policy.variables, sampling.variables))) for _, p in pairs]
    surrogate_frozen = sp.Add(*[q * inner(t) for (t, _), q in zip(pairs, frozen_probability)])
    back = dict(zip(sampling.variables, policy.variables))
    fixed = policy.grad(surrogate_frozen).xreplace(back).applyfunc(sp.cancel)
    objective = sp.Add(*[p * t.total_return(gamma) for t, p in pairs])
    true_gradient = policy.grad(objective).applyfunc(sp.cancel)
    holds_fixed = _all_zero(fixed - true_gradient)
    surrogate = sp.Add(*[p * inner(t) for t, p in pairs])
    total = policy.grad(surrogate)
    point = {**policy.point(at), **{s: sp.Rational(1, 5) for s in mdp.parameters}}
    total_at = total.xreplace(point).applyfunc(lambda e: sp.expand_log(sp.simplify(e), force=True))
    true_at = true_gradient.xreplace(point).applyfunc(sp.simplify)
    gap = (total_at - true_at).applyfunc(sp.simplify)
    differs = any(_definitely_nonzero(e) for e in gap)
    weight = r"\gamma^t " if gamma_t else ""
    where = ", ".join(f"{s} = {v}" for s, v in point.items() if s in mdp.parameters)
    where_math = r",\ ".join(f"{to_latex(s)} = {to_latex(v)}" for s, v in point.items() if s in mdp.parameters) or None
    steps = (
        _line(r"\tilde J(\theta; \bar\theta)",
              r"\sum_\tau P(\tau \mid \bar\theta) \sum_t " + weight + r"G_t \log \pi_\theta(a_t \mid s_t)"),
        _line(r"\nabla_\theta \tilde J(\theta; \bar\theta)\big|_{\bar\theta = \theta}",
              r"\mathbb{E}_{\tau \sim \pi_\theta}\Big[\sum_t " + weight
              + r"G_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big] = \nabla_\theta \mathbb{E}[G_0]",
              "SymPy, identically"),
        _line(r"\nabla_\theta \tilde J(\theta; \theta)",
              r"\nabla_\theta \mathbb{E}[G_0] + \sum_\tau \nabla_\theta P(\tau \mid \theta) \sum_t "
              + weight + r"G_t \log \pi_\theta(a_t \mid s_t)"),
        _line(r"\nabla_\theta \mathbb{E}[G_0]\big|_{\theta = 0}" if at is None else r"\nabla_\theta \mathbb{E}[G_0]",
              to_latex(true_at.T), math=where_math),
        _line(r"\nabla_\theta \tilde J(\theta; \theta)\big|_{\theta = 0}" if at is None
              else r"\nabla_\theta \tilde J(\theta; \theta)", to_latex(total_at.T)),
    )
    notes = (
        f"world: {mdp.name}; gamma = {gamma}; weights {'gamma^t' if gamma_t else '1'}; "
        f"{len(pairs)} trajectories of at most {horizon} steps"
        + (f"; dynamics at {where}" if where else ""),
        f"fixed-sample gradient equals grad E[G_0] identically: {holds_fixed}",
        f"at theta = {'0' if at is None else at}: grad E[G_0] = {[round(float(x), 6) for x in true_at]}",
        f"at theta = {'0' if at is None else at}: total gradient of the surrogate = "
        f"{[round(float(x), 6) for x in total_at]} (differs: {differs})",
    )
    return Derivation("The notes' J is a surrogate: only its fixed-sample gradient is the policy gradient",
                      r"\nabla_\theta \tilde J(\theta; \bar\theta)\big|_{\bar\theta=\theta} "
                      r"= \nabla_\theta \mathbb{E}[G_0] \ne \nabla_\theta \tilde J(\theta; \theta)",
                      fixed, true_gradient, holds_fixed and differs, steps, notes,
                      {"fixed_sample_gradient": fixed, "true_gradient": true_gradient, "total_gradient": total,
                       "true_gradient_at_point": true_at, "total_gradient_at_point": total_at,
                       "fixed_equals_true": holds_fixed, "total_differs": differs, "surrogate": surrogate,
                       "point": point, "policy": policy, "trajectories": pairs})



def bellman_check(
    world: GridWorld | None = None, slip: Any = None, gamma: Any = None, policy: Any = None, sweeps: int = 25,
    tol: float = 1e-12,
) -> Derivation:
    r"""Exact rational Bellman values against the floating-point solvers on a grid world.

    Builds the world twice: exactly (:meth:`SymbolicMDP.from_grid` with a
    rational ``slip`` and ``gamma``) and in floats (``world.to_mdp()`` of the
    same grid with ``float(slip)``), then compares

    * :math:`V^\pi` of ``policy`` (default uniform) from the exact linear
      solve with :func:`~reinforce_edu.values.policy_evaluation`;
    * :math:`V^*` from :func:`exact_optimal_values` (certified by the exact
      Bellman optimality equation) with the float policy iteration of
      :func:`~reinforce_edu.solvers.solve` (exact up to roundoff; value iteration's midpoint is only
      certified to its span bound, which at :math:`\gamma = 0.99` and roundoff-sized spans is about
      :math:`10^{-12}`);
    * the first ``sweeps`` exact value-iteration sweeps with the float
      :func:`~reinforce_edu.solvers.value_iteration` sweeps' ``history``.

    ``holds`` when every difference is at most ``tol`` and the certificate
    holds.  Default world: ``figure1_world()`` (slip 0, :math:`\gamma = 1`);
    pass ``slip=Rational(1, 5)`` for the slippery variant.
    """
    world = figure1_world() if world is None else world
    slip = _rational(world.slip if slip is None else slip)
    gamma = _rational(world.gamma if gamma is None else gamma)
    exact = SymbolicMDP.from_grid(world, slip=slip, gamma=gamma)
    floats = dataclasses.replace(world, slip=float(slip), gamma=float(gamma)).to_mdp()
    if policy is None:
        policy = np.full((exact.n_states, exact.n_actions), sp.Rational(1, exact.n_actions), dtype=object)
    v_pi = exact_policy_values(exact, policy)
    v_pi_float = policy_evaluation(floats, np.asarray(policy, dtype=np.float64))
    optimum = exact_optimal_values(exact)
    result = value_iteration(floats, tol=1e-14, max_sweeps=100_000, keep_history=True)
    v_star_float = solve(floats, "policy_iteration").values
    exact_sweeps = exact_value_iteration(exact, sweeps=min(sweeps, result.sweeps))
    as_float = lambda m: np.array([float(x) for x in m])  # noqa: E731
    diff_pi = float(np.max(np.abs(as_float(v_pi) - v_pi_float)))
    diff_star = float(np.max(np.abs(as_float(optimum.values) - v_star_float)))
    diff_sweeps = float(max(np.max(np.abs(as_float(v) - result.history[k])) for k, v in enumerate(exact_sweeps)))
    holds = optimum.certified and max(diff_pi, diff_star, diff_sweeps) <= tol
    start = world.state_index(world.start)
    steps = (
        _line(r"(I - \gamma P_\pi) V^\pi", r"r_\pi", "exact rational LU solve"),
        _line(r"V^\pi(s_0)", to_latex(v_pi[start]) + rf" \approx {float(v_pi[start]):.12f}",
              f"float solver: {v_pi_float[start]:.12f}"),
        _line(r"V^*(s)", r"\max_a \sum_{s'} P(s' \mid s, a)\,[R(s, a, s') + \gamma V^*(s')]",
              "checked exactly for every s"),
        _line(r"V^*(s_0)", to_latex(optimum.values[start]) + rf" \approx {float(optimum.values[start]):.12f}",
              f"policy iteration: {v_star_float[start]:.12f}"),
    )
    notes = (
        f"world: {world.name}, slip = {slip}, gamma = {gamma}; {exact.n_states} states",
        f"max |V^pi exact - policy_evaluation| = {diff_pi:.3g}",
        f"max |V* exact - policy iteration| = {diff_star:.3g}; Bellman optimality equation exact: {optimum.certified}",
        f"max over the first {len(exact_sweeps) - 1} sweeps |V_k exact - V_k float| = {diff_sweeps:.3g}",
    )
    return Derivation("Exact Bellman values match the floating-point solvers",
                      r"V_{\mathrm{exact}} = V_{\mathrm{float}} \pm 10^{-12}",
                      optimum.values, sp.Matrix(v_star_float), holds, steps, notes,
                      {"exact_mdp": exact, "policy_values": v_pi, "policy_values_float": v_pi_float, "optimum": optimum,
                       "value_iteration": result, "exact_sweeps": exact_sweeps, "policy_difference": diff_pi,
                       "optimal_difference": diff_star, "sweep_difference": diff_sweeps})


__all__ = [
    "bellman_check", "deterministic_trajectory_probability", "log_derivative_trick", "softmax_log_derivative",
    "softmax_loss_gradient", "sum_of_trajectory_probabilities", "surrogate_gradient",
]
