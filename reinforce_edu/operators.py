r"""An MDP's transition operators under a policy, for numpy and for torch.

The exact dynamic programmes move values backward and probability mass forward through the same two operators:

* :math:`P`, the state-action by next-state matrix, as an ``(S*A, S)`` operator (``forward``): ``forward @ V`` is
  :math:`\sum_{s'} P(s' \mid s, a) V(s')` for every pair, flattened; and its transpose :math:`P^\top`
  (``backward``), which pushes a flattened ``(S, A)`` state-action mass one step forward;
* :math:`P_\pi(s, s') = \sum_a \pi(a \mid s) P(s' \mid s, a)`, the state-to-state matrix of a policy, with the rows
  of terminal states zeroed (an episode stops there): sparse CSR for numpy (:func:`live_policy_matrix`), dense
  for a small world or a ``torch.Tensor`` policy (:func:`dense_policy_matrix`, differentiable in the policy).

For numpy they are the MDP's scipy CSR matrices; for a tensor policy, constant tensors of its dtype and device,
so that autograd through a dynamic programme gives the exact policy gradient.

Examples
--------
>>> import reinforce_edu as rl
>>> world = rl.figure1_world()
>>> mdp = world.to_mdp()
>>> matrix = live_policy_matrix(mdp, rl.uniform_policy(world))
>>> matrix.shape, float(matrix.sum(axis=1)[world.state_index((3, 1))])  # the +5 is terminal: its row is zero
((16, 16), 0.0)
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .arrays import array_module, constant, is_tensor
from .mdp import DENSE_ENTRY_LIMIT, TabularMDP

__all__ = ["dense_policy_matrix", "live_policy_matrix", "policy_step", "transition_operators"]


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
    torch = array_module(like)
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


def dense_policy_matrix(mdp: TabularMDP, policy, xp=np):
    r""":math:`P_\pi` as a dense (S, S) array or tensor, rows of terminal states zeroed (small worlds; autograd
    flows through it into a tensor ``policy``)."""
    live = constant(xp, (~mdp.terminal).astype(np.float64), policy)
    return xp.einsum("sa,sak->sk", policy, constant(xp, mdp.transitions, policy)) * live[:, None]


def policy_step(forward, policy, values, n_states: int, n_actions: int):
    r""":math:`P_\pi V`, i.e. :math:`\sum_a \pi(a \mid s) \sum_{s'} P(s' \mid s, a) V(s')`, shape (S,).

    ``forward`` is the first of :func:`transition_operators`; numpy or torch alike.
    """
    return (policy * (forward @ values).reshape(n_states, n_actions)).sum(1)
