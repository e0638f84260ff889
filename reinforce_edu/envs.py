r"""Environments over any :class:`~reinforce_edu.mdp.TabularMDP`.

:class:`TabularEnv` speaks the Gymnasium API (``reset(seed=...)`` returns
``(obs, info)``, ``step(a)`` returns ``(obs, reward, terminated, truncated,
info)``), so code written for Gymnasium runs on the book's worlds, and the
notes' training loop can be written against it.  When ``gymnasium`` is
installed it is a real ``gymnasium.Env`` (``check_env`` passes); the package
works without it.

:class:`BatchedTabularEnv` and :func:`rollout_batch` step ``N`` episodes in
lockstep with numpy arrays -- no Python loop over episodes -- which is the fast
path for Monte Carlo estimates and for the batched trainer.  Each step draws
two uniform numbers per live episode (one for the action, one for the next
state) and turns them into indices by inverse-CDF lookup.

:func:`check_env_against_table` is the way to trust a transition table read
from somewhere else: it samples many steps from an environment and runs a
chi-square goodness-of-fit test of the observed next states and rewards
against the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .mdp import TabularMDP, as_mdp
from .returns import discounted_returns_batch
from .trajectories import DEFAULT_MAX_STEPS, Trajectory

try:  # gymnasium is optional: an extra, not a dependency
    import gymnasium as _gym
    from gymnasium.spaces import Discrete

    _EnvBase: Any = _gym.Env
except ImportError:  # pragma: no cover - exercised only without gymnasium
    _gym = None
    _EnvBase = object

    class Discrete:  # type: ignore[no-redef]
        """Minimal stand-in for ``gymnasium.spaces.Discrete`` (``n`` values ``0 .. n - 1``)."""

        def __init__(self, n: int, seed: int | None = None):
            self.n = int(n)
            self.start = 0
            self._rng = np.random.default_rng(seed)

        def sample(self) -> int:
            return int(self._rng.integers(self.n))

        def contains(self, x) -> bool:
            return isinstance(x, (int, np.integer)) and 0 <= int(x) < self.n

        def seed(self, seed: int | None = None) -> None:
            self._rng = np.random.default_rng(seed)

        def __repr__(self) -> str:
            return f"Discrete({self.n})"


def _check_positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be a positive integer, got {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value}")
    return int(value)


class TabularEnv(_EnvBase):
    """A Gymnasium environment that samples from a :class:`TabularMDP`.

    Description
        One episode starts in a state drawn from :math:`\\rho_0` and moves by
        :math:`P(s' \\mid s, a)`; each step pays :math:`R(s, a, s')`.
    Observation space
        ``Discrete(S)``: the state index.
    Action space
        ``Discrete(A)``: the action index (for a grid world ``0 → 1 ↑ 2 ← 3 ↓``).
    Episode end
        *terminated* when a terminal state is entered; *truncated* after
        ``max_steps`` steps.
    Arguments
        ``world`` (a TabularMDP or GridWorld), ``max_steps`` (default 100).
    """

    # render_fps: Gymnasium's checker expects it for every declared render mode.
    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, world, max_steps: int = 100, render_mode: str | None = None):
        self.world = world
        self.mdp = as_mdp(world)
        self.max_steps = _check_positive_int("max_steps", max_steps)
        if render_mode not in (None, "ansi"):
            raise ValueError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = Discrete(self.mdp.n_states)
        self.action_space = Discrete(self.mdp.n_actions)
        self._initial_cdf = np.cumsum(self.mdp.initial)
        self._transition_cdf = np.cumsum(self.mdp.transitions, axis=2)
        self._state: int | None = None
        self._steps = 0
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if _gym is not None:
            super().reset(seed=seed)
            self._rng = self.np_random
        elif seed is not None:
            self._rng = np.random.default_rng(seed)
        self._state = _inverse_cdf(self._initial_cdf, self._rng.random())
        self._steps = 0
        return self._state, {"prob": float(self.mdp.initial[self._state])}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        if isinstance(action, bool) or not isinstance(action, (int, np.integer)) or not 0 <= int(action) < self.mdp.n_actions:
            raise ValueError(f"action must be an integer in [0, {self.mdp.n_actions}), got {action!r}")
        if self.mdp.terminal[self._state]:
            raise RuntimeError("the episode has terminated; call reset() to start a new one")
        s, a = self._state, int(action)
        s_next = _inverse_cdf(self._transition_cdf[s, a], self._rng.random())
        reward = float(self.mdp.rewards[s, a, s_next])
        self._state = s_next
        self._steps += 1
        terminated = bool(self.mdp.terminal[s_next])
        truncated = not terminated and self._steps >= self.max_steps
        return s_next, reward, terminated, truncated, {"prob": float(self.mdp.transitions[s, a, s_next])}

    def render(self):
        if self.render_mode != "ansi":
            return None
        render = getattr(self.world, "render", None)
        if callable(render):
            return render(path=[self._state] if self._state is not None else None)
        return f"state {self.mdp.state_names[self._state]}"


#: Gymnasium id of :class:`TabularEnv`, e.g.
#: ``gymnasium.make(TABULAR_ENV_ID, world=figure1_world())``.  An environment
#: made this way has a ``spec``, which ``gymnasium.utils.env_checker.check_env``
#: needs to check the render modes.
TABULAR_ENV_ID = "reinforce_edu/Tabular-v0"
if _gym is not None and TABULAR_ENV_ID not in _gym.registry:
    _gym.register(id=TABULAR_ENV_ID, entry_point="reinforce_edu.envs:TabularEnv")


def _inverse_cdf(cdf: np.ndarray, u: float) -> int:
    return min(int(np.searchsorted(cdf, u, side="right")), len(cdf) - 1)


def _batched_inverse_cdf(cdf_rows: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Row-wise inverse-CDF draws: ``cdf_rows`` (N, K), ``u`` (N,) -> indices (N,)."""
    return np.minimum((cdf_rows <= u[:, None]).sum(axis=1), cdf_rows.shape[1] - 1)


