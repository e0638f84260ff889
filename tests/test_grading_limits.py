"""The sandbox's limits refuse values that cannot be set, whoever builds them (a notebook, ``grade``, ``gradescope``,
a bundle's settings), and both commands name the flag; a check stops when its time budget runs out."""

from __future__ import annotations

import re
import time

import pytest

from reinforce_edu.cli import main
from reinforce_edu.grading import GradeSettings, grade_functions
from reinforce_edu.grading.sandbox import Limits


@pytest.mark.parametrize("field, value", [
    ("timeout", 0), ("timeout", -1.0), ("timeout", float("nan")), ("timeout", float("inf")), ("timeout", "2"),
    ("timeout", True), ("import_timeout", 0.0), ("memory_mb", 15), ("memory_mb", 256.0), ("file_mb", 0),
    ("cpu_seconds", -5), ("processes", 0), ("open_files", 3), ("max_restarts", 0), ("max_restarts", False),
    # finite, but past what select() and setrlimit() take (1e10 s overflowed select and cost an honest student the
    # check; 2**70 processes became no process limit at all)
    ("timeout", 1e10), ("import_timeout", 86_401), ("memory_mb", 2**60), ("file_mb", 2**50),
    ("cpu_seconds", 2**70), ("processes", 2**70), ("open_files", 10**6), ("max_restarts", 10**4),
])
def test_a_limit_that_cannot_be_set_is_refused_with_its_name_and_value(field, value):
    with pytest.raises(ValueError, match=rf"Limits\.{field} must be .*got {re.escape(repr(value))}$"):
        Limits(**{field: value})


@pytest.mark.parametrize("field", ["check_budget", "shrink_budget"])
@pytest.mark.parametrize("value", [0, -1.0, float("nan"), float("inf"), 1e10, "20", True])
def test_a_budget_that_is_not_a_positive_number_of_seconds_is_refused(field, value):
    # -1 failed every check of an honest student as "too slow"; nan and inf waited for ever on a stopped grader
    with pytest.raises(ValueError, match=rf"GradeSettings\.{field} must be .*got {re.escape(repr(value))}$"):
        GradeSettings(**{field: value})


def test_the_defaults_and_the_smallest_limits_are_accepted():
    assert Limits().timeout == 2.0
    Limits(timeout=1e-3, import_timeout=1e-3, memory_mb=16, file_mb=1, cpu_seconds=1, processes=1, open_files=16,
           max_restarts=1)
    Limits(timeout=86_400, import_timeout=86_400, memory_mb=2**20, file_mb=2**20, cpu_seconds=86_400,
           processes=4096, open_files=65_536, max_restarts=1000)


@pytest.mark.parametrize("command", [["gradescope", "ex02", "--out", "unused.zip"],
                                     ["grade", "exercises/ex02_returns.py"]])
@pytest.mark.parametrize("flags, message", [
    (["--timeout", "-1"], "--timeout must be a positive number of seconds (at most 86,400), got -1.0"),
    (["--timeout", "inf"], "--timeout must be a positive number of seconds (at most 86,400), got inf"),
    (["--timeout", "1e308"], "--timeout must be a positive number of seconds (at most 86,400), got 1e+308"),
    (["--memory-mb", "3"], "--memory-mb must be at least 16 (and at most 1,048,576), got 3"),
    (["--memory-mb", str(2**60)], f"--memory-mb must be at least 16 (and at most 1,048,576), got {2**60}"),
])
def test_both_commands_refuse_a_bad_limit_before_grading_or_writing_anything(command, flags, message, capsys,
                                                                              tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([*command, *flags]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # no zip, no secret, no report


def _slow_returns(rewards, gamma):
    """Right, but 0.15 s a call on an episode of a thousand steps or more (the first three of the domain check's
    four explicit inputs): within the call's timeout, not within a check budget of 0.3 s."""
    if len(rewards) >= 1000:
        time.sleep(0.15)
    out, running = [], 0.0
    for r in reversed(list(rewards)):
        running = float(r) + gamma * running
        out.insert(0, running)
    return out


def _slow_forgetting_gamma(rewards, gamma):
    """Forgets gamma (wrong on the explicit discounted inputs), and slow."""
    return _slow_returns(rewards, 1.0)


def test_a_check_whose_time_budget_runs_out_stops_and_says_so():
    settings = GradeSettings(limits=Limits(timeout=5.0), check_budget=0.3, only=("domain",))
    (result,) = grade_functions("ex02", {"discounted_returns": _slow_returns}, settings).results
    assert (result.name, result.score, result.reason) == ("domain", 0, "timeout")
    assert result.summary.startswith("the check's time budget of 0.3 s ran out after")
    assert result.examples_run <= 3  # of the check's 4 explicit and 30 generated inputs


def test_a_failure_found_before_the_budget_runs_out_is_the_one_reported():
    """Out of time within the check's first 3 explicit inputs (the slow ones), the first failure (the first input) is
    reported as it is; with time, the smallest failure among all of them (here the last explicit input)."""
    results = {}
    for budget in (0.3, 20.0):
        settings = GradeSettings(limits=Limits(timeout=5.0), check_budget=budget, only=("domain",))
        (results[budget],) = grade_functions("ex02", {"discounted_returns": _slow_forgetting_gamma}, settings).results
    for result in results.values():
        assert (result.score, result.mistake) == (0, "forgotten_gamma")
    assert results[0.3].examples_run <= 3 and len(results[0.3].counterexample["rewards"]) == 1500
    assert results[20.0].examples_run > 3 and results[20.0].counterexample["rewards"] == [1.0, 2.0, 3.0, 4.0]
