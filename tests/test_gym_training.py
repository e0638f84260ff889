"""Tests of reinforce_edu.gym_training: training through the Gymnasium API, scored exactly from env.unwrapped.P."""

import math

import gymnasium  # noqa: F401  (an optional dependency of the package; the test extra installs it)
import numpy as np
import pytest

from reinforce_edu import expected_return, value_iteration
from reinforce_edu.gym_training import (
    make_vector_env,
    rollout_gymnasium_loop,
    rollout_gymnasium_vector,
    train_gymnasium,
)
from reinforce_edu.gymnasium_grid import GymnasiumGrid, gymnasium_world
from reinforce_edu.trainer import recommended_config, train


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
    assert "H" in result.world.render(policy=result.policy)


def test_frozen_lake_trains_through_the_vector_env():
    """The plain Gymnasium API path: a SyncVectorEnv steps the episodes; the score comes from P."""
    config = recommended_config("FrozenLake-v1", seed=1, num_updates=60, episodes_per_update=32, learning_rate=0.1)
    result = train_gymnasium("FrozenLake-v1", config, backend="vector")
    start = result.history.exact_return[0]
    assert start < 0.02  # the uniform policy rarely reaches the goal
    assert result.final_return > 4 * start  # measured 0.084 after 60 updates (deterministic given the seed)
    np.testing.assert_allclose(result.final_return, expected_return(result.world.mdp, result.policy), rtol=1e-9)


def test_cliff_walking_trains_through_the_plain_loop():
    config = recommended_config("CliffWalking-v1", seed=0, num_updates=15, episodes_per_update=8, max_steps=100)
    result = train_gymnasium("CliffWalking-v1", config, backend="loop")
    assert result.final_discounted_return > result.history.exact_discounted_return[0]
    assert len(result.history) == 15


def test_names_work_in_train_and_bad_names_fail():
    result = train("FrozenLake-v1", num_updates=2, model="tabular")
    assert isinstance(result.world, GymnasiumGrid)
    with pytest.raises(ValueError, match=r"unknown backend 'gpu'; valid backends are \('vector', 'loop', 'table'\)"):
        train_gymnasium("FrozenLake-v1", backend="gpu")


