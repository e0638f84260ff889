"""Benchmark: the batched rollout against numpy's RNG ceiling and the notes' loop, side by side, in one run.

For each world -- the Figure 1 world (16 states) and a 50x50 slippery grid (``open_grid_world(50)``,
2,500 states, held sparse) -- and the same policy (the notes' ``PolicyNetwork`` at its initial weights,
``seed=0``, read as a table), horizon 100 (the notes' ``max_steps``), it measures sampled steps per
second (steps that happened: ``batch.mask.sum()``, never the padding):

* the RNG ceiling: numpy's default generator drawing uniforms, halved (a sampled step needs two: the
  action and the next state), i.e. the rate of a rollout whose steps cost only their uniforms;
* ``rollout_batch`` at ``--episodes`` episodes per call (default 4096, the batch of the issue's
  measurement, and 16384);
* the notes' loop, sampling only: one network call, one ``torch.multinomial`` and one environment step
  per step, one episode at a time (as ``benchmarks/bench_reinforce.py`` part (a) measures it);
* the reference loop ``sample_trajectory``, one episode per call, on the same table;
* the padded output alone: allocating and writing the four ``(N, T)`` arrays a batch returns, the floor
  under any sampler that returns them.

Every rate is the best of ``--repeats`` interleaved timings: after each rollout call the ceiling is
re-measured, drawing the call's ``2 x steps`` uniforms (in calls of at most 2^20) for as long as the
rollout took, so a busy machine slows both sides of a ratio alike.
Targets (issue 13): ``rollout_batch`` >= 10% of the ceiling and >= 1,000x the notes' loop on both worlds.
It prints the load average at the start and at the end.  A script, not a test.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import torch
from bench_reinforce import notes_episode  # the same notes' loop as bench_reinforce.py part (a)

from reinforce_edu.envs import TabularEnv
from reinforce_edu.gridworld import figure1_world, open_grid_world
from reinforce_edu.policy_models import PolicyNetwork
from reinforce_edu.runs import torch_single_thread
from reinforce_edu.sampling import rollout_batch, sample_actions, sample_trajectory

HORIZON = 100
BLOCK = 1 << 20  # uniforms per call when measuring the ceiling


def load_average() -> str:
    if not hasattr(os, "getloadavg"):
        return "n/a"
    return " ".join(f"{x:.2f}" for x in os.getloadavg()) + " (1, 5, 15 min)"


def uniform_rate(rng: np.random.Generator, block: int, seconds: float) -> float:
    """Uniforms per second numpy draws in calls of ``block`` (at most 2^20), sustained for at least ``seconds``.

    The ceiling is measured over as long as the rollout call it is compared with took, so that a busy
    machine's time slicing hits both alike (a short burst would catch an idle moment more often).
    """
    block = max(1, min(block, BLOCK))
    count, start = 0, time.perf_counter()
    while True:
        rng.random(block)
        count += block
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return count / elapsed


class CsrEnv:
    """The notes' environment step on ``mdp.transition_matrix``, for worlds too big for ``TabularEnv``'s dense table.

    Same draws as ``TabularEnv``: one uniform per reset and per step, the inverse-CDF rule of
    ``sample_actions`` on the support of ``P(. | s, a)``.
    """

    def __init__(self, mdp, max_steps: int):
        self.mdp, self.max_steps = mdp, max_steps
        self.matrix, self.transition_rewards = mdp.transition_matrix, mdp.transition_rewards
        self.initial_cdf = np.cumsum(mdp.initial)
        self.rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.state, self.t = int(sample_actions(self.initial_cdf, self.rng.random())), 0
        return self.state, {}

    def step(self, action: int):
        row = self.state * self.mdp.n_actions + int(action)
        first, end = self.matrix.indptr[row: row + 2]
        k = first + int(sample_actions(np.cumsum(self.matrix.data[first:end]), self.rng.random()))
        self.state, self.t = int(self.matrix.indices[k]), self.t + 1
        terminated = bool(self.mdp.terminal[self.state])
        return self.state, float(self.transition_rewards[k]), terminated, self.t >= self.max_steps, {}


def notes_loop_rate(world, mdp, network: PolicyNetwork, seconds: float) -> float:
    """Sampled steps per second of the notes' loop (sampling only), run for about ``seconds``."""
    env = TabularEnv(world, max_steps=HORIZON) if mdp.n_states <= 400 else CsrEnv(mdp, HORIZON)
    generator = torch.Generator().manual_seed(0)
    steps, episode, start = 0, 0, time.perf_counter()
    with torch_single_thread():
        while time.perf_counter() - start < seconds or episode < 3:
            steps += notes_episode(env, network, generator, 0 if episode == 0 else None)
            episode += 1
    return steps / (time.perf_counter() - start)


