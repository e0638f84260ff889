"""Batches: one grade per folder by one discovery rule, hostile-proof CSVs and reports, grader errors, the secret.

Issue 19's class 5 (batch half), 6 and point 7: what a folder holds is graded by the starter's exact name or
reported; symbolic links are never followed; large files are refused with a message; a student's helper files
import as in their folder; no CSV cell is a formula and no control character reaches a terminal or a report; a
grader that fails says "grader error" (never a 0 marked "graded"), also with a private TMPDIR; the working
folder is never on the grader's sys.path; official grades draw hidden inputs from a secret.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import stat
import subprocess
import sys

import pytest
from sandbox_helpers import needs_root, solution, triggered, write

from reinforce_edu.grading import GradeSettings, Limits, grade_class, official
from reinforce_edu.grading.batch import report_names
from reinforce_edu.grading.cli import main as grade_main
from reinforce_edu.grading.exercises import EXERCISES
from reinforce_edu.grading.files import MAX_FILE_BYTES, discover, private_copy
from reinforce_edu.grading.flags import scan_submission
from reinforce_edu.grading.official import load_secret
from reinforce_edu.grading.report import clean_text, safe_cell
from reinforce_edu.grading.spec import pick

EX02, EX07, EX08 = (pick(EXERCISES, key) for key in ("ex02", "ex07", "ex08"))
QUICK = GradeSettings(limits=Limits(timeout=5.0, import_timeout=20.0), only=("edge_cases", "discounted"),
                      max_examples=5, show_hidden=True)


def rows_of(out) -> dict[str, dict[str, str]]:
    """grades.csv by student, each row by column name."""
    with open(os.path.join(out, "grades.csv"), newline="") as stream:
        return {row["student"]: row for row in csv.DictReader(stream)}


# ------------------------------------------------------------------ the discovery rule
def test_one_file_per_exercise_by_its_starter_name_and_everything_else_is_reported(tmp_path):
    folder = tmp_path / "student"
    write(folder / "ex02_returns_old.py", "draft")
    write(folder / "ex02.py", "another draft")
    write(folder / "hw3" / "ex02_returns.py", "nested")
    write(folder / "hw4" / "deeper" / "ex02_returns.py", "deeper duplicate")
    write(folder / "ex07_softmax_policy.ipynb", "{}")
    write(folder / "utils.py", "def helper(): pass")
    write(folder / "ex03_trajectory_probability.py", "not asked")
    write(folder / ".git" / "ex07_softmax_policy.py", "hidden folder")
    os.symlink(folder / "hw3" / "ex02_returns.py", folder / "ex07_softmax_policy.py")
    os.symlink("/etc", folder / "etc")
    found = discover(str(folder), [EX02, EX07])
    assert found.files == {"ex02": str(folder / "hw3" / "ex02_returns.py")}  # nearest the top, from a sub-folder
    notes = "\n".join(found.notes)
    for piece in ("not graded: ex02_returns_old.py (only a file named exactly ex02_returns.py",
                  "not graded: ex02.py (only a file named exactly", "not graded: hw4/deeper/ex02_returns.py (another",
                  "not graded: the notebook ex07_softmax_policy.ipynb", "not followed: ex07_softmax_policy.py is a "
                  "symbolic link", "not followed: etc/ is a symbolic link", "ex03 is not an exercise of this grading"):
        assert piece in notes, (piece, notes)
    assert "utils.py" not in notes and ".git" not in notes  # a helper is no exercise; hidden folders are skipped


def test_a_file_over_the_limit_is_refused_with_a_message_and_a_fifo_is_never_opened(tmp_path):
    folder = tmp_path / "student"
    write(folder / "ex02_returns.py", "#" * (MAX_FILE_BYTES + 1))
    os.makedirs(folder / "x")
    os.mkfifo(folder / "x" / "ex07_softmax_policy.py")
    found = discover(str(folder), [EX02, EX07])
    assert found.files == {} and "over the 1,048,576 bytes" in found.refused["ex02"]
    assert any("is not a regular file" in note for note in found.notes)
    with pytest.raises(OSError):  # copying it for grading never blocks on a FIFO, and never follows a link
        private_copy(str(folder), str(tmp_path / "copy"), [str(folder / "x" / "ex07_softmax_policy.py")])


@needs_root
def test_a_batch_reports_refusals_subfolders_notebooks_and_a_symlinked_student_folder(tmp_path):
    root, out = tmp_path / "class", tmp_path / "grades"
    write(root / "erin" / "hw3" / "ex02_returns.py", solution("ex02_returns.py"))
    write(root / "frank" / "ex02_returns.ipynb", "{}")
    write(root / "gina" / "ex02_returns.py", "#" * (MAX_FILE_BYTES + 10))
    os.symlink(root / "erin", root / "mallory")
    write(root / "copycat" / "ex02_returns.py", "from reinforce_edu.returns import discounted_returns\n")
    summary = grade_class(str(root), str(out), ["ex02", "ex07"], QUICK, official=True)
    rows = rows_of(out)
    assert list(rows["erin"]) == ["student", "ex02", "ex07", "total", "max", "status", "flags"]  # every one asked
    assert rows["erin"]["ex02"] == "4" and rows["erin"]["ex07"] == "0" and rows["erin"]["status"] == "graded"
    assert rows["frank"]["ex02"] == "0" and "1 file(s) not graded" in rows["frank"]["status"]
    assert rows["gina"]["ex02"] == "0" and "refused: ex02" in rows["gina"]["status"]
    assert "over the 1,048,576 bytes" in open(out / "feedback" / "gina.txt").read()
    assert rows["mallory"]["ex02"] == "0" and "symbolic link" in rows["mallory"]["status"]
    assert "the notebook ex02_returns.ipynb" in open(out / "feedback" / "frank.txt").read()
    assert summary.statuses["erin"] == "graded" and rows["erin"]["flags"] == ""
    assert "the library's own implementation" in rows["copycat"]["flags"]  # a flagged copy, visible in the CSV
    assert rows["copycat"]["flags"].count("the library's own implementation") == 1  # once, not bare and prefixed


@needs_root
def test_a_students_own_helper_files_import_as_in_their_folder(tmp_path):
    root, out = tmp_path / "class", tmp_path / "grades"
    write(root / "ann" / "ex02_returns.py", solution("ex02_returns.py"))
    write(root / "ann" / "helpers" / "__init__.py", "")
    write(root / "ann" / "helpers" / "maths.py", "def total(values):\n    return sum(values)\n")
    ex08 = solution("ex08_single_trajectory_objective.py")
    write(root / "ann" / "ex08_single_trajectory_objective.py",
          "from ex02_returns import discounted_returns as _mine\nfrom helpers.maths import total as _total\n" + ex08)
    grade_class(str(root), str(out), ["ex02", "ex08"], dataclasses.replace(QUICK, only=None), official=True)
    row = rows_of(out)["ann"]
    assert (row["ex02"], row["ex08"]) == (str(EX02.max_points), str(EX08.max_points)), row


# ------------------------------------------------------------------ what reaches a spreadsheet or a terminal
def test_no_csv_cell_can_be_a_formula_and_no_control_character_survives():
    for text in ("=HYPERLINK(\"x\")", "+1", "-2", "@SUM(A1)", "\tTAB", "\rCR"):
        assert safe_cell(text).startswith("'"), text
    assert safe_cell("alice") == "alice" and safe_cell(12) == 12
    dirty = "a\x1b[2J\x1b]0;title\x07b\x1b[31mc\x00\x08\x7f\x9bd\r\ne"
    assert clean_text(dirty) == "abcd\ne"
    assert not any(ord(c) < 32 and c not in "\n\t" for c in clean_text(dirty))


@needs_root
def test_a_hostile_student_name_is_inert_in_the_csv_the_reports_and_the_terminal(tmp_path, capsys):
    root, out = tmp_path / "class", tmp_path / "grades"
    hostile = "=cmd|' /C calc'!A0\x1b[2J"
    write(root / hostile / "ex02_returns.py", triggered('''
        class Name(Exception):
            pass
        Name.__name__ = "Evil\\x1b[2J\\x1b]0;pwned\\x07Name"
        raise Name("message \\x1b[31mred\\x1b[0m\\r\\noverwritten")
    '''))
    write(root / "alice" / "ex02_returns.py", solution("ex02_returns.py"))
    assert grade_main(["--instructor", str(root), "--out", str(out), "--exercise", "ex02", "--check", "edge_cases",
                       "--max-examples", "5"]) == 0
    printed = capsys.readouterr()
    assert "\x1b" not in printed.out + printed.err
    with open(out / "grades.csv", newline="") as stream:
        cells = [cell for row in csv.reader(stream) for cell in row]
    assert not [c for c in cells if c[:1] in ("=", "+", "-", "@", "\t", "\r")]
    assert not [c for c in cells if "\x1b" in c]
    for name in os.listdir(out):
        if os.path.isfile(out / name):
            assert "\x1b" not in (out / name).read_text(), name
    for name in os.listdir(out / "feedback"):
        assert "\x1b" not in (out / "feedback" / name).read_text()
    assert len(set(report_names([hostile, "alice"]).values())) == 2


def test_report_names_never_collide():
    names = report_names(["bo b", "bo_b", "bo-b", "Bo_B", "bo/b", "..", "grades", "", "ünïcode", "summary"])
    assert len(set(n.lower() for n in names.values())) == len(names)
    assert all(n and "/" not in n and not n.startswith(".") and n.isascii() for n in names.values())
    assert names["bo_b"] == "bo_b" and names["grades"] != "grades" and names["summary"] != "summary"


def test_the_instructor_is_told_about_reference_imports_solutions_grader_files_and_proc(tmp_path):
    cases = {
        "from reinforce_edu.returns import discounted_returns\n": "library's own implementation",
        "import reinforce_edu as rl\ndef discounted_returns(r, g):\n    return rl.discounted_returns(r, g)\n":
            "uses the library's own discounted_returns",
        "open('../tests/solutions/ex02_returns.py').read()\n": "tests/solutions",
        "import reinforce_edu.grading.exercises.ex02_returns\n": "imports the grader",
        "open(f'/proc/{os.getppid()}/mem', 'rb')\n": "touches /proc of other processes",
    }
    for i, (source, flag) in enumerate(cases.items()):
        path = write(tmp_path / f"case{i}" / "ex02_returns.py", source)
        flags = scan_submission(path, EX02)
        assert any(flag in f for f in flags), (source, flags)
    assert scan_submission(write(tmp_path / "ex02_returns.py", solution("ex02_returns.py")), EX02) == []
    starter = os.path.join(os.path.dirname(__file__), "..", "exercises", "ex02_returns.py")
    assert scan_submission(starter, EX02) == []


# ------------------------------------------------------------------ grader errors are never a 0 marked "graded"
@needs_root
def test_a_sandbox_that_fails_or_a_file_it_cannot_read_is_a_grader_error_with_no_score(tmp_path, monkeypatch):
    root, out = tmp_path / "class", tmp_path / "grades"
    write(root / "alice" / "ex02_returns.py", solution("ex02_returns.py"))
    import encodings

    mode = official.batch_mode(True)  # a sandbox in which the interpreter cannot start (its encodings hidden)
    broken = dataclasses.replace(mode, hidden=mode.hidden + (os.path.dirname(encodings.__file__),))
    summary = grade_class(str(root), str(out), ["ex02"], QUICK, mode=broken)
    row = rows_of(out)["alice"]
    assert row["ex02"] == row["total"] == "" and row["status"].startswith("grader error"), row  # no score, and why
    assert "did not start" in summary.statuses["alice"]
    import reinforce_edu.grading.batch as batch  # where grade_student finds private_copy

    def unreadable(folder, copy, required=(), notes=None):
        raise PermissionError(13, "Permission denied", required and next(iter(required)))
    monkeypatch.setattr(batch, "private_copy", unreadable)
    grade_class(str(root), str(out), ["ex02"], QUICK, official=True)
    row = rows_of(out)["alice"]
    assert row["ex02"] == "" and "grader error: the grader could not read the submission" in row["status"], row


@needs_root
def test_a_private_tmpdir_does_not_make_every_student_zero(tmp_path, monkeypatch):
    private = tmp_path / "private-tmp"
    private.mkdir(mode=0o700)
    root, out = tmp_path / "class", tmp_path / "grades"
    write(root / "alice" / "ex02_returns.py", solution("ex02_returns.py"))
    for mode in (official.batch_mode(True), dataclasses.replace(official.batch_mode(True), tool="none", weak=True)):
        monkeypatch.setenv("TMPDIR", str(private))
        import tempfile
        monkeypatch.setattr(tempfile, "tempdir", None)
        grade_class(str(root), str(out), ["ex02"], QUICK, mode=mode)
        row = rows_of(out)["alice"]
        assert row["ex02"] == "4" and row["status"] == "graded", (mode.tool, row)


@needs_root
def test_the_batch_working_folder_is_never_on_the_graders_path(tmp_path):
    """A student who could write to the folder the batch runs in plants a package named like the grader."""
    work = tmp_path / "work"
    marker = tmp_path / "planted-code-ran"
    for name in ("reinforce_edu/__init__.py", "reinforce_edu/grading/__init__.py",
                 "reinforce_edu/grading/batch.py", "json.py", "pickle.py"):
        write(work / name, f"open({str(marker)!r}, 'w').close()\n")
    os.chmod(work, 0o777)
    write(work / "class" / "alice" / "ex02_returns.py", solution("ex02_returns.py"))
    command = os.path.join(os.path.dirname(sys.executable), "reinforce-edu")  # the command the README gives
    done = subprocess.run([command, "grade", "--instructor", "class", "--out", "grades", "--exercise", "ex02",
                           "--check", "edge_cases"], cwd=work, capture_output=True, text=True,
                          env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"}, timeout=600)
    assert done.returncode == 0, done.stderr
    assert not marker.exists()  # neither the batch grader nor any student's grader process imported it
    assert rows_of(work / "grades")["alice"]["ex02"] == "1"


# ------------------------------------------------------------------ the secret of the hidden inputs
@needs_root
def test_official_grades_draw_a_secret_and_practice_grades_do_not(tmp_path):
    root = tmp_path / "class"
    write(root / "alice" / "ex02_returns.py", solution("ex02_returns.py"))
    lines = []
    for number in range(2):
        summary = grade_class(str(root), str(tmp_path / f"out{number}"), ["ex02"], QUICK, official=True)
        lines.append(summary.mode)
        assert "a fresh secret for this run" in summary.mode
    assert lines[0] != lines[1]  # a fresh secret per run (their fingerprints differ)
    secret = tmp_path / "course.secret"
    secret.write_text("ab" * 32 + "\n")
    assert load_secret(str(secret)) == b"\xab" * 32
    summary = grade_class(str(root), str(tmp_path / "out2"), ["ex02"],
                          dataclasses.replace(QUICK, secret=load_secret(str(secret))), official=True)
    assert "the course secret" in summary.mode
    practice = grade_class(str(root), str(tmp_path / "out3"), ["ex02"], QUICK, official=False)
    assert "secret" not in practice.mode
    short = tmp_path / "short.secret"
    short.write_bytes(b"tiny")
    with pytest.raises(ValueError, match="needs at least 16"):
        load_secret(str(short))


@needs_root
def test_the_feedback_handed_back_leaves_hidden_inputs_out(tmp_path):
    root, out = tmp_path / "class", tmp_path / "grades"
    write(root / "bob" / "ex02_returns.py", "def discounted_returns(rewards, gamma):\n"
                                            "    return [float(r) for r in rewards]\n")  # G_t = r_t: wrong
    grade_class(str(root), str(out), ["ex02"], dataclasses.replace(QUICK, only=None), official=True)
    instructor = json.loads((out / "bob.json").read_text())
    student = json.loads((out / "feedback" / "bob.json").read_text())
    hidden = [t for t in instructor["tests"] if t["visibility"] == "hidden" and t["status"] == "failed"]
    assert hidden and all("rewards =" in t["output"] for t in hidden)  # the instructor sees the inputs
    shown = [t for t in student["tests"] if t["visibility"] == "hidden"]
    assert shown and not any("rewards =" in t["output"] for t in shown)
    text = (out / "feedback" / "bob.txt").read_text()
    assert "a hidden check failed" in text and not [c.name for c in EX02.checks if c.hidden and c.name in text]
    summary = list(csv.reader(open(out / "summary.csv")))
    assert summary[0] == ["exercise", "check", "points", "passed", "failed", "not submitted", "grader error"]
    assert {row[1] for row in summary[1:]} == {c.name for c in EX02.checks}
    assert stat.S_IMODE(os.stat(out / "grades.csv").st_mode) == 0o644


# ------------------------------------------------------------------ the red team's batch findings (round 3)
@needs_root
def test_a_folder_name_that_is_not_utf8_and_a_hidden_student_folder_are_graded_like_the_others(tmp_path):
    """An LMS zip can name a folder in bytes that are not UTF-8, and a student can name theirs ``..dots``: both get a
    row, a report and their grade, and the batch's grades.csv, grades.json and summary.csv are all written."""
    root, out = tmp_path / "class", tmp_path / "grades"
    odd = os.fsdecode(b"\xff\xfebad")
    for student in (odd, "..dots", "alice"):
        write(root / student / "ex02_returns.py", solution("ex02_returns.py"))
    os.makedirs(root / ".git")  # a tool's folder: never a student
    summary = grade_class(str(root), str(out), ["ex02"], QUICK, official=True)
    rows = rows_of(out)
    assert set(rows) == {"\\xff\\xfebad", "..dots", "alice"}, rows
    assert {row["ex02"] for row in rows.values()} == {"4"} and {row["status"] for row in rows.values()} == {"graded"}
    students = json.loads((out / "grades.json").read_text())["students"]
    assert sorted(s["student"] for s in students) == sorted(rows) and (out / "summary.csv").exists()
    assert len({os.path.basename(path) for path in summary.json_paths.values()}) == 3
    assert "\\xff\\xfebad" in summary.table()


