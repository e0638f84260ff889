r"""Small exact and Monte Carlo studies of a policy, for the book's chapters 7-10.

The other modules compute *one* thing (a return, a value, an objective).  The
book also asks questions *about* a policy that need a few of them together:

* where do its episodes end?  (:func:`final_state_distribution`, exactly, and
  :func:`final_state_frequencies` from samples) -- the "+4 trap" of chapter 7;
* how often does it visit each state?  (:func:`expected_visits`) -- chapter 8's
  "the policy changes what you visit, never :math:`P` or :math:`R`";
* how spread out is the return :math:`G_0`?  (:func:`return_variance`) -- the
  width of the Monte Carlo histograms of chapter 10;
* how fast does the Monte Carlo estimate :math:`\hat J_N` close in on
  :math:`J`?  (:func:`monte_carlo_study`).

Notation.  :math:`d_t(s) = P(s_t = s)` for a non-terminal ``s`` is the
probability that the episode is still running and sits in ``s`` at time
``t``; :math:`P_\pi(s, s') = \sum_a \pi(a \mid s) P(s' \mid s, a)` is the
state-to-state matrix of the policy, restricted to live (non-terminal)
states, so that :math:`d_{t+1} = d_t P_\pi` and :math:`d_0 = \rho_0`.  The
expected number of visits of ``s`` is :math:`\sum_t d_t(s)`, which without a
horizon is :math:`\rho_0^\top (I - P_\pi)^{-1}`.

Second moment.  Write :math:`M(s) = \mathbb{E}[G_t^2 \mid s_t = s]`.  Squaring
:math:`G_t = r_t + \gamma G_{t+1}` and conditioning on the first step,

.. math::

    M(s) = \sum_a \pi(a \mid s) \sum_{s'} P(s' \mid s, a)
           \big[R(s, a, s')^2 + 2 \gamma R(s, a, s') V(s') + \gamma^2 M(s')\big],

a linear equation like the Bellman equation for :math:`V` (equation
``eq-v-def``), with :math:`\gamma^2` in place of :math:`\gamma`.  Then
:math:`\operatorname{Var}[G_0] = \rho_0^\top M - J^2`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .envs import TrajectoryBatch
from .mdp import TabularMDP, as_mdp
from .objective import _solvable_states, estimate_expected_return, expected_return
from .trajectories import _draw
from .values import _check_horizon

__all__ = [
    "MonteCarloStudy",
    "expected_visits",
    "final_state_distribution",
    "final_state_frequencies",
    "observed_transitions",
    "visit_frequencies",
    "monte_carlo_study",
    "policy_with_probabilities",
    "return_variance",
    "sample_action",
    "with_start",
]


# ---------------------------------------------------------------- small helpers
def sample_action(probs, u: float) -> int:
    r"""Draw an action from :math:`\pi(\cdot \mid s)` by the inverse CDF, given a uniform ``u``.

    The action is the first ``a`` whose cumulative probability
    :math:`\sum_{b \le a} \pi(b \mid s)` exceeds ``u``: the interval
    :math:`[0, 1)` is cut into pieces of lengths ``probs[0], probs[1], ...``
    and the action is the piece ``u`` falls in.  This is the rule every sampler
    of the package uses (:func:`reinforce_edu.trajectories.sample_trajectory`,
    :func:`reinforce_edu.envs.rollout_batch`).

    Parameters
    ----------
    probs : array_like, shape (A,)
        A probability distribution over actions, ``probs[a]`` :math:`= \pi(a \mid s)`.
    u : float
        A number in ``[0, 1)``, e.g. ``rng.random()``.

    Returns
    -------
    int
        The action index.
    """
    probs = np.asarray(probs, dtype=np.float64)
    if probs.ndim != 1 or probs.size == 0:
        raise ValueError(f"probs must be a non-empty 1-D distribution, got shape {probs.shape}")
    if not np.isfinite(probs).all() or (probs < 0).any():
        a = int(np.argmax(~np.isfinite(probs) | (probs < 0)))
        raise ValueError(f"probabilities must be finite and non-negative, but probs[{a}] = {probs[a]}")
    if abs(probs.sum() - 1.0) > 1e-6:
        raise ValueError(f"probs must sum to 1, got a sum of {probs.sum()!r}")
    u = float(u)
    if not 0.0 <= u < 1.0:
        raise ValueError(f"u must lie in [0, 1), got {u}")
    return _draw(np.cumsum(probs), u)


def with_start(world, start) -> TabularMDP:
    """The same MDP with every episode starting in ``start`` (a state index, or a cell of a grid world)."""
    mdp = as_mdp(world)
    if isinstance(start, (tuple, list)):
        if not hasattr(world, "state_index"):
            raise TypeError(f"a cell {tuple(start)} needs a grid world; with a TabularMDP pass a state index")
        state = world.state_index(start)
    else:
        state = int(start)
        if not 0 <= state < mdp.n_states:
            raise ValueError(f"start must be a state index in [0, {mdp.n_states}), got {start}")
    initial = np.zeros(mdp.n_states)
    initial[state] = 1.0  # rho_0 = a point mass on the new start
    return TabularMDP(mdp.transitions, mdp.rewards, mdp.gamma, initial, mdp.terminal, mdp.state_names, mdp.action_names)


def policy_with_probabilities(world, choices: Mapping[int, tuple[int, float]], base=None) -> np.ndarray:
    r"""A policy that gives chosen actions chosen probabilities, spreading the rest evenly.

    For each ``state: (action, probability)`` in ``choices`` the row becomes
    :math:`\pi(\text{action} \mid \text{state}) = p` and :math:`(1 - p) / (A - 1)`
    on every other action.  Rows not in ``choices`` come from ``base``
    (default: uniform).  Used to set up the notes' worked example, where only
    the probabilities of the actions actually taken are given.

    Returns
    -------
    ndarray, shape (S, A)
    """
    mdp = as_mdp(world)
    policy = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions) if base is None else mdp.check_policy(base).copy()
    for state, (action, probability) in choices.items():
        state, action, probability = int(state), int(action), float(probability)
        if not 0 <= state < mdp.n_states:
            raise ValueError(f"choices: state {state} is not a state index in [0, {mdp.n_states})")
        if not 0 <= action < mdp.n_actions:
            raise ValueError(f"choices: action {action} of state {state} is not an action index in [0, {mdp.n_actions})")
        if not 0.0 <= probability <= 1.0:
            raise ValueError(f"choices: the probability of action {action} in state {state} must lie in [0, 1], got {probability}")
        policy[state] = (1.0 - probability) / (mdp.n_actions - 1)
        policy[state, action] = probability
    return mdp.check_policy(policy)


def _live_chain(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """:math:`P_\\pi(s, s')` with the rows of terminal states zeroed (an episode stops there)."""
    transition_pi = np.einsum("sa,sak->sk", policy, mdp.transitions)
    transition_pi[mdp.terminal] = 0.0
    return transition_pi


def _reachable_live(mdp: TabularMDP, policy: np.ndarray, what: str) -> np.ndarray:
    """Indices of the live states the policy reaches; raise if it can loop forever from one of them."""
    return _solvable_states(mdp, policy, what, need_termination=True)


# ------------------------------------------------------------ where episodes go
def expected_visits(world, policy, horizon: int | None = None) -> np.ndarray:
    r"""Expected number of time steps spent in each non-terminal state, shape (S,).

    ``visits[s]`` :math:`= \sum_{t < H} d_t(s) = \mathbb{E}\big[\#\{t < T : s_t = s\}\big]`,
    the number of times an episode is at ``s`` and acts there.  Terminal
    states get 0 (no action is taken in them).  Summed over states it is the
    expected episode length :math:`\mathbb{E}[T]`.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
    horizon : int, optional
        Count only the first ``horizon`` steps.  Without it, solve
        :math:`\eta^\top (I - P_\pi) = \rho_0^\top` on the reachable live states
        (every episode must end with probability 1).
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    horizon = _check_horizon(horizon)
    transition_pi = _live_chain(mdp, policy)
    occupancy = np.where(mdp.terminal, 0.0, mdp.initial)  # d_0 on live states
    if horizon is not None:
        visits = np.zeros(mdp.n_states)
        for _ in range(horizon):
            visits += occupancy
            occupancy = np.where(mdp.terminal, 0.0, occupancy @ transition_pi)  # d_{t+1} = d_t P_pi
        return visits
    index = _reachable_live(mdp, policy, "expected_visits")
    visits = np.zeros(mdp.n_states)
    if len(index):
        # eta^T (I - P_pi) = rho_0^T on the reachable live states
        system = np.eye(len(index)) - transition_pi[np.ix_(index, index)]
        visits[index] = np.linalg.solve(system.T, occupancy[index])
    return visits


