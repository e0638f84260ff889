r"""Exercise 6 -- Q from V, and V from Q.

Read: chapter 6, "V versus Q"
      book/_build/html/chapters/06_v_versus_q.html  (source: book/chapters/06_v_versus_q.md)

Task
----
Write two functions.

``q_from_v(mdp, values)``: the action values of one backup of :math:`V`,

.. math:: Q(s, a) = \sum_{s'} P(s' \mid s, a)\,\big[R(s, a, s') + \gamma V(s')\big],

for every state and action.  The rows of terminal states are 0, whatever
``values`` holds there (``values`` is any array of shape (S,)).

``v_from_q(policy, action_values)``: the state values of a policy,

.. math:: V(s) = \sum_a \pi(a \mid s)\, Q(s, a).

Conventions
-----------
``mdp.transitions[s, a, s_next]``, ``mdp.rewards[s, a, s_next]``, ``mdp.gamma``,
``mdp.terminal[s]``; ``values[s]`` = :math:`V(s)` (shape (S,)),
``action_values[s, a]`` = :math:`Q(s, a)` and ``policy[s, a]`` = :math:`\pi(a \mid s)` (shape (S, A));
all are numpy arrays of float.

Returns
-------
``q_from_v``: numpy array of float64 (S, A); ``v_from_q``: numpy array of float64 (S,).
Neither changes the arrays it is given.

Grade it
--------
    reinforce-edu grade exercises/ex06_q_and_v.py
or in a notebook::

    from reinforce_edu.grading import check
    check("q_and_v", q_from_v, v_from_q)
"""


def q_from_v(mdp, values):
    raise NotImplementedError("write q_from_v: see the docstring of this file")


def v_from_q(policy, action_values):
    raise NotImplementedError("write v_from_q: see the docstring of this file")
