"""Plausible wrong solutions that scored full marks before (issue 19, class 5), by class: each now loses points.

The classes: input mutation, output types, numerically unstable code, rules the task states that no check
reached, the end of the CDF, thresholds and caps past the domain.  Each solution below is what a student could
write (right on small, friendly inputs); each entry names the checks that must catch it and, where the feedback
can name the mistake, the mistake.  All are graded once, two at a time, in a module-scoped fixture, with the
production settings (forked, as the project's own files are: the verdicts are those of every mode).
"""

from __future__ import annotations

import multiprocessing
import textwrap
from pathlib import Path

import pytest

from reinforce_edu.grading import grade_file
from reinforce_edu.grading.exercises import EXERCISES
from reinforce_edu.grading.spec import pick

SOLUTIONS = Path(__file__).parent / "solutions"
EX07 = (SOLUTIONS / "ex07_softmax_policy.py").read_text()
EX18, EX19, EX20 = ((SOLUTIONS / name).read_text() for name in ("ex18_trl_token_loss.py", "ex19_k3_with_ratio.py",
                                                               "ex20_clipped_group_update.py"))
#: The last line of the reference derivative of ex19 (rho (log pi - log pi_ref)).
EX19_DERIVATIVE = "    return rho * (np.asarray(log_probs, dtype=float) - ref_log_probs)"
#: A helper the ex12 solutions below share (the returns of one episode, backward).
RETURNS = '''
        def returns(rewards, gamma):
            out, running = [0.0] * len(rewards), 0.0
            for t in range(len(rewards) - 1, -1, -1):
                running = rewards[t] + gamma * running
                out[t] = running
            return out
        '''


#: An ex12 solution with a slot for each mistake: what it does first, the length of an episode, what N is.
LOSS = RETURNS + '''
        def reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None):
            {before}
            total, n_real = 0.0, 0
            for i in range(len(rewards)):
                n = {length}
                n_real += n > 0
                g = returns(list(rewards[i, :n]), gamma)
                for t in range(n):
                    psi = (g[t] if reward_to_go else g[0]) - (0 if baseline is None else baseline[i, t])
                    total += psi * log_probs[i, t]
            return -total / {batch}
        '''


def _edit(source: str, old: str, new: str) -> str:
    assert old in source, old  # a change in the solution file must not silently weaken a test
    return source.replace(old, new)


_LAST = "return max(action for action, p in enumerate(probs) if p > 0)"


def _after(source: str, code: str) -> str:
    """The solution with one function written again after it (the later definition is the one graded)."""
    return source + "\n" + textwrap.dedent(code)