def final_state_distribution(world, policy, horizon: int | None = None) -> np.ndarray:
    r"""Exact distribution of the last state :math:`s_T` of an episode, shape (S,).

    For a terminal ``s`` this is the probability that the episode ends by
    entering ``s``; with a horizon, a non-terminal ``s`` gets the probability
    that the episode is cut at ``s`` after ``horizon`` steps.  The entries sum
    to 1.  Chapter 7 reads the "+4 trap" off it: a policy that never deviates
    from its path puts all its mass on one terminal.
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    horizon = _check_horizon(horizon)
    transition_pi = _live_chain(mdp, policy)
    start_done = np.where(mdp.terminal, mdp.initial, 0.0)  # episodes that start in a terminal end at once
    if horizon is not None:
        occupancy = np.where(mdp.terminal, 0.0, mdp.initial)
        ended = start_done.copy()
        for _ in range(horizon):
            step = occupancy @ transition_pi
            ended += np.where(mdp.terminal, step, 0.0)  # mass entering a terminal stops there
            occupancy = np.where(mdp.terminal, 0.0, step)
        return ended + occupancy  # plus the episodes cut at the horizon
    # Every step out of a live state s moves visits[s] * P_pi(s, k) of mass into k.
    visits = expected_visits(mdp, policy)
    entering = visits @ transition_pi
    return start_done + np.where(mdp.terminal, entering, 0.0)


def final_state_frequencies(batch: TrajectoryBatch, n_states: int) -> np.ndarray:
    """Fraction of the sampled episodes of ``batch`` whose last state is each state, shape (S,)."""
    n_states = int(n_states)
    final = batch.states[np.arange(batch.n), batch.lengths]
    if final.size and (final.max() >= n_states or final.min() < 0):
        raise ValueError(f"the batch has state index {int(final.max())}, outside [0, {n_states})")
    return np.bincount(final, minlength=n_states) / batch.n


def visit_frequencies(batch: TrajectoryBatch, n_states: int) -> np.ndarray:
    r"""Average number of steps per sampled episode spent in each state, shape (S,).

    The Monte Carlo counterpart of :func:`expected_visits`: for each state,
    the number of times an episode of ``batch`` acted there, divided by the
    number of episodes.
    """
    n_states = int(n_states)
    acting = batch.states[:, :-1][batch.mask]  # s_t for every step t that happened
    if acting.size and (acting.max() >= n_states or acting.min() < 0):
        raise ValueError(f"the batch has state index {int(acting.max())}, outside [0, {n_states})")
    return np.bincount(acting, minlength=n_states) / batch.n


def observed_transitions(batch: TrajectoryBatch, n_states: int, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    r"""What the sampled episodes saw of the environment: counts of :math:`(s, a, s')` and the rewards paid.

    Returns
    -------
    counts : ndarray of int, shape (S, A, S)
        ``counts[s, a, s_next]``: how many sampled steps went from ``s`` with
        action ``a`` to ``s_next``.  ``counts[s, a] / counts[s, a].sum()`` is
        the empirical :math:`\hat P(s' \mid s, a)`.
    rewards : ndarray, shape (S, A, S)
        The reward observed on each ``(s, a, s_next)`` that occurred (NaN where
        it never did).  Every occurrence pays the same reward in these MDPs;
        a ``ValueError`` says so if two occurrences disagree.
    """
    n_states, n_actions = int(n_states), int(n_actions)
    s = batch.states[:, :-1][batch.mask]
    a = batch.actions[batch.mask]
    s_next = batch.states[:, 1:][batch.mask]
    r = batch.rewards[batch.mask]
    counts = np.zeros((n_states, n_actions, n_states), dtype=np.int64)
    np.add.at(counts, (s, a, s_next), 1)
    rewards = np.full((n_states, n_actions, n_states), np.nan)
    rewards[s, a, s_next] = r
    if not np.allclose(rewards[s, a, s_next], r):
        i = int(np.argmax(~np.isclose(rewards[s, a, s_next], r)))
        raise ValueError(
            f"the step ({s[i]}, {a[i]}, {s_next[i]}) was paid {r[i]} once and {rewards[s[i], a[i], s_next[i]]} another time"
        )
    return counts, rewards


# ---------------------------------------------------------- the spread of G_0
def return_variance(world, policy, horizon: int | None = None) -> float:
    r"""Exact :math:`\operatorname{Var}[G_0]` under ``policy``, by dynamic programming on the second moment.

    Uses :math:`M(s) = \mathbb{E}[G_t^2 \mid s_t = s]` and the recursion of the
    module docstring (no enumeration, so it works on worlds whose trajectories
    cannot be listed).  ``G_0`` is discounted with the MDP's ``gamma``.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
    horizon : int, optional
        Episodes cut after ``horizon`` steps; without it they run to
        termination, which must happen with probability 1.

    Returns
    -------
    float
        The variance :math:`\rho_0^\top M - J^2` (clipped at 0 against round-off).
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    horizon = _check_horizon(horizon)
    gamma = mdp.gamma
    live = ~mdp.terminal
    rewards, transitions = mdp.rewards, mdp.transitions
    # b(s) = sum_a pi(a|s) sum_s' P(s'|s,a) [R^2 + 2 gamma R V(s')] needs V; r_pi is its first-moment analogue.
    reward_pi = np.where(live, np.einsum("sa,sak,sak->s", policy, transitions, rewards), 0.0)
    square_pi = np.where(live, np.einsum("sa,sak,sak->s", policy, transitions, rewards ** 2), 0.0)
    cross = np.einsum("sa,sak,sak->sk", policy, transitions, rewards)  # sum_a pi P R, for the 2 gamma R V(s') term
    transition_pi = _live_chain(mdp, policy)
    if horizon is not None:
        values = np.zeros(mdp.n_states)
        second = np.zeros(mdp.n_states)
        for _ in range(horizon):
            # M_h = E[R^2] + 2 gamma E[R V_{h-1}(s')] + gamma^2 P_pi M_{h-1};  V_h = r_pi + gamma P_pi V_{h-1}
            second = np.where(live, square_pi + 2 * gamma * cross @ values + gamma ** 2 * transition_pi @ second, 0.0)
            values = np.where(live, reward_pi + gamma * transition_pi @ values, 0.0)
        mean = float(mdp.initial @ values)
        return max(float(mdp.initial @ second) - mean ** 2, 0.0)
    index = _reachable_live(mdp, policy, "return_variance")
    values = np.zeros(mdp.n_states)
    second = np.zeros(mdp.n_states)
    if len(index):
        block = transition_pi[np.ix_(index, index)]
        # (I - gamma P_pi) V = r_pi, then (I - gamma^2 P_pi) M = E[R^2] + 2 gamma E[R V(s')]
        values[index] = np.linalg.solve(np.eye(len(index)) - gamma * block, reward_pi[index])
        rhs = square_pi[index] + 2 * gamma * (cross @ values)[index]
        second[index] = np.linalg.solve(np.eye(len(index)) - gamma ** 2 * block, rhs)
    mean = float(mdp.initial @ values)
    return max(float(mdp.initial @ second) - mean ** 2, 0.0)


