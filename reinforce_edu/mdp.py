r"""Finite Markov decision processes stored as arrays.

A finite MDP is the tuple :math:`(\mathcal{S}, \mathcal{A}, P, R, \gamma, \rho_0)`
of the book's chapter on the MDP (:ref:`chapter 2 <ch-mdp>`):

``transitions[s, a, s_next]``
    :math:`P(s' \mid s, a)`, the probability that taking action ``a`` in state
    ``s`` moves the agent to ``s_next``.  Every row ``transitions[s, a]`` is a
    probability distribution.
``rewards[s, a, s_next]``
    :math:`R(s, a, s')`, the reward paid for that transition.  A reward that
    does not depend on the next state may be given as an ``(S, A)`` array; it is
    broadcast to ``(S, A, S)``.
``gamma``
    The discount factor :math:`\gamma \in [0, 1]`.  ``gamma = 1`` is allowed:
    the notes' returns are undiscounted.
``initial[s]``
    :math:`\rho_0(s)`, the probability that an episode starts in ``s``.
``terminal[s]``
    ``True`` for the states where an episode ends.

Storage.  Whatever the constructor, the MDP holds :math:`P` as one sparse
state-action by next-state matrix, :attr:`TabularMDP.transition_matrix`
(scipy CSR, shape ``(S*A, S)``, row ``s*A + a`` is :math:`P(\cdot \mid s, a)`),
the expected rewards :math:`r(s, a) = \sum_{s'} P(s' \mid s, a) R(s, a, s')`
(:attr:`TabularMDP.expected_rewards`) and the per-transition rewards aligned
with the matrix's stored entries (:attr:`TabularMDP.transition_rewards`).  Every
exact solver of the package works on that form: a sweep is one sparse
matrix-vector product.  The dense ``(S, A, S)`` arrays of the book,
:attr:`TabularMDP.transitions` and :attr:`TabularMDP.rewards`, are built on
demand (and kept) for worlds small enough; :meth:`TabularMDP.from_sparse`
builds a world of :math:`10^4` states without ever allocating them.

The terminal convention (a choice the project makes and the book states): a
terminal state is *absorbing with zero reward* -- every action leaves it where
it is and pays nothing.  An episode is over as soon as it enters one, so the
reward for *entering* a terminal is paid on the transition into it.  With this
convention the value of every terminal state is zero, and a finite MDP with
terminals is an ordinary MDP, so the linear-algebra solvers need no special
case.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np
import scipy.sparse as sp

from .mdp_rules import (
    PROBABILITY_TOLERANCE,
    as_float_array,
    check_initial,
    check_terminal_mask,
    first_index,
    frozen,
    sparse_form,
    validated,
)

# The graph searches on an MDP's support live in reachability; re-exported here, where the book's chapter 8 imports
# reachable_states from.
from .reachability import describe_loop, non_terminating_states, reachable_states  # noqa: F401
from .validation import check_gamma

#: Largest number of entries ``S * A * S`` for which the dense arrays ``transitions`` / ``rewards`` are built
#: on demand (10^7 float64 entries = 80 MB per array); a bigger world is used through ``transition_matrix``.
DENSE_ENTRY_LIMIT = 10_000_000


class TabularMDP:
    r"""A finite MDP :math:`(\mathcal{S}, \mathcal{A}, P, R, \gamma, \rho_0)` with terminal states.

    Parameters
    ----------
    transitions : array_like, shape (S, A, S)
        ``transitions[s, a, s_next]`` is :math:`P(s' \mid s, a)`.
    rewards : array_like, shape (S, A, S) or (S, A)
        ``rewards[s, a, s_next]`` is :math:`R(s, a, s')`; an ``(S, A)`` array
        means the reward does not depend on the next state.
    gamma : float
        Discount factor, between 0 and 1 inclusive.
    initial : array_like, shape (S,)
        Start distribution :math:`\rho_0`.
    terminal : array_like of bool, shape (S,)
        Terminal mask.  Terminal states must be absorbing with zero reward.
    state_names, action_names : sequence of str, optional
        Readable names used when printing (defaults ``"s0"``, ``"a0"``, ...).

    Notes
    -----
    This constructor takes the dense arrays of the book.  A big world is built
    with :meth:`from_sparse` from its sparse transition matrix; both give an
    object with the same attributes, and every function of the package treats
    them alike.  The object is immutable.

    Raises
    ------
    ValueError
        When a rule is broken; the message states the rule, the offending
        state/action and the numbers.
    TypeError
        When an argument is not numeric at all.

    Examples
    --------
    The notes' one slippery move, by hand: from ``s`` the action goes right with 0.8 and slips up with 0.2, both
    paying the step cost -1, into two terminal cells.  The MDP keeps :math:`P` as a sparse matrix and the expected
    reward :math:`r(s, a) = 0.8 \cdot (-1) + 0.2 \cdot (-1) = -1`:

    >>> import numpy as np
    >>> transitions = np.zeros((3, 1, 3))
    >>> transitions[0, 0, 1:] = [0.8, 0.2]  # s -> s'_1 (right) or s'_2 (slipped up)
    >>> transitions[1, 0, 1] = transitions[2, 0, 2] = 1.0  # the two outcomes are terminal: absorbing
    >>> rewards = np.zeros((3, 1, 3))
    >>> rewards[0, 0, 1:] = -1.0
    >>> mdp = TabularMDP(transitions, rewards, 1.0, [1.0, 0.0, 0.0], [False, True, True], state_names=("s", "s1", "s2"))
    >>> mdp.transition_matrix.toarray()[0].tolist(), mdp.expected_rewards[0].tolist()
    ([0.0, 0.8, 0.2], [-1.0])

    A broken rule is named, with the state, the action and the numbers:

    >>> transitions[0, 0, 2] = 0.1
    >>> TabularMDP(transitions, rewards, 1.0, [1.0, 0.0, 0.0], [False, True, True])
    Traceback (most recent call last):
    ...
    ValueError: each row transitions[s, a, :] must sum to 1 (within 1e-09), but the row for state s0 (index 0),
    action a0 (index 0) sums to 0.9

    The Figure 1 world is an MDP of 16 states and 4 actions:

    >>> import reinforce_edu as rl
    >>> world_mdp = rl.figure1_world().to_mdp()
    >>> world_mdp.n_states, world_mdp.n_actions, [world_mdp.state_names[s] for s in np.flatnonzero(world_mdp.terminal)]
    (16, 4, ['(3,1)', '(0,3)', '(1,3)'])
    """

    __slots__ = (
        "_dense_transitions", "_dense_rewards", "_matrix", "_transition_rewards", "_expected_rewards",
        "_has_transition_rewards", "gamma", "initial", "terminal", "state_names", "action_names", "_cache",
    )

    def __init__(
        self,
        transitions: Any,
        rewards: Any,
        gamma: float,
        initial: Any,
        terminal: Any,
        state_names: Sequence[str] = (),
        action_names: Sequence[str] = (),
    ) -> None:
        transitions = as_float_array("transitions", transitions)
        rewards = as_float_array("rewards", rewards)
        initial_raw = as_float_array("initial", initial)
        terminal = check_terminal_mask(terminal)

        if transitions.ndim != 3 or transitions.shape[0] != transitions.shape[2]:
            raise ValueError(f"transitions must have shape (S, A, S), got {transitions.shape}")
        n_states, n_actions, _ = transitions.shape
        if n_states == 0 or n_actions == 0:
            raise ValueError(f"an MDP needs at least one state and one action, got shape {transitions.shape}")
        if rewards.shape == (n_states, n_actions):
            rewards = np.broadcast_to(rewards[:, :, None], transitions.shape).copy()
        if rewards.shape != transitions.shape:
            raise ValueError(
                f"rewards must have shape (S, A, S) = {transitions.shape} or (S, A) = {(n_states, n_actions)}, "
                f"got {rewards.shape}"
            )
        if initial_raw.shape != (n_states,):
            raise ValueError(f"initial must have shape (S,) = ({n_states},), got {initial_raw.shape}")
        if terminal.shape != (n_states,):
            raise ValueError(f"terminal must have shape (S,) = ({n_states},), got {terminal.shape}")

        for name, array in (("transitions", transitions), ("rewards", rewards)):  # every dense entry, kept
            bad = ~np.isfinite(array)
            if bad.any():
                index = first_index(bad)
                raise ValueError(f"{name} must be finite, but {name}[{', '.join(map(str, index))}] = {array[index]}")
        # The CSR form (the support of P, in row order) and the rewards on it, then the one validator.
        matrix = sp.csr_array(transitions.reshape(n_states * n_actions, n_states))
        matrix.eliminate_zeros()
        matrix.sort_indices()
        rows = np.repeat(np.arange(n_states * n_actions), np.diff(matrix.indptr))
        transition_rewards = rewards.reshape(n_states * n_actions, n_states)[rows, matrix.indices]
        fields = validated(matrix, transition_rewards, np.einsum("ijk,ijk->ij", transitions, rewards), gamma,
                            initial_raw, terminal, state_names, action_names, dense=True)
        self._set(**fields, dense=(transitions, rewards))

    def _set(
        self, *, matrix, transition_rewards, has_transition_rewards, expected_rewards, gamma, initial, terminal,
        state_names, action_names, dense=None,
    ) -> None:
        for array in (matrix.data, matrix.indices, matrix.indptr, transition_rewards, expected_rewards, terminal):
            frozen(array)
        setter = object.__setattr__
        setter(self, "_matrix", matrix)
        setter(self, "_transition_rewards", transition_rewards)
        setter(self, "_has_transition_rewards", has_transition_rewards)
        setter(self, "_expected_rewards", expected_rewards)
        setter(self, "gamma", gamma)
        setter(self, "initial", initial)
        setter(self, "terminal", terminal)
        setter(self, "state_names", state_names)
        setter(self, "action_names", action_names)
        setter(self, "_dense_transitions", None if dense is None else frozen(dense[0]))
        setter(self, "_dense_rewards", None if dense is None else frozen(dense[1]))
        setter(self, "_cache", {})

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"TabularMDP is immutable: cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"TabularMDP is immutable: cannot delete field {name!r}")

    def __getstate__(self) -> dict:
        return {name: getattr(self, name) for name in self.__slots__ if name != "_cache"}

    def __setstate__(self, state: Any) -> None:  # pickle and copy.deepcopy restore through here
        if isinstance(state, tuple):  # (None, slots) from the default protocol
            state = state[1]
        for name, value in state.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_cache", {})

    # ------------------------------------------------------------ sparse form
    @classmethod
    def from_sparse(
        cls,
        transition_matrix: Any,
        rewards_sa: Any,
        gamma: float,
        initial: Any,
        terminal: Any,
        state_names: Sequence[str] | None = None,
        action_names: Sequence[str] | None = None,
        *,
        transition_rewards: Any = None,
    ) -> "TabularMDP":
        r"""Build an MDP from its sparse state-action by next-state transition matrix.

        Parameters
        ----------
        transition_matrix : scipy.sparse matrix or array, shape (S*A, S)
            Row ``s*A + a`` is :math:`P(\cdot \mid s, a)`.  It is converted to
            CSR with sorted indices and no explicit zeros (a copy).
        rewards_sa : array_like, shape (S, A), or None
            Expected rewards :math:`r(s, a) = \sum_{s'} P(s' \mid s, a) R(s, a, s')`.
            ``None`` computes them from ``transition_rewards``.
        gamma : float
            Discount factor, between 0 and 1 inclusive.
        initial : array_like, shape (S,)
            Start distribution :math:`\rho_0`.
        terminal : array_like of bool, shape (S,)
            Terminal mask; terminal states must be absorbing with zero reward.
        state_names, action_names : sequence of str, optional
            Readable names (defaults ``"s0"``, ``"a0"``, ...).
        transition_rewards : array_like, optional
            :math:`R(s, a, s')` for each stored entry of ``transition_matrix``,
            aligned with its ``data`` in CSR order after sorting indices (give it
            with a CSR matrix whose indices are sorted and that has no explicit
            zeros, or a COO/CSR whose entries are in row-major order).  Without
            it, :math:`R(s, a, s') = r(s, a)` for every next state.  When both
            are given they must agree.

        Raises
        ------
        ValueError
            A shape, a probability row, the start distribution or the terminal
            rule is wrong (the message names the state, the action and the numbers).
        """
        matrix, rewards_data, terminal = sparse_form(transition_matrix, transition_rewards, terminal)
        mdp = cls.__new__(cls)
        mdp._set(**validated(matrix, rewards_data, rewards_sa, gamma, initial, terminal, state_names, action_names,
                              dense=False))
        return mdp

    def _with(self, **changes: Any) -> "TabularMDP":
        """A copy sharing the (immutable) dynamics, with ``gamma`` or ``initial`` changed and checked."""
        mdp = type(self).__new__(type(self))
        dense = None if self._dense_transitions is None else (self._dense_transitions, self._dense_rewards)
        mdp._set(
            matrix=self._matrix,
            transition_rewards=self._transition_rewards,
            has_transition_rewards=self._has_transition_rewards,
            expected_rewards=self._expected_rewards,
            gamma=check_gamma(changes.get("gamma", self.gamma)),
            initial=check_initial(changes["initial"], self.n_states, self.state_names)
            if "initial" in changes else self.initial,
            terminal=self.terminal,
            state_names=self.state_names,
            action_names=self.action_names,
            dense=dense,
        )
        return mdp

    # ------------------------------------------------------------------ sizes
    @property
    def n_states(self) -> int:
        """Number of states :math:`|\\mathcal{S}|`."""
        return self._matrix.shape[1]

    @property
    def n_actions(self) -> int:
        """Number of actions :math:`|\\mathcal{A}|`."""
        return self._matrix.shape[0] // self._matrix.shape[1]

    @property
    def is_sparse(self) -> bool:
        """True when the MDP was built from its sparse form (:meth:`from_sparse`, as grid worlds are).

        Every function works the same on either form; on a sparse one the dense arrays are only built
        (and kept) when :attr:`transitions` or :attr:`rewards` is read."""
        return self._dense_transitions is None

    @property
    def transition_matrix(self) -> sp.csr_array:
        r""":math:`P` as a CSR array of shape ``(S*A, S)``: row ``s*A + a`` is :math:`P(\cdot \mid s, a)`.

        Indices are sorted, there are no explicit zeros, so the stored entries
        of a row are exactly the support of :math:`P(\cdot \mid s, a)`.  The
        same object is returned every time; do not modify it.
        """
        return self._matrix

    @property
    def transposed_transition_matrix(self) -> sp.csr_array:
        r""":math:`P^\top` as a CSR array of shape ``(S, S*A)`` (cached): ``transposed_transition_matrix @ x``
        pushes a state-action distribution ``x`` (flattened ``(S, A)``) one step forward."""
        def build(mdp: TabularMDP) -> sp.csr_array:
            transposed = sp.csr_array(mdp._matrix.T)
            transposed.sort_indices()
            for array in (transposed.data, transposed.indices, transposed.indptr):
                frozen(array)
            return transposed

        return self.derived("mdp.transposed", build)

    @property
    def transition_rewards(self) -> np.ndarray:
        r""":math:`R(s, a, s')` for each stored entry of :attr:`transition_matrix` (aligned with its ``data``)."""
        return self._transition_rewards

    @property
    def expected_rewards(self) -> np.ndarray:
        r"""``expected_rewards[s, a]`` :math:`= \sum_{s'} P(s' \mid s, a) R(s, a, s')`, shape (S, A) (computed once)."""
        return self._expected_rewards

    def derived(self, key: str, build: Callable[["TabularMDP"], Any]) -> Any:
        """A form derived from this MDP, built once by ``build(self)`` and kept under ``key`` (the MDP is immutable).

        The per-MDP cache of the package: the dense arrays of a sparse world, :math:`P^\\top`, the solvers'
        kernel, the samplers' outcome tables.  Name a key after its module (``"sampling.outcome_tables"``); a
        copy of the MDP (``with_gamma``, ``with_initial``, pickling) starts with an empty cache.  Do not modify
        what it returns.

        Examples
        --------
        >>> import reinforce_edu as rl
        >>> mdp = rl.figure1_world().to_mdp()
        >>> first = mdp.derived("example.live_count", lambda m: int((~m.terminal).sum()))
        >>> first, mdp.derived("example.live_count", lambda m: -1)  # built once: the second build is not called
        (13, 13)
        """
        cache = self._cache
        if key not in cache:
            cache[key] = build(self)
        return cache[key]

    def _check_dense_size(self, name: str) -> None:
        entries = self.n_states * self.n_actions * self.n_states
        if entries > DENSE_ENTRY_LIMIT:
            raise ValueError(
                f"mdp.{name} would be a dense (S, A, S) = ({self.n_states}, {self.n_actions}, {self.n_states}) array "
                f"of {entries:,} entries ({entries * 8 / 1e9:.1f} GB), more than DENSE_ENTRY_LIMIT = "
                f"{DENSE_ENTRY_LIMIT:,}; use mdp.transition_matrix (sparse, shape (S*A, S)), "
                "mdp.transition_rewards and mdp.expected_rewards instead"
            )

    @property
    def transitions(self) -> np.ndarray:
        r"""The dense ``(S, A, S)`` array :math:`P(s' \mid s, a)`, built on demand for a sparse world (read-only).

        Raises
        ------
        ValueError
            The world is too big for a dense array (more than :data:`DENSE_ENTRY_LIMIT` entries).
        """
        if self._dense_transitions is None:
            self._check_dense_size("transitions")
            return self.derived("mdp.transitions", lambda mdp: frozen(mdp._matrix.toarray().reshape(mdp._dense_shape)))
        return self._dense_transitions

    @property
    def rewards(self) -> np.ndarray:
        r"""The dense ``(S, A, S)`` array :math:`R(s, a, s')`, built on demand for a sparse world (read-only).

        For a world built from its sparse form, the reward of a transition
        that has probability zero is 0 when ``transition_rewards`` were given,
        and :math:`r(s, a)` otherwise (the reward did not depend on the next state).

        Raises
        ------
        ValueError
            The world is too big for a dense array (more than :data:`DENSE_ENTRY_LIMIT` entries).
        """
        if self._dense_rewards is None:
            self._check_dense_size("rewards")
            return self.derived("mdp.rewards", _dense_rewards_of)
        return self._dense_rewards

    @property
    def _dense_shape(self) -> tuple[int, int, int]:
        return (self.n_states, self.n_actions, self.n_states)

    @property
    def is_deterministic(self) -> bool:
        """True when every ``transitions[s, a]`` puts all its mass on one next state."""
        largest = np.maximum.reduceat(self._matrix.data, self._matrix.indptr[:-1])
        return bool(np.all(np.isclose(largest, 1.0, atol=PROBABILITY_TOLERANCE, rtol=0)))

    def with_gamma(self, gamma: float) -> "TabularMDP":
        """The same MDP with another discount factor."""
        return self._with(gamma=gamma)

    def with_initial(self, start: Any) -> "TabularMDP":
        r"""The same MDP (same :math:`P`, :math:`R`, :math:`\gamma`, terminals) with another start distribution.

        Parameters
        ----------
        start : int or array_like, shape (S,)
            A state index (every episode starts there: :math:`\rho_0` becomes a point mass), or a whole
            start distribution :math:`\rho_0`.  A tuple is a grid cell, which only a grid world can
            resolve: use :meth:`GridWorld.with_start <reinforce_edu.gridworld.GridWorld.with_start>`.

        Raises
        ------
        TypeError
            ``start`` is a tuple (a cell) or not a number.
        ValueError
            ``start`` is not a state index, or not a valid distribution.
        """
        if isinstance(start, tuple):
            raise TypeError(f"a cell {start} needs a grid world; with a TabularMDP pass a state index")
        if np.ndim(start) == 0:
            state = int(start)
            if not 0 <= state < self.n_states:
                raise ValueError(f"start must be a state index in [0, {self.n_states}), got {start}")
            initial = np.zeros(self.n_states)
            initial[state] = 1.0  # rho_0 = a point mass on the new start
        else:
            initial = start
        return self._with(initial=initial)

    def __repr__(self) -> str:
        return (
            f"TabularMDP(n_states={self.n_states}, n_actions={self.n_actions}, gamma={self.gamma}, "
            f"terminal={[self.state_names[s] for s in np.flatnonzero(self.terminal)]})"
        )

    # ---------------------------------------------------------------- policies
    def check_policy(self, policy: Any, name: str = "policy") -> np.ndarray:
        r"""Validate a tabular policy and return it as a float64 ``(S, A)`` array.

        ``policy[s, a]`` is :math:`\pi(a \mid s)`.  Every row of a non-terminal
        state must be a probability distribution (rows of terminal states are
        never used and are not checked beyond being finite and non-negative).
        """
        array = as_float_array(name, policy)
        if array.shape != (self.n_states, self.n_actions):
            raise ValueError(
                f"{name} must have shape (S, A) = ({self.n_states}, {self.n_actions}), got {array.shape}"
            )
        bad = ~np.isfinite(array)
        if bad.any():
            s, a = first_index(bad)
            raise ValueError(
                f"{name} must be finite, but {name}[{s}, {a}] = pi({self.action_names[a]} | {self.state_names[s]}) "
                f"= {array[s, a]}"
            )
        negative = array < 0
        if negative.any():
            s, a = first_index(negative)
            raise ValueError(
                f"{name} probabilities must be non-negative, but pi({self.action_names[a]} | {self.state_names[s]}) "
                f"= {name}[{s}, {a}] = {array[s, a]}"
            )
        sums = array.sum(axis=1)
        off = (np.abs(sums - 1.0) > 1e-6) & ~self.terminal
        if off.any():
            s = int(np.argmax(off))
            raise ValueError(
                f"each row {name}[s, :] of a non-terminal state must sum to 1, but the row of state "
                f"{self.state_names[s]} (index {s}) sums to {float(sums[s])!r}"
            )
        return array

    def _action_weights(self, weights: np.ndarray) -> sp.csr_array:
        """The (S, S*A) CSR matrix with ``weights[s, a]`` at ``[s, s*A + a]``: ``C @ transition_matrix`` mixes rows."""
        n_states, n_actions = self.n_states, self.n_actions
        indptr = np.arange(0, n_states * n_actions + 1, n_actions)
        columns = np.arange(n_states * n_actions)
        return sp.csr_array((np.ascontiguousarray(weights, dtype=np.float64).reshape(-1), columns, indptr),
                            shape=(n_states, n_states * n_actions))

    def policy_matrix(self, policy: Any) -> sp.csr_array:
        r"""The state-to-state matrix :math:`P_\pi[s, s'] = \sum_a \pi(a \mid s) P(s' \mid s, a)`, CSR (S, S).

        Every row is computed from ``policy`` as given, terminal rows included
        (a terminal's row is :math:`\sum_a \pi(a \mid s)` on the diagonal: 1 for
        a policy whose terminal rows are distributions).  The policy is not
        validated here (see :meth:`check_policy`); explicit zeros are removed.
        """
        policy = np.asarray(policy, dtype=np.float64)
        if policy.shape != (self.n_states, self.n_actions):
            raise ValueError(f"policy must have shape (S, A) = ({self.n_states}, {self.n_actions}), got {policy.shape}")
        matrix = sp.csr_array(self._action_weights(policy) @ self._matrix)
        matrix.eliminate_zeros()
        matrix.sort_indices()
        return matrix

    def policy_rewards(self, policy: Any) -> np.ndarray:
        r"""The expected one-step reward under the policy, :math:`r_\pi(s) = \sum_a \pi(a \mid s) r(s, a)`, (S,)."""
        policy = np.asarray(policy, dtype=np.float64)
        if policy.shape != (self.n_states, self.n_actions):
            raise ValueError(f"policy must have shape (S, A) = ({self.n_states}, {self.n_actions}), got {policy.shape}")
        return (policy * self._expected_rewards).sum(axis=1)

    def support_graph(self, policy: Any) -> sp.csr_array:
        """CSR (S, S) of counts: ``[s, s_next]`` is the number of actions with ``policy[s, a] > 0`` that reach
        ``s_next`` from ``s`` with positive probability (the branches of an enumeration; nonzero = an edge)."""
        pattern = sp.csr_array(
            (np.ones_like(self._matrix.data), self._matrix.indices, self._matrix.indptr), shape=self._matrix.shape
        )
        graph = sp.csr_array(self._action_weights(np.asarray(policy) > 0) @ pattern)
        graph.eliminate_zeros()
        graph.sort_indices()
        return graph

    def support_edges(self, policy: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(sources, targets)``: one entry per stored transition ``s -> s_next`` of an action with
        ``policy[s, a] > 0`` (repeats kept).  The edge list of :meth:`support_graph`, for graph searches."""
        matrix = self._matrix
        rows = np.repeat(np.arange(self.n_states * self.n_actions), np.diff(matrix.indptr))
        keep = (np.asarray(policy) > 0).reshape(-1)[rows]
        return rows[keep] // self.n_actions, matrix.indices[keep]

    def outcomes(self, state: int, action: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The support of :math:`P(\cdot \mid s, a)`: ``(next_states, probabilities, rewards)``, in next-state order.

        Read-only views of one row of :attr:`transition_matrix` and of :attr:`transition_rewards`.
        """
        row = int(state) * self.n_actions + int(action)
        lo, hi = self._matrix.indptr[row], self._matrix.indptr[row + 1]
        return self._matrix.indices[lo:hi], self._matrix.data[lo:hi], self._transition_rewards[lo:hi]


def _dense_rewards_of(mdp: TabularMDP) -> np.ndarray:
    """The dense (S, A, S) rewards of a sparse world (zero off the support when per-transition rewards were given)."""
    if mdp._has_transition_rewards:
        matrix = mdp._matrix
        dense = sp.csr_array((mdp._transition_rewards, matrix.indices, matrix.indptr), shape=matrix.shape)
        return frozen(dense.toarray().reshape(mdp._dense_shape))
    return frozen(np.broadcast_to(mdp._expected_rewards[:, :, None], mdp._dense_shape).copy())


def as_mdp(world: Any) -> TabularMDP:
    """Accept a :class:`TabularMDP` or anything with a ``to_mdp()`` method (a grid world)."""
    if isinstance(world, TabularMDP):
        return world
    to_mdp = getattr(world, "to_mdp", None)
    if callable(to_mdp):
        return to_mdp()
    raise TypeError(f"expected a TabularMDP or a GridWorld, got {type(world).__name__}")
