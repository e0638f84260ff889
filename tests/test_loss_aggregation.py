"""TRL's loss_type normalisations (reinforce_edu.loss_aggregation): one implementation for numpy and torch.

The numpy form is the reference of the graded exercise ex18 and the torch form is the trainer's loss that
tests/test_trl_grpo.py checks against TRL itself; here the two are shown to be the same numbers (and the torch
form differentiable), the table of the module docstring is checked by hand on a small batch, and the rules at the
edges (empty answers, an empty micro-batch, TRL's clamp of N_gen before dividing) are pinned.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reinforce_edu.loss_aggregation import LOSS_TYPES, aggregate_token_losses, dapo_divisor, trl_token_loss

MASK = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])  # one, three and no token
LOSSES = np.array([[2.0, 1e300, -7.5], [1.0, -0.5, 0.5], [9.0, 9.0, 9.0]])  # padding holds anything finite


def test_each_loss_type_by_hand():
    sums, lengths = np.array([2.0, 1.0, 0.0]), np.array([1.0, 3.0, 0.0])
    assert aggregate_token_losses(LOSSES, MASK, "grpo") == pytest.approx((2.0 + 1.0 / 3 + 0.0) / 3)  # B counts 3
    assert aggregate_token_losses(LOSSES, MASK, "bnpo") == pytest.approx(sums.sum() / lengths.sum())
    assert aggregate_token_losses(LOSSES, MASK, "dr_grpo", 5) == pytest.approx(sums.sum() / (3 * 5))
    assert aggregate_token_losses(LOSSES, MASK, "dapo") == pytest.approx(sums.sum() / 4)
    assert aggregate_token_losses(LOSSES, MASK, "dapo", dapo_tokens=8.0) == pytest.approx(sums.sum() / 8)
    assert aggregate_token_losses(LOSSES, MASK, "bnpo", gradient_accumulation_steps=2) == pytest.approx(3.0 / 8)


@pytest.mark.parametrize("loss_type", LOSS_TYPES)
def test_numpy_and_torch_give_the_same_loss_and_torch_the_gradient_of_it(loss_type):
    rng = np.random.default_rng(7)
    for _ in range(20):
        b, t = rng.integers(1, 5, size=2)
        losses = rng.normal(size=(b, t))
        lengths = rng.integers(0, t + 1, size=b)
        mask = (np.arange(t)[None, :] < lengths[:, None]).astype(float)
        tensor = torch.tensor(losses, requires_grad=True)
        value = aggregate_token_losses(tensor, torch.tensor(mask, dtype=torch.int64), loss_type, t + 1, 2, 3.0)
        assert isinstance(value, torch.Tensor) and value.dtype == torch.float64
        assert float(value.detach()) == pytest.approx(aggregate_token_losses(losses, mask, loss_type, t + 1, 2, 3.0),
                                             rel=1e-14, abs=1e-15)
        (gradient,) = torch.autograd.grad(value, tensor)
        step = 1e-6  # the loss is linear in the token losses: a finite difference is exact up to rounding
        for i, j in np.ndindex(b, t):
            bumped = losses.copy()
            bumped[i, j] += step
            numeric = (aggregate_token_losses(bumped, mask, loss_type, t + 1, 2, 3.0)
                       - aggregate_token_losses(losses, mask, loss_type, t + 1, 2, 3.0)) / step
            assert gradient[i, j].item() == pytest.approx(numeric, abs=1e-7)
            assert mask[i, j] == 1 or gradient[i, j].item() == 0.0  # padding gets no gradient


def test_the_dapo_divisor_clamps_the_tokens_first_as_trl_does():
    # TRL: normalizer = num_items_in_batch.clamp(min=1.0) / num_processes * gradient_accumulation_steps / s
    assert dapo_divisor(0) == 1.0 and dapo_divisor(0, steps_per_generation=4) == 0.25
    assert dapo_divisor(1, steps_per_generation=2) == 0.5  # not max(1/2, 1)
    assert dapo_divisor(12, 2, 2, 3) == 4.0
    with pytest.raises(ValueError, match="generation_tokens must be an integer|non-negative"):
        dapo_divisor(-1)
    with pytest.raises(TypeError, match="generation_tokens must be an integer"):
        dapo_divisor(1.5)


def test_trl_token_loss_is_the_aggregation_with_dapos_divisor_from_the_generation_batch():
    for loss_type in LOSS_TYPES:
        assert trl_token_loss(LOSSES, MASK, loss_type, 3) == aggregate_token_losses(LOSSES, MASK, loss_type, 3)
        assert trl_token_loss(LOSSES, MASK, loss_type, 3, 10, 2) == pytest.approx(
            aggregate_token_losses(LOSSES, MASK, loss_type, 3, dapo_tokens=5.0))
    assert trl_token_loss(LOSSES[:1], MASK[:1], "dapo", 3, 1, 2) == pytest.approx(2.0 / 0.5)
    with pytest.raises(ValueError, match="steps_per_generation must be 1"):
        trl_token_loss(LOSSES, MASK, "dapo", 3, None, 2)


def test_an_empty_micro_batch_has_loss_zero_and_an_empty_answer_counts_in_b():
    empty = np.zeros((2, 3))
    for loss_type in LOSS_TYPES:
        assert aggregate_token_losses(LOSSES[:2], empty, loss_type, 3) == 0.0
    one = np.array([[1.0, 0.0], [0.0, 0.0]])
    assert aggregate_token_losses(np.array([[4.0, 0.0], [1e300, 2.0]]), one, "grpo") == 2.0  # (4 + 0) / 2


def test_the_inputs_are_left_unchanged_and_the_result_is_a_float():
    losses, mask = LOSSES.copy(), MASK.copy()
    for loss_type in LOSS_TYPES:
        assert type(aggregate_token_losses(losses, mask, loss_type, 3)) is float
    np.testing.assert_array_equal(losses, LOSSES)
    np.testing.assert_array_equal(mask, MASK)


@pytest.mark.parametrize("call, error, match", [
    (lambda: aggregate_token_losses(LOSSES, MASK, "token_mean"), ValueError, "valid loss_types"),
    (lambda: aggregate_token_losses(LOSSES, MASK[:2], "grpo"), ValueError, r"mask must have the shape .*\(3, 3\)"),
    (lambda: aggregate_token_losses(LOSSES[0], MASK[0], "grpo"), ValueError, r"shape \(B, T\)"),
    (lambda: aggregate_token_losses(np.zeros((0, 2)), np.zeros((0, 2)), "grpo"), ValueError, "B >= 1"),
    (lambda: aggregate_token_losses(LOSSES, MASK * 0.5, "grpo"), ValueError, r"mask\[0, 0\] = 0.5"),
    (lambda: aggregate_token_losses(LOSSES, MASK, "dr_grpo"), ValueError, "max_completion_length"),
    (lambda: aggregate_token_losses(LOSSES, MASK, "dapo", dapo_tokens=0.0), ValueError, "must be positive"),
])
def test_bad_input_is_refused_with_the_rule(call, error, match):
    with pytest.raises(error, match=match):
        call()
