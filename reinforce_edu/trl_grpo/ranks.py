"""Which process this is, and its share: the launcher's world as the TRL code of this package sees it.

A launcher (torchrun, ``accelerate launch --multi_gpu``, MPI) tells each process the world size and its rank in
environment variables; :func:`launched_world_size` and :func:`process_rank` read them (1 and 0 without a launcher).
:func:`per_device_batch_size` is one process's share of a global batch, as TRL counts it
(``per_device_train_batch_size``).  :func:`shared_temporary_directory` and :func:`barrier` let the ranks share a
saved model.  :mod:`~reinforce_edu.trl_grpo.distributed` builds the multi-process runs on these.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile

import torch

from ..validation import check_positive_int

#: Variables through which launchers give a process the world size (accelerate reads the same list).
WORLD_SIZE_VARIABLES = ("WORLD_SIZE", "PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MV2_COMM_WORLD_SIZE")


def launched_world_size() -> int:
    """The number of processes the launcher started (1 without a launcher), read from the environment.

    Raises :class:`RuntimeError` for ``accelerate launch --cpu --num_processes N`` (N > 1), which starts one process
    (it sets ``ACCELERATE_USE_CPU`` and a ``MASTER_ADDR`` but no world size): training would silently run on one.
    """
    for name in WORLD_SIZE_VARIABLES:
        if os.environ.get(name):
            return check_positive_int(int(os.environ[name]), name)
    if os.environ.get("ACCELERATE_USE_CPU", "").lower() == "true" and os.environ.get("MASTER_ADDR"):
        raise RuntimeError(
            "this process was started by `accelerate launch --cpu` with --num_processes > 1, which starts ONE process "
            "(accelerate's CPU launcher needs MPI, --mpirun_hostfile, for several). Start N CPU processes with "
            "`torchrun --standalone --nproc_per_node N ...` or `accelerate launch --multi_gpu --num_processes N ...`")
    return 1


def process_rank() -> int:
    """This process's rank (0 without a launcher)."""
    return int(os.environ.get("RANK", os.environ.get("PMI_RANK", os.environ.get("OMPI_COMM_WORLD_RANK", "0"))))


def per_device_batch_size(global_batch: int, num_processes: int, steps_per_generation: int = 1) -> int:
    """TRL's ``per_device_train_batch_size`` for one generation batch of ``global_batch`` answers: B / (D S)."""
    global_batch = check_positive_int(global_batch, "global_batch")
    num_processes = check_positive_int(num_processes, "num_processes")
    steps_per_generation = check_positive_int(steps_per_generation, "steps_per_generation")
    if global_batch % (num_processes * steps_per_generation):
        raise ValueError(
            f"the global batch must split evenly over the processes and the steps per generation: global batch "
            f"{global_batch} (group_size x prompts_per_step) is not divisible by num_processes ({num_processes}) x "
            f"steps_per_generation ({steps_per_generation}) = {num_processes * steps_per_generation}")
    return global_batch // (num_processes * steps_per_generation)


@contextlib.contextmanager
def shared_temporary_directory():
    """A temporary directory that every rank sees under the same name (rank 0 makes and removes it).

    transformers' ``save_pretrained`` writes only on rank 0 once torch.distributed runs, so a model saved for the
    other ranks to load (TRL's KL reference) must go to a directory they share.  On one process it is an ordinary
    :class:`tempfile.TemporaryDirectory`.
    """
    if not torch.distributed.is_initialized():
        with tempfile.TemporaryDirectory() as directory:
            yield directory
        return
    made = [tempfile.mkdtemp(prefix="reinforce_edu_") if torch.distributed.get_rank() == 0 else None]
    torch.distributed.broadcast_object_list(made, src=0)
    try:
        yield made[0]
    finally:
        torch.distributed.barrier()  # every rank is done with it
        if torch.distributed.get_rank() == 0:
            shutil.rmtree(made[0], ignore_errors=True)


def barrier() -> None:
    """Wait for every rank (nothing to do on one process)."""
    if torch.distributed.is_initialized():
        torch.distributed.barrier()
