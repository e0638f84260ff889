r"""Where a policy can go: graph searches on the support of :math:`P` and :math:`\pi`.

These questions have yes-or-no answers that need no numbers, only which probabilities are positive:

* which states can an episode reach from the start?  (:func:`reachable_states`; chapter 8's "a policy can
  shrink the set of states it visits, never enlarge it");
* from which states can the policy loop forever, never reaching a terminal?  (:func:`non_terminating_states`,
  and :func:`describe_loop` for a readable cycle in an error message);
* using only some allowed actions, from which states can an episode be made to end with probability 1, and
  by which actions?  (:func:`proper_actions`: the almost-sure reachability set of the terminals.)

The graph.  There is an edge :math:`s \to s'` for every action :math:`a` with :math:`\pi(a \mid s) > 0` (or
an allowed action) and :math:`P(s' \mid s, a) > 0`: the stored entries of row ``s*A + a`` of
``mdp.transition_matrix``.  An episode stops in a terminal state, so no edge leaves one.  Each search is a
breadth-first search, one vectorised frontier at a time, or one
:func:`scipy.sparse.csgraph.breadth_first_order`; none is quadratic in the number of states.

The functions take a :class:`~reinforce_edu.mdp.TabularMDP` (they read ``transition_matrix``,
``support_edges``, ``initial`` and ``terminal``) and a policy or an allowed-action mask of shape (S, A).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.sparse as sp

__all__ = ["describe_loop", "leaving_actions", "non_terminating_states", "proper_actions", "reachable_states"]


def _reach(sources_of_edges: np.ndarray, targets: np.ndarray, start: np.ndarray, expand: np.ndarray) -> np.ndarray:
    """States reachable along the edges ``sources_of_edges[i] -> targets[i]`` from the ``start`` mask, leaving only
    ``expand`` states.

    A breadth-first search, one frontier at a time; each level is one vectorised gather over the edge list.
    """
    reached = start.copy()
    frontier = start & expand
    while frontier.any():
        new = np.zeros_like(reached)
        new[targets[frontier[sources_of_edges]]] = True
        new &= ~reached
        reached |= new
        frontier = new & expand
    return reached


def reachable_states(mdp, policy: np.ndarray, sources: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
    """Boolean mask (S,) of the states reachable with positive probability from ``sources``.

    ``sources`` defaults to the support of the start distribution.  A policy only moves through actions it
    gives positive probability, and an episode stops at a terminal (which is reached, but not left).

    Examples
    --------
    In the Figure 1 world the uniform policy reaches every state:

    >>> import reinforce_edu as rl
    >>> mdp = rl.figure1_world().to_mdp()
    >>> int(reachable_states(mdp, rl.uniform_policy(mdp)).sum())
    16
    """
    start = np.zeros(mdp.n_states, dtype=bool)
    start[np.flatnonzero(mdp.initial > 0) if sources is None else np.asarray(list(sources), dtype=np.int64)] = True
    return _reach(*mdp.support_edges(policy), start, ~mdp.terminal)


def non_terminating_states(mdp, policy: np.ndarray) -> np.ndarray:
    """Mask (S,) of the non-terminal states from which the policy fails to terminate with probability 1.

    In a finite Markov chain an episode started in ``s`` ends with probability one exactly when every state
    reachable from ``s`` can itself reach a terminal state.  We compute the states that *cannot* reach a
    terminal (``stuck``), then every state that can reach a stuck state.

    Examples
    --------
    Always pushing up in the Figure 1 world, columns 0 and 1 end in the -1 and the +4 and (3, 0) in the +5,
    but column 2 and the top of column 3 bump against the top border forever:

    >>> import numpy as np
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> always_up = rl.deterministic_policy(world, np.full(16, rl.UP))
    >>> [world.cell(s) for s in np.flatnonzero(non_terminating_states(world.to_mdp(), always_up))]
    [(2, 0), (2, 1), (2, 2), (3, 2), (2, 3), (3, 3)]
    """
    sources, targets = mdp.support_edges(policy)
    out_of_live = ~mdp.terminal[sources]  # an episode stops in a terminal: no edge leaves one
    sources, targets = sources[out_of_live], targets[out_of_live]
    everywhere = np.ones(mdp.n_states, dtype=bool)
    # States that can reach a terminal: backward search from the terminals (edges reversed).
    can_finish = _reach(targets, sources, mdp.terminal.copy(), everywhere)
    stuck = ~can_finish
    # States that can reach a stuck state never finish for sure.
    doomed = _reach(targets, sources, stuck, everywhere)
    return doomed & ~mdp.terminal


def describe_loop(mdp, policy: np.ndarray, start: int) -> str:
    """A readable cycle the policy can follow forever from ``start`` (for error messages).

    Examples
    --------
    >>> import numpy as np
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> always_left = rl.deterministic_policy(world, np.full(16, rl.LEFT))
    >>> describe_loop(world.to_mdp(), always_left, world.state_index((0, 0)))
    '(0,0) --←--> (0,0)'
    """
    doomed = non_terminating_states(mdp, policy)
    matrix = mdp.transition_matrix
    path = [start]
    seen = {start: 0}
    state = start
    while True:
        options = [
            (a, s_next)
            for a in np.flatnonzero(policy[state] > 0)
            for s_next in matrix.indices[matrix.indptr[state * mdp.n_actions + a]:
                                         matrix.indptr[state * mdp.n_actions + a + 1]]
            if doomed[s_next]
        ]
        if not options:  # cannot happen for a doomed state, but never loop forever
            break
        action, state = int(options[0][0]), int(options[0][1])
        path.append(f"--{mdp.action_names[action]}-->")
        if state in seen:
            path.append(state)
            break
        seen[state] = len(path)
        path.append(state)
    return " ".join(mdp.state_names[p] if isinstance(p, int) else p for p in path)


def leaving_actions(mdp, inside: np.ndarray) -> np.ndarray:
    """Mask (S, A) of the pairs ``(s, a)`` with positive probability of moving to a live state outside ``inside``.

    Entering a terminal state is not leaving: the episode ends there.

    Examples
    --------
    On the corridor ``S..G``, with only the start inside, the start's move right leaves (its other three actions
    bump into the border and stay):

    >>> import numpy as np
    >>> import reinforce_edu as rl
    >>> mdp = rl.corridor_world(4).to_mdp()
    >>> leaving_actions(mdp, np.array([True, False, False, False]))[0].tolist()
    [True, False, False, False]
    """
    n, a = mdp.n_states, mdp.n_actions
    matrix = mdp.transition_matrix
    rows = np.repeat(np.arange(n * a), np.diff(matrix.indptr))
    outside = (matrix.data > 0) & ~np.asarray(inside, dtype=bool)[matrix.indices] & ~mdp.terminal[matrix.indices]
    return np.bincount(rows[outside], minlength=n * a).reshape(n, a) > 0


def proper_actions(mdp, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A policy over the ``allowed`` actions that ends every episode from as many states as possible.

    Parameters
    ----------
    mdp : TabularMDP
    allowed : array_like of bool, shape (S, A)
        ``allowed[s, a]``: the policy may take ``a`` in ``s`` (rows of terminal states are not read).

    Returns
    -------
    actions : ndarray of int, shape (S,)
        One such policy: in each state from which the terminals can be reached for sure, the lowest allowed
        action that moves it one breadth-first level closer to a terminal (elsewhere, and on terminals, the
        lowest allowed action).
    winning : ndarray of bool, shape (S,)
        The live states from which some policy using only allowed actions ends with probability 1: the
        almost-sure reachability set of the terminals, the greatest fixed point of backward breadth-first
        searches from them, each keeping only the actions whose every outcome stays inside the current set.

    Examples
    --------
    On the 1 x 4 corridor ``G..S`` (the goal on the left) every live state can walk left into the goal, and
    ``LEFT`` (2) is the action that gets one step closer (actions are 0 →, 1 ↑, 2 ←, 3 ↓):

    >>> import numpy as np
    >>> import reinforce_edu as rl
    >>> mdp = rl.GridWorld(("G..S",), {"G": 1.0}, step_cost=0.0).to_mdp()
    >>> actions, winning = proper_actions(mdp, np.ones((4, 4), dtype=bool))
    >>> actions.tolist(), winning.tolist()
    ([0, 2, 2, 2], [False, True, True, True])
    """
    # here, not at the top: scipy.sparse.csgraph pulls in scipy.sparse.linalg and scipy.linalg, which only the
    # solvers need, and the grader (which never calls this) starts faster without them
    from scipy.sparse.csgraph import breadth_first_order

    n, a = mdp.n_states, mdp.n_actions
    allowed = np.asarray(allowed, dtype=bool)
    if allowed.shape != (n, a):
        raise ValueError(f"allowed must have shape (S, A) = ({n}, {a}), got {allowed.shape}")
    live = ~mdp.terminal
    matrix = mdp.transition_matrix
    rows = np.repeat(np.arange(n * a), np.diff(matrix.indptr))
    positive = (matrix.data > 0) & live[rows // a]  # the moves out of live states
    edge_states, edge_actions, edge_targets = rows[positive] // a, rows[positive] % a, matrix.indices[positive]
    into_terminal = mdp.terminal[edge_targets]
    exits = np.zeros((n, a), dtype=bool)  # (s, a) can enter a terminal
    exits[edge_states[into_terminal], edge_actions[into_terminal]] = True
    # live-to-live moves; a terminal target is the one node n ("a terminal") of the search below
    inner = ~into_terminal
    edge_states, edge_actions, edge_targets = edge_states[inner], edge_actions[inner], edge_targets[inner]
    winning = live.copy()
    actions = np.argmax(allowed, axis=1)
    while True:
        # actions that stay inside the winning set for sure (entering a terminal is staying inside)
        usable = allowed & live[:, None] & ~leaving_actions(mdp, winning)
        keep = usable[edge_states, edge_actions]
        sources, targets, moves = edge_states[keep], edge_targets[keep], edge_actions[keep]
        exiting = np.flatnonzero((usable & exits).any(axis=1))
        # the reversed graph: an edge target -> source for each usable move; node n is "a terminal"
        graph = sp.csr_array(
            (np.ones(len(sources) + len(exiting)),
             (np.concatenate([targets, np.full(len(exiting), n)]), np.concatenate([sources, exiting]))),
            shape=(n + 1, n + 1),
        )
        order, parent = breadth_first_order(graph, n, directed=True, return_predecessors=True)
        attractor = np.zeros(n + 1, dtype=bool)
        attractor[order] = True
        attractor = attractor[:n] & live
        # the lowest usable action of each state that reaches its parent (or a terminal when the parent is n)
        parent = parent[:n]
        toward = np.zeros((n, a), dtype=bool)
        hit = parent[sources] == targets
        toward[sources[hit], moves[hit]] = True
        toward |= usable & exits & (parent == n)[:, None]
        actions = np.where(attractor, np.argmax(toward, axis=1), actions)
        if np.array_equal(attractor, winning):
            return actions, winning
        winning = attractor
