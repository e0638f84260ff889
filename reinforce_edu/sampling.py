r"""Sampling: the one inverse-CDF draw, the reference loop, and the batched rollout.

Every random choice of the package -- the start state :math:`s_0 \sim \rho_0`, an action
:math:`a_t \sim \pi(\cdot \mid s_t)`, a next state :math:`s_{t+1} \sim P(\cdot \mid s_t, a_t)` -- is one
inverse-CDF draw from one uniform number ``u`` in [0, 1): cut [0, 1) into pieces of lengths
``probabilities[0], probabilities[1], ...`` and return the piece ``u`` falls in, that is, the number of
cumulative probabilities that are ``<= u``.  :func:`sample_actions` is that rule for many rows at once;
:func:`sample_action` is one draw, and calls it.

* :func:`sample_trajectory` is the reference: the plain step-by-step loop, one episode.
* :func:`rollout_batch` steps ``N`` episodes in lockstep (a compiled loop, :mod:`reinforce_edu.rollout_kernels`;
  a numpy path with the same draws where numba is missing) and returns a padded
  :class:`~reinforce_edu.trajectories.TrajectoryBatch`;
  :func:`sample_trajectories` is the same as a list of :class:`~reinforce_edu.trajectories.Trajectory`.

Each step draws two uniforms per live episode, in the same order in both samplers: one for the action,
one for the next state.  One episode of the batched sampler therefore equals the reference loop draw for
draw given the same generator (tested).
"""

from __future__ import annotations

from bisect import bisect_right
from typing import Any

import numpy as np

from .mdp import TabularMDP, as_mdp
from .trajectories import DEFAULT_MAX_STEPS, Trajectory, TrajectoryBatch
from .validation import check_horizon, check_positive_int


def sample_actions(cdf_rows: Any, u: Any) -> np.ndarray:
    r"""Inverse-CDF draws (equation ``eq-inverse-cdf``), row by row: ``cdf_rows`` (..., K), ``u`` (...) -> (...).

    The draw of a row is the number of its cumulative probabilities that are ``<= u``, i.e. the first
    index whose cumulative probability exceeds ``u``; it is capped at ``K - 1`` so a last cumulative sum
    of ``1 - 1e-16`` cannot give an index past the end.  ``cdf_rows`` broadcasts against ``u``: one row of
    shape (K,) with ``u`` of shape (N,) gives ``N`` draws from the same distribution.

    Parameters
    ----------
    cdf_rows : array_like, shape (..., K)
        Cumulative probabilities, e.g. ``np.cumsum(policy[states], axis=-1)``.
    u : array_like, shape (...)
        Uniform numbers in [0, 1), one per draw.

    Returns
    -------
    ndarray of int
        The drawn indices, shape of the broadcast of ``cdf_rows[..., 0]`` and ``u``.
    """
    cdf_rows = np.asarray(cdf_rows)
    u = np.asarray(u)
    return np.minimum((cdf_rows <= u[..., None]).sum(axis=-1), cdf_rows.shape[-1] - 1)


def sample_action(probabilities: Any, u: float) -> int:
    r"""Draw an index from a distribution by the inverse CDF, given a uniform ``u``: THE draw of the package.

    The index is the first ``a`` whose cumulative probability :math:`\sum_{b \le a} p_b` exceeds ``u``:
    the interval [0, 1) is cut into pieces of lengths ``probabilities[0], probabilities[1], ...`` and the
    index is the piece ``u`` falls in (equation ``eq-inverse-cdf``).  This function checks its input and
    calls :func:`sample_actions` on one row, which is what the samplers do (on pre-computed cumulative
    sums) for every start state, action :math:`a \sim \pi(\cdot \mid s)` and next state.

    Parameters
    ----------
    probabilities : array_like, shape (A,)
        A probability distribution, e.g. ``policy[s]`` :math:`= \pi(\cdot \mid s)`.
    u : float
        A number in [0, 1), e.g. ``rng.random()``.

    Returns
    -------
    int
        The drawn index.
    """
    probs = np.asarray(probabilities, dtype=np.float64)
    if probs.ndim != 1 or probs.size == 0:
        raise ValueError(f"probs must be a non-empty 1-D distribution, got shape {probs.shape}")
    if not np.isfinite(probs).all() or (probs < 0).any():
        a = int(np.argmax(~np.isfinite(probs) | (probs < 0)))
        raise ValueError(f"probabilities must be finite and non-negative, but probs[{a}] = {probs[a]}")
    if abs(probs.sum() - 1.0) > 1e-6:
        raise ValueError(f"probs must sum to 1, got a sum of {probs.sum()!r}")
    u = float(u)
    if not 0.0 <= u < 1.0:
        raise ValueError(f"u must lie in [0, 1), got {u}")
    return int(sample_actions(np.cumsum(probs), u))


