r"""State values :math:`V`, action values :math:`Q`, and the Bellman equations.

For a policy :math:`\pi` (equations ``eq-v-def``, ``eq-q-def`` and ``eq-v-from-q``):

.. math::

    V^\pi(s) = \mathbb{E}[G_t \mid s_t = s], \qquad
    Q^\pi(s, a) = \mathbb{E}[G_t \mid s_t = s, a_t = a] = \sum_{s'} P(s' \mid s, a)\,[R(s, a, s') + \gamma V^\pi(s')],

    V^\pi(s) = \sum_a \pi(a \mid s)\, Q^\pi(s, a).

The Bellman expectation equation :math:`V = r_\pi + \gamma P_\pi V` is linear,
so :func:`policy_evaluation` solves it exactly, on the MDP's sparse form (one sparse mat-vec per step
of a finite horizon; a sparse linear solve on the live states without one).  It is the package's one
:math:`V^\pi` solver: the objective (:mod:`reinforce_edu.objective`), the
trainers' scores and the gradient analysis all call it, with a numpy array or a
``torch.Tensor`` policy (then the values are a differentiable tensor), with a
finite horizon or without one.  The Bellman optimality equation
(``eq-bellman-general``)

.. math:: V^*(s) = \max_a \sum_{s'} P(s' \mid s, a)\,[R(s, a, s') + \gamma V^*(s')]

is solved by :mod:`reinforce_edu.solvers` (policy iteration, modified policy iteration, value iteration).  Terminal
states have value zero (they are absorbing with zero reward).

With :math:`\gamma = 1` the linear system is singular unless the policy ends
every episode with probability one; :func:`check_terminates` is the one check of
that (every solver without a horizon calls it), and its message names a state
where the policy can loop forever.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .mdp import DENSE_ENTRY_LIMIT, TabularMDP, as_mdp, describe_loop, non_terminating_states, reachable_states
from .validation import check_horizon


# ------------------------------------------------------- numpy or torch, duck-typed
def is_tensor(x: Any) -> bool:
    """True for a ``torch.Tensor`` (duck-typed on ``detach``, so that this module need not import torch)."""
    return hasattr(x, "detach")


def _array_module(x: Any):
    """``numpy`` for an array, ``torch`` for a tensor."""
    if is_tensor(x):
        import torch  # optional here: only a tensor policy needs torch, and `import reinforce_edu` must not load it

        return torch
    return np


def _constant(xp, array: np.ndarray, like):
    """``array`` as a float64 array (numpy) or as a constant tensor of ``like``'s dtype and device (torch)."""
    if xp is np:
        return np.asarray(array, dtype=np.float64)
    return xp.tensor(np.array(array), dtype=like.dtype, device=like.device)


def as_numpy(policy: Any) -> np.ndarray:
    """A policy (array or tensor) as a numpy array, detached from any autograd graph."""
    return policy.detach().cpu().numpy() if is_tensor(policy) else np.asarray(policy)


def checked_policy(mdp: TabularMDP, policy: Any):
    """``mdp.check_policy(policy)``; a tensor is checked through a numpy copy and returned as it is (for autograd)."""
    if is_tensor(policy):
        mdp.check_policy(as_numpy(policy))
        return policy
    return mdp.check_policy(policy)


#: Up to this many unknowns a sparse linear system is solved with dense LAPACK (the book's worlds); above it,
#: with a sparse LU factorisation (scipy.sparse.linalg.splu) unless the system is dense (see DENSE_SOLVE_FILL).
DENSE_SOLVE_LIMIT = 100
#: A system with more than this fraction of its entries nonzero is solved with dense LAPACK at any size.
DENSE_SOLVE_FILL = 0.1


