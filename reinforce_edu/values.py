r"""State values :math:`V`, action values :math:`Q`, and the Bellman operators.

For a policy :math:`\pi` (equations ``eq-v-def``, ``eq-q-def`` and ``eq-v-from-q``):

.. math::

    V^\pi(s) = \mathbb{E}[G_t \mid s_t = s], \qquad
    Q^\pi(s, a) = \mathbb{E}[G_t \mid s_t = s, a_t = a] = \sum_{s'} P(s' \mid s, a)\,[R(s, a, s') + \gamma V^\pi(s')],
    \qquad V^\pi(s) = \sum_a \pi(a \mid s)\, Q^\pi(s, a).

**The Bellman expectation equation** :math:`V = r_\pi + \gamma P_\pi V` is linear: :func:`policy_evaluation`
solves it exactly, by one sparse mat-vec per step of a finite horizon, or by the package's one linear solve
:func:`solve_policy_system` of :math:`(I - \gamma P_\pi) V = r_\pi` on the live states (also called by the
objective, the expected visits, the trainers' scores and the exact solvers), for a numpy array or a
``torch.Tensor`` policy (then the values are a differentiable tensor).

**The Bellman optimality operator** :math:`(T V)(s) = \max_a Q(s, a)` (equation ``eq-bellman-general``) is
:func:`bellman_operator`, which also returns the greedy step.  Among tied actions (within :data:`TIE_TOLERANCE`)
**the one tie-break** takes the action that ends the episode in the fewest expected steps, then the lowest
index (:func:`greedy_actions`): with :math:`\gamma = 1` and no step cost every action can be "worth" the goal,
bumping into a wall included, and the first best action may never end (the corridor ``G..S``; chapter 4 shows
it on the Figure 1 world).  :func:`greedy_policy` and ``SolveResult.policy`` of :mod:`reinforce_edu.solvers`
(which finds :math:`V^*`, the fixed point of :math:`T`) are built by it.  Terminal states have value zero.

With :math:`\gamma = 1` the linear system is singular unless the policy ends every episode with probability
one; :func:`check_terminates` is the one check of that, and its message names a state where the policy can
loop forever.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import scipy.sparse as sp

from .arrays import array_module, as_numpy, checked_policy, constant, is_tensor
from .mdp import TabularMDP, as_mdp
from .operators import dense_policy_matrix, live_policy_matrix, policy_step, transition_operators
from .reachability import describe_loop, leaving_actions, non_terminating_states, proper_actions, reachable_states
from .validation import check_gamma, check_horizon, check_positive_int

# ------------------------------------------------------------------ the one linear solve
#: Up to this many unknowns (or above this fraction of nonzeros) a sparse system is solved with dense LAPACK.
DENSE_SOLVE_LIMIT, DENSE_SOLVE_FILL = 100, 0.1


@cache
def _linalg():
    """``(splu, dgesv)``, imported on the first solve rather than with the module: scipy.sparse.linalg and
    scipy.linalg are a good part of the core's import time, which grading an exercise that never solves skips."""
    from scipy.linalg.lapack import dgesv  # deferred: see the docstring
    from scipy.sparse.linalg import splu  # deferred: see the docstring

    return splu, dgesv


