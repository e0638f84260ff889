"""The two graded exercises of chapter 15's GRPO sections (ex15 Dr. GRPO's loss, ex16 the k3 estimator).

Their references are the library's functions, and three plausible wrong solutions (the reference solution with
one line changed; each edit is asserted to apply) that tests/test_grading_solutions.py does not hold lose exactly
the points of the checks that should catch them, with the right mistake named; the gradings run two at a time in
a module-scoped fixture.  Full marks for the reference solutions, zero for the starters, and the wrong solutions
array_width, std_normalised, ignores_mask (ex15), reversed_ratio and k1 (ex16), with the same edits losing the
same checks, are proven by tests/test_grading_solutions.py, which grades every exercise's files; this module
graded those nine files again.
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path

import numpy as np
import pytest

from reinforce_edu.grading import grade_file
from reinforce_edu.grading.exercises import EXERCISES
from reinforce_edu.grading.exercises import ex15_dr_grpo_loss as ex15
from reinforce_edu.grading.exercises import ex16_k3_kl as ex16
from reinforce_edu.group_estimators import dr_grpo_loss
from reinforce_edu.ppo_clip import k3_kl_estimate

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "tests" / "solutions"
STARTERS = ROOT / "exercises"
BY_ID = {exercise.id: exercise for exercise in EXERCISES}

#: (file, label, edits, checks that must fail, mistake named on the first of them).
WRONG = [
    ("ex15_dr_grpo_loss.py", "per_answer_length",
     [("(log_probs * mask).sum(axis=1)", "(log_probs * mask).sum(axis=1) / mask.sum(axis=1)"),
      ("(len(rewards) * max_length)", "len(rewards)")],
     {"worked_example", "padding", "longer_limit", "list_input", "domain", "contract"},
     ("padding", "per_answer_length")),
    ("ex15_dr_grpo_loss.py", "token_mean", [("(len(rewards) * max_length)", "mask.sum()")],
     {"worked_example", "padding", "longer_limit", "list_input", "domain", "contract"}, ("padding", "token_mean")),
    ("ex16_k3_kl.py", "no_minus_one", [("return np.expm1(x) - x", "return np.exp(x) - x")],
     {"worked_example", "estimates", "same_model", "far_apart", "list_input", "domain", "contract"},
     ("same_model", "no_minus_one")),
]


def _wrong_source(filename, edits) -> str:
    source = (SOLUTIONS / filename).read_text()
    for old, new in edits:
        assert old in source, f"the edit for {filename} no longer applies: {old!r}"
        source = source.replace(old, new)
    return source


def _summary(job):
    path, exercise_id = job
    report = grade_file(path, exercise_id, trusted=True)  # the project's own files: forked, even as root
    return {"score": report.score, "max_score": report.max_score, "text": report.text(show_hidden=True),
            "checks": {r.name: {"passed": r.passed, "reason": r.reason, "mistake": r.mistake, "score": r.score,
                                "points": r.points} for r in report.results}}


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("wrong")
    jobs = {}
    for filename, label, edits, *_ in WRONG:
        path = folder / f"{filename[:-3]}__{label}.py"
        path.write_text(_wrong_source(filename, edits))
        jobs[("wrong", label)] = (str(path), filename[:4])
    keys = list(jobs)
    with multiprocessing.get_context("fork").Pool(2) as pool:
        results = pool.map(_summary, [jobs[k] for k in keys], chunksize=1)
    return dict(zip(keys, results))


def test_the_two_exercises_are_registered_after_the_fourteen():
    assert [e.id for e in EXERCISES][14:16] == ["ex15", "ex16"]
    assert BY_ID["ex15"].key == "dr_grpo_loss" and BY_ID["ex16"].key == "k3_kl"
    for exercise in (BY_ID["ex15"], BY_ID["ex16"]):
        assert (STARTERS / exercise.filename).exists() and (SOLUTIONS / exercise.filename).exists()
        assert any(c.hidden for c in exercise.checks) and any(not c.hidden for c in exercise.checks)


def test_references_are_the_library_functions():
    rewards, log_probs = np.array([1.0, 0.0, 0.5]), np.array([[-0.5, -1.0], [-0.25, -9.0], [-2.0, -0.5]])
    mask = np.array([[1.0, 1.0], [1.0, 0.0], [1.0, 1.0]])
    assert ex15.DR_GRPO_LOSS.reference(rewards, log_probs, mask, 3) == dr_grpo_loss(rewards, log_probs, mask, 3)
    np.testing.assert_array_equal(ex16.K3.reference([-0.5, -2.0], [-1.0, -0.1]), k3_kl_estimate([-0.5, -2.0],
                                                                                               [-1.0, -0.1]))
    # The worked example of ex15's starter: -0.125.
    assert ex15.dr_grpo_loss([1.0, 0.0], [[-0.5, -9.0], [-1.0, -0.5]], [[1, 0], [1, 1]], 2) == pytest.approx(-0.125)
    assert ex16.k3_kl([np.log(0.5)], [np.log(0.25)])[0] == pytest.approx(0.5 + np.log(2) - 1)


@pytest.mark.parametrize("filename, label, edits, should_fail, named", WRONG, ids=[w[1] for w in WRONG])
def test_wrong_solution_loses_exactly_the_points_of_the_checks_that_catch_it(graded, filename, label, edits,
                                                                             should_fail, named):
    result = graded[("wrong", label)]
    failed = {name for name, c in result["checks"].items() if not c["passed"]}
    assert failed == should_fail, result["text"]
    lost = sum(c["points"] for name, c in result["checks"].items() if name in should_fail)
    assert result["score"] == result["max_score"] - lost
    check, mistake = named
    assert result["checks"][check]["mistake"] == mistake, result["text"]
