r"""The twenty graded exercises, one module per exercise.

``exNN_<slug>.py`` holds everything the grader knows about the starter file
``exercises/exNN_<slug>.py``: its :class:`~reinforce_edu.grading.spec.FunctionSpec`\ s,
the reference answer (the library's own function where it has the same
signature, a plain loop otherwise; the tests check each against the library or
torch autograd), the catalogue of *mistakes* (each wrong variant computes what a
submission with that one mistake returns, so the grader can say "your numbers
are exactly what you get when you use :math:`r_t` instead of :math:`G_t`") and
the checks.  What two or more exercises share is in ``_common``.

Each check tests one rule, so that a failed check points at one mistake: the
"discounted" check of an exercise is the only one (besides hidden ones) whose
inputs have :math:`\gamma < 1`, the "slippery" check the only one with slip,
and so on.  Checks marked ``hidden=True`` are counted but their names, inputs
and hints are not shown to students.  All of this runs only in the grader's
own process.
"""

from __future__ import annotations

import importlib
from typing import Iterator, Sequence

from ..spec import Exercise, pick

#: The exercise modules, in order; a module's name is its starter's file name (``exercises/<module>.py``).
MODULES: tuple[str, ...] = (
    "ex01_grid_step", "ex02_returns", "ex03_trajectory_probability", "ex04_bellman_backup", "ex05_value_iteration",
    "ex06_q_and_v", "ex07_softmax_policy", "ex08_single_trajectory_objective", "ex09_exact_objective",
    "ex10_monte_carlo", "ex11_log_softmax_gradient", "ex12_reinforce_loss", "ex13_rloo_baseline",
    "ex14_grpo_advantage", "ex15_dr_grpo_loss", "ex16_k3_kl", "ex17_optimal_baseline", "ex18_trl_token_loss",
    "ex19_k3_with_ratio", "ex20_clipped_group_update",
)


def load(module: str) -> Exercise:
    """The exercise of one module (``"ex02_returns"``), imported on first use: grading one file imports only its
    exercise's module, and so only the part of the library that exercise needs (no MDP, no scipy, for ex07)."""
    if module not in MODULES:
        raise ValueError(f"unknown exercise module {module!r}; valid modules are {', '.join(MODULES)}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), f"EX{module[2:4]}")


def get(name) -> Exercise:
    """The exercise ``name`` names, as :func:`~reinforce_edu.grading.spec.pick` finds it; an id (``"ex03"``), a
    number or a module name loads that exercise only, anything else (a key, a slug, a function name) all of them."""
    text = str(name).strip().removesuffix(".py")
    for module in MODULES:
        if text in (module, module[:4]) or (text.isdigit() and int(text) == int(module[2:4])):
            return load(module)
    return pick(EXERCISES, name)


class _Exercises(Sequence):
    """Every exercise, in order: a sequence that imports the exercise modules when it is first read."""

    _loaded: tuple[Exercise, ...] | None = None

    def _all(self) -> tuple[Exercise, ...]:
        if self._loaded is None:
            self._loaded = tuple(load(module) for module in MODULES)
        return self._loaded

    def __len__(self) -> int:
        return len(MODULES)

    def __getitem__(self, index):
        return self._all()[index]

    def __iter__(self) -> Iterator[Exercise]:
        return iter(self._all())

    def __repr__(self) -> str:
        return f"EXERCISES({', '.join(MODULES)})"


#: Every exercise, in order (the modules are imported on first use: :func:`get` and :func:`load` take one).
EXERCISES: Sequence[Exercise] = _Exercises()

__all__ = ["EXERCISES", "MODULES", "get", "load"]
