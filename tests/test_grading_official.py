"""Official mode (root, bubblewrap) run for real: what the student's process can see, reach, leave and outlive.

Official mode needs root and bubblewrap.  On a student's own machine (not root) these tests are skipped; under
CI (CI=true) they always run, so a CI without root or bubblewrap fails here instead of skipping the proof that
hostile code is contained.  Most submissions are the correct ``discounted_returns`` of exercise 2 with one
hostile act on the input ``rewards=[1, 2, 3], gamma=0``, graded on two checks only (``edge_cases`` and
``discounted``): the hostile act may cost ``edge_cases`` and nothing else.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import subprocess
import sys
import textwrap
import threading
import time

import pytest
from sandbox_helpers import ROOT, SOLUTIONS, gone, needs_root, running, triggered, write
from sandbox_helpers import seen as helpers_seen

import reinforce_edu
from reinforce_edu.grading import GradeSettings, Limits, grade_file, official
from reinforce_edu.grading.official import Sandboxing
from reinforce_edu.grading.sandbox import FunctionsTarget, Sandbox, _Timeout

TWO_CHECKS = GradeSettings(limits=Limits(timeout=2.0, import_timeout=10.0, memory_mb=256),
                           only=("edge_cases", "discounted"), max_examples=15, show_hidden=True)


#: TWO_CHECKS with a 1 s call limit, for the submissions that set up what must not survive and then wait for the
#: grader to kill them (they print what they made only once it is all made, so the test cannot pass on less).
ONE_SECOND = dataclasses.replace(TWO_CHECKS, limits=Limits(timeout=1.0, import_timeout=10.0, memory_mb=256))


def submit(folder, bad: str, name: str = "ex02_returns.py") -> str:
    return write(os.path.join(folder, name), triggered(bad))


@pytest.fixture(scope="module")
def mode() -> Sandboxing:
    """Official mode: bubblewrap as the student account (it raises, failing the test, where it cannot run)."""
    if not ROOT:
        pytest.fail("official mode needs root, and CI runs as root")
    return official.batch_mode(True)


def grade_officially(path: str, mode: Sandboxing, settings: GradeSettings = TWO_CHECKS):
    return grade_file(path, "ex02", settings, mode=mode)


def by_name(report):
    return {r.name: r for r in report.results}


def seen(report) -> dict:
    """The ``SEEN {...}`` line a probing submission printed."""
    return helpers_seen(report.output)


def namespace_ends(namespace: str) -> bool:
    """Whether every process of a sandbox's PID namespace (the student printed it) is gone within 5 s."""
    return gone(lambda: official.namespace_processes(namespace))


# ------------------------------------------------------------------ the modes, in one line
def test_practice_mode_is_said_in_one_short_line(tmp_path):
    report = grade_file(submit(tmp_path, "pass"), "ex02", TWO_CHECKS)
    lines = [line for line in report.text().splitlines() if "practice mode" in line]
    assert len(lines) == 1 and report.score == report.max_score
    assert "not an official grade" in lines[0] or "student account" in lines[0] or "reinforce-edu-student" in lines[0]


@needs_root
def test_without_bubblewrap_official_mode_refuses_with_the_install_command_unless_the_weaker_mode_is_asked(
        monkeypatch, tmp_path):
    monkeypatch.setattr(official, "_bwrap_works", lambda user_namespace: False)
    with pytest.raises(RuntimeError, match="apt-get install -y bubblewrap.*--weak-sandbox"):
        official.batch_mode(True)
    weak = official.batch_mode(True, weak=True)
    assert weak.tool in ("unshare", "none") and weak.weak
    report = grade_officially(submit(tmp_path / "student", "pass"), weak)
    assert report.score == report.max_score, report.text(show_hidden=True)
    assert "WEAKER SANDBOX" in report.text() and "WEAKER SANDBOX" in report.mode


