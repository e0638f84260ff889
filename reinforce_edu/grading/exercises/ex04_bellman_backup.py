r"""Exercise 4, one Bellman backup: ``bellman_backup(mdp, values, state, action)``.

The reference is :func:`reinforce_edu.values.bellman_backup`; the known mistakes are the slip branch dropped,
gamma forgotten, V taken at the most likely next state.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...strategies import Arg, build_world, convert, draw_container, grid_specs, small_ints, tabular_specs
from ...values import bellman_backup
from ..cases import lit, preamble, world_code, world_imports
from ..outputs import Number
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import FIGURE1_VALUES, domain_worlds


def backup_most_likely(mdp, values, state, action):
    """Only the most likely next state, as if the move never slipped."""
    if mdp.terminal[state]:
        return 0.0
    s_next = int(np.argmax(mdp.transitions[state, action]))
    return float(mdp.rewards[state, action, s_next] + mdp.gamma * values[s_next])


def backup_undiscounted(mdp, values, state, action):
    return bellman_backup(mdp.with_gamma(1.0), values, state, action)


def backup_mean_reward(mdp, values, state, action):
    r""":math:`R` averaged over next states but :math:`V(s')` of the most likely one."""
    if mdp.terminal[state]:
        return 0.0
    s_next = int(np.argmax(mdp.transitions[state, action]))
    return float(mdp.expected_rewards[state, action] + mdp.gamma * values[s_next])


@st.composite
def _backup_cases(draw, worlds):
    spec = draw(worlds)
    mdp = build_world(spec)
    values = [0.0 if mdp.terminal[s] else draw(small_ints(min_value=-3, max_value=5)) for s in range(mdp.n_states)]
    live = [s for s in range(mdp.n_states) if not mdp.terminal[s]] or [0]
    return {"world": spec, "values": values, "state": draw(st.sampled_from(live)),
            "action": draw(st.integers(0, mdp.n_actions - 1))}


def backup_current_state_value(mdp, values, state, action):
    """V(s) of the current state used where V(s') of the next state is meant."""
    if mdp.terminal[state]:
        return 0.0
    p = mdp.transitions[state, action]
    return float(np.sum(p * (mdp.rewards[state, action] + mdp.gamma * float(np.asarray(values)[state]))))


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("world", types=("world",), fields=(("kind", ("grid", "tabular", "figure1")), ("gamma", (0.0, 1.0)))),
    Arg("values", types=("ndarray", "list"), elements=("float", "int"), values=(-3, 5)),
    Arg("state", types=("int",)),
    Arg("action", types=("int",)),
)



@st.composite
def _domain_cases(draw):
    case = draw(_backup_cases(domain_worlds(DOMAIN[0])))
    if draw(st.booleans()):
        case["values"] = [int(v) for v in case["values"]]
    case["types"] = {"values": draw_container(draw, DOMAIN[1])}
    return case


def _backup_build(case):
    values = case["values"]
    values = convert(values, case["types"]["values"]) if "types" in case else np.array(values, dtype=float)
    return (build_world(case["world"]), values, case["state"], case["action"]), {}


def _backup_code(case):
    return (preamble(world_imports(case["world"])) + world_code(case["world"])
            + [f"values = {lit(case['values'])}" if case.get("types", {}).get("values") == "list"
               else f"values = np.array({lit(case['values'])})",
               f"bellman_backup(mdp, values, state={case['state']}, action={case['action']})"])


BELLMAN_BACKUP = FunctionSpec(
    name="bellman_backup",
    signature="bellman_backup(mdp, values, state, action)",
    build=_backup_build,
    code=_backup_code,
    reference=bellman_backup,
    output=Number(name="the backup"),
    mistakes=(
        Mistake("missing_slip_branch", "only the most likely next state was used (the slip branch is missing): the "
                "expectation sums over every s' weighted by P(s' | s, a)", backup_most_likely),
        Mistake("forgotten_gamma", "gamma was forgotten: the target is R(s, a, s') + gamma V(s')", backup_undiscounted),
        Mistake("reward_of_most_likely", "the expected reward is right but V(s') was taken at the most likely s' only",
                backup_mean_reward),
        Mistake("current_state_value", "V(s) was used where V(s') is meant: the target is R(s, a, s') + gamma V(s') "
                "at the next state s'", backup_current_state_value),
    ),
)

_BACKUP = "E[r + gamma V(s') | s, a] = sum_{s'} P(s' | s, a) [R(s, a, s') + gamma V(s')]."

EX04 = Exercise(
    4, "bellman_backup", "bellman_backup", "One Bellman backup", (CH[5],), (BELLMAN_BACKUP,),
    (
        Check("notes_80_20", "the notes' 80/20 example: → goes right with 0.8, slips up with 0.2", 2, BELLMAN_BACKUP,
              "0.8 * (-1 + gamma V(s'_1)) + 0.2 * (-1 + gamma V(s'_2)): each outcome weighted by its probability.",
              CH[5],
              examples=({"world": {"kind": "figure1", "slip": 0.2, "slip_rule": "veer_left", "gamma": 1.0},
                         "values": FIGURE1_VALUES, "state": 5, "action": 0},
                        {"world": {"kind": "figure1", "slip": 0.2, "slip_rule": "veer_left", "gamma": 1.0},
                         "values": FIGURE1_VALUES, "state": 10, "action": 1})),
        Check("deterministic", "deterministic grid worlds, gamma = 1", 2, BELLMAN_BACKUP,
              "In a deterministic world the sum has one term: R(s, a, s'_a) + gamma V(s'_a).", CH[5],
              strategy=_backup_cases(grid_specs())),
        Check("slippery", "slippery grid worlds, gamma = 1", 3, BELLMAN_BACKUP, _BACKUP, CH[5],
              strategy=_backup_cases(grid_specs(slip=True))),
        Check("discounted", "deterministic grid worlds, gamma < 1", 2, BELLMAN_BACKUP, _BACKUP, CH[5],
              strategy=_backup_cases(grid_specs(discounted=True))),
        Check("next_state_rewards", "random MDPs whose reward depends on s'", 1, BELLMAN_BACKUP, _BACKUP, CH[5],
              hidden=True, strategy=_backup_cases(tabular_specs(gammas=(1.0, 0.9)))),
        Check("domain", "the whole declared domain: grids, random MDPs and Figure 1, gamma = 0 and 1, values as a "
              "list or an array of ints", 2, BELLMAN_BACKUP, _BACKUP, CH[5], strategy=_domain_cases(), max_examples=60),
    ),
)
