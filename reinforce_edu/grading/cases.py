r"""The Python code that rebuilds a check's input, so a student can replay it.

A *case* is a dict of lists, numbers and strings (the world and policy specs of
:mod:`reinforce_edu.grading.domains`, which also builds them).  Keeping inputs as plain data has three uses:
shrinking works on readable values, the report prints them as code a student can paste into a notebook to
replay the failure (this module), and a case can be stored in a JSON report or passed back with ``--case``.
Long runs of one value print as ``[-1.0] * 1499 + [5.0]``, so a long episode stays one short line.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: A run of at least this many equal items prints as ``[x] * n``.
RUN = 5


def lit(value: Any) -> str:
    """A Python literal for plain data: ints stay ints, floats use their shortest repr, long runs are multiplied."""
    if isinstance(value, tuple):
        inner = ", ".join(lit(v) for v in value)
        return f"({inner}{',' if len(value) == 1 else ''})"
    if isinstance(value, list):
        return _list(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{lit(k)}: {lit(v)}" for k, v in value.items()) + "}"
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return repr(value)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    number = float(value)
    return "float('inf')" if number == float("inf") else "-float('inf')" if number == -float("inf") else repr(number)


def _list(values: list) -> str:
    parts, loose, i = [], [], 0
    while i < len(values):
        j = i
        while j < len(values) and type(values[j]) is type(values[i]) and values[j] == values[i]:
            j += 1
        if j - i >= RUN and not isinstance(values[i], (list, dict)):
            if loose:
                parts.append("[" + ", ".join(loose) + "]")
                loose = []
            parts.append(f"[{lit(values[i])}] * {j - i}")
            i = j
        else:
            loose.append(lit(values[i]))
            i += 1
    if loose or not parts:
        parts.append("[" + ", ".join(loose) + "]")
    return " + ".join(parts)


def world_code(spec: dict, name: str = "mdp") -> list[str]:
    """Python lines that build the same MDP into the variable ``name``."""
    kind = spec["kind"]
    if kind == "figure1":
        options = [f"slip={lit(spec.get('slip', 0.0))}", f"gamma={lit(spec.get('gamma', 1.0))}"]
        if spec.get("slip_rule", "perpendicular") != "perpendicular":
            options.append(f"slip_rule={spec['slip_rule']!r}")
        return [f"{name} = figure1_world({', '.join(options)}).to_mdp()"]
    if kind == "grid":
        options = []
        if spec.get("step_cost", -1.0) != -1.0:
            options.append(f"step_cost={lit(spec['step_cost'])}")
        if spec.get("slip", 0.0):
            options.append(f"slip={lit(spec['slip'])}")
        if spec.get("slip_rule", "perpendicular") != "perpendicular":
            options.append(f"slip_rule={spec['slip_rule']!r}")
        options.append(f"gamma={lit(spec.get('gamma', 1.0))}")
        layout = lit(tuple(spec["layout"]))
        return [f"{name} = GridWorld({layout}, {lit(spec['terminal_rewards'])}, {', '.join(options)}).to_mdp()"]
    return [
        f"transitions = np.array({lit(spec['transitions'])}, dtype=float)",
        "transitions /= transitions.sum(axis=2, keepdims=True)",
        f"initial = np.array({lit(spec['initial'])}, dtype=float)",
        "initial /= initial.sum()",
        f"{name} = TabularMDP(transitions, np.array({lit(spec['rewards'])}, dtype=float), gamma={lit(spec['gamma'])}, "
        f"initial=initial, terminal={lit(spec['terminal'])})",
    ]


def world_imports(spec: dict) -> set[str]:
    return {"figure1": {"figure1_world"}, "grid": {"GridWorld"}, "tabular": {"TabularMDP"}}[spec["kind"]]


def policy_code(weights: list[list[float]], name: str = "policy") -> list[str]:
    return [f"{name} = np.array({lit(weights)}, dtype=float)", f"{name} /= {name}.sum(axis=1, keepdims=True)"]


def preamble(names: set[str], numpy: bool = True) -> list[str]:
    """The import lines a replay snippet needs."""
    lines = ["import numpy as np"] if numpy else []
    if names:
        lines.append(f"from reinforce_edu import {', '.join(sorted(names))}")
    return lines
