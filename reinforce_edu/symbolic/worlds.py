r"""Symbolic worlds, policies and trajectories: the exact twins of the float library.

:class:`SymbolicMDP` is the symbolic twin of
:class:`~reinforce_edu.mdp.TabularMDP`: ``transitions[s][a][s_next]`` is
:math:`P(s' \mid s, a)` as a SymPy expression, ``rewards[s][a][s_next]`` is
:math:`R(s, a, s')`.  :func:`tiny_world` is the default of every derivation: a
1 x 3 corridor ``S . G`` (start left, +5 on entering the right cell, step cost
-1) with the two actions right and left and a symbolic perpendicular slip: a
slipped move tries up or down and bumps, so the agent stays where it is.

:class:`SymbolicPolicy` is a policy table :math:`\pi(a \mid s)` of SymPy
expressions (:func:`symbolic_softmax_policy`, :func:`probability_policy`,
:func:`constant_policy`), and :class:`SymbolicTrajectory` a trajectory with
exact rewards; :func:`enumerate_symbolic_trajectories` lists every trajectory
of a tiny world with its exact probability :math:`P(\tau \mid \theta)`.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Mapping, Sequence

import numpy as np
import sympy as sp

from ..gridworld import ACTION_ARROWS, LEFT, RIGHT, GridWorld
from ..mdp import TabularMDP, as_mdp
from ..trajectories import Trajectory
from .identities import (
    _LATEX_NAMES,
    EPSILON,
    GAMMA,
    _action_latex,
    _rational,
    _state_latex,
    _symbol,
    is_zero,
    to_latex,
)

#: Refusal threshold of :func:`enumerate_symbolic_trajectories` (symbolic sums are slow past a few thousand terms).
SYMBOLIC_ENUMERATION_LIMIT = 5_000


# ------------------------------------------------------------------------ symbolic worlds
def _exact_distribution(row: Any) -> list:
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
        transitions = [[_exact_distribution(row) for row in rows] for rows in mdp.transitions]
        return cls(
            transitions, mdp.rewards.tolist(), mdp.gamma if gamma is None else gamma,
            _exact_distribution(mdp.initial), mdp.terminal.tolist(), mdp.state_names, mdp.action_names,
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


def _as_symbolic_mdp(world: Any) -> SymbolicMDP:
    if isinstance(world, SymbolicMDP):
        return world
    if isinstance(world, GridWorld):
        return SymbolicMDP.from_grid(world)
    return SymbolicMDP.from_mdp(as_mdp(world))


# ------------------------------------------------------------------------ symbolic policies
@dataclass(frozen=True, eq=False)
class SymbolicPolicy:
    r"""A policy table whose entries are SymPy expressions, and how to differentiate it.

    Attributes
    ----------
    table : sympy.ImmutableMatrix, shape (S, A)
        ``table[s, a]`` is :math:`\pi(a \mid s)`.  Rows of terminal states are
        uniform constants (never used).
    parameters : tuple of Symbol
        What a gradient is taken with respect to: the logits
        :math:`\theta_{s,a}` (softmax) or the free probabilities (probabilities).
    kind : {"softmax", "probabilities", "constant"}
    variables : tuple of Symbol
        The symbols the table is written in: :math:`e^{\theta_{s,a}}` (as
        positive symbols) for a softmax, the parameters themselves otherwise.
    cells : tuple of (int, int)
        ``cells[i] = (s, a)``: the state and action of parameter ``i``.
    """

    table: sp.ImmutableMatrix
    parameters: tuple
    kind: str
    variables: tuple
    cells: tuple = ()

    def log(self, state: int, action: int) -> sp.Expr:
        r""":math:`\log \pi(a \mid s)`."""
        return sp.log(self.table[state, action])

    def grad(self, expr: Any) -> sp.Matrix:
        r"""The column of :math:`\partial\,\mathrm{expr} / \partial \theta_i` over :attr:`parameters`.

        For a softmax the table is written in :math:`u = e^{\theta}`, and the
        chain rule gives :math:`\partial / \partial \theta = u\, \partial / \partial u`.
        """
        expr = sp.sympify(expr)
        if self.kind == "softmax":
            return sp.Matrix([u * sp.diff(expr, u) for u in self.variables])
        return sp.Matrix([sp.diff(expr, p) for p in self.variables])

    def display(self, expr: Any) -> Any:
        r"""``expr`` rewritten in the parameters (:math:`e^{\theta_{s,a}}` instead of the internal symbol)."""
        if self.kind != "softmax":
            return expr
        return sp.sympify(expr).xreplace({u: sp.exp(t) for u, t in zip(self.variables, self.parameters)})

    def point(self, values: Mapping | Sequence | float | None = None) -> dict:
        r"""A substitution for the internal variables from parameter values.

        ``values`` maps parameters to numbers, or is a sequence in the order of
        :attr:`parameters`, or a full (S, A) table (a logits table for a
        softmax, a probability table otherwise; only the parameters' cells are
        read), or one number for all; ``None`` means 0 (the uniform softmax).
        For a softmax :math:`u = e^{\theta}` exactly.
        """
        if values is None:
            values = 0
        if isinstance(values, Mapping):
            chosen = [values.get(p, 0) for p in self.parameters]
        elif isinstance(values, (int, float, sp.Basic, Fraction)) and not isinstance(values, sp.MatrixBase):
            chosen = [values] * len(self.parameters)
        else:
            array = np.asarray(values, dtype=object)
            if array.shape == tuple(self.table.shape) and self.cells:
                chosen = [array[s, a] for s, a in self.cells]
            else:
                chosen = list(array.ravel())
            if len(chosen) != len(self.parameters):
                raise ValueError(
                    f"need {len(self.parameters)} parameter values or an {tuple(self.table.shape)} table, "
                    f"got shape {array.shape}"
                )
        chosen = [_rational(v) for v in chosen]
        if self.kind == "softmax":
            return {u: sp.exp(v) for u, v in zip(self.variables, chosen)}
        return dict(zip(self.variables, chosen))

    def numeric(self, values: Mapping | Sequence | float | None = None) -> np.ndarray:
        """The policy as a float (S, A) array at the given parameter values."""
        point = self.point(values)
        return np.array(self.table.xreplace(point).evalf(), dtype=np.float64)

    def frozen(self, suffix: str = "bar") -> "SymbolicPolicy":
        r"""A copy written in fresh symbols :math:`\bar\theta` (for a sampling distribution held fixed)."""
        if self.kind == "constant":
            return self

        def bar(symbol):
            latex = _LATEX_NAMES.get(symbol, symbol.name)
            if r"\theta" in latex:
                latex = latex.replace(r"\theta", r"\bar\theta", 1)
            else:
                latex = latex.replace(r"\pi", r"\bar\pi", 1)
            return _symbol(symbol.name + suffix, latex, **symbol.assumptions0)

        variables = {v: bar(v) for v in self.variables}
        parameters = tuple(variables[p] if p in variables else bar(p) for p in self.parameters)
        return SymbolicPolicy(self.table.xreplace(variables), parameters, self.kind,
                              tuple(variables[v] for v in self.variables), self.cells)


def _policy_symbol_names(mdp: SymbolicMDP, s: int, a: int) -> tuple[str, str, str]:
    """The plain name and the LaTeX pieces of the state and action.

    The plain name is ``(0,0),→``: the state's and action's names, so that equal names mean equal symbols.
    """
    state, action = mdp.state_names[s], mdp.action_names[a]
    return f"{state},{action}", _state_latex(state), _action_latex(action)


def symbolic_softmax_policy(mdp: Any) -> SymbolicPolicy:
    r"""The tabular softmax policy :math:`\pi_\theta(a \mid s) = e^{\theta_{s,a}} / \sum_b e^{\theta_{s,b}}`.

    Equation ``eq-softmax`` of the book.

    With symbolic logits (the symbolic twin of :func:`reinforce_edu.policies.softmax_policy`).

    One logit per live state and action; terminal rows are uniform constants.
    """
    mdp = _as_symbolic_mdp(mdp)
    rows, parameters, variables, cells = [], [], [], []
    for s in range(mdp.n_states):
        if mdp.terminal[s]:
            rows.append([sp.Rational(1, mdp.n_actions)] * mdp.n_actions)
            continue
        exps = []
        for a in range(mdp.n_actions):
            index, state, action = _policy_symbol_names(mdp, s, a)
            theta = _symbol(f"theta_{{{index}}}", rf"\theta_{{{state},{action}}}", real=True)
            u = _symbol(f"exp_theta_{{{index}}}", rf"e^{{\theta_{{{state},{action}}}}}", positive=True)
            parameters.append(theta)
            variables.append(u)
            cells.append((s, a))
            exps.append(u)
        total = sp.Add(*exps)
        rows.append([u / total for u in exps])  # softmax(theta_s)_a
    return SymbolicPolicy(sp.ImmutableMatrix(rows), tuple(parameters), "softmax", tuple(variables), tuple(cells))


def probability_policy(mdp: Any) -> SymbolicPolicy:
    r"""A policy with one probability symbol :math:`\pi(a \mid s)` per live state and action but the last.

    The last action of each state gets :math:`1 - \sum_{b < A - 1} \pi(b \mid s)`,
    so every row sums to one identically.
    """
    mdp = _as_symbolic_mdp(mdp)
    rows, parameters, cells = [], [], []
    for s in range(mdp.n_states):
        if mdp.terminal[s]:
            rows.append([sp.Rational(1, mdp.n_actions)] * mdp.n_actions)
            continue
        row = []
        for a in range(mdp.n_actions - 1):
            index, state, action = _policy_symbol_names(mdp, s, a)
            name = f"pi({mdp.action_names[a]}|{mdp.state_names[s]})"
            p = _symbol(name, rf"\pi({action} \mid {state})", positive=True)
            parameters.append(p)
            cells.append((s, a))
            row.append(p)
        row.append(1 - sp.Add(*row))
        rows.append(row)
    return SymbolicPolicy(sp.ImmutableMatrix(rows), tuple(parameters), "probabilities", tuple(parameters), tuple(cells))


def constant_policy(mdp: Any, policy: Any) -> SymbolicPolicy:
    """An exact policy table from numbers (``0.25 -> 1/4``); it has no parameters.

    Float rows that sum to one up to rounding are repaired as in :meth:`SymbolicMDP.from_mdp`.
    """
    mdp = _as_symbolic_mdp(mdp)
    array = np.asarray(policy, dtype=object)
    if array.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"policy must have shape (S, A) = ({mdp.n_states}, {mdp.n_actions}), got {array.shape}")
    table = sp.ImmutableMatrix([_exact_distribution(row) if not mdp.terminal[s] else [_rational(x) for x in row]
                                for s, row in enumerate(array)])
    for s in mdp.live_states:
        if not is_zero(sum(table.row(s)) - 1):
            raise ValueError(
                f"each row of a policy must sum to 1, but row {s} ({mdp.state_names[s]}) sums to {sum(table.row(s))}"
            )
    return SymbolicPolicy(table, (), "constant", ())


def _as_policy(mdp: SymbolicMDP, policy: Any) -> SymbolicPolicy:
    if policy is None:
        return symbolic_softmax_policy(mdp)
    if isinstance(policy, SymbolicPolicy):
        if policy.table.shape != (mdp.n_states, mdp.n_actions):
            raise ValueError(
                f"the policy has shape {policy.table.shape}, the MDP needs ({mdp.n_states}, {mdp.n_actions})"
            )
        return policy
    if isinstance(policy, str):
        options = {"softmax": symbolic_softmax_policy, "probabilities": probability_policy}
        if policy not in options:
            raise ValueError(f"unknown policy kind {policy!r}; valid kinds are {sorted(options)} or a (S, A) table")
        return options[policy](mdp)
    return constant_policy(mdp, policy)


# ------------------------------------------------------------------------ trajectories
@dataclass(frozen=True)
class SymbolicTrajectory:
    """A trajectory with exact rewards: ``states`` (T + 1), ``actions`` (T), ``rewards`` (T, SymPy)."""

    states: tuple[int, ...]
    actions: tuple[int, ...]
    rewards: tuple
    terminated: bool

    @property
    def length(self) -> int:
        return len(self.actions)

    def returns(self, gamma: Any) -> list:
        r""":math:`G_t = r_t + \gamma G_{t+1}`, computed backward, exactly.

        Equation ``eq-returns-recursion`` of the book.
        """
        out, running = [], sp.Integer(0)
        for reward in reversed(self.rewards):
            running = reward + gamma * running  # G_t = r_t + gamma G_{t+1}
            out.append(running)
        return out[::-1]

    def total_return(self, gamma: Any) -> sp.Expr:
        """:math:`G_0` (0 for an empty trajectory)."""
        returns = self.returns(gamma)
        return sp.expand(returns[0]) if returns else sp.Integer(0)

    def to_trajectory(self):
        """The float :class:`~reinforce_edu.trajectories.Trajectory` (rewards must be numbers)."""
        return Trajectory(self.states, self.actions, tuple(float(r) for r in self.rewards),
                          terminated=self.terminated, truncated=not self.terminated)

    def describe(self, mdp: SymbolicMDP) -> str:
        parts = [f"{mdp.state_names[s]} {mdp.action_names[a]}" for s, a in zip(self.states, self.actions)]
        return " ".join(parts + [mdp.state_names[self.states[-1]]])


def _branches(mdp: SymbolicMDP, policy: SymbolicPolicy, state: int) -> list[tuple[int, int, sp.Expr, sp.Expr]]:
    return [
        (a, k, p, mdp.rewards[state][a][k])
        for a in range(mdp.n_actions) if policy.table[state, a] != 0
        for k, p in mdp.outcomes(state, a)
    ]


def count_symbolic_trajectories(mdp: Any, policy: Any = None, horizon: int = 2) -> int:
    """How many trajectories :func:`enumerate_symbolic_trajectories` would list (dynamic programme over time)."""
    mdp = _as_symbolic_mdp(mdp)
    policy = _as_policy(mdp, policy)
    branches = [[k for _, k, _, _ in _branches(mdp, policy, s)] if not mdp.terminal[s] else []
                for s in range(mdp.n_states)]
    alive = [1 if p != 0 else 0 for p in mdp.initial]
    finished = 0
    for _ in range(int(horizon)):
        new = [0] * mdp.n_states
        for s, count in enumerate(alive):
            if count and mdp.terminal[s]:
                finished += count
            elif count:
                for k in branches[s]:
                    new[k] += count
        alive = new
    return finished + sum(alive)


def enumerate_symbolic_trajectories(
    mdp: Any, policy: Any = None, horizon: int = 2, limit: int = SYMBOLIC_ENUMERATION_LIMIT,
) -> list[tuple[SymbolicTrajectory, sp.Expr]]:
    r"""Every trajectory of at most ``horizon`` steps with its exact probability :math:`P(\tau \mid \theta)`.

    Branches whose probability is not identically zero are followed (a
    symbolic slip keeps every slip branch).  Trajectories end on entering a
    terminal or after ``horizon`` actions, exactly as in
    :func:`reinforce_edu.trajectories.enumerate_trajectories`.

    Raises
    ------
    ValueError
        When more than ``limit`` trajectories would be listed.
    """
    mdp = _as_symbolic_mdp(mdp)
    policy = _as_policy(mdp, policy)
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 0:
        raise ValueError(f"horizon must be a non-negative integer, got {horizon!r}")
    count = count_symbolic_trajectories(mdp, policy, horizon)
    if count > limit:
        raise ValueError(
            f"a symbolic enumeration would list {count:,} trajectories, more than limit = {limit:,}; "
            "use a smaller horizon or world, or exact_policy_values (linear algebra) instead"
        )
    options = [_branches(mdp, policy, s) for s in range(mdp.n_states)]
    out: list[tuple[SymbolicTrajectory, sp.Expr]] = []

    def extend(states, actions, rewards, probability):
        state = states[-1]
        if mdp.terminal[state] or len(actions) == horizon:
            trajectory = SymbolicTrajectory(tuple(states), tuple(actions), tuple(rewards), bool(mdp.terminal[state]))
            out.append((trajectory, probability))
            return
        for a, k, p, r in options[state]:
            # P(tau) = rho_0(s_0) prod_t pi(a_t|s_t) P(s_{t+1}|s_t,a_t)
            extend(states + [k], actions + [a], rewards + [r], probability * policy.table[state, a] * p)

    for s0, rho in enumerate(mdp.initial):
        if rho != 0:
            extend([s0], [], [], rho)
    return out


def trajectory_probability_expr(
    mdp: Any, policy: Any, trajectory: SymbolicTrajectory | Any, factored: bool = False,
) -> sp.Expr:
    r""":math:`P(\tau \mid \theta) = \rho_0(s_0) \prod_t \pi_\theta(a_t \mid s_t) P(s_{t+1} \mid s_t, a_t)`, exactly.

    Equation ``eq-trajectory-probability`` of the book.

    Parameters
    ----------
    mdp : SymbolicMDP, GridWorld or TabularMDP
    policy : SymbolicPolicy, "softmax", "probabilities" or an (S, A) table
    trajectory : SymbolicTrajectory or Trajectory
        Only ``states`` and ``actions`` are used.
    factored : bool
        Keep the product unevaluated (one factor per term of the formula), for printing.

    A trajectory that continues past a terminal state has probability 0.
    """
    mdp = _as_symbolic_mdp(mdp)
    policy = _as_policy(mdp, policy)
    states, actions = tuple(trajectory.states), tuple(trajectory.actions)
    if len(states) != len(actions) + 1:
        raise ValueError(f"a trajectory has one more state than actions, got {len(states)} and {len(actions)}")
    factors = [mdp.initial[states[0]]]  # rho_0(s_0)
    for t, a in enumerate(actions):
        s, k = states[t], states[t + 1]
        if mdp.terminal[s]:
            return sp.Integer(0)
        factors += [policy.table[s, a], mdp.transitions[s][a][k]]  # pi(a_t|s_t) P(s_{t+1}|s_t,a_t)
    if factored:
        return sp.Mul(*[policy.display(f) for f in factors], evaluate=False)
    return sp.Mul(*factors)


def _probability_latex(mdp: SymbolicMDP, policy: SymbolicPolicy, trajectory: SymbolicTrajectory) -> str:
    """The factored probability of one trajectory, one bracket per step."""
    parts = [to_latex(mdp.initial[trajectory.states[0]])]
    for t, a in enumerate(trajectory.actions):
        s, k = trajectory.states[t], trajectory.states[t + 1]
        pi = to_latex(policy.display(policy.table[s, a]))
        parts.append(r"\left(" + pi + r"\right)\left(" + to_latex(mdp.transitions[s][a][k]) + r"\right)")
    return r" \cdot ".join(parts)



__all__ = [
    "SYMBOLIC_ENUMERATION_LIMIT", "SymbolicMDP", "SymbolicPolicy", "SymbolicTrajectory", "constant_policy",
    "count_symbolic_trajectories", "enumerate_symbolic_trajectories", "probability_policy", "symbolic_softmax_policy",
    "tiny_world", "trajectory_probability_expr",
]
