r"""What several exercises share: worked numbers of the notes, step weights, and a few builders.

Everything here is used by two or more exercise modules (the value table of the
Figure 1 world by ex04 and ex06, the notes' log-probabilities by ex08 and ex12,
the per-step weights of log pi by ex08 and ex12, ...); what only one exercise
needs lives in that exercise's module.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from ...mdp import TabularMDP
from ...returns import discounted_returns
from ...solvers import value_iteration
from ...strategies import build_world, convert, draw_container, draw_element, draw_length, grid_specs, tabular_specs
from ..cases import lit

#: V* of the Figure 1 world (gamma = 1), by the library's value iteration.
FIGURE1_VALUES = [float(v) for v in value_iteration(build_world({"kind": "figure1", "slip": 0.0, "gamma": 1.0})).values]
#: log pi(a_t | s_t) along the notes' path: log 0.4, log 0.3, log 0.5, log 0.7.
NOTES_LOG_PROBS = [math.log(0.4), math.log(0.3), math.log(0.5), math.log(0.7)]


def returns_forward(rewards, gamma):
    """The backward recursion run forward: ``G = r + gamma * G`` from t = 0 upward (a classic mistake)."""
    out, running = [], 0.0
    for r in rewards:
        running = float(r) + gamma * running
        out.append(running)
    return out


def step_multipliers(rewards, gamma, kind):
    """Per-step multipliers of log pi: G_t, r_t, forward sums or G_0 everywhere (``kind`` "G", "r", "forward", "G0")."""
    rewards = [float(r) for r in rewards]
    if kind == "G":
        return discounted_returns(rewards, gamma)
    if kind == "r":
        return rewards
    if kind == "forward":
        return returns_forward(rewards, gamma)
    if kind == "G0":
        full = discounted_returns(rewards, gamma)
        return [full[0]] * len(rewards) if full else []
    raise ValueError(kind)


def softmax_naive(logits):
    """exp(z) / sum exp(z) without subtracting the maximum (overflows for large logits)."""
    with np.errstate(over="ignore", invalid="ignore"):
        e = np.exp(np.asarray(logits, dtype=np.float64))
        return e / e.sum()


def most_likely_mdp(mdp):
    """The same MDP with every move sent to its most likely next state (the slip branches dropped)."""
    most_likely = np.argmax(mdp.transitions, axis=2)
    transitions = np.zeros_like(mdp.transitions)
    s_idx, a_idx = np.indices(most_likely.shape)
    transitions[s_idx, a_idx, most_likely] = 1.0
    rewards = np.array(mdp.rewards)
    return TabularMDP(transitions, rewards, mdp.gamma, mdp.initial, mdp.terminal)


@st.composite
def group_domain_cases(draw, domain):
    """A group of rewards drawn from a one-argument ``domain`` (every element kind, length and container type it
    declares); one group in five has all rewards equal, the boundary where a group's spread is zero."""
    (rewards,) = domain
    element = draw(st.sampled_from(rewards.elements))
    values = [draw_element(draw, rewards, element) for _ in range(draw_length(draw, rewards))]
    if draw(st.integers(0, 4)) == 0:
        values = [values[0]] * len(values)
    return {"rewards": values, "types": {"rewards": draw_container(draw, rewards)}}


def group_build(case):
    """The arguments of a call on one group of rewards (a numpy array, or a list with ``"list"``)."""
    return (typed(case, "rewards", "ndarray"),), {}


def group_code_for(function_name):
    """Code that rebuilds a group of rewards and calls ``function_name`` on it."""

    def code(case):
        return ["import numpy as np", typed_code(case, "rewards", "ndarray"), f"{function_name}(rewards)"]

    return code


def typed(case, name, default="list"):
    """Argument ``name`` of a case as its drawn type (``case["types"]``; old cases: ``list``/``numpy`` flags)."""
    kind = case.get("types", {}).get(name)
    if kind is None:
        kind = "ndarray" if case.get("numpy") else ("list" if case.get("list") else default)
    if kind == "ndarray":
        return np.array(case[name], dtype=float) if not case.get("types") else np.array(case[name])
    return convert(case[name], kind)


def typed_code(case, name, default="list"):
    """The Python line that builds ``typed(case, name)``."""
    kind = case.get("types", {}).get(name) or ("ndarray" if case.get("numpy") else
                                                ("list" if case.get("list") else default))
    values = lit(case[name])
    if kind == "ndarray":
        return f"{name} = np.array({values})" if case.get("types") else f"{name} = np.array({values}, dtype=float)"
    if kind == "tuple":
        return f"{name} = tuple({values})"
    return f"{name} = {values}"


def shifted_power_returns(rewards, gamma):
    r""":math:`G_t = \sum_k \gamma^{k+1} r_{t+k}`: gamma^(t+1) where gamma^t is meant (every reward discounted once
    too often)."""
    rewards = [float(r) for r in rewards]
    return [math.fsum(gamma ** (k + 1) * rewards[t + k] for k in range(len(rewards) - t)) for t in range(len(rewards))]


def normalised(values):
    """(x - mean) / std of a list (std 0: centred only)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return []
    spread = x.std()
    return list((x - x.mean()) / spread) if spread > 0 else list(x - x.mean())


@st.composite
def domain_worlds(draw, arg, *, acyclic=False, slip=True):
    """A world spec from a declared ``"world"`` domain: a grid (maybe slippery), a random MDP or Figure 1,
    with every gamma of the domain's boundaries (and 0.5, 0.9)."""
    fields = dict(arg.fields)
    gammas = tuple(fields.get("gamma", (1.0,))) + (0.5, 0.9)
    kind = draw(st.sampled_from(fields["kind"]))
    if kind == "grid":
        return draw(grid_specs(slip=slip and draw(st.booleans()), gamma_values=gammas))
    if kind == "tabular":
        return draw(tabular_specs(gammas=gammas, acyclic=acyclic))
    return {"kind": "figure1", "slip": draw(st.sampled_from((0.0, 0.2))) if slip else 0.0,
            "gamma": draw(st.sampled_from(gammas))}
