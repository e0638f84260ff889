"""GRPO on several processes (reinforce_edu.trl_grpo.distributed): TRL's gradient after DDP's all-reduce against the
stated relation to the one-process gradient, on real processes.

The tests marked ``distributed`` start two CPU processes with torchrun (torch.distributed, gloo backend) and need
nothing else (no GPU, no network); one launch runs the whole comparison (every loss type x scale_rewards x
{split, gradient accumulation, steps_per_generation > 1}) and a short training run.  The others run in this process.
"""

from __future__ import annotations

import os
import socket
import time
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from deferred import Deferred

from reinforce_edu.loss_aggregation import LOSS_TYPES

# torch, TRL and transformers are imported when the first test runs, not when pytest collects this file
# (tests/deferred.py), so the file names its extras itself.
pytestmark = [pytest.mark.torch, pytest.mark.llm]

dist = Deferred("reinforce_edu.trl_grpo.distributed")
ranks = Deferred("reinforce_edu.trl_grpo.ranks")

TWO = 2


@pytest.fixture(scope="module")
def setup():
    return dist.comparison_setup()


@pytest.fixture(scope="module")
def two_processes(setup):
    """One 2-process launch: the training run, then every probe of the comparison."""
    probes, run = dist.probe_on_processes(TWO, train_steps=4, timeout=300)[TWO]
    task, batch, models = setup
    return run, probes, dist.comparison_rows(task, batch, models, probes)


# ------------------------------------------------------------------------------------- on real processes
@pytest.mark.distributed
def test_every_setting_is_measured_on_two_processes(two_processes):
    _, probes, rows = two_processes
    settings = {(r.loss_type, r.scale_rewards, r.scale_out.gradient_accumulation_steps,
                 r.scale_out.steps_per_generation) for r in rows}
    assert settings == {(lt, sr, m, s) for lt in LOSS_TYPES for m, s, scales in dist.PLAN for sr in scales}
    assert {sr for _, _, scales in dist.PLAN for sr in scales} == set(dist.SCALE_REWARDS)
    assert all(r.scale_out.num_processes == TWO for r in rows)
    for p in probes:  # S / G optimizer steps, each of G micro-steps on each rank
        assert len(p.gradients) == p.scale_out.optimizer_steps
        assert len(p.micro_batches) == TWO * p.scale_out.steps_per_generation


@pytest.mark.distributed
def test_the_gradient_after_the_all_reduce_is_the_stated_multiple_of_the_one_process_gradient(two_processes):
    _, _, rows = two_processes
    failures = [r.as_row() for r in rows if not r.error <= dist.TOLERANCE]
    assert not failures, failures
    for r in rows:  # the fitted factors too, and every rank holds the same gradient (DDP averaged it)
        assert r.factor_error <= dist.TOLERANCE, r.as_row()
        assert r.rank_spread == 0.0


@pytest.mark.distributed
def test_the_relations_are_told_apart_from_the_naive_one(two_processes):
    """bnpo on unequal shares, and every loss type with S > G, are far from "the split changes nothing"; grpo,
    dr_grpo and dapo with S = G are equal to the one-process gradient (their naive relation is the stated one)."""
    _, _, rows = two_processes
    for r in rows:
        so = r.scale_out
        if r.loss_type == "bnpo" or so.steps_per_generation > so.gradient_accumulation_steps:
            assert r.naive > 100 * dist.TOLERANCE, r.as_row()
            assert not all(f == 1 for f in r.predicted)
        else:
            assert r.naive <= dist.TOLERANCE and set(r.predicted) == {Fraction(1)}


@pytest.mark.distributed
def test_a_wrong_relation_is_caught(two_processes, setup):
    """The comparison fails where the stated factor is wrong: a bnpo probe read as dapo (n_c replaced by n/N)."""
    task, batch, models = setup
    _, probes, _ = two_processes
    bnpo = next(p for p in probes if p.loss_type == "bnpo" and p.scale_out.steps_per_generation == 1)
    relabelled = dist.Probe("dapo", bnpo.scale_rewards, bnpo.scale_out, bnpo.gradients, bnpo.micro_batches,
                            bnpo.advantages, bnpo.total_tokens, bnpo.rank_spread)
    wrong = dist.compare_probe(task, batch, models, relabelled)
    assert wrong.error > 100 * dist.TOLERANCE and not wrong.holds


@pytest.mark.distributed
def test_trl_gathers_the_rewards_before_the_advantages(two_processes, setup):
    """Each rank's advantages are its slice of the one-process advantages, for every scale_rewards, although with
    two ranks each holds one whole group and with "batch" the std is over both."""
    _, _, rows = two_processes
    assert max(r.advantage_error for r in rows) < 1e-6
    assert all(r.total_tokens == sum(len(c) for c in setup[1].completions) for r in rows)


