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

The split of a generation batch over processes and the relation of the gradients are explained in
:mod:`reinforce_edu.trl_grpo.scale_out`; starting and killing the processes is :mod:`reinforce_edu.trl_grpo.launcher`.

:func:`probe` measures it: for one fixed global batch (:func:`uneven_batch`, completions supplied through TRL's
``rollout_func`` hook, so every rank holds its share of the same answers), learning rate 0 (every optimizer step at
the same parameters) and no gradient clipping, it records TRL's gradient after DDP's all-reduce at every optimizer
step and the micro-batches TRL formed; :func:`compare_probe` fits the factors :math:`\omega_c` by least squares on
the library's :math:`g^{(1)}|_c` (chapter 16's :func:`~.crosscheck.library_loss`, float64) and compares them, and the
gradient, with the stated ones.  :data:`TOLERANCE` states the agreement.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import tempfile
import time
import traceback
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import datasets
import numpy as np
import torch
import transformers
from torch.distributed.launcher.api import LaunchConfig, elastic_launch
from transformers import TrainerCallback
from trl import GRPOConfig

from ..sequences import SequenceTask, two_prompt_task
from ..validation import check_choice
from .crosscheck import (
    CheckModels,
    FixedBatch,
    check_models,
)
from .launcher import (  # noqa: F401  (re-exported: the launcher's names are this module's public ones too)
    LAUNCH_TIMEOUT,
    PROCESS_GROUP_TIMEOUT,
    LaunchError,
    launch,
    launch_forked,
    processes_started_by,
    start_process_group,
)
from .model import (
    LOSS_TYPES,
    SCALE_REWARDS,
    make_tokenizer,
    prompt_token_ids,
    trainable_parameters,
)
from .ranks import (
    launched_world_size,
    per_device_batch_size,
    process_rank,
    shared_temporary_directory,
)
from .scale_out import (  # noqa: F401  (re-exported, as above)
    RELATIONS,
    TOLERANCE,
    Comparison,
    ScaleOut,
    compare_probe,
    comparison_markdown,
    comparison_rows,
    factor,
    layout_lines,
    one_process_part,
    rank_rows,
    uneven_batch,
)
from .train import grpo_config, make_trainer, run_training, save_reference, train_grpo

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
        run_training(trainer)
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
    """:func:`probe` for every (M, S, scale_rewards) of ``plan`` and every ``loss_type``, on this launch's processes
    (each run keeps the garbage collector's full pass off the objects alive before it: :func:`~.train.run_training`).
    """
    world = launched_world_size()
    with shared_temporary_directory() as directory:  # the KL reference, saved once for all the runs
        save_reference(models.reference, os.path.join(directory, "reference"))
        return [probe(task, batch, models, lt, sr, ScaleOut(world, m, s), beta, reference_saved=True)
                for m, s, scales in plan for lt in loss_types for sr in scales]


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
