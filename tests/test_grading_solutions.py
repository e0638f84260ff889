"""Proof that the grader grades: full marks for the reference solutions, zero for the starters,
and, for every exercise, plausible wrong solutions that lose exactly the points of the checks
that should catch them, with the right mistake named on the right counterexample.

The wrong solutions are the reference solutions with one line changed (the edit is
asserted to apply, so a change in a solution file cannot silently weaken a test).

All gradings run once, two at a time (the machine has two cores), in a
module-scoped fixture; each test then reads its result.  The settings are the
production defaults: what is proven here is what students get.
"""

from __future__ import annotations

import multiprocessing
import os
from pathlib import Path

import pytest

from reinforce_edu.grading import EXERCISES, grade_file

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = Path(os.environ.get("REINFORCE_EDU_SOLUTIONS", ROOT / "tests" / "solutions"))
STARTERS = ROOT / "exercises"

ARGMAX_BACKUP = '''import numpy as np


def bellman_backup(mdp, values, state, action):
    s_next = int(np.argmax(mdp.transitions[state, action]))  # "the" next state
    return float(mdp.rewards[state, action, s_next] + mdp.gamma * values[s_next])
'''


#: Value iteration that averages Q(s, a) over the actions, written with numpy: each sweep is one array
#: expression, so the hundreds of sweeps the uniform random walk needs to converge take milliseconds (the
#: same mistake written as the reference's triple loop needs over a second of CPU per call, and timed out
#: instead of being wrong when the machine was loaded).
MEAN_OVER_ACTIONS_VI = '''import numpy as np


def value_iteration(mdp, tol=1e-10):
    values = np.zeros(mdp.n_states)
    for _ in range(100_000):
        q = (mdp.transitions * (mdp.rewards + mdp.gamma * values)).sum(axis=2)  # Q(s, a)
        new = np.where(mdp.terminal, 0.0, q.mean(axis=1))  # the mean over actions, not the max
        change = np.max(np.abs(new - values))
        values = new
        if change <= tol:
            break
    return values
'''


def _slip(case):
    return case["world"].get("slip", 0) > 0


def _discounted(case):
    return case.get("gamma", case.get("world", {}).get("gamma", 1.0)) < 1


