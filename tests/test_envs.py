"""Tests of reinforce_edu.envs: the Gymnasium environment, the batched sampler, the table check."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.spaces import Discrete
from gymnasium.utils.env_checker import check_env

from reinforce_edu.envs import TABULAR_ENV_ID, TabularEnv, check_env_against_table
from reinforce_edu.gridworld import LEFT, RIGHT, UP, GridWorld, figure1_world, open_grid_world, slippery_world
from reinforce_edu.gymnasium_grid import from_gymnasium
from reinforce_edu.mdp import TabularMDP


def spread_start_mdp() -> TabularMDP:
    """The slippery Figure 1 world with the start spread over the bottom row (a random reset)."""
    mdp = slippery_world().to_mdp()
    initial = np.zeros(16)
    initial[:4] = [0.4, 0.3, 0.2, 0.1]
    return mdp.with_initial(initial)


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
    return env, from_gymnasium(env)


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


# ------------------------------------------------------------- big sparse worlds
def test_tabular_env_steps_a_sparse_world_too_big_for_dense_arrays():
    world = open_grid_world(50)  # 2,500 states: the dense (S, A, S) arrays would have 2.5e7 entries
    mdp = world.to_mdp()
    env = TabularEnv(world, max_steps=200)
    state, _ = env.reset(seed=0)
    assert world.cell(state) == (0, 0)
    rng = np.random.default_rng(0)
    for _ in range(1_000):
        action = int(rng.integers(4))
        next_state, reward, terminated, truncated, info = env.step(action)
        next_states, probabilities, rewards = mdp.outcomes(state, action)
        k = int(np.flatnonzero(next_states == next_state)[0])  # the step is one of the table's outcomes
        assert info["prob"] == probabilities[k] and reward == rewards[k] == -1.0
        state = next_state
        if terminated or truncated:
            state, _ = env.reset()
    with pytest.raises(ValueError, match="DENSE_ENTRY_LIMIT"):
        mdp.transitions  # noqa: B018 - the dense array does not exist, so the env cannot have used it


def test_table_check_on_a_sparse_world_too_big_for_dense_arrays():
    world = open_grid_world(50)
    good = check_env_against_table(TabularEnv(world), world.to_mdp(), steps=20_000, seed=1)
    assert good.passed and good.dof > 20
    bad = check_env_against_table(TabularEnv(world), open_grid_world(50, slip=0.4).to_mdp(), steps=20_000, seed=1)
    assert bad.p_value < 1e-6
