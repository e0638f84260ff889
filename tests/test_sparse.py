"""The sparse form of an MDP against the dense one: the same worlds, every exact function, the same numbers.

Each small world is built twice -- from dense (S, A, S) arrays with the ordinary constructor and from its
CSR (S*A, S) matrix with ``TabularMDP.from_sparse`` -- and every exact function is compared on the two, and
against a dense reference written out here with the textbook formulas (dense ``einsum`` and ``numpy.linalg``:
the code the package ran before it went sparse).  Timings are in benchmarks, never here.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
import scipy.sparse as sp
import torch
from helpers import random_logits, random_mdp, random_policy

from reinforce_edu import mdp as mdp_module
from reinforce_edu import operators as operators_module
from reinforce_edu import values as values_module
from reinforce_edu.gridworld import corridor_world, figure1_world, maze_world, open_grid_world
from reinforce_edu.mdp import TabularMDP, describe_loop, non_terminating_states, reachable_states
from reinforce_edu.objective import (
    expected_return,
    expected_return_by_enumeration,
    expected_return_gradient,
    fixed_sample_surrogate,
    surrogate_gradient_fixed_sampling,
    surrogate_objective,
    surrogate_objective_by_enumeration,
)
from reinforce_edu.occupancy import expected_visits, final_state_distribution, return_variance
from reinforce_edu.policies import deterministic_policy, softmax_policy
from reinforce_edu.sampling import rollout_batch, sample_trajectory
from reinforce_edu.trajectories import (
    Trajectory,
    check_trajectory,
    count_trajectories,
    enumerate_trajectories,
    trajectory_probability,
)
from reinforce_edu.values import (
    action_values,
    bellman_backup,
    check_terminates,
    iterative_policy_evaluation,
    policy_evaluation,
    q_from_v,
    solvable_states,
    solve_policy_system,
)

TIGHT = dict(rel=1e-12, abs=1e-12)


# ------------------------------------------------------------------ the worlds, dense and sparse
def dense_grid_mdp(world) -> TabularMDP:
    """The grid's MDP from dense arrays, built cell by cell from ``move_outcomes`` (the pre-sparse builder)."""
    n = world.n_states
    transitions, rewards = np.zeros((n, 4, n)), np.zeros((n, 4, n))
    terminal = np.zeros(n, dtype=bool)
    for s, cell in enumerate(world.cells):
        if cell in world.terminal_cells:
            terminal[s] = True
            transitions[s, :, s] = 1.0
            continue
        for a in range(4):
            for next_cell, probability in world.move_outcomes(cell, a).items():
                k = world.state_index(next_cell)
                transitions[s, a, k] += probability
                rewards[s, a, k] = world.reward(cell, next_cell)
    initial = np.zeros(n)
    initial[world.state_index(world.start)] = 1.0
    mdp = world.to_mdp()
    return TabularMDP(transitions, rewards, world.gamma, initial, terminal, mdp.state_names, mdp.action_names)


def sparse_copy(mdp: TabularMDP, with_rewards: bool = True) -> TabularMDP:
    """The same MDP through ``from_sparse``, from its CSR matrix (and per-transition rewards)."""
    n, a = mdp.n_states, mdp.n_actions
    matrix = sp.csr_array(mdp.transitions.reshape(n * a, n))
    rows, cols = matrix.nonzero()
    transition_rewards = mdp.rewards.reshape(n * a, n)[rows, cols] if with_rewards else None
    return TabularMDP.from_sparse(
        sp.csr_array((matrix.data, (rows, cols)), shape=matrix.shape), None if with_rewards else mdp.expected_rewards,
        mdp.gamma, mdp.initial, mdp.terminal, mdp.state_names, mdp.action_names,
        transition_rewards=transition_rewards,
    )


GRIDS = {
    "figure1": lambda: figure1_world(),
    "figure1 slip 0.2": lambda: figure1_world(slip=0.2),
    "figure1 veer_left 0.2, gamma 0.9": lambda: figure1_world(slip=0.2, gamma=0.9, slip_rule="veer_left"),
    "maze slip 0.1": lambda: maze_world(slip=0.1),
    "corridor 4": lambda: corridor_world(4, step_cost=-1.0),
    "open 3x2 slip 0.3, gamma 0.95": lambda: open_grid_world(3, 2, slip=0.3, gamma=0.95),
}