def solve_on_states(matrix, rhs, states: np.ndarray, transpose: bool = False):
    """Solve ``matrix[states, states] x = rhs[states]`` (or the transposed system); ``x`` is zero off ``states``.

    ``matrix`` (n, n) and ``rhs`` (n,) are numpy arrays, a scipy.sparse matrix and a numpy ``rhs``, or torch
    tensors; a tensor result stays differentiable.  A sparse system of more than :data:`DENSE_SOLVE_LIMIT`
    unknowns and at most :data:`DENSE_SOLVE_FILL` nonzero is solved by sparse LU.  The one linear solve of the
    package's exact solvers.
    """
    states = np.asarray(states, dtype=np.int64)
    n = rhs.shape[0]
    if sp.issparse(matrix) and n <= DENSE_SOLVE_LIMIT:  # a small system: slicing a sparse matrix costs more
        matrix = matrix.toarray()
    if sp.issparse(matrix):
        out = np.zeros(n)
        if len(states):
            block = sp.csc_array(sp.csr_array(matrix)[states][:, states])
            block = block.T if transpose else block
            if len(states) <= DENSE_SOLVE_LIMIT or block.nnz > DENSE_SOLVE_FILL * len(states) ** 2:
                out[states] = scipy.linalg.solve(block.toarray(), rhs[states], check_finite=False)
            else:
                out[states] = spla.splu(sp.csc_array(block)).solve(np.asarray(rhs[states], dtype=np.float64))
        return out
    if not is_tensor(matrix):
        out = np.zeros(n)
        block = matrix[np.ix_(states, states)]
        if len(states):
            out[states] = np.linalg.solve(block.T if transpose else block, rhs[states])
        return out
    torch = _array_module(matrix)
    idx = torch.as_tensor(states, dtype=torch.long)
    block = matrix[idx][:, idx]
    out = torch.zeros(n, dtype=matrix.dtype, device=matrix.device)
    if len(states):
        out = out.index_put((idx,), torch.linalg.solve(block.T if transpose else block, rhs[idx]))
    return out


def transition_operators(mdp: TabularMDP, like=None):
    r"""``(forward, backward)``: :math:`P` as an ``(S*A, S)`` operator and :math:`P^\top` as ``(S, S*A)``.

    ``forward @ values`` is :math:`\sum_{s'} P(s' \mid s, a) V(s')` flattened over ``(s, a)`` (also for a
    ``(S, k)`` block of value columns); ``backward @ x`` pushes a flattened ``(S, A)`` state-action mass one
    step forward.  For numpy (``like`` None or an array) they are the MDP's cached scipy CSR matrices; for a
    tensor ``like`` they are constant torch tensors of its dtype and device: dense when the dense array is
    allowed (:data:`~reinforce_edu.mdp.DENSE_ENTRY_LIMIT`), sparse COO otherwise (autograd flows through
    ``@`` into the dense operand).
    """
    if like is None or not is_tensor(like):
        return mdp.transition_matrix, mdp.transposed_transition_matrix
    torch = _array_module(like)
    matrix = mdp.transition_matrix
    if mdp.n_states * mdp.n_actions * mdp.n_states <= DENSE_ENTRY_LIMIT:
        forward = torch.tensor(matrix.toarray(), dtype=like.dtype, device=like.device)
        return forward, forward.T
    coo = matrix.tocoo()

    def sparse(rows, cols, shape):
        index = torch.as_tensor(np.vstack([rows, cols]).astype(np.int64))
        values = torch.tensor(np.array(coo.data), dtype=like.dtype)  # a copy: the MDP's arrays are read-only
        return torch.sparse_coo_tensor(index, values, shape, check_invariants=True).coalesce().to(like.device)

    return sparse(coo.row, coo.col, matrix.shape), sparse(coo.col, coo.row, matrix.shape[::-1])


def live_policy_matrix(mdp: TabularMDP, policy: np.ndarray) -> sp.csr_array:
    r""":math:`P_\pi` (CSR, (S, S)) with the rows of terminal states zeroed: nothing flows out of a terminal."""
    matrix = mdp.policy_matrix(policy)
    if mdp.terminal.any():
        matrix = sp.csr_array(sp.diags_array((~mdp.terminal).astype(np.float64)) @ matrix)
        matrix.eliminate_zeros()
    return matrix


def policy_step(forward, policy, values, n_states: int, n_actions: int):
    r""":math:`P_\pi V`, i.e. :math:`\sum_a \pi(a \mid s) \sum_{s'} P(s' \mid s, a) V(s')`, shape (S,).

    ``forward`` is the first of :func:`transition_operators`; numpy or torch alike.
    """
    return (policy * (forward @ values).reshape(n_states, n_actions)).sum(1)