def solve_policy_system(transition, rhs, states=None, discount: float = 1.0, transpose: bool = False, *,
                        overwrite: bool = False):
    r"""Solve :math:`(I - \gamma M)\,x = b` on the given states, :math:`x = 0` elsewhere: the one linear solve.

    With :math:`M = P_\pi`, :math:`b = r_\pi` it is the Bellman expectation equation (``eq-v-def``); transposed,
    with :math:`b = \rho_0`, the expected visits; with :math:`\gamma^2`, the return's second moment.

    Parameters
    ----------
    transition : ndarray, scipy.sparse matrix or torch.Tensor, shape (n, n)
        :math:`M`, e.g. ``mdp.policy_matrix(policy)`` (rows outside ``states`` are never read).
    rhs : ndarray or torch.Tensor, shape (n,)
        :math:`b`.
    states : array_like of int, optional
        The unknowns (default: all): :math:`(I - \gamma M)[states, states]\, x[states] = b[states]`.
    discount : float
        :math:`\gamma \in [0, 1]`; with 1 the block must be non-singular (see :func:`check_terminates`).
    transpose : bool
        Solve :math:`x^\top (I - \gamma M) = b^\top` instead.
    overwrite : bool
        A dense numpy ``transition`` may be overwritten (saves a copy).

    Returns
    -------
    ndarray or torch.Tensor, shape (n,)
        ``x``: a tensor when ``transition`` is one (differentiable).  A dense numpy system, or a sparse one of
        at most :data:`DENSE_SOLVE_LIMIT` unknowns or more than :data:`DENSE_SOLVE_FILL` nonzero, is solved by
        LAPACK's ``dgesv``; a bigger sparse one by SuperLU (COLAMD ordering); a tensor by ``torch.linalg.solve``.

    Raises
    ------
    numpy.linalg.LinAlgError
        The block is singular.

    Examples
    --------
    The Figure 1 world's start (0, 0), walked right, up, right, right, is worth :math:`V = 2` under that
    deterministic policy (the notes' returns 2, 3, 4, 5 along the path):

    >>> import numpy as np
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> mdp = world.to_mdp()
    >>> arrows = rl.value_iteration(world).policy
    >>> values = solve_policy_system(mdp.policy_matrix(arrows), mdp.policy_rewards(arrows),
    ...                              np.flatnonzero(~mdp.terminal), mdp.gamma)
    >>> [float(values[world.state_index(cell)]) for cell in [(0, 0), (1, 0), (1, 1), (2, 1)]]
    [2.0, 3.0, 4.0, 5.0]
    """
    discount = check_gamma(discount, "discount")
    n = rhs.shape[0]
    states = np.arange(n) if states is None else np.asarray(states, dtype=np.int64)
    k = len(states)
    if is_tensor(transition):
        torch = array_module(transition)
        index = torch.as_tensor(states, dtype=torch.long)
        block = transition[index][:, index]
        out = torch.zeros(n, dtype=transition.dtype, device=transition.device)
        if k:
            system = torch.eye(k, dtype=transition.dtype, device=transition.device) - discount * block
            out = out.index_put((index,), torch.linalg.solve(system.T if transpose else system, rhs[index]))
        return out
    out = np.zeros(n)
    if k == 0:
        return out
    everything = k == n and np.array_equal(states, np.arange(n))
    if sp.issparse(transition) and n <= DENSE_SOLVE_LIMIT:  # a small system: slicing a sparse matrix costs more
        transition, overwrite = transition.toarray(), True
    rhs = np.asarray(rhs, dtype=np.float64)
    if sp.issparse(transition):
        block = sp.csr_array(transition)
        block = block if everything else block[states][:, states]
        if k > DENSE_SOLVE_LIMIT and block.nnz <= DENSE_SOLVE_FILL * k * k:
            # (I - gamma M) x = b by sparse LU
            system = sp.eye_array(k, format="csc") - discount * sp.csc_array(block)
            try:
                out[states] = _linalg()[0](sp.csc_array(system.T) if transpose else system,
                                        permc_spec="COLAMD").solve(rhs[states])
            except RuntimeError as error:  # SuperLU: "Factor is exactly singular"
                raise np.linalg.LinAlgError(f"the linear system is singular ({error})") from None
            return out
        block, overwrite = block.toarray(), True
    else:
        block = np.asarray(transition, dtype=np.float64)
        if not everything:
            block, overwrite = block[np.ix_(states, states)], True
    # (I - gamma M) x = b by dense LU: the system built in place, one pass over the block
    system = block if overwrite and block.flags.writeable and block.dtype == np.float64 else block.copy()
    system *= -discount
    system.flat[:: k + 1] += 1.0
    _, _, x, info = _linalg()[1](system.T if transpose else system, rhs[states].copy(), overwrite_a=True,
                                 overwrite_b=True)
    if info != 0:
        raise np.linalg.LinAlgError(f"the linear system is singular (LAPACK dgesv info = {info})")
    out[states] = x
    return out


