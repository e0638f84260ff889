r"""Pictures of estimates and distributions: Monte Carlo histograms, policies as bars, variances.

These draw what chapters 7-10 (and 13) compute: how often episodes end where,
a policy's distribution :math:`\pi(\cdot \mid s)` at one state, which
trajectories are likely, how Monte Carlo estimates :math:`\hat J_N` of the
expected return narrow around the exact :math:`J` as :math:`N` grows, and how
large a variance is with and without a baseline.

As in :mod:`reinforce_edu.plotting.grid`: each function draws on an ``ax`` you
pass (or on a new figure), returns what it drew on, never calls
``plt.show()``, and uses no randomness, so the same arguments give the same
picture.  The numbers come from the library (for instance
:func:`reinforce_edu.monte_carlo.monte_carlo_study`); nothing is computed here
beyond arranging them.  Artists that carry meaning have a ``gid`` (find them
with :func:`reinforce_edu.plotting.grid.artists_with_gid`):

===================  ====================================================
gid                  what it is
===================  ====================================================
``"histogram"``      a bar of a histogram of estimates
``"exact"``          the line (or marker) of an exact value
``"band"``           the :math:`\pm z\sigma/\sqrt N` band around the exact value
``"rms-error"``      the measured error of the estimates at one ``N``
``"run-error"``      the error of one run (faint dots)
``"predicted"``      the :math:`\sigma / \sqrt N` line
``"bar"``            a bar of a bar chart
``"bar-label"``      the number written above a bar
``"curve"``          a curve of :func:`plot_objective_curves`
``"mark"``           a marked point of :func:`plot_objective_curves`
===================  ====================================================
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..gridworld import ACTION_ARROWS
from ..monte_carlo import MonteCarloStudy
from ..returns import discounted_returns
from ..trajectories import Trajectory
from ..validation import check_positive_int
from ._axes import finish, new_or_given_ax
from .description import describe, number, plain

__all__ = [
    "plot_mc_histograms",
    "plot_mc_convergence",
    "plot_policy_bars",
    "plot_trajectory_distribution",
    "plot_variance_comparison",
    "plot_outcome_frequencies",
]

#: Colours of this module (a blue for samples, black for exact values, as in grid.py).
PALETTE = {
    "sample": "#90caf9",
    "sample_edge": "#1565c0",
    "exact": "#000000",
    "band": "#ffcc80",
    "predicted": "#c62828",
    "groups": ("#1565c0", "#ef6c00", "#2e7d32", "#6a1b9a", "#00838f", "#ad1457", "#5d4037"),
}


# ---------------------------------------------------------------- validation
def _check_study(study: Any) -> MonteCarloStudy:
    if not isinstance(study, MonteCarloStudy):
        raise TypeError(
            f"study must be a MonteCarloStudy (from reinforce_edu.monte_carlo.monte_carlo_study), "
            f"got {type(study).__name__}"
        )
    return study


def _format(value: float, decimals: int = 2) -> str:
    """``2`` for a whole number, ``3.72`` otherwise, with a true minus sign."""
    text = f"{int(round(value))}" if abs(value - round(value)) < 1e-9 else f"{value:.{decimals}f}"
    return text.replace("-", "\u2212")


def _label_bars(ax: Axes, bars, values: Sequence[float], decimals: int) -> None:
    for bar, value in zip(bars, values):
        x = bar.get_x() + bar.get_width() / 2
        y = bar.get_height() if value >= 0 else 0.0
        text = ax.annotate(_format(float(value), decimals), (x, y), xytext=(0, 2), textcoords="offset points",
                           ha="center", va="bottom", fontsize=8)
        text.set_gid("bar-label")


# ------------------------------------------------------------ Monte Carlo
def plot_mc_histograms(
    study: MonteCarloStudy,
    bins: int = 30,
    z: float = 2.0,
    fig: Figure | None = None,
    title: str | None = None,
    xlabel: str = r"estimate $\hat J_N$",
    figsize: tuple[float, float] = (6.4, 6.0),
) -> Figure:
    r"""Histograms of Monte Carlo estimates :math:`\hat J_N`, one panel per ``N``, narrowing around :math:`J`.

    Each panel shows the estimates of every seed for one sample size ``N``,
    the exact :math:`J` as a black line, and the band
    :math:`J \pm z\,\sigma/\sqrt N` (shaded) in which an estimate lands about
    95% of the time for ``z = 2`` when ``N`` is large (the central limit
    theorem; :math:`\sigma` is the exact standard deviation of :math:`G_0`).
    The panels share the x axis, so the narrowing is visible.

    Parameters
    ----------
    study : MonteCarloStudy
        From :func:`reinforce_edu.monte_carlo.monte_carlo_study`.
    bins : int
        Number of equal-width bins of every panel, over that panel's range
        (its estimates and its band); the x axis is shared.
    z : float
        Half-width of the band in standard errors.
    fig : matplotlib Figure, optional
        An empty figure to draw on; a new one of size ``figsize`` when omitted.
    title, xlabel, figsize
        As usual.

    Returns
    -------
    matplotlib.figure.Figure
        With one Axes per ``N`` (``fig.axes[i]`` is ``study.ns[i]``).
    """
    study = _check_study(study)
    check_positive_int(bins, "bins")
    if not z > 0:
        raise ValueError(f"z must be positive, got {z}")
    if fig is None:
        fig = plt.figure(figsize=figsize, layout="constrained")
    elif not isinstance(fig, Figure):
        raise TypeError(f"fig must be a matplotlib Figure or None, got {type(fig).__name__}")
    axes = fig.subplots(len(study.ns), 1, sharex=True, squeeze=False)[:, 0]
    predicted = study.predicted_standard_errors
    inside = study.fraction_within(z)
    for i, (ax, n) in enumerate(zip(axes, study.ns)):
        # Bins of each panel span its own estimates and band, so a narrow histogram keeps its detail.
        low = min(float(study.estimates[i].min()), study.exact - z * predicted[i])
        high = max(float(study.estimates[i].max()), study.exact + z * predicted[i])
        edges = np.linspace(low, high, int(bins) + 1)
        band = ax.axvspan(study.exact - z * predicted[i], study.exact + z * predicted[i], color=PALETTE["band"],
                          alpha=0.6, label=rf"$J \pm {_format(z)}\sigma/\sqrt{{N}}$")
        band.set_gid("band")
        _, _, patches = ax.hist(study.estimates[i], bins=edges, color=PALETTE["sample"],
                                edgecolor=PALETTE["sample_edge"], label=f"{len(study.seeds)} runs")
        for patch in patches:
            patch.set_gid("histogram")
        line = ax.axvline(study.exact, color=PALETTE["exact"], lw=2, label=f"exact $J = {_format(study.exact)}$")
        line.set_gid("exact")
        ax.set_ylabel("runs")
        ax.set_title(rf"$N = {n}$:  {100 * inside[i]:.0f}% of the runs inside the band", fontsize=10, loc="left")
        ax.grid(alpha=0.3, axis="x")
        if i == 0:
            ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel(xlabel)
    if title is not None:
        fig.suptitle(title)
    spreads = "; ".join(
        f"N = {number(n)}: from {number(study.estimates[i].min())} to {number(study.estimates[i].max())}, "
        f"{number(100 * inside[i], 0)}% inside J ± {number(z)} σ/√N = ± {number(z * predicted[i])}"
        for i, n in enumerate(study.ns))
    describe(fig, f"Histograms of {len(study.seeds)} Monte Carlo estimates of J, one panel per sample size N, "
                  f"narrowing around the exact J = {number(study.exact)} as N grows. {spreads}.")
    return fig


def plot_mc_convergence(
    study: MonteCarloStudy,
    ax: Axes | None = None,
    show_runs: bool = True,
    title: str | None = None,
    figsize: tuple[float, float] = (5.4, 4.0),
) -> Axes:
    r"""Error of :math:`\hat J_N` against ``N`` on log-log axes, with the :math:`\sigma/\sqrt N` line.

    The dots are the root-mean-square error over the seeds at each ``N``; the
    red line is the exact standard error :math:`\sigma/\sqrt N`, a straight
    line of slope :math:`-1/2` on log-log axes.  With ``show_runs`` the
    absolute error of every single run is drawn faintly behind.

    Returns
    -------
    matplotlib.axes.Axes
    """
    study = _check_study(study)
    ax = new_or_given_ax(ax, figsize)
    ns = np.asarray(study.ns, dtype=np.float64)
    if show_runs:
        for i, n in enumerate(ns):
            errors = np.abs(study.errors[i])
            errors = errors[errors > 0]  # a zero error has no place on a log axis
            dots = ax.scatter(np.full(len(errors), n), errors, s=6, color=PALETTE["sample"], alpha=0.35,
                              label="one run" if i == 0 else None)
            dots.set_gid("run-error")
    grid = np.geomspace(ns.min(), ns.max(), 50)
    (line,) = ax.plot(grid, study.std / np.sqrt(grid), color=PALETTE["predicted"], lw=2,
                      label=rf"$\sigma/\sqrt{{N}}$, $\sigma = {_format(study.std)}$")
    line.set_gid("predicted")
    (points,) = ax.plot(ns, study.rms_errors, "o", color=PALETTE["sample_edge"], ms=7,
                        label=f"RMS error over {len(study.seeds)} runs")
    points.set_gid("rms-error")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("number of trajectories $N$")
    ax.set_ylabel(r"error $|\hat J_N - J|$")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    rms = ", ".join(f"{number(e, 3)} at N = {number(n)}" for n, e in zip(study.ns, study.rms_errors))
    text = (f"Log-log plot of the error of the Monte Carlo estimate against the number of trajectories N: the "
            f"root-mean-square error over {len(study.seeds)} runs is {rms}, on the line σ/√N with "
            f"σ = {number(study.std)} (slope −1/2).")
    return finish(ax, title, text)


# ------------------------------------------------------------ distributions
def plot_policy_bars(
    probs: Any,
    ax: Axes | None = None,
    labels: Sequence[str] = ACTION_ARROWS,
    title: str | None = None,
    ylabel: str = r"$\pi(a \mid s)$",
    decimals: int = 2,
    figsize: tuple[float, float] = (4.6, 3.2),
    where: str | None = None,
) -> Axes:
    r"""The action probabilities :math:`\pi(\cdot \mid s)` at one state as bars (→ ↑ ← ↓).

    ``where`` says in the description which state the bars are for, and what changed between the groups
    ("at cell (2, 3), before and after one gradient step").

    Parameters
    ----------
    probs : array_like, shape (A,), or mapping of str to array_like (A,)
        One distribution, or several (e.g. ``{"before": ..., "after": ...}``)
        drawn as groups of bars side by side.  Each must be a probability
        distribution.
    labels : sequence of str, shape (A,)
        Tick labels, by default the arrows in action order.
    decimals : int
        Digits of the number written above each bar.

    Returns
    -------
    matplotlib.axes.Axes
    """
    series = dict(probs) if isinstance(probs, Mapping) else {None: probs}
    if not series:
        raise ValueError("probs must hold at least one distribution")
    arrays = {}
    for name, p in series.items():
        p = np.asarray(p, dtype=np.float64)
        which = "" if name is None else f" {name!r}"
        if p.ndim != 1 or len(p) != len(labels):
            raise ValueError(
                f"distribution{which} must have shape ({len(labels)},) (one entry per label), got {p.shape}"
            )
        if not np.isfinite(p).all() or (p < 0).any():
            a = int(np.argmax(~np.isfinite(p) | (p < 0)))
            raise ValueError(f"distribution{which} must be finite and non-negative, but entry {a} is {p[a]}")
        if abs(p.sum() - 1.0) > 1e-6:
            raise ValueError(f"distribution{which} must sum to 1, got a sum of {p.sum()!r}")
        arrays[name] = p
    ax = new_or_given_ax(ax, figsize)
    positions = np.arange(len(labels))
    width = 0.8 / len(arrays)
    for k, (name, p) in enumerate(arrays.items()):
        offset = (k - (len(arrays) - 1) / 2) * width
        color = PALETTE["sample"] if name is None else PALETTE["groups"][k % len(PALETTE["groups"])]
        bars = ax.bar(positions + offset, p, width=width * 0.95, color=color,
                      edgecolor=PALETTE["sample_edge"] if name is None else color, label=name)
        for bar in bars:
            bar.set_gid("bar")
        _label_bars(ax, bars, p, decimals)
    ax.set_xticks(positions)
    ax.set_xticklabels(list(labels), fontsize=13)
    ax.set_ylim(0, max(1.0, max(float(p.max()) for p in arrays.values()) * 1.15))
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    text = "; ".join(("" if name is None else f"{plain(name)}: ") +
                     ", ".join(f"{label} {number(v, decimals)}" for label, v in zip(labels, p))
                     for name, p in arrays.items())
    symbol = "π_θ(a | s)" if plain(ylabel) == "π(a | s)" else plain(ylabel)  # the book's notation
    text = f"Bars of the action probabilities {symbol}" + (f" {where}" if where else "") + f": {text}."
    if len(arrays) > 1 or None not in arrays:
        ax.legend(fontsize=8)
    return finish(ax, title, text)


def plot_trajectory_distribution(
    pairs: Sequence[tuple[Trajectory, float]],
    top: int = 10,
    gamma: float = 1.0,
    action_labels: Sequence[str] = ACTION_ARROWS,
    state_names: Sequence[str] | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    figsize: tuple[float, float] = (6.0, 4.0),
) -> Axes:
    r"""The probabilities :math:`P(\tau)` of the ``top`` most likely trajectories, as horizontal bars.

    Each bar is labelled with the trajectory's actions and its return
    :math:`G_0`; a last grey bar collects the probability of all the others,
    so the bars always add up to the total probability of ``pairs`` (1 for a
    full enumeration).

    Parameters
    ----------
    pairs : sequence of (Trajectory, float)
        For instance ``list(enumerate_trajectories(world, policy, horizon))``.
    top : int
        How many trajectories to show individually.
    gamma : float
        Discount of the :math:`G_0` in the labels.
    action_labels : sequence of str
        Names of the actions (the arrows by default).
    state_names : sequence of str, optional
        Names of the states (e.g. ``mdp.state_names``).  When given, a label
        lists the states too, ``(0,0) → (1,0) → (1,0)``, which tells apart
        trajectories with the same actions but different slips.

    Returns
    -------
    matplotlib.axes.Axes
    """
    pairs = list(pairs)
    if not pairs:
        raise ValueError("pairs must hold at least one (trajectory, probability) pair")
    check_positive_int(top, "top")
    for i, pair in enumerate(pairs):
        if len(pair) != 2 or not isinstance(pair[0], Trajectory):
            raise TypeError(f"pairs[{i}] must be a (Trajectory, probability) pair, got {pair!r}")
        if not 0.0 <= float(pair[1]) <= 1.0 + 1e-12:
            raise ValueError(f"pairs[{i}] has probability {pair[1]}, outside [0, 1]")
    # Most likely first; ties keep the enumeration order (a stable sort), so the picture is deterministic.
    order = sorted(range(len(pairs)), key=lambda i: -float(pairs[i][1]))
    shown = order[: int(top)]
    rest = math.fsum(float(pairs[i][1]) for i in order[int(top):])
    labels, heights = [], []
    for i in shown:
        trajectory, probability = pairs[i]
        returns = discounted_returns(list(trajectory.rewards), gamma)
        if state_names is None:
            path = " ".join(action_labels[a] for a in trajectory.actions) or "(no action)"
        else:
            parts = [state_names[trajectory.states[0]]]
            for a, s_next in zip(trajectory.actions, trajectory.states[1:]):
                parts += [action_labels[a], state_names[s_next]]
            path = " ".join(parts)
        g0 = returns[0] if returns else 0.0
        labels.append(f"{path}   $G_0 = {_format(g0)}$")
        heights.append(float(probability))
    ax = new_or_given_ax(ax, figsize)
    positions = np.arange(len(heights))
    bars = ax.barh(positions, heights, color=PALETTE["sample"], edgecolor=PALETTE["sample_edge"])
    for bar in bars:
        bar.set_gid("bar")
    if len(order) > len(shown):
        other = ax.barh([len(heights)], [rest], color="#e0e0e0", edgecolor="#757575")
        other[0].set_gid("bar")
        labels.append(f"the other {len(order) - len(shown)}")
        heights.append(rest)
    for y, value in enumerate(heights):
        text = ax.annotate(f"{value:.3f}", (value, y), xytext=(3, 0), textcoords="offset points", va="center",
                           fontsize=8)
        text.set_gid("bar-label")
    ax.set_yticks(np.arange(len(labels)))
    ax.set_yticklabels(labels, fontsize=9)
    ax.invert_yaxis()  # most likely on top
    ax.set_xlim(0, max(heights) * 1.2)
    ax.set_xlabel(r"probability $P(\tau)$")
    ax.grid(alpha=0.3, axis="x")
    spoken = dict(zip(("→", "↑", "←", "↓"), ("right", "up", "left", "down")))
    listed = []
    for i, h in zip(shown[:3], heights[:3]):
        trajectory = pairs[i][0]
        moves = ", ".join(spoken.get(action_labels[a], plain(action_labels[a])) for a in trajectory.actions)
        returns = discounted_returns(list(trajectory.rewards), gamma)
        listed.append(f"{moves or 'no move'} (G_0 = {number(returns[0] if returns else 0.0)}), {number(h, 3)}")
    text = (f"Horizontal bars of the probabilities P(τ) of the {len(shown)} most likely of {len(order)} trajectories, "
            f"most likely on top; the {'three' if len(listed) == 3 else len(listed)} likeliest by their moves: "
            + "; ".join(listed))
    if len(shown) > 3:
        text += (f"; the other {len(shown) - 3} bars shown from {number(min(heights[3:len(shown)]), 3)} to "
                 f"{number(max(heights[3:len(shown)]), 3)}")
    if len(order) > len(shown):
        text += f"; the remaining {len(order) - len(shown)} together {number(rest, 3)}"
    return finish(ax, title, text + ".")


def plot_outcome_frequencies(
    frequencies: Mapping[str, Mapping[str, float]],
    exact: Mapping[str, Mapping[str, float]] | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    ylabel: str = "fraction of episodes",
    decimals: int = 3,
    log: bool = False,
    colors: Mapping[str, str] | None = None,
    figsize: tuple[float, float] = (6.4, 3.6),
) -> Axes:
    r"""Grouped bars: for each group (e.g. a policy), how often each outcome (e.g. a terminal) happened.

    Parameters
    ----------
    frequencies : mapping of str to mapping of str to float
        ``frequencies[group][outcome]``, e.g. ``{"ε = 0.1": {"+5": 0.01, "+4": 0.97, "−1": 0.02}}``.
        Every group must have the same outcomes, in the same order.
    exact : same shape as ``frequencies``, optional
        Exact probabilities, drawn as black diamonds on the bars.
    log : bool
        Logarithmic y axis (rare outcomes stay visible).
    colors : mapping of str to colour, optional
        A colour per outcome (e.g. green for a goal, red for a penalty); the
        module's palette otherwise.

    Returns
    -------
    matplotlib.axes.Axes
    """
    groups = list(frequencies)
    if not groups:
        raise ValueError("frequencies must have at least one group")
    outcomes = list(frequencies[groups[0]])
    if not outcomes:
        raise ValueError(f"group {groups[0]!r} has no outcomes")
    for g in groups:
        if list(frequencies[g]) != outcomes:
            raise ValueError(
                f"every group must have the outcomes {outcomes}, but group {g!r} has {list(frequencies[g])}"
            )
    if exact is not None:
        for g in groups:
            if g not in exact or list(exact[g]) != outcomes:
                raise ValueError(
                    f"exact must have the groups {groups} with the outcomes {outcomes}; group {g!r} differs"
                )
    ax = new_or_given_ax(ax, figsize)
    positions = np.arange(len(groups))
    width = 0.8 / len(outcomes)
    for k, outcome in enumerate(outcomes):
        offset = (k - (len(outcomes) - 1) / 2) * width
        heights = [float(frequencies[g][outcome]) for g in groups]
        color = (colors or {}).get(outcome, PALETTE["groups"][k % len(PALETTE["groups"])])
        bars = ax.bar(positions + offset, heights, width=width * 0.95, color=color, alpha=0.8, label=outcome)
        for bar in bars:
            bar.set_gid("bar")
        _label_bars(ax, bars, heights, decimals)
        if exact is not None:
            (marks,) = ax.plot(positions + offset, [float(exact[g][outcome]) for g in groups], ls="none", marker="D",
                               ms=4, color=PALETTE["exact"], label="exact" if k == 0 else None)
            marks.set_gid("exact")
    ax.set_xticks(positions)
    ax.set_xticklabels(groups)
    highest = max(float(frequencies[g][o]) for g in groups for o in outcomes)
    if log:
        ax.set_yscale("log")
        ax.set_ylim(top=highest * 8 if highest > 0 else 1.0)  # room for the legend
    else:
        ax.set_ylim(0, highest * 1.3 if highest > 0 else 1.0)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, loc="upper center", ncols=min(len(outcomes) + (exact is not None), 5))
    parts = []
    if exact is None:
        for g in groups:
            bars = ", ".join(f"{plain(o)} {number(frequencies[g][o], decimals)}" for o in outcomes)
            parts.append(f"{plain(g)}: {bars}")
        text = f"Grouped bars of {plain(ylabel)} per outcome" + (", log scale" if log else "") + ". " + \
            "; ".join(parts) + "."
    else:  # the exact values, all to one precision (enough for the smallest), and how far the bars stray
        values = [float(exact[g][o]) for g in groups for o in outcomes]
        smallest = min((abs(v) for v in values if abs(v) > 1e-12), default=1.0)
        places = int(min(max(decimals, np.ceil(-np.log10(smallest))), 4))
        for g in groups:
            parts.append(f"{plain(g)}: " + ", ".join(f"{plain(o)} {number(exact[g][o], places)}" for o in outcomes))
        gap = max(abs(float(frequencies[g][o]) - float(exact[g][o])) for g in groups for o in outcomes)
        gap = float(np.ceil(gap * 10 ** places) / 10 ** places)  # rounded up: "within" stays true
        text = (f"Bars of {plain(ylabel)} per outcome" + (", log scale" if log else "") +
                "; exact values, " + "; ".join(parts) +
                f". The sampled bars are within {number(gap, places)} of them.")
    return finish(ax, title, text)


def plot_variance_comparison(
    variances: Mapping[str, float],
    ax: Axes | None = None,
    title: str | None = None,
    ylabel: str = "variance",
    log: bool = False,
    decimals: int = 2,
    figsize: tuple[float, float] = (5.6, 3.6),
    note: str | None = None,
) -> Axes:
    r"""A bar per estimator: its variance (e.g. without and with a baseline).

    ``note``, when given, ends the description in place of "the largest is ... times the smallest" (what the
    comparison means, in the caller's words from its numbers: a bar that is only a rescaling of another).

    Parameters
    ----------
    variances : mapping of str to float
        ``name -> variance`` in the order to draw, for instance
        ``{"G_0 (whole return)": 41.2, "reward-to-go": 17.5, "reward-to-go - V(s_t)": 6.1}``.
        Each must be finite and non-negative.
    log : bool
        Logarithmic y axis (variances can differ by orders of magnitude).

    Returns
    -------
    matplotlib.axes.Axes
    """
    names = list(variances)
    if not names:
        raise ValueError("variances must have at least one entry")
    values = []
    for name in names:
        value = float(variances[name])
        if not math.isfinite(value) or value < 0:
            raise ValueError(f"a variance must be finite and non-negative, but variances[{name!r}] = {value}")
        values.append(value)
    if log and min(values) <= 0:
        raise ValueError("log=True needs every variance to be positive")
    ax = new_or_given_ax(ax, figsize)
    positions = np.arange(len(names))
    colors = [PALETTE["groups"][k % len(PALETTE["groups"])] for k in range(len(names))]
    bars = ax.bar(positions, values, color=colors, alpha=0.85)
    for bar in bars:
        bar.set_gid("bar")
    _label_bars(ax, bars, values, decimals)
    ax.set_xticks(positions)
    ax.set_xticklabels(names, fontsize=9)
    if log:
        ax.set_yscale("log")
    else:
        ax.set_ylim(0, max(values) * 1.15 if max(values) > 0 else 1.0)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    bars = ", ".join(f"{plain(name)} {number(v, decimals)}" for name, v in zip(names, values))
    text = f"Bars of {plain(ylabel)} per estimator" + (", log scale" if log else "") + f": {bars}."
    if note:
        text += " " + note
    elif len(values) > 1 and min(values) > 0:
        text += f" The largest is {number(max(values) / min(values), 1)} times the smallest."
    return finish(ax, title, text)
