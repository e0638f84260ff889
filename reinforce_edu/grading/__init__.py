r"""Graded exercises: checks with points, Hypothesis counterexamples, a sandbox, and course reports.

``exercises/`` at the repository root holds the starter files; this package
grades them:

.. code-block:: text

    reinforce-edu grade exercises/ex03_trajectory_probability.py
    python -m reinforce_edu.grading exercises/ --json results.json

and, in a notebook,

.. code-block:: python

    from reinforce_edu.grading import check
    check("trajectory_probability", my_function)

=================  ==========================================================
module             idea
=================  ==========================================================
``spec``           an exercise as data: functions, checks, points, mistakes
``outputs``        reading a student's result as plain numbers, comparing it
``cases``          the Python code that rebuilds a check's input
``exercises/``     the fourteen exercises, one module each: specs, references,
                   known mistakes and checks
``sandbox``        the student's process: fork, limits, a private pipe
``engine``         running checks, shrinking, recognising mistakes
``grader``         grading files, folders, function objects (``check(key, function)``
                   in a notebook) and one folder per student (instructor mode)
``report``         the text table, Gradescope's results.json, CSV
``cli``            the ``grade`` command
=================  ==========================================================

The inputs come from the Hypothesis strategies of :mod:`reinforce_edu.strategies`
(shared with the test suite).  Reference solutions are *not* in this package:
they live in ``tests/solutions/`` (not installed with the package); see
``exercises/README.md`` for how a teacher keeps them private.
"""

from ..extras import require

try:
    import hypothesis  # noqa: F401 (only its presence is checked here)
except ModuleNotFoundError:  # the grading extra: the grader runs Hypothesis
    require("hypothesis", "grading")

from .engine import CheckResult, GradeSettings
from .exercises import EXERCISES
from .grader import check, exercise_for_file, grade_class, grade_file, grade_functions, grade_paths
from .report import Report, gradescope_results
from .sandbox import Limits
from .spec import Check, Exercise, FunctionSpec, Mistake, pick


def get_exercise(name: str) -> Exercise:
    """The exercise called ``name`` (id ``"ex03"``, key, file name or one of its function names)."""
    return pick(EXERCISES, name)


__all__ = [
    "EXERCISES", "Check", "CheckResult", "Exercise", "FunctionSpec", "GradeSettings", "Limits", "Mistake", "Report",
    "check", "exercise_for_file", "get_exercise", "grade_class", "grade_file", "grade_functions", "grade_paths",
    "gradescope_results",
]