# ------------------------------------------------------------- termination
def check_terminates(world, policy, what: str, states=None) -> None:
    """Raise the one ``ValueError`` when, from one of ``states``, the policy can loop forever.

    ``what`` says what needs the episodes to end, for the message (e.g. ``"policy_evaluation with gamma = 1 and
    no horizon"``); ``states`` are the state indices that matter (default: all).  The message names the first
    such state (by name and index) and a loop the policy can follow there.

    Examples
    --------
    Always pushing left, the Figure 1 world's start (0, 0) bumps into the border forever:

    >>> import numpy as np
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> check_terminates(world, rl.deterministic_policy(world, np.full(16, rl.LEFT)), "this example")
    Traceback (most recent call last):
    ...
    ValueError: this example needs every episode to end with probability 1, but from state (0,0) (index 0) the
    policy can loop forever: (0,0) --←--> (0,0). Its value would be undefined or infinite. ...
    """
    mdp = as_mdp(world)
    policy = as_numpy(policy)
    doomed = non_terminating_states(mdp, policy)
    if states is not None:
        wanted = np.zeros(mdp.n_states, dtype=bool)
        wanted[np.asarray(states, dtype=np.int64)] = True
        doomed &= wanted
    if doomed.any():
        s = int(np.argmax(doomed))
        raise ValueError(
            f"{what} needs every episode to end with probability 1, but from state {mdp.state_names[s]} (index {s}) "
            f"the policy can loop forever: {describe_loop(mdp, policy, s)}. Its value would be undefined or infinite. "
            "Pass a finite horizon=, use a policy that reaches a terminal state, or (where gamma = 1 requires it) "
            "use gamma < 1"
        )


def solvable_states(world, policy, what: str | None = None) -> np.ndarray:
    """Indices of the live (non-terminal) states the policy reaches from the start: the ones an objective needs.

    With ``what``, first :func:`check_terminates` on them (``what`` goes into its message).

    Examples
    --------
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> len(solvable_states(world, rl.uniform_policy(world)))  # 16 cells, 3 of them terminal
    13
    """
    mdp = as_mdp(world)
    policy = as_numpy(policy)
    index = np.flatnonzero(reachable_states(mdp, policy) & ~mdp.terminal)
    if what is not None:
        check_terminates(mdp, policy, what, index)
    return index


# ------------------------------------------------------------------ one backup
def q_from_v(world, values) -> np.ndarray:
    r"""``action_values[s, a]`` :math:`= \sum_{s'} P(s' \mid s, a)[R(s, a, s') + \gamma V(s')]`, shape (S, A).

    One Bellman backup of every state-action pair (equation ``eq-q-from-v``).  Terminal rows are zero.

    Examples
    --------
    From the Figure 1 world's :math:`V^*`, the start's four actions (→ ↑ ← ↓); right and up both lead to the +5
    in three more moves:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> q_from_v(world, rl.value_iteration(world).values)[world.state_index((0, 0))].tolist()
    [2.0, 2.0, 1.0, 1.0]
    """
    mdp = as_mdp(world)
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (mdp.n_states,):
        raise ValueError(f"values must have shape (S,) = ({mdp.n_states},), got {values.shape}")
    # Q(s, a) = sum_{s'} P(s'|s,a) [R(s,a,s') + gamma V(s')]: one sparse mat-vec
    next_values = (mdp.transition_matrix @ values).reshape(mdp.n_states, mdp.n_actions)
    action_values = mdp.expected_rewards + mdp.gamma * next_values
    action_values[mdp.terminal] = 0.0
    return action_values


def v_from_q(policy, action_values) -> np.ndarray:
    r"""``values[s]`` :math:`= \sum_a \pi(a \mid s) Q(s, a)` (equation ``eq-v-from-q``).

    Examples
    --------
    >>> v_from_q([[0.5, 0.5]], [[2.0, 1.0]]).tolist()
    [1.5]
    """
    policy = np.asarray(policy, dtype=np.float64)
    action_values = np.asarray(action_values, dtype=np.float64)
    if policy.shape != action_values.shape or policy.ndim != 2:
        raise ValueError(
            f"policy and action_values must both have shape (S, A), got {policy.shape} and {action_values.shape}"
        )
    return np.einsum("sa,sa->s", policy, action_values)


