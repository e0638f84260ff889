r"""The book's token task inside Hugging Face TRL (``GRPOTrainer``), checked exactly.

Needs the ``llm`` extra (``pip install reinforce-edu[llm]``: trl, transformers, tokenizers, datasets).  Importing
this module sets the Hugging Face offline variables (:data:`OFFLINE_VARIABLES`) before transformers, datasets or
trl are imported, so nothing here touches the network; models are made from a config, never downloaded.

The model and the tokenizer
---------------------------
:func:`make_tokenizer` (task -> ``PreTrainedTokenizerFast``): word-level, one word per character of a prompt.
Token id ``k`` *is* the task's token ``task.vocabulary[k]`` for ``k < V``; ``<pad>``, ``<unk>`` and the prompts'
other characters follow.  :func:`make_model` (task, seed) -> :class:`AnswerMaskedGPT2LMHeadModel`, a tiny GPT-2
made from a config, whose output layer has a frozen bias of :data:`MASK_LOGIT` on every non-answer token, so that
those tokens have probability exactly 0 (float32 and float64 underflow) in generation, in TRL's fused log-probs and
in the exact sums below.  Every prompt of a task must have the same number of tokens (no left padding).

Exact quantities (no sampling)
------------------------------
* :func:`answer_log_probs` (model, tokenizer, task, prompt_id) -> tensor (n_answers,) of
  :math:`\log \pi_\theta(o \mid x)` for every answer ``task.answers(prompt_id)`` (differentiable).
* :func:`exact_expected_reward` (model, tokenizer, task) -> float: :math:`J(\theta) = \sum_x w_x \sum_o
  \pi_\theta(o \mid x) R(x, o)` by enumerating the prefix tree.
* :func:`answer_scores` -> (probabilities, rewards, lengths, scores) with ``scores[o]`` the flattened
  :math:`\nabla_\theta \log \pi_\theta(o)` over the model's trainable parameters.

Training with TRL
-----------------
:func:`train_grpo` (task, loss_type=..., scale_rewards=..., steps=..., ...) -> :class:`GRPORun` with
``expected_rewards`` (exact J before training and after every optimizer step, recorded by
:class:`ExactRewardCallback`), ``sampled_rewards`` (TRL's logged batch mean reward per step) and the trained model.
:func:`learning_curves` runs several ``loss_type`` settings from the same initial model.

The library's formula for TRL's loss, checked against TRL
---------------------------------------------------------
:func:`library_loss` is equation-for-equation the loss below; :func:`trl_loss` drives TRL's own
``_generate_and_score_completions`` (completions supplied through TRL's ``rollout_func`` hook) and
``compute_loss``.  :func:`cross_check` (task, loss_type, scale_rewards, num_iterations, ...) -> :class:`CrossCheck`
(both losses, max |difference| of loss and of every parameter's gradient); :func:`cross_check_table` -> rows for all
of :data:`LOSS_TYPES` x :data:`SCALE_REWARDS` x ``num_iterations`` in {1, 2} (default task:
``two_prompt_task()``, one group of 4 per prompt, ``beta = 0.04``; float64 models from :func:`check_models`:
reference, old = reference + noise, current = old + noise, so ratios differ from 1 and clipping acts).
:func:`estimator_table` -> rows ``{"loss_type", "scale_rewards", "book estimator" (a name of
group_estimators.ESTIMATORS or None), "scale (batch 1)", "scale (batch 2)", "constant scale"}``: "this book's
estimator is TRL's setting X", decided numerically on two fixed batches with different numbers of tokens.

Exact expected update of each TRL setting
-----------------------------------------
:func:`exact_setting_analysis` (model, tokenizer, task, loss_type, scale_rewards, group_size, prompt_id) ->
:class:`SettingAnalysis` (``expected_reward``, ``gradient``, ``expected_update``, ``variance``; properties
``relative_bias``, ``best_scale``, ``residual_bias``, ``cosine``, ``angle_degrees``, ``total_variance``), by
enumerating groups (one prompt, one group per batch, on-policy, ``beta = 0``; :func:`trl_coefficients` gives each
answer's coefficient).  :func:`exact_update_table` -> one row per setting with those numbers and ``follows grad J``.
:func:`monte_carlo_reward`, :func:`reward_moments` and :func:`bernstein_radius` serve the statistical test of J.

With advantages :math:`A_i = r_i - \bar r_{g(i)}` divided by ``std + 1e-4`` (sample std over the group for
``scale_rewards="group"``, over the whole batch for ``"batch"``, no division for ``"none"``), ratios
:math:`\rho_{i,t} = \exp(\log\pi_\theta - \log\pi_{\text{old}})` and the k3 estimator
:math:`k_{i,t} = e^{\log\pi_{\text{ref}} - \log\pi_\theta} - (\log\pi_{\text{ref}} - \log\pi_\theta) - 1`
weighted by the ratio (TRL's ``use_bias_correction_kl``, on by default),

.. math::

    \ell_{i,t} = -\min\big(\rho_{i,t} A_i,\ \mathrm{clip}(\rho_{i,t}, 1 - \epsilon_{\text{low}},
    1 + \epsilon_{\text{high}}) A_i\big) + \beta \rho_{i,t} k_{i,t},

and the loss averages :math:`\ell` over the completion tokens: per answer then over answers (``grpo``), over all
tokens of the batch (``bnpo``; ``dapo`` too, on one process without gradient accumulation), or as
:math:`\sum_{i,t} \ell_{i,t} / (B L_{\max})` (``dr_grpo``, :math:`L_{\max}` = ``max_completion_length``).
"""

from __future__ import annotations

import copy
import itertools
import math
import os
import tempfile
import warnings
from dataclasses import dataclass, field

