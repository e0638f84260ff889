"""The graded exercise of chapter 13's variance-optimal baseline (ex17): its reference is the library's exact
``optimal_baseline`` on a one-step world, its starter's worked example holds, and it is registered after ex16.

Full marks for the reference solution, zero for the starter, and the wrong solutions ``value``,
``norm_not_squared`` and ``no_policy_weights`` (the same one-line edits, losing exactly the same checks, with the
mistake named on every check that finds it) are proven by tests/test_grading_solutions.py, which grades every
exercise's solution, starter and wrong solutions; this module graded the same five files again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reinforce_edu.gradient_variance import optimal_baseline as library_optimal_baseline
from reinforce_edu.grading.exercises import EXERCISES
from reinforce_edu.grading.exercises import ex17_optimal_baseline as ex17
from reinforce_edu.mdp import TabularMDP

ROOT = Path(__file__).resolve().parents[1]
SOLUTION = ROOT / "tests" / "solutions" / "ex17_optimal_baseline.py"
STARTER = ROOT / "exercises" / "ex17_optimal_baseline.py"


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
    assert SOLUTION.exists() and STARTER.exists()
    assert any(c.hidden for c in exercise.checks) and any(not c.hidden for c in exercise.checks)
