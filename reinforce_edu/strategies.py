r"""Hypothesis strategies: tiny worlds, policies, horizons and readable numbers.

The one public strategies module: the grader's checks (:mod:`reinforce_edu.grading`)
and the test suite both draw from it.  Every strategy is an ``@st.composite``
(or a plain strategy) with keyword-only bounds and small defaults, so that
what it draws is small enough to enumerate exactly and what Hypothesis shrinks
to is easy to read.  No strategy filters, so none can run out of examples.

World specs (plain data, for the grader)
    The grader's inputs are plain data (lists, numbers, strings) so that
    Hypothesis shrinks them to readable values, a report can print them as
    code (:mod:`reinforce_edu.grading.cases`) and a JSON report can store
    them.  A world spec is one of

    ``{"kind": "grid", "layout": [...], "terminal_rewards": {...}, "step_cost": -1, "slip": 0.2, "gamma": 1}``
        a :class:`~reinforce_edu.gridworld.GridWorld` (layout top row first);
    ``{"kind": "figure1", "slip": 0, "slip_rule": "perpendicular", "gamma": 1}``
        the notes' Figure 1 world;
    ``{"kind": "tabular", "transitions": weights (S, A, S), "rewards": (S, A, S), "initial": weights (S,), ...}``
        a :class:`~reinforce_edu.mdp.TabularMDP` (with ``"terminal"`` and
        ``"gamma"``) whose probabilities are the integer weights divided by
        their row sums;

    and a policy is integer weights per state,
    ``policy[s, a] = weights[s][a] / sum(weights[s])``.
    :func:`build_world` and :func:`policy_from_weights` turn them into arrays.

``grid_specs`` / ``tabular_specs``
    Grids of at most 3 x 3 cells that shrink toward a 1 x 2 corridor; small
    random MDPs with integer weights and rewards.  Discount factors and slip
    probabilities come from short lists (0.5 and 0.9; 0.2 and 0.5).
``policy_weights`` / ``worlds_with_policy`` / ``trajectories_in``
    Policies as small integer weights; a world with a policy; a trajectory of it.
``small_ints`` / ``log_probabilities`` / ``distributions``
    Readable rewards, log-probabilities and probability vectors (multiples of 1/8).

MDP-level strategies (objects, for the property tests)
    ``grid_worlds``
        :class:`~reinforce_edu.gridworld.GridWorld` from 1x2 to 3x3, random
        terminal cells and rewards, a start cell that is never a wall or a
        terminal, optional slip (either rule), optional walls.
    ``tabular_mdps``
        :class:`~reinforce_edu.mdp.TabularMDP` straight from arrays: every
        probability row comes from strictly positive weights (with zeros allowed
        where the sparsity mask says so, never a whole row of zeros), terminal
        states absorbing with zero reward, at least one non-terminal state.
    ``gammas``
        A discount factor in (0, 1].
    ``logit_tables`` / ``softmax_policies``
        Softmax logits bounded by ``max_abs`` (default 2.5, so every probability
        is at least :math:`e^{-2 \cdot 2.5} / A \ge 1.6 \cdot 10^{-3}` with 4
        actions: log-probabilities stay bounded).
    ``horizons``
        1 to 6 steps.
    ``problems``
        A :class:`Problem`: a world, logits and a horizon whose number of
        trajectories (:func:`~reinforce_edu.trajectories.count_trajectories`) is
        at most ``max_trajectories`` (default 5000).  The drawn horizon is
        lowered step by step until the count fits (never rejected, so no
        filtering health check fires).
    ``small_worlds_for_brute_force``
        An MDP with few live states and ``gamma < 1``, small enough to try
        every deterministic policy.

    Rewards are small integers (or halves) so that exact rational arithmetic
    (:mod:`reinforce_edu.symbolic`) stays cheap and returns at ``gamma = 1`` lie on
    a lattice.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from hypothesis import strategies as st

from .gridworld import SLIP_RULES, GridWorld, figure1_world
from .mdp import TabularMDP
from .policies import softmax_policy
from .trajectories import count_trajectories

# ------------------------------------------------------------------ world specs (plain data)

def _key(spec: dict) -> str:
    return json.dumps(spec, sort_keys=True)


@lru_cache(maxsize=512)
def _build_world(key: str) -> TabularMDP:
    spec = json.loads(key)
    kind = spec["kind"]
    if kind == "figure1":
        return figure1_world(slip=spec.get("slip", 0.0), gamma=spec.get("gamma", 1.0),
                             slip_rule=spec.get("slip_rule", "perpendicular")).to_mdp()
    if kind == "grid":
        return grid_world(spec).to_mdp()
    if kind == "tabular":
        transitions = np.array(spec["transitions"], dtype=float)
        transitions /= transitions.sum(axis=2, keepdims=True)
        initial = np.array(spec["initial"], dtype=float)
        initial /= initial.sum()
        return TabularMDP(transitions, np.array(spec["rewards"], dtype=float), spec["gamma"], initial, spec["terminal"])
    raise ValueError(f"unknown world kind {kind!r}; valid kinds are 'figure1', 'grid', 'tabular'")


def build_world(spec: dict) -> TabularMDP:
    """The :class:`TabularMDP` a world spec describes (built once per spec)."""
    return _build_world(_key(spec))


def grid_world(spec: dict) -> GridWorld:
    """The :class:`GridWorld` of a ``"grid"`` spec."""
    return GridWorld(
        tuple(spec["layout"]), spec["terminal_rewards"], step_cost=spec.get("step_cost", -1.0),
        slip=spec.get("slip", 0.0), slip_rule=spec.get("slip_rule", "perpendicular"), gamma=spec.get("gamma", 1.0),
    )


def policy_from_weights(weights: list[list[float]]) -> np.ndarray:
    """``policy[s, a] = weights[s][a] / sum(weights[s])``; shape (S, A)."""
    policy = np.array(weights, dtype=float)
    return policy / policy.sum(axis=1, keepdims=True)


# ------------------------------------------------------------------ strategies of world specs (the grader's)
#: Discount factors of the "discounted" checks (shrinks toward 0.5).
DISCOUNTS = (0.5, 0.9)
#: Slip probabilities of the "slippery" checks.
SLIPS = (0.2, 0.5)
#: Rewards of terminal cells.
TERMINAL_REWARDS = (5.0, -1.0, 1.0, 4.0)


@st.composite
def grid_specs(draw, *, slip: bool = False, discounted: bool = False, max_side: int = 3, step_costs=(-1.0, 0.0),
               gamma_values: tuple | None = None):
    """A grid world spec: at most ``max_side`` x ``max_side`` cells, a start and one or two terminals.

    ``gamma_values`` (when given) lists the discount factors to draw from, boundaries included.
    """
    width = draw(st.integers(1, max_side))
    height = draw(st.integers(2 if width == 1 else 1, max_side))
    n = width * height
    start = draw(st.integers(0, n - 1))
    others = [i for i in range(n) if i != start]
    terminals = draw(st.lists(st.sampled_from(others), min_size=1, max_size=min(2, len(others)), unique=True))
    chars = ["."] * n
    chars[start] = "S"
    terminal_rewards = {}
    for j, index in enumerate(terminals):
        char = "GH"[j]
        chars[index] = char
        terminal_rewards[char] = draw(st.sampled_from(TERMINAL_REWARDS))
    layout = ["".join(chars[row * width:(row + 1) * width]) for row in range(height)]  # top row first
    spec = {
        "kind": "grid",
        "layout": layout,
        "terminal_rewards": terminal_rewards,
        "step_cost": draw(st.sampled_from(step_costs)),
        "slip": draw(st.sampled_from(SLIPS)) if slip else 0.0,
        "gamma": draw(st.sampled_from(DISCOUNTS)) if discounted else 1.0,
    }
    if gamma_values is not None:
        spec["gamma"] = draw(st.sampled_from(gamma_values))
    return spec


@st.composite
def tabular_specs(draw, *, max_states: int = 3, max_actions: int = 2, gammas=(1.0,), acyclic: bool = False,
                  random_start: bool = True):
    """A small random MDP: integer transition weights, integer rewards that depend on s', a start distribution.

    With ``acyclic`` every move goes to a higher state index and the last
    state is terminal, so every episode ends within S - 1 steps (safe with gamma = 1).
    """
    n_states = draw(st.integers(2, max_states))
    n_actions = draw(st.integers(1, max_actions))
    terminal = [False] * n_states
    if acyclic or draw(st.booleans()):
        terminal[-1] = True
    transitions, rewards = [], []
    for s in range(n_states):
        t_rows, r_rows = [], []
        for _ in range(n_actions):
            if terminal[s]:
                t_rows.append([1 if k == s else 0 for k in range(n_states)])
                r_rows.append([0] * n_states)
                continue
            weights = draw(st.lists(st.integers(0, 2), min_size=n_states, max_size=n_states))
            if acyclic:
                weights = [w if k > s else 0 for k, w in enumerate(weights)]
            if sum(weights) == 0:
                weights[s + 1 if acyclic else (s + 1) % n_states] = 1
            t_rows.append(weights)
            r_rows.append(draw(st.lists(st.integers(-2, 2), min_size=n_states, max_size=n_states)))
        transitions.append(t_rows)
        rewards.append(r_rows)
    if random_start:
        initial = draw(st.lists(st.integers(0, 2), min_size=n_states, max_size=n_states))
        if sum(initial) == 0:
            initial[0] = 1
    else:
        initial = [1] + [0] * (n_states - 1)
    return {
        "kind": "tabular",
        "transitions": transitions,
        "rewards": rewards,
        "initial": initial,
        "terminal": terminal,
        "gamma": draw(st.sampled_from(gammas)),
    }


@st.composite
def policy_weights(draw, n_states: int, n_actions: int, *, max_weight: int = 3):
    """Integer weights per state (no all-zero row): ``policy[s, a] = w[s][a] / sum(w[s])``."""
    rows = []
    for _ in range(n_states):
        row = draw(st.lists(st.integers(0, max_weight), min_size=n_actions, max_size=n_actions))
        if sum(row) == 0:
            row[0] = 1
        rows.append(row)
    return rows


@st.composite
def worlds_with_policy(draw, worlds):
    """``(world spec, policy weights)`` for a strategy of world specs."""
    spec = draw(worlds)
    mdp = build_world(spec)
    return spec, draw(policy_weights(mdp.n_states, mdp.n_actions))


@st.composite
def trajectories_in(draw, worlds, *, max_steps: int = 4, possible: bool = True):
    """A world, a policy and a trajectory of it, as a case ``{"world", "policy", "states", "actions"}``.

    With ``possible`` the trajectory starts in the support of rho_0 and takes
    only branches of positive probability (actions the policy can choose, next
    states the dynamics can produce); without, each step may pick any action and
    any next state, so many trajectories have probability 0.  Trajectories
    never continue past a terminal state.
    """
    spec, weights = draw(worlds_with_policy(worlds))
    mdp = build_world(spec)
    policy = policy_from_weights(weights)
    n = mdp.n_states
    starts = [s for s in range(n) if mdp.initial[s] > 0] if possible else list(range(n))
    state = draw(st.sampled_from(starts))
    states, actions = [state], []
    for _ in range(draw(st.integers(0, max_steps))):
        if mdp.terminal[state]:
            break
        choices = [a for a in range(mdp.n_actions) if policy[state, a] > 0] if possible else list(range(mdp.n_actions))
        action = draw(st.sampled_from(choices))
        nexts = [k for k in range(n) if mdp.transitions[state, action, k] > 0] if possible else list(range(n))
        state = draw(st.sampled_from(nexts))
        actions.append(action)
        states.append(state)
    return {"world": spec, "policy": weights, "states": states, "actions": actions}


def small_ints(*, min_value: int = -3, max_value: int = 5):
    """Integers from ``min_value`` to ``max_value`` as floats: rewards, values and logits that print as ``-1.0``."""
    return st.integers(min_value, max_value).map(float)


def log_probabilities():
    r"""Readable values of :math:`\log \pi(a_t \mid s_t) \le 0`: ``-0.25``, ``-0.5``, ..., ``-3.0``."""
    return st.integers(1, 12).map(lambda k: -k / 4)


@st.composite
def distributions(draw, *, min_actions: int = 2, max_actions: int = 4, eighths: bool = True):
    """A probability vector of multiples of 1/8 (exact in binary, so CDF boundaries are exact)."""
    n = draw(st.integers(min_actions, max_actions))
    cuts = sorted(draw(st.lists(st.integers(0, 8), min_size=n - 1, max_size=n - 1)))
    bounds = [0] + cuts + [8]
    weights = [bounds[i + 1] - bounds[i] for i in range(n)]
    if not any(weights):  # pragma: no cover - the bounds always span 8
        weights[0] = 8
    return [w / 8 for w in weights]


# ------------------------------------------------------------------ MDP-level strategies (the property tests')

#: Names of the terminal cells of :func:`grid_worlds` (one reward each).
TERMINAL_CHARS = "ABCDEFGH"


@st.composite
def gammas(draw, *, min_value: float = 0.0, max_value: float = 1.0, one_probability: bool = True) -> float:
    """A discount factor in ``(min_value, max_value]``; 1 and a few round values are drawn often."""
    special = [g for g in (1.0, 0.99, 0.9, 0.5) if min_value < g <= max_value]
    choices = [st.sampled_from(special)] if special and one_probability else []
    choices.append(st.floats(min_value=min_value, max_value=max_value, exclude_min=True, allow_nan=False))
    return draw(st.one_of(*choices))


@st.composite
def grid_worlds(
    draw,
    *,
    min_width: int = 1,
    max_width: int = 3,
    min_height: int = 1,
    max_height: int = 3,
    max_terminals: int = 2,
    min_terminals: int = 0,
    walls: bool = True,
    slip: bool | None = None,
    gamma: float | st.SearchStrategy | None = None,
    reward_values: st.SearchStrategy | None = None,
    step_costs: st.SearchStrategy | None = None,
) -> GridWorld:
    """A small :class:`GridWorld` (1x2 up to 3x3).

    Parameters
    ----------
    min_width, max_width, min_height, max_height : int
        Grid size bounds (at least two cells are always drawn).
    min_terminals, max_terminals : int
        How many terminal cells (each with its own reward).
    walls : bool
        Allow walls ``#`` on cells that are neither start nor terminal.
    slip : bool, optional
        ``True`` always slippery, ``False`` never, ``None`` either.
    gamma : float or strategy, optional
        Discount; default :func:`gammas`.
    reward_values, step_costs : strategy, optional
        Terminal rewards (default integers -5..5) and step costs (default
        -1, 0, -0.5, 1).
    """
    width = draw(st.integers(min_width, max_width))
    height = draw(st.integers(max(min_height, 2 if width == 1 else 1), max(max_height, 2 if width == 1 else 1)))
    n = width * height
    cells = list(range(n))
    start = draw(st.sampled_from(cells))
    others = [c for c in cells if c != start]
    k = draw(st.integers(min(min_terminals, len(others)), min(max_terminals, len(others))))
    terminals = draw(st.permutations(others))[:k]
    rest = [c for c in others if c not in terminals]
    wall_cells = set()
    if walls and rest:
        wall_cells = set(draw(st.lists(st.sampled_from(rest), unique=True, max_size=max(0, len(rest) - 1))))
    reward_values = reward_values if reward_values is not None else st.integers(-5, 5).map(float)
    terminal_rewards = {}
    chars = {}
    for i, c in enumerate(terminals):
        chars[c] = TERMINAL_CHARS[i]
        terminal_rewards[TERMINAL_CHARS[i]] = draw(reward_values)
    grid = []
    for c in cells:
        if c == start:
            grid.append("S")
        elif c in chars:
            grid.append(chars[c])
        elif c in wall_cells:
            grid.append("#")
        else:
            grid.append(".")
    layout = tuple("".join(grid[r * width:(r + 1) * width]) for r in range(height))
    slippery = draw(st.booleans()) if slip is None else slip
    slip_value = draw(st.integers(1, 10).map(lambda i: i / 20)) if slippery else 0.0
    slip_rule = draw(st.sampled_from(SLIP_RULES)) if slippery else "perpendicular"
    if gamma is None:
        gamma_value = draw(gammas())
    elif isinstance(gamma, st.SearchStrategy):
        gamma_value = draw(gamma)
    else:
        gamma_value = float(gamma)
    step_cost = draw(step_costs if step_costs is not None else st.sampled_from([-1.0, 0.0, -0.5, 1.0]))
    return GridWorld(layout, terminal_rewards, step_cost=step_cost, slip=slip_value, slip_rule=slip_rule,
                     gamma=gamma_value, name="drawn grid")


@st.composite
def _distribution(draw, size: int, *, sparse: bool, weights: st.SearchStrategy) -> np.ndarray:
    """A probability vector from strictly positive weights; with ``sparse`` some entries are exactly 0 (never all)."""
    values = np.array([draw(weights) for _ in range(size)], dtype=np.float64)
    if sparse and size > 1:
        keep = np.array(draw(st.lists(st.booleans(), min_size=size, max_size=size)))
        keep[draw(st.integers(0, size - 1))] = True
        values = np.where(keep, values, 0.0)
    return values / values.sum()


@st.composite
def tabular_mdps(
    draw,
    *,
    min_states: int = 2,
    max_states: int = 4,
    min_actions: int = 1,
    max_actions: int = 3,
    max_terminals: int = 1,
    sparse: bool = True,
    gamma: float | st.SearchStrategy | None = None,
    reward_values: st.SearchStrategy | None = None,
) -> TabularMDP:
    """A random :class:`TabularMDP` straight from arrays.

    Probabilities come from strictly positive integer weights 1..5 (so no row
    is accidentally almost zero); ``sparse`` zeroes some entries of each row
    but never all.  Terminal states (up to ``max_terminals``, never all states)
    are absorbing with zero reward.  Rewards default to integers -3..3.
    """
    n_states = draw(st.integers(min_states, max_states))
    n_actions = draw(st.integers(min_actions, max_actions))
    n_terminal = draw(st.integers(0, min(max_terminals, n_states - 1)))
    terminal = np.zeros(n_states, dtype=bool)
    terminal[draw(st.permutations(range(n_states)))[:n_terminal]] = True
    weights = st.integers(1, 5).map(float)
    reward_values = reward_values if reward_values is not None else st.integers(-3, 3).map(float)
    transitions = np.zeros((n_states, n_actions, n_states))
    rewards = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            if terminal[s]:
                transitions[s, a, s] = 1.0
                continue
            transitions[s, a] = draw(_distribution(n_states, sparse=sparse, weights=weights))
            rewards[s, a] = [draw(reward_values) for _ in range(n_states)]
    initial = draw(_distribution(n_states, sparse=sparse, weights=weights))
    if gamma is None:
        gamma_value = draw(gammas())
    elif isinstance(gamma, st.SearchStrategy):
        gamma_value = draw(gamma)
    else:
        gamma_value = float(gamma)
    return TabularMDP(transitions, rewards, gamma_value, initial, terminal)


@st.composite
def logit_tables(draw, n_states: int, n_actions: int, *, max_abs: float = 2.5) -> np.ndarray:
    """Softmax logits, shape (S, A), each in ``[-max_abs, max_abs]`` (rounded to 2 decimals for readable examples)."""
    values = [draw(st.floats(-max_abs, max_abs, allow_nan=False).map(lambda x: round(x, 2)))
              for _ in range(n_states * n_actions)]
    return np.array(values, dtype=np.float64).reshape(n_states, n_actions)


@st.composite
def softmax_policies(draw, mdp: TabularMDP, *, max_abs: float = 2.5) -> np.ndarray:
    """A full-support softmax policy table (S, A) for ``mdp``."""
    return softmax_policy(draw(logit_tables(mdp.n_states, mdp.n_actions, max_abs=max_abs)))


@st.composite
def horizons(draw, *, min_value: int = 1, max_value: int = 6) -> int:
    """A horizon ``H`` (number of steps after which an episode is truncated)."""
    return draw(st.integers(min_value, max_value))


@dataclass(frozen=True, eq=False)
class Problem:
    """A drawn test case: an MDP, softmax ``logits`` (S, A), a ``horizon``, and the grid it came from (if any)."""

    mdp: TabularMDP
    logits: np.ndarray
    horizon: int
    world: GridWorld | None = None

    @property
    def policy(self) -> np.ndarray:
        return softmax_policy(self.logits)

    @property
    def gamma(self) -> float:
        return self.mdp.gamma

    @property
    def count(self) -> int:
        return count_trajectories(self.mdp, self.policy, self.horizon)

    def _repr_pretty_(self, printer, cycle) -> None:  # Hypothesis prints falsifying examples with this
        printer.text(repr(self))

    def __repr__(self) -> str:
        logits = np.array2string(self.logits, precision=2, separator=", ").replace("\n", "")
        if self.world is not None:
            w = self.world
            return (f"Problem(grid={list(w.layout)}, terminal_rewards={dict(w.terminal_rewards)}, "
                    f"step_cost={w.step_cost}, slip={w.slip}, slip_rule={w.slip_rule!r}, gamma={w.gamma}, "
                    f"horizon={self.horizon}, logits={logits})")
        m = self.mdp
        arrays = {name: np.array2string(getattr(m, name), precision=3, separator=", ").replace("\n", "")
                  for name in ("transitions", "rewards", "initial", "terminal")}
        return (f"Problem(tabular, gamma={m.gamma}, horizon={self.horizon}, logits={logits}, "
                + ", ".join(f"{k}={v}" for k, v in arrays.items()) + ")")


@st.composite
def problems(
    draw,
    *,
    kind: str = "any",
    max_trajectories: int = 5000,
    min_horizon: int = 1,
    max_horizon: int = 6,
    gamma: float | st.SearchStrategy | None = None,
    slip: bool | None = None,
    max_logit: float = 2.5,
    world_options: dict | None = None,
) -> Problem:
    """A :class:`Problem` small enough to enumerate.

    Parameters
    ----------
    kind : {"any", "grid", "tabular"}
        Where the MDP comes from.
    max_trajectories : int
        Upper bound on :func:`count_trajectories` of the problem; the drawn
        horizon is lowered until it holds (down to ``min_horizon``).
    min_horizon, max_horizon : int
    gamma : float or strategy, optional
        Passed to the world strategy.
    slip : bool, optional
        Grid worlds: force (True) or forbid (False) slip.
    max_logit : float
        Bound of the softmax logits.
    world_options : dict, optional
        Extra keyword bounds for :func:`grid_worlds` / :func:`tabular_mdps`.
    """
    kinds = ("any", "grid", "tabular")
    if kind not in kinds:
        raise ValueError(f"unknown kind {kind!r}; valid kinds are {kinds}")
    options = dict(world_options or {})
    chosen = draw(st.sampled_from(["grid", "tabular"])) if kind == "any" else kind
    world = None
    if chosen == "grid":
        world = draw(grid_worlds(slip=slip, gamma=gamma, **options))
        mdp = world.to_mdp()
    else:
        mdp = draw(tabular_mdps(gamma=gamma, **options))
    logits = draw(logit_tables(mdp.n_states, mdp.n_actions, max_abs=max_logit))
    horizon = draw(horizons(min_value=min_horizon, max_value=max_horizon))
    # Keep enumeration cheap: a full-support policy has every branch, so count with policy=None.
    while horizon > min_horizon and count_trajectories(mdp, None, horizon) > max_trajectories:
        horizon -= 1
    return Problem(mdp, logits, horizon, world)


@st.composite
def small_worlds_for_brute_force(draw, *, max_live_states: int = 6,
                                  gamma: st.SearchStrategy | None = None) -> TabularMDP:
    """An MDP with at most ``max_live_states`` non-terminal states and ``gamma < 1``.

    Small enough for brute force over every deterministic policy.

    Either a grid of at most 3x2 cells with a terminal (at most 5 live cells,
    4 actions: at most 4^5 = 1024 deterministic policies) or a tabular MDP
    with at most ``max_live_states`` states and 3 actions (3^6 = 729).
    """
    gamma = gamma if gamma is not None else st.floats(0.3, 0.95)
    if max_live_states >= 5 and draw(st.booleans()):
        # A 3x2 grid with at least one terminal has at most 5 live cells.
        return draw(grid_worlds(max_width=3, max_height=2, gamma=gamma, min_terminals=1)).to_mdp()
    return draw(tabular_mdps(max_states=max_live_states, gamma=gamma))


# ------------------------------------------------------------------ argument domains (declared once, as data)

@dataclass(frozen=True)
class Arg:
    """The domain of one argument of a graded function, as data.

    Each exercise declares one ``Arg`` per argument (``DOMAIN`` in its module);
    its checks draw from it with :func:`draw_container`, :func:`draw_length`,
    :func:`draw_element` and :func:`draw_scalar`, which reach every declared
    type and boundary, and :func:`observed` / :func:`required` let a test show
    that they do.

    Attributes
    ----------
    name : str
        The key of the argument in a case.
    types : tuple of str
        Allowed types: ``"list"``, ``"tuple"``, ``"ndarray"`` (sequences), ``"int"``, ``"float"`` (scalars),
        ``"world"`` (a world spec).  The case records the drawn one in ``case["types"][name]``.
    elements : tuple of str
        Element types of a sequence (``"int"``, ``"float"``).
    lengths : (int, int), optional
        Smallest and largest length; both ends and ``min + 1`` are boundaries (so empty and length one).
    values : (number, number), optional
        Range of the values (of a scalar, or of every element).
    boundaries : tuple of numbers
        Values that must be drawn (``gamma`` 0 and 1, ``horizon`` 0, ...).
    special : tuple of str
        Named inputs that must be drawn (see :data:`SPECIAL`).
    fields : tuple of (str, tuple)
        For a world spec: values each field must take (``("gamma", (0.0, 1.0))``, ``("kind", ...)``).
    """

    name: str
    types: tuple[str, ...] = ("float",)
    elements: tuple[str, ...] = ()
    lengths: tuple[int, int] | None = None
    values: tuple[float, float] | None = None
    boundaries: tuple[float, ...] = ()
    special: tuple[str, ...] = ()
    fields: tuple[tuple[str, tuple], ...] = ()


def _spread(values) -> float:
    return max(values) - min(values) if len(values) else 0.0


#: Named special inputs: what each means, as a test on the drawn value.
SPECIAL = {
    # exp(z - min z) overflows (spread > 709.78) while exp(z - max z) does not
    "overflow_spread": lambda v: len(v) > 1 and _spread(v) > 710,
    # |z| so large that exp(z) itself overflows
    "huge_magnitude": lambda v: len(v) > 0 and max(abs(x) for x in v) > 710,
    "all_equal": lambda v: len(v) > 1 and len(set(v)) == 1,
    "not_all_equal": lambda v: len(set(v)) > 1,
}


def draw_container(draw, arg: Arg) -> str:
    """One of the argument's sequence types (the first, ``"list"`` usually, is what shrinking gives)."""
    return draw(st.sampled_from([t for t in arg.types if t in ("list", "tuple", "ndarray")]))


