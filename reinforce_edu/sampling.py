r"""Sampling: the one inverse-CDF draw, the reference loop, and the batched rollout.

Every random choice of the package -- the start state :math:`s_0 \sim \rho_0`, an action
:math:`a_t \sim \pi(\cdot \mid s_t)`, a next state :math:`s_{t+1} \sim P(\cdot \mid s_t, a_t)` -- is one
inverse-CDF draw from one uniform number ``u`` in [0, 1) (equation ``eq-inverse-cdf``): cut [0, 1) into pieces
of lengths ``probabilities[0], probabilities[1], ...`` and return the piece ``u`` falls in, that is, the number of
cumulative probabilities that are ``<= u``.  When rounding leaves the last cumulative sum a hair below 1 and ``u``
lands above it, the draw is the **last index of positive probability**, so an index of probability zero is never
returned (book referee report 2, G7).  :func:`sample_actions` is that rule for many rows at once; :func:`sample_action`
is one checked draw, and calls it.

* :func:`sample_trajectory` is the reference: the plain step-by-step loop, one episode.
* :func:`rollout_batch` steps ``N`` episodes in lockstep and returns a padded
  :class:`~reinforce_edu.trajectories.TrajectoryBatch`; :func:`sample_trajectories` is the same as a list of
  :class:`~reinforce_edu.trajectories.Trajectory`.  It has two engines: a compiled step loop
  (:mod:`reinforce_edu.rollout_kernels`, numba, the optional ``fast`` extra) and, where numba is not installed,
  a numpy engine.  Each has one implementation of the draw: the numpy engine calls :func:`sample_actions`; the
  compiled one counts with ``rollout_kernels.count_at_most`` in tables whose entries from the last positive one
  on are :math:`+\infty` (:func:`capped_table`), which is the same count.

Each step draws two uniforms per live episode, in the same order in every sampler: one for the action, one for
the next state.  One episode of the batched sampler therefore equals the reference loop draw for draw given the
same generator, and the two engines give the same batches (tested).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .mdp import TabularMDP, as_mdp
from .trajectories import DEFAULT_MAX_STEPS, Trajectory, TrajectoryBatch
from .validation import check_horizon, check_positive_int


def sample_actions(cdf_rows: Any, u: Any) -> np.ndarray:
    r"""Inverse-CDF draws (equation ``eq-inverse-cdf``), row by row: ``cdf_rows`` (..., K), ``u`` (...) -> (...).

    The draw of a row is the number of its cumulative probabilities that are ``<= u``, i.e. the first index whose
    cumulative probability exceeds ``u``, capped at the row's last index of positive probability (the first index
    at which the cumulative sum reaches its final value): a last cumulative sum of ``1 - 1e-16`` below ``u``
    gives the last action that can happen, never an index past it or one of probability zero.  ``cdf_rows``
    broadcasts against ``u``: one row of shape (K,) with ``u`` of shape (N,) gives ``N`` draws from the same
    distribution.

    Parameters
    ----------
    cdf_rows : array_like, shape (..., K)
        Cumulative probabilities (each row nondecreasing), e.g. ``np.cumsum(policy[states], axis=-1)``.
    u : array_like, shape (...)
        Uniform numbers in [0, 1), one per draw.

    Returns
    -------
    ndarray of int
        The drawn indices, shape of the broadcast of ``cdf_rows[..., 0]`` and ``u``.

    Examples
    --------
    The notes' policy at (0, 0) gives → 0.4, so the cumulative row of (→, ↑, ←, ↓) = (0.4, 0.3, 0.2, 0.1) is
    (0.4, 0.7, 0.9, 1.0):

    >>> sample_actions([0.4, 0.7, 0.9, 1.0], [0.0, 0.39, 0.4, 0.95]).tolist()
    [0, 0, 1, 3]

    Ten actions of 0.1 and one of 0: the cumulative sum ends at 0.9999999999999999, and the largest ``u`` still
    draws action 9, not the impossible action 10:

    >>> import numpy as np
    >>> int(sample_actions(np.cumsum([0.1] * 10 + [0.0]), np.nextafter(1.0, 0.0)))
    9
    """
    cdf_rows = np.asarray(cdf_rows)
    u = np.asarray(u)
    if cdf_rows.ndim > 1 and cdf_rows.shape[-1] <= _COLUMN_WIDTH:  # many narrow rows: a column at a time
        count = np.zeros(np.broadcast_shapes(cdf_rows.shape[:-1], u.shape), dtype=np.int64)
        last_positive = np.zeros(cdf_rows.shape[:-1], dtype=np.int64)
        for k in range(cdf_rows.shape[-1]):
            column = cdf_rows[..., k]
            count += column <= u
            last_positive += column < cdf_rows[..., -1]  # the first index that reaches the total
        return np.minimum(count, last_positive)
    count = (cdf_rows <= u[..., None]).sum(axis=-1)
    last_positive = (cdf_rows < cdf_rows[..., -1:]).sum(axis=-1)  # the first index that reaches the total
    return np.minimum(count, last_positive)


#: Rows of at most this many cumulative probabilities are counted a column at a time (K vector passes over the
#: rows, four times faster than one reduction over a short last axis); wider rows and single rows at once.
_COLUMN_WIDTH = 16


def capped_table(cdf_rows: np.ndarray) -> np.ndarray:
    r"""``cdf_rows`` (R, K) with every entry from each row's last index of positive probability on set to
    :math:`+\infty`: counting the entries ``<= u`` in it is :func:`sample_actions`' draw, cap included.

    The compiled engine's tables (a count needs no cap there, and its last column, always infinite, is dropped).

    Examples
    --------
    >>> capped_table(np.array([[0.5, 1.0, 1.0], [1.0, 1.0, 1.0]])).tolist()
    [[0.5, inf, inf], [inf, inf, inf]]
    """
    cdf_rows = np.array(cdf_rows, dtype=np.float64)
    last_positive = (cdf_rows < cdf_rows[..., -1:]).sum(axis=-1)
    cdf_rows[np.arange(cdf_rows.shape[-1]) >= last_positive[..., None]] = np.inf
    return cdf_rows


def sample_action(probabilities: Any, u: float) -> int:
    r"""Draw an index from a distribution by the inverse CDF, given a uniform ``u``: THE draw of the package.

    The index is the first ``a`` whose cumulative probability :math:`\sum_{b \le a} p_b` exceeds ``u``:
    the interval [0, 1) is cut into pieces of lengths ``probabilities[0], probabilities[1], ...`` and the
    index is the piece ``u`` falls in (equation ``eq-inverse-cdf``); an index of probability zero is never
    returned, even when rounding leaves the total a hair below ``u``.  This function checks its input and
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

    Examples
    --------
    The notes' probabilities at (0, 0), → 0.4, ↑ 0.3, ← 0.2, ↓ 0.1: ``u = 0.5`` falls in the piece of ↑.

    >>> sample_action([0.4, 0.3, 0.2, 0.1], 0.5)
    1
    """
    probs = np.asarray(probabilities, dtype=np.float64)
    if probs.ndim != 1 or probs.size == 0:
        raise ValueError(f"probabilities must be a non-empty 1-D distribution, got shape {probs.shape}")
    if not np.isfinite(probs).all() or (probs < 0).any():
        a = int(np.argmax(~np.isfinite(probs) | (probs < 0)))
        raise ValueError(f"probabilities must be finite and non-negative, but probabilities[{a}] = {probs[a]}")
    if abs(probs.sum() - 1.0) > 1e-6:
        raise ValueError(f"probabilities must sum to 1, got a sum of {probs.sum()!r}")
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

    Examples
    --------
    The optimal policy of the Figure 1 world walks along the bottom row and up into the +5:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> episode = sample_trajectory(world, rl.value_iteration(world).policy, rng=0)
    >>> [world.cell(s) for s in episode.states], episode.returns()
    ([(0, 0), (1, 0), (2, 0), (3, 0), (3, 1)], [2.0, 3.0, 4.0, 5.0])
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
    """``n`` independent trajectories, sampled in lockstep by :func:`rollout_batch`.

    Examples
    --------
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> episodes = sample_trajectories(world, rl.value_iteration(world).policy, 2, seed=0)
    >>> [episode.returns() for episode in episodes]
    [[2.0, 3.0, 4.0, 5.0], [2.0, 3.0, 4.0, 5.0]]
    """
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
    a slippery grid; once per MDP, kept by ``mdp.derived``), so a step costs the same whatever the number of
    states (sparse worlds of :math:`10^4` states included).  The step loop is compiled
    (:mod:`reinforce_edu.rollout_kernels`, numba) and draws its uniforms from ``seed``'s generator itself; the
    padded output is written row by row into C-contiguous views of as few allocations as fit in 32 MiB each
    (:func:`_batch_block`).  Where numba is not installed (it is the optional ``fast`` extra), the numpy engine
    runs instead, with the same draws (:func:`_rollout_numpy`: :func:`sample_actions` on the running episodes'
    rows, then :meth:`TrajectoryBatch.from_ragged <reinforce_edu.trajectories.TrajectoryBatch.from_ragged>`).

    Examples
    --------
    The optimal policy of the Figure 1 world walks to the +5 in four moves every time:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> batch = rollout_batch(world, rl.value_iteration(world).policy, 3, seed=0)
    >>> batch.lengths.tolist(), batch.returns(1.0)[0].tolist()
    ([4, 4, 4], [2.0, 3.0, 4.0, 5.0])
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
        except ImportError:  # numba is the optional `fast` extra: without it, the numpy engine, the same draws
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
    outcome_cdf, K, outcome_next, ends, terminal, outcome_reward, action_of, initial_cdf = mdp.derived(
        _FLAT_KEY, _flat_tables)
    policy_cdf = np.ascontiguousarray(capped_table(np.cumsum(policy, axis=1))[:, :-1]).reshape(-1)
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
    """:func:`rollout_batch` in numpy: the same draws as the compiled loop, each by :func:`sample_actions`.

    A step draws the running episodes' actions from their rows of pi's cumulative table and their next states
    from their rows of the outcome table (the support of each :math:`P(\\cdot \\mid s, a)`), and records each
    episode's drawn position; finished episodes drop out.  The episodes are then read off the positions, end to
    end, and padded by :meth:`TrajectoryBatch.from_ragged` (the packing of ``from_episodes``).
    """
    A = mdp.n_actions
    outcome_next, outcome_reward, outcome_cdf = mdp.derived(_TABLES_KEY, _outcome_tables)
    K = outcome_cdf.shape[1]
    ends = mdp.terminal[outcome_next]  # per position: is its next state terminal
    policy_cdf = np.cumsum(policy, axis=1)
    start = sample_actions(np.cumsum(mdp.initial), rng.random(n))  # s_0 ~ rho_0
    live = np.flatnonzero(~mdp.terminal[start])  # the running episodes, in episode order
    state = start[live]
    episodes, positions = [], []  # per step: the running episodes and their drawn positions
    T = 0
    while T < limit and live.size:
        m = live.size
        u = rng.random(2 * m)  # the m action draws, then the m next-state draws
        row = state * A + sample_actions(policy_cdf[state], u[:m])  # a_t ~ pi(.|s_t): the row s*A + a
        position = row * K + sample_actions(outcome_cdf[row], u[m:])  # s_{t+1} ~ P(.|s_t, a_t)
        episodes.append(live)
        positions.append(position)
        T += 1
        running = ~ends[position]
        live, state = live[running], outcome_next[position[running]]
    if live.size and horizon is None:
        raise _not_terminated(mdp, int(live[0]), int(state[0]), max_steps)
    # every step of every episode, episode by episode in time order (a stable sort keeps the time order)
    episode_of = np.concatenate(episodes) if episodes else np.zeros(0, dtype=np.int64)
    position = np.concatenate(positions) if positions else np.zeros(0, dtype=np.int64)
    order = np.argsort(episode_of, kind="stable")
    episode_of, position = episode_of[order], position[order]
    lengths = np.bincount(episode_of, minlength=n)
    # laid end to end, episode i's states are s_0 at offset[i] then its next states: step k of the flat steps
    # (of episode i) lands at k + i + 1
    states = np.empty(len(position) + n, dtype=np.int64)
    offsets = np.concatenate(([0], np.cumsum(lengths[:-1] + 1)))
    states[offsets] = start
    states[np.arange(len(position)) + episode_of + 1] = outcome_next[position]
    last = states[offsets + lengths]
    return TrajectoryBatch.from_ragged(lengths, states, (position // K) % A, outcome_reward[position],
                                       mdp.terminal[last])


#: Where the samplers keep an MDP's outcome tables (and their flat form for the compiled loop) (``mdp.derived``).
_TABLES_KEY, _FLAT_KEY = "sampling.outcome_tables", "sampling.flat_tables"


def _outcome_tables(mdp: TabularMDP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The next-state draw over the support of every ``P(. | s, a)``, from ``mdp.transition_matrix``.

    Returns ``(next_states, rewards, cdf)``: row ``s*A + a`` of ``cdf`` (R, K) is the cumulative probability of
    that row's support (its stored CSR entries, in index order), padded to the largest support ``K`` with entries
    of probability zero (the cumulative sum repeated), and the position ``row*K + k`` of ``next_states`` and
    ``rewards`` (flat) is its ``k``-th outcome (the padding repeats the last one).  :func:`sample_actions` on a
    row draws ``k``, never a padding entry.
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
    last = matrix.indptr[1:] - 1
    next_states = np.repeat(matrix.indices[last].astype(np.int64)[:, None], K, axis=1)
    next_states[row_of_entry, column] = matrix.indices
    rewards = np.repeat(mdp.transition_rewards[last][:, None], K, axis=1)
    rewards[row_of_entry, column] = mdp.transition_rewards
    return next_states.reshape(-1), rewards.reshape(-1), cdf


def _flat_tables(mdp: TabularMDP) -> tuple:
    """The outcome tables as the compiled loop reads them: flat, capped (:func:`capped_table`), last column dropped."""
    outcome_next, outcome_reward, cdf = mdp.derived(_TABLES_KEY, _outcome_tables)
    K = cdf.shape[1]
    terminal = np.ascontiguousarray(mdp.terminal, dtype=np.bool_)
    return (np.ascontiguousarray(capped_table(cdf)[:, :-1]).reshape(-1), K, outcome_next, terminal[outcome_next],
            terminal, np.ascontiguousarray(outcome_reward, dtype=np.float64),
            (np.arange(outcome_next.size, dtype=np.int64) // K) % mdp.n_actions,
            capped_table(np.cumsum(mdp.initial)[None, :])[0])
