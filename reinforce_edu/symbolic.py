r"""Verified derivations: the book's identities checked by SymPy on tiny worlds.

Every identity the book leans on is checked here by a computer algebra system,
on worlds small enough to write every trajectory down.  Each check returns a
:class:`Derivation`: the two sides as SymPy expressions, a boolean ``holds``
that SymPy proved (the difference simplifies to exactly zero, or, for a claim
that two things *differ*, an exact point where they differ), and a few lines
of LaTeX (``.latex()``) or plain text (``str()``) that the book prints.

Symbols
-------
``theta_{s,a}``
    The logit :math:`\theta_{s,a}` of a softmax policy,
    :math:`\pi_\theta(a \mid s) = e^{\theta_{s,a}} / \sum_b e^{\theta_{s,b}}`
    (:func:`softmax_policy`).  Internally the positive symbol
    :math:`e^{\theta_{s,a}}` is used, so that every probability is a rational
    function and "simplifies to zero" is decided by polynomial arithmetic; a
    derivative with respect to :math:`\theta_{s,a}` is
    :math:`e^{\theta_{s,a}}\,\partial / \partial e^{\theta_{s,a}}` (the chain
    rule, exact).
``pi(a|s)``
    One probability symbol per state and action (:func:`probability_policy`);
    the last action of each state takes what is left,
    :math:`1 - \sum_{b < A-1} \pi(b \mid s)`.
:data:`EPSILON`
    A symbolic slip probability :math:`\epsilon` of a grid world
    (:meth:`SymbolicMDP.from_grid`).
:data:`GAMMA`
    A symbolic discount factor :math:`\gamma`.

The worlds
----------
:class:`SymbolicMDP` is the symbolic twin of
:class:`~reinforce_edu.mdp.TabularMDP`: ``transitions[s][a][s_next]`` is
:math:`P(s' \mid s, a)` as a SymPy expression, ``rewards[s][a][s_next]`` is
:math:`R(s, a, s')`.  :func:`tiny_world` is the default of every derivation: a
1 x 3 corridor ``S . G`` (start left, +5 on entering the right cell, step cost
-1) with the two actions right and left and a symbolic perpendicular slip: a
slipped move tries up or down and bumps, so the agent stays where it is.

The derivations (chapters 10, 12, 13, 14)
-----------------------------------------
============================================  =============================================================================================================================
function                                      identity
============================================  =============================================================================================================================
:func:`sum_of_trajectory_probabilities`       :math:`\sum_\tau P(\tau \mid \theta) = 1` (truncated at a horizon)
:func:`deterministic_trajectory_probability`  :math:`P(\tau \mid \theta) = \prod_t \pi_\theta(a_t \mid s_t)` without slip
:func:`log_derivative_trick`                  :math:`\nabla \sum_\tau P R = \sum_\tau P R \nabla \log P`, no dynamics in :math:`\nabla \log P`
:func:`softmax_log_derivative`                :math:`\partial \log \mathrm{softmax}(z)_a / \partial z_b = [a = b] - \mathrm{softmax}(z)_b`
:func:`softmax_loss_gradient`                 :math:`\nabla_z (-G \log \pi(a \mid s)) = G(\pi - \mathrm{onehot}(a))`
:func:`reward_to_go`                          :math:`\mathbb{E}[\sum_t G_0 \nabla \log \pi_t] = \mathbb{E}[\sum_t \gamma^t G_t \nabla \log \pi_t] = \nabla \mathbb{E}[G_0]`
:func:`baseline_has_zero_mean`                :math:`\mathbb{E}[\sum_t b(s_t) \nabla \log \pi(a_t \mid s_t)] = 0`
:func:`missing_discount_weight`               the notes' loop (no :math:`\gamma^t`) is exact at :math:`\gamma = 1` only
:func:`figure1_discount_gap`                  the size of that gap on the Figure 1 world (numbers)
:func:`surrogate_gradient`                    fixed-sample gradient of the notes' :math:`J` is :math:`\nabla \mathbb{E}[G_0]`, its total gradient is not
:func:`bellman_check`                         exact rational Bellman values equal the floating-point solvers
============================================  =============================================================================================================================

Everything is kept small (horizons 2-3, two actions) so that each check runs
in well under a second; the Figure 1 world is handled by exact linear algebra,
never by enumeration.

In the book::

    from IPython.display import Math
    from reinforce_edu import symbolic

    derivation = symbolic.log_derivative_trick()   # tiny world, symbolic slip, softmax policy
    print(derivation)                              # title, claim, what was checked
    Math(derivation.latex())                       # the derivation, ending in a check mark
    derivation.holds                               # True: SymPy proved the identity
"""

from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import sympy as sp

try:
    from sympy.matrices.exceptions import NonInvertibleMatrixError
except ImportError:  # pragma: no cover - older SymPy
    NonInvertibleMatrixError = ValueError

from .gridworld import ACTION_ARROWS, LEFT, RIGHT, GridWorld, figure1_world
from .mdp import TabularMDP, as_mdp

#: A symbolic slip probability :math:`\epsilon` (see :meth:`SymbolicMDP.from_grid`).
EPSILON = sp.Symbol("epsilon", positive=True)
#: A symbolic discount factor :math:`\gamma`.
GAMMA = sp.Symbol("gamma", positive=True)

#: LaTeX of the symbols this module creates (SymPy's own rendering of ``theta_{0,1}`` drops the backslash).
_LATEX_NAMES: dict[sp.Symbol, str] = {EPSILON: r"\epsilon", GAMMA: r"\gamma"}

_ARROW_LATEX = {"→": r"\rightarrow", "↑": r"\uparrow", "←": r"\leftarrow", "↓": r"\downarrow"}

#: Refusal threshold of :func:`enumerate_symbolic_trajectories` (symbolic sums are slow past a few thousand terms).
SYMBOLIC_ENUMERATION_LIMIT = 5_000


def _symbol(name: str, latex: str, **assumptions) -> sp.Symbol:
    symbol = sp.Symbol(name, **assumptions)
    _LATEX_NAMES[symbol] = latex
    return symbol


def to_latex(expr: Any) -> str:
    """LaTeX of a SymPy expression with this module's symbol names (``\\theta_{s,a}``, ``\\pi(a \\mid s)``)."""
    return sp.latex(expr, symbol_names=_LATEX_NAMES)


def _action_latex(name: str) -> str:
    return _ARROW_LATEX.get(name, r"\mathrm{" + name + "}")


def _state_latex(name: str) -> str:
    return name if name.startswith("(") else r"\mathrm{" + name + "}"


def _rational(value: Any) -> sp.Expr:
    """An exact SymPy number: ``0.2 -> 1/5`` when a small denominator reproduces the float exactly, else the float's exact binary value."""
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, Fraction):
        return sp.Rational(value.numerator, value.denominator)
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"expected a number, got the boolean {value!r}")
    if isinstance(value, (int, np.integer)):
        return sp.Integer(int(value))
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"expected a number or a SymPy expression, got {type(value).__name__}: {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"an exact number must be finite, got {x}")
    nice = Fraction(x).limit_denominator(10**6)
    exact = nice if float(nice) == x else Fraction(x)
    return sp.Rational(exact.numerator, exact.denominator)


# ------------------------------------------------------------------- deciding identities
def _random_point(symbols: Iterable[sp.Symbol], rng: random.Random) -> dict:
    """Exact rational values in (0, 1) for every symbol (slips, discounts, probabilities and exp-logits alike)."""
    return {s: sp.Rational(rng.randint(1, 97), 101) for s in symbols}


def _definitely_nonzero(expr: sp.Expr, tries: int = 2) -> bool:
    """True when ``expr`` evaluates, at an exact random point, to a number that is certainly not zero."""
    expr = sp.sympify(expr)
    rng = random.Random(20240601)  # a fixed point: the decision is deterministic
    for _ in range(tries):
        value = expr.xreplace(_random_point(sorted(expr.free_symbols, key=str), rng))
        try:
            number = sp.N(value, 40)
        except (TypeError, ValueError, ZeroDivisionError):
            continue
        if number.is_real and number.is_finite and abs(number) > 1e-25:
            return True
    return False


def is_zero(expr: Any) -> bool:
    """Decide, exactly, that a SymPy expression is identically zero.

    First a quick disproof (an exact random point where it is not zero); then
    the proof: the numerator over a common denominator expands to 0, or
    ``cancel`` of the rational function, or ``simplify`` gives 0.  Returns
    True only when SymPy reduced it to the number 0.
    """
    expr = sp.sympify(expr)
    if expr == 0:
        return True
    if _definitely_nonzero(expr):
        return False
    for reduce in (lambda e: sp.expand(sp.fraction(sp.together(e))[0]), lambda e: sp.cancel(sp.together(e)), sp.simplify):
        if reduce(expr) == 0:
            return True
    return False


