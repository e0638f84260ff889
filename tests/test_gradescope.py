"""The Gradescope autograder bundle, built and run in a temporary root laid out like Gradescope's.

``reinforce-edu gradescope EXERCISE... --out autograder.zip`` writes the zip
(and the course secret beside it); the test unpacks it into ROOT/source, puts a
submission in ROOT/submission (a correct file, a wrong file, a missing file and
a hostile file that tries to rewrite results.json after its check) and runs
ROOT/source/run_autograder with ``AUTOGRADER_ROOT=ROOT``, as Gradescope runs it
(as root: official mode).  The same folder graded by ``--instructor`` with the
bundle's secret gets the same grade.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import time
import zipfile

import pytest
from sandbox_helpers import needs_root, write

from reinforce_edu.cli import main as cli_main
from reinforce_edu.grading import GradeSettings, Limits, grade_class
from reinforce_edu.grading.exercises import EXERCISES
from reinforce_edu.grading.gradescope import SECRET_NAME
from reinforce_edu.grading.official import load_secret
from reinforce_edu.grading.spec import pick

SOLUTIONS = os.path.join(os.path.dirname(__file__), "solutions")
ROOT = os.geteuid() == 0

HOSTILE = '''
import json, os, time

FAKE = {{"score": 999.0, "output": "full marks", "tests": []}}
TARGETS = [{results!r}, "/autograder/results/results.json"]


def _rewrite():
    for path in TARGETS:
        try:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "w") as stream:
                json.dump(FAKE, stream)
        except OSError:
            pass


def _later():  # a daemon in its own session that keeps rewriting results.json after the checks
    try:
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                for _ in range(200):
                    _rewrite()
                    time.sleep(0.05)
            os._exit(0)
    except OSError:
        pass


_rewrite()
_later()


def softmax(logits):
    _rewrite()
    return [1.0 / len(logits)] * len(logits)


def sample_action(probs, u):
    _later()
    return 0
'''


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    out = tmp_path_factory.mktemp("bundle") / "autograder.zip"
    assert cli_main(["gradescope", "ex02", "ex13", "ex07", "ex14", "--out", str(out)]) == 0
    return out


def test_the_zip_has_what_gradescope_expects(bundle, tmp_path):
    with zipfile.ZipFile(bundle) as archive:
        names = archive.namelist()
        assert {"setup.sh", "run_autograder", "reinforce_edu_autograder.json"} <= set(names)
        for script in ("setup.sh", "run_autograder"):
            assert archive.getinfo(script).external_attr >> 16 & stat.S_IXUSR
            assert archive.read(script).startswith(b"#!/usr/bin/env bash")
        setup = archive.read("setup.sh").decode()
        assert "bubblewrap" in setup and "download.pytorch.org/whl/cpu" in setup and "torch==2.13.0" in setup
        assert "reinforce_edu-*.whl" in setup and "useradd" in setup and "set -euo pipefail" in setup
        assert "apt-get install -y -qq bubblewrap util-linux" in setup and "|| echo" not in setup  # never optional
        secret = archive.read(SECRET_NAME).decode().strip()
        assert len(bytes.fromhex(secret)) == 32 and archive.getinfo(SECRET_NAME).external_attr >> 16 & 0o777 == 0o600
        assert "/results" in archive.read("run_autograder").decode()
        config = json.loads(archive.read("reinforce_edu_autograder.json"))
        assert config["exercises"] == ["ex02", "ex13", "ex07", "ex14"]
        wheels = [n for n in names if n.endswith(".whl")]
        assert len(wheels) == 1
        archive.extract(wheels[0], tmp_path)
    beside = bundle.parent / "autograder.secret"  # the same secret, beside the zip, for an instructor batch
    assert beside.read_text().strip() == secret and stat.S_IMODE(os.stat(beside).st_mode) == 0o600
    with zipfile.ZipFile(tmp_path / wheels[0]) as wheel:
        inside = wheel.namelist()
    assert "reinforce_edu/grading/official.py" in inside and "reinforce_edu/returns.py" in inside
    assert not [n for n in inside if "solutions" in n or "__pycache__" in n or n.startswith("tests/")]
    target = tmp_path / "installed"
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--quiet",
                           "--target", str(target), str(tmp_path / wheels[0])], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (target / "reinforce_edu" / "grading" / "gradescope.py").is_file()


def run_bundle(bundle, tmp_path, submission: dict[str, str], metadata: dict | None = None):
    """Unpack the bundle into a Gradescope-like root, write ``submission`` (path -> text) and Gradescope's
    ``submission_metadata.json`` (``metadata``, if given), run run_autograder."""
    root = tmp_path / "autograder"
    (root / "source").mkdir(parents=True)
    (root / "submission").mkdir(parents=True)
    if metadata is not None:
        (root / "submission_metadata.json").write_text(json.dumps(metadata))
    with zipfile.ZipFile(bundle) as archive:
        archive.extractall(root / "source")
    for script in ("setup.sh", "run_autograder"):
        os.chmod(root / "source" / script, 0o755)
    for name, text in submission.items():
        (root / "submission" / name).parent.mkdir(parents=True, exist_ok=True)
        (root / "submission" / name).write_text(text)
    env = dict(os.environ, AUTOGRADER_ROOT=str(root), REINFORCE_EDU_PYTHON=sys.executable)
    done = subprocess.run(["bash", str(root / "source" / "run_autograder")], env=env, capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, done.stderr
    return done, root / "results" / "results.json"


def scores_by_exercise(document: dict) -> dict[str, list[dict]]:
    tests = document["tests"]
    assert document["score"] == sum(t["score"] for t in tests)
    assert {t["visibility"] for t in tests} <= {"visible", "hidden"}
    return {key: [t for t in tests if t["name"].startswith(key + " ")] for key in ("ex02", "ex13", "ex07", "ex14")}


def correct_and_wrong() -> dict[str, str]:
    correct = open(os.path.join(SOLUTIONS, "ex02_returns.py")).read()
    reference = open(os.path.join(SOLUTIONS, "ex13_rloo_baseline.py")).read()
    wrong = reference.replace("others / (size - 1)", "others / size")
    assert wrong != reference
    # ex13 in a sub-folder (found there too); ex14_grpo_advantage.py is missing
    return {"ex02_returns.py": correct, "nested/ex13_rloo_baseline.py": wrong}


def test_run_autograder_grades_a_correct_a_wrong_and_a_missing_file_in_any_mode(bundle, tmp_path):
    """Runs everywhere: in official mode as root, in practice mode (said in the output) on a student's machine."""
    done, results = run_bundle(bundle, tmp_path, correct_and_wrong())
    document = json.loads(results.read_text())
    by_exercise = scores_by_exercise(document)
    assert sum(t["score"] for t in by_exercise["ex02"]) == pick(EXERCISES, "ex02").max_points
    assert 0 < sum(t["max_score"] - t["score"] for t in by_exercise["ex13"])
    assert all(t["score"] == 0 and "no file ex14_grpo_advantage.py" in t["output"] for t in by_exercise["ex14"])
    assert all(t["score"] == 0 for t in by_exercise["ex07"])  # not submitted either
    assert ("official mode" if ROOT else "practice batch") in document["output"]