class BatchedTabularEnv:
    """``num_envs`` copies of a :class:`TabularMDP` stepped in lockstep with numpy.

    ``reset(seed)`` returns the start states, shape (N,); ``step(actions)``
    takes an (N,) int array and returns ``(states, rewards, terminated,
    truncated, info)``, each of shape (N,).  Finished episodes stay finished
    (their rewards are 0 and flags stay set) until the next ``reset``: there is
    no auto-reset, so one ``reset`` and at most ``max_steps`` steps give ``N``
    complete episodes.
    """

    def __init__(self, world, num_envs: int, max_steps: int = 100):
        self.mdp = as_mdp(world)
        self.num_envs = _check_positive_int("num_envs", num_envs)
        self.max_steps = _check_positive_int("max_steps", max_steps)
        self._initial_cdf = np.cumsum(self.mdp.initial)
        self._outcome_next, self._outcome_cdf = _compact_outcomes(self.mdp)
        self.rng = np.random.default_rng()
        self.states = np.zeros(self.num_envs, dtype=np.int64)
        self.done = np.ones(self.num_envs, dtype=bool)
        self.steps = 0

    def reset(self, seed: int | np.random.Generator | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.states = np.searchsorted(self._initial_cdf, self.rng.random(self.num_envs), side="right")
        self.states = np.minimum(self.states, self.mdp.n_states - 1)
        self.done = self.mdp.terminal[self.states].copy()
        self.steps = 0
        return self.states.copy(), {}

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs},), got {actions.shape}")
        if ((actions < 0) | (actions >= self.mdp.n_actions)).any():
            i = int(np.argmax((actions < 0) | (actions >= self.mdp.n_actions)))
            raise ValueError(f"actions[{i}] = {actions[i]} is not in [0, {self.mdp.n_actions})")
        live = ~self.done
        rewards = np.zeros(self.num_envs)
        s, a = self.states[live], actions[live]
        k = _batched_inverse_cdf(self._outcome_cdf[s, a], self.rng.random(len(s)))
        s_next = self._outcome_next[s, a, k]
        rewards[live] = self.mdp.rewards[s, a, s_next]
        self.states[live] = s_next
        self.steps += 1
        terminated = self.mdp.terminal[self.states]
        truncated = ~terminated & (self.steps >= self.max_steps)
        self.done = terminated | truncated
        return self.states.copy(), rewards, terminated, truncated, {"live": live}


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
    """

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    mask: np.ndarray
    terminated: np.ndarray
    lengths: np.ndarray

    @property
    def n(self) -> int:
        return self.states.shape[0]

    def returns(self, gamma: float) -> np.ndarray:
        """``returns[i, t]`` :math:`= G_t` of episode ``i``, shape (N, T), zero on padding."""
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

    Each step draws, for the live episodes only, one uniform for the action
    and one for the next state: the batch is as random as ``n`` separate runs,
    at numpy speed.
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    n = _check_positive_int("n", n)
    if horizon is not None:
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 0:
            raise ValueError(f"horizon must be a non-negative integer or None, got {horizon!r}")
    limit = int(horizon) if horizon is not None else int(max_steps)
    rng = np.random.default_rng(seed)
    policy_cdf = np.cumsum(policy, axis=1)
    outcome_next, outcome_cdf = _compact_outcomes(mdp)
    state = np.minimum(np.searchsorted(np.cumsum(mdp.initial), rng.random(n), side="right"), mdp.n_states - 1)
    # Preallocated, time second; the capacity doubles when an episode outlives it.
    capacity = max(1, min(limit, 64))
    states = np.empty((n, capacity + 1), dtype=np.int64)
    actions = np.zeros((n, capacity), dtype=np.int64)
    rewards = np.zeros((n, capacity))
    mask = np.zeros((n, capacity), dtype=bool)
    states[:, 0] = state
    idx = np.flatnonzero(~mdp.terminal[state])  # the live episodes
    T = 0
    while T < limit and len(idx):
        if T == capacity:
            capacity = min(2 * capacity, limit)
            states, actions, rewards, mask = (
                _grow(states, capacity + 1), _grow(actions, capacity), _grow(rewards, capacity), _grow(mask, capacity)
            )
        s = state[idx]
        a = _batched_inverse_cdf(policy_cdf[s], rng.random(len(idx)))  # a_t ~ pi(.|s_t)
        k = _batched_inverse_cdf(outcome_cdf[s, a], rng.random(len(idx)))  # s_{t+1} ~ P(.|s_t,a_t)
        s_next = outcome_next[s, a, k]
        actions[idx, T] = a
        rewards[idx, T] = mdp.rewards[s, a, s_next]
        mask[idx, T] = True
        state[idx] = s_next
        states[:, T + 1] = state
        T += 1
        idx = idx[~mdp.terminal[s_next]]
    if len(idx) and horizon is None:
        i = int(idx[0])
        raise ValueError(
            f"episode {i} did not terminate within max_steps = {max_steps} steps (it is at "
            f"{mdp.state_names[state[i]]}); pass horizon= to truncate, or check that the policy reaches a terminal"
        )
    return TrajectoryBatch(
        states=states[:, : T + 1].copy(),
        actions=actions[:, :T].copy(),
        rewards=rewards[:, :T].copy(),
        mask=mask[:, :T].copy(),
        terminated=mdp.terminal[state].copy(),
        lengths=mask[:, :T].sum(axis=1),
    )


def _grow(array: np.ndarray, columns: int) -> np.ndarray:
    """``array`` widened to ``columns`` columns (new columns zero)."""
    out = np.zeros((array.shape[0], columns), dtype=array.dtype)
    out[:, : array.shape[1]] = array
    return out


def _compact_outcomes(mdp: TabularMDP) -> tuple[np.ndarray, np.ndarray]:
    """The support of every ``P(. | s, a)``: next states (S, A, K) and their cumulative probabilities (S, A, K).

    ``K`` is the largest support (3 for a slippery grid, 1 for a deterministic
    one), so a draw compares ``K`` numbers instead of ``S``.  Padding repeats
    the last next state with cumulative probability 1.  The draws pick the same
    next state as inverse-CDF sampling over the full row of ``S`` entries,
    because zero-probability entries do not change the cumulative sums.
    """
    support = mdp.transitions > 0
    K = int(support.sum(axis=2).max())
    order = np.argsort(~support, axis=2, kind="stable")[:, :, :K]  # support states first, in index order
    outcome_next = order
    probs = np.take_along_axis(mdp.transitions, order, axis=2)
    valid = np.take_along_axis(support, order, axis=2)
    outcome_cdf = np.where(valid, np.cumsum(np.where(valid, probs, 0.0), axis=2), 1.0)
    last = valid.sum(axis=2, keepdims=True) - 1
    outcome_next = np.where(valid, outcome_next, np.take_along_axis(order, last, axis=2))
    return outcome_next, outcome_cdf


@dataclass(frozen=True)
class TableCheck:
    """Result of :func:`check_env_against_table`: chi-square statistic, degrees of freedom, p-value."""

    statistic: float
    dof: int
    p_value: float
    steps: int
    pairs_tested: int

    @property
    def passed(self) -> bool:
        return self.p_value >= 1e-6


def check_env_against_table(env, mdp: TabularMDP, steps: int = 20_000, seed: int = 0, min_expected: float = 5.0) -> TableCheck:
    """Chi-square test that an environment's sampled ``step`` agrees with a transition table.

    Runs ``steps`` steps with uniformly random actions (resetting when an
    episode ends), counts the observed ``(s, a) -> (s', r)`` outcomes, and
    compares them with the table's probabilities.  Outcomes the table says are
    impossible but that occur make the p-value 0.  Cells with an expected count
    below ``min_expected`` are pooled per ``(s, a)`` so the chi-square
    approximation holds.
    """
    from scipy.stats import chi2

    rng = np.random.default_rng(seed)
    counts: dict[tuple[int, int], dict[tuple[int, float], int]] = {}
    obs, _ = env.reset(seed=seed)
    for _ in range(int(steps)):
        s = int(obs)
        a = int(rng.integers(mdp.n_actions))
        obs, reward, terminated, truncated, _ = env.step(a)
        key = (int(obs), round(float(reward), 9))
        counts.setdefault((s, a), {}).setdefault(key, 0)
        counts[(s, a)][key] += 1
        if terminated or truncated:
            obs, _ = env.reset()
    statistic, dof, pairs = 0.0, 0, 0
    for (s, a), outcomes in counts.items():
        total = sum(outcomes.values())
        expected = {
            (int(k), round(float(mdp.rewards[s, a, k]), 9)): total * mdp.transitions[s, a, k]
            for k in np.flatnonzero(mdp.transitions[s, a] > 0)
        }
        if any(key not in expected for key in outcomes):
            return TableCheck(float("inf"), dof, 0.0, int(steps), pairs)
        if len(expected) < 2:
            continue
        observed_small = expected_small = 0.0
        cells = 0
        for key, e in expected.items():
            o = outcomes.get(key, 0)
            if e < min_expected:
                observed_small += o
                expected_small += e
            else:
                statistic += (o - e) ** 2 / e
                cells += 1
        if expected_small > 0:
            statistic += (observed_small - expected_small) ** 2 / expected_small
            cells += 1
        if cells >= 2:
            dof += cells - 1
            pairs += 1
    p_value = float(chi2.sf(statistic, dof)) if dof > 0 else 1.0
    return TableCheck(float(statistic), dof, p_value, int(steps), pairs)