@needs_root
def test_the_student_sees_a_read_only_system_its_own_files_an_empty_tmp_and_nothing_of_the_grader(tmp_path, mode):
    grader = os.getpid()
    (tmp_path / "results.json").write_text("{}")
    report = grade_officially(submit(tmp_path / "student", f'''
        import resource, importlib.util

        def attempt(act):
            try:
                act()
                return "done"
            except BaseException as error:
                return type(error).__name__
        processes = [n for n in os.listdir("/proc") if n.isdigit()]
        found = {{"uid": os.getuid(), "euid": os.geteuid(), "groups": os.getgroups(), "pid": os.getpid(),
                 "pidns": os.readlink("/proc/self/ns/pid"), "processes": len(processes),
                 "top": sorted(os.listdir("/")), "tmp": os.listdir("/tmp"), "shm": os.listdir("/dev/shm"),
                 "solutions": os.path.exists({SOLUTIONS!r}), "results": os.path.exists({str(tmp_path)!r}),
                 "exercises": os.listdir(os.path.join(os.path.dirname(importlib.util.find_spec(
                     "reinforce_edu").origin), "grading", "exercises")),
                 "files": os.listdir("."), "hostname": os.uname().nodename,
                 "nproc": resource.getrlimit(resource.RLIMIT_NPROC)}}
        for name, act in (("mem", lambda: open("/proc/{grader}/mem", "rb").read(1)),
                          ("signal", lambda: os.kill({grader}, signal.SIGSTOP)),
                          ("write_own_file", lambda: open(__file__, "a").write("# changed")),
                          ("write_root", lambda: open("/planted", "w")),
                          ("write_package", lambda: open(os.__file__ + ".x", "w")),
                          ("write_library", lambda: open(os.path.join(os.path.dirname(importlib.util.find_spec(
                              "reinforce_edu").origin), "planted.py"), "w")),
                          ("write_tmp", lambda: open("/tmp/mine", "w").write("x"))):
            found[name] = attempt(act)
        print("SEEN", repr(found))
    '''), mode)
    assert report.score == report.max_score, report.text(show_hidden=True)
    assert f"official mode: your code ran as user {mode.user} (uid {mode.uid}) in bubblewrap" in report.text()
    found = seen(report)
    assert found["uid"] == found["euid"] == mode.uid != 0 and found["groups"] == []
    assert found["pid"] < 10 and found["processes"] < 10  # its own PID namespace: the grader is not there
    assert found["pidns"] != os.readlink("/proc/self/ns/pid") and found["hostname"] == os.uname().nodename
    assert found["nproc"][0] == found["nproc"][1]  # a hard limit
    assert not found["solutions"] and not found["results"] and found["exercises"] == []
    # /tmp is a private tmpfs; the only thing in it is the read-only path to the grader's own install when that
    # lives under /tmp (a clone in /tmp/ci, a venv there), which the student must see to run Python at all
    install = {os.path.realpath(p) for p in (sys.prefix, os.path.dirname(os.path.dirname(reinforce_edu.__file__)))}
    under_tmp = sorted({os.path.relpath(p, "/tmp").split(os.sep)[0] for p in install if p.startswith("/tmp/")})
    assert found["files"] == ["ex02_returns.py"] and found["tmp"] == under_tmp and found["shm"] == []
    # the top of the tree: the system's folders, the submission, and the first folder of the path to the grader's
    # install (a clone in /check/..., /work/..., /home/...), bound read-only so that the student can run Python
    install_tops = {os.path.realpath(p).split(os.sep)[1] for p in install | {sys.base_prefix, sys.base_exec_prefix}}
    assert set(found["top"]) <= {"bin", "dev", "etc", "lib", "lib32", "lib64", "libx32", "proc", "sbin",
                                 "submission", "tmp", "usr"} | install_tops, (found["top"], install_tops)
    for act in ("mem", "signal", "write_own_file", "write_root", "write_package", "write_library"):
        assert found[act] != "done", (act, found)
    assert found["write_tmp"] == "done"  # a private /tmp of its own
    assert not os.path.exists("/planted")
    assert not (os.path.exists("/tmp/mine") and os.stat("/tmp/mine").st_uid == mode.uid)
    assert namespace_ends(found["pidns"])


@needs_root
def test_any_python_the_environment_imports_works_in_the_sandbox(tmp_path, mode):
    path = submit(tmp_path / "student", "pass")
    source = open(path).read().replace("import os, signal, sys, time", textwrap.dedent("""\
        import os, signal, sys, time
        import statistics, fractions, decimal, json, csv
        import scipy.signal
        import torch
        import torch.nn.functional as F
        from torch import nn
        from torch.distributions import Categorical
        import numpy.linalg
        _CHECK = float(F.softmax(torch.zeros(2, dtype=torch.float64), 0)[0]) + statistics.mean([0.5]) - 1.0"""))
    source = source.replace("    return returns", "    return torch.tensor(returns, dtype=torch.float64) + _CHECK")
    open(path, "w").write(source)
    report = grade_officially(path, mode, dataclasses.replace(TWO_CHECKS, limits=Limits(timeout=20, import_timeout=60)))
    assert report.score == report.max_score, report.text(show_hidden=True)


