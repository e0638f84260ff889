"""Tests of reinforce_edu.plotting.grid and .values: the figures are made, carry their labels, bad input is refused."""

import matplotlib

matplotlib.use("Agg")

import io  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import reinforce_edu.plotting as plotting  # noqa: E402
from reinforce_edu.gridworld import GridWorld, figure1_world, maze_world  # noqa: E402
from reinforce_edu.plotting import (  # noqa: E402
    curves,
    description,
    diagrams,
    estimates,
    gradients,
    groups,
    prefix_tree,
    training,
)
from reinforce_edu.plotting import grid as grid_module  # noqa: E402
from reinforce_edu.plotting import values as values_module  # noqa: E402
from reinforce_edu.plotting.grid import artists_with_gid, draw_grid  # noqa: E402
from reinforce_edu.plotting.values import (  # noqa: E402
    plot_action_bars,
    plot_bellman_sweeps,
    plot_discount_weights,
    plot_q_heatmap,
    plot_value_heatmap,
)
from reinforce_edu.policies import uniform_policy  # noqa: E402
from reinforce_edu.sampling import sample_trajectory  # noqa: E402
from reinforce_edu.solvers import value_iteration  # noqa: E402
from reinforce_edu.values import iterative_policy_evaluation  # noqa: E402


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def world():
    return figure1_world()


@pytest.fixture(scope="module")
def solved(world):
    return value_iteration(world, keep_history=True)


def texts(ax, gid):
    return [t.get_text() for t in artists_with_gid(ax, gid)]


def png_bytes(fig):
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=60, metadata={"Software": None})
    return buffer.getvalue()


# ------------------------------------------------------------------ draw_grid
def test_figure1_walk_has_the_returns_2_3_4_5_in_the_visited_cells(world):
    walk = world.walk("→↑→→")
    ax = draw_grid(world, path=walk, returns=True)
    labels = artists_with_gid(ax, "return")
    assert sorted(t.get_text() for t in labels) == ["$G_{0} = 2$", "$G_{1} = 3$", "$G_{2} = 4$", "$G_{3} = 5$"]
    # Each G_t sits in the cell s_t: (0,0), (1,0), (1,1), (2,1).
    cells = {t.get_text(): (int(np.floor(t.get_position()[0])), int(np.floor(t.get_position()[1]))) for t in labels}
    assert cells == {"$G_{0} = 2$": (0, 0), "$G_{1} = 3$": (1, 0), "$G_{2} = 4$": (1, 1), "$G_{3} = 5$": (2, 1)}
    assert len(artists_with_gid(ax, "path")) == 4
    assert artists_with_gid(ax, "bump") == []


def test_board_has_cells_terminals_rewards_start_and_coordinates(world):
    ax = draw_grid(world)
    assert isinstance(ax, Axes)
    assert len(artists_with_gid(ax, "cell")) == 13
    assert len(artists_with_gid(ax, "terminal")) == 3
    assert sorted(texts(ax, "reward")) == sorted(["+5", "+4", "\u22121"])
    assert texts(ax, "start") == ["start"]
    assert len(texts(ax, "coordinate")) == 16
    assert "(2, 3)" in texts(ax, "coordinate")
    assert artists_with_gid(ax, "wall") == []


def test_terminal_colours_follow_the_sign_of_the_reward(world):
    ax = draw_grid(world)
    faces = {}
    for patch in artists_with_gid(ax, "terminal"):
        faces[tuple(int(v) for v in patch.get_xy())] = patch.get_facecolor()
    green = matplotlib.colors.to_rgba(grid_module.COLORS["positive"])
    red = matplotlib.colors.to_rgba(grid_module.COLORS["negative"])
    assert faces == {(3, 1): green, (1, 3): green, (0, 3): red}


def test_walls_are_drawn_in_the_maze():
    maze = maze_world()
    ax = draw_grid(maze, show_coordinates=False)
    assert len(artists_with_gid(ax, "wall")) == 64 - maze.n_states
    assert texts(ax, "coordinate") == []


