r"""Exercise 11 -- The gradient of log softmax with respect to the logits.

Read: chapter 12, "How the gradient flows"
      book/_build/html/chapters/12_gradient_flow.html  (source: book/chapters/12_gradient_flow.md)

Task
----
Write ``log_softmax_gradient(logits, action)``: the gradient of
:math:`\log \pi_\theta(a \mid s) = \log \mathrm{softmax}(z)_a` with respect to
the logits :math:`z`,

.. math:: \frac{\partial \log \mathrm{softmax}(z)_a}{\partial z_b} = [a = b] - \mathrm{softmax}(z)_b,

that is :math:`\mathrm{onehot}(a) - \mathrm{softmax}(z)`: the logit of the
action taken goes up, every other logit goes down in proportion to its
probability.  Make it work for logits like 1000, or 2000 apart, too.

Parameters
----------
logits : 1-d numpy array of float (or a list of numbers), length A >= 2
action : int in [0, A)

Returns
-------
numpy array of float64, shape (A,) (``logits`` is left unchanged)

Example
-------
>>> log_softmax_gradient(np.zeros(4), 0)
array([ 0.75, -0.25, -0.25, -0.25])

Grade it
--------
    reinforce-edu grade exercises/ex11_log_softmax_gradient.py
or in a notebook::

    from reinforce_edu.grading import check
    check("log_softmax_gradient", log_softmax_gradient)
"""


def log_softmax_gradient(logits, action):
    raise NotImplementedError("write log_softmax_gradient: see the docstring of this file")