#: (file, label, edits or full source, checks that must fail, mistake named on them,
#:  (check, predicate on its counterexample)).
WRONG = [
    ("ex01_grid_step.py", "wraps_around",
     [("    return (cell[0], cell[1])  # a bump: the agent stays where it is", "    return (x % width, y % height)")],
     {"border_bumps", "thin_grids"}, "wraps_around", ("border_bumps", lambda c: c["width"] > 1 or c["height"] > 1)),
    ("ex01_grid_step.py", "y_down",
     [("MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1))", "MOVES = ((1, 0), (0, -1), (-1, 0), (0, 1))")],
     {"notes_moves", "interior_moves", "border_bumps", "thin_grids"}, "y_down",
     ("interior_moves", lambda c: c["action"] in (1, 3))),
    ("ex01_grid_step.py", "border_off_by_one",
     [("0 <= x < width and 0 <= y < height", "0 <= x <= width and 0 <= y <= height")],
     {"border_bumps", "thin_grids"}, "border_off_by_one", ("border_bumps", lambda c: c["action"] in (0, 1))),
    ("ex02_returns.py", "forgotten_gamma",
     [("running = rewards[t] + gamma * running", "running = rewards[t] + running")],
     {"discounted", "edge_cases"}, "forgotten_gamma", ("discounted", _discounted)),
    ("ex02_returns.py", "forward_returns",
     [("for t in range(len(rewards) - 1, -1, -1):", "for t in range(len(rewards)):")],
     {"notes_example", "undiscounted", "discounted", "numpy_input"}, "forward_returns",
     ("undiscounted", lambda c: len(c["rewards"]) == 2)),
    ("ex02_returns.py", "without_current_reward",
     [("        running = rewards[t] + gamma * running  # G_t = r_t + gamma G_{t+1}\n"
       "        returns[t] = float(running)",
       "        returns[t] = float(running)\n        running = rewards[t] + gamma * running")],
     {"notes_example", "undiscounted", "discounted", "edge_cases", "numpy_input"}, "without_current_reward",
     ("discounted", lambda c: len(c["rewards"]) == 1)),
    ("ex03_trajectory_probability.py", "missing_slip_branch",
     [("probability *= policy[s][a] * mdp.transitions[s, a, s_next]", "probability *= policy[s][a]")],
     {"slippery_worlds", "impossible_trajectories"}, "missing_slip_branch", ("slippery_worlds", _slip)),
    ("ex03_trajectory_probability.py", "missing_start_probability",
     [("probability = mdp.initial[states[0]]  # rho_0(s_0)", "probability = 1.0")],
     {"start_distribution", "impossible_trajectories"}, "missing_start_probability",
     ("start_distribution", lambda c: sum(c["world"]["initial"]) > c["world"]["initial"][c["states"][0]])),
    ("ex03_trajectory_probability.py", "skipped_last_step",
     [("for t in range(len(actions)):", "for t in range(len(actions) - 1):")],
     {"notes_path", "deterministic_worlds", "slippery_worlds", "start_distribution", "impossible_trajectories"},
     "skipped_last_step", ("deterministic_worlds", lambda c: len(c["actions"]) == 1)),
    ("ex04_bellman_backup.py", "missing_slip_branch", ARGMAX_BACKUP,
     {"notes_80_20", "slippery", "next_state_rewards"}, "missing_slip_branch", ("slippery", _slip)),
    ("ex04_bellman_backup.py", "forgotten_gamma", [("mdp.gamma * values[s_next]", "values[s_next]")],
     {"discounted", "next_state_rewards"}, "forgotten_gamma", ("discounted", _discounted)),
    ("ex05_value_iteration.py", "forgotten_gamma", [("mdp.gamma * values", "values")],
     {"discounted", "random_mdps"}, "forgotten_gamma", ("discounted", _discounted)),
    ("ex05_value_iteration.py", "mean_over_actions", MEAN_OVER_ACTIONS_VI,
     {"figure1", "deterministic", "discounted", "slippery", "random_mdps"}, "mean_over_actions",
     ("deterministic", lambda c: True)),
    ("ex05_value_iteration.py", "missing_slip_branch",
     [("                q = mdp.transitions[s, a] @ (mdp.rewards[s, a] + mdp.gamma * values)",
       "                s_next = int(np.argmax(mdp.transitions[s, a]))\n"
       "                q = mdp.rewards[s, a, s_next] + mdp.gamma * values[s_next]")],
     {"slippery", "random_mdps"}, "missing_slip_branch", ("slippery", _slip)),
    ("ex06_q_and_v.py", "forgotten_gamma", [("mdp.gamma * values", "values")],
     {"q_discounted", "q_random_mdps"}, "forgotten_gamma", ("q_discounted", _discounted)),
    ("ex06_q_and_v.py", "greedy",
     [("return (policy * action_values).sum(axis=1)  # V(s) = sum_a pi(a|s) Q(s, a)",
       "return action_values.max(axis=1)")],
     {"v_from_q"}, "greedy", ("v_from_q", lambda c: any(
         abs(sum(w * q for w, q in zip(ws, qs)) / sum(ws) - max(qs)) > 1e-9
         for ws, qs in zip(c["policy"], c["action_values"])))),
    ("ex07_softmax_policy.py", "overflow", [("e = np.exp(z - z.max())", "e = np.exp(z)")],
     {"softmax_large_logits"}, "overflow", ("softmax_large_logits", lambda c: max(abs(z) for z in c["logits"]) >= 700)),
    ("ex07_softmax_policy.py", "inclusive_boundary", [("if u < cumulative:", "if u <= cumulative:")],
     {"sample_action_cdf", "sample_action_zero_probability"}, "inclusive_boundary",
     ("sample_action_cdf",
      lambda c: any(abs(sum(c["probs"][:k + 1]) - c["u"]) < 1e-12 for k in range(len(c["probs"]))))),
    ("ex08_single_trajectory_objective.py", "r_t_instead_of_G_t",
     [("total += returns[t] * log_probs[t]", "total += rewards[t] * log_probs[t]")],
     {"notes_example", "undiscounted", "discounted"}, "r_t_instead_of_G_t",
     ("undiscounted", lambda c: len(c["rewards"]) == 2)),
    ("ex08_single_trajectory_objective.py", "gamma_t",
     [("total += returns[t] * log_probs[t]", "total += gamma ** t * returns[t] * log_probs[t]")],
     {"discounted", "edge_cases"}, "gamma_t", ("discounted", _discounted)),
    ("ex08_single_trajectory_objective.py", "sign", [("    return total", "    return -total")],
     {"notes_example", "undiscounted", "discounted", "edge_cases"}, "sign",
     ("undiscounted", lambda c: len(c["rewards"]) == 1)),
    ("ex08_single_trajectory_objective.py", "mean_over_time", [("    return total", "    return total / len(rewards)")],
     {"notes_example", "undiscounted", "discounted", "edge_cases"}, "mean_over_time",
     ("undiscounted", lambda c: len(c["rewards"]) == 2)),
    ("ex09_exact_objective.py", "forgotten_gamma", [("discount * mdp.gamma", "discount")],
     {"discounted", "random_mdps"}, "forgotten_gamma", ("discounted", _discounted)),
    ("ex09_exact_objective.py", "horizon_minus_one", [("steps == horizon", "steps == horizon - 1")],
     {"worked_examples", "deterministic", "discounted", "slippery", "random_mdps"}, "horizon_minus_one",
     ("deterministic", lambda c: c["horizon"] == 1)),
    ("ex09_exact_objective.py", "missing_slip_branch",
     [("            for s_next in range(mdp.n_states):\n                p = mdp.transitions[state, a, s_next]\n"
       "                if p == 0:\n                    continue",
       "            for s_next in [int(mdp.transitions[state, a].argmax())]:\n                p = 1.0")],
     {"slippery", "random_mdps"}, "missing_slip_branch", ("slippery", _slip)),
    ("ex10_monte_carlo.py", "biased_standard_deviation", [("/ (n - 1)", "/ n")],
     {"worked_example", "standard_error", "numpy_input"}, "biased_standard_deviation",
     ("standard_error", lambda c: len(set(c["samples"])) > 1)),
    ("ex10_monte_carlo.py", "divided_by_n", [("math.sqrt(variance) / math.sqrt(n)", "math.sqrt(variance) / n")],
     {"worked_example", "standard_error", "numpy_input"}, "divided_by_n",
     ("standard_error", lambda c: len(set(c["samples"])) > 1)),
    ("ex11_log_softmax_gradient.py", "sign",
     [("    gradient = -probs\n    gradient[action] += 1.0",
       "    gradient = probs.copy()\n    gradient[action] -= 1.0")],
     {"worked_examples", "random_logits", "large_logits", "list_input"}, "sign", ("random_logits", lambda c: True)),
    ("ex11_log_softmax_gradient.py", "overflow", [("e = np.exp(z - z.max())", "e = np.exp(z)")],
     {"large_logits"}, "overflow", ("large_logits", lambda c: max(abs(z) for z in c["logits"]) >= 700)),
    ("ex12_reinforce_loss.py", "sign", [("return -total / n_episodes", "return total / n_episodes")],
     {"notes_example", "reward_to_go", "discounted", "full_return", "padding", "baseline", "batch_average",
      "everything"}, "sign", ("reward_to_go", lambda c: len(c["rewards"]) == 1)),
    ("ex12_reinforce_loss.py", "gamma_t",
     [("total += psi * log_probs[i, t]", "total += gamma ** t * psi * log_probs[i, t]")],
     {"discounted", "everything"}, "gamma_t", ("discounted", lambda c: c["gamma"] < 1 and len(c["rewards"][0]) >= 2)),
    ("ex12_reinforce_loss.py", "ignores_mask", [("length = int(mask[i].sum())", "length = rewards.shape[1]")],
     {"padding", "everything"}, "ignores_mask", ("padding", lambda c: not all(all(row) for row in c["mask"]))),
    ("ex12_reinforce_loss.py", "r_t_instead_of_G_t",
     [("psi = returns[t] if reward_to_go else returns[0]", "psi = rewards[i, t] if reward_to_go else returns[0]")],
     {"notes_example", "reward_to_go", "discounted", "padding", "baseline", "batch_average", "everything"},
     "r_t_instead_of_G_t", ("reward_to_go", lambda c: c["reward_to_go"] and len(c["rewards"][0]) >= 2)),
    ("ex13_rloo_baseline.py", "including_self",
     [("advantages[i] = rewards[i] - others / (size - 1)", "advantages[i] = rewards[i] - rewards.mean()")],
     {"worked_example", "leave_one_out", "pairs", "list_input"}, "including_self",
     ("pairs", lambda c: len(c["rewards"]) == 2)),
    ("ex13_rloo_baseline.py", "divided_by_group_size", [("others / (size - 1)", "others / size")],
     {"worked_example", "leave_one_out", "pairs", "list_input"}, "divided_by_group_size",
     ("leave_one_out", lambda c: len(set(c["rewards"])) > 1)),
    ("ex14_grpo_advantage.py", "population_std", [("rewards.std(ddof=1)", "rewards.std()")],
     {"worked_example", "normalised", "list_input"}, "population_std",
     ("normalised", lambda c: len(set(c["rewards"])) > 1)),
    ("ex14_grpo_advantage.py", "centred_only", [("return centred / (spread + 1e-4)", "return centred")],
     {"worked_example", "normalised", "list_input"}, "centred_only",
     ("normalised", lambda c: len(set(c["rewards"])) > 1)),
    ("ex14_grpo_advantage.py", "no_eps", [("return centred / (spread + 1e-4)", "return centred / spread")],
     {"all_equal", "worked_example", "normalised", "list_input"}, "no_eps",
     ("all_equal", lambda c: len(set(c["rewards"])) == 1)),
    ("ex15_dr_grpo_loss.py", "array_width", [("(len(rewards) * max_length)", "(len(rewards) * log_probs.shape[1])")],
     {"longer_limit", "list_input"}, "array_width",
     ("longer_limit", lambda c: c["max_length"] > len(c["token_log_probs"][0]))),
    ("ex15_dr_grpo_loss.py", "std_normalised",
     [("advantages = rewards - rewards.mean()",
       "advantages = (rewards - rewards.mean()) / (rewards.std(ddof=1) + 1e-4)")],
     {"worked_example", "full_length", "padding", "longer_limit", "list_input"}, "std_normalised",
     ("full_length", lambda c: len(set(c["rewards"])) > 1)),
    ("ex15_dr_grpo_loss.py", "ignores_mask",
     [("answer_log_probs = (log_probs * mask).sum(axis=1)", "answer_log_probs = log_probs.sum(axis=1)")],
     {"worked_example", "padding", "list_input"}, "ignores_mask",
     ("padding", lambda c: any(0.0 in row for row in c["mask"]))),
    ("ex16_k3_kl.py", "reversed_ratio",
     [("x = np.asarray(ref_log_probs, dtype=float) - np.asarray(log_probs, dtype=float)",
       "x = np.asarray(log_probs, dtype=float) - np.asarray(ref_log_probs, dtype=float)")],
     {"worked_example", "estimates", "far_apart", "list_input"}, "reversed_ratio",
     ("estimates", lambda c: c["log_probs"] != c["ref_log_probs"])),
    ("ex16_k3_kl.py", "k1", [("return np.expm1(x) - x", "return -x")],
     {"worked_example", "estimates", "far_apart", "list_input"}, "k1",
     ("estimates", lambda c: c["log_probs"] != c["ref_log_probs"])),
    ("ex16_k3_kl.py", "no_minus_x", [("return np.expm1(x) - x", "return np.expm1(x)")],
     {"worked_example", "estimates", "far_apart", "list_input"}, "no_minus_x",
     ("estimates", lambda c: c["log_probs"] != c["ref_log_probs"])),
    ("ex17_optimal_baseline.py", "value", [("weight = probs[a] * (score @ score)", "weight = probs[a]")],
     {"worked_example", "random_bandits", "two_actions", "list_input"}, "value",
     ("two_actions", lambda c: c["logits"][0] != c["logits"][1] and c["rewards"][0] != c["rewards"][1])),
    ("ex17_optimal_baseline.py", "norm_not_squared",
     [("weight = probs[a] * (score @ score)", "weight = probs[a] * np.sqrt(score @ score)")],
     {"worked_example", "random_bandits", "two_actions", "list_input"}, "norm_not_squared",
     ("random_bandits", lambda c: len(set(c["logits"])) > 1)),
    ("ex17_optimal_baseline.py", "no_policy_weights",
     [("weight = probs[a] * (score @ score)", "weight = score @ score")],
     {"worked_example", "random_bandits", "two_actions", "list_input"}, "no_policy_weights",
     ("random_bandits", lambda c: len(set(c["logits"])) > 1)),
    ("ex18_trl_token_loss.py", "grpo_as_bnpo",
     [("return float((losses.sum(axis=1) / np.maximum(lengths, 1.0)).mean())",
       "return float(total / max(lengths.sum(), 1.0))")],
     {"worked_example", "grpo", "empty_answers", "generation_options"}, "grpo_as_bnpo",
     ("grpo", lambda c: len({sum(row) for row in c["mask"]}) > 1)),
    ("ex18_trl_token_loss.py", "dr_grpo_longest_answer",
     [("(len(lengths) * max_completion_length)", "(len(lengths) * max(lengths.max(), 1))")],
     {"dr_grpo", "empty_answers", "generation_options"}, "dr_grpo_longest_answer",
     ("dr_grpo", lambda c: max(sum(row) for row in c["mask"]) < c["max_completion_length"])),
    ("ex18_trl_token_loss.py", "dapo_ignores_steps_per_generation",
     [("(max(generation_tokens, 1) / steps_per_generation)", "max(generation_tokens, 1)")],
     {"micro_batches", "empty_answers", "generation_options"}, "dapo_ignores_steps_per_generation",
     ("micro_batches", lambda c: c["steps_per_generation"] > 1)),
    ("ex18_trl_token_loss.py", "padding_counted",
     [("losses = np.where(mask > 0, per_token_loss, 0.0)", "losses = per_token_loss; mask = np.ones_like(mask)")],
     {"worked_example", "grpo", "bnpo", "dr_grpo", "dapo", "micro_batches", "empty_answers", "generation_options"},
     "padding_counted", ("bnpo", lambda c: any(0.0 in row for row in c["mask"]))),
    ("ex19_k3_with_ratio.py", "ratio_detached",
     [("    return rho * (np.asarray(log_probs, dtype=float) - ref_log_probs)",
       "    return rho * (1 - np.exp(np.asarray(ref_log_probs, dtype=float) - log_probs))")],
     {"derivative_worked_example", "derivative_on_policy", "derivative_off_policy", "derivative_far_apart"},
     "ratio_detached", ("derivative_on_policy", lambda c: c["ref_log_probs"] != c["log_probs"])),
    ("ex19_k3_with_ratio.py", "ratio_dropped",
     [("    return rho * (np.asarray(log_probs, dtype=float) - ref_log_probs)",
       "    return np.asarray(log_probs, dtype=float) - ref_log_probs")],
     {"derivative_worked_example", "derivative_off_policy", "derivative_far_apart"}, "ratio_dropped",
     ("derivative_off_policy", lambda c: c["old_log_probs"] != c["log_probs"])),
    ("ex19_k3_with_ratio.py", "no_ratio",
     [("    return rho * (np.expm1(x) - x)", "    return np.expm1(x) - x")],
     {"value_worked_example", "value_off_policy", "value_far_apart"}, "no_ratio",
     ("value_off_policy", lambda c: c["old_log_probs"] != c["log_probs"])),
    ("ex19_k3_with_ratio.py", "reversed_k3",
     [("x = np.asarray(ref_log_probs, dtype=float) - log_probs  # log(pi_ref / pi)",
       "x = np.asarray(log_probs, dtype=float) - ref_log_probs")],
     {"value_worked_example", "value_on_policy", "value_off_policy", "value_far_apart"}, "reversed_k3",
     ("value_on_policy", lambda c: c["ref_log_probs"] != c["log_probs"])),
    ("ex20_clipped_group_update.py", "clip_regardless_of_sign",
     [("if (advantage > 0 and rho > high) or (advantage < 0 and rho < low):", "if rho > high or rho < low:")],
     {"worked_example", "clipped", "far_ratios"}, "clip_regardless_of_sign",
     ("clipped", lambda c: c["logits"] != c["old_logits"])),
    ("ex20_clipped_group_update.py", "no_ratio_weight",
     [("probability * advantage * rho * score", "probability * advantage * score")],
     {"worked_example", "clipped", "no_clip", "far_ratios"}, "no_ratio_weight",
     ("no_clip", lambda c: c["logits"] != c["old_logits"])),
    ("ex20_clipped_group_update.py", "sequence_ratio",
     [("rho = pi[state, token] / pi_old[state, token]",
       "rho = pi[0, a] * pi[1 + a, b] / (pi_old[0, a] * pi_old[1 + a, b])")],
     {"worked_example", "clipped", "no_clip", "far_ratios"}, "sequence_ratio",
     ("no_clip", lambda c: c["logits"] != c["old_logits"])),
    ("ex20_clipped_group_update.py", "batch_mean_baseline",
     [("advantages = r - (r.sum() - r) / (group_size - 1)", "advantages = r - r.mean()")],
     {"worked_example", "on_policy", "clipped", "no_clip", "far_ratios"}, "batch_mean_baseline",
     ("on_policy", lambda c: c["logits"] == c["old_logits"])),
]