@pytest.mark.distributed
def test_training_on_two_processes_raises_the_exact_reward(two_processes):
    run = two_processes[0]
    assert run.num_processes == TWO and run.global_batch == 12 and run.per_device == 6
    assert len(run.expected_rewards) == 5 and run.expected_rewards.max() > run.expected_rewards[0]
    assert run.rank_spread == 0.0  # the ranks hold the same model after every step
    assert [len(rows) for rows in run.first_step] == [run.per_device] * TWO
    for rows in run.first_step:  # with groups of 6 and 6 answers a rank, each rank holds one whole group
        assert len({r["prompt"] for r in rows}) == 1
    report = dist.train_report(run)
    assert "per process: 6 answers" in report and "J rose from" in report


# ------------------------------------------------------------------------------------- the launcher
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.distributed
@pytest.mark.parametrize("rank", [0, 1])
def test_a_process_group_that_cannot_start_raises_within_its_timeout(monkeypatch, rank):
    """Rank 0 waits for a rank that never comes; rank 1 knocks at an address nobody listens on: both raise, in
    about the timeout, with the rank, the world size and the address."""
    import torch

    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", str(rank))
    monkeypatch.setenv("LOCAL_RANK", "0")
    monkeypatch.setenv("MASTER_ADDR", "127.0.0.1")
    monkeypatch.setenv("MASTER_PORT", str(_free_port()))
    started = time.monotonic()
    with pytest.raises(RuntimeError, match=f"rank {rank} of 2 could not start the gloo process group at 127.0.0.1"):
        dist.start_process_group(timeout=1)
    assert time.monotonic() - started < 30
    assert not torch.distributed.is_initialized()


#: A rank that says it started and then never finishes (it imports nothing: the launch's CPU goes to torchrun).
NEVER_FINISHING_RANK = """import os, sys, time
sys.stdout.write(f"rank {os.environ['RANK']} started\\n")  # one write: the two ranks share torchrun's stdout
sys.stdout.flush()
time.sleep(3600)
"""


@pytest.mark.distributed
def test_a_launch_that_outlives_its_timeout_is_killed_with_all_its_ranks(monkeypatch, tmp_path):
    """torchrun starts each rank in a session of its own: the launcher, its agent and both ranks must all go.  (Ranks
    that sleep: the killing is the launcher's, whatever the ranks run; torchrun starts them within seconds.)"""
    import psutil

    (tmp_path / "never_finishing_rank.py").write_text(NEVER_FINISHING_RANK)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")])))
    started = time.monotonic()
    with pytest.raises(dist.LaunchError, match=r"did not finish within 10 s and was killed with its \d+ processes") \
            as caught:
        dist.launch([], TWO, timeout=10, module="never_finishing_rank")
    assert time.monotonic() - started < 30
    assert len(caught.value.pids) >= 1 + TWO  # the launcher and its two ranks
    for rank in range(TWO):  # both ranks ran before the kill, so the kill had ranks to kill
        assert f"rank {rank} started" in str(caught.value), str(caught.value)

    def alive(pid):
        try:
            return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False

    for _ in range(100):
        if not any(alive(pid) for pid in caught.value.pids):
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"processes of the killed launch are still running: {caught.value.pids}")


@pytest.mark.distributed
def test_the_forking_launcher_computes_what_torchrun_computes(two_processes):
    """The book's launcher (ranks forked from one process that imported the libraries once) runs the same code:
    the same gradient, bit for bit, as the torchrun launch for a setting of the plan."""
    _, probes, _ = two_processes
    plan = ((2, 2, ("batch",)),)
    forked, run = dist.probe_on_processes([TWO], plan, loss_types=("bnpo",), fork=True, timeout=300)[TWO]
    assert run is None and len(forked) == 1
    same = next(p for p in probes if p.loss_type == "bnpo" and p.scale_rewards == "batch"
                and p.scale_out == dist.ScaleOut(TWO, 2, 2))
    assert [m.rows for m in forked[0].micro_batches] == [m.rows for m in same.micro_batches]
    for mine, theirs in zip(forked[0].gradients, same.gradients, strict=True):
        np.testing.assert_array_equal(mine, theirs)


@pytest.mark.distributed
def test_which_launch_starts_how_many_processes():
    """accelerate's --cpu launcher starts one process without a world; --multi_gpu (torchrun) starts two, also
    without GPUs.  (A free port of our own: accelerate's default, 29500, is torchrun's default too, and another job
    on the machine may hold it.)"""
    assert dist.processes_started_by(["accelerate.commands.launch", "--cpu", "--num_processes", "2"]) == [
        "process None of None"]
    assert dist.processes_started_by(["accelerate.commands.launch", "--multi_gpu", "--num_processes", "2",
                                      "--main_process_port", str(_free_port())]) == ["process 0 of 2", "process 1 of 2"]


