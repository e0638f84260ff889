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

Symbols
-------
:math:`B` answers in one generation batch (the *global batch*), in groups of :math:`K` answers to one prompt;
:math:`N` processes, :math:`G` gradient accumulation steps, :math:`S` steps per generation (TRL's
``steps_per_generation``, default :math:`G`); :math:`b = B / (N S)` answers per process and micro-step (TRL's
``per_device_train_batch_size``); :math:`n` completion tokens in the generation batch, :math:`n_c` in micro-batch
:math:`c`; :math:`L` = ``max_completion_length``.  One generation batch feeds :math:`S / G` optimizer steps.

How TRL 1.x splits a generation batch (``trl/trainer/grpo_trainer.py``)
-----------------------------------------------------------------------
1. **Which rows a process holds.**  TRL's ``RepeatSampler`` lists each prompt :math:`K` times in a row; accelerate's
   ``BatchSamplerShard`` hands process :math:`r` the :math:`r`-th consecutive slice of :math:`bS` rows.  So rank
   :math:`r` holds rows :math:`[rbS, (r+1)bS)` of the generation batch (:func:`rank_rows`), and a group may straddle
   two ranks (with :math:`B = 12`, :math:`K = 6` and :math:`N = 3`, rank 1 holds two answers of each prompt).
2. **Rewards are gathered before advantages.**  Each rank generates (or the rollout hook supplies) its rows and
   scores them; ``_calculate_rewards`` then gathers the rewards of all ranks in rank order, the group means and
   standard deviations (or the batch standard deviation for ``scale_rewards="batch"``) are computed on the whole
   generation batch, and each rank keeps its slice of the advantages.  An answer's advantage is therefore the
   one-process advantage whatever :math:`N`, :math:`G` and :math:`S`, for every ``scale_rewards``.  The token count
   :math:`n` (``num_items_in_batch``) is gathered too.
3. **Micro-batches.**  Each rank shuffles its rows, deals them to its :math:`S` slices of :math:`b` rows (in the
   order of the optimizer steps, each slice sorted by completion length) and an optimizer step runs :math:`G`
   slices.  DDP sums a rank's :math:`G` gradients locally (``no_sync``) and *averages* over the ranks in its
   all-reduce at the last one.
4. **The loss of a micro-batch** :math:`c` (rows :math:`i \in c`, per-token loss :math:`\ell_{i,t}`):
   ``grpo``: :math:`\frac{1}{bG}\sum_{i} \frac{1}{|o_i|}\sum_t \ell_{i,t}`;
   ``bnpo``: :math:`\frac{1}{G n_c}\sum_{i,t} \ell_{i,t}`;
   ``dr_grpo``: :math:`\frac{1}{bLG}\sum_{i,t} \ell_{i,t}`;
   ``dapo``: :math:`\frac{NS}{nG}\sum_{i,t} \ell_{i,t}` (its normaliser ``num_items_in_batch / N * G / S``).

The relation (:func:`factor`)
-----------------------------
Write :math:`g_1` for the one-process gradient on the whole batch and :math:`g_1|_c` for the part of it that comes
from the answers of micro-batch :math:`c`.  Summing step 4 over the :math:`G` micro-steps and averaging over the
:math:`N` ranks, the gradient of one optimizer step after DDP's all-reduce is

.. math::

    g = \sum_{c \in \text{step}} f_c \, g_1|_c, \qquad
    f_c = \begin{cases} S / G & \text{grpo, dr\_grpo, dapo} \\ n / (N G n_c) & \text{bnpo.} \end{cases}

With :math:`S = G` (the default: one optimizer step per generation) the step holds every answer and ``grpo``,
``dr_grpo`` and ``dapo`` give :math:`g = g_1` on any number of processes: ``grpo`` averages per-answer means and
``dr_grpo`` divides by :math:`bL` on each of :math:`N` ranks, which DDP's average turns into :math:`BL`; ``dapo``
divides by the gathered count.  ``bnpo`` divides each micro-batch by its own tokens: it equals :math:`g_1` only when
every micro-batch holds :math:`n / (NG)` tokens.  With :math:`S > G` a step sees :math:`G / S` of the generation
batch and ``grpo``, ``dr_grpo`` and ``dapo`` are means over that part, hence the :math:`S/G`; ``bnpo`` and ``dapo``
then differ even on one process (``bnpo / dapo`` = :math:`(n/S) / n_c` per micro-batch with :math:`N = G = 1`).
None of this depends on ``scale_rewards`` (point 2).

