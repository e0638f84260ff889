r"""Inputs of the checks as plain data, and the Python code that rebuilds them.

A *case* is a dict of lists, numbers and strings.  Keeping inputs as plain data
has three uses: Hypothesis shrinks them to small readable values, the report
prints them as code a student can paste into a notebook to replay the failure,
and a case can be stored in a JSON report.

Worlds come in three plain forms:

``{"kind": "grid", "layout": [...], "terminal_rewards": {...}, "step_cost": -1, "slip": 0.2, "gamma": 1}``
    a :class:`~reinforce_edu.gridworld.GridWorld` (layout top row first);
``{"kind": "figure1", "slip": 0, "slip_rule": "perpendicular", "gamma": 1}``
    the notes' Figure 1 world;
``{"kind": "tabular", "transitions": weights (S, A, S), "rewards": (S, A, S), "initial": weights (S,), "terminal": [...], "gamma": g}``
    a :class:`~reinforce_edu.mdp.TabularMDP` whose probabilities are the
    integer weights divided by their row sums.

Policies are integer weights per state, ``policy[s, a] = weights[s][a] / sum(weights[s])``.
"""

from __future__ import annotations

import json
from functools import lru_cache
from typing import Any

import numpy as np

from ..gridworld import GridWorld, figure1_world
from ..mdp import TabularMDP


def lit(value: Any) -> str:
    """A Python literal for plain data: ints stay ints, floats use their shortest repr."""
    if isinstance(value, (list, tuple)):
        inner = ", ".join(lit(v) for v in value)
        if isinstance(value, tuple):
            return f"({inner}{',' if len(value) == 1 else ''})"
        return f"[{inner}]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{lit(k)}: {lit(v)}" for k, v in value.items()) + "}"
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return repr(value)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return repr(float(value))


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
    kind = spec["kind"]
    return {"figure1": {"figure1_world"}, "grid": {"GridWorld"}, "tabular": {"TabularMDP"}}[kind]


def policy_from_weights(weights: list[list[float]]) -> np.ndarray:
    """``policy[s, a] = weights[s][a] / sum(weights[s])``; shape (S, A)."""
    policy = np.array(weights, dtype=float)
    return policy / policy.sum(axis=1, keepdims=True)


def policy_code(weights: list[list[float]], name: str = "policy") -> list[str]:
    return [f"{name} = np.array({lit(weights)}, dtype=float)", f"{name} /= {name}.sum(axis=1, keepdims=True)"]


def preamble(names: set[str], numpy: bool = True) -> list[str]:
    """The import lines a replay snippet needs."""
    lines = ["import numpy as np"] if numpy else []
    if names:
        lines.append(f"from reinforce_edu import {', '.join(sorted(names))}")
    return lines
