r"""State values :math:`V`, action values :math:`Q`, and the Bellman equations.

For a policy :math:`\pi` (equations ``eq-v-def``, ``eq-q-def`` and ``eq-v-from-q``):

.. math::

    V^\pi(s) = \mathbb{E}[G_t \mid s_t = s], \qquad
    Q^\pi(s, a) = \mathbb{E}[G_t \mid s_t = s, a_t = a] = \sum_{s'} P(s' \mid s, a)\,[R(s, a, s') + \gamma V^\pi(s')],

    V^\pi(s) = \sum_a \pi(a \mid s)\, Q^\pi(s, a).

The Bellman expectation equation :math:`V = r_\pi + \gamma P_\pi V` is linear,
so :func:`policy_evaluation` solves it exactly.  The Bellman optimality
equation (``eq-bellman-general``)

.. math:: V^*(s) = \max_a \sum_{s'} P(s' \mid s, a)\,[R(s, a, s') + \gamma V^*(s')]

is solved by :func:`value_iteration`, one backup sweep at a time.  Terminal
states have value zero (they are absorbing with zero reward).

With :math:`\gamma = 1` the linear system is singular unless the policy ends
every episode with probability one; :func:`policy_evaluation` checks that first
and names a state where the policy can loop forever.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mdp import TabularMDP, as_mdp, describe_loop, non_terminating_states


def _check_horizon(horizon) -> int | None:
    if horizon is None:
        return None
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)):
        raise TypeError(f"horizon must be an integer or None, got {horizon!r}")
    if horizon < 0:
        raise ValueError(f"horizon must be non-negative, got {horizon}")
    return int(horizon)


def q_from_v(world, values) -> np.ndarray:
    r"""``action_values[s, a]`` :math:`= \sum_{s'} P(s' \mid s, a)[R(s, a, s') + \gamma V(s')]`, shape (S, A).

    One Bellman backup of every state-action pair (equation ``eq-q-from-v``).
    Terminal rows are zero.
    """
    mdp = as_mdp(world)
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (mdp.n_states,):
        raise ValueError(f"values must have shape (S,) = ({mdp.n_states},), got {values.shape}")
    # Q(s, a) = sum_{s'} P(s'|s,a) [R(s,a,s') + gamma V(s')]
    action_values = mdp.expected_rewards + mdp.gamma * mdp.transitions @ values
    action_values[mdp.terminal] = 0.0
    return action_values


def v_from_q(policy, action_values) -> np.ndarray:
    r"""``values[s]`` :math:`= \sum_a \pi(a \mid s) Q(s, a)` (equation ``eq-v-from-q``)."""
    policy = np.asarray(policy, dtype=np.float64)
    action_values = np.asarray(action_values, dtype=np.float64)
    if policy.shape != action_values.shape or policy.ndim != 2:
        raise ValueError(f"policy and action_values must both have shape (S, A), got {policy.shape} and {action_values.shape}")
    return np.einsum("sa,sa->s", policy, action_values)


def bellman_backup(world, values, state: int, action: int) -> float:
    r"""The expected one-step target :math:`\mathbb{E}[r + \gamma V(s') \mid s, a]` for one pair.

    Written out as the sum over next states, each outcome weighted by its
    probability -- the notes' 80/20 example is
    ``0.8 * (-1 + gamma * V[s1]) + 0.2 * (-1 + gamma * V[s2])``.
    """
    mdp = as_mdp(world)
    values = np.asarray(values, dtype=np.float64)
    if not 0 <= state < mdp.n_states or not 0 <= action < mdp.n_actions:
        raise ValueError(f"(state, action) = ({state}, {action}) is outside ({mdp.n_states}, {mdp.n_actions})")
    if mdp.terminal[state]:
        return 0.0
    total = 0.0
    for s_next in np.flatnonzero(mdp.transitions[state, action]):
        total += mdp.transitions[state, action, s_next] * (mdp.rewards[state, action, s_next] + mdp.gamma * values[s_next])
    return float(total)


def _require_termination(mdp: TabularMDP, policy: np.ndarray, what: str) -> None:
    doomed = non_terminating_states(mdp, policy)
    if doomed.any():
        s = int(np.argmax(doomed))
        raise ValueError(
            f"{what} with gamma = 1 and no horizon needs every episode to end with probability 1, but from state "
            f"{mdp.state_names[s]} (index {s}) the policy can loop forever: {describe_loop(mdp, policy, s)}. "
            "Its value would be undefined or infinite. Use gamma < 1, pass a finite horizon=, or use a policy "
            "that reaches a terminal state"
        )


def policy_evaluation(world, policy, horizon: int | None = None) -> np.ndarray:
    r"""Exact :math:`V^\pi`, shape (S,).

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
        ``policy[s, a]`` is :math:`\pi(a \mid s)`.
    horizon : int, optional
        With a horizon ``H``, the expected return of at most ``H`` more steps,
        :math:`V_H = r_\pi + \gamma P_\pi V_{H-1}`, :math:`V_0 = 0`.  Without,
        the infinite-horizon value from the linear solve
        :math:`(I - \gamma P_\pi) V = r_\pi` over the non-terminal states.

    Raises
    ------
    ValueError
        With ``gamma = 1`` and no horizon, when some state can loop forever.
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    horizon = _check_horizon(horizon)
    # r_pi(s) = sum_a pi(a|s) sum_s' P(s'|s,a) R(s,a,s');  P_pi(s, s') = sum_a pi(a|s) P(s'|s,a)
    reward_pi = np.einsum("sa,sa->s", policy, mdp.expected_rewards)
    transition_pi = np.einsum("sa,sak->sk", policy, mdp.transitions)
    live = ~mdp.terminal
    reward_pi[~live] = 0.0
    if horizon is not None:
        values = np.zeros(mdp.n_states)
        for _ in range(horizon):
            values = np.where(live, reward_pi + mdp.gamma * transition_pi @ values, 0.0)
        return values
    if mdp.gamma == 1.0:
        _require_termination(mdp, policy, "policy_evaluation")
    # Solve (I - gamma P_pi) V = r_pi on the non-terminal states; V = 0 on terminals.
    index = np.flatnonzero(live)
    system = np.eye(len(index)) - mdp.gamma * transition_pi[np.ix_(index, index)]
    values = np.zeros(mdp.n_states)
    values[index] = np.linalg.solve(system, reward_pi[index])
    return values


