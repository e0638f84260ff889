"""Exact solvers side by side with QuantEcon's DiscreteDP, on the same MDPs, in one run.

Rows: random dense MDPs (200 and 1,000 states x 5 actions; gamma 0.95, 0.99, 0.999) and slippery grids
(20x20, 50x50, 100x100; slip 0.2, step cost -1, +10 goal in the far corner, gamma 0.99), QuantEcon in its
dense form for the random MDPs and in its sparse state-action form ``DiscreteDP(R, Q, beta, s_indices,
a_indices)`` for the grids.  For each MDP and method (policy iteration, modified policy iteration, value
iteration) it prints both times (medians of interleaved calls), their ratio ours/QuantEcon, the time of our
tie-broken policy (computed on first access, outside the ratio, and a second ratio that includes it), and the
largest relative difference in V* (both solvers asked for ||V - V*|| <= 1e-10 * max|V*|).  Then the 100x100
grid's time and peak memory, a 3,281-state token task (``SequenceTask.to_mdp``, sparse) built and solved with its
peak memory, and J and the surrogate on the 50x50 grid at horizon 100.

    python benchmarks/bench_solvers.py            # the full run (about 40 s on 2 cores)
    python benchmarks/bench_solvers.py --quick    # a smoke run: the small rows only

Needs the ``bench`` extra (``pip install -e ".[bench]"``: quantecon).
"""

from __future__ import annotations

import argparse
import os
import resource
import time
import tracemalloc

import numpy as np
from quantecon.markov import DiscreteDP

from reinforce_edu.gridworld import GridWorld
from reinforce_edu.mdp import TabularMDP
from reinforce_edu.objective import expected_return, surrogate_objective
from reinforce_edu.policies import uniform_policy
from reinforce_edu.sequences import SequenceTask, addition_prompts
from reinforce_edu.solver_kernel import Kernel
from reinforce_edu.solvers import optimal_return, solve

QUANTECON_METHODS = {
    "policy_iteration": "policy_iteration",
    "modified_policy_iteration": "modified_policy_iteration",
    "value_iteration": "value_iteration",
}
#: Rows whose first pair of calls takes under SHORT_ROW_SECONDS are repeated SHORT_ROW_REPEATS times, and rows of a
#: few milliseconds a pair (under TINY_ROW_SECONDS) TINY_ROW_REPEATS times: on a loaded machine one stall of a
#: millisecond moves the median of 21 calls of 1 ms.
SHORT_ROW_SECONDS, SHORT_ROW_REPEATS = 0.05, 21
TINY_ROW_SECONDS, TINY_ROW_REPEATS = 0.005, 101
SHORT = {"policy_iteration": "PI", "modified_policy_iteration": "MPI", "value_iteration": "VI"}


def random_dense_mdp(n_states: int, n_actions: int, gamma: float, seed: int = 0) -> TabularMDP:
    """Every next state possible: P(.|s, a) uniform random rows, r(s, a) uniform on [0, 1); no terminals."""
    rng = np.random.default_rng(seed)
    transitions = rng.random((n_states, n_actions, n_states))
    transitions /= transitions.sum(axis=2, keepdims=True)
    rewards = rng.random((n_states, n_actions))
    return TabularMDP(transitions, rewards, gamma, np.full(n_states, 1.0 / n_states), np.zeros(n_states, bool))


def slippery_grid(size: int, gamma: float = 0.99) -> GridWorld:
    """A size x size open grid: start bottom-left, +10 terminal top-right, step cost -1, slip 0.2."""
    rows = ["." * size for _ in range(size)]
    rows[0] = "." * (size - 1) + "G"
    rows[-1] = "S" + "." * (size - 1)
    return GridWorld(tuple(rows), {"G": 10.0}, step_cost=-1.0, slip=0.2, gamma=gamma, name=f"{size}x{size}")


def quantecon_ddp(mdp: TabularMDP, sparse_form: bool) -> DiscreteDP:
    n, a = mdp.n_states, mdp.n_actions
    if not sparse_form:
        return DiscreteDP(np.array(mdp.expected_rewards), np.array(mdp.transitions), mdp.gamma)
    s_indices = np.repeat(np.arange(n), a)
    a_indices = np.tile(np.arange(a), n)
    return DiscreteDP(np.array(mdp.expected_rewards).reshape(-1), mdp.transition_matrix.copy(), mdp.gamma,
                      s_indices, a_indices)


