r"""Exercise 7 -- Softmax probabilities, and sampling an action from them.

Read: chapter 7, "Why neural networks, and why stochastic policies"  book/_build/html/chapters/07_neural_stochastic.html
      chapter 8, "The policy pi_theta"                                book/_build/html/chapters/08_policy.html
      (sources: book/chapters/07_neural_stochastic.md, book/chapters/08_policy.md)

Task
----
Write two functions.

``softmax(logits)``: the probabilities :math:`\pi_\theta(\cdot \mid s)` a
policy network's last layer produces from its logits :math:`z`,

.. math:: \mathrm{softmax}(z)_a = \frac{e^{z_a}}{\sum_b e^{z_b}},

computed so that it works for logits like 1000, or 2000 apart, too
(:math:`e^{1000}` overflows; :math:`\mathrm{softmax}(z) = \mathrm{softmax}(z - c)`
for any constant :math:`c`, and only :math:`c = \max_a z_a` keeps every exponent <= 0).

``sample_action(probs, u)``: the action a stochastic policy takes, by
inverse-CDF sampling from one uniform number ``u`` in [0, 1): the first
action :math:`a` with :math:`u < \pi(0) + \pi(1) + \cdots + \pi(a)`.  (With
probabilities 0.4, 0.3, 0.2, 0.1: ``u`` in [0, 0.4) gives 0, [0.4, 0.7) gives 1, ...)
An action of probability 0 is never returned: when rounding leaves the total of
the probabilities at or below ``u`` (``probs = [0.1] * 10 + [0.0]`` sums to
``1 - 2**-53`` in floats), return the last action of positive probability.
No randomness inside: the same ``u`` always gives the same action.

Parameters
----------
logits : 1-d numpy array of float (or a list of numbers), length A >= 1
probs : 1-d numpy array of float, probabilities summing to 1 (up to rounding), some of them 0
u : float in [0, 1) (an int 0 too)

Returns
-------
``softmax``: numpy array of float64, shape (A,); ``sample_action``: int.
Neither changes the array it is given.

Grade it
--------
    reinforce-edu grade exercises/ex07_softmax_policy.py
or in a notebook::

    from reinforce_edu.grading import check
    check("softmax_policy", softmax, sample_action)
"""


def softmax(logits):
    raise NotImplementedError("write softmax: see the docstring of this file")


def sample_action(probs, u):
    raise NotImplementedError("write sample_action: see the docstring of this file")
