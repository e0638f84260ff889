"""Training the task with TRL's ``GRPOTrainer``: the reward function, the dataset, the config, the exact-J callback."""

from __future__ import annotations

import gc
import os
from dataclasses import dataclass, field

import numpy as np
from datasets import Dataset
from transformers import PrinterCallback, TrainerCallback
from trl import GRPOConfig, GRPOTrainer

from ..sequences import SequenceTask
from ..validation import check_choice, check_positive_int
from .defaults import run_settings
from .model import LOSS_TYPES, SCALE_REWARDS, exact_expected_reward, make_model, make_tokenizer
from .ranks import barrier, launched_world_size, per_device_batch_size, shared_temporary_directory


def task_reward_function(task: SequenceTask):
    """TRL reward function: the task's verifier, read from the completion's token ids and the prompt_id column."""
    def task_verifier(prompts, completions, completion_ids, prompt_id, **kwargs):
        out = []
        for p, ids in zip(prompt_id, completion_ids):
            if any(int(t) >= task.n_actions for t in ids):
                raise ValueError(f"completion {list(ids)} uses a token outside the task's vocabulary")
            out.append(task.reward(int(p), [int(t) for t in ids]))
        return out
    return task_verifier


def prompt_dataset(task: SequenceTask, repeats: int = 1) -> Dataset:
    """A :class:`datasets.Dataset` with columns ``prompt`` (text) and ``prompt_id``, each prompt ``repeats`` times."""
    ids = [i for _ in range(repeats) for i in range(len(task.prompts))]
    return Dataset.from_dict({"prompt": [task.prompts[i].text for i in ids], "prompt_id": ids})


class ExactRewardCallback(TrainerCallback):
    """Records the exact J before training (step 0) and after every optimizer step."""

    def __init__(self, task: SequenceTask, tokenizer):
        self.task, self.tokenizer = task, tokenizer
        self.steps: list[int] = []
        self.expected_rewards: list[float] = []

    def _record(self, state, model):
        self.steps.append(int(state.global_step))
        self.expected_rewards.append(exact_expected_reward(model, self.tokenizer, self.task))

    def on_train_begin(self, args, state, control, model=None, **kwargs):
        self._record(state, model)

    def on_step_end(self, args, state, control, model=None, **kwargs):
        self._record(state, model)


def grpo_config(task: SequenceTask, output_dir: str, *, loss_type: str = "grpo", scale_rewards: str = "group",
                group_size: int = 8, prompts_per_step: int | None = None, steps: int = 10,
                learning_rate: float = 0.01, beta: float = 0.0, num_iterations: int = 1, epsilon: float = 0.2,
                kl_ratio: bool = True, seed: int = 0, **overrides) -> GRPOConfig:
    """The :class:`trl.GRPOConfig` used here: CPU, no logging service, no checkpoints, constant learning rate.

    Every setting of :data:`~reinforce_edu.trl_grpo.defaults.EXPLICIT_SETTINGS` is passed explicitly, so a run
    never depends on a TRL default that has changed between releases: ``loss_type`` and ``scale_rewards`` (this
    package's choice ``"grpo"``/``"group"`` is the original GRPO; TRL's own default is read by
    :func:`~reinforce_edu.trl_grpo.defaults.grpo_config_defaults`), ``use_bias_correction_kl=kl_ratio`` (the k3 term
    times the ratio, as :func:`~reinforce_edu.trl_grpo.crosscheck.library_loss` computes it),
    ``pad_to_multiple_of=None`` and ``max_completion_length`` (the task's ``max_length``).  ``group_size`` is
    ``num_generations``; the batch holds one group per prompt (``prompts_per_step`` prompts, default all).

    One generation batch holds ``group_size * prompts_per_step`` answers in all: it is the same batch on any number
    of processes.  TRL's ``per_device_train_batch_size`` is its share: the batch divided by the number of processes
    (the launcher's world size, 1 without one: :func:`~reinforce_edu.trl_grpo.ranks.launched_world_size`) and by
    ``steps_per_generation`` (default ``gradient_accumulation_steps``, default 1), unless
    ``per_device_train_batch_size`` is given.
    """
    check_choice(loss_type, "loss_type", LOSS_TYPES + ("cispo", "sapo", "luspo", "vespo"))
    check_choice(scale_rewards, "scale_rewards", SCALE_REWARDS)
    group_size = check_positive_int(group_size, "group_size")
    prompts_per_step = len(task.prompts) if prompts_per_step is None else check_positive_int(prompts_per_step,
                                                                                               "prompts_per_step")
    splits = overrides.get("steps_per_generation") or overrides.get("gradient_accumulation_steps") or 1
    if "per_device_train_batch_size" not in overrides:
        overrides["per_device_train_batch_size"] = per_device_batch_size(group_size * prompts_per_step,
                                                                         launched_world_size(), splits)
    settings = dict(
        output_dir=output_dir,
        num_generations=group_size, max_completion_length=task.max_length, max_steps=steps,
        learning_rate=learning_rate, lr_scheduler_type="constant", warmup_steps=0, weight_decay=0.0,
        logging_steps=1, save_strategy="no", report_to="none", use_cpu=True, seed=seed, data_seed=seed,
        loss_type=loss_type, scale_rewards=scale_rewards, beta=beta, num_iterations=num_iterations,
        epsilon=epsilon, use_bias_correction_kl=kl_ratio, pad_to_multiple_of=None,
        temperature=1.0, top_p=1.0, top_k=0, disable_tqdm=True, dataloader_num_workers=0,
        log_completions=False, bf16=False, fp16=False,
    )
    settings.update(overrides)
    return GRPOConfig(**settings)


