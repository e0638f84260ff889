"""Worlds by name: the book's grid worlds and Gymnasium's toy-text grids, for the trainers and the command line.

:data:`WORLD_NAMES` lists every name :func:`resolve_world` accepts: the grid worlds of
:data:`reinforce_edu.gridworld.WORLDS` (``"figure1"``, ``"figure1-slippery"``, ``"maze"``) and the Gymnasium
environments of :data:`reinforce_edu.gymnasium_grid.GYMNASIUM_WORLDS` (read through ``env.unwrapped.P``;
these need the optional dependency gymnasium).
"""

from __future__ import annotations

from typing import Any

from .gridworld import WORLDS, make_world
from .gymnasium_grid import GYMNASIUM_WORLDS, gymnasium_world
from .mdp import TabularMDP, as_mdp
from .validation import check_choice

#: Every world name :func:`resolve_world` accepts: the grid worlds (sorted), then the Gymnasium ones.
WORLD_NAMES = tuple(sorted(WORLDS)) + GYMNASIUM_WORLDS


def resolve_world(world: Any) -> tuple[Any, TabularMDP]:
    """``(world, mdp)`` from a world object or a name in :data:`WORLD_NAMES`.

    Parameters
    ----------
    world : str, GridWorld, GymnasiumGrid or TabularMDP
        A name is made into its world; anything else is kept as it is.

    Returns
    -------
    world
        The world object (a name made into one).
    mdp : TabularMDP
        Its MDP.

    Raises
    ------
    ValueError
        ``world`` is a string that is not in :data:`WORLD_NAMES`.
    """
    if isinstance(world, str):
        check_choice(world, "world", list(WORLD_NAMES))
        world = make_world(world) if world in WORLDS else gymnasium_world(world)
    return world, as_mdp(world)