#: The check that draws from the exercise's whole domain catches each of them as well, and so does the contract
#: check (the right numbers, of the documented type) of the function, except where its ordinary inputs (gamma = 1
#: for ex02) do not show the mistake.
_DOMAIN_CHECKS = {**{("ex19_k3_with_ratio.py", label): "derivative_domain"
                    for label in ("ratio_detached", "ratio_dropped")},
                  **{("ex19_k3_with_ratio.py", label): "value_domain" for label in ("no_ratio", "reversed_k3")},
                  ("ex06_q_and_v.py", "forgotten_gamma"): "q_domain", ("ex06_q_and_v.py", "greedy"): "v_domain",
                  ("ex07_softmax_policy.py", "overflow"): "softmax_domain",
                  ("ex07_softmax_policy.py", "inclusive_boundary"): "sample_action_domain"}
_CONTRACT_CHECKS = {**{("ex19_k3_with_ratio.py", label): "derivative_contract"
                      for label in ("ratio_detached", "ratio_dropped")},
                    **{("ex19_k3_with_ratio.py", label): "value_contract" for label in ("no_ratio", "reversed_k3")},
                    ("ex06_q_and_v.py", "forgotten_gamma"): "q_contract", ("ex06_q_and_v.py", "greedy"): "v_contract",
                    ("ex07_softmax_policy.py", "overflow"): "softmax_contract",
                    ("ex07_softmax_policy.py", "inclusive_boundary"): "sample_action_contract",
                    ("ex02_returns.py", "forgotten_gamma"): None, ("ex11_log_softmax_gradient.py", "overflow"): None,
                    ("ex12_reinforce_loss.py", "gamma_t"): None, ("ex15_dr_grpo_loss.py", "array_width"): None,
                    ("ex05_value_iteration.py", "missing_slip_branch"): None}
