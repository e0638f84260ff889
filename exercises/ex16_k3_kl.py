r"""Exercise 16 -- the k3 estimator of the KL penalty.

Read: chapter 15, "From grid worlds to language models"
      book/_build/html/chapters/15_language_models.html  (source: book/chapters/15_language_models.md)

Task
----
Write ``k3_kl(log_probs, ref_log_probs)``: GRPO's per-token estimate of
:math:`\mathrm{KL}(\pi_\theta \,\|\, \pi_{\text{ref}})` from a token sampled from
:math:`\pi_\theta`.  With

.. math:: x = \log \pi_{\text{ref}}(o_t \mid o_{<t}) - \log \pi_\theta(o_t \mid o_{<t}),
          \qquad k_3 = e^{x} - x - 1,

computed elementwise.  :math:`k_3 \ge 0`, it is 0 where the two log-probs
agree, and its mean over a token drawn from :math:`\pi_\theta` is exactly the KL
of that next-token distribution.

Parameters
----------
log_probs : 1-d numpy array of float (or a list), length n >= 0
    log pi_theta of the sampled tokens: <= 0, as low as -1000 (exactly 0 for a
    token of probability 1).
ref_log_probs : 1-d numpy array of float (or a list), same length
    log pi_ref of the same tokens; :math:`|x|` is at most 700.  Compute
    :math:`x` from the log-probs (``exp(-1000)`` is 0 in floats) and never
    clamp it.

Returns
-------
numpy array of float64 of the same length (the arguments are left unchanged)

Example
-------
log_probs (log 0.5,), ref_log_probs (log 0.25,): x = -log 2, so
k3 = 1/2 + log 2 - 1 = 0.19315...

Grade it
--------
    reinforce-edu grade exercises/ex16_k3_kl.py
or in a notebook::

    from reinforce_edu.grading import check
    check("k3_kl", k3_kl)
"""


def k3_kl(log_probs, ref_log_probs):
    raise NotImplementedError("write k3_kl: see the docstring of this file")
