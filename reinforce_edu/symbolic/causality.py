r"""The derivations of chapter 13 checked by SymPy on tiny worlds: causality (reward-to-go), baselines, and the
discount weight the notes' loop leaves out (with the Figure 1 world's exact gap).

Each check returns a :class:`~reinforce_edu.symbolic.identities.Derivation` whose ``holds`` SymPy proved; see
:mod:`reinforce_edu.symbolic` for the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
import sympy as sp

from ..gridworld import RIGHT, figure1_world
from ..mdp import as_mdp
from ..objective import expected_return_gradient, surrogate_gradient_fixed_sampling
from ..solvers import value_iteration
from .identities import (
    EPSILON,
    Derivation,
    _action_latex,
    _all_zero,
    _definitely_nonzero,
    _line,
    _rational,
    _short,
    _state_latex,
    _symbol,
    to_latex,
)
from .policies import SymbolicPolicy, as_symbolic_policy
from .trajectories import SymbolicTrajectory, enumerate_symbolic_trajectories
from .worlds import SymbolicMDP, as_symbolic_mdp, tiny_world


# ------------------------------------------------------------------- (4) causality and baselines
def _score(policy: SymbolicPolicy, trajectory: SymbolicTrajectory) -> list[sp.Matrix]:
    r""":math:`\nabla_\theta \log \pi_\theta(a_t \mid s_t)` for every step, reduced to lowest terms."""
    return [policy.grad(policy.log(s, a)).applyfunc(sp.cancel) for s, a in zip(trajectory.states, trajectory.actions)]


def _gradient_terms(mdp: SymbolicMDP, policy: SymbolicPolicy, horizon: int):
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    objective = sp.Add(*[p * t.total_return(mdp.gamma) for t, p in pairs])  # E[G_0]
    scores = [_score(policy, t) for t, _ in pairs]
    return pairs, objective, scores


def _expectation(pairs, scores, weight: Callable[[SymbolicTrajectory, int], sp.Expr], n: int) -> sp.Matrix:
    """:math:`\\sum_\\tau P(\\tau) \\sum_t w(\\tau, t) \\nabla \\log \\pi(a_t \\mid s_t)`."""
    total = sp.zeros(n, 1)
    for (t, p), score in zip(pairs, scores):
        for step, g in enumerate(score):
            total += p * weight(t, step) * g
    return total


def reward_to_go(mdp: Any = None, policy: Any = "softmax", horizon: int = 2) -> Derivation:
    r"""Show that the full-return and the reward-to-go estimators have the same mean, the policy gradient.

    Equation ``eq-reward-to-go`` of the book.

    .. math:: \mathbb{E}\Big[\sum_t G_0 \nabla \log \pi(a_t \mid s_t)\Big]
              = \mathbb{E}\Big[\sum_t \gamma^t G_t \nabla \log \pi(a_t \mid s_t)\Big] = \nabla \mathbb{E}[G_0].

    Exact sums over every trajectory of at most ``horizon`` steps, with the
    MDP's discount (default :func:`tiny_world`: symbolic :math:`\gamma` and
    slip :math:`\epsilon`).  The middle form drops the rewards before
    :math:`t` (causality: an action cannot change the past), so it is the
    reward-to-go estimator.
    """
    mdp = tiny_world() if mdp is None else as_symbolic_mdp(mdp)
    policy = as_symbolic_policy(mdp, policy)
    pairs, objective, scores = _gradient_terms(mdp, policy, horizon)
    n = len(policy.parameters)
    true_gradient = policy.grad(objective)
    full = _expectation(pairs, scores, lambda t, step: t.total_return(mdp.gamma), n)
    to_go = _expectation(pairs, scores, lambda t, step: mdp.gamma ** step * t.returns(mdp.gamma)[step], n)
    holds_full = _all_zero(full - true_gradient)
    holds_to_go = _all_zero(to_go - true_gradient)
    steps = (
        _line(r"\nabla_\theta \mathbb{E}[G_0]",
              r"\mathbb{E}\Big[G_0 \sum_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big]", "log-derivative trick"),
        _line("", r"\mathbb{E}\Big[\sum_t \Big(\sum_{k<t} \gamma^k r_k + \gamma^t G_t\Big) "
                  r"\nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big]"),
        _line("", r"\mathbb{E}\Big[\sum_t \gamma^t G_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big]",
              math=r"\text{past rewards drop out: } "
                   r"\mathbb{E}[\nabla_\theta \log \pi_\theta(a_t \mid s_t) \mid s_0, \ldots, s_t] = 0"),
        _line(r"\partial_{" + to_latex(policy.parameters[0]) + r"} \mathbb{E}[G_0]",
              _short(sp.factor(policy.display(true_gradient[0])), 300),
              "first component, SymPy"),
    )
    notes = (
        f"world: {mdp.name}; gamma = {mdp.gamma}; {len(pairs)} trajectories of at most {horizon} steps; {n} parameters",
        f"E[sum_t G_0 grad log pi] = grad E[G_0]: {holds_full}",
        f"E[sum_t gamma^t G_t grad log pi] = grad E[G_0]: {holds_to_go}",
    )
    return Derivation("Reward-to-go (causality)", r"\mathbb{E}\big[\textstyle\sum_t G_0 \nabla \log \pi_t\big] = "
                      r"\mathbb{E}\big[\textstyle\sum_t \gamma^t G_t \nabla \log \pi_t\big] = \nabla \mathbb{E}[G_0]",
                      sp.Matrix.hstack(full, to_go), sp.Matrix.hstack(true_gradient, true_gradient),
                      holds_full and holds_to_go,
                      steps, notes, {"true_gradient": true_gradient, "full_return": full, "reward_to_go": to_go,
                                     "trajectories": pairs, "policy": policy, "objective": objective})


def baseline_has_zero_mean(mdp: Any = None, policy: Any = "softmax", horizon: int = 2,
                           depends_on_action: bool = False) -> Derivation:
    r"""Show :math:`\mathbb{E}[\sum_t b(s_t) \nabla \log \pi(a_t \mid s_t)] = 0` for a symbolic baseline :math:`b(s)`.

    Equation ``eq-baseline`` of the book.

    One baseline symbol :math:`b(s)` per live state.  With
    ``depends_on_action=True`` the baseline is :math:`b(s, a)` instead, the
    claim is false, and ``holds`` is False: a baseline may depend on the
    state, never on the action it multiplies.
    """
    mdp = tiny_world() if mdp is None else as_symbolic_mdp(mdp)
    policy = as_symbolic_policy(mdp, policy)
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    scores = [_score(policy, t) for t, _ in pairs]
    baseline = {}
    for s in mdp.live_states:
        state = _state_latex(mdp.state_names[s])
        if depends_on_action:
            for a in range(mdp.n_actions):
                baseline[s, a] = _symbol(f"b({mdp.state_names[s]},{mdp.action_names[a]})",
                                         rf"b({state}, {_action_latex(mdp.action_names[a])})", real=True)
        else:
            baseline[s] = _symbol(f"b({mdp.state_names[s]})", rf"b({state})", real=True)

    def weight(t, step):
        key = (t.states[step], t.actions[step]) if depends_on_action else t.states[step]
        return baseline[key]

    lhs = _expectation(pairs, scores, weight, len(policy.parameters)).applyfunc(sp.cancel)
    holds = _all_zero(lhs)
    steps = (
        _line(r"\mathbb{E}\big[b(s_t) \nabla_\theta \log \pi_\theta(a_t \mid s_t)\big]",
              r"\mathbb{E}\Big[b(s_t) \sum_a \pi_\theta(a \mid s_t) "
              r"\frac{\nabla_\theta \pi_\theta(a \mid s_t)}{\pi_\theta(a \mid s_t)}\Big]"),
        _line("", r"\mathbb{E}\Big[b(s_t)\, \nabla_\theta \sum_a \pi_\theta(a \mid s_t)\Big] "
                  r"= \mathbb{E}[b(s_t) \nabla_\theta 1] = 0"),
        _line(r"\mathbb{E}\big[\textstyle\sum_t b" + ("(s_t, a_t)" if depends_on_action else "(s_t)")
              + r" \nabla_\theta \log \pi_t\big]",
              _short(policy.display(lhs.T), 300), "SymPy, exact sum"),
    )
    kind = "b(s, a) (depends on the action)" if depends_on_action else "b(s)"
    notes = (f"world: {mdp.name}; baseline {kind} with {len(baseline)} symbols; "
             f"{len(pairs)} trajectories of at most {horizon} steps",)
    return Derivation("A state-dependent baseline adds nothing to the expected gradient" if not depends_on_action else
                      "An action-dependent baseline changes the expected gradient",
                      r"\mathbb{E}\big[\textstyle\sum_t b(s_t) \nabla_\theta \log \pi_\theta(a_t \mid s_t)\big] = 0",
                      lhs, sp.zeros(*lhs.shape), holds, steps, notes, {"baseline": baseline, "policy": policy})


def missing_discount_weight(
    mdp: Any = None, policy: Any = "softmax", horizon: int = 2, gamma_value: Any = sp.Rational(1, 2), at: Any = None,
) -> Derivation:
    r"""The notes' loop drops :math:`\gamma^t`: its expected update is :math:`\nabla \mathbb{E}[G_0]` at
    :math:`\gamma = 1` only.

    With a symbolic :math:`\gamma` (the MDP's discount must be the symbol
    :data:`GAMMA`), the difference

    .. math:: D(\gamma, \theta) = \mathbb{E}\Big[\sum_t G_t \nabla \log \pi(a_t \mid s_t)\Big] - \nabla \mathbb{E}[G_0]
              = \mathbb{E}\Big[\sum_t (1 - \gamma^t) G_t \nabla \log \pi(a_t \mid s_t)\Big]

    is shown to vanish identically at :math:`\gamma = 1`, and to be non-zero
    at ``gamma_value`` and the parameter point ``at`` (default all logits 0).
    ``holds`` is True when both are proved (the claim is that the two differ
    for :math:`\gamma < 1`).  This is the point of Nota and Thomas (2020),
    "Is the Policy Gradient a Gradient?".
    """
    mdp = tiny_world() if mdp is None else as_symbolic_mdp(mdp)
    if not isinstance(mdp.gamma, sp.Symbol):
        raise ValueError(f"missing_discount_weight needs a symbolic discount (the MDP's gamma is {mdp.gamma}); "
                         "build it with gamma=GAMMA")
    gamma = mdp.gamma
    policy = as_symbolic_policy(mdp, policy)
    pairs, objective, scores = _gradient_terms(mdp, policy, horizon)
    n = len(policy.parameters)
    true_gradient = policy.grad(objective)
    notes_update = _expectation(pairs, scores, lambda t, step: t.returns(gamma)[step], n)
    difference = (notes_update - true_gradient).applyfunc(sp.cancel)
    at_one = difference.subs(gamma, 1).applyfunc(sp.cancel)
    equal_at_one = _all_zero(at_one)
    point = {**policy.point(at), **{s: sp.Rational(1, 5) for s in mdp.parameters if s != gamma},
             gamma: _rational(gamma_value)}
    numeric_difference = difference.xreplace(point).applyfunc(sp.simplify)
    numeric_true = true_gradient.xreplace(point).applyfunc(sp.simplify)
    differs = any(_definitely_nonzero(e) for e in numeric_difference)
    values = ", ".join(f"{s} = {v}" for s, v in point.items() if s in mdp.parameters)
    steps = (
        _line(r"\mathbb{E}\Big[\sum_t G_t \nabla_\theta \log \pi_t\Big] - \nabla_\theta \mathbb{E}[G_0]",
              r"\mathbb{E}\Big[\sum_t (1 - \gamma^t)\, G_t\, \nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big]"),
        _line(r"\text{at } \gamma = 1", "0",
              "SymPy, identically in theta" + (" and eta" if EPSILON in mdp.parameters else "")),
        _line(r"\text{at } \gamma = " + to_latex(_rational(gamma_value)), to_latex(numeric_difference.T),
              None if at is None else f"theta = {at}", r"\theta = 0" if at is None else None),
        _line(r"\nabla_\theta \mathbb{E}[G_0] \text{ there}", to_latex(numeric_true.T)),
    )
    notes = (
        f"world: {mdp.name}; {len(pairs)} trajectories of at most {horizon} steps; point: {values}",
        f"difference vanishes identically at gamma = 1: {equal_at_one}",
        f"difference at gamma = {gamma_value}: {[float(x) for x in numeric_difference]} (non-zero: {differs})",
    )
    return Derivation("Dropping gamma^t is exact only at gamma = 1",
                      r"\mathbb{E}\big[\textstyle\sum_t G_t \nabla \log \pi_t\big] = \nabla \mathbb{E}[G_0] "
                      r"\iff \gamma = 1 \text{ (here)}",
                      notes_update, true_gradient, equal_at_one and differs, steps, notes,
                      {"difference": difference, "difference_at_point": numeric_difference,
                       "true_gradient_at_point": numeric_true, "equal_at_gamma_one": equal_at_one,
                       "differs_below_one": differs, "point": point, "policy": policy})


@dataclass(frozen=True)
class DiscountGap:
    r"""One row of :func:`figure1_discount_gap`: the notes' expected update against :math:`\nabla J` at one policy.

    Attributes
    ----------
    policy_name : str
    logits : ndarray, shape (S, A)
    true_gradient : ndarray, shape (S, A)
        :math:`\nabla_\theta J` (autograd through the exact DP).
    notes_gradient : ndarray, shape (S, A)
        :math:`\mathbb{E}[\sum_t G_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)]`, no :math:`\gamma^t`.
    true_norm, notes_norm : float
    cosine : float
        Cosine similarity of the two.
    relative_difference : float
        :math:`\lVert g_{\mathrm{notes}} - \nabla J \rVert / \lVert \nabla J \rVert`.
    angle_degrees : float
    check_error : float
        Max abs difference between the :math:`\gamma^t`-weighted fixed-sample gradient and :math:`\nabla J`
        (should be ~1e-15).
    """

    policy_name: str
    logits: np.ndarray
    true_gradient: np.ndarray
    notes_gradient: np.ndarray
    true_norm: float
    notes_norm: float
    cosine: float
    relative_difference: float
    angle_degrees: float
    check_error: float


@dataclass(frozen=True)
class DiscountGapReport:
    """The rows of :func:`figure1_discount_gap` with a text and a Markdown table."""

    gamma: float
    rows: tuple[DiscountGap, ...]

    def markdown(self) -> str:
        head = ("| policy | ‖∇J‖ | ‖notes' update‖ | cosine | relative difference | angle (°) |\n"
                "|---|---|---|---|---|---|\n")
        body = "".join(
            f"| {r.policy_name} | {r.true_norm:.4f} | {r.notes_norm:.4f} | {r.cosine:.4f} "
            f"| {r.relative_difference:.4f} | {r.angle_degrees:.2f} |\n"
            for r in self.rows
        )
        return head + body

    _repr_markdown_ = markdown

    def __str__(self) -> str:
        lines = [f"notes' update (no gamma^t) vs grad J, Figure 1 world, gamma = {self.gamma}"]
        lines.append(f"{'policy':<34} {'|grad J|':>10} {'|notes|':>10} {'cosine':>8} {'rel.diff':>9} {'angle':>7}")
        for r in self.rows:
            lines.append(f"{r.policy_name:<34} {r.true_norm:>10.4f} {r.notes_norm:>10.4f} {r.cosine:>8.4f} "
                         f"{r.relative_difference:>9.4f} {r.angle_degrees:>7.2f}")
        return "\n".join(lines)


def figure1_discount_gap(gamma: float = 0.99, logits: Mapping[str, Any] | None = None,
                         world: Any = None) -> DiscountGapReport:
    r"""How far the notes' expected update is from :math:`\nabla J` on the Figure 1 world (numbers, not symbols).

    For each logits table, compares
    :func:`~reinforce_edu.objective.surrogate_gradient_fixed_sampling` with
    ``gamma_t=False`` (the notes' loop in expectation) against
    :func:`~reinforce_edu.objective.expected_return_gradient` (autograd
    through the exact DP), infinite horizon.

    Parameters
    ----------
    gamma : float
        Discount (the notes use 0.99).
    logits : mapping of name to (S, A) array, optional
        Default: the uniform policy (all zeros); "toward +5" (logit 1 for →,
        0.5 for ↑); "near-optimal" (2 on value iteration's greedy action);
        "random (seed 0)" (standard normal logits).
    world : GridWorld or TabularMDP, optional
        Default ``figure1_world(gamma=gamma)``.
    """
    mdp = as_mdp(figure1_world(gamma=gamma) if world is None else world).with_gamma(gamma)
    if logits is None:
        greedy = value_iteration(mdp).greedy_actions
        toward = np.zeros((mdp.n_states, mdp.n_actions))
        toward[:, RIGHT], toward[:, 1] = 1.0, 0.5
        logits = {
            "uniform (logits 0)": np.zeros((mdp.n_states, mdp.n_actions)),
            "toward +5 (→ 1, ↑ 0.5)": toward,
            "near-optimal (2 on greedy action)": 2.0 * np.eye(mdp.n_actions)[greedy],
            "random (seed 0)": np.random.default_rng(0).normal(size=(mdp.n_states, mdp.n_actions)),
        }
    rows = []
    for name, table in logits.items():
        table = np.asarray(table, dtype=np.float64)
        true = expected_return_gradient(mdp, table).numpy()
        notes = surrogate_gradient_fixed_sampling(mdp, table, gamma_t=False).numpy()
        weighted = surrogate_gradient_fixed_sampling(mdp, table, gamma_t=True).numpy()
        true_norm, notes_norm = float(np.linalg.norm(true)), float(np.linalg.norm(notes))
        cosine = float(np.sum(true * notes) / (true_norm * notes_norm)) if true_norm and notes_norm else float("nan")
        rows.append(DiscountGap(
            name, table, true, notes, true_norm, notes_norm, cosine,
            float(np.linalg.norm(notes - true) / true_norm) if true_norm else float("nan"),
            float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))),
            float(np.max(np.abs(weighted - true))),
        ))
    return DiscountGapReport(float(gamma), tuple(rows))


__all__ = [
    "DiscountGap", "DiscountGapReport", "baseline_has_zero_mean", "figure1_discount_gap", "missing_discount_weight",
    "reward_to_go",
]
