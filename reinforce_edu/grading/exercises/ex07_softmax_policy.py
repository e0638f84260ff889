r"""Exercise 7, softmax probabilities and sampling an action: ``softmax(logits)`` and ``sample_action(probs, u)``.

The reference is :func:`reinforce_edu.policies.softmax` and a plain inverse-CDF loop; the known mistakes are
overflow, no normalisation, ``u <= cdf``, an index one too large.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...policies import softmax
from ...strategies import Arg, distributions, draw_container, draw_element, draw_length, draw_scalar, small_ints
from ..cases import lit
from ..outputs import Index, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import softmax_naive, typed, typed_code


def sample_action(probs, u):
    r"""Inverse-CDF sampling: the first action :math:`a` with :math:`u < \sum_{b \le a} \pi(b)`.

    The same rule as :func:`reinforce_edu.sampling.sample_action` (the tests check it); the last
    action is returned when rounding leaves the total just below ``u``.
    """
    total = 0.0
    for action, p in enumerate(probs):
        total += float(p)
        if u < total:
            return action
    return len(probs) - 1


def softmax_without_normalising(logits):
    return np.exp(np.asarray(logits, dtype=np.float64) - np.max(logits))


def sample_action_inclusive(probs, u):
    """``u <= cdf`` instead of ``u < cdf``: wrong exactly on the boundaries."""
    total = 0.0
    for action, p in enumerate(probs):
        total += float(p)
        if u <= total:
            return action
    return len(probs) - 1


def sample_action_off_by_one(probs, u):
    """The action after the right one (the index of the first cdf value above u, plus one)."""
    return min(sample_action(probs, u) + 1, len(probs) - 1)


def softmax_shift_by_min(logits):
    """exp(z - min z) / sum: overflows when the logits are spread by more than about 709."""
    z = np.asarray(logits, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        e = np.exp(z - z.min())
        return e / e.sum()


#: The domain of each argument, declared once: every check draws from it (``_domain_*`` from all of it).
DOMAIN = (
    Arg("logits", types=("list", "ndarray"), elements=("int", "float"), lengths=(1, 5), values=(-3, 3),
        special=("overflow_spread", "huge_magnitude")),
    Arg("probs", types=("ndarray", "list"), elements=("float",), lengths=(1, 4), values=(0.0, 1.0)),
    Arg("u", types=("float", "int"), values=(0.0, 0.875), boundaries=(0.0,)),
)


@st.composite
def domain_logits(draw, arg=DOMAIN[0]):
    """Logits from the declared domain: small, shifted near +-1000 (exp(z) overflows), or spread by > 709."""
    kind, element = draw_container(draw, arg), draw(st.sampled_from(arg.elements))
    values = [draw_element(draw, arg, element) for _ in range(draw_length(draw, arg))]
    how = draw(st.sampled_from(("small", "offset", "spread")))
    if how == "offset":
        offset = draw(st.sampled_from((800, -800, 1000)))
        values = [v + (offset if element == "int" else float(offset)) for v in values]
    elif how == "spread" and len(values) > 1:
        values[-1] = values[-1] + (720 if element == "int" else 720.0)  # exp(z - min z) overflows
    return {"logits": values, "types": {"logits": kind}}


@st.composite
def _domain_samples(draw):
    probs_arg, u_arg = DOMAIN[1], DOMAIN[2]
    probs = draw(distributions(min_actions=1, max_actions=probs_arg.lengths[1]))
    cdf = [sum(probs[:k + 1]) for k in range(len(probs) - 1)]
    u = draw_scalar(draw, u_arg, choices=[c for c in cdf if c < 1] + [0.5, 0.3])
    return {"probs": probs, "u": u, "types": {"probs": draw_container(draw, probs_arg)}}


def _logits_build(case):
    return (typed(case, "logits", "ndarray"),), {}


def _softmax_code(case):
    return ["import numpy as np", typed_code(case, "logits", "ndarray"), "softmax(logits)"]


SOFTMAX = FunctionSpec(
    name="softmax",
    signature="softmax(logits)",
    build=_logits_build,
    code=_softmax_code,
    reference=softmax,
    output=Vector(name="the probabilities", element="probs[{0}]", length_rule="one probability per logit"),
    mistakes=(
        Mistake("shift_by_min", "exp(z - min(z)) overflowed: subtract max(z), so that every exponent is <= 0",
                softmax_shift_by_min),
        Mistake("overflow", "exp(z) overflowed: subtract max(z) first; softmax(z) = softmax(z - c) for any constant c",
                softmax_naive),
        Mistake("not_normalised", "the exponentials were not divided by their sum", softmax_without_normalising),
    ),
)


def _sample_build(case):
    return (typed(case, "probs", "ndarray"), case["u"]), {}


def _sample_code(case):
    return ["import numpy as np", typed_code(case, "probs", "ndarray"), f"sample_action(probs, u={lit(case['u'])})"]


SAMPLE_ACTION = FunctionSpec(
    name="sample_action",
    signature="sample_action(probs, u)",
    build=_sample_build,
    code=_sample_code,
    reference=sample_action,
    output=Index(name="the action"),
    mistakes=(
        Mistake("inclusive_boundary", "u <= cdf was used; the rule is the first a with u < pi(0) + ... + pi(a) "
                "(strictly), so an action of probability 0 is never chosen", sample_action_inclusive),
        Mistake("off_by_one", "the index is one too large", sample_action_off_by_one),
    ),
)


@st.composite
def _large_logits(draw):
    base = draw(st.lists(small_ints(min_value=-3, max_value=3), min_size=1, max_size=4))
    offset = draw(st.sampled_from((800.0, -800.0, 1000.0)))
    return {"logits": [offset + z for z in base]}


def _boundary_u():
    return st.one_of(st.integers(0, 7).map(lambda k: k / 8), st.floats(0.0, 1.0, exclude_max=True))


EX07 = Exercise(
    7, "softmax_policy", "softmax_policy", "Softmax probabilities and sampling an action", (CH[7], CH[8]),
    (SOFTMAX, SAMPLE_ACTION),
    (
        Check("softmax_values", "softmax of small logits", 2, SOFTMAX,
              "softmax(z)_a = exp(z_a) / sum_b exp(z_b): positive, summing to 1.", CH[8],
              strategy=st.fixed_dictionaries({"logits": st.lists(small_ints(min_value=-3, max_value=3),
                                                                 min_size=1, max_size=5)})),
        Check("softmax_large_logits", "softmax of logits near +-1000 (numerical stability)", 2, SOFTMAX,
              "exp(1000) overflows to inf; compute exp(z - max(z)) instead, which gives the same softmax.", CH[8],
              strategy=_large_logits()),
        Check("sample_action_cdf", "inverse-CDF sampling, u on and between the CDF steps", 3, SAMPLE_ACTION,
              "Return the first action a with u < pi(0) + ... + pi(a): u in [0, 0.4) gives action 0 when pi(0) = 0.4.",
              CH[7], strategy=st.fixed_dictionaries({"probs": distributions(), "u": _boundary_u()})),
        Check("sample_action_zero_probability", "actions of probability 0 are never sampled", 1, SAMPLE_ACTION,
              "An action with pi(a) = 0 is never returned.", CH[7], hidden=True,
              examples=({"probs": [0.0, 1.0], "u": 0.0}, {"probs": [0.5, 0.0, 0.5], "u": 0.5},
                        {"probs": [0.0, 0.25, 0.0, 0.75], "u": 0.25}, {"probs": [0.25, 0.75, 0.0], "u": 0.875})),
        Check("softmax_domain", "softmax on the whole declared domain: lists and arrays, int logits, one logit, "
              "spreads where exp(z - min z) overflows", 2, SOFTMAX,
              "softmax(z) = exp(z - max z) / sum exp(z - max z) for any 1-d list or array, of ints or floats.", CH[8],
              strategy=domain_logits(), max_examples=60),
        Check("sample_action_domain", "sample_action on the whole declared domain: lists and arrays, one action, "
              "u = 0 (an int too)", 1, SAMPLE_ACTION, "Return the first action a with u < pi(0) + ... + pi(a).",
              CH[7], strategy=_domain_samples(), max_examples=60),
    ),
)
