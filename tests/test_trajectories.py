"""Tests of reinforce_edu.trajectories: the record, sampling, exact probabilities, enumeration."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from helpers import random_mdp, random_policy

from reinforce_edu.gridworld import RIGHT, UP, GridWorld, corridor_world, figure1_world, slippery_world
from reinforce_edu.policies import deterministic_policy, policy_with_probabilities, uniform_policy
from reinforce_edu.sampling import rollout_batch
from reinforce_edu.trajectories import (
    ENUMERATION_LIMIT,
    Trajectory,
    TrajectoryBatch,
    check_trajectory,
    count_trajectories,
    enumerate_trajectories,
    sum_probabilities,
    trajectory_log_probability,
    trajectory_probability,
    trajectory_table,
)


def notes_policy(world):
    """A policy with the notes' probabilities on the Figure 1 walk: 0.4, 0.3, 0.5, 0.7 (uniform elsewhere)."""
    taken = [((0, 0), RIGHT, 0.4), ((1, 0), UP, 0.3), ((1, 1), RIGHT, 0.5), ((2, 1), RIGHT, 0.7)]
    return policy_with_probabilities(world, {world.state_index(cell): (a, p) for cell, a, p in taken})


# ------------------------------------------------------------------ the record
def test_trajectory_record_counts_and_returns():
    trajectory = Trajectory((0, 1, 5, 6, 7), (0, 1, 0, 0), (-1, -1, -1, 5), terminated=True)
    assert trajectory.length == len(trajectory) == 4
    assert trajectory.returns() == [2.0, 3.0, 4.0, 5.0]
    assert trajectory.total_return() == 2.0
    assert trajectory.total_return(0.5) == pytest.approx(-1 - 0.5 - 0.25 + 5 / 8)
    assert Trajectory((3,), (), ()).total_return() == 0.0
    assert all(type(s) is int for s in Trajectory(np.array([0, 1]), np.array([2]), np.array([1.0])).states)


def test_trajectory_describe():
    world = figure1_world()
    text = world.walk("→↑").describe(world.to_mdp())
    assert text == "((0,0), →, -1, (1,0), ↑, -1, (1,1))"
    assert Trajectory((0, 1), (2,), (0.5,)).describe() == "(0, 2, +0.5, 1)"


def test_trajectory_record_rejects_inconsistent_lengths_and_flags():
    with pytest.raises(ValueError, match="one more state than actions, got 2 states and 2 actions"):
        Trajectory((0, 1), (0, 1), (0.0, 0.0))
    with pytest.raises(ValueError, match="one reward per action, got 1 rewards and 2 actions"):
        Trajectory((0, 1, 2), (0, 1), (0.0,))
    with pytest.raises(ValueError, match="cannot be both terminated and truncated"):
        Trajectory((0,), (), (), terminated=True, truncated=True)


def test_trajectory_batch_record_unpads_into_trajectories():
    # two episodes, padded to T = 2: the second ended after one step (its last state repeated, zero padding)
    batch = TrajectoryBatch(
        states=np.array([[0, 1, 5], [0, 4, 4]]),
        actions=np.array([[0, 1], [1, 0]]),
        rewards=np.array([[-1.0, -1.0], [-1.0, 0.0]]),
        mask=np.array([[True, True], [True, False]]),
        terminated=np.array([False, True]),
        lengths=np.array([2, 1]),
    )
    assert batch.n == 2
    assert batch.to_trajectories() == [
        Trajectory((0, 1, 5), (0, 1), (-1.0, -1.0), truncated=True),
        Trajectory((0, 4), (1,), (-1.0,), terminated=True),
    ]
    np.testing.assert_array_equal(batch.returns(1.0), [[-2.0, -1.0], [-1.0, 0.0]])
    policy = np.full((16, 4), 0.25)
    np.testing.assert_allclose(batch.log_probs(policy), [[np.log(0.25)] * 2, [np.log(0.25), 0.0]])
    assert rollout_batch(figure1_world(), policy, 3, seed=0).to_trajectories()[0].terminated


