r"""Pictures of values on the grid and beside it: value and Q heatmaps, Bellman sweeps, discount weights, and
bars per action.  They draw on the board of :mod:`.grid` (same geometry, colours and ``gid`` roles).
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from ..gridworld import ACTION_ARROWS, ACTION_MOVES, ACTION_NAMES, GridWorld
from ..returns import discount_powers
from ..validation import check_positive_int
from ._axes import add_colorbar, color_scale, finish, new_or_given_ax
from .description import describe, number, plain, trend
from .grid import (
    TRIANGLE_CORNERS,
    cell_text,
    check_array,
    check_policy,
    check_world,
    contrast_color,
    describe_policy,
    describe_values,
    describe_world,
    draw_board,
    draw_highlight,
    draw_policy,
    format_number,
)

__all__ = ["plot_action_bars", "plot_bellman_sweeps", "plot_discount_weights", "plot_q_heatmap", "plot_value_heatmap"]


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
    highlight_name: str = "Outlined",
    figsize: tuple[float, float] = (4.8, 4.2),
    label: str = r"$V(s)$",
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
        Add a colour bar labelled ``label``.
    highlight : iterable of cells or state indices
        Cells outlined in orange.
    figsize : (float, float)
    label : str
        What ``values`` are, for the colour bar and the description (default :math:`V(s)`; for instance
        ``"expected visits"`` for the occupancy of chapter 8).

    Returns
    -------
    matplotlib.axes.Axes
    """
    world = check_world(world)
    values = check_array(world, values, "values")
    policy_array = None if policy is None else check_policy(world, policy)
    ax = new_or_given_ax(ax, figsize)
    live = [s for s, cell in enumerate(world.cells) if not world.is_terminal(cell)]
    norm, colormap = color_scale(values[live] if live else np.zeros(1), vmin, vmax, cmap)
    fill = {world.cell(s): colormap(norm(values[s])) for s in live}
    draw_board(ax, world, fill=fill, show_coordinates=False)
    if show_values:
        for s in live:
            cell = world.cell(s)
            # Top-left corner: the policy arrows start at the centre and never reach it.
            ax.text(cell[0] + 0.06, cell[1] + 0.94, format_number(values[s], decimals), ha="left", va="top",
                    fontsize=10, color=contrast_color(fill[cell]), gid="value")
    if policy_array is not None:
        # Each arrow in black or white, whichever reads better on its cell's colour.
        draw_policy(ax, world, policy_array, colors={cell: contrast_color(color) for cell, color in fill.items()})
    highlight = list(highlight)
    draw_highlight(ax, world, highlight)
    if colorbar:
        add_colorbar(ax, norm, colormap, label)
    text = [f"Heatmap of {plain(label)} per cell.", describe_world(world, full=False),
            # "V(s) runs", "expected visits run": the verb agrees with a plural label
            describe_values(world, values, f"{plain(label)} {'run' if plain(label).endswith('s') else 'runs'}")]
    if policy_array is not None:
        text.append(describe_policy(world, policy_array))
    cells = [tuple(world.cell(int(h))) if isinstance(h, (int, np.integer)) else tuple(h) for h in highlight]
    if cells:
        text.append(f"{highlight_name}: " + ", ".join(cell_text(c) for c in cells) + ".")
    return finish(ax, title, " ".join(text))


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
    world = check_world(world)
    action_values = check_array(world, action_values, "action_values", per_action=True)
    ax = new_or_given_ax(ax, figsize)
    live = [s for s, cell in enumerate(world.cells) if not world.is_terminal(cell)]
    norm, colormap = color_scale(action_values[live] if live else np.zeros((1, 4)), vmin, vmax, cmap)
    # The start cell keeps its blue outline but no label, which would cover the number of its ↑ triangle.
    draw_board(ax, world, show_coordinates=False, reward_fontsize=12, start_label=False)
    for s in live:
        x, y = world.cell(s)
        center = (x + 0.5, y + 0.5)
        best = action_values[s].max()
        for a in range(world.n_actions):
            (c1x, c1y), (c2x, c2y) = TRIANGLE_CORNERS[a]
            color = colormap(norm(action_values[s, a]))
            ax.add_patch(Polygon([center, (x + c1x, y + c1y), (x + c2x, y + c2y)], closed=True, facecolor=color,
                                 edgecolor="white", lw=0.8, gid="q-triangle"))
            if show_best and action_values[s, a] >= best - 1e-9:
                ax.add_patch(Polygon([center, (x + c1x, y + c1y), (x + c2x, y + c2y)], closed=True, fill=False,
                                     edgecolor="#ff6f00", lw=2.2, gid="best-action", zorder=3))
            if show_values:
                dx, dy = ACTION_MOVES[a]
                ax.text(x + 0.5 + 0.3 * dx, y + 0.5 + 0.3 * dy, format_number(action_values[s, a], decimals),
                        ha="center", va="center", fontsize=7, color=contrast_color(color), gid="q-value", zorder=4)
    if colorbar:
        add_colorbar(ax, norm, colormap, r"$Q(s, a)$")
    text = ("Action values Q(s, a), four triangles per cell (right, up, left, down). "
            + describe_world(world, full=False))
    if live:
        low = min(((s, a) for s in live for a in range(world.n_actions)), key=lambda sa: action_values[sa])
        high = max(((s, a) for s in live for a in range(world.n_actions)), key=lambda sa: action_values[sa])
        text += (f" Q runs from {number(action_values[low])} ({ACTION_NAMES[low[1]]} at "
                 f"{cell_text(world.cell(low[0]))}) to {number(action_values[high])} ({ACTION_NAMES[high[1]]} at "
                 f"{cell_text(world.cell(high[0]))}).")
        start = world.state_index(world.start)
        if start in live:
            q = action_values[start]
            best = [ACTION_NAMES[a] for a in range(world.n_actions) if q[a] >= q.max() - 1e-9]
            best_text = best[0] if len(best) == 1 else ", ".join(best[:-1]) + f" and {best[-1]}, tied"
            text += (f" At the start {cell_text(world.start)}: " +
                     ", ".join(f"{ACTION_NAMES[a]} {number(q[a])}" for a in range(world.n_actions)) +
                     f"; best: {best_text}.")
    return finish(ax, title, text)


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
        world = check_world(world)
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
    name = (lambda s: cell_text(world.cell(s))) if world is not None else (lambda s: f"state {s}")
    sweeps = np.arange(len(history))
    shown = "; ".join(f"{name(s)} {trend(sweeps, history[:, s], 'sweep', at='at sweep {}')}" for s in chosen[:6])
    positive = deltas[deltas > 0]
    text = (f"{len(deltas)} sweeps of an iterative Bellman solver. Left, the values V_k of {len(chosen)} "
            f"state{'s' if len(chosen) != 1 else ''} "
            f"against the sweep k: {shown}.")
    if len(positive):
        change = (f"stays at {number(positive[0], 3)}" if positive[0] == positive[-1] else
                  f"falls from {number(positive[0], 3)} to {number(positive[-1], 3)}")
        text += f" Right, the largest change per sweep, on a log scale, {change}"
        text += f", then is exactly 0 from sweep {int(np.argmax(deltas == 0)) + 1}." if (deltas == 0).any() else "."
    describe(fig, text)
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
    check_positive_int(length, "length")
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
    parts = []
    for g in gammas:
        if g < 1.0:
            last = g ** (length - 1)
            end = "nearly 0" if last < 1e-3 else number(last, 3)
            parts.append(f"γ = {g:g} falls from 1 to {end}, and to 1/e near its horizon 1/(1 − γ) = "
                         f"{number(1.0 / (1.0 - g))} steps (dotted)")
        else:
            parts.append(f"γ = {g:g} stays at 1")
    text = (f"The weight γ^k of the reward k steps ahead, for k from 0 to {length - 1}: " + "; ".join(parts) +
            ". A dashed line marks 1/e.")
    return finish(ax, title, text)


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
    bars = ", ".join(f"{label} {number(v)}" + ("" if errors is None else f" ± {number(e)}")
                     for label, v, e in zip(labels, values, values if errors is None else np.asarray(errors, float)))
    text = f"Bars of {plain(ylabel)} per action: {bars}."
    if exact is not None:
        exact_values = ", ".join(f"{label} {number(v)}" for label, v in zip(labels, exact))
        text += f" Exact values (diamonds): {exact_values}."
    return finish(ax, title, text)