def best_time(call, repeats: int) -> tuple[float, object]:
    out, best = None, np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        out = call()
        best = min(best, time.perf_counter() - start)
    return best, out


def run_row(label: str, mdp: TabularMDP, ddp: DiscreteDP, method: str, repeats: int, scale: float,
            once: bool = False) -> dict:
    """Interleaved repeats (ours, QuantEcon, ours, QuantEcon, ...) and the median of each: the load drifts.

    With ``once``, QuantEcon is timed once (a run of many seconds: its norm rule's sweeps at gamma near 1).
    """
    epsilon = 1e-10 * scale
    ours_kwargs = {} if method == "policy_iteration" else {"epsilon": epsilon}
    # QuantEcon's epsilon gives ||v - v*|| <= epsilon / 2 (its span and norm rules); ask it for the same accuracy.
    # QuantEcon's policy iteration stops only when argmax gives the same policy twice; on the symmetric grids
    # roundoff flips tied actions and it cycles for ever, so it gets its own default cap of 250 iterations.
    qe_cap = 250 if method == "policy_iteration" else 10**6
    qe_kwargs = {"max_iter": qe_cap} if method == "policy_iteration" else {"epsilon": 2 * epsilon, "max_iter": qe_cap}
    ours_times, policy_times, qe_times = [], [], []
    capped = False
    for repeat in range(max(repeats, SHORT_ROW_REPEATS, TINY_ROW_REPEATS)):
        if repeat == repeats and ours_times[0] + qe_times[0] > SHORT_ROW_SECONDS:
            break  # only rows of a few ms get the extra repeats (under load one stall moves a median of 5)
        if repeat == SHORT_ROW_REPEATS and ours_times[0] + qe_times[0] > TINY_ROW_SECONDS:
            break
        start = time.perf_counter()
        ours = solve(mdp, method, **ours_kwargs)
        middle = time.perf_counter()
        ours.policy  # Q* and the tie-broken policy, computed on first access
        ours_times.append(middle - start)
        policy_times.append(time.perf_counter() - middle)
        if not capped and not (once and qe_times):  # a capped or slow QuantEcon run: once is enough
            start = time.perf_counter()
            theirs = ddp.solve(QUANTECON_METHODS[method], **qe_kwargs)
            qe_times.append(time.perf_counter() - start)
            capped = int(theirs.num_iter) >= qe_cap
    ours_time, policy_time, qe_time = (float(np.median(t)) for t in (ours_times, policy_times, qe_times))
    difference = float(np.max(np.abs(ours.values - theirs.v))) / scale
    row = {"mdp": label, "method": SHORT[method], "ours_s": ours_time, "quantecon_s": qe_time,
           "ratio": ours_time / qe_time, "policy_s": policy_time,
           "ratio_with_policy": (ours_time + policy_time) / qe_time,
           "relative_difference": difference, "iterations": (ours.iterations, int(theirs.num_iter)),
           "quantecon_capped": capped}
    print(f"| {label:<28} | {SHORT[method]:<3} | {ours_time * 1e3:10.2f} | {qe_time * 1e3:10.2f}"
          f"{' (cap)' if capped else ' (once)' if once else ''} | {row['ratio']:6.3f} | {policy_time * 1e3:8.2f} | "
          f"{row['ratio_with_policy']:6.3f} | {difference:9.1e} | {ours.iterations:>6} / {int(theirs.num_iter):<6} |",
          flush=True)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a smoke run: 200 states and the 20x20 grid only")
    args = parser.parse_args()
    repeats = 3 if args.quick else 5
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} CPUs)")
    print(f"times in ms, medians of {repeats} interleaved calls ({SHORT_ROW_REPEATS} for rows under "
          f"{SHORT_ROW_SECONDS * 1e3:.0f} ms, {TINY_ROW_REPEATS} under {TINY_ROW_SECONDS * 1e3:.0f} ms; "
          "QuantEcon once when it hits its PI cap "
          "or its VI takes seconds); "
          "ours = V* and its bound, the policy left to first access; +policy = that first access (Q* and the "
          "tie-break toward ending soonest), not in the ratio; QuantEcon's time includes its greedy sigma; "
          "ratio = ours / QuantEcon; diff = max |V_ours - V_QE| / max |V*|; iterations ours / QuantEcon")
    print("accuracy: both asked for ||V - V*|| <= 1e-10 max|V*| (QuantEcon's epsilon = 2e-10 max|V*|: its VI norm "
          "rule and MPI span rule give epsilon / 2); our VI uses the span rule, QuantEcon's VI the norm rule")
    print("| MDP | method | ours ms | QuantEcon ms | ratio | +policy ms | ratio with policy | diff | iterations |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    cases = []
    for n_states in (200,) if args.quick else (200, 1000):
        for gamma in (0.95, 0.99, 0.999):
            cases.append((f"random {n_states}x5, gamma {gamma}", random_dense_mdp(n_states, 5, gamma), False))
    for size in (20,) if args.quick else (20, 50, 100):
        cases.append((f"slippery grid {size}x{size}, gamma 0.99", slippery_grid(size).to_mdp(), True))
    rows, kernels = [], []
    for label, mdp, sparse_form in cases:
        ddp = quantecon_ddp(mdp, sparse_form)
        # the live-state, action-major kernel: built on an MDP's first solve and cached on it (as QuantEcon's
        # DiscreteDP does its preprocessing in its constructor, outside its solve times)
        kernels.append((label, best_time(lambda: Kernel(mdp), repeats)[0]))
        scale = float(np.max(np.abs(solve(mdp).values)))  # also a warm-up of both solvers
        ddp.solve("modified_policy_iteration")
        for method in QUANTECON_METHODS:
            # QuantEcon's norm rule needs ~log(eps (1 - gamma)) / log(gamma) sweeps: seconds to a minute here
            slow = method == "value_iteration" and not sparse_form and mdp.gamma > 0.95 and mdp.n_states > 200
            rows.append(run_row(label, mdp, ddp, method, repeats, scale, once=slow))
    worst = max(rows, key=lambda r: r["ratio"])
    with_policy = max(rows, key=lambda r: r["ratio_with_policy"])
    print(f"largest ratio: {worst['ratio']:.3f} ({worst['mdp']}, {worst['method']}); largest ratio with policy: "
          f"{with_policy['ratio_with_policy']:.3f} ({with_policy['mdp']}, {with_policy['method']}); "
          f"largest relative V* difference: {max(r['relative_difference'] for r in rows):.1e}")
    print("kernel build, once per MDP (first solve; cached on the MDP, not in the times above), ms: "
          + "; ".join(f"{label} {seconds * 1e3:.2f}" for label, seconds in kernels))

    size = 50 if args.quick else 100
    tracemalloc.start()
    start = time.perf_counter()
    grid_mdp = slippery_grid(size).to_mdp()
    built = time.perf_counter() - start
    solved = solve(grid_mdp)
    solved.policy  # with the tie-broken policy
    total = time.perf_counter() - start
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    print(f"{size}x{size} slippery grid ({grid_mdp.n_states} states): built in {built:.3f} s, V* and policy by policy "
          f"iteration in {total - built:.3f} s ({solved.iterations} evaluations); "
          f"traced peak memory {peak / 1e6:.1f} MB, process peak RSS {rss:.0f} MB")

    # issue 20 item 6: a token task of 3,281 prefix states (3 digits and <eos>, answers of up to 8 tokens) as a
    # sparse MDP; dense (S, V, S) transitions and rewards would take 2 x 8 S^2 V bytes
    task = SequenceTask(addition_prompts([(1, 2)]), ("1", "2", "3", "<eos>"), max_length=8)
    tracemalloc.start()
    start = time.perf_counter()
    task_mdp = task.to_mdp()
    built = time.perf_counter() - start
    task_value = optimal_return(task_mdp)
    total = time.perf_counter() - start
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    dense_bytes = 2 * 8 * task_mdp.n_states ** 2 * task_mdp.n_actions
    print(f"SequenceTask of {task_mdp.n_states:,} states x {task_mdp.n_actions} tokens (sparse, "
          f"{task_mdp.transition_matrix.nnz:,} entries): to_mdp in {built:.3f} s, J* = {task_value:g} by policy "
          f"iteration in {total - built:.3f} s; traced peak memory {peak / 1e6:.1f} MB (dense arrays would be "
          f"{dense_bytes / 1e9:.2f} GB)")

    world = slippery_grid(50)
    policy = uniform_policy(world)
    expected_return(world, policy, horizon=100)  # warm-up (builds the MDP once)
    j_time, j = best_time(lambda: expected_return(world, policy, horizon=100), repeats)
    s_time, s = best_time(lambda: surrogate_objective(world, policy, horizon=100), repeats)
    print(f"50x50 slippery grid, uniform policy, horizon 100: J = {float(j):.4f} in {j_time:.4f} s, "
          f"surrogate = {float(s):.4f} in {s_time:.4f} s")
    print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
