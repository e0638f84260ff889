r"""The objective: the expected return, the notes' surrogate, exact and estimated.

Two quantities carry the name "objective" in the book:

* the expected return (equation ``eq-expected-return``)

  .. math:: J(\pi) = \mathbb{E}_{\tau \sim \pi}[G_0] = \sum_\tau P(\tau)\, G_0(\tau),

  which is what we actually want to be large;

* the notes' quantity (equation ``eq-notes-objective``)

  .. math:: \tilde J(\theta) = \mathbb{E}_{\tau \sim \pi_\theta}\Big[\sum_t G_t \log \pi_\theta(a_t \mid s_t)\Big],

  a *surrogate*: its gradient with the sampling distribution held fixed is the
  policy gradient (chapter 14 explains why and what else it is not).

Each is computed three ways, which the tests check against each other:

* exactly by enumeration (``*_by_enumeration``) -- a sum over every
  trajectory, only possible on tiny worlds;
* exactly by dynamic programming over (time, state) -- polynomial, so it runs
  on a 20x20 grid with horizon 100;
* by Monte Carlo from ``N`` sampled trajectories (``estimate_*``), with a
  standard error.

The dynamic programmes accept a ``torch.Tensor`` policy as well as an array
and then return a differentiable tensor: autograd through them is the exact
policy gradient.

DP for the surrogate.  Conditioning on :math:`(s_t, a_t)`, the Markov property
gives :math:`\mathbb{E}[G_t \mid s_t, a_t] = Q_{H-t}(s_t, a_t)` (the action
value with :math:`H - t` steps left), so

.. math:: \tilde J = \sum_{t < H} \sum_s d_t(s) \sum_a \pi(a \mid s) \log \pi(a \mid s)\, Q_{H-t}(s, a),

with :math:`d_t(s)` the probability of being at non-terminal ``s`` at time
``t``.  Without a horizon the sum over ``t`` of :math:`d_t` is the expected
number of visits, :math:`\rho_0^\top (I - P_\pi)^{-1}` over the non-terminal
states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .envs import rollout_batch
from .mdp import TabularMDP, as_mdp, describe_loop, non_terminating_states, reachable_states
from .trajectories import DEFAULT_MAX_STEPS, ENUMERATION_LIMIT, Trajectory, enumerate_trajectories
from .values import _check_horizon

try:
    import torch
except ImportError:  # pragma: no cover - torch is a dependency
    torch = None


def _is_tensor(x: Any) -> bool:
    return torch is not None and isinstance(x, torch.Tensor)


def _prepare(world, policy):
    """The MDP and the policy, the policy kept as a tensor when it is one (for autograd)."""
    mdp = as_mdp(world)
    if _is_tensor(policy):
        mdp.check_policy(policy.detach().cpu().numpy())
        return mdp, policy, torch
    return mdp, mdp.check_policy(policy), np


def _constant(xp, array: np.ndarray, like):
    if xp is np:
        return np.asarray(array, dtype=np.float64)
    return torch.tensor(np.array(array), dtype=like.dtype, device=like.device)


def _policy_log_policy(xp, policy):
    """:math:`\\pi \\log \\pi` elementwise, with :math:`0 \\log 0 = 0` (and a finite gradient there)."""
    if xp is np:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(policy > 0, policy * np.log(np.where(policy > 0, policy, 1.0)), 0.0)
    safe = torch.where(policy > 0, policy, torch.ones_like(policy))
    return torch.where(policy > 0, policy * torch.log(safe), torch.zeros_like(policy))


def _solvable_states(mdp: TabularMDP, policy: np.ndarray, what: str, need_termination: bool) -> np.ndarray:
    """Indices of the live states reachable from the start: the ones an objective depends on.

    With ``need_termination``, raise if from one of them the policy can loop
    forever (the undiscounted sums would be infinite or undefined).
    """
    reach = reachable_states(mdp, policy) & ~mdp.terminal
    if need_termination:
        doomed = non_terminating_states(mdp, policy) & reach
        if doomed.any():
            s = int(np.argmax(doomed))
            raise ValueError(
                f"{what} without a horizon needs every episode to end with probability 1, but from state "
                f"{mdp.state_names[s]} (index {s}), which the policy reaches from the start, it can loop forever: "
                f"{describe_loop(mdp, policy, s)}. Pass a finite horizon= or use a policy that reaches a terminal state"
            )
    return np.flatnonzero(reach)


def _solve(xp, matrix, rhs, index: np.ndarray, n: int, transpose: bool = False):
    """Solve ``matrix[index, index] x = rhs[index]`` (or its transpose); zero outside ``index``."""
    if xp is np:
        out = np.zeros(n)
        block = matrix[np.ix_(index, index)]
        if len(index):
            out[index] = np.linalg.solve(block.T if transpose else block, rhs[index])
        return out
    idx = torch.as_tensor(index, dtype=torch.long)
    block = matrix[idx][:, idx]
    out = torch.zeros(n, dtype=matrix.dtype, device=matrix.device)
    if len(index):
        out = out.index_put((idx,), torch.linalg.solve(block.T if transpose else block, rhs[idx]))
    return out


# ---------------------------------------------------------------- exact by DP
def _values_dp(mdp: TabularMDP, policy, horizon: int | None, xp, index: np.ndarray | None = None):
    """List ``[V_0, V_1, ..., V_H]`` of finite-horizon values (or ``[V]`` for the infinite horizon)."""
    expected_rewards = _constant(xp, mdp.expected_rewards, policy)
    transitions = _constant(xp, mdp.transitions, policy)
    live = _constant(xp, (~mdp.terminal).astype(np.float64), policy)
    reward_pi = (policy * expected_rewards).sum(1) * live  # r_pi(s)
    transition_pi = xp.einsum("sa,sak->sk", policy, transitions) * live[:, None]  # P_pi(s, s'), zero out of terminals
    if horizon is None:
        # (I - gamma P_pi) V = r_pi on the live states the policy reaches; V = 0 elsewhere.
        system = _constant(xp, np.eye(mdp.n_states), policy) - mdp.gamma * transition_pi
        return [_solve(xp, system, reward_pi, index, mdp.n_states)]
    values = [reward_pi * 0.0]
    for _ in range(horizon):
        values.append(reward_pi + mdp.gamma * transition_pi @ values[-1])  # V_h = r_pi + gamma P_pi V_{h-1}
    return values


def expected_return(world, policy, horizon: int | None = None):
    r"""Exact :math:`J = \mathbb{E}[G_0] = \sum_s \rho_0(s) V(s)` by dynamic programming.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like or torch.Tensor, shape (S, A)
        ``policy[s, a]`` is :math:`\pi(a \mid s)`.  A tensor gives a
        differentiable tensor result.
    horizon : int, optional
        Count at most ``horizon`` steps (episodes are truncated there).
        Without it, the infinite-horizon value (with ``gamma = 1`` every
        episode must end with probability 1, else ``ValueError``).

    Cost :math:`O(H S^2 A)` with a horizon, one linear solve without.
    """
    mdp, policy, xp = _prepare(world, policy)
    horizon = _check_horizon(horizon)
    index = None
    if horizon is None:
        index = _solvable_states(mdp, _numpy(policy), "expected_return with gamma = 1", mdp.gamma == 1.0)
    values = _values_dp(mdp, policy, horizon, xp, index)[-1]
    result = (_constant(xp, mdp.initial, policy) * values).sum()
    return float(result) if xp is np else result


def _numpy(policy) -> np.ndarray:
    return policy.detach().cpu().numpy() if _is_tensor(policy) else np.asarray(policy)


def surrogate_objective(world, policy, horizon: int | None = None, gamma_t: bool = False):
    r"""Exact notes' surrogate :math:`\mathbb{E}[\sum_t G_t \log \pi(a_t \mid s_t)]` by dynamic programming.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like or torch.Tensor, shape (S, A)
    horizon : int, optional
        Episodes truncated after ``horizon`` steps; without it they run to
        termination (which must happen with probability 1).
    gamma_t : bool
        Weight step ``t`` by :math:`\gamma^t`, giving
        :math:`\mathbb{E}[\sum_t \gamma^t G_t \log \pi(a_t \mid s_t)]`, whose
        fixed-sample gradient is the true policy gradient for any
        :math:`\gamma` (the notes' loop omits it; chapter 14).

    Notes
    -----
    ``G_t`` is discounted with the MDP's ``gamma``.  Evaluated at the current
    policy this is a number; *differentiated* (pass a tensor) it is not the
    policy gradient, because the sampling distribution moves too -- see
    :func:`surrogate_gradient_fixed_sampling`.
    """
    mdp, policy, xp = _prepare(world, policy)
    result = _surrogate_dp(mdp, policy, _policy_log_policy(xp, policy), _check_horizon(horizon), gamma_t, xp,
                           "surrogate_objective")
    return float(result) if xp is np else result


def _surrogate_dp(mdp: TabularMDP, sampling, weighted_log_policy, horizon: int | None, gamma_t: bool, xp, what: str):
    r""":math:`\sum_t w^t \sum_s d_t(s) \sum_a [\pi \log \pi](s, a)\, Q_{H-t}(s, a)`, the DP of the surrogate.

    ``sampling`` (S, A) is the policy that generates the trajectories: it sets
    the occupancies :math:`d_t` and the action values :math:`Q`.
    ``weighted_log_policy`` (S, A) is :math:`\pi(a|s) \log \pi_\theta(a|s)`, the
    probability of each action times the log-probability being scored.  For the
    surrogate's value both come from the same policy; for its fixed-sampling
    gradient the first is held constant and only the log is differentiated.
    """
    weight = mdp.gamma if gamma_t else 1.0
    transitions = _constant(xp, mdp.transitions, sampling)
    expected_rewards = _constant(xp, mdp.expected_rewards, sampling)
    live = _constant(xp, (~mdp.terminal).astype(np.float64), sampling)
    transition_pi = xp.einsum("sa,sak->sk", sampling, transitions) * live[:, None]
    rho = _constant(xp, mdp.initial, sampling) * live  # d_0
    if horizon is None:
        index = _solvable_states(mdp, _numpy(sampling), what, True)
        values = _values_dp(mdp, sampling, None, xp, index)[0]
        action_values = expected_rewards + mdp.gamma * transitions @ values  # Q(s, a)
        # Expected (weight^t-discounted) visits: eta^T = rho_0^T (I - weight P_pi)^{-1} on live reachable states.
        system = _constant(xp, np.eye(mdp.n_states), sampling) - weight * transition_pi
        visits = _solve(xp, system, rho, index, mdp.n_states, transpose=True)
        return (visits[:, None] * weighted_log_policy * action_values).sum()
    values = _values_dp(mdp, sampling, horizon, xp)  # values[h] = V_h
    occupancy = rho
    total = occupancy.sum() * 0.0
    for t in range(horizon):
        action_values = expected_rewards + mdp.gamma * transitions @ values[horizon - t - 1]  # Q_{H-t}
        total = total + (weight ** t) * (occupancy[:, None] * weighted_log_policy * action_values).sum()
        occupancy = (occupancy @ transition_pi) * live  # d_{t+1}
    return total


def surrogate_gradient_fixed_sampling(world, logits, horizon: int | None = None, gamma_t: bool = True):
    r"""Gradient w.r.t. softmax ``logits`` (S, A) of the surrogate with the sampling distribution held fixed.

    That is :math:`\mathbb{E}_{\tau \sim \pi_{\theta_0}}[\sum_t w_t G_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)]`
    at :math:`\theta = \theta_0`, with :math:`w_t = \gamma^t` (``gamma_t``) or 1.
    It equals :math:`\sum_{t,s,a} w_t d_t(s) \pi(a|s) Q(s,a) \nabla \log \pi(a|s)`; with
    :math:`w_t = \gamma^t` this is the policy gradient theorem, so it equals
    :math:`\nabla J`.  Returns a tensor of the shape of ``logits``.
    """
    if torch is None:  # pragma: no cover
        raise ImportError("torch is needed for gradients")
    mdp = as_mdp(world)
    theta = torch.as_tensor(logits, dtype=torch.float64).clone().requires_grad_(True)
    sampling = torch.softmax(theta, dim=1).detach()  # the trajectories' distribution, held fixed
    objective = _surrogate_dp(mdp, sampling, sampling * torch.log_softmax(theta, dim=1), _check_horizon(horizon),
                              gamma_t, torch, "surrogate_gradient_fixed_sampling")
    (gradient,) = torch.autograd.grad(objective, theta)
    return gradient


def expected_return_gradient(world, logits, horizon: int | None = None):
    r"""Exact :math:`\nabla_\theta J` for a softmax policy :math:`\pi = \mathrm{softmax}(\theta)` (rows), by autograd through the DP."""
    if torch is None:  # pragma: no cover
        raise ImportError("torch is needed for gradients")
    theta = torch.as_tensor(logits, dtype=torch.float64).clone().requires_grad_(True)
    value = expected_return(world, torch.softmax(theta, dim=1), horizon)
    (gradient,) = torch.autograd.grad(value, theta)
    return gradient


# ------------------------------------------------------------ exact by enumeration
def trajectory_surrogate(trajectory: Trajectory, policy, gamma: float, gamma_t: bool = False) -> float:
    r""":math:`\sum_t w_t G_t \log \pi(a_t \mid s_t)` of one trajectory (the notes' single-trajectory objective)."""
    policy = np.asarray(policy, dtype=np.float64)
    returns = trajectory.returns(gamma)
    total = 0.0
    for t, (s, a) in enumerate(zip(trajectory.states[:-1], trajectory.actions)):
        weight = gamma ** t if gamma_t else 1.0
        total += weight * returns[t] * math.log(policy[s, a])
    return total


def trajectory_moments(
    world, policy, horizon: int, statistic: Callable[[Trajectory], float], limit: int = ENUMERATION_LIMIT
) -> "Moments":
    r"""Exact mean and variance of ``statistic(tau)`` over every trajectory, by enumeration."""
    values, weights = [], []
    for trajectory, probability in enumerate_trajectories(world, policy, horizon, limit=limit):
        values.append(statistic(trajectory))
        weights.append(probability)
    values_a, weights_a = np.array(values), np.array(weights)
    mean = float(np.dot(weights_a, values_a))
    variance = float(np.dot(weights_a, (values_a - mean) ** 2))
    return Moments(mean, max(variance, 0.0), len(values))


@dataclass(frozen=True)
class Moments:
    """Exact ``mean`` and ``variance`` of a trajectory statistic, over ``count`` trajectories."""

    mean: float
    variance: float
    count: int

    @property
    def std(self) -> float:
        return math.sqrt(self.variance)


def expected_return_by_enumeration(world, policy, horizon: int, limit: int = ENUMERATION_LIMIT) -> float:
    r""":math:`J = \sum_\tau P(\tau) G_0(\tau)` over every trajectory of at most ``horizon`` steps."""
    mdp = as_mdp(world)
    return math.fsum(p * t.total_return(mdp.gamma) for t, p in enumerate_trajectories(mdp, policy, horizon, limit=limit))


def surrogate_objective_by_enumeration(world, policy, horizon: int, gamma_t: bool = False, limit: int = ENUMERATION_LIMIT) -> float:
    r""":math:`\sum_\tau P(\tau) \sum_t G_t \log \pi(a_t|s_t)` over every trajectory of at most ``horizon`` steps."""
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    return math.fsum(
        p * trajectory_surrogate(t, policy, mdp.gamma, gamma_t)
        for t, p in enumerate_trajectories(mdp, policy, horizon, limit=limit)
    )


def return_moments(world, policy, horizon: int, limit: int = ENUMERATION_LIMIT) -> Moments:
    """Exact mean and variance of :math:`G_0`, by enumeration."""
    mdp = as_mdp(world)
    return trajectory_moments(mdp, policy, horizon, lambda t: t.total_return(mdp.gamma), limit)


def surrogate_moments(world, policy, horizon: int, gamma_t: bool = False, limit: int = ENUMERATION_LIMIT) -> Moments:
    """Exact mean and variance of the single-trajectory surrogate, by enumeration."""
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    return trajectory_moments(mdp, policy, horizon, lambda t: trajectory_surrogate(t, policy, mdp.gamma, gamma_t), limit)


# ----------------------------------------------------------------- Monte Carlo
@dataclass(frozen=True)
class Estimate:
    r"""A Monte Carlo estimate: ``value`` :math:`\pm` ``standard_error`` from ``n`` samples.

    ``standard_error`` is the sample standard deviation (``ddof=1``) over
    :math:`\sqrt{n}`; ``samples`` holds the per-trajectory values.
    """

    value: float
    standard_error: float
    n: int
    samples: np.ndarray

    def interval(self, z: float = 1.96) -> tuple[float, float]:
        """``value -+ z * standard_error``."""
        return self.value - z * self.standard_error, self.value + z * self.standard_error

    def __repr__(self) -> str:
        return f"Estimate({self.value:.6g} ± {self.standard_error:.3g}, n={self.n})"


def _estimate(samples: np.ndarray) -> Estimate:
    n = len(samples)
    se = float(np.std(samples, ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    return Estimate(float(np.mean(samples)), se, n, samples)


def estimate_expected_return(
    world, policy, n: int, seed: int | np.random.Generator | None = None, horizon: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> Estimate:
    r"""Monte Carlo :math:`\hat J = \frac1N \sum_i G_0(\tau_i)` from ``n`` sampled trajectories."""
    mdp = as_mdp(world)
    batch = rollout_batch(mdp, policy, n, seed=seed, horizon=horizon, max_steps=max_steps)
    returns = batch.returns(mdp.gamma)
    samples = returns[:, 0] if returns.shape[1] else np.zeros(batch.n)
    return _estimate(samples)


def estimate_surrogate_objective(
    world, policy, n: int, seed: int | np.random.Generator | None = None, horizon: int | None = None,
    gamma_t: bool = False, max_steps: int = DEFAULT_MAX_STEPS,
) -> Estimate:
    r"""Monte Carlo estimate of :math:`\mathbb{E}[\sum_t G_t \log \pi(a_t|s_t)]` from ``n`` trajectories."""
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    batch = rollout_batch(mdp, policy, n, seed=seed, horizon=horizon, max_steps=max_steps)
    returns = batch.returns(mdp.gamma)
    weights = mdp.gamma ** np.arange(returns.shape[1]) if gamma_t else np.ones(returns.shape[1])
    samples = (weights[None, :] * returns * batch.log_probs(policy)).sum(axis=1)
    return _estimate(samples)