def reference_loop_rate(mdp, table: np.ndarray, seconds: float) -> float:
    """Sampled steps per second of ``sample_trajectory``, one episode per call."""
    rng = np.random.default_rng(0)
    steps, episodes, start = 0, 0, time.perf_counter()
    while time.perf_counter() - start < seconds or episodes < 3:
        steps += sample_trajectory(mdp, table, rng, horizon=HORIZON).length
        episodes += 1
    return steps / (time.perf_counter() - start)


def output_floor_seconds(n: int, T: int) -> float:
    """Seconds to allocate and write the arrays of a padded batch of ``n`` episodes of ``T`` steps."""
    start = time.perf_counter()
    states = np.empty((n, T + 1), dtype=np.int64)
    states.fill(1)
    actions = np.zeros((n, T), dtype=np.int64)
    actions.fill(1)
    rewards = np.zeros((n, T))
    rewards.fill(1.0)
    mask = np.arange(T) < np.full(n, T)[:, None]
    seconds = time.perf_counter() - start
    del states, actions, rewards, mask
    return seconds


def measure(name: str, world, episodes: list[int], repeats: int, loop_seconds: float) -> dict:
    mdp = world.to_mdp()
    network = PolicyNetwork(world, seed=0)
    table = network.table()
    print(f"\n{name}: {mdp.n_states:,} states, {mdp.n_actions} actions, "
          f"{mdp.transition_matrix.nnz:,} stored transitions; the notes' initial PolicyNetwork; horizon {HORIZON}")
    notes = notes_loop_rate(world, mdp, network, loop_seconds)
    reference = reference_loop_rate(mdp, table, loop_seconds)
    rows = {}
    for n in episodes:
        rng, uniforms = np.random.default_rng(1), np.random.default_rng(2)
        rollout_batch(mdp, table, n, seed=rng, horizon=HORIZON)  # warm-up
        best_rollout = best_ceiling = best_floor = 0.0
        steps = padded = 0
        for _ in range(repeats):
            start = time.perf_counter()
            batch = rollout_batch(mdp, table, n, seed=rng, horizon=HORIZON)
            seconds = time.perf_counter() - start
            steps, padded = int(batch.mask.sum()), batch.mask.size
            del batch
            best_rollout = max(best_rollout, steps / seconds)
            best_ceiling = max(best_ceiling, uniform_rate(uniforms, 2 * steps, seconds) / 2)
            best_floor = max(best_floor, steps / output_floor_seconds(n, padded // n))
        rows[n] = {"rollout": best_rollout, "ceiling": best_ceiling, "output_floor": best_floor,
                   "steps_per_call": steps, "padded_cells_per_step": padded / steps}
    ceiling = max(row["ceiling"] for row in rows.values())
    print(f"  RNG ceiling (2 uniforms per step)          {ceiling / 1e6:10.2f} M steps/s")
    for n, row in rows.items():
        ratio = row["rollout"] / row["ceiling"]
        print(f"  rollout_batch, {n:>6,} episodes per call    {row['rollout'] / 1e6:10.2f} M steps/s   "
              f"{100 * ratio:5.1f}% of the ceiling   {row['rollout'] / notes:8,.0f}x the notes' loop   "
              f"{row['rollout'] / reference:6,.0f}x sample_trajectory   "
              f"({row['steps_per_call']:,} steps per call, {row['padded_cells_per_step']:.1f} padded cells per step)")
        print(f"  padded output alone, {n:>6,} episodes        {row['output_floor'] / 1e6:10.2f} M steps/s   "
              f"{100 * row['output_floor'] / row['ceiling']:5.1f}% of the ceiling")
    print(f"  notes' loop, sampling only                 {notes / 1e6:10.4f} M steps/s")
    print(f"  sample_trajectory loop                     {reference / 1e6:10.4f} M steps/s")
    return {"notes_loop": notes, "sample_trajectory": reference, "rows": rows}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and shorter loops (a smoke run)")
    parser.add_argument("--episodes", type=int, nargs="+", default=[4096, 16384], help="episodes per call")
    parser.add_argument("--repeats", type=int, default=15, help="interleaved timings per row (best kept)")
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else args.repeats
    loop_seconds = 0.5 if args.quick else 3.0
    episodes = [min(n, 1024) for n in args.episodes] if args.quick else args.episodes
    print(f"machine: python {platform.python_version()}, numpy {np.__version__}, torch {torch.__version__}, "
          f"{os.cpu_count()} cpus; load average {load_average()}")
    measure("Figure 1 world", figure1_world(), episodes, repeats, loop_seconds)
    measure("50x50 slippery grid", open_grid_world(50), episodes, repeats, loop_seconds)
    print(f"\nload average at the end: {load_average()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
