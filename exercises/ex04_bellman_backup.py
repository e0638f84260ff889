r"""Exercise 4 -- One Bellman backup.

Read: chapter 5, "The general Bellman equation and expectations"
      book/_build/html/chapters/05_general_bellman.html  (source: book/chapters/05_general_bellman.md)

Task
----
Write ``bellman_backup(mdp, values, state, action)``: the expected one-step
target of taking action :math:`a` in state :math:`s` and then being worth
:math:`V(s')`,

.. math::

   \mathbb{E}\big[r + \gamma V(s') \mid s, a\big]
   = \sum_{s'} P(s' \mid s, a)\,\big[R(s, a, s') + \gamma V(s')\big].

Each possible next state contributes its value, weighted by how likely it is.
The notes' example: if → goes right with probability 0.8 and slips up with
0.2, both paying -1, the backup is
:math:`0.8\,[-1 + \gamma V(s'_1)] + 0.2\,[-1 + \gamma V(s'_2)]`.

Conventions
-----------
* ``mdp.transitions[s, a, s_next]`` = :math:`P(s' \mid s, a)`,
  ``mdp.rewards[s, a, s_next]`` = :math:`R(s, a, s')`, ``mdp.gamma`` = :math:`\gamma`,
  ``mdp.n_states``, ``mdp.n_actions``.
* ``values[s]`` is :math:`V(s)` (numpy array of float, shape (S,)); terminal states have value 0.
* ``state`` is not terminal; ``gamma`` may be 0 or 1, and some next states have probability 0 or 0.001.

Returns
-------
float (``values`` is left unchanged)

Grade it
--------
    reinforce-edu grade exercises/ex04_bellman_backup.py
or in a notebook::

    from reinforce_edu.grading import check
    check("bellman_backup", bellman_backup)
"""


def bellman_backup(mdp, values, state, action):
    raise NotImplementedError("write bellman_backup: see the docstring of this file")