#: The Hugging Face variables that keep transformers, datasets and the hub offline (set on import, before them).
OFFLINE_VARIABLES = {"HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}
os.environ.update(OFFLINE_VARIABLES)

import numpy as np  # noqa: E402
import torch  # noqa: E402
from datasets import Dataset  # noqa: E402
from tokenizers import Regex, Tokenizer, decoders, models, pre_tokenizers  # noqa: E402
from transformers import (  # noqa: E402
    AutoConfig,
    AutoModelForCausalLM,
    GPT2Config,
    GPT2LMHeadModel,
    PreTrainedTokenizerFast,
    PrinterCallback,
    TrainerCallback,
)
from trl import GRPOConfig, GRPOTrainer  # noqa: E402

from .group_estimators import ESTIMATORS, get_estimator, group_advantages  # noqa: E402
from .sequences import EOS, SequenceTask, two_prompt_task  # noqa: E402
from .validation import check_choice, check_positive_int  # noqa: E402

#: The loss types checked here (TRL 1.x accepts more: cispo, sapo, luspo, vespo).
LOSS_TYPES = ("grpo", "bnpo", "dr_grpo", "dapo")
#: TRL's values of ``scale_rewards`` (``True`` means ``"group"`` and ``False`` means ``"none"`` in TRL).
SCALE_REWARDS = ("group", "batch", "none")
#: Added to the reward standard deviation, as in TRL and in :mod:`reinforce_edu.group_estimators`.
STD_EPS = 1e-4
#: Logit bias of the tokens an answer may not use: exp(-1e9) is exactly 0 in float32 and float64.
MASK_LOGIT = -1e9
PAD = "<pad>"
UNK = "<unk>"
MODEL_TYPE = "reinforce_edu_gpt2"


# ------------------------------------------------------------------------------------------- model, tokenizer
class AnswerMaskedGPT2Config(GPT2Config):
    """A :class:`~transformers.GPT2Config` that also lists the token ids an answer may use."""

    model_type = MODEL_TYPE
    answer_token_ids: list[int] | None = None
    #: Read by TRL when it loads the reference model (the class is registered, not remote code: none).
    auto_map: dict = field(default_factory=dict)


class AnswerMaskedGPT2LMHeadModel(GPT2LMHeadModel):
    """GPT-2 whose output layer has a frozen bias: 0 on the answer tokens, :data:`MASK_LOGIT` elsewhere.

    TRL's fused log-probabilities read ``lm_head.weight`` and ``lm_head.bias`` directly, and generation calls the
    forward pass, so both see the same distribution over the answer tokens.
    """

    config_class = AnswerMaskedGPT2Config

    def __init__(self, config):
        super().__init__(config)
        self.lm_head = torch.nn.Linear(config.n_embd, config.vocab_size, bias=True)
        self.post_init()
        mask = torch.full((config.vocab_size,), MASK_LOGIT)
        mask[list(config.answer_token_ids)] = 0.0
        with torch.no_grad():
            self.lm_head.bias.copy_(mask)
        self.lm_head.bias.requires_grad_(False)


AutoConfig.register(MODEL_TYPE, AnswerMaskedGPT2Config, exist_ok=True)
AutoModelForCausalLM.register(AnswerMaskedGPT2Config, AnswerMaskedGPT2LMHeadModel, exist_ok=True)


def token_list(task: SequenceTask) -> list[str]:
    """The model's tokens: the task's vocabulary (same ids), then ``<pad>``, ``<unk>``, the prompts' characters."""
    tokens = list(task.vocabulary)
    extra = sorted({c for p in task.prompts for c in p.text} - set(tokens))
    return tokens + [PAD, UNK] + extra


def make_tokenizer(task: SequenceTask) -> PreTrainedTokenizerFast:
    """A word-level tokenizer (``tokenizers``) for the task: a prompt's words are its characters."""
    tokens = token_list(task)
    word_level = Tokenizer(models.WordLevel({t: i for i, t in enumerate(tokens)}, unk_token=UNK))
    word_level.pre_tokenizer = pre_tokenizers.Split(Regex("."), behavior="isolated")
    word_level.decoder = decoders.Fuse()
    tokenizer = PreTrainedTokenizerFast(tokenizer_object=word_level, pad_token=PAD, unk_token=UNK)
    if EOS in task.vocabulary:
        tokenizer.eos_token = EOS
    lengths = {len(tokenizer(p.text, add_special_tokens=False)["input_ids"]) for p in task.prompts}
    if len(lengths) != 1:
        raise ValueError(f"every prompt must have the same number of tokens (no left padding), got lengths {lengths}")
    return tokenizer


def make_model(task: SequenceTask, seed: int = 0, n_embd: int = 16, n_layer: int = 1, n_head: int = 2,
               dtype=torch.float32) -> AnswerMaskedGPT2LMHeadModel:
    """A tiny GPT-2 made from a config (no download), its weights drawn with ``seed`` (global RNG untouched)."""
    prompt_length = max(len(p.text) for p in task.prompts)
    config = AnswerMaskedGPT2Config(
        answer_token_ids=list(range(task.n_actions)), vocab_size=len(token_list(task)),
        n_positions=prompt_length + task.max_length + 1, n_embd=n_embd, n_layer=n_layer, n_head=n_head,
        resid_pdrop=0.0, embd_pdrop=0.0, attn_pdrop=0.0, tie_word_embeddings=False,
        bos_token_id=None, eos_token_id=task.eos, pad_token_id=task.n_actions,
    )
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = AnswerMaskedGPT2LMHeadModel(config)
    return model.to(dtype).eval()


def prompt_token_ids(tokenizer, task: SequenceTask, prompt_id: int) -> list[int]:
    return list(tokenizer(task.prompts[prompt_id].text, add_special_tokens=False)["input_ids"])


# ---------------------------------------------------------------------------------------------- exact sums
def sequence_log_probs(model, prompt_ids, completions, pad_id: int):
    r"""Per-token :math:`\log \pi_\theta` of each completion after its prompt, shape (B, T), zero past the end.

    ``prompt_ids`` is one list of ids per row (all of one length); ``completions`` one list of ids per row.
    Computed in the model's dtype from its ordinary forward pass (logits, log-softmax), differentiable.
    """
    length = max(len(c) for c in completions)
    p = len(prompt_ids[0])
    ids = torch.full((len(completions), p + length), pad_id, dtype=torch.long)
    mask = torch.zeros((len(completions), length), dtype=torch.long)
    for row, (prompt, completion) in enumerate(zip(prompt_ids, completions)):
        ids[row, :p] = torch.tensor(prompt)
        ids[row, p:p + len(completion)] = torch.tensor(completion, dtype=torch.long)
        mask[row, :len(completion)] = 1
    attention = torch.cat([torch.ones((len(completions), p), dtype=torch.long), mask], dim=1)
    logits = model(input_ids=ids, attention_mask=attention).logits[:, p - 1:-1]
    logps = torch.log_softmax(logits, dim=-1).gather(-1, ids[:, p:, None])[..., 0]
    return logps * mask, mask


def answer_log_probs(model, tokenizer, task: SequenceTask, prompt_id: int = 0):
    r""":math:`\log \pi_\theta(o \mid x)` for every answer ``o`` in ``task.answers(prompt_id)`` (differentiable)."""
    answers = [list(a) for a in task.answers(prompt_id)]
    prompt = prompt_token_ids(tokenizer, task, prompt_id)
    logps, _ = sequence_log_probs(model, [prompt] * len(answers), answers, tokenizer.pad_token_id)
    return logps.sum(dim=1)


def prompt_distribution(task: SequenceTask) -> np.ndarray:
    weights = np.ones(len(task.prompts)) if task.prompt_weights is None else np.asarray(task.prompt_weights, float)
    return weights / weights.sum()


def exact_expected_reward(model, tokenizer, task: SequenceTask) -> float:
    r"""Exact :math:`J = \sum_x w_x \sum_o \pi_\theta(o \mid x) R(x, o)`: every answer enumerated, no sampling."""
    total = 0.0
    with torch.no_grad():
        for prompt_id, weight in enumerate(prompt_distribution(task)):
            probabilities = answer_log_probs(model, tokenizer, task, prompt_id).double().exp().numpy()
            rewards = np.array([task.reward(prompt_id, a) for a in task.answers(prompt_id)])
            total += weight * float(probabilities @ rewards)
    return total


def trainable_parameters(model) -> list[torch.nn.Parameter]:
    return [p for p in model.parameters() if p.requires_grad]


def answer_scores(model, tokenizer, task: SequenceTask, prompt_id: int = 0):
    r"""Every answer's probability, reward, length (tokens, ``<eos>`` included) and score vector.

    Returns ``(probabilities, rewards, lengths, scores)``: arrays (n,), (n,), (n,) and (n, P) with
    ``scores[o]`` the flattened :math:`\nabla_\theta \log \pi_\theta(o)` over the trainable parameters.
    """
    params = trainable_parameters(model)
    logps = answer_log_probs(model, tokenizer, task, prompt_id)
    # one backward pass per answer, batched: the rows of the identity pick the answers
    grads = torch.autograd.grad(logps, params, grad_outputs=torch.eye(len(logps), dtype=logps.dtype),
                                is_grads_batched=True)
    scores = torch.cat([g.reshape(len(logps), -1) for g in grads], dim=1).double().numpy()
    answers = task.answers(prompt_id)
    rewards = np.array([task.reward(prompt_id, a) for a in answers])
    lengths = np.array([len(a) for a in answers], dtype=float)
    return logps.detach().double().exp().numpy(), rewards, lengths, scores


# ------------------------------------------------------------------------------------------------ training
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
                group_size: int = 4, prompts_per_step: int | None = None, steps: int = 10,
                learning_rate: float = 0.01, beta: float = 0.0, num_iterations: int = 1, epsilon: float = 0.2,
                seed: int = 0, **overrides) -> GRPOConfig:
    """The :class:`trl.GRPOConfig` used here: CPU, no logging service, no checkpoints, constant learning rate."""
    check_choice(loss_type, "loss_type", LOSS_TYPES + ("cispo", "sapo", "luspo", "vespo"))
    check_choice(scale_rewards, "scale_rewards", SCALE_REWARDS)
    group_size = check_positive_int(group_size, "group_size")
    prompts_per_step = len(task.prompts) if prompts_per_step is None else check_positive_int(prompts_per_step,
                                                                                               "prompts_per_step")
    settings = dict(
        output_dir=output_dir, per_device_train_batch_size=group_size * prompts_per_step,
        num_generations=group_size, max_completion_length=task.max_length, max_steps=steps,
        learning_rate=learning_rate, lr_scheduler_type="constant", warmup_steps=0, weight_decay=0.0,
        logging_steps=1, save_strategy="no", report_to="none", use_cpu=True, seed=seed, data_seed=seed,
        loss_type=loss_type, scale_rewards=scale_rewards, beta=beta, num_iterations=num_iterations,
        epsilon=epsilon, temperature=1.0, top_p=1.0, top_k=0, disable_tqdm=True, dataloader_num_workers=0,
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


def save_reference(model, directory: str) -> None:
    """Save ``model`` to ``directory`` and point its config there: TRL loads the reference model from it."""
    model.save_pretrained(directory)
    model.config._name_or_path = directory


@dataclass(frozen=True)
class GRPORun:
    """One TRL run: ``expected_rewards[k]`` is the exact J after ``steps[k]`` optimizer steps (``steps[0] = 0``)."""

    loss_type: str
    scale_rewards: str
    steps: np.ndarray
    expected_rewards: np.ndarray
    sampled_rewards: np.ndarray
    model: object = field(repr=False)
    tokenizer: object = field(repr=False)


def train_grpo(task: SequenceTask, *, loss_type: str = "grpo", scale_rewards: str = "group", steps: int = 10,
               group_size: int = 8, learning_rate: float = 0.01, beta: float = 0.0, num_iterations: int = 1,
               seed: int = 0, model_seed: int = 0, model=None, **config) -> GRPORun:
    """Train the task with TRL's ``GRPOTrainer`` (offline, CPU, seeded), recording the exact J after every step.

    ``model`` defaults to :func:`make_model` (task, ``model_seed``) and is trained in place when given.  Extra
    keyword arguments go to :func:`grpo_config` (and on to :class:`trl.GRPOConfig`).  On
    ``arithmetic_task()`` the defaults (Adam, learning rate 0.01, groups of 8) take the exact J from 0.11 to about
    0.98 in 30 steps with ``loss_type="grpo"`` or ``"dr_grpo"``; much larger learning rates overshoot (Adam keeps
    moving through the steps whose groups all score 0) and J can collapse.
    """
    tokenizer = make_tokenizer(task)
    model = make_model(task, model_seed) if model is None else model
    callback = ExactRewardCallback(task, tokenizer)
    with tempfile.TemporaryDirectory() as directory:
        if beta != 0.0:
            save_reference(model, os.path.join(directory, "reference"))
        args = grpo_config(task, directory, loss_type=loss_type, scale_rewards=scale_rewards, steps=steps,
                           group_size=group_size, learning_rate=learning_rate, beta=beta,
                           num_iterations=num_iterations, seed=seed, **config)
        trainer = make_trainer(model, tokenizer, task, args, callbacks=[callback])
        trainer.train()
    sampled = [row["reward"] for row in trainer.state.log_history if "reward" in row]
    return GRPORun(loss_type, scale_rewards, np.array(callback.steps), np.array(callback.expected_rewards),
                   np.array(sampled), trainer.model, tokenizer)


def learning_curves(task: SequenceTask, loss_types=LOSS_TYPES, **kwargs) -> dict[str, GRPORun]:
    """:func:`train_grpo` once per ``loss_type``, each from the same initial model (``model_seed``)."""
    return {loss_type: train_grpo(task, loss_type=loss_type, **kwargs) for loss_type in loss_types}


# ------------------------------------------------------------------------------- the loss, TRL's and ours
@dataclass(frozen=True)
class FixedBatch:
    """Prompts and completions of one batch: row ``i`` answers prompt ``prompt_rows[i]``; rows come in groups."""

    prompt_rows: tuple[int, ...]
    completions: tuple[tuple[int, ...], ...]
    group_size: int


def fixed_batch(task: SequenceTask, group_size: int = 4, seed: int = 0) -> FixedBatch:
    """One group per prompt: ``group_size`` distinct answers drawn uniformly, at least one reward differing."""
    rng = np.random.default_rng(seed)
    rows, completions = [], []
    for prompt_id in range(len(task.prompts)):
        answers = task.answers(prompt_id)
        rewards = np.array([task.reward(prompt_id, a) for a in answers])
        best = int(np.argmax(rewards))
        others = [i for i in range(len(answers)) if i != best]
        picks = [best] + list(rng.choice(others, size=group_size - 1, replace=False))
        rng.shuffle(picks)
        rows += [prompt_id] * group_size
        completions += [tuple(answers[i]) for i in picks]
    return FixedBatch(tuple(rows), tuple(completions), group_size)


def distinct_length_batches(task: SequenceTask, group_size: int = 4, n: int = 2) -> list[FixedBatch]:
    """The first ``n`` of :func:`fixed_batch` (seed 0, 1, ...) whose total numbers of completion tokens differ."""
    batches, totals = [], set()
    for seed in range(1000):
        batch = fixed_batch(task, group_size, seed)
        total = sum(len(c) for c in batch.completions)
        if total not in totals:
            batches.append(batch)
            totals.add(total)
        if len(batches) == n:
            return batches
    raise ValueError(f"fewer than {n} distinct total lengths among 1000 batches of this task")


def batch_rewards(task: SequenceTask, batch: FixedBatch) -> np.ndarray:
    return np.array([task.reward(p, c) for p, c in zip(batch.prompt_rows, batch.completions)])


def batch_advantages(rewards, group_size: int, scale_rewards: str) -> np.ndarray:
    """The advantages of a batch made of consecutive groups: the book's group estimators, or the batch std."""
    check_choice(scale_rewards, "scale_rewards", SCALE_REWARDS)
    groups = np.asarray(rewards, dtype=np.float64).reshape(-1, group_size)
    if scale_rewards == "group":
        return group_advantages(groups, "grpo_no_length").ravel()  # (r - mean) / (std + eps), std per group
    centred = group_advantages(groups, "batch_mean").ravel()  # r - group mean
    if scale_rewards == "none":
        return centred
    return centred / (np.std(groups, ddof=1) + STD_EPS)


def library_loss(logps, old_logps, ref_logps, mask, advantages, loss_type: str, beta: float = 0.0,
                 epsilon_low: float = 0.2, epsilon_high: float = 0.2, max_completion_length: int | None = None,
                 kl_ratio: bool = True, gradient_accumulation_steps: int = 1, dapo_tokens: float | None = None):
    r"""The clipped-ratio loss with the k3 KL term and ``loss_type``'s averaging (module docstring), a tensor.

    ``logps``, ``old_logps``, ``ref_logps`` and ``mask`` have shape (B, T); ``advantages`` shape (B,).
    ``kl_ratio`` multiplies the k3 term by the (unclipped) ratio :math:`\rho_{i,t}`, as TRL's
    ``use_bias_correction_kl`` (on by default in TRL 1.x): the answers were drawn from the old model, so this
    makes the KL term an importance-weighted estimate of the KL of the current one.  As in TRL, ``grpo``, ``bnpo``
    and ``dr_grpo`` are divided by ``gradient_accumulation_steps``; ``dapo`` divides the token sum by
    ``dapo_tokens`` (TRL: the generation batch's tokens x accumulation steps / steps per generation / processes),
    by default this batch's number of tokens, where it equals ``bnpo``.
    """
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    mask = mask.to(logps.dtype)
    advantages = torch.as_tensor(advantages, dtype=logps.dtype)[:, None]
    ratio = torch.exp(logps - old_logps)
    clipped = torch.clamp(ratio, 1 - epsilon_low, 1 + epsilon_high)
    per_token = -torch.min(ratio * advantages, clipped * advantages)
    if beta != 0.0:
        k3 = torch.exp(ref_logps - logps) - (ref_logps - logps) - 1
        per_token = per_token + beta * (k3 * ratio if kl_ratio else k3)
    if loss_type == "dapo":
        tokens = mask.sum().clamp(min=1.0) if dapo_tokens is None else max(float(dapo_tokens), 1.0)
        return (per_token * mask).sum() / tokens
    if loss_type == "grpo":
        loss = ((per_token * mask).sum(-1) / mask.sum(-1).clamp(min=1.0)).mean()
    elif loss_type == "bnpo":
        loss = (per_token * mask).sum() / mask.sum().clamp(min=1.0)
    else:
        loss = (per_token * mask).sum() / (logps.shape[0] * max_completion_length)
    return loss / gradient_accumulation_steps


def perturb(model, scale: float, seed: int):
    """A copy of ``model`` with Gaussian noise of standard deviation ``scale`` added to its trainable weights."""
    other = copy.deepcopy(model)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in trainable_parameters(other):
            p.add_(scale * torch.randn(p.shape, generator=generator, dtype=p.dtype))
    return other


@dataclass(frozen=True)
class CheckModels:
    """The three parameter values of one cross-check: reference, old (sampling) and current."""

    reference: object
    old: object
    current: object


def check_models(task: SequenceTask, seed: int = 0, old_noise: float = 0.3, step_noise: float = 0.05,
                 dtype=torch.float64) -> CheckModels:
    """Reference = :func:`make_model`; old = reference + noise; current = old + noise (so ratios leave the clip)."""
    reference = make_model(task, seed, dtype=dtype)
    old = perturb(reference, old_noise, seed + 1)
    return CheckModels(reference, old, perturb(old, step_noise, seed + 2))


def _rows(task, tokenizer, batch):
    prompts = [prompt_token_ids(tokenizer, task, p) for p in batch.prompt_rows]
    return prompts, [list(c) for c in batch.completions]


def library_loss_on_batch(models: CheckModels, tokenizer, task: SequenceTask, batch: FixedBatch, loss_type: str,
                          scale_rewards: str, num_iterations: int, beta: float, epsilon: float = 0.2):
    """The library's loss on the batch at ``models.current`` (old = current when ``num_iterations == 1``)."""
    prompts, completions = _rows(task, tokenizer, batch)
    pad = tokenizer.pad_token_id
    logps, mask = sequence_log_probs(models.current, prompts, completions, pad)
    with torch.no_grad():
        old = logps.detach() if num_iterations == 1 else sequence_log_probs(models.old, prompts, completions, pad)[0]
        ref = sequence_log_probs(models.reference, prompts, completions, pad)[0]
    advantages = batch_advantages(batch_rewards(task, batch), batch.group_size, scale_rewards)
    return library_loss(logps, old, ref, mask, advantages, loss_type, beta, epsilon, epsilon, task.max_length)


def trl_loss_on_batch(models: CheckModels, tokenizer, task: SequenceTask, batch: FixedBatch, loss_type: str,
                      scale_rewards: str, num_iterations: int, beta: float, epsilon: float = 0.2):
    """TRL's loss on the batch: ``GRPOTrainer`` scores the completions (rewards, advantages, old log-probs at
    ``models.old``, reference log-probs from ``models.reference``) and ``compute_loss`` runs at ``models.current``.

    The completions enter through TRL's ``rollout_func`` hook; the trainer's model is a copy of ``models.old``
    whose weights are set to ``models.current`` between scoring and the loss (as after one optimizer step).
    Returns ``(loss, model)`` with the gradient left in the model's ``.grad``.
    """
    prompts, completions = _rows(task, tokenizer, batch)

    def rollout(prompt_texts, trainer):
        return {"prompt_ids": prompts, "completion_ids": completions, "logprobs": None}

    model = copy.deepcopy(models.old if num_iterations > 1 else models.current)
    with tempfile.TemporaryDirectory() as directory:
        if beta != 0.0:
            save_reference(models.reference, os.path.join(directory, "reference"))
            model.config._name_or_path = models.reference.config._name_or_path
        args = grpo_config(task, directory, loss_type=loss_type, scale_rewards=scale_rewards,
                           group_size=batch.group_size, prompts_per_step=len(batch.prompt_rows) // batch.group_size,
                           beta=beta, num_iterations=num_iterations, epsilon=epsilon, steps=1)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*rollout_func.*")  # TRL calls the hook experimental
            trainer = make_trainer(model, tokenizer, task, args, rollout_func=rollout)
        if beta != 0.0:
            trainer.ref_model.to(models.reference.dtype)
        model.train()
        rows = [{"prompt": task.prompts[p].text, "prompt_id": p} for p in batch.prompt_rows]
        inputs = trainer._generate_and_score_completions(rows)
        if num_iterations > 1:
            if "old_per_token_logps" not in inputs:
                raise RuntimeError("TRL did not keep old log-probabilities for num_iterations > 1")
            model.load_state_dict(models.current.state_dict())
        model.zero_grad()
        trainer.current_gradient_accumulation_steps = args.gradient_accumulation_steps  # as its training loop does
        loss = trainer.compute_loss(model, inputs)
        loss.backward()
    return loss.detach(), model


@dataclass(frozen=True)
class CrossCheck:
    """TRL's loss and the library's on one batch, and their largest differences (loss, any gradient entry)."""

    loss_type: str
    scale_rewards: str
    num_iterations: int
    beta: float
    trl_loss: float
    library_loss: float
    loss_difference: float
    gradient_difference: float
    gradient_norm: float
    clipped_fraction: float

    def as_row(self) -> dict:
        return {"loss_type": self.loss_type, "scale_rewards": self.scale_rewards,
                "num_iterations": self.num_iterations, "beta": self.beta, "TRL loss": self.trl_loss,
                "library loss": self.library_loss, "|loss diff|": self.loss_difference,
                "max |grad diff|": self.gradient_difference, "|grad|": self.gradient_norm,
                "clipped tokens": self.clipped_fraction}


def _flat_grad(model) -> torch.Tensor:
    return torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1)
                      for p in trainable_parameters(model)])


