r"""Symbolic worlds: :class:`SymbolicMDP`, the exact twin of :class:`~reinforce_edu.mdp.TabularMDP`, and
:func:`tiny_world`, the default world of every derivation.

``transitions[s][a][s_next]`` is :math:`P(s' \mid s, a)` as a SymPy expression, ``rewards[s][a][s_next]`` is
:math:`R(s, a, s')`.  :func:`tiny_world` is a 1 x 3 corridor ``S . G`` (start left, +5 on entering the right cell,
step cost -1) with the two actions right and left and a symbolic perpendicular slip: a slipped move tries up or
down and bumps, so the agent stays where it is.  Policies are in :mod:`.policies`, trajectories in
:mod:`.trajectories`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import sympy as sp

from ..gridworld import ACTION_ARROWS, LEFT, RIGHT, GridWorld
from ..mdp import TabularMDP, as_mdp
from .identities import (
    EPSILON,
    GAMMA,
    _rational,
    is_zero,
)


# ------------------------------------------------------------------------ symbolic worlds
def exact_distribution(row: Any) -> list:
    """Exact rationals for a float probability row, repaired to sum to exactly 1.

    The largest entry absorbs the rounding.
    """
    values = [_rational(x) for x in row]
    total = sp.Add(*values)
    if total != 1 and abs(float(total) - 1.0) <= 1e-9:
        big = max(range(len(values)), key=lambda i: values[i])
        values[big] = 1 - (total - values[big])
    return values


def _sympify_cube(name: str, cube: Any, shape: tuple[int, int, int]) -> tuple:
    out = []
    try:
        if len(cube) != shape[0]:
            raise ValueError
        for s in range(shape[0]):
            if len(cube[s]) != shape[1]:
                raise ValueError
            out.append(tuple(tuple(_rational(cube[s][a][k]) for k in range(shape[2])) for a in range(shape[1])))
    except (ValueError, IndexError, TypeError):
        raise ValueError(f"{name} must be nested as [s][a][s_next] with shape {shape}") from None
    return tuple(out)


@dataclass(frozen=True, eq=False)
class SymbolicMDP:
    r"""A finite MDP whose entries are SymPy expressions (exact rationals or symbols).

    Parameters
    ----------
    transitions : nested sequence, shape (S, A, S)
        ``transitions[s][a][s_next]`` is :math:`P(s' \mid s, a)`.
    rewards : nested sequence, shape (S, A, S)
        ``rewards[s][a][s_next]`` is :math:`R(s, a, s')`.
    gamma : number or SymPy expression
        The discount factor (:data:`GAMMA` for a symbolic one).
    initial : sequence, shape (S,)
        :math:`\rho_0`.
    terminal : sequence of bool, shape (S,)
        Terminal states; they must be absorbing with zero reward.
    state_names, action_names : sequence of str
    name : str

    Raises
    ------
    ValueError
        When a row of ``transitions`` or ``initial`` does not sum to exactly 1
        (SymPy decides it), a numeric entry is negative, or a terminal is not
        absorbing with zero reward.
    """

    transitions: tuple
    rewards: tuple
    gamma: Any
    initial: tuple
    terminal: tuple
    state_names: tuple = ()
    action_names: tuple = ()
    name: str = "symbolic MDP"

    def __post_init__(self) -> None:
        terminal = tuple(bool(t) for t in self.terminal)
        n_states = len(terminal)
        if n_states == 0:
            raise ValueError("a SymbolicMDP needs at least one state")
        try:
            n_actions = len(self.transitions[0])
        except (TypeError, IndexError):
            raise ValueError("transitions must be nested as [s][a][s_next]") from None
        shape = (n_states, n_actions, n_states)
        transitions = _sympify_cube("transitions", self.transitions, shape)
        rewards = _sympify_cube("rewards", self.rewards, shape)
        initial = tuple(_rational(x) for x in self.initial)
        if len(initial) != n_states:
            raise ValueError(f"initial must have {n_states} entries, got {len(initial)}")
        gamma = _rational(self.gamma)
        if gamma.is_number and not (0 <= gamma <= 1):
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
        state_names = tuple(self.state_names) or tuple(f"s{i}" for i in range(n_states))
        action_names = tuple(self.action_names) or tuple(f"a{i}" for i in range(n_actions))
        if len(state_names) != n_states or len(action_names) != n_actions:
            raise ValueError(
                f"need {n_states} state names and {n_actions} action names, "
                f"got {len(state_names)} and {len(action_names)}"
            )
        for s in range(n_states):
            for a in range(n_actions):
                for k in range(n_states):
                    p = transitions[s][a][k]
                    if p.is_number and p < 0:
                        raise ValueError(
                            f"transition probabilities must be non-negative, but transitions[{s}][{a}][{k}] = {p}"
                        )
                total = sp.Add(*transitions[s][a])
                if not is_zero(total - 1):
                    raise ValueError(
                        f"each row transitions[s][a] must sum to exactly 1, "
                        f"but the row of state {state_names[s]} (index {s}), "
                        f"action {action_names[a]} (index {a}) sums to {sp.simplify(total)}"
                    )
                if terminal[s] and (transitions[s][a][s] != 1 or rewards[s][a][s] != 0):
                    raise ValueError(
                        f"a terminal state must be absorbing with zero reward, "
                        f"but terminal state {state_names[s]} (index {s}) "
                        f"under action {action_names[a]} has P(s|s,a) = {transitions[s][a][s]} "
                        f"and reward {rewards[s][a][s]}"
                    )
        if not is_zero(sp.Add(*initial) - 1):
            raise ValueError(f"initial must sum to exactly 1, got {sp.simplify(sp.Add(*initial))}")
        for name, value in (("transitions", transitions), ("rewards", rewards), ("initial", initial),
                            ("terminal", terminal), ("gamma", gamma), ("state_names", state_names),
                            ("action_names", action_names)):
            object.__setattr__(self, name, value)

    # ---------------------------------------------------------------- sizes
    @property
    def n_states(self) -> int:
        return len(self.terminal)

    @property
    def n_actions(self) -> int:
        return len(self.transitions[0])

    @property
    def live_states(self) -> tuple[int, ...]:
        """The non-terminal states, where the policy acts."""
        return tuple(s for s in range(self.n_states) if not self.terminal[s])

    @property
    def parameters(self) -> tuple[sp.Symbol, ...]:
        """The free symbols of the dynamics, rewards, start and discount (for example :data:`EPSILON`, :data:`GAMMA`).
        """
        symbols: set = set(self.gamma.free_symbols) | set(self.dynamics_parameters)
        for row in self.rewards:
            for entries in row:
                for entry in entries:
                    symbols |= entry.free_symbols
        return tuple(sorted(symbols, key=str))

    @property
    def dynamics_parameters(self) -> tuple[sp.Symbol, ...]:
        """The free symbols of :math:`P` and :math:`\\rho_0` alone."""
        symbols: set = set()
        for row in self.transitions:
            for entries in row:
                for entry in entries:
                    symbols |= entry.free_symbols
        for entry in self.initial:
            symbols |= entry.free_symbols
        return tuple(sorted(symbols, key=str))

    @property
    def is_deterministic(self) -> bool:
        """Every :math:`P(\\cdot \\mid s, a)` is exactly 0 or 1 (no slip)."""
        return all(p in (0, 1) for row in self.transitions for entries in row for p in entries)

    def outcomes(self, state: int, action: int) -> list[tuple[int, sp.Expr]]:
        """``(s_next, P(s_next | state, action))`` for every next state whose probability is not identically 0."""
        return [(k, p) for k, p in enumerate(self.transitions[state][action]) if p != 0]

    # ----------------------------------------------------------- conversions
    def subs(self, values: Mapping) -> "SymbolicMDP":
        """The same MDP with symbols replaced by ``values`` (for example ``{EPSILON: Rational(1, 5)}``)."""
        def sub(x):
            return sp.sympify(x).subs(values)
        return SymbolicMDP(
            tuple(tuple(tuple(sub(p) for p in e) for e in row) for row in self.transitions),
            tuple(tuple(tuple(sub(r) for r in e) for e in row) for row in self.rewards),
            sub(self.gamma), tuple(sub(x) for x in self.initial), self.terminal,
            self.state_names, self.action_names, self.name,
        )

    def to_mdp(self, values: Mapping | None = None) -> TabularMDP:
        """The floating-point :class:`~reinforce_edu.mdp.TabularMDP` (after substituting ``values``).

        Raises ``ValueError`` when a symbol is left without a value.
        """
        mdp = self.subs(values) if values else self
        if mdp.parameters:
            raise ValueError(
                f"give values for the symbols {[str(s) for s in mdp.parameters]} before converting to floats"
            )
        return TabularMDP(
            np.array([[[float(p) for p in e] for e in row] for row in mdp.transitions]),
            np.array([[[float(r) for r in e] for e in row] for row in mdp.rewards]),
            float(mdp.gamma), np.array([float(x) for x in mdp.initial]), np.array(mdp.terminal),
            state_names=mdp.state_names, action_names=mdp.action_names,
        )

    @classmethod
    def from_mdp(cls, mdp: TabularMDP, gamma: Any = None) -> "SymbolicMDP":
        """The exact twin of a float MDP: ``0.2`` becomes ``1/5`` (or the float's exact binary value).

        A float row that sums to one only up to rounding (``1 - 1e-16``) is
        made exact by giving its largest entry what the others leave; the
        twin then differs from the float MDP by at most the rounding.
        """
        mdp = as_mdp(mdp)
        transitions = [[exact_distribution(row) for row in rows] for rows in mdp.transitions]
        return cls(
            transitions, mdp.rewards.tolist(), mdp.gamma if gamma is None else gamma,
            exact_distribution(mdp.initial), mdp.terminal.tolist(), mdp.state_names, mdp.action_names,
            name="exact MDP",
        )

    @classmethod
    def from_grid(
        cls,
        world: GridWorld,
        slip: Any = None,
        gamma: Any = None,
        actions: Sequence[int] | None = None,
    ) -> "SymbolicMDP":
        r"""A grid world with a (possibly symbolic) slip probability and discount.

        Parameters
        ----------
        world : GridWorld
            Layout, terminal rewards, step cost and slip rule.
        slip : number or SymPy expression, optional
            Replaces ``world.slip`` (for example :data:`EPSILON` or
            ``Rational(1, 5)``).  The slip rule is the grid's:
            ``"perpendicular"`` tries each perpendicular direction with
            probability :math:`\epsilon / 2`, ``"veer_left"`` tries the quarter
            turn counter-clockwise with probability :math:`\epsilon`.
        gamma : number or SymPy expression, optional
            Replaces ``world.gamma``.
        actions : sequence of int, optional
            Keep only these actions (for example ``(RIGHT, LEFT)`` in a
            corridor); slips still use all four grid directions.

        The construction repeats :meth:`GridWorld.move_outcomes` and
        :meth:`GridWorld.to_mdp` with exact arithmetic; the tests check that it
        reproduces ``world.to_mdp()`` for numeric slips.
        """
        slip = _rational(world.slip if slip is None else slip)
        gamma = _rational(world.gamma if gamma is None else gamma)
        actions = tuple(range(4)) if actions is None else tuple(int(a) for a in actions)
        if not actions or any(a not in range(4) for a in actions):
            raise ValueError(f"actions must be a non-empty subset of 0-3 (→, ↑, ←, ↓), got {actions}")
        n = world.n_states
        zero = sp.Integer(0)
        transitions = [[[zero] * n for _ in actions] for _ in range(n)]
        rewards = [[[zero] * n for _ in actions] for _ in range(n)]
        terminal = [False] * n
        for s, cell in enumerate(world.cells):
            if world.is_terminal(cell):
                terminal[s] = True
                for j in range(len(actions)):
                    transitions[s][j][s] = sp.Integer(1)
                continue
            for j, action in enumerate(actions):
                if world.slip_rule == "perpendicular":
                    attempts = [(action, 1 - slip), ((action + 1) % 4, slip / 2), ((action + 3) % 4, slip / 2)]
                else:  # veer_left
                    attempts = [(action, 1 - slip), ((action + 1) % 4, slip)]
                for attempted, probability in attempts:
                    if probability == 0:
                        continue
                    landing = world.intended_next_cell(cell, attempted)
                    k = world.state_index(landing)
                    transitions[s][j][k] = transitions[s][j][k] + probability
                    rewards[s][j][k] = _rational(world.reward(cell, landing))
        initial = [zero] * n
        initial[world.state_index(world.start)] = sp.Integer(1)
        return cls(
            transitions, rewards, gamma, initial, terminal,
            state_names=tuple(f"({x},{y})" for x, y in world.cells),
            action_names=tuple(ACTION_ARROWS[a] for a in actions),
            name=world.name,
        )


def tiny_world(
    slip: Any = EPSILON, gamma: Any = GAMMA, length: int = 3, goal_reward: float = 5, step_cost: float = -1,
) -> SymbolicMDP:
    r"""The default world of the derivations: a 1 x ``length`` corridor ``S . G`` with actions → and ←.

    Start on the left; entering the right cell pays ``goal_reward`` and ends
    the episode; every other move pays ``step_cost``.  With probability
    ``slip`` a move slips perpendicular (up or down), bumps into the wall and
    leaves the agent where it is.  ``slip`` and ``gamma`` default to the
    symbols :data:`EPSILON` and :data:`GAMMA`; pass numbers (``0``,
    ``Rational(1, 5)``, ``1``) for an exact numeric world.
    """
    if length < 2:
        raise ValueError(f"a corridor needs length >= 2, got {length}")
    layout = ("S" + "." * (length - 2) + "G",)
    world = GridWorld(layout, {"G": float(goal_reward)}, step_cost=float(step_cost), name=f"corridor 1x{length}")
    return SymbolicMDP.from_grid(world, slip=slip, gamma=gamma, actions=(RIGHT, LEFT))


def as_symbolic_mdp(world: Any) -> SymbolicMDP:
    if isinstance(world, SymbolicMDP):
        return world
    if isinstance(world, GridWorld):
        return SymbolicMDP.from_grid(world)
    return SymbolicMDP.from_mdp(as_mdp(world))


__all__ = ["SymbolicMDP", "tiny_world"]
