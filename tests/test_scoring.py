"""Tests of reinforce_edu.scoring (exact scoring, the gap to the optimum) and of runs' progress switch."""

import numpy as np
import pytest

from reinforce_edu import expected_return, figure1_world, slippery_world
from reinforce_edu.gridworld import LEFT, open_grid_world
from reinforce_edu.runs import show_progress
from reinforce_edu.scoring import Scorer, relative_gap


def test_scorer_equals_the_core_expected_return():
    world = slippery_world()
    scorer = Scorer(world.to_mdp(), 0.99)
    table = np.random.default_rng(0).dirichlet(np.ones(4), size=16)
    exact, discounted = scorer.score(table)
    assert exact == pytest.approx(expected_return(world, table), rel=1e-10)
    assert discounted == pytest.approx(expected_return(world.to_mdp().with_gamma(0.99), table), rel=1e-10)
    # A policy that (almost) never finishes: with gamma = 1 its J is not computable, so it is NaN, not garbage.
    stuck = np.tile([0.0, 0.0, 1.0 - 1e-13, 1e-13], (16, 1))
    assert np.isnan(Scorer(figure1_world().to_mdp(), 0.99).score(stuck)[0])
    assert relative_gap(1.98, 2.0) == pytest.approx(0.01)
    assert relative_gap(-13.13, -13.0) == pytest.approx(0.01)


def test_scorer_on_a_sparse_world_too_big_for_dense_arrays():
    mdp = open_grid_world(50).to_mdp()  # 2,500 states: the dense (S, A, S) arrays would have 2.5e7 entries
    scorer = Scorer(mdp, 0.99)
    uniform = np.full((mdp.n_states, 4), 0.25)
    exact, discounted = scorer.score(uniform)
    assert exact == pytest.approx(expected_return(mdp, uniform), rel=1e-10)
    assert discounted == pytest.approx(expected_return(mdp.with_gamma(0.99), uniform), rel=1e-10)
    # Always left: slips go up or down but never right, so the goal is never reached. With gamma = 1 the
    # value is undefined (NaN); with gamma = 0.99 it is the discounted step cost, -(1 - 0.99^t) / 0.01 summed.
    left = np.zeros((mdp.n_states, 4))
    left[:, LEFT] = 1.0
    exact, discounted = scorer.score(left)
    assert np.isnan(exact) and discounted == pytest.approx(-100.0, rel=1e-10)
    with pytest.raises(ValueError, match="DENSE_ENTRY_LIMIT"):
        mdp.transitions  # noqa: B018 - never built, so the scorer cannot have read it


def test_progress_is_off_when_not_a_terminal():
    assert show_progress(None) is False  # pytest captures stderr
    assert show_progress(True) is True and show_progress(False) is False