def _assert_same_batch(left: TrajectoryBatch, right: TrajectoryBatch) -> None:
    for name in ("states", "actions", "rewards", "mask", "terminated", "lengths"):
        np.testing.assert_array_equal(getattr(left, name), getattr(right, name), err_msg=name)
        assert getattr(left, name).dtype == getattr(right, name).dtype, name


def test_from_episodes_packs_as_the_hand_written_batch_and_as_the_sampler():
    packed = TrajectoryBatch.from_episodes([(0, 1, 5), [0, 4]], [[0, 1], np.array([1])], [[-1.0, -1.0], [-1.0]],
                                           [False, True])
    by_hand = TrajectoryBatch(
        states=np.array([[0, 1, 5], [0, 4, 4]]), actions=np.array([[0, 1], [1, 0]]),
        rewards=np.array([[-1.0, -1.0], [-1.0, 0.0]]), mask=np.array([[True, True], [True, False]]),
        terminated=np.array([False, True]), lengths=np.array([2, 1]),
    )
    _assert_same_batch(packed, by_hand)
    # The sampler's padded batch is the packing of its own episodes (a zero-length episode included: the start
    # state can be terminal in this random MDP).
    for world, horizon in ((slippery_world(), 12), (random_mdp(0, gamma=1.0), None)):
        batch = rollout_batch(world, uniform_policy(world), 64, seed=5, horizon=horizon)
        episodes = batch.to_trajectories()
        repacked = TrajectoryBatch.from_episodes([t.states for t in episodes], [t.actions for t in episodes],
                                                 [t.rewards for t in episodes], [t.terminated for t in episodes])
        _assert_same_batch(repacked, batch)
    empty = TrajectoryBatch.from_episodes([], [], [], [])
    assert empty.n == 0 and empty.states.shape == (0, 1)


def test_from_episodes_names_the_episode_that_does_not_fit():
    with pytest.raises(ValueError, match=r"one entry per episode, got 2, 1, 2 and 2"):
        TrajectoryBatch.from_episodes([[0], [0]], [[]], [[], []], [True, True])
    with pytest.raises(ValueError, match=r"episode 1 has 1 actions, so it needs 2 states, got 3"):
        TrajectoryBatch.from_episodes([[0], [0, 1, 2]], [[], [0]], [[], [1.0]], [True, True])
    with pytest.raises(ValueError, match=r"episode 0 has 2 actions, so it needs as many rewards, got 1"):
        TrajectoryBatch.from_episodes([[0, 1, 2]], [[0, 0]], [[1.0]], [False])


# ------------------------------------------------------------------ probability
def test_probability_of_the_figure1_walk_under_the_notes_policy():
    world = figure1_world()
    policy = notes_policy(world)
    walk = world.walk("→↑→→")
    assert trajectory_probability(world, policy, walk) == pytest.approx(0.4 * 0.3 * 0.5 * 0.7, rel=1e-12)
    assert trajectory_log_probability(world, policy, walk) == pytest.approx(math.log(0.042), rel=1e-12)


def test_probability_includes_the_dynamics_and_the_start():
    world = figure1_world(slip=0.2)
    walk = world.walk("→↑→→")  # every move goes where it was meant: probability 0.8 each
    policy = uniform_policy(world)
    assert trajectory_probability(world, policy, walk) == pytest.approx((0.25 * 0.8) ** 4, rel=1e-12)
    # a slip: → from (0,0) lands on (0,1) with 0.1
    slipped = Trajectory((0, world.state_index((0, 1))), (RIGHT,), (-1.0,))
    assert trajectory_probability(world, policy, slipped) == pytest.approx(0.25 * 0.1, rel=1e-12)
    # the start distribution: a trajectory that starts elsewhere has probability 0
    elsewhere = Trajectory((1, 2), (RIGHT,), (-1.0,))
    assert trajectory_probability(world, policy, elsewhere) == 0.0
    assert trajectory_log_probability(world, policy, elsewhere) == -math.inf


def test_a_trajectory_that_continues_past_a_terminal_has_probability_zero():
    world = figure1_world()
    goal = world.state_index((3, 1))
    walk = world.walk("→↑→→")
    longer = Trajectory(walk.states + (goal,), walk.actions + (0,), walk.rewards + (0.0,))
    assert trajectory_probability(world, uniform_policy(world), longer) == 0.0


