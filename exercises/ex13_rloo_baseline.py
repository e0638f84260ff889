r"""Exercise 13 -- The leave-one-out (RLOO) group baseline.

Read: chapter 13, "Reward-to-go, baselines and variance"
      book/_build/html/chapters/13_variance.html  (source: book/chapters/13_variance.md)

Task
----
Write ``rloo_advantages(rewards)``: for a group of :math:`K` episodes (for a
language model: K answers to the same prompt) with rewards :math:`r_1, \ldots, r_K`,
the advantage of each episode against the mean of the *other* episodes,

.. math:: A_i = r_i - \frac{1}{K - 1} \sum_{j \ne i} r_j.

Leaving episode i out of its own baseline keeps the baseline independent of
episode i's action, so the policy gradient stays unbiased.

Parameters
----------
rewards : 1-d numpy array of float (or a list of numbers), length K >= 2 (the group size)

Returns
-------
numpy array of float64, shape (K,) (``rewards`` is left unchanged)

Example
-------
rewards (1, 0, 0, 1): A_0 = 1 - (0 + 0 + 1)/3 = 2/3, A_1 = 0 - (1 + 0 + 1)/3 = -2/3.

Grade it
--------
    reinforce-edu grade exercises/ex13_rloo_baseline.py
or in a notebook::

    from reinforce_edu.grading import check
    check("rloo_baseline", rloo_advantages)
"""


def rloo_advantages(rewards):
    raise NotImplementedError("write rloo_advantages: see the docstring of this file")