#: class -> [(label, exercise, source, checks that must fail, {check: mistake named there})]
WRONG = {
    "input mutation": [
        ("padding zeroed in the caller's token losses", "ex18", '''
        def trl_token_loss(per_token_loss, mask, loss_type, max_completion_length, generation_tokens=None,
                           steps_per_generation=1):
            per_token_loss *= mask
            lengths = mask.sum(axis=1)
            if loss_type == "grpo":
                return float((per_token_loss.sum(axis=1) / np.maximum(lengths, 1)).mean())
            if loss_type == "bnpo":
                return float(per_token_loss.sum() / max(lengths.sum(), 1))
            if loss_type == "dr_grpo":
                return float(per_token_loss.sum() / (len(mask) * max_completion_length))
            n = lengths.sum() if generation_tokens is None else generation_tokens
            return float(per_token_loss.sum() / (max(n, 1) / steps_per_generation))
        ''',
         {"contract"}, {}),
        ("softmax in place", "ex07", _after(EX07, '''
        def softmax(logits):
            z = np.asarray(logits, dtype=float)
            z -= z.max()
            np.exp(z, out=z)
            z /= z.sum()
            return z
        '''),
         {"softmax_contract"}, {}),
        ("advantages in place", "ex13", '''
        def rloo_advantages(rewards):
            r = np.asarray(rewards, dtype=float)
            r -= (r.sum() - r) / (len(r) - 1)
            return r
        ''',
         {"contract"}, {}),
        ("padding zeroed in the caller's rewards", "ex12",
         LOSS.format(before="rewards[~mask] = 0.0", length="int(mask[i].sum())", batch="len(rewards)"),
         {"contract"}, {}),
        ("samples sorted in place", "ex10", '''
        import math
        def monte_carlo_estimate(samples):
            samples.sort()
            n = len(samples)
            m = sum(samples) / n
            return m, math.sqrt(sum((x - m) ** 2 for x in samples) / (n - 1) / n)
        ''',
         {"contract"}, {}),
    ],
    "output types": [
        ("the expected update as nested lists", "ex20",
         _edit(EX20, "    return update\n", "    return update.tolist()\n"),
         {"contract"}, {}),
        ("rho k3 as a list", "ex19", _edit(EX19, "    return rho * (np.expm1(x) - x)",
                                           "    return list(rho * (np.expm1(x) - x))"),
         {"value_contract"}, {}),
        ("softmax returns a list", "ex07", _edit(EX07, "    return e / e.sum()", "    return list(e / e.sum())"),
         {"softmax_contract"}, {}),
        ("sample_action returns a float", "ex07",
         _edit(EX07, "            return action\n", "            return float(action)\n"),
         {"sample_action_contract"}, {}),
        ("the pair as an array", "ex10", '''
        import numpy as np
        def monte_carlo_estimate(samples):
            x = np.asarray(samples, dtype=float)
            return np.array([x.mean(), x.std(ddof=1) / np.sqrt(len(x))])
        ''',
         {"contract"}, {}),
        ("the cell as a list", "ex01", '''
        def next_cell(cell, action, width, height):
            dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[action]
            x, y = cell[0] + dx, cell[1] + dy
            return [x, y] if 0 <= x < width and 0 <= y < height else list(cell)
        ''',
         {"contract"}, {}),
        ("an int array of advantages", "ex13", '''
        def rloo_advantages(rewards):
            r = np.asarray(rewards)
            out = np.zeros_like(r)
            for i in range(len(r)):
                out[i] = r[i] - (r.sum() - r[i]) / (len(r) - 1)
            return out
        ''',
         {"contract", "domain"}, {}),
    ],
    "numerically unstable": [
        ("the derivative of rho k3 as written", "ex19", _edit(
            EX19, EX19_DERIVATIVE, "    x = np.asarray(ref_log_probs, dtype=float) - log_probs\n"
            "    return rho * ((np.exp(x) - x - 1) + 1 - np.exp(x))"),
         {"derivative_domain"}, {}),
        ("softmax centred on the mean", "ex07", _edit(EX07, "z - z.max()", "z - z.mean()"),
         {"softmax_domain"}, {"softmax_domain": "centred_on_mean"}),
        ("softmax centred on the last logit", "ex11", '''
        def log_softmax_gradient(logits, action):
            z = np.asarray(logits, dtype=float)
            e = np.exp(z - z[-1])
            g = -e / e.sum()
            g[action] += 1.0
            return g
        ''',
         {"domain"}, {"domain": "centred_on_last"}),
        ("returns through gamma^-t", "ex02", '''
        def discounted_returns(rewards, gamma):
            r = np.asarray(rewards, dtype=float)
            powers = gamma ** np.arange(len(r))
            return list(np.cumsum((powers * r)[::-1])[::-1] / powers)
        ''',
         {"domain", "edge_cases"}, {"domain": "over_gamma_power"}),
        ("the objective through gamma^-t", "ex08", '''
        def trajectory_objective(rewards, log_probs, gamma):
            r = np.asarray(rewards, dtype=float)
            powers = float(gamma) ** np.arange(len(r))
            g = np.cumsum((powers * r)[::-1])[::-1] / powers
            return float(g @ np.asarray(log_probs))
        ''',
         {"domain", "edge_cases"}, {"domain": "over_gamma_power"}),
        ("returns by recursion", "ex02", '''
        def discounted_returns(rewards, gamma):
            def g(t):
                return 0.0 if t == len(rewards) else rewards[t] + gamma * g(t + 1)
            return [g(t) for t in range(len(rewards))]
        ''',
         {"domain"}, {}),
        ("one-pass variance", "ex10", '''
        import math
        def monte_carlo_estimate(samples):
            n = len(samples)
            m = sum(samples) / n
            var = (sum(x * x for x in samples) - n * m * m) / (n - 1)
            return float(m), math.sqrt(max(var, 0.0) / n)
        ''',
         {"domain"}, {}),
        ("one-pass standard deviation", "ex14", '''
        def grpo_advantages(rewards):
            r = np.asarray(rewards, dtype=float)
            n = len(r)
            var = ((r * r).sum() - n * r.mean() ** 2) / (n - 1)
            return (r - r.mean()) / (np.sqrt(max(var, 0.0)) + 1e-4)
        ''',
         {"domain"}, {}),
        ("the ratio of probabilities", "ex16", '''
        def k3_kl(log_probs, ref_log_probs):
            ratio = np.exp(np.asarray(ref_log_probs, dtype=float)) / np.exp(np.asarray(log_probs, dtype=float))
            return ratio - np.log(ratio) - 1
        ''',
         {"domain"}, {"domain": "ratio_of_probabilities"}),
    ],
    "rules no check reached": [
        ("grpo divided by an empty answer's zero length", "ex18", _edit(EX18, "np.maximum(lengths, 1.0)", "lengths"),
         {"empty_answers", "domain"}, {}),
        ("clip_epsilon None read as the default 0.2", "ex20", _edit(
            EX20, "(-np.inf, np.inf) if clip_epsilon is None else ", "(0.8, 1.2) if clip_epsilon is None else "),
         {"no_clip", "domain"}, {}),
        ("terminal rows of Q left as the backup", "ex06", '''
        def q_from_v(mdp, values):
            return np.einsum('sat,sat->sa', mdp.transitions, mdp.rewards + mdp.gamma * np.asarray(values))
        def v_from_q(policy, action_values):
            return (np.asarray(policy) * np.asarray(action_values)).sum(axis=1)
        ''',
         {"q_contract", "q_domain"}, {"q_domain": "terminal_rows"}),
        ("empty episodes left out of N", "ex12",
         LOSS.format(before="pass", length="int(mask[i].sum())", batch="max(n_real, 1)"),
         {"domain"}, {"domain": "empty_episodes_left_out"}),
        ("padding found from log-probs of 0", "ex12",
         LOSS.format(before="pass", length="int(np.count_nonzero(log_probs[i]))", batch="len(rewards)"),
         {"domain"}, {}),
        ("the last token of an empty answer", "ex15", '''
        def dr_grpo_loss(rewards, token_log_probs, mask, max_length):
            r = np.asarray(rewards, dtype=float)
            lp = np.asarray(token_log_probs, dtype=float)
            total = 0.0
            for i in range(len(r)):
                last = int(np.nonzero(mask[i])[0].max())
                total += (r[i] - r.mean()) * lp[i, :last + 1].sum()
            return -total / (len(r) * max_length)
        ''',
         {"domain"}, {}),
        ("k3 vectorised over no token", "ex16", '''
        import math
        _k3 = np.vectorize(lambda a, b: math.exp(b - a) - (b - a) - 1)
        def k3_kl(log_probs, ref_log_probs):
            return _k3(np.asarray(log_probs, dtype=float), np.asarray(ref_log_probs, dtype=float))
        ''',
         {"domain"}, {}),
    ],
    "the end of the CDF": [
        ("the last action when rounding leaves the total below u", "ex07", _edit(EX07, _LAST, "return len(probs) - 1"),
         {"sample_action_domain"}, {"sample_action_domain": "zero_probability_at_the_end"}),
        ("argmax of the CDF above u", "ex07", _after(EX07, '''
        def sample_action(probs, u):
            return int(np.argmax(np.cumsum(probs) > u))
        '''),
         {"sample_action_domain"}, {"sample_action_domain": "first_at_the_end"}),
        ("searchsorted, clipped to the last index", "ex07", _after(EX07, '''
        def sample_action(probs, u):
            return int(min(np.searchsorted(np.cumsum(probs), u, side='right'), len(probs) - 1))
        '''),
         {"sample_action_domain"}, {"sample_action_domain": "zero_probability_at_the_end"}),
    ],
    "thresholds and caps past the domain": [
        ("the importance ratio's log clamped at 20", "ex19", _edit(
            EX19, "rho = np.exp(np.asarray(log_probs, dtype=float) - old_log_probs)",
            "rho = np.exp(np.clip(np.asarray(log_probs, dtype=float) - old_log_probs, -20, 20))"),  # both functions
         {"value_domain"}, {"value_domain": "clamped_log_ratio"}),
        ("branches below 1% pruned", "ex09", '''
        def exact_expected_return(mdp, policy, horizon):
            total = 0.0
            def walk(s, steps, p, g, discount):
                nonlocal total
                if mdp.terminal[s] or steps == horizon:
                    total += p * g
                    return
                for a in range(mdp.n_actions):
                    if policy[s][a] < 0.01:
                        continue
                    for s2 in range(mdp.n_states):
                        q = mdp.transitions[s, a, s2]
                        if q > 0:
                            reward = discount * mdp.rewards[s, a, s2]
                            walk(s2, steps + 1, p * policy[s][a] * q, g + reward, discount * mdp.gamma)
            for s0 in range(mdp.n_states):
                if mdp.initial[s0] > 0:
                    walk(s0, 0, mdp.initial[s0], 0.0, 1.0)
            return float(total)
        ''',
         {"domain"}, {"domain": "dropped_unlikely_branches"}),
        ("1000 sweeps", "ex05", '''
        def value_iteration(mdp, tol=1e-10):
            v = np.zeros(mdp.n_states)
            expected = (mdp.transitions * mdp.rewards).sum(axis=2)
            for _ in range(1000):
                new = np.where(mdp.terminal, 0.0, (expected + mdp.gamma * mdp.transitions @ v).max(axis=1))
                if np.abs(new - v).max() <= tol:
                    return new
                v = new
            return v
        ''',
         {"domain"}, {"domain": "capped_sweeps"}),
        ("the log-ratio clamped at 20", "ex16", '''
        def k3_kl(log_probs, ref_log_probs):
            x = np.clip(np.asarray(ref_log_probs, dtype=float) - np.asarray(log_probs, dtype=float), -20, 20)
            return np.expm1(x) - x
        ''',
         {"domain"}, {"domain": "clamped_log_ratio"}),
        ("factors below 1% treated as 0", "ex03", '''
        def trajectory_probability(mdp, policy, trajectory):
            p = mdp.initial[trajectory.states[0]]
            for t, a in enumerate(trajectory.actions):
                s, s2 = trajectory.states[t], trajectory.states[t + 1]
                p *= policy[s, a] * mdp.transitions[s, a, s2] if policy[s, a] >= 0.01 else 0.0
            return float(p)
        ''',
         {"domain"}, {"domain": "dropped_small_probabilities"}),
    ],
}
ENTRIES = [(kind, *entry) for kind, entries in WRONG.items() for entry in entries]


