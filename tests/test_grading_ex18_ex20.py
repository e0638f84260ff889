"""The three graded exercises of Part III (ex18 TRL's token-loss normalisation, ex19 k3 times the ratio and its
derivative, ex20 the exact expected clipped update of one group): their references are the library's functions,
their worked examples are the starters' (and the book's) numbers, and their domains reach every boundary the
starters state.  Full marks for the reference solutions, zero for the starters and the plausible wrong solutions
are in tests/test_grading_solutions.py and tests/test_grading_plausible.py; the torch-free grading is in
tests/test_grading.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from reinforce_edu.grading import EXERCISES
from reinforce_edu.grading.engine import CheckRunner, GradeSettings
from reinforce_edu.grading.exercises import ex18_trl_token_loss as ex18
from reinforce_edu.grading.exercises import ex19_k3_with_ratio as ex19
from reinforce_edu.grading.exercises import ex20_clipped_group_update as ex20
from reinforce_edu.loss_aggregation import LOSS_TYPES, trl_token_loss
from reinforce_edu.ppo_clip import exact_clipped_update, ratio_k3_derivative, ratio_k3_estimate
from reinforce_edu.sequences import reward_table_task

ROOT = Path(__file__).resolve().parents[1]
BY_ID = {exercise.id: exercise for exercise in EXERCISES}


def _cases(exercise, check):
    """Every input of a check: its explicit cases and those it generates (practice seed)."""
    generated = CheckRunner(exercise, check, None, GradeSettings()).generated()
    return list(check.examples) + [case for _, case in generated]


def _all_cases(exercise, name=None):
    return [case for check in exercise.checks if name is None or name in check.name for case in _cases(exercise, check)]


def test_the_three_exercises_follow_the_seventeen_with_starters_and_solutions():
    assert [e.id for e in EXERCISES][17:] == ["ex18", "ex19", "ex20"]
    assert [BY_ID[i].key for i in ("ex18", "ex19", "ex20")] == ["trl_token_loss", "k3_with_ratio",
                                                              "clipped_group_update"]
    for exercise in (BY_ID["ex18"], BY_ID["ex19"], BY_ID["ex20"]):
        assert (ROOT / "exercises" / exercise.filename).exists()
        assert (ROOT / "tests" / "solutions" / exercise.filename).exists()
        assert exercise.chapters[0].number == 16
        text = (ROOT / "book" / "chapters" / "16_trl.md").read_text()
        assert f"reinforce-edu grade exercises/{exercise.filename}" in text
        assert f'check("{exercise.key}", ' in text


# ------------------------------------------------------------------------------------------------------- ex18
def test_ex18s_reference_is_the_librarys_and_its_worked_example_the_chapters_numbers():
    for case in _all_cases(BY_ID["ex18"]):
        args, kwargs = ex18.TRL_TOKEN_LOSS.build(case)
        assert ex18.TRL_TOKEN_LOSS.reference(*args, **kwargs) == trl_token_loss(*args, **kwargs)
    mask = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    expected = {1.0: {"grpo": 1.0, "bnpo": 1.0, "dr_grpo": 4 / 6, "dapo": 1.0},
                2.0: {"grpo": 1.5, "bnpo": 1.25, "dr_grpo": 5 / 6, "dapo": 1.25}}
    for case in BY_ID["ex18"].check_named("worked_example").examples:
        first = case["per_token_loss"][0][0]
        args, kwargs = ex18.TRL_TOKEN_LOSS.build(case)
        np.testing.assert_array_equal(args[1], mask)
        assert ex18.trl_token_loss(*args, **kwargs) == pytest.approx(expected[first][case["loss_type"]])


def test_ex18s_mistakes_are_right_where_their_slip_cannot_show():
    """Full answers of one length, H = T, one micro-batch per generation: every loss type's divisors agree, so every
    variant is the right loss (each variant changes one rule, not the arithmetic)."""
    case = {"per_token_loss": [[0.5, -1.0], [2.0, 0.25]], "mask": [[1.0, 1.0], [1.0, 1.0]], "max_completion_length": 2,
            "generation_tokens": None, "steps_per_generation": 1}
    for loss_type in LOSS_TYPES:
        args, kwargs = ex18.TRL_TOKEN_LOSS.build({**case, "loss_type": loss_type})
        right = trl_token_loss(*args, **kwargs)
        for mistake in ex18.TRL_TOKEN_LOSS.mistakes:
            assert mistake.variant(*args, **kwargs) == pytest.approx(right), (mistake.key, loss_type)


def test_ex18s_domain_reaches_every_boundary_the_starter_states():
    cases = _all_cases(BY_ID["ex18"], "domain")
    masks = [np.array(c["mask"]) for c in cases]
    assert any(m.shape == (1, 1) for m in masks)  # B = 1, T = 1
    assert any((m.sum(axis=1) == 0).any() and m.sum() > 0 for m in masks)  # an empty answer beside others
    assert any(m.sum() == 0 for m in masks)  # an empty micro-batch
    assert any(max(m.sum(axis=1)) < m.shape[1] for m in masks)  # every answer shorter than T
    assert any(c["max_completion_length"] > len(c["mask"][0]) for c in cases)  # H > T
    assert any(c["generation_tokens"] is not None and 0 < c["generation_tokens"] < c["steps_per_generation"]
               for c in cases)  # N_gen below s: TRL's clamp comes first
    assert any(c["generation_tokens"] is None for c in cases) and any(c["steps_per_generation"] == 4 for c in cases)
    padding = [v for c, m in zip(cases, masks) for v, keep in zip(np.ravel(c["per_token_loss"]), m.ravel()) if not keep]
    assert 1e300 in padding and -1e300 in padding
    assert any(min(np.array(c["per_token_loss"])[m > 0], default=0) < 0 for c, m in zip(cases, masks))
    assert {c["loss_type"] for c in cases} == set(LOSS_TYPES)
    for c in _all_cases(BY_ID["ex18"]):  # the rules of the starter hold in every case of every check
        mask = np.array(c["mask"])
        assert c["max_completion_length"] >= mask.shape[1] and 1 <= c["steps_per_generation"] <= 4
        if c["generation_tokens"] is None:
            assert c["steps_per_generation"] == 1
        else:
            assert c["generation_tokens"] >= mask.sum()
        assert all(list(row) == sorted(row, reverse=True) for row in mask)  # ones, then zeros


# ------------------------------------------------------------------------------------------------------- ex19
def test_ex19s_references_are_the_librarys_and_the_worked_example_the_starters():
    for case in _all_cases(BY_ID["ex19"]):
        args = ex19.K3_WITH_RATIO.build(case)[0]
        np.testing.assert_array_equal(ex19.K3_WITH_RATIO.reference(*args), ratio_k3_estimate(*args))
        np.testing.assert_array_equal(ex19.K3_WITH_RATIO_DERIVATIVE.reference(*args), ratio_k3_derivative(*args))
    value = ex19.k3_with_ratio([math.log(0.5)], [math.log(0.25)], [math.log(0.25)])[0]
    assert value == pytest.approx(2 * (0.5 + math.log(2) - 1)) and round(value, 5) == 0.38629
    assert ex19.k3_with_ratio_derivative([math.log(0.5)], [math.log(0.25)], [math.log(0.25)])[0] == pytest.approx(
        2 * math.log(2))


def test_ex19s_domain_reaches_every_boundary_the_starter_states():
    for name in ("value_domain", "derivative_domain"):
        cases = [{k: np.array(v) for k, v in c.items()} for c in _cases(BY_ID["ex19"], BY_ID["ex19"].check_named(name))]
        assert any(len(c["log_probs"]) == 0 for c in cases) and any(len(c["log_probs"]) == 1 for c in cases)
        values = np.concatenate([c["log_probs"] for c in cases])
        assert values.min() == -1000.0 and 0.0 in values
        ratios = np.concatenate([c["log_probs"] - c["old_log_probs"] for c in cases])
        xs = np.concatenate([c["ref_log_probs"] - c["log_probs"] for c in cases])
        assert np.abs(ratios).max() == 30 and xs.max() == 40  # past a clamp at 20; e^40 cancels in the unsimplified
    for c in _all_cases(BY_ID["ex19"]):
        lp, old, ref = (np.array(c[k]) for k in ("log_probs", "old_log_probs", "ref_log_probs"))
        assert (lp <= 0).all() and (old <= 0).all() and (ref <= 0).all() and (lp >= -1000).all()
        assert (np.abs(lp - old) <= 30).all() and (np.abs(ref - lp) <= 40).all()


# ------------------------------------------------------------------------------------------------------- ex20
def test_ex20s_reference_is_the_library_on_the_reward_table_task_and_an_independent_enumeration_agrees():
    checked = 0
    for case in _all_cases(BY_ID["ex20"]):
        args = ex20.CLIPPED_UPDATE.build(case)[0]
        reference = ex20.CLIPPED_UPDATE.reference(*args)
        task = reward_table_task(args[2])
        end = np.zeros((1, args[0].shape[1]))
        library = exact_clipped_update(task, np.vstack([args[0], end]), np.vstack([args[1], end]), "rloo", args[3],
                                       args[4]).expected_update.reshape(task.n_states, task.n_actions)
        np.testing.assert_array_equal(reference, library[:-1])
        np.testing.assert_array_equal(library[-1], 0.0)  # END is never visited
        np.testing.assert_allclose(reference, ex20._by_enumeration(*args), rtol=1e-10, atol=1e-14)
        checked += 1
    assert checked > 150


def test_ex20s_worked_example_is_the_on_policy_rloo_update_the_starter_describes():
    case = BY_ID["ex20"].check_named("worked_example").examples[0]
    update = ex20.CLIPPED_UPDATE.reference(*ex20.CLIPPED_UPDATE.build(case)[0])
    # Only (0, 0) pays: every answer has P_old = 1/4, E[A_1 | o_1 = (0, 0)] = 1 - 1/4, E[A_1 | other] = -1/4.
    # Row 0: (0, 0) and (0, 1) start with token 0; row 1: (0, 0) and (0, 1); row 2: (1, 0) and (1, 1).
    half = np.array([0.5, -0.5])
    np.testing.assert_allclose(update[0], 0.25 * (0.75 - 0.25) * half + 0.25 * (-0.25 - 0.25) * -half)
    np.testing.assert_allclose(update[1], 0.25 * 0.75 * half + 0.25 * -0.25 * -half)
    np.testing.assert_allclose(update[2], 0.0, atol=1e-17)


def test_ex20s_cases_keep_every_ratio_off_the_clips_edge_and_reach_the_domain():
    cases = _all_cases(BY_ID["ex20"])
    assert all(ex20._on_the_edge(c) is None for c in cases)
    shapes = {(len(c["rewards"]), c["group_size"]) for c in cases}
    assert {(2, 2), (2, 3), (3, 2), (2, 4)} <= shapes and all(v ** (2 * k) <= 256 for v, k in shapes)
    assert {None, 0.01, 0.9} <= {c["clip_epsilon"] for c in cases}
    ratios = [np.max(np.exp(np.abs(np.array(c["logits"]) - np.array(c["old_logits"])).sum(axis=1))) for c in cases]
    assert max(ratios) > math.exp(5)  # far from 1 on both sides of the clip
    assert any(len({r for row in c["rewards"] for r in row}) == 1 for c in cases)  # every advantage 0
    assert any(min(r for row in c["rewards"] for r in row) < 0 for c in cases)
    assert any(c["logits"] == c["old_logits"] for c in cases)


def test_ex20s_clip_edge_guard_moves_a_ratio_that_sits_on_it():
    case = {"logits": [[math.log(1.2), 0.0], [0.0, 0.0], [0.0, 0.0]],
            "old_logits": [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]], "rewards": [[1, 0], [0, 0]], "group_size": 2,
            "clip_epsilon": 0.2}
    assert ex20._on_the_edge(case) is None  # pi(a) = 1.2 / 2.2 against 1/2: rho = 1.09, inside
    case["logits"][0] = [math.log(1.5), 0.0]  # pi(a) = 0.6: rho = 1.2 = 1 + eps, up to rounding
    assert ex20._on_the_edge(case) == (0, 0)
