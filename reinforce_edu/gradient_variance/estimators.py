r"""The REINFORCE estimator :math:`\hat g` of a tabular softmax policy: on one trajectory, on a padded batch, and
its Monte Carlo mean (equations ``eq-policy-gradient``, ``eq-reward-to-go``, ``eq-baseline``).

The weights :math:`w_t(\Psi_t - b_t(s_t))` of a batch are those of the training loss,
:func:`reinforce_edu.loss.weights_from_returns`; :func:`estimator_weights` is the plain per-trajectory loop,
tested equal to it.  The score is :func:`reinforce_edu.softmax.softmax_score`, the package's one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..baselines import EXACT_BASELINES
from ..loss import step_returns, weights_from_returns
from ..mdp import as_mdp
from ..policies import softmax_policy, softmax_score
from ..sampling import rollout_batch
from ..trajectories import ENUMERATION_LIMIT, Trajectory, TrajectoryBatch, enumerate_trajectories
from ..validation import check_choice
from ..values import policy_evaluation

#: Largest number of score entries (episodes x steps x S x A) :func:`batch_gradients` holds at once.
_SCORE_BLOCK_ENTRIES = 1 << 22


def check_logits(mdp, logits) -> np.ndarray:
    """``logits`` as a finite float array of shape (S, A) of the MDP, or a ``ValueError`` naming the entry."""
    array = np.asarray(logits, dtype=np.float64)
    if array.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"logits must have shape (S, A) = ({mdp.n_states}, {mdp.n_actions}), got {array.shape}")
    if not np.isfinite(array).all():
        s, a = (int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise ValueError(f"logits must be finite, but logits[{s}, {a}] = {array[s, a]}")
    return array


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
    logits = check_logits(mdp, logits)
    if baseline is None or (isinstance(baseline, str) and baseline == "none"):
        return None
    rows = length if length is not None else horizon
    if isinstance(baseline, str):
        check_choice(baseline, "baseline", EXACT_BASELINES)  # or an array of shape (S,) or (T, S)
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


def log_softmax_gradients(logits, trajectory: Trajectory) -> np.ndarray:
    r"""``scores[t]`` :math:`= \nabla_\theta \log \pi_\theta(a_t \mid s_t)`, shape (T, S, A).

    Row ``s_t`` of ``scores[t]`` is ``onehot(a_t) - policy[s_t]``
    (equation ``eq-softmax-gradient``); every other row is zero.
    """
    policy = softmax_policy(np.asarray(logits, dtype=np.float64))
    states = np.asarray(trajectory.states[:-1], dtype=np.int64)
    return softmax_score(policy, states, np.asarray(trajectory.actions, dtype=np.int64))  # eq-softmax-gradient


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
    logits = check_logits(mdp, logits)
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
    logits = check_logits(mdp, logits)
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
    # g(tau) = sum_t w_t (Psi_t - b_t(s_t)) grad log pi(a_t|s_t), the score from softmax_score (eq-softmax-gradient);
    # in blocks of episodes, so that the (episodes, T, S, A) scores stay small.
    block = max(1, _SCORE_BLOCK_ENTRIES // max(1, steps * mdp.n_states * mdp.n_actions))
    for first in range(0, n, block):
        rows = slice(first, first + block)
        scores = softmax_score(policy, states[rows], batch.actions[rows])
        gradients[rows] = np.einsum("nt,ntsa->nsa", weights[rows], scores)
    return gradients


def batch_of(trajectories) -> TrajectoryBatch:
    """Pad a list of :class:`~reinforce_edu.trajectories.Trajectory` into a padded
    :class:`~reinforce_edu.trajectories.TrajectoryBatch`."""
    trajectories = list(trajectories)
    if not trajectories:
        raise ValueError("batch_of needs at least one trajectory")
    return TrajectoryBatch.from_episodes(  # the package's one packer
        [t.states for t in trajectories], [t.actions for t in trajectories], [t.rewards for t in trajectories],
        [t.terminated for t in trajectories],
    )


def enumerated_batch(
    world, logits, horizon: int, limit: int = ENUMERATION_LIMIT,
) -> tuple[TrajectoryBatch, np.ndarray]:
    """Every trajectory of at most ``horizon`` steps as one padded batch, with the probabilities, shape (n,)."""
    mdp = as_mdp(world)
    logits = check_logits(mdp, logits)
    pairs = list(enumerate_trajectories(mdp, softmax_policy(logits), horizon, limit=limit))
    return batch_of(t for t, _ in pairs), np.array([p for _, p in pairs])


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
    logits = check_logits(mdp, logits)
    batch = rollout_batch(mdp, softmax_policy(logits), n, seed=seed, horizon=horizon)
    samples = batch_gradients(
        mdp, logits, batch, reward_to_go=reward_to_go, gamma_t=gamma_t, baseline=baseline, horizon=horizon,
    )
    mean = samples.mean(axis=0)
    se = samples.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(mean.shape, np.nan)
    return GradientEstimate(mean, se, n, samples)
