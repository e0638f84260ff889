r"""Exercise 6, Q from V and V from Q: ``q_from_v(mdp, values)`` and ``v_from_q(policy, action_values)``.

The reference is :func:`reinforce_edu.values.q_from_v` and :func:`~reinforce_edu.values.v_from_q`; the known
mistakes are gamma or the reward forgotten, a max or an unweighted mean over actions.  Then the checks, each
worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...strategies import (
    Arg,
    build_world,
    convert,
    draw_container,
    grid_specs,
    policy_from_weights,
    policy_weights,
    small_ints,
    tabular_specs,
)
from ...values import q_from_v, v_from_q
from ..cases import lit, policy_code, preamble, world_code, world_imports
from ..outputs import Matrix, Vector
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import FIGURE1_VALUES, domain_worlds


def q_from_v_undiscounted(mdp, values):
    return q_from_v(mdp.with_gamma(1.0), values)


def q_from_v_without_reward(mdp, values):
    q = q_from_v(mdp, values) - mdp.expected_rewards
    q[mdp.terminal] = 0.0
    return q


def q_from_v_current_state_value(mdp, values):
    """V(s) of the current state used where V(s') of the next state is meant."""
    values = np.asarray(values, dtype=np.float64)
    q = np.einsum("sat,sat->sa", mdp.transitions, mdp.rewards) + mdp.gamma * values[:, None]
    q[mdp.terminal] = 0.0
    return q


def v_from_q_greedy(policy, action_values):
    r""":math:`\max_a Q(s, a)` instead of :math:`\sum_a \pi(a|s) Q(s, a)`."""
    return np.asarray(action_values, dtype=np.float64).max(axis=1)


def v_from_q_unweighted_mean(policy, action_values):
    return np.asarray(action_values, dtype=np.float64).mean(axis=1)


@st.composite
def _q_cases(draw, worlds):
    spec = draw(worlds)
    mdp = build_world(spec)
    values = [0.0 if mdp.terminal[s] else draw(small_ints(min_value=-3, max_value=5)) for s in range(mdp.n_states)]
    return {"world": spec, "values": values}


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("world", types=("world",), fields=(("kind", ("grid", "tabular", "figure1")), ("gamma", (0.0, 1.0)))),
    Arg("values", types=("ndarray", "list"), elements=("float", "int"), values=(-3, 5)),
    Arg("policy", types=("ndarray", "list"), lengths=(1, 4)),
    Arg("action_values", types=("ndarray", "list"), elements=("float", "int"), lengths=(1, 4), values=(-3, 5)),
)


def _typed_table(case, name):
    kind = case.get("types", {}).get(name)
    if kind is None:
        return np.array(case[name], dtype=float)
    return np.array(case[name]) if kind == "ndarray" else convert(case[name], "list")


@st.composite
def _q_domain_cases(draw):
    case = draw(_q_cases(domain_worlds(DOMAIN[0])))
    if draw(st.booleans()):
        case["values"] = [int(v) for v in case["values"]]
    case["types"] = {"values": draw_container(draw, DOMAIN[1])}
    return case


@st.composite
def _v_domain_cases(draw):
    case = draw(_v_cases())
    if draw(st.booleans()):
        case["action_values"] = [[int(q) for q in row] for row in case["action_values"]]
    case["policy"] = policy_from_weights(case["policy"]).tolist()
    case["types"] = {"policy": draw_container(draw, DOMAIN[2]), "action_values": draw_container(draw, DOMAIN[3])}
    return case


def _q_build(case):
    return (build_world(case["world"]), _typed_table(case, "values")), {}


def _q_code(case):
    return (preamble(world_imports(case["world"])) + world_code(case["world"])
            + [f"values = np.array({lit(case['values'])})", "q_from_v(mdp, values)"])


Q_FROM_V = FunctionSpec(
    name="q_from_v",
    signature="q_from_v(mdp, values)",
    build=_q_build,
    code=_q_code,
    reference=q_from_v,
    output=Matrix(name="the action values", element="action_values[{}, {}]"),
    mistakes=(
        Mistake("forgotten_gamma", "gamma was forgotten: Q(s, a) = sum_{s'} P(s'|s,a) [R(s,a,s') + gamma V(s')]",
                q_from_v_undiscounted),
        Mistake("missing_reward", "the reward R(s, a, s') is missing from the backup", q_from_v_without_reward),
        Mistake("current_state_value", "V(s) was used where V(s') is meant: Q(s, a) = sum_{s'} P(s'|s,a) "
                "[R(s,a,s') + gamma V(s')] looks at the next state", q_from_v_current_state_value),
    ),
)