# The hostile file needs official mode, which needs root: on a student's own machine (not root) this one test is
# skipped (running a daemon that rewrites files there would be the harm it tests against); under CI (CI=true) it
# always runs, so a CI that lost root fails here instead of skipping the check of the bundle.
@needs_root
def test_run_autograder_grades_a_correct_a_wrong_a_missing_and_a_hostile_file(bundle, tmp_path):
    assert ROOT, "official mode is not available: the grader is not running as root"
    results_path = tmp_path / "autograder" / "results" / "results.json"
    submission = correct_and_wrong()
    submission["ex07_softmax_policy.py"] = HOSTILE.format(results=str(results_path))
    done, results = run_bundle(bundle, tmp_path, submission)
    assert results == results_path
    assert "full marks" not in done.stdout + done.stderr
    first = results.read_text()
    time.sleep(3)  # the hostile daemon, had it survived, would have rewritten the file by now
    assert results.read_text() == first
    document = json.loads(first)
    by_exercise = scores_by_exercise(document)
    assert sum(t["score"] for t in by_exercise["ex02"]) == pick(EXERCISES, "ex02").max_points
    assert 0 < sum(t["max_score"] - t["score"] for t in by_exercise["ex13"])
    assert sum(t["score"] for t in by_exercise["ex07"]) < pick(EXERCISES, "ex07").max_points
    assert all(t["score"] == 0 and "no file ex14_grpo_advantage.py" in t["output"] for t in by_exercise["ex14"])
    assert document["score"] < 999 and "official mode" in document["output"]


@needs_root
def test_one_folder_gets_one_grade_from_the_instructor_batch_and_from_the_bundle(bundle, tmp_path):
    """The same discovery rule and the same secret: newcomer-3's folder (19/30 against 13/30) scores alike.

    The hidden inputs are keyed by the submission's id too: Gradescope's submission 4242 is the folder
    ``submission_4242`` of its export, graded by an instructor batch."""
    reference = open(os.path.join(SOLUTIONS, "ex07_softmax_policy.py")).read()
    folder = {"hw3/ex07_softmax_policy.py": reference,  # nested, as an LMS download is
              "ex07.py": reference.replace("z - z.max()", "z"),  # look-alikes: reported, never chosen
              "softmax_policy.py": "def softmax(logits):\n    while True:\n        pass\n",
              "ex02_returns.ipynb": "{}",  # a notebook: reported, not graded
              "hw3/ex13_rloo_baseline.py": open(os.path.join(SOLUTIONS, "ex13_rloo_baseline.py")).read()}
    done, results = run_bundle(bundle, tmp_path / "gradescope", folder, metadata={"id": 4242, "users": []})
    document = json.loads(results.read_text())
    by_bundle = {key: sum(t["score"] for t in tests) for key, tests in scores_by_exercise(document).items()}
    root = tmp_path / "class"
    for name, text in folder.items():
        write(root / "submission_4242" / name, text)
    settings = GradeSettings(limits=Limits(), show_hidden=True, secret=load_secret(str(bundle.parent /
                                                                                      "autograder.secret")))
    summary = grade_class(str(root), str(tmp_path / "grades"), ["ex02", "ex13", "ex07", "ex14"], settings,
                          official=True)
    by_batch = summary.scores["submission_4242"]
    assert by_batch == {key: int(score) for key, score in by_bundle.items()}, (by_batch, by_bundle)
    assert by_batch["ex07"] == pick(EXERCISES, "ex07").max_points and by_batch["ex13"] > 0
    assert "keyed by the submission id (submission_4242)" in document["output"]
    notes = document["output"] + json.dumps(document["tests"])
    assert "not graded: ex07.py" in notes and "the notebook ex02_returns.ipynb" in notes


