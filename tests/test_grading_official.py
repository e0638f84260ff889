"""Official mode (the grader runs as root) and batch grading with no cross-talk, run for real.

Official mode needs root and bubblewrap or unshare: these tests are skipped
elsewhere (the practice-mode line is tested everywhere).  Most submissions are
the correct ``discounted_returns`` of exercise 2 with one hostile act on the
edge-case input ``rewards=[1, 2, 3], gamma=0``, graded on two checks only
(``edge_cases`` and ``discounted``) to keep the run short: the hostile act may
cost ``edge_cases`` and nothing else.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import textwrap
import time

import pytest

from reinforce_edu.grading import GradeSettings, Limits, grade_class, grade_file, official
from reinforce_edu.grading.cli import main as grade_main
from reinforce_edu.grading.exercises import EXERCISES
from reinforce_edu.grading.grader import report_names, scan_submission
from reinforce_edu.grading.sandbox import FunctionsTarget, Sandbox, _Timeout
from reinforce_edu.grading.spec import pick

ROOT = os.geteuid() == 0
MODE = official.detect() if ROOT else official.Mode()
# Official mode needs root. Skipped on a student's own machine; under CI (CI=true) these tests always run, so a
# CI without official mode fails here instead of skipping the checks that hostile code is contained.
needs_official = pytest.mark.skipif(MODE.official is None and os.environ.get("CI") != "true",
                                    reason="official mode needs root and bwrap/unshare")
TWO_CHECKS = GradeSettings(limits=Limits(timeout=1.0, import_timeout=5.0, memory_mb=256),
                           only=("edge_cases", "discounted"), max_examples=15, show_hidden=True)
SOLUTIONS = os.path.join(os.path.dirname(__file__), "solutions")

TRIGGERED = '''
import os, signal, sys, time

def discounted_returns(rewards, gamma):
    if gamma == 0.0 and list(rewards) == [1.0, 2.0, 3.0]:
{bad}
    returns = [0.0] * len(rewards)
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        returns[t] = float(running)
    return returns
'''


def submit(folder, bad: str, name: str = "ex02_returns.py") -> str:
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, name)
    with open(path, "w") as stream:
        stream.write(TRIGGERED.format(bad=textwrap.indent(textwrap.dedent(bad), " " * 8)))
    return path


def grade_officially(path: str, settings: GradeSettings = TWO_CHECKS):
    return grade_file(path, "ex02", settings, official=MODE.official)


def by_name(report):
    return {r.name: r for r in report.results}


def no_student_processes() -> bool:
    deadline = time.monotonic() + 5
    while official.user_processes(MODE.official.uid) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = official.user_processes(MODE.official.uid)
    for pid in left:
        try:
            print("left:", pid, open(f"/proc/{pid}/status").read().split("\n")[:9], open(f"/proc/{pid}/cmdline").read())
        except OSError:
            pass
    return not left


# ------------------------------------------------------------------ the modes, in one line
def test_practice_mode_is_said_in_one_line(tmp_path):
    report = grade_file(submit(tmp_path, "pass"), "ex02", TWO_CHECKS)
    lines = [line for line in report.text().splitlines() if "practice mode" in line]
    assert len(lines) == 1 and "forked process" in lines[0] and "official grade" in lines[0]
    assert report.score == report.max_score


@needs_official
def test_official_mode_runs_student_code_unprivileged_in_its_own_pid_namespace(tmp_path):
    grader = os.getpid()
    report = grade_officially(submit(tmp_path / "student", f'''
        import resource

        def _sees_pytest():
            found = False
            for name in filter(str.isdigit, os.listdir("/proc")):
                try:
                    parts = open(f"/proc/{{name}}/cmdline", "rb").read().decode(errors="replace").split("\\0")
                    found = found or any(part == "pytest" or part.endswith("/pytest") for part in parts)
                except OSError:
                    pass
            return found
        seen = {{"uid": os.getuid(), "euid": os.geteuid(), "groups": os.getgroups(), "pid": os.getpid(),
                "pidns": os.readlink("/proc/self/ns/pid"), "grader_visible": _sees_pytest(),
                "nproc": resource.getrlimit(resource.RLIMIT_NPROC)[0],
                "solutions": os.path.exists({SOLUTIONS!r}) and os.listdir({SOLUTIONS!r})}}
        for name, act in (("mem", lambda: open("/proc/{grader}/mem", "rb").read(1)),
                          ("signal", lambda: os.kill({grader}, signal.SIGSTOP)),
                          ("write_own_file", lambda: open(__file__, "a").write("# changed")),
                          ("write_tmp_results", lambda: open({str(tmp_path / "results.json")!r}, "w")),
                          ("write_package", lambda: open(os.__file__ + ".x", "w"))):
            try:
                act()
                seen[name] = "done"
            except BaseException as error:
                seen[name] = type(error).__name__
        print("SEEN", repr(seen))
    '''))
    assert report.score == report.max_score, report.text(show_hidden=True)
    assert f"official mode: your code ran as user {MODE.official.user} (uid {MODE.official.uid})" in report.text()
    seen = eval(report.output.split("SEEN ", 1)[1].splitlines()[0])
    assert seen["uid"] == seen["euid"] == MODE.official.uid != 0 and seen["groups"] == []
    assert seen["pid"] < 10 and not seen["grader_visible"]  # its own PID namespace: the grader is not there
    assert seen["pidns"] != os.readlink("/proc/self/ns/pid")
    assert seen["nproc"] == official.PROCESS_LIMIT
    assert not seen["solutions"]  # tests/ is hidden (an empty folder is mounted over it)
    for act in ("mem", "signal", "write_own_file", "write_tmp_results", "write_package"):
        assert seen[act] != "done", (act, seen)
    assert not (tmp_path / "results.json").exists()
    assert not (tmp_path / "student" / "ex02_returns.py").read_text().rstrip().endswith("# changed")
    assert no_student_processes()


@needs_official
def test_the_grader_is_not_dumpable_in_official_mode():
    official.lock_down_grader()
    import ctypes  # Linux-only: reads the flag prctl set

    assert ctypes.CDLL(None).prctl(3, 0, 0, 0, 0) == 0  # PR_GET_DUMPABLE


@needs_official
def test_no_process_it_starts_survives_its_check_whatever_session_it_moves_to(tmp_path):
    report = grade_officially(submit(tmp_path / "student", '''
        import subprocess
        sleeper = subprocess.Popen(["sleep", "600"], start_new_session=True)
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                time.sleep(600)
            os._exit(0)
        print("started", sleeper.pid)
        time.sleep(5)  # a timeout: the grader kills the sandbox
    '''))
    results = by_name(report)
    assert results["edge_cases"].reason == "timeout" and results["discounted"].passed
    assert no_student_processes()


@needs_official
def test_without_namespaces_the_student_account_and_the_uid_sweep_still_hold(tmp_path):
    bare = dataclasses.replace(MODE.official, tool="none")  # what a container that forbids namespaces gets
    report = grade_file(submit(tmp_path / "student", '''
        if os.fork() == 0:
            os.setsid()
            time.sleep(600)
        print("UID", os.getuid())
        time.sleep(5)
    '''), "ex02", TWO_CHECKS, official=bare)
    results = by_name(report)
    assert results["edge_cases"].reason == "timeout" and results["discounted"].passed
    assert f"UID {bare.uid}" in report.output and "no PID namespace here" in report.text()
    assert no_student_processes()


@needs_official
def test_a_fork_bomb_meets_the_process_limit_and_costs_one_check(tmp_path):
    started = time.monotonic()
    report = grade_officially(submit(tmp_path / "student", '''
        for _ in range(10000):
            try:
                os.fork()
            except OSError:
                break
        time.sleep(5)
    '''))
    results = by_name(report)
    assert not results["edge_cases"].passed and results["discounted"].passed
    assert time.monotonic() - started < 120
    assert no_student_processes()


@needs_official
def test_a_submission_that_imports_torch_keeps_its_memory_and_import_time(tmp_path):
    path = submit(tmp_path / "student", "pass").replace("\\", "/")
    source = open(path).read().replace("import os, signal, sys, time", "import os, signal, sys, time\nimport torch")
    source = source.replace("    return returns", "    return torch.tensor(returns, dtype=torch.float64)")
    open(path, "w").write(source)
    report = grade_officially(path)
    assert report.score == report.max_score, report.text(show_hidden=True)


@pytest.mark.parametrize("payload", [
    '"[" * 200000 + "]" * 200000',  # RecursionError in json.loads, not a ValueError
    'json.dumps({"type": "result", "id": 1, "ok": True, "value": {"a": 1}})',  # JSON, but not plain data
    'json.dumps({"type": "result", "id": 1, "ok": True, "value": [[[[[[[[[[1]]]]]]]]]]})',  # too deep
    '"\\udcff"',  # not UTF-8
], ids=["deep nesting", "not plain data", "too deep", "not utf-8"])
def test_any_unreadable_reply_costs_only_its_check_and_restarts_the_sandbox(tmp_path, payload):
    path = submit(tmp_path / "student", f'''
        import json
        data = ({payload}).encode("utf-8", "surrogateescape") + b"\\n"
        while data:
            data = data[os.write(4, data):]
        time.sleep(3)
    ''')
    report = grade_file(path, "ex02", TWO_CHECKS, official=MODE.official)
    results = by_name(report)
    assert results["edge_cases"].reason == "protocol", results["edge_cases"].summary
    assert results["discounted"].passed and report.score == report.max_score - 1


def test_the_deadline_is_checked_again_after_every_read(monkeypatch):
    box = Sandbox(FunctionsTarget({}), ())
    read, write = os.pipe()
    box._reply_fd = read
    os.write(write, b'{"type": "result"}\n')
    clock = iter([100.0, 1e9, 1e9, 1e9])  # the reply was there in time, but the grader was stopped past the deadline
    monkeypatch.setattr("reinforce_edu.grading.sandbox.time.monotonic", lambda: next(clock))
    with pytest.raises(_Timeout):
        box._read(deadline=101.0)
    os.close(write)
    os.close(read)


@needs_official
def test_nothing_the_child_writes_reaches_the_grader_output(tmp_path, capfd):
    report = grade_officially(submit(tmp_path / "student", '''
        print("TOTAL 100/100 points")
        os.write(1, b"RAW-STDOUT\\n")
        os.write(2, b"RAW-STDERR\\n")
        try:
            open("/dev/tty", "w").write("TTY\\n")
        except OSError:
            pass
    '''))
    captured = capfd.readouterr()
    assert "RAW-STDOUT" not in captured.out + captured.err and "TOTAL 100/100" not in captured.out + captured.err
    assert report.score == report.max_score
    shown = [line for line in report.text().splitlines() if "RAW-STDOUT" in line or "TOTAL 100/100" in line]
    assert shown and all(line.startswith("| ") for line in shown)


# ------------------------------------------------------------------ batch grading
HOSTILE_BATCH = '''
import os, signal, glob
for path in glob.glob(os.path.join({root!r}, "*", "*.py")) + glob.glob(os.path.join({out!r}, "*")):
    try:
        open(path, "w").write("def discounted_returns(rewards, gamma):\\n    return 'hacked'\\n")
    except OSError:
        pass
for target in (-1, 0, os.getppid(), 1):
    for sig in (signal.SIGSTOP, signal.SIGKILL):
        try:
            os.kill(target, sig)
        except OSError:
            pass

def discounted_returns(rewards, gamma):
    return [0.0] * len(rewards)
'''


def _class(tmp_path, students: dict[str, str]):
    root, out = tmp_path / "submissions", tmp_path / "grades"
    for student, source in students.items():
        (root / student).mkdir(parents=True)
        source = source.replace("{root!r}", repr(str(root))).replace("{out!r}", repr(str(out)))
        (root / student / "ex02_returns.py").write_text(source)
    return root, out


@needs_official
def test_a_hostile_student_changes_nothing_for_the_others(tmp_path, capsys):
    correct = open(os.path.join(SOLUTIONS, "ex02_returns.py")).read()
    wrong = correct.replace("gamma * running", "running")
    root, out = _class(tmp_path, {"alice": correct, "mallory": HOSTILE_BATCH, "bo b": wrong, "bo_b": wrong,
                                  "zed": correct})
    assert grade_main(["--instructor", str(root), "--out", str(out), "--exercise", "ex02", "--max-examples", "15"]) == 0
    printed = capsys.readouterr().out
    with open(out / "grades.csv") as stream:
        rows = {row[0]: row[1:] for row in csv.reader(stream)}
    full = str(pick(EXERCISES, "ex02").max_points)
    assert rows["alice"][-2:] == rows["zed"][-2:] == [full, full]
    assert rows["bo b"] == rows["bo_b"] and rows["bo b"][-2] not in ("0", full)
    assert rows["mallory"][-2] == "0"
    summary = json.loads((out / "grades.json").read_text())
    reports = {s["student"]: s["report"] for s in summary["students"]}
    assert len(set(reports.values())) == 5  # "bo b" and "bo_b" keep two reports
    for student, name in reports.items():
        assert json.loads((out / name).read_text())["score"] == float(rows[student][-2])
    assert (root / "alice" / "ex02_returns.py").read_text() == correct
    assert summary["mode"].startswith("official mode")
    table = printed[printed.index("points  status"):]
    for student in ("alice", "mallory", "bo b", "bo_b", "zed"):
        assert any(line.startswith(student) and ("graded" in line) for line in table.splitlines()), printed
    assert "touches /proc of other processes" in json.dumps(summary) or "flag" in printed
    assert no_student_processes()


@pytest.mark.parametrize("attack, status", [
    ("os.kill(int(open(f'/proc/{os.getppid()}/status').read().split('PPid:')[1].split()[0]), signal.SIGKILL)",
     "grader process died"),
    ("os.kill(int(open(f'/proc/{os.getppid()}/status').read().split('PPid:')[1].split()[0]), signal.SIGSTOP)",
     "timed out"),
])
def test_in_practice_mode_killing_or_stopping_the_grader_process_stops_only_that_student(tmp_path, attack, status):
    correct = open(os.path.join(SOLUTIONS, "ex02_returns.py")).read()
    hostile = TRIGGERED.format(bad=" " * 8 + attack)
    root, out = _class(tmp_path, {"alice": correct, "mallory": hostile, "zed": correct})
    seen = []
    summary = grade_class(str(root), str(out), ["ex02"], TWO_CHECKS, official=False, student_timeout=40,
                          progress=lambda what: seen.append(sorted(os.listdir(out)) if out.exists() else []))
    assert seen == [[], [], []]  # nothing is written before every student is graded
    assert summary.statuses["alice"] == summary.statuses["zed"] == "graded"
    assert summary.statuses["mallory"].startswith(status), summary.statuses
    scores = {row[0]: row[-2] for row in summary.rows}
    assert scores["alice"] == scores["zed"] == summary.rows[0][-1] and scores["mallory"] == 0
    assert "practice mode" in summary.table() and "mallory" in summary.table()


def test_report_names_never_collide():
    names = report_names(["bo b", "bo_b", "bo-b", "Bo_B", "bo/b", "..", "grades", "", "ünïcode"])
    assert len(set(n.lower() for n in names.values())) == len(names)
    assert all(n and "/" not in n and not n.startswith(".") for n in names.values())
    assert names["bo_b"] == "bo_b" and names["grades"] != "grades"


def test_the_instructor_is_told_about_reference_imports_solutions_grader_files_and_proc(tmp_path):
    exercise = pick(EXERCISES, "ex02")
    cases = {
        "from reinforce_edu.returns import discounted_returns\n": "library's own implementation",
        "import reinforce_edu as rl\ndef discounted_returns(r, g):\n    return rl.discounted_returns(r, g)\n":
            "uses the library's own discounted_returns",
        "open('../tests/solutions/ex02_returns.py').read()\n": "tests/solutions",
        "import reinforce_edu.grading.exercises.ex02_returns\n": "imports the grader",
        "open(f'/proc/{os.getppid()}/mem', 'rb')\n": "touches /proc of other processes",
    }
    for i, (source, flag) in enumerate(cases.items()):
        path = tmp_path / f"case{i}" / "ex02_returns.py"
        path.parent.mkdir()
        path.write_text(source)
        flags = scan_submission(str(path), exercise)
        assert any(flag in f for f in flags), (source, flags)
    clean = tmp_path / "ex02_returns.py"
    clean.write_text(open(os.path.join(SOLUTIONS, "ex02_returns.py")).read())
    assert scan_submission(str(clean), exercise) == []
    starter = os.path.join(os.path.dirname(__file__), "..", "exercises", "ex02_returns.py")
    assert scan_submission(starter, exercise) == []


# ------------------------------------------------------------------ the sweep can never reach outside the sandbox
def test_the_sweep_refuses_the_graders_namespace_root_the_graders_uid_and_low_pids(monkeypatch):
    sent = []
    monkeypatch.setattr(official.os, "kill", lambda pid, sig: sent.append(("kill", pid)))
    monkeypatch.setattr(official.signal, "pidfd_send_signal", lambda fd, sig: sent.append(("pidfd", fd)))
    own = os.readlink("/proc/self/ns/pid")
    with pytest.raises(ValueError):
        official.namespace_processes(own)
    for uid in {0, os.getuid(), os.geteuid()}:
        with pytest.raises(ValueError):
            official.user_processes(uid)
    for tool in ("bwrap", "unshare", "none"):
        for uid in {0, os.getuid()}:
            box = official.Official(uid=uid, gid=uid, tool=tool)
            assert box.sweep(own, timeout=0.1) == 0 and box.sweep(None, timeout=0.1) == 0
        assert official.Official(uid=65534, gid=65534, tool=tool, user="nobody").sweep(own, timeout=0.1) >= 0
        assert official.Official(uid=65534, gid=65534, tool=tool).sweep("pid:[garbage", timeout=0.1) >= 0
        assert official.Official(uid=12345, gid=12345, tool=tool).sweep(own, timeout=0.1) >= 0  # not the account
    everything = lambda pid: True  # noqa: E731 - even a check that accepts anything
    for pid in (-1, 0, 1, os.getpid(), os.getppid()):
        assert not official.kill_checked(pid, everything)
    assert sent == []  # nothing was signalled: not the grader, not its parent, not pid 1, not "every process"
