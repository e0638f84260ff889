"""Tests of reinforce_edu.envs: the Gymnasium environment, the batched sampler, the table check."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.spaces import Discrete
from gymnasium.utils.env_checker import check_env
from scipy.stats import chisquare

from reinforce_edu import (
    BatchedTabularEnv,
    GridWorld,
    TabularEnv,
    TabularMDP,
    check_env_against_table,
    discounted_returns,
    figure1_world,
    rollout_batch,
    slippery_world,
    softmax_policy,
    uniform_policy,
)
from reinforce_edu.envs import TABULAR_ENV_ID
from reinforce_edu.gridworld import LEFT, RIGHT, UP
from reinforce_edu.policies import deterministic_policy


def random_policy(mdp, seed: int = 1):
    return softmax_policy(np.random.default_rng(seed).normal(size=(mdp.n_states, mdp.n_actions)))


def spread_start_mdp() -> TabularMDP:
    """The slippery Figure 1 world with the start spread over the bottom row (a random reset)."""
    mdp = slippery_world().to_mdp()
    initial = np.zeros(16)
    initial[:4] = [0.4, 0.3, 0.2, 0.1]
    return TabularMDP(mdp.transitions, mdp.rewards, mdp.gamma, initial, mdp.terminal, mdp.state_names, mdp.action_names)


def no_terminal_world() -> GridWorld:
    return GridWorld(("S.", ".."), {})


# ------------------------------------------------------------------ Gymnasium API
@pytest.mark.parametrize(
    "world, max_steps",
    [(figure1_world(), 100), (slippery_world(), 30), (spread_start_mdp(), 100), (no_terminal_world(), 7)],
    ids=["figure1", "slippery", "spread start", "no terminal"],
)
def test_gymnasium_env_checker_passes_without_warnings(world, max_steps):
    env = gymnasium.make(TABULAR_ENV_ID, world=world, max_steps=max_steps)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env.unwrapped)
    assert isinstance(env.unwrapped, TabularEnv) and isinstance(env.unwrapped, gymnasium.Env)


def test_spaces_and_reset():
    env = TabularEnv(figure1_world())
    assert env.observation_space == Discrete(16) and env.action_space == Discrete(4)
    obs, info = env.reset(seed=0)
    assert obs == 0 and env.observation_space.contains(obs)
    assert info == {"prob": 1.0}


def test_the_notes_walk_through_the_environment():
    env = TabularEnv(figure1_world(), max_steps=4)
    env.reset(seed=0)
    steps = [env.step(a) for a in (RIGHT, UP, RIGHT, RIGHT)]
    assert [s[1] for s in steps] == [-1.0, -1.0, -1.0, 5.0]
    assert [s[2] for s in steps] == [False, False, False, True]
    assert [s[3] for s in steps] == [False] * 4  # terminated on the last allowed step: not truncated
    assert steps[-1][0] == figure1_world().state_index((3, 1))
    assert all(s[4] == {"prob": 1.0} for s in steps)
    with pytest.raises(RuntimeError, match="the episode has terminated; call reset"):
        env.step(RIGHT)


def test_reset_with_a_seed_is_reproducible():
    def run(env, seed):
        obs, _ = env.reset(seed=seed)
        history = [obs]
        for t in range(20):
            obs, reward, terminated, truncated, _ = env.step((t * 7) % 4)
            history.append((obs, reward))
            if terminated or truncated:
                history.append(env.reset()[0])
        return history

    env = TabularEnv(spread_start_mdp())
    first = run(env, 5)
    assert run(env, 5) == first  # the same environment, reseeded
    assert run(TabularEnv(spread_start_mdp()), 5) == first  # a fresh one
    assert len({str(run(env, seed)) for seed in range(6)}) > 1  # other seeds, other runs


def test_truncation_at_max_steps():
    env = TabularEnv(no_terminal_world(), max_steps=5)
    env.reset(seed=1)
    flags = [env.step(LEFT)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    env.reset()
    assert env.step(LEFT)[3] is False  # reset starts the count again


def test_step_errors():
    env = TabularEnv(figure1_world())
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(0)
    env.reset(seed=0)
    for bad in (4, -1, 1.5, True, "up"):
        with pytest.raises(ValueError, match=r"action must be an integer in \[0, 4\), got"):
            env.step(bad)
    assert env.step(np.int64(1))[0] == figure1_world().state_index((0, 1))
    assert env.step(np.array(0))[0] == figure1_world().state_index((1, 1))


def test_constructor_errors():
    with pytest.raises(ValueError, match="max_steps must be a positive integer, got 0"):
        TabularEnv(figure1_world(), max_steps=0)
    with pytest.raises(TypeError, match="max_steps must be a positive integer, got 2.5"):
        TabularEnv(figure1_world(), max_steps=2.5)
    with pytest.raises(ValueError, match="render_mode must be None or 'ansi', got 'human'"):
        TabularEnv(figure1_world(), render_mode="human")
    with pytest.raises(TypeError, match="expected a TabularMDP or a GridWorld"):
        TabularEnv("figure1")


def test_render_ansi():
    env = TabularEnv(figure1_world(), render_mode="ansi")
    env.reset(seed=0)
    env.step(RIGHT)
    text = env.render()
    assert isinstance(text, str) and text.splitlines()[-1].split()[:2] == ["S", "*"]
    assert TabularEnv(figure1_world()).render() is None
    plain = TabularEnv(figure1_world().to_mdp(), render_mode="ansi")
    plain.reset(seed=0)
    assert plain.render() == "state (0,0)"


# ------------------------------------------------------------------ the table check
def frozen_lake(slippery: bool):
    env = gymnasium.make("FrozenLake-v1", is_slippery=slippery)
    return env, TabularMDP.from_gymnasium(env)


def reweighted(mdp: TabularMDP) -> TabularMDP:
    """Same support, wrong probabilities: the first outcome of every stochastic row weighs 1.5 times more."""
    transitions = np.array(mdp.transitions)
    for s in range(mdp.n_states):
        for a in range(mdp.n_actions):
            support = np.flatnonzero(transitions[s, a])
            if len(support) > 1:
                transitions[s, a, support[0]] *= 1.5
                transitions[s, a] /= transitions[s, a].sum()
    return TabularMDP(transitions, mdp.rewards, mdp.gamma, mdp.initial, mdp.terminal)


# Passing checks: under the right table the chi-square p-value is (approximately, cells pooled to expected
# counts >= 5) uniform, so "p >= 1e-6" fails by bad luck with probability about 1e-6.  The seeds are fixed,
# so each run is deterministic.  Failing checks must reach p < 1e-6.
@pytest.mark.parametrize("slippery", [False, True])
def test_frozen_lake_agrees_with_its_own_table(slippery):
    env, mdp = frozen_lake(slippery)
    result = check_env_against_table(env, mdp, steps=20_000, seed=0)
    assert result.passed and result.p_value >= 1e-6
    assert result.steps == 20_000
    if slippery:
        assert result.dof > 20 and result.pairs_tested > 10  # a real test, not an empty one
    else:
        assert result.statistic == 0.0  # deterministic rows: only the support is checked


def test_slippery_frozen_lake_fails_against_the_non_slippery_table():
    env, _ = frozen_lake(True)
    _, wrong = frozen_lake(False)
    result = check_env_against_table(env, wrong, steps=20_000, seed=0)
    assert result.p_value < 1e-6 and not result.passed


def test_frozen_lake_fails_against_a_table_with_the_right_support_but_wrong_probabilities():
    env, mdp = frozen_lake(True)
    result = check_env_against_table(env, reweighted(mdp), steps=20_000, seed=0)
    assert np.isfinite(result.statistic) and result.dof > 0  # the chi-square itself, not an impossible outcome
    assert result.p_value < 1e-6 and not result.passed


def test_a_wrong_reward_fails_the_check():
    env, mdp = frozen_lake(False)
    rewards = np.array(mdp.rewards)
    rewards[14, 2, 15] = 2.0  # the goal pays 1 in the environment
    wrong = TabularMDP(mdp.transitions, rewards, mdp.gamma, mdp.initial, mdp.terminal)
    assert check_env_against_table(env, wrong, steps=20_000, seed=0).p_value < 1e-6


def test_tabular_env_agrees_with_its_table_and_not_with_another_slip():
    world = slippery_world(0.2)
    good = check_env_against_table(TabularEnv(world), world.to_mdp(), steps=20_000, seed=1)
    assert good.passed and good.dof > 20
    bad = check_env_against_table(TabularEnv(world), slippery_world(0.3).to_mdp(), steps=20_000, seed=1)
    assert bad.p_value < 1e-6


# ------------------------------------------------------------------ the batched environment
def test_batched_env_shapes_and_lockstep():
    env = BatchedTabularEnv(spread_start_mdp(), num_envs=6, max_steps=3)
    states, info = env.reset(seed=2)
    assert states.shape == (6,) and states.dtype.kind == "i" and info == {}
    assert set(states.tolist()) <= {0, 1, 2, 3}
    for t in range(3):
        states, rewards, terminated, truncated, info = env.step(np.full(6, LEFT))
        assert states.shape == rewards.shape == terminated.shape == truncated.shape == (6,)
        assert info["live"].shape == (6,)
        assert truncated.all() == (t == 2)  # no terminal is reachable by going left on the bottom row
    # finished episodes stay finished: nothing moves, nothing is paid
    states_after, rewards, _, _, info = env.step(np.full(6, UP))
    np.testing.assert_array_equal(states_after, states)
    np.testing.assert_array_equal(rewards, 0.0)
    assert not info["live"].any()


def test_batched_env_terminates_and_stops_paying():
    env = BatchedTabularEnv(figure1_world(), num_envs=3)
    env.reset(seed=0)
    paid = [env.step(np.full(3, a))[1] for a in (RIGHT, UP, RIGHT, RIGHT, RIGHT)]
    np.testing.assert_array_equal(np.array(paid)[:, 0], [-1, -1, -1, 5, 0])
    assert env.done.all()


def test_batched_env_is_deterministic_given_a_seed():
    def run(seed):
        env = BatchedTabularEnv(spread_start_mdp(), num_envs=50, max_steps=20)
        out = [env.reset(seed=seed)[0]]
        for t in range(20):
            out.append(env.step(np.full(50, t % 4))[0])
        return np.array(out)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_batched_env_next_states_follow_the_table():
    # 40,000 slipping moves right from (1,1): 0.8 to (2,1), 0.1 to (1,2), 0.1 to (1,0).
    world = slippery_world(0.2)
    mdp = world.to_mdp()
    s = world.state_index((1, 1))
    initial = np.eye(16)[s]
    from_cell = TabularMDP(mdp.transitions, mdp.rewards, 1.0, initial, mdp.terminal)
    env = BatchedTabularEnv(from_cell, num_envs=40_000)
    env.reset(seed=9)
    states = env.step(np.full(40_000, RIGHT))[0]
    cells = [world.state_index(c) for c in ((2, 1), (1, 2), (1, 0))]
    observed = np.array([(states == c).sum() for c in cells])
    assert observed.sum() == 40_000
    # chi-square goodness of fit (expected counts >= 4000): false failure at p < 1e-6 has probability ~1e-6
    assert chisquare(observed, 40_000 * np.array([0.8, 0.1, 0.1])).pvalue >= 1e-6


def test_batched_env_errors():
    env = BatchedTabularEnv(figure1_world(), num_envs=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2,\), got \(3,\)"):
        env.step(np.zeros(3, dtype=int))
    with pytest.raises(ValueError, match=r"actions\[1\] = 4 is not in \[0, 4\)"):
        env.step(np.array([0, 4]))
    with pytest.raises(ValueError, match="num_envs must be a positive integer, got 0"):
        BatchedTabularEnv(figure1_world(), num_envs=0)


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
    with pytest.raises(ValueError, match=r"episode 0 did not terminate within max_steps = 25 steps \(it is at \(0,0\)\)"):
        rollout_batch(world, always_left, 5, seed=0, max_steps=25)
    batch = rollout_batch(world, always_left, 5, seed=0, horizon=25)  # with a horizon: truncated, no error
    assert (batch.lengths == 25).all() and not batch.terminated.any()
    assert all(t.truncated for t in batch.to_trajectories())


def test_rollout_batch_errors():
    world = figure1_world()
    policy = uniform_policy(world)
    for horizon in (-1, 1.5, True):
        with pytest.raises(ValueError, match="horizon must be a non-negative integer or None, got"):
            rollout_batch(world, policy, 2, seed=0, horizon=horizon)
    with pytest.raises(ValueError, match="n must be a positive integer, got 0"):
        rollout_batch(world, policy, 0, seed=0)
    with pytest.raises(TypeError, match="n must be a positive integer, got 2.0"):
        rollout_batch(world, policy, 2.0, seed=0)
    with pytest.raises(ValueError, match=r"policy must have shape \(S, A\) = \(16, 4\)"):
        rollout_batch(world, policy[:3], 2, seed=0)
