"""Benchmark: the notes' REINFORCE loop against the batched trainer, side by side, on one machine.

Run it from the repository root (takes one to three minutes)::

    python benchmarks/bench_reinforce.py                 # everything
    python benchmarks/bench_reinforce.py --quick         # fewer seeds, smaller batches (about 30 s)
    python benchmarks/bench_reinforce.py --json out.json # also write the numbers

What it measures, in one run:

(a) Sampled environment steps per second: the notes' loop (one trajectory per
    update, the policy network called once per step, Gymnasium-style
    ``env.step``), both as a whole training run and its sampling alone, against
    :func:`reinforce_edu.envs.rollout_batch` (all episodes in lockstep with numpy)
    on the same policy.  Target: the batched rollout at least 100x faster.
(b) Wall time and episodes until the exact expected return of the policy is
    within 1% of the optimum (99% of J* = 2) on the Figure 1 world, for the
    notes' loop and the batched trainer (default settings).  Target: the batched
    trainer under 2 seconds.  The notes' loop is capped by ``--notes-budget``
    seconds (default 120) and by the notes' 10,000 episodes.
(c) The machine's raw rate of drawing uniform random numbers with numpy: a
    sampled step needs two (one for the action, one for the next state), so half
    that rate is the practical ceiling of any sampled rollout; the rollout's
    fraction of it is printed.
(d) Where gymnasium is installed, a ``gymnasium.vector.SyncVectorEnv`` over
    FrozenLake-v1 against ``rollout_batch`` on the table read from its ``P``.

Wall times exclude one-time start-up costs (importing torch's optimiser
machinery, building the first network): every timed call is preceded by a
small warm-up call.  The load average is printed, because other processes on
the machine slow everything down (on a busy 2-core machine by 2-5x).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np
import torch

from reinforce_edu import figure1_world, rollout_batch
from reinforce_edu.envs import TabularEnv
from reinforce_edu.policy_models import PolicyNetwork
from reinforce_edu.reinforce import train_notes_loop
from reinforce_edu.runs import torch_single_thread
from reinforce_edu.trainer import TrainerConfig, train


def machine() -> dict:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"python": platform.python_version(), "numpy": np.__version__, "torch": torch.__version__,
            "cpus": os.cpu_count(), "load_average_1min": round(load[0], 2), "platform": platform.platform()}


def uniform_rate(seconds: float = 1.0) -> float:
    """Uniform [0, 1) doubles drawn per second by numpy's default generator, in blocks of 2^20."""
    rng = np.random.default_rng(0)
    block = 1 << 20
    rng.random(block)
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        rng.random(block)
        count += block
    return count / (time.perf_counter() - start)


def notes_episode(env, policy, generator: torch.Generator, seed: int | None) -> int:
    """One episode sampled as the notes' loop samples it (one policy call, one multinomial, one env.step per step);
    returns its number of steps.  ``benchmarks/bench_rollout.py`` times the same loop."""
    state, _ = env.reset(seed=seed)
    steps, done = 0, False
    while not done:
        with torch.no_grad():
            probs = torch.softmax(policy(state), dim=-1)
        action = torch.multinomial(probs, 1, generator=generator).item()
        state, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
        steps += 1
    return steps


def notes_style_sampling(world, policy: PolicyNetwork, episodes: int, seed: int = 0) -> tuple[int, float]:
    """Sampling only, exactly as the notes' loop samples: one policy call and one env.step per step."""
    env = TabularEnv(world, max_steps=100)
    generator = torch.Generator().manual_seed(seed)
    steps, start = 0, time.perf_counter()
    with torch_single_thread():
        for episode in range(episodes):
            steps += notes_episode(env, policy, generator, seed if episode == 0 else None)
    return steps, time.perf_counter() - start


def batched_sampling(mdp, table: np.ndarray, episodes: int, repeats: int, seed: int = 0) -> tuple[int, float]:
    rng = np.random.default_rng(seed)
    rollout_batch(mdp, table, 64, seed=rng, horizon=100)  # warm-up
    steps, start = 0, time.perf_counter()
    for _ in range(repeats):
        steps += int(rollout_batch(mdp, table, episodes, seed=rng, horizon=100).mask.sum())
    return steps, time.perf_counter() - start


