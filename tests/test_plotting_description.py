"""What a figure shows, in words (reinforce_edu.plotting.description): each plotting function describes its
inputs, and the descriptions name the right numbers for known inputs (the Figure 1 world of the notes)."""

import matplotlib

matplotlib.use("Agg")

import base64  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from reinforce_edu.gridworld import figure1_world, slippery_world  # noqa: E402
from reinforce_edu.plotting import (  # noqa: E402
    FigureImage,
    as_image,
    describe,
    description_of,
    draw_agent_environment_loop,
    draw_causal_chain,
    draw_computation_graph,
    draw_grid,
    plot_action_bars,
    plot_bellman_sweeps,
    plot_discount_weights,
    plot_estimator_curves,
    plot_objective_curves,
    plot_policy_bars,
    plot_q_heatmap,
    plot_value_heatmap,
    plot_variance_comparison,
)
from reinforce_edu.plotting.description import number, plain, trend  # noqa: E402
from reinforce_edu.solvers import value_iteration  # noqa: E402


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


@pytest.fixture
def world():
    return figure1_world()


# ------------------------------------------------------------------ the grid of the notes
def test_the_worked_path_names_its_moves_its_end_and_the_returns_2_3_4_5(world):
    ax = draw_grid(world, path=world.walk("→↑→→"), returns=True)
    text = description_of(ax)
    assert text.startswith("A 4 by 4 grid, start (0, 0), other moves −1.")  # the path says which exit
    assert "A path of 4 moves from (0, 0) to the +5 terminal at (3, 1): → ↑ → →." in text
    assert "Returns G_0 to G_3: 2, 3, 4 and 5." in text


def test_a_bump_is_counted_and_a_long_path_gives_its_first_last_and_extreme_returns(world):
    walk = world.walk("←↑↑→→→↓")  # bumps the left border first, then 7 moves in all
    text = description_of(draw_grid(world, path=walk, returns=True))
    assert "bumping 1 time" in text
    returns = walk.returns()
    assert f"from G_0 = {number(returns[0])} to G_{len(returns) - 1} = {number(returns[-1])}" in text


def test_the_optimal_values_and_policy_of_figure_1(world):
    solved = value_iteration(world)
    text = description_of(plot_value_heatmap(world, solved.values, solved.policy))
    live = [s for s, c in enumerate(world.cells) if not world.is_terminal(c)]
    low = min(live, key=lambda s: solved.values[s])
    assert text.startswith("Heatmap of V(s) per cell.")
    assert f"V(s) runs from {number(solved.values[low])} at {world.cell(low)}".replace("'", "") in text
    # V*(start) = 2, the notes' G_0; the cell below the +5 is worth the +5 itself
    assert "to 5 at (3, 0); 2 at the start." in text
    assert "Policy arrows, one per cell; from the start they lead → → → ↑ to the +5 terminal at (3, 1)." in text


def test_another_quantity_on_the_heatmap_is_named_as_such(world):
    text = description_of(plot_value_heatmap(world, np.ones(world.n_states), label="expected visits"))
    assert text.startswith("Heatmap of expected visits per cell.") and "V(s)" not in text


def test_q_heatmap_gives_the_four_values_at_the_start_and_the_best_action(world):
    solved = value_iteration(world)
    text = description_of(plot_q_heatmap(world, solved.action_values))
    q = solved.action_values[world.state_index(world.start)]
    assert "At the start (0, 0): " + ", ".join(f"{a} {number(v)}" for a, v in zip("→↑←↓", q)) in text
    best = " ".join(a for a, v in zip("→↑←↓", q) if v >= q.max() - 1e-9)
    assert f"best {best}." in text


def test_bellman_sweeps_count_the_sweeps_and_find_the_exact_zero(world):
    solved = value_iteration(world, keep_history=True)
    fig = plot_bellman_sweeps(solved, world=world, states=[(0, 0)])
    text = description_of(fig)
    assert text.startswith(f"{len(solved.deltas)} sweeps of an iterative Bellman solver.")
    assert f"(0, 0) from {number(solved.history[0, 0])} to 2" in text
    assert "then is exactly 0 from sweep" in text


def test_the_bare_board_names_every_exit_and_slip_is_said(world):
    assert description_of(draw_grid(world)) == (
        "A 4 by 4 grid, start (0, 0), terminals +5 at (3, 1), +4 at (1, 3), −1 at (0, 3), other moves −1.")
    assert description_of(draw_grid(slippery_world())).endswith("slip 0.2.")


# ------------------------------------------------------------------ curves, bars, diagrams
def test_numbers_are_written_short_and_never_as_a_false_zero():
    assert [number(v) for v in (2.0, 10000, 1.98, 0.5, -10.0, 0.00036, 3.2e-05)] == [
        "2", "10,000", "1.98", "0.5", "−10", "0.00036", "3.2e−05"]


def test_a_long_path_writes_a_run_of_one_action_once(world):
    walk = world.walk("↓↓↓↓→→→↑")  # four bumps into the bottom border, then to the +5
    assert "↓ × 4 → → → ↑" in description_of(draw_grid(world, path=walk))


def test_trend_names_the_ends_and_a_peak():
    assert trend([0, 1, 2], [0.39, 1.2, 1.98]) == "rises from 0.39 to 1.98"
    assert trend([0, 1, 2], [4, 2, 0.5]) == "falls from 4 to 0.5"
    assert trend([0, 1, 2], [0, 2.3, 1], "x") == "rises from 0 to a peak of 2.3 at x = 1, then falls to 1"
    assert trend([0, 1], [3, 3]) == "stays at 3"