def make_trainer(model, tokenizer, task: SequenceTask, config: GRPOConfig, callbacks=(), rollout_func=None,
                 repeats: int = 1) -> GRPOTrainer:
    """A :class:`trl.GRPOTrainer` on the task; with ``beta != 0`` the reference model is loaded from
    ``model.config._name_or_path`` (see :func:`save_reference`)."""
    trainer = GRPOTrainer(model=model, reward_funcs=task_reward_function(task), args=config,
                          train_dataset=prompt_dataset(task, repeats), processing_class=tokenizer,
                          callbacks=list(callbacks), rollout_func=rollout_func)
    trainer.remove_callback(PrinterCallback)  # the logs stay in trainer.state.log_history, unprinted
    return trainer


def run_training(trainer: GRPOTrainer) -> None:
    """``trainer.train()``, with the objects alive before it left out of the garbage collector's passes
    (``gc.freeze``, undone afterwards).

    transformers' ``Trainer.train`` starts with accelerate's ``free_memory``, a full ``gc.collect()``: with torch,
    transformers and TRL loaded that one pass walks every object of the process and costs more than a short run's
    forward and backward passes (0.5 s of a 0.8 s one-step run here).  Frozen objects are not walked; the garbage a
    run makes is still collected, and what was garbage before it is collected after it.  No number changes.
    """
    gc.freeze()
    try:
        trainer.train()
    finally:
        gc.unfreeze()


def save_reference(model, directory: str) -> None:
    """Save ``model`` to ``directory`` and point its config there: TRL loads the reference model from it.

    On several processes only rank 0 writes (transformers' rule), so ``directory`` must be one that every rank
    shares (:func:`~reinforce_edu.trl_grpo.ranks.shared_temporary_directory`); the ranks wait for the write.
    """
    model.save_pretrained(directory)
    barrier()
    model.config._name_or_path = directory


@dataclass(frozen=True)
class GRPORun:
    """One TRL run: ``expected_rewards[k]`` is the exact J after ``steps[k]`` optimizer steps (``steps[0] = 0``).

    ``settings`` are the values the trainer ran with, read back from it
    (:func:`~reinforce_edu.trl_grpo.defaults.run_settings`: group size ``num_generations``, batch size
    ``per_device_train_batch_size``, ``loss_type``, ``beta``, ...).
    """

    loss_type: str
    scale_rewards: str
    steps: np.ndarray
    expected_rewards: np.ndarray
    sampled_rewards: np.ndarray
    settings: dict = field(repr=False)
    model: object = field(repr=False)
    tokenizer: object = field(repr=False)


def train_grpo(task: SequenceTask, *, loss_type: str = "grpo", scale_rewards: str = "group", steps: int = 10,
               group_size: int = 8, learning_rate: float = 0.01, beta: float = 0.0, num_iterations: int = 1,
               seed: int = 0, model_seed: int = 0, model=None, on_trainer=None, **config) -> GRPORun:
    """Train the task with TRL's ``GRPOTrainer`` (offline, CPU, seeded), recording the exact J after every step.

    ``model`` defaults to :func:`make_model` (task, ``model_seed``) and is trained in place when given.
    ``on_trainer`` (optional) is called with the :class:`trl.GRPOTrainer` before it trains (the multi-process runs of
    :mod:`~reinforce_edu.trl_grpo.distributed` record with it what each process holds).  Extra
    keyword arguments go to :func:`grpo_config` (and on to :class:`trl.GRPOConfig`).  On
    ``arithmetic_task()`` the defaults (Adam, learning rate 0.01, groups of 8) take the exact J from 0.11 to about
    0.98 in 30 steps with ``loss_type="grpo"`` or ``"dr_grpo"``; much larger learning rates overshoot (Adam keeps
    moving through the steps whose groups all score 0) and J can collapse.  The exact J is computed in float64
    (:func:`~reinforce_edu.trl_grpo.model.exact_expected_reward`), the training in the model's float32.
    """
    tokenizer = make_tokenizer(task)
    model = make_model(task, model_seed) if model is None else model
    callback = ExactRewardCallback(task, tokenizer)
    with shared_temporary_directory() as directory:  # one directory for every rank (the KL reference)
        if beta != 0.0:
            save_reference(model, os.path.join(directory, "reference"))
        args = grpo_config(task, directory, loss_type=loss_type, scale_rewards=scale_rewards, steps=steps,
                           group_size=group_size, learning_rate=learning_rate, beta=beta,
                           num_iterations=num_iterations, seed=seed, **config)
        trainer = make_trainer(model, tokenizer, task, args, callbacks=[callback])
        if on_trainer is not None:
            on_trainer(trainer)
        run_training(trainer)
    sampled = [row["reward"] for row in trainer.state.log_history if "reward" in row]
    return GRPORun(loss_type, scale_rewards, np.array(callback.steps), np.array(callback.expected_rewards),
                   np.array(sampled), run_settings(trainer), trainer.model, tokenizer)


def learning_curves(task: SequenceTask, loss_types=LOSS_TYPES, **kwargs) -> dict[str, GRPORun]:
    """:func:`train_grpo` once per ``loss_type``, each from the same initial model (``model_seed``)."""
    return {loss_type: train_grpo(task, loss_type=loss_type, **kwargs) for loss_type in loss_types}


