r"""Exercise 17, the variance-optimal baseline of a one-step softmax bandit: ``optimal_baseline(logits, rewards)``;
the reference is the score-weighted mean (tests/test_grading_ex17.py checks it against the library's exact one)."""

from __future__ import annotations

import numpy as np

from ...softmax import softmax
from ..outputs import Number, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import contract, given_as, softmax_shifted


def _baseline(logits, rewards, *, power=2.0, policy_weights=True, shift="max"):
    """The score-weighted mean with one mistake: the norm's power, no pi(a) weights, another softmax shift."""
    probs = softmax(np.asarray(logits, dtype=np.float64)) if shift == "max" else softmax_shifted(logits, shift)
    rewards = np.asarray(rewards, dtype=np.float64)
    norms = np.sqrt(((np.eye(len(probs)) - probs) ** 2).sum(axis=1))  # |onehot(a) - pi|, the score's length
    weights = (probs if policy_weights else 1.0) * norms ** power
    with np.errstate(invalid="ignore"):
        return float(weights @ rewards / weights.sum())


def optimal_baseline(logits, rewards):
    r""":math:`b^* = \mathbb{E}[r \lVert\nabla \log\pi\rVert^2] / \mathbb{E}[\lVert\nabla \log\pi\rVert^2]`."""
    return _baseline(logits, rewards)


def baseline_value(logits, rewards):
    """The state value sum_a pi(a) r(a): the usual approximation, not the optimum."""
    return _baseline(logits, rewards, power=0.0)


OPTIMAL_BASELINE = FunctionSpec(
    "optimal_baseline", "optimal_baseline(logits, rewards)",
    (Param("logits", "array", containers=("ndarray", "list")), Param("rewards", "array", containers=("ndarray",
                                                                                                      "list"))),
    optimal_baseline, Number(name="b*"), Returns("float"),
    mistakes=(
        Mistake("value", "this is the value sum_a pi(a) r(a), the usual baseline; the variance-optimal one weights "
                "each action also by the squared length |onehot(a) - pi|^2 of its score", baseline_value),
        Mistake("norm_not_squared", "the weights use |onehot(a) - pi|; the variance is quadratic, so the weights "
                "are the *squared* lengths |onehot(a) - pi|^2", lambda z, r: _baseline(z, r, power=1.0)),
        Mistake("no_policy_weights", "the probabilities pi(a) are missing: both expectations are over the action "
                "drawn from pi", lambda z, r: _baseline(z, r, policy_weights=False)),
        Mistake("mean_reward", "this is the plain mean of the rewards",
                lambda z, r: float(np.mean(np.asarray(r, dtype=np.float64)))),
        Mistake("overflow", "exp(z) overflowed (logits near 1000): compute softmax from z - max(z)",
                lambda z, r: _baseline(z, r, shift="none")),
    ),
)


def _bandits(d, *, sizes=(2, 5), offsets=(0.0,), spread=2):
    """Logits (quarters within +-``spread``, plus an offset), rewards not all equal (ints or floats)."""
    size = d.integer(*sizes)
    offset = d.choice(offsets)
    logits = [k / 4 + offset for k in (d.integer(-4 * spread, 4 * spread) for _ in range(size))]
    rewards = [d.integer(-3, 5) for _ in range(size)]
    if len(set(rewards)) == 1:
        rewards[-1] += 1
    return {"logits": logits, "rewards": [float(r) for r in rewards] if d.boolean() else rewards}


def _anything(d):
    """The whole domain: logits near +-1000, spread up to 20 (the largest anywhere), equal rewards sometimes."""
    case = _bandits(d, sizes=(2, 8), offsets=(0.0, 1000.0, -1000.0), spread=d.choice((2, 10)))
    if d.integer(0, 4) == 0:
        case["rewards"] = [case["rewards"][0]] * len(case["rewards"])
    return case


_BSTAR = ("b* = sum_a pi(a) r(a) |onehot(a) - pi|^2 / sum_a pi(a) |onehot(a) - pi|^2, with pi = softmax(logits): "
          "the rewards averaged with weights pi(a) times the squared length of the score (compute pi from "
          "z - max(z): the logits may be near 1000).")

EX17 = Exercise(
    17, "optimal_baseline", "optimal_baseline", "The variance-optimal baseline", (CH[13],), (OPTIMAL_BASELINE,),
    (
        Check("worked_example", "logits (0, 1) with rewards (1, 0), and three actions", 1, OPTIMAL_BASELINE,
              "With two actions b* = pi(a_1) r(a_0) + pi(a_0) r(a_1): the probabilities are swapped.", CH[13],
              examples=({"logits": [0.0, 1.0], "rewards": [1.0, 0.0]},
                        {"logits": [0.0, 1.0, -0.5], "rewards": [1.0, 0.0, 3.0]})),
        Check("random_bandits", "random small bandits, 2 to 5 actions", 4, OPTIMAL_BASELINE, _BSTAR, CH[13],
              generator=_bandits),
        Check("two_actions", "two actions: b* = pi_1 r_0 + pi_0 r_1", 1, OPTIMAL_BASELINE, _BSTAR, CH[13],
              generator=lambda d: _bandits(d, sizes=(2, 2))),
        given_as("list", OPTIMAL_BASELINE, CH[13], _bandits),
        Check("domain", "the whole domain: arrays and lists, int values, two actions and eight, equal rewards, logits "
              "near 1000 and 20 apart", 2, OPTIMAL_BASELINE, _BSTAR, CH[13],
              examples=({"logits": [1000.0, 1001.0], "rewards": [1, 0]}, {"logits": [0, 20, 3], "rewards": [2, 2, 2]},
                        {"logits": [-1000.0, -1020.0, -1005.0], "rewards": [1.0, 5.0, -3.0]}),
              generator=_anything, count=30),
        contract(OPTIMAL_BASELINE, CH[13], generator=_bandits,
                 examples=({"logits": [0.5, 1.0], "rewards": [1.0, 0.0]},)),
    ),
)