# ------------------------------------------------------------ Monte Carlo study
@dataclass(frozen=True)
class MonteCarloStudy:
    r"""Many Monte Carlo estimates :math:`\hat J_N` of the expected return, for several ``N``.

    Attributes
    ----------
    ns : tuple of int
        The sample sizes ``N``.
    seeds : tuple of int
        One independent run per seed and per ``N``.
    estimates : ndarray, shape (len(ns), len(seeds))
        ``estimates[i, k]`` is :math:`\hat J_N = \frac1N \sum_j G_0(\tau_j)` with ``N = ns[i]``, seed ``seeds[k]``.
    standard_errors : ndarray, shape (len(ns), len(seeds))
        The estimated standard error (sample std over :math:`\sqrt N`) of each estimate.
    exact : float
        The exact :math:`J` (:func:`reinforce_edu.objective.expected_return`).
    std : float
        The exact standard deviation :math:`\sigma` of :math:`G_0` (:func:`return_variance`).
    """

    ns: tuple[int, ...]
    seeds: tuple[int, ...]
    estimates: np.ndarray
    standard_errors: np.ndarray
    exact: float
    std: float

    @property
    def predicted_standard_errors(self) -> np.ndarray:
        r""":math:`\sigma / \sqrt{N}` for each ``N``, shape (len(ns),): the exact spread of :math:`\hat J_N`."""
        return self.std / np.sqrt(np.asarray(self.ns, dtype=np.float64))

    @property
    def errors(self) -> np.ndarray:
        r""":math:`\hat J_N - J`, shape (len(ns), len(seeds))."""
        return self.estimates - self.exact

    @property
    def rms_errors(self) -> np.ndarray:
        r"""Root-mean-square error :math:`\sqrt{\mathrm{mean}_k (\hat J_N - J)^2}` for each ``N``, shape (len(ns),)."""
        return np.sqrt(np.mean(self.errors ** 2, axis=1))

    def select(self, ns: Sequence[int]) -> "MonteCarloStudy":
        """The same study restricted to some of its sample sizes (e.g. three of them for a histogram)."""
        rows = []
        for n in ns:
            if int(n) not in self.ns:
                raise ValueError(f"N = {n} is not one of the study's sample sizes {self.ns}")
            rows.append(self.ns.index(int(n)))
        return MonteCarloStudy(tuple(self.ns[i] for i in rows), self.seeds, self.estimates[rows],
                               self.standard_errors[rows], self.exact, self.std)

    def fraction_within(self, z: float = 2.0) -> np.ndarray:
        r"""Fraction of the runs with :math:`|\hat J_N - J| \le z \sigma / \sqrt N`, for each ``N``."""
        return np.mean(np.abs(self.errors) <= z * self.predicted_standard_errors[:, None], axis=1)