def _all_zero(exprs: Iterable[Any]) -> bool:
    return all(is_zero(e) for e in exprs)


def _entries(x: Any) -> list:
    if isinstance(x, sp.MatrixBase):
        return list(x)
    if isinstance(x, (list, tuple)):
        return [e for item in x for e in _entries(item)]
    return [x]


# ------------------------------------------------------------------------ the result record
@dataclass(frozen=True)
class Derivation:
    r"""A checked identity: both sides, whether it holds, and a short derivation to print.

    Attributes
    ----------
    title : str
        What is being shown, in words.
    claim : str
        The identity in LaTeX (without ``$``).
    lhs, rhs : sympy expression or Matrix
        The two sides as computed (a gradient is a column Matrix).
    holds : bool
        True when SymPy proved the claim: ``lhs - rhs`` simplified to exactly
        zero (for a claim that two sides *differ*, an exact point where they
        differ was found as well -- see ``notes``).
    steps : tuple of str
        LaTeX lines of an ``aligned`` environment (each with one ``&``).
    notes : tuple of str
        Plain-text remarks (what was checked, counts, numbers).
    details : dict
        Intermediate expressions and numbers, for the book and the tests.
    """

    title: str
    claim: str
    lhs: Any
    rhs: Any
    holds: bool
    steps: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    details: Mapping[str, Any] = field(default_factory=dict)

    def latex(self) -> str:
        """The derivation as one LaTeX ``aligned`` block (give it to ``IPython.display.Math``)."""
        mark = r"\quad\checkmark" if self.holds else r"\quad\text{(does not hold)}"
        lines = list(self.steps) or [self.claim.replace("=", "&=", 1)]
        lines[-1] = lines[-1] + mark
        return "\\begin{aligned}\n" + " \\\\\n".join(lines) + "\n\\end{aligned}"

    def _repr_latex_(self) -> str:
        return "$$" + self.latex() + "$$"

    def markdown(self) -> str:
        """A bold title, the notes as a list, and the derivation as display math (``$$ ... $$``)."""
        items = "".join(f"- {note}\n" for note in self.notes)
        return f"**{self.title}** ({'holds' if self.holds else 'does not hold'})\n\n{items}\n$$\n{self.latex()}\n$$\n"

    def __str__(self) -> str:
        lines = [f"{self.title}: {'holds' if self.holds else 'DOES NOT HOLD'}", f"  claim: {self.claim}"]
        lines += [f"  - {note}" for note in self.notes]
        return "\n".join(lines)


def _line(left: str, right: str, comment: str | None = None, math: str | None = None) -> str:
    """One ``aligned`` row ``left &= right``, with an optional text ``comment`` or ``math`` remark after ``&&``."""
    remark = rf" && \text{{{comment}}}" if comment else (f" && {math}" if math else "")
    return f"{left} &= {right}" + remark


def _short(expr: Any, max_chars: int = 160) -> str:
    """LaTeX of ``expr``, or a placeholder naming its size when it is too long for a page."""
    text = to_latex(expr)
    if len(text) <= max_chars:
        return text
    terms = len(sp.Add.make_args(sp.sympify(expr))) if not isinstance(expr, sp.MatrixBase) else len(expr)
    return r"\underbrace{\cdots}_{\text{" + f"{terms} terms" + "}}"


def verify_identity(lhs: Any, rhs: Any, title: str = "identity", claim: str = "") -> Derivation:
    """Check ``lhs == rhs`` exactly (entrywise for matrices) and wrap the answer in a :class:`Derivation`.

    Use it to test an identity of one's own -- including a wrong one, whose
    ``holds`` is then False.
    """
    left, right = _entries(lhs), _entries(rhs)
    if len(left) != len(right):
        raise ValueError(f"the two sides have different sizes: {len(left)} and {len(right)} entries")
    holds = _all_zero(a - b for a, b in zip(left, right))
    claim = claim or f"{_short(lhs)} = {_short(rhs)}"
    return Derivation(title, claim, lhs, rhs, holds, steps=(_line(_short(lhs), _short(rhs)),))