def test_probability_rejects_bad_indices_and_bad_policies():
    world = figure1_world()
    with pytest.raises(ValueError, match="states\\[1\\] = 16 is not a state index of an MDP with 16 states"):
        trajectory_probability(world, uniform_policy(world), Trajectory((0, 16), (0,), (0.0,)))
    with pytest.raises(ValueError, match="actions\\[0\\] = 4 is not an action index of an MDP with 4 actions"):
        trajectory_probability(world, uniform_policy(world), Trajectory((0, 1), (4,), (0.0,)))
    with pytest.raises(ValueError, match=r"policy must have shape \(S, A\) = \(16, 4\)"):
        trajectory_probability(world, np.ones((4, 4)) / 4, world.walk("→"))


def test_check_trajectory():
    world = figure1_world()
    check_trajectory(world, world.walk("→↑→→"))  # a real one passes
    message = r"step 3: the reward of \(2,1\) --→--> \(3,1\) is 5\.0, the trajectory says 4\.0"
    with pytest.raises(ValueError, match=message):
        check_trajectory(world, Trajectory((0, 1, 5, 6, 7), (0, 1, 0, 0), (-1, -1, -1, 4)))
    with pytest.raises(ValueError, match=r"step 0: \(0,0\) --→--> \(2,0\) has probability 0"):
        check_trajectory(world, Trajectory((0, 2), (0,), (-1,)))


# ------------------------------------------------------------------ enumeration
ENUMERATION_CASES = [
    ("figure1 uniform", lambda: figure1_world().to_mdp(), uniform_policy, 5),
    ("figure1 random, gamma 0.9", lambda: figure1_world(gamma=0.9).to_mdp(), random_policy, 4),
    ("slippery", lambda: slippery_world().to_mdp(), random_policy, 3),
    ("veer left", lambda: figure1_world(slip=0.2, slip_rule="veer_left").to_mdp(), uniform_policy, 3),
    ("slippery corridor", lambda: corridor_world(4, slip=0.3, step_cost=-0.5).to_mdp(), random_policy, 4),
    ("random mdp", lambda: random_mdp(0), random_policy, 4),
]


@pytest.mark.parametrize(
    "name, make_mdp, make_policy, horizon", ENUMERATION_CASES, ids=[c[0] for c in ENUMERATION_CASES]
)
def test_enumerated_probabilities_sum_to_one_and_match_the_count(name, make_mdp, make_policy, horizon):
    mdp = make_mdp()
    policy = make_policy(mdp)
    for h in range(horizon + 1):
        pairs = list(enumerate_trajectories(mdp, policy, h))
        assert sum_probabilities(pairs) == pytest.approx(1.0, abs=1e-12)
        assert len(pairs) == count_trajectories(mdp, policy, h)
        # every listed trajectory is distinct, possible, and has the probability trajectory_probability gives
        assert len({(t.states, t.actions) for t, _ in pairs}) == len(pairs)
        for trajectory, probability in pairs:
            assert probability > 0
            assert probability == pytest.approx(trajectory_probability(mdp, policy, trajectory), rel=1e-12)
            check_trajectory(mdp, trajectory)
            assert trajectory.terminated == bool(mdp.terminal[trajectory.states[-1]])
            assert trajectory.truncated == (not trajectory.terminated)
            if trajectory.truncated:
                assert trajectory.length == h
            assert not mdp.terminal[list(trajectory.states[:-1])].any()


def test_truncated_trajectories_carry_their_share_of_probability():
    world = figure1_world()
    pairs = list(enumerate_trajectories(world, uniform_policy(world), 4))
    truncated = math.fsum(p for t, p in pairs if t.truncated)
    terminated = math.fsum(p for t, p in pairs if t.terminated)
    assert 0 < truncated < 1 and truncated + terminated == pytest.approx(1.0, abs=1e-12)
    # the only terminating path of four steps or fewer into +5 from (0,0) are the 4-step shortest ones: (4 choose 1)
    into_goal = [t for t, _ in pairs if t.terminated and t.states[-1] == world.state_index((3, 1))]
    assert len(into_goal) == 4 and all(t.length == 4 for t in into_goal)


