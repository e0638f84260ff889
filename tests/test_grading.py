"""The grading package: exercise specs, starters, references, outputs, reports, CLI, instructor mode, notebooks."""

from __future__ import annotations

import argparse
import ast
import csv
import importlib.util
import json
import math
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from reinforce_edu import Trajectory, expected_return_by_enumeration, figure1_world
from reinforce_edu.baselines import rloo_advantages as library_rloo
from reinforce_edu.cli import main as reinforce_edu_main
from reinforce_edu.grading import EXERCISES, GradeSettings, Limits, check, get_exercise, grade_file, gradescope_results
from reinforce_edu.grading.cli import add_parser
from reinforce_edu.grading.cli import main as grade_main
from reinforce_edu.grading.domains import (
    DISCOUNTS,
    SLIPS,
    build_world,
    generate,
    grid_spec,
    policy_from_weights,
    policy_weights,
    tabular_spec,
    trajectory_case,
)
from reinforce_edu.grading.engine import CheckRunner
from reinforce_edu.grading.exercises import _common
from reinforce_edu.grading.exercises import ex01_grid_step as ex01
from reinforce_edu.grading.exercises import ex07_softmax_policy as ex07
from reinforce_edu.grading.exercises import ex08_single_trajectory_objective as ex08
from reinforce_edu.grading.exercises import ex09_exact_objective as ex09
from reinforce_edu.grading.exercises import ex10_monte_carlo as ex10
from reinforce_edu.grading.exercises import ex11_log_softmax_gradient as ex11
from reinforce_edu.grading.exercises import ex12_reinforce_loss as ex12
from reinforce_edu.grading.exercises import ex13_rloo_baseline as ex13
from reinforce_edu.grading.grader import exercise_for_file
from reinforce_edu.grading.outputs import (
    Cell,
    Index,
    Matrix,
    Number,
    Pair,
    Vector,
    WrongOutput,
    describe_result,
    format_value,
)
from reinforce_edu.grading.report import clean_output
from reinforce_edu.grading.sandbox import to_plain
from reinforce_edu.grading.spec import CHAPTERS, NoDefiniteAnswer
from reinforce_edu.loss import reinforce_loss as library_loss
from reinforce_edu.objective import trajectory_surrogate
from reinforce_edu.returns import discounted_returns as ex02_reference
from reinforce_edu.sampling import sample_action as library_sample_action
from reinforce_edu.solvers import value_iteration

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "tests" / "solutions"
EXERCISE_DIR = ROOT / "exercises"
QUICK = GradeSettings(limits=Limits(timeout=1.0))

#: The fixed list of CONTEXT.md: file -> functions.
FIXED = {
    "ex01_grid_step.py": ["next_cell"],
    "ex02_returns.py": ["discounted_returns"],
    "ex03_trajectory_probability.py": ["trajectory_probability"],
    "ex04_bellman_backup.py": ["bellman_backup"],
    "ex05_value_iteration.py": ["value_iteration"],
    "ex06_q_and_v.py": ["q_from_v", "v_from_q"],
    "ex07_softmax_policy.py": ["softmax", "sample_action"],
    "ex08_single_trajectory_objective.py": ["trajectory_objective"],
    "ex09_exact_objective.py": ["exact_expected_return"],
    "ex10_monte_carlo.py": ["monte_carlo_estimate"],
    "ex11_log_softmax_gradient.py": ["log_softmax_gradient"],
    "ex12_reinforce_loss.py": ["reinforce_loss"],
    "ex13_rloo_baseline.py": ["rloo_advantages"],
    "ex14_grpo_advantage.py": ["grpo_advantages"],
    "ex15_dr_grpo_loss.py": ["dr_grpo_loss"],
    "ex16_k3_kl.py": ["k3_kl"],
    "ex17_optimal_baseline.py": ["optimal_baseline"],
    "ex18_trl_token_loss.py": ["trl_token_loss"],
    "ex19_k3_with_ratio.py": ["k3_with_ratio", "k3_with_ratio_derivative"],
    "ex20_clipped_group_update.py": ["expected_clipped_update"],
}


# --------------------------------------------------------------- exercises and starters
def test_the_fourteen_exercises_are_the_fixed_list():
    assert {e.filename: list(e.function_names) for e in EXERCISES} == FIXED
    assert sorted(p.name for p in EXERCISE_DIR.glob("ex*.py")) == sorted(FIXED)
    assert sorted(p.name for p in SOLUTIONS.glob("ex*.py")) == sorted(FIXED)


@pytest.mark.parametrize("exercise", EXERCISES, ids=lambda e: e.id)
def test_each_exercise_has_visible_and_hidden_checks_with_points_and_fixed_distinct_seeds(exercise):
    assert any(c.hidden for c in exercise.checks) and any(not c.hidden for c in exercise.checks)
    assert all(c.points > 0 for c in exercise.checks)
    assert any(c.generator is not None for c in exercise.checks) and any(c.examples for c in exercise.checks)
    seeds = [exercise.seed(c) for c in exercise.checks]
    assert len(set(seeds)) == len(seeds) and seeds == [exercise.seed(c) for c in exercise.checks]
    for function in exercise.functions:
        assert any(c.function.name == function.name for c in exercise.checks)
        assert any(c.function.name == function.name and c.contract and not c.hidden for c in exercise.checks)
        assert function.mistakes, f"{function.name} has no known mistakes to recognise"


def test_the_figure1_values_of_the_examples_are_the_librarys_value_iteration():
    assert _common.FIGURE1_VALUES == [float(v) for v in value_iteration(figure1_world()).values]


@pytest.mark.parametrize("exercise", EXERCISES, ids=lambda e: e.id)
def test_chapter_links_point_at_real_chapters(exercise):
    toc = (ROOT / "book" / "_toc.yml").read_text()
    for check_ in exercise.checks:
        chapter = check_.chapter
        assert (ROOT / chapter.source).is_file(), chapter.source
        assert f"chapters/{chapter.slug}" in toc
        heading = (ROOT / chapter.source).read_text()
        assert re.search(r"^# ", heading, re.M)


