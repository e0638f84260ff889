r"""Exercise 17, the variance-optimal baseline of a one-step softmax bandit: ``optimal_baseline(logits, rewards)``.

The reference is the score-weighted mean
:math:`b^* = \sum_a \pi_a r_a \lVert e_a - \pi\rVert^2 / \sum_a \pi_a \lVert e_a - \pi\rVert^2`
(:func:`reinforce_edu.gradient_variance.optimal_baseline` on a one-state, one-step world gives the same
number; tests/test_grading_ex17.py checks it); the known mistakes are the value :math:`\sum_a \pi_a r_a`, the
norm not squared, the policy weights left out, the plain mean of the rewards.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...policies import softmax
from ...strategies import Arg, draw_container, draw_element, draw_length
from ..outputs import Number
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import typed, typed_code


def _parts(logits, rewards):
    probs = softmax(np.asarray(logits, dtype=np.float64))
    rewards = np.asarray(rewards, dtype=np.float64)
    squared = ((np.eye(len(probs)) - probs) ** 2).sum(axis=1)  # |onehot(a) - pi|^2, the squared score length
    return probs, rewards, squared


def optimal_baseline(logits, rewards):
    r""":math:`b^* = \mathbb{E}[r \lVert\nabla \log\pi\rVert^2] / \mathbb{E}[\lVert\nabla \log\pi\rVert^2]`."""
    probs, rewards, squared = _parts(logits, rewards)
    weights = probs * squared
    return float(weights @ rewards / weights.sum())


def baseline_value(logits, rewards):
    """The state value sum_a pi(a) r(a): the usual approximation, not the optimum."""
    probs, rewards, _ = _parts(logits, rewards)
    return float(probs @ rewards)


def baseline_norm_not_squared(logits, rewards):
    probs, rewards, squared = _parts(logits, rewards)
    weights = probs * np.sqrt(squared)
    return float(weights @ rewards / weights.sum())


def baseline_no_policy_weights(logits, rewards):
    """sum_a r_a |e_a - pi|^2 / sum_a |e_a - pi|^2: the expectation over the actions forgotten."""
    _, rewards, squared = _parts(logits, rewards)
    return float(squared @ rewards / squared.sum())


def baseline_mean_reward(logits, rewards):
    return float(np.mean(np.asarray(rewards, dtype=np.float64)))


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("logits", types=("list", "ndarray"), elements=("int", "float"), lengths=(2, 5), values=(-3, 3),
        boundaries=(0,)),
    Arg("rewards", types=("list", "ndarray"), elements=("int", "float"), lengths=(2, 5), values=(-3, 5),
        special=("all_equal",)),
)


@st.composite
def _domain_cases(draw):
    logits_arg, rewards_arg = DOMAIN
    size = draw_length(draw, logits_arg)
    element = draw(st.sampled_from(logits_arg.elements))
    logits = [draw_element(draw, logits_arg, element) for _ in range(size)]
    element = draw(st.sampled_from(rewards_arg.elements))
    rewards = [draw_element(draw, rewards_arg, element) for _ in range(size)]
    if draw(st.integers(0, 4)) == 0:
        rewards = [rewards[0]] * size
    return {"logits": logits, "rewards": rewards,
            "types": {"logits": draw_container(draw, logits_arg), "rewards": draw_container(draw, rewards_arg)}}


@st.composite
def _bandits(draw, min_size=2, max_size=5, as_list=False):
    size = draw(st.integers(min_size, max_size))
    logits = draw(st.lists(st.integers(-8, 8).map(lambda k: k / 4), min_size=size, max_size=size))
    rewards = draw(st.lists(st.integers(-3, 5).map(float), min_size=size, max_size=size).filter(
        lambda r: len(set(r)) > 1))
    case = {"logits": logits, "rewards": rewards}
    if as_list:
        case["list"] = True
    return case


def _build(case):
    return (typed(case, "logits", "ndarray"), typed(case, "rewards", "ndarray")), {}


def _code(case):
    return ["import numpy as np", typed_code(case, "logits", "ndarray"), typed_code(case, "rewards", "ndarray"),
            "optimal_baseline(logits, rewards)"]


OPTIMAL_BASELINE = FunctionSpec(
    name="optimal_baseline",
    signature="optimal_baseline(logits, rewards)",
    build=_build,
    code=_code,
    reference=optimal_baseline,
    output=Number(name="b*"),
    mistakes=(
        Mistake("value", "this is the value sum_a pi(a) r(a), the usual baseline; the variance-optimal one weights "
                "each action also by the squared length |onehot(a) - pi|^2 of its score", baseline_value),
        Mistake("norm_not_squared", "the weights use |onehot(a) - pi|; the variance is quadratic, so the weights "
                "are the *squared* lengths |onehot(a) - pi|^2", baseline_norm_not_squared),
        Mistake("no_policy_weights", "the probabilities pi(a) are missing: both expectations are over the action "
                "drawn from pi", baseline_no_policy_weights),
        Mistake("mean_reward", "this is the plain mean of the rewards", baseline_mean_reward),
    ),
)

_BSTAR = ("b* = sum_a pi(a) r(a) |onehot(a) - pi|^2 / sum_a pi(a) |onehot(a) - pi|^2, with pi = softmax(logits): "
          "the rewards averaged with weights pi(a) times the squared length of the score.")

EX17 = Exercise(
    17, "optimal_baseline", "optimal_baseline", "The variance-optimal baseline", (CH[13],), (OPTIMAL_BASELINE,),
    (
        Check("worked_example", "logits (0, 1) with rewards (1, 0), and three actions", 1, OPTIMAL_BASELINE,
              "With two actions b* = pi(a_1) r(a_0) + pi(a_0) r(a_1): the probabilities are swapped.", CH[13],
              examples=({"logits": [0.0, 1.0], "rewards": [1.0, 0.0]},
                        {"logits": [0.0, 1.0, -0.5], "rewards": [1.0, 0.0, 3.0]})),
        Check("random_bandits", "random small bandits, 2 to 5 actions", 4, OPTIMAL_BASELINE, _BSTAR, CH[13],
              strategy=_bandits()),
        Check("two_actions", "two actions: b* = pi_1 r_0 + pi_0 r_1", 1, OPTIMAL_BASELINE, _BSTAR, CH[13],
              strategy=_bandits(max_size=2)),
        Check("list_input", "logits and rewards given as Python lists", 1, OPTIMAL_BASELINE,
              "logits and rewards may be lists.", CH[13], hidden=True, strategy=_bandits(as_list=True)),
        Check("domain", "the whole declared domain: arrays and lists, int values, two actions, equal rewards", 2,
              OPTIMAL_BASELINE, _BSTAR, CH[13], strategy=_domain_cases(), max_examples=60),
    ),
)
