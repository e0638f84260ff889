r"""Exercise 5 -- Value iteration.

Read: chapter 4, "Values and the Bellman equation"
      book/_build/html/chapters/04_values_bellman.html  (source: book/chapters/04_values_bellman.md)
      and chapter 5 for the general (stochastic) form.

Task
----
Write ``value_iteration(mdp, tol=1e-10)``: solve the Bellman optimality equation

.. math:: V^*(s) = \max_a \sum_{s'} P(s' \mid s, a)\,\big[R(s, a, s') + \gamma V^*(s')\big]

by synchronous sweeps: start from :math:`V_0 = 0`, compute
:math:`V_{k+1}(s) = \max_a \sum_{s'} P(s' \mid s, a)[R(s,a,s') + \gamma V_k(s')]`
for every state at once, and stop when no value changes by more than ``tol``.
Terminal states keep value 0.

Conventions
-----------
``mdp.transitions[s, a, s_next]``, ``mdp.rewards[s, a, s_next]``, ``mdp.gamma``,
``mdp.terminal[s]`` (bool), ``mdp.n_states``, ``mdp.n_actions``.  The grader
only gives MDPs for which the sweeps converge (gamma from 0 to 1; with gamma =
0.99 they take thousands of sweeps: stop on ``tol``, never after a fixed count).

Returns
-------
numpy array of float64, shape (S,): ``values[s]`` = :math:`V^*(s)`

Example
-------
On the Figure 1 world (gamma = 1) the start (0, 0) has V* = 2: three steps of -1, then +5.

Grade it
--------
    reinforce-edu grade exercises/ex05_value_iteration.py
or in a notebook::

    from reinforce_edu.grading import check
    check("value_iteration", value_iteration)
"""


def value_iteration(mdp, tol=1e-10):
    raise NotImplementedError("write value_iteration: see the docstring of this file")
