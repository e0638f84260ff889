r"""Exercise 16, the k3 estimator of the KL penalty: ``k3_kl(log_probs, ref_log_probs)``.

The reference is :func:`reinforce_edu.ppo_clip.k3_kl_estimate`; the known mistakes are the reversed ratio,
k1 (the plain log-ratio), k2 (half its square), and a missing term.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...ppo_clip import k3_kl_estimate
from ...strategies import Arg, draw_container, draw_element, draw_length, log_probabilities
from ..cases import lit
from ..outputs import Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake


def k3_kl(log_probs, ref_log_probs):
    r""":math:`e^{x} - x - 1` with :math:`x = \log\pi_{\text{ref}} - \log\pi_\theta`, elementwise.

    The library's implementation, :func:`reinforce_edu.ppo_clip.k3_kl_estimate`.
    """
    return k3_kl_estimate(np.asarray(log_probs, dtype=float), np.asarray(ref_log_probs, dtype=float))


def _x(log_probs, ref_log_probs):
    return np.asarray(ref_log_probs, dtype=np.float64) - np.asarray(log_probs, dtype=np.float64)


def k3_reversed(log_probs, ref_log_probs):
    """The ratio the wrong way round: x = log pi - log pi_ref."""
    x = -_x(log_probs, ref_log_probs)
    return np.expm1(x) - x


def k1(log_probs, ref_log_probs):
    """The plain log-ratio log pi - log pi_ref (k1: unbiased too, but can be negative)."""
    return -_x(log_probs, ref_log_probs)


def k2(log_probs, ref_log_probs):
    """Half the squared log-ratio (k2)."""
    return 0.5 * _x(log_probs, ref_log_probs) ** 2


def k3_no_minus_one(log_probs, ref_log_probs):
    """e^x - x: the -1 is missing."""
    x = _x(log_probs, ref_log_probs)
    return np.exp(x) - x


def k3_no_minus_x(log_probs, ref_log_probs):
    """e^x - 1: the -x is missing (the mean is 0, not the KL)."""
    return np.expm1(_x(log_probs, ref_log_probs))


@st.composite
def pair_cases(draw, equal=False, far=False, size=(1, 6)):
    n = draw(st.integers(*size))
    log_probs = [draw(log_probabilities()) for _ in range(n)]
    if equal:
        ref = list(log_probs)
    elif far:
        ref = [draw(st.integers(-32, 0).map(lambda k: k / 4)) for _ in range(n)]
        log_probs = [draw(st.integers(-32, 0).map(lambda k: k / 4)) for _ in range(n)]
    else:
        ref = [draw(log_probabilities()) for _ in range(n)]
        if all(a == b for a, b in zip(log_probs, ref)):
            ref[0] = log_probs[0] - 0.5
    return {"log_probs": log_probs, "ref_log_probs": ref}


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("log_probs", types=("ndarray", "list"), elements=("float",), lengths=(1, 6), values=(-8.0, 0.0)),
    Arg("ref_log_probs", types=("ndarray", "list"), elements=("float",), lengths=(1, 6), values=(-8.0, 0.0)),
)


@st.composite
def _domain_cases(draw):
    log_probs_arg, ref_arg = DOMAIN
    n = draw_length(draw, log_probs_arg)
    log_probs = [draw_element(draw, log_probs_arg, "float") for _ in range(n)]
    ref = [draw_element(draw, ref_arg, "float") for _ in range(n)]
    return {"log_probs": log_probs, "ref_log_probs": ref,
            "types": {"log_probs": draw_container(draw, log_probs_arg), "ref_log_probs": draw_container(draw, ref_arg)}}


def _typed(case, name):
    kind = case.get("types", {}).get(name, "list" if case.get("list") else "ndarray")
    return np.array(case[name], dtype=float) if kind == "ndarray" else list(case[name])


def k3_build(case):
    return (_typed(case, "log_probs"), _typed(case, "ref_log_probs")), {}


def _k3_code(case):
    kinds = case.get("types", {})
    default = "list" if case.get("list") else "ndarray"
    return ["import numpy as np"] + [
        f"{name} = {lit(case[name])}" if kinds.get(name, default) == "list" else f"{name} = np.array({lit(case[name])})"
        for name in ("log_probs", "ref_log_probs")] + ["k3_kl(log_probs, ref_log_probs)"]


K3 = FunctionSpec(
    name="k3_kl",
    signature="k3_kl(log_probs, ref_log_probs)",
    build=k3_build,
    code=_k3_code,
    reference=k3_kl,
    output=Vector(name="the k3 estimates", element="k3[{0}]", length_rule="one estimate per token"),
    mistakes=(
        Mistake("reversed_ratio", "the ratio is the wrong way round: x = ref_log_probs - log_probs (log pi_ref - "
                "log pi), and k3 = exp(x) - x - 1", k3_reversed),
        Mistake("k1", "that is k1, the plain log-ratio log pi - log pi_ref: unbiased too, but it can be negative; "
                "k3 = exp(x) - x - 1 with x = log pi_ref - log pi", k1),
        Mistake("k2", "that is k2 = x^2 / 2; k3 = exp(x) - x - 1 with x = log pi_ref - log pi", k2),
        Mistake("no_minus_one", "the -1 is missing: k3 = exp(x) - x - 1 (it is 0 where the two log-probs agree)",
                k3_no_minus_one),
        Mistake("no_minus_x", "the -x is missing: exp(x) - 1 has mean 0 under pi, not the KL; k3 = exp(x) - x - 1",
                k3_no_minus_x),
    ),
)

_K3 = "k3 = exp(x) - x - 1 with x = ref_log_probs - log_probs, elementwise."

EX16 = Exercise(
    16, "k3_kl", "k3_kl", "The k3 estimator of the KL penalty", (CH[15],), (K3,),
    (
        Check("worked_example", "one token: log pi = log 0.5, log pi_ref = log 0.25", 1, K3,
              "x = log 0.25 - log 0.5 = -log 2, so k3 = 1/2 + log 2 - 1 = 0.19315.", CH[15],
              examples=({"log_probs": [float(np.log(0.5))], "ref_log_probs": [float(np.log(0.25))]},)),
        Check("estimates", "tokens whose log-probs differ from the reference's", 4, K3, _K3, CH[15],
              strategy=pair_cases()),
        Check("same_model", "the model equals the reference (every estimate is 0)", 1, K3, _K3, CH[15],
              strategy=pair_cases(equal=True)),
        Check("far_apart", "log-probs far from the reference's (down to -8)", 2, K3, _K3, CH[15],
              strategy=pair_cases(far=True)),
        Check("list_input", "log-probs given as Python lists", 1, K3, "The arguments may be lists.", CH[15],
              hidden=True, strategy=pair_cases().map(lambda c: {**c, "list": True})),
        Check("domain", "the whole declared domain: arrays and lists, one token to six", 2, K3, _K3, CH[15],
              strategy=_domain_cases(), max_examples=60),
    ),
)