# ------------------------------------------------------------------------ symbolic worlds
def _exact_distribution(row: Any) -> list:
    """Exact rationals for a float probability row, repaired to sum to exactly 1 (the largest entry absorbs the rounding)."""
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
            raise ValueError(f"need {n_states} state names and {n_actions} action names, got {len(state_names)} and {len(action_names)}")
        for s in range(n_states):
            for a in range(n_actions):
                for k in range(n_states):
                    p = transitions[s][a][k]
                    if p.is_number and p < 0:
                        raise ValueError(f"transition probabilities must be non-negative, but transitions[{s}][{a}][{k}] = {p}")
                total = sp.Add(*transitions[s][a])
                if not is_zero(total - 1):
                    raise ValueError(
                        f"each row transitions[s][a] must sum to exactly 1, but the row of state {state_names[s]} (index {s}), "
                        f"action {action_names[a]} (index {a}) sums to {sp.simplify(total)}"
                    )
                if terminal[s] and (transitions[s][a][s] != 1 or rewards[s][a][s] != 0):
                    raise ValueError(
                        f"a terminal state must be absorbing with zero reward, but terminal state {state_names[s]} (index {s}) "
                        f"under action {action_names[a]} has P(s|s,a) = {transitions[s][a][s]} and reward {rewards[s][a][s]}"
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
        """The free symbols of the dynamics, rewards, start and discount (for example :data:`EPSILON`, :data:`GAMMA`)."""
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
            raise ValueError(f"give values for the symbols {[str(s) for s in mdp.parameters]} before converting to floats")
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
            _exact_distribution(mdp.initial), mdp.terminal.tolist(), mdp.state_names, mdp.action_names, name="exact MDP",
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


def tiny_world(slip: Any = EPSILON, gamma: Any = GAMMA, length: int = 3, goal_reward: float = 5, step_cost: float = -1) -> SymbolicMDP:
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
                    f"need {len(self.parameters)} parameter values or an {tuple(self.table.shape)} table, got shape {array.shape}"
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
            latex = latex.replace(r"\theta", r"\bar\theta", 1) if r"\theta" in latex else latex.replace(r"\pi", r"\bar\pi", 1)
            return _symbol(symbol.name + suffix, latex, **symbol.assumptions0)

        variables = {v: bar(v) for v in self.variables}
        parameters = tuple(variables[p] if p in variables else bar(p) for p in self.parameters)
        return SymbolicPolicy(self.table.xreplace(variables), parameters, self.kind,
                              tuple(variables[v] for v in self.variables), self.cells)


def _policy_symbol_names(mdp: SymbolicMDP, s: int, a: int) -> tuple[str, str, str]:
    """The plain name (``(0,0),→``: the state's and action's names, so that equal names mean equal symbols) and the LaTeX pieces."""
    state, action = mdp.state_names[s], mdp.action_names[a]
    return f"{state},{action}", _state_latex(state), _action_latex(action)


def softmax_policy(mdp: Any) -> SymbolicPolicy:
    r"""The tabular softmax policy :math:`\pi_\theta(a \mid s) = e^{\theta_{s,a}} / \sum_b e^{\theta_{s,b}}` with symbolic logits.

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
            p = _symbol(f"pi({mdp.action_names[a]}|{mdp.state_names[s]})", rf"\pi({action} \mid {state})", positive=True)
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
            raise ValueError(f"each row of a policy must sum to 1, but row {s} ({mdp.state_names[s]}) sums to {sum(table.row(s))}")
    return SymbolicPolicy(table, (), "constant", ())


def _as_policy(mdp: SymbolicMDP, policy: Any) -> SymbolicPolicy:
    if policy is None:
        return softmax_policy(mdp)
    if isinstance(policy, SymbolicPolicy):
        if policy.table.shape != (mdp.n_states, mdp.n_actions):
            raise ValueError(f"the policy has shape {policy.table.shape}, the MDP needs ({mdp.n_states}, {mdp.n_actions})")
        return policy
    if isinstance(policy, str):
        options = {"softmax": softmax_policy, "probabilities": probability_policy}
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
        r""":math:`G_t = r_t + \gamma G_{t+1}`, computed backward, exactly."""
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
        from .trajectories import Trajectory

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
    branches = [[k for _, k, _, _ in _branches(mdp, policy, s)] if not mdp.terminal[s] else [] for s in range(mdp.n_states)]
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
            out.append((SymbolicTrajectory(tuple(states), tuple(actions), tuple(rewards), bool(mdp.terminal[state])), probability))
            return
        for a, k, p, r in options[state]:
            # P(tau) = rho_0(s_0) prod_t pi(a_t|s_t) P(s_{t+1}|s_t,a_t)
            extend(states + [k], actions + [a], rewards + [r], probability * policy.table[state, a] * p)

    for s0, rho in enumerate(mdp.initial):
        if rho != 0:
            extend([s0], [], [], rho)
    return out


def trajectory_probability_expr(mdp: Any, policy: Any, trajectory: SymbolicTrajectory | Any, factored: bool = False) -> sp.Expr:
    r""":math:`P(\tau \mid \theta) = \rho_0(s_0) \prod_t \pi_\theta(a_t \mid s_t) P(s_{t+1} \mid s_t, a_t)`, exactly.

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


# ------------------------------------------------------------------- (1) trajectory probabilities
def sum_of_trajectory_probabilities(mdp: Any = None, policy: Any = "probabilities", horizon: int = 2) -> Derivation:
    r"""Show :math:`\sum_\tau P(\tau \mid \theta) = 1` exactly, trajectories truncated at ``horizon``.

    Parameters
    ----------
    mdp : SymbolicMDP, GridWorld or TabularMDP, optional
        Default :func:`tiny_world` (symbolic slip :math:`\epsilon`).
    policy : SymbolicPolicy, "probabilities", "softmax" or (S, A) table
    horizon : int

    The sum is a polynomial (or rational function) in the policy symbols and
    the slip; SymPy reduces it to the number 1.
    """
    mdp = tiny_world() if mdp is None else _as_symbolic_mdp(mdp)
    policy = _as_policy(mdp, policy)
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    total = sp.Add(*[p for _, p in pairs])
    holds = is_zero(total - 1)
    dynamics = set(mdp.dynamics_parameters)
    example, _ = max(pairs, key=lambda pair: (len(pair[1].free_symbols & dynamics), pair[0].length))
    steps = (
        _line(r"P(\tau \mid \theta)", r"\rho_0(s_0) \prod_{t=0}^{T-1} \pi_\theta(a_t \mid s_t)\, P(s_{t+1} \mid s_t, a_t)"),
        _line(r"P(\tau_{\mathrm{ex}} \mid \theta)", _probability_latex(mdp, policy, example),
              f"for the example {example.describe(mdp)}"),
        _line(rf"\sum_{{\tau,\ T \le {horizon}}} P(\tau \mid \theta)", _short(policy.display(total)), f"{len(pairs)} trajectories"),
        _line("", "1" if holds else to_latex(policy.display(sp.cancel(sp.together(total))))),
    )
    notes = (
        f"world: {mdp.name}; dynamics symbols: {[str(s) for s in mdp.dynamics_parameters] or 'none'}; policy: {policy.kind}",
        f"{len(pairs)} trajectories of at most {horizon} steps (terminated or truncated); their probabilities sum to "
        + ("exactly 1" if holds else f"{sp.cancel(sp.together(total))}, not 1"),
    )
    return Derivation("Trajectory probabilities sum to one", r"\sum_\tau P(\tau \mid \theta) = 1", total, sp.Integer(1), holds,
                      steps, notes, {"trajectories": pairs, "total": total, "count": len(pairs)})


def deterministic_trajectory_probability(mdp: Any = None, policy: Any = "probabilities", horizon: int = 2) -> Derivation:
    r"""In a deterministic world with a fixed start, :math:`P(\tau \mid \theta) = \prod_t \pi_\theta(a_t \mid s_t)`.

    Checks every trajectory of at most ``horizon`` steps.  In a world with slip
    (or a random start) the claim is false and ``holds`` is False: the
    dynamics factors do not drop out.  Default world: :func:`tiny_world` with
    no slip.
    """
    mdp = tiny_world(slip=0) if mdp is None else _as_symbolic_mdp(mdp)
    policy = _as_policy(mdp, policy)
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    products = [sp.Mul(*[policy.table[s, a] for s, a in zip(t.states, t.actions)]) for t, _ in pairs]
    holds = _all_zero(p - q for (_, p), q in zip(pairs, products))
    fixed_start = sum(1 for x in mdp.initial if x != 0) == 1
    example, probability = max(pairs, key=lambda pair: pair[0].length)
    steps = (
        _line(r"P(\tau \mid \theta)", r"\rho_0(s_0) \prod_t \pi_\theta(a_t \mid s_t)\, P(s_{t+1} \mid s_t, a_t)"),
        _line(r"P(\tau_{\mathrm{ex}} \mid \theta)", _probability_latex(mdp, policy, example), example.describe(mdp)),
        _line("", to_latex(policy.display(probability))),
        _line(r"P(\tau \mid \theta)", r"\prod_t \pi_\theta(a_t \mid s_t)", f"for all {len(pairs)} trajectories"),
    )
    notes = (
        f"world: {mdp.name}; deterministic dynamics: {mdp.is_deterministic}; fixed start: {fixed_start}",
        f"checked {len(pairs)} trajectories of at most {horizon} steps",
    )
    return Derivation("Without slip, a trajectory's probability is the product of its policy terms",
                      r"P(\tau \mid \theta) = \prod_t \pi_\theta(a_t \mid s_t)",
                      sp.Matrix([p for _, p in pairs]), sp.Matrix(products), holds, steps, notes,
                      {"trajectories": pairs, "products": products})


# ------------------------------------------------------------------- (2) the log-derivative trick
def log_derivative_trick(mdp: Any = None, policy: Any = "softmax", horizon: int = 2) -> Derivation:
    r"""Show :math:`\nabla_\theta \sum_\tau P(\tau \mid \theta) R(\tau) = \sum_\tau P(\tau \mid \theta) R(\tau) \nabla_\theta \log P(\tau \mid \theta)`.

    With :math:`R(\tau) = G_0(\tau)`.  Also checks, for every trajectory, that
    :math:`\nabla_\theta \log P(\tau \mid \theta) = \sum_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)`
    and that it contains no dynamics symbol (the slip :math:`\epsilon`):
    :math:`\log \rho_0` and :math:`\log P(s_{t+1} \mid s_t, a_t)` do not
    depend on :math:`\theta`.  ``holds`` is True when all three are proved.

    ``details["dynamics_derivative"]`` holds
    :math:`\partial \log P(\tau) / \partial \epsilon` of the example
    trajectory: not zero, so the dynamics do matter -- just not to the
    :math:`\theta`-gradient.
    """
    mdp = tiny_world() if mdp is None else _as_symbolic_mdp(mdp)
    policy = _as_policy(mdp, policy)
    if not policy.parameters:
        raise ValueError("the log-derivative trick needs a parameterised policy ('softmax' or 'probabilities')")
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    returns = [t.total_return(mdp.gamma) for t, _ in pairs]
    objective = sp.Add(*[p * g for (_, p), g in zip(pairs, returns)])  # sum_tau P(tau) R(tau)
    lhs = policy.grad(objective)
    grad_log_p = [policy.grad(sp.log(p)) for _, p in pairs]  # d log P(tau) / d theta, from log of the product
    rhs = sp.zeros(len(policy.parameters), 1)
    for (_, p), g, d in zip(pairs, returns, grad_log_p):
        rhs += p * g * d
    holds_trick = _all_zero(lhs - rhs)
    policy_terms = [sum((policy.grad(policy.log(s, a)) for s, a in zip(t.states, t.actions)), sp.zeros(len(policy.parameters), 1))
                    for t, _ in pairs]
    holds_policy_only = all(_all_zero(d - q) for d, q in zip(grad_log_p, policy_terms))
    dynamics = set(mdp.dynamics_parameters)
    reduced = [sp.Matrix([sp.cancel(x) for x in d]) for d in grad_log_p]
    holds_free = all(not (d.free_symbols & dynamics) for d in reduced)
    example = max(range(len(pairs)), key=lambda i: (len(pairs[i][1].free_symbols & dynamics), pairs[i][0].length))
    example_tau, example_p = pairs[example]
    log_p_ex = sp.expand_log(sp.log(example_p), force=True)
    dynamics_derivative = {str(e): sp.simplify(sp.diff(sp.log(example_p), e)) for e in mdp.dynamics_parameters}
    steps = (
        _line(r"\nabla_\theta \sum_\tau P(\tau \mid \theta) R(\tau)", r"\sum_\tau \nabla_\theta P(\tau \mid \theta)\, R(\tau) "
              r"= \sum_\tau P(\tau \mid \theta)\, R(\tau)\, \nabla_\theta \log P(\tau \mid \theta)"),
        _line(r"\log P(\tau \mid \theta)", r"\log \rho_0(s_0) + \sum_t \log \pi_\theta(a_t \mid s_t) + \sum_t \log P(s_{t+1} \mid s_t, a_t)"),
        _line(r"\log P(\tau_{\mathrm{ex}} \mid \theta)", _short(policy.display(log_p_ex), 240), example_tau.describe(mdp)),
        _line(r"\nabla_\theta \log P(\tau_{\mathrm{ex}} \mid \theta)", _short(policy.display(reduced[example].T), 240)),
        _line(r"\nabla_\theta \log P(\tau \mid \theta)", r"\sum_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)",
              "for every trajectory: no dynamics term"),
    )
    notes = (
        f"world: {mdp.name}; {len(pairs)} trajectories of at most {horizon} steps; {len(policy.parameters)} parameters ({policy.kind})",
        f"gradient of the sum equals the log-derivative form: {holds_trick}",
        f"grad log P(tau) equals sum_t grad log pi(a_t|s_t) for every trajectory: {holds_policy_only}",
        f"grad log P(tau) contains no dynamics symbol {sorted(map(str, dynamics))}: {holds_free}",
    )
    return Derivation(
        "The log-derivative trick", r"\nabla_\theta \sum_\tau P R = \sum_\tau P R\, \nabla_\theta \log P,\quad "
        r"\nabla_\theta \log P(\tau \mid \theta) = \sum_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)",
        lhs, rhs, holds_trick and holds_policy_only and holds_free, steps, notes,
        {"trajectories": pairs, "objective": objective, "grad_log_probability": reduced, "policy_terms": policy_terms,
         "trick_holds": holds_trick, "policy_terms_only": holds_policy_only, "free_of_dynamics": holds_free,
         "dynamics_derivative": dynamics_derivative, "policy": policy},
    )


# ------------------------------------------------------------------- (3) the softmax derivative
def _softmax_symbols(n_actions: int):
    if isinstance(n_actions, bool) or not isinstance(n_actions, (int, np.integer)) or n_actions < 1:
        raise ValueError(f"n_actions must be a positive integer, got {n_actions!r}")
    z = [_symbol(f"z_{b}", f"z_{{{b}}}", real=True) for b in range(n_actions)]
    partition = sp.Add(*[sp.exp(v) for v in z])
    softmax = [sp.exp(v) / partition for v in z]
    return z, softmax


def softmax_log_derivative(n_actions: int = 4) -> Derivation:
    r"""Show :math:`\partial \log \mathrm{softmax}(z)_a / \partial z_b = [a = b] - \mathrm{softmax}(z)_b` for every ``a, b``."""
    z, softmax = _softmax_symbols(n_actions)
    lhs = sp.Matrix(n_actions, n_actions, lambda a, b: sp.diff(sp.log(softmax[a]), z[b]))
    rhs = sp.Matrix(n_actions, n_actions, lambda a, b: (1 if a == b else 0) - softmax[b])
    holds = _all_zero(lhs - rhs)
    steps = (
        _line(r"\log \mathrm{softmax}(z)_a", r"z_a - \log \sum_c e^{z_c}"),
        _line(r"\frac{\partial}{\partial z_b} \log \mathrm{softmax}(z)_a",
              r"[a = b] - \frac{e^{z_b}}{\sum_c e^{z_c}} = [a = b] - \mathrm{softmax}(z)_b"),
        _line(r"\frac{\partial}{\partial z_1} \log \mathrm{softmax}(z)_0", to_latex(sp.simplify(lhs[0, 1 % n_actions])),
              f"SymPy, A = {n_actions}"),
    )
    notes = (f"all {n_actions * n_actions} pairs (a, b) checked with {n_actions} symbolic logits",)
    return Derivation("The derivative of log-softmax", r"\frac{\partial \log \mathrm{softmax}(z)_a}{\partial z_b} = [a = b] - \mathrm{softmax}(z)_b",
                      lhs, rhs, holds, steps, notes, {"logits": z, "softmax": softmax})


def softmax_loss_gradient(n_actions: int = 4, action: int = 0) -> Derivation:
    r"""Show :math:`\nabla_z \big(-G \log \pi(a \mid s)\big) = G\,(\pi - \mathrm{onehot}(a))` with :math:`\pi = \mathrm{softmax}(z)`, symbolic :math:`G`."""
    z, softmax = _softmax_symbols(n_actions)
    if not 0 <= int(action) < n_actions:
        raise ValueError(f"action must be in [0, {n_actions}), got {action}")
    G = _symbol("G", "G", real=True)
    loss = -G * sp.log(softmax[action])
    lhs = sp.Matrix([sp.diff(loss, v) for v in z])
    rhs = sp.Matrix([G * (softmax[b] - (1 if b == action else 0)) for b in range(n_actions)])
    holds = _all_zero(lhs - rhs)
    steps = (
        _line(r"\frac{\partial}{\partial z_b}\big(-G \log \pi(a \mid s)\big)", r"-G\,([a = b] - \pi(b \mid s))"),
        _line(r"\nabla_z \big(-G \log \pi(a \mid s)\big)", r"G\,\big(\pi(\cdot \mid s) - \mathrm{onehot}(a)\big)"),
    )
    notes = (f"A = {n_actions}, a = {action}: the gradient descent step on the loss raises z_a by G(1 - pi_a) and lowers the others by G pi_b",)
    return Derivation("The gradient of the REINFORCE loss at the logits", r"\nabla_z(-G \log \pi(a \mid s)) = G(\pi - \mathrm{onehot}(a))",
                      lhs, rhs, holds, steps, notes, {"logits": z, "softmax": softmax, "G": G})


# ------------------------------------------------------------------- (4) causality and baselines
def _score(policy: SymbolicPolicy, trajectory: SymbolicTrajectory) -> list[sp.Matrix]:
    r""":math:`\nabla_\theta \log \pi_\theta(a_t \mid s_t)` for every step, reduced to lowest terms."""
    return [policy.grad(policy.log(s, a)).applyfunc(sp.cancel) for s, a in zip(trajectory.states, trajectory.actions)]


def _gradient_terms(mdp: SymbolicMDP, policy: SymbolicPolicy, horizon: int):
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    objective = sp.Add(*[p * t.total_return(mdp.gamma) for t, p in pairs])  # E[G_0]
    scores = [_score(policy, t) for t, _ in pairs]
    return pairs, objective, scores


def _expectation(pairs, scores, weight: Callable[[SymbolicTrajectory, int], sp.Expr], n: int) -> sp.Matrix:
    """:math:`\\sum_\\tau P(\\tau) \\sum_t w(\\tau, t) \\nabla \\log \\pi(a_t \\mid s_t)`."""
    total = sp.zeros(n, 1)
    for (t, p), score in zip(pairs, scores):
        for step, g in enumerate(score):
            total += p * weight(t, step) * g
    return total


def reward_to_go(mdp: Any = None, policy: Any = "softmax", horizon: int = 2) -> Derivation:
    r"""Show :math:`\mathbb{E}[\sum_t G_0 \nabla \log \pi(a_t \mid s_t)] = \mathbb{E}[\sum_t \gamma^t G_t \nabla \log \pi(a_t \mid s_t)] = \nabla \mathbb{E}[G_0]`.

    Exact sums over every trajectory of at most ``horizon`` steps, with the
    MDP's discount (default :func:`tiny_world`: symbolic :math:`\gamma` and
    slip :math:`\epsilon`).  The middle form drops the rewards before
    :math:`t` (causality: an action cannot change the past), so it is the
    reward-to-go estimator.
    """
    mdp = tiny_world() if mdp is None else _as_symbolic_mdp(mdp)
    policy = _as_policy(mdp, policy)
    pairs, objective, scores = _gradient_terms(mdp, policy, horizon)
    n = len(policy.parameters)
    true_gradient = policy.grad(objective)
    full = _expectation(pairs, scores, lambda t, step: t.total_return(mdp.gamma), n)
    to_go = _expectation(pairs, scores, lambda t, step: mdp.gamma ** step * t.returns(mdp.gamma)[step], n)
    holds_full = _all_zero(full - true_gradient)
    holds_to_go = _all_zero(to_go - true_gradient)
    steps = (
        _line(r"\nabla_\theta \mathbb{E}[G_0]", r"\mathbb{E}\Big[G_0 \sum_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big]", "log-derivative trick"),
        _line("", r"\mathbb{E}\Big[\sum_t \Big(\sum_{k<t} \gamma^k r_k + \gamma^t G_t\Big) \nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big]"),
        _line("", r"\mathbb{E}\Big[\sum_t \gamma^t G_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big]",
              math=r"\text{past rewards drop out: } \mathbb{E}[\nabla_\theta \log \pi_\theta(a_t \mid s_t) \mid s_0, \ldots, s_t] = 0"),
        _line(r"\partial_{" + to_latex(policy.parameters[0]) + r"} \mathbb{E}[G_0]", _short(sp.factor(policy.display(true_gradient[0])), 300),
              "first component, SymPy"),
    )
    notes = (
        f"world: {mdp.name}; gamma = {mdp.gamma}; {len(pairs)} trajectories of at most {horizon} steps; {n} parameters",
        f"E[sum_t G_0 grad log pi] = grad E[G_0]: {holds_full}",
        f"E[sum_t gamma^t G_t grad log pi] = grad E[G_0]: {holds_to_go}",
    )
    return Derivation("Reward-to-go (causality)", r"\mathbb{E}\big[\textstyle\sum_t G_0 \nabla \log \pi_t\big] = "
                      r"\mathbb{E}\big[\textstyle\sum_t \gamma^t G_t \nabla \log \pi_t\big] = \nabla \mathbb{E}[G_0]",
                      sp.Matrix.hstack(full, to_go), sp.Matrix.hstack(true_gradient, true_gradient), holds_full and holds_to_go,
                      steps, notes, {"true_gradient": true_gradient, "full_return": full, "reward_to_go": to_go,
                                     "trajectories": pairs, "policy": policy, "objective": objective})


def baseline_has_zero_mean(mdp: Any = None, policy: Any = "softmax", horizon: int = 2, depends_on_action: bool = False) -> Derivation:
    r"""Show :math:`\mathbb{E}[\sum_t b(s_t) \nabla \log \pi(a_t \mid s_t)] = 0` for a symbolic baseline :math:`b(s)`.

    One baseline symbol :math:`b(s)` per live state.  With
    ``depends_on_action=True`` the baseline is :math:`b(s, a)` instead, the
    claim is false, and ``holds`` is False: a baseline may depend on the
    state, never on the action it multiplies.
    """
    mdp = tiny_world() if mdp is None else _as_symbolic_mdp(mdp)
    policy = _as_policy(mdp, policy)
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    scores = [_score(policy, t) for t, _ in pairs]
    baseline = {}
    for s in mdp.live_states:
        state = _state_latex(mdp.state_names[s])
        if depends_on_action:
            for a in range(mdp.n_actions):
                baseline[s, a] = _symbol(f"b({mdp.state_names[s]},{mdp.action_names[a]})", rf"b({state}, {_action_latex(mdp.action_names[a])})", real=True)
        else:
            baseline[s] = _symbol(f"b({mdp.state_names[s]})", rf"b({state})", real=True)

    def weight(t, step):
        key = (t.states[step], t.actions[step]) if depends_on_action else t.states[step]
        return baseline[key]

    lhs = _expectation(pairs, scores, weight, len(policy.parameters)).applyfunc(sp.cancel)
    holds = _all_zero(lhs)
    steps = (
        _line(r"\mathbb{E}\big[b(s_t) \nabla_\theta \log \pi_\theta(a_t \mid s_t)\big]",
              r"\mathbb{E}\Big[b(s_t) \sum_a \pi_\theta(a \mid s_t) \frac{\nabla_\theta \pi_\theta(a \mid s_t)}{\pi_\theta(a \mid s_t)}\Big]"),
        _line("", r"\mathbb{E}\Big[b(s_t)\, \nabla_\theta \sum_a \pi_\theta(a \mid s_t)\Big] = \mathbb{E}[b(s_t) \nabla_\theta 1] = 0"),
        _line(r"\mathbb{E}\big[\textstyle\sum_t b" + ("(s_t, a_t)" if depends_on_action else "(s_t)") + r" \nabla_\theta \log \pi_t\big]",
              _short(policy.display(lhs.T), 300), "SymPy, exact sum"),
    )
    kind = "b(s, a) (depends on the action)" if depends_on_action else "b(s)"
    notes = (f"world: {mdp.name}; baseline {kind} with {len(baseline)} symbols; {len(pairs)} trajectories of at most {horizon} steps",)
    return Derivation("A state-dependent baseline adds nothing to the expected gradient" if not depends_on_action else
                      "An action-dependent baseline changes the expected gradient",
                      r"\mathbb{E}\big[\textstyle\sum_t b(s_t) \nabla_\theta \log \pi_\theta(a_t \mid s_t)\big] = 0",
                      lhs, sp.zeros(*lhs.shape), holds, steps, notes, {"baseline": baseline, "policy": policy})


def missing_discount_weight(
    mdp: Any = None, policy: Any = "softmax", horizon: int = 2, gamma_value: Any = sp.Rational(1, 2), at: Any = None,
) -> Derivation:
    r"""The notes' loop drops :math:`\gamma^t`: its expected update is :math:`\nabla \mathbb{E}[G_0]` at :math:`\gamma = 1` only.

    With a symbolic :math:`\gamma` (the MDP's discount must be the symbol
    :data:`GAMMA`), the difference

    .. math:: D(\gamma, \theta) = \mathbb{E}\Big[\sum_t G_t \nabla \log \pi(a_t \mid s_t)\Big] - \nabla \mathbb{E}[G_0]
              = \mathbb{E}\Big[\sum_t (1 - \gamma^t) G_t \nabla \log \pi(a_t \mid s_t)\Big]

    is shown to vanish identically at :math:`\gamma = 1`, and to be non-zero
    at ``gamma_value`` and the parameter point ``at`` (default all logits 0).
    ``holds`` is True when both are proved (the claim is that the two differ
    for :math:`\gamma < 1`).  This is the point of Nota and Thomas (2020),
    "Is the Policy Gradient a Gradient?".
    """
    mdp = tiny_world() if mdp is None else _as_symbolic_mdp(mdp)
    if not isinstance(mdp.gamma, sp.Symbol):
        raise ValueError(f"missing_discount_weight needs a symbolic discount (the MDP's gamma is {mdp.gamma}); build it with gamma=GAMMA")
    gamma = mdp.gamma
    policy = _as_policy(mdp, policy)
    pairs, objective, scores = _gradient_terms(mdp, policy, horizon)
    n = len(policy.parameters)
    true_gradient = policy.grad(objective)
    notes_update = _expectation(pairs, scores, lambda t, step: t.returns(gamma)[step], n)
    difference = (notes_update - true_gradient).applyfunc(sp.cancel)
    at_one = difference.subs(gamma, 1).applyfunc(sp.cancel)
    equal_at_one = _all_zero(at_one)
    point = {**policy.point(at), **{s: sp.Rational(1, 5) for s in mdp.parameters if s != gamma}, gamma: _rational(gamma_value)}
    numeric_difference = difference.xreplace(point).applyfunc(sp.simplify)
    numeric_true = true_gradient.xreplace(point).applyfunc(sp.simplify)
    differs = any(_definitely_nonzero(e) for e in numeric_difference)
    values = ", ".join(f"{s} = {v}" for s, v in point.items() if s in mdp.parameters)
    steps = (
        _line(r"\mathbb{E}\Big[\sum_t G_t \nabla_\theta \log \pi_t\Big] - \nabla_\theta \mathbb{E}[G_0]",
              r"\mathbb{E}\Big[\sum_t (1 - \gamma^t)\, G_t\, \nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big]"),
        _line(r"\text{at } \gamma = 1", "0", "SymPy, identically in theta" + (" and epsilon" if EPSILON in mdp.parameters else "")),
        _line(r"\text{at } \gamma = " + to_latex(_rational(gamma_value)), to_latex(numeric_difference.T),
              None if at is None else f"theta = {at}", r"\theta = 0" if at is None else None),
        _line(r"\nabla_\theta \mathbb{E}[G_0] \text{ there}", to_latex(numeric_true.T)),
    )
    notes = (
        f"world: {mdp.name}; {len(pairs)} trajectories of at most {horizon} steps; point: {values}",
        f"difference vanishes identically at gamma = 1: {equal_at_one}",
        f"difference at gamma = {gamma_value}: {[float(x) for x in numeric_difference]} (non-zero: {differs})",
    )
    return Derivation("Dropping gamma^t is exact only at gamma = 1",
                      r"\mathbb{E}\big[\textstyle\sum_t G_t \nabla \log \pi_t\big] = \nabla \mathbb{E}[G_0] \iff \gamma = 1 \text{ (here)}",
                      notes_update, true_gradient, equal_at_one and differs, steps, notes,
                      {"difference": difference, "difference_at_point": numeric_difference, "true_gradient_at_point": numeric_true,
                       "equal_at_gamma_one": equal_at_one, "differs_below_one": differs, "point": point, "policy": policy})


@dataclass(frozen=True)
class DiscountGap:
    r"""One row of :func:`figure1_discount_gap`: the notes' expected update against :math:`\nabla J` at one policy.

    Attributes
    ----------
    policy_name : str
    logits : ndarray, shape (S, A)
    true_gradient : ndarray, shape (S, A)
        :math:`\nabla_\theta J` (autograd through the exact DP).
    notes_gradient : ndarray, shape (S, A)
        :math:`\mathbb{E}[\sum_t G_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)]`, no :math:`\gamma^t`.
    true_norm, notes_norm : float
    cosine : float
        Cosine similarity of the two.
    relative_difference : float
        :math:`\lVert g_{\mathrm{notes}} - \nabla J \rVert / \lVert \nabla J \rVert`.
    angle_degrees : float
    check_error : float
        Max abs difference between the :math:`\gamma^t`-weighted fixed-sample gradient and :math:`\nabla J` (should be ~1e-15).
    """

    policy_name: str
    logits: np.ndarray
    true_gradient: np.ndarray
    notes_gradient: np.ndarray
    true_norm: float
    notes_norm: float
    cosine: float
    relative_difference: float
    angle_degrees: float
    check_error: float


@dataclass(frozen=True)
class DiscountGapReport:
    """The rows of :func:`figure1_discount_gap` with a text and a Markdown table."""

    gamma: float
    rows: tuple[DiscountGap, ...]

    def markdown(self) -> str:
        head = "| policy | ‖∇J‖ | ‖notes' update‖ | cosine | relative difference | angle (°) |\n|---|---|---|---|---|---|\n"
        body = "".join(
            f"| {r.policy_name} | {r.true_norm:.4f} | {r.notes_norm:.4f} | {r.cosine:.4f} | {r.relative_difference:.4f} | {r.angle_degrees:.2f} |\n"
            for r in self.rows
        )
        return head + body

    _repr_markdown_ = markdown

    def __str__(self) -> str:
        lines = [f"notes' update (no gamma^t) vs grad J, Figure 1 world, gamma = {self.gamma}"]
        lines.append(f"{'policy':<34} {'|grad J|':>10} {'|notes|':>10} {'cosine':>8} {'rel.diff':>9} {'angle':>7}")
        for r in self.rows:
            lines.append(f"{r.policy_name:<34} {r.true_norm:>10.4f} {r.notes_norm:>10.4f} {r.cosine:>8.4f} "
                         f"{r.relative_difference:>9.4f} {r.angle_degrees:>7.2f}")
        return "\n".join(lines)


def figure1_discount_gap(gamma: float = 0.99, logits: Mapping[str, Any] | None = None, world: Any = None) -> DiscountGapReport:
    r"""How far the notes' expected update is from :math:`\nabla J` on the Figure 1 world (numbers, not symbols).

    For each logits table, compares
    :func:`~reinforce_edu.objective.surrogate_gradient_fixed_sampling` with
    ``gamma_t=False`` (the notes' loop in expectation) against
    :func:`~reinforce_edu.objective.expected_return_gradient` (autograd
    through the exact DP), infinite horizon.

    Parameters
    ----------
    gamma : float
        Discount (the notes use 0.99).
    logits : mapping of name to (S, A) array, optional
        Default: the uniform policy (all zeros); "toward +5" (logit 1 for →,
        0.5 for ↑); "near-optimal" (2 on value iteration's greedy action);
        "random (seed 0)" (standard normal logits).
    world : GridWorld or TabularMDP, optional
        Default ``figure1_world(gamma=gamma)``.
    """
    from .objective import expected_return_gradient, surrogate_gradient_fixed_sampling
    from .values import value_iteration

    mdp = as_mdp(figure1_world(gamma=gamma) if world is None else world).with_gamma(gamma)
    if logits is None:
        greedy = value_iteration(mdp).greedy_actions
        toward = np.zeros((mdp.n_states, mdp.n_actions))
        toward[:, RIGHT], toward[:, 1] = 1.0, 0.5
        logits = {
            "uniform (logits 0)": np.zeros((mdp.n_states, mdp.n_actions)),
            "toward +5 (→ 1, ↑ 0.5)": toward,
            "near-optimal (2 on greedy action)": 2.0 * np.eye(mdp.n_actions)[greedy],
            "random (seed 0)": np.random.default_rng(0).normal(size=(mdp.n_states, mdp.n_actions)),
        }
    rows = []
    for name, table in logits.items():
        table = np.asarray(table, dtype=np.float64)
        true = expected_return_gradient(mdp, table).numpy()
        notes = surrogate_gradient_fixed_sampling(mdp, table, gamma_t=False).numpy()
        weighted = surrogate_gradient_fixed_sampling(mdp, table, gamma_t=True).numpy()
        true_norm, notes_norm = float(np.linalg.norm(true)), float(np.linalg.norm(notes))
        cosine = float(np.sum(true * notes) / (true_norm * notes_norm)) if true_norm and notes_norm else float("nan")
        rows.append(DiscountGap(
            name, table, true, notes, true_norm, notes_norm, cosine,
            float(np.linalg.norm(notes - true) / true_norm) if true_norm else float("nan"),
            float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))),
            float(np.max(np.abs(weighted - true))),
        ))
    return DiscountGapReport(float(gamma), tuple(rows))


