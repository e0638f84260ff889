r"""Trajectories :math:`\tau`: recording them (one, or a padded batch), weighing them, listing them all.

A trajectory is :math:`\tau = (s_0, a_0, r_0, s_1, a_1, r_1, \ldots, s_T)`: ``T``
actions, ``T`` rewards and ``T + 1`` states.  ``rewards[t]`` is paid for the
move from ``states[t]`` to ``states[t + 1]``.  It ends either because
``states[T]`` is terminal (*terminated*) or because a step limit was reached
(*truncated*).

Its probability under a policy :math:`\pi` (equation ``eq-trajectory-probability``):

.. math:: P(\tau) = \rho_0(s_0) \prod_{t=0}^{T-1} \pi(a_t \mid s_t)\, P(s_{t+1} \mid s_t, a_t).

Enumeration lists *every* trajectory up to a horizon with its exact
probability; the probabilities of the listed trajectories (terminated ones and
those cut at the horizon) sum to one.  The count grows like
:math:`(|\mathcal{A}| \cdot b)^H` for a branching factor ``b`` of the dynamics,
so :func:`enumerate_trajectories` counts first and refuses before doing any
work when the count passes a limit.

Sampling trajectories lives in :mod:`reinforce_edu.sampling`; :class:`TrajectoryBatch` is the
padded record its batched sampler returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np

from .mdp import TabularMDP, as_mdp
from .returns import discounted_returns, discounted_returns_batch
from .validation import check_non_negative_int

#: Default refusal threshold of :func:`enumerate_trajectories`.
ENUMERATION_LIMIT = 1_000_000

#: Safety step limit of sampling without a horizon: an episode that has not
#: terminated after this many steps is an error, never a hang.
DEFAULT_MAX_STEPS = 10_000


@dataclass(frozen=True)
class Trajectory:
    """One episode: ``states`` (T + 1), ``actions`` (T), ``rewards`` (T), and how it ended.

    The trajectory :math:`\\tau = (s_0, a_0, r_0, \\ldots, s_{T-1}, a_{T-1}, r_{T-1}, s_T)` of equation
    ``eq-returns-trajectory``.

    Attributes
    ----------
    states : tuple of int
        ``states[t]`` is :math:`s_t`, a state index.
    actions : tuple of int
        ``actions[t]`` is :math:`a_t`.
    rewards : tuple of float
        ``rewards[t]`` is :math:`r_t`.
    terminated : bool
        The last state is terminal.
    truncated : bool
        The episode was cut by a step limit before reaching a terminal.

    Examples
    --------
    The notes' walk on the Figure 1 world (right, up, right, right into the +5): four actions, five states:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> walk = world.walk("→↑→→")
    >>> walk.length, walk.returns(), walk.total_return()
    (4, [2.0, 3.0, 4.0, 5.0], 2.0)
    >>> walk.describe(world.to_mdp())
    '((0,0), →, -1, (1,0), ↑, -1, (1,1), →, -1, (2,1), →, +5, (3,1))'
    """

    states: tuple[int, ...]
    actions: tuple[int, ...]
    rewards: tuple[float, ...]
    terminated: bool = False
    truncated: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "states", tuple(int(s) for s in self.states))
        object.__setattr__(self, "actions", tuple(int(a) for a in self.actions))
        object.__setattr__(self, "rewards", tuple(float(r) for r in self.rewards))
        if len(self.states) != len(self.actions) + 1:
            raise ValueError(
                f"a trajectory has one more state than actions, got {len(self.states)} states and "
                f"{len(self.actions)} actions"
            )
        if len(self.rewards) != len(self.actions):
            raise ValueError(
                f"a trajectory has one reward per action, got {len(self.rewards)} rewards and "
                f"{len(self.actions)} actions"
            )
        if self.terminated and self.truncated:
            raise ValueError("a trajectory cannot be both terminated and truncated")

    @property
    def length(self) -> int:
        """Number of actions ``T``."""
        return len(self.actions)

    def __len__(self) -> int:
        return self.length

    def returns(self, gamma: float = 1.0) -> list[float]:
        """:math:`G_t` for every ``t`` (see :func:`reinforce_edu.returns.discounted_returns`).

        Equation ``eq-return``.
        """
        return discounted_returns(list(self.rewards), gamma)

    def total_return(self, gamma: float = 1.0) -> float:
        """:math:`G_0`, the (discounted) return of the whole episode (0 for an empty one).

        Equation ``eq-return``.
        """
        returns = self.returns(gamma)
        return returns[0] if returns else 0.0

    def describe(self, mdp: TabularMDP | None = None) -> str:
        """``(s0, a0, r0, s1, ...)`` with readable names when ``mdp`` is given."""
        sname = (lambda s: mdp.state_names[s]) if mdp is not None else str
        aname = (lambda a: mdp.action_names[a]) if mdp is not None else str
        parts = []
        for t in range(self.length):
            parts.append(f"{sname(self.states[t])}, {aname(self.actions[t])}, {self.rewards[t]:+g}")
        parts.append(sname(self.states[-1]))
        return "(" + ", ".join(parts) + ")"


@dataclass(frozen=True)
class TrajectoryBatch:
    """``N`` episodes padded to a common length ``T`` (time second).

    Attributes
    ----------
    states : ndarray of int, shape (N, T + 1)
        ``states[i, t]``; after an episode ends its last state is repeated.
    actions : ndarray of int, shape (N, T)
        ``actions[i, t]``; 0 on padding.
    rewards : ndarray of float, shape (N, T)
        ``rewards[i, t]``; 0 on padding.
    mask : ndarray of bool, shape (N, T)
        True where step ``t`` of episode ``i`` happened.
    terminated : ndarray of bool, shape (N,)
    lengths : ndarray of int, shape (N,)

    Examples
    --------
    Three episodes of the optimal policy on the Figure 1 world, each four moves into the +5:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> batch = rl.rollout_batch(world, rl.value_iteration(world).policy, 3, seed=0)
    >>> batch.n, batch.states.shape, batch.returns(1.0)[:, 0].tolist()
    (3, (3, 5), [2.0, 2.0, 2.0])
    """

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    mask: np.ndarray
    terminated: np.ndarray
    lengths: np.ndarray

    @classmethod
    def from_episodes(cls, states, actions, rewards, terminated) -> "TrajectoryBatch":
        r"""Pack ``N`` episodes of any lengths into one padded batch: the package's one batch packer.

        Episode ``i`` has ``T_i`` actions, ``T_i`` rewards and ``T_i + 1`` states (the time-indexing rule of
        :class:`Trajectory`).  The batch is padded to ``T = max_i T_i``: after its end an episode repeats its
        last state, takes action 0, is paid 0, and ``mask`` is False.

        Parameters
        ----------
        states : sequence of N sequences of int
            ``states[i]`` is :math:`s_0, \dots, s_{T_i}` of episode ``i``.
        actions : sequence of N sequences of int
            ``actions[i]`` is :math:`a_0, \dots, a_{T_i - 1}`.
        rewards : sequence of N sequences of float
            ``rewards[i]`` is :math:`r_0, \dots, r_{T_i - 1}`.
        terminated : sequence of N bool
            Episode ``i`` ended in a terminal state (else it was truncated).

        Raises
        ------
        ValueError
            The four sequences do not have one entry per episode, or an episode has the wrong number of
            states or rewards (the message names the episode).

        Examples
        --------
        The notes' walk right, up, right, right into the +5 of Figure 1, and a walk cut after one step:

        >>> batch = TrajectoryBatch.from_episodes([[0, 1, 5, 6, 7], [0, 4]], [[0, 1, 0, 0], [1]],
        ...                                       [[-1.0, -1.0, -1.0, 5.0], [-1.0]], [True, False])
        >>> batch.states.tolist()
        [[0, 1, 5, 6, 7], [0, 4, 4, 4, 4]]
        >>> batch.returns(1.0).tolist()
        [[2.0, 3.0, 4.0, 5.0], [-1.0, 0.0, 0.0, 0.0]]
        >>> batch.lengths.tolist(), int(batch.mask.sum())
        ([4, 1], 5)
        """
        n = len(states)
        if not len(actions) == len(rewards) == len(terminated) == n:
            raise ValueError(
                "states, actions, rewards and terminated must have one entry per episode, got "
                f"{n}, {len(actions)}, {len(rewards)} and {len(terminated)}"
            )
        lengths = np.array([len(a) for a in actions], dtype=np.int64)
        for i in range(n):
            if len(states[i]) != lengths[i] + 1:
                raise ValueError(f"episode {i} has {lengths[i]} actions, so it needs {lengths[i] + 1} states, "
                                 f"got {len(states[i])}")
            if len(rewards[i]) != lengths[i]:
                raise ValueError(f"episode {i} has {lengths[i]} actions, so it needs as many rewards, "
                                 f"got {len(rewards[i])}")
        if not n:
            return cls.from_ragged(lengths, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), terminated)
        return cls.from_ragged(
            lengths, np.concatenate([np.asarray(s, dtype=np.int64).reshape(-1) for s in states]),
            np.concatenate([np.asarray(a, dtype=np.int64).reshape(-1) for a in actions]),
            np.concatenate([np.asarray(r, dtype=np.float64).reshape(-1) for r in rewards]), terminated,
        )

    @classmethod
    def from_ragged(cls, lengths, states, actions, rewards, terminated) -> "TrajectoryBatch":
        """The packing of :meth:`from_episodes`, from the episodes laid end to end in flat arrays.

        ``lengths`` (N,) are the ``T_i``; ``states`` (sum of ``T_i + 1``,) holds episode 0's states, then episode
        1's, ...; ``actions`` and ``rewards`` (sum of ``T_i``,) likewise; ``terminated`` (N,).  The one
        implementation of the padding: :meth:`from_episodes` concatenates its sequences and calls it, and the
        numpy engine of :func:`~reinforce_edu.sampling.rollout_batch` calls it on its draws.

        Examples
        --------
        >>> batch = TrajectoryBatch.from_ragged([4, 1], [0, 1, 5, 6, 7, 0, 4], [0, 1, 0, 0, 1],
        ...                                     [-1.0, -1.0, -1.0, 5.0, -1.0], [True, False])
        >>> batch.states.tolist(), batch.actions.tolist()
        ([[0, 1, 5, 6, 7], [0, 4, 4, 4, 4]], [[0, 1, 0, 0], [1, 0, 0, 0]])
        """
        lengths = np.asarray(lengths, dtype=np.int64).reshape(-1)
        states, actions = np.asarray(states, dtype=np.int64), np.asarray(actions, dtype=np.int64)
        rewards = np.asarray(rewards, dtype=np.float64)
        n, steps = len(lengths), int(lengths.sum())
        if (lengths < 0).any() or states.shape != (steps + n,) or {actions.shape, rewards.shape} != {(steps,)}:
            raise ValueError(f"lengths {lengths.tolist()} need {steps + n} states and {steps} actions and rewards, "
                             f"got {states.shape}, {actions.shape} and {rewards.shape}")
        T = int(lengths.max(initial=0))
        mask = np.arange(T) < lengths[:, None]  # (N, T): step t of episode i happened
        seen = np.arange(T + 1) < lengths[:, None] + 1  # (N, T + 1): state t of episode i exists
        out_states = np.zeros((n, T + 1), dtype=np.int64)
        out_actions = np.zeros((n, T), dtype=np.int64)
        out_rewards = np.zeros((n, T))
        if n:  # row-major boolean assignment fills episode after episode, in time order
            out_states[seen], out_actions[mask], out_rewards[mask] = states, actions, rewards
            last = out_states[np.arange(n), lengths]
            out_states = np.where(seen, out_states, last[:, None])  # a finished episode repeats its last state
        return cls(out_states, out_actions, out_rewards, mask, np.asarray(terminated, dtype=bool).reshape(n), lengths)

    @property
    def n(self) -> int:
        return self.states.shape[0]

    def returns(self, gamma: float) -> np.ndarray:
        """``returns[i, t]`` :math:`= G_t` of episode ``i``, shape (N, T), zero on padding.

        Equation ``eq-return``.
        """
        return discounted_returns_batch(self.rewards, self.mask, gamma)

    def log_probs(self, policy: np.ndarray) -> np.ndarray:
        r"""``log_probs[i, t]`` :math:`= \log \pi(a_t \mid s_t)`, zero on padding."""
        policy = np.asarray(policy, dtype=np.float64)
        with np.errstate(divide="ignore"):
            values = np.log(policy[self.states[:, :-1], self.actions])
        return np.where(self.mask, values, 0.0)

    def to_trajectories(self) -> list[Trajectory]:
        out = []
        for i in range(self.n):
            T = int(self.lengths[i])
            out.append(
                Trajectory(
                    tuple(self.states[i, : T + 1]), tuple(self.actions[i, :T]), tuple(self.rewards[i, :T]),
                    terminated=bool(self.terminated[i]), truncated=not bool(self.terminated[i]),
                )
            )
        return out


def _policy_and_mdp(world, policy) -> tuple[TabularMDP, np.ndarray]:
    mdp = as_mdp(world)
    return mdp, mdp.check_policy(policy)


def _check_trajectory_indices(mdp: TabularMDP, trajectory: Trajectory) -> None:
    for t, s in enumerate(trajectory.states):
        if not 0 <= s < mdp.n_states:
            raise ValueError(f"states[{t}] = {s} is not a state index of an MDP with {mdp.n_states} states")
    for t, a in enumerate(trajectory.actions):
        if not 0 <= a < mdp.n_actions:
            raise ValueError(f"actions[{t}] = {a} is not an action index of an MDP with {mdp.n_actions} actions")


def _transition(mdp: TabularMDP, s: int, action: int, s_next: int) -> tuple[float, float]:
    r""":math:`(P(s' \mid s, a), R(s, a, s'))` from the sparse row of ``(s, a)``; ``(0.0, nan)`` off its support."""
    next_states, probabilities, rewards = mdp.outcomes(s, action)
    k = int(np.searchsorted(next_states, s_next))
    if k < len(next_states) and next_states[k] == s_next:
        return float(probabilities[k]), float(rewards[k])
    return 0.0, math.nan


def trajectory_log_probability(world, policy, trajectory: Trajectory) -> float:
    r""":math:`\log P(\tau)`, the log of :func:`trajectory_probability` (``-inf`` if impossible).

    Equation ``eq-trajectory-probability``.

    Examples
    --------
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> round(trajectory_log_probability(world, rl.uniform_policy(world), world.walk("→↑→→")), 4)  # log(1/4^4)
    -5.5452
    """
    probability = trajectory_probability(world, policy, trajectory)
    return math.log(probability) if probability > 0 else -math.inf


def trajectory_probability(world, policy, trajectory: Trajectory) -> float:
    r"""Exact :math:`P(\tau) = \rho_0(s_0) \prod_t \pi(a_t \mid s_t) P(s_{t+1} \mid s_t, a_t)`.

    Equation ``eq-trajectory-probability``.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
        ``policy[s, a]`` is :math:`\pi(a \mid s)`.
    trajectory : Trajectory

    Returns
    -------
    float
        The probability that running ``policy`` produces exactly these states
        and actions.  It does not check the rewards against the MDP (use
        :func:`check_trajectory` for that); a trajectory that continues past a
        terminal state has probability 0.

    Examples
    --------
    The notes' probabilities of the walk's four actions are 0.4, 0.3, 0.5 and 0.7, and the moves are sure, so
    :math:`P(\tau) = 0.4 \cdot 0.3 \cdot 0.5 \cdot 0.7 = 0.042`:

    >>> import reinforce_edu as rl
    >>> from reinforce_edu.policies import policy_with_probabilities
    >>> world = rl.figure1_world()
    >>> taken = {(0, 0): (rl.RIGHT, 0.4), (1, 0): (rl.UP, 0.3), (1, 1): (rl.RIGHT, 0.5), (2, 1): (rl.RIGHT, 0.7)}
    >>> policy = policy_with_probabilities(world, {world.state_index(c): pair for c, pair in taken.items()})
    >>> round(float(trajectory_probability(world, policy, world.walk("→↑→→"))), 12)
    0.042
    """
    mdp, policy = _policy_and_mdp(world, policy)
    _check_trajectory_indices(mdp, trajectory)
    probability = float(mdp.initial[trajectory.states[0]])  # rho_0(s_0)
    for t, action in enumerate(trajectory.actions):
        s, s_next = trajectory.states[t], trajectory.states[t + 1]
        if mdp.terminal[s]:
            return 0.0  # the episode would already have ended at s_t
        probability *= policy[s, action] * _transition(mdp, s, action, s_next)[0]  # pi(a_t|s_t) P(s_{t+1}|s_t,a_t)
    return probability


def check_trajectory(world, trajectory: Trajectory, atol: float = 1e-12) -> None:
    """Raise ``ValueError`` if a trajectory's rewards or transitions are impossible in the MDP."""
    mdp = as_mdp(world)
    _check_trajectory_indices(mdp, trajectory)
    for t, action in enumerate(trajectory.actions):
        s, s_next = trajectory.states[t], trajectory.states[t + 1]
        probability, reward = _transition(mdp, s, action, s_next)
        if probability <= 0:
            raise ValueError(
                f"step {t}: {mdp.state_names[s]} --{mdp.action_names[action]}--> {mdp.state_names[s_next]} "
                "has probability 0"
            )
        if abs(reward - trajectory.rewards[t]) > atol:
            raise ValueError(
                f"step {t}: the reward of {mdp.state_names[s]} --{mdp.action_names[action]}--> "
                f"{mdp.state_names[s_next]} "
                f"is {reward}, the trajectory says {trajectory.rewards[t]}"
            )


