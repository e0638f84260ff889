r"""Pictures of grid worlds: the notes' Figure 1 board with policies, paths and returns (the value pictures
draw on it: :mod:`.values`).

Every function draws with matplotlib on an ``ax`` you pass (or on a new
figure), returns what it drew on, and never calls ``plt.show()``: the book's
cells display the returned figure, the tests count its artists.  Nothing is
random, so the same arguments always give the same picture.

Geometry, once for the module: cell ``(x, y)`` is the unit square
:math:`[x, x + 1] \times [y, y + 1]`, so ``(0, 0)`` is the bottom-left cell, as
in :mod:`reinforce_edu.gridworld`.  Actions are drawn in the library's order
``0 = →``, ``1 = ↑``, ``2 = ←``, ``3 = ↓``.

Every artist that carries meaning has a ``gid`` naming its role, so a test (or
a curious reader) can find it with :func:`artists_with_gid`:

=================  ====================================================
gid                what it is
=================  ====================================================
``"cell"``         an ordinary cell (a square patch)
``"terminal"``     a terminal cell, green for a positive reward, red for a negative one
``"wall"``         a wall cell
``"start"``        the start marker (text)
``"reward"``       the reward written in a terminal cell
``"coordinate"``   the ``(x, y)`` label of a cell
``"path"``         one arrow of a drawn trajectory (one per action)
``"bump"``         a move that bumped into a wall or the border (one per bump)
``"return"``       a :math:`G_t` label written in the cell :math:`s_t`
``"value"``        a value written in a cell
``"policy"``       an arrow of a policy (one per action with positive probability)
``"q-triangle"``   one of the four triangles of a Q heatmap cell
``"q-value"``      the number written in a Q triangle
``"best-action"``  the outline of the best triangle(s) of a Q cell
``"highlight"``    the outline of a highlighted cell
=================  ====================================================
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrow, FancyArrowPatch, Rectangle

from ..gridworld import ACTION_ARROWS, ACTION_MOVES, ACTION_NAMES, UP, GridWorld
from ..trajectories import Trajectory
from ._axes import finish, new_or_given_ax
from .description import number, numbers

__all__ = ["artists_with_gid", "draw_grid"]

#: Colours shared by every picture of the module.
COLORS = {
    "cell": "#ffffff",
    "grid": "#9e9e9e",
    "wall": "#3a3a3a",
    "positive": "#a5d6a7",
    "positive_edge": "#2e7d32",
    "negative": "#ef9a9a",
    "negative_edge": "#c62828",
    "start": "#1565c0",
    "path": "#1a3f8f",
    "policy": "#222222",
    "policy_faint": "#b5b5b5",
    "highlight": "#ff8f00",
}

# Where each action's triangle sits in a cell (corners relative to the cell's
# bottom-left) and where its number goes (offset from the centre).
TRIANGLE_CORNERS = (
    ((1, 0), (1, 1)),  # → right
    ((1, 1), (0, 1)),  # ↑ up
    ((0, 1), (0, 0)),  # ← left
    ((0, 0), (1, 0)),  # ↓ down
)


# ---------------------------------------------------------------- validation
def check_world(world: Any) -> GridWorld:
    if not isinstance(world, GridWorld):
        raise TypeError(
            f"world must be a GridWorld (e.g. figure1_world()), got {type(world).__name__}; "
            "a plain TabularMDP has no cells to draw"
        )
    return world


def check_array(world: GridWorld, values: Any, name: str, per_action: bool = False) -> np.ndarray:
    """``values`` as a finite float array of shape (S,), or (S, A) with ``per_action``; else a ``TypeError`` or a
    ``ValueError`` naming the entry and its cell."""
    shape, label = ((world.n_states, world.n_actions), "(S, A)") if per_action else ((world.n_states,), "(S,)")
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of numbers of shape {label} = {shape}") from None
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {label} = {shape}, got {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f"cell {world.cell(index[0])}" + (f", {ACTION_ARROWS[index[1]]}" if per_action else "")
        raise ValueError(f"{name} must be finite, but {name}[{', '.join(map(str, index))}] ({where}) = {array[index]}")
    return array


def check_policy(world: GridWorld, policy: Any) -> np.ndarray:
    array = check_array(world, policy, "policy", per_action=True)
    if (array < 0).any():
        s, a = (int(i) for i in np.argwhere(array < 0)[0])
        raise ValueError(
            f"policy probabilities must be non-negative, but policy[{s}, {a}] (cell {world.cell(s)}) = {array[s, a]}"
        )
    sums = array.sum(axis=1)
    for s, cell in enumerate(world.cells):
        if not world.is_terminal(cell) and abs(sums[s] - 1.0) > 1e-6:
            raise ValueError(
                f"each row policy[s, :] of a non-terminal cell must sum to 1, "
                f"but the row of cell {cell} (state {s}) sums to {float(sums[s])!r}"
            )
    return array


def path_states(world: GridWorld, path: Any) -> tuple[list[int], Trajectory | None]:
    """State indices of ``path`` (a Trajectory or a sequence of state indices)."""
    trajectory = path if isinstance(path, Trajectory) else None
    states = list(path.states) if trajectory is not None else list(path)
    if len(states) == 0:
        raise ValueError("path must contain at least one state")
    for t, s in enumerate(states):
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)):
            raise TypeError(f"path entries must be state indices (int), but path[{t}] = {s!r}")
        if not 0 <= int(s) < world.n_states:
            raise ValueError(f"path[{t}] = {s} is not a state index of this grid (valid: 0 to {world.n_states - 1})")
    return [int(s) for s in states], trajectory


def format_number(value: float, decimals: int = 2) -> str:
    """``2`` for a whole number, ``3.72`` otherwise, with a true minus sign."""
    if abs(value - round(value)) < 1e-9:
        text = f"{int(round(value))}"
    else:
        text = f"{value:.{decimals}f}"
    return text.replace("-", "\u2212")


# ------------------------------------------------------------------ drawing
def artists_with_gid(container: Axes | Figure, gid: str) -> list:
    """Every artist of an Axes (or of all Axes of a Figure) whose ``gid`` is ``gid``."""
    axes = container.axes if isinstance(container, Figure) else [container]
    found = []
    for ax in axes:
        found.extend(a for a in ax.get_children() if a.get_gid() == gid)
    return found


def cell_center(cell: tuple[int, int]) -> np.ndarray:
    return np.array([cell[0] + 0.5, cell[1] + 0.5])


def draw_board(
    ax: Axes,
    world: GridWorld,
    fill: dict[tuple[int, int], Any] | None = None,
    show_coordinates: bool = True,
    show_start: bool = True,
    reward_fontsize: float = 14,
    start_label: bool = True,
) -> None:
    """Cells, walls and terminals with their rewards; ``fill`` overrides ordinary cell colours."""
    fill = fill or {}
    for y in range(world.height):
        for x in range(world.width):
            cell = (x, y)
            if cell not in world.cells:
                ax.add_patch(Rectangle(cell, 1, 1, facecolor=COLORS["wall"], edgecolor=COLORS["grid"], lw=1,
                                       gid="wall"))
                continue
            if world.is_terminal(cell):
                reward = world.terminal_cells[cell]
                if reward >= 0:
                    face, edge = COLORS["positive"], COLORS["positive_edge"]
                else:
                    face, edge = COLORS["negative"], COLORS["negative_edge"]
                ax.add_patch(Rectangle(cell, 1, 1, facecolor=face, edgecolor=COLORS["grid"], lw=1, gid="terminal"))
                ax.add_patch(Rectangle((x + 0.04, y + 0.04), 0.92, 0.92, fill=False, edgecolor=edge, lw=2))
                ax.text(x + 0.5, y + 0.5, f"{reward:+g}".replace("-", "\u2212"), ha="center", va="center",
                        fontsize=reward_fontsize, fontweight="bold", color=edge, gid="reward")
            else:
                ax.add_patch(Rectangle(cell, 1, 1, facecolor=fill.get(cell, COLORS["cell"]), edgecolor=COLORS["grid"],
                                       lw=1, gid="cell"))
            if show_coordinates:
                ax.text(x + 0.05, y + 0.95, f"({x}, {y})", ha="left", va="top", fontsize=7, color="#555555",
                        gid="coordinate")
    if show_start:
        x, y = world.start
        ax.add_patch(Rectangle((x + 0.03, y + 0.03), 0.94, 0.94, fill=False, edgecolor=COLORS["start"], lw=2.5,
                               zorder=5))
        if start_label:
            ax.text(x + 0.94, y + 0.94, "start", ha="right", va="top", fontsize=7, color=COLORS["start"],
                    fontweight="bold", gid="start",
                    bbox=dict(boxstyle="round,pad=0.12", facecolor="white", edgecolor="none", alpha=0.9))
    ax.set_xlim(0, world.width)
    ax.set_ylim(0, world.height)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def draw_policy(ax: Axes, world: GridWorld, policy: np.ndarray, colors: dict | None = None,
                 length: float = 0.3) -> None:
    """One arrow per action with positive probability, its length proportional to :math:`\\pi(a \\mid s)`.

    ``colors`` maps a cell to its arrow colour (default dark grey everywhere).
    """
    colors = colors or {}
    for s, cell in enumerate(world.cells):
        if world.is_terminal(cell):
            continue
        center = cell_center(cell)
        color = colors.get(cell, COLORS["policy"])
        for a, probability in enumerate(policy[s]):
            if probability <= 1e-12:
                continue
            dx, dy = ACTION_MOVES[a]
            size = length * float(probability)
            ax.add_patch(FancyArrow(
                center[0], center[1], dx * size, dy * size, width=0.025, head_width=0.1 * max(probability, 0.4),
                head_length=0.08 * max(probability, 0.4), length_includes_head=True, color=color, gid="policy",
            ))


def draw_highlight(ax: Axes, world: GridWorld, highlight: Iterable[Any]) -> None:
    for item in highlight:
        cell = world.cell(int(item)) if isinstance(item, (int, np.integer)) else tuple(item)
        world.state_index(cell)  # raises a ValueError naming the cell if it is not a cell
        ax.add_patch(Rectangle((cell[0] + 0.02, cell[1] + 0.02), 0.96, 0.96, fill=False,
                               edgecolor=COLORS["highlight"], lw=3.5, gid="highlight", zorder=5))


def draw_grid(
    world: GridWorld,
    ax: Axes | None = None,
    path: Trajectory | Sequence[int] | None = None,
    returns: Sequence[float] | bool | None = None,
    values: Any = None,
    policy: Any = None,
    title: str | None = None,
    gamma: float | None = None,
    show_coordinates: bool = True,
    show_start: bool = True,
    highlight: Iterable[Any] = (),
    path_color: str = COLORS["path"],
    figsize: tuple[float, float] = (4.8, 4.8),
) -> Axes:
    r"""Draw a grid world the way the notes' Figure 1 does.

    Ordinary cells are white with their ``(x, y)`` coordinates, walls dark,
    terminal cells green (positive reward) or red (negative) with the reward
    written in them, and the start cell outlined in blue.  Optionally a
    trajectory is drawn as arrows, with its return :math:`G_t` (equation
    ``eq-return``) written in the cell :math:`s_t` where it was collected.

    Parameters
    ----------
    world : GridWorld
        The world to draw (for instance ``figure1_world()``).
    ax : matplotlib Axes, optional
        Where to draw; a new ``figsize`` figure when omitted.
    path : Trajectory or sequence of int, optional
        A trajectory (``states`` has ``T + 1`` entries) or a list of state
        indices.  Each move is an arrow from :math:`s_t` to :math:`s_{t+1}`; a
        move that bumps (:math:`s_{t+1} = s_t`) is a short arrow ending in a
        bar at the cell's edge, in the direction of the action when ``path`` is
        a Trajectory.
    returns : sequence of float of length T, or True, optional
        ``returns[t]`` is :math:`G_t`, written as ":math:`G_t = \ldots`" in cell
        :math:`s_t`.  ``True`` computes them from the Trajectory ``path`` with
        discount ``gamma``.  A cell visited several times lists each visit.
    values : array_like, shape (S,), optional
        ``values[s]`` written at the bottom of each non-terminal cell.
    policy : array_like, shape (S, A), optional
        ``policy[s, a]`` is :math:`\pi(a \mid s)`; drawn as arrows whose length
        is proportional to the probability (a deterministic policy shows one
        arrow per cell), in light grey when a ``path`` is drawn too.
    title : str, optional
    gamma : float, optional
        Discount used with ``returns=True`` (default: the world's ``gamma``).
    show_coordinates, show_start : bool
        Write ``(x, y)`` in each cell; mark the start cell.
    highlight : iterable of cells ``(x, y)`` or state indices
        Cells outlined in orange (for instance where two policies differ).
    path_color : str
        Colour of the trajectory arrows.
    figsize : (float, float)
        Size of the new figure when ``ax`` is omitted.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn on (``ax.figure`` is the figure).

    Raises
    ------
    TypeError
        When ``world`` is not a GridWorld, ``ax`` not an Axes, or a path entry not an int.
    ValueError
        When an array has the wrong shape or non-finite entries, a path state
        is out of range, ``returns`` does not have one entry per move, or
        ``returns=True`` without a Trajectory.

    Examples
    --------
    >>> world = figure1_world()
    >>> ax = draw_grid(world, path=world.walk("→↑→→"), returns=True)
    >>> sorted(t.get_text() for t in artists_with_gid(ax, "return"))
    ['$G_{0} = 2$', '$G_{1} = 3$', '$G_{2} = 4$', '$G_{3} = 5$']
    """
    world = check_world(world)
    values_array = None if values is None else check_array(world, values, "values")
    policy_array = None if policy is None else check_policy(world, policy)
    states: list[int] = []
    trajectory = None
    if path is not None:
        states, trajectory = path_states(world, path)
    returns_list = check_returns(world, returns, path, states, trajectory, gamma)
    ax = new_or_given_ax(ax, figsize)
    draw_board(ax, world, show_coordinates=show_coordinates, show_start=show_start)
    if values_array is not None:
        draw_values(ax, world, values_array)
    if policy_array is not None:
        # Under a path, the policy's arrows step back to light grey so the path stays readable.
        faint = {cell: COLORS["policy_faint"] for cell in world.cells} if path is not None else None
        draw_policy(ax, world, policy_array, colors=faint)
    draw_path(ax, world, states, trajectory, path_color)
    if returns_list is not None:
        draw_returns(ax, world, states, returns_list, path_color)
    draw_highlight(ax, world, highlight)
    text = [describe_world(world, full=policy_array is None and values_array is None and not states)]
    if policy_array is not None:
        text.append(describe_policy(world, policy_array))
    if states:
        route = greedy_route(world, policy_array)[0] if policy_array is not None else None
        if (trajectory is not None and route is not None and list(trajectory.actions) == route
                and world.is_terminal(world.cell(states[-1])) and returns_list is None):
            # the episode is the route just described: said once
            text.append("The path follows them.")
        else:
            text.append(describe_path(world, states, trajectory, returns_list))
    if values_array is not None:
        text.append(describe_values(world, values_array, "Values"))
    if highlight:
        text.append("Outlined: " + ", ".join(str(world.cell(int(h)) if isinstance(h, (int, np.integer)) else
                                                   tuple(h)) for h in highlight) + ".")
    return finish(ax, title, " ".join(text))


# ------------------------------------------------------------- descriptions
def cell_text(cell: Sequence[int]) -> str:
    return f"({cell[0]}, {cell[1]})"


def arrows(actions: Sequence[int]) -> str:
    """Actions in words, a run of three or more written once with its count: ``right, up, right, right``,
    ``right 12 times`` (words, not arrows: a screen reader reads "→" as "rightwards arrow")."""
    runs: list[list[int]] = []
    for a in actions:
        if runs and runs[-1][0] == a:
            runs[-1][1] += 1
        else:
            runs.append([a, 1])
    return ", ".join(f"{ACTION_NAMES[a]} {n} times" if n >= 3 else ", ".join([ACTION_NAMES[a]] * n) for a, n in runs)


def times(count: int) -> str:
    """``once``, ``twice``, ``3 times``."""
    return {1: "once", 2: "twice"}.get(count, f"{count} times")


def signed(value: float) -> str:
    """A reward with its sign: ``+5``, ``−1``, ``0``."""
    return ("+" if value > 0 else "") + number(value)


def describe_world(world: GridWorld, full: bool = True) -> str:
    """One sentence: the grid's size, start, terminals with their rewards (unless ``full`` is False, for a
    picture whose path, policy or values say where the exits are), walls, step cost and slip."""
    if not full:
        text = f"A {world.width} by {world.height} grid, start {cell_text(world.start)}, " \
               f"other moves {signed(world.step_cost)}"
        rewards = set(world.terminal_cells.values())
        if len(rewards) == 1 and len(world.terminal_cells) > 1:  # not the book's exits: say so
            text += f", every exit pays {signed(rewards.pop())}"
        return text + (f", slip {number(world.slip)}." if world.slip > 0 else ".")
    terminals = ", ".join(f"{signed(r)} at {cell_text(c)}" for c, r in sorted(world.terminal_cells.items(),
                                                                                key=lambda item: -item[1]))
    walls = [(x, y) for y in range(world.height) for x in range(world.width) if (x, y) not in world.cells]
    text = f"A {world.width} by {world.height} grid, start {cell_text(world.start)}, terminals {terminals}"
    if walls:
        text += ", walls at " + ", ".join(cell_text(c) for c in walls)
    text += f", other moves {signed(world.step_cost)}"
    if world.slip > 0:
        text += f", slip {number(world.slip)}"
    return text + "."


def greedy_route(world: GridWorld, policy: np.ndarray, limit: int | None = None) -> tuple[list[int], str]:
    """The actions met following each cell's most likely action (intended moves) from the start, and how the
    route ends: in a terminal, in a loop, or at ``limit`` moves."""
    limit = limit or world.n_states
    cell, seen, actions = world.start, {world.start}, []
    while len(actions) < limit:
        if world.is_terminal(cell):
            return actions, f"the {signed(world.terminal_cells[cell])} terminal at {cell_text(cell)}"
        action = int(np.argmax(policy[world.state_index(cell)]))
        actions.append(action)
        before, cell = cell, world.intended_next_cell(cell, action)
        if cell == before:
            actions.pop()  # the move into the wall is not a step of the route
            return actions, f"{cell_text(cell)}, where it keeps bumping into the wall"
        if cell in seen and not world.is_terminal(cell):
            return actions, f"a loop back to {cell_text(cell)}"
        seen.add(cell)
    if world.is_terminal(cell):
        return actions, f"the {signed(world.terminal_cells[cell])} terminal at {cell_text(cell)}"
    return actions, f"{cell_text(cell)} after {limit} moves"


def describe_policy(world: GridWorld, policy: np.ndarray) -> str:
    """The policy as arrows: deterministic or not, and where following its likeliest action leads from the start."""
    live = [s for s, c in enumerate(world.cells) if not world.is_terminal(c)]
    deterministic = all(np.isclose(policy[s].max(), 1.0) for s in live)
    actions, end = greedy_route(world, policy)
    route = arrows(actions) or "no move"
    if ", " in route:  # "right 3 times, then up"
        head, _, tail = route.rpartition(", ")
        route = f"{head}, then {tail},"
    if deterministic:
        return f"Arrows lead from the start {route} to {end}."
    return f"Policy arrows as long as their probabilities; the likeliest lead from the start {route} to {end}."


def describe_path(world: GridWorld, states: list[int], trajectory: Trajectory | None,
                  returns: list[float] | None) -> str:
    """The drawn path: its moves (as arrows for a Trajectory), bumps, where it ends, and its returns."""
    moves = len(states) - 1
    end = world.cell(states[-1])
    where = f"the {signed(world.terminal_cells[end])} terminal at {cell_text(end)}" if world.is_terminal(end) else \
        cell_text(end)
    bumps = sum(states[t] == states[t + 1] for t in range(moves))
    if world.is_terminal(end):
        text = f"A path of {moves} move{'s' if moves != 1 else ''} from {cell_text(world.cell(states[0]))} to {where}"
        if trajectory is not None and moves <= 16:
            text += ": " + arrows(trajectory.actions)
        if bumps:
            text += f", bumping into a wall {times(bumps)}"
    else:  # an episode that never arrived: cut off
        text = f"A path from {cell_text(world.cell(states[0]))} cut off after {moves} moves at {where}"
        if bumps:
            text += f", having bumped into a wall {times(bumps)}"
    text += "."
    if returns:
        last = len(returns) - 1
        if len(returns) <= 6:
            text += f" Returns G_0 to G_{last}: {numbers(returns)}."
        else:
            text += f" Returns from G_0 = {number(returns[0])} to G_{last} = {number(returns[-1])}"
            if min(returns) < min(returns[0], returns[-1]) or max(returns) > max(returns[0], returns[-1]):
                text += f", lowest {number(min(returns))}, highest {number(max(returns))}"
            text += "."
    return text


def describe_values(world: GridWorld, values: np.ndarray, name: str) -> str:
    """The range of ``values`` over the non-terminal cells, with the cells where it is lowest and highest."""
    live = [s for s, c in enumerate(world.cells) if not world.is_terminal(c)]
    if not live:
        return ""
    low, high = min(live, key=lambda s: values[s]), max(live, key=lambda s: values[s])
    start = world.state_index(world.start)
    text = (f"{name[:1].upper() + name[1:]} from {number(values[low])} at {cell_text(world.cell(low))} to "
            f"{number(values[high])} at {cell_text(world.cell(high))}")
    if not world.is_terminal(world.start) and start not in (low, high):
        text += f"; {number(values[start])} at the start"
    return text + "."


def check_returns(
    world: GridWorld, returns: Any, path: Any, states: list[int], trajectory: Trajectory | None, gamma: float | None,
) -> list[float] | None:
    """The :math:`G_t` labels of :func:`draw_grid`: computed (``returns=True``), given and checked, or None."""
    if returns is True:
        if trajectory is None:
            raise ValueError(
                "returns=True computes G_t from a Trajectory, but path is not a Trajectory; pass the returns as a list"
            )
        return trajectory.returns(world.gamma if gamma is None else gamma)
    if returns is None or returns is False:
        return None
    returns_list = [float(g) for g in returns]
    if path is None:
        raise ValueError("returns are written in the cells of a path; pass path= as well")
    if len(returns_list) != len(states) - 1:
        raise ValueError(
            f"returns must have one entry per move of the path (G_t for t = 0..T-1): the path has "
            f"{len(states) - 1} moves, got {len(returns_list)} returns"
        )
    return returns_list


def draw_values(ax: Axes, world: GridWorld, values: np.ndarray) -> None:
    """``values[s]`` written at the bottom of each non-terminal cell."""
    for s, cell in enumerate(world.cells):
        if not world.is_terminal(cell):
            ax.text(cell[0] + 0.5, cell[1] + 0.1, format_number(values[s]), ha="center", va="bottom",
                    fontsize=9, color="#333333", gid="value")


def draw_path(
    ax: Axes, world: GridWorld, states: list[int], trajectory: Trajectory | None, path_color: str,
) -> None:
    """One arrow per move :math:`s_t \\to s_{t+1}` of a path, a short barred arrow for a bump."""
    # Each arrow is drawn across the border between the two cells, so that the middle of every
    # cell stays free for its G_t label.  A move made again is shifted sideways.
    traversals: dict[tuple[int, int], int] = {}
    for t in range(len(states) - 1):
        here, there = world.cell(states[t]), world.cell(states[t + 1])
        center = cell_center(here)
        if here == there:  # a bump: the move ended where it began
            action = trajectory.actions[t] if trajectory is not None else UP
            direction = np.array(ACTION_MOVES[action], dtype=float)
            key = (states[t], -1 - action)
        else:
            direction = cell_center(there) - center
            direction = direction / np.linalg.norm(direction)
            key = (states[t], states[t + 1])
        k = traversals.get(key, 0)
        traversals[key] = k + 1
        side = np.array([-direction[1], direction[0]]) * min(0.06 + 0.08 * k, 0.34)
        if here == there:
            ax.add_patch(FancyArrowPatch(
                tuple(center + 0.28 * direction + side), tuple(center + 0.47 * direction + side), arrowstyle="-[",
                mutation_scale=6, color=path_color, lw=1.6, gid="bump", zorder=4,
            ))
        else:
            ax.add_patch(FancyArrowPatch(
                tuple(center + 0.3 * direction + side), tuple(cell_center(there) - 0.3 * direction + side),
                arrowstyle="-|>", mutation_scale=13, shrinkA=0, shrinkB=0, color=path_color, lw=1.8, gid="path",
                zorder=4,
            ))


def draw_returns(ax: Axes, world: GridWorld, states: list[int], returns: list[float], path_color: str) -> None:
    """``G_t = ...`` written in the cell :math:`s_t`; a cell visited more than three times lists two and a count."""
    labels: dict[int, list[str]] = {}
    for t, g in enumerate(returns):
        labels.setdefault(states[t], []).append(f"$G_{{{t}}} = {format_number(g)}$".replace("\u2212", "-"))
    for s, texts in labels.items():
        x, y = world.cell(s)
        shown = texts if len(texts) <= 3 else texts[:2] + [f"(+{len(texts) - 2} more)"]
        for i, text in enumerate(shown):
            offset = 0.12 * ((len(shown) - 1) / 2 - i)
            ax.text(x + 0.5, y + 0.5 + offset, text, ha="center", va="center", fontsize=9 if len(shown) == 1 else 7.5,
                    color=path_color, gid="return" if not text.startswith("(+") else "return-more", zorder=6)


def contrast_color(rgba: Sequence[float]) -> str:
    """Black text on light colours, white on dark ones."""
    r, g, b = rgba[:3]
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "white"
