"""Execute the book's notebooks in parallel before Sphinx reads them, into MyST-NB's own execution cache.

MyST-NB (``execute_notebooks: cache``) executes a page when Sphinx reads it, one page after the other, each in a
kernel of its own.  On a cold build that is most of the build's time, and one core of two waits.  This
extension runs first (``builder-inited``): it reads every notebook page the way MyST-NB does
(:func:`myst_nb.core.read.read_myst_markdown_notebook`), leaves out the pages whose code the cache already
holds, executes the others in ``jobs`` processes at once (longest first: the pages the setting
``parallel_execute_first`` names, in its order, then by the time the cache recorded for an earlier version of a
page, then by the length of its code), and stores each executed notebook in the
jupyter-cache exactly as MyST-NB does.  When Sphinx then reads a page, MyST-NB finds it in the cache and
executes nothing.

Nothing about a page changes: the same code runs in the same kind of kernel, in the page's folder, with the same
timeout, and MyST-NB merges the outputs from the cache as it always does; only the pieces in which the kernel
happened to send one stream are joined (:func:`join_streams`), so that a busy machine's build shows the same page.
A page that fails here is not cached, so MyST-NB executes it again when it reads it and reports the error itself
(the build fails as before).

The kernels' OpenMP threads wait for work asleep, not spinning (``OMP_WAIT_POLICY=PASSIVE`` in the environment the
kernels inherit, unless it is set already: :data:`KERNEL_ENVIRONMENT`).  Two pages run at once on two cores, and
each kernel's torch keeps its two threads (their number decides how some float sums are split, so it stays); a
spinning thread then takes the core the other page needs, and on this machine a TRL training step of chapter 16
ran ten times slower for it.  How a thread waits changes no number: the same threads split the same work.

The numba kernels of ``rollout_batch`` are compiled once, here, before the pages run (numba's ``cache=True``
keeps them in ``reinforce_edu/__pycache__``), so that two pages do not compile them at the same time.

``jobs``: the environment variable ``REINFORCE_EDU_BOOK_JOBS`` (``1`` turns the extension off), else the number
of cores.
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from sphinx.application import Sphinx
from sphinx.util import logging

LOGGER = logging.getLogger(__name__)

#: Set for the kernels (and the processes they start) when a variable is not set already; see the module's text.
KERNEL_ENVIRONMENT = {"OMP_WAIT_POLICY": "PASSIVE"}

#: Compiles (or loads from numba's cache) the step loop of rollout_batch, in a process of its own.
_WARM_NUMBA = (
    "import numpy as np\n"
    "from reinforce_edu import figure1_world, rollout_batch, uniform_policy\n"
    "world = figure1_world()\n"
    "rollout_batch(world, uniform_policy(world), 2, seed=0)\n"
)


def _jobs() -> int:
    value = os.environ.get("REINFORCE_EDU_BOOK_JOBS")
    if value is not None:
        jobs = int(value)
        if jobs < 1:
            raise ValueError(f"REINFORCE_EDU_BOOK_JOBS must be a positive integer, got {value!r}")
        return jobs
    return os.cpu_count() or 1


def join_streams(notebook) -> int:
    """Make consecutive pieces of one stream (stdout, or stderr) of a cell one output; the number of pieces joined.

    The kernel sends what a cell prints in pieces whenever its output thread flushes: ``print("E[X] =", x)``
    writes ``"E[X] ="`` before it converts ``x``, and when that conversion is slow (SymPy's printer, the first
    time, on a busy machine) the page shows two output boxes where a quiet build shows one.  Joining the pieces
    (plain concatenation: nothing is added or removed) makes the page the same however the kernel cut the text.
    MyST-NB's ``nb_merge_streams`` would not do: it strips each piece and adds a newline, and moves text printed
    after a figure up before it."""
    joined = 0
    for cell in notebook.get("cells", []):
        outputs = []
        for output in cell.get("outputs", []):
            previous = outputs[-1] if outputs else None
            if (previous is not None and output.get("output_type") == "stream" == previous.get("output_type")
                    and output.get("name") == previous.get("name")):
                previous["text"] = "".join(previous["text"]) + "".join(output["text"])
                joined += 1
            else:
                outputs.append(output)
        if "outputs" in cell:
            cell["outputs"] = outputs
    return joined


def _execute(notebook, cwd: str, timeout, allow_errors: bool):
    """Run one notebook (in a worker process); return it executed (its streams joined: :func:`join_streams`),
    its time, and the error text or None."""
    from jupyter_cache.executors.utils import single_nb_execution

    result = single_nb_execution(notebook, cwd=cwd, timeout=timeout, allow_errors=allow_errors, meta_override=True)
    error = None if result.err is None else f"{type(result.err).__name__}: {result.exc_string}"
    join_streams(notebook)
    return notebook, result.time, error


def _notebook_pages(app: Sphinx):
    """``(path, text)`` of every page that MyST-NB reads as a notebook (a MyST Markdown file with a kernel)."""
    from myst_nb.core.read import is_myst_markdown_notebook

    source = Path(app.srcdir)
    for path in sorted(source.rglob("*.md")):
        parts = path.relative_to(source).parts
        if any(part == "_build" or part.startswith(".") for part in parts):
            continue
        text = path.read_text(encoding="utf8")
        if is_myst_markdown_notebook(text):
            yield path, text


def _expected_cost(cache, uri: str, notebook, first: list[str], name: str) -> tuple[float, float, int]:
    """How long a page is expected to run, for the order (longest first): its place in ``first`` (the
    ``parallel_execute_first`` setting: the pages measured slowest), the time the cache recorded for an earlier
    version of it, then the length of its code."""
    rank = len(first) - first.index(name) if name in first else 0
    seconds = [record.data.get("execution_seconds") or 0.0 for record in cache.list_cache_records()
               if record.uri == uri]
    code = sum(len(cell.source) for cell in notebook.cells if cell.cell_type == "code")
    return rank, max(seconds, default=0.0), code


def kernel_environment() -> None:
    """Put :data:`KERNEL_ENVIRONMENT` into this process's environment (a variable already set is kept), for every
    kernel started after it: the ones this extension starts, and the ones MyST-NB starts when it reads a page."""
    for name, value in KERNEL_ENVIRONMENT.items():
        os.environ.setdefault(name, value)


def execute_in_parallel(app: Sphinx) -> None:
    config = app.env.mystnb_config
    kernel_environment()
    jobs = _jobs()
    if config.execution_mode != "cache" or config.execution_in_temp or jobs < 2 or app.builder.format != "html":
        return
    from jupyter_cache import get_cache
    from jupyter_cache.base import CacheBundleIn
    from myst_nb.core.read import read_myst_markdown_notebook

    cache = get_cache(config.execution_cache_path)
    pending = []
    for path, text in _notebook_pages(app):
        notebook = read_myst_markdown_notebook(text, config=app.env.myst_config, add_source_map=True, path=str(path))
        try:
            cached = cache.match_cache_notebook(notebook)
        except KeyError:
            cached = None
        if cached is None:
            pending.append((path, notebook))
    if not pending:
        return
    first = list(app.config.parallel_execute_first)
    source = Path(app.srcdir)
    pending.sort(key=lambda job: _expected_cost(cache, str(job[0]), job[1], first,
                                                job[0].relative_to(source).with_suffix("").as_posix()),
                 reverse=True)
    LOGGER.info(f"parallel execution: {len(pending)} notebooks in {jobs} processes")
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        # numba's step loop, compiled once (then loaded from its cache by every page), beside the longest page
        warm = pool.submit(subprocess.run, [sys.executable, "-c", _WARM_NUMBA], capture_output=True)
        futures = [(path, pool.submit(_execute, notebook, str(path.parent), config.execution_timeout,
                                      config.execution_allow_errors)) for path, notebook in pending]
        warm.result()
        for path, future in futures:
            executed, seconds, error = future.result()
            name = path.relative_to(app.srcdir)
            if error is not None:  # MyST-NB runs it again when it reads the page, and reports the error
                LOGGER.info(f"parallel execution: {name} failed ({error.splitlines()[0]}); it runs again on read")
                continue
            stage = cache.add_nb_to_project(str(path), read_data={"type": "plugin", "name": "myst_nb_md"})
            cache.cache_notebook_bundle(CacheBundleIn(executed, stage.uri, data={"execution_seconds": seconds}),
                                        check_validity=False, overwrite=True)
            LOGGER.info(f"parallel execution: {name} in {seconds:.1f} s")
    LOGGER.info(f"parallel execution: done in {time.perf_counter() - start:.1f} s")


def setup(app: Sphinx) -> dict:
    # After MyST-NB's own builder-inited handler, which sets env.mystnb_config and the cache path.
    app.add_config_value("parallel_execute_first", [], "env")  # docnames to start first (the slowest pages)
    app.connect("builder-inited", execute_in_parallel, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