def test_a_random_episode_draws_one_arrow_or_bump_per_action(world):
    trajectory = sample_trajectory(world, uniform_policy(world), rng=0)
    ax = draw_grid(world, path=trajectory, returns=True)
    moves = len(artists_with_gid(ax, "path")) + len(artists_with_gid(ax, "bump"))
    assert moves == trajectory.length
    bumps = sum(a == b for a, b in zip(trajectory.states[:-1], trajectory.states[1:]))
    assert len(artists_with_gid(ax, "bump")) == bumps
    shown = len(artists_with_gid(ax, "return")) + len(artists_with_gid(ax, "return-more"))
    assert 0 < shown <= trajectory.length


def test_returns_list_and_state_list_path(world):
    walk = world.walk("→↑")
    ax = draw_grid(world, path=list(walk.states), returns=[7.5, -1.25])
    assert sorted(texts(ax, "return")) == ["$G_{0} = 7.50$", "$G_{1} = -1.25$"]


def test_returns_true_uses_gamma(world):
    ax = draw_grid(world, path=world.walk("→↑→→"), returns=True, gamma=0.5)
    # G_0 = -1 - 0.5 - 0.25 + 0.125 * 5 = -1.125
    assert "$G_{0} = -1.12$" in texts(ax, "return") or "$G_{0} = -1.13$" in texts(ax, "return")


def test_values_and_policy_are_written(world, solved):
    ax = draw_grid(world, values=solved.values, policy=solved.policy)
    assert len(texts(ax, "value")) == 13
    assert len(artists_with_gid(ax, "policy")) == 13  # a greedy policy: one arrow per non-terminal cell
    ax = draw_grid(world, policy=uniform_policy(world))
    assert len(artists_with_gid(ax, "policy")) == 4 * 13


def test_highlight_outlines_cells(world):
    ax = draw_grid(world, highlight=[(0, 0), world.state_index((2, 3))])
    assert len(artists_with_gid(ax, "highlight")) == 2


def test_draw_on_a_given_axes_and_title(world):
    fig, axes = plt.subplots(1, 2)
    out = draw_grid(world, ax=axes[1], title="the world")
    assert out is axes[1]
    assert axes[1].get_title() == "the world"
    assert artists_with_gid(axes[0], "cell") == []


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (dict(values=np.zeros(3)), ValueError, r"values must have shape \(S,\) = \(16,\), got \(3,\)"),
        (dict(values=np.full(16, np.nan)), ValueError, r"values must be finite, but values\[0\]"),
        (dict(policy=np.ones((16, 4))), ValueError,
         r"must sum to 1, but the row of cell \(0, 0\) \(state 0\) sums to 4.0"),
        (dict(policy=np.zeros((16, 3))), ValueError, r"policy must have shape \(S, A\) = \(16, 4\), got \(16, 3\)"),
        (dict(path=[0, 1, 99]), ValueError, r"path\[2\] = 99 is not a state index"),
        (dict(path=[0, 1.5]), TypeError, r"path entries must be state indices \(int\), but path\[1\] = 1.5"),
        (dict(path=[]), ValueError, "path must contain at least one state"),
        (dict(path=[0, 1, 5], returns=[1.0]), ValueError, "the path has 2 moves, got 1 returns"),
        (dict(path=[0, 1], returns=True), ValueError, "returns=True computes G_t from a Trajectory"),
        (dict(returns=[1.0]), ValueError, "pass path= as well"),
        (dict(ax="not an axes"), TypeError, "ax must be a matplotlib Axes or None, got str"),
        (dict(highlight=[(9, 9)]), ValueError, r"cell \(9, 9\) is not a cell of this grid"),
    ],
)
def test_draw_grid_rejects_bad_input(world, kwargs, error, message):
    with pytest.raises(error, match=message):
        draw_grid(world, **kwargs)


def test_draw_grid_needs_a_grid_world(world):
    with pytest.raises(TypeError, match="world must be a GridWorld .* got TabularMDP"):
        draw_grid(world.to_mdp())


