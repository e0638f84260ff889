r"""``check(key, my_function)``: the grader's feedback inline in a notebook.

.. code-block:: python

    from reinforce_edu.grading import check

    def trajectory_probability(mdp, policy, trajectory):
        ...

    check("trajectory_probability", trajectory_probability)

prints the same table and feedback as ``reinforce-edu grade``.  The
function runs in a forked child process (see
:mod:`reinforce_edu.grading.sandbox`): the child inherits the function object
with everything it refers to (globals, helper functions, imports of earlier
cells), so nothing has to be pickled or re-imported, and the notebook's own
state is never touched by the student's code.  This needs ``os.fork``
(Linux, macOS, WSL).
"""

from __future__ import annotations

import types
from typing import Callable

from .engine import GradeSettings
from .exercises import EXERCISES
from .grader import grade_functions
from .report import Report
from .sandbox import Limits
from .spec import pick


def check(exercise: str, *functions: Callable | types.ModuleType, only: str | tuple[str, ...] | None = None,
          seed: int | None = None, timeout: float = 2.0, show_hidden: bool = False, quiet: bool = False,
          **named: Callable) -> Report:
    """Grade functions of one exercise and print the feedback.

    Parameters
    ----------
    exercise : str
        The exercise: its key or id (``"trajectory_probability"``, ``"ex03"``,
        ``"3"``) or the name of one of its functions (``"v_from_q"``: then only
        that function's checks run).
    *functions : callable or module
        The functions, in the order the exercise lists them (for ex06:
        ``q_from_v, v_from_q``); or one imported module that defines them
        (``import ex03_trajectory_probability as mine; check("ex03", mine)``).
    only : str or tuple of str, optional
        Run only these checks (the replay hint in a failure gives it with its ``seed``).
    seed : int, optional
        Seed of the checks that run.
    timeout : float
        Seconds one call may take.
    show_hidden : bool
        Show hidden checks in full.
    quiet : bool
        Return the report without printing it.
    **named : callable
        Functions by name (``check("q_and_v", v_from_q=my_v)``).

    Returns
    -------
    Report
        ``report.score``, ``report.max_score``, ``report.passed``, ``report.results``.
    """
    ex = pick(EXERCISES, exercise)
    mapping: dict[str, Callable] = {}
    if len(functions) == 1 and isinstance(functions[0], types.ModuleType):
        module = functions[0]
        mapping = {name: getattr(module, name) for name in ex.function_names if hasattr(module, name)}
    else:
        names = [exercise] if exercise in ex.function_names and len(functions) == 1 else list(ex.function_names)
        if len(functions) > len(names):
            raise TypeError(f"exercise {ex.id} asks for {len(ex.function_names)} function(s) {ex.function_names}, "
                            f"got {len(functions)}")
        mapping = dict(zip(names, functions))
    unknown = set(named) - set(ex.function_names)
    if unknown:
        raise TypeError(f"exercise {ex.id} has no function(s) {sorted(unknown)}; its functions are {ex.function_names}")
    mapping.update(named)
    if not mapping:
        raise TypeError(f"pass the function(s) to grade: check({exercise!r}, {', '.join(ex.function_names)})")
    for name, function in mapping.items():
        if not callable(function):
            raise TypeError(f"{name} must be a function, got {type(function).__name__}")
    selected = (only,) if isinstance(only, str) else tuple(only) if only else None
    if selected is None and set(mapping) != set(ex.function_names):
        selected = tuple(c.name for c in ex.checks if c.function.name in mapping)
    settings = GradeSettings(limits=Limits(timeout=timeout), only=selected, seed=seed, show_hidden=show_hidden)
    shown = ", ".join(mapping)
    report = grade_functions(ex, mapping, settings, source=f"{shown} (from this notebook)")
    args = ", ".join(f"{name}={getattr(f, '__name__', name)}" for name, f in mapping.items())
    report.replay = f"check({exercise!r}, {args}, only={{check!r}}, seed={{seed}})"
    if not quiet:
        print(report.text(show_hidden=show_hidden))
    return report
