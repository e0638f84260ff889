"""Tests of reinforce_edu.gridworld: maps as data, moves, slips, and the notes' Figure 1 world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reinforce_edu.gridworld import (
    ACTION_ARROWS,
    DOWN,
    FIGURE1_LAYOUT,
    LEFT,
    RIGHT,
    SLIP_RULES,
    UP,
    WORLDS,
    GridWorld,
    action_index,
    corridor_world,
    figure1_world,
    grid_text,
    make_world,
    maze_world,
    open_grid_world,
    plus_four_trap_policy,
    slippery_world,
)
from reinforce_edu.objective import expected_return
from reinforce_edu.occupancy import final_state_distribution
from reinforce_edu.trajectories import Trajectory


# ------------------------------------------------------------------ Figure 1
def test_figure1_world_cells_and_terminals():
    world = figure1_world()
    assert (world.width, world.height, world.n_states, world.n_actions) == (4, 4, 16, 4)
    assert world.start == (0, 0)
    assert world.terminal_cells == {(3, 1): 5.0, (1, 3): 4.0, (0, 3): -1.0}
    assert world.step_cost == -1.0 and world.gamma == 1.0 and world.slip == 0.0


def test_coordinates_put_the_origin_bottom_left():
    world = figure1_world()
    # The map is written top row first: its last line is y = 0, and its first character is x = 0.
    assert FIGURE1_LAYOUT[-1][0] == "S" and world.start == (0, 0)
    assert FIGURE1_LAYOUT[2][3] == "G" and world.is_terminal((3, 1))
    assert world.intended_next_cell((0, 0), UP) == (0, 1)
    assert world.intended_next_cell((0, 0), RIGHT) == (1, 0)
    assert world.intended_next_cell((2, 2), LEFT) == (1, 2)
    assert world.intended_next_cell((2, 2), DOWN) == (2, 1)


def test_state_index_and_cell_are_inverse():
    world = maze_world()
    for s in range(world.n_states):
        assert world.state_index(world.cell(s)) == s
    assert world.state_index(np.array([0, 0])) == world.state_index((0, 0))


def test_figure1_walk_has_the_notes_rewards_and_returns():
    world = figure1_world()
    trajectory = world.walk("→↑→→")
    assert trajectory.rewards == (-1.0, -1.0, -1.0, 5.0)
    assert trajectory.returns() == [2.0, 3.0, 4.0, 5.0]
    assert [world.cell(s) for s in trajectory.states] == [(0, 0), (1, 0), (1, 1), (2, 1), (3, 1)]
    assert trajectory.terminated and not trajectory.truncated
    # the same walk spelled with names, ASCII and indices
    assert world.walk(["right", "up", "right", "right"]) == trajectory
    assert world.walk(">^>>") == trajectory
    assert world.walk([RIGHT, UP, RIGHT, RIGHT]) == trajectory


def test_the_notes_move_from_2_3_to_the_right_lands_on_an_ordinary_cell():
    world = figure1_world()
    assert world.intended_next_cell((2, 3), "→") == (3, 3)
    assert not world.is_terminal((3, 3))
    assert world.reward((2, 3), (3, 3)) == -1.0
    mdp = world.to_mdp()
    s, s_next = world.state_index((2, 3)), world.state_index((3, 3))
    assert mdp.transitions[s, RIGHT, s_next] == 1.0 and mdp.rewards[s, RIGHT, s_next] == -1.0


def test_entering_a_terminal_pays_its_reward_instead_of_the_step_cost():
    world = figure1_world()
    mdp = world.to_mdp()
    for cell, reward, (source, action) in [
        ((3, 1), 5.0, ((2, 1), RIGHT)),
        ((1, 3), 4.0, ((1, 2), UP)),
        ((0, 3), -1.0, ((0, 2), UP)),
    ]:
        s, s_next = world.state_index(source), world.state_index(cell)
        assert mdp.transitions[s, action, s_next] == 1.0
        assert mdp.rewards[s, action, s_next] == reward
    assert world.walk("↑↑↑").rewards == (-1.0, -1.0, -1.0)  # into the -1 penalty: -1 for entering it


def test_bumping_into_the_border_stays_and_pays_the_step_cost():
    world = figure1_world()
    mdp = world.to_mdp()
    start = world.state_index((0, 0))
    for action in (LEFT, DOWN):
        assert mdp.transitions[start, action, start] == 1.0
        assert mdp.rewards[start, action, start] == -1.0
    assert world.walk("←↓").states == (start, start, start)


def test_bumping_into_a_wall_stays():
    world = maze_world()
    # (2, 0) is a wall in the maze's bottom row "S.###...", so moving right from (1, 0) bumps.
    assert (2, 0) not in world.cells
    assert world.intended_next_cell((1, 0), RIGHT) == (1, 0)
    s = world.state_index((1, 0))
    assert world.to_mdp().transitions[s, RIGHT, s] == 1.0
    with pytest.raises(ValueError, match=r"cell \(2, 0\) is not a cell of this grid"):
        world.state_index((2, 0))


def test_terminals_are_absorbing_in_the_mdp():
    world = figure1_world(slip=0.2)
    mdp = world.to_mdp()
    assert [world.cell(s) for s in np.flatnonzero(mdp.terminal)] == [(3, 1), (0, 3), (1, 3)]
    for s in np.flatnonzero(mdp.terminal):
        np.testing.assert_array_equal(mdp.transitions[s, :, s], 1.0)
        np.testing.assert_array_equal(mdp.rewards[s], 0.0)
    assert mdp.initial[world.state_index((0, 0))] == 1.0
    assert mdp.state_names[0] == "(0,0)" and mdp.action_names == ACTION_ARROWS


def test_gamma_reaches_the_mdp():
    assert figure1_world(gamma=0.99).to_mdp().gamma == 0.99
    assert figure1_world().to_mdp().with_gamma(0.99).gamma == 0.99


def test_walk_refuses_to_continue_past_a_terminal():
    with pytest.raises(ValueError, match=r"entered terminal cell \(3, 1\) after 4 actions, but 5 were given"):
        figure1_world().walk("→↑→→→")


def test_walk_from_another_start():
    world = figure1_world()
    trajectory = world.walk("→", start=(2, 1))
    assert trajectory.rewards == (5.0,) and trajectory.terminated


# ------------------------------------------------------------------ slip
def test_perpendicular_slip_splits_between_the_two_sides():
    world = figure1_world(slip=0.2)
    outcomes = world.move_outcomes((1, 1), RIGHT)
    assert outcomes == pytest.approx({(2, 1): 0.8, (1, 2): 0.1, (1, 0): 0.1})
    assert slippery_world().move_outcomes((1, 1), RIGHT) == pytest.approx(outcomes)


def test_veer_left_slip_is_the_notes_80_20_example():
    world = figure1_world(slip=0.2, slip_rule="veer_left")
    assert world.move_outcomes((1, 1), RIGHT) == pytest.approx({(2, 1): 0.8, (1, 2): 0.2})  # right slips up
    assert world.move_outcomes((1, 1), UP) == pytest.approx({(1, 2): 0.8, (0, 1): 0.2})  # up slips left


def test_slip_outcomes_that_land_on_the_same_cell_are_merged():
    world = figure1_world(slip=0.2)
    # In the corner (3, 3): right bumps (stay), up bumps (stay), down goes to (3, 2).
    assert world.move_outcomes((3, 3), RIGHT) == pytest.approx({(3, 3): 0.9, (3, 2): 0.1})
    mdp = world.to_mdp()
    s = world.state_index((3, 3))
    assert np.count_nonzero(mdp.transitions[s, RIGHT]) == 2
    np.testing.assert_allclose(mdp.transitions.sum(axis=2), 1.0, atol=1e-12)


def test_slip_into_a_terminal_pays_the_terminal_reward():
    world = figure1_world(slip=0.2)
    mdp = world.to_mdp()
    s, goal = world.state_index((3, 2)), world.state_index((3, 1))
    # Moving left from (3, 2) slips down into the +5 with probability 0.1.
    assert mdp.transitions[s, LEFT, goal] == pytest.approx(0.1)
    assert mdp.rewards[s, LEFT, goal] == 5.0


def test_corridor_world():
    world = corridor_world(4, reward=2.0, step_cost=-0.5, gamma=0.9)
    assert world.layout == ("S..G",)
    assert world.walk("→→→").rewards == (-0.5, -0.5, 2.0)
    assert world.to_mdp().gamma == 0.9
    with pytest.raises(ValueError, match="a corridor needs length >= 2, got 1"):
        corridor_world(1)


def test_layout_may_be_one_string_and_may_have_no_terminal():
    world = GridWorld("""
        S..
        ...
    """, {})
    assert world.layout == ("S..", "...")
    assert world.start == (0, 1)
    mdp = world.to_mdp()
    assert not mdp.terminal.any() and mdp.n_states == 6


# ------------------------------------------------------------------ errors
def test_ragged_layout_is_rejected():
    with pytest.raises(ValueError, match=r"same width, got widths \[3, 4\]"):
        GridWorld(("S...", "..."), {})


def test_empty_layout_is_rejected():
    with pytest.raises(ValueError, match="at least one row and one column"):
        GridWorld((), {})


def test_layout_without_a_start_is_rejected():
    with pytest.raises(ValueError, match=r"exactly one start cell 'S', found 0"):
        GridWorld(("...", "..G"), {"G": 1.0})


def test_layout_with_two_starts_is_rejected():
    with pytest.raises(ValueError, match=r"exactly one start cell 'S', found 2: \[\(0, 0\), \(2, 1\)\]"):
        GridWorld(("..S", "S.."), {})


def test_unknown_character_is_rejected_with_its_cell():
    with pytest.raises(ValueError, match=r"cell \(1, 0\) holds 'X'.*no entry in terminal_rewards \{'G': 1\.0\}"):
        GridWorld(("..G", "SX."), {"G": 1.0})


@pytest.mark.parametrize("slip", [1.0, -0.1, 1.5, math.nan])
def test_bad_slip_is_rejected(slip):
    with pytest.raises(ValueError, match=r"slip must lie in \[0, 1\), got"):
        figure1_world(slip=slip)


def test_unknown_slip_rule_lists_the_valid_ones():
    message = r"unknown slip_rule 'diagonal'; valid slip_rules are \('perpendicular', 'veer_left'\)"
    with pytest.raises(ValueError, match=message):
        figure1_world(slip=0.1, slip_rule="diagonal")
    assert SLIP_RULES == ("perpendicular", "veer_left")


@pytest.mark.parametrize("action", [4, -1, "north", "", 1.0, True])
def test_unknown_actions_are_rejected(action):
    with pytest.raises(ValueError, match=r"(unknown action|an action index must be 0, 1, 2 or 3)"):
        action_index(action)


def test_unknown_action_message_lists_the_spellings():
    with pytest.raises(ValueError, match=r"unknown action 'north'; use 0-3, one of \('→', '↑', '←', '↓'\)"):
        figure1_world().walk(["north"])
    with pytest.raises(ValueError, match=r"an action index must be 0, 1, 2 or 3 \(→, ↑, ←, ↓\), got 7"):
        figure1_world().intended_next_cell((0, 0), 7)


def test_action_aliases():
    assert [action_index(a) for a in ("→", "↑", "←", "↓")] == [0, 1, 2, 3]
    assert [action_index(a) for a in ("Right", "UP", "left", "down")] == [0, 1, 2, 3]
    assert [action_index(a) for a in ("r", "u", "l", "d", ">", "^", "<", "v")] == [0, 1, 2, 3] * 2
    assert action_index(np.int64(3)) == 3


def test_cell_of_a_bad_state_index():
    with pytest.raises(ValueError, match=r"state index must be in \[0, 16\), got 16"):
        figure1_world().cell(16)


def test_make_world_and_unknown_names():
    assert make_world("figure1").terminal_cells == figure1_world().terminal_cells
    assert make_world("figure1-slippery", slip=0.3).slip == 0.3
    assert make_world("maze").n_states == maze_world().n_states
    message = r"unknown world 'moon'; valid worlds are \['figure1', 'figure1-slippery', 'maze'\]"
    with pytest.raises(ValueError, match=message):
        make_world("moon")
    assert sorted(WORLDS) == ["figure1", "figure1-slippery", "maze"]


# ------------------------------------------------------------------ printing
def test_render_shows_start_terminals_and_walls():
    text = figure1_world().render()
    lines = text.splitlines()
    assert len(lines) == 4
    assert lines[0].split()[:2] == ["-1", "+4"]  # top row first
    assert "+5" in lines[2].split()
    assert lines[3].split()[0] == "S"
    assert str(figure1_world()) == text
    assert "#" in maze_world().render()


def test_render_with_policy_values_and_path():
    world = figure1_world()
    mdp = world.to_mdp()
    policy = np.zeros((16, 4))
    policy[:, UP] = 1.0
    values = np.arange(16) / 4
    text = world.render(policy=policy, values=values, path=world.walk("→↑").states)
    bottom = text.splitlines()[-1]
    assert bottom.split()[:3] == ["↑", "0.00", "*"]  # (0, 0): arrow, value, visited
    assert "1.25 *" in text  # (1, 1) is state 5, visited second
    assert mdp.n_states == 16


def test_grid_world_is_frozen():
    world = figure1_world()
    with pytest.raises(AttributeError):
        world.step_cost = 0.0  # type: ignore[misc]


def test_walk_returns_a_trajectory():
    assert isinstance(figure1_world().walk(""), Trajectory)
    assert figure1_world().walk("").states == (0,)


def test_grid_text_centres_every_cell_in_the_widest():
    assert grid_text([["a", "bbb"], ["cc", "d"]]) == " a  bbb\n cc  d "  # str.center: width 3 each, one space between
    assert grid_text([["+5"]]) == "+5"
    assert figure1_world().render() == grid_text(
        [["-1", "+4", ".", "."], [".", ".", ".", "."], [".", ".", ".", "+5"], ["S", ".", ".", "."]]
    )


def test_with_start_is_the_mdp_started_in_a_cell():
    world = figure1_world()
    moved = world.with_start((2, 3))
    np.testing.assert_array_equal(moved.initial, np.eye(16)[world.state_index((2, 3))])
    np.testing.assert_array_equal(moved.transitions, world.to_mdp().transitions)


def test_an_open_grid_has_its_start_and_goal_in_opposite_corners_and_a_sparse_mdp():
    world = open_grid_world(5, 3, slip=0.2, gamma=0.9)
    assert (world.width, world.height, world.n_states) == (5, 3, 15)
    assert world.start == (0, 0) and world.terminal_cells == {(4, 2): 10.0}
    mdp = world.to_mdp()
    assert mdp.is_sparse and mdp.gamma == 0.9 and world.to_mdp() is mdp
    # right from (3, 2) enters the goal with 0.8, slips up (a bump: stays) 0.1 or down to (3, 1) 0.1
    s, goal, below = world.state_index((3, 2)), world.state_index((4, 2)), world.state_index((3, 1))
    np.testing.assert_allclose(mdp.transitions[s, RIGHT, [goal, s, below]], [0.8, 0.1, 0.1])
    assert mdp.expected_rewards[s, RIGHT] == pytest.approx(0.8 * 10.0 - 0.2)
    assert open_grid_world(4).n_states == 16
    with pytest.raises(ValueError, match="at least two cells"):
        open_grid_world(1, 1)


# ---------------------------------------------------------------- the +4 trap policy of chapters 7 and 8
def test_plus_four_trap_policy_walks_to_the_plus_four_and_never_sees_the_plus_five():

    world = figure1_world()
    trap = plus_four_trap_policy(world)
    assert trap.shape == (16, 4) and np.all(trap.sum(axis=1) == 1.0)
    for s, (x, _) in enumerate(world.cells):
        assert trap[s, RIGHT if x == 0 else UP if x == 1 else LEFT] == 1.0
    assert expected_return(world, trap) == 1.0  # three paid moves and the +4
    assert final_state_distribution(world, trap)[world.state_index((1, 3))] == 1.0
    assert np.array_equal(plus_four_trap_policy(), trap)
    assert np.array_equal(plus_four_trap_policy(figure1_world(slip=0.2)), trap)  # same layout, same table


def test_plus_four_trap_policy_refuses_other_layouts():

    with pytest.raises(ValueError, match="the \\+4 trap is defined on the Figure 1 layout"):
        plus_four_trap_policy(corridor_world())
    with pytest.raises(TypeError, match="world must be a GridWorld, got str"):
        plus_four_trap_policy("figure1")