def _clipped_fraction(models, tokenizer, task, batch, num_iterations, epsilon):
    if num_iterations == 1:
        return 0.0
    prompts, completions = _rows(task, tokenizer, batch)
    with torch.no_grad():
        now, mask = sequence_log_probs(models.current, prompts, completions, tokenizer.pad_token_id)
        old, _ = sequence_log_probs(models.old, prompts, completions, tokenizer.pad_token_id)
    ratio = torch.exp(now - old)
    outside = ((ratio < 1 - epsilon) | (ratio > 1 + epsilon)) & mask.bool()
    return float(outside.sum() / mask.sum())


def cross_check(task: SequenceTask, loss_type: str, scale_rewards: str, num_iterations: int = 1, beta: float = 0.04,
                batch: FixedBatch | None = None, models: CheckModels | None = None, tokenizer=None,
                epsilon: float = 0.2) -> CrossCheck:
    """TRL's loss and gradient against :func:`library_loss` on one fixed batch (float64 models)."""
    tokenizer = make_tokenizer(task) if tokenizer is None else tokenizer
    batch = fixed_batch(task) if batch is None else batch
    models = check_models(task) if models is None else models
    mine_model = copy.deepcopy(models.current)
    mine_models = CheckModels(models.reference, models.old, mine_model)
    mine = library_loss_on_batch(mine_models, tokenizer, task, batch, loss_type, scale_rewards, num_iterations, beta,
                                 epsilon)
    mine_model.zero_grad()
    mine.backward()
    mine = mine.detach()
    theirs, trl_model = trl_loss_on_batch(models, tokenizer, task, batch, loss_type, scale_rewards, num_iterations,
                                          beta, epsilon)
    g_mine, g_trl = _flat_grad(mine_model), _flat_grad(trl_model)
    return CrossCheck(loss_type, scale_rewards, num_iterations, beta, float(theirs), float(mine),
                      abs(float(theirs) - float(mine)), float((g_trl - g_mine).abs().max()),
                      float(g_mine.norm()), _clipped_fraction(models, tokenizer, task, batch, num_iterations, epsilon))


