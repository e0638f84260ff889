r"""Exercise 1, one step on the grid: ``next_cell(cell, action, width, height)``; the reference is the grid world's
own move; the mistakes are wrapping, y growing downward, swapped axes, an off-by-one border, no bump."""

from __future__ import annotations

from functools import lru_cache, partial

from ...gridworld import ACTION_MOVES, GridWorld
from ..outputs import Cell, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import contract

ARROWS = ("→ (right)", "↑ (up)", "← (left)", "↓ (down)")


@lru_cache(maxsize=64)
def open_grid(width: int, height: int) -> GridWorld:
    """A ``width`` x ``height`` grid without walls or terminals (the start cell is only a marker)."""
    rows = ["." * width for _ in range(height)]
    rows[-1] = "S" + rows[-1][1:]
    return GridWorld(tuple(rows), {}, name=f"open {width}x{height}")


def next_cell(cell, action, width, height):
    """Where ``action`` moves from ``cell`` on an open grid: :meth:`GridWorld.intended_next_cell`."""
    return open_grid(int(width), int(height)).intended_next_cell(tuple(cell), int(action))


def _moved(cell, action, width, height, *, moves=ACTION_MOVES, wrap=False, inclusive=False, bump=True):
    """One move with one mistake switched on: other moves, wrapping, ``<=`` at the border, no bump."""
    dx, dy = moves[int(action)]
    x, y = cell[0] + dx, cell[1] + dy
    if wrap:
        return (x % width, y % height)
    inside = (0 <= x <= width and 0 <= y <= height) if inclusive else (0 <= x < width and 0 <= y < height)
    return (x, y) if inside or not bump else tuple(cell)


def _variant(**switches):
    return lambda cell, action, width, height: _moved(cell, action, width, height, **switches)


NEXT_CELL = FunctionSpec(
    "next_cell", "next_cell(cell, action, width, height)",
    (Param("cell", "array", containers=("tuple",)), Param("action"), Param("width"), Param("height")),
    next_cell, Cell(name="the next cell"), Returns("cell"),
    mistakes=(
        Mistake("wraps_around", "moves wrap around the border (x = width - 1 moving right lands on x = 0); "
                "a move off the grid is a bump: the agent stays where it is", _variant(wrap=True)),
        Mistake("y_down", "y grows downward (screen coordinates): ↑ (action 1) must increase y, (0, 0) is the "
                "bottom-left cell", _variant(moves=((1, 0), (0, -1), (-1, 0), (0, 1)))),
        Mistake("swapped_axes", "x and y are swapped: → and ← change x, ↑ and ↓ change y",
                _variant(moves=((0, 1), (1, 0), (0, -1), (-1, 0)))),
        Mistake("border_off_by_one", "the border test is off by one (x <= width instead of x < width): cells run "
                "from 0 to width - 1", _variant(inclusive=True)),
        Mistake("no_bump", "the border is ignored: the move leaves the grid; a move off the grid must leave the "
                "cell unchanged", _variant(bump=False)),
    ),
    note=lambda case: f"action {ARROWS[case['action']]} on a {case['width']} x {case['height']} grid",
)


def _moves(d, *, where="any", max_side=6):
    """A move on a grid: from an interior cell, into the border, on a thin grid, or anywhere (borders often)."""
    if where == "thin":
        width, height = (1, d.integer(1, 4)) if d.boolean() else (d.integer(1, 4), d.integer(1, 2))
    else:
        low = 3 if where == "interior" else 1
        width, height = d.integer(low, max_side), d.integer(low, max_side)
    action = d.integer(0, 3)
    if where == "interior":
        cell = [d.integer(1, width - 2), d.integer(1, height - 2)]
    else:
        cell = [d.edge(0, width - 1), d.edge(0, height - 1)]
    if where == "border":
        cell = [{0: width - 1, 2: 0}.get(action, cell[0]), {1: height - 1, 3: 0}.get(action, cell[1])]
    return {"cell": cell, "action": action, "width": width, "height": height}


_BORDER = ("Cells are (x, y) with 0 <= x < width and 0 <= y < height; a move that would leave the grid leaves the "
           "agent where it is (a bump, which still costs the step).")
_CORNERS = tuple({"cell": cell, "action": a, "width": w, "height": h} for w, h, cell in
                 ((1, 1, [0, 0]), (6, 1, [5, 0]), (1, 6, [0, 5]), (50, 40, [49, 39])) for a in range(4))

EX01 = Exercise(
    1, "grid_step", "grid_step", "One step on the grid", (CH[2],), (NEXT_CELL,),
    (
        Check("notes_moves", "the four moves from (2, 3) listed in the notes", 2, NEXT_CELL,
              "From (2, 3): → gives (3, 3), ↑ gives (2, 4), ← gives (1, 3), ↓ gives (2, 2). Actions are "
              "0 = →, 1 = ↑, 2 = ←, 3 = ↓ and y grows upward.",
              CH[2], examples=tuple({"cell": [2, 3], "action": a, "width": 5, "height": 5} for a in range(4))),
        Check("interior_moves", "moves between interior cells", 3, NEXT_CELL,
              "A move changes one coordinate by one: → (x+1, y), ↑ (x, y+1), ← (x-1, y), ↓ (x, y-1).",
              CH[2], generator=partial(_moves, where="interior")),
        Check("border_bumps", "moves into the border bump (the agent stays)", 3, NEXT_CELL, _BORDER, CH[2],
              generator=partial(_moves, where="border", max_side=5)),
        Check("thin_grids", "every cell and move of 1-wide and 1- or 2-high grids", 2, NEXT_CELL,
              "Same rules on very narrow grids.", CH[2], generator=partial(_moves, where="thin"), hidden=True),
        Check("domain", "the whole domain: every border and corner, a 1 x 1 grid, 1-wide and 1-high grids, large "
              "grids", 2, NEXT_CELL, _BORDER, CH[2], examples=_CORNERS, generator=partial(_moves, max_side=50),
              count=30),
        contract(NEXT_CELL, CH[2], generator=_moves),
    ),
)