def bellman_backup(world, values, state: int, action: int) -> float:
    r"""The expected one-step target :math:`\mathbb{E}[r + \gamma V(s') \mid s, a]` for one pair.

    A conditional expectation (equation ``eq-expectations-conditional``) written out as the sum over next
    states, each outcome weighted by its probability (equation ``eq-expectations-backup``) -- the notes' 80/20
    example is ``0.8 * (-1 + gamma * V[s1]) + 0.2 * (-1 + gamma * V[s2])`` (equation
    ``eq-expectations-eighty-twenty``).

    Examples
    --------
    In the Figure 1 world, "up" from (1, 0) pays the step cost -1 and lands on (1, 1), worth 4 under
    :math:`V^*`; so the target is 3:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> bellman_backup(world, rl.value_iteration(world).values, world.state_index((1, 0)), rl.UP)
    3.0
    """
    mdp = as_mdp(world)
    values = np.asarray(values, dtype=np.float64)
    if not 0 <= state < mdp.n_states or not 0 <= action < mdp.n_actions:
        raise ValueError(f"(state, action) = ({state}, {action}) is outside ({mdp.n_states}, {mdp.n_actions})")
    if mdp.terminal[state]:
        return 0.0
    total = 0.0
    for s_next, probability, reward in zip(*mdp.outcomes(state, action)):  # the support of P(. | s, a)
        total += probability * (reward + mdp.gamma * values[s_next])
    return float(total)


# ------------------------------------------------------------------ the Bellman optimality operator
#: Two action values within this of each other tie (the one tie-break then prefers ending soonest).
TIE_TOLERANCE = 1e-9


def greedy_actions(world, action_values, atol: float = TIE_TOLERANCE) -> np.ndarray:
    """The greedy step with the one tie-break: in each state, an action of largest :math:`Q`, shape (S,).

    Among the actions within ``atol`` of the best, the one that ends the episode in the fewest expected steps,
    then the lowest index.  The expected steps :math:`D = 1 + P_\\sigma D` (zero on terminals) are minimised by
    policy iteration over the tied actions that keep the episode inside the states from which it can be made to
    end for sure (:func:`~reinforce_edu.reachability.proper_actions`); an MDP without terminal states, or
    without ties, skips all of it.  Terminal states get action 0.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    action_values : array_like, shape (S, A)
        ``action_values[s, a]`` is :math:`Q(s, a)`.
    atol : float
        Ties: values within ``atol`` of the row's maximum.

    Examples
    --------
    On the corridor ``S..G`` with no step cost and :math:`\\gamma = 1`, every action of :math:`Q^*` is worth
    the goal's reward 1, bumping included; the tie-break walks right (action 0, →) into the goal:

    >>> import reinforce_edu as rl
    >>> corridor = rl.corridor_world(4)
    >>> greedy_actions(corridor, rl.value_iteration(corridor).action_values).tolist()
    [0, 0, 0, 0]
    """
    mdp = as_mdp(world)
    q = np.asarray(action_values, dtype=np.float64)
    if q.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"action_values must have shape (S, A) = ({mdp.n_states}, {mdp.n_actions}), got {q.shape}")
    best = q >= q.max(axis=1, keepdims=True) - atol
    first = np.argmax(best, axis=1)
    first[mdp.terminal] = 0
    live = ~mdp.terminal
    if not mdp.terminal.any() or not live.any() or not (best[live].sum(axis=1) > 1).any():
        return first  # nothing to break: costless
    actions, winning = proper_actions(mdp, best)
    if not winning.any():
        return first
    states = np.flatnonzero(winning)
    n, a = mdp.n_states, mdp.n_actions
    # Policy iteration on the expected steps D = 1 + P D (minimised) over the tied actions that keep to `winning`.
    valid = best & live[:, None] & ~leaving_actions(mdp, winning)
    ones = np.ones(n)
    steps = np.zeros(n)
    rows = np.arange(n)
    for _ in range(10 * n + 10):
        one_hot = np.zeros((n, a))
        one_hot[rows, actions] = 1.0
        steps = solve_policy_system(mdp.policy_matrix(one_hot), ones, states, 1.0)
        per_action = np.where(valid, 1.0 + (mdp.transition_matrix @ steps).reshape(n, a), np.inf)
        # Howard's improvement on -D: switch only where another tied action is shorter by more than the noise
        fastest_value = per_action.min(axis=1)
        keep = fastest_value >= per_action[rows, actions] - TIE_TOLERANCE * max(1.0, float(steps.max()))
        improved = np.where(keep | ~winning, actions, np.argmin(per_action, axis=1))
        if np.array_equal(improved, actions):
            break
        actions = improved
    fastest = per_action <= per_action.min(axis=1, keepdims=True) + TIE_TOLERANCE * np.maximum(1.0, steps)[:, None]
    return np.where(winning, np.argmax(fastest & valid, axis=1), first)