# ------------------------------------------------------------------- (5) the surrogate
def surrogate_gradient(mdp: Any = None, policy: Any = "softmax", horizon: int = 2, at: Any = None, gamma_t: bool = False) -> Derivation:
    r"""The notes' :math:`J(\theta) = \mathbb{E}_{\tau \sim \pi_\theta}[\sum_t G_t \log \pi_\theta(a_t \mid s_t)]` is a surrogate.

    Writes the sampling distribution with frozen parameters :math:`\bar\theta`,

    .. math:: \tilde J(\theta; \bar\theta) = \sum_\tau P(\tau \mid \bar\theta) \sum_t w_t G_t \log \pi_\theta(a_t \mid s_t),

    (:math:`w_t = 1`, or :math:`\gamma^t` with ``gamma_t``) and shows

    * the fixed-sample gradient :math:`\nabla_\theta \tilde J(\theta; \bar\theta)|_{\bar\theta = \theta}`
      equals :math:`\nabla_\theta \mathbb{E}[G_0]` identically (SymPy);
    * the total gradient :math:`\nabla_\theta \tilde J(\theta; \theta)` does
      not: at the point ``at`` (default all logits 0, the uniform policy) the
      two are printed and differ.

    Default world: :func:`tiny_world` with slip :math:`\epsilon` and
    :math:`\gamma = 1` (without ``gamma_t`` the first claim needs
    :math:`\gamma = 1`, see :func:`missing_discount_weight`).  ``holds`` is
    True when both are proved.
    """
    mdp = tiny_world(gamma=1) if mdp is None else _as_symbolic_mdp(mdp)
    policy = _as_policy(mdp, policy)
    if not policy.parameters:
        raise ValueError("surrogate_gradient needs a parameterised policy ('softmax' or 'probabilities')")
    sampling = policy.frozen()
    pairs = enumerate_symbolic_trajectories(mdp, policy, horizon)
    gamma = mdp.gamma

    def inner(t):  # sum_t w_t G_t log pi_theta(a_t|s_t)
        returns = t.returns(gamma)
        return sp.Add(*[(gamma ** k if gamma_t else 1) * returns[k] * policy.log(s, a)
                        for k, (s, a) in enumerate(zip(t.states, t.actions))])

    frozen_probability = [p.xreplace(dict(zip(policy.variables, sampling.variables))) for _, p in pairs]
    surrogate_frozen = sp.Add(*[q * inner(t) for (t, _), q in zip(pairs, frozen_probability)])
    back = dict(zip(sampling.variables, policy.variables))
    fixed = policy.grad(surrogate_frozen).xreplace(back).applyfunc(sp.cancel)
    objective = sp.Add(*[p * t.total_return(gamma) for t, p in pairs])
    true_gradient = policy.grad(objective).applyfunc(sp.cancel)
    holds_fixed = _all_zero(fixed - true_gradient)
    surrogate = sp.Add(*[p * inner(t) for t, p in pairs])
    total = policy.grad(surrogate)
    point = {**policy.point(at), **{s: sp.Rational(1, 5) for s in mdp.parameters}}
    total_at = total.xreplace(point).applyfunc(lambda e: sp.expand_log(sp.simplify(e), force=True))
    true_at = true_gradient.xreplace(point).applyfunc(sp.simplify)
    gap = (total_at - true_at).applyfunc(sp.simplify)
    differs = any(_definitely_nonzero(e) for e in gap)
    weight = r"\gamma^t " if gamma_t else ""
    where = ", ".join(f"{s} = {v}" for s, v in point.items() if s in mdp.parameters)
    where_math = r",\ ".join(f"{to_latex(s)} = {to_latex(v)}" for s, v in point.items() if s in mdp.parameters) or None
    steps = (
        _line(r"\tilde J(\theta; \bar\theta)", r"\sum_\tau P(\tau \mid \bar\theta) \sum_t " + weight + r"G_t \log \pi_\theta(a_t \mid s_t)"),
        _line(r"\nabla_\theta \tilde J(\theta; \bar\theta)\big|_{\bar\theta = \theta}",
              r"\mathbb{E}_{\tau \sim \pi_\theta}\Big[\sum_t " + weight + r"G_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)\Big] = \nabla_\theta \mathbb{E}[G_0]",
              "SymPy, identically"),
        _line(r"\nabla_\theta \tilde J(\theta; \theta)", r"\nabla_\theta \mathbb{E}[G_0] + \sum_\tau \nabla_\theta P(\tau \mid \theta) \sum_t "
              + weight + r"G_t \log \pi_\theta(a_t \mid s_t)"),
        _line(r"\nabla_\theta \mathbb{E}[G_0]\big|_{\theta = 0}" if at is None else r"\nabla_\theta \mathbb{E}[G_0]", to_latex(true_at.T), math=where_math),
        _line(r"\nabla_\theta \tilde J(\theta; \theta)\big|_{\theta = 0}" if at is None else r"\nabla_\theta \tilde J(\theta; \theta)", to_latex(total_at.T)),
    )
    notes = (
        f"world: {mdp.name}; gamma = {gamma}; weights {'gamma^t' if gamma_t else '1'}; {len(pairs)} trajectories of at most {horizon} steps"
        + (f"; dynamics at {where}" if where else ""),
        f"fixed-sample gradient equals grad E[G_0] identically: {holds_fixed}",
        f"at theta = {'0' if at is None else at}: grad E[G_0] = {[round(float(x), 6) for x in true_at]}",
        f"at theta = {'0' if at is None else at}: total gradient of the surrogate = {[round(float(x), 6) for x in total_at]} (differs: {differs})",
    )
    return Derivation("The notes' J is a surrogate: only its fixed-sample gradient is the policy gradient",
                      r"\nabla_\theta \tilde J(\theta; \bar\theta)\big|_{\bar\theta=\theta} = \nabla_\theta \mathbb{E}[G_0] \ne \nabla_\theta \tilde J(\theta; \theta)",
                      fixed, true_gradient, holds_fixed and differs, steps, notes,
                      {"fixed_sample_gradient": fixed, "true_gradient": true_gradient, "total_gradient": total,
                       "true_gradient_at_point": true_at, "total_gradient_at_point": total_at, "fixed_equals_true": holds_fixed,
                       "total_differs": differs, "surrogate": surrogate, "point": point, "policy": policy, "trajectories": pairs})