def test_enumeration_with_a_deterministic_policy_gives_one_trajectory():
    world = figure1_world()
    path = {(0, 0): RIGHT, (1, 0): UP, (1, 1): RIGHT, (2, 1): RIGHT}
    policy = deterministic_policy(world, {world.state_index(c): a for c, a in path.items()})
    pairs = list(enumerate_trajectories(world, policy, 10))
    assert pairs == [(world.walk("→↑→→"), 1.0)]


def test_a_start_in_a_terminal_state_is_a_zero_length_trajectory():
    mdp = random_mdp(0)
    pairs = list(enumerate_trajectories(mdp, random_policy(mdp), 2))
    empty = [(t, p) for t, p in pairs if t.length == 0]
    assert len(empty) == 1 and empty[0][0].terminated
    assert empty[0][1] == pytest.approx(mdp.initial[-1])


def test_count_without_a_policy_on_a_world_without_terminals_is_4_to_the_h():
    world = GridWorld(("S...", "...."), {})  # a grid needs no terminal
    for h in range(6):
        assert count_trajectories(world, None, h) == 4**h
    assert count_trajectories(world, None, 20) == 4**20 == 1_099_511_627_776


def test_count_stops_at_terminals():
    world = corridor_world(2)  # "SG": right ends the episode, the other three actions stay
    # h steps: paths are (stay)^k right for k < h, plus (stay)^h
    for h in range(6):
        assert count_trajectories(world, None, h) == sum(3**k for k in range(h)) + 3**h
    assert count_trajectories(figure1_world(), uniform_policy(figure1_world()), 0) == 1


def test_count_is_exact_beyond_float_precision():
    world = GridWorld(("S.",), {})
    assert count_trajectories(world, None, 60) == 4**60  # a Python int, not a float


def test_enumeration_refuses_before_doing_any_work():
    world = figure1_world()
    policy = uniform_policy(world)
    count = count_trajectories(world, policy, 20)
    assert count > ENUMERATION_LIMIT
    start = time.perf_counter()
    message = rf"would list {count:,} trajectories.*4\^20 = 1,099,511,627,776.*more than limit = 1,000,000"
    with pytest.raises(ValueError, match=message):
        enumerate_trajectories(world, policy, 20)  # the call itself raises: nothing is iterated
    with pytest.raises(ValueError, match=r"expected_return, surrogate_objective\) or Monte Carlo"):
        enumerate_trajectories(world, policy, 20)
    assert time.perf_counter() - start < 0.5


def test_enumeration_limit_is_the_count():
    world = figure1_world()
    policy = uniform_policy(world)
    count = count_trajectories(world, policy, 3)
    with pytest.raises(ValueError, match=rf"would list {count} trajectories"):
        enumerate_trajectories(world, policy, 3, limit=count - 1)
    assert len(list(enumerate_trajectories(world, policy, 3, limit=count))) == count


def test_enumeration_rejects_bad_horizons():
    world = figure1_world()
    with pytest.raises(ValueError, match="horizon must be non-negative, got -2"):
        enumerate_trajectories(world, uniform_policy(world), -2)
    with pytest.raises(TypeError, match="horizon must be an integer"):
        count_trajectories(world, None, 2.0)


def test_trajectory_table_rows():
    world = corridor_world(3, reward=1.0, step_cost=-1.0)
    rows = trajectory_table(world, uniform_policy(world), 2)
    assert math.fsum(row["probability"] for row in rows) == pytest.approx(1.0)
    straight = [row for row in rows if row["path"] == "→ →"]
    assert len(straight) == 1 and straight[0]["return"] == 0.0 and straight[0]["terminated"]
    assert straight[0]["probability"] == pytest.approx(1 / 16)
    discounted = trajectory_table(world, uniform_policy(world), 2, gamma=0.5)
    assert [r for r in discounted if r["path"] == "→ →"][0]["return"] == pytest.approx(-0.5)
    assert trajectory_table(world, uniform_policy(world), 0)[0]["path"] == "(none)"