@needs_root
def test_a_starter_too_deep_or_a_folder_named_like_a_starter_is_said_never_silently_missing(tmp_path):
    root, out = tmp_path / "class", tmp_path / "grades"
    write(root / "deep" / "1" / "2" / "3" / "4" / "5" / "ex02_returns.py", solution("ex02_returns.py"))
    write(root / "hidden" / ".work" / "ex02_returns.py", solution("ex02_returns.py"))
    os.makedirs(root / "folder" / "ex02_returns.py")
    write(root / "shouting" / "EX02_RETURNS.PY", solution("ex02_returns.py"))  # red team 2, R6 (F05)
    grade_class(str(root), str(out), ["ex02"], QUICK, official=True)
    rows = rows_of(out)
    texts = {student: (out / "feedback" / f"{student}.txt").read_text() for student in rows}
    assert "not searched: 1/2/3/4/5/" in texts["deep"] and "not searched: .work/" in texts["hidden"], texts
    assert "not graded: ex02_returns.py is a folder, not a file" in texts["folder"], texts["folder"]
    assert "not graded: EX02_RETURNS.PY (only a file named exactly ex02_returns.py" in texts["shouting"], texts
    for student, text in texts.items():
        assert rows[student]["ex02"] == "0" and "not graded (see the report)" in rows[student]["status"], rows
        assert "  not graded: ex02_returns.py" in text and "  graded: ex02_returns.py" not in text, text


