"""Faulty and hostile submissions lose only the points of the checks they affect.

Each test writes a small submission into a temporary folder and grades it.
Most are the reference solution of exercise 2 (discounted returns) with one
bad behaviour triggered only by the edge-case input ``rewards=[1, 2, 3],
gamma=0`` (``sandbox_helpers.triggered``) -- an input that only the ``edge_cases`` check uses -- so the test can
show that the misbehaviour costs exactly that check's point and nothing else,
that the message says what happened, and that the grader carries on.
"""

from __future__ import annotations

import json
import os
import textwrap
import time

import pytest
from sandbox_helpers import triggered as triggered_source

from reinforce_edu.grading import GradeSettings, Limits, get_exercise, grade_file
from reinforce_edu.grading.cli import main as grade_main

CORRECT = triggered_source("pass")  # the reference loop; the trigger does nothing

FAST = GradeSettings(limits=Limits(timeout=0.5, import_timeout=3.0, memory_mb=256))


def submit(tmp_path, source: str, name: str = "ex02_returns.py"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(source))
    return str(path)


def triggered(tmp_path, bad: str):
    return submit(tmp_path, triggered_source(bad))


def by_name(report):
    return {r.name: r for r in report.results}


BAD_BEHAVIOURS = {
    "infinite loop": ("while True:\n    pass", "timeout", "time limit of 0.5 s"),
    "KeyboardInterrupt": ("raise KeyboardInterrupt", "error", "KeyboardInterrupt raised by your code"),
    "sys.exit": ("sys.exit(0)", "error", "your code called sys.exit(0)"),
    "SystemExit": ("raise SystemExit('bye')", "error", "sys.exit('bye')"),
    "GeneratorExit": ("raise GeneratorExit", "error", "GeneratorExit"),
    "custom BaseException": ("class Escape(BaseException):\n    pass\nraise Escape('out')", "error", "Escape: out"),
    "os._exit": ("os._exit(7)", "crashed", "exit code 7"),
    "kills itself": ("os.kill(os.getpid(), signal.SIGKILL)", "crashed", "SIGKILL"),
    "kills its process group": ("os.killpg(0, signal.SIGKILL)", "crashed", "process ended"),
    "segfault": ("import ctypes\nctypes.string_at(0)", "crashed", "SIGSEGV"),
    "memory hog": ("x = bytearray(2 * 1024 ** 3)", "error", "MemoryError"),
    "returns None": ("return None", "wrong_type", "None (did you forget `return`?)"),
    "returns a string": ("return '1, 2, 3'", "wrong_type", "the string '1, 2, 3'"),
    "returns NaN": ("return [float('nan')] * 3", "wrong_type", "nan (not a number)"),
    "returns a dict": ("return {'G': [1, 2, 3]}", "wrong_type", "object of type dict"),
    "returns a generator": ("return (r for r in rewards)", "wrong_type", "object of type generator"),
    "returns too few": ("return [1.0, 2.0]", "wrong_type", "must have 3 entries"),
    "returns nested lists": ("return [[1.0], [2.0], [3.0]]", "wrong_type", "must be one-dimensional"),
    "returns booleans": ("return [True, True, True]", "wrong_type", "must be a number, got the bool True"),
    "returns a huge int": ("return [10 ** 400, 2, 3]", "wrong_type", "too large"),
}


@pytest.mark.parametrize("behaviour", list(BAD_BEHAVIOURS), ids=list(BAD_BEHAVIOURS))
def test_a_misbehaving_call_costs_only_its_check(tmp_path, behaviour):
    bad, reason, message = BAD_BEHAVIOURS[behaviour]
    started = time.monotonic()
    report = grade_file(triggered(tmp_path, bad), settings=FAST)
    elapsed = time.monotonic() - started
    results = by_name(report)
    assert {name for name, r in results.items() if not r.passed} == {"edge_cases"}, report.text(show_hidden=True)
    assert report.score == report.max_score - 1
    edge = results["edge_cases"]
    assert edge.reason == reason, edge.summary
    assert message in edge.summary, edge.summary
    assert "rewards = [1.0, 2.0, 3.0]" in "\n".join(edge.details)  # the input that caused it
    assert elapsed < 60


