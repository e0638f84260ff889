"""Tests of reinforce_edu.worlds: world names resolved to (world, mdp)."""

from __future__ import annotations

import numpy as np
import pytest

from reinforce_edu.gridworld import WORLDS, figure1_world
from reinforce_edu.gymnasium_grid import GYMNASIUM_WORLDS, GymnasiumGrid
from reinforce_edu.mdp import TabularMDP
from reinforce_edu.worlds import WORLD_NAMES, resolve_world


def test_world_names_are_the_grid_worlds_then_the_gymnasium_ones():
    assert WORLD_NAMES == ("figure1", "figure1-slippery", "maze", "FrozenLake-v1", "CliffWalking-v1")
    assert WORLD_NAMES == tuple(sorted(WORLDS)) + GYMNASIUM_WORLDS


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_a_grid_world_name_resolves_to_the_world_and_its_mdp(name):
    world, mdp = resolve_world(name)
    assert world.terminal_cells == WORLDS[name]().terminal_cells
    np.testing.assert_array_equal(mdp.transitions, WORLDS[name]().to_mdp().transitions)


@pytest.mark.gym
@pytest.mark.parametrize("name", GYMNASIUM_WORLDS)
def test_a_gymnasium_name_resolves_to_a_gymnasium_grid(name):
    world, mdp = resolve_world(name)
    assert isinstance(world, GymnasiumGrid) and world.env_id == name
    assert mdp is world.mdp


def test_a_world_object_is_kept_as_it_is():
    world = figure1_world(gamma=0.9)
    same, mdp = resolve_world(world)
    assert same is world and mdp.gamma == 0.9
    table = world.to_mdp()
    assert resolve_world(table) == (table, table)
    assert isinstance(resolve_world("figure1")[1], TabularMDP)


def test_unknown_world_lists_the_known_ones():
    message = r"unknown world 'figure2'; valid worlds are \['figure1', 'figure1-slippery', 'maze', 'FrozenLake-v1'"
    with pytest.raises(ValueError, match=message):
        resolve_world("figure2")
    with pytest.raises(TypeError, match="expected a TabularMDP or a GridWorld, got int"):
        resolve_world(3)
