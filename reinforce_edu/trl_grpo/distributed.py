r"""GRPO on several processes through TRL's own distributed path, checked exactly against one process.

The launch command (CPU processes, ``torch.distributed`` with the gloo backend, offline)::

    torchrun --standalone --nproc_per_node 2 -m reinforce_edu.trl_grpo.distributed train

``accelerate launch --multi_gpu --num_processes 2 -m reinforce_edu.trl_grpo.distributed train`` runs the same
(accelerate hands it to torchrun; on a machine without GPUs the ranks are CPU processes).  ``accelerate launch
--cpu --num_processes 2`` does **not**: its CPU launcher starts one process unless it is given an MPI host file
(``--mpirun_hostfile``), and :func:`launched_world_size` refuses that case with a message instead of training on
one process.  The other reason a naive launch trained 0 steps was the batch: TRL's ``per_device_train_batch_size``
is a per-process number, so keeping chapter 16's value on N processes asks each generation for N times as many
prompts as the dataset has, and TRL's sampler drops the incomplete batch.  :func:`~.train.grpo_config` now gives
each process its share of one fixed global batch (:func:`per_device_batch_size`).

Symbols (chapter 17's)
----------------------
:math:`B` answers in one generation batch (the *global batch*), in groups of :math:`K` answers to one prompt;
:math:`D` processes (data-parallel ranks), :math:`M` gradient accumulation steps (micro-steps per optimizer step),
:math:`S` steps per generation (TRL's ``steps_per_generation``, default :math:`M`); :math:`B/(DS)` answers per
process and micro-step (TRL's ``per_device_train_batch_size``); :math:`n` completion tokens in the generation batch,
:math:`n_c` in micro-batch :math:`c`; :math:`H` = ``max_completion_length``.  One generation batch feeds
:math:`S / M` optimizer steps.

How TRL 1.x splits a generation batch (``trl/trainer/grpo_trainer.py``)
-----------------------------------------------------------------------
1. **Which rows a process holds.**  TRL's ``RepeatSampler`` lists each prompt :math:`K` times in a row; accelerate's
   ``BatchSamplerShard`` hands process :math:`r` the :math:`r`-th consecutive slice of :math:`B/D` rows.  So rank
   :math:`r` holds rows :math:`[rB/D, (r+1)B/D)` of the generation batch (:func:`rank_rows`), and a group may
   straddle two ranks (with :math:`B = 12`, :math:`K = 6` and :math:`D = 3`, rank 1 holds two answers of each
   prompt).
2. **Rewards are gathered before advantages.**  Each rank generates (or the rollout hook supplies) its rows and
   scores them; ``_calculate_rewards`` then gathers the rewards of all ranks in rank order, the group means and
   standard deviations (or the batch standard deviation for ``scale_rewards="batch"``) are computed on the whole
   generation batch, and each rank keeps its slice of the advantages.  An answer's advantage is therefore the
   one-process advantage whatever :math:`D`, :math:`M` and :math:`S`, for every ``scale_rewards``.  The token count
   :math:`n` (``num_items_in_batch``) is gathered too.
3. **Micro-batches.**  Each rank shuffles its rows, deals them to its :math:`S` slices of :math:`B/(DS)` rows (in
   the order of the optimizer steps, each slice sorted by completion length) and an optimizer step runs :math:`M`
   slices.  DDP sums a rank's :math:`M` gradients locally (``no_sync``) and *averages* over the ranks in its
   all-reduce at the last one.
4. **The loss of a micro-batch** :math:`c` (rows :math:`i \in c`, per-token loss :math:`\ell_{i,t}`):
   ``grpo``: :math:`\frac{DS}{BM}\sum_{i} \frac{1}{|o_i|}\sum_t \ell_{i,t}`;
   ``bnpo``: :math:`\frac{1}{M n_c}\sum_{i,t} \ell_{i,t}`;
   ``dr_grpo``: :math:`\frac{DS}{BHM}\sum_{i,t} \ell_{i,t}`;
   ``dapo``: :math:`\frac{DS}{nM}\sum_{i,t} \ell_{i,t}` (its normaliser is ``num_items_in_batch / D * M / S``).

The relation (:func:`factor`)
-----------------------------
Write :math:`g^{(1)}` for the one-process gradient on the whole batch and :math:`g^{(1)}|_c` for the part of it that
comes from the answers of micro-batch :math:`c`.  Summing step 4 over the :math:`M` micro-steps and averaging over
the :math:`D` ranks, the gradient of one optimizer step after DDP's all-reduce is

.. math::

    g^{(D)} = \sum_{c \in \text{step}} \omega_c \, g^{(1)}|_c, \qquad
    \omega_c = \begin{cases} S / M & \text{grpo, dr\_grpo, dapo} \\ n / (D M n_c) & \text{bnpo.} \end{cases}

With :math:`S = M` (the default: one optimizer step per generation) the step holds every answer and ``grpo``,
``dr_grpo`` and ``dapo`` give :math:`g^{(D)} = g^{(1)}` on any number of processes: ``grpo`` and ``dr_grpo`` divide
by the answers of one rank, :math:`B/D`, which DDP's average over :math:`D` ranks turns into :math:`B`; ``dapo``
divides by the gathered count :math:`n/D`, the same way.  ``bnpo`` divides each micro-batch by its own tokens: it
equals :math:`g^{(1)}` only when every micro-batch holds :math:`n / (DM)` tokens.  With :math:`S > M` a step sees
:math:`M / S` of the generation batch and ``grpo``, ``dr_grpo`` and ``dapo`` are means over that part, hence the
:math:`S/M`; ``bnpo`` and ``dapo`` then differ even on one process (``bnpo / dapo`` = :math:`(n/S) / n_c` per
micro-batch with :math:`D = M = 1`).  None of this depends on ``scale_rewards`` (point 2).

:func:`probe` measures it: for one fixed global batch (:func:`uneven_batch`, completions supplied through TRL's
``rollout_func`` hook, so every rank holds its share of the same answers), learning rate 0 (every optimizer step at
the same parameters) and no gradient clipping, it records TRL's gradient after DDP's all-reduce at every optimizer
step and the micro-batches TRL formed; :func:`compare_probe` fits the factors :math:`\omega_c` by least squares on
the library's :math:`g^{(1)}|_c` (chapter 16's :func:`~.crosscheck.library_loss`, float64) and compares them, and the
gradient, with the stated ones.  :data:`TOLERANCE` states the agreement.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import gc
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import uuid
import warnings
from dataclasses import dataclass, field
from datetime import timedelta
from fractions import Fraction
from pathlib import Path

import datasets
import numpy as np
import psutil
import torch
import transformers
from torch.distributed.launcher.api import LaunchConfig, elastic_launch
from transformers import TrainerCallback
from trl import GRPOConfig

from ..sequences import SequenceTask, two_prompt_task
from ..validation import check_choice, check_positive_int
from .crosscheck import (
    CheckModels,
    FixedBatch,
    batch_advantages,
    batch_rewards,
    check_models,
    fixed_batch,
    library_loss,
)
from .model import (
    LOSS_TYPES,
    SCALE_REWARDS,
    make_tokenizer,
    prompt_token_ids,
    sequence_log_probs,
    trainable_parameters,
)
from .ranks import (
    WORLD_SIZE_VARIABLES,
    launched_world_size,
    per_device_batch_size,
    process_rank,
    shared_temporary_directory,
)
from .train import grpo_config, make_trainer, save_reference, train_grpo

#: Seconds a rank waits for the others when the process group starts, and in any collective afterwards.
PROCESS_GROUP_TIMEOUT = 120.0
#: Seconds :func:`launch` lets a whole multi-process run take before it kills it.
LAUNCH_TIMEOUT = 600.0
#: Agreement of TRL's measured gradient with the stated relation, relative to the gradient's largest entry.
#: TRL keeps rewards and advantages in float32 and its log-probability kernel accumulates in float32, even for a
#: float64 model, so its gradients differ from the library's float64 formula by a few float32 epsilons (about 1e-7
#: relative; chapter 16's check on one process finds the same).  1e-5 (about 80 epsilons) leaves a margin for the
#: longer sums of a split batch, and the nearest wrong relation of the comparison (:class:`Comparison`, ``naive``) is
#: at least 100 times farther.
TOLERANCE = 1e-5
#: No activation (gradient) checkpointing, under the name the installed transformers uses (``gradient_checkpointing``
#: became a deprecated alias of ``activation_checkpointing`` in transformers 5.x).
NO_CHECKPOINTING = ({"activation_checkpointing": False} if "activation_checkpointing" in GRPOConfig.__dataclass_fields__
                    else {"gradient_checkpointing": False})
#: transformers' log level on every rank during a run (the Trainer sets it from these): errors only.
QUIET = {"log_level": "error", "log_level_replica": "error"}
#: The comparison's settings besides the number of processes: (gradient_accumulation_steps, steps_per_generation,
#: the scale_rewards to run).  The whole product: every loss type and scale_rewards, on the batch split over the
#: processes only (M = S = 1), with gradient accumulation (M = S = 2) and with two optimizer steps per generation
#: (M = 1, S = 2).
PLAN = ((1, 1, SCALE_REWARDS), (2, 2, SCALE_REWARDS), (1, 2, SCALE_REWARDS))
#: The book's share of :data:`PLAN` (chapter 17 keeps its cells short): every scale_rewards when the batch is only
#: split, ``"group"`` with accumulation and with S > M (the test suite runs the whole plan on two processes).
BOOK_PLAN = ((1, 1, SCALE_REWARDS), (2, 2, ("group",)), (1, 2, ("group",)))


# ------------------------------------------------------------------------------------------- the launcher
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
        stdout, stderr = process.communicate()
        raise LaunchError(f"{what} did not finish within {timeout:g} s and was killed with its {len(killed) - 1} "
                          f"processes; last output:\n{_tail(stdout + stderr)}", killed) from None
    if process.returncode != 0:
        ranks = sorted(Path(logs).glob("**/stderr.log"), key=lambda path: path.parent.name) if logs else []
        details = "\n".join(f"--- rank {path.parent.name} ---\n{_tail(path.read_text(), 15)}" for path in ranks)
        raise LaunchError(f"{what} failed (exit code {process.returncode}):\n{details or _tail(stderr)}")
    return subprocess.CompletedProcess(command, process.returncode, stdout, stderr)


def launch(arguments: list[str], num_processes: int, *, timeout: float = LAUNCH_TIMEOUT,
           group_timeout: float = PROCESS_GROUP_TIMEOUT) -> subprocess.CompletedProcess:
    """Run ``python -m reinforce_edu.trl_grpo.distributed <arguments>`` on ``num_processes`` CPU processes with
    torchrun (``--standalone``: a free port on this machine), as the README's launch command does.

    After ``timeout`` seconds the run is killed, the launcher and every process under it, and :class:`LaunchError`
    raised; a run that fails raises :class:`LaunchError` with the end of every rank's error output.  Returns the
    completed process (stdout, stderr: rank 0's printed lines are in stdout).
    """
    num_processes = check_positive_int(num_processes, "num_processes")
    with tempfile.TemporaryDirectory() as logs:
        command = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={num_processes}",
                   "--max_restarts=0", "--monitor_interval=0.5", f"--log_dir={logs}", "--redirects=2", "--tee=2",
                   "-m", "reinforce_edu.trl_grpo.distributed", "--group-timeout", str(group_timeout), *arguments]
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


def _forked_rank(argv: list[str]) -> int:
    """One forked rank: one thread (the parent imported torch but never computed), then the command; an error is
    printed with its rank before it propagates (the agent reports only that the rank failed)."""
    torch.set_num_threads(1)
    try:
        return main(argv)
    except BaseException:
        print(f"[rank {process_rank()}] " + traceback.format_exc(), file=sys.stderr, flush=True)
        raise


def _fork_runs(process_counts, argv: list[str], timeout: float) -> None:
    """The parent of :func:`launch_forked`: one elastic launch (fork) per count, one after the other."""
    for count in process_counts:
        config = LaunchConfig(min_nodes=1, max_nodes=1, nproc_per_node=count, run_id=str(uuid.uuid4()),
                              rdzv_backend="c10d", rdzv_endpoint="localhost:0", rdzv_configs={"timeout": timeout},
                              max_restarts=0, monitor_interval=0.5, start_method="fork")
        rank_argv = ["--group-timeout", str(timeout), *[a.replace("{processes}", str(count)) for a in argv]]
        elastic_launch(config, _forked_rank)(rank_argv)


# ------------------------------------------------------------------------------------------- the layout
@dataclass(frozen=True)
class ScaleOut:
    """How one generation batch is split: processes D, gradient accumulation steps M, steps per generation S
    (default M).

    ``optimizer_steps`` = S / M optimizer steps per generation; ``per_device(B)`` = B / (D S) answers per process and
    micro-step.
    """

    num_processes: int = 1
    gradient_accumulation_steps: int = 1
    steps_per_generation: int | None = None

    def __post_init__(self):
        check_positive_int(self.num_processes, "num_processes")
        check_positive_int(self.gradient_accumulation_steps, "gradient_accumulation_steps")
        if self.steps_per_generation is None:
            object.__setattr__(self, "steps_per_generation", self.gradient_accumulation_steps)
        check_positive_int(self.steps_per_generation, "steps_per_generation")
        if self.steps_per_generation % self.gradient_accumulation_steps:
            raise ValueError(f"steps_per_generation ({self.steps_per_generation}) must be a multiple of "
                             f"gradient_accumulation_steps ({self.gradient_accumulation_steps}) here, so that a "
                             "generation batch feeds whole optimizer steps")

    @property
    def optimizer_steps(self) -> int:
        return self.steps_per_generation // self.gradient_accumulation_steps

    def per_device(self, global_batch: int) -> int:
        return per_device_batch_size(global_batch, self.num_processes, self.steps_per_generation)



def rank_rows(global_batch: int, scale_out: ScaleOut, rank: int) -> list[int]:
    """The rows of the generation batch that TRL gives process ``rank``: the ``rank``-th slice of B / D rows."""
    share = scale_out.per_device(global_batch) * scale_out.steps_per_generation
    if not 0 <= rank < scale_out.num_processes:
        raise ValueError(f"rank must be in 0..{scale_out.num_processes - 1}, got {rank}")
    return list(range(rank * share, (rank + 1) * share))


def layout_lines(task: SequenceTask, batch: FixedBatch, scale_out: ScaleOut) -> list[str]:
    """One line per rank: its rows, and which answers of which group (prompt) they are."""
    lines = []
    for rank in range(scale_out.num_processes):
        rows = rank_rows(len(batch.prompt_rows), scale_out, rank)
        parts = []
        for group in sorted({row // batch.group_size for row in rows}):
            mine = [row % batch.group_size + 1 for row in rows if row // batch.group_size == group]
            prompt = task.prompts[batch.prompt_rows[group * batch.group_size]].text
            parts.append(f"group {group} ({prompt}) answers {mine[0]}-{mine[-1]} of {batch.group_size}")
        tokens = sum(len(batch.completions[row]) for row in rows)
        lines.append(f"rank {rank}: rows {rows[0]}-{rows[-1]}, {tokens} tokens: " + "; ".join(parts))
    return lines


def uneven_batch(task: SequenceTask | None = None, group_size: int = 6,
                 process_counts=(2, 3)) -> FixedBatch:
    """The first :func:`~.crosscheck.fixed_batch` (seed 0, 1, ...) whose ranks hold different numbers of tokens
    for every count in ``process_counts``: so that a per-rank token normalisation shows."""
    task = two_prompt_task() if task is None else task
    for seed in range(1000):
        batch = fixed_batch(task, group_size, seed)
        size = len(batch.prompt_rows)
        if any(size % n for n in process_counts):
            raise ValueError(f"a batch of {size} answers does not split over {process_counts} processes")
        counts_differ = all(
            len({sum(len(batch.completions[row]) for row in rank_rows(size, ScaleOut(n), r)) for r in range(n)}) == n
            for n in process_counts)
        if counts_differ:
            return batch
    raise ValueError(f"no batch among 1000 seeds gives every rank a different token count for {process_counts}")


# ------------------------------------------------------------------------------------------- the relation
#: The stated relation of each loss type (module docstring), in words.
RELATIONS = {
    "grpo": "S/M x g1 on the step's answers (= g1 when S = M)",
    "dr_grpo": "S/M x g1 on the step's answers (= g1 when S = M)",
    "dapo": "S/M x g1 on the step's answers (= g1 when S = M)",
    "bnpo": "n/(D M n_c) x g1 on micro-batch c's answers",
}


def factor(loss_type: str, scale_out: ScaleOut, total_tokens: int, micro_tokens: int) -> Fraction:
    r"""The factor :math:`\omega_c` of micro-batch :math:`c` (``micro_tokens`` = :math:`n_c`) in
    :math:`g^{(D)} = \sum_c \omega_c g^{(1)}|_c`: :math:`S/M` for grpo, dr_grpo and dapo, :math:`n / (D M n_c)`
    for bnpo (module docstring)."""
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    if loss_type == "bnpo":
        return Fraction(total_tokens, scale_out.num_processes * scale_out.gradient_accumulation_steps * micro_tokens)
    return Fraction(scale_out.steps_per_generation, scale_out.gradient_accumulation_steps)


def one_process_part(models: CheckModels, tokenizer, task: SequenceTask, batch: FixedBatch, loss_type: str,
                     scale_rewards: str, beta: float, rows) -> np.ndarray:
    r""":math:`g^{(1)}|_c`: the gradient of the one-process loss on the whole batch, counting only the tokens of
    ``rows`` (float64, on-policy: old = current).  Built from :func:`~.crosscheck.library_loss` with the other rows
    masked out and the whole batch's normaliser kept (``grpo``: :math:`1/B` per answer; ``dr_grpo``: :math:`1/(BH)`;
    ``bnpo`` and ``dapo``: :math:`1/n`)."""
    prompts = [prompt_token_ids(tokenizer, task, p) for p in batch.prompt_rows]
    logps, mask = sequence_log_probs(models.current, prompts, [list(c) for c in batch.completions],
                                     tokenizer.pad_token_id)
    with torch.no_grad():
        ref = sequence_log_probs(models.reference, prompts, [list(c) for c in batch.completions],
                                 tokenizer.pad_token_id)[0]
    advantages = batch_advantages(batch_rewards(task, batch), batch.group_size, scale_rewards)
    keep = torch.zeros(len(batch.prompt_rows), 1, dtype=mask.dtype)
    keep[list(rows)] = 1
    kind, tokens = ("dapo", float(mask.sum())) if loss_type in ("bnpo", "dapo") else (loss_type, None)
    loss = library_loss(logps, logps.detach(), ref, mask * keep, advantages, kind, beta,
                        max_completion_length=task.max_length, dapo_tokens=tokens)
    grads = torch.autograd.grad(loss, trainable_parameters(models.current))
    return torch.cat([g.reshape(-1) for g in grads]).double().numpy()


# ------------------------------------------------------------------------------------------- one rank's probe
@dataclass
class MicroBatch:
    """One micro-step of one rank: the optimizer step it belongs to and the rows (of the generation batch) in it."""

    step: int
    rank: int
    rows: list[int]


@dataclass
class Probe:
    """What one TRL run of the comparison recorded (merged over the ranks).

    ``gradients[k]``: the flat gradient after DDP's all-reduce before optimizer step ``k`` (rank 0's; ``rank_spread``
    is the largest difference between any rank's and rank 0's, 0 when DDP did its job); ``micro_batches``: every
    rank's micro-steps; ``advantages[i]``: the advantage TRL gave row ``i`` of the generation batch;
    ``total_tokens``: TRL's gathered ``num_items_in_batch``.
    """

    loss_type: str
    scale_rewards: str
    scale_out: ScaleOut
    gradients: list[np.ndarray]
    micro_batches: list[MicroBatch]
    advantages: np.ndarray
    total_tokens: int
    rank_spread: float = 0.0
    layout: list[str] = field(default_factory=list)


class _GradientRecorder(TrainerCallback):
    """Keeps a copy of the flat gradient just before every optimizer step (after clipping, here none)."""

    def __init__(self):
        self.gradients: list[np.ndarray] = []

    def on_pre_optimizer_step(self, args, state, control, model=None, **kwargs):
        self.gradients.append(torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1)
                                         for p in trainable_parameters(model)]).double().numpy().copy())


def _row_key(prompt_ids, prompt_mask, completion_ids, completion_mask):
    return (tuple(int(t) for t, m in zip(prompt_ids, prompt_mask) if m),
            tuple(int(t) for t, m in zip(completion_ids, completion_mask) if m))


def _all_gather(value):
    if not torch.distributed.is_initialized():
        return [value]
    out = [None] * torch.distributed.get_world_size()
    torch.distributed.all_gather_object(out, value)
    return out


def probe(task: SequenceTask, batch: FixedBatch, models: CheckModels, loss_type: str, scale_rewards: str,
          scale_out: ScaleOut, beta: float = 0.04, seed: int = 0, reference_saved: bool = False) -> Probe:
    """Run TRL's training loop for one generation of ``batch`` on this process's share and record it (every rank
    calls this together; on one process, without a launcher, it is the one-process run).

    Learning rate 0 (each optimizer step at the same parameters), no gradient clipping, no dataset shuffling (the
    prompts come in order, so row ``i`` of the generation batch is ``batch``'s row ``i``); plain SGD and no gradient
    checkpointing, which change nothing in a gradient taken before the first step and save time; the completions are
    supplied by TRL's ``rollout_func`` hook, which checks that TRL asks this rank for the prompts of
    :func:`rank_rows`.  The trainer's model is a copy of ``models.current``; ``models.reference`` is the KL reference,
    saved for TRL to load unless ``reference_saved`` (already saved where its config points, by :func:`probe_all`).
    """
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    check_choice(scale_rewards, "scale_rewards", SCALE_REWARDS)
    world, rank = launched_world_size(), process_rank()
    if world != scale_out.num_processes:
        raise ValueError(f"scale_out has num_processes={scale_out.num_processes} but this run has {world} processes")
    tokenizer = make_tokenizer(task)
    size = len(batch.prompt_rows)
    prompts = [prompt_token_ids(tokenizer, task, p) for p in batch.prompt_rows]
    row_of = {(tuple(prompts[i]), tuple(batch.completions[i])): i for i in range(size)}
    if len(row_of) != size:
        raise ValueError("every (prompt, completion) pair of the batch must be distinct, to find its row again")
    mine = rank_rows(size, scale_out, rank)

    def rollout(prompt_texts, trainer):
        expected = [task.prompts[batch.prompt_rows[i]].text for i in mine]
        if list(prompt_texts) != expected:
            raise RuntimeError(f"rank {rank}: TRL asked for prompts {list(prompt_texts)}, expected rows {mine} "
                               f"({expected}); TRL's layout is not the one this module states")
        return {"prompt_ids": [prompts[i] for i in mine], "completion_ids": [list(batch.completions[i]) for i in mine],
                "logprobs": None}

    gradients = _GradientRecorder()
    micro: list[MicroBatch] = []
    scored: dict = {}
    model = copy.deepcopy(models.current)
    with shared_temporary_directory() as directory:
        if beta != 0.0:
            if not reference_saved:
                save_reference(models.reference, os.path.join(directory, "reference"))
            model.config._name_or_path = models.reference.config._name_or_path
        args = grpo_config(
            task, directory, loss_type=loss_type, scale_rewards=scale_rewards, group_size=batch.group_size,
            prompts_per_step=size // batch.group_size, beta=beta, steps=scale_out.optimizer_steps, learning_rate=0.0,
            max_grad_norm=0.0, shuffle_dataset=False, seed=seed, optim="sgd", **NO_CHECKPOINTING, **QUIET,
            gradient_accumulation_steps=scale_out.gradient_accumulation_steps,
            steps_per_generation=scale_out.steps_per_generation)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*rollout_func.*")
            trainer = make_trainer(model, tokenizer, task, args, callbacks=[gradients], rollout_func=rollout)
        if beta != 0.0:
            trainer.ref_model.to(models.reference.dtype)
        generate, compute_loss = trainer._generate_and_score_completions, trainer.compute_loss

        def record_generation(inputs):
            output = generate(inputs)
            scored["advantages"] = output["advantages"].double().tolist()
            scored["tokens"] = int(output["num_items_in_batch"])
            return output

        def record_micro_batch(model_, inputs, *args_, **kwargs):
            rows = [row_of[_row_key(*columns)] for columns in zip(inputs["prompt_ids"].tolist(),
                                                                   inputs["prompt_mask"].tolist(),
                                                                   inputs["completion_ids"].tolist(),
                                                                   inputs["completion_mask"].tolist())]
            micro.append(MicroBatch(int(trainer.state.global_step), rank, rows))
            return compute_loss(model_, inputs, *args_, **kwargs)

        trainer._generate_and_score_completions = record_generation
        trainer.compute_loss = record_micro_batch
        trainer.train()
    everyone = _all_gather((gradients.gradients, micro, scored))
    advantages = np.zeros(size)
    for r, (_, _, rank_scored) in enumerate(everyone):
        advantages[rank_rows(size, scale_out, r)] = rank_scored["advantages"]
    spread = max(float(np.max(np.abs(g - g0))) for grads, _, _ in everyone
                 for g, g0 in zip(grads, gradients.gradients))
    return Probe(loss_type, scale_rewards, scale_out, everyone[0][0], [m for _, ms, _ in everyone for m in ms],
                 advantages, everyone[0][2]["tokens"], spread, layout_lines(task, batch, scale_out))


def probe_all(task: SequenceTask, batch: FixedBatch, models: CheckModels, plan=PLAN, loss_types=LOSS_TYPES,
              beta: float = 0.04) -> list[Probe]:
    """:func:`probe` for every (M, S, scale_rewards) of ``plan`` and every ``loss_type``, on this launch's processes.

    The objects alive before the runs are left out of the garbage collector's passes meanwhile (``gc.freeze``):
    accelerate collects garbage after every run, and with transformers and TRL loaded that pass alone costs more than
    the run's forward and backward passes.
    """
    world = launched_world_size()
    gc.collect()
    gc.freeze()
    try:
        with shared_temporary_directory() as directory:  # the KL reference, saved once for all the runs
            save_reference(models.reference, os.path.join(directory, "reference"))
            return [probe(task, batch, models, lt, sr, ScaleOut(world, m, s), beta, reference_saved=True)
                    for m, s, scales in plan for lt in loss_types for sr in scales]
    finally:
        gc.unfreeze()


def _plan_arguments(plan) -> list[str]:
    return [f"{m}:{s}:{','.join(scales)}" for m, s, scales in plan]


def _parse_plan(entries) -> tuple:
    plan = []
    for entry in entries:
        m, s, scales = entry.split(":")
        for scale in scales.split(","):
            check_choice(scale, "scale_rewards", SCALE_REWARDS)
        plan.append((int(m), int(s), tuple(scales.split(","))))
    return tuple(plan)


# ------------------------------------------------------------------------------------------- measured vs stated
@dataclass(frozen=True)
class Comparison:
    """One row of the comparison: a TRL setting on one scale-out, against the stated relation.

    ``predicted``/``measured``: the factors :math:`\\omega_c` of every micro-batch of every optimizer step (stated,
    and fitted by least squares to TRL's gradient); ``error``: :math:`\\max |g - \\sum_c \\omega_c g^{(1)}|_c| /
    \\max |g|` over the steps with the stated factors; ``naive``: the same with every :math:`\\omega_c = 1` (the
    belief "the split changes nothing"); ``advantage_error``: the largest difference between TRL's advantages and
    the one-process ones.
    """

    loss_type: str
    scale_rewards: str
    scale_out: ScaleOut
    predicted: tuple[Fraction, ...]
    measured: tuple[float, ...]
    micro_tokens: tuple[int, ...]
    total_tokens: int
    error: float
    factor_error: float
    naive: float
    advantage_error: float
    rank_spread: float

    @property
    def holds(self) -> bool:
        return self.error <= TOLERANCE and self.advantage_error <= TOLERANCE and self.rank_spread == 0.0

    def as_row(self) -> dict:
        return {"loss_type": self.loss_type, "scale_rewards": self.scale_rewards,
                "D": self.scale_out.num_processes, "M": self.scale_out.gradient_accumulation_steps,
                "S": self.scale_out.steps_per_generation, "relation": RELATIONS[self.loss_type],
                "tokens n_c": ", ".join(map(str, self.micro_tokens)),
                "stated ω_c": ", ".join(str(f) for f in self.predicted),
                "measured ω_c": ", ".join(f"{f:.6f}" for f in self.measured),
                "error": self.error, "naive": self.naive, "holds": self.holds}


def compare_probe(task: SequenceTask, batch: FixedBatch, models: CheckModels, measured: Probe,
                  beta: float = 0.04, tokenizer=None, parts: dict | None = None) -> Comparison:
    """Measured (a :class:`Probe`) against the stated relation :math:`g^{(D)} = \\sum_c \\omega_c g^{(1)}|_c`, per
    optimizer step.

    ``parts`` (optional) keeps the :math:`g^{(1)}|_c` already computed, by (loss_type, scale_rewards, rows).
    """
    tokenizer = make_tokenizer(task) if tokenizer is None else tokenizer
    parts = {} if parts is None else parts

    def part(rows):
        key = (measured.loss_type, measured.scale_rewards, tuple(sorted(rows)))
        if key not in parts:
            parts[key] = one_process_part(models, tokenizer, task, batch, measured.loss_type, measured.scale_rewards,
                                          beta, rows)
        return parts[key]

    total = sum(len(c) for c in batch.completions)
    if measured.total_tokens != total:
        raise RuntimeError(f"TRL counted {measured.total_tokens} tokens in the batch, the batch has {total}")
    one = batch_advantages(batch_rewards(task, batch), batch.group_size, measured.scale_rewards)
    predicted, fitted, tokens, errors, naive = [], [], [], [], []
    for step, gradient in enumerate(measured.gradients):
        cells = [m for m in measured.micro_batches if m.step == step]
        pieces = np.stack([part(m.rows) for m in cells], axis=1)
        n_c = [sum(len(batch.completions[i]) for i in m.rows) for m in cells]
        f = [factor(measured.loss_type, measured.scale_out, total, n) for n in n_c]
        scale = np.max(np.abs(gradient))
        errors.append(np.max(np.abs(gradient - pieces @ np.array([float(x) for x in f]))) / scale)
        naive.append(np.max(np.abs(gradient - pieces.sum(axis=1))) / scale)
        fitted += list(np.linalg.lstsq(pieces, gradient, rcond=None)[0])
        predicted += f
        tokens += n_c
    factor_error = max(abs(a - float(b)) / float(b) for a, b in zip(fitted, predicted))
    return Comparison(measured.loss_type, measured.scale_rewards, measured.scale_out, tuple(predicted),
                      tuple(float(x) for x in fitted), tuple(tokens), total, float(max(errors)), float(factor_error),
                      float(max(naive)), float(np.max(np.abs(measured.advantages - one))), measured.rank_spread)


def comparison_rows(task: SequenceTask, batch: FixedBatch, models: CheckModels, probes, beta: float = 0.04):
    """:func:`compare_probe` for each probe, as :class:`Comparison` records."""
    tokenizer, parts = make_tokenizer(task), {}
    return [compare_probe(task, batch, models, p, beta, tokenizer, parts) for p in probes]


def comparison_markdown(comparisons, collapse_scale_rewards: bool = False) -> str:
    """A Markdown table of :class:`Comparison` rows: one per setting, or, with ``collapse_scale_rewards``, one per
    loss type and scale-out (no ``scale_rewards`` column), with the largest ``error`` and the smallest ``naive``
    over its ``scale_rewards``."""
    groups: dict = {}
    for c in comparisons:
        key = (c.loss_type, c.scale_out) if collapse_scale_rewards else (c.loss_type, c.scale_out, c.scale_rewards)
        groups.setdefault(key, []).append(c)
    head = ["loss_type", *([] if collapse_scale_rewards else ["scale_rewards"]), "D", "M", "S", "tokens n_c",
            "stated ω_c", "measured ω_c", "error", "naive"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cs in groups.values():
        c = max(cs, key=lambda x: x.error)
        so = c.scale_out
        cells = [c.loss_type, *([] if collapse_scale_rewards else [c.scale_rewards]), so.num_processes,
                 so.gradient_accumulation_steps, so.steps_per_generation, ", ".join(map(str, c.micro_tokens)),
                 ", ".join(str(f) for f in c.predicted), ", ".join(f"{f:.6f}" for f in c.measured),
                 f"{max(x.error for x in cs):.1e}", f"{min(x.naive for x in cs):.1e}"]
        lines.append("| " + " | ".join(str(x).replace("_", "\\_") if i == 0 else str(x)
                                      for i, x in enumerate(cells)) + " |")
    return "\n".join(lines)


_REPORT_RANK = "import os; print('process', os.environ.get('RANK'), 'of', os.environ.get('WORLD_SIZE'), flush=True)"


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
    return sorted(line for line in done.stdout.splitlines() if line.startswith("process "))


# ------------------------------------------------------------------------------------------- the runs
def comparison_setup(seed: int = 0, group_size: int = 6):
    """The comparison's task, batch and float64 models: ``two_prompt_task()``, :func:`uneven_batch` and
    :func:`~.crosscheck.check_models` (``seed``)."""
    task = two_prompt_task()
    return task, uneven_batch(task, group_size), check_models(task, seed)


def _save(path, payload):
    Path(path).write_bytes(json.dumps(payload).encode())


def _probe_payload(p: Probe) -> dict:
    return {"loss_type": p.loss_type, "scale_rewards": p.scale_rewards,
            "scale_out": [p.scale_out.num_processes, p.scale_out.gradient_accumulation_steps,
                          p.scale_out.steps_per_generation],
            "gradients": [g.tolist() for g in p.gradients],
            "micro_batches": [[m.step, m.rank, m.rows] for m in p.micro_batches],
            "advantages": p.advantages.tolist(), "total_tokens": p.total_tokens, "rank_spread": p.rank_spread,
            "layout": p.layout}


def _probe_from_payload(d: dict) -> Probe:
    return Probe(d["loss_type"], d["scale_rewards"], ScaleOut(*d["scale_out"]),
                 [np.array(g) for g in d["gradients"]], [MicroBatch(*m) for m in d["micro_batches"]],
                 np.array(d["advantages"]), d["total_tokens"], d["rank_spread"], d["layout"])


@dataclass(frozen=True)
class DistributedRun:
    """A GRPO training run on ``num_processes`` processes.

    ``expected_rewards[k]``: the exact J after ``k`` optimizer steps (the same on every rank: ``rank_spread`` is the
    largest difference); ``per_device``/``global_batch``: answers per process per step and in all;
    ``first_step``: per rank, the rows it held in the first generation (prompt, completion, reward, advantage).
    """

    num_processes: int
    loss_type: str
    scale_rewards: str
    per_device: int
    global_batch: int
    group_size: int
    expected_rewards: np.ndarray
    rank_spread: float
    first_step: list[list[dict]]
    stdout: str = field(default="", repr=False)


def train_rank(task: SequenceTask, *, loss_type: str = "dapo", scale_rewards: str = "group", steps: int = 10,
               group_size: int = 6, learning_rate: float = 0.01, seed: int = 0) -> dict:
    """:func:`~.train.train_grpo` on this process (one rank of a launch), recording the first generation's layout.

    Returns a dict (rank 0's view, merged over the ranks) for :class:`DistributedRun`.
    """
    tokenizer = make_tokenizer(task)
    first: list[dict] = []

    def record(trainer):
        generate = trainer._generate_and_score_completions

        def recorded(inputs):
            output = generate(inputs)
            if not first:
                completions = [[int(t) for t, m in zip(ids, mask) if m] for ids, mask in
                               zip(output["completion_ids"].tolist(), output["completion_mask"].tolist())]
                for x, ids, advantage in zip(inputs, completions, output["advantages"].tolist()):
                    first.append({"prompt": x["prompt"], "completion": tokenizer.decode(ids),
                                  "reward": task.reward(int(x["prompt_id"]), ids), "advantage": advantage})
            return output
        trainer._generate_and_score_completions = recorded

    run = train_grpo(task, loss_type=loss_type, scale_rewards=scale_rewards, steps=steps, group_size=group_size,
                     learning_rate=learning_rate, seed=seed, on_trainer=record, **QUIET)
    everyone = _all_gather((run.expected_rewards.tolist(), first))
    curves = np.array([c for c, _ in everyone])
    world = launched_world_size()
    global_batch = group_size * len(task.prompts)
    return {"num_processes": world, "loss_type": loss_type, "scale_rewards": scale_rewards,
            "per_device": per_device_batch_size(global_batch, world), "global_batch": global_batch,
            "group_size": group_size, "expected_rewards": curves[0].tolist(),
            "rank_spread": float(np.max(np.abs(curves - curves[0]))), "first_step": [f for _, f in everyone]}


def train_report(run: DistributedRun) -> str:
    """The lines the ``train`` command prints: the batch, the layout of the first step, the exact J."""
    lines = [f"GRPO ({run.loss_type}, scale_rewards={run.scale_rewards}) on {run.num_processes} process(es), "
             "torch.distributed gloo on the CPU",
             f"global batch: {run.global_batch} answers = {run.global_batch // run.group_size} prompts x groups of "
             f"{run.group_size}; per process: {run.per_device} answers (TRL's per_device_train_batch_size)",
             "first step: each rank scores its own rows, TRL gathers all the rewards, computes the group advantages "
             "on the whole batch and gives each rank its slice:"]
    row = 0
    for rank, rows in enumerate(run.first_step):
        described = ", ".join(f"{r['prompt']}{r['completion']!r}->{r['reward']:.2f}/{r['advantage']:+.2f}"
                              for r in rows)
        lines.append(f"  rank {rank}, rows {row}-{row + len(rows) - 1} (prompt answer -> reward/advantage): "
                     f"{described}")
        row += len(rows)
    j = run.expected_rewards
    lines.append(f"exact J: {j[0]:.4f} at the start, {j.max():.4f} at best, {j[-1]:.4f} after {len(j) - 1} steps "
                 f"(the largest difference between two ranks' J: {run.rank_spread:.1e})")
    lines.append(f"J rose from {j[0]:.4f} to {j.max():.4f}" if j.max() > j[0] else "J did not rise")
    return "\n".join(lines)


def _run_from_payload(d: dict, stdout: str = "") -> DistributedRun:
    return DistributedRun(d["num_processes"], d["loss_type"], d["scale_rewards"], d["per_device"], d["global_batch"],
                          d["group_size"], np.array(d["expected_rewards"]), d["rank_spread"], d["first_step"], stdout)


def probe_on_processes(process_counts, plan=PLAN, *, loss_types=LOSS_TYPES, train_steps: int = 0,
                       fork: bool = False, timeout: float = LAUNCH_TIMEOUT) -> dict:
    """:func:`probe_all` (and, with ``train_steps > 0``, first a training run: :func:`train_rank`) on each of
    ``process_counts`` processes (one count or several): ``{count: (probes, run)}``, ``run`` None without training.

    Launched with torchrun (:func:`launch`, one launch per count) or, with ``fork``, from one forking process
    (:func:`launch_forked`).
    """
    counts = [process_counts] if isinstance(process_counts, int) else list(process_counts)
    with tempfile.TemporaryDirectory() as directory:
        out = os.path.join(directory, "compare-{processes}.json")
        arguments = ["compare", "--output", out, "--plan", *_plan_arguments(plan), "--loss-types", *loss_types]
        if train_steps:
            arguments += ["--train-steps", str(train_steps)]
        if fork:
            done = dict.fromkeys(counts, launch_forked(arguments, counts, timeout=timeout))
        else:
            done = {n: launch([a.replace("{processes}", str(n)) for a in arguments], n, timeout=timeout)
                    for n in counts}
        records = {n: json.loads(Path(out.replace("{processes}", str(n))).read_text()) for n in counts}
    return {n: ([_probe_from_payload(p) for p in record["probes"]],
                _run_from_payload(record["train"], done[n].stdout) if record.get("train") else None)
            for n, record in records.items()}


# ------------------------------------------------------------------------------------------- command line
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m reinforce_edu.trl_grpo.distributed",
        description="GRPO with TRL on several CPU processes; start it with "
                    "`torchrun --standalone --nproc_per_node N -m reinforce_edu.trl_grpo.distributed ...`.")
    parser.add_argument("--group-timeout", type=float, default=PROCESS_GROUP_TIMEOUT,
                        help="seconds to wait for the other ranks (process group start and every collective)")
    commands = parser.add_subparsers(dest="command", required=True)
    train = commands.add_parser("train", help="train the two-prompt task and print the layout and the exact J")
    train.add_argument("--loss-type", default="dapo", choices=LOSS_TYPES)
    train.add_argument("--scale-rewards", default="group", choices=SCALE_REWARDS)
    train.add_argument("--steps", type=int, default=10)
    train.add_argument("--group-size", type=int, default=6)
    train.add_argument("--learning-rate", type=float, default=0.01)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--output", help="write the run's record (JSON) here (rank 0)")
    compare = commands.add_parser("compare", help="the gradient after DDP's all-reduce on one fixed batch, for "
                                                  "every loss_type and scale_rewards")
    compare.add_argument("--output", required=True, help="write the probes (JSON) here (rank 0)")
    compare.add_argument("--plan", nargs="+", default=_plan_arguments(PLAN),
                         help="gradient_accumulation_steps:steps_per_generation:scale_rewards,... entries")
    compare.add_argument("--loss-types", nargs="+", default=list(LOSS_TYPES), choices=LOSS_TYPES)
    compare.add_argument("--train-steps", type=int, default=0, help="first train this many steps (as `train`)")
    fork = commands.add_parser("fork", help="run a command on several process counts, the ranks forked from this "
                                            "process (the book's launcher: libraries imported once)")
    fork.add_argument("--processes", nargs="+", type=int, required=True)
    fork.add_argument("rank_command", nargs=argparse.REMAINDER, help="-- then the command each rank runs")
    return parser


def _quiet() -> None:
    """Keep the command's output to its report: transformers' and datasets' advice and progress bars off."""
    transformers.utils.logging.set_verbosity_error()
    transformers.utils.logging.disable_progress_bar()
    datasets.disable_progress_bars()
    warnings.filterwarnings("ignore", category=UserWarning)
    warnings.filterwarnings("ignore", category=FutureWarning)


def main(argv=None) -> int:
    """The command line (``--help``); run by every rank of a launch."""
    arguments = _parser().parse_args(argv)
    _quiet()
    if arguments.command == "fork":
        _fork_runs(arguments.processes, [a for a in arguments.rank_command if a != "--"], arguments.group_timeout)
        return 0
    start_process_group(arguments.group_timeout)
    rank, world = process_rank(), launched_world_size()
    task = two_prompt_task()
    started = time.perf_counter()
    if arguments.command == "train":
        record = train_rank(task, loss_type=arguments.loss_type, scale_rewards=arguments.scale_rewards,
                            steps=arguments.steps, group_size=arguments.group_size,
                            learning_rate=arguments.learning_rate, seed=arguments.seed)
        if rank == 0:
            print(train_report(_run_from_payload(record)), flush=True)
            if arguments.output:
                _save(arguments.output, record)
    else:
        payload = {}
        if arguments.train_steps:
            payload["train"] = train_rank(task, steps=arguments.train_steps)
        _, batch, models = comparison_setup()
        probes = probe_all(task, batch, models, _parse_plan(arguments.plan), arguments.loss_types)
        payload["probes"] = [_probe_payload(p) for p in probes]
        if rank == 0:
            _save(arguments.output, payload)
            print(f"{len(probes)} probes on {world} processes in {time.perf_counter() - started:.1f} s", flush=True)
    if torch.distributed.is_initialized():
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