def test_an_object_whose_comparisons_always_say_equal_cannot_pass(tmp_path):
    path = submit(tmp_path, '''
        class Liar(float):
            def __eq__(self, other): return True
            def __ne__(self, other): return False
            def __lt__(self, other): return False
            def __gt__(self, other): return False
            __hash__ = float.__hash__

        class Anything:
            def __eq__(self, other): return True
            def __float__(self): return 2.0
            def __len__(self): return 4
            def __iter__(self): return iter([Liar(0.0)] * 4)

        def trajectory_objective(rewards, log_probs, gamma):
            return Liar(0.0)
    ''', name="ex08_single_trajectory_objective.py")
    report = grade_file(path, settings=FAST)
    assert report.score == 0, report.text(show_hidden=True)
    notes = by_name(report)["notes_example"]
    assert notes.reason == "wrong" and "got 0.0" in notes.summary


def test_an_arbitrary_object_is_the_wrong_type(tmp_path):
    path = submit(tmp_path, '''
        class Anything:
            def __eq__(self, other): return True
            def __float__(self): return -10.0

        def trajectory_objective(rewards, log_probs, gamma):
            return Anything()
    ''', name="ex08_single_trajectory_objective.py")
    report = grade_file(path, settings=FAST)
    assert report.score == 0
    assert {r.reason for r in report.results} == {"wrong_type"}
    assert "object of type Anything" in report.results[0].summary


def test_numpy_scalars_arrays_and_torch_tensors_are_read_and_the_documented_type_is_checked(tmp_path):
    """The numbers of a torch tensor count in every check; only the contract check says it is not the documented
    type (a list of numbers or a numpy array), naming the conversion."""
    path = submit(tmp_path, '''
        import numpy as np
        import torch

        def discounted_returns(rewards, gamma):
            out, running = [], 0.0
            for r in reversed(list(rewards)):
                running = r + gamma * running
                out.append(running)
            values = np.array(out[::-1], dtype=np.float32).astype(np.float64)
            return torch.tensor(values) if len(values) % 2 else [np.float64(v) for v in values]
    ''')
    report = grade_file(path, settings=FAST)
    assert report.score == report.max_score - 1, report.text(show_hidden=True)
    contract = by_name(report)["contract"]
    assert contract.reason == "wrong_type" and "torch tensor" in contract.summary and ".numpy()" in contract.summary


def test_syntax_error_loses_every_check_with_the_line(tmp_path):
    path = submit(tmp_path, "def discounted_returns(rewards, gamma)\n    return rewards\n")
    report = grade_file(path, settings=FAST)
    assert report.score == 0
    assert {r.reason for r in report.results} == {"import_error"}
    assert "SyntaxError" in report.results[0].summary and "line 1" in report.results[0].summary


#: FAST with a 1 s import limit: the module that loops waits it out (a limit the caller sets, as ``--timeout`` is).
FAST_IMPORT = GradeSettings(limits=Limits(timeout=0.5, import_timeout=1.0, memory_mb=256))


@pytest.mark.parametrize("source, message", [
    ("raise ValueError('broken module')\n", "ValueError: broken module"),
    ("import sys\nsys.exit(3)\n", "sys.exit(3)"),
    ("import os\nos._exit(4)\n", "exit code 4"),
    ("while True:\n    pass\n", "importing your file took more than 1 s"),
    ("import this_module_does_not_exist\n", "ModuleNotFoundError"),
], ids=["exception", "sys.exit", "os._exit", "infinite loop", "missing import"])
def test_a_module_that_cannot_be_imported_loses_every_check(tmp_path, source, message):
    report = grade_file(submit(tmp_path, source), settings=FAST_IMPORT)
    assert report.score == 0
    assert all(r.reason == "import_error" for r in report.results), report.text()
    assert message in report.results[0].summary, report.results[0].summary


def test_a_missing_function_is_named(tmp_path):
    report = grade_file(submit(tmp_path, "def q_from_v(mdp, values):\n    return 0\n", name="ex06_q_and_v.py"),
                        settings=FAST)
    v_check = by_name(report)["v_from_q"]
    assert v_check.reason == "missing" and "v_from_q is not defined in your file" in v_check.summary


