r"""Exercise 1 -- One step on the grid.

Read: chapter 2, "The Markov decision process"
      book/_build/html/chapters/02_mdp.html  (source: book/chapters/02_mdp.md)

Task
----
Write ``next_cell(cell, action, width, height)``: the cell :math:`s'` the agent
reaches when it takes action :math:`a` in cell :math:`s = (x, y)` of an open
``width`` x ``height`` grid (no walls, no slip) -- the transition
:math:`s \xrightarrow{a} s'` of a deterministic grid world.

Conventions (the book's)
------------------------
* A cell is ``(x, y)`` with ``(0, 0)`` the *bottom-left* cell; x grows to the
  right, y grows *upward*; valid cells have ``0 <= x < width``, ``0 <= y < height``.
* Actions: ``0 = →`` (right), ``1 = ↑`` (up), ``2 = ←`` (left), ``3 = ↓`` (down).
* A move that would leave the grid is a *bump*: the agent stays in ``cell``.

Parameters
----------
cell : tuple (x, y) of int, a valid cell of the grid
action : int, one of 0, 1, 2, 3
width, height : int, at least 1 (grids of 1 x 1 and of 50 x 40 too)

Returns
-------
tuple (x, y) of int (a tuple, not a list)

Examples (the notes' moves from (2, 3), on a 5 x 5 grid)
--------
>>> next_cell((2, 3), 0, 5, 5)
(3, 3)
>>> next_cell((2, 3), 1, 5, 5)
(2, 4)
>>> next_cell((0, 0), 2, 5, 5)   # bump into the left border
(0, 0)

Grade it
--------
    reinforce-edu grade exercises/ex01_grid_step.py
or in a notebook::

    from reinforce_edu.grading import check
    check("grid_step", next_cell)
"""


def next_cell(cell, action, width, height):
    raise NotImplementedError("write next_cell: see the docstring of this file")
