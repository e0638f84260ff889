r"""Exercise 13, the leave-one-out (RLOO) group baseline: ``rloo_advantages(rewards)``.

The reference is :func:`reinforce_edu.baselines.rloo_advantages`; the known mistakes are the own reward
included, a division by the group size, the sign, the baseline returned.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...baselines import rloo_advantages
from ...strategies import Arg, small_ints
from ..outputs import Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import group_build, group_code_for, group_domain_cases


def rloo_including_self(rewards):
    """r_i - mean of the whole group (the episode's own reward included)."""
    r = np.asarray(rewards, dtype=np.float64)
    return r - r.mean()


def rloo_divide_by_group(rewards):
    r""":math:`r_i - \frac{1}{G}\sum_{j \ne i} r_j`: divided by G instead of G - 1."""
    r = np.asarray(rewards, dtype=np.float64)
    return r - (r.sum() - r) / len(r)


def rloo_sign(rewards):
    return -rloo_advantages(rewards)


def rloo_baseline_only(rewards):
    """The baseline mean_{j != i} r_j itself instead of the advantage."""
    r = np.asarray(rewards, dtype=np.float64)
    return (r.sum() - r) / (len(r) - 1)


#: The domain of each argument, declared once: every check draws from it (``group_domain_cases`` from all of it).
DOMAIN = (
    Arg("rewards", types=("ndarray", "list"), elements=("int", "float"), lengths=(2, 8), values=(-3, 5),
        special=('all_equal',)),
)


RLOO = FunctionSpec(
    name="rloo_advantages",
    signature="rloo_advantages(rewards)",
    build=group_build,
    code=group_code_for("rloo_advantages"),
    reference=rloo_advantages,
    output=Vector(name="the advantages", element="advantages[{0}]",
                  length_rule="one advantage per member of the group"),
    mistakes=(
        Mistake("including_self", "the baseline included the episode's own reward (r_i - mean of the whole group); "
                "leave-one-out averages the *other* G - 1 rewards", rloo_including_self),
        Mistake("divided_by_group_size", "the sum of the others was divided by G; there are G - 1 others",
                rloo_divide_by_group),
        Mistake("sign", "the sign is flipped: A_i = r_i - baseline", rloo_sign),
        Mistake("baseline_only", "this is the baseline mean_{j != i} r_j; the advantage is r_i minus it",
                rloo_baseline_only),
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
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(min_value=0, max_value=3),
                                                                  min_size=2, max_size=6)})),
        Check("pairs", "groups of two: A = (r_0 - r_1, r_1 - r_0)", 1, RLOO, _RLOO, CH[13],
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(min_value=-3, max_value=3),
                                                                  min_size=2, max_size=2)})),
        Check("list_input", "rewards given as a Python list", 1, RLOO, "rewards may be a list.", CH[13], hidden=True,
              strategy=st.fixed_dictionaries({"rewards": st.lists(small_ints(min_value=-3, max_value=5),
                                                                  min_size=2, max_size=8),
                                              "list": st.just(True)})),
        Check("domain", "the whole declared domain: arrays and lists, int rewards, groups of two, equal rewards", 2,
              RLOO, _RLOO, CH[13], strategy=group_domain_cases(DOMAIN), max_examples=60),
    ),
)
