"""Reference solution of exercises/ex10_monte_carlo.py (teachers only: see exercises/README.md)."""

import math


def monte_carlo_estimate(samples):
    n = len(samples)
    mean = sum(samples) / n
    variance = sum((x - mean) ** 2 for x in samples) / (n - 1)  # unbiased: n - 1
    return float(mean), math.sqrt(variance) / math.sqrt(n)
