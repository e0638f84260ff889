"""The grader's inputs: seeded draws that replay and shrink, seeds from a secret, and the domain every task states.

Each check's generated cases come from a plain generator over a :class:`~reinforce_edu.grading.domains.Draw`
(no Hypothesis at grading time); the boundaries of each task are explicit cases, so reaching them is certain.
Here: the draws replay exactly, the shrinker finds the smallest failing case of a simple rule, the seeds are fixed
without a secret and unknowable with one, every case is built into the types its task documents, and the
reference solutions of tests/solutions score full marks on the whole domain with a secret (without one:
tests/test_grading_solutions.py).
"""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest
from mutation import InProcessBox, load

from reinforce_edu.grading.domains import Draw, case_seed, generate, replay, shrink
from reinforce_edu.grading.engine import CheckRunner, GradeSettings, run_checks
from reinforce_edu.grading.exercises import EXERCISES

SOLUTIONS = os.path.join(os.path.dirname(__file__), "solutions")
IDS = [exercise.id for exercise in EXERCISES]


def _lists(d):
    return {"values": [d.integer(0, 9) for _ in range(d.integer(0, 8))]}


def test_a_draw_replays_its_choices_and_any_list_replays_to_a_valid_case():
    (choices, case), = generate(_lists, seed=3, count=1)
    assert replay(_lists, choices) == (choices, case)
    used, short = replay(_lists, [])  # an empty list gives the simplest case: all zeros, the low ends
    assert short == {"values": []} and used == [0]
    used, clamped = replay(_lists, [99, 99, 99])  # indices past a range are clamped into it
    assert clamped["values"][:2] == [9, 9] and len(clamped["values"]) == 8
    assert Draw(replay=[2]).edge(5, 9) == 5 and Draw(replay=[1]).edge(5, 9) == 9


def test_the_shrinker_finds_the_smallest_case_of_a_simple_rule():
    """Fails when some value is >= 5: the smallest failing case is the list [5]."""
    calls = []

    def fails(case):
        calls.append(case)
        return any(v >= 5 for v in case["values"])

    start = next(choices for choices, case in generate(_lists, 1, 50) if fails(case) and len(case["values"]) > 4)
    _, smallest = shrink(_lists, start, fails, calls=200, seconds=10)
    assert smallest == {"values": [5]}, smallest
    _, cut = shrink(_lists, start, fails, calls=0, seconds=10)  # no budget: the case itself
    assert cut == replay(_lists, start)[1]


def test_seeds_are_fixed_without_a_secret_and_a_keyed_hash_with_one():
    assert case_seed("ex02", "discounted") == case_seed("ex02", "discounted") < 1_000_000
    assert case_seed("ex02", "discounted") != case_seed("ex02", "undiscounted")
    one, two = case_seed("ex02", "discounted", b"a" * 32), case_seed("ex02", "discounted", b"b" * 32)
    assert one != two and one == case_seed("ex02", "discounted", b"a" * 32)
    exercise = EXERCISES[1]
    check = exercise.check_named("discounted")
    practice = CheckRunner(exercise, check, None, GradeSettings()).generated()
    official = CheckRunner(exercise, check, None, GradeSettings(secret=b"s" * 32)).generated()
    assert practice == CheckRunner(exercise, check, None, GradeSettings()).generated()
    assert [case for _, case in practice] != [case for _, case in official]


@pytest.mark.parametrize("exercise", EXERCISES, ids=IDS)
def test_every_case_is_built_into_the_types_its_task_documents(exercise):
    """Arrays where the starter says numpy arrays (float64, or bool for ex12's mask), lists only where it allows them,
    every documented container reached by every check that draws an argument with several."""
    for check in exercise.checks:
        cases = list(check.examples) + [case for _, case in CheckRunner(exercise, check, None,
                                                                          GradeSettings()).generated()]
        seen = {p.name: set() for p in check.function.params}
        for case in cases:
            args, kwargs = check.function.build(case)
            values = dict(zip([p.name for p in check.function.params if not p.keyword], args)) | kwargs
            for p in check.function.params:
                value = values[p.name]
                if p.kind in ("array", "policy") and value is not None:
                    kind = "ndarray" if isinstance(value, np.ndarray) else type(value).__name__
                    assert kind in (p.containers if p.kind == "array" else ("ndarray",)), (check.name, p.name, kind)
                    if kind == "ndarray":
                        assert value.dtype == (bool if p.dtype == "bool" else np.float64), (check.name, p.name)
                    seen[p.name].add(kind)
        for p in check.function.params:
            if p.kind == "array" and len(p.containers) > 1 and check.generator is not None and \
                    not any("types" in c and p.name in c["types"] for c in check.examples) and \
                    check.name not in ("numpy_input", "list_input"):
                assert seen[p.name] == set(p.containers), (check.name, p.name, seen[p.name])


def _solution(exercise):
    path = glob.glob(os.path.join(SOLUTIONS, f"{exercise.id}_*.py"))[0]
    with open(path, encoding="utf-8") as handle:
        return load(handle.read(), exercise.function_names)


@pytest.mark.parametrize("exercise", EXERCISES, ids=IDS)
def test_the_reference_solution_scores_full_marks_on_the_whole_domain_under_a_secret(exercise):
    """Without a secret (the practice seeds) this is test_grading_solutions.py's
    test_reference_solution_scores_full_marks, which grades each solution with the same checks and settings in the
    forked practice child (not bubblewrap: the solutions are trusted), with the production 2 s call limit."""
    settings = GradeSettings(secret=bytes(range(32)))
    results = run_checks(exercise, InProcessBox(_solution(exercise), timeout=5.0), settings)
    assert {r.name: r.summary for r in results if not r.passed} == {}