:func:`compare` measures it: for one fixed global batch (:func:`uneven_batch`, completions supplied through TRL's
``rollout_func`` hook, so every rank holds its share of the same answers), learning rate 0 (every optimizer step at
the same parameters) and no gradient clipping, it records TRL's gradient after DDP's all-reduce at every optimizer
step and the micro-batches TRL formed, and fits the factors :math:`f_c` by least squares on the library's
:math:`g_1|_c` (chapter 16's :func:`~.crosscheck.library_loss`, float64).  :data:`TOLERANCE` states the agreement.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import gc
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from datetime import timedelta
from fractions import Fraction
from pathlib import Path

import numpy as np
import torch
from transformers import TrainerCallback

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
from .train import grpo_config, make_trainer, save_reference, train_grpo

#: Variables through which launchers give a process the world size (accelerate reads the same list).
WORLD_SIZE_VARIABLES = ("WORLD_SIZE", "PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MV2_COMM_WORLD_SIZE")
#: Seconds a rank waits for the others when the process group starts, and in any collective afterwards.
PROCESS_GROUP_TIMEOUT = 120.0
#: Seconds :func:`launch` lets a whole multi-process run take before it kills it.
LAUNCH_TIMEOUT = 600.0
#: Agreement of TRL's measured gradient with the stated relation, relative to the gradient's largest entry.
#: TRL keeps rewards and advantages in float32 and its log-probability kernel accumulates in float32, even for a
#: float64 model; chapter 16 measured TRL against the same formula to 8.9e-7 relative.  1e-5 (about 170 float32
#: units in the last place) leaves a margin for the longer sums of a split batch, and the nearest wrong relation of
#: the comparison (:func:`comparison_rows`, column ``"naive"``) is at least 100 times farther.
TOLERANCE = 1e-5
#: The scale-out settings of the comparison: (gradient_accumulation_steps, steps_per_generation).
SPLITS = ((1, 1), (2, 2), (1, 2))


# ------------------------------------------------------------------------------------------- the launcher
def launched_world_size() -> int:
    """The number of processes the launcher started (1 without a launcher), read from the environment.

    Raises :class:`RuntimeError` for ``accelerate launch --cpu --num_processes N`` (N > 1), which starts one process
    (it sets ``ACCELERATE_USE_CPU`` and a ``MASTER_ADDR`` but no world size): training would silently run on one.
    """
    for name in WORLD_SIZE_VARIABLES:
        if os.environ.get(name):
            return check_positive_int(int(os.environ[name]), name)
    if os.environ.get("ACCELERATE_USE_CPU", "").lower() == "true" and os.environ.get("MASTER_ADDR"):
        raise RuntimeError(
            "this process was started by `accelerate launch --cpu` with --num_processes > 1, which starts ONE process "
            "(accelerate's CPU launcher needs MPI, --mpirun_hostfile, for several). Start N CPU processes with "
            "`torchrun --standalone --nproc_per_node N ...` or `accelerate launch --multi_gpu --num_processes N ...`")
    return 1


def process_rank() -> int:
    """This process's rank (0 without a launcher)."""
    return int(os.environ.get("RANK", os.environ.get("PMI_RANK", os.environ.get("OMPI_COMM_WORLD_RANK", "0"))))


def per_device_batch_size(global_batch: int, num_processes: int, steps_per_generation: int = 1) -> int:
    """TRL's ``per_device_train_batch_size`` for one generation batch of ``global_batch`` answers: B / (N S)."""
    global_batch = check_positive_int(global_batch, "global_batch")
    num_processes = check_positive_int(num_processes, "num_processes")
    steps_per_generation = check_positive_int(steps_per_generation, "steps_per_generation")
    if global_batch % (num_processes * steps_per_generation):
        raise ValueError(
            f"the global batch must split evenly over the processes and the steps per generation: global batch "
            f"{global_batch} (group_size x prompts_per_step) is not divisible by num_processes ({num_processes}) x "
            f"steps_per_generation ({steps_per_generation}) = {num_processes * steps_per_generation}")
    return global_batch // (num_processes * steps_per_generation)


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


@contextlib.contextmanager
def shared_temporary_directory():
    """A temporary directory that every rank sees under the same name (rank 0 makes and removes it).

    transformers' ``save_pretrained`` writes only on rank 0 once torch.distributed runs, so a model saved for the
    other ranks to load (TRL's KL reference) must go to a directory they share.  On one process it is an ordinary
    :class:`tempfile.TemporaryDirectory`.
    """
    if not torch.distributed.is_initialized():
        with tempfile.TemporaryDirectory() as directory:
            yield directory
        return
    made = [tempfile.mkdtemp(prefix="reinforce_edu_") if torch.distributed.get_rank() == 0 else None]
    torch.distributed.broadcast_object_list(made, src=0)
    try:
        yield made[0]
    finally:
        torch.distributed.barrier()  # every rank is done with it
        if torch.distributed.get_rank() == 0:
            shutil.rmtree(made[0], ignore_errors=True)


def barrier() -> None:
    """Wait for every rank (nothing to do on one process)."""
    if torch.distributed.is_initialized():
        torch.distributed.barrier()


class LaunchError(RuntimeError):
    """A multi-process run failed or timed out; the message carries the end of its output, ``pid`` the launcher's
    process id (also the id of the process group of the launcher and its ranks)."""

    def __init__(self, message: str, pid: int | None = None):
        super().__init__(message)
        self.pid = pid


def _tail(text: str, lines: int = 40) -> str:
    return "\n".join(text.strip().splitlines()[-lines:])


def launch(arguments: list[str], num_processes: int, *, timeout: float = LAUNCH_TIMEOUT,
           group_timeout: float = PROCESS_GROUP_TIMEOUT) -> subprocess.CompletedProcess:
    """Run ``python -m reinforce_edu.trl_grpo.distributed <arguments>`` on ``num_processes`` CPU processes (torchrun).

    The run is killed (its whole process group) after ``timeout`` seconds and :class:`LaunchError` raised; a run that
    fails raises :class:`LaunchError` with the end of every rank's error output.  Returns the completed process
    (stdout, stderr: rank 0's printed lines are in stdout).
    """
    num_processes = check_positive_int(num_processes, "num_processes")
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1", "TRL_EXPERIMENTAL_SILENCE": "1"}
    for name in ("RANK", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT", *WORLD_SIZE_VARIABLES):
        environment.pop(name, None)
    with tempfile.TemporaryDirectory() as logs:
        command = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={num_processes}",
                   "--max_restarts=0", "--monitor_interval=0.5", f"--log_dir={logs}", "--redirects=2", "--tee=2",
                   "-m", "reinforce_edu.trl_grpo.distributed", "--group-timeout", str(group_timeout), *arguments]
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   env=environment, start_new_session=True)
        try:
            stdout, stderr = process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)  # the launcher and every rank: they share its session
            stdout, stderr = process.communicate()
            raise LaunchError(f"{num_processes}-process run {arguments} did not finish within {timeout:g} s and "
                              f"was killed; last output:\n{_tail(stdout + stderr)}", process.pid) from None
        if process.returncode != 0:
            ranks = sorted(Path(logs).glob("**/stderr.log"), key=lambda path: path.parent.name)
            details = "\n".join(f"--- rank {path.parent.name} ---\n{_tail(path.read_text(), 15)}" for path in ranks)
            raise LaunchError(f"{num_processes}-process run {arguments} failed (exit code {process.returncode}):\n"
                              f"{details or _tail(stderr)}", process.pid)
    return subprocess.CompletedProcess(command, process.returncode, stdout, stderr)


