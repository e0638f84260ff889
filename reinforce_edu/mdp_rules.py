r"""The rules a finite MDP must obey, each checked once, on the MDP's CSR form.

Both constructors of :class:`~reinforce_edu.mdp.TabularMDP` end in :func:`validated`: the dense one converts its
``(S, A, S)`` arrays to the CSR form first.  The rules (the terms of :mod:`reinforce_edu.mdp`):

* every entry is finite; every transition probability is non-negative;
* every row :math:`P(\cdot \mid s, a)` sums to 1 (within :data:`PROBABILITY_TOLERANCE`);
* the expected rewards :math:`r(s, a)`, when given with the per-transition rewards, equal
  :math:`\sum_{s'} P(s' \mid s, a) R(s, a, s')`;
* the start distribution :math:`\rho_0` is a distribution over the states;
* a terminal state is absorbing with zero reward under every action;
* the names, when given, are one per state and one per action.

A message states the rule, then where it broke: the state and action by name and index, the entry as the caller
wrote it (``transitions[s, a, s']`` for dense arrays, ``transition_matrix[s*A + a, s']`` for the sparse form),
and the value.

Examples
--------
>>> import numpy as np
>>> check_initial(np.array([0.5, 0.4]), 2, ("s0", "s1"))
Traceback (most recent call last):
...
ValueError: initial must sum to 1 (within 1e-09), got a sum of 0.9
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from .validation import check_gamma

#: Tolerance for "a row of probabilities sums to one".
PROBABILITY_TOLERANCE = 1e-9


def as_float_array(name: str, value: Any) -> np.ndarray:
    """Convert ``value`` to a float64 array, with an error that names ``name``."""
    try:
        array = np.array(value, dtype=np.float64)  # a copy: the MDP freezes its arrays, not the caller's
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be an array of numbers, got {type(value).__name__}: {error}") from None
    return array


def first_index(mask: np.ndarray) -> tuple[int, ...]:
    """The first index (in C order) at which a boolean array is True."""
    return tuple(int(i) for i in np.argwhere(mask)[0])


def frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def check_terminal_mask(value: Any) -> np.ndarray:
    terminal_raw = np.asarray(value)
    if terminal_raw.dtype != bool:
        if not np.issubdtype(terminal_raw.dtype, np.number) or not np.isin(terminal_raw, (0, 1)).all():
            raise TypeError(f"terminal must be a boolean mask of shape (S,), got dtype {terminal_raw.dtype}")
    return np.array(terminal_raw, dtype=bool)


def check_names(state_names: Any, action_names: Any, n_states: int, n_actions: int) -> tuple[tuple, tuple]:
    state_names = tuple(str(n) for n in (state_names or ())) or tuple(f"s{i}" for i in range(n_states))
    action_names = tuple(str(n) for n in (action_names or ())) or tuple(f"a{i}" for i in range(n_actions))
    if len(state_names) != n_states:
        raise ValueError(f"state_names must have {n_states} entries, got {len(state_names)}")
    if len(action_names) != n_actions:
        raise ValueError(f"action_names must have {n_actions} entries, got {len(action_names)}")
    return state_names, action_names


def check_initial(initial: Any, n_states: int, state_names: tuple[str, ...]) -> np.ndarray:
    initial = as_float_array("initial", initial)
    if initial.shape != (n_states,):
        raise ValueError(f"initial must have shape (S,) = ({n_states},), got {initial.shape}")
    bad = ~np.isfinite(initial)
    if bad.any():
        (s,) = first_index(bad)
        raise ValueError(f"initial must be finite, but initial[{s}] = {initial[s]}")
    if (initial < 0).any():
        s = int(np.argmax(initial < 0))
        raise ValueError(
            f"initial probabilities must be non-negative, but initial[{s}] ({state_names[s]}) = {initial[s]}"
        )
    if initial.sum() == 0:
        raise ValueError("initial distribution is empty: all entries are 0, so no episode can start")
    if abs(initial.sum() - 1.0) > PROBABILITY_TOLERANCE:
        raise ValueError(
            f"initial must sum to 1 (within {PROBABILITY_TOLERANCE:g}), got a sum of {float(initial.sum())!r}"
        )
    return frozen(initial)


def row_sums(data: np.ndarray, indptr: np.ndarray) -> np.ndarray:
    """Sum of each CSR row's stored entries, added in storage order (0 for an empty row)."""
    sums = np.zeros(indptr.shape[0] - 1)
    nonempty = np.diff(indptr) > 0
    if nonempty.any():
        sums[nonempty] = np.add.reduceat(data, indptr[:-1][nonempty])
    return sums


