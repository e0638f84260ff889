r"""Exercise 9 -- The exact objective, by enumerating every trajectory.

Read: chapter 10, "The objective as an expectation"
      book/_build/html/chapters/10_objective_expectation.html  (source: book/chapters/10_objective_expectation.md)

Task
----
Write ``exact_expected_return(mdp, policy, horizon)``: the expected return

.. math:: J = \mathbb{E}_{\tau \sim \pi}[G_0] = \sum_\tau P(\tau)\, G_0(\tau),
   \qquad G_0 = \sum_{t} \gamma^t r_t,

as a sum over *every* trajectory of at most ``horizon`` actions: start in
each :math:`s_0` with :math:`\rho_0(s_0) > 0`; from a non-terminal state take
every action with :math:`\pi(a \mid s) > 0` and every next state with
:math:`P(s' \mid s, a) > 0`; a trajectory ends when it enters a terminal state
or when it has ``horizon`` actions (it is then cut, and still counts).
:math:`P(\tau) = \rho_0(s_0)\prod_t \pi(a_t \mid s_t) P(s_{t+1} \mid s_t, a_t)`.
(Only tiny worlds allow this; chapter 10 explains why nobody computes it on large ones.)

Conventions
-----------
``mdp.initial``, ``mdp.transitions``, ``mdp.rewards``, ``mdp.terminal``, ``mdp.gamma``;
``policy[s, a]`` = :math:`\pi(a \mid s)` (a numpy array of float, shape (S, A); some
entries are 0, some tiny such as 0.001: every action with :math:`\pi(a \mid s) > 0` counts).
``horizon`` is an int >= 0 (0 gives J = 0).

Returns
-------
float (``policy`` is left unchanged)

Example
-------
On the Figure 1 world, following →↑→→ ends after 4 actions with G_0 = 2, so J = 2
for horizon 4 and more; with horizon 3 the episode is cut with G_0 = -3.

Grade it
--------
    reinforce-edu grade exercises/ex09_exact_objective.py
or in a notebook::

    from reinforce_edu.grading import check
    check("exact_objective", exact_expected_return)
"""


def exact_expected_return(mdp, policy, horizon):
    raise NotImplementedError("write exact_expected_return: see the docstring of this file")