def pairs():
    """(name, dense-built MDP, sparse-built MDP) for the grids and for random MDPs."""
    out = []
    for name, make in GRIDS.items():
        world = make()
        out.append((name, dense_grid_mdp(world), world.to_mdp()))
    for seed, gamma in ((0, 0.7), (3, 1.0)):
        dense = random_mdp(seed=seed, n_states=6, n_actions=3, gamma=gamma)
        out.append((f"random {seed} gamma {gamma}", dense, sparse_copy(dense)))
    return out


PAIRS = pairs()
IDS = [name for name, _, _ in PAIRS]


# ------------------------------------------------------------------ dense references (the textbook formulas)
def ref_policy_matrix(mdp, policy):
    return np.einsum("sa,sak->sk", policy, mdp.transitions)


def ref_values(mdp, policy, horizon=None):
    live = ~mdp.terminal
    reward_pi = np.where(live, (policy * np.einsum("sak,sak->sa", mdp.transitions, mdp.rewards)).sum(1), 0.0)
    transition_pi = ref_policy_matrix(mdp, policy) * live[:, None]
    if horizon is not None:
        values = np.zeros(mdp.n_states)
        for _ in range(horizon):
            values = reward_pi + mdp.gamma * transition_pi @ values
        return values
    index = np.flatnonzero(live)
    values = np.zeros(mdp.n_states)
    system = np.eye(len(index)) - mdp.gamma * transition_pi[np.ix_(index, index)]
    values[index] = np.linalg.solve(system, reward_pi[index])
    return values


def ref_q(mdp, values):
    q = np.einsum("sak,sak->sa", mdp.transitions, mdp.rewards + mdp.gamma * values[None, None, :])
    q[mdp.terminal] = 0.0
    return q


def ref_surrogate(mdp, policy, horizon, gamma_t):
    """sum_t w_t sum_s d_t(s) sum_a pi log pi Q_{H-t}, all dense."""
    weight = mdp.gamma if gamma_t else 1.0
    live = ~mdp.terminal
    transition_pi = ref_policy_matrix(mdp, policy) * live[:, None]
    occupancy = mdp.initial * live
    log_term = np.where(policy > 0, policy * np.log(np.where(policy > 0, policy, 1.0)), 0.0)
    total = 0.0
    for t in range(horizon):
        q = ref_q(mdp, ref_values(mdp, policy, horizon - t - 1))
        q = np.einsum("sak,sak->sa", mdp.transitions, mdp.rewards) + mdp.gamma * mdp.transitions @ ref_values(
            mdp, policy, horizon - t - 1)
        total += weight ** t * (occupancy[:, None] * log_term * q).sum()
        occupancy = (occupancy @ transition_pi) * live
    return total


def policies_for(mdp):
    return [random_policy(mdp, seed=1), random_policy(mdp, seed=2)]


