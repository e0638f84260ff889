r"""The compiled step loop of :func:`reinforce_edu.sampling.rollout_batch` (numba).

Two kernels, both compiled once per machine (``cache=True``: the machine code is kept beside this file, in
``__pycache__``, and loaded in well under a second by later processes):

* :func:`run_steps` draws the start states and then steps every running episode, in the documented order
  of :func:`~reinforce_edu.sampling.rollout_batch`: ``n`` uniforms for the start states, then, at each
  step, ``2 m`` uniforms for the ``m`` running episodes (in episode order), the first ``m`` for their actions
  and the next ``m`` for their next states.  The uniforms come from the caller's
  :class:`numpy.random.Generator` itself: numba's ``Generator.random()`` advances the same bit generator
  with the same algorithm as numpy's, so the draws are numpy's, one by one, and the generator is left where
  the numpy code leaves it (tested draw for draw against the reference loop and against the numpy path).
  Each draw is the inverse-CDF rule of :func:`~reinforce_edu.sampling.sample_actions`: the number of entries
  ``<= u`` (:func:`count_at_most`) in the row of a table whose entries from the row's last positive probability
  on are :math:`+\infty` (:func:`~reinforce_edu.sampling.capped_table`), which is ``sample_actions``' index,
  its cap at the last index of positive probability included.
* :func:`write_batch` writes the padded output, episode by episode (each row once, in order).

This module imports numba at the top, so :mod:`reinforce_edu.sampling` imports it only when a batch is
sampled: ``import reinforce_edu`` stays free of numba and LLVM.
"""

from __future__ import annotations

import numba
import numpy as np

#: Rows with up to this many cumulative probabilities are counted one by one; wider ones by binary search.
LINEAR_WIDTH = 8


@numba.njit(cache=True, inline="always")
def count_at_most(cdf, base, width, u):
    """The number of ``cdf[base: base + width]`` that are ``<= u`` (the row is nondecreasing)."""
    if width <= LINEAR_WIDTH:  # every comparison, no early exit: no branch to mispredict
        count = 0
        for k in range(width):
            count += cdf[base + k] <= u
        return count
    low, high = 0, width
    while low < high:
        middle = (low + high) >> 1
        if cdf[base + middle] <= u:
            low = middle + 1
        else:
            high = middle
    return low


@numba.njit(cache=True)
def run_steps(rng, n, limit, initial_cdf, policy_cdf, n_actions, outcome_cdf, support, outcome_next, outcome_ends,
              terminal):
    """Sample ``n`` episodes of at most ``limit`` steps; returns ``(start, codes, lengths, T, live, state)``.

    ``policy_cdf`` is pi's capped cumulative table without its last column, flat ``(S * (A - 1),)``;
    ``outcome_cdf`` the same for the support of every ``P(. | s, a)`` (row ``s*A + a``, ``support - 1`` entries),
    flat; ``initial_cdf`` the capped cumulative start distribution, all ``S`` entries.  A drawn next state is
    the position ``(s*A + a) * support + k`` into the flat tables ``outcome_next`` and ``outcome_ends`` (is that
    next state terminal).
    ``codes[i, t]`` is episode ``i``'s position at step ``t`` (for ``t < lengths[i]``); ``T`` is the number of
    steps taken; ``live`` and ``state`` list the episodes still running after them (when ``T == limit``).
    """
    n_states = initial_cdf.shape[0]
    action_width, outcome_width = n_actions - 1, support - 1
    start = np.empty(n, np.int64)
    for i in range(n):
        start[i] = min(count_at_most(initial_cdf, 0, n_states, rng.random()), n_states - 1)
    live = np.empty(n, np.int64)
    state = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if not terminal[start[i]]:
            live[m] = i
            state[m] = start[i]
            m += 1
    lengths = np.zeros(n, np.int64)
    capacity = max(1, min(limit, 64))
    codes = np.empty((n, capacity), np.int32)
    u = np.empty(2 * n)
    T = 0
    while T < limit and m > 0:
        if T == capacity:
            capacity = min(2 * capacity, limit)
            wider = np.empty((n, capacity), np.int32)
            wider[:, :T] = codes
            codes = wider
        for j in range(2 * m):
            u[j] = rng.random()
        kept = 0
        for j in range(m):
            s = state[j]
            row = s * n_actions + count_at_most(policy_cdf, s * action_width, action_width, u[j])
            position = row * support + count_at_most(outcome_cdf, row * outcome_width, outcome_width, u[m + j])
            episode = live[j]
            codes[episode, T] = position
            if outcome_ends[position]:
                lengths[episode] = T + 1
            else:  # compacted in place, in episode order (kept <= j)
                live[kept] = episode
                state[kept] = outcome_next[position]
                kept += 1
        m = kept
        T += 1
    for j in range(m):
        lengths[live[j]] = T
    return start, codes, lengths, T, live[:m].copy(), state[:m].copy()


@numba.njit(cache=True)
def write_batch(start, codes, lengths, action_of, reward_of, next_of, states, actions, rewards, mask):
    """The padded batch: after an episode's end no action (0), no reward, the last state repeated, mask False."""
    n, T = actions.shape
    for i in range(n):
        s = start[i]
        states[i, 0] = s
        length = lengths[i]
        for t in range(length):
            position = codes[i, t]
            actions[i, t] = action_of[position]
            rewards[i, t] = reward_of[position]
            s = next_of[position]
            states[i, t + 1] = s
            mask[i, t] = True
        for t in range(length, T):
            actions[i, t] = 0
            rewards[i, t] = 0.0
            states[i, t + 1] = s
            mask[i, t] = False