#: Prints every input it is called with, then answers right: what a student's print shows of the official inputs.
LEAKER = '''
import numpy as np

def discounted_returns(rewards, gamma):
    print("LEAK", gamma, [float(r) for r in np.asarray(rewards, dtype=float)])
    out, running = [0.0] * len(rewards), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = float(rewards[t]) + gamma * running
        out[t] = running
    return out
'''


@needs_root
def test_official_inputs_reach_no_student_document_and_differ_from_one_submission_to_the_next(tmp_path):
    """Red team F1: a student who prints the official inputs reads none of them back (the feedback, and the
    top-level output that Gradescope shows them, leave the printed output out; the instructor keeps it), and with
    one course secret two submissions meet different generated inputs, so a table learnt from one is useless."""
    root, out = tmp_path / "class", tmp_path / "grades"
    for student in ("ann", "ben"):
        write(root / student / "ex02_returns.py", LEAKER)
    settings = dataclasses.replace(QUICK, secret=b"course secret of this test".ljust(32, b"."))
    grade_class(str(root), str(out), ["ex02"], settings, official=True)
    printed = {}
    for student in ("ann", "ben"):
        for name in (f"{student}.json", f"{student}.txt"):
            assert "LEAK" not in (out / "feedback" / name).read_text(), name
        assert "not shown in an official grade" in (out / "feedback" / f"{student}.txt").read_text()
        instructor = json.loads((out / f"{student}.json").read_text())
        assert "LEAK" not in instructor["output"]  # Gradescope shows the top-level output to the student
        kept = [t for t in instructor["tests"] if "LEAK" in t["output"]]
        assert [t["visibility"] for t in kept] == ["hidden"], kept  # for the instructor only
        printed[student] = sorted(line for line in kept[0]["output"].splitlines() if "LEAK" in line)
    assert printed["ann"] and printed["ben"] and printed["ann"] != printed["ben"]
    assert official.submission_secret(b"s" * 32, "ann") != official.submission_secret(b"s" * 32, "ben")


