r"""Exercise 2, discounted returns, computed backward: ``discounted_returns(rewards, gamma)``.

The reference is :func:`reinforce_edu.returns.discounted_returns`; the known mistakes are a forward loop,
reversed order, r_t left out, the discount counted from t = 0, gamma forgotten.  Then the checks, each worth
points.
"""

from __future__ import annotations

import math

from hypothesis import strategies as st

from ...returns import discounted_returns
from ...strategies import DISCOUNTS, Arg, draw_container, draw_element, draw_length, draw_scalar, small_ints
from ..cases import lit
from ..outputs import Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import normalised, returns_forward, shifted_power_returns, typed, typed_code


def returns_without_current(rewards, gamma):
    """G_{t+1} stored as G_t: the current reward r_t left out (an off-by-one)."""
    full = discounted_returns(list(rewards), gamma)
    return full[1:] + [0.0] if full else []


def returns_absolute_discount(rewards, gamma):
    r""":math:`\sum_{k \ge t} \gamma^k r_k`: the discount counted from the start of the episode."""
    rewards = [float(r) for r in rewards]
    return [math.fsum(gamma ** k * rewards[k] for k in range(t, len(rewards))) for t in range(len(rewards))]


def returns_reversed(rewards, gamma):
    """The right returns in reverse order (returns[0] holds G_{T-1})."""
    return list(reversed(discounted_returns(list(rewards), gamma)))


def forgotten_gamma_returns(rewards, gamma):
    return discounted_returns(list(rewards), 1.0)


def normalised_returns(rewards, gamma):
    """The returns normalised to mean 0 and standard deviation 1 (the task asks for the raw G_t)."""
    return normalised(discounted_returns(list(rewards), gamma))


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("rewards", types=("list", "ndarray"), elements=("int", "float"), lengths=(0, 6), values=(-3, 5)),
    Arg("gamma", types=("float", "int"), values=(0.0, 1.0), boundaries=(0.0, 1.0)),
)


@st.composite
def _domain_cases(draw):
    rewards, gamma = DOMAIN
    kind, element = draw_container(draw, rewards), draw(st.sampled_from(rewards.elements))
    values = [draw_element(draw, rewards, element) for _ in range(draw_length(draw, rewards))]
    return {"rewards": values, "gamma": draw_scalar(draw, gamma, choices=DISCOUNTS), "types": {"rewards": kind}}


def _rewards_build(case):
    return (typed(case, "rewards"), case["gamma"]), {}


def _rewards_code(case):
    return ["import numpy as np", typed_code(case, "rewards"), f"discounted_returns(rewards, {lit(case['gamma'])})"]


RETURNS = FunctionSpec(
    name="discounted_returns",
    signature="discounted_returns(rewards, gamma)",
    build=_rewards_build,
    code=_rewards_code,
    reference=lambda rewards, gamma: discounted_returns(list(rewards), gamma),
    output=Vector(name="the returns", element="returns[{0}] (G_{0})", length_rule="one G_t per reward"),
    mistakes=(
        Mistake("forward_returns", "returns accumulated forward: G = r + gamma * G run from t = 0 upward sums what "
                "came *before* t; G_t sums the rewards from t onward, so the loop must run backward "
                "(t = T-1 down to 0)",
                returns_forward),
        Mistake("reversed_order", "the returns are in reverse order: returns[0] must be G_0 (after a backward loop, "
                "reverse the list or insert at the front)", returns_reversed),
        Mistake("without_current_reward", "G_t left out r_t (off by one): G_t = r_t + gamma r_{t+1} + ..., it starts "
                "with the reward of step t itself", returns_without_current),
        Mistake("absolute_discount", "the discount was counted from the start of the episode (gamma^k r_k); inside G_t "
                "the power restarts at 0: G_t = sum_k gamma^k r_{t+k}", returns_absolute_discount),
        Mistake("forgotten_gamma", "gamma was forgotten: these are the undiscounted sums; G_t = r_t + gamma G_{t+1}",
                forgotten_gamma_returns),
        Mistake("gamma_power_plus_one", "gamma^(t+1) was used where gamma^t is meant: every reward is discounted once "
                "too often; the first reward of G_t, r_t, has weight gamma^0 = 1", shifted_power_returns),
        Mistake("normalised_returns", "the returns were normalised (mean 0, standard deviation 1); the task asks for "
                "the raw returns G_t", normalised_returns),
    ),
)

_RETURNS_HINT = ("G_t = r_t + gamma r_{t+1} + gamma^2 r_{t+2} + ... = r_t + gamma G_{t+1}, "
                 "computed backward from G_T = 0.")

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
        Check("domain", "the whole declared domain: lists and arrays, int and float rewards, T = 0 and 1, "
              "gamma = 0 and 1", 2, RETURNS, _RETURNS_HINT + " rewards may be a list or an array of ints or floats.",
              CH[4], strategy=_domain_cases(), max_examples=60),
    ),
)