def sample_trajectory(
    world,
    policy,
    rng: np.random.Generator | int | None = None,
    horizon: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> Trajectory:
    r"""Run ``policy`` once: the plain step-by-step loop (the reference sampler) of equation ``eq-mdp-step``.

    An episode is drawn with the probability of equation ``eq-trajectory-probability``.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
        ``policy[s, a]`` is :math:`\pi(a \mid s)`.
    rng : numpy.random.Generator or int seed
        Source of randomness (an int is used as a seed).
    horizon : int, optional
        Truncate after this many steps.  Without it the episode runs until it
        terminates, and raises ``ValueError`` if it has not after
        ``max_steps`` steps.

    Returns
    -------
    Trajectory

    Each step draws one uniform number for the action and one for the next
    state (:func:`sample_actions` on one row), the same draws, in the same order, as
    :func:`rollout_batch` uses for one episode.  The next state is drawn over the support of
    :math:`P(\cdot \mid s, a)`, the stored entries of row ``s*A + a`` of ``mdp.transition_matrix`` in index
    order: zero-probability next states do not change the cumulative sums, so this is the inverse-CDF draw
    over the whole row, and it works on sparse worlds whose dense ``(S, A, S)`` array is never built.
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    horizon = check_horizon(horizon)
    rng = np.random.default_rng(rng)
    matrix = mdp.transition_matrix  # CSR (S*A, S): the stored entries of a row are the support of P(.|s, a)
    transition_rewards = mdp.transition_rewards  # R(s, a, s') of each stored entry
    policy_cdf = np.cumsum(policy, axis=1)  # once (the rows are validated already)
    state = int(sample_actions(np.cumsum(mdp.initial), rng.random()))  # s_0 ~ rho_0
    states, actions, rewards = [state], [], []
    limit = horizon if horizon is not None else max_steps
    while not mdp.terminal[state] and len(actions) < limit:
        action = int(sample_actions(policy_cdf[state], rng.random()))  # a_t ~ pi(.|s_t)
        first, end = matrix.indptr[state * mdp.n_actions + action: state * mdp.n_actions + action + 2]
        k = first + int(sample_actions(np.cumsum(matrix.data[first:end]), rng.random()))  # s_{t+1} ~ P(.|s_t, a_t)
        next_state = int(matrix.indices[k])
        actions.append(action)
        rewards.append(float(transition_rewards[k]))
        states.append(next_state)
        state = next_state
    terminated = bool(mdp.terminal[state])
    if not terminated and horizon is None:
        raise ValueError(
            f"the episode did not terminate within max_steps = {max_steps} steps (it is at {mdp.state_names[state]}); "
            "pass horizon= to truncate episodes, or check that the policy reaches a terminal state"
        )
    return Trajectory(tuple(states), tuple(actions), tuple(rewards), terminated=terminated, truncated=not terminated)


def sample_trajectories(
    world,
    policy,
    n: int,
    seed: int | np.random.Generator | None = None,
    horizon: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> list[Trajectory]:
    """``n`` independent trajectories, sampled in lockstep by :func:`rollout_batch`."""
    return rollout_batch(world, policy, n, seed=seed, horizon=horizon, max_steps=max_steps).to_trajectories()


def rollout_batch(
    world,
    policy,
    n: int,
    seed: int | np.random.Generator | None = None,
    horizon: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> TrajectoryBatch:
    r"""Sample ``n`` episodes of a tabular policy in lockstep.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
        ``policy[s, a]`` is :math:`\pi(a \mid s)`.
    n : int
        Number of episodes.
    seed : int or numpy.random.Generator
    horizon : int, optional
        Truncate every episode after this many steps.  Without it, episodes run
        until they terminate, and a ``ValueError`` is raised if any has not
        after ``max_steps`` steps (never a hang).

    Returns
    -------
    TrajectoryBatch
        Padded to the longest episode.

    The draws.  The start states take ``n`` uniforms; then step ``t`` takes ``2 m`` uniforms in one call,
    where ``m`` is the number of episodes still running (in episode order): the first ``m`` choose their
    actions, the next ``m`` their next states.  With ``n = 1`` these are exactly the draws of
    :func:`sample_trajectory`, in the same order, so one episode equals the reference loop (tested), and the
    generator is left where ``n`` reference draws would leave it.

    How it is fast.  The tables are built once: the cumulative probabilities of ``policy`` (per call) and, from
    ``mdp.transition_matrix``, of the support of every :math:`P(\cdot \mid s, a)` (at most ``K`` entries, 3 in
    a slippery grid; once per MDP, kept in its cache), so a step costs the same whatever the number of states
    (sparse worlds of :math:`10^4` states included).  The step loop is compiled
    (:mod:`reinforce_edu.rollout_kernels`, numba): each running episode's two draws are the inverse-CDF rule
    of :func:`sample_actions` (the number of cumulative probabilities ``<= u``) on its rows of the tables, with
    the uniforms drawn from ``seed``'s generator itself, and each step records one position per running
    episode; the padded output is then written row by row, into C-contiguous views of as few allocations as
    fit in 32 MiB each (:func:`_batch_block`).  Where numba cannot be imported, a numpy version with the same
    draws runs instead (:func:`_rollout_numpy`: a few array operations over the running episodes per step,
    tested equal to the compiled loop).
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    n = check_positive_int(n, "n")
    horizon = check_horizon(horizon)
    limit = int(horizon) if horizon is not None else int(max_steps)
    rng = np.random.default_rng(seed)
    kernels = _compiled_kernels()
    if kernels is None:
        return _rollout_numpy(mdp, policy, n, rng, horizon, limit, max_steps)
    return _rollout_compiled(kernels, mdp, policy, n, rng, horizon, limit, max_steps)


def _compiled_kernels():
    """:mod:`reinforce_edu.rollout_kernels` (numba), or None where numba cannot be imported."""
    global _KERNELS
    if _KERNELS is None:
        try:
            from . import rollout_kernels  # numba loads on the first batch: ``import reinforce_edu`` stays light
        except ImportError:  # a platform without numba: the numpy path, the same draws
            _KERNELS = False
        else:
            _KERNELS = rollout_kernels
    return _KERNELS or None


#: The compiled kernels once loaded (False: numba is not available).
_KERNELS = None


def _not_terminated(mdp: TabularMDP, episode: int, state: int, max_steps: int) -> ValueError:
    return ValueError(
        f"episode {episode} did not terminate within max_steps = {max_steps} steps (it is at "
        f"{mdp.state_names[state]}); pass horizon= to truncate, or check that the policy reaches a terminal"
    )


def _batch_block(n: int, T: int, reward_dtype) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(states, actions, rewards, mask)`` of a padded batch: C-contiguous views of as few allocations as fit.

    The four arrays are packed, in order, into blocks of at most :data:`_BLOCK_BYTES` (an array larger than that
    gets a block of its own).  Memory that the allocator hands back from its heap is already mapped, while a
    fresh mapping faults in page by page on first write; glibc maps every request above its largest mmap
    threshold (32 MiB on 64-bit) afresh, but recycles smaller freed blocks.  Measured here: the 41 MB of a
    Figure 1 batch of 16,384 episodes sampled at 7.6% of the RNG ceiling as one block, 12.5% as two.
    """
    reward_dtype = np.dtype(reward_dtype)
    parts = (((n, T + 1), np.dtype(np.int64)), ((n, T), np.dtype(np.int64)), ((n, T), reward_dtype),
             ((n, T), np.dtype(np.bool_)))
    sizes = [int(np.prod(shape)) * dtype.itemsize for shape, dtype in parts]
    groups, current, total = [], [], 0
    for index, size in enumerate(sizes):
        if current and total + size > _BLOCK_BYTES:
            groups.append(current)
            current, total = [], 0
        current.append(index)
        total += size
    groups.append(current)
    arrays = [None] * 4
    for group in groups:
        block = np.empty(sum(sizes[i] for i in group), dtype=np.uint8)
        offset = 0
        for i in group:
            shape, dtype = parts[i]
            arrays[i] = block[offset: offset + sizes[i]].view(dtype).reshape(shape)
            offset += sizes[i]
    return tuple(arrays)


#: The largest allocation :func:`_batch_block` makes for several arrays (glibc's largest mmap threshold).
_BLOCK_BYTES = 32 << 20


def _rollout_compiled(kernels, mdp: TabularMDP, policy: np.ndarray, n: int, rng: np.random.Generator,
                      horizon: int | None, limit: int, max_steps: int) -> TrajectoryBatch:
    """:func:`rollout_batch` by the compiled step loop of :mod:`reinforce_edu.rollout_kernels`."""
    A = mdp.n_actions
    cache = getattr(mdp, "_cache", None)
    tables = cache.get(_FLAT_KEY) if isinstance(cache, dict) else None
    if tables is None:  # the outcome tables, flat, as the kernels read them: once per MDP
        _, outcome_next, outcome_reward, outcome_cdf = _outcome_tables(mdp)
        K = outcome_cdf.shape[1] + 1
        terminal = np.ascontiguousarray(mdp.terminal, dtype=np.bool_)
        tables = (np.ascontiguousarray(outcome_cdf).reshape(-1), K, outcome_next, terminal[outcome_next], terminal,
                  np.ascontiguousarray(outcome_reward, dtype=np.float64),
                  (np.arange(outcome_next.size, dtype=np.int64) // K) % A, np.cumsum(mdp.initial))
        if isinstance(cache, dict):
            cache[_FLAT_KEY] = tables
    outcome_cdf, K, outcome_next, ends, terminal, outcome_reward, action_of, initial_cdf = tables
    policy_cdf = np.ascontiguousarray(np.cumsum(policy, axis=1)[:, :-1]).reshape(-1)
    start, codes, lengths, T, live, state = kernels.run_steps(
        rng, n, limit, initial_cdf, policy_cdf, A, outcome_cdf, K, outcome_next, ends, terminal,
    )
    if live.size and horizon is None:
        raise _not_terminated(mdp, int(live[0]), int(state[0]), max_steps)
    states, actions, rewards, mask = _batch_block(n, T, outcome_reward.dtype)
    kernels.write_batch(start, codes, lengths, action_of, outcome_reward, outcome_next, states, actions, rewards,
                        mask)
    return TrajectoryBatch(
        states=states, actions=actions, rewards=rewards, mask=mask, terminated=terminal[states[:, T]], lengths=lengths,
    )


def _rollout_numpy(mdp: TabularMDP, policy: np.ndarray, n: int, rng: np.random.Generator, horizon: int | None,
                   limit: int, max_steps: int) -> TrajectoryBatch:
    """:func:`rollout_batch` in numpy: the same draws as the compiled loop, for platforms without numba.

    A step costs a few array operations over the running episodes; finished episodes are dropped from the
    working arrays, and the last few (at most ``_SCALAR_TAIL``) are stepped in plain Python.  A step records
    one small code per episode (its drawn position in the outcome tables, or its padding) in a time-major
    table; the padded output is written once at the end, at its final width, by lookups, a few hundred
    episodes at a time.
    """
    A, S = mdp.n_actions, mdp.n_states
    # A running episode's state s is held as s*A, the first of its rows s*A + a of transition_matrix.
    policy_cdf = np.repeat(np.cumsum(policy, axis=1)[:, :-1], A, axis=0)  # row s*A + b: pi's cdf at s
    row_draw = _count_table(policy_cdf, add=True)  # (s*A, u) -> s*A + a
    outcome_draw, outcome_next, outcome_reward, outcome_cdf = _outcome_tables(mdp)
    P = outcome_next.size  # positions: P (row, entry of its support) pairs
    next_row = outcome_next * A  # per position: the next state, held as its first row
    ends = mdp.terminal[outcome_next]  # per position: is the next state terminal
    initial_cdf = np.cumsum(mdp.initial)
    # s_0 ~ rho_0: the count of cumulative probabilities <= u is a right-sided search in the sorted cdf
    start = np.minimum(np.searchsorted(initial_cdf, rng.random(n), side="right"), S - 1)
    # Each step is recorded as one small code per episode in a time-major table (row t + 1: step t): a
    # running episode's drawn position p (which gives its action, reward and next state), then, once it has
    # ended, p + P (no action, no reward, the last state repeated); row 0 holds 2P + s_0.  The padded output
    # is built at the end by lookups, once, at its final width.
    kind = np.uint16 if 2 * P + S <= np.iinfo(np.uint16).max else np.int64
    capacity = min(limit, _FIRST_ROWS)
    codes = np.empty((capacity + 1, n), dtype=kind)
    codes[0] = start
    codes[0] += 2 * P
    current = codes[0].copy()  # each episode's code at the last step
    lengths = np.zeros(n, dtype=np.int64)
    live = np.flatnonzero(~mdp.terminal[start])  # the running episodes, in episode order
    full = live.size == n  # while every episode runs, a step's row is its positions
    state = start[live] * A
    T = 0
    while T < limit and live.size > _SCALAR_TAIL:
        if T == capacity:
            capacity = min(2 * capacity, limit)
            codes = np.concatenate([codes, np.empty((capacity + 1 - codes.shape[0], n), dtype=kind)])
        m = live.size
        u = rng.random(2 * m)  # the m action draws, then the m next-state draws
        row = row_draw(state, u[:m])  # a_t ~ pi(.|s_t): the row s*A + a of transition_matrix
        position = outcome_draw(row, u[m:])  # s_{t+1} ~ P(.|s_t, a_t): the drawn entry of the support
        T += 1
        if full:
            codes[T] = position
        else:
            current[live] = position
            codes[T] = current
        done = ends[position]
        if done.any():
            if full:
                current[:] = codes[T]
                full = False
            finished = live[done]
            lengths[finished] = T
            current[finished] += P  # from the next step on: the padding of an ended episode
            keep = ~done
            live, position = live[keep], position[keep]
        state = next_row[position]
    if T < limit and live.size:  # the last few episodes, in plain Python, then their codes
        T0 = T
        T, steps, live, state = _scalar_steps(rng, T, limit, live, state, policy_cdf, outcome_cdf, next_row, ends)
        if T > capacity:
            codes = np.concatenate([codes, np.empty((T - capacity, n), dtype=kind)])
        for episodes, positions in steps:
            T0 += 1
            current[episodes] = positions
            codes[T0] = current
            finished = [i for i, p in zip(episodes, positions) if ends[p]]
            lengths[finished] = T0
            current[finished] += P
        live, state = np.array(live, dtype=np.int64), np.array(state, dtype=np.int64)
    lengths[live] = T
    if live.size and horizon is None:
        raise _not_terminated(mdp, int(live[0]), int(state[0]) // A, max_steps)
    # The output, by lookups over the codes: positions, positions + P (after the end: no action, no reward,
    # the last state repeated), 2P + s (the start).  Episode by episode, a few hundred at a time, so that
    # each chunk's codes are transposed (and widened to indices) in the cache and every array is written once.
    padding = np.zeros(P + S, dtype=np.int64)
    action_of = np.concatenate([(np.arange(P) // (P // (S * A))) % A, padding])
    reward_of = np.concatenate([outcome_reward, padding.astype(outcome_reward.dtype)])
    state_of = np.concatenate([outcome_next, outcome_next, np.arange(S, dtype=np.int64)])
    states, actions, rewards, mask = _batch_block(n, T, reward_of.dtype)
    np.less(np.arange(T), lengths[:, None], out=mask)
    chunk = max(1, _CHUNK_CELLS // (T + 1))
    for first in range(0, n, chunk):
        last = min(n, first + chunk)
        index = codes[: T + 1, first:last].T.astype(np.intp, order="C")  # (episodes, T + 1)
        state_of.take(index, out=states[first:last], mode="clip")  # mode="clip": no buffered output
        index = np.ascontiguousarray(index[:, 1:])
        action_of.take(index, out=actions[first:last], mode="clip")
        reward_of.take(index, out=rewards[first:last], mode="clip")
    final = states[:, T]
    return TrajectoryBatch(
        states=states,
        actions=actions,
        rewards=rewards,
        mask=mask,
        terminated=mdp.terminal[final],
        lengths=lengths,
    )


#: The code table of :func:`rollout_batch` starts with room for this many steps and doubles when full.
_FIRST_ROWS = 256

#: :func:`rollout_batch` writes its output this many cells (episodes x steps) at a time.
_CHUNK_CELLS = 1 << 15

#: Once this few episodes run, :func:`rollout_batch` steps them in plain Python (:func:`_scalar_steps`): a
#: numpy call then costs more than the work it does.
_SCALAR_TAIL = 8

#: Rows with up to this many cumulative probabilities to compare are drawn by comparison counts; wider rows
#: by a vectorised binary search.
_COMPARISON_WIDTH = 8


def _scalar_steps(rng, T, limit, live, state, policy_cdf, outcome_cdf, next_row, ends):
    """The steps ``T, T + 1, ...`` of :func:`rollout_batch` for its last few episodes, in plain Python.

    The same draws as the vectorised loop: each step draws ``2 m`` uniforms in one call, the ``m`` actions
    then the ``m`` next states, and each draw is the count of cumulative probabilities ``<= u``
    (:func:`bisect.bisect_right` on a row of the same tables, as a list).  Returns ``(T, steps, live,
    state)`` after the last step, ``steps`` holding each step's running episodes and drawn positions.
    """
    K = outcome_cdf.shape[1] + 1
    policy_rows, outcome_rows = {}, {}  # the table rows used, as lists
    live, state, steps = live.tolist(), state.tolist(), []
    while T < limit and live:
        m = len(live)
        u = rng.random(2 * m).tolist()
        positions = []
        for j in range(m):
            s = state[j]
            cdf = policy_rows.get(s)
            if cdf is None:
                cdf = policy_rows[s] = policy_cdf[s].tolist()
            row = s + bisect_right(cdf, u[j])
            if K > 1:
                cdf = outcome_rows.get(row)
                if cdf is None:
                    cdf = outcome_rows[row] = outcome_cdf[row].tolist()
                row = row * K + bisect_right(cdf, u[m + j])
            positions.append(row)
        steps.append((live, positions))
        T += 1
        running = [j for j, p in enumerate(positions) if not ends[p]]
        live, state = [live[j] for j in running], [int(next_row[positions[j]]) for j in running]
    return T, steps, live, state


def _count_table(cdf: np.ndarray, *, add: bool = False):
    """The draw ``(rows, u) -> number of cdf[rows[i], :] <= u[i]`` for a table ``cdf`` (R, W), rows nondecreasing.

    With ``add``, the draw returns ``rows`` plus that count.

    Entries that must never be counted are ``inf``.  Narrow tables (``W <= _COMPARISON_WIDTH``) are stored
    transposed and drawn by comparison counts; wider ones by a binary search over each row.  Both return
    the count of :func:`sample_actions`, so a caller that drops the last column of a cumulative table gets
    its cap at ``K - 1`` for free.
    """
    n_rows, width = cdf.shape
    if width == 0:
        return (lambda rows, u: rows.copy()) if add else (lambda rows, u: np.zeros(len(rows), dtype=np.int64))
    if width <= _COMPARISON_WIDTH:
        columns = np.ascontiguousarray(cdf.T)  # (W, R): one gather gives every column of the drawn rows

        def draw(rows: np.ndarray, u: np.ndarray) -> np.ndarray:
            below = columns.take(rows, axis=1) <= u  # (W, m)
            count = below.sum(axis=0)  # int64 (numpy's default integer)
            if add:
                count += rows
            return count

        return draw
    flat = np.ascontiguousarray(cdf).reshape(-1)

    def draw(rows: np.ndarray, u: np.ndarray) -> np.ndarray:
        low = np.zeros(len(rows), dtype=np.int64)  # the count lies in [low, high]
        high = np.full(len(rows), width, dtype=np.int64)
        base = rows * width
        for _ in range(int(width).bit_length()):
            middle = (low + high) >> 1
            below = flat[base + np.minimum(middle, width - 1)] <= u
            below &= middle < high
            low = np.where(below, middle + 1, low)
            high = np.where(below, high, middle)
        if add:
            low += rows
        return low

    return draw


def _outcome_tables(mdp: TabularMDP):
    """:func:`_build_outcome_tables`, built once per MDP and kept in its cache of derived forms (it is immutable)."""
    cache = getattr(mdp, "_cache", None)
    if cache is None:
        return _build_outcome_tables(mdp)
    if _TABLES_KEY not in cache:
        cache[_TABLES_KEY] = _build_outcome_tables(mdp)
    return cache[_TABLES_KEY]


#: Where the samplers keep an MDP's outcome tables (and their flat form for the compiled loop) in the MDP's cache
#: of derived forms.
_TABLES_KEY, _FLAT_KEY = "sampling.outcome_tables", "sampling.flat_tables"


def _build_outcome_tables(mdp: TabularMDP):
    """The next-state draw over the support of every ``P(. | s, a)``, from ``mdp.transition_matrix``.

    Returns ``(draw, next_states, rewards, cdf)``: ``draw(rows, u)`` gives, for the rows ``s*A + a``, a
    position ``row*K + k`` into ``next_states`` and ``rewards`` (flat arrays); ``cdf`` (R, K - 1) is the table
    it counts in.  A row's support (its stored CSR entries, index
    order) is padded to the largest support ``K`` by repeating its last entry, with cumulative probability
    ``inf``, so a count that reaches the padding (a cumulative sum a rounding below 1) still gives the last
    next state, as :func:`sample_actions` caps it.  Deterministic worlds (``K = 1``) need no comparison.
    """
    matrix = mdp.transition_matrix
    n_rows = matrix.shape[0]
    sizes = np.diff(matrix.indptr)
    K = int(sizes.max())
    row_of_entry = np.repeat(np.arange(n_rows), sizes)
    column = np.arange(matrix.nnz) - matrix.indptr[row_of_entry]
    probabilities = np.zeros((n_rows, K))
    probabilities[row_of_entry, column] = matrix.data
    cdf = np.cumsum(probabilities, axis=1)  # the same additions, in the same order, as on the support alone
    cdf[np.arange(K) >= sizes[:, None]] = np.inf  # past the end of each support
    last = matrix.indptr[1:] - 1
    next_states = np.repeat(matrix.indices[last].astype(np.int64)[:, None], K, axis=1)
    next_states[row_of_entry, column] = matrix.indices
    rewards = np.repeat(mdp.transition_rewards[last][:, None], K, axis=1)
    rewards[row_of_entry, column] = mdp.transition_rewards
    count = _count_table(cdf[:, :-1])
    if K == 1:
        return (lambda rows, u: rows), next_states.reshape(-1), rewards.reshape(-1), cdf[:, :-1]
    return (lambda rows, u: rows * K + count(rows, u)), next_states.reshape(-1), rewards.reshape(-1), cdf[:, :-1]

