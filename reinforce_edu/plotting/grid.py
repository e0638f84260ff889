r"""Pictures of grid worlds: the notes' Figure 1, value and Q heatmaps, Bellman sweeps.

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

import math
from typing import Any, Iterable, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrow, FancyArrowPatch, Polygon, Rectangle

from ..gridworld import ACTION_ARROWS, ACTION_MOVES, UP, GridWorld
from ..returns import discount_powers
from ..trajectories import Trajectory
from ._axes import add_colorbar, color_scale, finish, new_or_given_ax

__all__ = [
    "artists_with_gid",
    "draw_grid",
    "plot_value_heatmap",
    "plot_q_heatmap",
    "plot_bellman_sweeps",
    "plot_discount_weights",
    "plot_action_bars",
]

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
_TRIANGLE_CORNERS = (
    ((1, 0), (1, 1)),  # → right
    ((1, 1), (0, 1)),  # ↑ up
    ((0, 1), (0, 0)),  # ← left
    ((0, 0), (1, 0)),  # ↓ down
)


# ---------------------------------------------------------------- validation
def _check_world(world: Any) -> GridWorld:
    if not isinstance(world, GridWorld):
        raise TypeError(
            f"world must be a GridWorld (e.g. figure1_world()), got {type(world).__name__}; "
            "a plain TabularMDP has no cells to draw"
        )
    return world


def _check_state_array(world: GridWorld, values: Any, name: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of numbers of shape (S,) = ({world.n_states},)") from None
    if array.shape != (world.n_states,):
        raise ValueError(f"{name} must have shape (S,) = ({world.n_states},), got {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        s = int(np.argmax(bad))
        raise ValueError(f"{name} must be finite, but {name}[{s}] (cell {world.cell(s)}) = {array[s]}")
    return array


def _check_state_action_array(world: GridWorld, table: Any, name: str) -> np.ndarray:
    try:
        array = np.asarray(table, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of numbers of shape (S, A) = ({world.n_states}, 4)") from None
    if array.shape != (world.n_states, world.n_actions):
        raise ValueError(f"{name} must have shape (S, A) = ({world.n_states}, {world.n_actions}), got {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        s, a = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} must be finite, but {name}[{s}, {a}] (cell {world.cell(s)}, {ACTION_ARROWS[a]}) = {array[s, a]}"
        )
    return array


def _check_policy(world: GridWorld, policy: Any) -> np.ndarray:
    array = _check_state_action_array(world, policy, "policy")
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


def _path_states(world: GridWorld, path: Any) -> tuple[list[int], Trajectory | None]:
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


def _format_number(value: float, decimals: int = 2) -> str:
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


def _cell_center(cell: tuple[int, int]) -> np.ndarray:
    return np.array([cell[0] + 0.5, cell[1] + 0.5])


def _draw_board(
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


def _draw_policy(ax: Axes, world: GridWorld, policy: np.ndarray, colors: dict | None = None,
                 length: float = 0.3) -> None:
    """One arrow per action with positive probability, its length proportional to :math:`\\pi(a \\mid s)`.

    ``colors`` maps a cell to its arrow colour (default dark grey everywhere).
    """
    colors = colors or {}
    for s, cell in enumerate(world.cells):
        if world.is_terminal(cell):
            continue
        center = _cell_center(cell)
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


def _draw_highlight(ax: Axes, world: GridWorld, highlight: Iterable[Any]) -> None:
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
    world = _check_world(world)
    values_array = None if values is None else _check_state_array(world, values, "values")
    policy_array = None if policy is None else _check_policy(world, policy)
    states: list[int] = []
    trajectory = None
    if path is not None:
        states, trajectory = _path_states(world, path)
    returns_list = _check_returns(world, returns, path, states, trajectory, gamma)
    ax = new_or_given_ax(ax, figsize)
    _draw_board(ax, world, show_coordinates=show_coordinates, show_start=show_start)
    if values_array is not None:
        _draw_values(ax, world, values_array)
    if policy_array is not None:
        # Under a path, the policy's arrows step back to light grey so the path stays readable.
        faint = {cell: COLORS["policy_faint"] for cell in world.cells} if path is not None else None
        _draw_policy(ax, world, policy_array, colors=faint)
    _draw_path(ax, world, states, trajectory, path_color)
    if returns_list is not None:
        _draw_returns(ax, world, states, returns_list, path_color)
    _draw_highlight(ax, world, highlight)
    return finish(ax, title)


def _check_returns(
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


def _draw_values(ax: Axes, world: GridWorld, values: np.ndarray) -> None:
    """``values[s]`` written at the bottom of each non-terminal cell."""
    for s, cell in enumerate(world.cells):
        if not world.is_terminal(cell):
            ax.text(cell[0] + 0.5, cell[1] + 0.1, _format_number(values[s]), ha="center", va="bottom",
                    fontsize=9, color="#333333", gid="value")


def _draw_path(
    ax: Axes, world: GridWorld, states: list[int], trajectory: Trajectory | None, path_color: str,
) -> None:
    """One arrow per move :math:`s_t \\to s_{t+1}` of a path, a short barred arrow for a bump."""
    # Each arrow is drawn across the border between the two cells, so that the middle of every
    # cell stays free for its G_t label.  A move made again is shifted sideways.
    traversals: dict[tuple[int, int], int] = {}
    for t in range(len(states) - 1):
        here, there = world.cell(states[t]), world.cell(states[t + 1])
        center = _cell_center(here)
        if here == there:  # a bump: the move ended where it began
            action = trajectory.actions[t] if trajectory is not None else UP
            direction = np.array(ACTION_MOVES[action], dtype=float)
            key = (states[t], -1 - action)
        else:
            direction = _cell_center(there) - center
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
                tuple(center + 0.3 * direction + side), tuple(_cell_center(there) - 0.3 * direction + side),
                arrowstyle="-|>", mutation_scale=13, shrinkA=0, shrinkB=0, color=path_color, lw=1.8, gid="path",
                zorder=4,
            ))


def _draw_returns(ax: Axes, world: GridWorld, states: list[int], returns: list[float], path_color: str) -> None:
    """``G_t = ...`` written in the cell :math:`s_t`; a cell visited more than three times lists two and a count."""
    labels: dict[int, list[str]] = {}
    for t, g in enumerate(returns):
        labels.setdefault(states[t], []).append(f"$G_{{{t}}} = {_format_number(g)}$".replace("\u2212", "-"))
    for s, texts in labels.items():
        x, y = world.cell(s)
        shown = texts if len(texts) <= 3 else texts[:2] + [f"(+{len(texts) - 2} more)"]
        for i, text in enumerate(shown):
            offset = 0.12 * ((len(shown) - 1) / 2 - i)
            ax.text(x + 0.5, y + 0.5 + offset, text, ha="center", va="center", fontsize=9 if len(shown) == 1 else 7.5,
                    color=path_color, gid="return" if not text.startswith("(+") else "return-more", zorder=6)


def _contrast_color(rgba: Sequence[float]) -> str:
    """Black text on light colours, white on dark ones."""
    r, g, b = rgba[:3]
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "white"


def plot_value_heatmap(
    world: GridWorld,
    values: Any,
    policy: Any = None,
    ax: Axes | None = None,
    title: str | None = None,
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    show_values: bool = True,
    colorbar: bool = True,
    decimals: int = 2,
    highlight: Iterable[Any] = (),
    figsize: tuple[float, float] = (4.8, 4.2),
) -> Axes:
    r"""A heatmap of state values :math:`V(s)`, with the arrows of a policy on top.

    Non-terminal cells are coloured by ``values[s]``; terminal cells keep the
    terminal colours of :func:`draw_grid` (their value is zero by the
    library's convention, so they would only flatten the colour scale).

    Parameters
    ----------
    world : GridWorld
    values : array_like, shape (S,)
        ``values[s]`` is :math:`V(s)`.
    policy : array_like, shape (S, A), optional
        ``policy[s, a]`` is :math:`\pi(a \mid s)`, drawn as arrows (for a
        greedy policy, one arrow per cell).
    ax : matplotlib Axes, optional
    title : str, optional
    cmap : str
        A matplotlib colour map name.
    vmin, vmax : float, optional
        Colour range (default: the range of the non-terminal values), so that
        two heatmaps can share a scale.
    show_values : bool
        Write each value in its cell with ``decimals`` decimals.
    colorbar : bool
        Add a colour bar labelled :math:`V(s)`.
    highlight : iterable of cells or state indices
        Cells outlined in orange.
    figsize : (float, float)

    Returns
    -------
    matplotlib.axes.Axes
    """
    world = _check_world(world)
    values = _check_state_array(world, values, "values")
    policy_array = None if policy is None else _check_policy(world, policy)
    ax = new_or_given_ax(ax, figsize)
    live = [s for s, cell in enumerate(world.cells) if not world.is_terminal(cell)]
    norm, colormap = color_scale(values[live] if live else np.zeros(1), vmin, vmax, cmap)
    fill = {world.cell(s): colormap(norm(values[s])) for s in live}
    _draw_board(ax, world, fill=fill, show_coordinates=False)
    if show_values:
        for s in live:
            cell = world.cell(s)
            # Top-left corner: the policy arrows start at the centre and never reach it.
            ax.text(cell[0] + 0.06, cell[1] + 0.94, _format_number(values[s], decimals), ha="left", va="top",
                    fontsize=10, color=_contrast_color(fill[cell]), gid="value")
    if policy_array is not None:
        # Each arrow in black or white, whichever reads better on its cell's colour.
        _draw_policy(ax, world, policy_array, colors={cell: _contrast_color(color) for cell, color in fill.items()})
    _draw_highlight(ax, world, highlight)
    if colorbar:
        add_colorbar(ax, norm, colormap, r"$V(s)$")
    return finish(ax, title)


def plot_q_heatmap(
    world: GridWorld,
    action_values: Any,
    ax: Axes | None = None,
    title: str | None = None,
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    show_values: bool = True,
    show_best: bool = True,
    colorbar: bool = True,
    decimals: int = 1,
    figsize: tuple[float, float] = (5.6, 4.8),
) -> Axes:
    r"""Action values :math:`Q(s, a)`: each cell split into four triangles, one per action.

    The triangle pointing right holds :math:`Q(s, \rightarrow)`, the one
    pointing up :math:`Q(s, \uparrow)`, and so on; its colour and the number
    in it are the value.  The best action(s) of each cell are outlined.

    Parameters
    ----------
    world : GridWorld
    action_values : array_like, shape (S, A)
        ``action_values[s, a]`` is :math:`Q(s, a)`.
    ax : matplotlib Axes, optional
    title : str, optional
    cmap : str
    vmin, vmax : float, optional
        Colour range (default: the range over non-terminal cells).
    show_values : bool
        Write the four numbers in each cell with ``decimals`` decimals.
    show_best : bool
        Outline the triangle(s) within ``1e-9`` of :math:`\max_a Q(s, a)`.
    colorbar : bool
    figsize : (float, float)

    Returns
    -------
    matplotlib.axes.Axes
    """
    world = _check_world(world)
    action_values = _check_state_action_array(world, action_values, "action_values")
    ax = new_or_given_ax(ax, figsize)
    live = [s for s, cell in enumerate(world.cells) if not world.is_terminal(cell)]
    norm, colormap = color_scale(action_values[live] if live else np.zeros((1, 4)), vmin, vmax, cmap)
    # The start cell keeps its blue outline but no label, which would cover the number of its ↑ triangle.
    _draw_board(ax, world, show_coordinates=False, reward_fontsize=12, start_label=False)
    for s in live:
        x, y = world.cell(s)
        center = (x + 0.5, y + 0.5)
        best = action_values[s].max()
        for a in range(world.n_actions):
            (c1x, c1y), (c2x, c2y) = _TRIANGLE_CORNERS[a]
            color = colormap(norm(action_values[s, a]))
            ax.add_patch(Polygon([center, (x + c1x, y + c1y), (x + c2x, y + c2y)], closed=True, facecolor=color,
                                 edgecolor="white", lw=0.8, gid="q-triangle"))
            if show_best and action_values[s, a] >= best - 1e-9:
                ax.add_patch(Polygon([center, (x + c1x, y + c1y), (x + c2x, y + c2y)], closed=True, fill=False,
                                     edgecolor="#ff6f00", lw=2.2, gid="best-action", zorder=3))
            if show_values:
                dx, dy = ACTION_MOVES[a]
                ax.text(x + 0.5 + 0.3 * dx, y + 0.5 + 0.3 * dy, _format_number(action_values[s, a], decimals),
                        ha="center", va="center", fontsize=7, color=_contrast_color(color), gid="q-value", zorder=4)
    if colorbar:
        add_colorbar(ax, norm, colormap, r"$Q(s, a)$")
    return finish(ax, title)


def plot_bellman_sweeps(
    result: Any,
    world: GridWorld | None = None,
    states: Sequence[Any] | None = None,
    title: str | None = None,
    figsize: tuple[float, float] = (10.0, 3.8),
) -> Figure:
    r"""How an iterative Bellman solver converges, sweep by sweep.

    Left: :math:`V_k(s)` against the sweep number :math:`k` for the chosen
    states (``result.history[k, s]``).  Right: the largest change of a sweep,
    :math:`\Delta_k = \max_s |V_{k+1}(s) - V_k(s)|` (``result.deltas``), on a
    log scale.  A sweep that changed nothing (:math:`\Delta_k = 0`, which
    happens in a deterministic world once the values are exact) cannot sit on
    a log axis; it is marked with a triangle on the bottom edge.

    Parameters
    ----------
    result : SweepResult or SolveResult
        From :func:`~reinforce_edu.solvers.value_iteration` with ``keep_history=True`` (or
        :func:`~reinforce_edu.solvers.solve` with it) or
        :func:`~reinforce_edu.values.iterative_policy_evaluation`.
    world : GridWorld, optional
        Used to name states by their cells; also lets ``states`` be cells.
    states : sequence of int or of (x, y), optional
        Which states to plot on the left (default: every non-terminal state
        when ``world`` is given, else every state).
    title : str, optional
        A title over both panels.
    figsize : (float, float)

    Returns
    -------
    matplotlib.figure.Figure
        With two axes, ``fig.axes[0]`` (values) and ``fig.axes[1]`` (changes).
    """
    history = getattr(result, "history", None)
    deltas = getattr(result, "deltas", None)
    if history is None or deltas is None:
        raise TypeError(
            f"result must have .history and .deltas (a SweepResult from value_iteration(..., keep_history=True) or "
            f"iterative_policy_evaluation), got {type(result).__name__}"
        )
    history = np.asarray(history, dtype=np.float64)
    deltas = np.asarray(deltas, dtype=np.float64)
    if history.ndim != 2 or len(history) != len(deltas) + 1:
        raise ValueError(
            f"result.history must have shape (K + 1, S) with K = len(result.deltas) = {len(deltas)}, "
            f"got {history.shape}"
        )
    n_states = history.shape[1]
    if world is not None:
        world = _check_world(world)
        if world.n_states != n_states:
            raise ValueError(f"world has {world.n_states} states but result.history has {n_states} columns")
    if states is None:
        chosen = [s for s in range(n_states) if world is None or not world.is_terminal(world.cell(s))]
    else:
        chosen = []
        for item in states:
            if isinstance(item, (int, np.integer)) and not isinstance(item, bool):
                if not 0 <= int(item) < n_states:
                    raise ValueError(f"state {item} is out of range: valid indices are 0 to {n_states - 1}")
                chosen.append(int(item))
            else:
                if world is None:
                    raise ValueError(f"states given as cells ({item!r}) need world= to turn them into indices")
                chosen.append(world.state_index(item))
    fig, (left, right) = plt.subplots(1, 2, figsize=figsize)
    sweeps = np.arange(len(history))
    for s in chosen:
        label = f"{world.cell(s)}" if world is not None else f"s{s}"
        left.plot(sweeps, history[:, s], marker="o", ms=3, lw=1.4, label=label)
    left.set_xlabel("sweep $k$")
    left.set_ylabel("$V_k(s)$")
    left.set_title("values, sweep by sweep")
    if len(chosen) <= 12:
        left.legend(fontsize=7, ncol=2 if len(chosen) > 6 else 1, title="state", title_fontsize=7)
    left.grid(alpha=0.3)
    k = np.arange(1, len(deltas) + 1)
    positive = deltas > 0
    right.semilogy(k[positive], deltas[positive], marker="o", ms=3, lw=1.4, color="#c62828")
    if (~positive).any():
        floor = deltas[positive].min() / 10 if positive.any() else 1e-12
        right.plot(k[~positive], np.full((~positive).sum(), floor), ls="none", marker="v", ms=7, color="#c62828",
                   label=r"$\Delta_k = 0$ (exact)")
        right.legend(fontsize=8)
    right.set_xlabel("sweep $k$")
    right.set_ylabel(r"$\max_s |V_{k}(s) - V_{k-1}(s)|$")
    right.set_title("largest change per sweep (log scale)")
    right.grid(alpha=0.3, which="both")
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_discount_weights(
    gammas: Sequence[float],
    length: int = 300,
    ax: Axes | None = None,
    title: str | None = None,
    figsize: tuple[float, float] = (6.4, 3.6),
) -> Axes:
    r"""The weights :math:`\gamma^k` a discounted return gives to the reward :math:`k` steps ahead.

    For each :math:`\gamma < 1` a dotted vertical line marks the effective
    horizon :math:`1 / (1 - \gamma) = \sum_{k \ge 0} \gamma^k`; the grey line
    is :math:`1/e`, the level the weights reach near that horizon.

    Parameters
    ----------
    gammas : sequence of float in [0, 1]
    length : int
        Number of steps shown (``k = 0 .. length - 1``).
    ax : matplotlib Axes, optional
    title : str, optional
    figsize : (float, float)

    Returns
    -------
    matplotlib.axes.Axes
    """
    gammas = [float(g) for g in gammas]
    if not gammas:
        raise ValueError("gammas must contain at least one discount factor")
    for i, g in enumerate(gammas):
        if not 0.0 <= g <= 1.0:
            raise ValueError(f"every gamma must lie in [0, 1], but gammas[{i}] = {g}")
    if isinstance(length, bool) or not isinstance(length, (int, np.integer)) or length < 1:
        raise ValueError(f"length must be a positive integer, got {length!r}")
    ax = new_or_given_ax(ax, figsize)
    k = np.arange(length)
    for g in gammas:
        (line,) = ax.plot(k, discount_powers(length, g), lw=1.8, label=rf"$\gamma = {g:g}$")
        if g < 1.0:
            horizon = 1.0 / (1.0 - g)
            if horizon < length:
                ax.axvline(horizon, color=line.get_color(), ls=":", lw=1.2)
    ax.axhline(math.exp(-1), color="grey", lw=1, ls="--", label=r"$1/e$")
    ax.set_xlabel("steps ahead $k$")
    ax.set_ylabel(r"weight $\gamma^k$")
    ax.set_ylim(0, 1.05)
    ax.set_xlim(0, length - 1)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return finish(ax, title)


def plot_action_bars(
    values: Sequence[float],
    errors: Sequence[float] | None = None,
    exact: Sequence[float] | None = None,
    labels: Sequence[str] = ACTION_ARROWS,
    ax: Axes | None = None,
    title: str | None = None,
    ylabel: str = "average return",
    figsize: tuple[float, float] = (5.0, 3.4),
) -> Axes:
    r"""One bar per action, for instance the average return that followed each first action.

    Parameters
    ----------
    values : sequence of float, shape (A,)
        Bar heights (e.g. Monte Carlo averages).
    errors : sequence of float, shape (A,), optional
        Half-widths of error bars (e.g. two standard errors).
    exact : sequence of float, shape (A,), optional
        Exact values (e.g. :math:`Q^\pi(s, a)`), drawn as black diamonds.
    labels : sequence of str, shape (A,)
        Tick labels, by default the arrows ``→ ↑ ← ↓``.
    ax, title, ylabel, figsize
        As usual.

    Returns
    -------
    matplotlib.axes.Axes
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1 or len(values) == 0:
        raise ValueError(f"values must be a non-empty 1-d sequence (one per action), got shape {values.shape}")
    if len(labels) != len(values):
        raise ValueError(f"labels must have one entry per value ({len(values)}), got {len(labels)}")
    for name, other in (("errors", errors), ("exact", exact)):
        if other is not None and np.asarray(other).shape != values.shape:
            raise ValueError(f"{name} must have the shape of values {values.shape}, got {np.asarray(other).shape}")
    ax = new_or_given_ax(ax, figsize)
    positions = np.arange(len(values))
    ax.bar(positions, values, yerr=None if errors is None else np.asarray(errors, dtype=float), capsize=5,
           color="#90caf9", edgecolor="#1565c0", label="sampled average" if exact is not None else None)
    if exact is not None:
        ax.plot(positions, np.asarray(exact, dtype=float), ls="none", marker="D", color="black", label="exact")
        ax.legend(fontsize=8)
    ax.axhline(0, color="black", lw=0.8)
    ax.set_xticks(positions)
    ax.set_xticklabels(list(labels), fontsize=13)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    return finish(ax, title)
