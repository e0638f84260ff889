r"""The properties of issue 3 as plain functions, parameterised by the implementation under test.

Each ``check_*`` function takes a drawn :class:`~reinforce_edu.strategies.Problem` (and a
seed where it samples) plus the implementation it tests, and raises
``AssertionError`` with the numbers when the property fails.  The same
functions run against the real library (``test_properties*.py``) and against
deliberately broken implementations (``test_properties_catch_bugs.py``).

Statistical bounds (false-failure probability)
----------------------------------------------
Every statistical assertion has a false-failure probability below
:math:`10^{-6}` *per test*, whatever the profile: a test runs at most
``EXAMPLE_BUDGET = 1000`` examples (the ``thorough`` profile's maximum), so
each example gets :math:`\delta = 10^{-9}`, split evenly over the individual
inequalities it checks (a union bound).  The ``ci`` profile is derandomized
and the seeds are drawn by Hypothesis, so every run is identical.

Why Bernstein and not the CLT.  The CLT's :math:`z = 4.89` for a two-sided
:math:`10^{-6}` is only approximate at moderate ``N`` (a Berry-Esseen error
of order :math:`N^{-1/2}` swamps :math:`10^{-6}`), and Chebyshev's rigorous
:math:`z = 1000` is useless.  Bernstein's inequality is rigorous and almost as
tight: for i.i.d. :math:`X_i` with variance :math:`\sigma^2` and
:math:`|X_i - \mu| \le b`,

.. math:: P\big(|\bar X_N - \mu| \ge t\big) \le 2 \exp\Big(-\frac{N t^2}{2\sigma^2 + 2 b t / 3}\Big),

so with :math:`L = \ln(2/\delta)`

.. math:: |\bar X_N - \mu| \le \sqrt{2 L}\,\frac{\sigma}{\sqrt N} + \frac{2 b L}{3 N}
          \quad\text{with probability} \ge 1 - \delta.

That is ``z * sigma / sqrt(N)`` with :math:`z = \sqrt{2L}` (6.5 for
:math:`\delta = 10^{-9}`) plus a range term that fades like :math:`1/N`.
Both :math:`\sigma` (the EXACT standard deviation) and :math:`b` (the exact
largest deviation) come from enumerating every trajectory.

The :math:`1/\sqrt N` rate.  :math:`\mathbb{E}[(\bar X_N - \mu)^2] = \sigma^2/N`
exactly, so the test compares the mean squared error over ``K`` seeds at
``N`` and ``16 N`` with :math:`\sigma^2/N` and :math:`\sigma^2/(16N)`.  The
returns of a world with integer (or half-integer) rewards and
:math:`\gamma = 1` lie on a lattice, so the exact distribution of
:math:`\bar X_N` is an ``N``-fold convolution; from it, the exact moment
generating function of :math:`Y = (\bar X_N - \mu)^2`, and Chernoff's bound
:math:`P(\bar Y_K \ge y) \le \exp(-K \sup_{s > 0}[s y - \log \mathbb{E} e^{sY}])`
(and its lower-tail twin) gives a rigorous interval for the mean over ``K``
seeds.  The measured root-mean-square-error ratio (about 4) is reported.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from reinforce_edu.monte_carlo import estimate_expected_return, estimate_surrogate_objective
from reinforce_edu.objective import (
    expected_return,
    expected_return_gradient,
    return_moments,
    surrogate_moments,
    surrogate_objective,
    trajectory_surrogate,
)
from reinforce_edu.policies import softmax_policy
from reinforce_edu.returns import discounted_returns, discounted_returns_batch
from reinforce_edu.sampling import rollout_batch
from reinforce_edu.solvers import value_iteration
from reinforce_edu.trajectories import enumerate_trajectories
from reinforce_edu.values import action_values, policy_evaluation, v_from_q

#: Largest number of examples any profile runs per test (see conftest.py).
EXAMPLE_BUDGET = 1000
#: Largest false-failure probability of one statistical test.
FALSE_FAILURE_PER_TEST = 1e-6
#: False-failure probability of one example (all its checks together).
DELTA_PER_EXAMPLE = FALSE_FAILURE_PER_TEST / EXAMPLE_BUDGET


def float_slack(*scales: float) -> float:
    """Room for floating-point rounding (not for randomness): 1e-9 relative to the sizes involved."""
    return 1e-9 * (1.0 + sum(abs(float(s)) for s in scales))


# ----------------------------------------------------------------------------- bounds
def bernstein_radius(variance, bound, n: int, delta: float):
    r"""Two-sided Bernstein radius: :math:`|\bar X_n - \mu| \le t` with probability :math:`\ge 1 - \delta`.

    The one radius of the test suite (every statistical test imports it).  ``variance`` is :math:`\sigma^2`,
    ``bound`` is :math:`b \ge |X - \mu|` (numbers, or arrays of one shape: one radius per coordinate).  Bernstein's
    inequality :math:`P(|\bar X_n - \mu| \ge t) \le 2 \exp(-n t^2 / (2\sigma^2 + 2bt/3))` equals
    :math:`\delta` at the positive root of :math:`n t^2 = L (2\sigma^2 + 2bt/3)`, :math:`L = \ln(2/\delta)`:

    .. math:: t = \frac{bL}{3n} + \sqrt{\Big(\frac{bL}{3n}\Big)^2 + \frac{2\sigma^2 L}{n}}
              \;\le\; \sqrt{\frac{2\sigma^2 L}{n}} + \frac{2bL}{3n}.
    """
    L = math.log(2.0 / delta)
    linear = np.asarray(bound, dtype=np.float64) * L / (3.0 * n)
    radius = linear + np.sqrt(linear ** 2 + 2.0 * np.maximum(np.asarray(variance, dtype=np.float64), 0.0) * L / n)
    return float(radius) if radius.ndim == 0 else radius


def bernstein_z(delta: float) -> float:
    """The multiplier of sigma/sqrt(N) in :func:`bernstein_radius`."""
    return math.sqrt(2.0 * math.log(2.0 / delta))


# ------------------------------------------------------------------- exact distributions
@dataclass(frozen=True)
class ExactDistribution:
    """The exact law of a trajectory statistic: ``values`` (K,) or (K, p) with ``probabilities`` (K,)."""

    values: np.ndarray
    probabilities: np.ndarray

    @property
    def mean(self) -> np.ndarray:
        return np.tensordot(self.probabilities, self.values, axes=1)

    @property
    def variance(self) -> np.ndarray:
        return np.tensordot(self.probabilities, (self.values - self.mean) ** 2, axes=1)

    @property
    def bound(self) -> np.ndarray:
        """Largest :math:`|X - \\mu|` over the trajectories that can happen."""
        return np.max(np.abs(self.values - self.mean), axis=0)

    def central_moment(self, k: int) -> np.ndarray:
        return np.tensordot(self.probabilities, (self.values - self.mean) ** k, axes=1)


def exact_distribution(mdp, policy, horizon: int, statistic: Callable,
                       enumerator=enumerate_trajectories) -> ExactDistribution:
    """Enumerate every trajectory and apply ``statistic(trajectory)``."""
    values, probabilities = [], []
    for trajectory, probability in enumerator(mdp, policy, horizon):
        values.append(statistic(trajectory))
        probabilities.append(probability)
    return ExactDistribution(np.array(values, dtype=np.float64), np.array(probabilities, dtype=np.float64))


def return_statistic(mdp, returns=discounted_returns) -> Callable:
    def statistic(trajectory):
        g = returns(list(trajectory.rewards), mdp.gamma)
        return g[0] if len(g) else 0.0
    return statistic


def surrogate_statistic(mdp, policy) -> Callable:
    return lambda trajectory: trajectory_surrogate(trajectory, policy, mdp.gamma)


# ----------------------------------------------------------------------- implementations
def estimate_return(mdp, policy, n, seed, horizon) -> float:
    """The real Monte Carlo estimator of J (the library's)."""
    return estimate_expected_return(mdp, policy, n, seed=seed, horizon=horizon).value


def estimate_surrogate(mdp, policy, n, seed, horizon) -> float:
    """The real Monte Carlo estimator of the notes' surrogate (the library's)."""
    return estimate_surrogate_objective(mdp, policy, n, seed=seed, horizon=horizon).value


def estimator_with_returns(returns: Callable) -> Callable:
    """A Monte Carlo estimator of J that computes each episode's :math:`G_0` with ``returns(rewards, gamma)``."""
    def estimate(mdp, policy, n, seed, horizon) -> float:
        batch = rollout_batch(mdp, policy, n, seed=seed, horizon=horizon)
        totals = []
        for i in range(batch.n):
            rewards = list(batch.rewards[i, : batch.lengths[i]])
            g = returns(rewards, mdp.gamma)
            totals.append(g[0] if len(g) else 0.0)
        return float(np.mean(totals))
    return estimate


def _step_weights(returns: np.ndarray, states: np.ndarray, mask: np.ndarray, gamma: float,
                  reward_to_go: bool, baseline: np.ndarray | None) -> np.ndarray:
    r"""Weights :math:`w_t` of :math:`\nabla \log \pi(a_t \mid s_t)` for a padded batch (N, T).

    Reward-to-go: :math:`w_t = \gamma^t (G_t - b_t(s_t))`; full return:
    :math:`w_t = G_0 - b_t(s_t)`.  ``baseline[t, s]`` is :math:`b_t(s)` (zero when None).
    """
    n, T = returns.shape
    discount = gamma ** np.arange(T)
    if reward_to_go:
        weights = discount[None, :] * returns
    else:
        weights = np.repeat(returns[:, :1], T, axis=1) if T else returns.copy()
    if baseline is not None and T:
        b = baseline[np.arange(T)[None, :], states[:, :T]]
        weights = weights - (discount[None, :] if reward_to_go else 1.0) * b
    return np.where(mask, weights, 0.0)


def reinforce_gradient(mdp, logits, n, seed, horizon, reward_to_go: bool = True,
                       baseline: np.ndarray | None = None) -> np.ndarray:
    r"""The REINFORCE estimate: torch autograd of :math:`\frac1N \sum_i \sum_t w_t \log \pi_\theta(a_t \mid s_t)`.

    With the default weights :math:`w_t = \gamma^t G_t` its expectation is
    :math:`\nabla_\theta J` exactly (the policy gradient theorem, truncated at
    ``horizon``).  Returns an (S, A) array.
    """
    policy = softmax_policy(logits)
    batch = rollout_batch(mdp, policy, n, seed=seed, horizon=horizon)
    theta = torch.tensor(np.asarray(logits, dtype=np.float64), requires_grad=True)
    if batch.actions.shape[1] == 0:
        return np.zeros_like(np.asarray(logits, dtype=np.float64))
    returns = batch.returns(mdp.gamma)
    weights = torch.tensor(_step_weights(returns, batch.states, batch.mask, mdp.gamma, reward_to_go, baseline))
    log_probs = torch.log_softmax(theta, dim=1)[torch.as_tensor(batch.states[:, :-1]), torch.as_tensor(batch.actions)]
    mask = torch.as_tensor(batch.mask)
    surrogate = (weights * torch.where(mask, log_probs, torch.zeros_like(log_probs))).sum() / n
    (gradient,) = torch.autograd.grad(surrogate, theta)
    return gradient.numpy()


@dataclass(frozen=True)
class EnumeratedTrajectories:
    """Every trajectory of a problem as padded arrays (K trajectories, H steps), with exact probabilities."""

    states: np.ndarray  # (K, H + 1), the last state repeated after the end
    actions: np.ndarray  # (K, H), 0 on padding
    rewards: np.ndarray  # (K, H), 0 on padding
    mask: np.ndarray  # (K, H), True where the step happened
    probabilities: np.ndarray  # (K,)
    dynamics: np.ndarray  # (K,): rho_0(s_0) prod_t P(s_{t+1} | s_t, a_t), the part that does not depend on theta


def enumerate_arrays(mdp, policy, horizon: int, enumerator=enumerate_trajectories) -> EnumeratedTrajectories:
    pairs = list(enumerator(mdp, policy, horizon))
    K, H = len(pairs), max(1, horizon)
    states = np.zeros((K, H + 1), dtype=np.int64)
    actions = np.zeros((K, H), dtype=np.int64)
    rewards = np.zeros((K, H))
    mask = np.zeros((K, H), dtype=bool)
    dynamics = np.zeros(K)
    for k, (trajectory, _) in enumerate(pairs):
        T = trajectory.length
        states[k, : T + 1] = trajectory.states
        states[k, T + 1:] = trajectory.states[-1]
        actions[k, :T] = trajectory.actions
        rewards[k, :T] = trajectory.rewards
        mask[k, :T] = True
        d = float(mdp.initial[trajectory.states[0]])
        for t, a in enumerate(trajectory.actions):
            d *= mdp.transitions[trajectory.states[t], a, trajectory.states[t + 1]]
        dynamics[k] = d
    return EnumeratedTrajectories(states, actions, rewards, mask, np.array([p for _, p in pairs]), dynamics)


def per_trajectory_gradients(enumerated: EnumeratedTrajectories, policy: np.ndarray, gamma: float,
                             reward_to_go: bool = True, baseline: np.ndarray | None = None) -> np.ndarray:
    r"""Each trajectory's gradient estimate, shape (K, S * A).

    :math:`\sum_t w_t (\mathrm{onehot}(a_t) - \pi(\cdot \mid s_t))`, in row :math:`s_t`.
    """
    e = enumerated
    K, H = e.actions.shape
    returns = discounted_returns_batch(e.rewards, e.mask, gamma)
    weights = _step_weights(returns, e.states, e.mask, gamma, reward_to_go, baseline)  # (K, H)
    S, A = policy.shape
    gradient = np.zeros((K, S, A))
    rows = np.repeat(np.arange(K), H)
    s_flat, a_flat, w_flat = e.states[:, :H].ravel(), e.actions.ravel(), weights.ravel()
    # d log softmax(theta_s)_a / d theta_s = onehot(a) - pi(.|s)
    np.add.at(gradient, (rows, s_flat), -w_flat[:, None] * policy[s_flat])
    np.add.at(gradient, (rows, s_flat, a_flat), w_flat)
    return gradient.reshape(K, S * A)


def enumerated_return_gradient(mdp, logits, horizon: int,
                               enumerated: EnumeratedTrajectories | None = None) -> np.ndarray:
    r"""Autograd through the exact enumerated :math:`J(\theta) = \sum_\tau P(\tau \mid \theta) G_0(\tau)`."""
    e = enumerate_arrays(mdp, softmax_policy(logits), horizon) if enumerated is None else enumerated
    theta = torch.tensor(np.asarray(logits, dtype=np.float64), requires_grad=True)
    log_policy = torch.log_softmax(theta, dim=1)[torch.as_tensor(e.states[:, :-1]), torch.as_tensor(e.actions)]
    log_policy = torch.where(torch.as_tensor(e.mask), log_policy, torch.zeros_like(log_policy)).sum(dim=1)
    probability = torch.as_tensor(e.dynamics) * torch.exp(log_policy)  # rho_0 prod P  x  prod_t pi_theta(a_t|s_t)
    returns = discounted_returns_batch(e.rewards, e.mask, mdp.gamma)
    total = (probability * torch.as_tensor(returns[:, 0])).sum()
    (gradient,) = torch.autograd.grad(total, theta)
    return gradient.numpy()


def remaining_horizon_baseline(mdp, policy, horizon: int) -> np.ndarray:
    r""":math:`b_t(s) = V_{H-t}(s)`, the value with the steps that remain, shape (H, S)."""
    return np.array([policy_evaluation(mdp, policy, horizon=horizon - t) for t in range(horizon)])


# ------------------------------------------------------------------------ the properties
def check_probabilities_sum_to_one(problem, enumerator=enumerate_trajectories) -> None:
    """Trajectory probabilities (terminated and truncated) sum to one."""
    total = math.fsum(p for _, p in enumerator(problem.mdp, problem.policy, problem.horizon))
    assert abs(total - 1.0) <= 1e-12, f"trajectory probabilities sum to {total!r}, not 1 ({problem})"


def check_enumeration_matches_dp(problem, enumerator=enumerate_trajectories, returns=discounted_returns) -> None:
    """J and the notes' surrogate by enumeration equal the dynamic programmes (expected_return, surrogate_objective)."""
    mdp, policy, horizon = problem.mdp, problem.policy, problem.horizon
    pairs = list(enumerator(mdp, policy, horizon))
    j_enum, s_enum = [], []
    for trajectory, p in pairs:
        g = returns(list(trajectory.rewards), mdp.gamma)
        j_enum.append(p * (g[0] if len(g) else 0.0))
        steps = enumerate(zip(trajectory.states, trajectory.actions))
        s_enum.append(p * sum(g[t] * math.log(policy[s, a]) for t, (s, a) in steps))
    j_enum, s_enum = math.fsum(j_enum), math.fsum(s_enum)
    j_dp = expected_return(mdp, policy, horizon)
    s_dp = surrogate_objective(mdp, policy, horizon)
    assert abs(j_enum - j_dp) <= float_slack(j_dp, horizon * np.abs(mdp.rewards).max()), \
        f"J: enumeration {j_enum} != DP {j_dp}"
    assert abs(s_enum - s_dp) <= float_slack(s_dp, 100 * horizon * np.abs(mdp.rewards).max()), \
        f"surrogate: enumeration {s_enum} != DP {s_dp}"


def check_mc_estimate(problem, seed: int, estimator: Callable = estimate_return, statistic: str = "return",
                      n: int = 4000) -> dict:
    r"""A Monte Carlo estimate lies within the Bernstein radius of the exact enumerated value.

    :math:`|\hat J_N - J| \le \sqrt{2L}\,\sigma/\sqrt N + 2bL/(3N)` with the
    exact :math:`\sigma` and :math:`b`, :math:`\delta = 10^{-9}` (one check per
    example).  Returns the numbers (for reports).
    """
    mdp, policy, horizon = problem.mdp, problem.policy, problem.horizon
    stat = return_statistic(mdp) if statistic == "return" else surrogate_statistic(mdp, policy)
    law = exact_distribution(mdp, policy, horizon, stat)
    mean, variance, bound = float(law.mean), float(law.variance), float(law.bound)
    # The library's exact moments (return_moments / surrogate_moments) are the same numbers.
    moments = return_moments(mdp, policy, horizon) if statistic == "return" else surrogate_moments(mdp, policy, horizon)
    assert abs(moments.mean - mean) <= float_slack(mean, bound) \
        and abs(moments.variance - variance) <= float_slack(variance, bound**2)
    estimate = estimator(mdp, policy, n, seed, horizon)
    radius = bernstein_radius(variance, bound, n, DELTA_PER_EXAMPLE)
    error = abs(estimate - mean)
    assert error <= radius + float_slack(mean, bound), (
        f"Monte Carlo {statistic} estimate {estimate!r} is {error:.4g} from the exact value {mean!r}; the Bernstein "
        f"radius is {radius:.4g} (sigma = {math.sqrt(variance):.4g}, b = {bound:.4g}, N = {n}, "
        f"delta = {DELTA_PER_EXAMPLE:g})"
    )
    return {"estimate": estimate, "exact": mean, "error": error, "radius": radius, "sigma": math.sqrt(variance)}


def check_gradient_unbiased(problem, seed: int, gradient_estimator: Callable = reinforce_gradient, n: int = 4000,
                            reward_to_go: bool = True, use_baseline: bool = False) -> dict:
    r"""The REINFORCE gradient estimate matches the exact gradient, parameter by parameter.

    The exact per-trajectory estimates are enumerated; their mean must equal
    :func:`expected_return_gradient` (DP) and autograd through the enumerated
    :math:`J` (to rounding), and the sampled estimate must lie within the
    Bernstein radius of each parameter's exact variance, with the per-example
    :math:`\delta` split over the ``S * A`` parameters (union bound).
    """
    mdp, logits, horizon = problem.mdp, problem.logits, problem.horizon
    policy = softmax_policy(logits)
    baseline = remaining_horizon_baseline(mdp, policy, horizon) if use_baseline else None
    enumerated = enumerate_arrays(mdp, policy, horizon)
    law = ExactDistribution(per_trajectory_gradients(enumerated, policy, mdp.gamma, reward_to_go, baseline),
                            enumerated.probabilities)
    exact_dp = expected_return_gradient(mdp, logits, horizon).numpy().ravel()
    exact_enum = enumerated_return_gradient(mdp, logits, horizon, enumerated).ravel()
    scale = float(np.abs(exact_dp).max()) + float(law.bound.max())
    assert np.allclose(law.mean, exact_dp, rtol=0, atol=float_slack(scale)), \
        f"mean of the per-trajectory estimates {law.mean} != DP gradient {exact_dp}"
    assert np.allclose(exact_enum, exact_dp, rtol=0, atol=float_slack(scale)), \
        f"autograd through enumerated J {exact_enum} != DP gradient {exact_dp}"
    estimate = gradient_estimator(mdp, logits, n, seed, horizon, reward_to_go=reward_to_go, baseline=baseline)
    estimate = np.asarray(estimate).ravel()
    delta = DELTA_PER_EXAMPLE / exact_dp.size
    radii = np.array([bernstein_radius(v, b, n, delta) for v, b in zip(law.variance, law.bound)])
    errors = np.abs(estimate - exact_dp)
    bad = errors > radii + float_slack(scale)
    assert not bad.any(), (
        f"gradient estimate off at parameters {np.flatnonzero(bad).tolist()}: estimate {estimate[bad]}, "
        f"exact {exact_dp[bad]}, "
        f"radius {radii[bad]} (N = {n}, delta per parameter = {delta:g})"
    )
    return {"estimate": estimate, "exact": exact_dp, "radii": radii, "errors": errors}


def gradient_variances(problem) -> dict:
    r"""Exact means and per-parameter variances of the gradient estimators (enumeration).

    Estimators: ``full`` (:math:`\sum_t G_0 \nabla \log \pi_t`), ``to_go``
    (:math:`\sum_t \gamma^t G_t \nabla \log \pi_t`), ``to_go_value``
    (baseline :math:`b_t(s) = V_{H-t}(s)`), and the optimal constant
    baseline per parameter for each of ``full`` and ``to_go``:
    :math:`b_i^* = \mathbb{E}[A_i B_i] / \mathbb{E}[B_i^2]` with :math:`A_i`
    the estimate and :math:`B_i = \sum_t c_t \nabla_i \log \pi_t` the
    baseline's multiplier (:math:`\mathbb{E}[B_i] = 0`), which gives
    :math:`\mathrm{Var}(A_i - b_i^* B_i) = \mathrm{Var}(A_i) - \mathbb{E}[A_i B_i]^2/\mathbb{E}[B_i^2]
    \le \mathrm{Var}(A_i)`.
    """
    mdp, logits, horizon = problem.mdp, problem.logits, problem.horizon
    policy = softmax_policy(logits)
    value_baseline = remaining_horizon_baseline(mdp, policy, horizon)
    ones = np.ones((horizon, mdp.n_states))
    enumerated = enumerate_arrays(mdp, policy, horizon)
    probabilities = enumerated.probabilities

    def law(reward_to_go, baseline):
        return per_trajectory_gradients(enumerated, policy, mdp.gamma, reward_to_go, baseline)

    out = {}
    for name, rtg in (("full", False), ("to_go", True)):
        A = law(rtg, None)
        # A - B = the estimator with baseline b = 1 everywhere, so B = A - law(rtg, ones).
        B = A - law(rtg, ones)
        mean_B = probabilities @ B
        second_B = probabilities @ (B * B)
        cross = probabilities @ (A * B)
        b_star = np.divide(cross, second_B, out=np.zeros_like(cross), where=second_B > 0)
        C = A - b_star[None, :] * B
        for key, values in ((name, A), (name + "_optimal_constant", C)):
            mean = probabilities @ values
            out[key] = {"mean": mean, "variance": probabilities @ (values - mean) ** 2}
        out[name + "_baseline_multiplier_mean"] = mean_B
    values = law(True, value_baseline)
    mean = probabilities @ values
    out["to_go_value"] = {"mean": mean, "variance": probabilities @ (values - mean) ** 2}
    out["exact_gradient"] = expected_return_gradient(mdp, logits, horizon).numpy().ravel()
    return out


def check_variance_reduction(problem) -> dict:
    """Reward-to-go and baselines keep the exact expected gradient; the optimal constant baseline never adds variance.

    Returns the measured total-variance ratios (reward-to-go / full return,
    value baseline / reward-to-go, optimal constant / none) for reporting.
    """
    v = gradient_variances(problem)
    exact = v["exact_gradient"]
    scale = float(np.abs(exact).max()) + 1.0
    for key in ("full", "to_go", "to_go_value", "full_optimal_constant", "to_go_optimal_constant"):
        assert np.allclose(v[key]["mean"], exact, rtol=0, atol=float_slack(100 * scale)), \
            f"estimator {key!r} has mean {v[key]['mean']}, but the exact gradient is {exact}"
    for key in ("full", "to_go"):
        assert np.allclose(v[key + "_baseline_multiplier_mean"], 0.0, atol=float_slack(100 * scale)), \
            f"E[sum_t c_t grad log pi] = {v[key + '_baseline_multiplier_mean']} is not zero"
        reduced, plain = v[key + "_optimal_constant"]["variance"], v[key]["variance"]
        worse = reduced > plain + float_slack(100 * scale**2)
        assert not worse.any(), (f"optimal constant baseline increased the variance of {key!r} at "
                                 f"{np.flatnonzero(worse)}: {reduced[worse]} > {plain[worse]}")

    def ratio(a, b):
        total_b = float(np.sum(v[b]["variance"]))
        return float(np.sum(v[a]["variance"])) / total_b if total_b > 0 else float("nan")

    return {
        "to_go / full": ratio("to_go", "full"),
        "value baseline / to_go": ratio("to_go_value", "to_go"),
        "optimal constant / full": ratio("full_optimal_constant", "full"),
        "optimal constant / to_go": ratio("to_go_optimal_constant", "to_go"),
    }


def check_v_is_sum_pi_q(problem) -> None:
    r""":math:`V(s) = \sum_a \pi(a \mid s) Q(s, a)`, with the horizon and (when :math:`\gamma < 1`) without."""
    mdp, policy, horizon = problem.mdp, problem.policy, problem.horizon
    cases = [horizon] + ([None] if mdp.gamma < 1 else [])
    for h in cases:
        values = policy_evaluation(mdp, policy, horizon=h)
        q = action_values(mdp, policy, horizon=h)
        recombined = np.where(mdp.terminal, 0.0, v_from_q(policy, q))
        assert np.allclose(values, recombined, rtol=0, atol=float_slack(np.abs(values).max())), \
            f"V != sum_a pi Q (horizon {h}): {values} vs {recombined}"


def check_value_iteration_beats_every_deterministic_policy(mdp, solver=value_iteration) -> None:
    r"""Value iteration's greedy policy is at least as good as every deterministic policy, in every state.

    By brute force over the deterministic policies, with :math:`\gamma < 1`.
    """
    result = solver(mdp, tol=1e-12)
    greedy_values = policy_evaluation(mdp, result.policy)
    live = np.flatnonzero(~mdp.terminal)
    best = np.full(mdp.n_states, -np.inf)
    scale = float(np.abs(mdp.rewards).max()) / (1.0 - mdp.gamma) + 1.0
    for choice in itertools.product(range(mdp.n_actions), repeat=len(live)):
        actions = np.zeros(mdp.n_states, dtype=int)
        actions[live] = choice
        policy = np.eye(mdp.n_actions)[actions]
        values = policy_evaluation(mdp, policy)
        best = np.maximum(best, values)
        worse = greedy_values < values - 1e-9 * scale
        assert not worse.any(), \
            f"deterministic policy {choice} beats the greedy policy at states {np.flatnonzero(worse)}"
    assert np.allclose(greedy_values, best, rtol=0, atol=1e-8 * scale), \
        f"greedy values {greedy_values} != best deterministic {best}"
    assert np.allclose(result.values, best, rtol=0, atol=1e-8 * scale), \
        f"value iteration {result.values} != best deterministic {best}"


# ------------------------------------------------------------------------ the 1/sqrt(N) rate
def lattice_distribution(law: ExactDistribution, step: float = 0.5) -> tuple[int, np.ndarray] | None:
    """``(offset, pmf)`` with ``values = (offset + k) * step``, or None when the values are not on that lattice."""
    units = law.values / step
    rounded = np.round(units)
    if np.max(np.abs(units - rounded)) > 1e-9:
        return None
    k = rounded.astype(np.int64)
    offset = int(k.min())
    pmf = np.zeros(int(k.max()) - offset + 1)
    np.add.at(pmf, k - offset, law.probabilities)
    return offset, pmf


def _convolve_power(pmf: np.ndarray, n: int) -> np.ndarray:
    """The n-fold convolution of a pmf, by repeated squaring.

    Direct (not FFT) convolution: products and sums of non-negative numbers,
    so an impossible value never gets spurious probability (FFT round-off
    would put ~1e-17 everywhere, which a Chernoff bound would notice).
    """
    result, base = np.array([1.0]), pmf
    while n:
        if n & 1:
            result = np.convolve(result, base)
        n >>= 1
        if n:
            base = np.convolve(base, base)
    return result / result.sum()


def squared_error_law(law: ExactDistribution, n: int, step: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    r"""The exact law of :math:`Y = (\bar X_n - \mu)^2` for a lattice-valued :math:`X`: (values, probabilities)."""
    offset, pmf = lattice_distribution(law, step)
    total = _convolve_power(pmf, n)  # law of sum_i k_i
    means = (offset * n + np.arange(len(total))) * step / n
    keep = total > 0
    return (means[keep] - float(law.mean)) ** 2, total[keep]


def chernoff_interval(values: np.ndarray, probabilities: np.ndarray, k: int, delta: float) -> tuple[float, float]:
    r"""An interval that holds the mean of ``k`` i.i.d. copies of :math:`Y` with probability :math:`\ge 1 - 2\delta`.

    Chernoff: :math:`P(\bar Y_k \ge y) \le \exp(-k I(y))` for :math:`y > \mathbb{E} Y`
    and :math:`P(\bar Y_k \le y) \le \exp(-k I(y))` for :math:`y < \mathbb{E} Y`,
    with the exact rate :math:`I(y) = \sup_s [s y - \Lambda(s)]`,
    :math:`\Lambda(s) = \log \mathbb{E} e^{sY}` from the exact law.  By
    Legendre duality the sup at :math:`y = \Lambda'(s)` is
    :math:`s \Lambda'(s) - \Lambda(s)`, which grows with :math:`|s|`; a
    bisection over :math:`s` finds where it reaches :math:`\ln(1/\delta)/k`.
    """
    scale = float(probabilities @ values)
    y = values / scale  # units of the mean
    log_p = np.log(probabilities)
    need = math.log(1.0 / delta) / k

    def tilted(s):
        """(Lambda'(s), s Lambda'(s) - Lambda(s)): the tilted mean and the rate there."""
        z = log_p + s * y
        top = z.max()
        w = np.exp(z - top)
        total = w.sum()
        mean = float(w @ y / total)
        return mean, s * mean - (top + math.log(total))

    def solve(sign):
        s_hi = 1.0
        while tilted(sign * s_hi)[1] < need:
            s_hi *= 2.0
            if s_hi > 1e6:  # the rate never reaches the target: only the support bounds the mean
                return float(y.max()) if sign > 0 else float(y.min())
        s_lo = 0.0
        for _ in range(60):
            mid = 0.5 * (s_lo + s_hi)
            s_lo, s_hi = (mid, s_hi) if tilted(sign * mid)[1] < need else (s_lo, mid)
        return tilted(sign * s_hi)[0]  # at s_hi the rate is >= the target: a valid (slightly conservative) bound

    return solve(-1) * scale, solve(+1) * scale


def check_mc_error_rate(problem, seed: int, estimator: Callable = estimate_return, n: int = 16, factor: int = 16,
                        seeds: int = 2000) -> dict:
    r"""The Monte Carlo error shrinks like :math:`1/\sqrt N`: mean squared errors at ``n`` and ``factor * n``.

    For ``seeds`` independent runs at each size, the mean squared error must
    lie in the rigorous Chernoff interval (:func:`chernoff_interval`, from the
    exact law of the squared error) around :math:`\sigma^2/n` and
    :math:`\sigma^2/(16 n)`; four one-sided bounds share the example's
    :math:`\delta`.  Needs a lattice-valued return (:math:`\gamma = 1`,
    rewards multiples of 1/2).  Returns the measured RMSE ratio (about 4) and
    the rigorous interval it was bound to.
    """
    mdp, policy, horizon = problem.mdp, problem.policy, problem.horizon
    law = exact_distribution(mdp, policy, horizon, return_statistic(mdp))
    mean, variance = float(law.mean), float(law.variance)
    if lattice_distribution(law) is None:
        raise ValueError("check_mc_error_rate needs returns on the lattice of multiples of 1/2 "
                         "(gamma = 1, half-integer rewards)")
    sizes = (n, factor * n)
    rng = np.random.default_rng(seed)
    streams = rng.integers(0, 2**63 - 1, size=(2, seeds))
    if variance <= 1e-12:
        for size, column in zip(sizes, streams):
            for s in column[:10]:
                estimate = estimator(mdp, policy, size, int(s), horizon)
                assert abs(estimate - mean) <= float_slack(mean), \
                    f"a constant return {mean} was estimated as {estimate}"
        return {"ratio": float("nan")}
    delta = DELTA_PER_EXAMPLE / 4  # two sizes x two tails
    mse, intervals = [], []
    for size, column in zip(sizes, streams):
        errors = np.array([estimator(mdp, policy, size, int(s), horizon) - mean for s in column])
        mse.append(float(np.mean(errors**2)))
        values, probabilities = squared_error_law(law, size)
        intervals.append(chernoff_interval(values, probabilities, seeds, delta))
    for size, observed, (lo, hi) in zip(sizes, mse, intervals):
        assert lo - float_slack(variance) <= observed <= hi + float_slack(variance), (
            f"mean squared error over {seeds} seeds at N = {size} is {observed:.5g}; "
            f"sigma^2/N = {variance / size:.5g} and the "
            f"rigorous interval is [{lo:.5g}, {hi:.5g}]"
        )
    ratio = math.sqrt(mse[0] / mse[1])
    bound = (math.sqrt(intervals[0][0] / intervals[1][1]), math.sqrt(intervals[0][1] / max(intervals[1][0], 1e-300)))
    return {"ratio": ratio, "ratio_interval": bound, "mse": mse, "intervals": intervals,
            "sigma2_over_n": [variance / s for s in sizes]}