def cross_check_table(task: SequenceTask | None = None, beta: float = 0.04, num_iterations=(1, 2),
                      loss_types=LOSS_TYPES, scale_rewards=SCALE_REWARDS, group_size: int = 4,
                      seed: int = 0) -> list[dict]:
    """:func:`cross_check` for every ``loss_type`` x ``scale_rewards`` x ``num_iterations`` on ONE fixed batch."""
    task = _default_task() if task is None else task
    tokenizer, batch, models = make_tokenizer(task), fixed_batch(task, group_size, seed), check_models(task, seed)
    return [cross_check(task, lt, sr, n, beta, batch, models, tokenizer).as_row()
            for lt in loss_types for sr in scale_rewards for n in num_iterations]


def _default_task() -> SequenceTask:
    return two_prompt_task()


# --------------------------------------------------------------------- "this book's estimator is TRL's X"
def book_update_on_batch(model, tokenizer, task: SequenceTask, batch: FixedBatch, estimator: str) -> torch.Tensor:
    r"""The book's group update :math:`u = \frac{1}{B}\sum_i A_i w_i \nabla \log \pi_\theta(o_i)` on the batch
    (equation ``eq-group-update``; groups as in :func:`reinforce_edu.group_estimators.group_advantages`)."""
    spec = get_estimator(estimator)
    prompts, completions = _rows(task, tokenizer, batch)
    logps, mask = sequence_log_probs(model, prompts, completions, tokenizer.pad_token_id)
    rewards = batch_rewards(task, batch).reshape(-1, batch.group_size)
    advantages = group_advantages(rewards, spec).ravel()
    lengths = mask.sum(-1).double().numpy()
    weights = 1.0 / lengths if spec.normalize_length else np.ones_like(lengths)
    coefficients = torch.as_tensor(advantages * weights / len(lengths), dtype=logps.dtype)
    params = trainable_parameters(model)
    grads = torch.autograd.grad((coefficients * logps.sum(-1)).sum(), params)
    return torch.cat([g.reshape(-1) for g in grads])


