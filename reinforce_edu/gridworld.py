r"""Grid worlds described as data, and the 4x4 world of the notes' Figure 1.

Description
-----------
The agent occupies one cell of a rectangular grid and moves right, up, left or
down.  Some cells are terminal and pay a reward when entered; every other move
pays the step cost (the notes' "fuel cost", :math:`r = -1`).  Walls (``#``) and
the border of the grid block moves: bumping into one leaves the agent where it
is and still pays the step cost.

Coordinates
-----------
As in the notes, a cell is ``(x, y)`` with ``(0, 0)`` the bottom-left cell,
``x`` growing to the right and ``y`` growing upward.  A map is written as text
with the *top* row first, the way it looks on the page.

Action space
------------
``Discrete(4)`` in the order the notes list them: ``0 = →`` (right),
``1 = ↑`` (up), ``2 = ←`` (left), ``3 = ↓`` (down).  So the notes' example
policy at ``(2, 3)``, :math:`\pi(\cdot \mid (2, 3)) = (0.4, 0.3, 0.2, 0.1)`, is
the row ``[0.4, 0.3, 0.2, 0.1]``.

Rewards
-------
Entering a terminal cell pays that terminal's reward *instead of* the step
cost; every other move (including a bump) pays ``step_cost``.  Once in a
terminal the episode is over (the MDP makes terminals absorbing with zero
reward, see :mod:`reinforce_edu.mdp`).

Slip
----
With probability ``slip`` the move does not go where it was meant to.  The
project's rule (the notes leave it open): ``slip_rule="perpendicular"`` sends
the agent to each of the two perpendicular directions with probability
``slip / 2`` (moving right may slip up or down), as in Gymnasium's
FrozenLake; ``slip_rule="veer_left"`` sends all of ``slip`` to the direction a
quarter turn counter-clockwise (right slips up), which reproduces the notes'
two-outcome example "80% right, 20% up".  Outcomes that land on the same
cell (for instance two bumps) are merged.

Episode end
-----------
Terminated when a terminal cell is entered.  Truncation (a step limit) belongs
to the environment or the enumerator, not to the grid.

Examples
--------
The actions ``RIGHT``, ``UP``, ``LEFT``, ``DOWN`` are 0, 1, 2, 3, printed with ``ACTION_ARROWS``; the notes'
policy at (2, 3) is the row ``[0.4, 0.3, 0.2, 0.1]`` in that order:

>>> (RIGHT, UP, LEFT, DOWN), ACTION_ARROWS
((0, 1, 2, 3), ('→', '↑', '←', '↓'))
>>> dict(zip(ACTION_ARROWS, [0.4, 0.3, 0.2, 0.1]))
{'→': 0.4, '↑': 0.3, '←': 0.2, '↓': 0.1}
>>> figure1_world().walk([RIGHT, UP, RIGHT, RIGHT]).returns()
[2.0, 3.0, 4.0, 5.0]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from .mdp import TabularMDP
from .trajectories import Trajectory
from .validation import check_choice

RIGHT, UP, LEFT, DOWN = 0, 1, 2, 3
#: Arrows in action order, used to print policies.
ACTION_ARROWS = ("→", "↑", "←", "↓")
ACTION_NAMES = ("right", "up", "left", "down")
#: (dx, dy) of each action, in action order.
ACTION_MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1))

_ACTION_ALIASES = {
    **{arrow: i for i, arrow in enumerate(ACTION_ARROWS)},
    **{name: i for i, name in enumerate(ACTION_NAMES)},
    "r": RIGHT, "u": UP, "l": LEFT, "d": DOWN, ">": RIGHT, "^": UP, "<": LEFT, "v": DOWN,
}

SLIP_RULES = ("perpendicular", "veer_left")


def grid_text(rows: Sequence[Sequence[str]]) -> str:
    """Cell texts laid out as a grid, top row first: every cell centred in the width of the widest.

    The one text renderer of the package's grids (:meth:`GridWorld.render` and
    :meth:`GymnasiumGrid.render <reinforce_edu.gymnasium_grid.GymnasiumGrid.render>`).
    """
    width = max(len(text) for row in rows for text in row)
    return "\n".join(" ".join(text.center(width) for text in row) for row in rows)


def action_index(action: int | str) -> int:
    """Turn ``2``, ``"←"``, ``"left"`` or ``"<"`` into the action index."""
    if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
        if 0 <= int(action) < 4:
            return int(action)
        raise ValueError(f"an action index must be 0, 1, 2 or 3 (→, ↑, ←, ↓), got {action}")
    if isinstance(action, str) and action.lower() in _ACTION_ALIASES:
        return _ACTION_ALIASES[action.lower()]
    raise ValueError(
        f"unknown action {action!r}; use 0-3, one of {ACTION_ARROWS}, or one of {ACTION_NAMES}"
    )


Cell = tuple[int, int]


@dataclass(frozen=True)
class GridWorld:
    r"""A rectangular grid world built from a text map.

    Parameters
    ----------
    layout : str or sequence of str
        The map, top row first.  ``.`` an ordinary cell, ``#`` a wall, ``S`` the
        start cell (an ordinary cell), and any other character a terminal cell
        whose reward is ``terminal_rewards[char]``.
    terminal_rewards : mapping of str to float
        Reward paid on entering each kind of terminal cell.
    step_cost : float
        Reward of every other move (negative for a cost), default ``-1``.
    slip : float
        Probability, in ``[0, 1)``, that a move goes elsewhere (see the module
        docstring for the rule).
    slip_rule : {"perpendicular", "veer_left"}
        Where a slipped move goes.
    gamma : float
        Discount factor of the MDP the grid turns into.
    name : str
        Shown when printing.

    Examples
    --------
    >>> world = figure1_world()
    >>> world.walk(["→", "↑", "→", "→"]).rewards
    (-1.0, -1.0, -1.0, 5.0)
    """

    layout: tuple[str, ...]
    terminal_rewards: Mapping[str, float]
    step_cost: float = -1.0
    slip: float = 0.0
    slip_rule: str = "perpendicular"
    gamma: float = 1.0
    name: str = "grid world"
    cells: tuple[Cell, ...] = field(init=False, repr=False)
    start: Cell = field(init=False, repr=False)
    terminal_cells: Mapping[Cell, float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        layout = self.layout
        if isinstance(layout, str):
            layout = tuple(line.strip() for line in layout.strip().splitlines() if line.strip())
        else:
            layout = tuple(str(line).strip() for line in layout)
        if not layout or not layout[0]:
            raise ValueError("layout must have at least one row and one column")
        widths = {len(row) for row in layout}
        if len(widths) != 1:
            raise ValueError(
                f"every row of the layout must have the same width, got widths {sorted(widths)} in {layout}"
            )
        if not (0.0 <= float(self.slip) < 1.0):
            raise ValueError(f"slip must lie in [0, 1), got {self.slip}")
        check_choice(self.slip_rule, "slip_rule", SLIP_RULES)
        height = len(layout)
        cells: list[Cell] = []
        terminals: dict[Cell, float] = {}
        starts: list[Cell] = []
        # The text is top row first; y counts upward from the bottom row.
        for y in range(height):
            row = layout[height - 1 - y]
            for x, char in enumerate(row):
                if char == "#":
                    continue
                cells.append((x, y))
                if char == "S":
                    starts.append((x, y))
                elif char != ".":
                    if char not in self.terminal_rewards:
                        raise ValueError(
                            f"cell ({x}, {y}) holds {char!r}, which is not '.', '#', 'S' and has no entry in "
                            f"terminal_rewards {dict(self.terminal_rewards)}"
                        )
                    terminals[(x, y)] = float(self.terminal_rewards[char])
        if len(starts) != 1:
            raise ValueError(f"the layout must contain exactly one start cell 'S', found {len(starts)}: {starts}")
        object.__setattr__(self, "layout", layout)
        object.__setattr__(self, "terminal_rewards", dict(self.terminal_rewards))
        object.__setattr__(self, "cells", tuple(cells))
        object.__setattr__(self, "start", starts[0])
        object.__setattr__(self, "terminal_cells", terminals)
        object.__setattr__(self, "_index", {cell: i for i, cell in enumerate(cells)})

    # ---------------------------------------------------------------- geometry
    @property
    def width(self) -> int:
        return len(self.layout[0])

    @property
    def height(self) -> int:
        return len(self.layout)

    @property
    def n_states(self) -> int:
        return len(self.cells)

    @property
    def n_actions(self) -> int:
        return 4

    def state_index(self, cell: Cell | Sequence[int]) -> int:
        """The state index of cell ``(x, y)``."""
        key = (int(cell[0]), int(cell[1]))
        if key not in self._index:  # type: ignore[attr-defined]
            raise ValueError(
                f"cell {key} is not a cell of this grid "
                f"(walls and cells outside {self.width}x{self.height} are not states)"
            )
        return self._index[key]  # type: ignore[attr-defined]

    def cell(self, state: int) -> Cell:
        """The ``(x, y)`` of state index ``state``."""
        if not 0 <= int(state) < self.n_states:
            raise ValueError(f"state index must be in [0, {self.n_states}), got {state}")
        return self.cells[int(state)]

    def is_terminal(self, cell: Cell) -> bool:
        return tuple(cell) in self.terminal_cells

    def intended_next_cell(self, cell: Cell, action: int | str) -> Cell:
        """Where the move goes without slipping: the neighbour, or ``cell`` itself on a bump."""
        dx, dy = ACTION_MOVES[action_index(action)]
        target = (cell[0] + dx, cell[1] + dy)
        return target if target in self._index else tuple(cell)  # type: ignore[attr-defined]

    def slip_attempts(self, action: int | str) -> list[tuple[int, float]]:
        """The slip rule, once: the directions a move in ``action`` may go, each with its probability.

        ``perpendicular``: the intended direction with ``1 - slip``, each perpendicular one with ``slip / 2``;
        ``veer_left``: the intended direction with ``1 - slip``, a quarter turn counter-clockwise (in the order
        → ↑ ← ↓) with ``slip``.  Directions of probability zero are listed too.

        Examples
        --------
        >>> figure1_world(slip=0.2, slip_rule="veer_left").slip_attempts("→")  # the notes' 80% right, 20% up
        [(0, 0.8), (1, 0.2)]
        """
        a, slip = action_index(action), float(self.slip)
        if self.slip_rule == "perpendicular":
            return [(a, 1.0 - slip), ((a + 1) % 4, slip / 2), ((a + 3) % 4, slip / 2)]
        return [(a, 1.0 - slip), ((a + 1) % 4, slip)]  # veer_left

    def move_outcomes(self, cell: Cell, action: int | str) -> dict[Cell, float]:
        """Next cells of ``action`` from ``cell`` with their probabilities (slip included).

        Examples
        --------
        >>> figure1_world(slip=0.2).move_outcomes((0, 0), "→")  # the slip down bumps into the border
        {(1, 0): 0.8, (0, 1): 0.1, (0, 0): 0.1}
        """
        outcomes: dict[Cell, float] = {}
        for attempted, probability in self.slip_attempts(action):
            if probability > 0:
                landing = self.intended_next_cell(cell, attempted)
                outcomes[landing] = outcomes.get(landing, 0.0) + probability
        return outcomes

    def reward(self, cell: Cell, next_cell: Cell) -> float:
        """Reward of moving from ``cell`` to ``next_cell``: the terminal's reward, else the step cost."""
        return self.terminal_cells.get(tuple(next_cell), float(self.step_cost))

    # ------------------------------------------------------------------- MDP
    def to_mdp(self) -> TabularMDP:
        """The grid as a :class:`~reinforce_edu.mdp.TabularMDP` (terminals absorbing, zero reward).

        The MDP is built in its sparse form (:meth:`TabularMDP.from_sparse
        <reinforce_edu.mdp.TabularMDP.from_sparse>`): at most three next cells
        per move, so a 100x100 grid needs no dense (S, A, S) array.  Outcomes
        that land on the same cell are merged in the order of
        :meth:`move_outcomes`, so the probabilities are the same floats.  The
        MDP is built once per grid and reused.
        """
        cached = self.__dict__.get("_mdp")
        if cached is not None:
            return cached
        n = self.n_states
        cells = np.array(self.cells, dtype=np.int64).reshape(n, 2)
        index = np.full((self.width, self.height), -1, dtype=np.int64)
        index[cells[:, 0], cells[:, 1]] = np.arange(n)
        # neighbour[d, s]: the state a move in direction d lands on (s itself on a bump into a wall or the border).
        neighbour = np.empty((4, n), dtype=np.int64)
        for d, (dx, dy) in enumerate(ACTION_MOVES):
            x, y = cells[:, 0] + dx, cells[:, 1] + dy
            inside = (x >= 0) & (x < self.width) & (y >= 0) & (y < self.height)
            target = np.where(inside, index[np.clip(x, 0, self.width - 1), np.clip(y, 0, self.height - 1)], -1)
            neighbour[d] = np.where(target >= 0, target, np.arange(n))
        terminal = np.zeros(n, dtype=bool)
        entry_reward = np.full(n, float(self.step_cost))
        for cell, reward in self.terminal_cells.items():
            s = self._index[cell]  # type: ignore[attr-defined]
            terminal[s] = True
            entry_reward[s] = reward
        row_list, col_list, prob_list = [], [], []
        states = np.arange(n)
        for a in range(4):
            attempts = [(neighbour[d], p) for d, p in self.slip_attempts(a) if p > 0]
            # Merge outcomes landing on the same state in attempt order, exactly as move_outcomes adds them.
            for k, (target, probability) in enumerate(attempts):
                earlier = np.zeros(n, dtype=bool)
                for previous, _ in attempts[:k]:
                    earlier |= previous == target
                total = np.full(n, probability)
                for later, later_probability in attempts[k + 1:]:
                    total = total + np.where(later == target, later_probability, 0.0)
                first = ~earlier & ~terminal
                row_list.append(states[first] * 4 + a)
                col_list.append(target[first])
                prob_list.append(total[first])
        for a in range(4):  # terminal states are absorbing, with zero reward
            row_list.append(states[terminal] * 4 + a)
            col_list.append(states[terminal])
            prob_list.append(np.ones(int(terminal.sum())))
        rows, cols, probs = (np.concatenate(part) for part in (row_list, col_list, prob_list))
        order = np.lexsort((cols, rows))
        rows, cols, probs = rows[order], cols[order], probs[order]
        transition_rewards = np.where(terminal[rows // 4], 0.0, entry_reward[cols])
        indptr = np.concatenate(([0], np.cumsum(np.bincount(rows, minlength=4 * n))))
        matrix = sp.csr_array((probs, cols, indptr), shape=(4 * n, n))
        initial = np.zeros(n)
        initial[self.state_index(self.start)] = 1.0
        mdp = TabularMDP.from_sparse(
            matrix,
            None,
            self.gamma,
            initial,
            terminal,
            state_names=tuple(f"({x},{y})" for x, y in self.cells),
            action_names=ACTION_ARROWS,
            transition_rewards=transition_rewards,
        )
        object.__setattr__(self, "_mdp", mdp)
        return mdp

    def with_start(self, cell: Cell | Sequence[int]) -> TabularMDP:
        r"""The grid's MDP with every episode starting in ``cell``: :math:`\rho_0` a point mass there.

        The dynamics, rewards and terminals are unchanged (see :meth:`TabularMDP.with_initial
        <reinforce_edu.mdp.TabularMDP.with_initial>`, which this resolves the cell for).
        """
        return self.to_mdp().with_initial(self.state_index(cell))

    def walk(self, actions: Iterable[int | str], start: Cell | None = None) -> Trajectory:
        """The trajectory of a fixed action sequence when no move slips.

        Follows the intended move of each action from ``start`` (default the
        start cell) and stops early if a terminal is entered.  Returns a
        :class:`~reinforce_edu.trajectories.Trajectory` of state indices.
        """
        cell = tuple(self.start if start is None else start)
        states = [self.state_index(cell)]
        taken: list[int] = []
        rewards: list[float] = []
        actions = list(actions)
        for i, action in enumerate(actions):
            if cell in self.terminal_cells:
                raise ValueError(
                    f"the walk entered terminal cell {cell} after {i} actions, but {len(actions)} were given"
                )
            a = action_index(action)
            next_cell = self.intended_next_cell(cell, a)
            taken.append(a)
            rewards.append(self.reward(cell, next_cell))
            states.append(self.state_index(next_cell))
            cell = next_cell
        return Trajectory(tuple(states), tuple(taken), tuple(rewards), terminated=cell in self.terminal_cells)

    # -------------------------------------------------------------- printing
    def render(
        self, policy: np.ndarray | None = None, values: np.ndarray | None = None, path: Sequence[int] | None = None
    ) -> str:
        """The grid as text, top row first.

        With ``policy`` (an (S, A) array) each non-terminal cell shows the arrow
        of its most probable action; with ``values`` (shape (S,)) each cell
        shows its value; ``path`` (state indices) marks visited cells with ``*``.
        Terminal cells show their reward, walls ``#``.
        """
        visited = set(path or ())
        lines = []
        for y in reversed(range(self.height)):
            row = []
            for x in range(self.width):
                cell = (x, y)
                if cell not in self._index:  # type: ignore[attr-defined]
                    text = "#"
                elif cell in self.terminal_cells:
                    text = f"{self.terminal_cells[cell]:+g}"
                else:
                    s = self.state_index(cell)
                    parts = []
                    if cell == self.start and policy is None and values is None:
                        parts.append("S")
                    if policy is not None:
                        parts.append(ACTION_ARROWS[int(np.argmax(np.asarray(policy)[s]))])
                    if values is not None:
                        parts.append(f"{float(np.asarray(values)[s]):.2f}")
                    if s in visited:
                        parts.append("*")
                    text = " ".join(parts) or "."
                row.append(text)
            lines.append(row)
        return grid_text(lines)

    def __str__(self) -> str:
        return self.render()


# ------------------------------------------------------------------ the notes' worlds
FIGURE1_LAYOUT = (
    "PF..",  # y = 3: penalty -1 at (0, 3), +4 at (1, 3)
    "....",  # y = 2
    "...G",  # y = 1: +5 at (3, 1)
    "S...",  # y = 0: start at (0, 0)
)
FIGURE1_REWARDS = {"G": 5.0, "F": 4.0, "P": -1.0}


def figure1_world(slip: float = 0.0, gamma: float = 1.0, slip_rule: str = "perpendicular") -> GridWorld:
    r"""The 4x4 grid world of Figure 1 of the notes.

    Start ``(0, 0)``; the +5 terminal at ``(3, 1)``; a +4 terminal at ``(1, 3)``
    and the -1 "penalty" terminal at ``(0, 3)``, both in the top row and off the
    worked path; step cost -1.  The walk right, up, right, right earns rewards
    -1, -1, -1, +5 and returns 2, 3, 4, 5.

    Why this placement: the figure shows +5 at ``(3, 1)`` and the two others in
    the top row.  The +4 sits at ``(1, 3)`` rather than ``(0, 3)`` because at
    ``(0, 3)`` it would be as close to the start as +5 (a tie at
    :math:`\gamma = 1`, and a win for +4 at :math:`\gamma = 0.99`), whereas the
    exploration story needs +4 to be the trap and +5 the unique best goal; and
    the notes' move from ``(2, 3)`` to the right must land on an ordinary cell
    ``(3, 3)`` with :math:`r = -1`.  The notes' "+5 in one corner" is loose:
    the figure does not put it in a corner, and the book follows the figure.

    Examples
    --------
    The notes' Figure 1: the start ``S`` at (0, 0), the +5 at (3, 1), the +4 and the -1 in the top row.  The walk
    right, up, right, right pays -1, -1, -1, +5, so its returns are 2, 3, 4, 5:

    >>> world = figure1_world()
    >>> print(world.render())
    -1 +4 .  .
    .  .  .  .
    .  .  .  +5
    S  .  .  .
    >>> walk = world.walk("→↑→→")
    >>> walk.rewards, walk.returns()
    ((-1.0, -1.0, -1.0, 5.0), [2.0, 3.0, 4.0, 5.0])
    """
    return GridWorld(
        FIGURE1_LAYOUT, FIGURE1_REWARDS, step_cost=-1.0, slip=slip, slip_rule=slip_rule, gamma=gamma,
        name="Figure 1" if slip == 0 else f"Figure 1, slip {slip:g}",
    )


def slippery_world(slip: float = 0.2, gamma: float = 1.0) -> GridWorld:
    """The Figure 1 world where each move slips perpendicular with total probability ``slip``.

    Examples
    --------
    From the start, "right" slips up or down with probability 0.1 each (down bumps into the border):

    >>> slippery_world().move_outcomes((0, 0), "→")
    {(1, 0): 0.8, (0, 1): 0.1, (0, 0): 0.1}
    """
    return figure1_world(slip=slip, gamma=gamma)


MAZE_LAYOUT = (
    "......#G",
    ".####.#.",
    ".#....#.",
    ".#.####.",
    ".#......",
    ".####.#.",
    "......#P",
    "S.###...",
)


def maze_world(slip: float = 0.0, gamma: float = 1.0) -> GridWorld:
    """An 8x8 maze with walls: +10 at the top-right, a -5 pit at the bottom-right, step cost -1.

    Examples
    --------
    >>> maze = maze_world()
    >>> maze.n_states, maze.start, maze.terminal_cells
    (41, (0, 0), {(7, 1): -5.0, (7, 7): 10.0})
    """
    return GridWorld(MAZE_LAYOUT, {"G": 10.0, "P": -5.0}, step_cost=-1.0, slip=slip, gamma=gamma, name="maze")


def corridor_world(
    length: int = 3, reward: float = 1.0, step_cost: float = 0.0, gamma: float = 1.0, slip: float = 0.0
) -> GridWorld:
    """A 1 x ``length`` corridor: start on the left, a terminal on the right (tiny world for checks).

    Examples
    --------
    >>> corridor = corridor_world(4)
    >>> print(corridor.render())
    S  .  .  +1
    >>> corridor.walk("→→→").returns()
    [1.0, 1.0, 1.0]
    """
    if length < 2:
        raise ValueError(f"a corridor needs length >= 2, got {length}")
    return GridWorld(
        ("S" + "." * (length - 2) + "G",), {"G": reward}, step_cost=step_cost, gamma=gamma, slip=slip,
        name=f"corridor {length}",
    )


def open_grid_world(
    width: int, height: int | None = None, slip: float = 0.2, gamma: float = 1.0, goal_reward: float = 10.0
) -> GridWorld:
    """A ``width`` x ``height`` grid with no walls: start bottom-left, a ``goal_reward`` terminal top-right.

    Every other move pays the step cost -1; moves slip perpendicular with total
    probability ``slip``.  The big worlds of the benchmarks (20x20 to 100x100,
    up to 10^4 states) are built this way; their MDP is sparse.
    """
    height = width if height is None else height
    if int(width) < 1 or int(height) < 1 or int(width) * int(height) < 2:
        raise ValueError(f"an open grid needs at least two cells, got {width}x{height}")
    rows = ["." * width for _ in range(height)]
    rows[0] = rows[0][:-1] + "G"  # the text's first row is the top row
    rows[-1] = "S" + rows[-1][1:]
    return GridWorld(tuple(rows), {"G": goal_reward}, slip=slip, gamma=gamma, name=f"open grid {width}x{height}")


#: Named worlds for the command line and the book.
WORLDS = {
    "figure1": figure1_world,
    "figure1-slippery": slippery_world,
    "maze": maze_world,
}


def make_world(name: str, **kwargs) -> GridWorld:
    """A named world from :data:`WORLDS`.

    Examples
    --------
    >>> make_world("figure1-slippery").slip, sorted(WORLDS)
    (0.2, ['figure1', 'figure1-slippery', 'maze'])
    """
    check_choice(name, "world", sorted(WORLDS))
    return WORLDS[name](**kwargs)


def plus_four_trap_policy(world: GridWorld | None = None) -> np.ndarray:
    r"""The "+4 trap" of chapter 7: a deterministic policy that always heads for the +4 at ``(1, 3)``.

    In the left column go right, in column ``x = 1`` go up, in the two right
    columns go left.  From the start the route is right to ``(1, 0)`` and then
    straight up, three paid moves and the +4 (:math:`G_0 = 1`); the +5 at
    ``(3, 1)`` is never visited.  Chapters 7 and 8 use it.

    Parameters
    ----------
    world : GridWorld, optional
        A world with the Figure 1 layout (any slip, discount or rewards); the
        deterministic Figure 1 world when omitted.

    Returns
    -------
    numpy.ndarray, shape (S, A)
        ``policy[s, a]`` is 1 for the trap's action in state ``s``, 0 otherwise.
    """
    world = figure1_world() if world is None else world
    if not isinstance(world, GridWorld):
        raise TypeError(f"world must be a GridWorld, got {type(world).__name__}")
    if tuple(world.layout) != FIGURE1_LAYOUT:
        raise ValueError(f"the +4 trap is defined on the Figure 1 layout {FIGURE1_LAYOUT}, got {tuple(world.layout)}")
    policy = np.zeros((world.n_states, world.n_actions))
    for s, (x, _) in enumerate(world.cells):
        policy[s, RIGHT if x == 0 else UP if x == 1 else LEFT] = 1.0
    return policy
