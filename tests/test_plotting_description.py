"""What a figure shows, in words (reinforce_edu.plotting.description): each plotting function describes its
inputs, and the descriptions name the right numbers for known inputs (the Figure 1 world of the notes)."""

import matplotlib

matplotlib.use("Agg")

import base64  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from reinforce_edu.gridworld import FIGURE1_LAYOUT, FIGURE1_REWARDS, RIGHT, GridWorld, figure1_world, slippery_world  # noqa: E402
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
    assert "A path of 4 moves from (0, 0) to the +5 terminal at (3, 1): right, up, right, right." in text
    assert "Returns G_0 to G_3: 2, 3, 4 and 5." in text


def test_a_bump_is_counted_and_a_long_path_gives_its_first_last_and_extreme_returns(world):
    walk = world.walk("←↑↑→→→↓")  # bumps the left border first, then 7 moves in all
    text = description_of(draw_grid(world, path=walk, returns=True))
    assert "bumping into a wall once" in text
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
    assert "to 5 at (3, 0)." in text
    assert "Arrows lead from the start right 3 times, then up, to the +5 terminal at (3, 1)." in text


def test_another_quantity_on_the_heatmap_is_named_as_such(world):
    text = description_of(plot_value_heatmap(world, np.ones(world.n_states), label="expected visits"))
    assert text.startswith("Heatmap of expected visits per cell.") and "V(s)" not in text
    assert "Expected visits run from" in text  # the verb agrees


def test_q_heatmap_gives_the_four_values_at_the_start_and_the_best_action(world):
    solved = value_iteration(world)
    text = description_of(plot_q_heatmap(world, solved.action_values))
    q = solved.action_values[world.state_index(world.start)]
    names = ("right", "up", "left", "down")
    assert "At the start (0, 0): " + ", ".join(f"{a} {number(v)}" for a, v in zip(names, q)) in text
    assert "best: right and up, tied." in text  # words, not arrows: Q* ties the two first moves


def test_bellman_sweeps_count_the_sweeps_and_find_the_exact_zero(world):
    solved = value_iteration(world, keep_history=True)
    fig = plot_bellman_sweeps(solved, world=world, states=[(0, 0)])
    text = description_of(fig)
    assert text.startswith(f"{len(solved.deltas)} sweeps of an iterative Bellman solver.")
    # the value first falls by 1 a sweep, then jumps to its limit: the low is said (trend, not first and last)
    assert f"(0, 0) falls from {number(solved.history[0, 0])} to a low of −3 at sweep 3, then rises to 2" in text
    assert "then is exactly 0 from sweep" in text


def test_the_bare_board_names_every_exit_and_slip_is_said(world):
    assert description_of(draw_grid(world)) == (
        "A 4 by 4 grid, start (0, 0), terminals +5 at (3, 1), +4 at (1, 3), −1 at (0, 3), other moves −1.")
    assert description_of(draw_grid(slippery_world())).endswith("slip 0.2.")


# ------------------------------------------------------------------ curves, bars, diagrams
def test_numbers_are_written_short_and_never_as_a_false_zero():
    assert [number(v) for v in (2.0, 10000, 1.98, 0.5, -10.0, 0.00036, 3.2e-05, 7.9e-11)] == [
        "2", "10,000", "1.98", "0.5", "−10", "0.00036", "below 10⁻⁴", "below 10⁻¹⁰"]  # never e-notation


def test_a_long_path_writes_a_run_of_one_action_once(world):
    walk = world.walk("↓↓↓↓→→→↑")  # four bumps into the bottom border, then to the +5
    assert "down 4 times, right 3 times, up, bumping into a wall 4 times" in description_of(draw_grid(world, path=walk))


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
    assert "right 1 ± 0.1, up −2.5 ± 0.2, left 0.25 ± 0.3, down 3 ± 0.4" in text
    assert "Exact values (diamonds): right 1, up −2, left 0, down 3." in text
    text = description_of(plot_policy_bars(np.array([0.4, 0.3, 0.2, 0.1])))
    assert "right 0.4, up 0.3, left 0.2, down 0.1" in text and "π_θ(a | s)" in text
    text = description_of(plot_variance_comparison({"G₀": 8.0, "Gₜ": 2.0}))
    assert "G_0 8, G_t 2" in text and "The largest is 4 times the smallest." in text


def test_curves_and_marks():
    x = np.linspace(0, 1, 11)
    text = description_of(plot_objective_curves(x, {"up": 2 * x, "down": -x}, marks={"here": (0.4, 0.8)}))
    assert "up rises from 0 to 2; down falls from 0 to −1" in text
    assert "Marked: here at (0.4, 0.8)." in text
    fig = plot_estimator_curves({"rloo": np.array([[0.1, 0.5, 0.9], [0.3, 0.5, 0.7]])}, optimum=1.0)
    text = description_of(fig)
    assert "against 2 updates" in text and "mean over 2 seeds" in text
    assert "leave-one-out (RLOO): rises from 0.2 to 0.8" in text and "The optimum 1 is dashed." in text


