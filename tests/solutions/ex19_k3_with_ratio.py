"""Reference solution of exercises/ex19_k3_with_ratio.py (teachers only: see exercises/README.md)."""

import numpy as np


def k3_with_ratio(log_probs, old_log_probs, ref_log_probs):
    rho = np.exp(np.asarray(log_probs, dtype=float) - old_log_probs)  # pi / pi_old, from the log-probs
    x = np.asarray(ref_log_probs, dtype=float) - log_probs  # log(pi_ref / pi)
    return rho * (np.expm1(x) - x)


def k3_with_ratio_derivative(log_probs, old_log_probs, ref_log_probs):
    # d(rho k3)/dy = k3 drho/dy + rho dk3/dy = rho k3 + rho (1 - e^x) = rho (k3 + 1 - e^x) = rho * (-x)
    rho = np.exp(np.asarray(log_probs, dtype=float) - old_log_probs)
    return rho * (np.asarray(log_probs, dtype=float) - ref_log_probs)