def draw_length(draw, arg: Arg, *, max_length: int | None = None) -> int:
    """A length in ``arg.lengths``, its boundaries (min, min + 1, max) drawn often."""
    low, high = arg.lengths
    high = min(high, max_length) if max_length is not None else high
    edges = sorted({low, min(low + 1, high), high})
    return draw(st.one_of(st.sampled_from(edges), st.integers(low, high)))


def draw_element(draw, arg: Arg, kind: str | None = None) -> float:
    """A value in ``arg.values`` of element type ``kind`` (int: an int; float: quarters, as a float)."""
    low, high = arg.values
    kind = kind or draw(st.sampled_from(arg.elements or ("float",)))
    edges = [b for b in (low, high, *arg.boundaries) if low <= b <= high]
    if kind == "int":
        return draw(st.one_of(st.sampled_from([int(b) for b in edges if float(b).is_integer()] or [int(low)]),
                              st.integers(int(np.ceil(low)), int(np.floor(high)))))
    return float(draw(st.one_of(st.sampled_from([float(b) for b in edges]),
                                st.integers(int(np.ceil(4 * low)), int(np.floor(4 * high))).map(lambda k: k / 4))))


def draw_scalar(draw, arg: Arg, choices=None) -> float:
    """A scalar: a boundary, or one of ``choices`` (default: a value in the range), of one of the allowed types."""
    kind = draw(st.sampled_from([t for t in arg.types if t in ("int", "float")]))
    options = [st.sampled_from(arg.boundaries)] if arg.boundaries else []
    if choices is not None:
        options.append(st.sampled_from(tuple(choices)))
    elif arg.values is not None:
        options.append(st.just(draw_element(draw, arg, "float")))
    value = draw(st.one_of(*options))
    if kind == "int" and float(value).is_integer():
        return int(value)
    return float(value)