def _grade(job):
    path, exercise_id = job
    # The project's own files: forked, even as root (as in test_grading_solutions.py).  What these tests show is the
    # checks' verdicts, the same in every mode; the sandboxes themselves are test_grading_official.py's and
    # test_grading_attacks.py's.  A sandbox per file (a fresh interpreter as the student account) cost 0.2-0.5 s each.
    report = grade_file(path, exercise_id, trusted=True)
    return {"score": report.score, "max": report.max_score, "text": report.text(show_hidden=True),
            "checks": {r.name: (r.passed, r.reason, r.mistake) for r in report.results}}


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plausible")
    jobs = []
    for k, (_, label, exercise_id, source, *_) in enumerate(ENTRIES):
        path = folder / f"{pick(EXERCISES, exercise_id).filename[:-3]}__{k}.py"
        path.write_text("import numpy as np\n\n" + textwrap.dedent(source))
        jobs.append((str(path), exercise_id))
    with multiprocessing.get_context("fork").Pool(2) as pool:
        return dict(zip([entry[1] for entry in ENTRIES], pool.map(_grade, jobs, chunksize=1)))


def test_every_class_of_issue_19_has_wrong_solutions():
    assert len(WRONG) == 6 and all(len(entries) >= 3 for entries in WRONG.values())


@pytest.mark.parametrize("kind, label, exercise_id, source, must_fail, named", ENTRIES,
                         ids=[f"{e[0]}: {e[1]}" for e in ENTRIES])
def test_a_plausible_wrong_solution_loses_the_points_of_the_checks_that_catch_it(graded, kind, label, exercise_id,
                                                                                  source, must_fail, named):
    result = graded[label]
    failed = {name for name, (passed, _, _) in result["checks"].items() if not passed}
    assert must_fail <= failed, result["text"]
    assert result["score"] < result["max"]
    for check, mistake in named.items():
        assert result["checks"][check][2] == mistake, (check, result["text"])
    if kind in ("input mutation", "output types") and "domain" not in must_fail:  # the numbers are right: only
        # the documented contract is lost
        assert failed == must_fail, result["text"]
        reasons = {result["checks"][name][1] for name in must_fail if "contract" in name}
        assert reasons == {"mutated" if kind == "input mutation" else "wrong_type"}, result["text"]
