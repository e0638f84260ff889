r"""Graded exercises: checks with points, shrunk counterexamples, a sandbox, and course reports.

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
``spec``           an exercise as data: functions, parameters, checks, mistakes
``domains``        the inputs: seeded draws that replay and shrink, seeds from a secret
``outputs``        reading a student's result as plain numbers, its documented type
``cases``          the Python code that rebuilds a check's input
``exercises/``     the twenty exercises, one module each: specs, references,
                   known mistakes and checks
``engine``         running checks, shrinking, recognising mistakes
``confinement``    the child's hard limits, student account and seccomp
``guard``          the library's own implementations out of the child's reach
``wire``           the child's JSON lines: values, types, errors as plain data
``child``          the student's process: its submission loaded, calls served
``sandbox``        the grader's side of it: fork or sandbox, deadlines, kill
``official``       how it is contained: bubblewrap, the student account, the sweep,
                   the secret
``flags``          the library's own implementations, the static scan
``files``          the student's files: the one discovery rule, private copies
``grader``         grading files, folders, function objects (``check(key, function)``
                   in a notebook)
``batch``          a class at once: a fresh grader per student, CSVs and feedback
``report``         the text table, Gradescope's results.json, CSV, safe text
``gradescope``     the autograder zip and its run
``cli``            the ``grade`` command
=================  ==========================================================

The inputs come from the exercises' own seeded generators (:mod:`~reinforce_edu.grading.domains`; no
Hypothesis at grading time).  Reference solutions are *not* in this package:
they live in ``tests/solutions/`` (not installed with the package); see
``exercises/README.md`` for how a teacher keeps them private.
"""

from .batch import grade_class
from .engine import CheckResult, GradeSettings
from .exercises import EXERCISES, get
from .grader import check, exercise_for_file, grade_file, grade_functions, grade_paths
from .report import Report, gradescope_results
from .sandbox import Limits
from .spec import Check, Exercise, FunctionSpec, Mistake


def get_exercise(name: str) -> Exercise:
    """The exercise called ``name`` (id ``"ex03"``, key, file name or one of its function names)."""
    return get(name)


__all__ = [
    "EXERCISES", "Check", "CheckResult", "Exercise", "FunctionSpec", "GradeSettings", "Limits", "Mistake", "Report",
    "check", "exercise_for_file", "get_exercise", "grade_class", "grade_file", "grade_functions", "grade_paths",
    "gradescope_results",
]
