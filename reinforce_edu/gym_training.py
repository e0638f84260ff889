r"""Training on Gymnasium's toy-text environments, through the plain Gymnasium API.

Gymnasium's FrozenLake and CliffWalking publish their dynamics as a table,
``env.unwrapped.P[s][a] = [(probability, next_state, reward, terminated), ...]``.
:func:`~reinforce_edu.gymnasium_grid.from_gymnasium`
reads it into a :class:`~reinforce_edu.mdp.TabularMDP`, so a policy trained by
*sampling* the environment can be *scored exactly*, as on the book's own worlds.

Three ways to get the episodes of an update (``backend=``):

``"vector"``
    A ``gymnasium.vector.SyncVectorEnv`` of ``N`` copies, stepped in lockstep
    with one action per copy: the Gymnasium API, batched.
``"loop"``
    One ``gymnasium.make`` environment and a plain Python loop over episodes
    and steps: the reference.  Given the same seeds it produces exactly the
    same episodes as ``"vector"`` (tested).
``"table"``
    :func:`~reinforce_edu.sampling.rollout_batch` on the table read from ``P``: the
    same distribution of episodes, at numpy speed, without Gymnasium in the loop.

Gymnasium is an optional dependency (``pip install "reinforce-edu[gym]"``); it
is imported inside the functions that need it (:func:`~reinforce_edu.gymnasium_grid.require_gymnasium`),
and a clear ``ImportError`` says how to install it when it is missing.  The
grid itself (:class:`~reinforce_edu.gymnasium_grid.GymnasiumGrid`) lives in
:mod:`reinforce_edu.gymnasium_grid`.

Action order differs from the book's grids: FrozenLake is
``0 ← 1 ↓ 2 → 3 ↑``, CliffWalking ``0 ↑ 1 → 2 ↓ 3 ←``;
:class:`~reinforce_edu.gymnasium_grid.GymnasiumGrid` prints policies with the environment's own arrows.
CliffWalking's cliff is not terminal: stepping into it costs -100 and sends the
agent back to the start.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .gymnasium_grid import gymnasium_world, require_gymnasium
from .records import TrainingResult
from .sampling import sample_actions
from .trainer import TrainerConfig, make_config, train
from .trajectories import TrajectoryBatch
from .validation import check_choice

#: Ways :func:`train_gymnasium` can sample episodes.
BACKENDS = ("vector", "loop", "table")
#: The backend :func:`train_gymnasium` and the command line's ``--backend`` use when none is given: the table,
#: the fastest (and the command line's default before the two shared one constant).
DEFAULT_BACKEND = "table"


# ------------------------------------------------------------------ sampling
def _draw_actions(table: np.ndarray, states: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
    """Inverse-CDF action draws ``a ~ policy[s]`` for a vector of states and uniforms (:func:`sample_actions`)."""
    return sample_actions(np.cumsum(table[states], axis=-1), uniforms)


def _episode_randomness(rng: np.random.Generator, n: int, max_steps: int) -> tuple[list[int], np.ndarray]:
    """The seeds of ``n`` environment resets and the (n, max_steps) uniforms of the action draws."""
    seeds = [int(s) for s in rng.integers(0, 2**31 - 1, size=n)]
    return seeds, rng.random((n, max_steps))


def _padded_batch(episodes: list[tuple[list[int], list[int], list[float], bool]]) -> TrajectoryBatch:
    """Pack ``(states, actions, rewards, terminated)`` episodes into a :class:`TrajectoryBatch`."""
    n = len(episodes)
    horizon = max((len(actions) for _, actions, _, _ in episodes), default=0)
    states = np.zeros((n, horizon + 1), dtype=np.int64)
    actions = np.zeros((n, horizon), dtype=np.int64)
    rewards = np.zeros((n, horizon))
    mask = np.zeros((n, horizon), dtype=bool)
    for i, (s, a, r, _) in enumerate(episodes):
        length = len(a)
        states[i, : length + 1] = s
        states[i, length + 1:] = s[-1]  # a finished episode repeats its last state
        actions[i, :length] = a
        rewards[i, :length] = r
        mask[i, :length] = True
    terminated = np.array([t for *_, t in episodes], dtype=bool)
    return TrajectoryBatch(states, actions, rewards, mask, terminated, mask.sum(axis=1))


def rollout_gymnasium_loop(
    env, table: np.ndarray, n: int, rng: np.random.Generator, max_steps: int = 100,
) -> TrajectoryBatch:
    """``n`` episodes of a tabular policy on one Gymnasium environment, one after another (the reference).

    Episode ``i`` starts with ``env.reset(seed=seeds[i])`` and draws its
    action at step ``t`` from ``uniforms[i, t]`` (both drawn from ``rng``
    first), so :func:`rollout_gymnasium_vector` with the same ``rng`` state
    produces exactly the same episodes.  An episode ends when the environment
    says ``terminated`` or ``truncated``, or after ``max_steps`` steps.
    """
    seeds, uniforms = _episode_randomness(rng, n, max_steps)
    episodes = []
    for i in range(n):
        state, _ = env.reset(seed=seeds[i])
        states, actions, rewards = [int(state)], [], []
        terminated = False
        for t in range(max_steps):
            action = int(_draw_actions(table, np.array([state]), uniforms[i, t:t + 1])[0])  # a_t ~ pi(.|s_t)
            state, reward, terminated, truncated, _ = env.step(action)
            states.append(int(state))
            actions.append(action)
            rewards.append(float(reward))
            if terminated or truncated:
                break
        episodes.append((states, actions, rewards, bool(terminated)))
    return _padded_batch(episodes)


def rollout_gymnasium_vector(
    envs, table: np.ndarray, rng: np.random.Generator, max_steps: int = 100,
) -> TrajectoryBatch:
    """One episode in each copy of a ``gymnasium.vector`` environment, stepped in lockstep.

    ``envs.reset(seed=seeds)`` starts every copy; each step sends one action
    per copy (drawn by inverse CDF from ``table``).  A copy that has finished
    keeps being stepped (the vector environment auto-resets it) but its
    outputs are ignored, so each copy contributes exactly one episode.
    """
    n = int(envs.num_envs)
    seeds, uniforms = _episode_randomness(rng, n, max_steps)
    observations, _ = envs.reset(seed=seeds)
    states = np.zeros((n, max_steps + 1), dtype=np.int64)
    actions = np.zeros((n, max_steps), dtype=np.int64)
    rewards = np.zeros((n, max_steps))
    mask = np.zeros((n, max_steps), dtype=bool)
    states[:, 0] = observations
    live = np.ones(n, dtype=bool)
    ended_by_termination = np.zeros(n, dtype=bool)
    steps = 0
    for t in range(max_steps):
        action = _draw_actions(table, states[:, t], uniforms[:, t])  # a_t ~ pi(.|s_t), every copy at once
        observations, reward, terminated, truncated, _ = envs.step(action)
        terminated = np.asarray(terminated, dtype=bool)
        mask[:, t] = live
        actions[:, t] = np.where(live, action, 0)
        rewards[:, t] = np.where(live, reward, 0.0)
        states[:, t + 1] = np.where(live, observations, states[:, t])  # a finished copy keeps its last state
        ended_by_termination |= live & terminated
        live &= ~(terminated | np.asarray(truncated, dtype=bool))
        steps = t + 1
        if not live.any():
            break
    return TrajectoryBatch(
        states[:, : steps + 1], actions[:, :steps], rewards[:, :steps], mask[:, :steps],
        ended_by_termination, mask[:, :steps].sum(axis=1),
    )


def make_vector_env(env_id: str, num_envs: int, **make_kwargs: Any):
    """A ``gymnasium.vector.SyncVectorEnv`` of ``num_envs`` copies of ``env_id``."""
    gymnasium = require_gymnasium()
    from gymnasium.vector import SyncVectorEnv  # optional dependency: only this function needs it

    return SyncVectorEnv([lambda: gymnasium.make(env_id, **make_kwargs) for _ in range(int(num_envs))])


def train_gymnasium(
    env_id: str = "FrozenLake-v1",
    config: TrainerConfig | None = None,
    *,
    backend: str = DEFAULT_BACKEND,
    gamma: float = 1.0,
    make_kwargs: dict | None = None,
    **overrides: Any,
) -> TrainingResult:
    """Train with batched REINFORCE on a Gymnasium toy-text environment and score the result exactly.

    Parameters
    ----------
    env_id : str
        ``"FrozenLake-v1"`` (4x4, slippery by default) or ``"CliffWalking-v1"``.
    config : TrainerConfig, optional
        Trainer settings; keyword ``overrides`` replace fields.
    backend : {"vector", "loop", "table"}
        How episodes are sampled (see the module docstring); default :data:`DEFAULT_BACKEND`.
    gamma : float
        Discount of the exact score (the training discount is ``config.gamma``).
    make_kwargs : dict, optional
        Options for ``gymnasium.make``.

    Returns
    -------
    TrainingResult
        ``result.world`` is the :class:`~reinforce_edu.gymnasium_grid.GymnasiumGrid`;
        ``result.world.render(policy=result.policy)``
        prints the policy with the environment's arrows.
    """
    check_choice(backend, "backend", BACKENDS)
    make_kwargs = dict(make_kwargs or {})
    world = gymnasium_world(env_id, gamma=gamma, **make_kwargs)
    config = make_config(config, **overrides)
    if backend == "table":
        return train(world, config)
    if backend == "vector":
        envs = make_vector_env(env_id, config.episodes_per_update, **make_kwargs)

        def sampler(table: np.ndarray, n: int, rng: np.random.Generator) -> TrajectoryBatch:
            return rollout_gymnasium_vector(envs, table, rng, config.max_steps)
    else:
        env = world.make_env()

        def sampler(table: np.ndarray, n: int, rng: np.random.Generator) -> TrajectoryBatch:
            return rollout_gymnasium_loop(env, table, n, rng, config.max_steps)
    try:
        return train(world, config, sampler=sampler)
    finally:
        (envs if backend == "vector" else env).close()