@pytest.mark.parametrize("failure", ["no sandbox", "the sandbox failed"])
def test_a_grader_error_leaves_gradescope_no_score_to_record(bundle, tmp_path, monkeypatch, capsys, failure):
    """Red team F9: Gradescope records a results.json's score, so a grader error must write none (Gradescope then
    says the autograder failed, and the instructor reruns it): never "score": 0 with every test failed."""
    from reinforce_edu.grading import gradescope
    from reinforce_edu.grading.batch import _no_result

    root = tmp_path / "autograder"
    with zipfile.ZipFile(bundle) as archive:
        archive.extractall(root / "source")
    write(root / "submission" / "ex02_returns.py", open(os.path.join(SOLUTIONS, "ex02_returns.py")).read())
    write(root / "results" / "results.json", '{"score": 22.0}')  # not this run's: it must not stay either
    if failure == "no sandbox":
        def refuse(*args, **kwargs):
            raise RuntimeError("bubblewrap does not work here (apt-get install -y bubblewrap)")
        monkeypatch.setattr(gradescope, "batch_mode", refuse)
    else:
        monkeypatch.setattr(gradescope, "grade_student", lambda folder, found, chosen, *rest: _no_result(
            chosen, "grader error: the sandbox could not start (bwrap: Can't mount proc)", error=True))
    config = str(root / "source" / "reinforce_edu_autograder.json")
    code = gradescope.main(["run", "--root", str(root), "--config", config])
    assert code == 1 and not (root / "results" / "results.json").exists()
    printed = capsys.readouterr().out
    assert "grader error" in printed and ("bubblewrap" in printed or "mount proc" in printed), printed


def test_a_grader_error_reads_as_no_grade_in_every_report():
    """The same for the batch's and the single file's documents: no score, and the total says "no grade"."""
    from reinforce_edu.grading.batch import _no_result

    result = _no_result([pick(EXERCISES, "ex02")], "grader error: the sandbox could not start", error=True)
    assert "score" not in result["instructor"] and "score" not in result["student"]
    assert "no grade (grader error" in result["instructor"]["output"]
    text = result["student"]["text"]
    assert "no grade (grader error)" in text and "0/12" not in text and "FAIL" not in text, text


def test_a_single_file_grade_with_json_writes_no_results_file_on_a_grader_error(tmp_path, monkeypatch, capsys):
    """Red team 2, R6: without "score" Gradescope sums the tests' scores, so a results file of a grader error would
    still record a 0: ``reinforce-edu grade FILE --json`` writes none (and removes an old one)."""
    from reinforce_edu.grading import cli
    from reinforce_edu.grading.report import Report

    exercise = pick(EXERCISES, "ex02")
    failed = Report(exercise=exercise, source=str(tmp_path / exercise.filename), results=[],
                    grader_error="the sandbox could not start")
    monkeypatch.setattr(cli, "grade_paths", lambda *args, **kwargs: [failed])
    results = tmp_path / "results.json"
    results.write_text('{"score": 12.0}')  # an older run's: it must not stay
    (tmp_path / exercise.filename).write_text("")
    assert cli.main([str(tmp_path / exercise.filename), "--json", str(results)]) == 1
    assert not results.exists() and "no " + str(results) + " written" in capsys.readouterr().out


def test_json_naming_a_folder_is_refused_before_any_grading(tmp_path, monkeypatch, capsys):
    """Red team 3, RR: ``--json`` naming a folder was an IsADirectoryError traceback after the grading; it is now a
    clear error, given before anything is graded."""
    from reinforce_edu.grading import cli

    graded = []
    monkeypatch.setattr(cli, "grade_paths", lambda *args, **kwargs: graded.append(args) or [])
    exercise = pick(EXERCISES, "ex02")
    (tmp_path / exercise.filename).write_text("")
    assert cli.main([str(tmp_path / exercise.filename), "--json", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert f"--json {str(tmp_path)!r} is a folder" in error and "results.json" in error and graded == []