# ------------------------------------------------------------------ enumeration

def count_trajectories(world, policy=None, horizon: int = 20) -> int:
    r"""The exact number of trajectories :func:`enumerate_trajectories` would list.

    Counts the positive-probability paths of at most ``horizon`` steps (a
    path stops early when it enters a terminal) by dynamic programming over
    time, without listing them.  ``policy=None`` counts every action as
    possible, so a deterministic world without reachable terminals gives
    :math:`|\mathcal{A}|^H` -- the notes' :math:`4^{20}` for ``horizon=20``.

    Examples
    --------
    With no terminal in reach every path of 20 steps is one trajectory: the notes' :math:`4^{20}`; the Figure 1
    world's terminals end some paths early (3 steps reach none of them):

    >>> import reinforce_edu as rl
    >>> count_trajectories(rl.GridWorld(("S...", "...."), {})) == 4 ** 20
    True
    >>> count_trajectories(rl.figure1_world(), horizon=3), count_trajectories(rl.figure1_world())
    (64, 352991159245)
    """
    mdp = as_mdp(world)
    policy = np.ones((mdp.n_states, mdp.n_actions)) / mdp.n_actions if policy is None else mdp.check_policy(policy)
    horizon = check_non_negative_int(horizon, "horizon")
    sizes = mdp.support_graph(policy)  # sizes[s, s_next]: the number of (action, next state) branches
    # Sparse rows: (next state, number of branches) pairs, so a step costs O(branches), not O(S^2).
    branches = [
        [(int(k), int(round(b))) for k, b in zip(sizes.indices[lo:hi], sizes.data[lo:hi])]
        for lo, hi in zip(sizes.indptr[:-1], sizes.indptr[1:])
    ]
    # alive[s]: number of distinct paths at s that have not ended (Python ints: exact, no overflow).
    alive = [1 if p > 0 else 0 for p in mdp.initial]
    finished = 0
    for _ in range(horizon):
        new = [0] * mdp.n_states
        for s, count in enumerate(alive):
            if count == 0:
                continue
            if mdp.terminal[s]:
                finished += count
                continue
            for s_next, b in branches[s]:
                new[s_next] += count * b
        alive = new
    return finished + sum(alive)


