r"""Exercise 10, a Monte Carlo estimate and its standard error: ``monte_carlo_estimate(samples)``; the reference is
the mean and s / sqrt(n), computed in two passes; the mistakes misplace n."""

from __future__ import annotations

import math

import numpy as np

from ..outputs import Pair, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import contract, given_as


def monte_carlo_estimate(samples):
    r"""``(mean, standard_error)`` with the unbiased sample standard deviation: :math:`s / \sqrt{n}`, ``ddof=1``."""
    x = np.asarray(samples, dtype=np.float64)
    n = len(x)
    mean = math.fsum(x) / n
    variance = math.fsum((v - mean) ** 2 for v in x) / (n - 1)
    return mean, math.sqrt(variance) / math.sqrt(n)


def _estimate(samples, *, ddof=1, divide=0.5, root=True):
    """The estimate with one mistake: ddof, the power of n the deviation is divided by, the square root."""
    x = np.asarray(samples, dtype=np.float64)
    spread = x.std(ddof=ddof) if root else x.var(ddof=ddof)
    return float(x.mean()), float(spread / len(x) ** (divide if root else 1.0))


def _mc_spec(compare):
    return FunctionSpec(
        "monte_carlo_estimate", "monte_carlo_estimate(samples)", (Param("samples", "array",
                                                                        containers=("list", "ndarray")),),
        monte_carlo_estimate, Pair(names=("mean", "standard_error"), compare=compare), Returns("pair"),
        mistakes=(
            Mistake("biased_standard_deviation", "the standard deviation used ddof=0 (divided by n); the unbiased "
                    "sample standard deviation divides by n - 1 (numpy: np.std(x, ddof=1))",
                    lambda samples: _estimate(samples, ddof=0)),
            Mistake("divided_by_n", "the standard deviation was divided by n; the standard error is s / sqrt(n)",
                    lambda samples: _estimate(samples, divide=1.0)),
            Mistake("standard_deviation", "this is the standard deviation s of one sample; the standard error of the "
                    "mean is s / sqrt(n)", lambda samples: _estimate(samples, divide=0.0)),
            Mistake("variance_of_mean", "this is s^2 / n, the variance of the mean; take its square root",
                    lambda samples: _estimate(samples, root=False)),
        ),
    )


MONTE_CARLO = _mc_spec((True, True))
MONTE_CARLO_MEAN = _mc_spec((True, False))
MONTE_CARLO_SE = _mc_spec((False, True))


def _samples(d, *, sizes=(2, 10), offsets=(0,)):
    """Small numbers (ints or floats) plus an offset (1e6: E[x^2] - E[x]^2 loses its digits); sometimes all equal."""
    size, offset = d.integer(*sizes), d.choice(offsets)
    values = [d.integer(-5, 5) + offset for _ in range(size)]
    if d.integer(0, 5) == 0:
        values = [values[0]] * size
    return {"samples": [float(v) for v in values] if d.boolean() else values}


_SE = ("standard_error = s / sqrt(n) with s^2 = sum_i (x_i - mean)^2 / (n - 1), the unbiased sample variance: "
       "compute the mean first, then the squared deviations (with samples near 1e6, E[x^2] - E[x]^2 loses every "
       "digit of the variance).")

EX10 = Exercise(
    10, "monte_carlo", "monte_carlo", "A Monte Carlo estimate and its standard error", (CH[10],), (MONTE_CARLO,),
    (
        Check("worked_example", "samples 2, 4, 4, 4, 5, 5, 7, 9", 1, MONTE_CARLO,
              "mean 5; s^2 = 32 / 7; standard error sqrt(32 / 7) / sqrt(8) = 0.7559.", CH[10],
              examples=({"samples": [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]},)),
        Check("mean", "the mean of random samples", 2, MONTE_CARLO_MEAN,
              "The estimate of J is the sample mean (1/N) sum_i G_0(tau_i).", CH[10], generator=_samples),
        Check("standard_error", "the standard error of random samples", 4, MONTE_CARLO_SE, _SE, CH[10],
              generator=_samples),
        given_as("ndarray", MONTE_CARLO, CH[10], lambda d: _samples(d, sizes=(2, 40))),
        Check("domain", "the whole domain: lists and arrays, int samples, n = 2 and n = 2000, equal samples, samples "
              "near 1e6", 2, MONTE_CARLO, _SE, CH[10],
              examples=({"samples": [1e6 + 1, 1e6 + 2, 1e6 + 4]}, {"samples": [3, 3]},
                        {"samples": [float(k % 7) for k in range(2000)]}),
              generator=lambda d: _samples(d, offsets=(0, 1_000_000, -250_000)), count=30),
        contract(MONTE_CARLO, CH[10], generator=_samples, examples=({"samples": [1.5, 2.0, -1.0],
                                                                      "types": {"samples": "ndarray"}},)),
    ),
)