def test_the_readme_the_book_and_ci_give_one_launch_command():
    root = Path(__file__).resolve().parents[1]
    command = ".venv/bin/torchrun --standalone --nproc_per_node 2 -m reinforce_edu.trl_grpo.distributed train"
    for path in ("README.md", "book/chapters/17_distributed.md"):
        assert command in (root / path).read_text().splitlines(), path
    assert f"README_LAUNCH_COMMAND='{command}'" in (root / ".ci" / "run").read_text()


def test_accelerate_launch_cpu_is_refused_not_run_on_one_process(monkeypatch):
    for name in ranks.WORLD_SIZE_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("ACCELERATE_USE_CPU", "True")
    monkeypatch.setenv("MASTER_ADDR", "127.0.0.1")
    with pytest.raises(RuntimeError, match=r"accelerate launch --cpu.*torchrun --standalone --nproc_per_node N"):
        dist.launched_world_size()
    monkeypatch.delenv("MASTER_ADDR")
    assert dist.launched_world_size() == 1
    monkeypatch.setenv("WORLD_SIZE", "3")
    assert dist.launched_world_size() == 3


# ------------------------------------------------------------------------------------- the layout and the factors
def test_each_process_gets_its_share_of_one_global_batch():
    assert dist.per_device_batch_size(12, 2) == 6
    assert dist.per_device_batch_size(12, 3) == 4
    assert dist.per_device_batch_size(12, 3, 2) == 2
    with pytest.raises(ValueError, match=r"global batch 16 .* not divisible by num_processes \(3\)"):
        dist.per_device_batch_size(16, 3)
    with pytest.raises(ValueError, match="steps_per_generation"):
        dist.ScaleOut(1, 2, 3)
    assert dist.ScaleOut(2, 1, 2).optimizer_steps == 2 and dist.ScaleOut(2, 2).steps_per_generation == 2


def test_the_layout_is_consecutive_slices_and_a_group_may_straddle_ranks(setup):
    task, batch, _ = setup
    assert [dist.rank_rows(12, dist.ScaleOut(3), r) for r in range(3)] == [[0, 1, 2, 3], [4, 5, 6, 7],
                                                                             [8, 9, 10, 11]]
    lines = dist.layout_lines(task, batch, dist.ScaleOut(3))
    assert "group 0 (1+1=) answers 5-6 of 6; group 1 (5+7=) answers 1-2 of 6" in lines[1]
    with pytest.raises(ValueError, match="rank must be in 0..2"):
        dist.rank_rows(12, dist.ScaleOut(3), 3)
    for n in (2, 3):  # the comparison's batch gives every rank a different number of tokens
        tokens = [sum(len(batch.completions[i]) for i in dist.rank_rows(12, dist.ScaleOut(n), r)) for r in range(n)]
        assert len(set(tokens)) == n


def test_the_stated_factors():
    assert dist.factor("bnpo", dist.ScaleOut(2), 33, 17) == Fraction(33, 34)
    assert dist.factor("bnpo", dist.ScaleOut(1, 1, 2), 33, 15) == Fraction(11, 5)
    for loss_type in ("grpo", "dr_grpo", "dapo"):
        assert dist.factor(loss_type, dist.ScaleOut(3, 2), 33, 5) == 1
        assert dist.factor(loss_type, dist.ScaleOut(3, 1, 2), 33, 5) == 2
    with pytest.raises(ValueError, match="loss_type"):
        dist.factor("sapo", dist.ScaleOut(2), 33, 17)


def test_one_process_parts_add_up_to_the_one_process_gradient(setup):
    """g_1|c over a partition of the rows sums to g_1 (the library's whole-batch gradient), for every loss type."""
    task, batch, models = setup
    from reinforce_edu.trl_grpo import make_tokenizer

    tokenizer = make_tokenizer(task)
    for loss_type in LOSS_TYPES:
        whole = dist.one_process_part(models, tokenizer, task, batch, loss_type, "group", 0.04, range(12))
        parts = [dist.one_process_part(models, tokenizer, task, batch, loss_type, "group", 0.04, rows)
                 for rows in ([0, 5, 7], [1, 2, 3, 4], [6, 8, 9, 10, 11])]
        np.testing.assert_allclose(sum(parts), whole, rtol=0, atol=1e-12 * np.abs(whole).max())


def test_one_process_probe_is_the_library_gradient(setup):
    """Without a launcher the probe is TRL's one-process run: factor 1, the library's g_1 to float32 rounding."""
    task, batch, models = setup
    probe = dist.probe(task, batch, models, "bnpo", "batch", dist.ScaleOut(1))
    row = dist.compare_probe(task, batch, models, probe)
    assert row.predicted == (Fraction(1),) and row.holds and row.naive == row.error
