r"""Exercise 11, the gradient of log softmax: ``log_softmax_gradient(logits, action)``; the reference is
onehot(a) - softmax(z); the mistakes are the sign, the one-hot term, the log and overflow."""

from __future__ import annotations

import numpy as np

from ...softmax import softmax
from ..outputs import Returns, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import UNSTABLE_SHIFTS, contract, given_as, softmax_shifted, spread_logits


def log_softmax_gradient(logits, action, *, shift="max", sign=1.0, onehot=True, log=True):
    r""":math:`\partial \log \mathrm{softmax}(z)_a / \partial z = \mathrm{onehot}(a) - \mathrm{softmax}(z)`.

    The switches give known mistakes: another shift of the softmax, the sign, no one-hot term, no log.
    """
    probs = softmax(np.asarray(logits, dtype=np.float64)) if shift == "max" else softmax_shifted(logits, shift)
    gradient = -probs
    gradient[int(action)] += 1.0 if onehot else 0.0
    return sign * gradient * (1.0 if log else probs[int(action)])


def _variant(**switches):
    return lambda logits, action: log_softmax_gradient(logits, action, **switches)


LOG_SOFTMAX_GRADIENT = FunctionSpec(
    "log_softmax_gradient", "log_softmax_gradient(logits, action)",
    (Param("logits", "array", containers=("ndarray", "list")), Param("action")), log_softmax_gradient,
    Vector(name="the gradient", element="gradient[{0}]", length_rule="one entry per logit"), Returns("array"),
    mistakes=(
        Mistake("sign", "the sign is flipped: softmax(z) - onehot(a) is the gradient of -log pi (the loss); "
                "d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b", _variant(sign=-1.0)),
        Mistake("missing_onehot", "the one-hot term is missing: d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b",
                _variant(onehot=False)),
        Mistake("gradient_of_softmax", "this is the gradient of softmax(z)_a itself; the log divides it by "
                "softmax(z)_a", _variant(log=False)),
    ) + tuple(Mistake(key, text, _variant(shift=shift)) for key, shift, text in UNSTABLE_SHIFTS),
)


def _cases(d, *, offsets=(0.0,), spread=False):
    """Logits (2 to 5; ints or floats), shifted by an offset or far apart, and an action (the last one often)."""
    if spread:
        logits = spread_logits(d)
    else:
        offset = d.choice(offsets)
        logits = [d.integer(-3, 3) + offset for _ in range(d.integer(2, 5))]
        logits = [float(z) for z in logits] if d.boolean() or offset else logits
    return {"logits": logits, "action": d.choice((len(logits) - 1, *range(len(logits))))}


_GRAD = "d log softmax(z)_a / dz_b = [a = b] - softmax(z)_b, i.e. onehot(a) - softmax(z)."

EX11 = Exercise(
    11, "log_softmax_gradient", "log_softmax_gradient", "The gradient of log softmax", (CH[12],),
    (LOG_SOFTMAX_GRADIENT,),
    (
        Check("worked_examples", "equal logits, and logits (1, 2, 3)", 1, LOG_SOFTMAX_GRADIENT,
              "With 4 equal logits and a = 0 the gradient is (0.75, -0.25, -0.25, -0.25).", CH[12],
              examples=({"logits": [0.0, 0.0, 0.0, 0.0], "action": 0}, {"logits": [1.0, 2.0, 3.0], "action": 2})),
        Check("random_logits", "random small logits", 4, LOG_SOFTMAX_GRADIENT, _GRAD, CH[12], generator=_cases),
        Check("large_logits", "logits near +-1000 (numerical stability)", 2, LOG_SOFTMAX_GRADIENT,
              _GRAD + " Compute softmax from z - max(z): exp(1000) overflows.", CH[12],
              generator=lambda d: _cases(d, offsets=(800.0, -800.0, 1000.0))),
        given_as("list", LOG_SOFTMAX_GRADIENT, CH[12], _cases),
        Check("domain", "the whole domain: lists and arrays, int logits, two logits, logits far apart with the "
              "largest first, in the middle or last, the first and last action", 2, LOG_SOFTMAX_GRADIENT,
              _GRAD + " Compute softmax from z - max(z): every exponent is then <= 0.", CH[12],
              examples=({"logits": [1500.0, 0.0], "action": 1}, {"logits": [0.0, 2000.0, 1.0], "action": 0},
                        {"logits": [-3, 0, 1800], "action": 2}),
              generator=lambda d: _cases(d, spread=d.boolean(), offsets=(0.0, 1000.0)), count=30),
        contract(LOG_SOFTMAX_GRADIENT, CH[12], generator=_cases, examples=({"logits": [1.0, 2.0, 3.0], "action": 0},)),
    ),
)
