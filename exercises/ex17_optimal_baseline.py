r"""Exercise 17 -- The variance-optimal baseline.

Read: chapter 13, "Reward-to-go, baselines and variance"
      book/_build/html/chapters/13_variance.html  (source: book/chapters/13_variance.md)

Task
----
Write ``optimal_baseline(logits, rewards)`` for a one-step bandit: one state, a
softmax policy :math:`\pi = \mathrm{softmax}(z)` over the actions, and action
:math:`a` pays the reward :math:`r_a`. The REINFORCE estimate with a baseline
:math:`b` is :math:`(r_a - b)\,\nabla_z \log \pi_a` with
:math:`\nabla_z \log \pi_a = \mathrm{onehot}(a) - \pi`. Return the :math:`b` that
makes its variance smallest,

.. math:: b^* = \frac{\sum_a \pi_a\, r_a\, \lVert \mathrm{onehot}(a) - \pi \rVert^2}
                     {\sum_a \pi_a\, \lVert \mathrm{onehot}(a) - \pi \rVert^2}.

Parameters
----------
logits : 1-d numpy array of float (or a list of numbers), length A >= 2; they may be
    large (near 1000: compute pi from z - max(z)) and at most 20 apart
rewards : 1-d numpy array of float (or a list of numbers), length A

Returns
-------
float (the arguments are left unchanged)

Example
-------
logits (0, 1), rewards (1, 0): pi = (0.269, 0.731), and with two actions
b* = pi_1 r_0 + pi_0 r_1 = 0.731, while the value sum_a pi_a r_a is 0.269.

Grade it
--------
    reinforce-edu grade exercises/ex17_optimal_baseline.py
or in a notebook::

    from reinforce_edu.grading import check
    check("optimal_baseline", optimal_baseline)
"""


def optimal_baseline(logits, rewards):
    raise NotImplementedError("write optimal_baseline: see the docstring of this file")
