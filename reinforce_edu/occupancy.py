r"""Where a policy's episodes go: occupancies, visits, final states and the spread of :math:`G_0`.

The book's chapters 7-10 ask questions *about* a policy:

* where do its episodes end?  (:func:`final_state_distribution`, exactly, and
  :func:`final_state_frequencies` from samples) -- the "+4 trap" of chapter 7;
* how often does it visit each state?  (:func:`expected_visits`) -- chapter 8's
  "the policy changes what you visit, never :math:`P` or :math:`R`";
* how spread out is the return :math:`G_0`?  (:func:`return_variance`) -- the
  width of the Monte Carlo histograms of chapter 10;
* and, from a sampled batch, the same things observed (:func:`final_state_frequencies`,
  :func:`visit_frequencies`, :func:`observed_transitions`).

How fast the Monte Carlo estimate :math:`\hat J_N` closes in on :math:`J` is
:func:`reinforce_edu.monte_carlo.monte_carlo_study`.

Notation.  :math:`d_t(s) = P(s_t = s)` for a non-terminal ``s`` is the
probability that the episode is still running and sits in ``s`` at time
``t``; :math:`P_\pi(s, s') = \sum_a \pi(a \mid s) P(s' \mid s, a)` is the
state-to-state matrix of the policy, restricted to live (non-terminal)
states, so that :math:`d_{t+1} = d_t P_\pi` and :math:`d_0 = \rho_0`.  The
expected number of visits of ``s`` is :math:`\sum_t d_t(s)`, which without a
horizon is :math:`\rho_0^\top (I - P_\pi)^{-1}`.

Second moment.  Write :math:`M(s) = \mathbb{E}[G_t^2 \mid s_t = s]`.  Squaring
:math:`G_t = r_t + \gamma G_{t+1}` and conditioning on the first step,

.. math::

    M(s) = \sum_a \pi(a \mid s) \sum_{s'} P(s' \mid s, a)
           \big[R(s, a, s')^2 + 2 \gamma R(s, a, s') V(s') + \gamma^2 M(s')\big],

a linear equation like the Bellman equation for :math:`V` (equation
``eq-v-def``), with :math:`\gamma^2` in place of :math:`\gamma`.  Then
:math:`\operatorname{Var}[G_0] = \rho_0^\top M - J^2`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .arrays import array_module, checked_policy, constant
from .mdp import TabularMDP, as_mdp
from .operators import dense_policy_matrix, live_policy_matrix, transition_operators
from .trajectories import TrajectoryBatch
from .validation import check_gamma, check_horizon
from .values import policy_evaluation, solvable_states, solve_policy_system

__all__ = [
    "expected_visits",
    "final_state_distribution",
    "final_state_frequencies",
    "observed_transitions",
    "return_variance",
    "visit_frequencies",
]


def _forward(transition_pi: sp.csr_array) -> sp.csr_array:
    """:math:`P_\\pi^\\top` as CSR, so that ``_forward(P) @ d`` is ``d P`` (one step of a distribution)."""
    return sp.csr_array(transition_pi.T)


def _weighted_rows(mdp: TabularMDP, weights: np.ndarray) -> sp.csr_array:
    """The CSR (S*A, S) with ``P(s' | s, a) * weights`` in place of :math:`P` (``weights`` per stored entry)."""
    matrix = mdp.transition_matrix
    return sp.csr_array((matrix.data * weights, matrix.indices, matrix.indptr), shape=matrix.shape)


# ------------------------------------------------------------ where episodes go
def expected_visits(world, policy, horizon: int | None = None, discount: float = 1.0, *, states=None,
                    every_step: bool = False):
    r"""Expected (discounted) number of visits of each state, :math:`\eta(s) = \sum_{t < H} w^t d_t(s)`, shape (S,).

    :math:`d_t(s)` is the probability that the episode is at the live state ``s`` at time ``t`` and acts there
    (:math:`d_0 = \rho_0` on live states, :math:`d_{t+1} = d_t P_\pi`, :math:`P_\pi` stopping at terminals), and
    :math:`w` is ``discount``.  With :math:`w = 1`, ``visits[s]`` :math:`= \mathbb{E}[\#\{t < T : s_t = s\}]`,
    and summed over states it is the expected episode length :math:`\mathbb{E}[T]`; with :math:`w = \gamma` it
    is the discounted visit count :math:`\eta_\gamma` of the policy gradient theorem (equation
    ``eq-tabular-softmax-gradient``).  Terminal states get 0 (no action is taken in them).  The one
    expected-visits computation of the package: the surrogate's dynamic programme
    (:mod:`reinforce_edu.objective`) and the closed-form gradient call it.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like or torch.Tensor, shape (S, A)
        ``policy[s, a]`` is :math:`\pi(a \mid s)`; a tensor gives a differentiable tensor.
    horizon : int, optional
        Count only the first ``horizon`` steps.  Without it, solve
        :math:`\eta^\top (I - w P_\pi) = \rho_0^\top` on the reachable live states
        (:func:`~reinforce_edu.values.solve_policy_system`); with :math:`w = 1` every episode must then end with
        probability 1.
    discount : float
        :math:`w \in [0, 1]`, the weight of step ``t`` is :math:`w^t`.
    states : array_like of int, optional
        Without a horizon: solve only on these live states (the caller has checked what needs checking).
    every_step : bool
        With a horizon, return the rows :math:`w^t d_t` for :math:`t = 0, \dots, H - 1`, shape (H, S).

    Raises
    ------
    ValueError
        With :math:`w = 1` and no horizon, when the policy can loop forever from a reachable state.

    Examples
    --------
    On the Figure 1 world the optimal policy acts once in each of the four cells of its path (along the
    bottom row, then up into the +5), so the expected episode length is 4:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> visits = expected_visits(world, rl.value_iteration(world).policy)
    >>> float(visits.sum()), [world.cell(s) for s in visits.nonzero()[0]]
    (4.0, [(0, 0), (1, 0), (2, 0), (3, 0)])

    Discounted with :math:`w = 0.5` the four visits weigh :math:`1 + 0.5 + 0.25 + 0.125`:

    >>> float(expected_visits(world, rl.value_iteration(world).policy, discount=0.5).sum())
    1.875
    """
    mdp = as_mdp(world)
    xp = array_module(policy)
    policy = checked_policy(mdp, policy)
    horizon = check_horizon(horizon)
    discount = check_gamma(discount, "discount")
    if horizon is not None:
        rows = []
        if xp is np:
            forward = _forward(live_policy_matrix(mdp, policy))  # P_pi^T, zero out of terminals
            occupancy = np.where(mdp.terminal, 0.0, mdp.initial)  # d_0 on live states
            visits = np.zeros(mdp.n_states)
            for t in range(horizon):
                if every_step:
                    rows.append(occupancy)
                else:
                    visits += occupancy if discount == 1.0 else discount ** t * occupancy
                occupancy = np.where(mdp.terminal, 0.0, forward @ occupancy)  # d_{t+1} = d_t P_pi
            if not every_step:
                return visits
            occupancies = np.array(rows).reshape(horizon, mdp.n_states)
            return occupancies if discount == 1.0 else (discount ** np.arange(horizon))[:, None] * occupancies
        _, backward = transition_operators(mdp, policy)  # a tensor policy: d_{t+1} = (d_t pi) P, differentiable
        live = constant(xp, (~mdp.terminal).astype(np.float64), policy)
        occupancy = constant(xp, mdp.initial, policy) * live
        for t in range(horizon):
            rows.append(occupancy if discount == 1.0 else discount ** t * occupancy)
            occupancy = (backward @ (occupancy[:, None] * policy).reshape(-1)) * live
        stacked = xp.stack(rows) if rows else xp.zeros((0, mdp.n_states), dtype=policy.dtype)
        return stacked if every_step else stacked.sum(0)
    if every_step:
        raise ValueError("every_step=True needs a finite horizon")
    if states is None:
        states = solvable_states(mdp, policy, "expected_visits without a horizon" if discount == 1.0 else None)
    if xp is np:
        transition_pi, start = live_policy_matrix(mdp, policy), np.where(mdp.terminal, 0.0, mdp.initial)
    else:  # a tensor policy: dense P_pi, differentiable
        transition_pi = dense_policy_matrix(mdp, policy, xp)
        start = constant(xp, mdp.initial, policy) * constant(xp, (~mdp.terminal).astype(np.float64), policy)
    # eta^T (I - w P_pi) = rho_0^T on the reachable live states
    return solve_policy_system(transition_pi, start, states, discount, transpose=True)


def final_state_distribution(world, policy, horizon: int | None = None) -> np.ndarray:
    r"""Exact distribution of the last state :math:`s_T` of an episode, shape (S,).

    For a terminal ``s`` this is the probability that the episode ends by
    entering ``s``; with a horizon, a non-terminal ``s`` gets the probability
    that the episode is cut at ``s`` after ``horizon`` steps.  The entries sum
    to 1.  Chapter 7 reads the "+4 trap" off it: a policy that never deviates
    from its path puts all its mass on one terminal.
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    horizon = check_horizon(horizon)
    transition_pi = live_policy_matrix(mdp, policy)
    start_done = np.where(mdp.terminal, mdp.initial, 0.0)  # episodes that start in a terminal end at once
    if horizon is not None:
        forward = _forward(transition_pi)
        occupancy = np.where(mdp.terminal, 0.0, mdp.initial)
        ended = start_done.copy()
        for _ in range(horizon):
            step = forward @ occupancy  # d_t P_pi
            ended += np.where(mdp.terminal, step, 0.0)  # mass entering a terminal stops there
            occupancy = np.where(mdp.terminal, 0.0, step)
        return ended + occupancy  # plus the episodes cut at the horizon
    # Every step out of a live state s moves visits[s] * P_pi(s, k) of mass into k.
    visits = expected_visits(mdp, policy)
    entering = _forward(transition_pi) @ visits
    return start_done + np.where(mdp.terminal, entering, 0.0)


def final_state_frequencies(batch: TrajectoryBatch, n_states: int) -> np.ndarray:
    """Fraction of the sampled episodes of ``batch`` whose last state is each state, shape (S,)."""
    n_states = int(n_states)
    final = batch.states[np.arange(batch.n), batch.lengths]
    if final.size and (final.max() >= n_states or final.min() < 0):
        raise ValueError(f"the batch has state index {int(final.max())}, outside [0, {n_states})")
    return np.bincount(final, minlength=n_states) / batch.n


def visit_frequencies(batch: TrajectoryBatch, n_states: int) -> np.ndarray:
    r"""Average number of steps per sampled episode spent in each state, shape (S,).

    The Monte Carlo counterpart of :func:`expected_visits`: for each state,
    the number of times an episode of ``batch`` acted there, divided by the
    number of episodes.
    """
    n_states = int(n_states)
    acting = batch.states[:, :-1][batch.mask]  # s_t for every step t that happened
    if acting.size and (acting.max() >= n_states or acting.min() < 0):
        raise ValueError(f"the batch has state index {int(acting.max())}, outside [0, {n_states})")
    return np.bincount(acting, minlength=n_states) / batch.n


def observed_transitions(batch: TrajectoryBatch, n_states: int, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    r"""What the sampled episodes saw of the environment: counts of :math:`(s, a, s')` and the rewards paid.

    Returns
    -------
    counts : ndarray of int, shape (S, A, S)
        ``counts[s, a, s_next]``: how many sampled steps went from ``s`` with
        action ``a`` to ``s_next``.  ``counts[s, a] / counts[s, a].sum()`` is
        the empirical :math:`\hat P(s' \mid s, a)`.
    rewards : ndarray, shape (S, A, S)
        The reward observed on each ``(s, a, s_next)`` that occurred (NaN where
        it never did).  Every occurrence pays the same reward in these MDPs;
        a ``ValueError`` says so if two occurrences disagree.
    """
    n_states, n_actions = int(n_states), int(n_actions)
    s = batch.states[:, :-1][batch.mask]
    a = batch.actions[batch.mask]
    s_next = batch.states[:, 1:][batch.mask]
    r = batch.rewards[batch.mask]
    counts = np.zeros((n_states, n_actions, n_states), dtype=np.int64)
    np.add.at(counts, (s, a, s_next), 1)
    rewards = np.full((n_states, n_actions, n_states), np.nan)
    rewards[s, a, s_next] = r
    if not np.allclose(rewards[s, a, s_next], r):
        i = int(np.argmax(~np.isclose(rewards[s, a, s_next], r)))
        other = rewards[s[i], a[i], s_next[i]]
        raise ValueError(f"the step ({s[i]}, {a[i]}, {s_next[i]}) was paid {r[i]} once and {other} another time")
    return counts, rewards


# ---------------------------------------------------------- the spread of G_0
def return_variance(world, policy, horizon: int | None = None) -> float:
    r"""Exact :math:`\operatorname{Var}[G_0]` under ``policy``, by dynamic programming on the second moment.

    Uses :math:`M(s) = \mathbb{E}[G_t^2 \mid s_t = s]` and the recursion of the
    module docstring (no enumeration, so it works on worlds whose trajectories
    cannot be listed).  ``G_0`` is discounted with the MDP's ``gamma``.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
    horizon : int, optional
        Episodes cut after ``horizon`` steps; without it they run to
        termination, which must happen with probability 1.

    Returns
    -------
    float
        The variance :math:`\rho_0^\top M - J^2` (clipped at 0 against round-off).
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    horizon = check_horizon(horizon)
    gamma = mdp.gamma
    live = ~mdp.terminal
    n_states, n_actions = mdp.n_states, mdp.n_actions
    rewards = mdp.transition_rewards  # R(s, a, s') on the support of P, aligned with transition_matrix
    # M(s) = sum_a pi(a|s) sum_s' P(s'|s,a) [R^2 + 2 gamma R V(s') + gamma^2 M(s')]: V comes from the one solver.
    squares = (_weighted_rows(mdp, rewards ** 2) @ np.ones(n_states)).reshape(n_states, n_actions)  # E[R^2 | s, a]
    square_pi = np.where(live, (policy * squares).sum(axis=1), 0.0)
    paid = _weighted_rows(mdp, rewards)  # P R, for the 2 gamma E[R V(s')] term

    def cross(values: np.ndarray) -> np.ndarray:  # sum_a pi(a|s) sum_s' P(s'|s,a) R(s,a,s') V(s')
        return (policy * (paid @ values).reshape(n_states, n_actions)).sum(axis=1)

    transition_pi = live_policy_matrix(mdp, policy)
    if horizon is not None:
        values = policy_evaluation(mdp, policy, horizon, every_step=True)  # V_0, ..., V_H
        second = np.zeros(mdp.n_states)
        for h in range(horizon):
            # M_{h+1} = E[R^2] + 2 gamma E[R V_h(s')] + gamma^2 P_pi M_h
            step = square_pi + 2 * gamma * cross(values[h]) + gamma ** 2 * (transition_pi @ second)
            second = np.where(live, step, 0.0)
        mean = float(mdp.initial @ values[-1])
        return max(float(mdp.initial @ second) - mean ** 2, 0.0)
    index = solvable_states(mdp, policy, "return_variance without a horizon")
    values = policy_evaluation(mdp, policy, states=index)  # (I - gamma P_pi) V = r_pi on the reachable live states
    # (I - gamma^2 P_pi) M = E[R^2] + 2 gamma E[R V(s')] on the same states
    rhs = square_pi + 2 * gamma * cross(values)
    second = solve_policy_system(transition_pi, rhs, index, gamma ** 2)
    mean = float(mdp.initial @ values)
    return max(float(mdp.initial @ second) - mean ** 2, 0.0)
