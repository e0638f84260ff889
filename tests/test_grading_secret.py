"""Hidden inputs a student cannot know in advance (issue 19, point 3): a table of answers recorded in practice mode.

For every exercise the test records what practice mode shows a student who runs the grader: every input of every
check (the explicit cases and the generated ones, hidden checks' too, from their fixed seeds) with the answer the
grader expects, and writes a submission that looks its arguments up in that table.  In practice mode the table
scores full marks, which proves it complete.  Graded with an official secret, the generated inputs are new: every
check that draws any loses its points, visible and hidden alike.  The replay line of a failure under a secret
carries the failing input itself (``--case``), never the seed, and replays the failure in practice mode.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
from mutation import InProcessBox, load

from reinforce_edu.grading import EXERCISES, GradeSettings, grade_file
from reinforce_edu.grading.cli import main as grade_main
from reinforce_edu.grading.engine import CheckRunner, run_checks
from reinforce_edu.grading.sandbox import to_plain

SECRET = bytes(range(7, 39))
SOLUTIONS = Path(__file__).parent / "solutions"

#: The submission: its arguments as plain data are the key; the documented type is rebuilt from the plain answer.
LOOKUP = '''
import json
import numpy as np

TABLES = json.loads({tables!r})
KINDS = {kinds!r}


def _plain(value):
    if hasattr(value, "transitions"):
        return [_plain(value.transitions), _plain(value.rewards), _plain(value.initial), _plain(value.terminal),
                float(value.gamma)]
    if hasattr(value, "states") and hasattr(value, "actions"):
        return [list(value.states), list(value.actions)]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _answer(name, args, kwargs):
    plain = TABLES[name][json.dumps([_plain(list(args)), _plain(sorted(kwargs.items()))])]  # KeyError: not recorded
    kind = KINDS[name]
    if kind in ("array", "sequence"):
        return np.array(plain, dtype=float)
    if kind in ("pair", "cell"):
        return tuple(plain)
    return int(plain) if kind == "int" else float(plain)

{functions}
'''


def _key(args, kwargs):
    """The submission's own key of a call (its ``_plain``), computed here from the grader's arguments."""
    plain = load(LOOKUP.format(tables="{}", kinds={}, functions=""), ("_plain",))["_plain"]
    return json.dumps([plain(list(args)), plain(sorted(kwargs.items()))])


def lookup_table(exercise) -> str:
    """A submission answering every input that practice mode would show (explicit and generated, every check)."""
    tables = {name: {} for name in exercise.function_names}
    for check in exercise.checks:
        function = check.function
        cases = list(check.examples) + [case for _, case in CheckRunner(exercise, check, None,
                                                                        GradeSettings()).generated()]
        for case in cases:
            args, kwargs = function.build(case)
            tables[function.name][_key(args, kwargs)] = to_plain(function.reference(*args, **kwargs))
    functions = "\n".join(f"def {f.name}(*args, **kwargs):\n    return _answer({f.name!r}, args, kwargs)\n"
                          for f in exercise.functions)
    kinds = {f.name: f.returns.kind for f in exercise.functions}
    return LOOKUP.format(tables=json.dumps(tables), kinds=kinds, functions=functions)


@pytest.mark.parametrize("exercise", EXERCISES, ids=[e.id for e in EXERCISES])
def test_a_table_of_practice_answers_scores_full_marks_in_practice_and_loses_every_drawn_check_with_a_secret(
        exercise):
    table = load(lookup_table(exercise), exercise.function_names)
    practice = run_checks(exercise, InProcessBox(table), GradeSettings())
    assert {r.name: r.summary for r in practice if not r.passed} == {}  # the table is complete
    official = run_checks(exercise, InProcessBox(table), GradeSettings(secret=SECRET))
    drawn = {c.name for c in exercise.checks if c.generator is not None}
    lost = {r.name for r in official if not r.passed}
    assert lost == drawn, (drawn - lost, lost - drawn)  # visible and hidden checks alike
    assert {c.name for c in exercise.checks if c.hidden} <= lost
    assert sum(r.score for r in official) < exercise.max_points


def test_a_table_submitted_as_a_file_fails_with_a_secret_and_the_replay_line_carries_the_input(tmp_path, capsys):
    exercise = EXERCISES[1]  # ex02
    path = tmp_path / exercise.filename
    path.write_text(lookup_table(exercise))
    assert grade_file(str(path)).passed
    report = grade_file(str(path), settings=GradeSettings(secret=SECRET))
    failed = [r for r in report.results if not r.passed]
    assert failed and all(r.seed is None for r in report.results)  # the official seed is never shown
    discounted = next(r for r in failed if r.name == "discounted")
    assert discounted.replay.startswith("--check discounted --case ") and "--seed" not in report.text(True)
    line = re.search(r"replay: reinforce-edu grade \S+ (--check discounted --case .+)$", report.text(), re.M)
    options = shlex.split(line.group(1))
    assert json.loads(options[3]) == discounted.counterexample
    assert grade_main([str(path), *options]) == 1  # the same failure, replayed in practice mode
    assert "KeyError" in capsys.readouterr().out


def test_a_correct_solution_keeps_full_marks_under_any_secret():
    exercise = EXERCISES[1]
    functions = load((SOLUTIONS / exercise.filename).read_text(), exercise.function_names)
    for secret in (b"\x00" * 32, b"course secret", SECRET):
        assert all(r.passed for r in run_checks(exercise, InProcessBox(functions), GradeSettings(secret=secret)))


def test_a_case_that_does_not_fit_the_check_is_refused_clearly(tmp_path, capsys):
    solution = SOLUTIONS / "ex02_returns.py"
    assert grade_main([str(solution), "--check", "discounted", "--case", '{"reward": [1]}']) == 1
    assert "the input given with --case is not an input of this check" in capsys.readouterr().out
    assert grade_main([str(solution), "--check", "discounted", "--case", "[1, 2]"]) == 2
    assert grade_main([str(solution), "--case", "{}"]) == 2
    assert "--case needs exactly one --check" in capsys.readouterr().err


def test_an_official_single_file_grade_keys_the_course_secret_by_the_folder_as_a_batch_does(tmp_path, monkeypatch,
                                                                                              capsys):
    """With --secret-file, what one student's official report shows of its inputs is of no use to the next student:
    the hidden inputs of a single-file grade are keyed by the name of the folder that holds the file, the id an
    --instructor batch gives that student (red team 2, R7)."""
    from reinforce_edu.grading import cli
    from reinforce_edu.grading.official import submission_secret

    drawn = []
    monkeypatch.setattr(cli, "batch_mode", lambda official, weak: object())
    monkeypatch.setattr(cli, "grade_paths", lambda paths, exercises, settings, mode=None: drawn.append(settings.secret))
    secret_file = tmp_path / "course.secret"
    secret_file.write_text(SECRET.hex())
    for student in ("alice", "bob"):
        path = tmp_path / student / "ex02_returns.py"
        path.parent.mkdir()
        path.write_text("")
        cli.main(["--mode", "official", "--secret-file", str(secret_file), str(path)])
    assert drawn == [submission_secret(SECRET, "alice"), submission_secret(SECRET, "bob")]
    assert drawn[0] != drawn[1] != SECRET
    assert "submission id 'alice'" in capsys.readouterr().err
    both = [str(tmp_path / student / "ex02_returns.py") for student in ("alice", "bob")]
    assert cli.main(["--mode", "official", "--secret-file", str(secret_file), *both]) == 2  # two students at once
    assert "one student's folder at a time" in capsys.readouterr().err