# ------------------------------------------------------------------------------------------- the layout
@dataclass(frozen=True)
class ScaleOut:
    """How one generation batch is split: processes N, gradient accumulation G, steps per generation S (default G).

    ``optimizer_steps`` = S / G optimizer steps per generation; ``per_device(B)`` = B / (N S) answers per process and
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

    def label(self) -> str:
        return f"N={self.num_processes}, G={self.gradient_accumulation_steps}, S={self.steps_per_generation}"


def rank_rows(global_batch: int, scale_out: ScaleOut, rank: int) -> list[int]:
    """The rows of the generation batch that TRL gives process ``rank``: the ``rank``-th slice of B / N rows."""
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
    "grpo": "S/G x g1 on the step's answers (= g1 when S = G)",
    "dr_grpo": "S/G x g1 on the step's answers (= g1 when S = G)",
    "dapo": "S/G x g1 on the step's answers (= g1 when S = G)",
    "bnpo": "n/(N G n_c) x g1 on micro-batch c's answers",
}


def factor(loss_type: str, scale_out: ScaleOut, total_tokens: int, micro_tokens: int) -> Fraction:
    r"""The factor :math:`f_c` of micro-batch :math:`c` (``micro_tokens`` = :math:`n_c`) in :math:`g = \sum_c f_c
    g_1|_c`: :math:`S/G` for grpo, dr_grpo and dapo, :math:`n / (N G n_c)` for bnpo (module docstring)."""
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    if loss_type == "bnpo":
        return Fraction(total_tokens, scale_out.num_processes * scale_out.gradient_accumulation_steps * micro_tokens)
    return Fraction(scale_out.steps_per_generation, scale_out.gradient_accumulation_steps)


def one_process_part(models: CheckModels, tokenizer, task: SequenceTask, batch: FixedBatch, loss_type: str,
                     scale_rewards: str, beta: float, rows) -> np.ndarray:
    r""":math:`g_1|_c`: the gradient of the one-process loss on the whole batch, counting only the tokens of
    ``rows`` (float64, on-policy: old = current).  Built from :func:`~.crosscheck.library_loss` with the other rows
    masked out and the whole batch's normaliser kept (``grpo``: :math:`1/B` per answer; ``dr_grpo``: :math:`1/(BL)`;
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
          scale_out: ScaleOut, beta: float = 0.04, seed: int = 0) -> Probe:
    """Run TRL's training loop for one generation of ``batch`` on this process's share and record it (every rank
    calls this together; on one process, without a launcher, it is the one-process run).

    Learning rate 0 (each optimizer step at the same parameters), no gradient clipping, no dataset shuffling (the
    prompts come in order, so row ``i`` of the generation batch is ``batch``'s row ``i``); the completions are
    supplied by TRL's ``rollout_func`` hook, which checks that TRL asks this rank for the prompts of
    :func:`rank_rows`.  The trainer's model is a copy of ``models.current``; ``models.reference`` is the KL reference.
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
            save_reference(models.reference, os.path.join(directory, "reference"))
            model.config._name_or_path = models.reference.config._name_or_path
        args = grpo_config(
            task, directory, loss_type=loss_type, scale_rewards=scale_rewards, group_size=batch.group_size,
            prompts_per_step=size // batch.group_size, beta=beta, steps=scale_out.optimizer_steps, learning_rate=0.0,
            max_grad_norm=0.0, shuffle_dataset=False, seed=seed,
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


def probe_all(task: SequenceTask, batch: FixedBatch, models: CheckModels, scale_outs, loss_types=LOSS_TYPES,
              scale_rewards=SCALE_REWARDS, beta: float = 0.04) -> list[Probe]:
    """:func:`probe` for every scale-out, ``loss_type`` and ``scale_rewards``, in that order.

    The objects alive before the runs are left out of the garbage collector's passes meanwhile (``gc.freeze``):
    accelerate collects garbage after every run, and with transformers and TRL loaded that pass alone costs more than
    the run's forward and backward passes.
    """
    gc.collect()
    gc.freeze()
    try:
        return [probe(task, batch, models, lt, sr, so, beta) for so in scale_outs for lt in loss_types
                for sr in scale_rewards]
    finally:
        gc.unfreeze()


# ------------------------------------------------------------------------------------------- measured vs stated
@dataclass(frozen=True)
class Comparison:
    """One row of the comparison: a TRL setting on one scale-out, against the stated relation.

    ``predicted``/``measured``: the factors :math:`f_c` of every micro-batch of every optimizer step (stated, and
    fitted by least squares to TRL's gradient); ``error``: :math:`\\max |g - \\sum_c f_c g_1|_c| / \\max |g|` over the
    steps with the stated factors; ``naive``: the same with every :math:`f_c = 1` (the belief "the split changes
    nothing"); ``advantage_error``: the largest difference between TRL's advantages and the one-process ones.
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
                "N": self.scale_out.num_processes, "G": self.scale_out.gradient_accumulation_steps,
                "S": self.scale_out.steps_per_generation, "relation": RELATIONS[self.loss_type],
                "tokens n_c": ", ".join(map(str, self.micro_tokens)),
                "predicted f_c": ", ".join(str(f) for f in self.predicted),
                "measured f_c": ", ".join(f"{f:.6f}" for f in self.measured),
                "error": self.error, "naive": self.naive, "holds": self.holds}


def compare_probe(task: SequenceTask, batch: FixedBatch, models: CheckModels, measured: Probe,
                  beta: float = 0.04, tokenizer=None) -> Comparison:
    """Measured (a :class:`Probe`) against the stated relation: :math:`g = \\sum_c f_c g_1|_c` per optimizer step."""
    tokenizer = make_tokenizer(task) if tokenizer is None else tokenizer
    total = sum(len(c) for c in batch.completions)
    if measured.total_tokens != total:
        raise RuntimeError(f"TRL counted {measured.total_tokens} tokens in the batch, the batch has {total}")
    one = batch_advantages(batch_rewards(task, batch), batch.group_size, measured.scale_rewards)
    predicted, fitted, tokens, errors, naive = [], [], [], [], []
    for step, gradient in enumerate(measured.gradients):
        cells = [m for m in measured.micro_batches if m.step == step]
        parts = np.stack([one_process_part(models, tokenizer, task, batch, measured.loss_type, measured.scale_rewards,
                                           beta, m.rows) for m in cells], axis=1)
        n_c = [sum(len(batch.completions[i]) for i in m.rows) for m in cells]
        f = [factor(measured.loss_type, measured.scale_out, total, n) for n in n_c]
        scale = np.max(np.abs(gradient))
        errors.append(np.max(np.abs(gradient - parts @ np.array([float(x) for x in f]))) / scale)
        naive.append(np.max(np.abs(gradient - parts.sum(axis=1))) / scale)
        fitted += list(np.linalg.lstsq(parts, gradient, rcond=None)[0])
        predicted += f
        tokens += n_c
    factor_error = max(abs(a - float(b)) / float(b) for a, b in zip(fitted, predicted))
    return Comparison(measured.loss_type, measured.scale_rewards, measured.scale_out, tuple(predicted),
                      tuple(float(x) for x in fitted), tuple(tokens), total, float(max(errors)), float(factor_error),
                      float(max(naive)), float(np.max(np.abs(measured.advantages - one))), measured.rank_spread)


def comparison_rows(task: SequenceTask, batch: FixedBatch, models: CheckModels, probes, beta: float = 0.04):
    """:func:`compare_probe` for each probe, as :class:`Comparison` records."""
    tokenizer = make_tokenizer(task)
    return [compare_probe(task, batch, models, p, beta, tokenizer) for p in probes]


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
                     learning_rate=learning_rate, seed=seed, on_trainer=record)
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


