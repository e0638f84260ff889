r"""Exercise 14, GRPO's group-normalised advantage: ``grpo_advantages(rewards)``.

The reference is :func:`reinforce_edu.group_estimators.grpo_advantages`; the known mistakes are the population
std, no epsilon, no centring, no division.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...group_estimators import grpo_advantages as library_grpo_advantages
from ...strategies import Arg, small_ints
from ..outputs import Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import group_build, group_code_for, group_domain_cases


def grpo_advantages(rewards):
    r"""GRPO's group-normalised advantages :math:`(r_i - \bar r) / (\mathrm{std}(r) + 10^{-4})` (sample std).

    The library's implementation, :func:`reinforce_edu.group_estimators.grpo_advantages`.
    """
    return library_grpo_advantages(np.asarray([float(x) for x in rewards]))


def grpo_population_std(rewards):
    """Divided by the population standard deviation (ddof = 0) instead of the sample one."""
    r = np.asarray(rewards, dtype=np.float64)
    return (r - r.mean()) / (r.std() + 1e-4)


def grpo_no_eps(rewards):
    """No epsilon in the denominator (0/0 = nan when every answer scores the same)."""
    r = np.asarray(rewards, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (r - r.mean()) / r.std(ddof=1)


def grpo_eps_inside_sqrt(rewards):
    """sqrt(variance + eps) instead of std + eps: the epsilon inside the square root."""
    r = np.asarray(rewards, dtype=np.float64)
    return (r - r.mean()) / np.sqrt(r.var(ddof=1) + 1e-4)


def grpo_not_centred(rewards):
    """Divided by the standard deviation without subtracting the group mean."""
    r = np.asarray(rewards, dtype=np.float64)
    return r / (r.std(ddof=1) + 1e-4)


def grpo_centred_only(rewards):
    """The group mean subtracted but no division by the standard deviation (Dr. GRPO's advantage)."""
    r = np.asarray(rewards, dtype=np.float64)
    return r - r.mean()


#: The domain of each argument, declared once: every check draws from it (``group_domain_cases`` from all of it).
DOMAIN = (
    Arg("rewards", types=("ndarray", "list"), elements=("int", "float"), lengths=(2, 8), values=(-3, 5),
        special=('all_equal', 'not_all_equal')),
)


GRPO = FunctionSpec(
    name="grpo_advantages",
    signature="grpo_advantages(rewards)",
    build=group_build,
    code=group_code_for("grpo_advantages"),
    reference=grpo_advantages,
    output=Vector(name="the advantages", element="advantages[{0}]",
                  length_rule="one advantage per member of the group"),
    mistakes=(
        Mistake("population_std", "the population standard deviation (ddof = 0) was used; GRPO's code uses the "
                "sample standard deviation of the group (ddof = 1)", grpo_population_std),
        Mistake("no_eps", "the epsilon 1e-4 is missing from the denominator: a group whose answers all score the "
                "same divides 0 by 0", grpo_no_eps),
        Mistake("eps_inside_sqrt", "the epsilon is inside the square root (sqrt(var + eps)); GRPO adds it to the "
                "standard deviation: (r_i - mean) / (std + 1e-4)", grpo_eps_inside_sqrt),
        Mistake("not_centred", "the group mean was not subtracted: A_i = (r_i - mean) / (std + eps)",
                grpo_not_centred),
        Mistake("centred_only", "the division by the standard deviation is missing (that is Dr. GRPO's "
                "advantage, not GRPO's)", grpo_centred_only),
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
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(min_value=0, max_value=3),
                                                                  min_size=2, max_size=6)
                                              .filter(lambda r: len(set(r)) > 1)})),
        Check("all_equal", "groups where every answer has the same reward (no signal: all zeros)", 2, GRPO, _GRPO,
              CH[15], strategy=st.fixed_dictionaries({"rewards": st.integers(-2, 3).flatmap(
                  lambda r: st.lists(st.just(float(r)), min_size=2, max_size=5))})),
        Check("list_input", "rewards given as a Python list", 1, GRPO, "rewards may be a list.", CH[15], hidden=True,
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(min_value=-3, max_value=5),
                                                                  min_size=2, max_size=8),
                                              "list": st.just(True)})),
        Check("domain", "the whole declared domain: arrays and lists, int rewards, groups of two, equal rewards", 2,
              GRPO, _GRPO, CH[15], strategy=group_domain_cases(DOMAIN), max_examples=60),
    ),
)
