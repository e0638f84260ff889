"""Reference solution of exercises/ex16_k3_kl.py (teachers only: see exercises/README.md)."""

import numpy as np


def k3_kl(log_probs, ref_log_probs):
    x = np.asarray(ref_log_probs, dtype=float) - np.asarray(log_probs, dtype=float)  # log(pi_ref / pi)
    return np.expm1(x) - x  # exp(x) - 1 - x, accurate near x = 0
