r"""Training on Gymnasium's toy-text environments, through the plain Gymnasium API.

Gymnasium's FrozenLake and CliffWalking publish their dynamics as a table,
``env.unwrapped.P[s][a] = [(probability, next_state, reward, terminated), ...]``.
:meth:`TabularMDP.from_gymnasium <reinforce_edu.mdp.TabularMDP.from_gymnasium>`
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
    :func:`~reinforce_edu.envs.rollout_batch` on the table read from ``P``: the
    same distribution of episodes, at numpy speed, without Gymnasium in the loop.

Gymnasium is an optional dependency (``pip install "reinforce-edu[gym]"``); it
is imported inside the functions here, and a clear ``ImportError`` says how to
install it when it is missing.

Action order differs from the book's grids: FrozenLake is
``0 ← 1 ↓ 2 → 3 ↑``, CliffWalking ``0 ↑ 1 → 2 ↓ 3 ←``;
:class:`GymnasiumGrid` prints policies with the environment's own arrows.
CliffWalking's cliff is not terminal: stepping into it costs -100 and sends the
agent back to the start.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .envs import TrajectoryBatch
from .mdp import TabularMDP

#: The arrows of each environment's actions, in its action order.
GYMNASIUM_ACTION_ARROWS = {
    "FrozenLake-v1": ("←", "↓", "→", "↑"),
    "CliffWalking-v1": ("↑", "→", "↓", "←"),
}

#: Ways :func:`train_gymnasium` can sample episodes.
BACKENDS = ("vector", "loop", "table")


def require_gymnasium():
    """Import and return ``gymnasium``, or raise an ``ImportError`` that says how to install it."""
    try:
        import gymnasium
    except ImportError:
        raise ImportError(
            "this needs the optional dependency gymnasium; install it with "
            "pip install 'reinforce-edu[gym]' (or pip install gymnasium)"
        ) from None
    return gymnasium


def _check_env_id(env_id: str) -> str:
    if env_id not in GYMNASIUM_ACTION_ARROWS:
        raise ValueError(f"unknown Gymnasium environment {env_id!r}; supported are {sorted(GYMNASIUM_ACTION_ARROWS)}")
    return env_id


@dataclass(frozen=True)
class GymnasiumGrid:
    """A Gymnasium grid environment read into the book's terms: its MDP, its cells, its arrows.

    Behaves like a :class:`~reinforce_edu.gridworld.GridWorld` where the
    trainers need it: ``to_mdp()``, ``cells`` (``(x, y)`` with ``y`` up, for the
    :class:`~reinforce_edu.policy_models.PolicyNetwork` encoding) and
    ``render(policy=...)``.

    Attributes
    ----------
    env_id : str
        ``"FrozenLake-v1"`` or ``"CliffWalking-v1"``.
    mdp : TabularMDP
        From ``env.unwrapped.P`` via :meth:`TabularMDP.from_gymnasium`.
    shape : (int, int)
        ``(rows, columns)``; state ``s`` is row ``s // columns`` (row 0 on top), column ``s % columns``.
    labels : tuple of str
        A letter per state: ``S`` start, ``H`` hole, ``G`` goal, ``C`` cliff, ``.`` otherwise.
    make_kwargs : dict
        Keyword arguments of ``gymnasium.make`` (e.g. ``is_slippery``).
    """

    env_id: str
    mdp: TabularMDP
    shape: tuple[int, int]
    labels: tuple[str, ...]
    make_kwargs: dict = field(default_factory=dict)

    def to_mdp(self) -> TabularMDP:
        return self.mdp

    @property
    def name(self) -> str:
        return self.env_id

    @property
    def gamma(self) -> float:
        return self.mdp.gamma

    @property
    def action_arrows(self) -> tuple[str, ...]:
        return GYMNASIUM_ACTION_ARROWS[self.env_id]

    @property
    def cells(self) -> tuple[tuple[int, int], ...]:
        """``(x, y)`` of each state, ``(0, 0)`` bottom-left as in the book."""
        rows, columns = self.shape
        return tuple((s % columns, rows - 1 - s // columns) for s in range(rows * columns))

    def make_env(self, **kwargs: Any):
        """A fresh ``gymnasium.make`` environment (the same id and options)."""
        gymnasium = require_gymnasium()
        return gymnasium.make(self.env_id, **{**self.make_kwargs, **kwargs})

    def render(self, policy: Any = None, values: Any = None) -> str:
        """The grid as text, top row first; with ``policy`` (S, A) each open cell shows its most probable action."""
        rows, columns = self.shape
        lines = []
        for row in range(rows):
            texts = []
            for column in range(columns):
                s = row * columns + column
                label = self.labels[s]
                if label in ("H", "G", "C") or self.mdp.terminal[s]:
                    text = label
                else:
                    parts = []
                    if policy is not None:
                        parts.append(self.action_arrows[int(np.argmax(np.asarray(policy)[s]))])
                    if values is not None:
                        parts.append(f"{float(np.asarray(values)[s]):.2f}")
                    text = " ".join(parts) or label
                texts.append(text)
            lines.append(texts)
        width = max(len(t) for row in lines for t in row)
        return "\n".join(" ".join(t.center(width) for t in row) for row in lines)

    def __str__(self) -> str:
        return self.render()


def gymnasium_world(env_id: str = "FrozenLake-v1", gamma: float = 1.0, **make_kwargs: Any) -> GymnasiumGrid:
    """Read a Gymnasium toy-text grid (FrozenLake-v1, CliffWalking-v1) into a :class:`GymnasiumGrid`.

    Parameters
    ----------
    env_id : str
    gamma : float
        Discount of the MDP used for exact scoring (1: the undiscounted return,
        FrozenLake's success probability).
    **make_kwargs
        Passed to ``gymnasium.make`` (e.g. ``is_slippery=False``, ``map_name="8x8"``).
    """
    _check_env_id(env_id)
    gymnasium = require_gymnasium()
    env = gymnasium.make(env_id, **make_kwargs)
    unwrapped = env.unwrapped
    mdp = TabularMDP.from_gymnasium(env, gamma=gamma)
    if env_id == "FrozenLake-v1":
        shape = (int(unwrapped.nrow), int(unwrapped.ncol))
        labels = tuple("." if c == "F" else c for c in (b.decode() for b in np.asarray(unwrapped.desc).reshape(-1)))
    else:
        shape = tuple(int(n) for n in unwrapped.shape)
        cliff = np.asarray(unwrapped._cliff).reshape(-1)
        labels_list = ["C" if c else "." for c in cliff]
        labels_list[int(unwrapped.start_state_index)] = "S"
        labels_list[int(np.flatnonzero(mdp.terminal)[0])] = "G"
        labels = tuple(labels_list)
    env.close()
    return GymnasiumGrid(env_id, mdp, shape, labels, dict(make_kwargs))


# ------------------------------------------------------------------ sampling
def _draw_actions(table: np.ndarray, states: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
    """Inverse-CDF action draws ``a ~ policy[s]`` for a vector of states and uniforms."""
    cdf = np.cumsum(table[states], axis=-1)
    return np.minimum((cdf <= uniforms[..., None]).sum(axis=-1), table.shape[1] - 1)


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


def rollout_gymnasium_loop(env, table: np.ndarray, n: int, rng: np.random.Generator, max_steps: int = 100) -> TrajectoryBatch:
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


def rollout_gymnasium_vector(envs, table: np.ndarray, rng: np.random.Generator, max_steps: int = 100) -> TrajectoryBatch:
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
    from gymnasium.vector import SyncVectorEnv

    return SyncVectorEnv([lambda: gymnasium.make(env_id, **make_kwargs) for _ in range(int(num_envs))])


def train_gymnasium(
    env_id: str = "FrozenLake-v1",
    config: Any = None,
    *,
    backend: str = "vector",
    gamma: float = 1.0,
    make_kwargs: dict | None = None,
    **overrides: Any,
):
    """Train with batched REINFORCE on a Gymnasium toy-text environment and score the result exactly.

    Parameters
    ----------
    env_id : str
        ``"FrozenLake-v1"`` (4x4, slippery by default) or ``"CliffWalking-v1"``.
    config : TrainerConfig, optional
        Trainer settings; keyword ``overrides`` replace fields.
    backend : {"vector", "loop", "table"}
        How episodes are sampled (see the module docstring).
    gamma : float
        Discount of the exact score (the training discount is ``config.gamma``).
    make_kwargs : dict, optional
        Options for ``gymnasium.make``.

    Returns
    -------
    TrainingResult
        ``result.world`` is the :class:`GymnasiumGrid`; ``result.world.render(policy=result.table)``
        prints the policy with the environment's arrows.
    """
    from .trainer import make_config, train

    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid backends are {BACKENDS}")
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
