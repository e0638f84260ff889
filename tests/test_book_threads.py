"""The book's kernels run with OMP_WAIT_POLICY=PASSIVE (book/_ext/parallel_execute.py): how torch's threads wait
for work changes no number, and the computations checked are ones whose bits do depend on the number of threads."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch  # noqa: F401  (the tests run torch, in subprocesses: the torch marker)

#: For each number of threads in THREADS: float32 sums and products large enough that torch splits them over the
#: threads (a different number of threads changes their last bits), and a float32 Adam step of a small network, as
#: TRL's runs do.  One line of hex floats per number of threads.
_SUMS_ON_EACH_NUMBER_OF_THREADS = """
import torch
for threads in THREADS:
    torch.set_num_threads(threads)
    torch.manual_seed(0)  # the layers' initial weights
    g = torch.Generator().manual_seed(0)
    x = torch.randn(1_000_003, generator=g)
    a, b = torch.randn(300, 500, generator=g), torch.randn(500, 200, generator=g)
    net = torch.nn.Sequential(torch.nn.Linear(64, 128), torch.nn.Tanh(), torch.nn.Linear(128, 8))
    optimizer = torch.optim.Adam(net.parameters(), lr=0.01)
    data = torch.randn(2048, 64, generator=g)
    for _ in range(3):
        optimizer.zero_grad()
        net(data).logsumexp(dim=1).sum().backward()
        optimizer.step()
    values = [x.sum(), (x * x).sum(), x.cumsum(0)[-1], (a @ b).sum(), torch.softmax(a, dim=1).sum(),
              *(p.detach().sum() for p in net.parameters())]
    print(" ".join(v.item().hex() for v in values))
"""


def _run(wait_policy: str | None, threads: tuple[int, ...]) -> list[list[str]]:
    """The numbers on each number of threads, in one fresh interpreter (OpenMP reads its wait policy once, when it
    starts, so each policy needs its own process; the number of threads can change inside one)."""
    environment = {k: v for k, v in os.environ.items() if not k.startswith(("OMP_", "MKL_", "GOMP_"))}
    if wait_policy is not None:
        environment["OMP_WAIT_POLICY"] = wait_policy
    code = _SUMS_ON_EACH_NUMBER_OF_THREADS.replace("THREADS", repr(threads))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env=environment, check=True)
    lines = [line.split() for line in done.stdout.splitlines()]
    assert len(lines) == len(threads) and all(len(line) == 9 for line in lines), done.stdout
    return lines


@pytest.fixture(scope="module")
def default_wait():
    """Two threads that wait for work the default way."""
    (two_threads,) = _run(None, (2,))
    return two_threads


@pytest.fixture(scope="module")
def passive_wait():
    """Two threads, then one, that wait asleep (what the build sets)."""
    two_threads, one_thread = _run("PASSIVE", (2, 1))
    return {2: two_threads, 1: one_thread}


def test_how_the_threads_wait_changes_no_number(default_wait, passive_wait):
    # the build sets OMP_WAIT_POLICY=PASSIVE for the kernels: the same two threads split the same work, bit for bit
    assert passive_wait[2] == default_wait


def test_the_numbers_compared_would_show_a_change_in_the_number_of_threads(default_wait, passive_wait):
    # the check above can fail: one thread instead of two changes the last bits of some of these numbers
    assert passive_wait[1] != default_wait
