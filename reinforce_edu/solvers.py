r"""Solvers of the Bellman optimality equation: policy iteration, modified policy iteration, value iteration.

The optimal values solve (equation ``eq-bellman-general``)

.. math:: V^*(s) = \max_a \Big[r(s, a) + \gamma \sum_{s'} P(s' \mid s, a)\, V^*(s')\Big],
    \qquad r(s, a) = \sum_{s'} P(s' \mid s, a) R(s, a, s').

:func:`solve` is the one entry point; it names the method:

``"policy_iteration"`` (Howard 1960)
    Evaluate the current deterministic policy exactly (one sparse or dense linear solve of
    :math:`(I - \gamma P_\sigma) V = r_\sigma` on the live states), switch every state to a greedy action that
    is strictly better, and stop when no state switches.  Exact (up to roundoff): a finite number of
    iterations, no tolerance.  On a dense MDP of 64 states or more with :math:`\gamma < 1`, the evaluation first
    tries sweeps of the policy, which on fast-mixing MDPs reach their roundoff floor in about ten (far cheaper
    than the factorisation), and falls back to the solve when they do not; their span bound ``e`` then enters
    ``bound`` (as ``e + 2 gamma e / (1 - gamma)``).
``"modified_policy_iteration"`` (Puterman and Shin 1978)
    A greedy step, then ``evaluation_sweeps`` backups of the greedy policy instead of the exact solve;
    the same stopping rule and guarantee as value iteration.
``"value_iteration"``
    Synchronous sweeps :math:`V_{k+1} = T V_k` from :math:`V_0 = 0`.

**Stopping rule and guarantee** (value iteration and modified policy iteration, :math:`\gamma < 1`).  With
:math:`d = T V_k - V_k` and :math:`\operatorname{sp}(d) = \max_s d(s) - \min_s d(s)`, every state satisfies
:math:`T V_k(s) + \frac{\gamma}{1-\gamma}\min d \le V^*(s) \le T V_k(s) + \frac{\gamma}{1-\gamma}\max d`
(Puterman 1994, *Markov Decision Processes*, section 6.6.3, Theorem 6.6.6 and Proposition 6.6.5).  The
solvers stop at the first :math:`k` with :math:`\frac{\gamma}{1-\gamma} \operatorname{sp}(d) / 2 \le \epsilon` and
return the midpoint :math:`T V_k + \frac{\gamma}{1-\gamma} \frac{\max d + \min d}{2}` on the live states, so that
:math:`\lVert V - V^* \rVert_\infty \le \epsilon` (the ``bound`` of the result; terminal values are exactly 0).
The span contracts at least as fast as :math:`\gamma` and often much faster, which is what lets value
iteration solve :math:`\gamma = 0.999`.  When floating-point roundoff stops the span from shrinking before the
rule is met, the sweeps stop at the roundoff floor and ``bound`` reports what was reached.

With :math:`\gamma = 1` (episodic MDPs) the factor :math:`\gamma / (1 - \gamma)` is infinite and there is no
such bound: value iteration and modified policy iteration then stop when no value changes by more than
``epsilon`` (``bound`` is ``nan``), and value iteration's error says so when the values grow without bound.
Policy iteration is exact at :math:`\gamma = 1` too: it starts from a policy that ends every episode (found by
a backward search from the terminals) and raises :func:`~reinforce_edu.values.check_terminates`'s error when
the optimum is to loop forever.

**Tie-break.**  Among actions whose :math:`Q^*` ties for the best (within ``1e-9``), the returned policy takes
one that ends the episode in the fewest expected steps, then the lowest action index, so that with
:math:`\gamma = 1` and no step cost it does not bump into a wall for ever.  The expected steps come from a few
linear solves on the tied actions only; an MDP without terminal states, or without ties, skips them.

The tie-broken policy and :math:`Q^*` are computed on first access to ``result.policy`` or
``result.action_values``: a caller who wants :math:`V^*` only does not pay for them.

Every sweep is one matrix-vector product with the state-action by next-state matrix
(``mdp.transition_matrix``, CSR, restricted to the live states, rows in action-major order, the factor
:math:`\gamma` folded in; dense when the MDP is dense) and the cached expected rewards ``mdp.expected_rewards``.
That kernel (:mod:`reinforce_edu.solver_kernel`) is built on an MDP's first solve and kept by
``mdp.derived`` (the MDP is immutable), so that solving one MDP again, by another method, costs only the
iterations.  A sweep is the maximum of :math:`T V` only; the greedy step with its tie-break is
:func:`reinforce_edu.values.greedy_actions`, applied once to the result (``SolveResult.policy``).  An exact
policy evaluation is the package's one linear solve, :func:`reinforce_edu.values.solve_policy_system`; the
sweeps that policy iteration tries first on dense MDPs (and modified policy iteration's partial evaluations)
are iterations of the policy's own operator, with their error bound, not a second solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .mdp import as_mdp
from .reachability import proper_actions
from .solver_kernel import Kernel, kernel_of
from .validation import check_choice, check_positive_float, check_positive_int
from .values import check_terminates, greedy_actions

#: The methods :func:`solve` accepts.
METHODS = ("policy_iteration", "modified_policy_iteration", "value_iteration")

#: Policy iteration tries sweeps before the linear solve on dense kernels with at least this many live states, for at
#: most this many sweeps (:func:`_evaluate_by_sweeps`).
SWEEP_EVALUATION_STATES, SWEEP_EVALUATION_LIMIT = 64, 64


# ------------------------------------------------------------------ the result record
@dataclass(frozen=True, eq=False)
class SolveResult:
    r"""What :func:`solve` returns, whatever the method.

    Attributes
    ----------
    values : ndarray, shape (S,)
        :math:`V^*` (within ``bound``).
    action_values : ndarray, shape (S, A)
        :math:`Q^*`, one backup of ``values`` (terminal rows zero).  Computed on first access.
    policy : ndarray, shape (S, A)
        A deterministic greedy policy (one-hot rows; uniform rows on terminals), ties broken toward ending soonest.
        Computed on first access (with ``action_values``), so that a caller who wants only :math:`V^*` does not
        pay for the tie-break.
    method : str
        One of :data:`METHODS`.
    iterations : int
        Sweeps (value iteration), greedy steps (modified policy iteration) or policy evaluations
        (policy iteration).
    bound : float
        A guaranteed :math:`\lVert V - V^* \rVert_\infty` bound: 0 for policy iteration (exact up to roundoff),
        the span bound for the other two methods, ``nan`` when :math:`\gamma = 1` gives none.
    deltas : ndarray, shape (K,)
        ``deltas[k]`` is :math:`\max_s |V_{k+1}(s) - V_k(s)|` between successive iterates.
    converged : bool
    history : ndarray, shape (K + 1, S), or None
        ``history[k]`` is the iterate after ``k`` iterations (``history[0]`` the start), only when asked for
        with ``keep_history=True``.
    """

    values: np.ndarray
    method: str
    iterations: int
    bound: float
    deltas: np.ndarray
    converged: bool = True
    history: np.ndarray | None = None
    _kernel: Kernel | None = field(default=None, repr=False)
    _live: tuple | None = field(default=None, repr=False)  # (live values, live Q or None)

    def _greedy_parts(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Q*, policy)``, built once from the solve's kernel, which is then released."""
        cache = self.__dict__.get("_parts")
        if cache is None:
            kernel, (live_values, live_q) = self._kernel, self._live
            if live_q is None:
                live_q = kernel.q(live_values)
            action_values = kernel.expand_q(live_q)
            policy = np.zeros((kernel.n_states, kernel.n_actions))
            # the one greedy step and tie-break of values.bellman_operator (so greedy_policy(Q*, world) is this)
            policy[np.arange(kernel.n_states), greedy_actions(kernel.mdp, action_values)] = 1.0
            policy[kernel.terminal] = 1.0 / kernel.n_actions
            cache = self.__dict__["_parts"] = (action_values, policy)
            object.__setattr__(self, "_kernel", None)
            object.__setattr__(self, "_live", None)
        return cache

    @cached_property
    def action_values(self) -> np.ndarray:
        return self._greedy_parts()[0]

    @cached_property
    def policy(self) -> np.ndarray:
        return self._greedy_parts()[1]

    @property
    def sweeps(self) -> int:
        """The number of iterations (for value iteration: Bellman sweeps), ``len(deltas)``."""
        return len(self.deltas)

    @property
    def greedy_actions(self) -> np.ndarray:
        """The action the greedy policy takes in each state (shape (S,))."""
        return np.argmax(self.policy, axis=1)