# ------------------------------------------------------------- termination
def check_terminates(world, policy, what: str, states=None) -> None:
    """Raise the one ``ValueError`` when, from one of ``states``, the policy can loop forever.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
    what : str
        What needs the episodes to end, for the message, e.g. ``"policy_evaluation with gamma = 1 and no horizon"``.
    states : array_like of int, optional
        The state indices that matter (default: every state).

    Raises
    ------
    ValueError
        Naming the first such state (by name and index) and a loop the policy can follow there.
    """
    mdp = as_mdp(world)
    policy = as_numpy(policy)
    doomed = non_terminating_states(mdp, policy)
    if states is not None:
        wanted = np.zeros(mdp.n_states, dtype=bool)
        wanted[np.asarray(states, dtype=np.int64)] = True
        doomed &= wanted
    if doomed.any():
        s = int(np.argmax(doomed))
        raise ValueError(
            f"{what} needs every episode to end with probability 1, but from state {mdp.state_names[s]} (index {s}) "
            f"the policy can loop forever: {describe_loop(mdp, policy, s)}. Its value would be undefined or infinite. "
            "Pass a finite horizon=, use a policy that reaches a terminal state, or (where gamma = 1 requires it) "
            "use gamma < 1"
        )


def solvable_states(world, policy, what: str | None = None) -> np.ndarray:
    """Indices of the live (non-terminal) states the policy reaches from the start: the ones an objective needs.

    With ``what``, first :func:`check_terminates` on them (``what`` goes into its message).
    """
    mdp = as_mdp(world)
    policy = as_numpy(policy)
    index = np.flatnonzero(reachable_states(mdp, policy) & ~mdp.terminal)
    if what is not None:
        check_terminates(mdp, policy, what, index)
    return index


def q_from_v(world, values) -> np.ndarray:
    r"""``action_values[s, a]`` :math:`= \sum_{s'} P(s' \mid s, a)[R(s, a, s') + \gamma V(s')]`, shape (S, A).

    One Bellman backup of every state-action pair (equation ``eq-q-from-v``).
    Terminal rows are zero.
    """
    mdp = as_mdp(world)
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (mdp.n_states,):
        raise ValueError(f"values must have shape (S,) = ({mdp.n_states},), got {values.shape}")
    # Q(s, a) = sum_{s'} P(s'|s,a) [R(s,a,s') + gamma V(s')]: one sparse mat-vec
    next_values = (mdp.transition_matrix @ values).reshape(mdp.n_states, mdp.n_actions)
    action_values = mdp.expected_rewards + mdp.gamma * next_values
    action_values[mdp.terminal] = 0.0
    return action_values


def v_from_q(policy, action_values) -> np.ndarray:
    r"""``values[s]`` :math:`= \sum_a \pi(a \mid s) Q(s, a)` (equation ``eq-v-from-q``)."""
    policy = np.asarray(policy, dtype=np.float64)
    action_values = np.asarray(action_values, dtype=np.float64)
    if policy.shape != action_values.shape or policy.ndim != 2:
        raise ValueError(
            f"policy and action_values must both have shape (S, A), got {policy.shape} and {action_values.shape}"
        )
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
    matrix = mdp.transition_matrix
    row = state * mdp.n_actions + action
    lo, hi = matrix.indptr[row], matrix.indptr[row + 1]  # the support of P(. | s, a), in next-state order
    total = 0.0
    for s_next, probability, reward in zip(matrix.indices[lo:hi], matrix.data[lo:hi], mdp.transition_rewards[lo:hi]):
        total += probability * (reward + mdp.gamma * values[s_next])
    return float(total)


