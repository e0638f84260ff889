r"""Hypothesis strategies for the property tests: tiny worlds, policies, horizons and whole problems.

The public strategies module of the test suite (the grader draws its inputs with its own seeded generators,
:mod:`reinforce_edu.grading.domains`, and imports no Hypothesis).  Every strategy is an ``@st.composite`` (or a
plain strategy) with keyword-only bounds and small defaults, so that what it draws is small enough to enumerate
exactly and what Hypothesis shrinks to is easy to read.  No strategy filters, so none can run out of examples.

``grid_worlds``
    :class:`~reinforce_edu.gridworld.GridWorld` from 1x2 to 3x3, random
    terminal cells and rewards, a start cell that is never a wall or a
    terminal, optional slip (either rule), optional walls.
``tabular_mdps``
    :class:`~reinforce_edu.mdp.TabularMDP` straight from arrays: every
    probability row comes from strictly positive weights (with zeros allowed
    where the sparsity mask says so, never a whole row of zeros), terminal
    states absorbing with zero reward, at least one non-terminal state.
``gammas``
    A discount factor in (0, 1].
``logit_tables`` / ``softmax_policies``
    Softmax logits bounded by ``max_abs`` (default 2.5, so every probability
    is at least :math:`e^{-2 \cdot 2.5} / A \ge 1.6 \cdot 10^{-3}` with 4
    actions: log-probabilities stay bounded).
``horizons``
    1 to 6 steps.
``problems``
    A :class:`Problem`: a world, logits and a horizon whose number of
    trajectories (:func:`~reinforce_edu.trajectories.count_trajectories`) is
    at most ``max_trajectories`` (default 5000).  The drawn horizon is
    lowered step by step until the count fits (never rejected, so no
    filtering health check fires).
``small_worlds_for_brute_force``
    An MDP with few live states and ``gamma < 1``, small enough to try
    every deterministic policy.

Rewards are small integers (or halves) so that exact rational arithmetic
(:mod:`reinforce_edu.symbolic`) stays cheap and returns at ``gamma = 1`` lie on
a lattice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from .gridworld import SLIP_RULES, GridWorld
from .mdp import TabularMDP
from .policies import softmax_policy
from .trajectories import count_trajectories

# ------------------------------------------------------------------ MDP-level strategies (the property tests')

#: Names of the terminal cells of :func:`grid_worlds` (one reward each).
TERMINAL_CHARS = "ABCDEFGH"


@st.composite
def gammas(draw, *, min_value: float = 0.0, max_value: float = 1.0, one_probability: bool = True) -> float:
    """A discount factor in ``(min_value, max_value]``; 1 and a few round values are drawn often."""
    special = [g for g in (1.0, 0.99, 0.9, 0.5) if min_value < g <= max_value]
    choices = [st.sampled_from(special)] if special and one_probability else []
    choices.append(st.floats(min_value=min_value, max_value=max_value, exclude_min=True, allow_nan=False))
    return draw(st.one_of(*choices))


@st.composite
def grid_worlds(
    draw,
    *,
    min_width: int = 1,
    max_width: int = 3,
    min_height: int = 1,
    max_height: int = 3,
    max_terminals: int = 2,
    min_terminals: int = 0,
    walls: bool = True,
    slip: bool | None = None,
    gamma: float | st.SearchStrategy | None = None,
    reward_values: st.SearchStrategy | None = None,
    step_costs: st.SearchStrategy | None = None,
) -> GridWorld:
    """A small :class:`GridWorld` (1x2 up to 3x3).

    Parameters
    ----------
    min_width, max_width, min_height, max_height : int
        Grid size bounds (at least two cells are always drawn).
    min_terminals, max_terminals : int
        How many terminal cells (each with its own reward).
    walls : bool
        Allow walls ``#`` on cells that are neither start nor terminal.
    slip : bool, optional
        ``True`` always slippery, ``False`` never, ``None`` either.
    gamma : float or strategy, optional
        Discount; default :func:`gammas`.
    reward_values, step_costs : strategy, optional
        Terminal rewards (default integers -5..5) and step costs (default
        -1, 0, -0.5, 1).
    """
    width = draw(st.integers(min_width, max_width))
    height = draw(st.integers(max(min_height, 2 if width == 1 else 1), max(max_height, 2 if width == 1 else 1)))
    n = width * height
    cells = list(range(n))
    start = draw(st.sampled_from(cells))
    others = [c for c in cells if c != start]
    k = draw(st.integers(min(min_terminals, len(others)), min(max_terminals, len(others))))
    terminals = draw(st.permutations(others))[:k]
    rest = [c for c in others if c not in terminals]
    wall_cells = set()
    if walls and rest:
        wall_cells = set(draw(st.lists(st.sampled_from(rest), unique=True, max_size=max(0, len(rest) - 1))))
    reward_values = reward_values if reward_values is not None else st.integers(-5, 5).map(float)
    terminal_rewards = {}
    chars = {}
    for i, c in enumerate(terminals):
        chars[c] = TERMINAL_CHARS[i]
        terminal_rewards[TERMINAL_CHARS[i]] = draw(reward_values)
    grid = []
    for c in cells:
        if c == start:
            grid.append("S")
        elif c in chars:
            grid.append(chars[c])
        elif c in wall_cells:
            grid.append("#")
        else:
            grid.append(".")
    layout = tuple("".join(grid[r * width:(r + 1) * width]) for r in range(height))
    slippery = draw(st.booleans()) if slip is None else slip
    slip_value = draw(st.integers(1, 10).map(lambda i: i / 20)) if slippery else 0.0
    slip_rule = draw(st.sampled_from(SLIP_RULES)) if slippery else "perpendicular"
    if gamma is None:
        gamma_value = draw(gammas())
    elif isinstance(gamma, st.SearchStrategy):
        gamma_value = draw(gamma)
    else:
        gamma_value = float(gamma)
    step_cost = draw(step_costs if step_costs is not None else st.sampled_from([-1.0, 0.0, -0.5, 1.0]))
    return GridWorld(layout, terminal_rewards, step_cost=step_cost, slip=slip_value, slip_rule=slip_rule,
                     gamma=gamma_value, name="drawn grid")


@st.composite
def _distribution(draw, size: int, *, sparse: bool, weights: st.SearchStrategy) -> np.ndarray:
    """A probability vector from strictly positive weights; with ``sparse`` some entries are exactly 0 (never all)."""
    values = np.array([draw(weights) for _ in range(size)], dtype=np.float64)
    if sparse and size > 1:
        keep = np.array(draw(st.lists(st.booleans(), min_size=size, max_size=size)))
        keep[draw(st.integers(0, size - 1))] = True
        values = np.where(keep, values, 0.0)
    return values / values.sum()


@st.composite
def tabular_mdps(
    draw,
    *,
    min_states: int = 2,
    max_states: int = 4,
    min_actions: int = 1,
    max_actions: int = 3,
    max_terminals: int = 1,
    sparse: bool = True,
    gamma: float | st.SearchStrategy | None = None,
    reward_values: st.SearchStrategy | None = None,
) -> TabularMDP:
    """A random :class:`TabularMDP` straight from arrays.

    Probabilities come from strictly positive integer weights 1..5 (so no row
    is accidentally almost zero); ``sparse`` zeroes some entries of each row
    but never all.  Terminal states (up to ``max_terminals``, never all states)
    are absorbing with zero reward.  Rewards default to integers -3..3.
    """
    n_states = draw(st.integers(min_states, max_states))
    n_actions = draw(st.integers(min_actions, max_actions))
    n_terminal = draw(st.integers(0, min(max_terminals, n_states - 1)))
    terminal = np.zeros(n_states, dtype=bool)
    terminal[draw(st.permutations(range(n_states)))[:n_terminal]] = True
    weights = st.integers(1, 5).map(float)
    reward_values = reward_values if reward_values is not None else st.integers(-3, 3).map(float)
    transitions = np.zeros((n_states, n_actions, n_states))
    rewards = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            if terminal[s]:
                transitions[s, a, s] = 1.0
                continue
            transitions[s, a] = draw(_distribution(n_states, sparse=sparse, weights=weights))
            rewards[s, a] = [draw(reward_values) for _ in range(n_states)]
    initial = draw(_distribution(n_states, sparse=sparse, weights=weights))
    if gamma is None:
        gamma_value = draw(gammas())
    elif isinstance(gamma, st.SearchStrategy):
        gamma_value = draw(gamma)
    else:
        gamma_value = float(gamma)
    return TabularMDP(transitions, rewards, gamma_value, initial, terminal)


@st.composite
def logit_tables(draw, n_states: int, n_actions: int, *, max_abs: float = 2.5) -> np.ndarray:
    """Softmax logits, shape (S, A), each in ``[-max_abs, max_abs]`` (rounded to 2 decimals for readable examples)."""
    values = [draw(st.floats(-max_abs, max_abs, allow_nan=False).map(lambda x: round(x, 2)))
              for _ in range(n_states * n_actions)]
    return np.array(values, dtype=np.float64).reshape(n_states, n_actions)


@st.composite
def softmax_policies(draw, mdp: TabularMDP, *, max_abs: float = 2.5) -> np.ndarray:
    """A full-support softmax policy table (S, A) for ``mdp``."""
    return softmax_policy(draw(logit_tables(mdp.n_states, mdp.n_actions, max_abs=max_abs)))


@st.composite
def horizons(draw, *, min_value: int = 1, max_value: int = 6) -> int:
    """A horizon ``H`` (number of steps after which an episode is truncated)."""
    return draw(st.integers(min_value, max_value))


@dataclass(frozen=True, eq=False)
class Problem:
    """A drawn test case: an MDP, softmax ``logits`` (S, A), a ``horizon``, and the grid it came from (if any)."""

    mdp: TabularMDP
    logits: np.ndarray
    horizon: int
    world: GridWorld | None = None

    @property
    def policy(self) -> np.ndarray:
        return softmax_policy(self.logits)

    @property
    def gamma(self) -> float:
        return self.mdp.gamma

    @property
    def count(self) -> int:
        return count_trajectories(self.mdp, self.policy, self.horizon)

    def _repr_pretty_(self, printer, cycle) -> None:  # Hypothesis prints falsifying examples with this
        printer.text(repr(self))

    def __repr__(self) -> str:
        logits = np.array2string(self.logits, precision=2, separator=", ").replace("\n", "")
        if self.world is not None:
            w = self.world
            return (f"Problem(grid={list(w.layout)}, terminal_rewards={dict(w.terminal_rewards)}, "
                    f"step_cost={w.step_cost}, slip={w.slip}, slip_rule={w.slip_rule!r}, gamma={w.gamma}, "
                    f"horizon={self.horizon}, logits={logits})")
        m = self.mdp
        arrays = {name: np.array2string(getattr(m, name), precision=3, separator=", ").replace("\n", "")
                  for name in ("transitions", "rewards", "initial", "terminal")}
        return (f"Problem(tabular, gamma={m.gamma}, horizon={self.horizon}, logits={logits}, "
                + ", ".join(f"{k}={v}" for k, v in arrays.items()) + ")")


@st.composite
def problems(
    draw,
    *,
    kind: str = "any",
    max_trajectories: int = 5000,
    min_horizon: int = 1,
    max_horizon: int = 6,
    gamma: float | st.SearchStrategy | None = None,
    slip: bool | None = None,
    max_logit: float = 2.5,
    world_options: dict | None = None,
) -> Problem:
    """A :class:`Problem` small enough to enumerate.

    Parameters
    ----------
    kind : {"any", "grid", "tabular"}
        Where the MDP comes from.
    max_trajectories : int
        Upper bound on :func:`count_trajectories` of the problem; the drawn
        horizon is lowered until it holds (down to ``min_horizon``).
    min_horizon, max_horizon : int
    gamma : float or strategy, optional
        Passed to the world strategy.
    slip : bool, optional
        Grid worlds: force (True) or forbid (False) slip.
    max_logit : float
        Bound of the softmax logits.
    world_options : dict, optional
        Extra keyword bounds for :func:`grid_worlds` / :func:`tabular_mdps`.
    """
    kinds = ("any", "grid", "tabular")
    if kind not in kinds:
        raise ValueError(f"unknown kind {kind!r}; valid kinds are {kinds}")
    options = dict(world_options or {})
    chosen = draw(st.sampled_from(["grid", "tabular"])) if kind == "any" else kind
    world = None
    if chosen == "grid":
        world = draw(grid_worlds(slip=slip, gamma=gamma, **options))
        mdp = world.to_mdp()
    else:
        mdp = draw(tabular_mdps(gamma=gamma, **options))
    logits = draw(logit_tables(mdp.n_states, mdp.n_actions, max_abs=max_logit))
    horizon = draw(horizons(min_value=min_horizon, max_value=max_horizon))
    # Keep enumeration cheap: a full-support policy has every branch, so count with policy=None.
    while horizon > min_horizon and count_trajectories(mdp, None, horizon) > max_trajectories:
        horizon -= 1
    return Problem(mdp, logits, horizon, world)


@st.composite
def small_worlds_for_brute_force(draw, *, max_live_states: int = 6,
                                  gamma: st.SearchStrategy | None = None) -> TabularMDP:
    """An MDP with at most ``max_live_states`` non-terminal states and ``gamma < 1``.

    Small enough for brute force over every deterministic policy.

    Either a grid of at most 3x2 cells with a terminal (at most 5 live cells,
    4 actions: at most 4^5 = 1024 deterministic policies) or a tabular MDP
    with at most ``max_live_states`` states and 3 actions (3^6 = 729).
    """
    gamma = gamma if gamma is not None else st.floats(0.3, 0.95)
    if max_live_states >= 5 and draw(st.booleans()):
        # A 3x2 grid with at least one terminal has at most 5 live cells.
        return draw(grid_worlds(max_width=3, max_height=2, gamma=gamma, min_terminals=1)).to_mdp()
    return draw(tabular_mdps(max_states=max_live_states, gamma=gamma))
