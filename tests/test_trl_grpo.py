"""Tests of reinforce_edu.trl_grpo: the token task inside TRL's GRPOTrainer, checked exactly.

trl, transformers, tokenizers and datasets are the package's ``llm`` extra (the test extra installs it).  They are
imported when the first test runs, not when pytest collects this file (tests/deferred.py), so the file names its
extras itself.
"""

from __future__ import annotations

import importlib
import itertools
import os

import numpy as np
import pytest
import torch
from deferred import Deferred
from properties import bernstein_radius

from reinforce_edu.loss_aggregation import LOSS_TYPES
from reinforce_edu.sequences import arithmetic_task, two_prompt_task

pytestmark = [pytest.mark.torch, pytest.mark.llm]

trl = Deferred("trl")
trl_grpo = Deferred("reinforce_edu.trl_grpo")

TOLERANCE = 1e-6
#: trl_grpo.SCALE_REWARDS, spelled out so that collecting the parametrized tests imports no TRL (checked below).
SCALE_REWARDS = ("group", "batch", "none")


def test_the_parameters_are_the_packages_settings():
    assert trl_grpo.SCALE_REWARDS == SCALE_REWARDS and trl_grpo.LOSS_TYPES is LOSS_TYPES


@pytest.fixture(scope="module")
def check_setup():
    task = two_prompt_task()
    return task, trl_grpo.make_tokenizer(task), trl_grpo.fixed_batch(task), trl_grpo.check_models(task)


def test_offline_variables_are_set():
    for name, value in trl_grpo.OFFLINE_VARIABLES.items():
        assert os.environ[name] == value


def test_tokenizer_ids_are_the_task_tokens():
    task = two_prompt_task()
    tokenizer = trl_grpo.make_tokenizer(task)
    for k, token in enumerate(task.vocabulary):
        assert tokenizer.convert_tokens_to_ids(token) == k
    assert tokenizer.eos_token_id == task.eos
    ids = tokenizer("5+7=", add_special_tokens=False)["input_ids"]
    assert tokenizer.convert_ids_to_tokens(ids) == ["5", "+", "7", "="]


def test_model_puts_all_mass_on_the_answers():
    task = arithmetic_task()
    tokenizer, model = trl_grpo.make_tokenizer(task), trl_grpo.make_model(task)
    with torch.no_grad():
        probabilities = trl_grpo.answer_log_probs(model, tokenizer, task).double().exp()
    assert len(probabilities) == task.n_answers_per_prompt == 31
    assert abs(float(probabilities.sum()) - 1.0) < 1e-6
    # the same seed gives the same model; another seed another one
    again, other = trl_grpo.make_model(task, seed=0), trl_grpo.make_model(task, seed=1)
    assert all(torch.equal(a, b) for a, b in zip(model.parameters(), again.parameters()))
    assert not torch.equal(model.transformer.wte.weight, other.transformer.wte.weight)


def test_exact_reward_against_monte_carlo_with_a_bernstein_bound():
    task = arithmetic_task(verifier="partial")
    tokenizer, model = trl_grpo.make_tokenizer(task), trl_grpo.make_model(task, seed=3)
    exact = trl_grpo.exact_expected_reward(model, tokenizer, task)
    mean, variance = trl_grpo.reward_moments(model, tokenizer, task)
    assert mean == pytest.approx(exact, abs=1e-12)
    n = 4000
    estimate = trl_grpo.monte_carlo_reward(model, tokenizer, task, n, seed=0)
    # partial credit lies in [0, 1]; false-failure probability 1e-6
    assert abs(estimate - exact) <= bernstein_radius(variance, 1.0, n, 1e-6)


def test_exact_reward_of_a_model_sure_of_the_answer():
    task = arithmetic_task()
    tokenizer, model = trl_grpo.make_tokenizer(task), trl_grpo.make_model(task)
    with torch.no_grad():  # make "2" then "<eos>" overwhelmingly likely whatever the position
        model.lm_head.weight.zero_()
        model.lm_head.bias[1] = 30.0
        model.lm_head.bias[2] = 0.0
    # J = P("2") P("<eos>"): the right answer needs the unlikely end token
    probabilities = trl_grpo.answer_log_probs(model, tokenizer, task).detach().double().exp().numpy()
    p2 = np.exp(30.0) / (np.exp(30.0) + 2.0)
    p_other = 1.0 / (np.exp(30.0) + 2.0)
    expected = p2 * p_other  # "2" then "<eos>"
    assert trl_grpo.exact_expected_reward(model, tokenizer, task) == pytest.approx(expected, rel=1e-5)
    assert probabilities.max() == pytest.approx(p2 ** 4, rel=1e-5)  # "2222" is the likeliest answer


