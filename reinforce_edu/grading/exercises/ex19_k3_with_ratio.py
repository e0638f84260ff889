r"""Exercise 19, k3 times the importance ratio and its derivative: ``k3_with_ratio(log_probs, old_log_probs,
ref_log_probs)`` and ``k3_with_ratio_derivative(...)``; the references are
:func:`reinforce_edu.ppo_clip.ratio_k3_estimate` and :func:`reinforce_edu.ppo_clip.ratio_k3_derivative` (checked
against autograd through TRL's per-token loss in tests/test_trl_grpo.py); the mistakes are the ratio missing,
reversed or detached, the chain rule's sign, underflow and a clamp.  The derivative computed as written (a
difference of two numbers near e^x) fails the domain checks, but its rounding is no one formula's, so it is not
named: the rule says it."""

from __future__ import annotations

import numpy as np

from ...ppo_clip import ratio_k3_derivative, ratio_k3_estimate
from ..domains import log_probs
from ..outputs import Returns, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import contract


def k3_with_ratio(log_probs, old_log_probs, ref_log_probs):
    r""":math:`\rho\,k_3` per token: :func:`reinforce_edu.ppo_clip.ratio_k3_estimate`."""
    return ratio_k3_estimate(log_probs, old_log_probs, ref_log_probs)


def k3_with_ratio_derivative(log_probs, old_log_probs, ref_log_probs):
    r""":math:`\partial(\rho k_3)/\partial\log\pi_\theta` per token:
    :func:`reinforce_edu.ppo_clip.ratio_k3_derivative`."""
    return ratio_k3_derivative(log_probs, old_log_probs, ref_log_probs)


def _parts(log_probs, old_log_probs, ref_log_probs, *, ratio="right", x_sign=1.0, clamp=None):
    """(rho, x, k3) with one slip: the ratio reversed, against the reference, from probabilities, or clamped."""
    lp, old, ref = (np.asarray(a, dtype=np.float64) for a in (log_probs, old_log_probs, ref_log_probs))
    x = x_sign * (ref - lp)
    log_ratio = {"right": lp - old, "reversed": old - lp, "reference": lp - ref, "none": 0.0 * lp,
                 "probabilities": lp - old}[ratio]
    if clamp is not None:
        log_ratio = np.clip(log_ratio, -clamp, clamp)
    with np.errstate(all="ignore"):
        rho = np.exp(lp) / np.exp(old) if ratio == "probabilities" else np.exp(log_ratio)
        return rho, x, np.expm1(x) - x


def _value(*args, **slips):
    rho, _, k3 = _parts(*args, **slips)
    with np.errstate(all="ignore"):
        return rho * k3


def _derivative(*args, rule="right", **slips):
    """The derivative in log pi with one slip of the chain rule (``rule``) or of the ratio (``slips``)."""
    rho, x, k3 = _parts(*args, **slips)
    with np.errstate(all="ignore"):
        if rule == "reversed_ratio":  # rho' = pi_old / pi: d rho' / dy = -rho'
            return -rho * k3 + rho * (1.0 - np.exp(x))
        terms = {"right": -x, "detached": 1.0 - np.exp(x),
                 "chain_sign": k3 - 1.0 + np.exp(x), "sign": x}[rule]
        return rho * terms


def _slip(function, **switches):
    return lambda log_probs, old_log_probs, ref_log_probs: function(log_probs, old_log_probs, ref_log_probs,
                                                                    **switches)


_PARAMS = (Param("log_probs", "array"), Param("old_log_probs", "array"), Param("ref_log_probs", "array"))
_CLAMP = ("the log-ratio log_probs - old_log_probs was clamped to [-20, 20]: rho = exp(log_probs - old_log_probs) "
          "for every log-ratio the task allows (up to 30)")
_PROBABILITIES = ("the ratio was computed from the probabilities exp(log_probs) / exp(old_log_probs), which are 0 / 0 "
                  "for log-probabilities near -1000: compute rho = exp(log_probs - old_log_probs) from the log-probs")

