"""What every plotting module shares: the "new or given Axes" rule, the colour scale, the colour bar, the title.

Each plotting function takes an optional ``ax``.  When it is omitted the
function draws on a new figure of ``figsize`` with matplotlib's constrained
layout (so titles, labels and colour bars never overlap); when it is given it
must be a matplotlib ``Axes`` and is drawn on as it is.
"""

from __future__ import annotations

from typing import Any

import matplotlib.colors as mcolors
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Colormap, Normalize

from .description import describe

__all__ = ["add_colorbar", "color_scale", "finish", "new_or_given_ax"]


def new_or_given_ax(ax: Any, figsize: tuple[float, float]) -> Axes:
    """``ax`` itself, or the Axes of a new ``figsize`` figure with constrained layout when ``ax`` is None.

    Raises
    ------
    TypeError
        When ``ax`` is neither None nor a matplotlib Axes.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=figsize, layout="constrained")
        return ax
    if not isinstance(ax, Axes):
        raise TypeError(f"ax must be a matplotlib Axes or None, got {type(ax).__name__}")
    return ax


def color_scale(
    values: np.ndarray, vmin: float | None, vmax: float | None, cmap: str,
) -> tuple[Normalize, Colormap]:
    """The colour normalisation and colour map of a heatmap of ``values``.

    The range is ``[vmin, vmax]``, each defaulting to the extreme of
    ``values``; a flat range (all values equal) is widened by one on each side
    so that every cell gets the middle colour.
    """
    low = float(values.min()) if vmin is None else float(vmin)
    high = float(values.max()) if vmax is None else float(vmax)
    if high <= low:  # a flat map: widen so every cell gets the middle colour
        low, high = low - 1.0, high + 1.0
    return mcolors.Normalize(vmin=low, vmax=high), plt.get_cmap(cmap)


def add_colorbar(ax: Axes, norm: Normalize, colormap: Colormap, label: str) -> None:
    """A colour bar of ``colormap`` over ``norm`` beside ``ax``, labelled ``label``."""
    mappable = ScalarMappable(norm=norm, cmap=colormap)
    ax.figure.colorbar(mappable, ax=ax, fraction=0.046, pad=0.04, label=label)


def finish(ax: Axes, title: str | None = None, description: str | None = None) -> Axes:
    """Set the title when one is given, attach the description (what the picture shows, in words, for its alt
    text: :mod:`.description`) when one is given, and return ``ax`` (the last line of every plotting function)."""
    if title is not None:
        ax.set_title(title)
    if description is not None:
        describe(ax, description)
    return ax
