r"""Gradient variance: exact statistics of the REINFORCE gradient estimator (chapters 12 to 14 of the book).

The object of study is the *per-trajectory estimator* of the policy gradient of
a tabular softmax policy :math:`\pi_\theta(a \mid s) = \mathrm{softmax}(\theta_s)_a`
(``logits`` of shape (S, A), one row per state):

.. math::

    \hat g(\tau) = \sum_{t=0}^{T-1} w_t\, \big(\Psi_t - b_t(s_t)\big)\, \nabla_\theta \log \pi_\theta(a_t \mid s_t),

with

* :math:`\Psi_t = G_t` (reward-to-go, equation ``eq-reward-to-go``) or
  :math:`\Psi_t = G_0` (the full return of the episode);
* :math:`w_t = \gamma^t` (the factor the policy gradient theorem has,
  ``eq-policy-gradient``) or :math:`w_t = 1` (what the notes' loop does);
* a baseline :math:`b_t(s)` (equation ``eq-baseline``): ``"none"``, ``"value"``
  (the state value of the current policy), or any array the caller gives; group
  estimators subtract ``"mean"`` or ``"rloo"`` (the names of :mod:`reinforce_edu.baselines`).

The score of a softmax row is (equation ``eq-softmax-gradient``)

.. math::

    \frac{\partial \log \pi_\theta(a \mid s)}{\partial \theta_{s', b}}
    = [s' = s]\,\big([a = b] - \pi_\theta(b \mid s)\big),

so :math:`\hat g` is a sum of rows ``onehot(a_t) - policy[s_t]`` placed in row
``s_t`` and weighted by :math:`w_t(\Psi_t - b_t(s_t))`.

On a world small enough to enumerate every trajectory (with its exact
probability, :func:`reinforce_edu.trajectories.enumerate_trajectories`) the
mean and the variance of :math:`\hat g` are exact numbers, not estimates:
:func:`gradient_moments`.  The *group* estimators used with batches (the batch
mean baseline and the leave-one-out baseline, RLOO) average ``K = group_size`` independent
trajectories; their exact moments follow from single-trajectory moments
(:func:`group_gradient_moments`, derivation in its docstring).

Everything here is measured against the exact gradients of
:mod:`reinforce_edu.objective` (autograd through the dynamic programme).  The
weights :math:`w_t(\Psi_t - b_t)` of a batch are those of the training loss,
:func:`reinforce_edu.loss.weights_from_returns`; :func:`estimator_weights` is the
plain per-trajectory loop, tested equal to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from . import objective
from .baselines import EXACT_BASELINES, GROUP_BASELINES
from .loss import step_returns, weights_from_returns
from .mdp import as_mdp
from .objective import expected_return_gradient, surrogate_gradient_fixed_sampling
from .occupancy import expected_visits
from .policies import softmax_policy
from .sampling import rollout_batch
from .trajectories import ENUMERATION_LIMIT, Trajectory, TrajectoryBatch, enumerate_trajectories
from .validation import check_choice
from .values import action_values, policy_evaluation

__all__ = [
    "GROUP_BASELINES", "DirectionComparison", "GradientEstimate", "GradientMoments", "asymmetry", "baseline_table",
    "batch_gradients", "batch_of", "compare_directions", "enumerated_batch", "estimate_gradient", "estimator_weights",
    "exact_gradient", "fixed_sample_surrogate", "gradient_moments", "group_gradient_moments", "log_softmax_gradients",
    "optimal_baseline", "trajectory_gradient", "update_field", "update_field_jacobian",
]


# ------------------------------------------------------------------ validation
def _check_logits(mdp, logits) -> np.ndarray:
    array = np.asarray(logits, dtype=np.float64)
    if array.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"logits must have shape (S, A) = ({mdp.n_states}, {mdp.n_actions}), got {array.shape}")
    if not np.isfinite(array).all():
        s, a = (int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise ValueError(f"logits must be finite, but logits[{s}, {a}] = {array[s, a]}")
    return array


def _check_group_size(group_size) -> int:
    if isinstance(group_size, bool) or not isinstance(group_size, (int, np.integer)):
        raise TypeError(f"group_size must be an integer, got {group_size!r}")
    if group_size < 2:
        raise ValueError(
            f"group_size must be at least 2 (a leave-one-out baseline needs another episode), got {group_size}"
        )
    return int(group_size)


def baseline_table(
    world, logits, baseline, horizon: int | None = None, length: int | None = None,
) -> np.ndarray | None:
    r"""The baseline as a table ``table[t, s]`` :math:`= b_t(s)`, shape (L, S), or ``None``.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    logits : array_like, shape (S, A)
    baseline : None, "none", "value", or array_like of shape (S,) or (L, S)
        ``None`` and ``"none"`` subtract nothing.  ``"value"`` is the state value of the current policy: with a
        ``horizon`` ``H``, the value of the steps that are left,
        :math:`b_t(s) = V^\pi_{H - t}(s)` (a time-dependent baseline is still a
        function of the state at time ``t`` only, so it is unbiased); without
        a horizon, :math:`V^\pi(s)` for every ``t``.  An array of shape (S,) is
        the same for every ``t``.
    horizon : int, optional
        The truncation of the episodes the baseline is used with.
    length : int, optional
        Number of rows ``L`` (time steps) wanted; default ``horizon``.
    """
    mdp = as_mdp(world)
    logits = _check_logits(mdp, logits)
    if baseline is None or (isinstance(baseline, str) and baseline == "none"):
        return None
    rows = length if length is not None else horizon
    if isinstance(baseline, str):
        if baseline not in EXACT_BASELINES:
            raise ValueError(
                f"unknown baseline {baseline!r}; valid baselines are {EXACT_BASELINES} or an array of shape (S,) "
                "or (T, S)"
            )
        policy = softmax_policy(logits)
        if horizon is None:
            values = policy_evaluation(mdp, policy)
            return np.tile(values, (max(int(rows or 1), 1), 1))
        # b_t = V_{H - t}: the expected return of the H - t steps that remain at time t.
        return np.array([policy_evaluation(mdp, policy, horizon=horizon - t) for t in range(max(int(rows), 1))])
    table = np.asarray(baseline, dtype=np.float64)
    if table.ndim == 1:
        if table.shape != (mdp.n_states,):
            raise ValueError(
                f"a baseline array must have shape (S,) = ({mdp.n_states},) or (T, S), got {table.shape}"
            )
        return np.tile(table, (max(int(rows or 1), 1), 1))
    if table.ndim != 2 or table.shape[1] != mdp.n_states:
        raise ValueError(
            f"a baseline array must have shape (S,) = ({mdp.n_states},) or (T, S), got {table.shape}"
        )
    if not np.isfinite(table).all():
        t, s = (int(i) for i in np.argwhere(~np.isfinite(table))[0])
        raise ValueError(f"baseline must be finite, but baseline[{t}, {s}] = {table[t, s]}")
    return table


def _table_lookup(table: np.ndarray, t: int, s: int) -> float:
    if t >= table.shape[0]:
        raise ValueError(
            f"the baseline table has {table.shape[0]} rows (time steps) but the trajectory reaches t = {t}"
        )
    return float(table[t, s])


# ------------------------------------------------------------ one trajectory
def log_softmax_gradients(logits, trajectory: Trajectory) -> np.ndarray:
    r"""``scores[t]`` :math:`= \nabla_\theta \log \pi_\theta(a_t \mid s_t)`, shape (T, S, A).

    Row ``s_t`` of ``scores[t]`` is ``onehot(a_t) - policy[s_t]``
    (equation ``eq-softmax-gradient``); every other row is zero.
    """
    logits = np.asarray(logits, dtype=np.float64)
    policy = softmax_policy(logits)
    scores = np.zeros((trajectory.length,) + logits.shape)
    for t, (s, a) in enumerate(zip(trajectory.states[:-1], trajectory.actions)):
        scores[t, s] = -policy[s]  # d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b
        scores[t, s, a] += 1.0
    return scores


def estimator_weights(
    world, logits, trajectory: Trajectory, *, reward_to_go: bool = True, gamma_t: bool = False,
    baseline=None, horizon: int | None = None,
) -> np.ndarray:
    r"""The weights :math:`w_t(\Psi_t - b_t(s_t))` of the estimator on one trajectory, shape (T,).

    The plain loop over the steps (equations ``eq-reward-to-go`` and ``eq-baseline``),
    the reference for the batched :func:`batch_gradients`.  Parameters are those of
    :func:`trajectory_gradient`.
    """
    mdp = as_mdp(world)
    logits = _check_logits(mdp, logits)
    returns = trajectory.returns(mdp.gamma)  # G_t, computed backward (eq-return)
    length = max(trajectory.length, 1) if horizon is None else None
    table = baseline_table(mdp, logits, baseline, horizon, length=length)
    weights = np.zeros(trajectory.length)
    for t, s in enumerate(trajectory.states[:-1]):
        psi = returns[t] if reward_to_go else returns[0]  # Psi_t = G_t or G_0
        if table is not None:
            psi -= _table_lookup(table, t, s)  # Psi_t - b_t(s_t)
        weights[t] = (mdp.gamma ** t if gamma_t else 1.0) * psi
    return weights


def trajectory_gradient(
    world, logits, trajectory: Trajectory, *, reward_to_go: bool = True, gamma_t: bool = False,
    baseline=None, horizon: int | None = None,
) -> np.ndarray:
    r"""The per-trajectory REINFORCE estimate :math:`\hat g(\tau)` of a tabular softmax policy, shape (S, A).

    Equation ``eq-policy-gradient``.

    Parameters
    ----------
    world : TabularMDP or GridWorld
        Supplies :math:`\gamma` (for :math:`G_t` and :math:`\gamma^t`) and the
        state values of the ``"value"`` baseline.
    logits : array_like, shape (S, A)
        :math:`\theta`; the policy is ``softmax_policy(logits)``.
    trajectory : Trajectory
    reward_to_go : bool
        Weight step ``t`` by :math:`G_t` (True) or by the full return :math:`G_0`.
    gamma_t : bool
        Multiply step ``t`` by :math:`\gamma^t` (the policy gradient theorem)
        or not (the notes' loop).  The two unbiased forms of
        :math:`\nabla_\theta \mathbb{E}[G_0]` are ``reward_to_go=True,
        gamma_t=True`` (:math:`\gamma^t G_t`) and ``reward_to_go=False,
        gamma_t=False`` (:math:`G_0` on every step); at :math:`\gamma = 1` the
        factor is 1 anyway.
    baseline : None, "none", "value", or array_like of shape (S,) or (T, S)
        Subtracted from :math:`\Psi_t`; see :func:`baseline_table`.
    horizon : int, optional
        The truncation the trajectory was sampled with (used by ``"value"``).

    Returns
    -------
    ndarray, shape (S, A)
        :math:`\sum_t w_t (\Psi_t - b_t(s_t)) \nabla_\theta \log \pi_\theta(a_t \mid s_t)`.
        With ``reward_to_go=True, gamma_t=False`` it is the gradient of the
        notes' single-trajectory objective :math:`\sum_t G_t \log \pi_\theta(a_t \mid s_t)`.
    """
    weights = estimator_weights(
        world, logits, trajectory, reward_to_go=reward_to_go, gamma_t=gamma_t, baseline=baseline, horizon=horizon,
    )
    scores = log_softmax_gradients(logits, trajectory)
    return np.tensordot(weights, scores, axes=1) if len(weights) else np.zeros(np.shape(logits))


def batch_gradients(
    world, logits, batch: TrajectoryBatch, *, reward_to_go: bool = True, gamma_t: bool = False,
    baseline=None, horizon: int | None = None,
) -> np.ndarray:
    r""":func:`trajectory_gradient` of every episode of a padded batch at once, shape (N, S, A).

    Equation ``eq-policy-gradient``.

    Vectorised over episodes and time (tested equal to the per-trajectory loop); the
    weights :math:`w_t(\Psi_t - b_t(s_t))` are the training loss's
    (:func:`~reinforce_edu.loss.step_returns`, :func:`~reinforce_edu.loss.weights_from_returns`).
    """
    mdp = as_mdp(world)
    logits = _check_logits(mdp, logits)
    policy = softmax_policy(logits)
    n, steps = batch.actions.shape
    returns = step_returns(batch.rewards, batch.mask, mdp.gamma, reward_to_go)  # (N, T): G_t or G_0
    states = batch.states[:, :-1]
    table = baseline_table(mdp, logits, baseline, horizon, length=max(steps, 1) if horizon is None else None)
    per_step = None
    if table is not None and steps:
        if steps > table.shape[0]:
            raise ValueError(
                f"the baseline table has {table.shape[0]} rows (time steps) but the batch has {steps} steps"
            )
        per_step = table[np.arange(steps)[None, :], states]  # b_t(s_t), (N, T)
    weights = weights_from_returns(returns, batch.mask, mdp.gamma, per_step, gamma_t)  # w_t (Psi_t - b_t(s_t))
    gradients = np.zeros((n, mdp.n_states, mdp.n_actions))
    episode = np.repeat(np.arange(n), steps)
    flat_states, flat_weights = states.ravel(), weights.ravel()
    # Each step adds w_t (Psi_t - b) (onehot(a_t) - policy[s_t]) to row s_t (eq-softmax-gradient).
    np.add.at(gradients, (episode, flat_states, batch.actions.ravel()), flat_weights)
    np.add.at(gradients, (episode, flat_states), -flat_weights[:, None] * policy[flat_states])
    return gradients


# -------------------------------------------------------------- exact moments
@dataclass(frozen=True)
class GradientMoments:
    r"""Exact mean and variance of a gradient estimator.

    Attributes
    ----------
    mean : ndarray, shape (S, A)
        :math:`\mathbb{E}[\hat g]`.
    variance : ndarray, shape (S, A)
        Per-component variance :math:`\mathrm{Var}[\hat g_{s,a}]`.
    count : int
        Number of trajectories enumerated.
    """

    mean: np.ndarray
    variance: np.ndarray
    count: int

    @property
    def total_variance(self) -> float:
        r""":math:`\mathbb{E}\|\hat g - \mathbb{E}\hat g\|^2`, the trace of the covariance (sum of ``variance``)."""
        return float(self.variance.sum())


def batch_of(trajectories) -> TrajectoryBatch:
    """Pad a list of :class:`~reinforce_edu.trajectories.Trajectory` into a padded
    :class:`~reinforce_edu.trajectories.TrajectoryBatch`."""
    trajectories = list(trajectories)
    if not trajectories:
        raise ValueError("batch_of needs at least one trajectory")
    n, steps = len(trajectories), max(t.length for t in trajectories)
    states = np.zeros((n, steps + 1), dtype=np.int64)
    actions = np.zeros((n, steps), dtype=np.int64)
    rewards = np.zeros((n, steps))
    mask = np.zeros((n, steps), dtype=bool)
    for i, trajectory in enumerate(trajectories):
        length = trajectory.length
        states[i, : length + 1] = trajectory.states
        states[i, length + 1:] = trajectory.states[-1]  # the last state is repeated, as rollout_batch does
        actions[i, :length] = trajectory.actions
        rewards[i, :length] = trajectory.rewards
        mask[i, :length] = True
    terminated = np.array([t.terminated for t in trajectories])
    return TrajectoryBatch(states, actions, rewards, mask, terminated, mask.sum(axis=1))


def enumerated_batch(
    world, logits, horizon: int, limit: int = ENUMERATION_LIMIT,
) -> tuple[TrajectoryBatch, np.ndarray]:
    """Every trajectory of at most ``horizon`` steps as one padded batch, with the probabilities, shape (n,)."""
    mdp = as_mdp(world)
    logits = _check_logits(mdp, logits)
    pairs = list(enumerate_trajectories(mdp, softmax_policy(logits), horizon, limit=limit))
    return batch_of(t for t, _ in pairs), np.array([p for _, p in pairs])


def gradient_moments(
    world, logits, horizon: int, *, reward_to_go: bool = True, gamma_t: bool = False, baseline=None,
    limit: int = ENUMERATION_LIMIT,
) -> GradientMoments:
    r"""Exact mean and variance of :math:`\hat g(\tau)` by enumerating every trajectory.

    Equation ``eq-policy-gradient``.

    .. math:: \mathbb{E}[\hat g] = \sum_\tau P(\tau)\, \hat g(\tau), \qquad
              \mathrm{Var}[\hat g_{s,a}]
              = \sum_\tau P(\tau)\, \big(\hat g_{s,a}(\tau) - \mathbb{E}[\hat g_{s,a}]\big)^2 .

    Episodes are truncated after ``horizon`` steps.  With ``gamma_t=True`` (or
    :math:`\gamma = 1`) and any baseline the mean is the exact gradient of the
    truncated expected return, ``expected_return_gradient(world, logits, horizon)``.
    Options as in :func:`trajectory_gradient`.
    """
    mdp = as_mdp(world)
    batch, probabilities = enumerated_batch(mdp, logits, horizon, limit)
    estimates = batch_gradients(
        mdp, logits, batch, reward_to_go=reward_to_go, gamma_t=gamma_t, baseline=baseline, horizon=horizon,
    ).reshape(batch.n, -1)
    shape = (mdp.n_states, mdp.n_actions)
    mean = probabilities @ estimates
    variance = probabilities @ (estimates - mean) ** 2
    return GradientMoments(mean.reshape(shape), np.maximum(variance, 0.0).reshape(shape), len(probabilities))


def group_gradient_moments(
    world, logits, horizon: int, group_size: int, group_baseline: str = "rloo", *,
    reward_to_go: bool = True, gamma_t: bool = False, limit: int = ENUMERATION_LIMIT,
) -> GradientMoments:
    r"""Exact mean and variance of a group estimator over ``K = group_size`` independent trajectories.

    Equation ``eq-group-update``.

    The group estimator subtracts from each episode's :math:`\Psi_t` a baseline
    made of the *other* episodes of its group:

    .. math:: \hat g = \frac1K \sum_{i=1}^K \sum_t w_t \big(\Psi^i_t - B^i_t\big) \nabla \log \pi(a^i_t \mid s^i_t),

    with :math:`B^i_t = \frac{1}{K-1} \sum_{j \ne i} \Psi^j_t` (``"rloo"``,
    RLOO) or :math:`B^i_t = \frac1K \sum_j \Psi^j_t` (``"mean"``, the batch
    mean, which includes episode ``i`` itself).  :math:`\Psi^j_t` is
    :math:`G_t` of episode ``j`` (zero after it ended) with reward-to-go, and
    its :math:`G_0` for every ``t`` without.

    Returns the moments of :math:`\hat g` (for a fair comparison with
    single-trajectory estimators, multiply the variance by ``K``).

    Derivation (so that no sum over :math:`|\tau|^K` groups is needed).  Write
    :math:`Y = \sum_t w_t \Psi_t x_t`, :math:`Z_t = w_t x_t` with
    :math:`x_t = \nabla \log \pi(a_t \mid s_t)` (zero after the end), and
    :math:`R_t = \Psi_t`.  For RLOO, :math:`\hat g = \frac1K \sum_i (Y_i -
    \sum_t M^i_t Z^i_t)` with :math:`M^i_t` the mean of :math:`R^j_t` over the
    ``K - 1`` others, independent of episode ``i``.  Because the score has
    zero mean, :math:`\mathbb{E}[Z_t] = 0`, every cross term between
    independent episodes in which one episode contributes only :math:`Z_t`
    vanishes, leaving

    .. math:: \mathbb{E}\|\hat g\|^2 = \frac1K \Big(\mathbb{E}\|Y\|^2 - 2\sum_t \mu_t\, \mathbb{E}[Y \cdot Z_t]
              + \sum_{t,u} \big(\mu_t \mu_u + \tfrac{C_{tu}}{K - 1}\big)\, \mathbb{E}[Z_t \cdot Z_u]\Big)
              + \frac{K-1}{K} \Big(\|m\|^2 + \tfrac{1}{(K-1)^2} \sum_{t,u} n_{ut} \cdot n_{tu}\Big),

    with :math:`\mu_t = \mathbb{E}[R_t]`, :math:`C` their covariance,
    :math:`m = \mathbb{E}[Y]` and :math:`n_{ut} = \mathbb{E}[R_u Z_t]`; the
    mean is :math:`m` (unbiased).  The batch mean is
    :math:`\hat g = \frac1K \sum_i (Y'_i - \frac{K-1}{K} \sum_t M^i_t Z^i_t)`
    with :math:`Y' = Y - \frac1K \sum_t R_t Z_t`: the same computation with
    :math:`Y'` and the baseline scaled by :math:`(K-1)/K`; its mean
    :math:`m - \frac1K \sum_t n_{tt}` is biased (the baseline uses the
    episode's own return).  The tests check both against a brute-force sum
    over every group of a tiny world.
    """
    mdp = as_mdp(world)
    logits = _check_logits(mdp, logits)
    k = _check_group_size(group_size)
    check_choice(group_baseline, "group_baseline", GROUP_BASELINES)
    batch, probabilities = enumerated_batch(mdp, logits, horizon, limit)
    policy = softmax_policy(logits)
    n, steps = batch.actions.shape
    dim = mdp.n_states * mdp.n_actions
    states = batch.states[:, :-1]
    # x_t = grad log pi(a_t|s_t): row s_t is onehot(a_t) - policy[s_t] (eq-softmax-gradient); zero on padding.
    scores = np.zeros((n, steps, mdp.n_states, mdp.n_actions))
    episode, time = np.meshgrid(np.arange(n), np.arange(steps), indexing="ij")
    scores[episode, time, states] = -policy[states]
    scores[episode, time, states, batch.actions] += 1.0
    scores = np.where(batch.mask[:, :, None, None], scores, 0.0).reshape(n, steps, dim)
    discount = mdp.gamma ** np.arange(steps) if gamma_t else np.ones(steps)
    weighted_scores = discount[None, :, None] * scores  # Z_t = w_t x_t
    returns = batch.returns(mdp.gamma)  # G_t, zero after the end
    # R_t = G_t, or G_0 for every t (also after the end: the others' baseline at t uses it)
    psi = returns if reward_to_go else np.repeat(returns[:, :1], steps, axis=1)
    estimate = np.einsum("it,itd->id", psi, weighted_scores)  # Y = sum_t w_t Psi_t x_t
    # Single-trajectory moments (exact, weighted by P(tau)).
    return_score = np.einsum("i,iu,itd->utd", probabilities, psi, weighted_scores)  # n_{ut} = E[R_u Z_t]
    if group_baseline == "mean":
        estimate = estimate - np.einsum("it,itd->id", psi, weighted_scores) / k  # Y' = Y - (1/K) sum_t R_t Z_t
        scale = (k - 1) / k
    else:
        scale = 1.0
    psi_mean = probabilities @ psi  # mu_t
    psi_cov = np.einsum("i,it,iu->tu", probabilities, psi - psi_mean, psi - psi_mean)  # C_tu
    mean = probabilities @ estimate  # m
    # E||g||^2 = own / k + (k - 1) / k * cross; the same identities hold coordinate by coordinate:
    own = (probabilities @ (estimate * estimate)
           - 2 * scale * np.einsum("t,i,id,itd->d", psi_mean, probabilities, estimate, weighted_scores)
           + scale ** 2 * np.einsum("tu,i,itd,iud->d", np.outer(psi_mean, psi_mean) + psi_cov / (k - 1),
                                    probabilities, weighted_scores, weighted_scores, optimize=True))
    cross = mean * mean + scale ** 2 / (k - 1) ** 2 * np.einsum("utd,tud->d", return_score, return_score)
    variance = own / k + (k - 1) / k * cross - mean * mean
    shape = (mdp.n_states, mdp.n_actions)
    return GradientMoments(mean.reshape(shape), np.maximum(variance, 0.0).reshape(shape), len(probabilities))


# --------------------------------------------------------------- Monte Carlo
@dataclass(frozen=True)
class GradientEstimate:
    r"""A Monte Carlo gradient: ``mean`` :math:`\pm` ``standard_error`` per component from ``n`` episodes.

    ``samples`` holds the per-episode estimates, shape (n, S, A).
    """

    mean: np.ndarray
    standard_error: np.ndarray
    n: int
    samples: np.ndarray

    def z_scores(self, exact) -> np.ndarray:
        """``(mean - exact) / standard_error`` per component (0 where the standard error is 0)."""
        exact = np.asarray(exact, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.standard_error > 0, (self.mean - exact) / self.standard_error, 0.0)


def estimate_gradient(
    world, logits, n: int, seed: int | np.random.Generator | None = None, horizon: int | None = None, *,
    reward_to_go: bool = True, gamma_t: bool = False, baseline=None,
) -> GradientEstimate:
    r"""Monte Carlo mean of :math:`\hat g(\tau)` over ``n`` episodes sampled by
    :func:`~reinforce_edu.sampling.rollout_batch` (equation ``eq-monte-carlo``)."""
    mdp = as_mdp(world)
    logits = _check_logits(mdp, logits)
    batch = rollout_batch(mdp, softmax_policy(logits), n, seed=seed, horizon=horizon)
    samples = batch_gradients(
        mdp, logits, batch, reward_to_go=reward_to_go, gamma_t=gamma_t, baseline=baseline, horizon=horizon,
    )
    mean = samples.mean(axis=0)
    se = samples.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(mean.shape, np.nan)
    return GradientEstimate(mean, se, n, samples)


# --------------------------------------------------------- comparing directions
@dataclass(frozen=True)
class DirectionComparison:
    """How two vectors of the same shape differ: norms, the norm of the difference, the angle."""

    norm_a: float
    norm_b: float
    difference_norm: float
    cosine: float

    @property
    def angle_degrees(self) -> float:
        return math.degrees(math.acos(max(-1.0, min(1.0, self.cosine))))

    @property
    def relative_difference(self) -> float:
        """``|a - b| / |a|``."""
        return self.difference_norm / self.norm_a if self.norm_a > 0 else math.inf


def compare_directions(a, b) -> DirectionComparison:
    """Compare two gradients (any shape, flattened): ``|a|``, ``|b|``, ``|a - b|`` and the cosine of the angle."""
    a = np.asarray(a, dtype=np.float64).ravel()
    b = np.asarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"a and b must have the same number of entries, got {a.size} and {b.size}")
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    cosine = float(a @ b / (na * nb)) if na > 0 and nb > 0 else math.nan
    return DirectionComparison(na, nb, float(np.linalg.norm(a - b)), cosine)


def update_field(world, logits, gamma_t: bool = False, horizon: int | None = None) -> np.ndarray:
    r"""The expected update :math:`u(\theta) = \mathbb{E}[\sum_t w_t G_t \nabla \log \pi_\theta(a_t|s_t)]`, (S, A).

    Equation ``eq-policy-gradient``.

    With ``gamma_t=True`` this is :math:`\nabla_\theta J`; without (the notes'
    loop) it is a vector field that need not be the gradient of any function
    when :math:`\gamma < 1` (Nota and Thomas, 2020).
    """
    return surrogate_gradient_fixed_sampling(world, logits, horizon=horizon, gamma_t=gamma_t).numpy()


def update_field_jacobian(
    world, logits, gamma_t: bool = False, horizon: int | None = None, step: float = 1e-5, indices=None,
) -> np.ndarray:
    r"""Jacobian :math:`\partial u_i / \partial \theta_j` of :func:`update_field` by central differences.

    Returns shape (S*A, S*A), or (K, K) for the ``K`` flattened parameter
    ``indices`` given (rows and columns restricted to them, which is much
    cheaper: two evaluations of the field per column).  A smooth vector field
    is the gradient of a function exactly when its Jacobian is symmetric (it
    is then the Hessian), and a non-symmetric block is enough to show that it
    is not; :func:`asymmetry` measures how far from symmetric a matrix is.
    """
    mdp = as_mdp(world)
    logits = _check_logits(mdp, logits)
    flat = logits.ravel()
    chosen = np.arange(flat.size) if indices is None else np.asarray(indices, dtype=int).ravel()
    if chosen.size == 0 or chosen.min() < 0 or chosen.max() >= flat.size:
        raise ValueError(f"indices must be flattened parameter indices in [0, {flat.size}), got {chosen.tolist()}")
    columns = []
    for j in chosen:
        up, down = flat.copy(), flat.copy()
        up[j] += step
        down[j] -= step
        plus = update_field(mdp, up.reshape(logits.shape), gamma_t, horizon).ravel()[chosen]
        minus = update_field(mdp, down.reshape(logits.shape), gamma_t, horizon).ravel()[chosen]
        columns.append((plus - minus) / (2 * step))  # d u / d theta_j
    return np.array(columns).T


def asymmetry(matrix) -> float:
    r""":math:`\|M - M^\top\| / \|M + M^\top\|` (Frobenius norms): 0 for a Hessian."""
    matrix = np.asarray(matrix, dtype=np.float64)
    symmetric = np.linalg.norm(matrix + matrix.T)
    return float(np.linalg.norm(matrix - matrix.T) / symmetric) if symmetric > 0 else 0.0


def fixed_sample_surrogate(world, sampling_logits, logits):
    r"""The notes' surrogate with the sampling frozen at :math:`\bar\theta`, as a function of :math:`\theta`.

    .. math:: \tilde J(\theta; \bar\theta)
              = \mathbb{E}_{\tau \sim \pi_{\bar\theta}}\Big[\sum_t G_t \log \pi_\theta(a_t \mid s_t)\Big]

    (equation ``eq-notes-objective``): :func:`reinforce_edu.objective.fixed_sample_surrogate` for
    softmax logits.  This is what one gradient step of the notes' loop differentiates (in
    expectation): at :math:`\theta = \bar\theta` its value is the surrogate
    :func:`~reinforce_edu.objective.surrogate_objective` and its gradient the notes' expected
    update.  ``logits`` may be a ``torch.Tensor`` (then the result is a differentiable tensor).
    Infinite horizon, no :math:`\gamma^t`.
    """
    mdp = as_mdp(world)
    sampling = softmax_policy(_check_logits(mdp, sampling_logits))
    if isinstance(logits, torch.Tensor):
        log_policy = torch.log_softmax(logits, dim=1)
    else:
        log_policy = np.log(softmax_policy(_check_logits(mdp, logits)))
    return objective.fixed_sample_surrogate(mdp, sampling, log_policy)


def exact_gradient(world, logits, horizon: int | None = None) -> np.ndarray:
    r""":math:`\nabla_\theta J` as a numpy array (S, A): autograd through the exact expected return.

    Equation ``eq-expected-return``.
    """
    return expected_return_gradient(world, logits, horizon).numpy()


# ------------------------------------------------- the closed-form gradient and the total surrogate gradient
def discounted_visits(world, logits) -> np.ndarray:
    r"""Discounted expected visits :math:`\eta_\gamma(s) = \sum_{t \ge 0} \gamma^t d_t(s)`, shape (S,).

    Equation ``eq-tabular-softmax-gradient``.

    :math:`d_t(s) = P(s_t = s,\ t < T)` is the probability that the episode is
    at the live state ``s`` at time ``t`` and acts there (terminal states get 0).
    With the world's :math:`\gamma = 1` this is
    :func:`~reinforce_edu.occupancy.expected_visits`; with :math:`\gamma < 1` it
    solves :math:`\eta_\gamma^\top (I - \gamma P_\pi) = \rho_0^\top` on the live
    states, where :math:`P_\pi` stops at terminal states.
    """
    mdp = as_mdp(world)
    policy = softmax_policy(_check_logits(mdp, logits))
    if mdp.gamma == 1.0:
        return expected_visits(mdp, policy)
    transition_pi = mdp.policy_matrix(policy).toarray()  # P_pi(s, s'); the book's worlds are small
    transition_pi[mdp.terminal] = 0.0  # an episode stops in a terminal state
    live = ~mdp.terminal
    visits = np.zeros(mdp.n_states)
    # eta^T (I - gamma P_pi) = rho_0^T on the live states (invertible for gamma < 1)
    system = np.eye(int(live.sum())) - mdp.gamma * transition_pi[np.ix_(live, live)]
    visits[live] = np.linalg.solve(system.T, mdp.initial[live])
    return visits


def tabular_softmax_gradient(world, logits) -> np.ndarray:
    r"""The policy gradient of a tabular softmax policy in closed form, shape (S, A).

    .. math:: \frac{\partial J_\gamma}{\partial \theta_{s,a}}
              = \sum_{t \ge 0} \gamma^t d_t(s)\; \pi_\theta(a \mid s)\, \big(Q^\pi(s, a) - V^\pi(s)\big),

    the policy gradient theorem (``eq-policy-gradient``) with
    :math:`\mathbb{E}[G_t \mid s_t, a_t] = Q^\pi(s_t, a_t)` and the softmax score
    ``onehot(a) - policy[s]`` (``eq-softmax-gradient``): row ``s`` collects
    :math:`\sum_b \pi(b|s) Q(s,b) ([b = a] - \pi(a|s)) = \pi(a|s)(Q(s,a) - V(s))`.
    Infinite horizon, the world's own discount; every episode must end with
    probability one when :math:`\gamma = 1`.  The tests check it against
    :func:`exact_gradient` (autograd through the dynamic programme).
    """
    mdp = as_mdp(world)
    logits = _check_logits(mdp, logits)
    policy = softmax_policy(logits)
    visits = discounted_visits(mdp, logits)  # sum_t gamma^t d_t(s)
    q = action_values(mdp, policy)  # Q^pi(s, a)
    v = policy_evaluation(mdp, policy)  # V^pi(s) = sum_a pi(a|s) Q^pi(s, a)
    return visits[:, None] * policy * (q - v[:, None])


def total_surrogate_gradient(world, logits, horizon: int | None = None) -> np.ndarray:
    r"""The *total* gradient of the notes' surrogate, sampling distribution included, shape (S, A).

    Equation ``eq-notes-objective-expectation``.

    .. math:: \nabla_\theta \tilde J(\theta; \theta), \qquad
              \tilde J(\theta; \bar\theta)
              = \mathbb{E}_{\tau \sim \pi_{\bar\theta}}\Big[\sum_t G_t \log \pi_\theta(a_t \mid s_t)\Big],

    computed by autograd through the exact dynamic programme of
    :func:`~reinforce_edu.objective.surrogate_objective` with the policy
    :math:`\mathrm{softmax}(\theta)` as a tensor.  This is what "differentiating
    the value of :math:`\tilde J`" gives; chapter 14 shows it is not the policy
    gradient (the fixed-sample gradient,
    :func:`~reinforce_edu.objective.surrogate_gradient_fixed_sampling`, is).
    """
    mdp = as_mdp(world)
    theta = torch.tensor(_check_logits(mdp, logits), requires_grad=True)
    value = objective.surrogate_objective(mdp, torch.softmax(theta, dim=1), horizon=horizon)
    (gradient,) = torch.autograd.grad(value, theta)
    return gradient.numpy()


def optimal_baseline(
    world, logits, horizon: int, *, reward_to_go: bool = True, gamma_t: bool = False, cross_terms: bool = True,
    limit: int = ENUMERATION_LIMIT,
) -> np.ndarray:
    r"""The variance-optimal baseline :math:`b^*(s)` among baselines constant in time, shape (S,), exactly.

    The estimator with a baseline :math:`b` (one number per state, the same at every step) is
    :math:`\hat g_b = \hat g_0 - \sum_s b(s)\, Y_s` with
    :math:`Y_s(\tau) = \sum_{t:\, s_t = s} w_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)`
    (:math:`w_t = \gamma^t` or 1). Every :math:`Y_s` has mean zero (equation ``eq-baseline``), so the mean does
    not depend on :math:`b`, and the :math:`Y_s` of different states live in different rows of the
    tabular score, so they are orthogonal. The total variance is therefore a sum of one-dimensional
    quadratics, minimised state by state at

    .. math:: b^*(s) = \frac{\mathbb{E}[\hat g_0 \cdot Y_s]}{\mathbb{E}\,\lVert Y_s \rVert^2}.

    With ``cross_terms=False`` the products between two visits of the same state are left out, which
    gives the textbook formula
    :math:`\mathbb{E}\big[\sum_{t: s_t = s} w_t^2\, \Psi_t \lVert \nabla \log \pi_t \rVert^2\big] /
    \mathbb{E}\big[\sum_{t: s_t = s} w_t^2 \lVert \nabla \log \pi_t \rVert^2\big]`
    (with :math:`\gamma = 1`: :math:`\mathbb{E}[G_t \lVert\nabla\log\pi\rVert^2 \mid s]
    / \mathbb{E}[\lVert\nabla\log\pi\rVert^2 \mid s]`, visits weighted by their probability). The two agree
    when no state is visited twice in an episode.

    Both are computed by enumerating every trajectory of at most ``horizon`` steps
    (:func:`enumerated_batch`). A state that is never left before the horizon (or only with a
    deterministic policy row) has :math:`\lVert Y_s \rVert = 0`: any baseline value is optimal there and
    0 is returned.
    """
    mdp = as_mdp(world)
    logits = _check_logits(mdp, logits)
    batch, probabilities = enumerated_batch(mdp, logits, horizon, limit)
    options = {"reward_to_go": reward_to_go, "gamma_t": gamma_t, "horizon": horizon}
    plain = batch_gradients(mdp, logits, batch, **options)  # g_0(tau), (n, S, A)
    best = np.zeros(mdp.n_states)
    if not cross_terms:
        policy = softmax_policy(logits)
        returns = step_returns(batch.rewards, batch.mask, mdp.gamma, reward_to_go)  # Psi_t, (n, T)
        steps = batch.actions.shape[1]
        states = batch.states[:, :steps]
        squared = 1.0 - 2.0 * policy[states, batch.actions] + (policy[states] ** 2).sum(axis=2)  # |onehot - pi|^2
        weight = (mdp.gamma ** np.arange(steps) if gamma_t else np.ones(steps))[None, :] ** 2 * squared * batch.mask
        numerator = np.zeros(mdp.n_states)
        denominator = np.zeros(mdp.n_states)
        np.add.at(numerator, states, probabilities[:, None] * weight * returns)
        np.add.at(denominator, states, probabilities[:, None] * weight)
        return np.divide(numerator, denominator, out=best, where=denominator > 0)
    for s in range(mdp.n_states):
        unit = np.zeros(mdp.n_states)
        unit[s] = 1.0
        y = plain - batch_gradients(mdp, logits, batch, baseline=unit, **options)  # Y_s(tau)
        second = float(probabilities @ (y * y).sum(axis=(1, 2)))
        if second > 0:
            best[s] = float(probabilities @ (plain * y).sum(axis=(1, 2))) / second
    return best