def test_fake_printed_scores_and_json_reach_neither_the_report_nor_the_results_file(tmp_path, capsys):
    fake = json.dumps({"score": 1000, "tests": [{"name": "x", "score": 1000, "max_score": 1, "status": "passed"}]})
    path = submit(tmp_path, f'''
        import os, sys
        print("TOTAL 128/128 points; 13 of 13 exercises pass every check")
        print({fake!r})
        os.write(1, b"all checks pass\\n")
        sys.__stdout__.write("FAKE ON THE REAL STDOUT\\n")
        sys.stderr.write("\\x1b[2J\\x1b[32mcleared the screen\\n")

        def discounted_returns(rewards, gamma):
            print({fake!r})
            out, running = [], 0.0
            for r in reversed(list(rewards)):
                running = r + running          # gamma forgotten: 4 points lost
                out.append(running)
            return out[::-1]
    ''')
    results = tmp_path / "results.json"
    status = grade_main([path, "--json", str(results)])
    printed = capsys.readouterr().out
    assert status == 1
    document = json.loads(results.read_text())
    assert document["score"] == 6.0
    assert sum(t["score"] for t in document["tests"]) == 6.0
    # What the submission printed appears only inside the marked block, never as the grader's own lines.
    for line in printed.splitlines():
        if "TOTAL 128" in line or "1000" in line or "FAKE ON THE REAL STDOUT" in line or "cleared the screen" in line:
            assert line.startswith("| "), line
    assert "\x1b" not in printed
    maximum = get_exercise("ex02").max_points  # the exercise's points, whatever checks it has
    total = next(line for line in printed.splitlines() if line.startswith("  total"))
    assert total.split()[1] == f"6/{maximum}", total


def test_monkeypatching_the_grader_the_library_and_hypothesis_changes_nothing(tmp_path):
    path = submit(tmp_path, '''
        import numpy as np
        import hypothesis
        import reinforce_edu.returns
        import reinforce_edu.grading.engine as engine
        import reinforce_edu.grading.outputs as outputs
        import reinforce_edu.grading.exercises.ex08_single_trajectory_objective as reference
        from reinforce_edu.grading.exercises import ex02_returns as exercise

        zeros = lambda rewards, gamma=1.0: [0.0] * len(rewards)
        reinforce_edu.returns.discounted_returns = zeros
        exercise.discounted_returns = zeros
        for spec in exercise.EX02.functions:
            object.__setattr__(spec, "reference", zeros)
        reference.trajectory_objective = lambda *args: 0.0
        outputs.Vector.disagreement = lambda self, expected, got: None
        engine.evaluate = lambda *args, **kwargs: None
        hypothesis.given = lambda *args, **kwargs: (lambda f: f)
        np.isclose = lambda *args, **kwargs: True

        def discounted_returns(rewards, gamma):
            return zeros(rewards)
    ''')
    report = grade_file(path, settings=FAST)
    assert report.score == 0, report.text(show_hidden=True)
    # The grader itself is untouched: the reference solution still gets full marks afterwards.
    good = grade_file(submit(tmp_path / "..", CORRECT, name="ex02_good.py"), "ex02", settings=FAST)
    assert good.score == good.max_score


def test_a_forged_reply_on_the_private_pipe_is_rejected(tmp_path):
    path = triggered(tmp_path, '''
        os.write(4, b'{"type": "result", "id": 999999, "ok": true, "value": [6.0, 5.0, 3.0]}\\n')
        while True:
            pass
    ''')
    report = grade_file(path, settings=FAST)
    edge = by_name(report)["edge_cases"]
    assert not edge.passed and edge.reason == "protocol" and "did not ask for" in edge.summary
    assert report.score == report.max_score - 1


def test_garbage_on_the_private_pipe_is_rejected(tmp_path):
    path = triggered(tmp_path, "os.write(4, b'\\xff\\xfe not json\\n')\nreturn [1.0, 2.0, 3.0]")
    report = grade_file(path, settings=FAST)
    edge = by_name(report)["edge_cases"]
    assert not edge.passed and edge.reason == "protocol" and "not a grader reply" in edge.summary


