"""Tests of reinforce_edu.plotting.gradients (pictures of policy gradients)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from reinforce_edu.gridworld import figure1_world  # noqa: E402
from reinforce_edu.plotting.gradients import plot_estimate_vs_exact, plot_gradient_field  # noqa: E402
from reinforce_edu.plotting.grid import artists_with_gid  # noqa: E402


def test_gradient_field_draws_one_arrow_per_nonzero_live_component():
    world = figure1_world()
    gradient = np.zeros((16, 4))
    start = world.state_index((0, 0))
    gradient[start] = [0.6, -0.2, -0.2, -0.2]
    goal = world.state_index((3, 1))
    gradient[goal] = [5.0, 5.0, 5.0, 5.0]  # a terminal row is never drawn
    ax = plot_gradient_field(world, gradient, title="g")
    assert len(artists_with_gid(ax, "gradient-up")) == 1
    assert len(artists_with_gid(ax, "gradient-down")) == 3
    assert ax.get_title() == "g"
    plt.close(ax.figure)


def test_gradient_field_rejects_bad_input():
    world = figure1_world()
    with pytest.raises(ValueError, match=r"gradient must have shape \(S, A\) = \(16, 4\), got \(3, 4\)"):
        plot_gradient_field(world, np.zeros((3, 4)))
    bad = np.zeros((16, 4))
    bad[1, 2] = np.inf
    with pytest.raises(ValueError, match=r"gradient\[1, 2\] = inf"):
        plot_gradient_field(world, bad)
    with pytest.raises(TypeError, match="world must be a GridWorld"):
        plot_gradient_field(world.to_mdp(), np.zeros((16, 4)))


def test_estimate_vs_exact_points_and_diagonal():
    exact = np.array([[1.0, -1.0], [0.5, 0.0]])
    ax = plot_estimate_vs_exact(exact, exact + 0.1, standard_error=np.full((2, 2), 0.05))
    (points,) = artists_with_gid(ax, "estimate")
    np.testing.assert_allclose(points.get_xdata(), exact.ravel())
    np.testing.assert_allclose(points.get_ydata(), exact.ravel() + 0.1)
    assert len(artists_with_gid(ax, "diagonal")) == 1
    plt.close(ax.figure)
    with pytest.raises(ValueError, match="same number of entries, got 4 and 3"):
        plot_estimate_vs_exact(exact, np.zeros(3))
    with pytest.raises(ValueError, match="standard_error must have 4 entries, got 2"):
        plot_estimate_vs_exact(exact, exact, standard_error=np.zeros(2))
