r"""Exercise 3 -- The probability of a trajectory.

Read: chapter 10, "The objective as an expectation"
      book/_build/html/chapters/10_objective_expectation.html  (source: book/chapters/10_objective_expectation.md)

Task
----
Write ``trajectory_probability(mdp, policy, trajectory)``: the probability
that running the policy produces exactly this trajectory
:math:`\tau = (s_0, a_0, r_0, s_1, \ldots, s_T)`,

.. math:: P(\tau \mid \theta) = \rho_0(s_0) \prod_{t=0}^{T-1} \pi(a_t \mid s_t)\, P(s_{t+1} \mid s_t, a_t).

In a deterministic world with a fixed start this is just the product of the
policy's probabilities along the path; in a slippery world
:math:`P(s_{t+1} \mid s_t, a_t)` is not 1.

Conventions
-----------
* ``mdp`` is a :class:`reinforce_edu.TabularMDP`: ``mdp.initial[s]`` is
  :math:`\rho_0(s)`, ``mdp.transitions[s, a, s_next]`` is :math:`P(s' \mid s, a)`.
* ``policy[s, a]`` is :math:`\pi(a \mid s)` (a numpy array of float, shape (S, A));
  some entries are 0 and some tiny (0.001): every factor counts.
* ``trajectory.states`` (T + 1 state indices), ``trajectory.actions`` (T
  action indices), ``trajectory.rewards`` (T rewards; not needed here).  The
  grader's trajectories never continue past a terminal state.

Returns
-------
float, :math:`P(\tau)` (0 when some step is impossible); ``policy`` is left unchanged.

Example (the notes' path →↑→→ with pi = 0.4, 0.3, 0.5, 0.7 along it)
-------
    0.4 * 0.3 * 0.5 * 0.7 = 0.042

Grade it
--------
    reinforce-edu grade exercises/ex03_trajectory_probability.py
or in a notebook::

    from reinforce_edu.grading import check
    check("trajectory_probability", trajectory_probability)
"""


def trajectory_probability(mdp, policy, trajectory):
    raise NotImplementedError("write trajectory_probability: see the docstring of this file")
