r"""Exercise 7, ``softmax(logits)`` and ``sample_action(probs, u)``; the references are
:func:`reinforce_edu.softmax.softmax` and a plain inverse-CDF loop; the mistakes overflow or misplace the CDF."""

from __future__ import annotations

import numpy as np

from ...softmax import softmax
from ..domains import distribution
from ..outputs import Index, Returns, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import UNSTABLE_SHIFTS, contract, softmax_shifted, spread_logits

#: The largest u below 1.  With ten probabilities 0.1 the running total is 1 - 2^-53 = LAST_U: no step is above u.
LAST_U = float(np.nextafter(1.0, 0.0))


def sample_action(probs, u, *, strict=True, end="last_positive"):
    r"""Inverse-CDF sampling: the first action :math:`a` with :math:`u < \sum_{b \le a} \pi(b)`.

    When rounding leaves the total at or below ``u`` (``probs = [0.1] * 10 + [0.0]``, ``u = 1 - 2^-53``) no step
    is above ``u``: the last action of positive probability is returned (never an action of probability 0), as
    :func:`reinforce_edu.sampling.sample_action` does.  ``strict`` and ``end`` switch on known mistakes.
    """
    total = 0.0
    for action, p in enumerate(probs):
        total += float(p)
        if u < total or (not strict and u <= total):
            return action
    positive = [a for a, p in enumerate(probs) if p > 0]
    return {"last_positive": positive[-1], "last": len(probs) - 1, "first": 0}[end]


SOFTMAX = FunctionSpec(
    "softmax", "softmax(logits)", (Param("logits", "array", containers=("ndarray", "list")),), softmax,
    Vector(name="the probabilities", element="probs[{0}]", length_rule="one probability per logit"), Returns("array"),
    mistakes=tuple(Mistake(key, text, lambda z, shift=shift: softmax_shifted(z, shift))
                   for key, shift, text in UNSTABLE_SHIFTS)
    + (Mistake("not_normalised", "the exponentials were not divided by their sum",
               lambda z: np.exp(np.asarray(z, dtype=np.float64) - np.max(z))),),
)

SAMPLE_ACTION = FunctionSpec(
    "sample_action", "sample_action(probs, u)", (Param("probs", "array"), Param("u")),
    sample_action, Index(name="the action"), Returns("int"),
    mistakes=(
        Mistake("inclusive_boundary", "u <= cdf was used; the rule is the first a with u < pi(0) + ... + pi(a) "
                "(strictly), so an action of probability 0 is never chosen",
                lambda probs, u: sample_action(probs, u, strict=False)),
        Mistake("zero_probability_at_the_end", "the last action was returned when rounding left the total of the "
                "probabilities at or below u, but it has probability 0: return the last action of positive "
                "probability", lambda probs, u: sample_action(probs, u, end="last")),
        Mistake("off_by_one", "the index is one too large",
                lambda probs, u: min(sample_action(probs, u) + 1, len(probs) - 1)),
        Mistake("first_at_the_end", "action 0 was returned when no cumulative sum is above u (np.argmax of an "
                "all-False array is 0): return the last action of positive probability",
                lambda probs, u: sample_action(probs, u, end="first")),
    ),
)


def _logits(d, *, how="any", sizes=(1, 5)):
    """Small logits, logits near +-1000 (exp(z) overflows), or logits far apart with the largest anywhere."""
    how = d.choice(("small", "offset", "spread")) if how == "any" else how
    if how == "spread":
        return {"logits": spread_logits(d, low=max(2, sizes[0]), high=sizes[1])}
    values = [d.integer(-3, 3) for _ in range(d.integer(*sizes))]
    if how == "offset":
        values = [v + d.choice((800, -800, 1000)) for v in values]
    return {"logits": [float(v) for v in values] if d.boolean() else values}