K3_WITH_RATIO = FunctionSpec(
    "k3_with_ratio", "k3_with_ratio(log_probs, old_log_probs, ref_log_probs)", _PARAMS, k3_with_ratio,
    Vector(name="rho * k3", element="rho * k3[{0}]", length_rule="one value per token"), Returns("array"),
    mistakes=(
        Mistake("no_ratio", "the ratio is missing: TRL multiplies k3 by rho = exp(log_probs - old_log_probs), the "
                "token was drawn from pi_old", _slip(_value, ratio="none")),
        Mistake("reversed_ratio", "the ratio is the wrong way round: rho = pi_theta / pi_old = exp(log_probs - "
                "old_log_probs)", _slip(_value, ratio="reversed")),
        Mistake("ratio_against_reference", "the ratio was taken against the reference: rho = pi_theta / pi_old = "
                "exp(log_probs - old_log_probs) (pi_ref is in k3 only)", _slip(_value, ratio="reference")),
        Mistake("reversed_k3", "k3's log-ratio is the wrong way round: x = ref_log_probs - log_probs, k3 = exp(x) "
                "- x - 1", _slip(_value, x_sign=-1.0)),
        Mistake("clamped_log_ratio", _CLAMP, _slip(_value, clamp=20.0)),
        Mistake("ratio_of_probabilities", _PROBABILITIES, _slip(_value, ratio="probabilities")),
    ),
)

K3_WITH_RATIO_DERIVATIVE = FunctionSpec(
    "k3_with_ratio_derivative", "k3_with_ratio_derivative(log_probs, old_log_probs, ref_log_probs)", _PARAMS,
    k3_with_ratio_derivative,
    Vector(name="the derivative", element="d(rho k3)/d log pi [{0}]", length_rule="one value per token"),
    Returns("array"),
    mistakes=(
        Mistake("ratio_detached", "the ratio was held fixed (detached): rho depends on log pi too, d rho / d log pi "
                "= rho, so the product rule adds k3 * rho: d(rho k3) = rho (k3 + 1 - e^x)",
                _slip(_derivative, rule="detached")),
        Mistake("no_ratio", "this is the derivative of k3 alone, 1 - e^x: TRL's term is rho * k3, and its "
                "derivative is rho (k3 + 1 - e^x)", _slip(_derivative, rule="detached", ratio="none")),
        Mistake("ratio_dropped", "the factor rho is missing: k3 + 1 - e^x is the derivative at rho = 1 only (the "
                "first step after a generation); in general it is rho (k3 + 1 - e^x)",
                _slip(_derivative, ratio="none")),
        Mistake("chain_rule_sign", "the sign of d k3 / d log pi is flipped: x = log pi_ref - log pi falls as log pi "
                "rises, so d k3 / d log pi = -(e^x - 1) = 1 - e^x", _slip(_derivative, rule="chain_sign")),
        Mistake("sign", "the sign is flipped: d(rho k3) / d log pi = rho (k3 + 1 - e^x) = rho (log pi - log pi_ref)",
                _slip(_derivative, rule="sign")),
        Mistake("reversed_ratio", "the ratio is the wrong way round: rho = exp(log_probs - old_log_probs)",
                _slip(_derivative, rule="reversed_ratio", ratio="reversed")),
        Mistake("clamped_log_ratio", _CLAMP, _slip(_derivative, clamp=20.0)),
        Mistake("ratio_of_probabilities", _PROBABILITIES, _slip(_derivative, ratio="probabilities")),
    ),
)


def token_case(d, *, on_policy=False, far=False, sizes=(1, 6)):
    """Log-probs of n tokens under pi_theta, pi_old and pi_ref (all <= 0): readable quarters, or far apart (log pi
    down to -1000, |log pi - log pi_old| up to 30, |log pi_ref - log pi| up to 40)."""
    n = d.integer(*sizes)
    if far:
        lp = [-d.integer(0, 4000) / 4 for _ in range(n)]
        old = lp if on_policy else [min(0.0, v - d.integer(-120, 120) / 4) for v in lp]
        ref = [min(0.0, v + d.integer(-160, 160) / 4) for v in lp]
    else:
        lp = log_probs(d, n)
        old = list(lp) if on_policy else [min(0.0, v - d.integer(-8, 8) / 4) for v in lp]
        ref = [min(0.0, v + d.integer(-8, 8) / 4) for v in lp]
    return {"log_probs": lp, "old_log_probs": list(old), "ref_log_probs": ref}