# ------------------------------------------------------------------ the MDP itself
@pytest.mark.parametrize("name, dense, sparse", PAIRS, ids=IDS)
def test_the_two_forms_hold_the_same_mdp(name, dense, sparse):
    assert not dense.is_sparse and sparse.is_sparse
    for mdp in (dense, sparse):
        matrix = mdp.transition_matrix
        assert isinstance(matrix, sp.csr_array) and matrix.shape == (mdp.n_states * mdp.n_actions, mdp.n_states)
        assert matrix.has_sorted_indices and (matrix.data != 0).all()
        assert mdp.transition_matrix is matrix  # cached, the same object every time
        assert mdp.transition_rewards.shape == matrix.data.shape
    np.testing.assert_array_equal(sparse.transitions, dense.transitions)
    support = dense.transitions > 0  # R(s, a, s') off the support is never paid; a sparse world stores 0 there
    np.testing.assert_array_equal(sparse.rewards[support], dense.rewards[support])
    if name in GRIDS:  # the grids pay nothing off the support in the dense form too
        np.testing.assert_array_equal(sparse.rewards, dense.rewards)
    np.testing.assert_allclose(sparse.expected_rewards, dense.expected_rewards, rtol=1e-15, atol=1e-15)
    assert (sparse.transition_matrix != dense.transition_matrix).nnz == 0
    np.testing.assert_array_equal(sparse.transition_rewards, dense.transition_rewards)
    np.testing.assert_array_equal(sparse.initial, dense.initial)
    np.testing.assert_array_equal(sparse.terminal, dense.terminal)
    assert (sparse.n_states, sparse.n_actions, sparse.gamma) == (dense.n_states, dense.n_actions, dense.gamma)
    assert sparse.state_names == dense.state_names and sparse.action_names == dense.action_names
    assert sparse.is_deterministic == dense.is_deterministic
    assert repr(sparse) == repr(dense)
    for policy in policies_for(dense):
        for mdp in (dense, sparse):
            np.testing.assert_allclose(mdp.policy_matrix(policy).toarray(), ref_policy_matrix(dense, policy),
                                       rtol=1e-14, atol=1e-15)
            np.testing.assert_allclose(mdp.policy_rewards(policy), (policy * dense.expected_rewards).sum(1),
                                       rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("name, dense, sparse", PAIRS, ids=IDS)
def test_with_gamma_and_with_initial_keep_the_sparse_form(name, dense, sparse):
    start = int(np.flatnonzero(~dense.terminal)[0])
    for changed_dense, changed_sparse in (
        (dense.with_gamma(0.5), sparse.with_gamma(0.5)),
        (dense.with_initial(start), sparse.with_initial(start)),
    ):
        assert changed_sparse.is_sparse and not changed_dense.is_sparse
        assert changed_sparse.transition_matrix is sparse.transition_matrix  # dynamics shared, not copied
        assert changed_sparse.gamma == changed_dense.gamma
        np.testing.assert_array_equal(changed_sparse.initial, changed_dense.initial)
        policy = random_policy(dense)
        assert expected_return(changed_sparse, policy, 7) == pytest.approx(expected_return(changed_dense, policy, 7),
                                                                           **TIGHT)


def test_a_grid_builds_its_sparse_form_without_dense_arrays_and_caches_it():
    world = open_grid_world(100, slip=0.2, gamma=0.99)
    mdp = world.to_mdp()
    assert world.to_mdp() is mdp
    assert mdp.is_sparse and mdp.n_states == 10_000
    assert mdp.transition_matrix.nnz <= 3 * 4 * 10_000
    np.testing.assert_allclose(mdp.transition_matrix.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    for name in ("transitions", "rewards"):
        with pytest.raises(ValueError, match=r"400,000,000 entries .*use mdp.transition_matrix"):
            getattr(mdp, name)


def test_the_dense_arrays_of_a_sparse_world_are_built_once_and_read_only():
    mdp = figure1_world(slip=0.2).to_mdp()
    assert mdp.transitions is mdp.transitions and mdp.rewards is mdp.rewards
    with pytest.raises(ValueError):
        mdp.transitions[0, 0, 0] = 0.5
    with pytest.raises(ValueError):
        mdp.transition_matrix.data[0] = 0.5
    with pytest.raises(AttributeError, match="immutable"):
        mdp.gamma = 0.5


def test_without_transition_rewards_the_reward_does_not_depend_on_the_next_state():
    dense = random_mdp(seed=4, gamma=0.8)
    sparse = sparse_copy(dense, with_rewards=False)
    np.testing.assert_array_equal(sparse.expected_rewards, dense.expected_rewards)
    broadcast = np.broadcast_to(dense.expected_rewards[:, :, None], dense.rewards.shape)
    np.testing.assert_array_equal(sparse.rewards, broadcast)
    policy = random_policy(dense)
    np.testing.assert_allclose(policy_evaluation(sparse, policy), policy_evaluation(dense, policy), rtol=1e-13)


def test_from_sparse_accepts_any_sparse_format_and_unsorted_entries_with_their_rewards():
    dense = random_mdp(seed=5, gamma=0.9)
    n, a = dense.n_states, dense.n_actions
    flat_p, flat_r = dense.transitions.reshape(n * a, n), dense.rewards.reshape(n * a, n)
    rows, cols = np.nonzero(flat_p)
    order = np.random.default_rng(0).permutation(len(rows))  # shuffled COO entries, rewards shuffled alike
    rows, cols = rows[order], cols[order]
    coo = sp.coo_array((flat_p[rows, cols], (rows, cols)), shape=(n * a, n))
    for matrix in (coo, sp.csc_array(coo)):
        rewards = flat_r[sp.coo_array(matrix).row, sp.coo_array(matrix).col]
        sparse = TabularMDP.from_sparse(matrix, None, dense.gamma, dense.initial, dense.terminal,
                                        transition_rewards=rewards)
        np.testing.assert_array_equal(sparse.transitions, dense.transitions)
        support = dense.transitions > 0
        np.testing.assert_array_equal(sparse.rewards[support], dense.rewards[support])
        np.testing.assert_array_equal(sparse.rewards[~support], 0.0)


def sparse_args(**changes):
    """Arguments of a valid two-state, one-action from_sparse call, with ``changes``."""
    args = dict(
        transition_matrix=sp.csr_array(np.array([[0.5, 0.5], [0.0, 1.0]])),
        rewards_sa=np.array([[-1.0], [0.0]]),
        gamma=1.0,
        initial=np.array([1.0, 0.0]),
        terminal=np.array([False, True]),
    )
    args.update(changes)
    return args


@pytest.mark.parametrize("changes, error, match", [
    (dict(transition_matrix=np.eye(2)), TypeError, "scipy.sparse matrix"),
    (dict(transition_matrix=sp.csr_array(np.ones((3, 2)) / 2)), ValueError, r"shape \(S\*A, S\) with S = .* 2"),
    (dict(transition_matrix=sp.csr_array(np.array([[0.5, 0.4], [0.0, 1.0]]))), ValueError,
     r"must sum to 1 .* state s0 \(index 0\), action a0 \(index 0\) sums to 0.9"),
    (dict(transition_matrix=sp.csr_array(np.array([[1.5, -0.5], [0.0, 1.0]]))), ValueError,
     r"non-negative, but P\(s1 \| s0, a0\) = transition_matrix\[0, 1\] = -0.5"),
    (dict(transition_matrix=sp.csr_array(np.array([[0.5, 0.5], [0.5, 0.5]]))), ValueError,
     r"terminal state s1 \(index 1\) .* stays with probability 0.5 and moves to s0"),
    (dict(rewards_sa=np.array([[-1.0], [2.0]])), ValueError, "terminal state must pay zero reward .* s1 .* 2.0"),
    (dict(rewards_sa=np.array([-1.0, 0.0])), ValueError, r"rewards_sa must have shape \(S, A\) = \(2, 1\)"),
    (dict(rewards_sa=np.array([[np.nan], [0.0]])), ValueError, "rewards_sa must be finite"),
    (dict(rewards_sa=None), ValueError, "give rewards_sa"),
    (dict(transition_rewards=np.array([-1.0, -1.0])), ValueError, r"one entry per stored entry .*\(3\)"),
    (dict(transition_rewards=np.array([-1.0, -3.0, 0.0])), ValueError,
     r"rewards_sa must equal .* state s0, action a0 it is -1.0 against -2.0"),
    (dict(initial=np.array([0.5, 0.4])), ValueError, "initial must sum to 1"),
    (dict(initial=np.array([1.0, 0.0, 0.0])), ValueError, r"initial must have shape \(S,\) = \(2,\)"),
    (dict(state_names=("only one",)), ValueError, "state_names must have 2 entries"),
    (dict(gamma=1.5), ValueError, "gamma"),
])
def test_from_sparse_rejects_a_broken_rule_naming_it(changes, error, match):
    with pytest.raises(error, match=match):
        TabularMDP.from_sparse(**sparse_args(**changes))


def test_from_sparse_merges_duplicates_but_not_when_rewards_are_aligned():
    matrix = sp.coo_array((np.array([0.25, 0.25, 0.5, 1.0]), (np.array([0, 0, 0, 1]), np.array([0, 0, 1, 1]))),
                          shape=(2, 2))
    mdp = TabularMDP.from_sparse(**sparse_args(transition_matrix=matrix))
    np.testing.assert_array_equal(mdp.transitions[:, 0], [[0.5, 0.5], [0.0, 1.0]])
    with pytest.raises(ValueError, match="duplicate entries"):
        TabularMDP.from_sparse(**sparse_args(transition_matrix=matrix, rewards_sa=None,
                                             transition_rewards=np.array([-1.0, -1.0, -1.0, 0.0])))


# ------------------------------------------------------------------ values
@pytest.mark.parametrize("name, dense, sparse", PAIRS, ids=IDS)
def test_policy_evaluation_is_the_same_on_both_forms_and_the_dense_reference(name, dense, sparse):
    for policy in policies_for(dense):
        for horizon in (0, 1, 5, 30):
            expected = ref_values(dense, policy, horizon)
            for mdp in (dense, sparse):
                np.testing.assert_allclose(policy_evaluation(mdp, policy, horizon), expected, rtol=1e-12, atol=1e-12)
        every = policy_evaluation(sparse, policy, 6, every_step=True)
        np.testing.assert_allclose(every, policy_evaluation(dense, policy, 6, every_step=True), rtol=1e-12, atol=1e-12)
        expected = ref_values(dense, policy)
        for mdp in (dense, sparse):
            np.testing.assert_allclose(policy_evaluation(mdp, policy), expected, rtol=1e-12, atol=1e-12)
            index = solvable_states(mdp, policy)
            np.testing.assert_array_equal(index, solvable_states(dense, policy))
            np.testing.assert_allclose(policy_evaluation(mdp, policy, states=index)[index], expected[index],
                                       rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name, dense, sparse", PAIRS, ids=IDS)
def test_backups_and_action_values_are_the_same_on_both_forms(name, dense, sparse):
    policy = random_policy(dense)
    values = np.random.default_rng(0).normal(size=dense.n_states)
    expected_q = ref_q(dense, values)
    for mdp in (dense, sparse):
        np.testing.assert_allclose(q_from_v(mdp, values), expected_q, rtol=1e-12, atol=1e-12)
        for s in range(dense.n_states):
            for a in range(dense.n_actions):
                assert bellman_backup(mdp, values, s, a) == pytest.approx(expected_q[s, a], **TIGHT)
        np.testing.assert_allclose(action_values(mdp, policy), ref_q(dense, ref_values(dense, policy)),
                                   rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(action_values(mdp, policy, 4), ref_q(dense, ref_values(dense, policy, 3)),
                                   rtol=1e-12, atol=1e-12)
    sweeps_dense = iterative_policy_evaluation(dense, policy, max_sweeps=25)
    sweeps_sparse = iterative_policy_evaluation(sparse, policy, max_sweeps=25)
    np.testing.assert_allclose(sweeps_sparse.history, sweeps_dense.history, rtol=1e-12, atol=1e-12)


def test_the_sparse_lu_solve_agrees_with_the_dense_solve(monkeypatch):
    """Above DENSE_SOLVE_LIMIT unknowns the solve is a sparse LU; force it on small worlds and compare."""
    for _, dense, sparse in PAIRS:
        policy = random_policy(dense, seed=3)
        dense_answer = policy_evaluation(sparse, policy)
        with monkeypatch.context() as patch:
            patch.setattr(values_module, "DENSE_SOLVE_LIMIT", 0)
            patch.setattr(values_module, "DENSE_SOLVE_FILL", 1.0)
            np.testing.assert_allclose(policy_evaluation(sparse, policy), dense_answer, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(expected_visits(sparse, policy), expected_visits(dense, policy),
                                       rtol=1e-11, atol=1e-12)
    matrix = sp.csr_array(np.array([[0.5, 0.25, 0.0], [0.0, 0.25, 0.5], [0.5, 0.0, 0.25]]))
    rhs = np.array([1.0, 2.0, 3.0])
    for transpose in (False, True):
        expected = solve_policy_system(matrix.toarray(), rhs, np.array([0, 2]), 0.9, transpose)
        with monkeypatch.context() as patch:
            patch.setattr(values_module, "DENSE_SOLVE_LIMIT", 0)
            patch.setattr(values_module, "DENSE_SOLVE_FILL", 1.0)
            np.testing.assert_allclose(solve_policy_system(matrix, rhs, np.array([0, 2]), 0.9, transpose), expected,
                                       rtol=1e-14)
        np.testing.assert_allclose(solve_policy_system(matrix, rhs, np.array([0, 2]), 0.9, transpose), expected,
                                   rtol=1e-14)


def test_on_a_50x50_grid_the_sparse_solve_is_the_limit_of_the_horizon_programme():
    """gamma = 0.9, rewards bounded by 10: |V - V_H| <= 0.9^H * 10 / 0.1 < 1e-12 at H = 320."""
    mdp = open_grid_world(50, slip=0.2, gamma=0.9).to_mdp()
    policy = random_policy(mdp, seed=7)
    exact = policy_evaluation(mdp, policy)
    np.testing.assert_allclose(policy_evaluation(mdp, policy, 320), exact, rtol=0, atol=1e-11)
    # the Bellman equation holds at every state: V = r_pi + gamma P_pi V (terminal rows zero)
    live = ~mdp.terminal
    residual = mdp.policy_rewards(policy) + mdp.gamma * (mdp.policy_matrix(policy) @ exact) - exact
    assert np.abs(residual[live]).max() < 1e-11


@pytest.mark.parametrize("name, dense, sparse", PAIRS, ids=IDS)
def test_termination_checks_give_the_same_answer_and_message(name, dense, sparse):
    # A deterministic policy that loops (action 0 everywhere) on some worlds, the random policy on all.
    for policy in (deterministic_policy(dense, np.zeros(dense.n_states, dtype=int)), random_policy(dense)):
        np.testing.assert_array_equal(non_terminating_states(sparse, policy), non_terminating_states(dense, policy))
        np.testing.assert_array_equal(reachable_states(sparse, policy), reachable_states(dense, policy))
        np.testing.assert_array_equal(reachable_states(sparse, policy, [0]), reachable_states(dense, policy, [0]))
        messages = []
        for mdp in (dense, sparse):
            try:
                check_terminates(mdp, policy, "this check")
                messages.append(None)
            except ValueError as error:
                messages.append(str(error))
        assert messages[0] == messages[1]


def reference_non_terminating(mdp, policy):
    """The pre-sparse fixed-point iteration on the dense step matrix."""
    step = np.einsum("sa,sak->sk", policy > 0, mdp.transitions > 0) > 0
    step[mdp.terminal] = False
    can_finish = mdp.terminal.copy()
    while True:
        new = can_finish | (step & can_finish[None, :]).any(axis=1)
        if (new == can_finish).all():
            break
        can_finish = new
    doomed = ~can_finish
    while True:
        new = doomed | (step & doomed[None, :]).any(axis=1)
        if (new == doomed).all():
            break
        doomed = new
    return doomed & ~mdp.terminal


def test_non_terminating_states_match_the_dense_fixed_point_on_looping_policies():
    world = maze_world()
    mdp = world.to_mdp()
    rng = np.random.default_rng(0)
    for _ in range(20):
        policy = deterministic_policy(mdp, rng.integers(0, 4, size=mdp.n_states))
        expected = reference_non_terminating(dense_grid_mdp(world), policy)
        np.testing.assert_array_equal(non_terminating_states(mdp, policy), expected)
        for s in np.flatnonzero(expected)[:2]:
            assert describe_loop(mdp, policy, int(s)) == describe_loop(dense_grid_mdp(world), policy, int(s))


# ------------------------------------------------------------------ the objective
@pytest.mark.parametrize("name, dense, sparse", PAIRS, ids=IDS)
def test_j_and_the_surrogate_are_the_same_on_both_forms_and_the_dense_reference(name, dense, sparse):
    for policy in policies_for(dense):
        for horizon in (0, 3, 12):
            expected_j = float(dense.initial @ ref_values(dense, policy, horizon))
            for mdp in (dense, sparse):
                assert expected_return(mdp, policy, horizon) == pytest.approx(expected_j, **TIGHT)
                for gamma_t in (False, True):
                    expected = ref_surrogate(dense, policy, horizon, gamma_t)
                    assert surrogate_objective(mdp, policy, horizon, gamma_t) == pytest.approx(expected, **TIGHT)
        expected_j = float(dense.initial @ ref_values(dense, policy))
        assert expected_return(sparse, policy) == pytest.approx(expected_j, rel=1e-11, abs=1e-11)
        for gamma_t in (False, True):
            assert surrogate_objective(sparse, policy, gamma_t=gamma_t) == pytest.approx(
                surrogate_objective(dense, policy, gamma_t=gamma_t), rel=1e-11, abs=1e-11)
        log_policy = np.log(random_policy(dense, seed=9))
        for horizon in (4, None):
            assert fixed_sample_surrogate(sparse, policy, log_policy, horizon) == pytest.approx(
                fixed_sample_surrogate(dense, policy, log_policy, horizon), rel=1e-11, abs=1e-11)


@pytest.mark.parametrize("name, dense, sparse", PAIRS[:3] + PAIRS[-2:], ids=IDS[:3] + IDS[-2:])
def test_enumeration_is_the_same_on_both_forms(name, dense, sparse):
    policy = random_policy(dense)
    horizon = 3
    listed_dense = list(enumerate_trajectories(dense, policy, horizon))
    listed_sparse = list(enumerate_trajectories(sparse, policy, horizon))
    assert [t for t, _ in listed_sparse] == [t for t, _ in listed_dense]
    np.testing.assert_array_equal([p for _, p in listed_sparse], [p for _, p in listed_dense])
    assert count_trajectories(sparse, policy, 6) == count_trajectories(dense, policy, 6)
    assert count_trajectories(sparse, None, 6) == count_trajectories(dense, None, 6)
    for trajectory, probability in listed_dense[:20]:
        assert trajectory_probability(sparse, policy, trajectory) == probability
        check_trajectory(sparse, trajectory)
    assert expected_return_by_enumeration(sparse, policy, horizon) == pytest.approx(
        expected_return(sparse, policy, horizon), **TIGHT)
    assert surrogate_objective_by_enumeration(sparse, policy, horizon) == pytest.approx(
        surrogate_objective(sparse, policy, horizon), rel=1e-11, abs=1e-11)


def test_check_trajectory_reads_the_sparse_rows():
    mdp = figure1_world().to_mdp()
    with pytest.raises(ValueError, match="has probability 0"):
        check_trajectory(mdp, Trajectory((0, 5), (0,), (-1.0,)))
    with pytest.raises(ValueError, match=r"is -1.0, the trajectory says 3.0"):
        check_trajectory(mdp, Trajectory((0, 1), (0,), (3.0,)))
    assert trajectory_probability(mdp, softmax_policy(np.zeros((16, 4))), Trajectory((0, 5), (0,), (-1.0,))) == 0.0


# ------------------------------------------------------------------ occupancy
@pytest.mark.parametrize("name, dense, sparse", PAIRS, ids=IDS)
def test_occupancy_and_the_variance_of_g0_are_the_same_on_both_forms(name, dense, sparse):
    policy = random_policy(dense)
    live = ~dense.terminal
    transition_pi = ref_policy_matrix(dense, policy) * live[:, None]
    for horizon in (0, 5):
        occupancy, visits = dense.initial * live, np.zeros(dense.n_states)
        for _ in range(horizon):
            visits += occupancy
            occupancy = (occupancy @ transition_pi) * live
        for mdp in (dense, sparse):
            np.testing.assert_allclose(expected_visits(mdp, policy, horizon), visits, rtol=1e-12, atol=1e-12)
    for horizon in (5, None):
        np.testing.assert_allclose(expected_visits(sparse, policy, horizon), expected_visits(dense, policy, horizon),
                                   rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(final_state_distribution(sparse, policy, horizon),
                                   final_state_distribution(dense, policy, horizon), rtol=1e-11, atol=1e-12)
        # The final states' probabilities sum to 1 up to the solve's roundoff.  The sum's error is the sum of
        # the residual of eta^T (I - P_pi) = rho_0^T, and a backward-stable LU solve leaves a residual of at most
        # about n eps |eta|^T (I + |P_pi|) (partial pivoting on these diagonally dominant M-matrices grows the
        # entries by at most 2), i.e. 4 n eps (1 + E[T]) with E[T] the expected episode length: 1e-12 fixed
        # failed on the maze (E[T] = 327,457 steps under this random policy: 1.7e-12 off, where the bound is 1.2e-8).
        length = expected_visits(sparse, policy, horizon).sum()
        bound = 4 * sparse.n_states * np.finfo(float).eps * (1.0 + length)
        assert final_state_distribution(sparse, policy, horizon).sum() == pytest.approx(1.0, abs=bound)
        assert return_variance(sparse, policy, horizon) == pytest.approx(return_variance(dense, policy, horizon),
                                                                         rel=1e-10, abs=1e-10)


def test_the_variance_of_g0_matches_enumeration_on_a_slippery_sparse_world():
    mdp = figure1_world(slip=0.2, gamma=0.9).to_mdp()
    policy = random_policy(mdp, seed=4)
    pairs_ = list(enumerate_trajectories(mdp, policy, 3))
    returns = np.array([t.total_return(mdp.gamma) for t, _ in pairs_])
    weights = np.array([p for _, p in pairs_])
    mean = weights @ returns
    assert return_variance(mdp, policy, 3) == pytest.approx(weights @ (returns - mean) ** 2, rel=1e-10, abs=1e-12)


# ------------------------------------------------------------------ gradients (torch)
@pytest.mark.parametrize("name, dense, sparse", PAIRS[:4], ids=IDS[:4])
def test_gradients_are_the_same_on_both_forms_and_with_torch_sparse_operators(name, dense, sparse, monkeypatch):
    logits = random_logits(dense, seed=2)
    for horizon in (6, None):
        grad_j = expected_return_gradient(dense, logits, horizon)
        grad_s = surrogate_gradient_fixed_sampling(dense, logits, horizon)
        torch.testing.assert_close(expected_return_gradient(sparse, logits, horizon), grad_j, rtol=1e-11, atol=1e-12)
        torch.testing.assert_close(surrogate_gradient_fixed_sampling(sparse, logits, horizon), grad_s,
                                   rtol=1e-11, atol=1e-12)
        # With a horizon the policy gradient theorem holds: the gamma^t fixed-sample gradient is grad J.
        torch.testing.assert_close(grad_s, grad_j, rtol=1e-9, atol=1e-10)
    # The torch path of a world too big for dense arrays uses sparse COO tensors: force it here and compare.
    with monkeypatch.context() as patch:
        patch.setattr(operators_module, "DENSE_ENTRY_LIMIT", 0)
        for horizon in (1, 6):
            torch.testing.assert_close(expected_return_gradient(sparse, logits, horizon),
                                       expected_return_gradient(dense, logits, horizon), rtol=1e-11, atol=1e-12)
            torch.testing.assert_close(surrogate_gradient_fixed_sampling(sparse, logits, horizon),
                                       surrogate_gradient_fixed_sampling(dense, logits, horizon),
                                       rtol=1e-11, atol=1e-12)
    policy = torch.softmax(torch.as_tensor(logits), dim=1)
    assert float(surrogate_objective(sparse, policy, 6)) == pytest.approx(
        surrogate_objective(dense, policy.numpy(), 6), **TIGHT)


def test_a_torch_gradient_on_a_grid_too_big_for_dense_arrays():
    """50x50 (2.5e7 dense entries > DENSE_ENTRY_LIMIT): the horizon DP runs on sparse torch tensors."""
    mdp = open_grid_world(50, slip=0.2, gamma=0.95).to_mdp()
    assert mdp.n_states * mdp.n_actions * mdp.n_states > mdp_module.DENSE_ENTRY_LIMIT
    logits = random_logits(mdp, seed=3)
    gradient = expected_return_gradient(mdp, logits, 20)
    # Against a central finite difference of the numpy J in two coordinates.
    for s, a in ((0, 0), (1, 2)):
        step = np.zeros_like(logits)
        step[s, a] = 1e-5
        difference = (expected_return(mdp, softmax_policy(logits + step), 20)
                      - expected_return(mdp, softmax_policy(logits - step), 20)) / 2e-5
        assert float(gradient[s, a]) == pytest.approx(difference, rel=1e-5, abs=1e-8)
    fixed = surrogate_gradient_fixed_sampling(mdp, logits, 20)
    torch.testing.assert_close(fixed, gradient, rtol=1e-8, atol=1e-10)


def test_a_sparse_mdp_survives_pickle_and_deepcopy():
    mdp = figure1_world(slip=0.2).to_mdp()
    policy = random_policy(mdp)
    for clone in (pickle.loads(pickle.dumps(mdp)), copy.deepcopy(mdp)):
        assert clone.is_sparse
        assert (clone.transition_matrix != mdp.transition_matrix).nnz == 0
        assert expected_return(clone, policy, 6) == expected_return(mdp, policy, 6)
        with pytest.raises(AttributeError, match="immutable"):
            clone.gamma = 0.5


@pytest.mark.parametrize("name, dense, sparse", PAIRS, ids=IDS)
def test_sampling_is_the_same_on_both_forms_draw_for_draw(name, dense, sparse):
    policy = random_policy(dense, seed=5)
    for seed in range(3):
        a = rollout_batch(dense, policy, 200, seed=seed, horizon=12)
        b = rollout_batch(sparse, policy, 200, seed=seed, horizon=12)
        for field in ("states", "actions", "rewards", "mask", "terminated", "lengths"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert sample_trajectory(dense, policy, seed, horizon=12) == sample_trajectory(sparse, policy, seed, horizon=12)
