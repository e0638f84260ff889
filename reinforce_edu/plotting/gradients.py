r"""Pictures of policy gradients (chapters 12 to 14): a gradient on the grid, and estimates against exact values.

A gradient with respect to the logits of a tabular softmax policy has one
entry per state and action, ``gradient[s, a]`` :math:`= \partial J / \partial \theta_{s,a}`,
shape (S, A).  :func:`plot_gradient_field` draws it on the grid: in each cell,
one arrow per action pointing the way the action moves, its length
proportional to :math:`|\partial J / \partial \theta_{s,a}|`, green where
raising that logit raises :math:`J` and red where it lowers it.
:func:`plot_estimate_vs_exact` puts Monte Carlo estimates of every component
against the exact values, with :math:`\pm z` standard-error bars.

As in the other plotting modules: each function draws on the ``ax`` you pass
(or on a new figure), returns it, never calls ``plt.show()``, and computes
nothing beyond arranging the numbers it is given.  Meaningful artists carry a
``gid`` (:func:`reinforce_edu.plotting.grid.artists_with_gid`):
``"gradient-up"``, ``"gradient-down"`` (the arrows), ``"estimate"`` (the
points), ``"diagonal"`` (the line estimate = exact).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import FancyArrow

from ..gridworld import ACTION_MOVES, ACTION_NAMES, GridWorld
from ._axes import finish, new_or_given_ax
from .description import number, plain
from .grid import cell_text, describe_world, draw_grid

__all__ = ["plot_gradient_field", "plot_estimate_vs_exact"]

#: Colours: raising the logit helps (green) or hurts (red).
GRADIENT_COLORS = {"up": "#2e7d32", "down": "#c62828", "estimate": "#1565c0", "diagonal": "#000000"}


def _finite_array(name: str, value: Any) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if not np.isfinite(array).all():
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise ValueError(f"{name} must be finite, but {name}[{', '.join(map(str, index))}] = {array[index]}")
    return array


def plot_gradient_field(
    world: GridWorld,
    gradient: Any,
    ax: Axes | None = None,
    title: str | None = None,
    scale: float | None = None,
    figsize: tuple[float, float] = (4.8, 4.8),
) -> Axes:
    r"""Draw ``gradient[s, a]`` on the grid: one arrow per action, length :math:`\propto |g_{s,a}|`, green if positive.

    Parameters
    ----------
    world : GridWorld
    gradient : array_like, shape (S, A)
        For example :math:`\nabla_\theta J` from
        :func:`reinforce_edu.gradient_variance.exact_gradient`.
    scale : float, optional
        The magnitude drawn as an arrow of 0.38 cell; default the largest
        :math:`|g_{s,a}|` (so several panels can share one scale).
    """
    if not isinstance(world, GridWorld):
        raise TypeError(f"world must be a GridWorld, got {type(world).__name__}")
    gradient = _finite_array("gradient", gradient)
    if gradient.shape != (world.n_states, world.n_actions):
        raise ValueError(
            f"gradient must have shape (S, A) = ({world.n_states}, {world.n_actions}), got {gradient.shape}"
        )
    largest = float(np.abs(gradient).max()) if scale is None else float(scale)
    if not largest > 0:
        largest = 1.0
    ax = draw_grid(world, ax=new_or_given_ax(ax, figsize), show_coordinates=False)
    for s, cell in enumerate(world.cells):
        if world.is_terminal(cell):
            continue
        for a, value in enumerate(gradient[s]):
            size = 0.38 * abs(float(value)) / largest
            if size < 1e-3:
                continue
            dx, dy = ACTION_MOVES[a]
            positive = value > 0
            # Each arrow starts a little off the centre, so that opposite actions do not overlap.
            ax.add_patch(FancyArrow(
                cell[0] + 0.5 + 0.06 * dx, cell[1] + 0.5 + 0.06 * dy, dx * size, dy * size, width=0.035,
                head_width=0.11, head_length=0.07,
                length_includes_head=True, color=GRADIENT_COLORS["up" if positive else "down"],
                gid="gradient-up" if positive else "gradient-down", alpha=0.9,
            ))
    live = [(s, a) for s, cell in enumerate(world.cells) if not world.is_terminal(cell) for a in range(world.n_actions)]
    text = (f"One arrow per action and cell, green where raising that logit raises J, red where it lowers J. "
            f"{describe_world(world, full=False)}")
    if live:
        high = max(live, key=lambda sa: gradient[sa])
        low = min(live, key=lambda sa: gradient[sa])
        text += (f" Largest push up: {ACTION_NAMES[high[1]]} at {cell_text(world.cell(high[0]))} "
                 f"({number(gradient[high], 3)}); largest push down: {ACTION_NAMES[low[1]]} at "
                 f"{cell_text(world.cell(low[0]))} ({number(gradient[low], 3)}).")
    return finish(ax, title, text)


def plot_estimate_vs_exact(
    exact: Any,
    estimate: Any,
    standard_error: Any | None = None,
    z: float = 2.0,
    ax: Axes | None = None,
    title: str | None = None,
    xlabel: str = "exact component",
    ylabel: str = "Monte Carlo estimate",
    figsize: tuple[float, float] = (4.6, 4.2),
) -> Axes:
    r"""Every component of an estimate against its exact value, with :math:`\pm z` standard-error bars and y = x.

    Parameters
    ----------
    exact, estimate : array_like of the same shape
        For example :math:`\nabla_\theta J` and the mean of ``N`` per-trajectory estimates.
    standard_error : array_like of the same shape, optional
        Standard errors of ``estimate``; drawn as bars of half-width ``z`` times it.
    """
    exact = _finite_array("exact", exact).ravel()
    estimate = _finite_array("estimate", estimate).ravel()
    if exact.shape != estimate.shape:
        raise ValueError(
            f"exact and estimate must have the same number of entries, got {exact.size} and {estimate.size}"
        )
    ax = new_or_given_ax(ax, figsize)
    errors = None
    if standard_error is not None:
        errors = z * _finite_array("standard_error", standard_error).ravel()
        if errors.shape != exact.shape:
            raise ValueError(f"standard_error must have {exact.size} entries, got {errors.size}")
    label = "estimate" + (f" ± {z:g} s.e." if errors is not None else "")
    container = ax.errorbar(exact, estimate, yerr=errors, fmt="o", ms=3.5, color=GRADIENT_COLORS["estimate"],
                            ecolor="#90caf9", elinewidth=1, capsize=0, label=label)
    container.lines[0].set_gid("estimate")
    low = min(exact.min(), estimate.min())
    high = max(exact.max(), estimate.max())
    pad = 0.05 * (high - low if high > low else 1.0)
    (line,) = ax.plot([low - pad, high + pad], [low - pad, high + pad], color=GRADIENT_COLORS["diagonal"], lw=1,
                      label="estimate = exact")
    line.set_gid("diagonal")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    text = (f"{exact.size} components, {plain(ylabel)} against {plain(xlabel)}, with the diagonal where they are "
            f"equal; the exact values run from {number(exact.min(), 3)} to {number(exact.max(), 3)}, and the largest "
            f"gap is {number(np.abs(estimate - exact).max(), 3)}")
    if errors is not None:
        within = int(np.sum(np.abs(estimate - exact) <= errors))
        text += f"; {within} of {exact.size} bars of ± {number(z)} standard errors cross the diagonal"
    return finish(ax, title, text + ".")