def action_values(world, policy, horizon: int | None = None) -> np.ndarray:
    r""":math:`Q^\pi`, shape (S, A): one backup of :math:`V^\pi` (with ``horizon``, :math:`Q_H` from :math:`V_{H-1}`)."""
    mdp = as_mdp(world)
    if horizon is not None:
        horizon = _check_horizon(horizon)
        if horizon == 0:
            return np.zeros((mdp.n_states, mdp.n_actions))
        return q_from_v(mdp, policy_evaluation(mdp, policy, horizon - 1))
    return q_from_v(mdp, policy_evaluation(mdp, policy))


@dataclass(frozen=True)
class SweepResult:
    """Result of an iterative Bellman solver.

    Attributes
    ----------
    values : ndarray, shape (S,)
        The final estimate of :math:`V`.
    history : ndarray, shape (K + 1, S)
        ``history[k]`` is the estimate after ``k`` sweeps (``history[0]`` is the start, all zeros).
    deltas : ndarray, shape (K,)
        ``deltas[k]`` is :math:`\\max_s |V_{k+1}(s) - V_k(s)|`.
    converged : bool
    """

    values: np.ndarray
    history: np.ndarray
    deltas: np.ndarray
    converged: bool

    @property
    def sweeps(self) -> int:
        return len(self.deltas)


@dataclass(frozen=True)
class ValueIterationResult(SweepResult):
    """:class:`SweepResult` of value iteration, plus ``action_values`` :math:`Q^*` (S, A) and a greedy ``policy`` (S, A)."""

    action_values: np.ndarray = None  # type: ignore[assignment]
    policy: np.ndarray = None  # type: ignore[assignment]

    @property
    def greedy_actions(self) -> np.ndarray:
        """The action the greedy policy takes in each state (shape (S,))."""
        return np.argmax(self.policy, axis=1)