WRONG = [(filename, label, edits, should_fail | {_DOMAIN_CHECKS.get((filename, label), "domain")}
          | ({_CONTRACT_CHECKS.get((filename, label), "contract")} - {None}), mistake, witness)
         for filename, label, edits, should_fail, mistake, witness in WRONG]


def _wrong_source(filename, edits) -> str:
    if isinstance(edits, str):
        return edits
    source = (SOLUTIONS / filename).read_text()
    for old, new in edits:
        assert old in source, f"the edit for {filename} no longer applies: {old!r}"
        source = source.replace(old, new)
    return source


def _summary(job):
    """Grade one file and keep what the tests look at (picklable, for the worker pool)."""
    path, exercise_id = job
    report = grade_file(path, exercise_id, trusted=True)  # the project's own files: forked, even as root
    return {
        "path": path, "score": report.score, "max_score": report.max_score, "passed": report.passed,
        "text": report.text(show_hidden=True),
        "checks": {r.name: {"passed": r.passed, "reason": r.reason, "mistake": r.mistake, "score": r.score,
                            "points": r.points, "counterexample": r.counterexample, "summary": r.summary}
                   for r in report.results},
        "seconds": report.seconds,
        "cpu_seconds": report.cpu_seconds,
    }


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """Every solution, starter and wrong solution, graded two at a time."""
    folder = tmp_path_factory.mktemp("wrong")
    jobs = {}
    for exercise in EXERCISES:
        jobs[("solution", exercise.id)] = (str(SOLUTIONS / exercise.filename), exercise.id)
        jobs[("starter", exercise.id)] = (str(STARTERS / exercise.filename), exercise.id)
    for filename, label, edits, *_ in WRONG:
        path = folder / f"{filename[:-3]}__{label}.py"
        path.write_text(_wrong_source(filename, edits))
        jobs[("wrong", filename[:4], label)] = (str(path), filename[:4])
    keys = list(jobs)
    with multiprocessing.get_context("fork").Pool(2) as pool:
        results = pool.map(_summary, [jobs[k] for k in keys], chunksize=1)
    return dict(zip(keys, results))