def enumerate_trajectories(
    world,
    policy,
    horizon: int,
    limit: int = ENUMERATION_LIMIT,
) -> Iterator[tuple[Trajectory, float]]:
    r"""Every trajectory of at most ``horizon`` steps, with its exact probability.

    Equation ``eq-trajectory-probability``.

    Yields ``(trajectory, probability)`` pairs for each positive-probability
    path: those that terminate within the horizon and those cut at exactly
    ``horizon`` steps (``truncated=True``).  The probabilities sum to one.

    Raises
    ------
    ValueError
        Before yielding anything, when more than ``limit`` trajectories would
        be listed; the message gives the count.

    Examples
    --------
    Under the uniform policy, the four one-step trajectories from the start, a quarter each:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> [(t.actions, float(p)) for t, p in enumerate_trajectories(world, rl.uniform_policy(world), 1)]
    [((0,), 0.25), ((1,), 0.25), ((2,), 0.25), ((3,), 0.25)]
    """
    mdp, policy = _policy_and_mdp(world, policy)
    horizon = check_non_negative_int(horizon, "horizon")
    count = count_trajectories(mdp, policy, horizon)
    if count > limit:
        raise ValueError(
            f"enumerate_trajectories would list {count:,} trajectories (about 10^{math.log10(count):.1f}; for "
            f"comparison 4^20 = {4**20:,}), more than limit = {limit:,}. Use the exact dynamic programme "
            "(reinforce_edu.objective.expected_return, surrogate_objective) or Monte Carlo "
            "(estimate_expected_return), or pass a larger limit= if you really mean it"
        )
    return _enumerate(mdp, policy, horizon)


