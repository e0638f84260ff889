r"""Pictures of training runs: learning curves, action probabilities over training, diagnostics.

Every function takes a :class:`~reinforce_edu.records.TrainingResult` (or its
:class:`~reinforce_edu.records.TrainingHistory`, with the optimum passed in),
draws with matplotlib on an ``ax`` you pass (or on a new figure), returns what
it drew on, and never calls ``plt.show()``.  Nothing here is random.

The x-axis is chosen by ``x=``: ``"episodes"`` (the default: it puts the notes'
loop, one episode per update, and the batched trainer on the same scale),
``"updates"``, ``"steps"`` (environment steps) or ``"seconds"`` (wall time).

Artists that carry meaning have a ``gid`` (find them with
:func:`reinforce_edu.plotting.grid.artists_with_gid`):

========================  ===============================================
gid                       what it is
========================  ===============================================
``"exact-return"``        the exact :math:`J(\pi_{\theta_k})` of the policies of the run
``"mean-return"``         the sampled mean return of the batches (smoothed)
``"optimum"``             the optimum :math:`J^*` from value iteration
``"action-probability"``  one line :math:`\pi_{\theta_k}(a \mid s)` per action
``"grad-norm"``           the gradient norm per update
``"entropy"``             the mean policy entropy per update
========================  ===============================================

Saving a PNG from a script or the command line works with matplotlib's
non-interactive ``Agg`` backend (:func:`save_learning_curve`).
"""

from __future__ import annotations

import re
from typing import Any, Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..gridworld import ACTION_ARROWS, ACTION_NAMES
from ..records import TrainingHistory, TrainingResult
from ..validation import check_choice
from ._axes import new_or_given_ax
from .description import describe, number, plain, trend

__all__ = [
    "X_AXES",
    "plot_learning_curve",
    "plot_learning_curves",
    "plot_action_probabilities",
    "plot_training_diagnostics",
    "save_learning_curve",
]

#: Valid values of ``x=``: the quantity on the horizontal axis.
X_AXES = {"episodes": "episodes trained on", "updates": "updates", "steps": "environment steps",
          "seconds": "wall time (s)"}
#: How a description names a place on each x axis ("after 775 episodes").
X_AT = {"episodes": "after {} episodes", "updates": "after {} updates", "steps": "after {} environment steps",
        "seconds": "after {} s"}

COLORS = {"exact": "#1565c0", "sample": "#90caf9", "optimum": "#000000", "grad": "#6a1b9a", "entropy": "#2e7d32"}
ACTION_COLORS = ("#1565c0", "#2e7d32", "#ef6c00", "#c62828", "#6a1b9a", "#00838f")


def _history_and_optima(run: Any, optimum: float | None, discounted: bool):
    """``(history, optimum)`` from a TrainingResult or a TrainingHistory."""
    if isinstance(run, TrainingResult):
        if optimum is None:
            optimum = run.optimal_discounted_return if discounted else run.optimal_return
        return run.history, optimum, run
    if isinstance(run, TrainingHistory):
        return run, optimum, None
    raise TypeError(f"expected a TrainingResult or a TrainingHistory, got {type(run).__name__}")


def _x_values(history: Any, x: str) -> np.ndarray:
    check_choice(x, "x", sorted(X_AXES))
    return np.asarray({"episodes": history.episodes, "updates": history.update, "steps": history.steps,
                       "seconds": history.seconds}[x], dtype=np.float64)


def moving_average(values: Any, window: int) -> np.ndarray:
    """Trailing mean over the last ``window`` values (fewer at the start), same length as ``values``."""
    values = np.asarray(values, dtype=np.float64)
    window = max(int(window), 1)
    sums = np.cumsum(np.concatenate([[0.0], values]))
    counts = np.minimum(np.arange(1, len(values) + 1), window)
    return (sums[1:] - sums[np.maximum(np.arange(1, len(values) + 1) - window, 0)]) / counts