def bellman_operator(world, values) -> tuple[np.ndarray, np.ndarray]:
    r"""The Bellman optimality operator and its greedy step: ``(T V, greedy actions)``, both of shape (S,).

    .. math:: (T V)(s) = \max_a Q(s, a), \qquad Q(s, a) = \sum_{s'} P(s' \mid s, a)\,[R(s, a, s') + \gamma V(s')]

    (equation ``eq-bellman-general``, the expectation form ``eq-bellman-general-expectation``; on a deterministic
    world ``eq-bellman-discount``, with :math:`\gamma = 1` ``eq-bellman-step-cost``, without a step cost
    ``eq-bellman-simple``; :math:`Q` is :func:`q_from_v`), and in each state an action that attains the maximum,
    ties broken by the one tie-break of :func:`greedy_actions` (the fewest expected steps to the end, then the
    lowest index).  :math:`V^*` is its fixed point, :math:`T V^* = V^*`.  Terminal states get
    value 0 and action 0.

    ``values`` (S,) is :math:`V`; returns ``backed_up`` (S,), :math:`T V`, and ``actions`` (S,) of int, the
    greedy actions (0 →, 1 ↑, 2 ←, 3 ↓ in a grid world).

    Examples
    --------
    One application to :math:`V = 0` in the Figure 1 world: each cell next to a terminal can enter it (the
    start's neighbourhood pays the step cost -1); the cell below the +5 steps up into it:

    >>> import numpy as np
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> backed_up, actions = bellman_operator(world, np.zeros(16))
    >>> float(backed_up[world.state_index((0, 0))]), float(backed_up[world.state_index((3, 0))])
    (-1.0, 5.0)
    >>> rl.ACTION_ARROWS[actions[world.state_index((3, 0))]]
    '↑'
    >>> solved = rl.value_iteration(world)  # V* is a fixed point; the greedy step reads the optimal arrows off it
    >>> backed_up, actions = bellman_operator(world, solved.values)
    >>> bool(np.allclose(backed_up, solved.values)), bool(np.array_equal(actions, solved.greedy_actions))
    (True, True)
    """
    mdp = as_mdp(world)
    action_values = q_from_v(mdp, values)  # terminal rows are zero
    return action_values.max(axis=1), greedy_actions(mdp, action_values)


def greedy_policy(action_values, world=None, atol: float = TIE_TOLERANCE) -> np.ndarray:
    """The deterministic greedy policy of :math:`Q`: one-hot (S, A) rows, uniform rows on terminal states.

    Parameters
    ----------
    action_values : array_like, shape (S, A)
        ``action_values[s, a]`` is :math:`Q(s, a)`.
    world : TabularMDP or GridWorld, or array_like of bool, shape (S,), optional
        With the world, ties are broken by the one tie-break of :func:`greedy_actions` (the fewest expected
        steps to the end, then the lowest index), the rule of :func:`bellman_operator` and of
        ``SolveResult.policy``: ``greedy_policy(solve(w).action_values, w)`` is ``solve(w).policy``.  Without a
        model -- a terminal mask, or nothing -- the expected steps cannot be known, and a tie goes to the
        lowest index (the rule's second key): acting on :math:`Q` alone, as chapter 6 does, needs no model,
        but with :math:`\\gamma = 1` and no step cost such a policy may bump into a wall forever (chapter 4).
    atol : float
        Ties: values within ``atol`` of the row's maximum.

    Examples
    --------
    On the corridor ``G..S`` without step cost every action of :math:`Q^*` ties at 1; with the world, the
    policy walks left into the goal, as the solver's does:

    >>> import reinforce_edu as rl
    >>> corridor = rl.GridWorld(("G..S",), {"G": 1.0}, step_cost=0.0)
    >>> optimal = rl.value_iteration(corridor)
    >>> bool((greedy_policy(optimal.action_values, corridor) == optimal.policy).all())
    True

    With only :math:`Q`, the lowest index: the start (the last cell) pushes right, into the border, forever:

    >>> greedy_policy(optimal.action_values)[3].tolist()
    [1.0, 0.0, 0.0, 0.0]
    """
    action_values = np.asarray(action_values, dtype=np.float64)
    if world is not None and (isinstance(world, TabularMDP) or callable(getattr(world, "to_mdp", None))):
        mdp = as_mdp(world)
        chosen, terminal = greedy_actions(mdp, action_values, atol), mdp.terminal
    else:
        best = action_values.max(axis=1, keepdims=True)
        chosen = np.argmax(action_values >= best - atol, axis=1)
        terminal = None if world is None else np.asarray(world, dtype=bool)
    policy = np.zeros_like(action_values)
    policy[np.arange(len(chosen)), chosen] = 1.0
    if terminal is not None:
        policy[terminal] = 1.0 / action_values.shape[1]
    return policy


