r"""The book's token task inside Hugging Face TRL (``GRPOTrainer``), checked exactly.

Needs the ``llm`` extra (``pip install reinforce-edu[llm]``: trl, transformers, tokenizers, datasets).  Importing
this package first calls :func:`use_offline_hub`, which sets the Hugging Face offline variables
(:data:`OFFLINE_VARIABLES`) before transformers, datasets or trl are imported (they read them at import), so
nothing here touches the network; models are made from a config, never downloaded.

The package has one module per idea: :mod:`~reinforce_edu.trl_grpo.model` (the tiny model, its tokenizer and the
exact sums), :mod:`~reinforce_edu.trl_grpo.train` (training with ``GRPOTrainer``),
:mod:`~reinforce_edu.trl_grpo.crosscheck` (the library's formula for TRL's loss, checked against TRL) and
:mod:`~reinforce_edu.trl_grpo.analysis` (the exact expected update of each TRL setting).  Every public name is
also importable from the package itself.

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
reference, old = reference + noise, current = old + noise, so ratios differ from 1 and clipping acts);
:func:`special_cases_table` -> the rows without the KL ratio, with TRL's sequence-level ratio and with a generation
batch of two micro-batches.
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
:func:`monte_carlo_reward` and :func:`reward_moments` serve the statistical test of J.

The loss that :func:`library_loss` computes, and that :func:`cross_check` compares with TRL's, is written out in
:mod:`~reinforce_edu.trl_grpo.crosscheck` (:data:`TOKEN_LOSS`, the per-token loss with the k3 term times the
differentiable ratio when ``use_bias_correction_kl`` is on, and :data:`LOSS_AGGREGATIONS`, each ``loss_type``'s
division).  ``bnpo`` and ``dapo`` coincide only while one generation batch is one micro-batch (one process, no
gradient accumulation, ``steps_per_generation = 1``): ``dapo`` divides by the whole generation batch's tokens,
``bnpo`` by the micro-batch's own.

What TRL does by default, its version and the range this package is tested with are read from the installed TRL
by :mod:`~reinforce_edu.trl_grpo.defaults` (:func:`grpo_config_defaults`, :func:`trl_version`,
:func:`declared_trl_range`); the settings a run depends on are passed explicitly (:data:`EXPLICIT_SETTINGS`).
"""

from __future__ import annotations

import os

#: The Hugging Face variables that keep transformers, datasets and the hub offline.
OFFLINE_VARIABLES = {"HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}


def use_offline_hub() -> None:
    """Set :data:`OFFLINE_VARIABLES` in ``os.environ``: called before this package imports the Hugging Face stack."""
    os.environ.update(OFFLINE_VARIABLES)


use_offline_hub()

from .analysis import (  # noqa: E402
    SettingAnalysis,
    exact_setting_analysis,
    exact_update_table,
    monte_carlo_reward,
    reward_moments,
    trl_coefficients,
)
from .crosscheck import (  # noqa: E402
    IMPORTANCE_SAMPLING_LEVELS,
    LOSS_AGGREGATIONS,
    TOKEN_LOSS,
    CheckModels,
    CheckSettings,
    CrossCheck,
    FixedBatch,
    aggregate_token_loss,
    batch_advantages,
    batch_rewards,
    book_update_on_batch,
    check_models,
    cross_check,
    cross_check_table,
    distinct_length_batches,
    estimator_table,
    fixed_batch,
    library_loss,
    library_loss_on_batch,
    perturb,
    special_cases_table,
    trl_loss_on_batch,
    uneven_batch,
)
from .defaults import (  # noqa: E402
    EXPLICIT_SETTINGS,
    REPORTED_SETTINGS,
    declared_trl_range,
    grpo_config_defaults,
    resolved_config,
    run_settings,
    sorts_micro_batches_by_length,
    trl_in_declared_range,
    trl_version,
)
from .model import (  # noqa: E402
    LOSS_TYPES,
    MASK_LOGIT,
    MODEL_TYPE,
    PAD,
    SCALE_REWARDS,
    STD_EPS,
    UNK,
    AnswerMaskedGPT2Config,
    AnswerMaskedGPT2LMHeadModel,
    answer_log_probs,
    answer_probabilities,
    answer_scores,
    exact_expected_reward,
    float64_model,
    make_model,
    make_tokenizer,
    prompt_token_ids,
    sequence_log_probs,
    token_list,
    trainable_parameters,
)
from .train import (  # noqa: E402
    ExactRewardCallback,
    GRPORun,
    grpo_config,
    learning_curves,
    make_trainer,
    prompt_dataset,
    run_training,
    save_reference,
    task_reward_function,
    train_grpo,
)

__all__ = [
    "OFFLINE_VARIABLES", "use_offline_hub",
    # model, tokenizer, exact sums
    "LOSS_TYPES", "SCALE_REWARDS", "STD_EPS", "MASK_LOGIT", "PAD", "UNK", "MODEL_TYPE",
    "AnswerMaskedGPT2Config", "AnswerMaskedGPT2LMHeadModel", "token_list", "make_tokenizer", "make_model",
    "prompt_token_ids", "sequence_log_probs", "answer_log_probs", "float64_model", "answer_probabilities",
    "exact_expected_reward", "trainable_parameters", "answer_scores",
    # what TRL says: version, tested range, defaults
    "trl_version", "declared_trl_range", "trl_in_declared_range", "grpo_config_defaults", "resolved_config",
    "run_settings", "sorts_micro_batches_by_length", "REPORTED_SETTINGS", "EXPLICIT_SETTINGS",
    # training
    "task_reward_function", "prompt_dataset", "ExactRewardCallback", "grpo_config", "make_trainer",
    "run_training", "save_reference", "GRPORun", "train_grpo", "learning_curves",
    # the loss, TRL's and ours
    "TOKEN_LOSS", "LOSS_AGGREGATIONS", "IMPORTANCE_SAMPLING_LEVELS", "aggregate_token_loss",
    "FixedBatch", "fixed_batch", "distinct_length_batches", "batch_rewards", "batch_advantages", "library_loss",
    "perturb", "CheckModels", "check_models", "CheckSettings", "library_loss_on_batch", "trl_loss_on_batch",
    "CrossCheck", "cross_check", "cross_check_table", "special_cases_table", "uneven_batch", "book_update_on_batch",
    "estimator_table",
    # exact expected update of a TRL setting
    "trl_coefficients", "SettingAnalysis", "exact_setting_analysis", "exact_update_table", "monte_carlo_reward",
    "reward_moments",
]