def _samples(d, *, dyadic=None):
    """A distribution and u: eighths with u on the CDF's steps, or tenths (not exact in binary) with u between them."""
    if dyadic if dyadic is not None else d.boolean():
        probs = distribution(d, min_actions=1, max_actions=4)
        steps = [sum(probs[:k + 1]) for k in range(len(probs) - 1)]
        return {"probs": probs, "u": d.choice([s for s in steps if s < 1] + [0.0, 0.5, 0.3])}
    n = d.integer(1, 5)
    weights = [d.integer(0, 4) for _ in range(n)]
    weights[d.integer(0, n - 1)] += 1
    probs = [w / sum(weights) for w in weights]
    steps = [0.0] + [float(c) for c in np.cumsum(probs)]
    k = d.choice([a for a in range(n) if probs[a] > 0])
    return {"probs": probs, "u": (steps[k] + steps[k + 1]) / 2}


def _zero_step(d):
    """Eighths with an action of probability 0, and u on the CDF step where that action would start."""
    probs = distribution(d, min_actions=2, max_actions=5)
    zero = d.integer(0, len(probs) - 1)
    probs[(zero + 1) % len(probs)] += probs[zero]
    probs[zero] = 0.0
    return {"probs": probs, "u": min(sum(probs[:zero]), 0.875)}


_CDF = "Return the first action a with u < pi(0) + ... + pi(a); an action with pi(a) = 0 is never returned."
_TENTHS = [0.1] * 10 + [0.0]
_ENDS = ({"probs": _TENTHS, "u": LAST_U}, {"probs": [0.7, 0.2, 0.1, 0.0], "u": LAST_U},
         {"probs": [1.0], "u": 0.0}, {"probs": [0.1, 0.2, 0.7], "u": 0.15}, {"probs": [0.5, 0.5], "u": 0})

EX07 = Exercise(
    7, "softmax_policy", "softmax_policy", "Softmax probabilities and sampling an action", (CH[7], CH[8]),
    (SOFTMAX, SAMPLE_ACTION),
    (
        Check("softmax_values", "softmax of small logits", 2, SOFTMAX,
              "softmax(z)_a = exp(z_a) / sum_b exp(z_b): positive, summing to 1.", CH[8],
              generator=lambda d: _logits(d, how="small")),
        Check("softmax_large_logits", "softmax of logits near +-1000 (numerical stability)", 2, SOFTMAX,
              "exp(1000) overflows to inf; compute exp(z - max(z)) instead, which gives the same softmax.", CH[8],
              generator=lambda d: _logits(d, how="offset", sizes=(1, 4))),
        Check("sample_action_cdf", "inverse-CDF sampling, u on and between the CDF steps", 3, SAMPLE_ACTION,
              _CDF + " u in [0, 0.4) gives action 0 when pi(0) = 0.4.", CH[7],
              generator=lambda d: _samples(d, dyadic=True)),
        Check("sample_action_zero_probability", "actions of probability 0 are never sampled", 1, SAMPLE_ACTION,
              "An action with pi(a) = 0 is never returned.", CH[7], hidden=True, generator=_zero_step,
              examples=({"probs": [0.0, 1.0], "u": 0.0}, {"probs": [0.5, 0.0, 0.5], "u": 0.5},
                        {"probs": [0.0, 0.25, 0.0, 0.75], "u": 0.25}, {"probs": [0.25, 0.75, 0.0], "u": 0.875})),
        Check("softmax_domain", "softmax on the whole domain: lists and arrays, int logits, one logit, logits far "
              "apart with the largest first, in the middle or last", 2, SOFTMAX,
              "softmax(z) = exp(z - max z) / sum exp(z - max z) for any 1-d list or array, of ints or floats: every "
              "exponent is <= 0, so nothing overflows.", CH[8],
              examples=({"logits": [1500.0, 0.0]}, {"logits": [0.0, 2000.0, 1.0]}, {"logits": [-3.0, 0.0, 1800.0]},
                        {"logits": [5]}), generator=_logits, count=30),
        Check("sample_action_domain", "sample_action on the whole domain: one action, u = 0 (an int too), "
              "probabilities such as 0.1 that binary floats cannot hold, the end of the CDF", 1, SAMPLE_ACTION,
              _CDF + " When rounding leaves the total at or below u, return the last action of positive probability.",
              CH[7], examples=_ENDS, generator=_samples, count=30),
        contract(SOFTMAX, CH[8], name="softmax_contract", generator=_logits,
                 examples=({"logits": [1.0, 2.0, 3.0]},)),
        contract(SAMPLE_ACTION, CH[7], name="sample_action_contract", generator=_samples),
    ),
)
