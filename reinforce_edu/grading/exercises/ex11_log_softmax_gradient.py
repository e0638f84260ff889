r"""Exercise 11, the gradient of log softmax: ``log_softmax_gradient(logits, action)``.

The reference is onehot(a) - softmax(z); the known mistakes are the sign, the one-hot term, the gradient of
softmax itself, overflow.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...policies import softmax
from ...strategies import Arg, draw_scalar, small_ints
from ..outputs import Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import softmax_naive, typed, typed_code
from .ex07_softmax_policy import domain_logits


def log_softmax_gradient(logits, action):
    r""":math:`\partial \log \mathrm{softmax}(z)_a / \partial z = \mathrm{onehot}(a) - \mathrm{softmax}(z)`."""
    probs = softmax(np.asarray(logits, dtype=np.float64))
    gradient = -probs
    gradient[int(action)] += 1.0
    return gradient


def log_softmax_gradient_sign(logits, action):
    """softmax(z) - onehot(a): the gradient of -log pi."""
    return -log_softmax_gradient(logits, action)


def log_softmax_gradient_no_onehot(logits, action):
    return -softmax(np.asarray(logits, dtype=np.float64))


def softmax_gradient(logits, action):
    r"""The log was forgotten: the gradient of softmax itself.

    :math:`\partial\, \mathrm{softmax}(z)_a / \partial z = \pi_a(\mathrm{onehot}(a) - \pi)`.
    """
    probs = softmax(np.asarray(logits, dtype=np.float64))
    return probs[int(action)] * log_softmax_gradient(logits, action)


def log_softmax_gradient_naive(logits, action):
    """onehot - exp(z)/sum exp(z) without subtracting the maximum."""
    gradient = -softmax_naive(logits)
    gradient[int(action)] += 1.0
    return gradient


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("logits", types=("list", "ndarray"), elements=("int", "float"), lengths=(1, 5), values=(-3, 3),
        special=("overflow_spread", "huge_magnitude")),
    Arg("action", types=("int",), values=(0, 4), boundaries=(0,)),
)


@st.composite
def _domain_cases(draw):
    case = draw(domain_logits(DOMAIN[0]))
    last = len(case["logits"]) - 1
    case["action"] = draw_scalar(draw, DOMAIN[1], choices=(last, *range(last + 1)))
    return case


def log_softmax_gradient_shift_by_min(logits, action):
    """onehot - exp(z - min z) / sum: overflows when the logits are spread by more than about 709."""
    z = np.asarray(logits, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        e = np.exp(z - z.min())
        gradient = -(e / e.sum())
    gradient[int(action)] += 1.0
    return gradient


def _gradient_build(case):
    return (typed(case, "logits", "ndarray"), case["action"]), {}


def _gradient_code(case):
    return ["import numpy as np", typed_code(case, "logits", "ndarray"),
            f"log_softmax_gradient(logits, action={case['action']})"]


LOG_SOFTMAX_GRADIENT = FunctionSpec(
    name="log_softmax_gradient",
    signature="log_softmax_gradient(logits, action)",
    build=_gradient_build,
    code=_gradient_code,
    reference=log_softmax_gradient,
    output=Vector(name="the gradient", element="gradient[{0}]", length_rule="one entry per logit"),
    mistakes=(
        Mistake("sign", "the sign is flipped: softmax(z) - onehot(a) is the gradient of -log pi (the loss); "
                "d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b", log_softmax_gradient_sign),
        Mistake("missing_onehot", "the one-hot term is missing: d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b",
                log_softmax_gradient_no_onehot),
        Mistake("gradient_of_softmax", "this is the gradient of softmax(z)_a itself; the log divides it by "
                "softmax(z)_a", softmax_gradient),
        Mistake("shift_by_min", "exp(z - min(z)) overflowed: subtract max(z), so that every exponent is <= 0",
                log_softmax_gradient_shift_by_min),
        Mistake("overflow", "exp(z) overflowed: subtract max(z) before exponentiating", log_softmax_gradient_naive),
    ),
)


@st.composite
def _gradient_cases(draw, offsets=(0.0,), as_list=False):
    logits = draw(st.lists(small_ints(min_value=-3, max_value=3), min_size=2, max_size=5))
    offset = draw(st.sampled_from(offsets))
    case = {"logits": [offset + z for z in logits], "action": draw(st.integers(0, len(logits) - 1))}
    if as_list:
        case["list"] = True
    return case


_GRAD = "d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b, i.e. onehot(a) - softmax(z)."

EX11 = Exercise(
    11, "log_softmax_gradient", "log_softmax_gradient", "The gradient of log softmax", (CH[12],),
    (LOG_SOFTMAX_GRADIENT,),
    (
        Check("worked_examples", "equal logits, and logits (1, 2, 3)", 1, LOG_SOFTMAX_GRADIENT,
              "With 4 equal logits and a = 0 the gradient is (0.75, -0.25, -0.25, -0.25).", CH[12],
              examples=({"logits": [0.0, 0.0, 0.0, 0.0], "action": 0}, {"logits": [1.0, 2.0, 3.0], "action": 2})),
        Check("random_logits", "random small logits", 4, LOG_SOFTMAX_GRADIENT, _GRAD, CH[12],
              strategy=_gradient_cases()),
        Check("large_logits", "logits near +-1000 (numerical stability)", 2, LOG_SOFTMAX_GRADIENT,
              _GRAD + " Compute softmax from z - max(z): exp(1000) overflows.", CH[12],
              strategy=_gradient_cases(offsets=(800.0, -800.0, 1000.0))),
        Check("list_input", "logits given as a Python list", 1, LOG_SOFTMAX_GRADIENT, "logits may be a list.",
              CH[12], hidden=True, strategy=_gradient_cases(as_list=True)),
        Check("domain", "the whole declared domain: lists and arrays, int logits, one logit, spreads where "
              "exp(z - min z) overflows, the first and last action", 2, LOG_SOFTMAX_GRADIENT,
              _GRAD + " Compute softmax from z - max(z).", CH[12], strategy=_domain_cases(), max_examples=60),
    ),
)