# ------------------------------------------------------------------- (6) exact Bellman values
def _policy_table(mdp: SymbolicMDP, policy: Any) -> sp.ImmutableMatrix:
    return _as_policy(mdp, policy).table


def _policy_reward_and_transition(mdp: SymbolicMDP, table):
    r"""Exact :math:`r_\pi(s)` and :math:`P_\pi(s, s')` (zero rows for terminals)."""
    S = mdp.n_states
    reward_pi = [sp.Integer(0)] * S
    transition_pi = [[sp.Integer(0)] * S for _ in range(S)]
    for s in mdp.live_states:
        for a in range(mdp.n_actions):
            pi = table[s, a]
            if pi == 0:
                continue
            for k, p in mdp.outcomes(s, a):
                reward_pi[s] += pi * p * mdp.rewards[s][a][k]  # r_pi(s) = sum_a pi(a|s) sum_s' P R
                transition_pi[s][k] += pi * p  # P_pi(s, s') = sum_a pi(a|s) P(s'|s,a)
    return reward_pi, transition_pi


def exact_policy_values(mdp: Any, policy: Any, horizon: int | None = None) -> sp.Matrix:
    r"""Exact :math:`V^\pi` as a column Matrix, shape (S, 1): rationals, or expressions in the symbols.

    Without a horizon, solves :math:`(I - \gamma P_\pi) V = r_\pi` over the
    non-terminal states (SymPy's exact LU solve); with one, iterates
    :math:`V_h = r_\pi + \gamma P_\pi V_{h-1}` from :math:`V_0 = 0`.  The
    floating-point twin is :func:`reinforce_edu.values.policy_evaluation`.

    Raises
    ------
    ValueError
        When the system is singular (with :math:`\gamma = 1`, a policy that can loop forever).
    """
    mdp = _as_symbolic_mdp(mdp)
    table = _policy_table(mdp, policy)
    reward_pi, transition_pi = _policy_reward_and_transition(mdp, table)
    S, gamma = mdp.n_states, mdp.gamma
    if horizon is not None:
        values = [sp.Integer(0)] * S
        for _ in range(int(horizon)):
            values = [sp.expand(reward_pi[s] + gamma * sum(transition_pi[s][k] * values[k] for k in range(S)))
                      if not mdp.terminal[s] else sp.Integer(0) for s in range(S)]
        return sp.Matrix(values)
    live = list(mdp.live_states)
    # Solve (I - gamma P_pi) V = r_pi on the non-terminal states; V = 0 on terminals.
    system = sp.Matrix(len(live), len(live), lambda i, j: (1 if i == j else 0) - gamma * transition_pi[live[i]][live[j]])
    rhs = sp.Matrix([reward_pi[s] for s in live])
    try:
        solution = system.LUsolve(rhs)
    except (ValueError, ZeroDivisionError, NonInvertibleMatrixError) as error:
        raise ValueError(
            f"the Bellman system (I - gamma P_pi) V = r_pi is singular ({error}); with gamma = 1 this means the policy can "
            "loop forever from some state. Use gamma < 1, a horizon, or a policy that reaches a terminal"
        ) from None
    values = [sp.Integer(0)] * S
    for i, s in enumerate(live):
        values[s] = sp.cancel(solution[i]) if solution[i].free_symbols else solution[i]
    return sp.Matrix(values)


