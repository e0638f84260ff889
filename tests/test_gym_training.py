"""Tests of reinforce_edu.gym_training: training through the Gymnasium API, scored exactly from env.unwrapped.P."""

import math
import sys

import gymnasium  # noqa: F401  (an optional dependency of the package; the test extra installs it)
import numpy as np
import pytest

from reinforce_edu import expected_return, value_iteration
from reinforce_edu.gym_training import (
    GymnasiumGrid,
    gymnasium_world,
    make_vector_env,
    require_gymnasium,
    rollout_gymnasium_loop,
    rollout_gymnasium_vector,
    train_gymnasium,
)
from reinforce_edu.trainer import recommended_config, train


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


@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "CliffWalking-v1"])
def test_vector_env_and_plain_loop_give_the_same_episodes(env_id):
    world = gymnasium_world(env_id)
    table = np.random.default_rng(0).dirichlet(np.ones(4), size=world.mdp.n_states)
    envs = make_vector_env(env_id, 8)
    env = world.make_env()
    try:
        looped = rollout_gymnasium_loop(env, table, 8, np.random.default_rng(5), max_steps=60)
        vectored = rollout_gymnasium_vector(envs, table, np.random.default_rng(5), max_steps=60)
    finally:
        envs.close()
        env.close()
    for field in ("states", "actions", "rewards", "mask", "terminated", "lengths"):
        np.testing.assert_array_equal(getattr(looped, field), getattr(vectored, field))
    assert looped.mask.any()


def test_sampled_returns_agree_with_the_exact_table():
    """Episodes sampled through env.step have the mean return the table P predicts (Hoeffding, failure <= 1e-6).

    FrozenLake's returns lie in [0, 1], so the mean of N independent returns is within
    sqrt(ln(2 / 1e-6) / (2 N)) of its expectation with probability at least 1 - 1e-6.
    """
    world = gymnasium_world("FrozenLake-v1")
    policy = value_iteration(world.mdp.with_gamma(0.99)).policy * 0.9 + 0.025  # a good, stochastic policy
    n, horizon = 1500, 100
    env = world.make_env()
    batch = rollout_gymnasium_loop(env, policy, n, np.random.default_rng(11), max_steps=horizon)
    env.close()
    exact = expected_return(world.mdp, policy, horizon=horizon)  # gamma = 1: the success probability within 100 steps
    tolerance = math.sqrt(math.log(2 / 1e-6) / (2 * n))
    assert abs(batch.rewards.sum(axis=1).mean() - exact) <= tolerance
    assert exact > 0.3  # a policy that often succeeds, so the comparison means something


def test_frozen_lake_trains_to_near_the_optimum_table_backend():
    result = train_gymnasium("FrozenLake-v1", recommended_config("FrozenLake-v1", seed=0), backend="table")
    assert result.discounted_gap <= 0.05  # measured 3.6% for seed 0; seeds 0-4 end between 3.4% and 4.5%
    assert result.final_return > 0.7  # the success probability of the trained policy, exactly
    assert "H" in result.world.render(policy=result.table)


def test_frozen_lake_trains_through_the_vector_env():
    """The plain Gymnasium API path: a SyncVectorEnv steps the episodes; the score comes from P."""
    config = recommended_config("FrozenLake-v1", seed=1, num_updates=60, episodes_per_update=32, learning_rate=0.1)
    result = train_gymnasium("FrozenLake-v1", config, backend="vector")
    start = result.history.exact_return[0]
    assert start < 0.02  # the uniform policy rarely reaches the goal
    assert result.final_return > 4 * start  # measured 0.084 after 60 updates (deterministic given the seed)
    np.testing.assert_allclose(result.final_return, expected_return(result.world.mdp, result.table), rtol=1e-9)


def test_cliff_walking_trains_through_the_plain_loop():
    config = recommended_config("CliffWalking-v1", seed=0, num_updates=15, episodes_per_update=8, max_steps=100)
    result = train_gymnasium("CliffWalking-v1", config, backend="loop")
    assert result.final_discounted_return > result.history.exact_discounted_return[0]
    assert len(result.history) == 15


def test_names_work_in_train_and_bad_names_fail():
    result = train("FrozenLake-v1", num_updates=2, model="tabular")
    assert isinstance(result.world, GymnasiumGrid)
    with pytest.raises(ValueError, match=r"unknown Gymnasium environment 'Taxi-v3'; supported are \['CliffWalking-v1', 'FrozenLake-v1'\]"):
        gymnasium_world("Taxi-v3")
    with pytest.raises(ValueError, match=r"unknown backend 'gpu'; valid backends are \('vector', 'loop', 'table'\)"):
        train_gymnasium("FrozenLake-v1", backend="gpu")


def test_missing_gymnasium_gives_an_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # makes `import gymnasium` fail
    with pytest.raises(ImportError, match=r"pip install 'reinforce-edu\[gym\]'"):
        require_gymnasium()
    with pytest.raises(ImportError, match="optional dependency gymnasium"):
        gymnasium_world("FrozenLake-v1")
