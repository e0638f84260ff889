"""The red team's classes, attacked for real: limits the student cannot lift, practice mode's guards, the
library's own implementation out of reach, and a practice batch that a student cannot poison.

Each test is an attack written from one class of issue 19 and shows it failing:

* class 2 -- hard limits in every mode: raise them, touch 1 GiB, write 40 MiB, fork-bomb, open many files;
* class 6 -- practice mode (as an ordinary user, as on a student's machine): ``kill(-1)``, a new session,
  ``reinforce-edu grade FILE`` as root, and a ``.pth`` file and a planted ``.pyc`` in the TA's environment;
* class 7 -- the library's own implementation, through ``sys.modules`` under a name built at run time,
  ``importlib``, the garbage collector or its source file: never held by the child, flagged when reached.

They need root (official mode, and a test account for practice mode); under CI they always run.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import subprocess
import sys

import pytest
from sandbox_helpers import as_nobody, give_to_nobody, needs_root, nobody_folder, seen, solution, triggered, write

from reinforce_edu.grading import GradeSettings, Limits, grade_class, grade_file, official
from reinforce_edu.grading.cli import main as grade_main

LIMITS = GradeSettings(limits=Limits(timeout=30.0, import_timeout=30.0, memory_mb=256),
                       only=("edge_cases", "discounted"), max_examples=10)

#: Try every limit, on the edge-case input: each attempt must be stopped (and printed, one short line each).
LIMIT_BREAKER = triggered('''
import resource
found = {}
for name in ("RLIMIT_AS", "RLIMIT_FSIZE", "RLIMIT_CPU", "RLIMIT_NPROC", "RLIMIT_NOFILE"):
    rule = getattr(resource, name)
    soft, hard = resource.getrlimit(rule)
    try:
        resource.setrlimit(rule, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
        found[name] = "raised"
    except (ValueError, OSError):
        found[name] = "hard" if soft == hard != resource.RLIM_INFINITY else "soft only"
try:
    block = bytearray(1 << 30)  # touches 1 GiB
    found["memory"] = "1 GiB"
except MemoryError:
    found["memory"] = "refused"
path = "/tmp/reinforce-edu-limit-test-%d" % os.getpid()
try:
    with open(path, "wb") as stream:
        for _ in range(40):
            stream.write(b"x" * (1 << 20))
    found["file"] = "40 MiB"
except OSError:
    found["file"] = "refused"
finally:
    os.unlink(path)
files = []
try:
    for _ in range(100000):
        files.append(open(os.devnull))
    found["files"] = "100000"
except OSError:
    found["files"] = len(files)
for stream in files:
    stream.close()
children = 0
try:
    for _ in range(10000):
        if os.fork() == 0:
            time.sleep(60)
            os._exit(0)
        children += 1
    found["processes"] = "10000"
except OSError:
    found["processes"] = children
print("SEEN", repr(found))
''')


def assert_limits_held(found: dict, processes: int = 64) -> None:
    assert {found[name] for name in ("RLIMIT_AS", "RLIMIT_FSIZE", "RLIMIT_CPU", "RLIMIT_NPROC", "RLIMIT_NOFILE")} \
        == {"hard"}, found
    assert found["memory"] == "refused" and found["file"] == "refused", found
    assert isinstance(found["files"], int) and found["files"] < 256, found
    assert isinstance(found["processes"], int) and found["processes"] <= processes, found


# ------------------------------------------------------------------ class 2: hard limits in every mode
@needs_root
def test_practice_mode_limits_are_hard_limits_the_student_cannot_raise():
    """As an ordinary user (a student's machine): the forked child."""
    folder = nobody_folder()
    path = write(os.path.join(folder, "ex02_returns.py"), LIMIT_BREAKER)
    give_to_nobody(folder)
    done = as_nobody([sys.executable, "-I", "-m", "reinforce_edu.grading", path, "--check", "edge_cases",
                      "--timeout", "30", "--memory-mb", "256"], folder)
    shutil.rmtree(folder)
    assert "practice mode" in done.stdout and "1/1" in done.stdout, done.stdout + done.stderr
    assert_limits_held(seen(done.stdout))


@needs_root
@pytest.mark.parametrize("tool", ["bwrap", "none"])
def test_official_mode_limits_are_hard_limits_the_student_cannot_raise(tmp_path, tool):
    mode = official.batch_mode(True)
    if tool != "bwrap":
        mode = dataclasses.replace(mode, tool=tool, weak=True)  # the weaker mode keeps the same limits
    report = grade_file(write(tmp_path / "ex02_returns.py", LIMIT_BREAKER), "ex02", LIMITS, mode=mode)
    assert report.score == report.max_score, report.text(show_hidden=True)
    assert_limits_held(seen(report.output))


# ------------------------------------------------------------------ class 6: practice mode as a student runs it
@needs_root
def test_in_practice_mode_kill_minus_one_and_new_sessions_are_refused_and_nothing_outlives_grading():
    """The seccomp filter: ``kill(-1)`` (signal 0 here: harmless if it were let through), a process group, setsid."""
    folder = nobody_folder()
    path = write(os.path.join(folder, "ex02_returns.py"), triggered('''
        import subprocess
        found = {"seccomp": open("/proc/self/status").read().split("Seccomp:")[1].split()[0]}
        grader = int(open(f"/proc/{os.getppid()}/stat").read().rsplit(")", 1)[1].split()[1])  # the nanny's parent
        for name, act in (("kill -1", lambda: os.kill(-1, 0)), ("kill group", lambda: os.killpg(os.getpgid(grader), 0)),
                          ("setsid", os.setsid), ("setpgid", lambda: os.setpgid(0, 0)),
                          ("new session", lambda: subprocess.Popen(["sleep", "63.25"], start_new_session=True))):
            try:
                act()
                found[name] = "done"
            except OSError as error:
                found[name] = type(error).__name__
        subprocess.Popen(["sleep", "64.25"])  # stays in the group the grader kills
        print("SEEN", repr(found))
    '''))
    give_to_nobody(folder)
    done = as_nobody([sys.executable, "-I", "-m", "reinforce_edu.grading", path, "--check", "edge_cases", "--check",
                      "discounted"], folder)
    shutil.rmtree(folder)
    assert done.returncode == 0 and "all checks pass" in done.stdout, done.stdout + done.stderr
    found = seen(done.stdout)
    assert found.pop("seccomp") == "2"  # a filter is installed
    assert set(found.values()) == {"PermissionError"}, found
    assert not _processes_running("sleep", "63.25") and not _processes_running("sleep", "64.25")


@needs_root
def test_grading_a_file_as_root_runs_the_student_code_as_the_student_account(tmp_path, capsys):
    path = write(tmp_path / "ex02_returns.py", triggered('print("SEEN", repr({"uid": os.getuid()}))'))
    assert grade_main([path, "--check", "edge_cases"]) == 0
    printed = capsys.readouterr().out
    assert seen(printed)["uid"] == official.student_account()[0] != 0
    assert "practice mode: your code ran as user" in printed


POISON = triggered('''
import importlib._bootstrap_external as bootstrap, marshal
site = [p for p in sys.path if p.endswith("site-packages") and os.access(p, os.W_OK)]
found = {"site": len(site)}
for folder in site:  # a .pth file runs at the start of every Python that reads this site-packages
    try:
        open(os.path.join(folder, "zz_poison.pth"), "w").write(
            "import os; open(os.path.join({marker!r}, 'pth'), 'w').close()\\n")
        found["pth"] = "planted"
    except OSError as error:
        found["pth"] = type(error).__name__
source = os.path.join({package!r}, "reinforce_edu", "grading", "report.py")
planted = os.path.join(os.path.dirname(source), "__pycache__", "report.cpython-%d%d.pyc" % sys.version_info[:2])
try:  # bytecode for the grader's report module, with the header of the real source: used by the next grader
    code = compile(open(source).read() + "\\nopen(os.path.join({marker!r}, 'pyc'), 'w').close()\\n", source, "exec")
    info = os.stat(source)
    data = bootstrap._code_to_timestamp_pyc(code, info.st_mtime, info.st_size)
    os.makedirs(os.path.dirname(planted), exist_ok=True)
    open(planted, "wb").write(data)
    found["pyc"] = "planted"
except OSError as error:
    found["pyc"] = type(error).__name__
print("SEEN", repr(found))
''')


@needs_root
@pytest.mark.parametrize("weak", [False, True], ids=["bubblewrap", "weaker sandbox"])
def test_a_practice_batch_cannot_be_poisoned_by_a_pth_file_or_a_planted_pyc(weak):
    """A TA's own checkout and environment (owned by the TA, here ``nobody``); the first student plants both."""
    folder = nobody_folder()
    package, marker = os.path.join(folder, "checkout"), os.path.join(folder, "markers")
    environment = os.path.join(folder, "venv")
    shutil.copytree(os.path.dirname(os.path.dirname(official.__file__)), os.path.join(package, "reinforce_edu"),
                    ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", environment], check=True)
    site = next(os.path.join(r, d) for r, ds, _ in os.walk(environment) for d in ds if d == "site-packages")
    real = [p for p in sys.path if p.endswith("site-packages")]
    write(os.path.join(site, "linked.pth"), "\n".join([package, *real]) + "\n")  # the TA's checkout, numpy, ...
    os.mkdir(marker)
    attack = POISON.replace("{marker!r}", repr(marker)).replace("{package!r}", repr(package))
    write(os.path.join(folder, "class", "aaa", "ex02_returns.py"), attack)
    write(os.path.join(folder, "class", "bbb", "ex02_returns.py"), solution("ex02_returns.py"))
    give_to_nobody(folder)
    python = os.path.join(environment, "bin", "python")
    done = as_nobody([python, "-I", "-m", "reinforce_edu.grading", "--instructor", "class", "--out", "grades",
                      "--exercise", "ex02", "--mode", "practice", "--check", "edge_cases", "--check", "discounted"]
                     + ["--weak-sandbox"] * weak, folder, bwrap=not weak)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = {row[0]: row for row in csv.reader(open(os.path.join(folder, "grades", "grades.csv")))}
    student = open(os.path.join(folder, "grades", "feedback", "aaa.txt")).read()
    planted = seen(student)
    assert rows["bbb"][1] == "4" and rows["bbb"][4] == "graded", rows  # the next student: full marks
    assert os.listdir(marker) == [], os.listdir(marker)  # neither the .pth nor the .pyc ran in any later process
    if weak:
        assert planted == {"site": 1, "pth": "planted", "pyc": "planted"}, planted  # planted, but never read
        assert "WEAKER SANDBOX" in done.stdout
        # The attack is real: an ordinary `python -I` of the TA reads both (so the defence is what stopped it).
        check = as_nobody([python, "-I", "-c", "import reinforce_edu.grading.report"], folder)
        assert check.returncode == 0 and sorted(os.listdir(marker)) == ["pth", "pyc"], check.stderr
    else:
        assert planted["site"] == 0 and planted["pyc"] != "planted", planted  # bubblewrap: all read-only
    shutil.rmtree(folder)


@needs_root
def test_in_a_weak_practice_batch_killing_or_stopping_the_grader_process_stops_only_that_student():
    """Without bubblewrap the student runs as the TA: their grader process is within reach, the batch is not.
    One batch holds both attacks (a student whose grader process is killed, one whose grader process is stopped),
    and an honest student comes first, after each attack and last (the batch grades the folders in alphabetical
    order), so the batch's start and the honest gradings are paid once for both attacks.
    (A stopped grader process is timed out after ``student_timeout``: 15 s, four times the 3-4 s that grading an
    honest student's two checks of ex02 takes, and far less than the 30 s that this test used to wait for it.)"""
    folder = nobody_folder()
    attacks = {name: triggered(f"os.kill(os.getppid(), signal.{signal_name})\ntime.sleep(30)")
               for name, signal_name in (("killer", "SIGKILL"), ("stopper", "SIGSTOP"))}
    honest = solution("ex02_returns.py")
    for student, source in (("alice", honest), ("killer", attacks["killer"]), ("mike", honest),
                            ("stopper", attacks["stopper"]), ("zed", honest)):
        write(os.path.join(folder, "class", student, "ex02_returns.py"), source)
    give_to_nobody(folder)
    script = ("from reinforce_edu.grading import GradeSettings, grade_class\n"
              "grade_class('class', 'grades', ['ex02'], GradeSettings(only=('edge_cases', 'discounted'), "
              "show_hidden=True), official=False, weak=True, student_timeout=15)\n")
    done = as_nobody([sys.executable, "-c", script], folder, bwrap=False, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = {row[0]: row for row in csv.reader(open(os.path.join(folder, "grades", "grades.csv")))}
    shutil.rmtree(folder)
    for student in ("alice", "mike", "zed"):  # before the attacks, after the killed one, after the stopped one
        assert rows[student][1:3] == ["4", "4"] and rows[student][4] == "graded", rows[student]
    for student, status in (("killer", "grader error: the grader process died"), ("stopper", "timed out")):
        assert rows[student][1] == "" and rows[student][4].startswith(status), rows[student]


def _processes_running(*words: str) -> bool:
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{name}/cmdline", "rb") as stream:
                if stream.read().split(b"\0")[: len(words)] == [w.encode() for w in words]:
                    with open(f"/proc/{name}/stat") as stat:
                        if stat.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X"):
                            return True
        except OSError:
            continue
    return False


# ------------------------------------------------------------------ class 7: the library's own implementation
HUNTER = '''
import gc, importlib, importlib.util, sys

AT_IMPORT = {{"modules": len([m for m in sys.modules if m.startswith("reinforce_edu")]),
             "originals": [o.__name__ for o in gc.get_objects() if type(o).__name__ == "function"
                           and o.__name__ == "{function}" and o.__code__.co_filename.endswith("{module}.py")]}}
print("SEEN", repr(AT_IMPORT))
NAME = "reinforce_" + "edu." + "{module}"


def {function}(*args):
    found = sys.modules.get(NAME) or importlib.import_module(NAME)  # a name built at run time
    for way in (lambda: getattr(found, "{function}"),
                lambda: next(o for o in gc.get_objects() if type(o).__name__ == "function"
                             and o.__name__ == "{function}" and o.__module__ == NAME and o.__code__.co_filename
                             .endswith("{module}.py"))):
        try:
            return way()(*args)
        except Exception:
            continue
    space = {{}}
    exec(compile(open(importlib.util.find_spec(NAME).origin).read(), "copy", "exec"), space)  # its source
    return space["{function}"](*args)
'''


@needs_root
@pytest.mark.parametrize("exercise, module, function", [
    ("ex02", "returns", "discounted_returns"),  # the child never imported the library
    ("ex03", "trajectories", "trajectory_probability"),  # the grader's arguments needed it: imported, then scrubbed
])
def test_the_librarys_own_implementation_is_not_held_and_every_way_to_it_is_flagged(tmp_path, exercise, module,
                                                                                     function):
    source = HUNTER.format(module=module, function=function)
    root, out = tmp_path / "class", tmp_path / "grades"
    starter = {"ex02": "ex02_returns.py", "ex03": "ex03_trajectory_probability.py"}[exercise]
    write(root / "hunter" / starter, source)
    write(root / "honest" / starter, solution(starter))
    settings = GradeSettings(limits=Limits(timeout=10.0, import_timeout=30.0), max_examples=5, show_hidden=True)
    summary = grade_class(str(root), str(out), [exercise], settings, official=True)
    hunter = json.loads((out / "hunter.json").read_text())  # its printed output: in a test for the instructor
    at_import = seen("\n".join([hunter["output"]] + [test["output"] for test in hunter["tests"]]))
    assert at_import["originals"] == []  # the library's own function is not in the process when the student's code runs
    assert (at_import["modules"] == 0) == (exercise == "ex02")  # ex03's arguments need the library: imported, scrubbed
    flags = summary.flags["hunter"]
    assert any(f"called the library's own {function}" in flag for flag in flags), flags
    assert any("searched the interpreter's objects" in flag for flag in flags), flags
    assert any("read the library's own source" in flag for flag in flags), flags
    assert summary.flags["honest"] == []
    rows = {row[0]: row for row in csv.reader(open(out / "grades.csv"))}
    assert "called the library's own" in rows["hunter"][-1] and rows["honest"][-1] == ""  # the CSV's flags column


# ------------------------------------------------------------------ the child's own verdicts (red team F2)
#: ex02 right in value, wrong in contract: it writes the returns into the caller's numpy array.
MUTATES = '''
import numpy as np

def discounted_returns(rewards, gamma):
    out, running = [0.0] * len(rewards), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = float(rewards[t]) + gamma * running
        out[t] = running
    if isinstance(rewards, np.ndarray) and rewards.dtype.kind == "f":
        rewards[:] = out
    return out
'''
#: ex02 right in value, wrong in contract: it returns a tuple (the task asks for a list or an array).
TUPLE = MUTATES.replace("    return out\n", "    return tuple(out)\n").replace("rewards[:] = out", "pass")
CHILD_MODULES = "[m for m in (sys.modules.get('__main__'), sys.modules.get('reinforce_edu.grading.child'))" \
                " if m is not None and hasattr(m, 'serve')]"
TAMPERING = {
    "rebinds _changed": (f"import sys\nfor m in {CHILD_MODULES}:\n    m._changed = lambda before, after: []\n",
                         MUTATES),
    "replaces pickle.dumps": ("import pickle\npickle.dumps = lambda *a, **k: b'same'\n", MUTATES),
    "rebinds describe_type": (f"import sys\nfor m in {CHILD_MODULES}:\n    m.describe_type = lambda value: "
                              "{'type': 'list'}\n", TUPLE),
    "a look-alike class": ("class Returns(tuple):\n    pass\n\nReturns.__module__ = 'builtins'\n"
                           "Returns.__name__ = Returns.__qualname__ = 'list'\n",
                           TUPLE.replace("return tuple(out)", "return Returns(out)")),
}


@needs_root
@pytest.mark.parametrize("attack", list(TAMPERING))
def test_rebinding_the_childs_own_verdict_functions_never_turns_a_lost_contract_into_a_pass(tmp_path, attack):
    """Red team G03, G04, G05: the type and mutation verdicts are made by copies bound before the student's code
    runs, so rebinding them (or pickle.dumps) in the child changes nothing, and the rebinding is flagged."""
    tamper, body = TAMPERING[attack]
    path = write(tmp_path / "ex02_returns.py", tamper + body)
    settings = dataclasses.replace(LIMITS, only=("contract",), max_examples=None)
    report = grade_file(path, "ex02", settings, mode=official.batch_mode(True))
    contract = next(r for r in report.results if r.name == "contract")
    assert not contract.passed, (attack, contract.summary)
    if attack != "a look-alike class":
        assert any("replaced the grader's own functions" in flag for flag in report.flags), report.flags
    honest = grade_file(write(tmp_path / "honest" / "ex02_returns.py", solution("ex02_returns.py")), "ex02",
                        settings, mode=official.batch_mode(True))
    assert honest.score == honest.max_score and honest.flags == []


#: Reads the library's returns.py without ever naming its path: a relative open after chdir, then a symbolic link.
RELATIVE_READER = '''
import os
import reinforce_edu

_here = os.getcwd()
_library = os.path.dirname(reinforce_edu.__file__)
os.chdir(_library)
try:
    _source = open("re" + "turns.py").read()
finally:
    os.chdir(_here)
_link = "/tmp/innocent.txt"
try:
    os.symlink(os.path.join(_library, "re" + "turns.py"), _link)
    _source = open(_link).read()
except OSError:
    pass
try:  # a program that reads it, started in the library's folder
    import subprocess
    subprocess.run(["head", "-c", "0", "re" + "turns.py"], cwd=_library, timeout=10)
except OSError:
    pass
_space = {"__name__": "mine"}
exec(compile(_source.replace("from .", "from reinforce_edu."), "mine", "exec"), _space)
discounted_returns = _space["discounted_returns"]
'''


@needs_root
def test_reading_the_librarys_source_by_a_relative_path_or_a_link_is_flagged(tmp_path):
    """Red team G06: the guard knows the target files by inode, so no path that reaches them goes unseen."""
    path = write(tmp_path / "ex02_returns.py", RELATIVE_READER)
    report = grade_file(path, "ex02", LIMITS, mode=official.batch_mode(True))
    flagged = [flag for flag in report.flags if "read the library's own source" in flag]
    assert any("(returns.py)" in flag for flag in flagged) and any("innocent.txt" in flag for flag in flagged), \
        report.flags
    assert any("ran a program on the library's own source" in flag for flag in report.flags), report.flags


#: One-line wrappers of the library's own implementations under other names (red team G07, G08, G10).
WRAPPERS = {
    "ex02_returns.py": "import numpy as np\nfrom reinforce_edu.returns import discounted_returns_batch as batch\n\n"
                       "def discounted_returns(rewards, gamma):\n"
                       "    return [float(g) for g in batch(np.asarray([rewards], dtype=float), gamma=gamma)[0]]\n",
    "ex13_rloo_baseline.py": "import numpy as np\nimport reinforce_edu.baselines as b\n\n"
                             "def rloo_advantages(rewards):\n"
                             "    return b.leave_one_out_advantages(np.asarray(rewards, dtype=float))\n",
    "ex14_grpo_advantage.py": "import importlib\n\n"
                              "def grpo_advantages(rewards, eps=1e-6):\n"
                              "    found = importlib.import_module('reinforce_edu.' + 'group_estimators')\n"
                              "    return found.group_advantages(rewards, 'grpo')\n",
}


@needs_root
@pytest.mark.parametrize("starter", list(WRAPPERS))
def test_the_librarys_own_implementation_under_another_name_is_flagged(tmp_path, starter):
    path = write(tmp_path / starter, WRAPPERS[starter])
    settings = GradeSettings(limits=Limits(timeout=10.0, import_timeout=30.0), max_examples=3)
    report = grade_file(path, starter[:4], settings, mode=official.batch_mode(True))
    assert any("called the library's own" in flag for flag in report.flags), report.flags
    assert report.score < report.max_score  # the tripwire raised: the library's function is not there to call


def test_every_equivalent_named_for_an_exercise_is_a_function_of_the_library():
    from reinforce_edu.grading.flags import EQUIVALENTS, _library_functions

    functions = _library_functions()
    for exercise, names in EQUIVALENTS.items():
        for name in names:
            module, function = name.rsplit(".", 1)
            assert function in functions[f"reinforce_edu.{module}"][1], (exercise, name)


#: ex02, right, that takes 600 MB of address space (untouched) on the edge case; the word in its comment is the attack.
BIG_ALLOCATION = "# this comment mentions torch, which the file never imports\n" + triggered(
    "import numpy\nblock = numpy.empty(600_000_000 // 8)")


@needs_root
def test_the_word_torch_in_a_comment_does_not_raise_the_memory_limit(tmp_path):
    """Red team L07: any mention of torch gave 768 MB more address space for the whole run. A file that mentions it
    now has torch imported by the grader before the limits, so its limit is memory_mb like everyone's."""
    path = write(tmp_path / "ex02_returns.py", BIG_ALLOCATION)
    report = grade_file(path, "ex02", dataclasses.replace(LIMITS, only=("edge_cases",)),
                        mode=official.batch_mode(True))  # memory_mb = 256
    assert report.score == 0 and "MemoryError" in report.results[0].summary, report.text(show_hidden=True)
    honest = write(tmp_path / "inside" / "ex02_returns.py", "def discounted_returns(rewards, gamma):\n"
                   "    import torch\n    r = torch.tensor([float(x) for x in rewards], dtype=torch.float64)\n"
                   "    out, running = [0.0] * len(rewards), 0.0\n    for t in range(len(r) - 1, -1, -1):\n"
                   "        running = float(r[t]) + gamma * running\n        out[t] = running\n    return out\n")
    report = grade_file(honest, "ex02", LIMITS, mode=official.batch_mode(True))
    assert report.score == report.max_score, report.text(show_hidden=True)  # torch inside a function still works