@pytest.mark.parametrize("exercise", EXERCISES, ids=lambda e: e.id)
def test_reference_solution_scores_full_marks(graded, exercise):
    result = graded[("solution", exercise.id)]
    failed = {name: c["summary"] for name, c in result["checks"].items() if not c["passed"]}
    assert failed == {}, result["text"]
    assert result["score"] == result["max_score"] == exercise.max_points
    assert result["passed"]


@pytest.mark.parametrize("exercise", EXERCISES, ids=lambda e: e.id)
def test_untouched_starter_scores_zero(graded, exercise):
    result = graded[("starter", exercise.id)]
    assert result["score"] == 0, result["text"]
    assert {c["reason"] for c in result["checks"].values()} == {"not_implemented"}
    assert "is not written yet (it raises NotImplementedError)" in result["text"]


@pytest.mark.parametrize("filename, label, edits, should_fail, mistake, witness", WRONG,
                         ids=[f"{w[0][:4]}-{w[1]}" for w in WRONG])
def test_wrong_solution_loses_exactly_the_points_of_the_checks_that_catch_it(graded, filename, label, edits,
                                                                             should_fail, mistake, witness):
    result = graded[("wrong", filename[:4], label)]
    failed = {name for name, c in result["checks"].items() if not c["passed"]}
    assert failed == should_fail, result["text"]
    lost = sum(c["points"] for name, c in result["checks"].items() if name in should_fail)
    assert result["score"] == result["max_score"] - lost
    for name in should_fail:
        check = result["checks"][name]
        assert check["reason"] in ("wrong", "wrong_type", "error", "timeout"), result["text"]
        if check["reason"] in ("wrong", "wrong_type"):  # an error or a timeout says what happened instead
            assert check["mistake"] == mistake, (name, result["text"])
    # The feedback names the right counterexample: the shrunk input shows the mistake.
    check_name, predicate = witness
    counterexample = result["checks"][check_name]["counterexample"]
    assert counterexample is not None and predicate(counterexample), (counterexample, result["text"])