@pytest.mark.parametrize("num_iterations", [1, 2])
@pytest.mark.parametrize("scale_rewards", SCALE_REWARDS)
@pytest.mark.parametrize("loss_type", LOSS_TYPES)
def test_library_loss_equals_trl_loss_and_gradient(check_setup, loss_type, scale_rewards, num_iterations):
    task, tokenizer, batch, models = check_setup
    check = trl_grpo.cross_check(task, loss_type, scale_rewards, num_iterations, 0.04, batch, models, tokenizer)
    assert check.loss_difference <= TOLERANCE
    assert check.gradient_difference <= TOLERANCE
    assert check.gradient_norm > 0.1  # the comparison is not between two zeros
    if num_iterations == 2:  # old and current models differ: ratios leave the clip range on some tokens
        assert 0.0 < check.clipped_fraction < 1.0


def test_cross_check_catches_a_wrong_formula(check_setup):
    task, tokenizer, batch, models = check_setup
    right = trl_grpo.cross_check(task, "dr_grpo", "none", 1, 0.04, batch, models, tokenizer)
    wrong = trl_grpo.cross_check(task, "bnpo", "none", 1, 0.04, batch, models, tokenizer)
    # dr_grpo divides by B * L_max, bnpo by the number of tokens: on this batch the two must differ
    assert abs(right.trl_loss - wrong.trl_loss) > 100 * TOLERANCE


def test_estimator_table_names_the_book_estimators():
    rows = trl_grpo.estimator_table(loss_types=("grpo", "bnpo", "dr_grpo"), scale_rewards=("group", "none"))
    table = {(r["loss_type"], r["scale_rewards"]): r for r in rows}
    assert table["grpo", "group"]["book estimator"] == "grpo"
    assert table["grpo", "group"]["scale (batch 1)"] == pytest.approx(1.0, abs=1e-6)
    assert table["grpo", "none"]["book estimator"] == "grpo_no_std"
    assert table["dr_grpo", "none"]["book estimator"] == "batch_mean"  # Dr. GRPO: the batch mean, up to scale
    assert table["dr_grpo", "none"]["constant scale"]
    assert table["dr_grpo", "none"]["scale (batch 1)"] == pytest.approx(1 / two_prompt_task().max_length, rel=1e-6)
    assert table["dr_grpo", "group"]["book estimator"] == "grpo_no_length"
    # bnpo divides by the batch's number of tokens: the same direction, a scale that changes with the batch
    assert table["bnpo", "none"]["book estimator"] == "batch_mean"
    assert not table["bnpo", "none"]["constant scale"]


def _brute_force_update(table, loss_type, scale_rewards, group_size, max_length):
    """E[u] and Var[u] by enumerating every ordered group of answers (independent of the class enumeration)."""
    probabilities, rewards, lengths, scores = table
    mean = np.zeros(scores.shape[1])
    second = np.zeros(scores.shape[1])
    for group in itertools.product(range(len(probabilities)), repeat=group_size):
        group = list(group)
        weight = np.prod(probabilities[group])
        c = trl_grpo.trl_coefficients(rewards[group], lengths[group], loss_type, scale_rewards, max_length)
        update = c @ scores[group]
        mean += weight * update
        second += weight * update ** 2
    return mean, second - mean ** 2


