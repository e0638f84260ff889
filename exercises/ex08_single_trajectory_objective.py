r"""Exercise 8 -- The objective of one trajectory.

Read: chapter 9, "The objective from one trajectory"
      book/_build/html/chapters/09_objective_trajectory.html  (source: book/chapters/09_objective_trajectory.md)

Task
----
Write ``trajectory_objective(rewards, log_probs, gamma)``: the notes'
single-trajectory objective

.. math:: J(\theta) = \sum_t G_t \log \pi_\theta(a_t \mid s_t),

one term per time step: the return :math:`G_t = r_t + \gamma G_{t+1}` (from
t onward, computed backward) times the log-probability of the action taken.
(No :math:`\gamma^t` factor, no minus sign: this is the objective, not the loss.)
Compute :math:`G_t` in a loop: episodes can be thousands of steps long, and
:math:`\gamma^t` underflows to 0 on them.

Parameters
----------
rewards : list of numbers (ints or floats) or 1-d numpy array of float, length T >= 0; ``rewards[t]`` = :math:`r_t`
log_probs : list of float or 1-d numpy array of float, length T
    ``log_probs[t]`` = :math:`\log \pi_\theta(a_t \mid s_t)` (<= 0; exactly 0 for an action of probability 1)
gamma : float in [0, 1]

Returns
-------
float (the arguments are left unchanged)

Example (the notes: returns 2, 3, 4, 5; probabilities 0.4, 0.3, 0.5, 0.7)
-------
    2 log 0.4 + 3 log 0.3 + 4 log 0.5 + 5 log 0.7 = -10.0 (rounded)

Grade it
--------
    reinforce-edu grade exercises/ex08_single_trajectory_objective.py
or in a notebook::

    from reinforce_edu.grading import check
    check("trajectory_objective", trajectory_objective)
"""


def trajectory_objective(rewards, log_probs, gamma):
    raise NotImplementedError("write trajectory_objective: see the docstring of this file")
