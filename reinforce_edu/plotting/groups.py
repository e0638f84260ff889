"""Figures of the language-model chapter: learning curves per group estimator, and their exact bias and variance."""

from __future__ import annotations

from typing import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from .description import describe, number, trend

__all__ = ["ESTIMATOR_NAMES", "plot_estimator_curves", "plot_bias_variance"]

#: How a description names each estimator of the library: words a screen reader says, not code names
#: ("batch_mean" is read "batch underscore mean").
ESTIMATOR_NAMES = {
    "reinforce": "REINFORCE", "batch_mean": "batch mean", "rloo": "leave-one-out (RLOO)", "grpo": "GRPO",
    "grpo_no_std": "GRPO without the std", "grpo_no_length": "GRPO without the length division",
    "dr_grpo": "Dr. GRPO", "bnpo": "BNPO", "dapo": "DAPO",
}


def spoken(name: str, names: Mapping[str, str] | None = None) -> str:
    """How a description names ``name``: ``names[name]``, else its entry in :data:`ESTIMATOR_NAMES`, else
    itself."""
    return (names or {}).get(name, ESTIMATOR_NAMES.get(name, name))


def plot_estimator_curves(curves: Mapping[str, np.ndarray], optimum: float | None = None, ax=None,
                          title: str | None = None, line: str = "estimator",
                          names: Mapping[str, str] | None = None):
    """Exact expected reward against updates, one line per estimator (mean over seeds, band = min..max).

    ``curves[name]`` has shape (seeds, updates + 1), as returned by
    :func:`reinforce_edu.sequence_training.compare_estimators`.  ``line`` says in the description what one
    line stands for ("one line per process count"); ``names`` how the description names each line (default
    :data:`ESTIMATOR_NAMES`).  Two lines whose means agree everywhere to within 0.001 are said to coincide
    (one hides the other in the picture).
    """
    per_line = line  # (``line`` is reused for the drawn lines below)
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    for name, runs in curves.items():
        runs = np.atleast_2d(np.asarray(runs, dtype=float))
        steps = np.arange(runs.shape[1])
        line, = ax.plot(steps, runs.mean(axis=0), label=name, lw=1.8)
        if runs.shape[0] > 1:
            ax.fill_between(steps, runs.min(axis=0), runs.max(axis=0), color=line.get_color(), alpha=0.15)
    if optimum is not None:
        ax.axhline(optimum, color="black", ls="--", lw=1, label="optimum")
    ax.set_xlabel("update")
    ax.set_ylabel("exact expected reward")
    ax.set_title(title or "Exact expected reward during training")
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    parts = []
    means = {name: np.atleast_2d(np.asarray(runs, dtype=float)).mean(axis=0) for name, runs in curves.items()}
    for name, mean in means.items():
        # "name: rises ..." agrees with any name ("2 processes", "GRPO").
        parts.append(f"{spoken(name, names)}: {trend(np.arange(len(mean)), mean, 'update', at='after {} updates')}")
    seeds = np.atleast_2d(np.asarray(next(iter(curves.values())), dtype=float)).shape[0]
    updates = len(next(iter(means.values()))) - 1
    text = (f"Exact expected reward against {updates} updates, one line per {per_line}"
            + (f" (mean over {seeds} seeds, band from lowest to highest)" if seeds > 1 else "") + ": "
            + "; ".join(parts) + ".")
    hidden = [(a, b) for i, a in enumerate(means) for b in list(means)[i + 1:]
              if np.max(np.abs(means[a] - means[b])) < 1e-3]
    for a, b in hidden:
        text += f" The lines of {spoken(a, names)} and {spoken(b, names)} coincide, one hidden under the other."
    if optimum is not None:
        text += f" The optimum {number(optimum)} is dashed."
    describe(ax, text)
    return ax.figure


def plot_bias_variance(rows: Sequence[dict], axes=None, title: str | None = None):
    """Two bar charts from :func:`reinforce_edu.group_analysis.bias_variance_table`.

    Left the relative bias, right the total variance.
    """
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    names = [row["estimator"] for row in rows]
    x = np.arange(len(names))
    axes[0].bar(x, [row["relative bias"] for row in rows], color="tab:red", alpha=0.8, label="relative bias")
    axes[0].bar(x, [row["residual bias"] for row in rows], color="black", alpha=0.6, width=0.4, label="not a rescaling")
    axes[0].set_title("bias  ‖E[u] − ∇J‖ / ‖∇J‖")
    axes[0].legend(fontsize=8)
    axes[1].bar(x, [row["total variance"] for row in rows], color="tab:blue", alpha=0.8)
    axes[1].set_title("total variance of u")
    for ax in axes:
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=30, ha="right", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    figure = axes[0].figure
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    bias = ", ".join(f"{spoken(row['estimator'])} {number(row['relative bias'])}"
                     + (f" ({number(row['residual bias'])} not a rescaling)" if row["residual bias"] >= 0.005 else
                        "")
                     for row in rows)
    variance = ", ".join(f"{spoken(row['estimator'])} {number(row['total variance'], 3)}" for row in rows)
    describe(figure, f"Two bar charts over {len(rows)} estimators. Left, the relative bias "
                     f"‖E[u] − ∇J‖ / ‖∇J‖, with the part that is not a rescaling of the gradient as a dark "
                     f"bar: {bias}. Right, the total variance of u: {variance}.")
    return figure