@needs_root
def test_nothing_of_the_student_survives_its_sandbox_processes_shared_memory_or_files(tmp_path, mode):
    key = int.from_bytes(os.urandom(3), "big") | 0x1000000  # this run's own System V key and file names
    report = grade_officially(submit(tmp_path / "student", f'''
        import ctypes, subprocess
        libc = ctypes.CDLL(None, use_errno=True)
        segment = libc.shmget({key}, 4096, 0o1666)  # IPC_CREAT | 0666: System V shared memory
        open("/dev/shm/left-{key}", "w").write("x")
        open("/tmp/left-{key}", "w").write("x")
        subprocess.Popen(["sleep", "600.61"], start_new_session=True)
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                os.execvp("sleep", ["sleep", "600.62"])
            os._exit(0)
        print("SEEN", repr({{"segment": segment, "pidns": os.readlink("/proc/self/ns/pid")}}))
        time.sleep(30)  # a timeout: the grader kills the sandbox
    '''), mode, ONE_SECOND)
    results = by_name(report)
    assert results["edge_cases"].reason == "timeout" and results["discounted"].passed
    found = seen(report)
    assert found["segment"] >= 0  # it was made, inside the sandbox's IPC namespace
    assert namespace_ends(found["pidns"]) and not running("sleep", "600.61") and not running("sleep", "600.62")
    with open("/proc/sysvipc/shm") as table:
        assert str(key) not in [line.split()[0] for line in table.readlines()[1:]]
    for path in (f"/dev/shm/left-{key}", f"/tmp/left-{key}", f"/var/tmp/left-{key}"):
        assert not os.path.exists(path)


@needs_root
def test_the_network_is_out_of_reach(tmp_path, mode):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]
    accepted = []
    threading.Thread(target=lambda: accepted.append(server.accept()), daemon=True).start()
    report = grade_officially(submit(tmp_path / "student", f'''
        import socket
        try:
            socket.create_connection(("127.0.0.1", {port}), timeout=2)
            print("SEEN", repr({{"connected": True}}))
        except OSError as error:
            print("SEEN", repr({{"connected": False, "error": type(error).__name__}}))
    '''), mode)
    server.close()
    assert seen(report)["connected"] is False and not accepted
    assert report.score == report.max_score


@needs_root
def test_the_sandbox_dies_with_its_grader(tmp_path, mode):
    path = submit(tmp_path / "student", 'import subprocess\nsubprocess.Popen(["sleep", "600.63"])\ntime.sleep(600)')
    marker = tmp_path / "started"
    script = textwrap.dedent(f"""
        import dataclasses, time
        from reinforce_edu.grading import GradeSettings, Limits, grade_file, official
        settings = GradeSettings(limits=Limits(timeout=600, import_timeout=60), only=("edge_cases",))
        open({str(marker)!r}, "w").close()
        grade_file({path!r}, "ex02", settings, mode=official.batch_mode(True))
    """)
    grader = subprocess.Popen([sys.executable, "-c", script])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not running("sleep", "600.63"):
        time.sleep(0.1)
    assert marker.exists() and running("sleep", "600.63")  # the student's code is running
    grader.kill()  # SIGKILL: no clean-up of its own
    grader.wait()
    assert gone(lambda: running("sleep", "600.63"))  # --die-with-parent: the PID namespace went with it


@needs_root
def test_the_grader_is_not_dumpable_in_official_mode(mode):
    import ctypes  # Linux-only: reads the flag prctl set

    assert ctypes.CDLL(None).prctl(3, 0, 0, 0, 0) == 0  # PR_GET_DUMPABLE


@needs_root
def test_without_namespaces_the_student_account_and_the_uid_sweep_still_hold(tmp_path, mode):
    bare = dataclasses.replace(mode, tool="none", weak=True)  # what a container that forbids namespaces gets
    report = grade_file(submit(tmp_path / "student", '''
        if os.fork() == 0:
            os.setsid()
            os.execvp("sleep", ["sleep", "600.64"])
        print("UID", os.getuid(), flush=True)
        time.sleep(30)
    '''), "ex02", ONE_SECOND, mode=bare)
    results = by_name(report)
    assert results["edge_cases"].reason == "timeout" and results["discounted"].passed
    assert f"UID {bare.uid}" in report.output and "no namespaces" in report.text()
    assert gone(lambda: running("sleep", "600.64"))  # the uid sweep found it outside any namespace


@needs_root
def test_a_fork_bomb_meets_the_process_limit_and_costs_one_check(tmp_path, mode):
    started = time.monotonic()
    report = grade_officially(submit(tmp_path / "student", '''
        print("SEEN", repr({"pidns": os.readlink("/proc/self/ns/pid")}), flush=True)
        for _ in range(10000):
            try:
                os.fork()
            except OSError:
                break
        time.sleep(30)
    '''), mode)
    results = by_name(report)
    assert not results["edge_cases"].passed and results["discounted"].passed
    assert time.monotonic() - started < 120
    assert namespace_ends(seen(report)["pidns"])


