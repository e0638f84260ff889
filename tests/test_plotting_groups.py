"""Figures of the language-model chapter."""

import matplotlib

matplotlib.use("Agg")

import numpy as np

from reinforce_edu.group_analysis import bias_variance_table
from reinforce_edu.group_estimators import ESTIMATORS
from reinforce_edu.plotting import plot_bias_variance, plot_estimator_curves
from reinforce_edu.sequences import two_prompt_task


def test_estimator_curves_draw_one_line_per_estimator_and_the_optimum():
    curves = {"rloo": np.array([[0.1, 0.5, 0.9], [0.2, 0.6, 0.8]]), "grpo": np.array([[0.1, 0.4, 0.7]])}
    figure = plot_estimator_curves(curves, optimum=1.0)
    ax = figure.axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels == ["rloo", "grpo", "optimum"]
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), [0.15, 0.55, 0.85])


def test_bias_variance_bars_follow_the_table():
    task = two_prompt_task()
    rows = bias_variance_table(task, np.zeros((task.n_states, task.n_actions)), 3)
    figure = plot_bias_variance(rows)
    bias_axis, variance_axis = figure.axes
    heights = [patch.get_height() for patch in variance_axis.patches]
    np.testing.assert_allclose(heights, [row["total variance"] for row in rows])
    assert [t.get_text() for t in bias_axis.get_xticklabels()] == list(ESTIMATORS)