def iterative_policy_evaluation(world, policy, tol: float = 1e-10, max_sweeps: int = 10_000) -> SweepResult:
    r"""Evaluate :math:`\pi` by repeated Bellman expectation backups, keeping every sweep.

    Sweep ``k`` computes :math:`V_{k+1}(s) = \sum_a \pi(a|s) \sum_{s'} P(s'|s,a)[R + \gamma V_k(s')]`
    for every state at once (a synchronous, "Jacobi" sweep) and stops when no
    value moves by more than ``tol``.  After ``k`` sweeps from zero, ``V_k`` is
    exactly the ``k``-step value :func:`policy_evaluation` gives with ``horizon=k``.
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    if max_sweeps < 1:
        raise ValueError(f"max_sweeps must be at least 1, got {max_sweeps}")
    values = np.zeros(mdp.n_states)
    history, deltas = [values], []
    for _ in range(max_sweeps):
        new = v_from_q(policy, q_from_v(mdp, values))
        deltas.append(float(np.max(np.abs(new - values))))
        values = new
        history.append(values)
        if deltas[-1] <= tol:
            return SweepResult(values, np.array(history), np.array(deltas), True)
    return SweepResult(values, np.array(history), np.array(deltas), False)


def greedy_policy(action_values, terminal=None, atol: float = 1e-9) -> np.ndarray:
    """The deterministic policy that picks, in each state, the first action within ``atol`` of the best.

    Returns a one-hot (S, A) array.  Rows of terminal states (if a mask is
    given) are uniform: they are never used.
    """
    action_values = np.asarray(action_values, dtype=np.float64)
    best = action_values.max(axis=1, keepdims=True)
    first = np.argmax(action_values >= best - atol, axis=1)
    policy = np.zeros_like(action_values)
    policy[np.arange(len(first)), first] = 1.0
    if terminal is not None:
        policy[np.asarray(terminal, dtype=bool)] = 1.0 / action_values.shape[1]
    return policy


def _steps_to_end(mdp: TabularMDP, allowed: np.ndarray, max_sweeps: int = 10_000) -> np.ndarray:
    r"""Least expected number of steps to a terminal using only ``allowed[s, a]`` actions, shape (S, A).

    Value iteration on the stochastic shortest-path problem
    :math:`D(s) = \min_{a \text{ allowed}} 1 + \sum_{s'} P(s' \mid s, a) D(s')`, :math:`D = 0` on
    terminals; the returned array is the action form :math:`1 + \sum_{s'} P D` (``inf`` where an action
    cannot end the episode).
    """
    steps = np.zeros(mdp.n_states)
    cap = 1e9
    for _ in range(max_sweeps):
        per_action = 1.0 + mdp.transitions @ steps
        new = np.where(allowed, per_action, np.inf).min(axis=1)
        new = np.where(mdp.terminal, 0.0, np.minimum(new, cap))
        if np.max(np.abs(new - steps)) <= 1e-9:
            break
        steps = new
    per_action = 1.0 + mdp.transitions @ steps
    per_action[per_action >= cap / 2] = np.inf
    return np.where(allowed, per_action, np.inf)


def value_iteration(world, tol: float = 1e-10, max_sweeps: int = 10_000) -> ValueIterationResult:
    r"""Solve the Bellman optimality equation by synchronous sweeps.

    Sweep ``k``: :math:`V_{k+1}(s) = \max_a \sum_{s'} P(s'|s,a)[R(s,a,s') + \gamma V_k(s')]`.

    Returns
    -------
    ValueIterationResult
        ``values`` :math:`V^*`, ``action_values`` :math:`Q^*`, a greedy
        deterministic ``policy``, and the sweep ``history``.  Among actions
        that tie for the best value the policy takes one that ends the episode
        in the fewest expected steps (then the lowest action index), so that
        with ``gamma = 1`` and no step cost it does not bump into a wall for
        ever.

    Raises
    ------
    ValueError
        When the sweeps have not converged after ``max_sweeps`` (with
        ``gamma = 1`` and a loop of positive reward the values grow without
        bound).
    """
    mdp = as_mdp(world)
    if max_sweeps < 1:
        raise ValueError(f"max_sweeps must be at least 1, got {max_sweeps}")
    values = np.zeros(mdp.n_states)
    history, deltas = [values], []
    for _ in range(max_sweeps):
        action_values_now = q_from_v(mdp, values)
        new = action_values_now.max(axis=1)  # V(s) = max_a Q(s, a)
        deltas.append(float(np.max(np.abs(new - values))))
        values = new
        history.append(values)
        if deltas[-1] <= tol:
            final_q = q_from_v(mdp, values)
            # Among the actions that tie for the best value, take one that ends the episode soonest:
            # with gamma = 1 and no step cost, a tie can otherwise pick a bump that loops forever.
            best = final_q >= final_q.max(axis=1, keepdims=True) - 1e-9
            steps = _steps_to_end(mdp, best)
            fastest = steps <= steps.min(axis=1, keepdims=True)  # all inf where no tied action can end
            choice = np.argmax(np.where(np.isfinite(steps).any(axis=1, keepdims=True), fastest, best), axis=1)
            policy = np.zeros_like(final_q)
            policy[np.arange(mdp.n_states), choice] = 1.0
            policy[mdp.terminal] = 1.0 / mdp.n_actions
            return ValueIterationResult(
                values, np.array(history), np.array(deltas), True, action_values=final_q, policy=policy,
            )
    raise ValueError(
        f"value_iteration did not converge in {max_sweeps} sweeps (last change {deltas[-1]:.3g} > tol = {tol:g}). "
        "With gamma = 1 this happens when some loop pays positive reward forever; use gamma < 1 or raise max_sweeps"
    )


def optimal_return(world) -> float:
    r"""The optimum :math:`J^* = \sum_s \rho_0(s) V^*(s)` (what a trained policy is compared with)."""
    mdp = as_mdp(world)
    return float(mdp.initial @ value_iteration(mdp).values)
