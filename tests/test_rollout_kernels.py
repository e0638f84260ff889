"""Tests of reinforce_edu.rollout_kernels: the compiled step loop of ``rollout_batch``.

``tests/test_sampling.py`` runs every sampling test with the compiled loop and with the numpy path; here the
two are compared batch for batch (every array, dtype and layout, and where each leaves the generator), and
the kernel's draw is checked against ``sample_actions`` on rows narrow and wide.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import sparse_policy, wide_mdp

from reinforce_edu import rollout_kernels, sampling
from reinforce_edu.gridworld import LEFT, figure1_world, maze_world, open_grid_world, slippery_world
from reinforce_edu.policies import deterministic_policy, uniform_policy
from reinforce_edu.sampling import capped_table, rollout_batch, sample_actions


def test_numba_loads_and_rollout_batch_uses_the_compiled_loop():
    assert sampling._compiled_kernels() is rollout_kernels


@pytest.mark.parametrize("width", [0, 1, 2, 3, 7, 8, 9, 10, 17, 40])
def test_the_kernels_count_is_the_inverse_cdf_rule(width):
    # linear counts (width <= 8) and binary search (wider) on the capped table (sampling.capped_table, as the
    # engine builds it) both give sample_actions' index: ties, zero-probability actions and the largest u included
    rng = np.random.default_rng(width)
    probabilities = rng.dirichlet(np.ones(width + 1), size=30)
    if width:
        probabilities[np.arange(10), rng.integers(0, width + 1, 10)] = 0.0  # flat cumulative sums: ties
        probabilities /= probabilities.sum(axis=1, keepdims=True)
    cdf = np.cumsum(probabilities, axis=1)
    flat = np.ascontiguousarray(capped_table(cdf)[:, :-1]).reshape(-1)
    for row in range(30):
        for u in np.concatenate([rng.random(40), cdf[row, :-1], [0.0, np.nextafter(1.0, 0.0)]]):
            expected = int(sample_actions(cdf[row], u))
            assert rollout_kernels.count_at_most(flat, row * width, width, u) == expected, (row, u)


# ------------------------------------------------ the compiled loop and the numpy path: the same batches
def assert_same_batch(a, b):
    for name in ("states", "actions", "rewards", "mask", "terminated", "lengths"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), name
    assert a.states.flags.c_contiguous and a.actions.flags.c_contiguous and a.mask.flags.c_contiguous


@pytest.mark.parametrize("world", ["figure1", "slippery", "maze", "wide", "grid50"])
def test_the_compiled_loop_and_the_numpy_path_give_the_same_batches(world, monkeypatch):
    mdp = {
        "figure1": lambda: figure1_world().to_mdp(),
        "slippery": lambda: slippery_world().to_mdp(),
        "maze": lambda: maze_world(0.1).to_mdp(),
        "wide": lambda: wide_mdp(3),
        "grid50": lambda: open_grid_world(50).to_mdp(),  # held sparse: 2,500 states
    }[world]()
    for seed, n, horizon in ((0, 3000, 60), (1, 257, 7), (2, 1, 200), (3, 40, 0)):
        policy = sparse_policy(mdp, seed) if world != "grid50" else uniform_policy(mdp)
        compiled_rng, numpy_rng = np.random.default_rng(seed), np.random.default_rng(seed)
        compiled = rollout_batch(mdp, policy, n, seed=compiled_rng, horizon=horizon)
        with monkeypatch.context() as patch:
            patch.setattr(sampling, "_KERNELS", False)
            by_numpy = rollout_batch(mdp, policy, n, seed=numpy_rng, horizon=horizon)
        assert_same_batch(compiled, by_numpy)
        assert compiled_rng.random() == numpy_rng.random()  # both leave the generator at the same place


def test_the_compiled_loop_raises_the_same_error_for_an_episode_that_does_not_end():
    world = figure1_world()
    always_left = deterministic_policy(world, [LEFT] * 16)  # bumps into the left wall for ever
    with pytest.raises(ValueError, match=r"episode 0 did not terminate within max_steps = 25 steps \(it is at "):
        rollout_batch(world, always_left, 5, seed=0, max_steps=25)


@pytest.mark.parametrize("bit_generator", [np.random.MT19937, np.random.Philox, np.random.SFC64, np.random.PCG64DXSM])
def test_any_bit_generator_gives_the_numpy_paths_batch(bit_generator, monkeypatch):
    mdp = slippery_world().to_mdp()
    policy = uniform_policy(mdp)
    compiled_rng, numpy_rng = np.random.Generator(bit_generator(5)), np.random.Generator(bit_generator(5))
    compiled = rollout_batch(mdp, policy, 500, seed=compiled_rng, horizon=30)
    monkeypatch.setattr(sampling, "_KERNELS", False)
    assert_same_batch(compiled, rollout_batch(mdp, policy, 500, seed=numpy_rng, horizon=30))
    assert compiled_rng.random() == numpy_rng.random()
