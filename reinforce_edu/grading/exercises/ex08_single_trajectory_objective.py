r"""Exercise 8, the objective of one trajectory: ``trajectory_objective(rewards, log_probs, gamma)``; the reference
is a plain sum of G_t log pi(a_t | s_t); the mistakes are the policy gradient's classic slips."""

from __future__ import annotations

import math

from ...returns import discounted_returns
from ..domains import DISCOUNTS, log_probs
from ..outputs import Number, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import LONG_REWARDS, NOTES_LOG_PROBS, contract, return_mistakes, step_multipliers


def trajectory_objective(rewards, log_probs, gamma):
    r"""The notes' single-trajectory objective :math:`J = \sum_t G_t \log \pi_\theta(a_t \mid s_t)`."""
    returns = discounted_returns(list(rewards), gamma)
    return math.fsum(g * lp for g, lp in zip(returns, log_probs))


def objective_variant(rewards, log_probs, gamma, *, sign=1.0, weights="G", reduce="sum", gamma_t=False, discount=True,
                      returns_of=None):
    """The single-trajectory objective with one mistake switched on."""
    g = gamma if discount else 1.0
    psi = step_multipliers(rewards, g, weights) if returns_of is None else returns_of(list(rewards), g)
    terms = [(g ** t if gamma_t else 1.0) * w * float(lp) for t, (w, lp) in enumerate(zip(psi, log_probs))]
    total = math.fsum(terms)
    if reduce == "mean":
        total = total / len(terms)
    return sign * total


def _objective_mistake(**switches):
    return lambda rewards, log_probs, gamma: objective_variant(rewards, log_probs, gamma, **switches)


_SHARED = return_mistakes(_objective_mistake)

TRAJECTORY_OBJECTIVE = FunctionSpec(
    "trajectory_objective", "trajectory_objective(rewards, log_probs, gamma)",
    (Param("rewards", "array", containers=("list", "ndarray")), Param("log_probs", "array", containers=("list",
                                                                                                         "ndarray")),
     Param("gamma")),
    trajectory_objective, Number(name="J"), Returns("float"),
    mistakes=(
        Mistake("sign", "the sign is flipped: this is -J, the loss; the objective is J = + sum_t G_t log pi(a_t|s_t) "
                "(the minus sign belongs to the loss L = -J that the optimiser minimises)",
                _objective_mistake(sign=-1.0)),
        *_SHARED[:2],
        Mistake("full_return", "G_0 (the whole episode's return) was used at every step; the notes weight step t by "
                "G_t", _objective_mistake(weights="G0")),
        _SHARED[2],
        Mistake("mean_over_time", "the terms were averaged over time steps; J sums them (mean vs sum over t)",
                _objective_mistake(reduce="mean")),
        *_SHARED[3:],
    ),
)


def _episodes(d, *, sizes=(1, 5), gammas=(1.0,)):
    """Rewards (ints or floats), log-probabilities (0 included: an action of probability 1) and a gamma."""
    size = d.integer(*sizes)
    rewards = [d.integer(-3, 5) for _ in range(size)]
    return {"rewards": [float(r) for r in rewards] if d.boolean() else rewards, "log_probs": log_probs(d, size),
            "gamma": d.choice(gammas)}


_J = ("J(theta) = sum_t G_t log pi_theta(a_t | s_t), with G_t = r_t + gamma G_{t+1} computed backward (in a loop: "
      "episodes can be thousands of steps long).")
_LONG = [-0.5] * 1500

EX08 = Exercise(
    8, "single_trajectory_objective", "trajectory_objective", "The objective of one trajectory", (CH[9],),
    (TRAJECTORY_OBJECTIVE,),
    (
        Check("notes_example", "the notes' example: returns 2, 3, 4, 5 and probabilities 0.4, 0.3, 0.5, 0.7", 2,
              TRAJECTORY_OBJECTIVE, "2 log 0.4 + 3 log 0.3 + 4 log 0.5 + 5 log 0.7 = -10.0 (rounded).", CH[9],
              examples=({"rewards": [-1.0, -1.0, -1.0, 5.0], "log_probs": NOTES_LOG_PROBS, "gamma": 1.0},)),
        Check("undiscounted", "random trajectories, gamma = 1", 3, TRAJECTORY_OBJECTIVE, _J, CH[9],
              generator=_episodes),
        Check("discounted", "random trajectories, gamma < 1", 3, TRAJECTORY_OBJECTIVE, _J, CH[9],
              generator=lambda d: _episodes(d, gammas=DISCOUNTS)),
        Check("edge_cases", "no steps, one step, gamma = 0", 2, TRAJECTORY_OBJECTIVE,
              "An empty trajectory has J = 0; with gamma = 0, G_t = r_t.", CH[9], hidden=True,
              generator=lambda d: _episodes(d, sizes=(0, 1), gammas=(0.0, 0.9)) if d.boolean() else
              _episodes(d, sizes=(1, 5), gammas=(0.0,)),
              examples=({"rewards": [], "log_probs": [], "gamma": 0.9}, {"rewards": [2.0], "log_probs": [-0.5],
                                                                         "gamma": 0.9},
                        {"rewards": [1.0, 1.0], "log_probs": [-1.0, -1.0], "gamma": 0.0})),
        Check("domain", "the whole domain: lists and arrays, int rewards, T = 0 and 1, episodes of thousands of steps, "
              "log-probabilities of 0, gamma = 1 and gamma so small that gamma^t underflows", 2, TRAJECTORY_OBJECTIVE,
              _J, CH[9], examples=({"rewards": LONG_REWARDS, "log_probs": _LONG, "gamma": 0.5},
                                   {"rewards": LONG_REWARDS, "log_probs": _LONG, "gamma": 1},
                                   {"rewards": [1.0, 2.0, 3.0], "log_probs": [0.0, -1.0, 0.0], "gamma": 1e-200}),
              generator=lambda d: _episodes(d, sizes=(0, 8), gammas=(1.0, 0.5, 0.9, 0.0, 1, 1e-5)), count=30),
        contract(TRAJECTORY_OBJECTIVE, CH[9], generator=lambda d: _episodes(d, sizes=(1, 6), gammas=(1.0, 0.9)),
                 examples=({"rewards": [1.5, -2.0], "log_probs": [-0.5, -1.0], "gamma": 0.9,
                            "types": {"rewards": "ndarray", "log_probs": "ndarray"}},)),
    ),
)