def test_diagrams_describe_their_structure():
    assert "the agent" in description_of(draw_agent_environment_loop())
    assert "s_0 to s_3" in description_of(draw_causal_chain(steps=3))
    graph = description_of(draw_computation_graph())
    assert "φ(s), then h = tanh(W_1 φ(s) + ν_1)" in graph and "loss ℓ = −Ψ log π(a | s)" in graph


# ------------------------------------------------------------------ figures of several panels, as_image
def test_a_figure_of_two_panels_names_them_by_place_and_title(world):
    fig, axes = plt.subplots(1, 2)
    draw_grid(world, ax=axes[0], title="left one")
    draw_grid(world, ax=axes[1], path=world.walk("→↑→→"), title=r"$G_t$ right")
    text = description_of(fig)
    # the world, the same in both, is said once; each panel then says what is its own
    # the clauses both share once, then each panel's own, as one sentence
    assert text.startswith('Two panels; in each: A 4 by 4 grid, start (0, 0). Left, titled "left one": Terminals +5')
    assert 'Right, titled "G_t right": Other moves −1; a path of 4 moves' in text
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
    assert plain(r"$V(s)$ with step cost $-1$") == "V(s) with step cost −1"
    assert plain(r"$\pi_\theta(\cdot \mid (2, 3))$") == "π_θ(· | (2, 3))"
    assert plain(r"$\hat J_N$ falls like $1/\sqrt{N}$") == "J\u0302_N falls like 1/√N"
    assert plain(r"$\tilde J(\theta; 0)$ and $J$") == "J\u0303(θ; 0) and J"  # the surrogate keeps its tilde


# ------------------------------------------------------------------ the referee's findings (round 4)
def test_a_panel_without_a_description_raises_but_a_colorbar_is_no_panel(world):
    fig, axes = plt.subplots(1, 2)
    draw_grid(world, ax=axes[0])
    axes[1].plot([0, 1], [0, 1])
    with pytest.raises(ValueError, match="1 of the 2 panels"):
        description_of(fig)
    plt.close(fig)
    ax = plot_value_heatmap(world, value_iteration(world).values)  # draws a colorbar beside it
    assert len(ax.figure.axes) == 2 and description_of(ax.figure).startswith("Heatmap of V(s)")


def test_trend_says_a_big_setback_inside_a_rising_curve_and_a_place_in_words():
    assert trend(range(6), [-10, -5, -0.3, -1.45, 0, 1.27], at="after {} episodes") == (
        "rises from −10 to 1.27, dropping on the way from −0.3 to −1.45 after 3 episodes")
    assert trend([0, 1, 2], [0, 2.3, 1], at="after {} episodes") == (
        "rises from 0 to a peak of 2.3 after 1 episodes, then falls to 1")


def test_plain_writes_minus_signs_and_the_norm_and_one_subscript_notation():
    assert plain("a random episode: 11 moves, total reward -5") == "a random episode: 11 moves, total reward −5"
    assert plain(r"$\nabla J / \|\nabla J\|$") == "∇ J / ‖∇ J‖"
    assert plain(r"$Q^*(s, a)$") == "Q*(s, a)"
    assert plain(r"$G_t - V_{H-t}(s_t)$") == "G_t − V_(H−t)(s_t)"
    assert plain("An episode (G₀ = -2)") == "An episode (G_0 = −2)"
    assert plain("(± 2 s.e.)") == "(± 2 standard errors)"


def test_a_lead_sentence_goes_first_and_arrows_are_words(world):
    image = as_image(draw_grid(world, path=world.walk("→↑→→")), lead="The path reaches the +5")
    assert image.alt.startswith("The path reaches the +5. A 4 by 4 grid")
    assert not set("→↑←↓") & set(image.alt)


def test_a_cut_off_path_says_so_and_a_policy_into_a_wall_keeps_bumping():
    free = GridWorld(FIGURE1_LAYOUT, FIGURE1_REWARDS, step_cost=0.0)
    greedy = np.zeros((free.n_states, free.n_actions))
    greedy[:, RIGHT] = 1.0
    run = free.walk("→" * 6)
    text = description_of(draw_grid(free, policy=greedy, path=run))
    assert "from the start they lead" not in text  # shorter wording
    assert "lead from the start right 3 times to (3, 0), where it keeps bumping into the wall" in text
    assert "cut off after 6 moves at (3, 0), having bumped into a wall 3 times" in text


def test_estimator_curves_name_their_lines_readably_and_say_which_coincide():
    same = np.array([[0.2, 0.5, 0.8]])
    text = description_of(plot_estimator_curves({"batch_mean": same, "rloo": same.copy()}, line="estimator"))
    assert "batch mean: rises from 0.2 to 0.8" in text and "_" not in text
    assert "The lines of batch mean and leave-one-out (RLOO) coincide" in text
    text = description_of(plot_estimator_curves({"1 process": same, "2 processes": same + 0.1},
                                                line="process count"))
    assert "one line per process count" in text and "2 processes: rises" in text