# ------------------------------------------------------------------ heatmaps
def test_value_heatmap_colours_live_cells_and_draws_greedy_arrows(world, solved):
    ax = plot_value_heatmap(world, solved.values, solved.policy, title="V*")
    assert ax.get_title() == "V*"
    assert len(texts(ax, "value")) == 13
    assert "2" in texts(ax, "value") and "5" in texts(ax, "value")  # whole numbers are written without decimals
    assert len(artists_with_gid(ax, "policy")) == 13
    colours = {tuple(p.get_facecolor()) for p in artists_with_gid(ax, "cell")}
    live_values = solved.values[~world.to_mdp().terminal]
    assert len(colours) == len(set(np.round(live_values, 9)))  # one colour per distinct value
    assert len(ax.figure.axes) == 2  # the heatmap and its colour bar


def test_value_heatmap_shared_scale_and_flat_values(world):
    ax = plot_value_heatmap(world, np.full(16, 3.0), colorbar=False)
    assert len(ax.figure.axes) == 1
    ax = plot_value_heatmap(world, np.arange(16.0), vmin=-10, vmax=10)
    assert ax.figure.axes[1].get_ylim() == (-10.0, 10.0)


def test_value_heatmap_rejects_bad_input(world):
    with pytest.raises(ValueError, match=r"values must have shape \(S,\) = \(16,\), got \(4, 4\)"):
        plot_value_heatmap(world, np.zeros((4, 4)))
    with pytest.raises(TypeError, match="world must be a GridWorld"):
        plot_value_heatmap("figure1", np.zeros(16))


def test_q_heatmap_has_four_triangles_and_numbers_per_live_cell(world, solved):
    ax = plot_q_heatmap(world, solved.action_values)
    assert len(artists_with_gid(ax, "q-triangle")) == 4 * 13
    assert len(texts(ax, "q-value")) == 4 * 13
    assert texts(ax, "start") == []  # the start keeps its outline; a label would hide the ↑ number
    # (2, 3): Q* = (3, 3, 4, 3), only ← is best; (0, 0): → and ↑ tie at 2.
    best = artists_with_gid(ax, "best-action")
    terminal = world.to_mdp().terminal
    n_best = int(sum((q >= q.max() - 1e-9).sum() for q, t in zip(solved.action_values, terminal) if not t))
    assert len(best) == n_best
    ax = plot_q_heatmap(world, solved.action_values, show_values=False, show_best=False, colorbar=False)
    assert texts(ax, "q-value") == [] and artists_with_gid(ax, "best-action") == []


def test_q_heatmap_rejects_a_value_vector(world, solved):
    with pytest.raises(ValueError, match=r"action_values must have shape \(S, A\) = \(16, 4\), got \(16,\)"):
        plot_q_heatmap(world, solved.values)


# ------------------------------------------------------------------ sweeps
def test_bellman_sweeps_plots_one_line_per_state_and_the_deltas(world, solved):
    fig = plot_bellman_sweeps(solved, world=world, states=[(0, 0), (2, 3), 5])
    assert isinstance(fig, Figure)
    left, right = fig.axes[:2]
    assert [line.get_label() for line in left.get_lines()] == ["(0, 0)", "(2, 3)", "(1, 1)"]
    assert all(len(line.get_xdata()) == solved.sweeps + 1 for line in left.get_lines())
    assert right.get_yscale() == "log"
    # The deterministic world is exact after a few sweeps: the last change is 0, marked separately.
    assert solved.deltas[-1] == 0
    assert len(right.get_lines()) == 2


def test_bellman_sweeps_default_states_and_policy_evaluation(world):
    result = iterative_policy_evaluation(world, uniform_policy(world), tol=1e-6)
    fig = plot_bellman_sweeps(result, world=world, title="uniform policy")
    assert len(fig.axes[0].get_lines()) == 13
    fig = plot_bellman_sweeps(result)
    assert len(fig.axes[0].get_lines()) == 16


