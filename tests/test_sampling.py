"""Tests of reinforce_edu.sampling: the one inverse-CDF draw, the reference loop and the batched rollout.

The samplers are tested equal draw for draw: ``sample_action`` against ``sample_actions``, and one
episode of ``rollout_batch`` against ``sample_trajectory`` given the same seed.  Every test here runs twice,
with ``rollout_batch``'s compiled step loop (numba) and with its numpy path (the fallback where numba cannot
be imported); ``tests/test_rollout_kernels.py`` compares the two on large batches.  Statistical checks use
bounds from the exact variance with a false-failure probability below 1e-6 per test; seeds are fixed.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from helpers import random_mdp, random_policy, sparse_policy, wide_mdp
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.stats import chisquare

from reinforce_edu import sampling
from reinforce_edu.gridworld import LEFT, RIGHT, UP, figure1_world, maze_world, open_grid_world, slippery_world
from reinforce_edu.mdp import TabularMDP
from reinforce_edu.policies import deterministic_policy, uniform_policy
from reinforce_edu.returns import discounted_returns
from reinforce_edu.sampling import (
    capped_table,
    rollout_batch,
    sample_action,
    sample_actions,
    sample_trajectories,
    sample_trajectory,
)
from reinforce_edu.trajectories import DEFAULT_MAX_STEPS, Trajectory, check_trajectory, trajectory_probability


@pytest.fixture(autouse=True, params=[pytest.param("compiled", marks=pytest.mark.fast), "numpy"])
def engine(request, monkeypatch):
    """Run the test with the compiled step loop, then with the numpy path (numba made unavailable)."""
    if request.param == "numpy":
        monkeypatch.setattr(sampling, "_KERNELS", False)
    else:
        assert sampling._compiled_kernels() is not None, "the test extra installs numba: the compiled loop must load"
    return request.param


#: For a test that never reaches the engine switch (rollout_batch's choice of the compiled or the numpy step loop:
#: it draws single actions, builds tables, or is refused before the choice), the two engines run the same code;
#: it runs once.  (Found by recording, per test and engine, whether the switch was consulted: never, for these.)
ONE_ENGINE = pytest.mark.parametrize("engine", ["numpy"], indirect=True)

# Two-sided normal tail of z = 6 is 2e-9: with at most 100 comparisons per test
# the chance that a correct implementation fails a test is below 1e-6.
Z = 6.0


def spread_start_mdp() -> TabularMDP:
    """The slippery Figure 1 world with the start spread over the bottom row (a random reset)."""
    mdp = slippery_world().to_mdp()
    initial = np.zeros(16)
    initial[:4] = [0.4, 0.3, 0.2, 0.1]
    return mdp.with_initial(initial)


# ------------------------------------------------------------------ the one draw
@ONE_ENGINE
def test_sample_action_cuts_the_unit_interval_into_pieces_of_the_probabilities():
    probs = [0.4, 0.3, 0.2, 0.1]  # cumulative 0.4, 0.7, 0.9, 1.0
    assert [sample_action(probs, u) for u in (0.0, 0.39, 0.4, 0.69, 0.7, 0.89, 0.9, 0.999)] == [0, 0, 1, 1, 2, 2, 3, 3]


@ONE_ENGINE
def test_sample_action_never_returns_an_action_of_probability_zero():
    assert sample_action([0.0, 1.0, 0.0], 0.0) == 1
    assert sample_action([0.5, 0.0, 0.5], 0.5) == 2


@ONE_ENGINE
def test_sample_action_frequencies_match_the_probabilities():
    probs = np.array([0.4, 0.3, 0.2, 0.1])
    u = np.random.default_rng(0).random(20_000)
    counts = np.bincount([sample_action(probs, x) for x in u], minlength=4)
    bound = Z * np.sqrt(probs * (1 - probs) / len(u))  # 4 comparisons
    assert np.all(np.abs(counts / len(u) - probs) <= bound)


@pytest.mark.parametrize(
    "probs, u, match",
    [
        ([0.5, 0.6], 0.1, "must sum to 1"),
        ([1.2, -0.2], 0.1, r"probabilities\[1\] = -0.2"),
        ([[0.5, 0.5]], 0.1, "1-D distribution"),
        ([0.5, 0.5], 1.0, r"u must lie in \[0, 1\), got 1.0"),
        ([0.5, 0.5], -0.1, r"u must lie in \[0, 1\)"),
    ],
)
@ONE_ENGINE
def test_sample_action_rejects_bad_input(probs, u, match):
    with pytest.raises(ValueError, match=match):
        sample_action(probs, u)

@ONE_ENGINE
def test_sample_actions_is_sample_action_row_by_row():
    rng = np.random.default_rng(5)
    probabilities = rng.dirichlet(np.ones(5), size=200)
    probabilities[:20, 2] = 0.0  # rows with a zero-probability action
    probabilities[:20] /= probabilities[:20].sum(axis=1, keepdims=True)
    u = rng.random(200)
    u[:5] = 0.0
    batched = sample_actions(np.cumsum(probabilities, axis=1), u)
    assert batched.shape == (200,)
    assert batched.tolist() == [sample_action(p, x) for p, x in zip(probabilities, u)]
    # one row broadcast against many uniforms: many draws from one distribution
    row = np.array([0.4, 0.3, 0.2, 0.1])
    assert sample_actions(np.cumsum(row), u).tolist() == [sample_action(row, x) for x in u]
    # leading dimensions are kept
    assert sample_actions(np.cumsum(probabilities, axis=1).reshape(20, 10, 5), u.reshape(20, 10)).shape == (20, 10)


@ONE_ENGINE
def test_sample_actions_caps_a_cumulative_sum_below_one():
    cdf = np.array([0.5, 1.0 - 1e-16])  # rounding: the last cumulative sum may fall short of 1
    assert sample_actions(cdf, np.array([1.0 - 1e-17, 0.9999999999999999])).tolist() == [1, 1]


LARGEST_U = float(np.nextafter(1.0, 0.0))  # the largest number rng.random() can return


@ONE_ENGINE
def test_the_referees_round_off_case_never_draws_the_zero_probability_action():
    """Book referee report 2, G7: ten actions of 0.1 and one of 0 sum to 0.9999999999999999, which equals the
    largest uniform; counting the cumulative sums <= u gives 11, and capping at K - 1 gave action 10, of
    probability 0.  The draw is capped at the last action of positive probability instead."""
    probs = [0.1] * 10 + [0.0]
    assert np.cumsum(probs)[-1] == LARGEST_U  # the case is real
    assert sample_action(probs, LARGEST_U) == 9
    assert int(sample_actions(np.cumsum(probs), LARGEST_U)) == 9
    assert int((capped_table(np.cumsum(probs)[None, :])[0] <= LARGEST_U).sum()) == 9  # the compiled engine's count


@st.composite
def distributions_with_zeros(draw):
    """A probability vector with zero entries anywhere (leading, inner, trailing) and non-zero ones of any size."""
    size = draw(st.integers(1, 12))
    weights = draw(st.lists(st.one_of(st.just(0.0), st.floats(1e-6, 1.0), st.just(0.1)), min_size=size,
                            max_size=size).filter(lambda w: sum(w) > 0))
    total = math.fsum(weights)
    return np.array([w / total for w in weights]) if draw(st.booleans()) else np.array(weights) / sum(weights)


@ONE_ENGINE
@settings(max_examples=300, deadline=None)
@given(distributions_with_zeros(), st.one_of(st.floats(0.0, 1.0, exclude_max=True), st.just(LARGEST_U),
                                             st.just(0.0)))
def test_no_draw_ever_returns_an_index_of_probability_zero(probs, u):
    """A Hypothesis property: for any probability vector with zeros and any u in [0, 1) (the largest u included),
    every implementation of the draw returns an index of positive probability, and the same index."""
    assume(abs(probs.sum() - 1.0) <= 1e-6)
    index = sample_action(probs, u)
    assert probs[index] > 0
    cdf = np.cumsum(probs)
    assert int(sample_actions(cdf, u)) == index
    assert int((capped_table(cdf[None, :])[0][:-1] <= u).sum()) == index  # the compiled engine's table and count
    # the reference loop: the first index whose cumulative sum exceeds u, else the last positive one
    above = np.flatnonzero(cdf > u)
    assert index == (above[0] if above.size else np.flatnonzero(probs > 0)[-1])


class LargestUniforms:
    """Stands in for a numpy Generator whose every uniform is the largest one, 1 - 2^-53 (what ``random`` returns
    when the bit generator's 53 bits are all ones)."""

    def random(self, size=None):
        return LARGEST_U if size is None else np.full(size, LARGEST_U)


def round_off_world() -> TabularMDP:
    """The referee's row as a policy: state 0 has eleven actions, ten of probability 0.1 and one of 0, each moving
    to the terminal state 1 and paid its own index as reward (so the reward names the action taken)."""
    transitions = np.zeros((2, 11, 2))
    transitions[:, :, 1] = 1.0
    rewards = np.zeros((2, 11, 2))
    rewards[0, :, 1] = np.arange(11)
    return TabularMDP(transitions, rewards, 1.0, [1.0, 0.0], [False, True])


def test_every_engine_draws_a_positive_action_on_the_round_off_row_and_they_agree(engine):
    """With every uniform the largest: the numpy engine and the reference rule take action 9, not the action 10
    of probability zero; the compiled engine's count on its capped table gives 9 too; and with ordinary uniforms
    the engines agree draw for draw on this world (tested for every world in test_rollout_kernels.py)."""
    mdp = round_off_world()
    policy = np.tile([0.1] * 10 + [0.0], (2, 1))
    batch = sampling._rollout_numpy(mdp, policy, 5, LargestUniforms(), None, 10, 10)
    assert batch.actions[:, 0].tolist() == [9] * 5 and batch.rewards[:, 0].tolist() == [9.0] * 5
    from reinforce_edu import rollout_kernels  # numba (the fast extra, which the test extra installs)

    table = np.ascontiguousarray(capped_table(np.cumsum(policy, axis=1))[:, :-1]).reshape(-1)
    assert rollout_kernels.count_at_most(table, 0, 10, LARGEST_U) == 9  # the compiled draw of an action in state 0
    expected = rollout_batch(mdp, policy, 200, seed=7)  # this engine (the fixture sets it)
    assert (expected.actions[:, 0] != 10).all()
    for seed in range(3):
        single = sample_trajectory(mdp, policy, seed)
        assert single == rollout_batch(mdp, policy, 1, seed=seed).to_trajectories()[0]


# ------------------------------------------------------------------ the reference loop
@ONE_ENGINE
def test_sampling_is_reproducible_with_a_seed_and_follows_a_deterministic_policy():
    world = slippery_world()
    policy = uniform_policy(world)
    assert sample_trajectory(world, policy, 3) == sample_trajectory(world, policy, 3)
    assert sample_trajectory(world, policy, np.random.default_rng(3)) == sample_trajectory(world, policy, 3)
    assert len({sample_trajectory(world, policy, seed).actions for seed in range(10)}) > 1
    # A deterministic policy on the deterministic world walks exactly the notes' path.
    figure1 = figure1_world()
    path = {(0, 0): RIGHT, (1, 0): UP, (1, 1): RIGHT, (2, 1): RIGHT}
    policy = deterministic_policy(figure1, {figure1.state_index(c): a for c, a in path.items()})
    assert sample_trajectory(figure1, policy, 0) == figure1.walk("→↑→→")


@ONE_ENGINE
def test_sampled_trajectories_are_possible_and_consistent():
    world = slippery_world()
    policy = random_policy(world)
    for seed in range(20):
        trajectory = sample_trajectory(world, policy, seed)
        check_trajectory(world, trajectory)
        assert trajectory_probability(world, policy, trajectory) > 0
        assert trajectory.terminated and not trajectory.truncated


@ONE_ENGINE
def test_horizon_truncates():
    world = figure1_world()
    policy = uniform_policy(world)
    for seed in range(10):
        trajectory = sample_trajectory(world, policy, seed, horizon=3)
        assert trajectory.length <= 3
        assert trajectory.truncated == (not trajectory.terminated)
        if trajectory.truncated:
            assert trajectory.length == 3
    assert sample_trajectory(world, policy, 0, horizon=0) == Trajectory((0,), (), (), truncated=True)


def test_sampling_a_looping_policy_without_horizon_raises_after_max_steps():
    world = figure1_world()
    always_left = deterministic_policy(world, [LEFT] * 16)
    start = time.perf_counter()
    message = r"did not terminate within max_steps = 50 steps \(it is at \(0,0\)\); pass horizon="
    with pytest.raises(ValueError, match=message):
        sample_trajectory(world, always_left, 0, max_steps=50)
    with pytest.raises(ValueError, match=rf"max_steps = {DEFAULT_MAX_STEPS} steps"):
        sample_trajectory(world, always_left, 0)  # the default limit: an error, not a hang
    with pytest.raises(ValueError, match=r"episode 0 did not terminate within max_steps = 50 steps"):
        sample_trajectories(world, always_left, 3, seed=0, max_steps=50)
    assert time.perf_counter() - start < 5.0


@ONE_ENGINE
def test_sampling_rejects_bad_horizons():
    world = figure1_world()
    with pytest.raises(ValueError, match="horizon must be non-negative, got -1"):
        sample_trajectory(world, uniform_policy(world), 0, horizon=-1)
    with pytest.raises(TypeError, match="horizon must be an integer or None, got 2.5"):
        sample_trajectory(world, uniform_policy(world), 0, horizon=2.5)


@pytest.mark.parametrize("horizon", [None, 4])
def test_sample_trajectory_uses_the_same_draws_as_rollout_batch_with_one_episode(horizon):
    for mdp in (slippery_world().to_mdp(), random_mdp(3, gamma=1.0)):
        policy = random_policy(mdp, seed=2)
        for seed in range(25):
            single = sample_trajectory(mdp, policy, seed, horizon=horizon)
            batched = rollout_batch(mdp, policy, 1, seed=seed, horizon=horizon).to_trajectories()[0]
            assert single == batched, seed


def test_sample_trajectories_is_rollout_batch():
    world = slippery_world()
    policy = uniform_policy(world)
    trajectories = sample_trajectories(world, policy, 7, seed=11, horizon=6)
    assert trajectories == rollout_batch(world, policy, 7, seed=11, horizon=6).to_trajectories()
    assert len(trajectories) == 7 and all(t.length <= 6 for t in trajectories)
    for t in trajectories:
        check_trajectory(world, t)


# ------------------------------------------------ lockstep stepping (was BatchedTabularEnv, now rollout_batch)
def test_rollout_batch_steps_in_lockstep_and_finished_episodes_stay_finished():
    mdp = spread_start_mdp()
    batch = rollout_batch(mdp, deterministic_policy(mdp, [LEFT] * 16), 6, seed=2, horizon=3)
    assert batch.states.shape == (6, 4) and batch.states.dtype.kind == "i"
    assert set(batch.states[:, 0].tolist()) <= {0, 1, 2, 3}
    assert batch.actions.shape == batch.rewards.shape == batch.mask.shape == (6, 3)
    # no terminal is reachable by going left on the bottom row: every episode is cut at the horizon
    assert (batch.lengths == 3).all() and not batch.terminated.any()
    assert all(t.truncated for t in batch.to_trajectories())
    check_batch_layout(batch, mdp, 6)


def test_rollout_batch_terminates_and_stops_paying():
    world = figure1_world()
    path = {(0, 0): RIGHT, (1, 0): UP, (1, 1): RIGHT, (2, 1): RIGHT}
    policy = deterministic_policy(world, {world.state_index(c): a for c, a in path.items()})
    batch = rollout_batch(world, policy, 3, seed=0, horizon=10)
    np.testing.assert_array_equal(batch.rewards, np.tile([-1.0, -1.0, -1.0, 5.0], (3, 1)))
    assert batch.terminated.all() and (batch.lengths == 4).all()
    # episodes of different lengths: the ones that finished first pay nothing after their last step
    padded = rollout_batch(world, uniform_policy(world), 20, seed=0)
    assert padded.terminated.all() and len(set(padded.lengths.tolist())) > 1
    check_batch_layout(padded, world.to_mdp(), 20)


def test_rollout_batch_states_are_deterministic_given_a_seed():
    def run(seed):
        return rollout_batch(spread_start_mdp(), uniform_policy(spread_start_mdp()), 50, seed=seed, horizon=20).states

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_rollout_batch_next_states_follow_the_table():
    # 40,000 slipping moves right from (1,1): 0.8 to (2,1), 0.1 to (1,2), 0.1 to (1,0).
    world = slippery_world(0.2)
    from_cell = world.with_start((1, 1))
    always_right = deterministic_policy(world, [RIGHT] * 16)
    states = rollout_batch(from_cell, always_right, 40_000, seed=9, horizon=1).states[:, 1]
    cells = [world.state_index(c) for c in ((2, 1), (1, 2), (1, 0))]
    observed = np.array([(states == c).sum() for c in cells])
    assert observed.sum() == 40_000
    # chi-square goodness of fit (expected counts >= 4000): false failure at p < 1e-6 has probability ~1e-6
    assert chisquare(observed, 40_000 * np.array([0.8, 0.1, 0.1])).pvalue >= 1e-6


@ONE_ENGINE
def test_rollout_batch_rejects_bad_episode_counts_and_policies():
    world = figure1_world()
    with pytest.raises(ValueError, match="n must be a positive integer, got 0"):
        rollout_batch(world, uniform_policy(world), 0, seed=0)
    bad = uniform_policy(world)
    bad[1] = [1.25, -0.25, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"non-negative, but pi\(↑ \| \(1,0\)\) = policy\[1, 1\] = -0.25"):
        rollout_batch(world, bad, 2, seed=0)


# ------------------------------------------------------------------ rollout_batch
def check_batch_layout(batch, mdp, n):
    T = batch.actions.shape[1]
    assert batch.states.shape == (n, T + 1)
    assert batch.actions.shape == batch.rewards.shape == batch.mask.shape == (n, T)
    assert batch.terminated.shape == batch.lengths.shape == (n,)
    assert batch.n == n
    np.testing.assert_array_equal(batch.lengths, batch.mask.sum(axis=1))
    if T:
        assert batch.lengths.max() == T  # padded to the longest episode
    for i in range(n):
        L = int(batch.lengths[i])
        assert batch.mask[i, :L].all() and not batch.mask[i, L:].any()  # a prefix
        np.testing.assert_array_equal(batch.actions[i, L:], 0)
        np.testing.assert_array_equal(batch.rewards[i, L:], 0.0)
        np.testing.assert_array_equal(batch.states[i, L:], batch.states[i, L])  # the last state repeated
        assert batch.terminated[i] == mdp.terminal[batch.states[i, L]]
        assert not mdp.terminal[batch.states[i, :L]].any()
        for t in range(L):
            s, a, s_next = batch.states[i, t], batch.actions[i, t], batch.states[i, t + 1]
            assert mdp.transitions[s, a, s_next] > 0
            assert batch.rewards[i, t] == mdp.rewards[s, a, s_next]


def test_rollout_batch_shapes_masks_and_consistency():
    mdp = spread_start_mdp()
    policy = random_policy(mdp)
    batch = rollout_batch(mdp, policy, 40, seed=0)
    check_batch_layout(batch, mdp, 40)
    assert batch.terminated.all()
    truncated = rollout_batch(mdp, policy, 40, seed=0, horizon=3)
    check_batch_layout(truncated, mdp, 40)
    assert truncated.actions.shape[1] <= 3
    assert (truncated.lengths[~truncated.terminated] == 3).all()


def test_rollout_batch_with_horizon_zero_and_terminal_starts():
    mdp = figure1_world().to_mdp()
    batch = rollout_batch(mdp, uniform_policy(mdp), 4, seed=0, horizon=0)
    assert batch.states.shape == (4, 1) and batch.actions.shape == (4, 0)
    assert not batch.terminated.any() and (batch.lengths == 0).all()
    goal = figure1_world().state_index((3, 1))
    starts_at_goal = TabularMDP(mdp.transitions, mdp.rewards, 1.0, np.eye(16)[goal], mdp.terminal)
    done = rollout_batch(starts_at_goal, uniform_policy(mdp), 3, seed=0)
    assert done.terminated.all() and (done.lengths == 0).all()
    assert done.to_trajectories()[0].terminated


def test_rollout_batch_is_deterministic_given_a_seed():
    mdp = spread_start_mdp()
    policy = uniform_policy(mdp)
    a = rollout_batch(mdp, policy, 30, seed=42)
    b = rollout_batch(mdp, policy, 30, seed=np.random.default_rng(42))
    for field in ("states", "actions", "rewards", "mask", "terminated", "lengths"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    c = rollout_batch(mdp, policy, 30, seed=43)
    assert c.states.shape != a.states.shape or not np.array_equal(c.states, a.states)


def test_rollout_batch_returns_and_log_probs():
    mdp = slippery_world(gamma=0.9).to_mdp()
    policy = random_policy(mdp)
    batch = rollout_batch(mdp, policy, 25, seed=3)
    returns = batch.returns(0.9)
    log_probs = batch.log_probs(policy)
    for i, trajectory in enumerate(batch.to_trajectories()):
        L = trajectory.length
        np.testing.assert_allclose(returns[i, :L], discounted_returns(list(trajectory.rewards), 0.9), atol=1e-12)
        np.testing.assert_array_equal(returns[i, L:], 0.0)
        expected = [np.log(policy[s, a]) for s, a in zip(trajectory.states[:-1], trajectory.actions)]
        np.testing.assert_allclose(log_probs[i, :L], expected, atol=1e-12)
        np.testing.assert_array_equal(log_probs[i, L:], 0.0)


def test_rollout_batch_of_a_looping_policy_raises_instead_of_hanging():
    world = figure1_world()
    always_left = deterministic_policy(world, [LEFT] * 16)
    message = r"episode 0 did not terminate within max_steps = 25 steps \(it is at \(0,0\)\)"
    with pytest.raises(ValueError, match=message):
        rollout_batch(world, always_left, 5, seed=0, max_steps=25)
    batch = rollout_batch(world, always_left, 5, seed=0, horizon=25)  # with a horizon: truncated, no error
    assert (batch.lengths == 25).all() and not batch.terminated.any()
    assert all(t.truncated for t in batch.to_trajectories())


@ONE_ENGINE
def test_rollout_batch_errors():
    world = figure1_world()
    policy = uniform_policy(world)
    # one rule, one message (reinforce_edu.validation.check_horizon): a negative horizon is a ValueError,
    # a horizon that is not an integer (a float, a bool) a TypeError
    with pytest.raises(ValueError, match="horizon must be non-negative, got -1"):
        rollout_batch(world, policy, 2, seed=0, horizon=-1)
    for horizon in (1.5, True):
        with pytest.raises(TypeError, match="horizon must be an integer or None, got"):
            rollout_batch(world, policy, 2, seed=0, horizon=horizon)
    with pytest.raises(ValueError, match="n must be a positive integer, got 0"):
        rollout_batch(world, policy, 0, seed=0)
    with pytest.raises(TypeError, match="n must be a positive integer, got 2.0"):
        rollout_batch(world, policy, 2.0, seed=0)
    with pytest.raises(ValueError, match=r"policy must have shape \(S, A\) = \(16, 4\)"):
        rollout_batch(world, policy[:3], 2, seed=0)


# ------------------------------------------------ the draw order of a batch, and sparse / wide worlds
def reference_batch(mdp, policy, n, seed, horizon):
    """The documented draw order of ``rollout_batch``, written as plain loops over ``sample_action``.

    ``n`` uniforms for the start states; then, each step, ``2 m`` uniforms for the ``m`` running episodes (in
    episode order): the first ``m`` for their actions, the next ``m`` for their next states, each drawn over
    the support of P(. | s, a) (the stored entries of row s*A + a of ``mdp.transition_matrix``).
    """
    rng = np.random.default_rng(seed)
    matrix, A = mdp.transition_matrix, mdp.n_actions
    episodes = [[sample_action(mdp.initial, u)] for u in rng.random(n)]
    rewards = [[] for _ in range(n)]
    actions = [[] for _ in range(n)]
    t = 0
    while t < horizon:
        live = [i for i in range(n) if not mdp.terminal[episodes[i][-1]]]
        if not live:
            break
        u = rng.random(2 * len(live))
        for j, i in enumerate(live):
            s = episodes[i][-1]
            a = sample_action(policy[s], u[j])
            first, end = matrix.indptr[s * A + a], matrix.indptr[s * A + a + 1]
            k = first + sample_action(matrix.data[first:end] / matrix.data[first:end].sum(), u[len(live) + j])
            actions[i].append(a)
            rewards[i].append(float(mdp.transition_rewards[k]))
            episodes[i].append(int(matrix.indices[k]))
        t += 1
    return [
        Trajectory(tuple(e), tuple(a), tuple(r), terminated=bool(end), truncated=not end)
        for e, a, r, end in zip(episodes, actions, rewards, mdp.terminal[[e[-1] for e in episodes]])
    ], rng


@pytest.mark.parametrize("world", ["figure1", "slippery", "maze", "random", "wide"])
def test_rollout_batch_follows_the_documented_draw_order(world):
    mdp = {
        "figure1": lambda: figure1_world().to_mdp(),  # deterministic: K = 1
        "slippery": lambda: slippery_world().to_mdp(),  # K = 3, comparison counts
        "maze": lambda: maze_world(0.1).to_mdp(),
        "random": lambda: random_mdp(4, n_states=6, gamma=1.0),
        "wide": lambda: wide_mdp(1),  # A - 1 = 10 and K = 14: binary search for both draws
    }[world]()
    for seed in range(4):
        policy = sparse_policy(mdp, seed)
        expected, reference_rng = reference_batch(mdp, policy, 23, seed, horizon=30)
        rng = np.random.default_rng(seed)
        batch = rollout_batch(mdp, policy, 23, seed=rng, horizon=30)
        assert batch.to_trajectories() == expected, seed
        check_batch_layout(batch, mdp, 23)
        assert rng.random() == reference_rng.random()  # the generator is left where the reference leaves it


@pytest.mark.parametrize("horizon", [None, 5])
def test_one_episode_equals_the_reference_loop_on_wide_and_deterministic_worlds(horizon):
    # (the grid worlds may loop under a policy with zero-probability actions: they get a horizon of 200)
    worlds = ((wide_mdp(2), horizon), (figure1_world().to_mdp(), horizon or 200), (maze_world(0.1).to_mdp(), 200))
    for mdp, cut in worlds:
        policy = sparse_policy(mdp, 3)
        for seed in range(15):
            rng_single, rng_batch = np.random.default_rng(seed), np.random.default_rng(seed)
            single = sample_trajectory(mdp, policy, rng_single, horizon=cut)
            batched = rollout_batch(mdp, policy, 1, seed=rng_batch, horizon=cut).to_trajectories()[0]
            assert single == batched, seed
            assert rng_single.random() == rng_batch.random()


def test_rollout_batch_on_a_sparse_world_of_ten_thousand_states():
    world = open_grid_world(100)
    mdp = world.to_mdp()
    with pytest.raises(ValueError, match="transition_matrix"):
        mdp.transitions  # too big to hold dense: the samplers must not need it
    policy = uniform_policy(mdp)
    batch = rollout_batch(mdp, policy, 300, seed=0, horizon=50)
    assert batch.states.shape == (300, 51) and (batch.lengths == 50).all()  # the goal is 198 moves away
    # every step is a stored transition of the sparse matrix, with its reward
    s, a, s_next = batch.states[:, :-1].ravel(), batch.actions.ravel(), batch.states[:, 1:].ravel()
    rows = s * mdp.n_actions + a
    matrix = mdp.transition_matrix
    for row, target, reward in zip(rows, s_next, batch.rewards.ravel()):
        entries = slice(matrix.indptr[row], matrix.indptr[row + 1])
        assert target in matrix.indices[entries]
        assert reward == mdp.transition_rewards[entries][matrix.indices[entries] == target][0]
    # one episode is the reference loop, which also runs on the sparse form
    for seed in range(3):
        single = sample_trajectory(mdp, policy, seed, horizon=40)
        assert single == rollout_batch(mdp, policy, 1, seed=seed, horizon=40).to_trajectories()[0]


@ONE_ENGINE
@pytest.mark.parametrize("width", [0, 1, 2, 3, 7, 8, 9, 10, 17, 40])
def test_the_capped_tables_count_is_the_inverse_cdf_rule(width):
    # counting the entries <= u of the capped table (the compiled engine's draw) gives sample_actions' index
    rng = np.random.default_rng(width)
    probabilities = rng.dirichlet(np.ones(width + 1), size=60)
    if width:
        probabilities[np.arange(20), rng.integers(0, width + 1, 20)] = 0.0  # zero entries: flat cumulative sums
        probabilities /= probabilities.sum(axis=1, keepdims=True)
    cdf = np.cumsum(probabilities, axis=1)
    rows = rng.integers(0, 60, 5000)
    u = rng.random(5000)
    u[:1000] = cdf[rows[:1000], rng.integers(0, width + 1, 1000)] % 1.0  # u exactly on a cumulative sum
    u[1000:1100] = 0.0
    u[1100:1200] = LARGEST_U
    drawn = (capped_table(cdf)[:, :-1][rows] <= u[:, None]).sum(axis=1)
    np.testing.assert_array_equal(drawn, sample_actions(cdf[rows], u))



@ONE_ENGINE
@pytest.mark.parametrize("n, T", [(1, 0), (3, 5), (4096, 100), (16384, 100), (70000, 100)])
def test_a_batch_is_four_disjoint_c_contiguous_arrays_in_blocks_of_bounded_size(n, T):
    states, actions, rewards, mask = sampling._batch_block(n, T, np.float64)
    arrays = (states, actions, rewards, mask)
    assert [a.shape for a in arrays] == [(n, T + 1), (n, T), (n, T), (n, T)]
    assert [a.dtype for a in arrays] == [np.int64, np.int64, np.float64, np.bool_]
    assert all(a.flags.c_contiguous and a.flags.writeable for a in arrays)
    for i, a in enumerate(arrays):  # no two overlap
        for b in arrays[i + 1:]:
            assert not np.shares_memory(a, b)
    blocks = {id(a.base): a.base.nbytes for a in arrays}
    for a in arrays:  # a block holds several arrays only within the bound; a bigger array has its own
        together = sum(b.nbytes for b in arrays if b.base is a.base)
        assert together == blocks[id(a.base)]
        assert together <= sampling._BLOCK_BYTES or together == a.nbytes