@st.composite
def _v_cases(draw):
    n_states, n_actions = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    weights = draw(policy_weights(n_states, n_actions))
    q = [[draw(small_ints(min_value=-3, max_value=5)) for _ in range(n_actions)] for _ in range(n_states)]
    return {"policy": weights, "action_values": q}


def _v_build(case):
    if "types" in case:
        return (_typed_table(case, "policy"), _typed_table(case, "action_values")), {}
    return (policy_from_weights(case["policy"]), np.array(case["action_values"], dtype=float)), {}


def _v_code(case):
    if "types" in case:
        return ["import numpy as np"] + [f"{name} = {lit(case[name])}" if case["types"][name] == "list" else
                                         f"{name} = np.array({lit(case[name])})" for name in ("policy", "action_values")
                                         ] + ["v_from_q(policy, action_values)"]
    return (["import numpy as np"] + policy_code(case["policy"])
            + [f"action_values = np.array({lit(case['action_values'])})", "v_from_q(policy, action_values)"])


V_FROM_Q = FunctionSpec(
    name="v_from_q",
    signature="v_from_q(policy, action_values)",
    build=_v_build,
    code=_v_code,
    reference=v_from_q,
    output=Vector(name="the values", element="values[{0}]", length_rule="one V(s) per state"),
    mistakes=(
        Mistake("greedy", "this is max_a Q(s, a), the value of the greedy policy; V^pi(s) = sum_a pi(a|s) Q(s, a)",
                v_from_q_greedy),
        Mistake("unweighted_mean", "the actions were averaged with equal weights; weight each Q(s, a) by pi(a|s)",
                v_from_q_unweighted_mean),
    ),
)

_QV = "Q(s, a) = sum_{s'} P(s' | s, a) [R(s, a, s') + gamma V(s')]."

EX06 = Exercise(
    6, "q_and_v", "q_and_v", "Q from V and V from Q", (CH[6],), (Q_FROM_V, V_FROM_Q),
    (
        Check("q_figure1", "Q* of the Figure 1 world from V*", 1, Q_FROM_V,
              "From (0,0), → leads to (1,0) with V* = 3, so Q*((0,0), →) = -1 + 3 = 2.", CH[6],
              examples=({"world": {"kind": "figure1", "slip": 0.0, "gamma": 1.0}, "values": FIGURE1_VALUES},)),
        Check("q_deterministic", "q_from_v on deterministic grid worlds, gamma = 1", 2, Q_FROM_V, _QV, CH[6],
              strategy=_q_cases(grid_specs())),
        Check("q_discounted", "q_from_v with gamma < 1", 2, Q_FROM_V, _QV, CH[6],
              strategy=_q_cases(grid_specs(discounted=True))),
        Check("q_slippery", "q_from_v on slippery grid worlds", 2, Q_FROM_V, _QV, CH[6],
              strategy=_q_cases(grid_specs(slip=True))),
        Check("v_from_q", "v_from_q for random policies", 2, V_FROM_Q,
              "V^pi(s) = sum_a pi(a | s) Q(s, a): the policy's average of Q over actions.", CH[6], strategy=_v_cases()),
        Check("q_random_mdps", "q_from_v on random MDPs with rewards depending on s'", 1, Q_FROM_V, _QV, CH[6],
              hidden=True, strategy=_q_cases(tabular_specs(gammas=(1.0, 0.9)))),
        Check("q_domain", "q_from_v on the whole declared domain: grids, random MDPs and Figure 1, gamma = 0 and 1, "
              "values as a list or an array of ints", 2, Q_FROM_V, _QV, CH[6], strategy=_q_domain_cases(),
              max_examples=60),
        Check("v_domain", "v_from_q on the whole declared domain: lists and arrays, int Q, one state or one action",
              1, V_FROM_Q, "V^pi(s) = sum_a pi(a | s) Q(s, a).", CH[6], strategy=_v_domain_cases(), max_examples=60),
    ),
)
