r"""Exercise 16, the k3 estimator of the KL penalty: ``k3_kl(log_probs, ref_log_probs)``; the reference is
:func:`reinforce_edu.ppo_clip.k3_kl_estimate`; the mistakes are k1, k2, a missing term, underflow, a clamp."""

from __future__ import annotations

import numpy as np

from ...ppo_clip import k3_kl_estimate
from ..domains import log_probs
from ..outputs import Returns, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import contract, given_as


def k3_kl(log_probs, ref_log_probs):
    r""":math:`e^{x} - x - 1` with :math:`x = \log\pi_{\text{ref}} - \log\pi_\theta`, elementwise.

    The library's implementation, :func:`reinforce_edu.ppo_clip.k3_kl_estimate`.
    """
    return k3_kl_estimate(np.asarray(log_probs, dtype=float), np.asarray(ref_log_probs, dtype=float))


def _k(log_probs, ref_log_probs, *, sign=1.0, exp=1.0, linear=-1.0, one=-1.0, square=0.0, clamp=None, ratio=False):
    """exp * e^x + linear * x + one + square * x^2 with x = sign * (ref - log_probs): k3, k1, k2 and their slips."""
    lp, ref = np.asarray(log_probs, dtype=np.float64), np.asarray(ref_log_probs, dtype=np.float64)
    x = sign * (ref - lp)
    if clamp is not None:
        x = np.clip(x, -clamp, clamp)
    with np.errstate(all="ignore"):
        if ratio:  # pi_ref / pi from the probabilities themselves: 0 / 0 when both log-probs are very negative
            quotient = np.exp(ref) / np.exp(lp)
            return quotient - np.log(quotient) - 1.0
        return exp * np.exp(x) + linear * x + one + square * x ** 2


def _variant(**switches):
    return lambda log_probs, ref_log_probs: _k(log_probs, ref_log_probs, **switches)


K3 = FunctionSpec(
    "k3_kl", "k3_kl(log_probs, ref_log_probs)",
    (Param("log_probs", "array", containers=("ndarray", "list")),
     Param("ref_log_probs", "array", containers=("ndarray", "list"))),
    k3_kl, Vector(name="the k3 estimates", element="k3[{0}]", length_rule="one estimate per token"), Returns("array"),
    mistakes=(
        Mistake("reversed_ratio", "the ratio is the wrong way round: x = ref_log_probs - log_probs (log pi_ref - "
                "log pi), and k3 = exp(x) - x - 1", _variant(sign=-1.0)),
        Mistake("k1", "that is k1, the plain log-ratio log pi - log pi_ref: unbiased too, but it can be negative; "
                "k3 = exp(x) - x - 1 with x = log pi_ref - log pi", _variant(exp=0.0, one=0.0)),
        Mistake("k2", "that is k2 = x^2 / 2; k3 = exp(x) - x - 1 with x = log pi_ref - log pi",
                _variant(exp=0.0, linear=0.0, one=0.0, square=0.5)),
        Mistake("no_minus_one", "the -1 is missing: k3 = exp(x) - x - 1 (it is 0 where the two log-probs agree)",
                _variant(one=0.0)),
        Mistake("no_minus_x", "the -x is missing: exp(x) - 1 has mean 0 under pi, not the KL; k3 = exp(x) - x - 1",
                _variant(linear=0.0)),
        Mistake("clamped_log_ratio", "x was clamped to [-20, 20]: k3 = exp(x) - x - 1 for every x the task allows "
                "(|x| up to 700)", _variant(clamp=20.0)),
        Mistake("ratio_of_probabilities", "the ratio pi_ref / pi was computed from the probabilities exp(log pi), "
                "which underflow to 0 for log-probabilities near -1000: compute x = ref_log_probs - log_probs first",
                _variant(ratio=True)),
    ),
)


def pair_case(d, *, equal=False, far=False, sizes=(1, 6)):
    """Log-probs and the reference's: equal, readable and close, or far apart (as low as -1000, |x| up to 700)."""
    n = d.integer(*sizes)
    if far:
        lp = [-d.integer(0, 4000) / 4 for _ in range(n)]
        ref = [min(0.0, v + d.integer(-2800, 2800) / 4) for v in lp]
        return {"log_probs": lp, "ref_log_probs": ref}
    lp = log_probs(d, n)
    ref = list(lp) if equal else log_probs(d, n)
    if not equal and lp == ref and n:
        ref[0] = lp[0] - 0.5
    return {"log_probs": lp, "ref_log_probs": ref}


_K3 = ("k3 = exp(x) - x - 1 with x = ref_log_probs - log_probs, elementwise, for log-probs as low as -1000 and "
       "|x| up to 700 (compute x from the log-probs: exp(-1000) is 0).")

EX16 = Exercise(
    16, "k3_kl", "k3_kl", "The k3 estimator of the KL penalty", (CH[15],), (K3,),
    (
        Check("worked_example", "one token: log pi = log 0.5, log pi_ref = log 0.25", 1, K3,
              "x = log 0.25 - log 0.5 = -log 2, so k3 = 1/2 + log 2 - 1 = 0.19315.", CH[15],
              examples=({"log_probs": [float(np.log(0.5))], "ref_log_probs": [float(np.log(0.25))]},)),
        Check("estimates", "tokens whose log-probs differ from the reference's", 4, K3, _K3, CH[15],
              generator=pair_case),
        Check("same_model", "the model equals the reference (every estimate is 0)", 1, K3, _K3, CH[15],
              generator=lambda d: pair_case(d, equal=True)),
        Check("far_apart", "log-probs far from the reference's (down to -8)", 2, K3, _K3, CH[15],
              generator=lambda d: {key: [v / 125 for v in values] for key, values in pair_case(d, far=True).items()}),
        given_as("list", K3, CH[15], pair_case),
        Check("domain", "the whole domain: arrays and lists, no token and one token, log-probabilities of 0 and as "
              "low as -1000, log-ratios up to 700", 2, K3, _K3, CH[15],
              examples=({"log_probs": [], "ref_log_probs": []}, {"log_probs": [-1000.0, -30.0, 0.0],
                                                                 "ref_log_probs": [-1000.0, 0.0, -30.0]},
                        {"log_probs": [-700.0, -800.0], "ref_log_probs": [0.0, -900.0]}),
              generator=lambda d: pair_case(d, far=d.boolean(), sizes=(0, 6)), count=30),
        contract(K3, CH[15], generator=pair_case,
                 examples=({"log_probs": [-0.5, -1.0], "ref_log_probs": [-1.0, -0.5]},)),
    ),
)
