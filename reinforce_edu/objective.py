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
* exactly by dynamic programming over (time, state) -- sparse matrix-vector
  products, so it runs on a 100x100 grid with horizon 100;
* by Monte Carlo from ``N`` sampled trajectories
  (:mod:`reinforce_edu.monte_carlo`), with a standard error.

The dynamic programmes accept a ``torch.Tensor`` policy as well as an array
and then return a differentiable tensor: autograd through them is the exact
policy gradient.  The values :math:`V` come from the one solver,
:func:`reinforce_edu.values.policy_evaluation`.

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
from typing import Callable

import numpy as np

from .arrays import checked_policy, constant, is_tensor
from .extras import require
from .mdp import TabularMDP, as_mdp
from .occupancy import expected_visits
from .operators import transition_operators
from .trajectories import ENUMERATION_LIMIT, Trajectory, enumerate_trajectories
from .validation import check_horizon
from .values import policy_evaluation, solvable_states


def _torch():
    """The torch module, imported on first use."""
    return require("torch", "torch")  # optional here: only tensor policies and gradients need torch


def _prepare(world, policy):
    """The MDP, the checked policy (kept as a tensor when it is one, for autograd) and its array module."""
    mdp = as_mdp(world)
    return mdp, checked_policy(mdp, policy), (_torch() if is_tensor(policy) else np)


def _policy_log_policy(xp, policy):
    """:math:`\\pi \\log \\pi` elementwise, with :math:`0 \\log 0 = 0` (and a finite gradient there)."""
    if xp is np:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(policy > 0, policy * np.log(np.where(policy > 0, policy, 1.0)), 0.0)
    safe = xp.where(policy > 0, policy, xp.ones_like(policy))
    return xp.where(policy > 0, policy * xp.log(safe), xp.zeros_like(policy))


