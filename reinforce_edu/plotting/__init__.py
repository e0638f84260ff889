"""Plotting helpers of the book: grid worlds, estimates, gradients and training curves (matplotlib, no plt.show).

=====================  ==========================================================================
module                 what it draws
=====================  ==========================================================================
:mod:`.grid`           the grid world (Figure 1) with policies, paths and returns
:mod:`.values`         value and Q heatmaps, Bellman sweeps, discount weights, bars per action
:mod:`.estimates`      Monte Carlo estimates, policy bars, trajectory and outcome distributions
:mod:`.curves`         curves of an objective against one parameter (chapters 7, 9 and 14)
:mod:`.gradients`      a policy gradient on the grid, estimates against exact values
:mod:`.training`       learning curves, action probabilities and diagnostics of training runs
:mod:`.groups`         group estimators: learning curves, bias and variance
:mod:`.prefix_tree`    the prefix tree of a token task (every answer is one path)
:mod:`.diagrams`       the agent-environment loop, the causal chain, the computation graph of the loss
:mod:`.description`    what a figure shows, in words: its alt text, and the figure as a display object
=====================  ==========================================================================

Every function draws on the ``ax`` you pass or on a new figure with constrained
layout (:mod:`._axes`), returns what it drew on, and never calls ``plt.show()``.
Every function also describes what it drew, from its inputs (``description_of(ax)``:
what is plotted, the key numbers, the trend), so that ``as_image(ax)`` shows the figure
with that description as its alt text.
"""

from ..extras import require

try:
    import matplotlib  # noqa: F401 (only its presence is checked here)
except ModuleNotFoundError:  # the plot extra
    require("matplotlib", "plot")

from .curves import plot_objective_curves
from .description import FigureImage, as_image, describe, description_of
from .diagrams import (
    BACKWARD_COLOR,
    FORWARD_COLOR,
    POLICY_COLOR,
    WORLD_COLOR,
    draw_agent_environment_loop,
    draw_causal_chain,
    draw_computation_graph,
)
from .estimates import (
    plot_mc_convergence,
    plot_mc_histograms,
    plot_outcome_frequencies,
    plot_policy_bars,
    plot_trajectory_distribution,
    plot_variance_comparison,
)
from .gradients import plot_estimate_vs_exact, plot_gradient_field
from .grid import artists_with_gid, draw_grid
from .groups import ESTIMATOR_NAMES, plot_bias_variance, plot_estimator_curves
from .prefix_tree import plot_prefix_tree, prefix_tree_layout
from .training import (
    X_AXES,
    plot_action_probabilities,
    plot_learning_curve,
    plot_learning_curves,
    plot_training_diagnostics,
    save_learning_curve,
)
from .values import (
    plot_action_bars,
    plot_bellman_sweeps,
    plot_discount_weights,
    plot_q_heatmap,
    plot_value_heatmap,
)

__all__ = [
    # grid
    "artists_with_gid", "draw_grid", "plot_value_heatmap", "plot_q_heatmap", "plot_bellman_sweeps",
    "plot_discount_weights", "plot_action_bars",
    # estimates
    "plot_mc_histograms", "plot_mc_convergence", "plot_policy_bars", "plot_trajectory_distribution",
    "plot_variance_comparison", "plot_outcome_frequencies", "plot_objective_curves",
    # gradients
    "plot_gradient_field", "plot_estimate_vs_exact",
    # training
    "X_AXES", "plot_learning_curve", "plot_learning_curves", "plot_action_probabilities",
    "plot_training_diagnostics", "save_learning_curve",
    # groups
    "ESTIMATOR_NAMES", "plot_estimator_curves", "plot_bias_variance",
    # diagrams
    "draw_agent_environment_loop", "draw_causal_chain", "draw_computation_graph", "BACKWARD_COLOR", "FORWARD_COLOR",
    "POLICY_COLOR", "WORLD_COLOR",
    # prefix tree
    "plot_prefix_tree", "prefix_tree_layout",
    # descriptions (alt text)
    "FigureImage", "as_image", "describe", "description_of",
]