def exact_action_values(mdp: Any, values: Any) -> sp.Matrix:
    r"""Exact :math:`Q(s, a) = \sum_{s'} P(s' \mid s, a)[R(s, a, s') + \gamma V(s')]`, shape (S, A); terminal rows zero."""
    mdp = _as_symbolic_mdp(mdp)
    values = list(values)
    Q = sp.zeros(mdp.n_states, mdp.n_actions)
    for s in mdp.live_states:
        for a in range(mdp.n_actions):
            Q[s, a] = sp.Add(*[p * (mdp.rewards[s][a][k] + mdp.gamma * values[k]) for k, p in mdp.outcomes(s, a)])
    return Q


def exact_expected_return(mdp: Any, policy: Any, horizon: int | None = None) -> sp.Expr:
    r"""Exact :math:`J = \sum_s \rho_0(s) V^\pi(s)`."""
    mdp = _as_symbolic_mdp(mdp)
    values = exact_policy_values(mdp, policy, horizon)
    return sp.Add(*[rho * values[s] for s, rho in enumerate(mdp.initial)])


def expected_return_expr(mdp: Any, policy: Any = "softmax", horizon: int = 2) -> sp.Expr:
    r""":math:`J = \sum_\tau P(\tau \mid \theta) G_0(\tau)` by symbolic enumeration (tiny worlds only)."""
    mdp = _as_symbolic_mdp(mdp)
    return sp.Add(*[p * t.total_return(mdp.gamma) for t, p in enumerate_symbolic_trajectories(mdp, policy, horizon)])


