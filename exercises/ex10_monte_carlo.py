r"""Exercise 10 -- A Monte Carlo estimate and its standard error.

Read: chapter 10, "The objective as an expectation"
      book/_build/html/chapters/10_objective_expectation.html  (source: book/chapters/10_objective_expectation.md)

Task
----
Write ``monte_carlo_estimate(samples)``: from :math:`N` sampled values
:math:`x_i` (for example the returns :math:`G_0(\tau_i)` of sampled
trajectories) return the Monte Carlo estimate of their expectation and its
standard error,

.. math:: \hat J = \frac{1}{N}\sum_i x_i, \qquad
   \mathrm{SE} = \frac{s}{\sqrt{N}}, \qquad
   s^2 = \frac{1}{N - 1} \sum_i (x_i - \hat J)^2

(:math:`s` is the *unbiased* sample standard deviation: divide by N - 1).
Compute the mean first, then the squared deviations: the samples can be
large (near :math:`10^6`), where :math:`E[x^2] - E[x]^2` loses every digit.

Parameters
----------
samples : list of numbers (ints or floats) or 1-d numpy array of float, length N >= 2

Returns
-------
tuple (mean, standard_error) of float (``samples`` is left unchanged)

Example
-------
Samples 2, 4, 4, 4, 5, 5, 7, 9: mean 5, s^2 = 32/7, standard error sqrt(32/7)/sqrt(8) = 0.7559.

Grade it
--------
    reinforce-edu grade exercises/ex10_monte_carlo.py
or in a notebook::

    from reinforce_edu.grading import check
    check("monte_carlo", monte_carlo_estimate)
"""


def monte_carlo_estimate(samples):
    raise NotImplementedError("write monte_carlo_estimate: see the docstring of this file")
