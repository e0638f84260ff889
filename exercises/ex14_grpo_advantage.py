r"""Exercise 14 -- GRPO's group-normalised advantage.

Read: chapter 15, "From grid worlds to language models"
      book/_build/html/chapters/15_language_models.html  (source: book/chapters/15_language_models.md)

Task
----
Write ``grpo_advantages(rewards)``: for a group of :math:`K` answers to the same
prompt with verifier rewards :math:`r_1, \ldots, r_K`, GRPO's advantage of each
answer is its reward minus the group mean, divided by the group's standard
deviation plus a small constant,

.. math:: A_i = \frac{r_i - \bar r}{\operatorname{std}(r) + \epsilon},
          \qquad \bar r = \frac{1}{K}\sum_j r_j, \qquad \epsilon = 10^{-4},

where :math:`\operatorname{std}` is the *sample* standard deviation
(``ddof = 1``: divide the sum of squared deviations by :math:`K - 1`), as in
common GRPO code.  A group whose answers all score the same carries no signal:
every advantage is 0.  Compute the standard deviation from the deviations
:math:`r_i - \bar r`: rewards can be large (near :math:`10^6`), where
:math:`E[r^2] - E[r]^2` loses its digits.

Parameters
----------
rewards : 1-d numpy array of float (or a list of numbers), length K >= 2 (the group size)

Returns
-------
numpy array of float64, shape (K,) (``rewards`` is left unchanged)

Example
-------
rewards (1, 0, 0, 0): mean 1/4, sample std 1/2, so A_0 = 0.75 / 0.5001 = 1.49970...
and A_1 = A_2 = A_3 = -0.25 / 0.5001.

Grade it
--------
    reinforce-edu grade exercises/ex14_grpo_advantage.py
or in a notebook::

    from reinforce_edu.grading import check
    check("grpo_advantage", grpo_advantages)
"""


def grpo_advantages(rewards):
    raise NotImplementedError("write grpo_advantages: see the docstring of this file")
