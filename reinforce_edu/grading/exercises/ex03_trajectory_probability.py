r"""Exercise 3, the probability of a trajectory: ``trajectory_probability(mdp, policy, trajectory)``.

The reference is :func:`reinforce_edu.trajectories.trajectory_probability`; the known mistakes are the slip
factor, rho_0 or the last step left out, log P returned.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...strategies import (
    Arg,
    build_world,
    draw_container,
    grid_specs,
    policy_from_weights,
    tabular_specs,
    trajectories_in,
)
from ...trajectories import Trajectory, trajectory_log_probability, trajectory_probability
from ..cases import lit, policy_code, preamble, world_code, world_imports
from ..outputs import Number
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import domain_worlds


def probability_without_transitions(mdp, policy, trajectory):
    r""":math:`\rho_0(s_0) \prod_t \pi(a_t|s_t)`: the factor :math:`P(s_{t+1}|s_t,a_t)` (the slip) left out."""
    policy = np.asarray(policy, dtype=np.float64)
    p = float(mdp.initial[trajectory.states[0]])
    for s, a in zip(trajectory.states[:-1], trajectory.actions):
        p *= policy[s, a]
    return p


def probability_without_start(mdp, policy, trajectory):
    r"""The product over steps without :math:`\rho_0(s_0)`."""
    policy = np.asarray(policy, dtype=np.float64)
    p = 1.0
    for t, a in enumerate(trajectory.actions):
        s, s_next = trajectory.states[t], trajectory.states[t + 1]
        p *= policy[s, a] * mdp.transitions[s, a, s_next]
    return p


def probability_skipping_last_step(mdp, policy, trajectory):
    """The product stops one step early (an off-by-one in the loop over t)."""
    policy = np.asarray(policy, dtype=np.float64)
    p = float(mdp.initial[trajectory.states[0]])
    for t in range(len(trajectory.actions) - 1):
        s, a, s_next = trajectory.states[t], trajectory.actions[t], trajectory.states[t + 1]
        p *= policy[s, a] * mdp.transitions[s, a, s_next]
    return p


def probability_as_log(mdp, policy, trajectory):
    r""":math:`\log P(\tau)` returned instead of :math:`P(\tau)`."""
    return trajectory_log_probability(mdp, policy, trajectory)


def _trajectory(case):
    mdp = build_world(case["world"])
    states, actions = case["states"], case["actions"]
    rewards = [float(mdp.rewards[states[t], actions[t], states[t + 1]]) for t in range(len(actions))]
    return Trajectory(tuple(states), tuple(actions), tuple(rewards), terminated=bool(mdp.terminal[states[-1]]))


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("world", types=("world",), fields=(("kind", ("grid", "tabular", "figure1")),)),
    Arg("policy", types=("ndarray", "list")),
    Arg("actions", types=(), lengths=(0, 4)),
)


@st.composite
def _domain_cases(draw):
    case = draw(trajectories_in(domain_worlds(DOMAIN[0]), max_steps=DOMAIN[2].lengths[1],
                                possible=draw(st.booleans())))
    case["types"] = {"policy": draw_container(draw, DOMAIN[1])}
    return case


def _policy(case):
    policy = policy_from_weights(case["policy"])
    return policy.tolist() if case.get("types", {}).get("policy") == "list" else policy


def _trajectory_build(case):
    return (build_world(case["world"]), _policy(case), _trajectory(case)), {}


def _trajectory_code(case):
    t = _trajectory(case)
    return (preamble(world_imports(case["world"]) | {"Trajectory"}) + world_code(case["world"])
            + policy_code(case["policy"])
            + [f"trajectory = Trajectory(states={lit(t.states)}, actions={lit(t.actions)}, rewards={lit(t.rewards)})",
               "trajectory_probability(mdp, policy, trajectory)"])


TRAJECTORY_PROBABILITY = FunctionSpec(
    name="trajectory_probability",
    signature="trajectory_probability(mdp, policy, trajectory)",
    build=_trajectory_build,
    code=_trajectory_code,
    reference=trajectory_probability,
    output=Number(name="P(tau)", rtol=1e-7, atol=1e-12),
    mistakes=(
        Mistake("missing_slip_branch", "the factor P(s_{t+1} | s_t, a_t) is missing (the slip branch is ignored): in a "
                "slippery world the move itself is random, and every step multiplies by "
                "pi(a_t|s_t) * P(s_{t+1}|s_t,a_t)", probability_without_transitions),
        Mistake("missing_start_probability", "rho_0(s_0) is missing: the product starts with the probability that the "
                "episode starts in s_0", probability_without_start),
        Mistake("skipped_last_step", "the last step is missing (off by one): there is one factor per action, "
                "t = 0, ..., T-1", probability_skipping_last_step),
        Mistake("log_probability", "this is log P(tau); the task asks for P(tau) itself", probability_as_log),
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
              examples=({"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0}, "policy": _NOTES_POLICY,
                         **_NOTES_PATH},
                        {"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0},
                         "policy": [[1, 1, 1, 1]] * 16, **_NOTES_PATH})),
        Check("deterministic_worlds", "random trajectories of deterministic grid worlds", 3, TRAJECTORY_PROBABILITY,
              _P_TAU, CH[10], strategy=trajectories_in(grid_specs())),
        Check("slippery_worlds", "random trajectories of slippery grid worlds (P(s'|s,a) < 1)", 3,
              TRAJECTORY_PROBABILITY, _P_TAU + " With slip, P(s_{t+1} | s_t, a_t) is not 1.", CH[10],
              strategy=trajectories_in(grid_specs(slip=True))),
        Check("start_distribution", "MDPs with a random start distribution rho_0", 1, TRAJECTORY_PROBABILITY,
              _P_TAU + " The first factor is rho_0(s_0).", CH[10], strategy=trajectories_in(_deterministic_tabular())),
        Check("impossible_trajectories", "trajectories with a step of probability 0", 1, TRAJECTORY_PROBABILITY,
              "An impossible step or start makes P(tau) = 0.", CH[10], hidden=True,
              strategy=trajectories_in(grid_specs(slip=True), possible=False)),
        Check("domain", "the whole declared domain: grids, random MDPs and Figure 1, the policy as a list or an array, "
              "trajectories of 0 to 4 steps", 2, TRAJECTORY_PROBABILITY, _P_TAU, CH[10], strategy=_domain_cases(),
              max_examples=60),
    ),
)
