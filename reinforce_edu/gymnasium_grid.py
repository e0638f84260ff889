r"""Gymnasium's toy-text grids (FrozenLake, CliffWalking) read into the book's terms.

Gymnasium's FrozenLake and CliffWalking publish their dynamics as a table,
``env.unwrapped.P[s][a] = [(probability, next_state, reward, terminated), ...]``.
:func:`from_gymnasium` reads it into a :class:`~reinforce_edu.mdp.TabularMDP`, and :func:`gymnasium_world`
into a :class:`GymnasiumGrid`: its MDP, its cells and its arrows, so a policy trained by sampling the
environment can be scored exactly, as on the book's own worlds.

Gymnasium is an optional dependency (``pip install "reinforce-edu[gym]"``): :func:`require_gymnasium`
imports it when a function needs it, and raises an ``ImportError`` that says how to install it.

Action order differs from the book's grids: FrozenLake is ``0 ← 1 ↓ 2 → 3 ↑``, CliffWalking
``0 ↑ 1 → 2 ↓ 3 ←`` (:data:`GYMNASIUM_ACTION_ARROWS`); :class:`GymnasiumGrid` prints policies with
the environment's own arrows.  CliffWalking's cliff is not terminal: stepping into it costs -100 and
sends the agent back to the start.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .extras import require
from .gridworld import grid_text
from .mdp import TabularMDP
from .validation import check_choice

#: The arrows of each environment's actions, in its action order.
GYMNASIUM_ACTION_ARROWS = {
    "FrozenLake-v1": ("←", "↓", "→", "↑"),
    "CliffWalking-v1": ("↑", "→", "↓", "←"),
}

#: Gymnasium toy-text environments the trainers and the command line accept by name.
GYMNASIUM_WORLDS = ("FrozenLake-v1", "CliffWalking-v1")


def require_gymnasium():
    """Import and return ``gymnasium``, or raise an ``ImportError`` that says how to install it."""
    return require("gymnasium", "gym")  # optional dependency: only the Gymnasium worlds need it


def from_gymnasium(env: Any, gamma: float = 1.0, initial: Any = None) -> TabularMDP:
    """Read a Gymnasium toy-text environment's transition table ``env.unwrapped.P``.

    ``P[s][a]`` is a list of ``(probability, next_state, reward, terminated)``
    tuples (FrozenLake, CliffWalking, Taxi).  Outcomes that repeat the same
    next state are merged (their probabilities added; their rewards must
    agree, or the probability-weighted mean is used when they differ).  A
    state reached by a transition flagged ``terminated`` is made terminal:
    absorbing, with zero reward, whatever its own row says.

    Parameters
    ----------
    env : gymnasium.Env
        An environment whose ``unwrapped`` has a ``P`` table.
    gamma : float
        Discount factor of the resulting MDP.
    initial : array_like, optional
        Start distribution; defaults to ``env.unwrapped.initial_state_distrib``.

    Examples
    --------
    The deterministic FrozenLake 4x4: holes and the goal are terminal, and the goal pays +1:

    >>> env = require_gymnasium().make("FrozenLake-v1", is_slippery=False)
    >>> mdp = from_gymnasium(env)
    >>> mdp.n_states, np.flatnonzero(mdp.terminal).tolist(), float(mdp.rewards[14, 2, 15])
    (16, [5, 7, 11, 12, 15], 1.0)
    """
    unwrapped = getattr(env, "unwrapped", env)
    table = getattr(unwrapped, "P", None)
    if table is None:
        raise TypeError(
            f"{type(unwrapped).__name__} has no transition table 'P'; from_gymnasium reads toy-text "
            "environments such as FrozenLake-v1 and CliffWalking-v1"
        )
    n_states = int(unwrapped.observation_space.n)
    n_actions = int(unwrapped.action_space.n)
    transitions = np.zeros((n_states, n_actions, n_states))
    reward_mass = np.zeros((n_states, n_actions, n_states))
    terminal = np.zeros(n_states, dtype=bool)
    for s in range(n_states):
        for a in range(n_actions):
            for probability, next_state, reward, terminated in table[s][a]:
                transitions[s, a, next_state] += probability
                reward_mass[s, a, next_state] += probability * reward
                if terminated:
                    terminal[next_state] = True
    with np.errstate(invalid="ignore", divide="ignore"):
        rewards = np.where(transitions > 0, reward_mass / np.where(transitions > 0, transitions, 1.0), 0.0)
    for s in np.flatnonzero(terminal):
        transitions[s] = 0.0
        transitions[s, :, s] = 1.0
        rewards[s] = 0.0
    if initial is None:
        initial = getattr(unwrapped, "initial_state_distrib", None)
        if initial is None:
            raise ValueError(
                f"{type(unwrapped).__name__} has no initial_state_distrib; pass initial= (shape ({n_states},))"
            )
    initial = np.asarray(initial, dtype=np.float64)
    if initial.sum() > 0:
        initial = initial / initial.sum()
    return TabularMDP(transitions, rewards, gamma, initial, terminal)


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
        From ``env.unwrapped.P`` via :func:`from_gymnasium`.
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
        return grid_text(lines)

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
    check_choice(env_id, "Gymnasium environment", sorted(GYMNASIUM_ACTION_ARROWS))
    gymnasium = require_gymnasium()
    env = gymnasium.make(env_id, **make_kwargs)
    unwrapped = env.unwrapped
    mdp = from_gymnasium(env, gamma=gamma)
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
