r"""Exercise 2, discounted returns computed backward: ``discounted_returns(rewards, gamma)``; the reference is
:func:`reinforce_edu.returns.discounted_returns`; the mistakes are the classic slips in G_t."""

from __future__ import annotations

from functools import partial

from ...returns import discounted_returns
from ..domains import DISCOUNTS
from ..outputs import Returns, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import (
    LONG_REWARDS,
    contract,
    given_as,
    normalised,
    returns_forward,
    returns_over_gamma_power,
    shifted_power_returns,
)


def returns_without_current(rewards, gamma):
    """G_{t+1} stored as G_t: the current reward r_t left out (an off-by-one)."""
    full = discounted_returns(list(rewards), gamma)
    return full[1:] + [0.0] if full else []


def returns_absolute_discount(rewards, gamma):
    r""":math:`\sum_{k \ge t} \gamma^k r_k`: the discount counted from the start of the episode (the sums of the
    terms from the end backward: one pass, as the grader calls it on inputs of thousands of steps)."""
    out, running = [], 0.0
    for k in reversed(range(len(rewards))):
        running += gamma ** k * float(rewards[k])
        out.append(running)
    return out[::-1]


RETURNS = FunctionSpec(
    "discounted_returns", "discounted_returns(rewards, gamma)",
    (Param("rewards", "array", containers=("list", "ndarray")), Param("gamma")),
    lambda rewards, gamma: discounted_returns(list(rewards), gamma),
    Vector(name="the returns", element="returns[{0}] (G_{0})", length_rule="one G_t per reward"), Returns("sequence"),
    mistakes=(
        Mistake("forward_returns", "returns accumulated forward: G = r + gamma * G run from t = 0 upward sums what "
                "came *before* t; G_t sums the rewards from t onward, so the loop must run backward "
                "(t = T-1 down to 0)", returns_forward),
        Mistake("reversed_order", "the returns are in reverse order: returns[0] must be G_0 (after a backward loop, "
                "reverse the list or insert at the front)",
                lambda rewards, gamma: list(reversed(discounted_returns(list(rewards), gamma)))),
        Mistake("without_current_reward", "G_t left out r_t (off by one): G_t = r_t + gamma r_{t+1} + ..., it starts "
                "with the reward of step t itself", returns_without_current),
        Mistake("absolute_discount", "the discount was counted from the start of the episode (gamma^k r_k); inside G_t "
                "the power restarts at 0: G_t = sum_k gamma^k r_{t+k}", returns_absolute_discount),
        Mistake("forgotten_gamma", "gamma was forgotten: these are the undiscounted sums; G_t = r_t + gamma G_{t+1}",
                lambda rewards, gamma: discounted_returns(list(rewards), 1.0)),
        Mistake("gamma_power_plus_one", "gamma^(t+1) was used where gamma^t is meant: every reward is discounted once "
                "too often; the first reward of G_t, r_t, has weight gamma^0 = 1", shifted_power_returns),
        Mistake("normalised_returns", "the returns were normalised (mean 0, standard deviation 1); the task asks for "
                "the raw returns G_t", lambda rewards, gamma: normalised(discounted_returns(list(rewards), gamma))),
        Mistake("over_gamma_power", "G_t was computed as (sum_k gamma^k r_k) / gamma^t: gamma^t underflows to 0 on a "
                "long episode (and is 0 when gamma = 0), which gives inf or nan; run the recursion "
                "G_t = r_t + gamma G_{t+1} backward instead", returns_over_gamma_power),
    ),
)


def _rewards(d, *, sizes=(0, 8), gammas=(1.0, *DISCOUNTS, 0.99, 1e-5, 1)):
    """Rewards (ints, or floats in quarters) and a gamma; gamma = 0 is the edge_cases check's."""
    size = d.integer(*sizes)
    rewards = d.numbers(size, -12, 20, 0.25) if d.boolean() else [d.integer(-3, 5) for _ in range(size)]
    return {"rewards": rewards, "gamma": d.choice(gammas)}


_RETURNS_HINT = ("G_t = r_t + gamma r_{t+1} + gamma^2 r_{t+2} + ... = r_t + gamma G_{t+1}, computed backward from "
                 "G_T = 0 (in a loop: episodes can be thousands of steps long).")

EX02 = Exercise(
    2, "returns", "returns", "Discounted returns, computed backward", (CH[3], CH[4]), (RETURNS,),
    (
        Check("notes_example", "the notes' trajectory: rewards -1, -1, -1, +5 give returns 2, 3, 4, 5", 1, RETURNS,
              "With gamma = 1, G_0 = -1 - 1 - 1 + 5 = 2, G_1 = 3, G_2 = 4, G_3 = 5.", CH[3],
              examples=({"rewards": [-1.0, -1.0, -1.0, 5.0], "gamma": 1.0},)),
        Check("undiscounted", "undiscounted returns (gamma = 1) of random reward lists", 3, RETURNS,
              "With gamma = 1, G_t = r_t + r_{t+1} + ... + r_{T-1}: the rewards from t onward.", CH[3],
              generator=partial(_rewards, sizes=(2, 6), gammas=(1.0,))),
        Check("discounted", "discounted returns (gamma < 1)", 3, RETURNS, _RETURNS_HINT, CH[4],
              generator=partial(_rewards, sizes=(1, 6), gammas=DISCOUNTS)),
        Check("edge_cases", "no rewards, one reward, gamma = 0", 1, RETURNS,
              "No rewards give no returns ([]); one reward r_0 gives [r_0]; with gamma = 0 each G_t is r_t.", CH[4],
              examples=({"rewards": [], "gamma": 0.9}, {"rewards": [3.0], "gamma": 0.9},
                        {"rewards": [1.0, 2.0, 3.0], "gamma": 0.0})),
        given_as("ndarray", RETURNS, CH[3], partial(_rewards, sizes=(0, 6), gammas=(1.0,))),
        Check("domain", "the whole domain: lists and arrays, int and float rewards, T = 0 and 1, episodes of "
              "thousands of steps, gamma = 1 and gamma so small that gamma^t underflows", 2, RETURNS, _RETURNS_HINT,
              CH[4], examples=({"rewards": LONG_REWARDS, "gamma": 0.5}, {"rewards": LONG_REWARDS, "gamma": 1},
                               {"rewards": [1] * 3000, "gamma": 0.99},
                               {"rewards": [1.0, 2.0, 3.0, 4.0], "gamma": 1e-200}), generator=_rewards, count=30),
        contract(RETURNS, CH[3], generator=lambda d: _rewards(d, sizes=(1, 8), gammas=(1.0,)),
                 examples=({"rewards": [1.5, -2.0, 3.0], "gamma": 1.0, "types": {"rewards": "ndarray"}},)),
    ),
)
