"""Tests of reinforce_edu.plotting.estimates: the figures show the numbers they are given, deterministically."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from reinforce_edu.gridworld import corridor_world, figure1_world  # noqa: E402
from reinforce_edu.monte_carlo import MonteCarloStudy, monte_carlo_study  # noqa: E402
from reinforce_edu.plotting import estimates as estimates_module  # noqa: E402
from reinforce_edu.plotting.curves import plot_objective_curves  # noqa: E402
from reinforce_edu.plotting.estimates import (  # noqa: E402
    plot_mc_convergence,
    plot_mc_histograms,
    plot_outcome_frequencies,
    plot_policy_bars,
    plot_trajectory_distribution,
    plot_variance_comparison,
)
from reinforce_edu.plotting.grid import artists_with_gid  # noqa: E402
from reinforce_edu.policies import uniform_policy  # noqa: E402
from reinforce_edu.trajectories import enumerate_trajectories  # noqa: E402


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def study():
    world = corridor_world(3, reward=2.0, step_cost=-1.0, slip=0.2)
    return monte_carlo_study(world, uniform_policy(world), ns=(10, 100, 1000), seeds=40, horizon=4)


def pixels(figure: Figure) -> np.ndarray:
    figure.canvas.draw()
    return np.asarray(figure.canvas.buffer_rgba()).copy()


def bar_heights(ax: Axes) -> list[float]:
    return [patch.get_height() for patch in artists_with_gid(ax, "bar")]


def test_module_exports_exactly_its_plotting_functions():
    assert sorted(estimates_module.__all__) == sorted(
        name for name in dir(estimates_module) if name.startswith("plot_") and callable(getattr(estimates_module, name))
    )


# ------------------------------------------------------------------ Monte Carlo
def test_histograms_have_one_panel_per_n_with_all_runs_the_exact_line_and_the_band(study):
    fig = plot_mc_histograms(study, bins=12)
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    for i, ax in enumerate(fig.axes):
        bars = artists_with_gid(ax, "histogram")
        assert len(bars) == 12
        assert sum(b.get_height() for b in bars) == len(study.seeds)  # every run is counted once
        (line,) = artists_with_gid(ax, "exact")
        assert line.get_xdata()[0] == pytest.approx(study.exact)
        (band,) = artists_with_gid(ax, "band")
        half = 2 * study.std / np.sqrt(study.ns[i])
        assert band.get_x() == pytest.approx(study.exact - half)
        assert band.get_x() + band.get_width() == pytest.approx(study.exact + half)
        assert f"N = {study.ns[i]}" in ax.get_title(loc="left")
    # The band narrows with N: the whole point of the figure.
    widths = [artists_with_gid(ax, "band")[0].get_width() for ax in fig.axes]
    assert widths[0] > widths[1] > widths[2]


def test_histograms_draw_on_a_given_figure_and_are_deterministic(study):
    fig = plt.figure(figsize=(5, 5))
    assert plot_mc_histograms(study, fig=fig, title="t") is fig
    assert np.array_equal(pixels(plot_mc_histograms(study)), pixels(plot_mc_histograms(study)))


def test_convergence_plots_the_rms_errors_against_sigma_over_root_n(study):
    ax = plot_mc_convergence(study)
    assert isinstance(ax, Axes) and ax.get_xscale() == "log" and ax.get_yscale() == "log"
    (points,) = artists_with_gid(ax, "rms-error")
    np.testing.assert_allclose(points.get_xdata(), study.ns)
    np.testing.assert_allclose(points.get_ydata(), study.rms_errors)
    (line,) = artists_with_gid(ax, "predicted")
    np.testing.assert_allclose(line.get_ydata(), study.std / np.sqrt(line.get_xdata()))
    assert len(artists_with_gid(ax, "run-error")) == len(study.ns)
    assert artists_with_gid(plot_mc_convergence(study, show_runs=False), "run-error") == []
    assert np.array_equal(pixels(plot_mc_convergence(study).figure), pixels(plot_mc_convergence(study).figure))


def test_monte_carlo_plots_need_a_study():
    with pytest.raises(TypeError, match="study must be a MonteCarloStudy"):
        plot_mc_histograms({"estimates": [1, 2]})
    with pytest.raises(TypeError, match="study must be a MonteCarloStudy"):
        plot_mc_convergence(None)


def test_histogram_options_are_checked(study):
    with pytest.raises(ValueError, match="bins must be a positive integer, got 0"):
        plot_mc_histograms(study, bins=0)
    with pytest.raises(ValueError, match="z must be positive, got -1"):
        plot_mc_histograms(study, z=-1)
    with pytest.raises(TypeError, match="fig must be a matplotlib Figure"):
        plot_mc_histograms(study, fig="figure")


def test_a_study_with_an_exact_hit_still_plots_on_log_axes():
    exact_hit = MonteCarloStudy((1, 4), (0, 1), np.array([[1.0, 2.0], [1.5, 1.5]]), np.zeros((2, 2)), 1.5, 1.0)
    ax = plot_mc_convergence(exact_hit)  # zero errors are left out of the log-scale dots
    assert len(artists_with_gid(ax, "run-error")[1].get_offsets()) == 0


# -------------------------------------------------------------- distributions
def test_policy_bars_show_the_probabilities_in_action_order_with_arrows():
    ax = plot_policy_bars([0.4, 0.3, 0.2, 0.1], title="(2, 3)")
    assert bar_heights(ax) == [0.4, 0.3, 0.2, 0.1]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["→", "↑", "←", "↓"]
    assert [t.get_text() for t in artists_with_gid(ax, "bar-label")] == ["0.40", "0.30", "0.20", "0.10"]
    assert ax.get_legend() is None


def test_policy_bars_group_several_distributions():
    ax = plot_policy_bars({"before": [0.25] * 4, "after": [0.7, 0.1, 0.1, 0.1]})
    assert bar_heights(ax) == [0.25] * 4 + [0.7, 0.1, 0.1, 0.1]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["before", "after"]


@pytest.mark.parametrize(
    "probs, match",
    [([0.5, 0.5], r"must have shape \(4,\)"), ([0.5, 0.6, 0.0, 0.0], "must sum to 1"),
     ([1.5, -0.5, 0.0, 0.0], "entry 1 is -0.5"), ({"x": [1, 0, 0]}, r"distribution 'x' must have shape \(4,\)"),
     ({}, "at least one")],
)
def test_policy_bars_reject_what_is_not_a_distribution(probs, match):
    with pytest.raises(ValueError, match=match):
        plot_policy_bars(probs)


def test_policy_bars_need_an_axes():
    with pytest.raises(TypeError, match="ax must be a matplotlib Axes or None, got str"):
        plot_policy_bars([1, 0, 0, 0], ax="here")


def test_trajectory_distribution_lists_the_most_likely_and_collects_the_rest():
    world = corridor_world(3, reward=2.0, step_cost=-1.0, slip=0.2)
    policy = np.tile([0.7, 0.0, 0.3, 0.0], (3, 1))
    pairs = list(enumerate_trajectories(world, policy, 3))
    ax = plot_trajectory_distribution(pairs, top=5)
    heights = [bar.get_width() for bar in artists_with_gid(ax, "bar")]
    probabilities = sorted((p for _, p in pairs), reverse=True)
    np.testing.assert_allclose(heights[:5], probabilities[:5])
    assert heights[5] == pytest.approx(sum(probabilities[5:]))
    assert sum(heights) == pytest.approx(1.0)
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels[0] == "→ →   $G_0 = 1$" and labels[-1] == f"the other {len(pairs) - 5}"
    named = plot_trajectory_distribution(pairs, top=2, state_names=world.to_mdp().state_names)
    assert [t.get_text() for t in named.get_yticklabels()][0] == "(0,0) → (1,0) → (2,0)   $G_0 = 1$"


def test_trajectory_distribution_without_others_has_no_grey_bar():
    world = corridor_world(2)
    pairs = list(enumerate_trajectories(world, np.tile([1.0, 0, 0, 0], (2, 1)), 2))
    ax = plot_trajectory_distribution(pairs)
    assert [bar.get_width() for bar in artists_with_gid(ax, "bar")] == [1.0]


def test_trajectory_distribution_rejects_bad_pairs():
    with pytest.raises(ValueError, match="at least one"):
        plot_trajectory_distribution([])
    with pytest.raises(TypeError, match=r"pairs\[0\] must be a \(Trajectory, probability\) pair"):
        plot_trajectory_distribution([((0, 1), 0.5)])
    trajectory = figure1_world().walk("→")
    with pytest.raises(ValueError, match=r"pairs\[0\] has probability 1.5"):
        plot_trajectory_distribution([(trajectory, 1.5)])
    with pytest.raises(ValueError, match="top must be a positive integer"):
        plot_trajectory_distribution([(trajectory, 0.5)], top=0)


def test_outcome_frequencies_draw_one_bar_per_group_and_outcome_with_exact_marks():
    frequencies = {"ε = 0": {"+5": 0.0, "+4": 1.0}, "ε = 0.5": {"+5": 0.05, "+4": 0.9}}
    exact = {"ε = 0": {"+5": 0.0, "+4": 1.0}, "ε = 0.5": {"+5": 0.048, "+4": 0.92}}
    ax = plot_outcome_frequencies(frequencies, exact=exact)
    assert bar_heights(ax) == [0.0, 0.05, 1.0, 0.9]  # outcome by outcome, groups within
    marks = artists_with_gid(ax, "exact")
    assert [list(m.get_ydata()) for m in marks] == [[0.0, 0.048], [1.0, 0.92]]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["ε = 0", "ε = 0.5"]
    assert plot_outcome_frequencies(frequencies, log=True).get_yscale() == "log"


def test_outcome_frequencies_need_matching_outcomes():
    with pytest.raises(ValueError, match=r"group 'b' has \['y'\]"):
        plot_outcome_frequencies({"a": {"x": 1.0}, "b": {"y": 1.0}})
    with pytest.raises(ValueError, match="exact must have the groups"):
        plot_outcome_frequencies({"a": {"x": 1.0}}, exact={"b": {"x": 1.0}})
    with pytest.raises(ValueError, match="at least one group"):
        plot_outcome_frequencies({})


def test_variance_comparison_draws_the_given_variances_in_order():
    variances = {"G_0": 41.2, "reward-to-go": 17.5, "with baseline": 6.1}
    ax = plot_variance_comparison(variances)
    assert bar_heights(ax) == [41.2, 17.5, 6.1]
    assert [t.get_text() for t in ax.get_xticklabels()] == list(variances)
    assert [t.get_text() for t in artists_with_gid(ax, "bar-label")] == ["41.20", "17.50", "6.10"]
    assert plot_variance_comparison(variances, log=True).get_yscale() == "log"


@pytest.mark.parametrize(
    "variances, kwargs, match",
    [({}, {}, "at least one"), ({"a": -1.0}, {}, r"variances\['a'\] = -1.0"), ({"a": float("nan")}, {}, "finite"),
     ({"a": 0.0}, {"log": True}, "log=True needs every variance to be positive")],
)
def test_variance_comparison_rejects_bad_variances(variances, kwargs, match):
    with pytest.raises(ValueError, match=match):
        plot_variance_comparison(variances, **kwargs)


def test_objective_curves_plot_the_given_values_and_marks():
    x = np.linspace(0.1, 1.0, 10)
    ax = plot_objective_curves(x, {"G = 2": 2 * np.log(x), "G = -3": -3 * np.log(x)}, marks={"notes": (0.4, -1.83)})
    curves = artists_with_gid(ax, "curve")
    assert [c.get_label() for c in curves] == ["G = 2", "G = -3"]
    np.testing.assert_allclose(curves[1].get_ydata(), -3 * np.log(x))
    (mark,) = artists_with_gid(ax, "mark")
    assert (mark.get_xdata()[0], mark.get_ydata()[0]) == (0.4, -1.83)


def test_objective_curves_reject_mismatched_curves():
    with pytest.raises(ValueError, match=r"curve 'c' must have the shape of x \(3,\), got \(2,\)"):
        plot_objective_curves([0.1, 0.2, 0.3], {"c": [1, 2]})
    with pytest.raises(ValueError, match="at least 2 values"):
        plot_objective_curves([0.1], {"c": [1]})
    with pytest.raises(ValueError, match="at least one curve"):
        plot_objective_curves([0.1, 0.2], {})


def test_every_plot_draws_on_a_given_axes():
    _, ax = plt.subplots()
    assert plot_policy_bars([1, 0, 0, 0], ax=ax) is ax
    _, ax = plt.subplots()
    assert plot_variance_comparison({"a": 1.0}, ax=ax) is ax
    _, ax = plt.subplots()
    assert plot_outcome_frequencies({"a": {"x": 1.0}}, ax=ax) is ax
    _, ax = plt.subplots()
    assert plot_objective_curves([0, 1], {"c": [0, 1]}, ax=ax) is ax


def test_outcome_frequencies_take_a_colour_per_outcome():
    ax = plot_outcome_frequencies({"a": {"+5": 0.2, "−1": 0.8}}, colors={"+5": "#2e7d32", "−1": "#c62828"})
    colours = [matplotlib.colors.to_hex(bar.get_facecolor()) for bar in artists_with_gid(ax, "bar")]
    assert colours == ["#2e7d32", "#c62828"]