def test_every_exercise_has_at_least_two_wrong_solutions_and_each_is_named():
    per_exercise = {}
    for filename, label, *_ in WRONG:
        per_exercise.setdefault(filename[:4], []).append(label)
    assert sorted(per_exercise) == [e.id for e in EXERCISES]
    assert all(len(labels) >= 2 for labels in per_exercise.values()), per_exercise
    known = {e.id: {m.key for f in e.functions for m in f.mistakes} for e in EXERCISES}
    for filename, label, _, _, mistake, _ in WRONG:
        assert mistake in known[filename[:4]]


def test_feedback_of_a_wrong_solution_shows_input_expected_got_mistake_rule_chapter_and_replay(graded):
    text = graded[("wrong", "ex03", "missing_slip_branch")]["text"]
    block = text[text.index("FAIL slippery_worlds"):]
    block = block[:block.index("replay:") + 200]
    for piece in ("smallest failing input found (shrunk), as code you can run:", "slip=0.2",
                  "trajectory_probability(mdp, policy, trajectory)", "expected: ", "got:      ",
                  "recognised mistake: the factor P(s_{t+1} | s_t, a_t) is missing",
                  "rule: P(tau) = rho_0(s_0)", "book/_build/html/chapters/10_objective_expectation.html",
                  "--check slippery_worlds --seed "):
        assert piece in block, piece


def test_grading_is_deterministic(graded, tmp_path):
    """Fixed seeds and a shrink budget counted in calls: the same file gets the same report every time."""
    again = _summary((graded[("wrong", "ex08", "gamma_t")]["path"], "ex08"))
    assert again["text"] == graded[("wrong", "ex08", "gamma_t")]["text"]
