r"""The grader's inputs: seeded draws that can be replayed and shrunk, seeds from a secret, and world specs.

A check's generated inputs come from a *generator*, a plain function ``generator(d) -> case`` that makes every
choice through a :class:`Draw`: ``d.integer(0, 3)``, ``d.choice((0.5, 0.9))``, ``d.boolean()``.  A draw is
recorded as a list of small integers (the index of each choice), so the same list replays the same case, and a
smaller list (fewer choices, smaller indices) replays a smaller case.  That is how a failure is shrunk
(:func:`shrink`): the recorded choices are cut and lowered while the student's function still fails, the way
Hypothesis shrinks, at a fraction of its cost per case (the grader draws a few hundred cases in milliseconds and
imports no Hypothesis at all).  The *boundaries* of a task (an empty list, gamma = 0, logits near 1000, ...) are
not left to chance: each check lists them as explicit cases (``Check.examples``), which always run.

Seeds.  In practice mode (no secret) every check has a fixed seed (:func:`case_seed`), so the same file meets the
same inputs on every machine and a failure replays with ``--seed``.  With the official grade's secret the seed is
a keyed hash of the secret, the exercise and the check: a student cannot know the inputs in advance, so a table
of answers recorded in practice mode fails.

World specs are plain data (so that a case prints as code and fits in a JSON report):

``{"kind": "grid", "layout": [...], "terminal_rewards": {...}, "step_cost": -1, "slip": 0.2, "gamma": 1}``
    a :class:`~reinforce_edu.gridworld.GridWorld` (layout top row first);
``{"kind": "figure1", "slip": 0, "slip_rule": "perpendicular", "gamma": 1}``
    the notes' Figure 1 world;
``{"kind": "tabular", "transitions": weights (S, A, S), "rewards": (S, A, S), "initial": weights (S,), ...}``
    a :class:`~reinforce_edu.mdp.TabularMDP` (with ``"terminal"`` and ``"gamma"``) whose probabilities are the
    integer weights divided by their row sums;

and a policy is integer weights per state, ``policy[s, a] = weights[s][a] / sum(weights[s])``.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import random
import time
import zlib
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

if TYPE_CHECKING:  # the worlds are imported where one is built (below): the grader starts without scipy
    from ..gridworld import GridWorld
    from ..mdp import TabularMDP

#: Discount factors of the "discounted" checks.
DISCOUNTS = (0.5, 0.9)
#: Slip probabilities of the "slippery" checks.
SLIPS = (0.2, 0.5)
#: Rewards of terminal cells.
TERMINAL_REWARDS = (5.0, -1.0, 1.0, 4.0)


class Draw:
    """The choices of one generated case: drawn at random (and recorded), or replayed from a list.

    Every choice is an index ``k`` in ``range(n)``; index 0 is the simplest option (the low end of a range, the
    first of a tuple), so lowering indices simplifies a case.  A replayed list that runs out gives 0s, and an index
    too large for its range is clamped, so any list of integers replays to a valid case.
    """

    def __init__(self, rng: random.Random | None = None, replay: Sequence[int] | None = None):
        self._rng, self._replay, self.choices = rng, replay, []

    def _index(self, n: int) -> int:
        if n <= 1:
            return 0
        if self._replay is None:
            k = self._rng.randrange(n)
        else:
            position = len(self.choices)
            k = min(self._replay[position], n - 1) if position < len(self._replay) else 0
        self.choices.append(k)
        return k

    def integer(self, low: int, high: int) -> int:
        """An integer in ``[low, high]`` (shrinks toward ``low``)."""
        return low + self._index(high - low + 1)

    def choice(self, options: Sequence[Any]) -> Any:
        """One of ``options`` (shrinks toward the first)."""
        return options[self._index(len(options))]

    def boolean(self) -> bool:
        return self._index(2) == 1

    def edge(self, low: int, high: int) -> int:
        """An integer in ``[low, high]``, one of its two ends a third of the time."""
        k = self._index(high - low + 3)
        return low if k == 0 else high if k == 1 else low + k - 2

    def numbers(self, size: int, low: int, high: int, scale: float = 1.0) -> list[float]:
        """``size`` readable floats ``k * scale`` with integer ``k`` in ``[low, high]``."""
        return [self.integer(low, high) * scale for _ in range(size)]


def replay(generator: Callable[[Draw], dict], choices: Sequence[int]) -> tuple[list[int], dict]:
    """The case a list of choices gives, with the choices it actually used."""
    draw = Draw(replay=choices)
    case = generator(draw)
    return draw.choices, case


def generate(generator: Callable[[Draw], dict], seed: int, count: int) -> list[tuple[list[int], dict]]:
    """``count`` cases of ``generator`` from ``seed``, each with its recorded choices (the same on every machine)."""
    rng = random.Random(seed)
    out = []
    for _ in range(count):
        draw = Draw(rng=rng)
        case = generator(draw)
        out.append((draw.choices, case))
    return out


def case_seed(exercise_id: str, check_name: str, secret: bytes | None = None) -> int:
    """The seed of a check's generated cases: fixed without a secret, a keyed hash of the secret with one."""
    label = f"{exercise_id}/{check_name}".encode()
    if secret is None:
        return zlib.crc32(label) % 1_000_000
    return int.from_bytes(hmac.new(secret, label, hashlib.sha256).digest()[:8], "big")


