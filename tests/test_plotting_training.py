"""Tests of reinforce_edu.plotting.training: learning curves and action probabilities drawn from a history."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from reinforce_edu.plotting import artists_with_gid  # noqa: E402
from reinforce_edu.plotting.training import (  # noqa: E402
    moving_average,
    plot_action_probabilities,
    plot_learning_curve,
    plot_learning_curves,
    plot_training_diagnostics,
    save_learning_curve,
)
from reinforce_edu.reinforce import train_notes_loop  # noqa: E402
from reinforce_edu.trainer import train  # noqa: E402


@pytest.fixture(scope="module")
def batched():
    return train("figure1", num_updates=40, seed=0)


@pytest.fixture(scope="module")
def notes():
    return train_notes_loop("figure1", num_episodes=120, evaluate_every=20, seed=0)


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def test_learning_curve_shows_exact_return_samples_and_optimum(batched):
    ax = plot_learning_curve(batched)
    (exact,) = artists_with_gid(ax, "exact-return")
    xs, ys = exact.get_data()
    assert len(xs) == len(batched.history) + 1  # every update, then the final policy
    np.testing.assert_allclose(ys[:-1], batched.history.exact_return)
    assert ys[-1] == pytest.approx(batched.final_return)
    np.testing.assert_array_equal(xs[:-1], batched.history.episodes)
    (optimum,) = artists_with_gid(ax, "optimum")
    assert optimum.get_ydata()[0] == pytest.approx(2.0)
    assert len(artists_with_gid(ax, "mean-return")) == 1
    assert ax.get_xlabel() == "episodes trained on"


def test_learning_curve_of_the_notes_loop_skips_unevaluated_episodes(notes):
    ax = plot_learning_curve(notes, x="updates", discounted=True, show_samples=False)
    (exact,) = artists_with_gid(ax, "exact-return")
    xs, ys = exact.get_data()
    np.testing.assert_array_equal(xs[:-1], [0, 20, 40, 60, 80, 100])
    assert np.isfinite(ys).all()
    assert artists_with_gid(ax, "optimum")[0].get_ydata()[0] == pytest.approx(notes.optimal_discounted_return)
    assert artists_with_gid(ax, "mean-return") == []


def test_several_runs_on_one_axes(batched, notes):
    ax = plot_learning_curves({"notes' loop": notes, "batched": batched})
    assert len(artists_with_gid(ax, "exact-return")) == 2
    assert len(artists_with_gid(ax, "optimum")) == 1
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert "notes' loop" in labels and "batched" in labels


def test_action_probabilities_at_the_start(batched, notes):
    ax = plot_action_probabilities(batched, 0)
    lines = artists_with_gid(ax, "action-probability")
    assert len(lines) == 4
    np.testing.assert_allclose(np.sum([line.get_ydata() for line in lines], axis=0), 1.0)
    np.testing.assert_allclose(lines[0].get_ydata(), batched.history.tables[:, 0, 0])
    assert "cell (0, 0)" in ax.get_title()
    assert [t.get_text() for t in ax.get_legend().get_texts()][0] == "→ right"
    ax = plot_action_probabilities(notes, 0)
    assert len(artists_with_gid(ax, "action-probability")[0].get_xdata()) == 6  # only the evaluated episodes


def test_diagnostics_and_saving(batched, tmp_path):
    fig = plot_training_diagnostics(batched)
    assert len(fig.axes) == 3
    assert artists_with_gid(fig, "grad-norm") and artists_with_gid(fig, "entropy")
    path = save_learning_curve(batched, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").read_bytes()[:4] == b"\x89PNG"
    assert path.endswith("curve.png")


def test_moving_average():
    np.testing.assert_allclose(moving_average([1.0, 3.0, 5.0, 7.0], 2), [1.0, 2.0, 4.0, 6.0])
    np.testing.assert_allclose(moving_average([2.0, 4.0], 1), [2.0, 4.0])


def test_bad_inputs(batched):
    valid = r"\['episodes', 'seconds', 'steps', 'updates'\]"
    with pytest.raises(ValueError, match=r"unknown x 'time'; valid xs are " + valid):
        plot_learning_curve(batched, x="time")
    with pytest.raises(TypeError, match="expected a TrainingResult or a TrainingHistory, got dict"):
        plot_learning_curve({})
    with pytest.raises(ValueError, match="runs must contain at least one TrainingResult"):
        plot_learning_curves({})
    with pytest.raises(ValueError, match=r"state must be in \[0, 16\), got 16"):
        plot_action_probabilities(batched, 16)
    with pytest.raises(ValueError, match="no policy tables; train with record_tables=True"):
        plot_action_probabilities(train("figure1", num_updates=2, record_tables=False), 0)