# ------------------------------------------------------------------ V^pi
def policy_evaluation(world, policy, horizon: int | None = None, states=None, every_step: bool = False):
    r"""Exact :math:`V^\pi`, shape (S,): the package's one solver of the Bellman expectation equation.

    Equation ``eq-v-def``, solved as :math:`V = r_\pi + \gamma P_\pi V` with
    :math:`r_\pi(s) = \sum_a \pi(a|s) \sum_{s'} P(s'|s,a) R(s,a,s')` and
    :math:`P_\pi(s, s') = \sum_a \pi(a|s) P(s'|s,a)` (zero out of terminals); with a horizon, equation
    ``eq-bellman-horizon``.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like or torch.Tensor, shape (S, A)
        ``policy[s, a]`` is :math:`\pi(a \mid s)`.  A tensor gives a differentiable tensor result
        (autograd through it is exact).
    horizon : int, optional
        With a horizon ``H``, the expected return of at most ``H`` more steps,
        :math:`V_H = r_\pi + \gamma P_\pi V_{H-1}`, :math:`V_0 = 0`.
        Without, the infinite-horizon value from the linear solve
        :math:`(I - \gamma P_\pi) V = r_\pi` over the non-terminal states (:func:`solve_policy_system`).
    states : array_like of int, optional
        Without a horizon: solve only on these live states (the others get 0), e.g. the
        :func:`solvable_states` an objective depends on.  The caller has checked that the policy ends
        from them; without ``states`` every live state is solved, after :func:`check_terminates` when
        ``gamma = 1``.
    every_step : bool
        With a horizon, return all of :math:`V_0, \dots, V_H` as an array of shape (H + 1, S).

    Raises
    ------
    ValueError
        With ``gamma = 1``, no horizon and no ``states``, when some state can loop forever.

    Examples
    --------
    The notes' Figure 1 world: the uniform random policy's value at the start (a long random walk that pays
    -1 a step), and the optimal policy's (three step costs, then the +5):

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> start = world.state_index((0, 0))
    >>> round(float(policy_evaluation(world, rl.uniform_policy(world))[start]), 4)
    -12.9446
    >>> float(policy_evaluation(world, rl.value_iteration(world).policy)[start])
    2.0
    """
    mdp = as_mdp(world)
    xp = array_module(policy)
    policy = checked_policy(mdp, policy)
    horizon = check_horizon(horizon)
    expected_rewards = constant(xp, mdp.expected_rewards, policy)
    live = constant(xp, (~mdp.terminal).astype(np.float64), policy)
    reward_pi = (policy * expected_rewards).sum(1) * live  # r_pi(s), zero on terminals
    if horizon is not None:
        # V_h = r_pi + gamma P_pi V_{h-1}, P_pi zero out of terminals: one sparse mat-vec per step.
        values = [xp.zeros_like(reward_pi)]
        if xp is np and mdp.n_states <= DENSE_SOLVE_LIMIT:  # a small world: dense P_pi beats scipy.sparse's overhead
            transition_pi = dense_policy_matrix(mdp, policy)
            for _ in range(horizon):
                values.append(reward_pi + mdp.gamma * (transition_pi @ values[-1]))
        elif xp is np:
            transition_pi = live_policy_matrix(mdp, policy)
            for _ in range(horizon):
                values.append(reward_pi + mdp.gamma * (transition_pi @ values[-1]))
        else:  # a tensor policy: P_pi V as sum_a pi(a|s) (P V)(s, a), differentiable in pi
            forward, _ = transition_operators(mdp, policy)
            for _ in range(horizon):
                values.append(reward_pi + mdp.gamma * live * policy_step(forward, policy, values[-1], *policy.shape))
        return xp.stack(values) if every_step else values[-1]
    if every_step:
        raise ValueError("every_step=True needs a finite horizon")
    if states is None:
        if mdp.gamma == 1.0:
            check_terminates(mdp, policy, "policy_evaluation with gamma = 1 and no horizon")
        states = np.flatnonzero(~mdp.terminal)
    # Solve (I - gamma P_pi) V = r_pi on the chosen live states; V = 0 elsewhere.
    if xp is np and mdp.n_states > DENSE_SOLVE_LIMIT:  # sparse: P_pi as a CSR (S, S), sliced to the live states
        transition_pi = mdp.policy_matrix(policy)
    else:  # a small world (the book's), or a tensor policy (differentiable): dense P_pi
        transition_pi = dense_policy_matrix(mdp, policy, xp)
    return solve_policy_system(transition_pi, reward_pi, states, mdp.gamma, overwrite=True)