def train_on_processes(num_processes: int, *, loss_type: str = "dapo", scale_rewards: str = "group",
                       steps: int = 10, group_size: int = 6, learning_rate: float = 0.01, seed: int = 0,
                       timeout: float = LAUNCH_TIMEOUT) -> DistributedRun:
    """Launch :func:`train_rank` on ``num_processes`` processes (:func:`launch`) and read its record."""
    with tempfile.TemporaryDirectory() as directory:
        out = os.path.join(directory, "train.json")
        done = launch(["train", "--loss-type", loss_type, "--scale-rewards", scale_rewards, "--steps", str(steps),
                       "--group-size", str(group_size), "--learning-rate", str(learning_rate), "--seed", str(seed),
                       "--output", out], num_processes, timeout=timeout)
        record = json.loads(Path(out).read_text())
    return _run_from_payload(record, done.stdout)


def _run_from_payload(d: dict, stdout: str = "") -> DistributedRun:
    return DistributedRun(d["num_processes"], d["loss_type"], d["scale_rewards"], d["per_device"], d["global_batch"],
                          d["group_size"], np.array(d["expected_rewards"]), d["rank_spread"], d["first_step"], stdout)


def probe_on_processes(num_processes: int, splits=SPLITS, *, loss_types=LOSS_TYPES, scale_rewards=SCALE_REWARDS,
                       train_steps: int = 0, timeout: float = LAUNCH_TIMEOUT):
    """Launch :func:`probe_all` (and, with ``train_steps > 0``, first a training run) on ``num_processes``
    processes.  Returns ``(probes, run)`` (``run`` None without training)."""
    with tempfile.TemporaryDirectory() as directory:
        out = os.path.join(directory, "compare.json")
        arguments = ["compare", "--output", out, "--splits", *[f"{g}:{s}" for g, s in splits],
                     "--loss-types", *loss_types, "--scale-rewards", *scale_rewards]
        if train_steps:
            arguments += ["--train-steps", str(train_steps)]
        done = launch(arguments, num_processes, timeout=timeout)
        record = json.loads(Path(out).read_text())
    run = _run_from_payload(record["train"], done.stdout) if record.get("train") else None
    return [_probe_from_payload(p) for p in record["probes"]], run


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
    compare.add_argument("--splits", nargs="+", default=[f"{g}:{s}" for g, s in SPLITS],
                         help="gradient_accumulation_steps:steps_per_generation pairs")
    compare.add_argument("--loss-types", nargs="+", default=list(LOSS_TYPES), choices=LOSS_TYPES)
    compare.add_argument("--scale-rewards", nargs="+", default=list(SCALE_REWARDS), choices=SCALE_REWARDS)
    compare.add_argument("--train-steps", type=int, default=0, help="first train this many steps (as `train`)")
    return parser


def main(argv=None) -> int:
    arguments = _parser().parse_args(argv)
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
        splits = [tuple(int(x) for x in s.split(":")) for s in arguments.splits]
        _, batch, models = comparison_setup()
        probes = probe_all(task, batch, models, [ScaleOut(world, g, s) for g, s in splits], arguments.loss_types,
                           arguments.scale_rewards)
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
