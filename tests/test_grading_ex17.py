"""The graded exercise of chapter 13's variance-optimal baseline (ex17).

Full marks for the reference solution, zero for the starter, and plausible wrong solutions (the reference
solution with one line changed; each edit is asserted to apply) that lose the points of the checks that catch
them, with the right mistake named.  The reference is the library's exact ``optimal_baseline`` on a one-step world.
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path

import numpy as np
import pytest

from reinforce_edu.gradient_variance import optimal_baseline as library_optimal_baseline
from reinforce_edu.grading import grade_file
from reinforce_edu.grading.exercises import EXERCISES
from reinforce_edu.grading.exercises import ex17_optimal_baseline as ex17
from reinforce_edu.mdp import TabularMDP

ROOT = Path(__file__).resolve().parents[1]
SOLUTION = ROOT / "tests" / "solutions" / "ex17_optimal_baseline.py"
STARTER = ROOT / "exercises" / "ex17_optimal_baseline.py"

#: (label, edits, checks that must fail, mistake named on the first of them).
WRONG = [
    ("value", [("weight = probs[a] * (score @ score)", "weight = probs[a]")],
     {"worked_example", "random_bandits", "two_actions", "list_input", "domain", "contract"},
     ("worked_example", "value")),
    ("norm_not_squared", [("weight = probs[a] * (score @ score)", "weight = probs[a] * np.sqrt(score @ score)")],
     {"worked_example", "random_bandits", "two_actions", "list_input", "domain", "contract"},
     ("worked_example", "norm_not_squared")),
    ("no_policy_weights", [("weight = probs[a] * (score @ score)", "weight = score @ score")],
     {"worked_example", "random_bandits", "two_actions", "list_input", "domain", "contract"},
     ("worked_example", "no_policy_weights")),
]


def _wrong_source(edits) -> str:
    source = SOLUTION.read_text()
    for old, new in edits:
        assert old in source, f"the edit no longer applies: {old!r}"
        source = source.replace(old, new)
    return source


def _summary(path):
    report = grade_file(path, "ex17", trusted=True)  # the project's own files: forked, even as root
    return {"score": report.score, "max_score": report.max_score, "text": report.text(show_hidden=True),
            "checks": {r.name: {"passed": r.passed, "reason": r.reason, "mistake": r.mistake} for r in report.results}}


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("wrong17")
    jobs = {"solution": str(SOLUTION), "starter": str(STARTER)}
    for label, edits, *_ in WRONG:
        path = folder / f"ex17_optimal_baseline__{label}.py"
        path.write_text(_wrong_source(edits))
        jobs[label] = str(path)
    keys = list(jobs)
    with multiprocessing.get_context("fork").Pool(2) as pool:
        results = pool.map(_summary, [jobs[k] for k in keys], chunksize=1)
    return dict(zip(keys, results))


def _bandit_mdp(rewards):
    n = len(rewards)
    transitions = np.zeros((2, n, 2))
    transitions[:, :, 0] = 1.0
    table = np.zeros((2, n, 2))
    table[1, :, 0] = rewards
    return TabularMDP(transitions, table, 1.0, [0.0, 1.0], [True, False])


@pytest.mark.parametrize("logits, rewards", [([0.0, 1.0], [1.0, 0.0]), ([0.0, 1.0, -0.5], [1.0, 0.0, 3.0]),
                                             ([2.0, -1.0, 0.5, 0.0], [-3.0, 5.0, 0.0, 1.0])])
def test_the_reference_is_the_library_exact_optimum_on_a_one_step_world(logits, rewards):
    table = np.zeros((2, len(logits)))
    table[1] = logits
    exact = library_optimal_baseline(_bandit_mdp(rewards), table, 1)[1]
    assert ex17.OPTIMAL_BASELINE.reference(logits, rewards) == pytest.approx(exact, rel=1e-12)


def test_the_worked_example_of_the_starter():
    probs = np.exp([0.0, 1.0]) / np.exp([0.0, 1.0]).sum()
    assert ex17.optimal_baseline([0.0, 1.0], [1.0, 0.0]) == pytest.approx(probs[1])  # pi_1 r_0 + pi_0 r_1
    assert ex17.baseline_value([0.0, 1.0], [1.0, 0.0]) == pytest.approx(probs[0])


def test_the_exercise_is_registered_after_the_sixteen():
    assert [e.id for e in EXERCISES][16] == "ex17"
    exercise = EXERCISES[16]
    assert exercise.key == "optimal_baseline" and exercise.filename == "ex17_optimal_baseline.py"
    assert any(c.hidden for c in exercise.checks) and any(not c.hidden for c in exercise.checks)


def test_reference_solution_scores_full_marks_and_the_starter_zero(graded):
    solution, starter = graded["solution"], graded["starter"]
    assert solution["score"] == solution["max_score"] == EXERCISES[16].max_points, solution["text"]
    assert starter["score"] == 0
    assert {c["reason"] for c in starter["checks"].values()} == {"not_implemented"}


@pytest.mark.parametrize("label, edits, should_fail, named", WRONG, ids=[w[0] for w in WRONG])
def test_wrong_solution_loses_the_points_of_the_checks_that_catch_it(graded, label, edits, should_fail, named):
    result = graded[label]
    failed = {name for name, c in result["checks"].items() if not c["passed"]}
    assert failed == should_fail, result["text"]
    assert result["score"] < result["max_score"]
    check, mistake = named
    assert result["checks"][check]["mistake"] == mistake, result["text"]