_VALUE = ("rho * k3 per token, with rho = exp(log_probs - old_log_probs), x = ref_log_probs - log_probs and k3 = "
          "exp(x) - x - 1, for log-probs as low as -1000 (compute both exponents from the log-probs, never clamp).")
_DERIVATIVE = ("d(rho k3) / d log pi = rho * (k3 + 1 - e^x) per token, the old and reference log-probs held fixed "
               "(rho depends on log pi: d rho / d log pi = rho); k3 + 1 - e^x is exactly -x, and computed as written "
               "it loses every digit for a large x.")
_WORKED = {"log_probs": [float(np.log(0.5))], "old_log_probs": [float(np.log(0.25))],
           "ref_log_probs": [float(np.log(0.25))]}
_DOMAIN = ({"log_probs": [], "old_log_probs": [], "ref_log_probs": []},
           {"log_probs": [0.0], "old_log_probs": [0.0], "ref_log_probs": [0.0]},
           {"log_probs": [-1000.0, -1000.0, 0.0], "old_log_probs": [-1000.0, -970.0, -30.0],
            "ref_log_probs": [-960.0, -1000.0, 0.0]},
           {"log_probs": [-40.0, -700.0], "old_log_probs": [-10.0, -730.0], "ref_log_probs": [0.0, -660.0]})


def _domain_case(d):
    return token_case(d, on_policy=d.integer(0, 3) == 0, far=d.boolean(), sizes=(0, 6))


def _checks(function, prefix, rule, worked_hint, chapter):
    """The six checks of one of the two functions."""
    return (
        Check(f"{prefix}_worked_example", "one token: log pi = log 0.5, log pi_old = log pi_ref = log 0.25", 1,
              function, worked_hint, chapter, examples=(_WORKED,)),
        Check(f"{prefix}_on_policy", "the first step after a generation: log_probs = old_log_probs (rho = 1)", 1,
              function, rule, chapter, generator=lambda d: token_case(d, on_policy=True)),
        Check(f"{prefix}_off_policy", "tokens whose log-probs differ from the old and the reference ones", 3,
              function, rule, chapter, generator=token_case),
        Check(f"{prefix}_far_apart", "log-ratios far from 0 (|log pi - log pi_old| up to 30)", 1, function, rule,
              chapter, generator=lambda d: token_case(d, far=True), hidden=True),
        Check(f"{prefix}_domain", "the whole domain: no token and one token, log-probabilities of 0 and as low as "
              "-1000, log-ratios up to 30 and 40", 2, function, rule, chapter, examples=_DOMAIN,
              generator=_domain_case, count=30),
        contract(function, chapter, generator=token_case, name=f"{prefix}_contract"),
    )


EX19 = Exercise(
    19, "k3_with_ratio", "k3_with_ratio", "k3 times the importance ratio, and its derivative", (CH[16],),
    (K3_WITH_RATIO, K3_WITH_RATIO_DERIVATIVE),
    _checks(K3_WITH_RATIO, "value", _VALUE, "rho = 0.5 / 0.25 = 2, x = log 0.25 - log 0.5 = -log 2, k3 = 1/2 + log 2 - "
            "1 = 0.19315, so rho k3 = 0.38629.", CH[16])
    + _checks(K3_WITH_RATIO_DERIVATIVE, "derivative", _DERIVATIVE, "rho = 2 and x = -log 2: rho (k3 + 1 - e^x) = "
              "2 (0.19315 + 1 - 1/2) = 2 log 2 = 1.38629.", CH[16]),
)