def validated(matrix: sp.csr_array, rewards_data: np.ndarray | None, rewards_sa: Any, gamma: Any, initial: Any,
               terminal: np.ndarray, state_names: Any, action_names: Any, dense: bool) -> dict:
    """The one validator of an MDP, on its CSR form: every rule, checked once, for both constructors.

    ``matrix`` is canonical CSR (sorted, no duplicates, no explicit zeros); ``rewards_data`` is :math:`R(s, a, s')`
    per stored entry (or None: :math:`R = r(s, a)`); ``rewards_sa`` the expected rewards (or None: from
    ``rewards_data``).  ``dense`` says how the caller wrote the arrays, so that a message names the entry as the
    caller knows it: ``transitions[s, a, s']`` and ``rewards[s, a, s']``, or ``transition_matrix[s*A + a, s']``.
    Returns the fields of the MDP, keyword arguments of ``TabularMDP._set``.
    """
    n_states = terminal.shape[0]
    n_actions = matrix.shape[0] // n_states
    gamma = check_gamma(gamma)
    state_names, action_names = check_names(state_names, action_names, n_states, n_actions)
    indptr, indices, data = matrix.indptr, matrix.indices, matrix.data
    rows = np.repeat(np.arange(n_states * n_actions), np.diff(indptr))

    def where(row: int) -> str:
        s, a = divmod(int(row), n_actions)
        return f"state {state_names[s]} (index {s}), action {action_names[a]} (index {a})"

    def entry(k: int) -> str:
        s, a = divmod(int(rows[k]), n_actions)
        return f"transitions[{s}, {a}, {indices[k]}]" if dense else f"transition_matrix[{rows[k]}, {indices[k]}]"

    bad = ~np.isfinite(data)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"transition_matrix must be finite, but the row for {where(rows[k])} holds {data[k]}")
    negative = data < 0
    if negative.any():
        k = int(np.argmax(negative))
        s, a = divmod(int(rows[k]), n_actions)
        raise ValueError(
            f"transition probabilities must be non-negative, but P({state_names[indices[k]]} | {state_names[s]}, "
            f"{action_names[a]}) = {entry(k)} = {data[k]}"
        )
    sums = row_sums(data, indptr)
    off = np.abs(sums - 1.0) > PROBABILITY_TOLERANCE
    if off.any():
        row = int(np.argmax(off))
        rule = "transitions[s, a, :]" if dense else "transition_matrix[s*A + a, :]"
        raise ValueError(
            f"each row {rule} must sum to 1 (within {PROBABILITY_TOLERANCE:g}), but the row for {where(row)} "
            f"sums to {float(sums[row])!r}"
        )
    if rewards_data is not None:
        bad = ~np.isfinite(rewards_data)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"transition_rewards must be finite, but the entry for {where(rows[k])} "
                             f"into {state_names[indices[k]]} is {rewards_data[k]}")
        expected_from_data = row_sums(data * rewards_data, indptr).reshape(n_states, n_actions)
    if rewards_sa is None:
        if rewards_data is None:
            raise ValueError("give rewards_sa (shape (S, A)) or transition_rewards (or both)")
        expected = expected_from_data
    else:
        expected = as_float_array("rewards_sa", rewards_sa)
        if expected.shape != (n_states, n_actions):
            raise ValueError(f"rewards_sa must have shape (S, A) = {(n_states, n_actions)}, got {expected.shape}")
        bad = ~np.isfinite(expected)
        if bad.any():
            s, a = first_index(bad)
            raise ValueError(f"rewards_sa must be finite, but rewards_sa[{s}, {a}] = {expected[s, a]}")
        if rewards_data is not None:
            gap = np.abs(expected - expected_from_data) > 1e-9 * np.maximum(1.0, np.abs(expected))
            if gap.any():
                s, a = first_index(gap)
                raise ValueError(
                    f"rewards_sa must equal sum_s' P(s' | s, a) R(s, a, s') from transition_rewards, but for "
                    f"state {state_names[s]}, action {action_names[a]} it is {expected[s, a]} against "
                    f"{expected_from_data[s, a]}"
                )
    initial = check_initial(initial, n_states, state_names)
    has_transition_rewards = rewards_data is not None
    if rewards_data is None:
        rewards_data = expected.reshape(-1)[rows]
    for s in np.flatnonzero(terminal):  # absorbing with zero reward, under every action
        for a in range(n_actions):
            row = s * n_actions + a
            lo, hi = indptr[row], indptr[row + 1]
            stay = data[lo:hi][indices[lo:hi] == s]
            stay = float(stay[0]) if stay.size else 0.0
            if abs(stay - 1.0) > PROBABILITY_TOLERANCE:
                others = np.where(indices[lo:hi] == s, -1.0, data[lo:hi])
                k = lo + int(np.argmax(others))
                raise ValueError(
                    f"a terminal state must be absorbing (P(s | s, a) = 1 for every a), but terminal state "
                    f"{state_names[s]} (index {s}) under action {action_names[a]} (index {a}) stays with "
                    f"probability {stay} and moves to {state_names[indices[k]]} with probability {data[k]}"
                )
            paid = rewards_data[lo:hi][indices[lo:hi] == s]
            if expected[s, a] != 0.0 or (paid.size and paid[0] != 0.0):
                what = f"rewards[{s}, {a}, {s}]" if dense else "the reward"
                raise ValueError(
                    f"a terminal state must pay zero reward once reached, but {what} for terminal "
                    f"state {state_names[s]} under action {action_names[a]} is "
                    f"{paid[0] if paid.size and paid[0] != 0.0 else expected[s, a]}"
                )
    return dict(matrix=matrix, transition_rewards=np.array(rewards_data, dtype=np.float64),
                has_transition_rewards=has_transition_rewards, expected_rewards=expected, gamma=gamma,
                initial=initial, terminal=terminal, state_names=state_names, action_names=action_names)