def _episodes_per_row(history: Any) -> float:
    if len(history) < 2:
        return 1.0
    return float(max(history.episodes[1] - history.episodes[0], 1))


def plot_learning_curve(
    run: Any,
    ax: Axes | None = None,
    x: str = "episodes",
    discounted: bool = False,
    optimum: float | None = None,
    show_samples: bool = True,
    show_optimum: bool = True,
    smooth_episodes: int | None = None,
    label: str | None = None,
    color: str | None = None,
    title: str | None = None,
    figsize: tuple[float, float] = (6.4, 3.8),
) -> Axes:
    r"""The exact expected return of the policy against training, with the optimum and the sampled returns.

    Parameters
    ----------
    run : TrainingResult or TrainingHistory
    ax : matplotlib Axes, optional
    x : {"episodes", "updates", "steps", "seconds"}
    discounted : bool
        Plot :math:`J_\gamma` (training discount) instead of :math:`J` (the world's discount).
    optimum : float, optional
        The line to reach; taken from the result when ``run`` is one.
    show_samples : bool
        Also draw the batches' mean sampled return (light), smoothed over
        ``smooth_episodes`` episodes (default: about 1% of the run, at least one batch).
    show_optimum : bool
        Draw the optimum as a dashed line.
    label, color, title : optional

    Returns
    -------
    Axes
    """
    history, optimum, result = _history_and_optima(run, optimum, discounted)
    ax = new_or_given_ax(ax, figsize)
    xs = _x_values(history, x)
    exact = history.exact_discounted_return if discounted else history.exact_return
    color = color or COLORS["exact"]
    if show_samples and len(history):
        per_row = _episodes_per_row(history)
        episodes = smooth_episodes or max(int(history.episodes[-1] / 100), 1)
        window = max(int(round(episodes / per_row)), 1)
        sampled = moving_average(history.mean_return, window)
        (line,) = ax.plot(xs, sampled, color=color, alpha=0.3, lw=1,
                          label=f"sampled mean return (over {window * per_row:g} episodes)" if label is None else None)
        line.set_gid("mean-return")
    evaluated = np.isfinite(exact)
    xs_exact, ys_exact = xs[evaluated], exact[evaluated]
    if result is not None:  # the final policy, after the last update
        last_x = {"episodes": history.episodes[-1] + result.config.episodes_per_update if len(history) else 0,
                  "updates": len(history), "steps": history.steps[-1] if len(history) else 0,
                  "seconds": result.seconds}[x]
        xs_exact = np.append(xs_exact, last_x)
        ys_exact = np.append(ys_exact, result.final_discounted_return if discounted else result.final_return)
    (line,) = ax.plot(xs_exact, ys_exact, color=color, lw=1.8, label=label or r"exact $J(\pi_\theta)$")
    line.set_gid("exact-return")
    if optimum is not None and show_optimum:
        ref = ax.axhline(optimum, color=COLORS["optimum"], ls="--", lw=1, label=rf"optimum $J^* = {optimum:.3g}$")
        ref.set_gid("optimum")
        finite = ys_exact[np.isfinite(ys_exact)]
        if len(finite):  # keep the interesting range in view when early policies are very poor
            low = min(np.percentile(finite, 2), optimum)
            span = max(optimum - low, 1e-9)
            ax.set_ylim(low - 0.05 * span, optimum + 0.1 * span)
    ax.set_xlabel(X_AXES[x])
    ax.set_ylabel(r"expected return $J$" + (r" (discount $\gamma$)" if discounted else ""))
    if title is not None:
        ax.set_title(title)
    elif result is not None:
        trainer = "notes loop" if result.trainer == "notes" else "batched REINFORCE"
        ax.set_title(f"{trainer}: exact return during training")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    what = "J_γ" if discounted else "J"
    text = f"The exact expected return {what} of {plain(label) if label else 'the policy'} against {X_AXES[x]}"
    if len(xs_exact):
        text += f" up to {number(xs_exact[-1])}: it {trend(xs_exact, ys_exact, x, at=X_AT[x])}"
    if show_samples and len(history):
        text += "; the sampled mean return is drawn faintly behind"
    if optimum is not None and show_optimum:
        text += f"; the optimum {number(optimum)} dashed"
    describe(ax, text + (_below_chart(ax, ys_exact) if len(xs_exact) else "") + ".")
    return ax


