r"""The form of an MDP that the exact solvers iterate on: :math:`P` and :math:`r` on the live states.

Terminal states have value 0, so they drop out of every Bellman equation: the kernel keeps the rows and columns
of the live states only, with the factor :math:`\gamma` folded in where a sweep wants it.  It is built once per MDP
(:func:`kernel_of`, kept by ``mdp.derived``) and holds

* ``matrix`` (L*A, L): :math:`P` restricted to the live states, as a dense array (row ``s*A + a``) when the MDP
  is dense enough (:data:`DENSE_FRACTION`), else CSR with its rows in *action-major* order (row ``a*L + s``),
  so that the maximum over actions of a sweep runs over contiguous memory;
* ``rewards`` (L, A): :math:`r(s, a)` on the live states;
* the operations of :mod:`reinforce_edu.solvers`: :meth:`Kernel.q` (:math:`r + \gamma P v`), :meth:`Kernel.backup`
  (one sweep of :math:`T`, the maximum only: the greedy step with its tie-break is
  :func:`reinforce_edu.values.bellman_operator`'s, applied once to the result), a deterministic policy's rows,
  partial evaluation by sweeps, and its exact evaluation by the one linear solve
  :func:`~reinforce_edu.values.solve_policy_system`.

The sparse sweeps add :math:`\gamma P v` into a copy of the rewards with scipy's own C++ kernel behind
``csr_array @ x`` (:func:`add_product`): one pass and no dispatch, a quarter faster than the public product on the
grids' sweeps (measured: 11.8 against 16.7 ms for modified policy iteration on the 20x20 grid).  It is a private
entry of scipy, so it is pinned by a test (``tests/test_solver_kernel.py``: present in the scipy the tests install,
and equal to the public product, index types and in-place addition included); where a scipy lacks it the public
product runs instead, with the same numbers but the rounding of a separate addition.

Examples
--------
>>> import reinforce_edu as rl
>>> kernel = kernel_of(rl.figure1_world().to_mdp())
>>> kernel.n_live, kernel.dense, kernel.matrix.shape  # 13 live cells of 16, 4 actions
(13, True, (52, 13))
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sparse

try:  # scipy's C++ kernel behind ``csr @ x``, called directly: it adds into a given output, with no dispatch
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # a scipy without it: the public product (tests/test_solver_kernel.py pins its presence)
    _csr_matvec = None

from .mdp import DENSE_ENTRY_LIMIT, TabularMDP
from .values import solve_policy_system

__all__ = ["DENSE_FRACTION", "Kernel", "add_product", "canonical_csr", "gather_rows", "is_dense", "kernel_of"]

#: A transition matrix with at least this fraction of nonzeros is solved with dense linear algebra.
DENSE_FRACTION = 0.05


def add_product(matrix: sparse.csr_array, x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out += matrix @ x`` in place (``x`` and ``out`` contiguous float64), each row's products added to its
    ``out`` entry in storage order: scipy's kernel, or the public product where it is missing.

    Examples
    --------
    >>> out = np.array([1.0, 2.0])
    >>> add_product(sparse.csr_array(np.array([[0.5, 0.5], [0.0, 1.0]])), np.array([2.0, 4.0]), out).tolist()
    [4.0, 6.0]
    """
    if _csr_matvec is not None and matrix.indptr.dtype == matrix.indices.dtype:
        _csr_matvec(matrix.shape[0], matrix.shape[1], matrix.indptr, matrix.indices, matrix.data, x, out)
    else:
        out += matrix @ x
    return out


def is_dense(mdp: TabularMDP) -> bool:
    """Whether the kernel of ``mdp`` is a dense array: at least :data:`DENSE_FRACTION` nonzero, and small enough."""
    n, a = mdp.n_states, mdp.n_actions
    return mdp.transition_matrix.nnz >= DENSE_FRACTION * n * a * n and n * a * n <= DENSE_ENTRY_LIMIT


def gather_rows(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, rows: np.ndarray):
    """``(indptr, indices, data)`` of the CSR rows ``rows`` of a CSR matrix, in that order (one vectorised gather)."""
    starts = indptr[rows]
    counts = indptr[rows + 1] - starts
    new_indptr = np.zeros(len(rows) + 1, dtype=np.int64)
    np.cumsum(counts, out=new_indptr[1:])
    take = np.repeat(starts - new_indptr[:-1], counts) + np.arange(new_indptr[-1])
    return new_indptr, indices[take], data[take]


def canonical_csr(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, shape: tuple) -> sparse.csr_array:
    """A CSR array from arrays already in canonical form (sorted, no duplicates): no checks, no copies."""
    out = sparse.csr_array((data, indices, indptr), shape=shape, copy=False)
    out.has_sorted_indices = True
    out.has_canonical_format = True
    return out