def exact_value_iteration(mdp: Any, sweeps: int | None = None, max_sweeps: int = 1000) -> list[sp.Matrix]:
    r"""Value iteration in exact rationals: the list :math:`[V_0 = 0, V_1, \ldots]`.

    Sweep :math:`V_{k+1}(s) = \max_a \sum_{s'} P(s' \mid s, a)[R + \gamma V_k(s')]`.
    With ``sweeps`` it runs exactly that many; without, until two sweeps are
    exactly equal (which happens in finitely many sweeps on deterministic
    worlds, never with slip and :math:`\gamma = 1`), raising ``ValueError``
    after ``max_sweeps``.  The entries must be numbers.
    """
    mdp = _as_symbolic_mdp(mdp)
    if mdp.parameters:
        raise ValueError(f"exact_value_iteration needs numbers; substitute the symbols {[str(s) for s in mdp.parameters]} first")
    # Fractions: the same exact arithmetic as SymPy's Rational, much faster in a loop.
    frac = lambda x: Fraction(int(sp.numer(x)), int(sp.denom(x)))  # noqa: E731
    gamma = frac(mdp.gamma)
    options = {s: [[(k, frac(p), frac(mdp.rewards[s][a][k])) for k, p in mdp.outcomes(s, a)] for a in range(mdp.n_actions)]
               for s in mdp.live_states}
    values = [Fraction(0)] * mdp.n_states
    history = [values]
    limit = sweeps if sweeps is not None else max_sweeps
    for _ in range(int(limit)):
        new = list(values)
        for s, actions in options.items():
            new[s] = max(sum(p * (r + gamma * values[k]) for k, p, r in outcomes) for outcomes in actions)  # max_a Q(s, a)
        if sweeps is None and new == values:
            break
        values = new
        history.append(values)
    else:
        if sweeps is None:
            raise ValueError(f"exact value iteration did not reach a fixed point in {max_sweeps} sweeps (slip with gamma = 1 converges only in the limit)")
    return [sp.Matrix([sp.Rational(v.numerator, v.denominator) for v in h]) for h in history]


