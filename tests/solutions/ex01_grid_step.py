"""Reference solution of exercises/ex01_grid_step.py (teachers only: see exercises/README.md)."""

# (dx, dy) of each action: 0 = right, 1 = up, 2 = left, 3 = down.
MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1))


def next_cell(cell, action, width, height):
    dx, dy = MOVES[action]
    x, y = cell[0] + dx, cell[1] + dy
    if 0 <= x < width and 0 <= y < height:
        return (x, y)
    return (cell[0], cell[1])  # a bump: the agent stays where it is
