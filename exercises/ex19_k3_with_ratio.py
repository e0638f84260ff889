r"""Exercise 19 -- k3 times the importance ratio, and its derivative.

Read: chapter 16, "The same algorithm in TRL"
      book/_build/html/chapters/16_trl.html  (source: book/chapters/16_trl.md)
      (k3 itself: chapter 15 and exercises/ex16_k3_kl.py)

Task
----
TRL's KL term (``use_bias_correction_kl=True``) is not k3 alone: the token was
drawn from :math:`\pi_{\text{old}}`, so TRL multiplies k3 by the importance ratio.
Per sampled token, with

.. math:: \rho = e^{\log\pi_\theta - \log\pi_{\text{old}}}, \qquad
          x = \log\pi_{\text{ref}} - \log\pi_\theta, \qquad k_3 = e^{x} - x - 1,

write two functions, both elementwise:

* ``k3_with_ratio(log_probs, old_log_probs, ref_log_probs)``: :math:`\rho\,k_3`;
* ``k3_with_ratio_derivative(log_probs, old_log_probs, ref_log_probs)``: its
  derivative with respect to :math:`\log\pi_\theta` of the token, the old and
  the reference log-probs held fixed.  (Mind that :math:`\rho` depends on
  :math:`\log\pi_\theta` too.)  Times the token's score
  :math:`\nabla_\theta\log\pi_\theta`, it is what autograd puts into the gradient.

Parameters (the same for both)
------------------------------
log_probs : 1-d numpy array of float64, length n >= 0
    log pi_theta of the sampled tokens: <= 0, as low as -1000 (exactly 0 for a
    token of probability 1).
old_log_probs : 1-d numpy array of float64, same length
    log pi_old of the same tokens (<= 0);
    ``|log_probs - old_log_probs|`` is at most 30.
ref_log_probs : 1-d numpy array of float64, same length
    log pi_ref of the same tokens (<= 0); ``|x|`` is at most 40.

Compute both exponents from the log-probs (``exp(-1000)`` is 0 in floats) and
never clamp them.  Simplify the derivative by hand before you compute it: a
difference of two numbers near :math:`e^{40}` keeps none of their digits.

Returns
-------
numpy array of float64 of the same length (the arguments are left unchanged)

Example
-------
log_probs (log 0.5,), old_log_probs (log 0.25,), ref_log_probs (log 0.25,):
rho = 2 and x = -log 2, so k3 = 1/2 + log 2 - 1 = 0.19315, rho k3 = 0.38629,
and the derivative is 2 log 2 = 1.38629.

Grade it
--------
    reinforce-edu grade exercises/ex19_k3_with_ratio.py
or in a notebook::

    from reinforce_edu.grading import check
    check("k3_with_ratio", k3_with_ratio, k3_with_ratio_derivative)
"""


def k3_with_ratio(log_probs, old_log_probs, ref_log_probs):
    raise NotImplementedError("write k3_with_ratio: see the docstring of this file")


def k3_with_ratio_derivative(log_probs, old_log_probs, ref_log_probs):
    raise NotImplementedError("write k3_with_ratio_derivative: see the docstring of this file")