def convert(values, kind: str):
    """Plain data as the argument type ``kind``: a list, a tuple or a numpy array (of the values' own dtype)."""
    if kind == "tuple":
        return tuple(values)
    if kind == "ndarray":
        return np.array(values)
    return list(values)


def _labels_of_value(arg: Arg, value) -> set[str]:
    labels = set()
    if isinstance(value, dict):  # a world spec
        for name, wanted in arg.fields:
            if value.get(name) in wanted:
                labels.add(f"{name}:{value.get(name)!r}")
        return labels
    if isinstance(value, (list, tuple)):
        flat = list(np.asarray(value, dtype=float).ravel()) if len(value) else []
        labels.add(f"length:{len(value)}")
        if len(value):
            first = value[0]
            while isinstance(first, (list, tuple)) and first:
                first = first[0]
            labels.add(f"element:{'int' if isinstance(first, int) and not isinstance(first, bool) else 'float'}")
        for name, test in SPECIAL.items():
            if name in arg.special and test(flat):
                labels.add(f"special:{name}")
        labels.update(f"value:{float(b)!r}" for b in arg.boundaries if float(b) in flat)
        if arg.values is not None:
            labels.update(f"value:{float(b)!r}" for b in arg.values if float(b) in flat)
        return labels
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        labels.add(f"type:{'int' if isinstance(value, int) else 'float'}")
        labels.update(f"value:{float(b)!r}" for b in arg.boundaries if float(value) == float(b))
    return labels


def observed(arg: Arg, case: dict) -> set[str]:
    """The labels (types, lengths, boundary values, special inputs) that ``case`` shows for ``arg``."""
    if arg.name not in case:
        return set()
    value = case[arg.name]
    labels = _labels_of_value(arg, value)
    kind = case.get("types", {}).get(arg.name)
    if kind is not None:
        labels.add(f"type:{kind}")
    return labels


def required(arg: Arg) -> set[str]:
    """Every label the checks of ``arg``'s function must reach (see :func:`observed`)."""
    labels = {f"type:{t}" for t in arg.types if t != "world"}
    labels |= {f"element:{e}" for e in arg.elements}
    if arg.lengths is not None:
        low, high = arg.lengths
        labels |= {f"length:{n}" for n in (low, low + 1, high) if n <= high}
    labels |= {f"value:{float(b)!r}" for b in arg.boundaries}
    labels |= {f"special:{name}" for name in arg.special}
    labels |= {f"{name}:{v!r}" for name, wanted in arg.fields for v in wanted}
    return labels