def gymnasium_comparison(episodes: int, repeats: int) -> dict | None:
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        return None
    from reinforce_edu.gym_training import gymnasium_world, make_vector_env, rollout_gymnasium_vector

    world = gymnasium_world("FrozenLake-v1")
    table = np.full((16, 4), 0.25)
    envs = make_vector_env("FrozenLake-v1", episodes)
    rng = np.random.default_rng(0)
    rollout_gymnasium_vector(envs, table, rng, 100)  # warm-up
    steps, start = 0, time.perf_counter()
    for _ in range(repeats):
        steps += int(rollout_gymnasium_vector(envs, table, rng, 100).mask.sum())
    vector_seconds = time.perf_counter() - start
    envs.close()
    table_steps, table_seconds = batched_sampling(world.mdp, table, episodes, repeats)
    return {"episodes_per_call": episodes, "sync_vector_env_steps_per_second": steps / vector_seconds,
            "rollout_batch_steps_per_second": table_steps / table_seconds,
            "ratio": (table_steps / table_seconds) / (steps / vector_seconds)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer seeds and smaller batches")
    parser.add_argument("--notes-budget", type=float, default=120.0,
                        help="seconds the notes' loop may train (default 120)")
    parser.add_argument("--seeds", type=int, default=5, help="seeds of the batched trainer (default 5)")
    parser.add_argument("--json", metavar="PATH", help="write the numbers to this file")
    args = parser.parse_args(argv)
    seeds = 2 if args.quick else args.seeds
    world = figure1_world()
    mdp = world.to_mdp()
    report: dict = {"machine": machine()}
    print("machine:", ", ".join(f"{k} {v}" for k, v in report["machine"].items()))

    # (c) the ceiling: two uniforms per sampled step
    rate = uniform_rate(0.5 if args.quick else 1.0)
    ceiling = rate / 2
    report["uniforms_per_second"] = rate
    print(f"\n(c) numpy draws {rate / 1e6:.0f} M uniforms/s -> ceiling {ceiling / 1e6:.0f} M sampled steps/s "
          "(2 per step)")

    # (a) sampled steps per second, on the notes' initial policy
    policy = PolicyNetwork(world, seed=0)
    table = policy.table()
    notes_style_sampling(world, policy, 5)  # warm-up
    notes_steps, notes_seconds = notes_style_sampling(world, policy, 100 if args.quick else 300)
    batch_episodes = 1024 if args.quick else 4096
    batched_steps, batched_seconds = batched_sampling(mdp, table, batch_episodes, 3 if args.quick else 10)
    notes_rate, batched_rate = notes_steps / notes_seconds, batched_steps / batched_seconds
    print("\n(a) sampled environment steps per second (Figure 1 world, the network's initial policy)")
    print(f"    notes' loop, sampling only:      {notes_rate:>12,.0f} steps/s")

    # (b) time and episodes to within 1% of the optimum
    train_notes_loop("figure1", num_episodes=3, evaluate_every=1)  # warm-up (imports, first graph)
    notes = train_notes_loop("figure1", num_episodes=10_000, seed=0, stop_within=0.01, evaluate_every=50,
                             time_limit=args.notes_budget, progress=False)
    notes_training_rate = notes.history.steps[-1] / notes.seconds if len(notes.history) else float("nan")
    print(f"    notes' loop, whole training run:  {notes_training_rate:>12,.0f} steps/s")
    print(f"    batched rollout ({batch_episodes} episodes):  {batched_rate:>12,.0f} steps/s   "
          f"= {batched_rate / notes_rate:,.0f}x the notes' sampling, "
          f"{batched_rate / notes_training_rate:,.0f}x its training run")
    print(f"    batched rollout / ceiling:        {100 * batched_rate / ceiling:.1f}% of {ceiling:,.0f} steps/s")
    report["steps_per_second"] = {"notes_sampling": notes_rate, "notes_training": notes_training_rate,
                                  "batched_rollout": batched_rate, "ratio_vs_notes_sampling": batched_rate / notes_rate,
                                  "ratio_vs_notes_training": batched_rate / notes_training_rate,
                                  "fraction_of_ceiling": batched_rate / ceiling}

    train("figure1", TrainerConfig(num_updates=3))  # warm-up
    batched_runs = []
    for seed in range(seeds):
        result = train("figure1", TrainerConfig(seed=seed, num_updates=2000, stop_within=0.01, progress=False))
        batched_runs.append((seed, result.episodes_to_within(0.01), result.seconds_to_within(0.01),
                             result.final_return))
    notes_episodes, notes_time = notes.episodes_to_within(0.01), notes.seconds_to_within(0.01)
    print("\n(b) episodes and wall time until the exact J is within 1% of J* = 2 (Figure 1 world)")
    if notes_episodes is None:
        print(f"    notes' loop, seed 0: not within 1% after {len(notes.history)} episodes / {notes.seconds:.1f} s "
              f"(budget {args.notes_budget:g} s; J = {notes.final_return:.4f})")
    else:
        print(f"    notes' loop, seed 0:          {notes_episodes:>6} episodes  {notes_time:7.2f} s   "
              f"(J = {notes.final_return:.4f})")
    for seed, episodes, seconds, final in batched_runs:
        print(f"    batched trainer, seed {seed}:      {episodes:>6} episodes  {seconds:7.2f} s   (J = {final:.4f})")
    median_time = statistics.median(s for _, _, s, _ in batched_runs)
    median_episodes = statistics.median(e for _, e, _, _ in batched_runs)
    print(f"    batched median: {median_episodes:g} episodes, {median_time:.2f} s "
          f"(target < 2 s: {'met' if median_time < 2 else 'NOT met'})")
    if notes_time is not None:
        print(f"    ratio notes / batched: {notes_time / median_time:.0f}x the wall time, "
              f"{notes_episodes / median_episodes:.1f}x the episodes")
    report["to_one_percent"] = {
        "notes": {"episodes": notes_episodes, "seconds": notes_time, "final_return": notes.final_return,
                  "budget_seconds": args.notes_budget},
        "batched": [{"seed": s, "episodes": e, "seconds": t, "final_return": f} for s, e, t, f in batched_runs],
    }

    # (d) gymnasium
    gym = gymnasium_comparison(64 if args.quick else 256, 3 if args.quick else 10)
    if gym is None:
        print("\n(d) gymnasium is not installed: no SyncVectorEnv comparison")
    else:
        print(f"\n(d) FrozenLake-v1, {gym['episodes_per_call']} episodes per call, uniform random policy")
        print(f"    gymnasium SyncVectorEnv:          {gym['sync_vector_env_steps_per_second']:>12,.0f} steps/s")
        print(f"    rollout_batch on the table of P:  {gym['rollout_batch_steps_per_second']:>12,.0f} steps/s   "
              f"= {gym['ratio']:,.0f}x")
    report["gymnasium"] = gym
    print(f"\nload average at the end: {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(report, handle, indent=2, default=float)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
