"""Tests of reinforce_edu.gymnasium_grid: Gymnasium's toy-text worlds read from env.unwrapped.P as grids."""

import sys

import gymnasium  # noqa: F401  (an optional dependency of the package; the test extra installs it)
import numpy as np
import pytest

from reinforce_edu import value_iteration
from reinforce_edu.gymnasium_grid import GymnasiumGrid, gymnasium_world, require_gymnasium


def test_frozen_lake_read_from_P():
    world = gymnasium_world("FrozenLake-v1")
    assert isinstance(world, GymnasiumGrid) and world.shape == (4, 4)
    mdp = world.to_mdp()
    assert mdp.n_states == 16 and mdp.n_actions == 4
    np.testing.assert_array_equal(np.flatnonzero(mdp.terminal), [5, 7, 11, 12, 15])  # the four holes and the goal
    assert world.labels[0] == "S" and world.labels[5] == "H" and world.labels[15] == "G"
    assert world.cells[0] == (0, 3) and world.cells[15] == (3, 0)  # row 0 is the top row
    assert world.action_arrows == ("←", "↓", "→", "↑")
    assert world.render().splitlines()[1].split() == [".", "H", ".", "H"]
    assert 0.82 < value_iteration(mdp).values[0] < 0.83  # the known optimum of 4x4 FrozenLake, gamma = 1


def test_cliff_walking_read_from_P():
    world = gymnasium_world("CliffWalking-v1")
    mdp = world.to_mdp()
    assert world.shape == (4, 12) and mdp.n_states == 48
    assert world.labels.count("C") == 10 and world.labels[36] == "S" and world.labels[47] == "G"
    assert np.flatnonzero(mdp.terminal).tolist() == [47]  # the cliff is not terminal: it sends you back to start
    assert mdp.initial @ value_iteration(mdp).values == pytest.approx(-13.0)


def test_missing_gymnasium_gives_an_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # makes `import gymnasium` fail
    with pytest.raises(ImportError, match=r"pip install 'reinforce-edu\[gym\]'"):
        require_gymnasium()
    with pytest.raises(ImportError, match="optional dependency gymnasium"):
        gymnasium_world("FrozenLake-v1")


def test_unknown_names_list_the_supported_ones():
    message = (r"unknown Gymnasium environment 'Taxi-v3'; "
               r"valid Gymnasium environments are \['CliffWalking-v1', 'FrozenLake-v1'\]")
    with pytest.raises(ValueError, match=message):
        gymnasium_world("Taxi-v3")
