r"""Gymnasium's toy-text grids (FrozenLake, CliffWalking) read into the book's terms.

Gymnasium's FrozenLake and CliffWalking publish their dynamics as a table,
``env.unwrapped.P[s][a] = [(probability, next_state, reward, terminated), ...]``.
:func:`gymnasium_world` reads it, through
:meth:`TabularMDP.from_gymnasium <reinforce_edu.mdp.TabularMDP.from_gymnasium>`, into a
:class:`GymnasiumGrid`: its :class:`~reinforce_edu.mdp.TabularMDP`, its cells and its arrows, so a
policy trained by sampling the environment can be scored exactly, as on the book's own worlds.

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
