r"""Exercise 8, the objective of one trajectory: ``trajectory_objective(rewards, log_probs, gamma)``.

The reference is a plain sum of G_t log pi(a_t | s_t); the known mistakes are the sign, r_t or G_0 instead of
G_t, forward returns, gamma^t, a mean over time, gamma forgotten.  Then the checks, each worth points.
"""

from __future__ import annotations

import math

from hypothesis import strategies as st

from ...returns import discounted_returns
from ...strategies import (
    DISCOUNTS,
    Arg,
    draw_container,
    draw_element,
    draw_length,
    draw_scalar,
    log_probabilities,
    small_ints,
)
from ..cases import lit
from ..outputs import Number
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import NOTES_LOG_PROBS, normalised, shifted_power_returns, step_multipliers, typed, typed_code


def trajectory_objective(rewards, log_probs, gamma):
    r"""The notes' single-trajectory objective :math:`J = \sum_t G_t \log \pi_\theta(a_t \mid s_t)`."""
    returns = discounted_returns(list(rewards), gamma)
    return math.fsum(g * lp for g, lp in zip(returns, log_probs))


def objective_variant(rewards, log_probs, gamma, *, sign=1.0, weights="G", reduce="sum", gamma_t=False, discount=True):
    """The single-trajectory objective with one mistake switched on."""
    g = gamma if discount else 1.0
    psi = step_multipliers(rewards, g, weights)
    terms = [(g ** t if gamma_t else 1.0) * w * float(lp) for t, (w, lp) in enumerate(zip(psi, log_probs))]
    total = math.fsum(terms)
    if reduce == "mean":
        total = total / len(terms)
    return sign * total


def objective_with(returns_of):
    """The objective with G_t replaced by ``returns_of(rewards, gamma)``."""
    def variant(rewards, log_probs, gamma):
        return math.fsum(g * float(lp) for g, lp in zip(returns_of(list(rewards), gamma), log_probs))
    return variant


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("rewards", types=("list", "ndarray"), elements=("int", "float"), lengths=(0, 5), values=(-3, 5)),
    Arg("log_probs", types=("list", "ndarray"), elements=("float",), lengths=(0, 5), values=(-3.0, 0.0)),
    Arg("gamma", types=("float", "int"), values=(0.0, 1.0), boundaries=(0.0, 1.0)),
)


@st.composite
def _domain_cases(draw):
    rewards, log_probs, gamma = DOMAIN
    size = draw_length(draw, rewards)
    element = draw(st.sampled_from(rewards.elements))
    return {"rewards": [draw_element(draw, rewards, element) for _ in range(size)],
            "log_probs": [draw(log_probabilities()) for _ in range(size)],
            "gamma": draw_scalar(draw, gamma, choices=DISCOUNTS),
            "types": {"rewards": draw_container(draw, rewards), "log_probs": draw_container(draw, log_probs)}}


def _objective_build(case):
    return (typed(case, "rewards"), typed(case, "log_probs"), case["gamma"]), {}


def _objective_code(case):
    return ["import numpy as np", typed_code(case, "rewards"), typed_code(case, "log_probs"),
            f"trajectory_objective(rewards, log_probs, gamma={lit(case['gamma'])})"]


def _objective_mistake(**switches):
    return lambda rewards, log_probs, gamma: objective_variant(rewards, log_probs, gamma, **switches)


_PG_MISTAKES_OBJECTIVE = (
    Mistake("sign", "the sign is flipped: this is -J, the loss; the objective is J = + sum_t G_t log pi(a_t|s_t) "
            "(the minus sign belongs to the loss L = -J that the optimiser minimises)", _objective_mistake(sign=-1.0)),
    Mistake("r_t_instead_of_G_t", "r_t was used instead of G_t: each log pi(a_t|s_t) is weighted by the return from t "
            "onward, G_t = r_t + gamma G_{t+1}, not by the single reward r_t", _objective_mistake(weights="r")),
    Mistake("forward_returns", "the returns were accumulated forward (G = r + gamma G from t = 0 upward sums the "
            "past); compute G_t backward from the end", _objective_mistake(weights="forward")),
    Mistake("full_return", "G_0 (the whole episode's return) was used at every step; the notes weight step t by G_t",
            _objective_mistake(weights="G0")),
    Mistake("gamma_t", "each step was multiplied by gamma^t: the notes' J = sum_t G_t log pi(a_t|s_t) has no gamma^t "
            "factor (chapter 14 discusses it)", _objective_mistake(gamma_t=True)),
    Mistake("mean_over_time", "the terms were averaged over time steps; J sums them (mean vs sum over t)",
            _objective_mistake(reduce="mean")),
    Mistake("forgotten_gamma", "gamma was forgotten in G_t", _objective_mistake(discount=False)),
    Mistake("gamma_power_plus_one", "gamma^(t+1) was used where gamma^t is meant inside G_t: every reward is "
            "discounted once too often; G_t = r_t + gamma r_{t+1} + ...", objective_with(shifted_power_returns)),
    Mistake("normalised_returns", "the returns G_t were normalised (mean 0, standard deviation 1); the task asks "
            "for the raw returns", objective_with(lambda r, g: normalised(discounted_returns(r, g)))),
)

TRAJECTORY_OBJECTIVE = FunctionSpec(
    name="trajectory_objective",
    signature="trajectory_objective(rewards, log_probs, gamma)",
    build=_objective_build,
    code=_objective_code,
    reference=trajectory_objective,
    output=Number(name="J"),
    mistakes=_PG_MISTAKES_OBJECTIVE,
)

_J = "J(theta) = sum_t G_t log pi_theta(a_t | s_t), with G_t = r_t + gamma G_{t+1} computed backward."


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
              examples=({"rewards": [-1.0, -1.0, -1.0, 5.0], "log_probs": NOTES_LOG_PROBS, "gamma": 1.0},)),
        Check("undiscounted", "random trajectories, gamma = 1", 3, TRAJECTORY_OBJECTIVE, _J, CH[9],
              strategy=_objective_cases((1.0,))),
        Check("discounted", "random trajectories, gamma < 1", 3, TRAJECTORY_OBJECTIVE, _J, CH[9],
              strategy=_objective_cases(DISCOUNTS)),
        Check("edge_cases", "no steps, one step, gamma = 0", 2, TRAJECTORY_OBJECTIVE,
              "An empty trajectory has J = 0; with gamma = 0, G_t = r_t.", CH[9], hidden=True,
              examples=({"rewards": [], "log_probs": [], "gamma": 0.9},
                        {"rewards": [2.0], "log_probs": [-0.5], "gamma": 0.9},
                        {"rewards": [1.0, 1.0], "log_probs": [-1.0, -1.0], "gamma": 0.0})),
        Check("domain", "the whole declared domain: lists and arrays, int rewards, T = 0 and 1, gamma = 0 and 1", 2,
              TRAJECTORY_OBJECTIVE, _J, CH[9], strategy=_domain_cases(), max_examples=60),
    ),
)
