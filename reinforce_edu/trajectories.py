r"""Trajectories :math:`\tau`: recording them, sampling them, weighing them, listing them all.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np

from .mdp import TabularMDP, as_mdp
from .returns import discounted_returns

#: Default refusal threshold of :func:`enumerate_trajectories`.
ENUMERATION_LIMIT = 1_000_000


@dataclass(frozen=True)
class Trajectory:
    """One episode: ``states`` (T + 1), ``actions`` (T), ``rewards`` (T), and how it ended.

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
                f"a trajectory has one more state than actions, got {len(self.states)} states and {len(self.actions)} actions"
            )
        if len(self.rewards) != len(self.actions):
            raise ValueError(f"a trajectory has one reward per action, got {len(self.rewards)} rewards and {len(self.actions)} actions")
        if self.terminated and self.truncated:
            raise ValueError("a trajectory cannot be both terminated and truncated")

    @property
    def length(self) -> int:
        """Number of actions ``T``."""
        return len(self.actions)

    def __len__(self) -> int:
        return self.length

    def returns(self, gamma: float = 1.0) -> list[float]:
        """:math:`G_t` for every ``t`` (see :func:`reinforce_edu.returns.discounted_returns`)."""
        return discounted_returns(list(self.rewards), gamma)

    def total_return(self, gamma: float = 1.0) -> float:
        """:math:`G_0`, the (discounted) return of the whole episode (0 for an empty one)."""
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


def trajectory_log_probability(world, policy, trajectory: Trajectory) -> float:
    r""":math:`\log P(\tau)`, the log of :func:`trajectory_probability` (``-inf`` if impossible)."""
    probability = trajectory_probability(world, policy, trajectory)
    return math.log(probability) if probability > 0 else -math.inf


def trajectory_probability(world, policy, trajectory: Trajectory) -> float:
    r"""Exact :math:`P(\tau) = \rho_0(s_0) \prod_t \pi(a_t \mid s_t) P(s_{t+1} \mid s_t, a_t)`.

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
    """
    mdp, policy = _policy_and_mdp(world, policy)
    _check_trajectory_indices(mdp, trajectory)
    probability = float(mdp.initial[trajectory.states[0]])  # rho_0(s_0)
    for t, action in enumerate(trajectory.actions):
        s, s_next = trajectory.states[t], trajectory.states[t + 1]
        if mdp.terminal[s]:
            return 0.0  # the episode would already have ended at s_t
        probability *= policy[s, action] * mdp.transitions[s, action, s_next]  # pi(a_t|s_t) P(s_{t+1}|s_t,a_t)
    return probability


def check_trajectory(world, trajectory: Trajectory, atol: float = 1e-12) -> None:
    """Raise ``ValueError`` if a trajectory's rewards or transitions are impossible in the MDP."""
    mdp = as_mdp(world)
    _check_trajectory_indices(mdp, trajectory)
    for t, action in enumerate(trajectory.actions):
        s, s_next = trajectory.states[t], trajectory.states[t + 1]
        if mdp.transitions[s, action, s_next] <= 0:
            raise ValueError(
                f"step {t}: {mdp.state_names[s]} --{mdp.action_names[action]}--> {mdp.state_names[s_next]} has probability 0"
            )
        if abs(mdp.rewards[s, action, s_next] - trajectory.rewards[t]) > atol:
            raise ValueError(
                f"step {t}: the reward of {mdp.state_names[s]} --{mdp.action_names[action]}--> {mdp.state_names[s_next]} "
                f"is {mdp.rewards[s, action, s_next]}, the trajectory says {trajectory.rewards[t]}"
            )


# --------------------------------------------------------------------- sampling
def _check_steps(name: str, value, allow_none: bool = False) -> int | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    if int(value) < 0:
        raise ValueError(f"{name} must be non-negative, got {value}")
    return int(value)


#: Safety step limit of sampling without a horizon: an episode that has not
#: terminated after this many steps is an error, never a hang.
DEFAULT_MAX_STEPS = 10_000