@pytest.mark.parametrize("loss_type,scale_rewards", [("grpo", "group"), ("bnpo", "none"), ("dr_grpo", "group")])
def test_exact_setting_analysis_against_enumerating_every_group(loss_type, scale_rewards):
    task = arithmetic_task(verifier="partial", max_length=2)  # 13 answers: 169 ordered pairs, 2197 triples
    tokenizer, model = trl_grpo.make_tokenizer(task), trl_grpo.make_model(task, seed=2, dtype=torch.float64)
    table = trl_grpo.answer_scores(model, tokenizer, task)
    for group_size in (2, 3):
        analysis = trl_grpo.exact_setting_analysis(model, tokenizer, task, loss_type, scale_rewards, group_size,
                                                   table=table)
        mean, variance = _brute_force_update(table, loss_type, scale_rewards, group_size, task.max_length)
        np.testing.assert_allclose(analysis.expected_update, mean, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(analysis.variance, variance, rtol=1e-7, atol=1e-12)


def test_exact_update_table_dr_grpo_follows_the_gradient():
    task = arithmetic_task()
    rows = trl_grpo.exact_update_table(task, group_size=4, loss_types=("grpo", "dr_grpo"))
    table = {(r["loss_type"], r["scale_rewards"]): r for r in rows}
    dr = table["dr_grpo", "none"]
    assert dr["follows grad J"] and dr["angle (degrees)"] < 1e-5
    assert dr["best scale"] == pytest.approx((4 - 1) / (4 * task.max_length), rel=1e-9)  # (K-1)/K / L_max
    assert not table["grpo", "none"]["follows grad J"]  # 1/|o_i| weighting bends the direction
    assert table["grpo", "none"]["angle (degrees)"] > 1.0


def test_training_is_deterministic_and_records_exact_reward_each_step():
    task = arithmetic_task()
    first = trl_grpo.train_grpo(task, steps=3, loss_type="dr_grpo", scale_rewards="none", seed=1)
    second = trl_grpo.train_grpo(task, steps=3, loss_type="dr_grpo", scale_rewards="none", seed=1)
    np.testing.assert_array_equal(first.steps, [0, 1, 2, 3])
    np.testing.assert_array_equal(first.expected_rewards, second.expected_rewards)
    np.testing.assert_array_equal(first.sampled_rewards, second.sampled_rewards)
    assert len(first.sampled_rewards) == 3
    fresh = trl_grpo.make_model(task)
    tokenizer = trl_grpo.make_tokenizer(task)
    assert first.expected_rewards[0] == trl_grpo.exact_expected_reward(fresh, tokenizer, task)
    assert first.expected_rewards[-1] == trl_grpo.exact_expected_reward(first.model, tokenizer, task)
    assert all(0.0 <= j <= 1.0 for j in first.expected_rewards)


# ------------------------------------------------------------------ what the book reads from TRL
def test_the_installed_trl_is_in_the_declared_range():
    declared = trl_grpo.declared_trl_range()
    assert declared.startswith(">=") and ",<" in declared
    assert trl_grpo.trl_in_declared_range(), (trl_grpo.trl_version(), declared)
    assert trl_grpo.trl_version() == importlib.import_module("trl").__version__


def test_the_micro_batch_order_is_read_from_trl_and_the_oldest_release_does_not_sort():
    """Chapter 16: which answers share a micro-batch changed inside the declared range.  The book's build asserts
    that its TRL sorts each optimizer step by completion length; this test, which CI's trl-oldest stage runs at the
    range's lower bound, asserts that the oldest release does not."""
    lower = trl_grpo.declared_trl_range().split(",")[0].removeprefix(">=")
    if trl_grpo.trl_version() == lower:
        assert trl_grpo.sorts_micro_batches_by_length() is False


def test_the_micro_batch_order_reader_tells_sorting_from_shuffling(monkeypatch):
    def sorting(self, generation_batch):
        return permute_sequence_dict(generation_batch, order)  # noqa: F821  (read, never run)

    def shuffling(self, generation_batch):
        return shuffle_sequence_dict(generation_batch)  # noqa: F821  (read, never run)

    monkeypatch.setattr(trl.GRPOTrainer, "_prepare_inputs", sorting)
    assert trl_grpo.sorts_micro_batches_by_length() is True
    monkeypatch.setattr(trl.GRPOTrainer, "_prepare_inputs", shuffling)
    assert trl_grpo.sorts_micro_batches_by_length() is False


def test_grpo_config_defaults_are_the_dataclass_defaults():
    defaults = trl_grpo.grpo_config_defaults()
    assert set(defaults) == set(trl_grpo.REPORTED_SETTINGS)
    resolved = trl_grpo.resolved_config()
    # what __post_init__ does not fill in is the field default itself
    for name in ("loss_type", "scale_rewards", "beta", "epsilon", "num_generations", "use_bias_correction_kl"):
        assert resolved[name] == defaults[name]
    assert resolved["steps_per_generation"] >= 1  # filled in from gradient_accumulation_steps
    with pytest.raises(ValueError, match="no field"):
        trl_grpo.grpo_config_defaults(["not_a_setting"])


def test_the_library_passes_every_explicit_setting_itself(monkeypatch, tmp_path):
    seen = {}

    class Recorder(trl.GRPOConfig):
        def __init__(self, **settings):
            seen.update(settings)
            super().__init__(**settings)

    monkeypatch.setattr(trl_grpo.train, "GRPOConfig", Recorder)
    task = two_prompt_task()
    config = trl_grpo.grpo_config(task, str(tmp_path), kl_ratio=False)
    assert set(trl_grpo.EXPLICIT_SETTINGS) <= set(seen)
    assert config.use_bias_correction_kl is False and config.pad_to_multiple_of is None
    assert config.max_completion_length == task.max_length


def test_a_run_records_the_settings_it_ran_with():
    task = arithmetic_task()
    run = trl_grpo.train_grpo(task, steps=1, group_size=4, loss_type="dapo", scale_rewards="none")
    assert run.settings["num_generations"] == 4
    assert run.settings["per_device_train_batch_size"] == 4 * len(task.prompts)
    assert run.settings["loss_type"] == "dapo" and run.settings["scale_rewards"] == "none"
    assert run.settings["epsilon_high"] == run.settings["epsilon_low"] == run.settings["epsilon"]
    assert run.settings["use_bias_correction_kl"] is True


def test_exact_sums_are_float64_for_a_float32_model():
    task = arithmetic_task(verifier="partial")
    tokenizer, model = trl_grpo.make_tokenizer(task), trl_grpo.make_model(task, seed=3)
    assert next(model.parameters()).dtype == torch.float32
    double = trl_grpo.float64_model(model)
    assert next(double.parameters()).dtype == torch.float64 and trl_grpo.float64_model(double) is double
    exact = trl_grpo.exact_expected_reward(model, tokenizer, task)
    assert exact == trl_grpo.exact_expected_reward(double, tokenizer, task)
    with torch.no_grad():  # the same sum in float32 differs at float32 rounding, not more
        single = float(trl_grpo.answer_log_probs(model, tokenizer, task).exp().double().numpy()
                       @ np.array([task.reward(0, a) for a in task.answers(0)]))
    assert abs(single - exact) < 1e-6
    probabilities = trl_grpo.answer_probabilities(model, tokenizer, task)
    assert probabilities.dtype == np.float64 and abs(probabilities.sum() - 1.0) < 1e-12


def test_library_loss_refuses_a_sequence_ratio_with_a_kl_term():
    logps = torch.zeros((1, 2), dtype=torch.float64)
    with pytest.raises(ValueError, match="beta = 0 only"):
        trl_grpo.library_loss(logps, logps, logps, torch.ones((1, 2)), [1.0], "grpo", beta=0.1,
                              importance_sampling_level="sequence")


@pytest.mark.parametrize("case", [
    dict(loss_type="grpo", scale_rewards="group", num_iterations=2, kl_ratio=False),
    dict(loss_type="bnpo", scale_rewards="none", num_iterations=2, kl_ratio=False),
    dict(loss_type="grpo", scale_rewards="group", num_iterations=2, beta=0.0, importance_sampling_level="sequence"),
    dict(loss_type="dapo", scale_rewards="none", num_iterations=2, beta=0.0, importance_sampling_level="sequence"),
    dict(loss_type="bnpo", scale_rewards="none", steps_per_generation=2, part=0),
    dict(loss_type="dapo", scale_rewards="none", steps_per_generation=2, part=1),
    dict(loss_type="grpo", scale_rewards="group", steps_per_generation=2, part=1),
])
def test_library_loss_equals_trl_loss_in_the_special_cases(check_setup, case):
    task, tokenizer, batch, models = check_setup
    if case.get("steps_per_generation", 1) > 1:
        batch = trl_grpo.uneven_batch(task)
    case = {"beta": 0.04, **case}
    check = trl_grpo.cross_check(task, batch=batch, models=models, tokenizer=tokenizer, **case)
    assert check.loss_difference <= TOLERANCE and check.gradient_difference <= TOLERANCE
    assert check.gradient_norm > 0.01
    assert check.trl_settings["use_bias_correction_kl"] == case.get("kl_ratio", True)
    assert check.trl_settings["steps_per_generation"] == case.get("steps_per_generation", 1)


def test_without_the_ratio_the_k3_term_is_a_different_loss(check_setup):
    task, tokenizer, batch, models = check_setup
    with_ratio = trl_grpo.cross_check(task, "grpo", "group", 2, 0.04, batch, models, tokenizer)
    without = trl_grpo.cross_check(task, "grpo", "group", 2, 0.04, batch, models, tokenizer, kl_ratio=False)
    assert abs(with_ratio.trl_loss - without.trl_loss) > 100 * TOLERANCE


def test_the_kl_terms_derivative_is_the_librarys_ratio_k3_derivative():
    """Autograd through library_loss (the loss checked against TRL) with zero advantages: the gradient in the
    token log-probs is beta / (B H) times ppo_clip.ratio_k3_derivative, token by token (dr_grpo: a constant
    divisor); its value is beta / (B H) times the sum of ppo_clip.ratio_k3_estimate."""
    from reinforce_edu.ppo_clip import ratio_k3_derivative, ratio_k3_estimate

    rng = np.random.default_rng(5)
    shape, beta, length = (3, 4), 0.04, 5
    logps = torch.tensor(-rng.uniform(0.1, 4, size=shape), requires_grad=True)
    old = logps.detach() + torch.tensor(rng.uniform(-1, 1, size=shape))
    ref = logps.detach() + torch.tensor(rng.uniform(-2, 2, size=shape))
    loss = trl_grpo.library_loss(logps, old, ref, torch.ones(shape), np.zeros(3), "dr_grpo", beta=beta,
                                 max_completion_length=length)
    (gradient,) = torch.autograd.grad(loss, logps)
    arrays = [t.detach().numpy() for t in (logps, old, ref)]
    scale = beta / (shape[0] * length)
    np.testing.assert_allclose(gradient.numpy(), scale * ratio_k3_derivative(*arrays), rtol=1e-12)
    assert loss.item() == pytest.approx(scale * ratio_k3_estimate(*arrays).sum(), rel=1e-12)


def test_the_trainers_aggregation_is_the_torch_free_one_the_grader_uses():
    from reinforce_edu import loss_aggregation

    assert trl_grpo.aggregate_token_loss is loss_aggregation.aggregate_token_losses
    assert trl_grpo.LOSS_TYPES is loss_aggregation.LOSS_TYPES


def test_bnpo_and_dapo_part_ways_when_one_generation_serves_two_steps(check_setup):
    """One process, no accumulation: with steps_per_generation = 2 dapo divides by half the generation batch's
    tokens, bnpo by the micro-batch's own, so the two losses differ by the ratio of the two counts."""
    task, tokenizer, _, models = check_setup
    batch = trl_grpo.uneven_batch(task)
    bnpo = trl_grpo.cross_check(task, "bnpo", "none", 1, 0.0, batch, models, tokenizer, steps_per_generation=2)
    dapo = trl_grpo.cross_check(task, "dapo", "none", 1, 0.0, batch, models, tokenizer, steps_per_generation=2)
    same_one = trl_grpo.cross_check(task, "dapo", "none", 1, 0.0, batch, models, tokenizer)
    same_bnpo = trl_grpo.cross_check(task, "bnpo", "none", 1, 0.0, batch, models, tokenizer)
    assert abs(same_one.trl_loss - same_bnpo.trl_loss) < TOLERANCE  # one micro-batch per generation: equal
    lengths = [len(c) for c in batch.completions]
    half = len(lengths) // 2
    factor = (sum(lengths) / 2) / sum(lengths[:half])
    assert sum(lengths[:half]) != sum(lengths) / 2  # the two micro-batches have different token counts
    assert bnpo.trl_loss == pytest.approx(dapo.trl_loss * factor, rel=1e-6)


def test_the_notation_pages_trl_names_exist():
    """The glossary (book/notation.md) names these TRL-side objects; the page itself does not import TRL."""
    import dataclasses

    from reinforce_edu.trl_grpo import distributed, scale_out

    assert hasattr(trl_grpo, "TOKEN_LOSS") and hasattr(trl_grpo, "FixedBatch")
    assert hasattr(distributed, "per_device_batch_size")
    assert [f.name for f in dataclasses.fields(scale_out.ScaleOut)] == [
        "num_processes", "gradient_accumulation_steps", "steps_per_generation"]
    assert {"total_tokens", "micro_tokens"} <= {f.name for f in dataclasses.fields(scale_out.Comparison)}
    assert "gradients" in {f.name for f in dataclasses.fields(distributed.Probe)}
    assert callable(scale_out.one_process_part) and callable(scale_out.factor)