def action_values(world, policy, horizon: int | None = None) -> np.ndarray:
    r""":math:`Q^\pi`, shape (S, A): one backup of :math:`V^\pi` (equations ``eq-q-def`` and ``eq-q-from-v``).

    With ``horizon``, :math:`Q_H` from :math:`V_{H-1}`.

    Examples
    --------
    The uniform policy's action values at the Figure 1 world's start (→ ↑ ← ↓):

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> [round(q, 2) for q in action_values(world, rl.uniform_policy(world))[world.state_index((0, 0))].tolist()]
    [-12.12, -11.77, -13.94, -13.94]
    """
    mdp = as_mdp(world)
    if horizon is not None:
        horizon = check_horizon(horizon)
        if horizon == 0:
            return np.zeros((mdp.n_states, mdp.n_actions))
        return q_from_v(mdp, policy_evaluation(mdp, policy, horizon - 1))
    return q_from_v(mdp, policy_evaluation(mdp, policy))


@dataclass(frozen=True)
class SweepResult:
    """Result of :func:`iterative_policy_evaluation`: the final ``values`` (S,), ``history`` (K + 1, S) with
    ``history[k]`` the estimate after ``k`` sweeps (``history[0]`` all zeros), ``deltas`` (K,) with
    ``deltas[k]`` :math:`= \\max_s |V_{k+1}(s) - V_k(s)|`, and ``converged``."""

    values: np.ndarray
    history: np.ndarray
    deltas: np.ndarray
    converged: bool

    @property
    def sweeps(self) -> int:
        return len(self.deltas)


def iterative_policy_evaluation(world, policy, tol: float = 1e-10, max_sweeps: int = 10_000) -> SweepResult:
    r"""Evaluate :math:`\pi` by repeated Bellman expectation backups, keeping every sweep.

    Sweep ``k`` computes :math:`V_{k+1}(s) = \sum_a \pi(a|s) \sum_{s'} P(s'|s,a)[R + \gamma V_k(s')]`
    for every state at once (a synchronous, "Jacobi" sweep) and stops when no
    value moves by more than ``tol``.  After ``k`` sweeps from zero, ``V_k`` is
    exactly the ``k``-step value :func:`policy_evaluation` gives with ``horizon=k``.

    Examples
    --------
    The uniform policy in the Figure 1 world converges (slowly: every sweep adds one more step of a long
    random walk) to the value :func:`policy_evaluation` solves for exactly:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> result = iterative_policy_evaluation(world, rl.uniform_policy(world))
    >>> result.converged, round(float(result.values[world.state_index((0, 0))]), 4)
    (True, -12.9446)
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    max_sweeps = check_positive_int(max_sweeps, "max_sweeps")
    values = np.zeros(mdp.n_states)
    history, deltas = [values], []
    for _ in range(max_sweeps):
        new = v_from_q(policy, q_from_v(mdp, values))
        deltas.append(float(np.max(np.abs(new - values))))
        values = new
        history.append(values)
        if deltas[-1] <= tol:
            return SweepResult(values, np.array(history), np.array(deltas), True)
    return SweepResult(values, np.array(history), np.array(deltas), False)