def monte_carlo_study(world, policy, ns: Sequence[int], seeds: int | Sequence[int], horizon: int | None = None) -> MonteCarloStudy:
    r"""Run :func:`reinforce_edu.objective.estimate_expected_return` for every ``N`` in ``ns`` and every seed.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
    ns : sequence of int
        Sample sizes, e.g. ``(10, 100, 1000)``.
    seeds : int or sequence of int
        The seeds, or how many (``seeds=200`` means ``range(200)``).  Run
        ``(N, seed)`` draws from ``numpy.random.default_rng([seed, N])``, so
        runs of different ``N`` are independent of each other.
    horizon : int, optional
        Passed on to the estimator and to the exact solvers.

    Returns
    -------
    MonteCarloStudy
        Estimates with the exact :math:`J` and :math:`\sigma` to compare them with.
    """
    mdp = as_mdp(world)
    ns = tuple(int(n) for n in ns)
    if not ns or min(ns) < 1:
        raise ValueError(f"ns must be a non-empty sequence of positive sample sizes, got {ns}")
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ValueError(f"seeds must be a positive count or a sequence of seeds, got {seeds}")
        seeds = tuple(range(int(seeds)))
    else:
        seeds = tuple(int(s) for s in seeds)
        if not seeds:
            raise ValueError("seeds must not be empty")
    estimates = np.empty((len(ns), len(seeds)))
    standard_errors = np.empty((len(ns), len(seeds)))
    for i, n in enumerate(ns):
        for k, seed in enumerate(seeds):
            estimate = estimate_expected_return(mdp, policy, n, seed=np.random.default_rng([seed, n]), horizon=horizon)
            estimates[i, k] = estimate.value
            standard_errors[i, k] = estimate.standard_error
    exact = float(expected_return(mdp, policy, horizon))
    std = math.sqrt(return_variance(mdp, policy, horizon))
    return MonteCarloStudy(ns, seeds, estimates, standard_errors, exact, std)