def estimator_table(task: SequenceTask | None = None, group_size: int = 4, n_batches: int = 2,
                    tolerance: float = 1e-6, loss_types=LOSS_TYPES, scale_rewards=SCALE_REWARDS) -> list[dict]:
    r"""Rows "this book's estimator is TRL's setting X", decided on ``n_batches`` fixed batches whose numbers of
    tokens differ (:func:`distinct_length_batches`).

    For each TRL setting (on-policy, ``num_iterations=1``, ``beta=0``), TRL's update :math:`-\nabla` loss is
    compared with every estimator of :data:`reinforce_edu.group_estimators.ESTIMATORS` on each batch: the best
    scale :math:`c` and the relative residual :math:`\|g - c u\| / \|g\|`.  An estimator matches when the residual
    is below ``tolerance`` on every batch; ``constant scale`` says whether :math:`c` is the same on all of them
    (a fixed rescaling, e.g. :math:`1/L_{\max}`) or depends on the batch (e.g. one over its number of tokens).
    """
    task = _default_task() if task is None else task
    tokenizer = make_tokenizer(task)
    models = check_models(task)
    batches = distinct_length_batches(task, group_size, n_batches)
    book = {name: [book_update_on_batch(models.current, tokenizer, task, b, name) for b in batches]
            for name in ESTIMATORS}
    rows = []
    for loss_type in loss_types:
        for scale in scale_rewards:
            trl_updates = []
            for b in batches:
                _, trl_model = trl_loss_on_batch(models, tokenizer, task, b, loss_type, scale, 1, 0.0)
                trl_updates.append(-_flat_grad(trl_model))
            match, scales = None, [float("nan")] * len(batches)
            for name, updates in book.items():
                cs = [float(g @ u / (u @ u)) for g, u in zip(trl_updates, updates)]
                residuals = [float((g - c * u).norm() / g.norm()) for g, u, c in zip(trl_updates, updates, cs)]
                if max(residuals) < tolerance:
                    match, scales = name, cs
                    break
            row = {"loss_type": loss_type, "scale_rewards": scale, "book estimator": match}
            row.update({f"scale (batch {k + 1})": c for k, c in enumerate(scales)})
            row["constant scale"] = bool(match) and max(scales) - min(scales) <= tolerance * abs(scales[0])
            rows.append(row)
    return rows


