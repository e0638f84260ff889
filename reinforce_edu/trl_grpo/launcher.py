r"""Starting CPU processes for TRL: the gloo process group, torchrun and a forking launcher, with timeouts that
kill a run and every rank under it (never a hang).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import tempfile
from datetime import timedelta
from pathlib import Path

import psutil
import torch

from ..validation import check_positive_int
from .ranks import WORLD_SIZE_VARIABLES, launched_world_size, process_rank

#: Seconds a rank waits for the others when the process group starts, and in any collective afterwards.
PROCESS_GROUP_TIMEOUT = 120.0
#: Seconds :func:`launch` lets a whole multi-process run take before it kills it.
LAUNCH_TIMEOUT = 600.0
#: Seconds a killed run's processes have to go (and close their output) before :func:`launch` says they did not.
KILL_TIMEOUT = 10.0
#: The module every rank of :func:`launch` runs unless told otherwise: this package's command line.
COMMAND_MODULE = "reinforce_edu.trl_grpo.distributed"


def start_process_group(timeout: float = PROCESS_GROUP_TIMEOUT) -> bool:
    """Start torch.distributed (gloo) for a launched process; False (nothing to do) on one process.

    The process group waits at most ``timeout`` seconds for the other ranks (and in every later collective); a rank
    that cannot reach them raises :class:`RuntimeError` naming the rank, the world size and the address, not a hang.
    Accelerate (and so TRL) then uses this group.
    """
    world = launched_world_size()
    if world == 1 or torch.distributed.is_initialized():
        return world > 1
    where = f"{os.environ.get('MASTER_ADDR', '?')}:{os.environ.get('MASTER_PORT', '?')}"
    try:
        torch.distributed.init_process_group(backend="gloo", timeout=timedelta(seconds=timeout))
    except Exception as error:  # DistStoreError, DistNetworkError, ValueError: one message for all of them
        raise RuntimeError(
            f"rank {process_rank()} of {world} could not start the gloo process group at {where} within {timeout:g} s: "
            f"{type(error).__name__}: {error}") from error
    return True


class LaunchError(RuntimeError):
    """A multi-process run failed or timed out; the message carries the end of its output, ``pids`` the process ids
    of the launcher and of every process under it when it was killed (empty if it ended by itself)."""

    def __init__(self, message: str, pids=()):
        super().__init__(message)
        self.pids = tuple(pids)


def _kill_tree(pid: int) -> list[int]:
    """Kill (SIGKILL) the process ``pid`` and every process under it; returns their ids.

    torchrun starts each rank in a session of its own, so killing the launcher's session is not enough: a rank whose
    agent is gone would wait for its peers until the process-group timeout.  The ranks are found as children
    (psutil, which accelerate requires) before anything is killed.
    """
    try:
        family = psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        family = []
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pid, signal.SIGKILL)  # the launcher and what shares its session
    for child in family:
        with contextlib.suppress(psutil.NoSuchProcess):
            child.kill()
    return [pid, *(child.pid for child in family)]


def _tail(text: str, lines: int = 40) -> str:
    return "\n".join(text.strip().splitlines()[-lines:])


def _launch_environment() -> dict:
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1", "TRL_EXPERIMENTAL_SILENCE": "1"}
    for name in ("RANK", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT", *WORLD_SIZE_VARIABLES):
        environment.pop(name, None)
    return environment


def _run(command: list[str], what: str, timeout: float, logs: str | None = None) -> subprocess.CompletedProcess:
    """Run ``command`` in a session of its own; kill the whole session after ``timeout`` seconds (:class:`LaunchError`),
    and raise :class:`LaunchError` with the end of the ranks' error output (``logs``: torchrun's log directory) or of
    the command's own if it fails."""
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=_launch_environment(), start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        killed = _kill_tree(process.pid)
        try:
            stdout, stderr = process.communicate(timeout=KILL_TIMEOUT)
        except subprocess.TimeoutExpired:  # a process of the run outlived the kill: it still holds the output pipes
            raise LaunchError(f"{what} did not finish within {timeout:g} s, and {KILL_TIMEOUT:g} s after it was killed "
                              f"some of its processes {killed} still held its output", killed) from None
        raise LaunchError(f"{what} did not finish within {timeout:g} s and was killed with its {len(killed) - 1} "
                          f"processes; last output:\n{_tail(stdout + stderr)}", killed) from None
    if process.returncode != 0:
        ranks = sorted(Path(logs).glob("**/stderr.log"), key=lambda path: path.parent.name) if logs else []
        details = "\n".join(f"--- rank {path.parent.name} ---\n{_tail(path.read_text(), 15)}" for path in ranks)
        raise LaunchError(f"{what} failed (exit code {process.returncode}):\n{details or _tail(stderr)}")
    return subprocess.CompletedProcess(command, process.returncode, stdout, stderr)


