r"""Exercise 1, one step on the grid: ``next_cell(cell, action, width, height)``.

The reference is the grid world's own move (:meth:`GridWorld.intended_next_cell` on an open grid); the known
mistakes are wrapping, y growing downward, swapped axes, an off-by-one border, no bump.  Then the checks, each
worth points.
"""

from __future__ import annotations

from functools import lru_cache

from hypothesis import strategies as st

from ...gridworld import GridWorld
from ...strategies import Arg, convert, draw_container, draw_scalar
from ..cases import lit
from ..outputs import Cell
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake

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


def next_cell_wrapping(cell, action, width, height):
    """Moves that wrap around the border (a torus) instead of bumping."""
    dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[int(action)]
    return ((cell[0] + dx) % width, (cell[1] + dy) % height)


def next_cell_y_down(cell, action, width, height):
    """y growing downward (screen coordinates): up and down swapped."""
    swapped = {0: 0, 1: 3, 2: 2, 3: 1}[int(action)]
    return next_cell(cell, swapped, width, height)


def next_cell_swapped_axes(cell, action, width, height):
    """Left/right move y and up/down move x."""
    dx, dy = ((0, 1), (1, 0), (0, -1), (-1, 0))[int(action)]
    x, y = cell[0] + dx, cell[1] + dy
    return (x, y) if 0 <= x < width and 0 <= y < height else tuple(cell)


def next_cell_off_by_one_border(cell, action, width, height):
    """``x <= width`` instead of ``x < width``: one step past the right and top borders allowed."""
    dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[int(action)]
    x, y = cell[0] + dx, cell[1] + dy
    return (x, y) if 0 <= x <= width and 0 <= y <= height else tuple(cell)


def next_cell_no_bump(cell, action, width, height):
    """No border at all: the move always happens."""
    dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[int(action)]
    return (cell[0] + dx, cell[1] + dy)


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("cell", types=("tuple", "list"), elements=("int",), lengths=(2, 2)),
    Arg("action", types=("int",), values=(0, 3), boundaries=(0, 3)),
    Arg("width", types=("int",), values=(1, 6), boundaries=(1, 6)),
    Arg("height", types=("int",), values=(1, 6), boundaries=(1, 6)),
)


@st.composite
def _domain_cases(draw):
    cell, action, width, height = DOMAIN
    w = draw_scalar(draw, width, choices=range(1, 7))
    h = draw_scalar(draw, height, choices=range(1, 7))
    x = draw(st.sampled_from(sorted({0, w - 1, draw(st.integers(0, w - 1))})))
    y = draw(st.sampled_from(sorted({0, h - 1, draw(st.integers(0, h - 1))})))
    return {"cell": [x, y], "action": draw_scalar(draw, action, choices=range(4)), "width": w, "height": h,
            "types": {"cell": draw_container(draw, cell)}}


def _cell_build(case):
    kind = case.get("types", {}).get("cell", "tuple")
    return (convert(case["cell"], kind), case["action"], case["width"], case["height"]), {}


def _cell_code(case):
    cell = case["cell"] if case.get("types", {}).get("cell") == "list" else tuple(case["cell"])
    return [f"next_cell({lit(cell)}, {case['action']}, {case['width']}, {case['height']})"
            f"  # action {ARROWS[case['action']]} on a {case['width']} x {case['height']} grid"]


NEXT_CELL = FunctionSpec(
    name="next_cell",
    signature="next_cell(cell, action, width, height)",
    build=_cell_build,
    code=_cell_code,
    reference=next_cell,
    output=Cell(name="the next cell"),
    mistakes=(
        Mistake("wraps_around", "moves wrap around the border (x = width - 1 moving right lands on x = 0); "
                "a move off the grid is a bump: the agent stays where it is", next_cell_wrapping),
        Mistake("y_down", "y grows downward (screen coordinates): ↑ (action 1) must increase y, (0, 0) is the "
                "bottom-left cell", next_cell_y_down),
        Mistake("swapped_axes", "x and y are swapped: → and ← change x, ↑ and ↓ change y", next_cell_swapped_axes),
        Mistake("border_off_by_one", "the border test is off by one (x <= width instead of x < width): cells run "
                "from 0 to width - 1", next_cell_off_by_one_border),
        Mistake("no_bump", "the border is ignored: the move leaves the grid; a move off the grid must leave the "
                "cell unchanged", next_cell_no_bump),
    ),
)


@st.composite
def _interior_moves(draw):
    width, height = draw(st.integers(3, 6)), draw(st.integers(3, 6))
    cell = [draw(st.integers(1, width - 2)), draw(st.integers(1, height - 2))]
    return {"cell": cell, "action": draw(st.integers(0, 3)), "width": width, "height": height}


@st.composite
def _border_moves(draw):
    width, height = draw(st.integers(1, 5)), draw(st.integers(1, 5))
    action = draw(st.integers(0, 3))
    x, y = draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1))
    x = {0: width - 1, 2: 0}.get(action, x)
    y = {1: height - 1, 3: 0}.get(action, y)
    return {"cell": [x, y], "action": action, "width": width, "height": height}


@st.composite
def _thin_grids(draw):
    if draw(st.booleans()):
        width, height = 1, draw(st.integers(1, 4))
    else:
        width, height = draw(st.integers(1, 4)), draw(st.integers(1, 2))
    return {"cell": [draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1))],
            "action": draw(st.integers(0, 3)), "width": width, "height": height}


EX01 = Exercise(
    1, "grid_step", "grid_step", "One step on the grid", (CH[2],), (NEXT_CELL,),
    (
        Check("notes_moves", "the four moves from (2, 3) listed in the notes", 2, NEXT_CELL,
              "From (2, 3): → gives (3, 3), ↑ gives (2, 4), ← gives (1, 3), ↓ gives (2, 2). Actions are "
              "0 = →, 1 = ↑, 2 = ←, 3 = ↓ and y grows upward.",
              CH[2], examples=tuple({"cell": [2, 3], "action": a, "width": 5, "height": 5} for a in range(4))),
        Check("interior_moves", "moves between interior cells", 3, NEXT_CELL,
              "A move changes one coordinate by one: → (x+1, y), ↑ (x, y+1), ← (x-1, y), ↓ (x, y-1).",
              CH[2], strategy=_interior_moves()),
        Check("border_bumps", "moves into the border bump (the agent stays)", 3, NEXT_CELL,
              "Cells are (x, y) with 0 <= x < width and 0 <= y < height; a move that would leave the grid "
              "leaves the agent where it is (a bump, which still costs the step).",
              CH[2], strategy=_border_moves()),
        Check("thin_grids", "every cell and move of 1-wide and 1- or 2-high grids", 2, NEXT_CELL,
              "Same rules on very narrow grids.", CH[2], strategy=_thin_grids(), hidden=True),
        Check("domain", "the whole declared domain: every border, 1-wide and 1-high grids, the cell as a tuple or a "
              "list", 2, NEXT_CELL, "Cells are (x, y) with 0 <= x < width and 0 <= y < height; a move off the grid "
              "is a bump.", CH[2], strategy=_domain_cases(), max_examples=60),
    ),
)
