r"""Exercise 13, the leave-one-out (RLOO) group baseline: ``rloo_advantages(rewards)``; the reference is
:func:`reinforce_edu.baselines.rloo_advantages`."""

from __future__ import annotations

from functools import partial

import numpy as np

from ...baselines import rloo_advantages
from ..outputs import Returns, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import contract, given_as, group


def _others(rewards, divisor=-1):
    """The mean of the other rewards of each member: their sum over K - 1 (or over K, ``divisor=0``)."""
    r = np.asarray(rewards, dtype=np.float64)
    return r, (r.sum() - r) / (len(r) + divisor)


RLOO = FunctionSpec(
    "rloo_advantages", "rloo_advantages(rewards)", (Param("rewards", "array", containers=("ndarray", "list")),),
    rloo_advantages, Vector(name="the advantages", element="advantages[{0}]",
                            length_rule="one advantage per member of the group"), Returns("array"),
    mistakes=(
        Mistake("including_self", "the baseline included the episode's own reward (r_i - mean of the whole group); "
                "leave-one-out averages the *other* K - 1 rewards",
                lambda rewards: np.asarray(rewards, dtype=np.float64) - np.mean(rewards)),
        Mistake("divided_by_group_size", "the sum of the others was divided by K; there are K - 1 others",
                lambda rewards: np.subtract(*_others(rewards, divisor=0))),
        Mistake("sign", "the sign is flipped: A_i = r_i - baseline", lambda rewards: -rloo_advantages(rewards)),
        Mistake("baseline_only", "this is the baseline mean_{j != i} r_j; the advantage is r_i minus it",
                lambda rewards: _others(rewards)[1]),
    ),
)

_RLOO = "A_i = r_i - (1 / (K - 1)) sum_{j != i} r_j: each episode is compared with the mean of the others."

EX13 = Exercise(
    13, "rloo_baseline", "rloo_baseline", "The leave-one-out (RLOO) group baseline", (CH[13],), (RLOO,),
    (
        Check("worked_example", "the group (1, 0, 0, 1), and (1, 0, 0, 0)", 1, RLOO,
              "For (1, 0, 0, 1): A_0 = 1 - (0 + 0 + 1) / 3 = 2/3.", CH[13],
              examples=({"rewards": [1.0, 0.0, 0.0, 1.0]}, {"rewards": [1.0, 0.0, 0.0, 0.0]})),
        Check("leave_one_out", "random groups of 2 to 6 rewards", 4, RLOO, _RLOO, CH[13],
              generator=partial(group, sizes=(2, 6), low=0, high=3, equal=False)),
        Check("pairs", "groups of two: A = (r_0 - r_1, r_1 - r_0)", 1, RLOO, _RLOO, CH[13],
              generator=partial(group, sizes=(2, 2), low=-3, high=3)),
        given_as("list", RLOO, CH[13], group),
        Check("domain", "the whole domain: arrays and lists, int rewards, groups of two and of 50, equal rewards, "
              "rewards up to 1000", 2, RLOO, _RLOO, CH[13],
              examples=({"rewards": [3, 3]}, {"rewards": [float(k % 4) for k in range(50)]},
                        {"rewards": [1000.0, -1000.0, 250.0]}), generator=group, count=30),
        contract(RLOO, CH[13], generator=group, examples=({"rewards": [1.5, 0.0, 2.0]},)),
    ),
)