def _below_chart(ax: Axes, ys: np.ndarray) -> str:
    """A clause for a description when some of the curve lies below the y axis's lower limit (a poor start)."""
    finite = np.asarray(ys, dtype=float)
    finite = finite[np.isfinite(finite)]
    low = ax.get_ylim()[0]
    if len(finite) and finite.min() < low:
        return f". The start is below the chart's lower edge, {number(low, 1)}"
    return ""


def plot_learning_curves(
    runs: Mapping[str, Any],
    ax: Axes | None = None,
    x: str = "episodes",
    discounted: bool = False,
    title: str | None = None,
    figsize: tuple[float, float] = (6.4, 3.8),
    names: Mapping[str, str] | None = None,
) -> Axes:
    """Several runs on one Axes: the exact return of each (e.g. the notes' loop against the batched trainer).

    ``runs`` maps a label to a TrainingResult; the optimum of the first run is drawn.  ``names`` says how the
    description names a run whose legend label is code (``{"gamma_t = True": "with γ^t"}``).
    """
    if not runs:
        raise ValueError("runs must contain at least one TrainingResult")
    ax = new_or_given_ax(ax, figsize)
    for i, (label, run) in enumerate(runs.items()):
        plot_learning_curve(run, ax=ax, x=x, discounted=discounted, show_samples=False, show_optimum=(i == 0),
                            label=label, color=ACTION_COLORS[i % len(ACTION_COLORS)],
                            title=title or "exact return during training")
    # One clause per run, read back from the curves just drawn (the last len(runs) exact-return lines).
    lines = [line for line in ax.get_lines() if line.get_gid() == "exact-return"][-len(runs):]
    clauses = [f"{(names or {}).get(label, plain(label))}: {trend(line.get_xdata(), line.get_ydata(), x, at=X_AT[x])}"
               for label, line in zip(runs, lines)]
    end = max(float(np.max(line.get_xdata())) for line in lines)
    text = (f"The exact return {'J_γ' if discounted else 'J'} of {len(runs)} runs against {X_AXES[x]}, up "
            f"to {number(end)}: " + "; ".join(clauses)
            + _below_chart(ax, np.concatenate([line.get_ydata() for line in lines])) + ".")
    optimum = [line for line in ax.get_lines() if line.get_gid() == "optimum"]
    if optimum:
        text += f" The optimum {number(optimum[0].get_ydata()[0])} is dashed."
    describe(ax, text)
    return ax