def _heading_in_ascii(text):
    """A page's ``# `` heading as the feedback spells it: Greek letters in ASCII, cut at its first colon."""
    heading = re.search(r"^# (.+)$", text, re.M).group(1)
    return heading.replace("π", "pi").replace("θ", "theta").split(":")[0].strip()


def test_the_chapter_table_agrees_with_the_toc_and_the_page_titles():
    toc = (ROOT / "book" / "_toc.yml").read_text()
    slugs = re.findall(r"^\s*- file: chapters/(\S+)\s*$", toc, re.M)
    assert [chapter.slug for chapter in CHAPTERS.values()] == slugs
    assert list(CHAPTERS) == list(range(1, len(slugs) + 1))
    for number, chapter in CHAPTERS.items():
        assert chapter.number == number
        assert chapter.title == _heading_in_ascii((ROOT / chapter.source).read_text()), chapter.slug


@pytest.mark.parametrize("filename", sorted(FIXED))
def test_starter_is_an_importable_module_with_the_task_signature_and_a_chapter_link(filename):
    path = EXERCISE_DIR / filename
    tree = ast.parse(path.read_text())
    docstring = ast.get_docstring(tree)
    exercise = exercise_for_file(filename)
    for chapter in exercise.chapters:
        assert chapter.html in docstring and chapter.title.split(" ")[0] in docstring
    assert "reinforce-edu grade exercises/" + filename in docstring
    assert f'check("{exercise.key}"' in docstring
    functions = {node.name: node for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert list(functions) == FIXED[filename]
    for name, node in functions.items():
        signature = next(f.signature for f in exercise.functions if f.name == name)
        arguments = [a.arg for a in node.args.args]
        assert signature.startswith(f"{name}(") and all(a in signature for a in arguments)
        raises = [n for n in ast.walk(node) if isinstance(n, ast.Raise)]
        assert len(raises) == 1 and "NotImplementedError" in ast.unparse(raises[0])
    spec = importlib.util.spec_from_file_location("starter", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    with pytest.raises(NotImplementedError, match="see the docstring"):
        getattr(module, FIXED[filename][0])(*([None] * len(functions[FIXED[filename][0]].args.args)))


def test_docstrings_use_the_books_notation():
    text = {p.name: p.read_text() for p in EXERCISE_DIR.glob("ex*.py")}
    assert "G_t" in text["ex02_returns.py"] and r"\rho_0" in text["ex03_trajectory_probability.py"]
    assert r"\pi(a_t \mid s_t)" in text["ex03_trajectory_probability.py"]
    assert r"\log \pi_\theta(a_t \mid s_t)" in text["ex08_single_trajectory_objective.py"]
    assert r"\gamma^t" in text["ex12_reinforce_loss.py"]
    for name in ("ex13_rloo_baseline.py", "ex14_grpo_advantage.py"):  # K is the group size; G is the return
        assert "group of :math:`K`" in text[name] and "r_K" in text[name] and "r_G" not in text[name], name


def test_readme_explains_grading_notebooks_solutions_gradescope_and_instructor_mode():
    readme = (EXERCISE_DIR / "README.md").read_text()
    for piece in ("reinforce-edu grade exercises/", 'check("trajectory_probability", trajectory_probability)',
                  "solutions/", "REINFORCE_EDU_SOLUTIONS", "--json", "--instructor", "hidden", "replay"):
        assert piece in readme, piece
    assert all(name in readme for name in FIXED)


@pytest.mark.parametrize("name, expected", [
    ("exercises/ex03_trajectory_probability.py", "ex03"), ("ex3_mine.py", "ex03"), ("ex12.py", "ex12"),
    ("trajectory_probability.py", "ex03"), ("rloo_baseline.py", "ex13"),
])
def test_exercise_is_recognised_from_the_file_name(name, expected):
    assert exercise_for_file(name).id == expected


def test_an_unrecognisable_file_name_is_a_clear_error():
    with pytest.raises(ValueError, match="cannot tell which exercise 'homework.py' is.*--exercise"):
        exercise_for_file("homework.py")
    with pytest.raises(ValueError, match="unknown exercise 'ex99'; valid exercises are ex01"):
        get_exercise("ex99")
    with pytest.raises(ValueError, match="has no check 'nope'; its checks are"):
        get_exercise("ex02").check_named("nope")


# ------------------------------------------------------------------- references
def _drawn(generator, count=40, seed=7):
    return [case for _, case in generate(generator, seed, count)]


@pytest.mark.parametrize("case", _drawn(lambda d: ex12.loss_case(d, episodes=(1, 4), padding=True,
                                                                 gammas=(1.0, 0.9, 0.5), reward_to_go=(True, False),
                                                                 baseline=True, empty=d.boolean())))
def test_reinforce_loss_reference_equals_the_library_loss(case):
    args, kwargs = ex12.REINFORCE_LOSS.build(case)
    log_probs, rewards, mask, gamma = args
    expected = library_loss(torch.tensor(log_probs), rewards, mask, gamma, kwargs["reward_to_go"], kwargs["baseline"])
    assert ex12.reinforce_loss(*args, **kwargs) == pytest.approx(float(expected), rel=1e-12, abs=1e-12)


@given(st.lists(st.integers(-5, 5).map(float), min_size=2, max_size=8))
def test_rloo_reference_is_the_library_and_leaves_one_out(rewards):
    assert ex13.RLOO.reference is library_rloo
    others = [(math.fsum(rewards) - r) / (len(rewards) - 1) for r in rewards]
    np.testing.assert_allclose(ex13.RLOO.reference(rewards), np.array(rewards) - others, atol=1e-12)


@pytest.mark.parametrize("case", _drawn(lambda d: trajectory_case(d, grid_spec(d, slip=SLIPS, gammas=DISCOUNTS)),
                                        count=30))
def test_trajectory_objective_reference_equals_the_library_surrogate(case):
    mdp, policy = build_world(case["world"]), policy_from_weights(case["policy"])
    states, actions = case["states"], case["actions"]
    rewards = [float(mdp.rewards[states[t], actions[t], states[t + 1]]) for t in range(len(actions))]
    log_probs = [math.log(policy[s, a]) for s, a in zip(states[:-1], actions)]
    trajectory = Trajectory(tuple(states), tuple(actions), tuple(rewards))
    assert ex08.trajectory_objective(rewards, log_probs, mdp.gamma) == pytest.approx(
        trajectory_surrogate(trajectory, policy, mdp.gamma), abs=1e-12)


@given(st.lists(st.integers(-4, 4).map(float), min_size=2, max_size=5), st.data())
def test_log_softmax_gradient_reference_equals_autograd(logits, data):
    action = data.draw(st.integers(0, len(logits) - 1))
    z = torch.tensor(logits, dtype=torch.float64, requires_grad=True)
    torch.log_softmax(z, dim=0)[action].backward()
    np.testing.assert_allclose(ex11.log_softmax_gradient(logits, action), z.grad.numpy(), atol=1e-12)


@given(st.lists(st.integers(0, 8), min_size=1, max_size=5).filter(lambda w: sum(w) > 0),
       st.floats(0, 1, exclude_max=True))
def test_sample_action_reference_equals_the_library_sampler(weights, u):
    probs = np.array(weights, dtype=float) / sum(weights)
    assert ex07.sample_action(probs, u) == library_sample_action(probs, u)


def test_sample_action_reference_never_returns_a_zero_probability_action_at_the_end_of_the_cdf():
    """probs = [0.1] * 10 + [0.0] sums to 1 - 2^-53 in floats, which is the largest u: the answer is action 9."""
    assert sum([0.1] * 10) == ex07.LAST_U
    assert ex07.sample_action([0.1] * 10 + [0.0], ex07.LAST_U) == 9
    assert ex07.sample_action([0.7, 0.2, 0.1, 0.0], ex07.LAST_U) == 2


def _world_policy_horizon(d):
    spec = d.choice((lambda: grid_spec(d, slip=SLIPS, gammas=DISCOUNTS), lambda: tabular_spec(d, gammas=(1.0, 0.9))))()
    mdp = build_world(spec)
    return {"world": spec, "policy": policy_weights(d, mdp.n_states, mdp.n_actions), "horizon": d.integer(0, 3)}


@pytest.mark.parametrize("case", _drawn(_world_policy_horizon, count=25))
def test_exact_return_reference_equals_enumeration(case):
    mdp, policy, horizon = build_world(case["world"]), policy_from_weights(case["policy"]), case["horizon"]
    assert ex09.exact_expected_return(mdp, policy, horizon) == pytest.approx(
        expected_return_by_enumeration(mdp, policy, horizon), abs=1e-9)


@given(st.lists(st.integers(-5, 5).map(float), min_size=2, max_size=12))
def test_monte_carlo_reference_is_mean_and_unbiased_standard_error(samples):
    mean, se = ex10.monte_carlo_estimate(samples)
    assert mean == pytest.approx(np.mean(samples), abs=1e-12)
    assert se == pytest.approx(np.std(samples, ddof=1) / np.sqrt(len(samples)), abs=1e-12)


@given(st.integers(1, 5), st.integers(1, 5), st.data())
def test_next_cell_reference_is_the_grid_worlds_move(width, height, data):
    cell = (data.draw(st.integers(0, width - 1)), data.draw(st.integers(0, height - 1)))
    action = data.draw(st.integers(0, 3))
    dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[action]
    x, y = cell[0] + dx, cell[1] + dy
    assert ex01.next_cell(cell, action, width, height) == ((x, y) if 0 <= x < width and 0 <= y < height else cell)


def test_the_notes_numbers():
    log_probs = [math.log(p) for p in (0.4, 0.3, 0.5, 0.7)]
    assert ex08.trajectory_objective([-1, -1, -1, 5], log_probs, 1.0) == pytest.approx(-10.0, abs=0.01)
    world = figure1_world()
    assert ex01.next_cell((2, 3), 1, 5, 5) == (2, 4) and world.walk("→↑→→").rewards == (-1.0, -1.0, -1.0, 5.0)
    mean, se = ex10.monte_carlo_estimate([2, 4, 4, 4, 5, 5, 7, 9])
    assert mean == 5 and se == pytest.approx(math.sqrt(32 / 7) / math.sqrt(8))


@pytest.mark.parametrize("exercise", EXERCISES, ids=lambda e: e.id)
def test_no_known_mistake_is_accidentally_right_on_every_input(exercise):
    """Each wrong variant differs from the reference somewhere in its function's checks (else it is never named)."""
    for function in exercise.functions:
        checks = [c for c in exercise.checks if c.function.name == function.name and not c.contract]
        cases = [case for c in checks for case in c.examples]
        for c in checks:
            cases += [case for _, case in CheckRunner(exercise, c, None, GradeSettings()).generated(count=20)]
        for mistake in function.mistakes:
            def differs(case):
                args, kwargs = function.build(case)
                expected = function.reference(*args, **kwargs)
                try:
                    plain = to_plain(mistake.variant(*args, **kwargs))
                    return not function.output.agrees(expected, function.output.read(plain, expected))
                except NoDefiniteAnswer:  # the mistake has no one answer here: this input cannot show it
                    return False
                except (WrongOutput, ValueError):  # a wrong type, or a variant that cannot even finish here
                    return True
            assert any(differs(case) for case in cases), (exercise.id, mistake.key)


PG_MISTAKES = [
    ("reinforce_loss", "sign", "reward_to_go"), ("reinforce_loss", "r_t_instead_of_G_t", "reward_to_go"),
    ("reinforce_loss", "forward_returns", "reward_to_go"), ("reinforce_loss", "mean_over_time", "reward_to_go"),
    ("reinforce_loss", "gamma_t", "discounted"), ("reinforce_loss", "forgotten_gamma", "discounted"),
    ("reinforce_loss", "sum_over_episodes", "batch_average"), ("reinforce_loss", "reward_to_go_swapped", "full_return"),
    ("reinforce_loss", "ignores_mask", "padding"), ("reinforce_loss", "baseline_added", "baseline"),
    ("reinforce_loss", "baseline_ignored", "baseline"),
    ("trajectory_objective", "sign", "undiscounted"),
    ("trajectory_objective", "r_t_instead_of_G_t", "undiscounted"),
    ("trajectory_objective", "forward_returns", "undiscounted"),
    ("trajectory_objective", "full_return", "undiscounted"),
    ("trajectory_objective", "mean_over_time", "undiscounted"), ("trajectory_objective", "gamma_t", "discounted"),
    ("trajectory_objective", "forgotten_gamma", "discounted"),
]


@pytest.mark.parametrize("key, mistake, check_name", PG_MISTAKES, ids=[f"{k}-{m}" for k, m, _ in PG_MISTAKES])
def test_each_classic_policy_gradient_mistake_is_named(key, mistake, check_name):
    """A submission that makes exactly one classic mistake hears its name, on the check designed to catch it."""
    function = get_exercise(key).functions[0]
    wrong = next(m for m in function.mistakes if m.key == mistake).variant
    report = check(key, **{function.name: wrong}, only=check_name, quiet=True)
    (result,) = report.results
    assert not result.passed and result.mistake == mistake, report.text(show_hidden=True)


# The issue-12 mistakes, each named on the check built to catch it.
NAMED_MISTAKES = [
    ("returns", "gamma_power_plus_one", "discounted"), ("returns", "normalised_returns", "undiscounted"),
    ("trajectory_objective", "gamma_power_plus_one", "discounted"),
    ("trajectory_objective", "normalised_returns", "undiscounted"),
    ("reinforce_loss", "gamma_power_plus_one", "discounted"), ("reinforce_loss", "normalised_returns", "reward_to_go"),
    ("exact_objective", "gamma_power_plus_one", "discounted"),
    ("bellman_backup", "current_state_value", "deterministic"), ("q_and_v", "current_state_value", "q_deterministic"),
    ("value_iteration", "current_state_value", "deterministic"), ("grpo_advantage", "eps_inside_sqrt", "normalised"),
    ("softmax_policy", "shift_by_min", "softmax_domain"), ("log_softmax_gradient", "shift_by_min", "domain"),
]


@pytest.mark.parametrize("key, mistake, check_name", NAMED_MISTAKES, ids=[f"{k}-{m}" for k, m, _ in NAMED_MISTAKES])
def test_gamma_shift_next_state_value_eps_sqrt_and_normalised_returns_are_named(key, mistake, check_name):
    """gamma^(t+1) for gamma^t, V(s) for V(s'), eps inside the square root, normalised returns: each is named."""
    exercise = get_exercise(key)
    function = exercise.check_named(check_name).function
    wrong = next(m for m in function.mistakes if m.key == mistake).variant
    report = check(key, **{function.name: wrong}, only=check_name, quiet=True)
    (result,) = report.results
    assert not result.passed and result.mistake == mistake, report.text(show_hidden=True)


def _gamma_power_plus_one_written_out(rewards, gamma):
    """A student's gamma^(t+1) slip, as a student writes it: the sum of every G_t in full."""
    r = [float(x) for x in rewards]
    return [math.fsum(gamma ** (k + 1) * r[t + k] for k in range(len(r) - t)) for t in range(len(r))]


def _absolute_discount_written_out(rewards, gamma):
    """A student's discount counted from the episode's start (gamma^k r_k), written out as a sum per step."""
    r = [float(x) for x in rewards]
    return [math.fsum(gamma ** k * r[k] for k in range(t, len(r))) for t in range(len(r))]


@pytest.mark.parametrize("wrong, mistake", [(_gamma_power_plus_one_written_out, "gamma_power_plus_one"),
                                            (_absolute_discount_written_out, "absolute_discount")])
def test_a_mistake_the_grader_computes_in_one_pass_is_named_when_written_out_as_a_sum_per_step(wrong, mistake):
    """The grader's variants of these two mistakes run in one backward pass (a sum per step is quadratic in the
    episode's length); a student's sums are named all the same, so the variant is that mistake."""
    report = check("returns", discounted_returns=wrong, only="discounted", quiet=True)
    (result,) = report.results
    assert not result.passed and result.mistake == mistake, report.text(show_hidden=True)


def _float32_ulps_off(values, ulps=3):
    """float32 numbers a few float32 units in the last place away (what float32 arithmetic leaves)."""
    out = np.asarray(values, dtype=np.float32)
    for _ in range(ulps):
        out = np.nextafter(out, np.float32(np.inf), dtype=np.float32)
    return out


@pytest.mark.parametrize("key, check_name", [("returns", "discounted"), ("trajectory_objective", "discounted"),
                                             ("q_and_v", "q_discounted"), ("monte_carlo", "mean")])
def test_a_float32_result_off_only_by_precision_is_named_as_such(key, check_name):
    function = get_exercise(key).check_named(check_name).function

    def in_float32(*args, **kwargs):
        value = function.reference(*args, **kwargs)
        return tuple(_float32_ulps_off(value)) if isinstance(value, tuple) else _float32_ulps_off(value)

    report = check(key, **{function.name: in_float32}, only=check_name, quiet=True)
    (result,) = report.results
    assert not result.passed and result.mistake == "float32_precision", report.text(show_hidden=True)
    assert any("float32 precision" in line for line in result.details)


def test_a_wrong_float64_result_is_not_called_a_float32_problem():
    def off(rewards, gamma):
        return [g + 1e-3 for g in ex02_reference(rewards, gamma)]

    report = check("returns", discounted_returns=off, only="discounted", quiet=True)
    (result,) = report.results
    assert not result.passed and result.mistake != "float32_precision"


def test_a_syntax_error_is_reported_once_not_once_per_check(tmp_path):
    path = tmp_path / "ex02_returns.py"
    path.write_text("def discounted_returns(rewards, gamma)\n    return rewards\n")
    report = grade_file(str(path), settings=GradeSettings(limits=Limits(timeout=0.5, import_timeout=5.0)))
    assert report.score == 0 and {r.reason for r in report.results} == {"import_error"}
    first, *rest = report.results
    assert "SyntaxError" in first.summary and "line 1" in first.summary
    assert rest and all("SyntaxError" not in r.summary and not r.details for r in rest)
    assert all("not run" in r.summary for r in rest)
    assert report.text(show_hidden=True).count("SyntaxError") == 1


# --------------------------------------------------------------------- outputs
def test_outputs_accept_plain_numbers_and_sequences():
    assert Number().read(2, 2.0) == 2.0
    np.testing.assert_array_equal(Vector().read([1, 2.5], [0, 0]), [1.0, 2.5])
    assert Matrix().read([[1, 2], [3, 4]], np.zeros((2, 2))).shape == (2, 2)
    assert Cell().read([3, 4.0], (0, 0)) == (3, 4) and Index().read(2, 0) == 2
    assert Pair(names=("mean", "se")).read([1, 2], (0, 0)) == (1.0, 2.0)


@pytest.mark.parametrize("output, plain, expected, message", [
    (Number(name="J"), float("nan"), 1.0, "J is nan"),
    (Number(name="J"), True, 1.0, "J must be a number, got the bool True"),
    (Number(name="J"), [1.0], 1.0, "J must be a single number, got a sequence of length 1"),
    (Number(name="J"), None, 1.0, "did you forget `return`"),
    (Number(name="J"), {"__unsupported__": "Liar", "repr": "0"}, 1.0, "an object of type Liar"),
    (Vector(name="the returns", length_rule="one G_t per reward"), [1.0], [1.0, 2.0],
     r"must have 2 entries \(one G_t per reward\), got 1"),
    (Vector(name="v"), [[1.0]], [1.0], "must be one-dimensional"),
    (Vector(name="v"), "1, 2", [1.0], "must be a sequence of numbers"),
    (Matrix(name="Q"), [[1.0, 2.0]], np.zeros((2, 2)), r"must have shape \(2, 2\), got \(1, 2\)"),
    (Cell(), [1, 2, 3], (0, 0), "must be a pair"),
    (Cell(), [1.5, 2], (0, 0), "must be an integer"),
    (Index(), 1.5, 0, "must be an integer"),
    (Pair(names=("mean", "standard_error")), [1.0], (0, 0), r"pair \(mean, standard_error\)"),
])
def test_outputs_reject_the_wrong_type_with_a_message(output, plain, expected, message):
    with pytest.raises(WrongOutput, match=message):
        output.read(plain, expected)


def test_disagreements_name_the_first_wrong_entry():
    assert Vector(element="returns[{0}] (G_{0})").disagreement([1.0, 2.0], np.array([1.0, 3.0])) == \
        "returns[1] (G_1): expected 2.0, got 3.0"
    assert Matrix().disagreement(np.eye(2), np.array([[1.0, 0.0], [0.5, 1.0]])) == "[1, 0]: expected 0.0, got 0.5"
    assert Pair(names=("mean", "se"), compare=(False, True)).disagreement((1.0, 2.0), (5.0, 2.0)) is None


def test_to_plain_converts_numpy_and_torch_and_marks_everything_else():
    assert to_plain(np.array([[1, 2]], dtype=np.int32)) == [[1, 2]]
    assert to_plain(np.float32(0.5)) == 0.5 and to_plain(np.bool_(True)) is True
    assert to_plain(torch.tensor([1.5, 2.5])) == [1.5, 2.5]
    assert to_plain((1, [2.0, None])) == [1, [2.0, None]]
    assert to_plain(object())["__unsupported__"] == "object"
    nested = []
    nested.append(nested)
    plain = to_plain(nested)
    while isinstance(plain, list):
        plain = plain[0]
    assert plain["__unsupported__"] == "oversized output"
    assert to_plain(list(range(300_000)))[-1]["__unsupported__"] == "oversized output"


def test_clean_output_strips_escape_codes_prefixes_and_truncates():
    shown = clean_output("\x1b[31mred\x1b[0m\r\nTOTAL 10/10\n" + "x\n" * 3 + "".join(f"{i}\n" for i in range(100)))
    lines = shown.splitlines()
    assert lines[:3] == ["| red", "| TOTAL 10/10", "| x   [printed 3 times in a row]"] and "truncated" in lines[-1]
    assert all(line.startswith("| ") for line in lines) and "\x1b" not in shown


# ------------------------------------------------------------------------- CLI
def test_cli_grades_one_file_with_a_table_a_total_and_exit_status(capsys):
    assert grade_main([str(SOLUTIONS / "ex13_rloo_baseline.py")]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^  check\s+points  result$", out, re.M)
    assert re.search(r"^  leave_one_out\s+4/4  pass$", out, re.M)
    assert re.search(r"^  hidden check 4\s+1/1  pass$", out, re.M)
    assert re.search(r"^  total\s+10/10  all checks pass$", out, re.M)
    assert grade_main([str(EXERCISE_DIR / "ex13_rloo_baseline.py")]) == 1
    assert re.search(r"^  total\s+0/10  6 failed$", capsys.readouterr().out, re.M)


def test_cli_grades_a_folder_and_writes_gradescope_json(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "ex13_rloo_baseline.py").write_text((SOLUTIONS / "ex13_rloo_baseline.py").read_text())
    wrong = (SOLUTIONS / "ex10_monte_carlo.py").read_text().replace("/ (n - 1)", "/ n")
    (folder / "ex10_monte_carlo.py").write_text(wrong)
    (folder / "notes.py").write_text("print('not an exercise')\n")
    results = tmp_path / "results.json"
    assert grade_main([str(folder), "--json", str(results)]) == 1
    student_view = json.loads(results.read_text())
    assert all("numpy_input" not in t["name"] and "list_input" not in t["name"] for t in student_view["tests"])
    capsys.readouterr()
    assert grade_main([str(folder), "--json", str(results), "--show-hidden"]) == 1
    out = capsys.readouterr().out
    assert out.index("ex10_monte_carlo.py") < out.index("ex13_rloo_baseline.py")
    assert "TOTAL 12/21 points; 1 of 2 exercises pass every check" in out
    document = json.loads(results.read_text())
    assert set(document) >= {"score", "output", "tests", "visibility"}
    assert document["score"] == 12.0 == sum(t["score"] for t in document["tests"])
    assert len(document["tests"]) == len(get_exercise("ex10").checks) + len(get_exercise("ex13").checks)
    for test in document["tests"]:
        assert set(test) >= {"name", "score", "max_score", "status", "output", "visibility"}
        assert test["status"] in ("passed", "failed") and test["visibility"] in ("visible", "hidden")
        assert isinstance(test["score"], float) and 0 <= test["score"] <= test["max_score"]
    hidden = [t for t in document["tests"] if t["visibility"] == "hidden"]
    assert hidden and all("numpy_input" in t["name"] or "list_input" in t["name"] for t in hidden)
    se = next(t for t in document["tests"] if "standard_error" in t["name"])
    assert se["status"] == "failed" and "ddof=0" in se["output"] and "replay:" in se["output"]


def test_cli_replays_one_check_with_its_seed(tmp_path, capsys):
    wrong = tmp_path / "ex02_returns.py"
    wrong.write_text((SOLUTIONS / "ex02_returns.py").read_text().replace("gamma * running", "running"))
    grade_main([str(wrong)])
    full = capsys.readouterr().out
    replay = re.search(r"replay: (reinforce-edu grade \S+ --check discounted --seed (\d+))", full)
    block = full[full.index("FAIL discounted"):full.index("replay: reinforce-edu grade", full.index("FAIL discounted"))]
    assert grade_main([str(wrong), "--check", "discounted", "--seed", replay.group(2)]) == 1
    again = capsys.readouterr().out
    assert block in again
    assert "edge_cases" not in again


def test_cli_missing_exercise_files_score_zero_with_exercise(tmp_path, capsys):
    (tmp_path / "ex13_rloo_baseline.py").write_text((SOLUTIONS / "ex13_rloo_baseline.py").read_text())
    assert grade_main([str(tmp_path), "--exercise", "ex13", "--exercise", "ex02"]) == 1
    out = capsys.readouterr().out
    assert "no file ex02_returns.py was submitted" in out and "TOTAL 10/22 points" in out


@pytest.mark.parametrize("argv, message", [
    (["/no/such/file.py"], "does not exist"),
    (["--timeout", "0", "x.py"], "--timeout must be a positive number"),
    ([], "give exercise files or folders"),
    (["{root}/README.md"], "cannot tell which exercise"),
    (["{root}", "--exercise", "ex99"], "unknown exercise 'ex99'"),
    (["{root}", "--check", "discounted"], "--check needs one exercise file"),
])
def test_cli_usage_errors_exit_2_with_a_message(argv, message, capsys):
    argv = [a.format(root=EXERCISE_DIR) for a in argv]
    assert grade_main(argv) == 2
    assert message in capsys.readouterr().err


def test_cli_lists_exercises_without_revealing_hidden_checks(capsys):
    assert grade_main(["--list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in FIXED)
    assert "numpy_input" not in out and "(hidden check)" in out


def test_add_parser_registers_grade_on_another_commands_subparsers(capsys):
    parser = argparse.ArgumentParser(prog="reinforce-edu")
    subparsers = parser.add_subparsers(dest="command", required=True)
    add_parser(subparsers)
    args = parser.parse_args(["grade", str(SOLUTIONS / "ex11_log_softmax_gradient.py")])
    assert args.func(args) == 0
    assert "all checks pass" in capsys.readouterr().out


def test_reinforce_edu_command_dispatches_grade(capsys):
    assert reinforce_edu_main(["grade", str(EXERCISE_DIR / "ex11_log_softmax_gradient.py")]) == 1
    assert "log_softmax_gradient is not written yet" in capsys.readouterr().out


#: The exercises whose grading builds no world: ``reinforce-edu grade`` loads only their own module and the part of
#: the library they use, with neither the MDP nor scipy (whose import is most of a grade's start here).
NO_WORLD = ("ex02", "ex07", "ex08", "ex10", "ex11", "ex12", "ex13", "ex14", "ex15", "ex17", "ex18")
#: Then ex05 (value iteration), the control that does load the MDP and scipy, and the torch-free exercises with a
#: world (one per kind of exercise module with ex07, ex12 and ex18 above), whose grading must still load no heavy
#: library.
WITH_WORLD = ("ex05", "ex03", "ex19", "ex20")


def test_grading_a_torch_free_solution_loads_no_heavy_library_and_one_without_a_world_neither_mdp_nor_scipy():
    """The instant grader (issue 20, item 5): the command line a student runs imports the exercise it grades and
    nothing else of the grader's exercises, and none of the heavy libraries (torch, gymnasium, hypothesis, ...) for
    a submission that does not import them; for an exercise without a world that means no MDP and no scipy either.
    One interpreter grades the solutions in turn (first the eleven without a world, then the four with one) and
    prints what is loaded after each grading: sys.modules only grows, so a grading that loads a module shows on its
    own line (and on every later one), as in a process of its own, for one interpreter start instead of fifteen."""
    heavy = ("torch", "gymnasium", "hypothesis", "matplotlib", "sympy", "trl", "transformers")
    order = NO_WORLD + WITH_WORLD
    solutions = [next(SOLUTIONS.glob(f"{exercise}_*.py")) for exercise in order]
    code = "import sys\nfrom reinforce_edu.cli import main\n" + "".join(
        f"status = main(['grade', {str(solution)!r}])\n"
        "print('LOADED', status, sorted(m.rsplit('.', 1)[-1] for m in sys.modules if '.grading.exercises.ex' in m),"
        " sorted(m for m in ('scipy', 'reinforce_edu.mdp') if m in sys.modules),"
        f" sorted(m for m in {heavy!r} if m in sys.modules))\n" for solution in solutions)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240, cwd=ROOT)
    lines = [line for line in done.stdout.splitlines() if line.startswith("LOADED ")]
    expected = [f"LOADED 0 {sorted(s.stem for s in solutions[: i + 1])} "
                f"{[] if order[i] in NO_WORLD else ['reinforce_edu.mdp', 'scipy']} []" for i in range(len(order))]
    assert lines == expected, done.stdout[-3000:] + done.stderr[-2000:]


def test_python_dash_m_runs_standalone():
    command = [sys.executable, "-I", "-m", "reinforce_edu.grading", "grade", str(SOLUTIONS / "ex10_monte_carlo.py")]
    done = subprocess.run(command, capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert "all checks pass" in done.stdout


# -------------------------------------------------------------- instructor mode
def test_instructor_mode_writes_one_csv_and_one_json_per_student(tmp_path, capsys):
    root = tmp_path / "submissions"
    for student in ("alice", "bob", "carol"):
        (root / student).mkdir(parents=True)
    (root / "alice" / "ex02_returns.py").write_text((SOLUTIONS / "ex02_returns.py").read_text())
    (root / "alice" / "ex13_rloo_baseline.py").write_text((SOLUTIONS / "ex13_rloo_baseline.py").read_text())
    wrong = (SOLUTIONS / "ex02_returns.py").read_text().replace("gamma * running", "running")
    (root / "bob" / "ex02_returns.py").write_text(wrong)
    (root / "carol" / "ex02_returns.py").write_text("def discounted_returns(rewards, gamma)\n")
    out = tmp_path / "grades"
    # practice mode: what this test checks is the CSV and the JSON; official mode has tests/test_grading_official.py
    # (and, as root, its uid sweep would meet the sandboxes of any other official grading running on the machine)
    assert grade_main(["--instructor", str(root), "--out", str(out), "--mode", "practice"]) == 0
    with open(out / "grades.csv") as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ["student", "ex02", "ex13", "total", "max", "status", "flags"]
    assert [row[:5] for row in rows[1:]] == [["alice", "12", "10", "22", "22"], ["bob", "6", "0", "6", "22"],
                                             ["carol", "0", "0", "0", "22"]]
    assert {row[5] for row in rows[1:]} == {"graded"} and {row[6] for row in rows[1:]} == {""}
    for student, score in (("alice", 22.0), ("bob", 6.0), ("carol", 0.0)):
        document = json.loads((out / f"{student}.json").read_text())
        assert document["score"] == score == sum(t["score"] for t in document["tests"])
    bob = json.loads((out / "bob.json").read_text())
    hidden = next(t for t in bob["tests"] if t["visibility"] == "hidden" and "ex02" in t["name"])
    assert "numpy_input" in hidden["name"]  # instructors see hidden checks in full
    carol = json.loads((out / "carol.json").read_text())
    assert "SyntaxError" in carol["tests"][0]["output"]
    assert "no file ex13_rloo_baseline.py was submitted" in carol["tests"][-1]["output"]


def test_instructor_mode_needs_a_folder_of_student_folders(tmp_path, capsys):
    assert grade_main(["--instructor", str(tmp_path)]) == 2
    assert "one folder per student" in capsys.readouterr().err


# -------------------------------------------------------------------- notebook
SCALE = 1.0


def _helper_return(rewards, gamma):
    out, running = [], 0.0
    for r in reversed(list(rewards)):
        running = r + gamma * running
        out.append(SCALE * running)
    return out[::-1]


def test_check_grades_a_function_that_uses_helpers_and_globals(capsys):
    def discounted_returns(rewards, gamma):
        return _helper_return(rewards, gamma)

    report = check("returns", discounted_returns, timeout=1.0)
    printed = capsys.readouterr().out
    assert report.score == report.max_score == 12
    assert "ex02_returns.py: Discounted returns" in printed and "all checks pass" in printed


def test_check_grades_closures_that_cannot_be_pickled(capsys):
    discount_by = {"gamma": None}

    def make():
        def rloo_advantages(rewards):
            rewards = np.asarray(rewards, dtype=float)
            return rewards - (rewards.sum() - rewards) / (len(rewards) - 1) + 0 * len(discount_by)
        return rloo_advantages

    report = check("ex13", make(), quiet=True)
    assert report.passed and capsys.readouterr().out == ""


def test_check_failure_gives_feedback_and_a_replay_call(capsys):
    def trajectory_objective(rewards, log_probs, gamma):
        return sum(r * lp for r, lp in zip(rewards, log_probs))  # r_t instead of G_t

    report = check("trajectory_objective", trajectory_objective)
    printed = capsys.readouterr().out
    assert report.score == 2  # the hidden edge cases (G_t = r_t there)
    assert "recognised mistake: r_t was used instead of G_t" in printed
    replay = re.search(r"replay: (check\('trajectory_objective', trajectory_objective=trajectory_objective, "
                       r"only='undiscounted', seed=(\d+)\))", printed)
    assert replay
    again = check("trajectory_objective", trajectory_objective, only="undiscounted", seed=int(replay.group(2)))
    assert [r.name for r in again.results] == ["undiscounted"]
    assert again.results[0].code == next(r for r in report.results if r.name == "undiscounted").code


def test_check_one_function_of_a_two_function_exercise_and_modules():
    report = check("v_from_q", lambda policy, action_values: (np.asarray(policy) * action_values).sum(1), quiet=True)
    assert [r.name for r in report.results] == ["v_from_q", "v_domain", "v_contract"] and report.passed
    spec = importlib.util.spec_from_file_location("mine", SOLUTIONS / "ex06_q_and_v.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert check("q_and_v", module, quiet=True).score == 15
    assert check("ex06", module.q_from_v, v_from_q=module.v_from_q, quiet=True).score == 15


def test_check_survives_a_function_that_loops_or_exits():
    def forever(rewards):
        while True:
            pass

    report = check("rloo_baseline", forever, timeout=0.1, quiet=True)  # every call waits the limit out
    assert report.score == 0 and {r.reason for r in report.results} == {"timeout"}

    def leave(rewards):
        raise SystemExit("bye")

    assert {r.reason for r in check("rloo_baseline", leave, quiet=True).results} == {"error"}


@pytest.mark.parametrize("call, message", [
    (lambda: check("ex06", len, len, len), "asks for 2 function"),
    (lambda: check("ex06", nope=len), r"has no function\(s\) \['nope'\]"),
    (lambda: check("ex06"), "pass the function"),
    (lambda: check("ex02", 3), "must be a function"),
    (lambda: check("ex42", len), "unknown exercise"),
])
def test_check_argument_errors(call, message):
    with pytest.raises((TypeError, ValueError), match=message):
        call()


# ------------------------------------------------------------------ reports
def test_hidden_checks_show_only_pass_fail_to_students(tmp_path):
    wrong = tmp_path / "ex02_returns.py"
    source = (SOLUTIONS / "ex02_returns.py").read_text()
    wrong.write_text(source.replace("range(len(rewards) - 1, -1, -1)", "range(len(rewards))"))
    report = grade_file(str(wrong), settings=QUICK)
    student = report.text()
    hidden = student[student.index("FAIL hidden check 5"):].split("\n\n")[0]
    assert "numpy_input" not in student and "np.array" not in hidden and "rewards" not in hidden
    assert "a hidden check failed (a wrong result); its input is not shown" in hidden
    teacher = report.text(show_hidden=True)
    assert "hidden check 5 (numpy_input)" in teacher and "np.array" in teacher
    student_json = gradescope_results([report], show_hidden=False)
    assert all("numpy_input" not in t["name"] and "rewards" not in t["output"]
               for t in student_json["tests"] if t["visibility"] == "hidden")


# ------------------------------------------------------------ feedback (newcomer-3, section 2.2)
def test_a_nan_result_is_shown_as_its_numbers_and_zero_has_no_sign():
    assert describe_result([float("nan")]) == "[nan]" and describe_result([1.0, float("nan")]) == "[1.0, nan]"
    assert describe_result(None).startswith("None") and describe_result({"__unsupported__": "X", "repr": "x"}) \
        .startswith("an object of type X")
    assert format_value(-0.0) == "0.0" and format_value([-0.0, 1.5]) == "[0.0, 1.5]" and format_value(0) == "0"
    long = format_value(list(range(1500)))
    assert long.startswith("[0, 1, 2, 3, 4, 5, ..., 1497, 1498, 1499]") and "(1500 entries)" in long


def test_a_nan_answer_is_reported_with_its_value(tmp_path):
    path = tmp_path / "ex07_softmax_policy.py"
    path.write_text((SOLUTIONS / "ex07_softmax_policy.py").read_text().replace("z - z.max()", "z - z.mean()"))
    result = next(r for r in grade_file(str(path)).results if r.name == "softmax_domain")
    got = next(line for line in result.details if line.startswith("got:"))
    assert "nan" in got and "sequence of length" not in got, result.details


def test_hidden_checks_have_one_name_in_the_text_report_and_in_the_gradescope_json(tmp_path):
    path = tmp_path / "ex07_softmax_policy.py"
    path.write_text((SOLUTIONS / "ex07_softmax_policy.py").read_text().replace("u < cumulative", "u <= cumulative"))
    report = grade_file(str(path))
    hidden = [i for i, r in enumerate(report.results) if r.hidden]
    names = [f"hidden check {i + 1}" for i in hidden]
    for show in (False, True):
        text = report.text(show_hidden=show)
        tests = gradescope_results([report], show_hidden=show)["tests"]
        for i, name in zip(hidden, names):
            assert re.search(rf"^  {name}\b", text, re.M)
            assert tests[i]["name"].startswith(name) and tests[i]["visibility"] == "hidden"
            assert (report.results[i].name in tests[i]["name"]) == show


def test_grading_a_folder_ends_with_one_line_per_exercise(capsys, monkeypatch):
    # The project's own starters, graded forked as on a student's machine (not root): what this test checks is the
    # closing table; as root each of the twenty would start a sandbox (tests/test_grading_official.py's subject).
    monkeypatch.setattr("reinforce_edu.grading.grader.is_root", lambda: False)
    assert grade_main([str(EXERCISE_DIR)]) == 1
    out = capsys.readouterr().out
    tail = out[out.rindex("exercise "):]
    rows = [line for line in tail.splitlines()[1:] if line.startswith("ex")]
    assert [row.split()[0] for row in rows] == sorted(FIXED)
    assert all(row.split()[1].startswith("0/") and row.endswith("not written yet") for row in rows)
    total = sum(exercise.max_points for exercise in EXERCISES)
    assert tail.rstrip().endswith(f"TOTAL 0/{total} points; 0 of {len(EXERCISES)} exercises pass every check")


def test_check_of_an_imported_module_replays_with_the_module_not_the_notebooks_names(capsys):
    spec = importlib.util.spec_from_file_location("ex08_mine", SOLUTIONS / "ex08_single_trajectory_objective.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    source = spec.loader.get_data(str(SOLUTIONS / "ex08_single_trajectory_objective.py")).decode()
    exec(compile(source.replace("returns[t] * log_probs[t]", "rewards[t] * log_probs[t]"), "ex08_mine", "exec"),
         module.__dict__)  # the imported module now holds a wrong function; this notebook holds none
    report = check("ex08", module)
    printed = capsys.readouterr().out
    assert "graded: trajectory_objective (from module ex08_mine)" in printed
    assert re.search(r"replay: check\('ex08', ex08_mine, only='undiscounted', seed=\d+\)", printed), printed
    assert not report.passed


def test_an_input_where_a_mistake_has_no_definite_answer_neither_shows_nor_rules_it_out():
    """ex05's forgotten gamma diverges on a world with a rewarding loop: there a submission returns wherever its own
    loop stopped (or times out, as the machine's speed decides), so that input is left out of the recognition;
    the mistake is named from the inputs where it has an answer, and never from none."""
    from reinforce_edu.grading.engine import _reproduces_all
    from reinforce_edu.grading.spec import Mistake

    def variant(x):
        if x < 0:
            raise NoDefiniteAnswer("diverges")
        return [2.0 * x]

    def undefined(x):
        raise NoDefiniteAnswer("diverges")

    function = get_exercise("ex02").functions[0]  # output: a vector, compared with its tolerances
    seen = {x: SimpleNamespace(args=(x,), kwargs={}, status="wrong", expected=[0.0], got=[2.0 * x]) for x in (1, 2, -1)}
    doubled, nowhere = Mistake("doubled", "", variant), Mistake("nowhere", "", undefined)
    assert _reproduces_all(function, doubled, [seen[1], seen[-1], seen[2]])
    assert not _reproduces_all(function, nowhere, [seen[1], seen[-1]])  # no definite answer anywhere: not named
    wrong_elsewhere = SimpleNamespace(args=(3,), kwargs={}, status="wrong", expected=[0.0], got=[5.0])
    assert not _reproduces_all(function, doubled, [seen[1], wrong_elsewhere])