class Kernel:
    """The live part of an MDP, built once per solve: ``matrix`` (L*A, L) and ``rewards`` (L, A).

    Terminal states have value 0, so they drop out: ``matrix`` keeps the rows and columns of the live
    states only (what flows into a terminal flows out of the system).  ``matrix`` is a dense array
    (row ``s*A + a``) when the MDP is dense enough, else CSR with its rows in action-major order (row
    ``a*L + s``), so that the maximum over actions runs over contiguous memory.
    """

    def __init__(self, mdp: TabularMDP):
        self.mdp = mdp
        self.n_states, self.n_actions, self.gamma = mdp.n_states, mdp.n_actions, float(mdp.gamma)
        self.terminal = np.asarray(mdp.terminal, dtype=bool)
        self.live = np.flatnonzero(~self.terminal)
        self.has_terminals = len(self.live) < self.n_states
        self.n_live = n_live = len(self.live)
        a, live = self.n_actions, self.live
        rewards = np.asarray(mdp.expected_rewards, dtype=np.float64)
        rewards = rewards[live] if self.has_terminals else rewards
        matrix = mdp.transition_matrix
        self.dense = is_dense(mdp)
        if self.dense:
            full = mdp.transitions  # built once and kept by the MDP
            if self.has_terminals:
                full = full[live][:, :, live]
            self.matrix = np.ascontiguousarray(full).reshape(n_live * a, n_live)
            self.rewards = rewards
            self.rows = np.arange(n_live) * a  # row of (s, a) is rows[s] + a
            self.step = 1
        else:
            order = (np.arange(a)[:, None] + live[None, :] * a).reshape(-1)  # action-major rows
            indptr, indices, data = gather_rows(matrix.indptr, matrix.indices, matrix.data, order)
            if self.has_terminals:  # drop the terminal columns (their values are 0)
                kept = ~self.terminal[indices]
                entry_rows = np.repeat(np.arange(len(order)), np.diff(indptr))
                indptr = np.concatenate(([0], np.cumsum(np.bincount(entry_rows[kept], minlength=len(order)))))
                renumber = np.cumsum(~self.terminal) - 1  # increasing: the column indices stay sorted
                indices, data = renumber[indices[kept]], data[kept]
            self.matrix = canonical_csr(indptr, indices, data, (len(order), n_live))
            # gamma P: one pass less a sweep
            self._scaled = canonical_csr(indptr, indices, self.gamma * data, (len(order), n_live))
            # gamma P padded to K entries a row (when that wastes little): a policy's rows are then one np.take
            counts = np.diff(indptr)
            width = int(counts.max(initial=0))
            self._padded = None
            if width * len(counts) <= 1.25 * len(data) + len(counts):
                inside = np.arange(width)[None, :] < counts[:, None]
                padded_indices = np.zeros((len(counts), width), dtype=indices.dtype)
                padded_data = np.zeros((len(counts), width))
                padded_indices[inside], padded_data[inside] = indices, self._scaled.data
                padded_indptr = np.arange(0, n_live * width + 1, width, dtype=indices.dtype)
                self._padded = (padded_indices, padded_data, padded_indptr)
            self._rewards_by_action = np.ascontiguousarray(rewards.T)
            self._rewards_flat = self._rewards_by_action.reshape(-1)
            self.rewards = self._rewards_by_action.T
            self.rows = np.arange(n_live)  # row of (s, a) is rows[s] + a * L
            self.step = n_live

    def sparse_rows(self, matrix: sparse.csr_array, rows: np.ndarray) -> sparse.csr_array:
        """The rows ``rows`` of a CSR matrix of this kernel's layout, in that order, as a (len(rows), L) CSR array."""
        return canonical_csr(*gather_rows(matrix.indptr, matrix.indices, matrix.data, rows), (len(rows), self.n_live))

    def policy_rows(self, actions: np.ndarray) -> np.ndarray:
        """The rows of ``matrix`` of a deterministic policy's pairs ``(s, actions[s])``."""
        return self.rows + actions * self.step

    def policy_rewards(self, actions: np.ndarray) -> np.ndarray:
        return self.rewards[np.arange(self.n_live), actions]

    # ---------------------------------------------------------- backups
    def q(self, values: np.ndarray) -> np.ndarray:
        """``r + gamma P v`` on the live states, shape (L, A) (a transposed view in the action-major layout)."""
        if self.dense:
            pv = (self.matrix @ values).reshape(self.n_live, self.n_actions)
            pv *= self.gamma
            pv += self.rewards
            return pv
        # r + gamma (P v), in this order: from a constant start every action ties up to roundoff, and this
        # roundoff is QuantEcon's (the same greedy steps); the sweeps of value iteration use gamma P (backup)
        pv = add_product(self.matrix, values, np.zeros(self.matrix.shape[0])).reshape(self.n_actions, self.n_live)
        pv *= self.gamma
        pv += self._rewards_by_action
        return pv.T

    def backup(self, values: np.ndarray) -> np.ndarray:
        """``max_a [r + gamma P v]`` on the live states, shape (L,): one Bellman sweep."""
        if self.dense:
            return self.q(values).max(axis=1)
        pv = add_product(self._scaled, values, self._rewards_flat.copy())  # r + (gamma P) v, one pass
        return pv.reshape(self.n_actions, self.n_live).max(axis=0)  # over the contiguous action-major rows

    def policy_operator(self, actions: np.ndarray) -> tuple:
        """``(P_sigma, factor, r_sigma)`` of a deterministic policy, for :meth:`sweep_policy` (once per policy).

        Sparse: ``P_sigma`` already holds the factor gamma (``factor`` None); dense: ``factor`` is gamma.
        """
        rows = self.policy_rows(actions)
        if self.dense:  # scaling the vector each sweep is cheaper than scaling this (L, L) block once
            block, scale = np.take(self.matrix, rows, axis=0), self.gamma
        else:
            matrix, scale = self._scaled, None
            if self._padded is not None:  # explicit zeros pad the rows: harmless in a product
                padded_indices, padded_data, padded_indptr = self._padded
                block = canonical_csr(padded_indptr, np.take(padded_indices, rows, axis=0).reshape(-1),
                                      np.take(padded_data, rows, axis=0).reshape(-1), (len(rows), self.n_live))
            else:
                block = self.sparse_rows(matrix, rows)
        return block, scale, self.policy_rewards(actions)

    @staticmethod
    def sweep_policy(operator: tuple, values: np.ndarray, sweeps: int, span_stop: float | None = None,
                     has_terminals: bool = False) -> np.ndarray:
        """Up to ``sweeps`` backups ``V <- r_sigma + gamma P_sigma V`` of a deterministic policy (partial evaluation).

        With ``span_stop``, the sweeps stop early, after the first one whose change ``d`` has
        ``max d - min d <= span_stop`` (with terminals, whose change is 0, counted in the span).  The span is
        looked at after sweeps 1, 2, 4, 8, ... only: a sparse sweep costs about as much as the check.
        """
        block, scale, reward = operator
        values = np.array(values, dtype=np.float64)
        buffer = np.empty_like(values)
        for sweep in range(1, sweeps + 1):
            if scale is not None:  # dense: P_sigma v, then the factor
                np.matmul(block, values, out=buffer)
                buffer *= scale
                buffer += reward
            else:  # sparse: r_sigma + (gamma P_sigma) v, one pass
                np.copyto(buffer, reward)
                add_product(block, values, buffer)
            values, buffer = buffer, values
            if span_stop is not None and sweep & (sweep - 1) == 0 and sweep < sweeps:
                np.subtract(values, buffer, out=buffer)  # buffer is free until the next sweep writes it
                high, low = float(buffer.max()), float(buffer.min())
                if has_terminals:
                    high, low = max(high, 0.0), min(low, 0.0)
                if high - low <= span_stop:
                    break
        return values

    def solve(self, actions: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``V^sigma`` on the live states: ``(I - gamma P_sigma) V = r_sigma`` by the one linear solve."""
        rows = self.policy_rows(actions)
        if self.dense:  # a fresh (L, L) copy, which the solve may overwrite
            block = np.take(self.matrix, rows, axis=0)
        else:
            block = self.sparse_rows(self.matrix, rows)
        return solve_policy_system(block, rhs, None, self.gamma, overwrite=True)

    def expand(self, live_values: np.ndarray) -> np.ndarray:
        """Live values (L,) as values of every state (S,), zero on terminals."""
        if not self.has_terminals:
            return live_values
        out = np.zeros(self.n_states)
        out[self.live] = live_values
        return out

    def expand_q(self, live_q: np.ndarray) -> np.ndarray:
        if not self.has_terminals:
            return live_q
        out = np.zeros((self.n_states, self.n_actions))
        out[self.live] = live_q
        return out


def kernel_of(mdp: TabularMDP) -> Kernel:
    """The MDP's kernel, built on its first solve and kept in the (immutable) MDP's cache of derived forms.

    Like ``mdp.transition_matrix`` and QuantEcon's ``DiscreteDP`` constructor, the live-state, action-major form is
    a one-off cost per MDP rather than per solve.  A dense kernel that copies its block (dense with terminals) is
    not kept, so that the cache never doubles a big dense array.
    """
    if is_dense(mdp) and mdp.terminal.any():
        return Kernel(mdp)
    return mdp.derived("solver_kernel.kernel", Kernel)
