r"""The fourteen graded exercises: functions, checks, points, hints and known mistakes.

Each check tests one rule, so that a failed check points at one mistake:
the "discounted" check of an exercise is the only one (besides hidden ones)
whose inputs have :math:`\gamma < 1`, the "slippery" check the only one with
slip, and so on.  Checks marked ``hidden=True`` are counted but their names,
inputs and hints are not shown to students.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from ..policies import softmax as library_softmax
from ..returns import discounted_returns as library_discounted_returns
from ..trajectories import Trajectory, trajectory_probability as library_trajectory_probability
from ..values import bellman_backup as library_bellman_backup
from ..values import q_from_v as library_q_from_v
from ..values import v_from_q as library_v_from_q
from ..values import value_iteration as library_value_iteration
from . import reference as ref
from .cases import build_world, lit, policy_code, policy_from_weights, preamble, world_code, world_imports
from .outputs import Cell, Index, Matrix, Number, Pair, Vector
from .spec import CHAPTERS, Check, Exercise, FunctionSpec, Mistake
from .strategies import (
    DISCOUNTS,
    distributions,
    grid_specs,
    log_probabilities,
    policy_weights,
    small_ints,
    tabular_specs,
    trajectories_in,
    worlds_with_policy,
)

ARROWS = ("→ (right)", "↑ (up)", "← (left)", "↓ (down)")


# ------------------------------------------------------------------ ex01
def _cell_build(case):
    return (tuple(case["cell"]), case["action"], case["width"], case["height"]), {}


def _cell_code(case):
    return [f"next_cell({lit(tuple(case['cell']))}, {case['action']}, {case['width']}, {case['height']})"
            f"  # action {ARROWS[case['action']]} on a {case['width']} x {case['height']} grid"]


NEXT_CELL = FunctionSpec(
    name="next_cell",
    signature="next_cell(cell, action, width, height)",
    build=_cell_build,
    code=_cell_code,
    reference=ref.next_cell,
    output=Cell(name="the next cell"),
    mistakes=(
        Mistake("wraps_around", "moves wrap around the border (x = width - 1 moving right lands on x = 0); "
                "a move off the grid is a bump: the agent stays where it is", ref.next_cell_wrapping),
        Mistake("y_down", "y grows downward (screen coordinates): ↑ (action 1) must increase y, (0, 0) is the bottom-left cell",
                ref.next_cell_y_down),
        Mistake("swapped_axes", "x and y are swapped: → and ← change x, ↑ and ↓ change y", ref.next_cell_swapped_axes),
        Mistake("border_off_by_one", "the border test is off by one (x <= width instead of x < width): cells run from 0 to width - 1",
                ref.next_cell_off_by_one_border),
        Mistake("no_bump", "the border is ignored: the move leaves the grid; a move off the grid must leave the cell unchanged",
                ref.next_cell_no_bump),
    ),
)


@st.composite
def _interior_moves(draw):
    width, height = draw(st.integers(3, 6)), draw(st.integers(3, 6))
    cell = [draw(st.integers(1, width - 2)), draw(st.integers(1, height - 2))]
    return {"cell": cell, "action": draw(st.integers(0, 3)), "width": width, "height": height}


@st.composite
def _border_moves(draw):
    width, height = draw(st.integers(1, 5)), draw(st.integers(1, 5))
    action = draw(st.integers(0, 3))
    x, y = draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1))
    x = {0: width - 1, 2: 0}.get(action, x)
    y = {1: height - 1, 3: 0}.get(action, y)
    return {"cell": [x, y], "action": action, "width": width, "height": height}


@st.composite
def _thin_grids(draw):
    if draw(st.booleans()):
        width, height = 1, draw(st.integers(1, 4))
    else:
        width, height = draw(st.integers(1, 4)), draw(st.integers(1, 2))
    return {"cell": [draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1))],
            "action": draw(st.integers(0, 3)), "width": width, "height": height}


CH = CHAPTERS
EX01 = Exercise(
    1, "grid_step", "grid_step", "One step on the grid", (CH[2],), (NEXT_CELL,),
    (
        Check("notes_moves", "the four moves from (2, 3) listed in the notes", 2, NEXT_CELL,
              "From (2, 3): → gives (3, 3), ↑ gives (2, 4), ← gives (1, 3), ↓ gives (2, 2). Actions are "
              "0 = →, 1 = ↑, 2 = ←, 3 = ↓ and y grows upward.",
              CH[2], examples=tuple({"cell": [2, 3], "action": a, "width": 5, "height": 5} for a in range(4))),
        Check("interior_moves", "moves between interior cells", 3, NEXT_CELL,
              "A move changes one coordinate by one: → (x+1, y), ↑ (x, y+1), ← (x-1, y), ↓ (x, y-1).",
              CH[2], strategy=_interior_moves()),
        Check("border_bumps", "moves into the border bump (the agent stays)", 3, NEXT_CELL,
              "Cells are (x, y) with 0 <= x < width and 0 <= y < height; a move that would leave the grid "
              "leaves the agent where it is (a bump, which still costs the step).",
              CH[2], strategy=_border_moves()),
        Check("thin_grids", "every cell and move of 1-wide and 1- or 2-high grids", 2, NEXT_CELL,
              "Same rules on very narrow grids.", CH[2], strategy=_thin_grids(), hidden=True),
    ),
)


# ------------------------------------------------------------------ ex02
def _rewards_build(case):
    rewards = np.array(case["rewards"], dtype=float) if case.get("numpy") else list(case["rewards"])
    return (rewards, case["gamma"]), {}


def _rewards_code(case):
    values = lit(case["rewards"])
    line = f"rewards = np.array({values}, dtype=float)" if case.get("numpy") else f"rewards = {values}"
    return (["import numpy as np"] if case.get("numpy") else []) + [line, f"discounted_returns(rewards, {lit(case['gamma'])})"]


RETURNS = FunctionSpec(
    name="discounted_returns",
    signature="discounted_returns(rewards, gamma)",
    build=_rewards_build,
    code=_rewards_code,
    reference=lambda rewards, gamma: library_discounted_returns(list(rewards), gamma),
    output=Vector(name="the returns", element="returns[{0}] (G_{0})", length_rule="one G_t per reward"),
    mistakes=(
        Mistake("forward_returns", "returns accumulated forward: G = r + gamma * G run from t = 0 upward sums what came "
                "*before* t; G_t sums the rewards from t onward, so the loop must run backward (t = T-1 down to 0)",
                ref.returns_forward),
        Mistake("reversed_order", "the returns are in reverse order: returns[0] must be G_0 (after a backward loop, "
                "reverse the list or insert at the front)", ref.returns_reversed),
        Mistake("without_current_reward", "G_t left out r_t (off by one): G_t = r_t + gamma r_{t+1} + ..., it starts "
                "with the reward of step t itself", ref.returns_without_current),
        Mistake("absolute_discount", "the discount was counted from the start of the episode (gamma^k r_k); inside G_t "
                "the power restarts at 0: G_t = sum_k gamma^k r_{t+k}", ref.returns_absolute_discount),
        Mistake("forgotten_gamma", "gamma was forgotten: these are the undiscounted sums; G_t = r_t + gamma G_{t+1}",
                ref.forgotten_gamma_returns),
    ),
)

_RETURNS_HINT = "G_t = r_t + gamma r_{t+1} + gamma^2 r_{t+2} + ... = r_t + gamma G_{t+1}, computed backward from G_T = 0."

EX02 = Exercise(
    2, "returns", "returns", "Discounted returns, computed backward", (CH[3], CH[4]), (RETURNS,),
    (
        Check("notes_example", "the notes' trajectory: rewards -1, -1, -1, +5 give returns 2, 3, 4, 5", 1, RETURNS,
              "With gamma = 1, G_0 = -1 - 1 - 1 + 5 = 2, G_1 = 3, G_2 = 4, G_3 = 5.", CH[3],
              examples=({"rewards": [-1.0, -1.0, -1.0, 5.0], "gamma": 1.0},)),
        Check("undiscounted", "undiscounted returns (gamma = 1) of random reward lists", 3, RETURNS,
              "With gamma = 1, G_t = r_t + r_{t+1} + ... + r_{T-1}: the rewards from t onward.", CH[3],
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(), min_size=2, max_size=6),
                                              "gamma": st.just(1.0)})),
        Check("discounted", "discounted returns (gamma < 1)", 3, RETURNS, _RETURNS_HINT, CH[4],
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(), min_size=1, max_size=6),
                                              "gamma": st.sampled_from(DISCOUNTS)})),
        Check("edge_cases", "no rewards, one reward, gamma = 0", 1, RETURNS,
              "No rewards give no returns ([]); one reward r_0 gives [r_0]; with gamma = 0 each G_t is r_t.", CH[4],
              examples=({"rewards": [], "gamma": 0.9}, {"rewards": [3.0], "gamma": 0.9},
                        {"rewards": [1.0, 2.0, 3.0], "gamma": 0.0})),
        Check("numpy_input", "rewards given as a numpy array", 2, RETURNS,
              "rewards may be a list or a numpy array.", CH[3], hidden=True,
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(), min_size=0, max_size=6),
                                              "gamma": st.just(1.0), "numpy": st.just(True)})),
    ),
)


# ------------------------------------------------------------------ ex03
def _trajectory(case):
    mdp = build_world(case["world"])
    states, actions = case["states"], case["actions"]
    rewards = [float(mdp.rewards[states[t], actions[t], states[t + 1]]) for t in range(len(actions))]
    return Trajectory(tuple(states), tuple(actions), tuple(rewards), terminated=bool(mdp.terminal[states[-1]]))


def _trajectory_build(case):
    return (build_world(case["world"]), policy_from_weights(case["policy"]), _trajectory(case)), {}


def _trajectory_code(case):
    t = _trajectory(case)
    return (preamble(world_imports(case["world"]) | {"Trajectory"}) + world_code(case["world"]) + policy_code(case["policy"])
            + [f"trajectory = Trajectory(states={lit(t.states)}, actions={lit(t.actions)}, rewards={lit(t.rewards)})",
               "trajectory_probability(mdp, policy, trajectory)"])


TRAJECTORY_PROBABILITY = FunctionSpec(
    name="trajectory_probability",
    signature="trajectory_probability(mdp, policy, trajectory)",
    build=_trajectory_build,
    code=_trajectory_code,
    reference=library_trajectory_probability,
    output=Number(name="P(tau)", rtol=1e-7, atol=1e-12),
    mistakes=(
        Mistake("missing_slip_branch", "the factor P(s_{t+1} | s_t, a_t) is missing (the slip branch is ignored): in a "
                "slippery world the move itself is random, and every step multiplies by pi(a_t|s_t) * P(s_{t+1}|s_t,a_t)",
                ref.probability_without_transitions),
        Mistake("missing_start_probability", "rho_0(s_0) is missing: the product starts with the probability that the "
                "episode starts in s_0", ref.probability_without_start),
        Mistake("skipped_last_step", "the last step is missing (off by one): there is one factor per action, "
                "t = 0, ..., T-1", ref.probability_skipping_last_step),
        Mistake("log_probability", "this is log P(tau); the task asks for P(tau) itself", ref.probability_as_log),
    ),
)

_P_TAU = "P(tau) = rho_0(s_0) * prod_{t=0}^{T-1} pi(a_t | s_t) * P(s_{t+1} | s_t, a_t)."

_NOTES_POLICY = [[0.25, 0.25, 0.25, 0.25] for _ in range(16)]
_NOTES_POLICY[0] = [0.4, 0.2, 0.2, 0.2]     # pi(→ | (0,0)) = 0.4
_NOTES_POLICY[1] = [0.2, 0.3, 0.25, 0.25]   # pi(↑ | (1,0)) = 0.3
_NOTES_POLICY[5] = [0.5, 0.2, 0.2, 0.1]     # pi(→ | (1,1)) = 0.5
_NOTES_POLICY[6] = [0.7, 0.1, 0.1, 0.1]     # pi(→ | (2,1)) = 0.7
_NOTES_PATH = {"states": [0, 1, 5, 6, 7], "actions": [0, 1, 0, 0]}


@st.composite
def _deterministic_tabular(draw, gammas=(1.0,)):
    """A random MDP whose moves are deterministic but whose start is random."""
    spec = draw(tabular_specs(gammas=gammas))
    n = len(spec["terminal"])
    for s, rows in enumerate(spec["transitions"]):
        for a, row in enumerate(rows):
            if not spec["terminal"][s]:
                target = draw(st.integers(0, n - 1))
                rows[a] = [1 if k == target else 0 for k in range(n)]
    return spec


EX03 = Exercise(
    3, "trajectory_probability", "trajectory_probability", "The probability of a trajectory", (CH[10],),
    (TRAJECTORY_PROBABILITY,),
    (
        Check("notes_path", "the notes' path →↑→→ on the Figure 1 world", 2, TRAJECTORY_PROBABILITY,
              "In a deterministic world with a fixed start, P(tau) is the product of pi(a_t | s_t) along the path: "
              "0.4 * 0.3 * 0.5 * 0.7 = 0.042.", CH[10],
              examples=({"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0}, "policy": _NOTES_POLICY, **_NOTES_PATH},
                        {"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0},
                         "policy": [[1, 1, 1, 1]] * 16, **_NOTES_PATH})),
        Check("deterministic_worlds", "random trajectories of deterministic grid worlds", 3, TRAJECTORY_PROBABILITY,
              _P_TAU, CH[10], strategy=trajectories_in(grid_specs())),
        Check("slippery_worlds", "random trajectories of slippery grid worlds (P(s'|s,a) < 1)", 3, TRAJECTORY_PROBABILITY,
              _P_TAU + " With slip, P(s_{t+1} | s_t, a_t) is not 1.", CH[10], strategy=trajectories_in(grid_specs(slip=True))),
        Check("start_distribution", "MDPs with a random start distribution rho_0", 1, TRAJECTORY_PROBABILITY,
              _P_TAU + " The first factor is rho_0(s_0).", CH[10], strategy=trajectories_in(_deterministic_tabular())),
        Check("impossible_trajectories", "trajectories with a step of probability 0", 1, TRAJECTORY_PROBABILITY,
              "An impossible step or start makes P(tau) = 0.", CH[10], hidden=True,
              strategy=trajectories_in(grid_specs(slip=True), possible=False)),
    ),
)


# ------------------------------------------------------------------ ex04
@st.composite
def _backup_cases(draw, worlds):
    spec = draw(worlds)
    mdp = build_world(spec)
    values = [0.0 if mdp.terminal[s] else draw(small_ints(-3, 5)) for s in range(mdp.n_states)]
    live = [s for s in range(mdp.n_states) if not mdp.terminal[s]] or [0]
    return {"world": spec, "values": values, "state": draw(st.sampled_from(live)),
            "action": draw(st.integers(0, mdp.n_actions - 1))}


def _backup_build(case):
    return (build_world(case["world"]), np.array(case["values"], dtype=float), case["state"], case["action"]), {}


def _backup_code(case):
    return (preamble(world_imports(case["world"])) + world_code(case["world"])
            + [f"values = np.array({lit(case['values'])})",
               f"bellman_backup(mdp, values, state={case['state']}, action={case['action']})"])


BELLMAN_BACKUP = FunctionSpec(
    name="bellman_backup",
    signature="bellman_backup(mdp, values, state, action)",
    build=_backup_build,
    code=_backup_code,
    reference=library_bellman_backup,
    output=Number(name="the backup"),
    mistakes=(
        Mistake("missing_slip_branch", "only the most likely next state was used (the slip branch is missing): the "
                "expectation sums over every s' weighted by P(s' | s, a)", ref.backup_most_likely),
        Mistake("forgotten_gamma", "gamma was forgotten: the target is R(s, a, s') + gamma V(s')", ref.backup_undiscounted),
        Mistake("reward_of_most_likely", "the expected reward is right but V(s') was taken at the most likely s' only",
                ref.backup_mean_reward),
    ),
)

_BACKUP = "E[r + gamma V(s') | s, a] = sum_{s'} P(s' | s, a) [R(s, a, s') + gamma V(s')]."
#: V* of the Figure 1 world (gamma = 1), by the library's value iteration.
_FIGURE1_VALUES = [float(v) for v in library_value_iteration(build_world({"kind": "figure1", "slip": 0.0, "gamma": 1.0})).values]

EX04 = Exercise(
    4, "bellman_backup", "bellman_backup", "One Bellman backup", (CH[5],), (BELLMAN_BACKUP,),
    (
        Check("notes_80_20", "the notes' 80/20 example: → goes right with 0.8, slips up with 0.2", 2, BELLMAN_BACKUP,
              "0.8 * (-1 + gamma V(s'_1)) + 0.2 * (-1 + gamma V(s'_2)): each outcome weighted by its probability.", CH[5],
              examples=({"world": {"kind": "figure1", "slip": 0.2, "slip_rule": "veer_left", "gamma": 1.0},
                         "values": _FIGURE1_VALUES, "state": 5, "action": 0},
                        {"world": {"kind": "figure1", "slip": 0.2, "slip_rule": "veer_left", "gamma": 1.0},
                         "values": _FIGURE1_VALUES, "state": 10, "action": 1})),
        Check("deterministic", "deterministic grid worlds, gamma = 1", 2, BELLMAN_BACKUP,
              "In a deterministic world the sum has one term: R(s, a, s'_a) + gamma V(s'_a).", CH[5],
              strategy=_backup_cases(grid_specs())),
        Check("slippery", "slippery grid worlds, gamma = 1", 3, BELLMAN_BACKUP, _BACKUP, CH[5],
              strategy=_backup_cases(grid_specs(slip=True))),
        Check("discounted", "deterministic grid worlds, gamma < 1", 2, BELLMAN_BACKUP, _BACKUP, CH[5],
              strategy=_backup_cases(grid_specs(discounted=True))),
        Check("next_state_rewards", "random MDPs whose reward depends on s'", 1, BELLMAN_BACKUP, _BACKUP, CH[5],
              hidden=True, strategy=_backup_cases(tabular_specs(gammas=(1.0, 0.9)))),
    ),
)


# ------------------------------------------------------------------ ex05
def _vi_build(case):
    return (build_world(case["world"]),), {}


def _vi_code(case):
    return preamble(world_imports(case["world"]), numpy=case["world"]["kind"] == "tabular") + world_code(case["world"]) + [
        "value_iteration(mdp)"]


VALUE_ITERATION = FunctionSpec(
    name="value_iteration",
    signature="value_iteration(mdp, tol=1e-10)",
    build=_vi_build,
    code=_vi_code,
    reference=lambda mdp, tol=1e-10: library_value_iteration(mdp).values,
    output=Vector(name="the values", element="values[{0}]", rtol=1e-6, atol=1e-6, length_rule="one V(s) per state"),
    mistakes=(
        Mistake("forgotten_gamma", "gamma was forgotten: V(s) = max_a sum_{s'} P(s'|s,a) [R + gamma V(s')]",
                ref.value_iteration_undiscounted),
        Mistake("mean_over_actions", "the actions were averaged instead of maximised (that evaluates the uniform policy); "
                "value iteration takes max_a", ref.value_iteration_mean_over_actions),
        Mistake("missing_slip_branch", "only the most likely next state was followed (the slip branch is missing)",
                ref.value_iteration_most_likely),
    ),
)

_VI = "Sweep V_{k+1}(s) = max_a sum_{s'} P(s'|s,a) [R(s,a,s') + gamma V_k(s')] from V_0 = 0 until no value moves by more than tol."

EX05 = Exercise(
    5, "value_iteration", "value_iteration", "Value iteration", (CH[4],), (VALUE_ITERATION,),
    (
        Check("figure1", "the Figure 1 world (gamma = 1)", 2, VALUE_ITERATION,
              "On the Figure 1 world V*((0,0)) = 2: three steps of -1, then +5.", CH[4],
              examples=({"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0}},)),
        Check("deterministic", "deterministic grid worlds, gamma = 1", 2, VALUE_ITERATION, _VI, CH[4],
              strategy=st.fixed_dictionaries({"world": grid_specs()})),
        Check("discounted", "deterministic grid worlds, gamma < 1", 2, VALUE_ITERATION, _VI, CH[4],
              strategy=st.fixed_dictionaries({"world": grid_specs(discounted=True)})),
        Check("slippery", "slippery grid worlds, gamma = 1", 2, VALUE_ITERATION, _VI, CH[5],
              strategy=st.fixed_dictionaries({"world": grid_specs(slip=True)})),
        Check("random_mdps", "random MDPs that always terminate", 2, VALUE_ITERATION, _VI, CH[4], hidden=True,
              strategy=st.fixed_dictionaries({"world": tabular_specs(max_states=4, gammas=(1.0, 0.9), acyclic=True)})),
    ),
)


# ------------------------------------------------------------------ ex06
@st.composite
def _q_cases(draw, worlds):
    spec = draw(worlds)
    mdp = build_world(spec)
    return {"world": spec, "values": [0.0 if mdp.terminal[s] else draw(small_ints(-3, 5)) for s in range(mdp.n_states)]}


def _q_build(case):
    return (build_world(case["world"]), np.array(case["values"], dtype=float)), {}


def _q_code(case):
    return (preamble(world_imports(case["world"])) + world_code(case["world"])
            + [f"values = np.array({lit(case['values'])})", "q_from_v(mdp, values)"])


Q_FROM_V = FunctionSpec(
    name="q_from_v",
    signature="q_from_v(mdp, values)",
    build=_q_build,
    code=_q_code,
    reference=library_q_from_v,
    output=Matrix(name="the action values", element="action_values[{}, {}]"),
    mistakes=(
        Mistake("forgotten_gamma", "gamma was forgotten: Q(s, a) = sum_{s'} P(s'|s,a) [R(s,a,s') + gamma V(s')]",
                ref.q_from_v_undiscounted),
        Mistake("missing_reward", "the reward R(s, a, s') is missing from the backup", ref.q_from_v_without_reward),
    ),
)


@st.composite
def _v_cases(draw):
    n_states, n_actions = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    weights = draw(policy_weights(n_states, n_actions))
    q = [[draw(small_ints(-3, 5)) for _ in range(n_actions)] for _ in range(n_states)]
    return {"policy": weights, "action_values": q}


def _v_build(case):
    return (policy_from_weights(case["policy"]), np.array(case["action_values"], dtype=float)), {}


def _v_code(case):
    return (["import numpy as np"] + policy_code(case["policy"])
            + [f"action_values = np.array({lit(case['action_values'])})", "v_from_q(policy, action_values)"])


V_FROM_Q = FunctionSpec(
    name="v_from_q",
    signature="v_from_q(policy, action_values)",
    build=_v_build,
    code=_v_code,
    reference=library_v_from_q,
    output=Vector(name="the values", element="values[{0}]", length_rule="one V(s) per state"),
    mistakes=(
        Mistake("greedy", "this is max_a Q(s, a), the value of the greedy policy; V^pi(s) = sum_a pi(a|s) Q(s, a)",
                ref.v_from_q_greedy),
        Mistake("unweighted_mean", "the actions were averaged with equal weights; weight each Q(s, a) by pi(a|s)",
                ref.v_from_q_unweighted_mean),
    ),
)

_QV = "Q(s, a) = sum_{s'} P(s' | s, a) [R(s, a, s') + gamma V(s')]."

EX06 = Exercise(
    6, "q_and_v", "q_and_v", "Q from V and V from Q", (CH[6],), (Q_FROM_V, V_FROM_Q),
    (
        Check("q_figure1", "Q* of the Figure 1 world from V*", 1, Q_FROM_V,
              "From (0,0), → leads to (1,0) with V* = 3, so Q*((0,0), →) = -1 + 3 = 2.", CH[6],
              examples=({"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0}, "values": _FIGURE1_VALUES},)),
        Check("q_deterministic", "q_from_v on deterministic grid worlds, gamma = 1", 2, Q_FROM_V, _QV, CH[6],
              strategy=_q_cases(grid_specs())),
        Check("q_discounted", "q_from_v with gamma < 1", 2, Q_FROM_V, _QV, CH[6],
              strategy=_q_cases(grid_specs(discounted=True))),
        Check("q_slippery", "q_from_v on slippery grid worlds", 2, Q_FROM_V, _QV, CH[6],
              strategy=_q_cases(grid_specs(slip=True))),
        Check("v_from_q", "v_from_q for random policies", 2, V_FROM_Q,
              "V^pi(s) = sum_a pi(a | s) Q(s, a): the policy's average of Q over actions.", CH[6], strategy=_v_cases()),
        Check("q_random_mdps", "q_from_v on random MDPs with rewards depending on s'", 1, Q_FROM_V, _QV, CH[6],
              hidden=True, strategy=_q_cases(tabular_specs(gammas=(1.0, 0.9)))),
    ),
)


# ------------------------------------------------------------------ ex07
def _logits_build(case):
    logits = list(case["logits"]) if case.get("list") else np.array(case["logits"], dtype=float)
    return (logits,), {}


def _softmax_code(case):
    return ["import numpy as np", f"logits = np.array({lit(case['logits'])})", "softmax(logits)"]


SOFTMAX = FunctionSpec(
    name="softmax",
    signature="softmax(logits)",
    build=_logits_build,
    code=_softmax_code,
    reference=library_softmax,
    output=Vector(name="the probabilities", element="probs[{0}]", length_rule="one probability per logit"),
    mistakes=(
        Mistake("overflow", "exp(z) overflowed: subtract max(z) first; softmax(z) = softmax(z - c) for any constant c",
                ref.softmax_naive),
        Mistake("not_normalised", "the exponentials were not divided by their sum", ref.softmax_without_normalising),
    ),
)


def _sample_build(case):
    return (np.array(case["probs"], dtype=float), case["u"]), {}


def _sample_code(case):
    return ["import numpy as np", f"probs = np.array({lit(case['probs'])})", f"sample_action(probs, u={lit(case['u'])})"]


SAMPLE_ACTION = FunctionSpec(
    name="sample_action",
    signature="sample_action(probs, u)",
    build=_sample_build,
    code=_sample_code,
    reference=ref.sample_action,
    output=Index(name="the action"),
    mistakes=(
        Mistake("inclusive_boundary", "u <= cdf was used; the rule is the first a with u < pi(0) + ... + pi(a) "
                "(strictly), so an action of probability 0 is never chosen", ref.sample_action_inclusive),
        Mistake("off_by_one", "the index is one too large", ref.sample_action_off_by_one),
    ),
)


@st.composite
def _large_logits(draw):
    base = draw(st.lists(small_ints(-3, 3), min_size=1, max_size=4))
    offset = draw(st.sampled_from((800.0, -800.0, 1000.0)))
    return {"logits": [offset + z for z in base]}


def _boundary_u():
    return st.one_of(st.integers(0, 7).map(lambda k: k / 8), st.floats(0.0, 1.0, exclude_max=True))


EX07 = Exercise(
    7, "softmax_policy", "softmax_policy", "Softmax probabilities and sampling an action", (CH[7], CH[8]),
    (SOFTMAX, SAMPLE_ACTION),
    (
        Check("softmax_values", "softmax of small logits", 2, SOFTMAX,
              "softmax(z)_a = exp(z_a) / sum_b exp(z_b): positive, summing to 1.", CH[8],
              strategy=st.fixed_dictionaries({"logits": st.lists(small_ints(-3, 3), min_size=1, max_size=5)})),
        Check("softmax_large_logits", "softmax of logits near +-1000 (numerical stability)", 2, SOFTMAX,
              "exp(1000) overflows to inf; compute exp(z - max(z)) instead, which gives the same softmax.", CH[8],
              strategy=_large_logits()),
        Check("sample_action_cdf", "inverse-CDF sampling, u on and between the CDF steps", 3, SAMPLE_ACTION,
              "Return the first action a with u < pi(0) + ... + pi(a): u in [0, 0.4) gives action 0 when pi(0) = 0.4.",
              CH[7], strategy=st.fixed_dictionaries({"probs": distributions(), "u": _boundary_u()})),
        Check("sample_action_zero_probability", "actions of probability 0 are never sampled", 1, SAMPLE_ACTION,
              "An action with pi(a) = 0 is never returned.", CH[7], hidden=True,
              examples=({"probs": [0.0, 1.0], "u": 0.0}, {"probs": [0.5, 0.0, 0.5], "u": 0.5},
                        {"probs": [0.0, 0.25, 0.0, 0.75], "u": 0.25}, {"probs": [0.25, 0.75, 0.0], "u": 0.875})),
    ),
)


# ------------------------------------------------------------------ ex08
def _objective_build(case):
    return (list(case["rewards"]), list(case["log_probs"]), case["gamma"]), {}


def _objective_code(case):
    return [f"rewards = {lit(case['rewards'])}", f"log_probs = {lit(case['log_probs'])}",
            f"trajectory_objective(rewards, log_probs, gamma={lit(case['gamma'])})"]


def _objective_mistake(**switches):
    return lambda rewards, log_probs, gamma: ref.objective_variant(rewards, log_probs, gamma, **switches)


_PG_MISTAKES_OBJECTIVE = (
    Mistake("sign", "the sign is flipped: this is -J, the loss; the objective is J = + sum_t G_t log pi(a_t|s_t) "
            "(the minus sign belongs to the loss L = -J that the optimiser minimises)", _objective_mistake(sign=-1.0)),
    Mistake("r_t_instead_of_G_t", "r_t was used instead of G_t: each log pi(a_t|s_t) is weighted by the return from t "
            "onward, G_t = r_t + gamma G_{t+1}, not by the single reward r_t", _objective_mistake(weights="r")),
    Mistake("forward_returns", "the returns were accumulated forward (G = r + gamma G from t = 0 upward sums the past); "
            "compute G_t backward from the end", _objective_mistake(weights="forward")),
    Mistake("full_return", "G_0 (the whole episode's return) was used at every step; the notes weight step t by G_t",
            _objective_mistake(weights="G0")),
    Mistake("gamma_t", "each step was multiplied by gamma^t: the notes' J = sum_t G_t log pi(a_t|s_t) has no gamma^t "
            "factor (chapter 14 discusses it)", _objective_mistake(gamma_t=True)),
    Mistake("mean_over_time", "the terms were averaged over time steps; J sums them (mean vs sum over t)",
            _objective_mistake(reduce="mean")),
    Mistake("forgotten_gamma", "gamma was forgotten in G_t", _objective_mistake(discount=False)),
)

TRAJECTORY_OBJECTIVE = FunctionSpec(
    name="trajectory_objective",
    signature="trajectory_objective(rewards, log_probs, gamma)",
    build=_objective_build,
    code=_objective_code,
    reference=ref.trajectory_objective,
    output=Number(name="J"),
    mistakes=_PG_MISTAKES_OBJECTIVE,
)

_J = "J(theta) = sum_t G_t log pi_theta(a_t | s_t), with G_t = r_t + gamma G_{t+1} computed backward."
_NOTES_LOG_PROBS = [math.log(0.4), math.log(0.3), math.log(0.5), math.log(0.7)]


def _objective_cases(gammas, min_size=1, max_size=5):
    @st.composite
    def cases(draw):
        size = draw(st.integers(min_size, max_size))
        return {"rewards": [draw(small_ints()) for _ in range(size)],
                "log_probs": [draw(log_probabilities()) for _ in range(size)],
                "gamma": draw(st.sampled_from(gammas))}

    return cases()


EX08 = Exercise(
    8, "single_trajectory_objective", "trajectory_objective", "The objective of one trajectory", (CH[9],),
    (TRAJECTORY_OBJECTIVE,),
    (
        Check("notes_example", "the notes' example: returns 2, 3, 4, 5 and probabilities 0.4, 0.3, 0.5, 0.7", 2,
              TRAJECTORY_OBJECTIVE, "2 log 0.4 + 3 log 0.3 + 4 log 0.5 + 5 log 0.7 = -10.0 (rounded).", CH[9],
              examples=({"rewards": [-1.0, -1.0, -1.0, 5.0], "log_probs": _NOTES_LOG_PROBS, "gamma": 1.0},)),
        Check("undiscounted", "random trajectories, gamma = 1", 3, TRAJECTORY_OBJECTIVE, _J, CH[9],
              strategy=_objective_cases((1.0,))),
        Check("discounted", "random trajectories, gamma < 1", 3, TRAJECTORY_OBJECTIVE, _J, CH[9],
              strategy=_objective_cases(DISCOUNTS)),
        Check("edge_cases", "no steps, one step, gamma = 0", 2, TRAJECTORY_OBJECTIVE,
              "An empty trajectory has J = 0; with gamma = 0, G_t = r_t.", CH[9], hidden=True,
              examples=({"rewards": [], "log_probs": [], "gamma": 0.9},
                        {"rewards": [2.0], "log_probs": [-0.5], "gamma": 0.9},
                        {"rewards": [1.0, 1.0], "log_probs": [-1.0, -1.0], "gamma": 0.0})),
    ),
)


# ------------------------------------------------------------------ ex09
@st.composite
def _objective_world_cases(draw, worlds, max_horizon):
    spec, weights = draw(worlds_with_policy(worlds))
    return {"world": spec, "policy": weights, "horizon": draw(st.integers(1, max_horizon))}


def _exact_build(case):
    return (build_world(case["world"]), policy_from_weights(case["policy"]), case["horizon"]), {}


def _exact_code(case):
    return (preamble(world_imports(case["world"])) + world_code(case["world"]) + policy_code(case["policy"])
            + [f"exact_expected_return(mdp, policy, horizon={case['horizon']})"])


EXACT_RETURN = FunctionSpec(
    name="exact_expected_return",
    signature="exact_expected_return(mdp, policy, horizon)",
    build=_exact_build,
    code=_exact_code,
    reference=ref.exact_expected_return,
    output=Number(name="J", rtol=1e-7, atol=1e-9),
    mistakes=(
        Mistake("horizon_minus_one", "one step too few (off by one in the horizon): trajectories have up to horizon "
                "actions", ref.exact_return_horizon_minus_one),
        Mistake("horizon_plus_one", "one step too many (off by one in the horizon): trajectories have at most horizon "
                "actions", ref.exact_return_horizon_plus_one),
        Mistake("forgotten_gamma", "gamma was forgotten: G_0 = sum_t gamma^t r_t", ref.exact_return_undiscounted),
        Mistake("missing_slip_branch", "only the most likely next state was enumerated (the slip branch is missing): "
                "enumerate every s' with P(s'|s,a) > 0", ref.exact_return_most_likely),
        Mistake("dropped_truncated", "trajectories cut by the horizon were dropped; they are part of the sum too",
                ref.exact_return_terminated_only),
    ),
)

_EXACT = ("J = sum_tau P(tau) G_0(tau) over every trajectory of at most `horizon` actions (stopping early at a terminal "
          "state); enumerate every action with pi(a|s) > 0 and every next state with P(s'|s,a) > 0.")
_SHORTEST = [[1, 0, 0, 0] for _ in range(16)]
_SHORTEST[1] = [0, 1, 0, 0]  # (1, 0): up

EX09 = Exercise(
    9, "exact_objective", "exact_objective", "The exact objective by enumeration", (CH[10],), (EXACT_RETURN,),
    (
        Check("worked_examples", "the Figure 1 world with the notes' path as a policy, horizons 3, 4 and 6", 2, EXACT_RETURN,
              "Following →↑→→ the episode ends after 4 actions with G_0 = 2; cut at horizon 3 it has G_0 = -3.", CH[10],
              examples=tuple({"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0}, "policy": _SHORTEST, "horizon": h}
                             for h in (4, 3, 6))),
        Check("deterministic", "deterministic grid worlds, gamma = 1", 2, EXACT_RETURN, _EXACT, CH[10],
              strategy=_objective_world_cases(grid_specs(), 4)),
        Check("discounted", "deterministic grid worlds, gamma < 1", 2, EXACT_RETURN, _EXACT, CH[10],
              strategy=_objective_world_cases(grid_specs(discounted=True), 4)),
        Check("slippery", "slippery grid worlds, gamma = 1", 2, EXACT_RETURN, _EXACT, CH[10],
              strategy=_objective_world_cases(grid_specs(slip=True), 3)),
        Check("random_mdps", "random MDPs, gamma = 1 or 0.9", 2, EXACT_RETURN, _EXACT, CH[10], hidden=True,
              strategy=_objective_world_cases(tabular_specs(max_states=3, gammas=(1.0, 0.9)), 3)),
    ),
)


# ------------------------------------------------------------------ ex10
def _samples_build(case):
    samples = np.array(case["samples"], dtype=float) if case.get("numpy") else list(case["samples"])
    return (samples,), {}


def _samples_code(case):
    line = f"samples = np.array({lit(case['samples'])})" if case.get("numpy") else f"samples = {lit(case['samples'])}"
    return (["import numpy as np"] if case.get("numpy") else []) + [line, "monte_carlo_estimate(samples)"]


def _mc_spec(compare):
    return FunctionSpec(
        name="monte_carlo_estimate",
        signature="monte_carlo_estimate(samples)",
        build=_samples_build,
        code=_samples_code,
        reference=ref.monte_carlo_estimate,
        output=Pair(names=("mean", "standard_error"), compare=compare),
        mistakes=(
            Mistake("biased_standard_deviation", "the standard deviation used ddof=0 (divided by n); the unbiased "
                    "sample standard deviation divides by n - 1 (numpy: np.std(x, ddof=1))", ref.monte_carlo_biased),
            Mistake("divided_by_n", "the standard deviation was divided by n; the standard error is s / sqrt(n)",
                    ref.monte_carlo_over_n),
            Mistake("standard_deviation", "this is the standard deviation s of one sample; the standard error of the "
                    "mean is s / sqrt(n)", ref.monte_carlo_std),
            Mistake("variance_of_mean", "this is s^2 / n, the variance of the mean; take its square root",
                    ref.monte_carlo_variance),
        ),
    )


MONTE_CARLO = _mc_spec((True, True))
MONTE_CARLO_MEAN = _mc_spec((True, False))
MONTE_CARLO_SE = _mc_spec((False, True))
_SE = "standard_error = s / sqrt(n) with s^2 = sum_i (x_i - mean)^2 / (n - 1), the unbiased sample variance."

EX10 = Exercise(
    10, "monte_carlo", "monte_carlo", "A Monte Carlo estimate and its standard error", (CH[10],), (MONTE_CARLO,),
    (
        Check("worked_example", "samples 2, 4, 4, 4, 5, 5, 7, 9", 1, MONTE_CARLO,
              "mean 5; s^2 = 32 / 7; standard error sqrt(32 / 7) / sqrt(8) = 0.7559.", CH[10],
              examples=({"samples": [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]},)),
        Check("mean", "the mean of random samples", 2, MONTE_CARLO_MEAN,
              "The estimate of J is the sample mean (1/N) sum_i G_0(tau_i).", CH[10],
              strategy=st.fixed_dictionaries({"samples": st.lists(small_ints(-5, 5), min_size=2, max_size=10)})),
        Check("standard_error", "the standard error of random samples", 4, MONTE_CARLO_SE, _SE, CH[10],
              strategy=st.fixed_dictionaries({"samples": st.lists(small_ints(-5, 5), min_size=2, max_size=10)})),
        Check("numpy_input", "samples as a numpy array", 1, MONTE_CARLO, "samples may be a list or a numpy array.",
              CH[10], hidden=True,
              strategy=st.fixed_dictionaries({"samples": st.lists(small_ints(-5, 5), min_size=2, max_size=40),
                                              "numpy": st.just(True)})),
    ),
)


# ------------------------------------------------------------------ ex11
def _gradient_build(case):
    logits = list(case["logits"]) if case.get("list") else np.array(case["logits"], dtype=float)
    return (logits, case["action"]), {}


def _gradient_code(case):
    line = f"logits = {lit(case['logits'])}" if case.get("list") else f"logits = np.array({lit(case['logits'])})"
    return ([] if case.get("list") else ["import numpy as np"]) + [line, f"log_softmax_gradient(logits, action={case['action']})"]


LOG_SOFTMAX_GRADIENT = FunctionSpec(
    name="log_softmax_gradient",
    signature="log_softmax_gradient(logits, action)",
    build=_gradient_build,
    code=_gradient_code,
    reference=ref.log_softmax_gradient,
    output=Vector(name="the gradient", element="gradient[{0}]", length_rule="one entry per logit"),
    mistakes=(
        Mistake("sign", "the sign is flipped: softmax(z) - onehot(a) is the gradient of -log pi (the loss); "
                "d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b", ref.log_softmax_gradient_sign),
        Mistake("missing_onehot", "the one-hot term is missing: d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b",
                ref.log_softmax_gradient_no_onehot),
        Mistake("gradient_of_softmax", "this is the gradient of softmax(z)_a itself; the log divides it by "
                "softmax(z)_a", ref.softmax_gradient),
        Mistake("overflow", "exp(z) overflowed: subtract max(z) before exponentiating", ref.log_softmax_gradient_naive),
    ),
)


@st.composite
def _gradient_cases(draw, offsets=(0.0,), as_list=False):
    logits = draw(st.lists(small_ints(-3, 3), min_size=2, max_size=5))
    offset = draw(st.sampled_from(offsets))
    case = {"logits": [offset + z for z in logits], "action": draw(st.integers(0, len(logits) - 1))}
    if as_list:
        case["list"] = True
    return case


_GRAD = "d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b, i.e. onehot(a) - softmax(z)."

EX11 = Exercise(
    11, "log_softmax_gradient", "log_softmax_gradient", "The gradient of log softmax", (CH[12],), (LOG_SOFTMAX_GRADIENT,),
    (
        Check("worked_examples", "equal logits, and logits (1, 2, 3)", 1, LOG_SOFTMAX_GRADIENT,
              "With 4 equal logits and a = 0 the gradient is (0.75, -0.25, -0.25, -0.25).", CH[12],
              examples=({"logits": [0.0, 0.0, 0.0, 0.0], "action": 0}, {"logits": [1.0, 2.0, 3.0], "action": 2})),
        Check("random_logits", "random small logits", 4, LOG_SOFTMAX_GRADIENT, _GRAD, CH[12],
              strategy=_gradient_cases()),
        Check("large_logits", "logits near +-1000 (numerical stability)", 2, LOG_SOFTMAX_GRADIENT,
              _GRAD + " Compute softmax from z - max(z): exp(1000) overflows.", CH[12],
              strategy=_gradient_cases(offsets=(800.0, -800.0, 1000.0))),
        Check("list_input", "logits given as a Python list", 1, LOG_SOFTMAX_GRADIENT, "logits may be a list.",
              CH[12], hidden=True, strategy=_gradient_cases(as_list=True)),
    ),
)


# ------------------------------------------------------------------ ex12
@st.composite
def _loss_cases(draw, episodes=(1, 1), padding=False, gammas=(1.0,), reward_to_go=(True,), baseline=False):
    n = draw(st.integers(*episodes))
    horizon = draw(st.integers(2 if padding else 1, 4))
    lengths = [draw(st.integers(1, horizon - 1)) if padding and (i == 0 or draw(st.booleans())) else horizon
               for i in range(n)]
    rewards = [[draw(small_ints()) for _ in range(horizon)] for _ in range(n)]
    log_probs = [[draw(log_probabilities()) for _ in range(horizon)] for _ in range(n)]
    case = {"log_probs": log_probs, "rewards": rewards, "lengths": lengths,
            "gamma": draw(st.sampled_from(gammas)), "reward_to_go": draw(st.sampled_from(reward_to_go)),
            "baseline": None}
    if baseline:
        case["baseline"] = [[draw(small_ints(-2, 2)) for _ in range(horizon)] for _ in range(n)]
    return case


@st.composite
def _any_loss_cases(draw):
    return draw(_loss_cases(episodes=(1, 4), padding=draw(st.booleans()), gammas=(1.0, 0.9),
                            reward_to_go=(True, False), baseline=draw(st.booleans())))


def _mask(case):
    horizon = len(case["rewards"][0])
    return np.array([[t < length for t in range(horizon)] for length in case["lengths"]])


def _loss_build(case):
    baseline = None if case["baseline"] is None else np.array(case["baseline"], dtype=float)
    args = (np.array(case["log_probs"], dtype=float), np.array(case["rewards"], dtype=float), _mask(case), case["gamma"])
    return args, {"reward_to_go": case["reward_to_go"], "baseline": baseline}


def _loss_code(case):
    baseline = "None" if case["baseline"] is None else "baseline"
    lines = ["import numpy as np", f"log_probs = np.array({lit(case['log_probs'])})",
             f"rewards = np.array({lit(case['rewards'])})", f"mask = np.array({lit(_mask(case).tolist())})"]
    if case["baseline"] is not None:
        lines.append(f"baseline = np.array({lit(case['baseline'])})")
    lines.append(f"reinforce_loss(log_probs, rewards, mask, gamma={lit(case['gamma'])}, "
                 f"reward_to_go={case['reward_to_go']}, baseline={baseline})")
    return lines


REINFORCE_LOSS = FunctionSpec(
    name="reinforce_loss",
    signature="reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None)",
    build=_loss_build,
    code=_loss_code,
    reference=ref.reinforce_loss,
    output=Number(name="the loss L"),
    mistakes=(
        Mistake("sign", "the sign of the loss is flipped: optimisers minimise, so the loss is L = -J = "
                "-sum_t G_t log pi(a_t|s_t); you returned +J", ref.loss_variant(sign=-1.0)),
        Mistake("r_t_instead_of_G_t", "r_t was used instead of G_t: each log pi(a_t|s_t) is weighted by the return "
                "from t onward, not by the single reward r_t", ref.loss_variant(weights="r")),
        Mistake("forward_returns", "the returns were accumulated forward (G = r + gamma G from t = 0 upward); "
                "G_t must be computed backward from the end of each episode", ref.loss_variant(weights="forward")),
        Mistake("gamma_t", "each step was multiplied by gamma^t: the notes' loss (and this exercise) has no gamma^t "
                "factor (chapter 14 discusses it)", ref.loss_variant(gamma_t=True)),
        Mistake("mean_over_time", "the terms were averaged over time steps: the loss sums over t within an episode "
                "(mean vs sum over time steps) and averages over the N episodes", ref.loss_variant(time_reduce="mean")),
        Mistake("sum_over_episodes", "the episodes were summed: the loss averages over the N episodes of the batch",
                ref.loss_variant(batch_reduce="sum")),
        Mistake("reward_to_go_swapped", "reward_to_go was read backwards: True weights step t by G_t, False by G_0 "
                "(the full return)", ref.loss_other_return),
        Mistake("ignores_mask", "the padded steps (mask false) were included: only steps with mask[i, t] true exist",
                ref.loss_variant(use_mask=False)),
        Mistake("baseline_added", "the baseline was added: it is subtracted, Psi_t = G_t - b_t",
                ref.loss_variant(baseline_mode="add")),
        Mistake("baseline_ignored", "the baseline was ignored: Psi_t = G_t - b_t", ref.loss_variant(baseline_mode="ignore")),
        Mistake("forgotten_gamma", "gamma was forgotten in G_t", ref.loss_variant(discount=False)),
    ),
)

_LOSS = ("L = -(1/N) sum_i sum_{t: mask[i,t]} (Psi_t - b_t) log pi(a_t|s_t), with Psi_t = G_t (reward_to_go) or G_0, "
         "G_t = r_t + gamma G_{t+1} computed backward over each episode's real steps.")

EX12 = Exercise(
    12, "reinforce_loss", "reinforce_loss", "The REINFORCE loss of a batch", (CH[11], CH[13]), (REINFORCE_LOSS,),
    (
        Check("notes_example", "the notes' trajectory as a batch of one: the loss is +10.0 (rounded)", 2, REINFORCE_LOSS,
              "The loss is minus the objective: L = -(2 log 0.4 + 3 log 0.3 + 4 log 0.5 + 5 log 0.7) = +10.0.", CH[11],
              examples=({"log_probs": [_NOTES_LOG_PROBS], "rewards": [[-1.0, -1.0, -1.0, 5.0]], "lengths": [4],
                         "gamma": 1.0, "reward_to_go": True, "baseline": None},)),
        Check("reward_to_go", "one episode, gamma = 1, reward-to-go", 3, REINFORCE_LOSS, _LOSS, CH[11],
              strategy=_loss_cases()),
        Check("discounted", "one episode, gamma < 1", 2, REINFORCE_LOSS, _LOSS, CH[11],
              strategy=_loss_cases(gammas=DISCOUNTS)),
        Check("full_return", "one episode, reward_to_go=False (every step weighted by G_0)", 2, REINFORCE_LOSS, _LOSS,
              CH[13], strategy=_loss_cases(reward_to_go=(False,))),
        Check("padding", "one episode padded to a longer array (mask)", 2, REINFORCE_LOSS,
              _LOSS + " Padded entries hold garbage; ignore them.", CH[11], strategy=_loss_cases(padding=True)),
        Check("baseline", "one episode with a baseline b[i, t]", 2, REINFORCE_LOSS, _LOSS, CH[13],
              strategy=_loss_cases(baseline=True)),
        Check("batch_average", "batches of 2 to 4 episodes", 2, REINFORCE_LOSS, _LOSS, CH[11],
              strategy=_loss_cases(episodes=(2, 4))),
        Check("everything", "batches with padding, discounting, both reward_to_go settings and baselines", 2,
              REINFORCE_LOSS, _LOSS, CH[13], hidden=True, strategy=_any_loss_cases(), max_examples=60),
    ),
)


# ------------------------------------------------------------------ ex13
def _group_build(case):
    rewards = list(case["rewards"]) if case.get("list") else np.array(case["rewards"], dtype=float)
    return (rewards,), {}


def _group_code_for(function_name):
    """Code that rebuilds a group of rewards and calls ``function_name`` on it."""

    def code(case):
        line = f"rewards = {lit(case['rewards'])}" if case.get("list") else f"rewards = np.array({lit(case['rewards'])})"
        return ([] if case.get("list") else ["import numpy as np"]) + [line, f"{function_name}(rewards)"]

    return code


_group_code = _group_code_for("rloo_advantages")


RLOO = FunctionSpec(
    name="rloo_advantages",
    signature="rloo_advantages(rewards)",
    build=_group_build,
    code=_group_code,
    reference=ref.rloo_advantages,
    output=Vector(name="the advantages", element="advantages[{0}]", length_rule="one advantage per member of the group"),
    mistakes=(
        Mistake("including_self", "the baseline included the episode's own reward (r_i - mean of the whole group); "
                "leave-one-out averages the *other* G - 1 rewards", ref.rloo_including_self),
        Mistake("divided_by_group_size", "the sum of the others was divided by G; there are G - 1 others",
                ref.rloo_divide_by_group),
        Mistake("sign", "the sign is flipped: A_i = r_i - baseline", ref.rloo_sign),
        Mistake("baseline_only", "this is the baseline mean_{j != i} r_j; the advantage is r_i minus it",
                ref.rloo_baseline_only),
    ),
)

_RLOO = "A_i = r_i - (1 / (G - 1)) sum_{j != i} r_j: each episode is compared with the mean of the others."

EX13 = Exercise(
    13, "rloo_baseline", "rloo_baseline", "The leave-one-out (RLOO) group baseline", (CH[13],), (RLOO,),
    (
        Check("worked_example", "the group (1, 0, 0, 1), and (1, 0, 0, 0)", 1, RLOO,
              "For (1, 0, 0, 1): A_0 = 1 - (0 + 0 + 1) / 3 = 2/3.", CH[13],
              examples=({"rewards": [1.0, 0.0, 0.0, 1.0]}, {"rewards": [1.0, 0.0, 0.0, 0.0]})),
        Check("leave_one_out", "random groups of 2 to 6 rewards", 4, RLOO, _RLOO, CH[13],
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(0, 3), min_size=2, max_size=6)})),
        Check("pairs", "groups of two: A = (r_0 - r_1, r_1 - r_0)", 1, RLOO, _RLOO, CH[13],
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(-3, 3), min_size=2, max_size=2)})),
        Check("list_input", "rewards given as a Python list", 1, RLOO, "rewards may be a list.", CH[13], hidden=True,
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(-3, 5), min_size=2, max_size=8),
                                              "list": st.just(True)})),
    ),
)


# ------------------------------------------------------------------ ex14
GRPO = FunctionSpec(
    name="grpo_advantages",
    signature="grpo_advantages(rewards)",
    build=_group_build,
    code=_group_code_for("grpo_advantages"),
    reference=ref.grpo_advantages,
    output=Vector(name="the advantages", element="advantages[{0}]", length_rule="one advantage per member of the group"),
    mistakes=(
        Mistake("population_std", "the population standard deviation (ddof = 0) was used; GRPO's code uses the "
                "sample standard deviation of the group (ddof = 1)", ref.grpo_population_std),
        Mistake("no_eps", "the epsilon 1e-4 is missing from the denominator: a group whose answers all score the "
                "same divides 0 by 0", ref.grpo_no_eps),
        Mistake("not_centred", "the group mean was not subtracted: A_i = (r_i - mean) / (std + eps)",
                ref.grpo_not_centred),
        Mistake("centred_only", "the division by the standard deviation is missing (that is Dr. GRPO's "
                "advantage, not GRPO's)", ref.grpo_centred_only),
    ),
)

_GRPO = "A_i = (r_i - mean(r)) / (std(r) + 1e-4), with the sample standard deviation (ddof = 1) of the group."

EX14 = Exercise(
    14, "grpo_advantage", "grpo_advantage", "GRPO's group-normalised advantage", (CH[15],), (GRPO,),
    (
        Check("worked_example", "the group (1, 0, 0, 0)", 1, GRPO,
              "For (1, 0, 0, 0): mean 1/4, sample std 1/2, so A_0 = (3/4) / (1/2 + 1e-4).", CH[15],
              examples=({"rewards": [1.0, 0.0, 0.0, 0.0]},)),
        Check("normalised", "random groups of 2 to 6 rewards, not all equal", 4, GRPO, _GRPO, CH[15],
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(0, 3), min_size=2, max_size=6)
                                              .filter(lambda r: len(set(r)) > 1)})),
        Check("all_equal", "groups where every answer has the same reward (no signal: all zeros)", 2, GRPO, _GRPO,
              CH[15], strategy=st.fixed_dictionaries({"rewards": st.integers(-2, 3).flatmap(
                  lambda r: st.lists(st.just(float(r)), min_size=2, max_size=5))})),
        Check("list_input", "rewards given as a Python list", 1, GRPO, "rewards may be a list.", CH[15], hidden=True,
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(-3, 5), min_size=2, max_size=8),
                                              "list": st.just(True)})),
    ),
)


#: Every exercise, in order.
EXERCISES: tuple[Exercise, ...] = (EX01, EX02, EX03, EX04, EX05, EX06, EX07, EX08, EX09, EX10, EX11, EX12, EX13, EX14)
