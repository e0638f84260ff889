r"""Hypothesis strategies for the grader: tiny worlds, readable numbers.

Every strategy here returns *plain data* (see :mod:`reinforce_edu.grading.cases`)
and is built so that what Hypothesis shrinks to is easy to read: grids of at
most 3 x 3 cells that shrink toward a 1 x 2 corridor, probabilities that are
small integer weights over their sum, rewards and values that are small
integers, discount factors and slip probabilities from short lists (0.5 and
0.9; 0.2 and 0.5).  No strategy filters, so none can run out of examples.
"""

from __future__ import annotations

from hypothesis import strategies as st

from .cases import build_world, policy_from_weights

#: Discount factors of the "discounted" checks (shrinks toward 0.5).
DISCOUNTS = (0.5, 0.9)
#: Slip probabilities of the "slippery" checks.
SLIPS = (0.2, 0.5)
#: Rewards of terminal cells.
TERMINAL_REWARDS = (5.0, -1.0, 1.0, 4.0)


@st.composite
def grid_specs(draw, slip: bool = False, discounted: bool = False, max_side: int = 3, step_costs=(-1.0, 0.0)):
    """A grid world spec: at most ``max_side`` x ``max_side`` cells, a start and one or two terminals."""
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
    return spec


@st.composite
def tabular_specs(draw, max_states: int = 3, max_actions: int = 2, gammas=(1.0,), acyclic: bool = False,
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
def policy_weights(draw, n_states: int, n_actions: int, max_weight: int = 3):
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
def trajectories_in(draw, worlds, max_steps: int = 4, possible: bool = True):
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


def small_ints(low: int = -3, high: int = 5):
    """Integers as floats: rewards, values and logits that print as ``-1.0``, ``2.0``."""
    return st.integers(low, high).map(float)


def log_probabilities():
    r"""Readable values of :math:`\log \pi(a_t \mid s_t) \le 0`: ``-0.25``, ``-0.5``, ..., ``-3.0``."""
    return st.integers(1, 12).map(lambda k: -k / 4)


@st.composite
def distributions(draw, min_actions: int = 2, max_actions: int = 4, eighths: bool = True):
    """A probability vector of multiples of 1/8 (exact in binary, so CDF boundaries are exact)."""
    n = draw(st.integers(min_actions, max_actions))
    cuts = sorted(draw(st.lists(st.integers(0, 8), min_size=n - 1, max_size=n - 1)))
    bounds = [0] + cuts + [8]
    weights = [bounds[i + 1] - bounds[i] for i in range(n)]
    if not any(weights):  # pragma: no cover - the bounds always span 8
        weights[0] = 8
    return [w / 8 for w in weights]