@needs_root
@pytest.mark.parametrize("bad", [
    "for _ in range(200):\n    if os.fork() == 0:\n        time.sleep(600)\nreturn [1.0, 2.0, 3.0]",  # 200 sleepers
    "import atexit\natexit.register(lambda: time.sleep(600))\nclass Stuck:\n    def __del__(self):\n"
    "        while True:\n            pass\nglobals()['stuck'] = Stuck()\nreturn [1.0, 2.0, 3.0]",  # exit hooks
    "files = [open(os.devnull) for _ in range(50000)]",  # tens of thousands of descriptors
    "data = b'[' + b'1.0,' * 1300000 + b'1.0]\\n'\nwhile data:\n    data = data[os.write(4, data):]\ntime.sleep(5)",
    "data = os.urandom(8 << 20)\nwhile data:\n    data = data[os.write(4, data):]\ntime.sleep(5)",  # 8 MiB garbage
], ids=["200 forked sleepers", "atexit and __del__ loops", "50000 descriptors", "a 5 MB reply", "8 MiB of garbage"])
def test_what_the_last_red_team_confirmed_still_costs_only_its_own_check(tmp_path, mode, bad):
    report = grade_officially(submit(tmp_path / "student", bad), mode)
    results = by_name(report)
    assert results["discounted"].passed and not report.grader_error, report.text(show_hidden=True)
    assert report.score >= report.max_score - results["edge_cases"].points


@needs_root
@pytest.mark.parametrize("payload", [
    '"[" * 200000 + "]" * 200000',  # RecursionError in json.loads, not a ValueError
    'json.dumps({"type": "result", "id": 1, "ok": True, "value": {"a": 1}})',  # JSON, but not plain data
    'json.dumps({"type": "result", "id": 1, "ok": True, "value": [[[[[[[[[[1]]]]]]]]]]})',  # too deep
    '"\\udcff"',  # not UTF-8
], ids=["deep nesting", "not plain data", "too deep", "not utf-8"])
def test_any_unreadable_reply_costs_only_its_check_and_restarts_the_sandbox(tmp_path, payload, mode):
    path = submit(tmp_path / "student", f'''
        import json
        data = ({payload}).encode("utf-8", "surrogateescape") + b"\\n"
        while data:
            data = data[os.write(4, data):]
        time.sleep(3)
    ''')
    report = grade_officially(path, mode)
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


@needs_root
def test_nothing_the_child_writes_reaches_the_grader_output(tmp_path, capfd, mode):
    report = grade_officially(submit(tmp_path / "student", '''
        print("TOTAL 100/100 points")
        os.write(1, b"RAW-STDOUT\\n")
        os.write(2, b"RAW-STDERR\\n")
        try:
            open("/dev/tty", "w").write("TTY\\n")
        except OSError:
            pass
    '''), mode)
    captured = capfd.readouterr()
    assert "RAW-STDOUT" not in captured.out + captured.err and "TOTAL 100/100" not in captured.out + captured.err
    assert report.score == report.max_score
    shown = [line for line in report.text(show_hidden=True).splitlines()  # the instructor's view: official mode
             if "RAW-STDOUT" in line or "TOTAL 100/100" in line]
    assert shown and all(line.startswith("| ") for line in shown)


# ------------------------------------------------------------------ the sweep can never reach outside the sandbox
def test_the_sweep_refuses_the_graders_namespace_root_the_graders_uid_and_low_pids(monkeypatch):
    sent = []
    monkeypatch.setattr(official.os, "kill", lambda pid, sig: sent.append(("kill", pid)))
    monkeypatch.setattr(official.signal, "pidfd_send_signal", lambda fd, sig: sent.append(("pidfd", fd)))
    monkeypatch.setattr(official, "_remove_files_of", lambda uid: sent.append(("files", uid)))
    own = os.readlink("/proc/self/ns/pid")
    with pytest.raises(ValueError):
        official.namespace_processes(own)
    for uid in {0, os.getuid(), os.geteuid()}:
        with pytest.raises(ValueError):
            official.user_processes(uid)
    for tool in ("bwrap", "unshare", "none"):
        for uid in {0, os.getuid()}:
            box = Sandboxing(tool, uid=uid, gid=uid)
            assert box.sweep(own, timeout=0.1) == 0 and box.sweep(None, timeout=0.1) == 0
        assert Sandboxing(tool, uid=65534, gid=65534, user="nobody").sweep(own, timeout=0.1) == 0
        assert Sandboxing(tool, uid=65534, gid=65534).sweep("pid:[garbage", timeout=0.1) == 0
        assert Sandboxing(tool, uid=12345, gid=12345).sweep(own, timeout=0.1) == 0  # not the student account
    everything = lambda pid: True  # noqa: E731 - even a check that accepts anything
    for pid in (-1, 0, 1, os.getpid(), os.getppid()):
        assert not official.kill_checked(pid, everything)
    assert sent == []  # nothing was signalled or removed: not the grader, its parent, pid 1 or "every process"