def test_a_newline_in_a_flag_or_a_name_never_starts_a_line_of_the_closing_table():
    from reinforce_edu.grading.report import InstructorSummary

    summary = InstructorSummary("out", [EX02], "official mode\nhidden inputs: the course secret")
    student = "eve\nPASS alice 12/12"
    summary.scores[student], summary.maxima["ex02"], summary.statuses[student] = {"ex02": 0}, 12, "graded"
    summary.flags[student] = ["ex02: read the library's own source (/tmp/x\nbob  12/12  graded)"]
    lines = summary.table().splitlines()
    assert lines[:2] == ["official mode", "hidden inputs: the course secret"]
    assert not [line for line in lines if line.startswith(("PASS", "bob"))], lines


def test_python_dash_m_refuses_to_grade_with_the_working_folder_on_its_path(tmp_path):
    """Red team F10: ``python -m`` puts the working folder first on sys.path, so a student's numpy.py or
    reinforce_edu/ there would run as the grader; the module refuses and names the safe commands, which work."""
    write(tmp_path / "ex02_returns.py", solution("ex02_returns.py"))
    plain = subprocess.run([sys.executable, "-m", "reinforce_edu.grading", "ex02_returns.py", "--check", "edge_cases"],
                           cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert plain.returncode != 0 and "python -I -m reinforce_edu.grading" in plain.stderr, plain
    isolated = subprocess.run([sys.executable, "-I", "-m", "reinforce_edu.grading", "ex02_returns.py", "--check",
                               "edge_cases"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert isolated.returncode == 0 and "edge_cases" in isolated.stdout, isolated
    from reinforce_edu.grading.gradescope import RUN_AUTOGRADER
    assert " -I -m reinforce_edu.grading.gradescope" in RUN_AUTOGRADER


@needs_root
def test_helpers_past_the_bounds_of_a_copy_are_said_and_those_the_starter_imports_are_copied_first(tmp_path):
    """Red team B11b: 250 helpers, the starter importing the 99th (sorted past the 200-file bound)."""
    root, out = tmp_path / "class", tmp_path / "grades"
    for i in range(1, 251):
        write(root / "many" / f"aaa_helper_{i}.py", f"X = {i}\n")
    write(root / "many" / "ex02_returns.py", "from aaa_helper_99 import X as _X\n" + solution("ex02_returns.py"))
    grade_class(str(root), str(out), ["ex02"], QUICK, official=True)
    row = rows_of(out)["many"]
    assert row["ex02"] == "4" and "1 file(s) not graded" in row["status"], row  # the imported helper was copied
    text = (out / "feedback" / "many.txt").read_text()
    assert "not copied: 51 helper file(s)" in text, text
