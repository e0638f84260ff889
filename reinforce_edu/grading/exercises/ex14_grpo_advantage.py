r"""Exercise 14, GRPO's group-normalised advantage: ``grpo_advantages(rewards)``; the reference is
:func:`reinforce_edu.group_estimators.grpo_advantages`."""

from __future__ import annotations

import numpy as np

from ...group_estimators import grpo_advantages as library_grpo_advantages
from ..outputs import Returns, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import contract, given_as, group


def grpo_advantages(rewards):
    r"""GRPO's group-normalised advantages :math:`(r_i - \bar r) / (\mathrm{std}(r) + 10^{-4})` (sample std).

    The library's implementation, :func:`reinforce_edu.group_estimators.grpo_advantages`.
    """
    return library_grpo_advantages(np.asarray([float(x) for x in rewards]))


def _normalised(rewards, *, ddof=1, eps=1e-4, inside=False, centre=True, divide=True):
    """GRPO's advantage with one mistake: ddof, no epsilon, the epsilon inside the root, no centring, no division."""
    r = np.asarray(rewards, dtype=np.float64)
    spread = np.sqrt(r.var(ddof=ddof) + eps) if inside else r.std(ddof=ddof) + eps
    with np.errstate(invalid="ignore", divide="ignore"):
        return (r - r.mean() * centre) / (spread if divide else 1.0)


def _variant(**switches):
    return lambda rewards: _normalised(rewards, **switches)


GRPO = FunctionSpec(
    "grpo_advantages", "grpo_advantages(rewards)", (Param("rewards", "array", containers=("ndarray", "list")),),
    grpo_advantages, Vector(name="the advantages", element="advantages[{0}]",
                            length_rule="one advantage per member of the group"), Returns("array"),
    mistakes=(
        Mistake("population_std", "the population standard deviation (ddof = 0) was used; GRPO's code uses the "
                "sample standard deviation of the group (ddof = 1)", _variant(ddof=0)),
        Mistake("no_eps", "the epsilon 1e-4 is missing from the denominator: a group whose answers all score the "
                "same divides 0 by 0", _variant(eps=0.0)),
        Mistake("eps_inside_sqrt", "the epsilon is inside the square root (sqrt(var + eps)); GRPO adds it to the "
                "standard deviation: (r_i - mean) / (std + 1e-4)", _variant(inside=True)),
        Mistake("not_centred", "the group mean was not subtracted: A_i = (r_i - mean) / (std + eps)",
                _variant(centre=False)),
        Mistake("centred_only", "the division by the standard deviation is missing (that is Dr. GRPO's "
                "advantage, not GRPO's)", _variant(divide=False)),
    ),
)


def _offset(d):
    """A group of rewards near 0 or shifted by 1e6 (there E[r^2] - E[r]^2 loses the variance's digits)."""
    case = group(d)
    shift = d.choice((0, 1_000_000))
    return {"rewards": [r + shift for r in case["rewards"]]}


_GRPO = ("A_i = (r_i - mean(r)) / (std(r) + 1e-4), with the sample standard deviation (ddof = 1) of the group, "
         "computed from the deviations r_i - mean(r) (not as E[r^2] - E[r]^2, which cancels for large rewards).")

EX14 = Exercise(
    14, "grpo_advantage", "grpo_advantage", "GRPO's group-normalised advantage", (CH[15],), (GRPO,),
    (
        Check("worked_example", "the group (1, 0, 0, 0)", 1, GRPO,
              "For (1, 0, 0, 0): mean 1/4, sample std 1/2, so A_0 = (3/4) / (1/2 + 1e-4).", CH[15],
              examples=({"rewards": [1.0, 0.0, 0.0, 0.0]},)),
        Check("normalised", "random groups of 2 to 6 rewards, not all equal", 4, GRPO, _GRPO, CH[15],
              generator=lambda d: _unequal(group(d, sizes=(2, 6), low=0, high=3, equal=False))),
        Check("all_equal", "groups where every answer has the same reward (no signal: all zeros)", 2, GRPO, _GRPO,
              CH[15], generator=lambda d: {"rewards": [float(d.integer(-2, 3))] * d.integer(2, 5)}),
        given_as("list", GRPO, CH[15], group),
        Check("domain", "the whole domain: arrays and lists, int rewards, groups of two and of 50, equal rewards, "
              "rewards near 1e6", 2, GRPO, _GRPO, CH[15],
              examples=({"rewards": [1e6 + 1, 1e6, 1e6, 1e6 + 3]}, {"rewards": [1e6 + 0.5] * 4},
                        {"rewards": [float(k % 3) for k in range(50)]}), generator=_offset, count=30),
        contract(GRPO, CH[15], generator=group, examples=({"rewards": [1.5, 0.0, 2.0]},)),
    ),
)


def _unequal(case):
    """The group with its last reward moved when all are equal (the normalised check's groups have a spread)."""
    rewards = case["rewards"]
    if len(set(rewards)) == 1:
        rewards = rewards[:-1] + [rewards[-1] + 1]
    return {"rewards": rewards}
