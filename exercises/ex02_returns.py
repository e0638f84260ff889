r"""Exercise 2 -- Discounted returns, computed backward.

Read: chapter 3, "Trajectories and returns"      book/_build/html/chapters/03_trajectories_returns.html
      chapter 4, "Values and the Bellman equation" book/_build/html/chapters/04_values_bellman.html
      (sources: book/chapters/03_trajectories_returns.md, book/chapters/04_values_bellman.md)

Task
----
Write ``discounted_returns(rewards, gamma)``: the return :math:`G_t` of every
time step of one episode,

.. math:: G_t = r_t + \gamma r_{t+1} + \gamma^2 r_{t+2} + \cdots = \sum_{k \ge 0} \gamma^k r_{t+k},

in one backward pass with the recursion :math:`G_t = r_t + \gamma G_{t+1}`,
starting from :math:`G_T = 0` after the last reward.  Use a loop: episodes
can be thousands of steps long (deeper than Python's recursion limit), and
:math:`\gamma^t` underflows to 0 on them, so never divide by it.

Conventions
-----------
``rewards[t]`` is :math:`r_t`, the reward of the move from :math:`s_t` to
:math:`s_{t+1}`; ``returns[t]`` must be :math:`G_t`.  An episode with T rewards
has T returns.

Parameters
----------
rewards : a list of numbers (ints or floats) or a 1-d numpy array of float, length T >= 0
gamma : float in [0, 1] (0 and 1 included; an int 0 or 1 too)

Returns
-------
a list of float or a 1-d numpy array of float64, length T: ``returns[t]`` = :math:`G_t`.
``rewards`` itself must be left unchanged (the caller still needs it).

Example (the notes' trajectory on the Figure 1 world)
-------
>>> discounted_returns([-1, -1, -1, 5], 1.0)
[2.0, 3.0, 4.0, 5.0]

Grade it
--------
    reinforce-edu grade exercises/ex02_returns.py
or in a notebook::

    from reinforce_edu.grading import check
    check("returns", discounted_returns)
"""


def discounted_returns(rewards, gamma):
    raise NotImplementedError("write discounted_returns: see the docstring of this file")
