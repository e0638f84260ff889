r"""Curves of an objective against one parameter: how a sum or an expectation moves as a probability moves.

Chapter 9 draws the notes' sum :math:`\sum_t G_t \log \pi_\theta(a_t \mid s_t)` against the probability of the
first action, chapter 7 the chance of reaching the +5 and :math:`J(\pi_\epsilon)` against :math:`\epsilon`, and
chapter 14 :math:`J` and the surrogate along the gradient.  As everywhere in :mod:`reinforce_edu.plotting`: the
function draws on the ``ax`` you pass (or a new figure), returns it, never calls ``plt.show()``, and describes what
it drew (``description_of(ax)``).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes

from ._axes import finish, new_or_given_ax
from .description import number, plain, trend
from .estimates import PALETTE

__all__ = ["plot_objective_curves"]


def plot_objective_curves(
    x: Sequence[float],
    curves: Mapping[str, Sequence[float]],
    marks: Mapping[str, tuple[float, float]] | None = None,
    ax: Axes | None = None,
    xlabel: str = r"$\pi_\theta(a_0 \mid s_0)$",
    ylabel: str = r"$\sum_t G_t \log \pi_\theta(a_t \mid s_t)$",
    title: str | None = None,
    figsize: tuple[float, float] = (5.6, 3.8),
) -> Axes:
    r"""Curves of an objective against one probability (chapter 9: how the sum moves as :math:`\pi` moves).

    Parameters
    ----------
    x : sequence of float, shape (K,)
        The horizontal values (e.g. probabilities of the first action).
    curves : mapping of str to sequence of float, shape (K,)
        ``label -> y`` values computed by the library at each ``x``.
    marks : mapping of str to (float, float), optional
        Points to mark and label (e.g. the notes' worked example).

    Returns
    -------
    matplotlib.axes.Axes
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or len(x) < 2:
        raise ValueError(f"x must be a 1-d sequence of at least 2 values, got shape {x.shape}")
    if not curves:
        raise ValueError("curves must have at least one curve")
    ax = new_or_given_ax(ax, figsize)
    for k, (label, y) in enumerate(curves.items()):
        y = np.asarray(y, dtype=np.float64)
        if y.shape != x.shape:
            raise ValueError(f"curve {label!r} must have the shape of x {x.shape}, got {y.shape}")
        (line,) = ax.plot(x, y, lw=2, color=PALETTE["groups"][k % len(PALETTE["groups"])], label=label)
        line.set_gid("curve")
    for label, (px, py) in (marks or {}).items():
        (point,) = ax.plot([px], [py], "o", color=PALETTE["exact"], ms=6)
        point.set_gid("mark")
        ax.annotate(label, (px, py), xytext=(6, -12), textcoords="offset points", fontsize=8)
    ax.axhline(0, color="black", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    x_name = plain(xlabel)
    lines = "; ".join(f"{plain(label)} {trend(x, y, x_name)}" for label, y in curves.items())
    text = (f"Curves against {x_name} from {number(x[0])} to {number(x[-1])}: {lines}.")
    if marks:
        def mark(label: str, px: float, py: float) -> str:
            try:  # a label that is the point's own value: said once, at its x
                if abs(float(label) - py) <= 0.5 * 10 ** -(len(label.partition(".")[2])):
                    return f"{plain(label)} at {x_name} = {number(px)}"
            except ValueError:
                pass
            return f"{plain(label)} at ({number(px)}, {number(py)})"

        text += " Marked: " + "; ".join(mark(label, px, py) for label, (px, py) in marks.items()) + "."
    return finish(ax, title, text)