def sparse_form(transition_matrix: Any, transition_rewards: Any, terminal: Any):
    """``(matrix, rewards_data, terminal)``: the input of ``TabularMDP.from_sparse`` in canonical CSR form.

    ``matrix`` is a float64 CSR copy with sorted indices, no duplicates and no explicit zeros; ``rewards_data``
    the per-entry rewards aligned with it (None when not given).  Checks the types and shapes; the rules of the
    numbers are :func:`validated`'s.
    """
    if not sp.issparse(transition_matrix):
        raise TypeError(
            f"transition_matrix must be a scipy.sparse matrix of shape (S*A, S), got "
            f"{type(transition_matrix).__name__}; use TabularMDP(transitions, ...) for dense arrays"
        )
    terminal = check_terminal_mask(terminal)
    if terminal.ndim != 1:
        raise ValueError(f"terminal must have shape (S,), got {terminal.shape}")
    n_states = terminal.shape[0]
    shape = transition_matrix.shape
    if n_states == 0 or shape[1] != n_states or shape[0] % n_states != 0 or shape[0] == 0:
        raise ValueError(
            f"transition_matrix must have shape (S*A, S) with S = len(terminal) = {n_states}, got {shape}"
        )
    if transition_rewards is None:
        matrix = sp.csr_array(transition_matrix, dtype=np.float64, copy=True)
        matrix.sum_duplicates()
        matrix.sort_indices()
        matrix.eliminate_zeros()
        rewards_data = None
    else:
        coo = sp.coo_array(transition_matrix)
        rewards_data = as_float_array("transition_rewards", transition_rewards).ravel()
        if rewards_data.shape != coo.data.shape:
            raise ValueError(
                f"transition_rewards must have one entry per stored entry of transition_matrix "
                f"({coo.data.shape[0]}), got shape {rewards_data.shape}"
            )
        order = np.lexsort((coo.col, coo.row))
        row, col = coo.row[order].astype(np.int64), coo.col[order].astype(np.int64)
        if ((np.diff(row) == 0) & (np.diff(col) == 0)).any():
            raise ValueError("transition_matrix has duplicate entries: merge them before giving transition_rewards")
        data = np.asarray(coo.data[order], dtype=np.float64)
        keep = data != 0
        row, col, data, rewards_data = row[keep], col[keep], data[keep], rewards_data[order][keep]
        indptr = np.concatenate(([0], np.cumsum(np.bincount(row, minlength=shape[0]))))
        matrix = sp.csr_array((data, col, indptr), shape=shape)
    return matrix, rewards_data, terminal
