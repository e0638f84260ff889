r"""Exercise 10, a Monte Carlo estimate and its standard error: ``monte_carlo_estimate(samples)``.

The reference is the mean and s / sqrt(n) with the unbiased sample variance; the known mistakes are ddof = 0,
s / n, s itself, s^2 / n.  Then the checks, each worth points.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from ...strategies import Arg, draw_container, draw_element, draw_length, small_ints
from ..outputs import Pair
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import typed, typed_code


def monte_carlo_estimate(samples):
    r"""``(mean, standard_error)`` with the unbiased sample standard deviation: :math:`s / \sqrt{n}`, ``ddof=1``."""
    x = np.asarray(samples, dtype=np.float64)
    n = len(x)
    mean = math.fsum(x) / n
    variance = math.fsum((v - mean) ** 2 for v in x) / (n - 1)
    return mean, math.sqrt(variance) / math.sqrt(n)


def monte_carlo_biased(samples):
    """The standard deviation with ddof=0 (dividing by n, not n - 1)."""
    x = np.asarray(samples, dtype=np.float64)
    return float(x.mean()), float(x.std(ddof=0) / math.sqrt(len(x)))


def monte_carlo_over_n(samples):
    """s / n instead of s / sqrt(n)."""
    x = np.asarray(samples, dtype=np.float64)
    return float(x.mean()), float(x.std(ddof=1) / len(x))


def monte_carlo_std(samples):
    """The sample standard deviation s itself, not divided by sqrt(n)."""
    x = np.asarray(samples, dtype=np.float64)
    return float(x.mean()), float(x.std(ddof=1))


def monte_carlo_variance(samples):
    """The variance of the mean s^2 / n (no square root)."""
    x = np.asarray(samples, dtype=np.float64)
    return float(x.mean()), float(x.var(ddof=1) / len(x))


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("samples", types=("list", "ndarray"), elements=("int", "float"), lengths=(2, 12), values=(-5, 5),
        special=("all_equal",)),
)


@st.composite
def _domain_cases(draw):
    (samples,) = DOMAIN
    element = draw(st.sampled_from(samples.elements))
    values = [draw_element(draw, samples, element) for _ in range(draw_length(draw, samples))]
    if draw(st.integers(0, 5)) == 0:
        values = [values[0]] * len(values)
    return {"samples": values, "types": {"samples": draw_container(draw, samples)}}


def _samples_build(case):
    return (typed(case, "samples"),), {}


def _samples_code(case):
    return ["import numpy as np", typed_code(case, "samples"), "monte_carlo_estimate(samples)"]


def _mc_spec(compare):
    return FunctionSpec(
        name="monte_carlo_estimate",
        signature="monte_carlo_estimate(samples)",
        build=_samples_build,
        code=_samples_code,
        reference=monte_carlo_estimate,
        output=Pair(names=("mean", "standard_error"), compare=compare),
        mistakes=(
            Mistake("biased_standard_deviation", "the standard deviation used ddof=0 (divided by n); the unbiased "
                    "sample standard deviation divides by n - 1 (numpy: np.std(x, ddof=1))", monte_carlo_biased),
            Mistake("divided_by_n", "the standard deviation was divided by n; the standard error is s / sqrt(n)",
                    monte_carlo_over_n),
            Mistake("standard_deviation", "this is the standard deviation s of one sample; the standard error of the "
                    "mean is s / sqrt(n)", monte_carlo_std),
            Mistake("variance_of_mean", "this is s^2 / n, the variance of the mean; take its square root",
                    monte_carlo_variance),
        ),
    )


MONTE_CARLO = _mc_spec((True, True))
MONTE_CARLO_MEAN = _mc_spec((True, False))
MONTE_CARLO_SE = _mc_spec((False, True))
_SE = "standard_error = s / sqrt(n) with s^2 = sum_i (x_i - mean)^2 / (n - 1), the unbiased sample variance."

EX10 = Exercise(
    10, "monte_carlo", "monte_carlo", "A Monte Carlo estimate and its standard error", (CH[10],), (MONTE_CARLO,),
    (
        Check("worked_example", "samples 2, 4, 4, 4, 5, 5, 7, 9", 1, MONTE_CARLO,
              "mean 5; s^2 = 32 / 7; standard error sqrt(32 / 7) / sqrt(8) = 0.7559.", CH[10],
              examples=({"samples": [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]},)),
        Check("mean", "the mean of random samples", 2, MONTE_CARLO_MEAN,
              "The estimate of J is the sample mean (1/N) sum_i G_0(tau_i).", CH[10],
              strategy=st.fixed_dictionaries({"samples": st.lists(small_ints(min_value=-5, max_value=5),
                                                                  min_size=2, max_size=10)})),
        Check("standard_error", "the standard error of random samples", 4, MONTE_CARLO_SE, _SE, CH[10],
              strategy=st.fixed_dictionaries({"samples": st.lists(small_ints(min_value=-5, max_value=5),
                                                                  min_size=2, max_size=10)})),
        Check("numpy_input", "samples as a numpy array", 1, MONTE_CARLO, "samples may be a list or a numpy array.",
              CH[10], hidden=True,
              strategy=st.fixed_dictionaries({"samples": st.lists(small_ints(min_value=-5, max_value=5),
                                                                  min_size=2, max_size=40),
                                              "numpy": st.just(True)})),
        Check("domain", "the whole declared domain: lists and arrays, int samples, n = 2, equal samples", 2,
              MONTE_CARLO, _SE, CH[10], strategy=_domain_cases(), max_examples=60),
    ),
)