def _enumerate(mdp: TabularMDP, policy: np.ndarray, horizon: int) -> Iterator[tuple[Trajectory, float]]:
    # Depth-first over (action, next state) branches with positive probability.
    options = [
        [(a, int(s_next), policy[s, a] * p, float(r))
         for a in range(mdp.n_actions) if policy[s, a] > 0
         for s_next, p, r in zip(*mdp.outcomes(s, a))]
        for s in range(mdp.n_states)
    ]

    def extend(states, actions, rewards, probability):
        state = states[-1]
        if mdp.terminal[state] or len(actions) == horizon:
            terminated = bool(mdp.terminal[state])
            yield Trajectory(tuple(states), tuple(actions), tuple(rewards), terminated, not terminated), probability
            return
        for a, s_next, p, r in options[state]:
            states.append(s_next)
            actions.append(a)
            rewards.append(r)
            yield from extend(states, actions, rewards, probability * p)
            states.pop()
            actions.pop()
            rewards.pop()

    for s0 in np.flatnonzero(mdp.initial > 0):
        yield from extend([int(s0)], [], [], float(mdp.initial[s0]))


def trajectory_table(
    world, policy, horizon: int, gamma: float | None = None, limit: int = ENUMERATION_LIMIT
) -> list[dict]:
    """Enumerated trajectories as rows (for printing in the book): path, probability, return."""
    mdp = as_mdp(world)
    gamma = mdp.gamma if gamma is None else gamma
    rows = []
    for trajectory, probability in enumerate_trajectories(mdp, policy, horizon, limit=limit):
        rows.append({
            "trajectory": trajectory,
            "path": " ".join(mdp.action_names[a] for a in trajectory.actions) or "(none)",
            "probability": probability,
            "return": trajectory.total_return(gamma),
            "terminated": trajectory.terminated,
        })
    return rows


def sum_probabilities(pairs: Sequence[tuple[Trajectory, float]]) -> float:
    """:math:`\\sum_\\tau P(\\tau)` of enumerated pairs (should be 1)."""
    return float(math.fsum(p for _, p in pairs))