def test_discount_weights_give_each_horizon():
    text = description_of(plot_discount_weights([0.9, 0.99], length=300))
    assert "k from 0 to 299" in text
    assert "γ = 0.9 falls from 1 to nearly 0, and to 1/e near its horizon 1/(1 − γ) = 10 steps" in text
    assert "γ = 0.99 falls from 1 to 0.05" in text
    assert "horizon 1/(1 − γ) = 100 steps" in text


def test_bars_name_every_value():
    text = description_of(plot_action_bars([1.0, -2.5, 0.25, 3.0], errors=[0.1, 0.2, 0.3, 0.4],
                                           exact=[1, -2, 0, 3]))
    assert "→ 1 ± 0.1, ↑ −2.5 ± 0.2, ← 0.25 ± 0.3, ↓ 3 ± 0.4" in text
    assert "Exact values (diamonds): → 1, ↑ −2, ← 0, ↓ 3." in text
    text = description_of(plot_policy_bars(np.array([0.4, 0.3, 0.2, 0.1])))
    assert "→ 0.4, ↑ 0.3, ← 0.2, ↓ 0.1" in text and "π(a | s)" in text
    text = description_of(plot_variance_comparison({"G₀": 8.0, "Gₜ": 2.0}))
    assert "G₀ 8, Gₜ 2" in text and "The largest is 4 times the smallest." in text


def test_curves_and_marks():
    x = np.linspace(0, 1, 11)
    text = description_of(plot_objective_curves(x, {"up": 2 * x, "down": -x}, marks={"here": (0.4, 0.8)}))
    assert "up rises from 0 to 2; down falls from 0 to −1" in text
    assert "Marked: here at (0.4, 0.8)." in text
    fig = plot_estimator_curves({"rloo": np.array([[0.1, 0.5, 0.9], [0.3, 0.5, 0.7]])}, optimum=1.0)
    text = description_of(fig)
    assert "against 2 updates" in text and "mean over 2 seeds" in text
    assert "rloo rises from 0.2 to 0.8" in text and "The optimum 1 is dashed." in text


def test_diagrams_describe_their_structure():
    assert "the agent" in description_of(draw_agent_environment_loop())
    assert "s_0 to s_3" in description_of(draw_causal_chain(steps=3))
    graph = description_of(draw_computation_graph())
    assert "φ(s), then h = tanh(W_1 φ(s) + ν_1)" in graph and "loss ℓ = -Ψ log π(a | s)" in graph


# ------------------------------------------------------------------ figures of several panels, as_image
def test_a_figure_of_two_panels_names_them_by_place_and_title(world):
    fig, axes = plt.subplots(1, 2)
    draw_grid(world, ax=axes[0], title="left one")
    draw_grid(world, ax=axes[1], path=world.walk("→↑→→"), title=r"$G_t$ right")
    text = description_of(fig)
    # the world, the same in both, is said once; each panel then says what is its own
    assert text.startswith("Two panels. Left, titled \"left one\": A 4 by 4 grid, start (0, 0), terminals +5")
    assert 'Right, titled "G_t right": A 4 by 4 grid, start (0, 0), other moves −1. A path of 4 moves' in text
    fig, axes = plt.subplots(1, 2)
    draw_grid(world, ax=axes[0], path=world.walk("↑↑↑"))
    draw_grid(world, ax=axes[1], path=world.walk("→↑→→"))
    text = description_of(fig)  # the world, the same in both, is said once
    assert text.startswith("Two panels; in each: A 4 by 4 grid, start (0, 0), other moves −1. Left: A path of 3")
    assert text.count("A 4 by 4 grid") == 1


def test_as_image_shows_the_png_and_gives_the_description_as_text(world):
    ax = draw_grid(world, path=world.walk("→↑→→"), returns=True)
    image = as_image(ax)
    assert isinstance(image, FigureImage) and not plt.fignum_exists(ax.figure.number)  # closed: shown once
    bundle = image._repr_mimebundle_()
    assert bundle["text/plain"] == repr(image) == description_of(ax.figure)
    png = bundle["image/png"]
    png = base64.b64decode(png) if isinstance(png, str) else png
    assert png.startswith(b"\x89PNG")
    assert as_image(plt.figure(), alt="A blank figure, nothing drawn.").alt == "A blank figure, nothing drawn."


def test_missing_or_bad_descriptions_are_refused():
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    with pytest.raises(ValueError, match="no panel of this figure has a description"):
        as_image(fig)
    with pytest.raises(ValueError, match="this Axes has no description"):
        description_of(ax)
    with pytest.raises(ValueError, match="must say what the figure shows"):
        describe(ax, "   ")
    with pytest.raises(TypeError, match="must be a str"):
        describe(ax, 3)
    with pytest.raises(TypeError, match="Axes or Figure"):
        describe("ax", "text")


def test_plain_reads_mathtext_aloud():
    assert plain(r"$V(s)$ with step cost $-1$") == "V(s) with step cost -1"
    assert plain(r"$\pi_\theta(\cdot \mid (2, 3))$") == "π_θ(· | (2, 3))"
    assert plain(r"$\hat J_N$ falls like $1/\sqrt{N}$") == "J\u0302_N falls like 1/√N"
    assert plain(r"$\tilde J(\theta; 0)$ and $J$") == "J\u0303(θ; 0) and J"  # the surrogate keeps its tilde