# ---------------------------------------------------------------- exact by DP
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

    Cost: ``H`` sparse matrix-vector products with a horizon (:math:`O(H \cdot \mathrm{nnz}(P))`),
    one sparse linear solve without.

    Examples
    --------
    On the Figure 1 world: the optimal policy's :math:`J = 2` (three step costs, then the +5), the uniform policy's
    long random walk, exactly and within a horizon of 6 steps:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> expected_return(world, rl.value_iteration(world).policy)
    2.0
    >>> uniform = rl.uniform_policy(world)
    >>> round(expected_return(world, uniform), 4), round(expected_return(world, uniform, 6), 4)
    (-12.9446, -5.3162)
    """
    mdp, policy, xp = _prepare(world, policy)
    horizon = check_horizon(horizon)
    states = None
    if horizon is None:  # J needs V only where the policy goes: solve on the live states it reaches
        what = "expected_return with gamma = 1 and no horizon" if mdp.gamma == 1.0 else None
        states = solvable_states(mdp, policy, what)
    values = policy_evaluation(mdp, policy, horizon, states=states)
    result = (constant(xp, mdp.initial, policy) * values).sum()
    return float(result) if xp is np else result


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

    Examples
    --------
    The uniform policy on the Figure 1 world within 6 steps, by this dynamic programme and by the sum over all
    :math:`4^6`-odd trajectories:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> policy = rl.uniform_policy(world)
    >>> by_dp, by_sum = surrogate_objective(world, policy, 6), rl.surrogate_objective_by_enumeration(world, policy, 6)
    >>> round(by_dp, 4), abs(by_dp - by_sum) < 1e-10
    (24.1688, True)
    """
    mdp, policy, xp = _prepare(world, policy)
    result = _surrogate_dp(mdp, policy, _policy_log_policy(xp, policy), check_horizon(horizon), gamma_t, xp,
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
    n_states, n_actions = mdp.n_states, mdp.n_actions
    forward, _ = transition_operators(mdp, sampling)  # P (S*A, S), sparse for numpy
    expected_rewards = constant(xp, mdp.expected_rewards, sampling)
    if horizon is None:
        index = solvable_states(mdp, sampling, f"{what} without a horizon")
        values = policy_evaluation(mdp, sampling, states=index)
        action_values = expected_rewards + mdp.gamma * (forward @ values).reshape(n_states, n_actions)  # Q(s, a)
        # Expected (weight^t-discounted) visits: eta^T = rho_0^T (I - weight P_pi)^{-1} on live reachable states.
        visits = expected_visits(mdp, sampling, discount=weight, states=index)
        return (visits[:, None] * weighted_log_policy * action_values).sum()
    values = policy_evaluation(mdp, sampling, horizon, every_step=True)  # values[h] = V_h
    # (P V_h)(s, a) for h = 0 .. H-1 at once: one sparse matrix times the (S, H) block of values.
    next_values = forward @ values[:horizon].T  # (S*A, H)
    occupancies = expected_visits(mdp, sampling, horizon, every_step=True)  # d_0 .. d_{H-1}, (H, S)
    if xp is np:
        # sum_t w_t sum_{s,a} d_t(s) [pi log pi](s, a) Q_{H-t}(s, a) with Q_{H-t} = r + gamma (P V_{H-t-1}):
        # index the steps by u = H-1-t, the age of the values, so that both factors are read in order.
        weighted = np.ascontiguousarray(((weight ** np.arange(horizon))[:, None] * occupancies)[::-1].T)  # (S, H)
        future = (next_values.reshape(n_states, n_actions, horizon) * weighted[:, None, :]).sum(axis=2)  # (S, A)
        return float((weighted_log_policy * (weighted.sum(axis=1)[:, None] * expected_rewards
                                             + mdp.gamma * future)).sum())
    total = expected_rewards.sum() * 0.0
    for t in range(horizon):
        step_values = next_values[:, horizon - t - 1].reshape(n_states, n_actions)
        action_values = expected_rewards + mdp.gamma * step_values  # Q_{H-t}
        total = total + (weight ** t) * (occupancies[t][:, None] * weighted_log_policy * action_values).sum()
    return total


def fixed_sample_surrogate(world, sampling, log_policy, horizon: int | None = None, gamma_t: bool = False):
    r"""The notes' surrogate with the trajectories drawn from ``sampling`` and the log-probabilities of ``log_policy``.

    .. math::

        \tilde J(\theta; \bar\pi) = \mathbb{E}_{\tau \sim \bar\pi}\Big[\sum_t w_t G_t \log \pi_\theta(a_t \mid s_t)\Big]
        = \sum_{t < H} w_t \sum_s d_t(s) \sum_a \bar\pi(a \mid s)\, Q^{\bar\pi}_{H-t}(s, a)
          \log \pi_\theta(a \mid s),

    equation ``eq-notes-objective`` with the sampling distribution frozen at :math:`\bar\pi`: what one
    gradient step of the notes' loop differentiates, in expectation.  It is linear in the
    log-probabilities; at :math:`\pi_\theta = \bar\pi` it is :func:`surrogate_objective`, and its gradient
    there is :func:`surrogate_gradient_fixed_sampling`.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    sampling : array_like or torch.Tensor, shape (S, A)
        The sampling policy :math:`\bar\pi` (held constant: no gradient flows through it).
    log_policy : array_like or torch.Tensor, shape (S, A)
        :math:`\log \pi_\theta(a \mid s)`, e.g. ``torch.log_softmax(logits, dim=1)``.  A tensor gives a
        differentiable tensor result.
    horizon : int, optional
        Episodes truncated after ``horizon`` steps; without it they run to termination, which must
        happen with probability 1.
    gamma_t : bool
        Weight step ``t`` by :math:`w_t = \gamma^t` (else :math:`w_t = 1`, the notes' loop).
    """
    mdp = as_mdp(world)
    tensor = log_policy if is_tensor(log_policy) else sampling if is_tensor(sampling) else None
    sampling = checked_policy(mdp, sampling.detach() if is_tensor(sampling) else sampling)
    if tensor is None:
        log_policy, xp = np.asarray(log_policy, dtype=np.float64), np
    else:
        xp = _torch()
        sampling = sampling if is_tensor(sampling) else constant(xp, sampling, tensor)
        log_policy = log_policy if is_tensor(log_policy) else constant(xp, log_policy, tensor)
    if log_policy.shape != sampling.shape:
        raise ValueError(
            f"log_policy must have the shape of the policy, {tuple(sampling.shape)}, got {tuple(log_policy.shape)}"
        )
    result = _surrogate_dp(mdp, sampling, sampling * log_policy, check_horizon(horizon), gamma_t, xp,
                           "fixed_sample_surrogate")
    return float(result) if xp is np else result


def surrogate_gradient_fixed_sampling(world, logits, horizon: int | None = None, gamma_t: bool = True):
    r"""Gradient w.r.t. softmax ``logits`` (S, A) of the surrogate with the sampling distribution held fixed.

    That is :math:`\mathbb{E}_{\tau \sim \pi_{\theta_0}}[\sum_t w_t G_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)]`
    at :math:`\theta = \theta_0`, with :math:`w_t = \gamma^t` (``gamma_t``) or 1.
    It equals :math:`\sum_{t,s,a} w_t d_t(s) \pi(a|s) Q(s,a) \nabla \log \pi(a|s)`; with
    :math:`w_t = \gamma^t` this is the policy gradient theorem in its :math:`Q` form (equation
    ``eq-policy-gradient-q``), so it equals :math:`\nabla J`.  Returns a tensor of the shape of ``logits``.

    Examples
    --------
    With :math:`\gamma^t` weights and a horizon it is the policy gradient (the policy gradient theorem):

    >>> import numpy as np
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> fixed = surrogate_gradient_fixed_sampling(world, np.zeros((16, 4)), horizon=6)
    >>> bool(np.allclose(fixed.numpy(), rl.expected_return_gradient(world, np.zeros((16, 4)), 6).numpy()))
    True
    """
    torch = _torch()
    mdp = as_mdp(world)
    theta = torch.as_tensor(logits, dtype=torch.float64).clone().requires_grad_(True)
    sampling = torch.softmax(theta, dim=1).detach()  # the trajectories' distribution, held fixed
    objective = _surrogate_dp(mdp, sampling, sampling * torch.log_softmax(theta, dim=1), check_horizon(horizon),
                              gamma_t, torch, "surrogate_gradient_fixed_sampling")
    (gradient,) = torch.autograd.grad(objective, theta)
    return gradient


def expected_return_gradient(world, logits, horizon: int | None = None):
    r"""Exact :math:`\nabla_\theta J` for a softmax policy :math:`\pi = \mathrm{softmax}(\theta)` (rows).

    By autograd through the DP of :func:`expected_return` (equation ``eq-policy-gradient``).

    Examples
    --------
    At uniform logits on the Figure 1 world with a horizon of 6, moving toward the +5 (right, up) raises
    :math:`J` at the start, bumping (left, down) lowers it; a row's gradient sums to zero:

    >>> import numpy as np
    >>> import reinforce_edu as rl
    >>> gradient = expected_return_gradient(rl.figure1_world(), np.zeros((16, 4)), horizon=6)
    >>> start = gradient[0].numpy()
    >>> bool(start[rl.RIGHT] > 0 and start[rl.UP] > 0 and start[rl.LEFT] < 0), round(float(start.sum()), 12)
    (True, 0.0)
    """
    torch = _torch()
    theta = torch.as_tensor(logits, dtype=torch.float64).clone().requires_grad_(True)
    value = expected_return(world, torch.softmax(theta, dim=1), horizon)
    (gradient,) = torch.autograd.grad(value, theta)
    return gradient


# ------------------------------------------------------------ exact by enumeration
def trajectory_surrogate(trajectory: Trajectory, policy, gamma: float, gamma_t: bool = False) -> float:
    r""":math:`\sum_t w_t G_t \log \pi(a_t \mid s_t)` of one trajectory (the notes' single-trajectory objective).

    Examples
    --------
    The notes' walk with the probabilities 0.4, 0.3, 0.5, 0.7 of its actions:
    :math:`2 \log 0.4 + 3 \log 0.3 + 4 \log 0.5 + 5 \log 0.7 \approx -10.0`:

    >>> import reinforce_edu as rl
    >>> from reinforce_edu.policies import policy_with_probabilities
    >>> world = rl.figure1_world()
    >>> taken = {(0, 0): (rl.RIGHT, 0.4), (1, 0): (rl.UP, 0.3), (1, 1): (rl.RIGHT, 0.5), (2, 1): (rl.RIGHT, 0.7)}
    >>> policy = policy_with_probabilities(world, {world.state_index(c): pair for c, pair in taken.items()})
    >>> round(trajectory_surrogate(world.walk("→↑→→"), policy, world.gamma), 1)
    -10.0
    """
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
    r"""Exact mean and variance of ``statistic(tau)`` over every trajectory, by enumeration.

    The mean is the expectation :math:`\mathbb{E}[X] = \sum_x P(X = x)\, x` (equation ``eq-expectation``) with
    :math:`X` the statistic of a trajectory drawn with probability :math:`P(\tau)`.
    """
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
    r""":math:`J = \sum_\tau P(\tau) G_0(\tau)` over every trajectory of at most ``horizon`` steps.

    Examples
    --------
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> policy = rl.uniform_policy(world)
    >>> round(expected_return_by_enumeration(world, policy, 6), 10) == round(rl.expected_return(world, policy, 6), 10)
    True
    """
    mdp = as_mdp(world)
    pairs = enumerate_trajectories(mdp, policy, horizon, limit=limit)
    return math.fsum(p * t.total_return(mdp.gamma) for t, p in pairs)


def surrogate_objective_by_enumeration(
    world, policy, horizon: int, gamma_t: bool = False, limit: int = ENUMERATION_LIMIT
) -> float:
    r""":math:`\sum_\tau P(\tau) \sum_t G_t \log \pi(a_t|s_t)` over every trajectory of at most ``horizon`` steps.

    Equation ``eq-notes-objective-expanded``: the probability of each trajectory times its value.

    Examples
    --------
    Three steps of the uniform policy never reach a terminal: every trajectory has returns -3, -2, -1 and
    log-probabilities :math:`\log \frac14`, so the surrogate is :math:`6 \log 4 \approx 8.3178`:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> round(surrogate_objective_by_enumeration(world, rl.uniform_policy(world), 3), 4)
    8.3178
    """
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

    def statistic(trajectory: Trajectory) -> float:
        return trajectory_surrogate(trajectory, policy, mdp.gamma, gamma_t)

    return trajectory_moments(mdp, policy, horizon, statistic, limit)