def plot_action_probabilities(
    run: Any,
    state: int,
    ax: Axes | None = None,
    x: str = "episodes",
    action_names: Sequence[str] | None = None,
    title: str | None = None,
    figsize: tuple[float, float] = (6.4, 3.4),
) -> Axes:
    r""":math:`\pi_{\theta_k}(a \mid s)` of every action at one state, against training.

    Parameters
    ----------
    run : TrainingResult or TrainingHistory
        Trained with ``record_tables=True`` (the default; the notes' loop records
        the table at every evaluation).
    state : int
        The state index (``world.state_index((x, y))`` for a grid cell).
    action_names : sequence of str, optional
        Legend labels; default the grid arrows with their names (``"→ right"``).
    """
    history, _, result = _history_and_optima(run, None, False)
    probabilities = history.action_probabilities(state)
    ax = new_or_given_ax(ax, figsize)
    xs = _x_values(history, x)
    recorded = np.isfinite(probabilities).all(axis=1)
    n_actions = probabilities.shape[1]
    if action_names is None:
        arrows = getattr(getattr(result, "world", None), "action_arrows", None)
        if arrows is not None:
            action_names = list(arrows)
        elif n_actions == 4:
            action_names = [f"{a} {n}" for a, n in zip(ACTION_ARROWS, ACTION_NAMES)]
        else:
            action_names = [f"action {a}" for a in range(n_actions)]
    if len(action_names) != n_actions:
        raise ValueError(f"action_names must have {n_actions} entries, got {len(action_names)}")
    for a in range(n_actions):
        (line,) = ax.plot(xs[recorded], probabilities[recorded, a], lw=1.6, color=ACTION_COLORS[a % len(ACTION_COLORS)],
                          label=action_names[a])
        line.set_gid("action-probability")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(X_AXES[x])
    ax.set_ylabel(r"$\pi_\theta(a \mid s)$")
    world = getattr(result, "world", None)
    where = f"state {state}"
    cell = getattr(world, "cells", None)
    if cell is not None and not hasattr(world, "env_id"):
        where = f"cell {tuple(cell[state])}"
    ax.set_title(title or f"action probabilities at {where} during training")
    ax.legend(fontsize=8, ncol=min(n_actions, 4), loc="center right")
    ax.grid(alpha=0.3)
    # In words only: "→ right" would be read "rightwards arrow right".
    spoken = [plain(name).lstrip("→↑←↓ ") or plain(name) for name in action_names]
    lines = "; ".join(f"{spoken[a]} {trend(xs[recorded], probabilities[recorded, a], x, at=X_AT[x])}"
                      for a in range(n_actions))
    lines = re.sub(r"below 10⁻[⁰¹²³⁴⁵⁶⁷⁸⁹]+|\b0\.000\d+", "nearly 0", lines)  # a probability under 0.001: nearly 0
    describe(ax, f"Each action's probability at {where} against {X_AXES[x]}: {lines}.")
    return ax


def plot_training_diagnostics(run: Any, fig: Figure | None = None, x: str = "episodes",
                              figsize: tuple[float, float] = (6.4, 6.4)) -> Figure:
    """Three panels against training: the exact return, the gradient norm, the mean policy entropy."""
    history, optimum, result = _history_and_optima(run, None, False)
    if fig is None:
        fig = plt.figure(figsize=figsize, layout="constrained")
    elif not isinstance(fig, Figure):
        raise TypeError(f"fig must be a matplotlib Figure or None, got {type(fig).__name__}")
    top, middle, bottom = fig.subplots(3, 1, sharex=True)
    plot_learning_curve(run, ax=top, x=x, optimum=optimum, title="exact return")
    top.set_xlabel("")
    xs = _x_values(history, x)
    window = max(len(history) // 100, 1)
    (line,) = middle.plot(xs, moving_average(history.grad_norm, window), color=COLORS["grad"], lw=1.2)
    line.set_gid("grad-norm")
    middle.set_ylabel("gradient norm")
    middle.set_yscale("log")
    middle.grid(alpha=0.3)
    (line,) = bottom.plot(xs, moving_average(history.entropy, window), color=COLORS["entropy"], lw=1.2)
    line.set_gid("entropy")
    bottom.set_ylabel("mean entropy (nats)")
    bottom.set_xlabel(X_AXES[x])
    bottom.grid(alpha=0.3)
    grad_trend = trend(xs, moving_average(history.grad_norm, window), x, at=X_AT[x])
    describe(middle, f"The gradient norm per update (log scale) {grad_trend}.")
    entropy = trend(xs, moving_average(history.entropy, window), x, at=X_AT[x])
    describe(bottom, f"The mean policy entropy in nats {entropy}.")
    return fig


def save_learning_curve(run: Any, path: str, x: str = "episodes", discounted: bool = False, dpi: int = 120) -> str:
    """Draw :func:`plot_learning_curve` and write it to ``path`` (PNG by extension); returns the path.

    The figure is closed afterwards, so scripts that save many curves do not
    accumulate open figures.
    """
    ax = plot_learning_curve(run, x=x, discounted=discounted)
    try:
        ax.figure.savefig(path, dpi=dpi)
    finally:
        plt.close(ax.figure)
    return str(path)