def launch(arguments: list[str], num_processes: int, *, timeout: float = LAUNCH_TIMEOUT,
           group_timeout: float = PROCESS_GROUP_TIMEOUT, module: str = COMMAND_MODULE) -> subprocess.CompletedProcess:
    """Run ``python -m reinforce_edu.trl_grpo.distributed <arguments>`` on ``num_processes`` CPU processes with
    torchrun (``--standalone``: a free port on this machine), as the README's launch command does.

    After ``timeout`` seconds the run is killed, the launcher and every process under it, and :class:`LaunchError`
    raised; a run that fails raises :class:`LaunchError` with the end of every rank's error output.  Returns the
    completed process (stdout, stderr: rank 0's printed lines are in stdout).  ``module``: what each rank runs
    (``python -m module <arguments>``; this package's command line, :data:`COMMAND_MODULE`, also gets
    ``--group-timeout``).
    """
    num_processes = check_positive_int(num_processes, "num_processes")
    if module == COMMAND_MODULE:
        arguments = ["--group-timeout", str(group_timeout), *arguments]
    with tempfile.TemporaryDirectory() as logs:
        command = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={num_processes}",
                   "--max_restarts=0", "--monitor_interval=0.5", f"--log_dir={logs}", "--redirects=2", "--tee=2",
                   "-m", module, *arguments]
        return _run(command, f"{num_processes}-process run {arguments}", timeout, logs)


def launch_forked(arguments: list[str], process_counts, *, timeout: float = LAUNCH_TIMEOUT,
                  group_timeout: float = PROCESS_GROUP_TIMEOUT) -> subprocess.CompletedProcess:
    """Run ``<arguments>`` on each of ``process_counts`` processes in turn, the ranks forked from one Python process.

    The same ranks as :func:`launch` (torchrun's elastic agent, :func:`torch.distributed.launcher.api.elastic_launch`,
    with ``start_method="fork"``), but the libraries are imported once, in that one process, before any rank starts
    and before it runs any computation; each rank then works with one thread.  On two cores importing torch,
    transformers and TRL costs more than the runs, so the book launches its runs this way.  ``{processes}`` in an
    argument is replaced by each count.  Timeouts and errors as :func:`launch`.
    """
    counts = [check_positive_int(n, "process count") for n in process_counts]
    command = [sys.executable, "-m", "reinforce_edu.trl_grpo.distributed", "--group-timeout", str(group_timeout),
               "fork", "--processes", *map(str, counts), "--", *arguments]
    return _run(command, f"forked runs on {counts} processes of {arguments}", timeout)


_REPORT = re.compile(r"process (\S+) of (\S+)")
#: One write per line: with PYTHONUNBUFFERED set, print() writes each of its pieces at once, and two ranks sharing the
#: launcher's stdout interleave them ("processprocess 0 of 2 1 of 2"), so that one report goes unread.
_REPORT_RANK = ("import os, sys; sys.stdout.write('process %s of %s\\n' % (os.environ.get('RANK'), "
                "os.environ.get('WORLD_SIZE'))); sys.stdout.flush()")


def processes_started_by(launcher: list[str], timeout: float = 120.0) -> list[str]:
    """The processes a launcher starts: ``python -m <launcher...> script`` with a script that prints its rank and
    world size; returns the lines printed ("process 0 of 2", "process None of None" without a world)."""
    with tempfile.TemporaryDirectory() as directory:
        script = Path(directory) / "report_rank.py"
        script.write_text(_REPORT_RANK + "\n")
        environment = {k: v for k, v in os.environ.items() if k not in ("RANK", "LOCAL_RANK", *WORLD_SIZE_VARIABLES)}
        done = subprocess.run([sys.executable, "-m", *launcher, str(script)], capture_output=True, text=True,
                              timeout=timeout, env={**environment, "OMP_NUM_THREADS": "1"}, cwd=directory)
    if done.returncode != 0:
        raise LaunchError(f"{launcher} failed (exit code {done.returncode}):\n{_tail(done.stderr)}")
    # A launcher may prefix a rank's lines (torchrun's "[default0]:" under --tee): read the report wherever it is.
    reports = sorted(f"process {rank} of {size}" for rank, size in _REPORT.findall(done.stdout))
    if not reports:
        raise LaunchError(f"{launcher} exited 0 but no process reported its rank; its output:\n{_tail(done.stdout)}"
                          f"\n{_tail(done.stderr)}")
    return reports