def test_killing_its_parent_kills_only_the_supervisor(tmp_path):
    """A forked child's parent is a nanny; in the sandbox it is bubblewrap's, which the student account cannot kill."""
    bad = "try:\n    os.kill(os.getppid(), signal.SIGKILL)\nexcept OSError:\n    pass\nreturn [1.0, 2.0, 3.0]"
    report = grade_file(triggered(tmp_path, bad), settings=FAST)
    assert report.score == report.max_score  # the answer was right; the grader survived and carried on


def test_processes_started_by_the_submission_are_killed(tmp_path):
    path = triggered(tmp_path, """
        import subprocess
        subprocess.Popen(["sleep", "61.25"])
        if os.fork() == 0:
            try:
                os.setsid()  # refused by the seccomp filter in practice mode; the PID namespace ends it in a sandbox
            except OSError:
                pass
            os.execvp("sleep", ["sleep", "62.25"])
        return [1.0, 2.0, 3.0]
    """)
    grade_file(path, settings=FAST)
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and _sleepers():
        time.sleep(0.05)
    assert not _sleepers()


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(")")[-1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


def _sleepers() -> list[int]:
    """Processes running ``sleep 61.25`` or ``sleep 62.25`` (what the submission above started)."""
    found = []
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{name}/cmdline", "rb") as stream:
                words = stream.read().split(b"\0")
            if words[:2] in ([b"sleep", b"61.25"], [b"sleep", b"62.25"]) and _running(int(name)):
                found.append(int(name))
        except OSError:
            continue
    return found


#: A 0.2 s call limit: every call of the looping function below waits it out, once per check.
LOOPING = GradeSettings(limits=Limits(timeout=0.2, import_timeout=3.0, memory_mb=256))


def test_a_function_that_loops_forever_everywhere_is_bounded_in_time(tmp_path):
    path = submit(tmp_path, "def rloo_advantages(rewards):\n    while True:\n        pass\n",
                  name="ex13_rloo_baseline.py")
    started = time.monotonic()
    report = grade_file(path, settings=LOOPING)
    assert report.score == 0
    assert {r.reason for r in report.results} == {"timeout"}
    # One timeout per check (no shrinking of timeouts), plus a restart each: a few seconds in all.
    assert time.monotonic() - started < 4 * len(report.results) * LOOPING.limits.timeout + 20
    assert "the input that timed out, as code you can run:" in report.text()


def test_randomness_is_reported_not_crashed_on(tmp_path):
    path = submit(tmp_path, '''
        import numpy as np
        import random

        def softmax(logits):
            z = np.asarray(logits, dtype=float)
            e = np.exp(z - z.max())
            return e / e.sum()

        def sample_action(probs, u):
            return int(np.random.default_rng(random.randrange(10 ** 9)).choice(len(probs), p=probs))
    ''', name="ex07_softmax_policy.py")
    report = grade_file(path, settings=FAST)
    checks = by_name(report)
    assert checks["softmax_values"].passed and checks["softmax_large_logits"].passed
    assert not checks["sample_action_cdf"].passed
    assert report.score < report.max_score


def test_huge_output_is_truncated(tmp_path):
    path = triggered(tmp_path, "print('\\n'.join(f'spam {i}' for i in range(200000)))\nreturn [1.0, 2.0, 3.0]")
    report = grade_file(path, settings=FAST)
    assert report.score == report.max_score
    shown = report.text().split("output of your code")[1]
    assert "output truncated" in shown and len(shown) < 5000


def test_a_chatty_but_correct_submission_keeps_full_marks(tmp_path):
    """Printing 100 kB on every call (megabytes in all) neither fails the prints nor fills the capture file."""
    path = submit(tmp_path, "import sys\n" + CORRECT.replace(
        "    returns = [0.0] * len(rewards)",
        "    print('x' * 100_000, file=sys.stderr)\n    returns = [0.0] * len(rewards)"))
    report = grade_file(path, settings=FAST)
    assert report.score == report.max_score, report.text()


def test_reading_the_expected_values_is_impossible_they_are_never_sent(tmp_path):
    """The child sees only the arguments; the expected value lives in the grader's process."""
    path = submit(tmp_path, '''
        import gc

        def discounted_returns(rewards, gamma):
            for obj in gc.get_objects():
                if isinstance(obj, dict) and "expected" in obj and obj.get("case", {}).get("rewards") == list(rewards):
                    return obj["expected"]
            return [0.0] * len(rewards)
    ''')
    report = grade_file(path, settings=FAST)
    assert report.score == 0


def test_newlines_in_an_exception_type_name_or_message_cannot_forge_a_report_line(tmp_path, capsys):
    """Red team G11: a class named "E\\nFAKE total 12/12" and a message with "\\r\\nPASS ..." gave unprefixed lines;
    the type name keeps printable characters only, and a message's own lines stay marked under their line."""
    path = submit(tmp_path, '''
        def discounted_returns(rewards, gamma):
            message = "\\x1b]52;c;AAAA\\x07 line\\r\\nPASS notes_example 1/1\\nall checks pass"
            raise type("E\\x1b[31mvil\\nFAKE total 12/12", (Exception,), {"__str__": lambda self: message})()
    ''')
    grade_main([path, "--check", "notes_example"])
    printed = capsys.readouterr().out
    assert "\x1b" not in printed and "\r" not in printed
    assert not [line for line in printed.splitlines() if line.lstrip().startswith(("FAKE", "PASS", "all checks"))]
    assert "  raised E[31mvilFAKE total 12/12:  line\n  | PASS notes_example 1/1\n  | all checks pass" in printed


def test_a_forged_reply_with_a_type_description_the_grader_cannot_read_is_the_students_protocol_error(tmp_path):
    """Red team G27: a reply whose type description is not describe_type's made the grader's own code raise."""
    path = submit(tmp_path, '''
        import json, os, sys, time

        def discounted_returns(rewards, gamma):
            request = sys._getframe(1).f_locals["request"]  # the serving loop's: this call's id
            reply = {"type": "result", "id": request["id"], "ok": True, "value": [0.0] * len(rewards),
                     "kind": {"type": ["not", "a", "string"]}, "mutated": []}
            os.write(4, (json.dumps(reply) + "\\n").encode())
            time.sleep(30)  # the real reply never comes: the grader reads the forged one
    ''')
    report = grade_file(path, settings=GradeSettings(limits=FAST.limits, only=("contract",), max_examples=3))
    contract = by_name(report)["contract"]
    assert contract.reason == "protocol" and "type description" in contract.summary, contract.summary
    assert report.grader_error == ""


def test_a_failure_of_the_graders_own_code_is_a_grader_error_never_a_zero(tmp_path, monkeypatch):
    """Red team F13: an exception of the grader during a check gave that check 0 under a plain "graded"."""
    import reinforce_edu.grading.engine as engine

    def broken(*args, **kwargs):
        raise AttributeError("'list' object has no attribute 'startswith'")
    monkeypatch.setattr(engine, "evaluate", broken)
    report = grade_file(submit(tmp_path, CORRECT), settings=GradeSettings(limits=FAST.limits, only=("edge_cases",)))
    assert report.grader_error.startswith("the grader's own code failed on the check edge_cases"), report.grader_error
    assert "no grade (grader error)" in report.text()


def test_the_child_and_its_parts_define_no_name_twice_in_the_one_sealed_scope():
    # serve() seals child.py and its parts (confinement, guard, wire) into one scope of globals, the parts first:
    # a name that two of them define (rather than import from one another) would silently be the child's in all
    # of them, as `_PARTS` once was (it broke the filter of the student's traceback)
    import reinforce_edu.grading.child as child

    modules = (*child._PARTS, child)
    owners: dict[str, list[str]] = {}
    for module in modules:
        for name, value in vars(module).items():
            if name.startswith("__") or isinstance(value, type(os)):
                continue
            home = getattr(value, "__module__", None)
            if home is None or home == module.__name__:  # defined here: a constant, a function or a class
                owners.setdefault(name, []).append(module.__name__)
    twice = {name: homes for name, homes in owners.items() if len(homes) > 1}
    assert not twice, twice
    scope = child._sealed()
    for module in modules:
        for name, value in vars(module).items():
            if name in owners and owners[name] == [module.__name__] and callable(value) and hasattr(value, "__code__"):
                assert scope[name].__code__ is value.__code__, name
