"""Mutation testing of the grader, a fixed small seeded subset (the full run is benchmarks/bench_mutation.py).

The AST mutator (tests/mutation.py, a development tool beside the tests) makes every single-point change of a
reference solution in tests/solutions; a mutant that agrees with the reference on a seeded sample of the domain
(numbers and documented types) is equivalent and dropped; every other mutant must lose points under the grader's
checks.
"""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest
from mutation import InProcessBox, load, mutants, score_exercise

from reinforce_edu.grading.exercises import EXERCISES

SOLUTIONS = os.path.join(os.path.dirname(__file__), "solutions")
#: Mutants per exercise in the fast subset, the subset's seed, and its equivalence sample per check.
SUBSET, SEED, SAMPLE = 2, 12, 50
#: The subset's call limit (s): the grader's 2 s (and the benchmark's) is kept for slow but finishing code; in this
#: subset the slowest call that finishes takes 3 ms (measured on every call of the 40 mutants), and the only calls
#: that reach any limit are the two ex05 mutants that never finish (each waited it out twice: 8 s at 2 s).
CALL_LIMIT = 0.5


def _source(exercise):
    with open(glob.glob(os.path.join(SOLUTIONS, f"{exercise.id}_*.py"))[0], encoding="utf-8") as handle:
        return handle.read()


def test_the_mutator_makes_every_kind_of_mutant():
    kinds = {m.kind for exercise in EXERCISES for m in mutants(_source(exercise))}
    assert kinds == {"constant", "operator", "dropped_term", "index", "axis", "dtype"}


def test_mutants_are_distinct_single_point_changes_that_still_parse():
    source = "def f(x, gamma):\n    return x[0] + gamma * x[1]\n"
    found = mutants(source)
    texts = [m.source for m in found]
    assert len(set(texts)) == len(texts) and source not in texts
    descriptions = {m.description for m in found}
    assert {"Add -> Sub", "Mult -> Div", "0 -> 1", "x[0] + gamma * x[1] -> x[0]"} <= descriptions
    f = load(texts[0], ("f",))["f"]
    assert callable(f)


def test_the_in_process_box_copies_arguments_and_times_out():
    def spin(x):
        x.append(1)
        while True:
            pass

    box = InProcessBox({"spin": spin, "ok": lambda x: np.asarray(x) * 2}, timeout=0.2)
    data = [1.0]
    assert box.call("spin", (data,), {}).status == "timeout" and data == [1.0]
    result = box.call("ok", ([1.0, 2.0],), {})
    assert result.status == "ok" and result.value == [2.0, 4.0]


@pytest.mark.parametrize("exercise", EXERCISES, ids=[e.id for e in EXERCISES])
def test_a_seeded_subset_of_mutants_is_equivalent_or_loses_points(exercise):
    score = score_exercise(exercise, _source(exercise), subset=SUBSET, seed=SEED, n=SAMPLE, timeout=CALL_LIMIT)
    assert len(score.results) == SUBSET
    survivors = [f"line {r.mutant.line}: {r.mutant.description}" for r in score.results if r.status == "survived"]
    assert not survivors, f"{exercise.id}: the grader gave full marks to {survivors}"