@dataclass(frozen=True)
class ExactOptimum:
    r"""Result of :func:`exact_optimal_values`.

    Attributes
    ----------
    values : sympy.Matrix, shape (S, 1)
        :math:`V^*` in exact rationals.
    action_values : sympy.Matrix, shape (S, A)
        :math:`Q^*`.
    actions : tuple of int
        A greedy action per state (terminals: 0).
    certified : bool
        :math:`V^*(s) = \max_a Q^*(s, a)` holds exactly for every state: the
        Bellman optimality equation, checked in rationals.
    iterations : int
        Policy-iteration steps taken.
    """

    values: sp.Matrix
    action_values: sp.Matrix
    actions: tuple[int, ...]
    certified: bool
    iterations: int


def exact_optimal_values(mdp: Any, start_actions: Sequence[int] | None = None, max_iterations: int = 100) -> ExactOptimum:
    r"""The optimal values :math:`V^*` in exact rationals, by exact policy iteration.

    Evaluates a deterministic policy exactly (:func:`exact_policy_values`),
    switches each state to an action with a strictly larger exact
    :math:`Q`, and repeats until nothing changes; then certifies the Bellman
    optimality equation :math:`V = \max_a Q(V)` exactly.  ``start_actions``
    default: the greedy policy of the floating-point
    :func:`~reinforce_edu.values.value_iteration` (a proper policy, so the
    :math:`\gamma = 1` systems are regular).
    """
    from .values import value_iteration

    mdp = _as_symbolic_mdp(mdp)
    if start_actions is None:
        start_actions = value_iteration(mdp.to_mdp()).greedy_actions
    actions = [int(a) for a in start_actions]
    for iteration in range(1, max_iterations + 1):
        table = [[1 if a == actions[s] else 0 for a in range(mdp.n_actions)] for s in range(mdp.n_states)]
        values = exact_policy_values(mdp, table)
        Q = exact_action_values(mdp, values)
        changed = False
        for s in mdp.live_states:
            best = max(range(mdp.n_actions), key=lambda a: (Q[s, a], a == actions[s]))
            if Q[s, best] > Q[s, actions[s]]:
                actions[s], changed = best, True
        if not changed:
            certified = all(values[s] == max(Q.row(s)) for s in mdp.live_states) and all(values[s] == 0 for s in range(mdp.n_states) if mdp.terminal[s])
            return ExactOptimum(values, Q, tuple(actions), certified, iteration)
    raise ValueError(f"exact policy iteration did not settle in {max_iterations} iterations")


def bellman_check(
    world: GridWorld | None = None, slip: Any = None, gamma: Any = None, policy: Any = None, sweeps: int = 25, tol: float = 1e-12,
) -> Derivation:
    r"""Exact rational Bellman values against the floating-point solvers on a grid world.

    Builds the world twice: exactly (:meth:`SymbolicMDP.from_grid` with a
    rational ``slip`` and ``gamma``) and in floats (``world.to_mdp()`` of the
    same grid with ``float(slip)``), then compares

    * :math:`V^\pi` of ``policy`` (default uniform) from the exact linear
      solve with :func:`~reinforce_edu.values.policy_evaluation`;
    * :math:`V^*` from :func:`exact_optimal_values` (certified by the exact
      Bellman optimality equation) with
      :func:`~reinforce_edu.values.value_iteration` (``tol=1e-14``);
    * the first ``sweeps`` exact value-iteration sweeps with the float
      sweeps' ``history``.

    ``holds`` when every difference is at most ``tol`` and the certificate
    holds.  Default world: ``figure1_world()`` (slip 0, :math:`\gamma = 1`);
    pass ``slip=Rational(1, 5)`` for the slippery variant.
    """
    from .values import policy_evaluation, value_iteration

    world = figure1_world() if world is None else world
    slip = _rational(world.slip if slip is None else slip)
    gamma = _rational(world.gamma if gamma is None else gamma)
    exact = SymbolicMDP.from_grid(world, slip=slip, gamma=gamma)
    floats = dataclasses.replace(world, slip=float(slip), gamma=float(gamma)).to_mdp()
    policy = np.full((exact.n_states, exact.n_actions), sp.Rational(1, exact.n_actions), dtype=object) if policy is None else policy
    v_pi = exact_policy_values(exact, policy)
    v_pi_float = policy_evaluation(floats, np.asarray(policy, dtype=np.float64))
    optimum = exact_optimal_values(exact)
    result = value_iteration(floats, tol=1e-14, max_sweeps=100_000)
    exact_sweeps = exact_value_iteration(exact, sweeps=min(sweeps, result.sweeps))
    as_float = lambda m: np.array([float(x) for x in m])  # noqa: E731
    diff_pi = float(np.max(np.abs(as_float(v_pi) - v_pi_float)))
    diff_star = float(np.max(np.abs(as_float(optimum.values) - result.values)))
    diff_sweeps = float(max(np.max(np.abs(as_float(v) - result.history[k])) for k, v in enumerate(exact_sweeps)))
    holds = optimum.certified and max(diff_pi, diff_star, diff_sweeps) <= tol
    start = world.state_index(world.start)
    steps = (
        _line(r"(I - \gamma P_\pi) V^\pi", r"r_\pi", "exact rational LU solve"),
        _line(r"V^\pi(s_0)", to_latex(v_pi[start]) + rf" \approx {float(v_pi[start]):.12f}", f"float solver: {v_pi_float[start]:.12f}"),
        _line(r"V^*(s)", r"\max_a \sum_{s'} P(s' \mid s, a)\,[R(s, a, s') + \gamma V^*(s')]", "checked exactly for every s"),
        _line(r"V^*(s_0)", to_latex(optimum.values[start]) + rf" \approx {float(optimum.values[start]):.12f}",
              f"value iteration: {result.values[start]:.12f}"),
    )
    notes = (
        f"world: {world.name}, slip = {slip}, gamma = {gamma}; {exact.n_states} states",
        f"max |V^pi exact - policy_evaluation| = {diff_pi:.3g}",
        f"max |V* exact - value_iteration| = {diff_star:.3g}; Bellman optimality equation exact: {optimum.certified}",
        f"max over the first {len(exact_sweeps) - 1} sweeps |V_k exact - V_k float| = {diff_sweeps:.3g}",
    )
    return Derivation("Exact Bellman values match the floating-point solvers", r"V_{\mathrm{exact}} = V_{\mathrm{float}} \pm 10^{-12}",
                      optimum.values, sp.Matrix(result.values), holds, steps, notes,
                      {"exact_mdp": exact, "policy_values": v_pi, "policy_values_float": v_pi_float, "optimum": optimum,
                       "value_iteration": result, "exact_sweeps": exact_sweeps, "policy_difference": diff_pi,
                       "optimal_difference": diff_star, "sweep_difference": diff_sweeps})


__all__ = [
    "EPSILON", "GAMMA", "Derivation", "DiscountGap", "DiscountGapReport", "ExactOptimum", "SymbolicMDP", "SymbolicPolicy",
    "SymbolicTrajectory", "baseline_has_zero_mean", "bellman_check", "constant_policy", "count_symbolic_trajectories",
    "deterministic_trajectory_probability", "enumerate_symbolic_trajectories", "exact_action_values", "exact_expected_return",
    "exact_optimal_values", "exact_policy_values", "exact_value_iteration", "expected_return_expr", "figure1_discount_gap",
    "is_zero", "log_derivative_trick", "missing_discount_weight", "probability_policy", "reward_to_go", "softmax_log_derivative",
    "softmax_loss_gradient", "softmax_policy", "sum_of_trajectory_probabilities", "surrogate_gradient", "tiny_world", "to_latex",
    "trajectory_probability_expr", "verify_identity",
]