# ------------------------------------------------------------------ helpers
def _best(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(argmax, max)`` over the actions of ``q`` (L, A): the first best action, as :func:`numpy.argmax`.

    On the action-major layout (``q`` a transposed view of a contiguous (A, L) array) it runs over contiguous rows:
    a maximum, then the lowest action that attains it, A - 1 vector passes instead of a strided ``argmax``.
    """
    by_action = q.T
    if not by_action.flags.c_contiguous or by_action.shape[0] > 16:
        return np.argmax(q, axis=1), q.max(axis=1)
    high = by_action.max(axis=0)
    best = np.full(len(high), by_action.shape[0] - 1, dtype=np.intp)
    for action in range(by_action.shape[0] - 2, -1, -1):
        np.copyto(best, action, where=by_action[action] == high)
    return best, high


def _greedy(q: np.ndarray, current: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Howard's improvement: the first best action where it beats the current one by more than ``tolerance``.

    Returns ``(actions, best values)``: the new actions and ``max_a q`` (with ``tolerance = 0``, ``q`` at them).
    """
    best, high = _best(q)
    keep = high <= q[np.arange(len(q)), current] + tolerance
    return np.where(keep, current, best), high


def _finish(kernel: Kernel, live_values: np.ndarray, method: str, iterations: int, bound: float,
            deltas: list, converged: bool, history: list | None, live_q: np.ndarray | None = None) -> SolveResult:
    """The result record; ``action_values`` and ``policy`` (the tie-break) are left to first access."""
    return SolveResult(
        values=kernel.expand(live_values), method=method, iterations=iterations, bound=bound,
        deltas=np.array(deltas, dtype=np.float64), converged=converged,
        history=None if history is None else np.array([kernel.expand(h) for h in history]),
        _kernel=kernel, _live=(live_values, live_q),
    )


def _span_bound(gamma: float, diff: np.ndarray, has_terminals: bool, high=None, low=None) -> tuple[float, float]:
    """``(bound, shift)``: the span bound on ``||V - V*||`` and the midpoint shift (Puterman 1994, section 6.6.3)."""
    if high is None:
        high, low = float(diff.max()), float(diff.min())
    if has_terminals:  # terminal states change by 0: they belong to the span
        high, low = max(high, 0.0), min(low, 0.0)
    factor = gamma / (1.0 - gamma)
    return factor * (high - low) / 2.0, factor * (high + low) / 2.0


def _roundoff_floor(values: np.ndarray) -> float:
    """A change this small is floating-point noise for values of this size."""
    return 64.0 * np.finfo(np.float64).eps * max(1.0, float(np.max(np.abs(values), initial=0.0)))


# ------------------------------------------------------------------ the three methods
def _value_iteration(kernel: Kernel, epsilon: float, max_iterations: int, keep_history: bool) -> SolveResult:
    gamma = kernel.gamma
    values = np.zeros(kernel.n_live)
    history = [values] if keep_history else None
    deltas: list[float] = []
    bound = math.nan
    for _ in range(max_iterations):
        new = kernel.backup(values) if kernel.n_live else values  # V(s) = max_a Q(s, a)
        diff = new - values
        high, low = (float(diff.max()), float(diff.min())) if kernel.n_live else (0.0, 0.0)
        deltas.append(max(abs(high), abs(low)))
        values = new
        if keep_history:
            history.append(values)
        if gamma < 1.0:
            bound, shift = _span_bound(gamma, diff, kernel.has_terminals, high, low)
            if bound <= epsilon or (bound <= 1e-6 and bound <= gamma / (1.0 - gamma) * _roundoff_floor(values)):
                return _finish(kernel, values + shift, "value_iteration", len(deltas), bound, deltas, True, history)
        elif deltas[-1] <= epsilon:
            return _finish(kernel, values, "value_iteration", len(deltas), math.nan, deltas, True, history)
    if gamma < 1.0:
        what = f"bound {bound:.3g} > epsilon = {epsilon:g}"
    else:
        what = f"last change {deltas[-1]:.3g} > tol = {epsilon:g}"
    raise ValueError(
        f"value_iteration did not converge in {max_iterations} sweeps ({what}). "
        "With gamma = 1 this happens when some loop pays positive reward forever; use gamma < 1 or raise max_sweeps"
    )


def _lower_start(kernel: Kernel) -> np.ndarray:
    """``min(r, 0) / (1 - gamma)`` everywhere: below V*, so that T V >= V (Puterman 1994, Theorem 6.5.5)."""
    return np.full(kernel.n_live, min(float(kernel.rewards.min()), 0.0) / (1.0 - kernel.gamma))


def _warm_start(kernel: Kernel, evaluation_sweeps: int, relative: float = 1e-6, max_steps: int = 100_000):
    """The greedy actions of a coarse modified policy iteration (span bound <= ``relative * max |V|``)."""
    values = _lower_start(kernel)
    actions = np.zeros(kernel.n_live, dtype=np.int64)
    for _ in range(max_steps):
        q = kernel.q(values)
        actions, new = _greedy(q, actions, 0.0)  # new = T V
        bound, _ = _span_bound(kernel.gamma, new - values, kernel.has_terminals)
        if bound <= relative * max(1.0, float(np.max(np.abs(new)))):
            break
        values = kernel.sweep_policy(kernel.policy_operator(actions), new, evaluation_sweeps)
    return actions


def _initial_policy(kernel: Kernel, evaluation_sweeps: int = 20) -> np.ndarray:
    """Where policy iteration starts.

    With gamma = 1: a policy that ends every episode (where one exists).  With gamma < 1: on a dense MDP
    the greedy policy of the best immediate reward's backup (as QuantEcon's DiscreteDP); on a sparse one, where an exact
    evaluation costs far more than a sweep, the greedy policy of a coarse modified policy iteration.
    """
    if kernel.gamma == 1.0:  # the lowest action that gets one breadth-first level closer to a terminal
        return proper_actions(kernel.mdp, np.ones((kernel.n_states, kernel.n_actions), dtype=bool))[0][kernel.live]
    if kernel.dense:
        return np.argmax(kernel.q(kernel.rewards.max(axis=1)), axis=1)
    return _warm_start(kernel, evaluation_sweeps)


def _check_terminates(kernel: Kernel, actions: np.ndarray) -> None:
    """With gamma = 1: :func:`~reinforce_edu.values.check_terminates`'s error when the policy can loop forever."""
    policy = np.zeros((kernel.n_states, kernel.n_actions))
    policy[kernel.live, actions] = 1.0
    policy[kernel.terminal] = 1.0 / kernel.n_actions
    check_terminates(kernel.mdp, policy, "policy_iteration with gamma = 1")


def _evaluate(kernel: Kernel, actions: np.ndarray, start: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """``(values, error)``: the live values of a deterministic policy, within ``error`` (sup norm).

    By one linear solve (``error`` 0: exact up to roundoff), except on a dense kernel of at least
    :data:`SWEEP_EVALUATION_STATES` live states with gamma < 1, where sweeps from ``start`` are tried first
    (:func:`_evaluate_by_sweeps`).  With gamma = 1 the clear error when the policy can loop forever: such a policy
    makes the system singular, and the termination check runs when the solve fails or gives absurd values (and
    once on the final policy), not on every iteration.
    """
    rhs = kernel.policy_rewards(actions)
    if kernel.gamma < 1.0:
        if kernel.dense and kernel.n_live >= SWEEP_EVALUATION_STATES:
            found = _evaluate_by_sweeps(kernel, actions, rhs, start)
            if found is not None:
                return found
        return kernel.solve(actions, rhs), 0.0
    try:
        values = kernel.solve(actions, rhs)
    except (np.linalg.LinAlgError, RuntimeError):
        values = None
    if values is None or not np.all(np.isfinite(values)) or np.max(np.abs(values)) > 1e12 * max(1.0, len(values)):
        _check_terminates(kernel, actions)
        raise np.linalg.LinAlgError("policy_iteration: the policy's linear system is singular")
    return values, 0.0


def _evaluate_by_sweeps(kernel: Kernel, actions: np.ndarray, rhs: np.ndarray, start: np.ndarray | None):
    r"""A dense policy's values by sweeps :math:`v \leftarrow r_\sigma + \gamma P_\sigma v` and the span bound, or None.

    After a sweep with change ``d``, :math:`V^\sigma` lies within
    :math:`\frac{\gamma}{1-\gamma}\operatorname{sp}(d)/2` of the sweep's result shifted by
    :math:`\frac{\gamma}{1-\gamma}\frac{\max d + \min d}{2}` (the span bound of the module docstring, for the
    one policy's operator; terminals count with change 0).  The sweeps stop once that bound is within
    ``64 eps max|v| gamma / (1 - gamma)``, the size of the sweeps' own roundoff, and the shifted result is
    returned with the bound as its error.  On a dense MDP whose rows mix fast (every next state possible) that
    takes about ten sweeps of ``2 L^2`` flops where the LU factorisation costs ``2 L^3 / 3`` (measured: 1.8 ms
    against 22 ms for 1,000 states).  When the bound has not got there within :data:`SWEEP_EVALUATION_LIMIT`
    sweeps (or ``L / 8``, past which the factorisation is cheaper), None: the caller solves exactly.
    """
    gamma = kernel.gamma
    factor = gamma / (1.0 - gamma)
    block = np.take(kernel.matrix, kernel.policy_rows(actions), axis=0)
    values = np.zeros(kernel.n_live) if start is None else np.array(start, dtype=np.float64)
    buffer = np.empty_like(values)
    for _ in range(min(SWEEP_EVALUATION_LIMIT, kernel.n_live // 8)):
        np.matmul(block, values, out=buffer)
        buffer *= gamma
        buffer += rhs
        values, buffer = buffer, values
        np.subtract(values, buffer, out=buffer)
        high, low = float(buffer.max()), float(buffer.min())
        if kernel.has_terminals:
            high, low = max(high, 0.0), min(low, 0.0)
        error = factor * (high - low) / 2.0
        if error <= max(1.0, factor) * _roundoff_floor(values):
            return values + factor * (high + low) / 2.0, error
    return None


def _policy_iteration(kernel: Kernel, max_iterations: int, keep_history: bool) -> SolveResult:
    if kernel.n_live == 0:
        return _finish(kernel, np.zeros(0), "policy_iteration", 0, 0.0, [], True, [np.zeros(0)] * keep_history)
    actions = _initial_policy(kernel)
    values = np.zeros(kernel.n_live)
    history = [values] if keep_history else None
    deltas: list[float] = []
    for _ in range(max_iterations):
        new, error = _evaluate(kernel, actions, values)
        deltas.append(float(np.max(np.abs(new - values))))
        values = new
        if keep_history:
            history.append(values)
        q = kernel.q(values)
        # A gain below the solve's roundoff (about eps * max|V| / (1 - gamma)) is noise: switching on it would
        # cycle among tied actions for ever.
        noise = _roundoff_floor(values) * (min(1.0 / (1.0 - kernel.gamma), 1e4) if kernel.gamma < 1.0 else 1e4)
        noise = max(noise, 2.0 * error)  # values within `error` put each q within gamma * error
        improved, high = _greedy(q, actions, noise)
        if np.array_equal(improved, actions):
            if kernel.gamma == 1.0:
                _check_terminates(kernel, actions)
                bound = 0.0
            else:  # V^sigma <= V* <= V^sigma + max(T V^sigma - V^sigma) / (1 - gamma)
                # With V^sigma known within `error`, each side of the gain T V - T_sigma V moves by at most
                # gamma * error, and the returned values by error:
                # V* - V <= (gain + 2 gamma error) / (1 - gamma) + error
                gain = high - q[np.arange(kernel.n_live), actions]
                g = kernel.gamma
                bound = (float(gain.max(initial=0.0)) + 2.0 * g * error) / (1.0 - g) + error
            return _finish(kernel, values, "policy_iteration", len(deltas), bound, deltas, True, history, q)
        actions = improved
    raise ValueError(f"policy_iteration did not converge in {max_iterations} iterations (a policy still improved)")


def _modified_policy_iteration(
    kernel: Kernel, epsilon: float, max_iterations: int, evaluation_sweeps: int, keep_history: bool
) -> SolveResult:
    gamma = kernel.gamma
    if kernel.n_live == 0:
        return _finish(kernel, np.zeros(0), "modified_policy_iteration", 0, 0.0, [], True, None)
    if gamma < 1.0:  # start below V*, so that the iterates increase to it
        values = _lower_start(kernel)
    else:  # the exact value of a policy that ends every episode: also below V*
        values = _evaluate(kernel, _initial_policy(kernel))[0]
    history = [values] if keep_history else None
    deltas: list[float] = []
    bound = math.nan
    actions = np.zeros(kernel.n_live, dtype=np.intp)
    evaluator = None
    # Puterman's order m_n may vary from step to step (Theorem 6.5.5: from a start with T V_0 >= V_0 the iterates
    # still increase to V*): a partial evaluation stops early once the span of its last change is within the
    # stopping rule's, where further sweeps of the same policy move V by a near-constant and cannot tighten the
    # bound.  The guarantee is the greedy step's.  (gamma = 1 has no span rule: every partial evaluation is full.)
    span_stop = None if gamma >= 1.0 else math.inf if gamma == 0.0 else 2.0 * epsilon * (1.0 - gamma) / gamma
    for _ in range(max_iterations):
        previous = actions
        actions, new = _greedy(kernel.q(values), actions, 0.0)  # new = T V
        diff = new - values
        if gamma < 1.0:
            bound, shift = _span_bound(gamma, diff, kernel.has_terminals)
            done = bound <= epsilon or bound <= gamma / (1.0 - gamma) * _roundoff_floor(new)
        else:
            shift, done = 0.0, float(np.max(np.abs(diff))) <= epsilon
        if done:
            deltas.append(float(np.max(np.abs(diff))))
            if keep_history:
                history.append(new + shift)
            return _finish(kernel, new + shift, "modified_policy_iteration", len(deltas), bound, deltas, True,
                           history)
        if evaluator is None or not np.array_equal(actions, previous):  # P_sigma is rebuilt only when sigma moves
            evaluator = kernel.policy_operator(actions)
        # partial evaluation of the greedy policy, stopped once a sweep of it alone would meet the stopping rule
        new = kernel.sweep_policy(evaluator, new, evaluation_sweeps, span_stop, kernel.has_terminals)
        deltas.append(float(np.max(np.abs(new - values))))
        values = new
        if keep_history:
            history.append(values)
    what = f"bound {bound:.3g}" if gamma < 1.0 else f"last change {deltas[-1]:.3g}"
    raise ValueError(
        f"modified_policy_iteration did not converge in {max_iterations} iterations ({what} > epsilon = "
        f"{epsilon:g}). With gamma = 1 this happens when some loop pays positive reward forever"
    )


# ------------------------------------------------------------------ the entry point
def solve(
    world,
    method: str = "policy_iteration",
    *,
    epsilon: float = 1e-10,
    max_iterations: int | None = None,
    evaluation_sweeps: int = 20,
    keep_history: bool = False,
) -> SolveResult:
    r"""Solve the Bellman optimality equation (``eq-bellman-general``) by the named method.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    method : {"policy_iteration", "modified_policy_iteration", "value_iteration"}
        See the module docstring for each method and its guarantee.
    epsilon : float
        Value iteration and modified policy iteration stop once :math:`\lVert V - V^* \rVert_\infty \le \epsilon`
        is guaranteed (span rule, :math:`\gamma < 1`; Puterman 1994, section 6.6.3); with :math:`\gamma = 1`,
        once no value changes by more than ``epsilon``.  Policy iteration is exact and ignores it.
    max_iterations : int, optional
        Default 10,000 sweeps (value iteration), 100,000 greedy steps (modified policy iteration) or
        ``10 * S + 10`` evaluations (policy iteration).
    evaluation_sweeps : int
        Modified policy iteration: backups of the greedy policy between greedy steps (Puterman's ``m``).
    keep_history : bool
        Keep every iterate in ``history`` (memory ``K * S``; off by default).

    Returns
    -------
    SolveResult

    Raises
    ------
    ValueError
        An unknown method; no convergence within ``max_iterations`` (with ``gamma = 1``: a loop that pays
        positive reward forever); with ``gamma = 1``, policy iteration reaching a policy that can loop forever
        (the message of :func:`~reinforce_edu.values.check_terminates`).
    """
    mdp = as_mdp(world)
    check_choice(method, "method", METHODS)
    epsilon = check_positive_float(epsilon, "epsilon")
    evaluation_sweeps = check_positive_int(evaluation_sweeps, "evaluation_sweeps")
    if max_iterations is not None:
        max_iterations = check_positive_int(max_iterations, "max_iterations")
    kernel = kernel_of(mdp)
    if method == "value_iteration":
        return _value_iteration(kernel, epsilon, int(max_iterations or 10_000), keep_history)
    if method == "modified_policy_iteration":
        return _modified_policy_iteration(kernel, epsilon, int(max_iterations or 100_000), evaluation_sweeps,
                                          keep_history)
    return _policy_iteration(kernel, int(max_iterations or 10 * mdp.n_states + 10), keep_history)


def value_iteration(world, tol: float = 1e-10, max_sweeps: int = 10_000, *, keep_history: bool = False) -> SolveResult:
    r"""Value iteration: ``solve(world, "value_iteration", epsilon=tol, max_iterations=max_sweeps)``.

    Sweep ``k``: :math:`V_{k+1}(s) = \max_a \sum_{s'} P(s'|s,a)[R(s,a,s') + \gamma V_k(s')]`, from
    :math:`V_0 = 0` (equation ``eq-bellman-value-iteration``; one sweep is
    :func:`~reinforce_edu.values.bellman_operator`).  With :math:`\gamma < 1` it stops once
    :math:`\lVert V - V^* \rVert_\infty \le` ``tol`` is guaranteed by the span rule; with :math:`\gamma = 1`, once
    no value moves by more than ``tol``.  The ``history`` of the sweeps is kept only with ``keep_history=True``
    (the ``deltas`` always are).

    Raises
    ------
    ValueError
        When the sweeps have not converged after ``max_sweeps`` (with ``gamma = 1`` and a loop of positive
        reward the values grow without bound).

    Examples
    --------
    The Figure 1 world: :math:`V^*` of the start is 2, of the cell below the +5 it is 5; the greedy arrows:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> solved = value_iteration(world)
    >>> float(solved.values[world.state_index((0, 0))]), float(solved.values[world.state_index((3, 0))]), solved.sweeps
    (2.0, 5.0, 5)
    >>> print(world.render(policy=solved.policy))
    -1 +4 ←  ↓
    →  ↑  →  ↓
    →  →  →  +5
    →  →  →  ↑
    """
    max_sweeps = check_positive_int(max_sweeps, "max_sweeps")
    return solve(world, "value_iteration", epsilon=tol, max_iterations=max_sweeps, keep_history=keep_history)


def optimal_return(world) -> float:
    r"""The optimum :math:`J^* = \sum_s \rho_0(s) V^*(s)` (what a trained policy is compared with).

    By policy iteration (exact).  With :math:`\gamma = 0.9` the Figure 1 path is worth
    :math:`-1 - 0.9 - 0.81 + 0.729 \cdot 5 = 0.935`.

    Examples
    --------
    >>> import reinforce_edu as rl
    >>> optimal_return(rl.figure1_world()), optimal_return(rl.figure1_world(gamma=0.9))
    (2.0, 0.935)
    """
    mdp = as_mdp(world)
    return float(mdp.initial @ solve(mdp, "policy_iteration").values)