class _Exhausted(Exception):
    pass


def shrink(generator: Callable[[Draw], dict], choices: Sequence[int], fails: Callable[[dict], bool],
           calls: int, seconds: float) -> tuple[list[int], dict]:
    """The smallest case found, within ``calls`` evaluations and ``seconds``, on which ``fails(case)`` still holds.

    Candidates are the recorded choices with a block cut out (8, 4, 2 or 1 choices), one choice lowered (to 0, to
    half, by one), or one choice lowered with the next few cut (a shorter list drops its elements' choices); a
    candidate is tried only when its choices come before the best ones in shortlex order, so every accepted step
    makes the case simpler and the search ends.
    """
    best = list(choices)
    best_case = replay(generator, best)[1]
    seen = {json.dumps(best_case, sort_keys=True)}
    budget = [calls]
    deadline = time.monotonic() + seconds

    def accept(candidate: list[int]) -> bool:
        nonlocal best, best_case
        used, case = replay(generator, candidate)
        key = json.dumps(case, sort_keys=True)
        if key in seen or (len(used), used) >= (len(best), best):
            return False  # tried already (many choice lists give one case), or not simpler
        seen.add(key)
        if budget[0] <= 0 or time.monotonic() > deadline:
            raise _Exhausted
        budget[0] -= 1
        if fails(case):
            best, best_case = used, case
            return True
        return False

    try:
        improved = True
        while improved:
            improved = False
            for i in range(len(best)):  # lower one choice (a length drops its elements' choices with it)
                for cut in (0, 1, 2, 3):
                    for lower in dict.fromkeys((0, best[i] // 2, best[i] - 1) if i < len(best) else ()):
                        if i < len(best) and 0 <= lower < best[i] and accept(best[:i] + [lower] + best[i + 1 + cut:]):
                            improved = True
            for size in (8, 4, 2, 1):  # cut a block of choices
                i = 0
                while i + size <= len(best):
                    if accept(best[:i] + best[i + size:]):
                        improved = True
                    else:
                        i += 1
    except _Exhausted:
        pass
    return best, best_case


# ------------------------------------------------------------------ worlds as data
@lru_cache(maxsize=512)
def _build_world(key: str) -> TabularMDP:
    # here, not at the top: an exercise that builds no world grades without loading the MDP (and scipy)
    from ..gridworld import figure1_world
    from ..mdp import TabularMDP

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
    return _build_world(json.dumps(spec, sort_keys=True))


def grid_world(spec: dict) -> GridWorld:
    """The :class:`GridWorld` of a ``"grid"`` spec."""
    # here, not at the top: an exercise that builds no world grades without loading the MDP (and scipy)
    from ..gridworld import GridWorld

    return GridWorld(
        tuple(spec["layout"]), spec["terminal_rewards"], step_cost=spec.get("step_cost", -1.0),
        slip=spec.get("slip", 0.0), slip_rule=spec.get("slip_rule", "perpendicular"), gamma=spec.get("gamma", 1.0),
    )


def policy_from_weights(weights: list[list[float]]) -> np.ndarray:
    """``policy[s, a] = weights[s][a] / sum(weights[s])``; shape (S, A)."""
    policy = np.array(weights, dtype=float)
    return policy / policy.sum(axis=1, keepdims=True)


FIGURE1 = {"kind": "figure1", "slip": 0.0, "gamma": 1.0}


def grid_spec(d: Draw, *, slip: Sequence[float] = (0.0,), gammas: Sequence[float] = (1.0,),
              step_costs: Sequence[float] = (-1.0, 0.0), max_side: int = 3) -> dict:
    """A grid of at most ``max_side`` x ``max_side`` cells with a start and one or two terminals (shrinks to 1 x 2)."""
    width = d.integer(1, max_side)
    height = d.integer(2 if width == 1 else 1, max_side)
    n = width * height
    start = d.integer(0, n - 1)
    others = [i for i in range(n) if i != start]
    chars = ["."] * n
    chars[start] = "S"
    terminal_rewards = {}
    for j in range(d.integer(1, min(2, len(others)))):
        index = others.pop(d.integer(0, len(others) - 1))
        chars[index] = "GH"[j]
        terminal_rewards["GH"[j]] = d.choice(TERMINAL_REWARDS)
    return {"kind": "grid", "layout": ["".join(chars[row * width:(row + 1) * width]) for row in range(height)],
            "terminal_rewards": terminal_rewards, "step_cost": d.choice(step_costs), "slip": d.choice(slip),
            "gamma": d.choice(gammas)}


def tabular_spec(d: Draw, *, max_states: int = 3, max_actions: int = 2, gammas: Sequence[float] = (1.0,),
                 acyclic: bool = False, weights: Sequence[int] = (0, 1, 2)) -> dict:
    """A small random MDP: integer transition weights, rewards that depend on s', a random start.

    With ``acyclic`` every move goes to a higher state and the last state is terminal, so every episode ends within
    S - 1 steps (safe with gamma = 1).  ``weights`` are the transition weights drawn (999 next to 1 makes a
    probability of 0.001).
    """
    n_states = d.integer(2, max_states)
    n_actions = d.integer(1, max_actions)
    terminal = [False] * n_states
    terminal[-1] = acyclic or d.boolean()
    transitions, rewards = [], []
    for s in range(n_states):
        t_rows, r_rows = [], []
        for _ in range(n_actions):
            if terminal[s]:
                t_rows.append([int(k == s) for k in range(n_states)])
                r_rows.append([0] * n_states)
                continue
            row = [d.choice(weights) if (k > s or not acyclic) else 0 for k in range(n_states)]
            if sum(row) == 0:
                row[s + 1 if acyclic else (s + 1) % n_states] = 1
            t_rows.append(row)
            r_rows.append([d.integer(-2, 2) for _ in range(n_states)])
        transitions.append(t_rows)
        rewards.append(r_rows)
    initial = [d.integer(0, 2) for _ in range(n_states)]
    if sum(initial) == 0:
        initial[0] = 1
    return {"kind": "tabular", "transitions": transitions, "rewards": rewards, "initial": initial,
            "terminal": terminal, "gamma": d.choice(gammas)}


def any_world(d: Draw, *, gammas: Sequence[float] = (1.0, 0.5, 0.9), acyclic: bool = False, slip: bool = True,
              max_side: int = 3) -> dict:
    """A grid (maybe slippery), a random MDP or the Figure 1 world (maybe slippery), with one of ``gammas``."""
    kind = d.choice(("grid", "tabular", "figure1"))
    if kind == "grid":
        return grid_spec(d, slip=(0.0, *SLIPS) if slip else (0.0,), gammas=gammas, max_side=max_side)
    if kind == "tabular":
        return tabular_spec(d, gammas=gammas, acyclic=acyclic)
    return {"kind": "figure1", "slip": d.choice((0.0, 0.2)) if slip else 0.0, "gamma": d.choice(gammas)}


def policy_weights(d: Draw, n_states: int, n_actions: int, *, weights: Sequence[int] = (0, 1, 2, 3)) -> list:
    """Integer weights per state (never an all-zero row): ``policy[s, a] = w[s][a] / sum(w[s])``."""
    rows = []
    for _ in range(n_states):
        row = [d.choice(weights) for _ in range(n_actions)]
        if sum(row) == 0:
            row[0] = 1
        rows.append(row)
    return rows


def trajectory_case(d: Draw, spec: dict, *, max_steps: int = 4, possible: bool = True,
                    weights: Sequence[int] = (0, 1, 2, 3)) -> dict:
    """A world, a policy and a trajectory of it, as a case ``{"world", "policy", "states", "actions"}``.

    With ``possible`` the trajectory starts in the support of rho_0 and takes only branches of positive
    probability; without, each step may pick any action and any next state (many trajectories have probability 0).
    Trajectories never continue past a terminal state.
    """
    mdp = build_world(spec)
    rows = policy_weights(d, mdp.n_states, mdp.n_actions, weights=weights)
    n = mdp.n_states
    starts = [s for s in range(n) if mdp.initial[s] > 0] if possible else list(range(n))
    state = d.choice(starts)
    states, actions = [state], []
    for _ in range(d.integer(0, max_steps)):
        if mdp.terminal[state]:
            break
        choices = [a for a in range(mdp.n_actions) if rows[state][a] > 0] if possible else list(range(mdp.n_actions))
        action = d.choice(choices)
        nexts = [k for k in range(n) if mdp.transitions[state, action, k] > 0] if possible else list(range(n))
        state = d.choice(nexts)
        actions.append(action)
        states.append(state)
    return {"world": spec, "policy": rows, "states": states, "actions": actions}


def log_probs(d: Draw, size: int, *, zero: bool = True) -> list[float]:
    r"""Readable :math:`\log \pi \le 0`: ``0.0`` (with ``zero``), ``-0.25``, ..., ``-3.0``."""
    return [-d.integer(0 if zero else 1, 12) / 4 for _ in range(size)]


def distribution(d: Draw, *, min_actions: int = 2, max_actions: int = 4) -> list[float]:
    """A probability vector of multiples of 1/8 (exact in binary, so the CDF's steps are exact)."""
    n = d.integer(min_actions, max_actions)
    cuts = sorted(d.integer(0, 8) for _ in range(n - 1))
    bounds = [0, *cuts, 8]
    return [(bounds[i + 1] - bounds[i]) / 8 for i in range(n)]