def policy_evaluation(world, policy, horizon: int | None = None, states=None, every_step: bool = False):
    r"""Exact :math:`V^\pi`, shape (S,): the package's one solver of the Bellman expectation equation.

    Equation ``eq-v-def``, solved as :math:`V = r_\pi + \gamma P_\pi V` with
    :math:`r_\pi(s) = \sum_a \pi(a|s) \sum_{s'} P(s'|s,a) R(s,a,s')` and
    :math:`P_\pi(s, s') = \sum_a \pi(a|s) P(s'|s,a)` (zero out of terminals).

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like or torch.Tensor, shape (S, A)
        ``policy[s, a]`` is :math:`\pi(a \mid s)`.  A tensor gives a differentiable tensor result
        (autograd through it is exact).
    horizon : int, optional
        With a horizon ``H``, the expected return of at most ``H`` more steps,
        :math:`V_H = r_\pi + \gamma P_\pi V_{H-1}`, :math:`V_0 = 0`.
        Without, the infinite-horizon value from the linear solve
        :math:`(I - \gamma P_\pi) V = r_\pi` over the non-terminal states.
    states : array_like of int, optional
        Without a horizon: solve only on these live states (the others get 0), e.g. the
        :func:`solvable_states` an objective depends on.  The caller has checked that the policy ends
        from them; without ``states`` every live state is solved, after :func:`check_terminates` when
        ``gamma = 1``.
    every_step : bool
        With a horizon, return all of :math:`V_0, \dots, V_H` as an array of shape (H + 1, S).

    Raises
    ------
    ValueError
        With ``gamma = 1``, no horizon and no ``states``, when some state can loop forever.
    """
    mdp = as_mdp(world)
    xp = _array_module(policy)
    policy = checked_policy(mdp, policy)
    horizon = check_horizon(horizon)
    expected_rewards = _constant(xp, mdp.expected_rewards, policy)
    live = _constant(xp, (~mdp.terminal).astype(np.float64), policy)
    reward_pi = (policy * expected_rewards).sum(1) * live  # r_pi(s), zero on terminals
    if horizon is not None:
        # V_h = r_pi + gamma P_pi V_{h-1}, P_pi zero out of terminals: one sparse mat-vec per step.
        values = [xp.zeros_like(reward_pi)]
        if xp is np and mdp.n_states <= DENSE_SOLVE_LIMIT:  # a small world: dense P_pi beats scipy.sparse's overhead
            transition_pi = np.einsum("sa,sak->sk", policy, mdp.transitions) * live[:, None]
            for _ in range(horizon):
                values.append(reward_pi + mdp.gamma * (transition_pi @ values[-1]))
        elif xp is np:
            transition_pi = live_policy_matrix(mdp, policy)
            for _ in range(horizon):
                values.append(reward_pi + mdp.gamma * (transition_pi @ values[-1]))
        else:  # a tensor policy: P_pi V as sum_a pi(a|s) (P V)(s, a), differentiable in pi
            forward, _ = transition_operators(mdp, policy)
            for _ in range(horizon):
                values.append(reward_pi + mdp.gamma * live * policy_step(forward, policy, values[-1], *policy.shape))
        return xp.stack(values) if every_step else values[-1]
    if every_step:
        raise ValueError("every_step=True needs a finite horizon")
    if states is None:
        if mdp.gamma == 1.0:
            check_terminates(mdp, policy, "policy_evaluation with gamma = 1 and no horizon")
        states = np.flatnonzero(~mdp.terminal)
    # Solve (I - gamma P_pi) V = r_pi on the chosen live states; V = 0 elsewhere.
    if xp is np and mdp.n_states <= DENSE_SOLVE_LIMIT:  # a small world (the book's): dense P_pi and LAPACK
        transition_pi = np.einsum("sa,sak->sk", policy, mdp.transitions) * live[:, None]
        return solve_on_states(np.eye(mdp.n_states) - mdp.gamma * transition_pi, reward_pi, states)
    if xp is np:  # sparse: P_pi as a CSR (S, S), the system sliced to the live states
        system = sp.identity(mdp.n_states, format="csr") - mdp.gamma * mdp.policy_matrix(policy)
        return solve_on_states(system, reward_pi, states)
    transitions = _constant(xp, mdp.transitions, policy)  # a tensor policy: dense, differentiable (small worlds)
    transition_pi = xp.einsum("sa,sak->sk", policy, transitions) * live[:, None]  # P_pi(s, s'), zero out of terminals
    system = _constant(xp, np.eye(mdp.n_states), policy) - mdp.gamma * transition_pi
    return solve_on_states(system, reward_pi, states)


def action_values(world, policy, horizon: int | None = None) -> np.ndarray:
    r""":math:`Q^\pi`, shape (S, A): one backup of :math:`V^\pi` (equation ``eq-q-from-v``).

    With ``horizon``, :math:`Q_H` from :math:`V_{H-1}`.
    """
    mdp = as_mdp(world)
    if horizon is not None:
        horizon = check_horizon(horizon)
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
