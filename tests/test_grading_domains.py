"""Every exercise declares the domain of each argument once (``DOMAIN``), and its checks reach all of it.

For each exercise, the cases its checks generate (every worked example plus a seeded sample of each check's
strategy, the same sampler the mutation benchmark uses) must show every declared type, element type, boundary
length (empty, length one, the largest), boundary value (gamma 0 and 1, horizon 0, ...), special input (logits
spread so far that exp(z - min z) overflows, equal rewards, ...) and world field.  The reference solutions of
tests/solutions must score full marks on all of it.
"""

from __future__ import annotations

import glob
import importlib
import os

import pytest

from reinforce_edu.grading.engine import GradeSettings, run_checks
from reinforce_edu.grading.exercises import EXERCISES
from reinforce_edu.grading.mutation import InProcessBox, domain_sample, load
from reinforce_edu.strategies import SPECIAL, Arg, observed, required

SOLUTIONS = os.path.join(os.path.dirname(__file__), "solutions")
IDS = [exercise.id for exercise in EXERCISES]


def _module(exercise):
    return importlib.import_module(f"reinforce_edu.grading.exercises.{exercise.filename[:-3]}")


@pytest.mark.parametrize("exercise", EXERCISES, ids=IDS)
def test_every_exercise_declares_a_domain_for_each_argument(exercise):
    domain = _module(exercise).DOMAIN
    assert domain and all(isinstance(arg, Arg) for arg in domain)
    for arg in domain:
        assert set(arg.special) <= set(SPECIAL), arg
        assert required(arg), f"{exercise.id}: the domain of {arg.name} declares nothing to reach"


@pytest.mark.parametrize("exercise", EXERCISES, ids=IDS)
def test_the_checks_reach_every_declared_boundary_and_type(exercise):
    sample = domain_sample(exercise, n=40)
    cases = [case for pairs in sample.values() for _, case in pairs]
    for arg in _module(exercise).DOMAIN:
        seen = set().union(*(observed(arg, case) for case in cases))
        missing = required(arg) - seen
        assert not missing, f"{exercise.id}: the checks never draw {sorted(missing)} for {arg.name}"


@pytest.mark.parametrize("exercise", EXERCISES, ids=IDS)
def test_the_reference_solution_scores_full_marks_on_the_whole_domain(exercise):
    path = glob.glob(os.path.join(SOLUTIONS, f"{exercise.id}_*.py"))[0]
    with open(path, encoding="utf-8") as handle:
        functions = load(handle.read(), exercise.function_names)
    results = run_checks(exercise, InProcessBox(functions, timeout=5.0), GradeSettings())
    failed = {r.name: r.summary for r in results if not r.passed}
    assert not failed


def test_observed_labels_name_types_lengths_boundaries_and_specials():
    logits = Arg("logits", types=("list", "ndarray"), elements=("int",), lengths=(1, 3), values=(-3, 3),
                 special=("overflow_spread",))
    assert observed(logits, {"logits": [0, 720], "types": {"logits": "list"}}) == {
        "type:list", "length:2", "element:int", "special:overflow_spread"}
    gamma = Arg("gamma", types=("float", "int"), boundaries=(0.0, 1.0))
    assert observed(gamma, {"gamma": 0}) == {"type:int", "value:0.0"}
    assert required(gamma) == {"type:float", "type:int", "value:0.0", "value:1.0"}