def sample_trajectory(
    world,
    policy,
    rng: np.random.Generator | int | None = None,
    horizon: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> Trajectory:
    r"""Run ``policy`` once: the plain step-by-step loop (the reference sampler).

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
    rng : numpy.random.Generator or int seed
        Source of randomness (an int is used as a seed).
    horizon : int, optional
        Truncate after this many steps.  Without it the episode runs until it
        terminates, and raises ``ValueError`` if it has not after
        ``max_steps`` steps.

    Each step draws one uniform number for the action and one for the next
    state (inverse-CDF sampling), the same draws, in the same order, as the
    batched sampler uses for one episode.
    """
    mdp, policy = _policy_and_mdp(world, policy)
    horizon = _check_steps("horizon", horizon, allow_none=True)
    rng = np.random.default_rng(rng)
    policy_cdf = np.cumsum(policy, axis=1)
    transition_cdf = np.cumsum(mdp.transitions, axis=2)
    state = _draw(np.cumsum(mdp.initial), rng.random())
    states, actions, rewards = [state], [], []
    limit = horizon if horizon is not None else max_steps
    while not mdp.terminal[state] and len(actions) < limit:
        action = _draw(policy_cdf[state], rng.random())
        next_state = _draw(transition_cdf[state, action], rng.random())
        actions.append(action)
        rewards.append(float(mdp.rewards[state, action, next_state]))
        states.append(next_state)
        state = next_state
    terminated = bool(mdp.terminal[state])
    if not terminated and horizon is None:
        raise ValueError(
            f"the episode did not terminate within max_steps = {max_steps} steps (it is at {mdp.state_names[state]}); "
            "pass horizon= to truncate episodes, or check that the policy reaches a terminal state"
        )
    return Trajectory(tuple(states), tuple(actions), tuple(rewards), terminated=terminated, truncated=not terminated)


def _draw(cdf: np.ndarray, u: float) -> int:
    """Inverse-CDF draw: the first index whose cumulative probability exceeds ``u``."""
    index = int(np.searchsorted(cdf, u, side="right"))
    return min(index, len(cdf) - 1)  # guard against cdf[-1] = 1 - 1e-16


def sample_trajectories(
    world,
    policy,
    n: int,
    seed: int | np.random.Generator | None = None,
    horizon: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> list[Trajectory]:
    """``n`` independent trajectories, sampled in lockstep by :func:`reinforce_edu.envs.rollout_batch`."""
    from .envs import rollout_batch

    return rollout_batch(world, policy, n, seed=seed, horizon=horizon, max_steps=max_steps).to_trajectories()


# ------------------------------------------------------------------ enumeration
def _support_sizes(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """``branches[s, s_next]``: the number of (action, next state) branches from ``s`` to ``s_next``."""
    return np.einsum("sa,sak->sk", (policy > 0).astype(np.float64), (mdp.transitions > 0).astype(np.float64))


def count_trajectories(world, policy=None, horizon: int = 20) -> int:
    r"""The exact number of trajectories :func:`enumerate_trajectories` would list.

    Counts the positive-probability paths of at most ``horizon`` steps (a
    path stops early when it enters a terminal) by dynamic programming over
    time, without listing them.  ``policy=None`` counts every action as
    possible, so a deterministic world without reachable terminals gives
    :math:`|\mathcal{A}|^H` -- the notes' :math:`4^{20}` for ``horizon=20``.
    """
    mdp = as_mdp(world)
    policy = np.ones((mdp.n_states, mdp.n_actions)) / mdp.n_actions if policy is None else mdp.check_policy(policy)
    horizon = _check_steps("horizon", horizon)
    sizes = _support_sizes(mdp, policy)
    # Sparse rows: (next state, number of branches) pairs, so a step costs O(branches), not O(S^2).
    branches = [[(int(k), int(round(sizes[s, k]))) for k in np.flatnonzero(sizes[s])] for s in range(mdp.n_states)]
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

    Yields ``(trajectory, probability)`` pairs for each positive-probability
    path: those that terminate within the horizon and those cut at exactly
    ``horizon`` steps (``truncated=True``).  The probabilities sum to one.

    Raises
    ------
    ValueError
        Before yielding anything, when more than ``limit`` trajectories would
        be listed; the message gives the count.
    """
    mdp, policy = _policy_and_mdp(world, policy)
    horizon = _check_steps("horizon", horizon)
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
        [(a, s_next, policy[s, a] * mdp.transitions[s, a, s_next], float(mdp.rewards[s, a, s_next]))
         for a in range(mdp.n_actions) if policy[s, a] > 0
         for s_next in range(mdp.n_states) if mdp.transitions[s, a, s_next] > 0]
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


def trajectory_table(world, policy, horizon: int, gamma: float | None = None, limit: int = ENUMERATION_LIMIT) -> list[dict]:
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