# ------------------------------------------------------------------ exact expected update of a TRL setting
def trl_coefficients(rewards, lengths, loss_type: str, scale_rewards: str, max_completion_length: int):
    r"""The coefficient :math:`c_i` of :math:`\nabla \log \pi_\theta(o_i)` in TRL's on-policy update
    :math:`u = -\nabla \text{loss} = \sum_i c_i \nabla \log \pi_\theta(o_i)` (ratio 1, ``beta = 0``).

    ``rewards`` and ``lengths`` have shape (..., B): one batch of B answers on the last axis, which is also the
    group (one prompt per batch), so ``scale_rewards="batch"`` equals ``"group"`` here.
    """
    check_choice(loss_type, "loss_type", LOSS_TYPES)
    check_choice(scale_rewards, "scale_rewards", SCALE_REWARDS)
    r = np.asarray(rewards, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    advantages = r - r.mean(axis=-1, keepdims=True)
    if scale_rewards != "none":
        advantages = advantages / (r.std(axis=-1, ddof=1, keepdims=True) + STD_EPS)
    size = r.shape[-1]
    if loss_type == "grpo":
        return advantages / (size * lengths)
    if loss_type in ("bnpo", "dapo"):
        return advantages / lengths.sum(axis=-1, keepdims=True)
    return advantages / (size * max_completion_length)


@dataclass(frozen=True)
class SettingAnalysis:
    r"""Exact :math:`J`, :math:`\nabla J`, :math:`\mathbb{E}[u]` and per-parameter :math:`\mathrm{Var}[u]` of one
    TRL setting on one prompt (the attributes of :class:`reinforce_edu.group_estimators.GroupAnalysis`)."""

    loss_type: str
    scale_rewards: str
    group_size: int
    expected_reward: float
    gradient: np.ndarray
    expected_update: np.ndarray
    variance: np.ndarray

    @property
    def best_scale(self) -> float:
        return float(self.expected_update @ self.gradient / (self.gradient @ self.gradient))

    @property
    def relative_bias(self) -> float:
        return float(np.linalg.norm(self.expected_update - self.gradient) / np.linalg.norm(self.gradient))

    @property
    def residual_bias(self) -> float:
        r""":math:`\|\mathbb{E}[u] - c \nabla J\| / \|\nabla J\|` at the best scale :math:`c`: the bias no step size
        removes."""
        rest = self.expected_update - self.best_scale * self.gradient
        return float(np.linalg.norm(rest) / np.linalg.norm(self.gradient))

    @property
    def cosine(self) -> float:
        norms = np.linalg.norm(self.expected_update) * np.linalg.norm(self.gradient)
        return float(self.expected_update @ self.gradient / norms)

    @property
    def angle_degrees(self) -> float:
        return float(np.degrees(np.arccos(np.clip(self.cosine, -1.0, 1.0))))

    @property
    def total_variance(self) -> float:
        return float(self.variance.sum())


def exact_setting_analysis(model, tokenizer, task: SequenceTask, loss_type: str, scale_rewards: str,
                           group_size: int = 4, prompt_id: int = 0, limit: int = 2_000_000,
                           table=None) -> SettingAnalysis:
    r"""Exact expected update and variance of TRL's on-policy update for one group of ``group_size`` answers.

    By exchangeability :math:`\mathbb{E}[u] = K\,\mathbb{E}[c_1 s_1]`, and :math:`c_1` depends on the answers
    only through their (reward, length) *classes*; so, with :math:`S_k = \sum_{o \in k} P(o) s_o` and
    :math:`T_k = \sum_{o \in k} P(o) s_o^2`,

    .. math::

        \mathbb{E}[u] = K \sum_k m_k S_k, \qquad
        \mathbb{E}[u_d^2] = K \sum_k m^{(2)}_k T_{k,d} + K (K-1) \sum_{k,l} M_{kl} S_{k,d} S_{l,d},

    with :math:`m_k = \mathbb{E}[c_1 \mid k_1 = k]`, :math:`m^{(2)}_k = \mathbb{E}[c_1^2 \mid k_1 = k]` and
    :math:`M_{kl} = \mathbb{E}[c_1 c_2 \mid k_1 = k, k_2 = l]`, each enumerated over the other answers' classes
    (as :func:`reinforce_edu.group_estimators.exact_group_analysis` does over reward values).  ``table`` is
    :func:`answer_scores` of the model and prompt, when already computed.
    """
    group_size = check_positive_int(group_size, "group_size")
    if group_size < 2:
        raise ValueError(f"a TRL group needs at least 2 answers, got group_size = {group_size}")
    table = answer_scores(model, tokenizer, task, prompt_id) if table is None else table
    probabilities, rewards, lengths, scores = table
    keys = sorted(set(zip(rewards.tolist(), lengths.tolist())))
    inverse = np.array([keys.index(k) for k in zip(rewards.tolist(), lengths.tolist())])
    class_reward = np.array([k[0] for k in keys])
    class_length = np.array([k[1] for k in keys])
    class_prob = np.bincount(inverse, weights=probabilities, minlength=len(keys))
    if len(keys) ** (group_size - 1) > limit:
        raise ValueError(f"{len(keys)} answer classes and group_size = {group_size} need "
                         f"{len(keys) ** (group_size - 1):,} terms (more than {limit:,}); use a smaller group")

    def moments(head):
        """E over the other answers' classes of c_1 (and c_1 c_2), the first len(head) classes fixed."""
        n_rest = group_size - len(head)
        if n_rest == 0:
            rest = np.zeros((1, 0), dtype=int)
        else:
            rest = np.array(list(itertools.product(range(len(keys)), repeat=n_rest)), dtype=int)
        weight = np.prod(class_prob[rest], axis=1)
        groups = np.concatenate([np.tile(head, (len(rest), 1)), rest], axis=1)
        c = trl_coefficients(class_reward[groups], class_length[groups], loss_type, scale_rewards, task.max_length)
        return weight, c

    m1, m2 = np.zeros(len(keys)), np.zeros(len(keys))
    for k in range(len(keys)):
        weight, c = moments([k])
        m1[k], m2[k] = weight @ c[:, 0], weight @ c[:, 0] ** 2
    cross = np.zeros((len(keys), len(keys)))
    for k in range(len(keys)):
        for j in range(len(keys)):
            weight, c = moments([k, j])
            cross[k, j] = weight @ (c[:, 0] * c[:, 1])
    S = np.stack([(probabilities * (inverse == k)) @ scores for k in range(len(keys))])
    T = np.stack([(probabilities * (inverse == k)) @ scores ** 2 for k in range(len(keys))])
    mean = group_size * (m1 @ S)
    second = group_size * (m2 @ T) + group_size * (group_size - 1) * np.einsum("kl,kd,ld->d", cross, S, S)
    gradient = (probabilities * rewards) @ scores
    return SettingAnalysis(loss_type, scale_rewards, group_size, float(probabilities @ rewards), gradient, mean,
                           np.maximum(second - mean ** 2, 0.0))


def exact_update_table(task: SequenceTask | None = None, model=None, tokenizer=None, group_size: int = 4,
                       prompt_id: int = 0, loss_types=LOSS_TYPES, scale_rewards=("group", "none"),
                       tolerance: float = 1e-9) -> list[dict]:
    r"""One row per TRL setting: exact relative bias, best scale, residual bias, cosine and angle to
    :math:`\nabla J`, total variance and variance / scale²; ``follows grad J`` when the residual bias is below
    ``tolerance`` (the expected update is a positive multiple of :math:`\nabla J`).  ``"batch"`` is left out by
    default: with one prompt per batch it equals ``"group"``."""
    task = _default_task() if task is None else task
    tokenizer = make_tokenizer(task) if tokenizer is None else tokenizer
    model = make_model(task, dtype=torch.float64) if model is None else model
    table = answer_scores(model, tokenizer, task, prompt_id)
    rows = []
    for loss_type in loss_types:
        for scale in scale_rewards:
            a = exact_setting_analysis(model, tokenizer, task, loss_type, scale, group_size, prompt_id, table=table)
            rows.append({
                "loss_type": loss_type, "scale_rewards": scale, "relative bias": a.relative_bias,
                "best scale": a.best_scale, "residual bias": a.residual_bias, "cosine": a.cosine,
                "angle (degrees)": a.angle_degrees, "total variance": a.total_variance,
                "variance / scale²": a.total_variance / a.best_scale ** 2,
                "follows grad J": a.residual_bias < tolerance and a.best_scale > 0,
            })
    return rows


def monte_carlo_reward(model, tokenizer, task: SequenceTask, n: int, seed: int = 0, prompt_id: int = 0) -> float:
    """Mean verifier reward of ``n`` answers sampled with ``model.generate`` (seeded; global RNG untouched)."""
    prompt = torch.tensor([prompt_token_ids(tokenizer, task, prompt_id)] * n)
    with torch.random.fork_rng(devices=[]), torch.no_grad():
        torch.manual_seed(seed)
        out = model.generate(input_ids=prompt, attention_mask=torch.ones_like(prompt), do_sample=True, top_k=0,
                             top_p=1.0, temperature=1.0, max_new_tokens=task.max_length,
                             eos_token_id=tokenizer.eos_token_id, pad_token_id=tokenizer.pad_token_id)
    rewards = []
    for row in out[:, prompt.shape[1]:].tolist():
        answer = []
        for t in row:
            answer.append(t)
            if t == task.eos:
                break
        rewards.append(task.reward(prompt_id, answer))
    return float(np.mean(rewards))


def reward_moments(model, tokenizer, task: SequenceTask, prompt_id: int = 0) -> tuple[float, float]:
    """Exact mean and variance of the reward of one sampled answer to one prompt."""
    with torch.no_grad():
        probabilities = answer_log_probs(model, tokenizer, task, prompt_id).double().exp().numpy()
    rewards = np.array([task.reward(prompt_id, a) for a in task.answers(prompt_id)])
    mean = float(probabilities @ rewards)
    return mean, float(probabilities @ (rewards - mean) ** 2)


def bernstein_radius(variance: float, n: int, reward_range: float, delta: float) -> float:
    r"""Bernstein's bound: :math:`|\bar R_n - J| \le \sqrt{2 \sigma^2 \ln(2/\delta) / n} + 2 b \ln(2/\delta) / (3n)`
    with probability at least :math:`1 - \delta`, for rewards in an interval of length :math:`b`."""
    log_term = math.log(2.0 / delta)
    return math.sqrt(2.0 * variance * log_term / n) + 2.0 * reward_range * log_term / (3.0 * n)