def test_bellman_sweeps_rejects_bad_input(world, solved):
    with pytest.raises(TypeError, match="result must have .history and .deltas"):
        plot_bellman_sweeps(solved.values)
    with pytest.raises(ValueError, match="state 40 is out of range: valid indices are 0 to 15"):
        plot_bellman_sweeps(solved, states=[40])
    with pytest.raises(ValueError, match="need world= to turn them into indices"):
        plot_bellman_sweeps(solved, states=[(0, 0)])
    with pytest.raises(ValueError, match="world has 64 states but result.history has 16 columns"):
        plot_bellman_sweeps(solved, world=GridWorld(("S" + "." * 63,), {}))


# ------------------------------------------------------------------ small plots
def test_discount_weights_marks_the_horizons():
    ax = plot_discount_weights([0.9, 0.99, 1.0], length=250)
    weight_lines = [line for line in ax.get_lines() if line.get_label().startswith("$\\gamma")]
    assert len(weight_lines) == 3
    vertical = [line for line in ax.get_lines()
                if len(set(line.get_xdata())) == 1 and not line.get_label().startswith("$")]
    assert sorted(round(float(line.get_xdata()[0]), 6) for line in vertical) == [10.0, 100.0]
    with pytest.raises(ValueError, match=r"gammas\[1\] = 1.5"):
        plot_discount_weights([0.9, 1.5])
    with pytest.raises(ValueError, match="length must be a positive integer, got 0"):
        plot_discount_weights([0.9], length=0)


def test_action_bars():
    ax = plot_action_bars([1.0, 2.0, -1.0, 0.5], errors=[0.1] * 4, exact=[1.1, 2.0, -1.0, 0.4], title="first action")
    assert len(ax.patches) == 4
    assert [t.get_text() for t in ax.get_xticklabels()] == ["→", "↑", "←", "↓"]
    with pytest.raises(ValueError, match=r"exact must have the shape of values \(4,\), got \(3,\)"):
        plot_action_bars([1.0, 2.0, -1.0, 0.5], exact=[1, 2, 3])
    with pytest.raises(ValueError, match=r"labels must have one entry per value \(2\), got 4"):
        plot_action_bars([1.0, 2.0])


# ------------------------------------------------------------------ determinism
def test_same_input_gives_the_same_picture(world, solved):
    first = png_bytes(plot_value_heatmap(world, solved.values, solved.policy).figure)
    second = png_bytes(plot_value_heatmap(world, solved.values, solved.policy).figure)
    assert first == second
    walk = world.walk("→↑→→")
    first = png_bytes(draw_grid(world, path=walk, returns=True).figure)
    assert first == png_bytes(draw_grid(world, path=walk, returns=True).figure)


def test_never_shows(monkeypatch, world, solved):
    def forbidden(*args, **kwargs):
        raise AssertionError("plt.show must not be called by the plotting helpers")

    monkeypatch.setattr(plt, "show", forbidden)
    draw_grid(world, path=world.walk("→↑→→"), returns=True)
    plot_value_heatmap(world, solved.values, solved.policy)
    plot_q_heatmap(world, solved.action_values)
    plot_bellman_sweeps(solved, world)


def test_public_names():
    for module in (grid_module, values_module):
        for name in module.__all__:
            assert getattr(plotting, name) is getattr(module, name)


def test_the_package_re_exports_every_plotting_module_explicitly():
    modules = (grid_module, values_module, estimates, curves, gradients, training, groups, prefix_tree, diagrams,
               description)
    assert sorted(plotting.__all__) == sorted(name for module in modules for name in module.__all__)
    for module in modules:
        for name in module.__all__:
            assert getattr(plotting, name) is getattr(module, name), name


def test_a_new_figure_has_constrained_layout_and_a_given_axes_is_drawn_on(world):
    for picture in (draw_grid(world), plot_discount_weights([0.9]), plot_action_bars([1.0, 2.0, 3.0, 4.0])):
        assert picture.figure.get_layout_engine().__class__.__name__ == "ConstrainedLayoutEngine"
    _, given = plt.subplots()
    assert draw_grid(world, ax=given) is given and plot_value_heatmap(world, np.zeros(16), ax=given) is given
    with pytest.raises(TypeError, match="ax must be a matplotlib Axes or None, got str"):
        plot_discount_weights([0.9], ax="not an axes")
