"""Shared test configuration: Hypothesis profiles.

Two profiles are registered:

``ci`` (the default, and what CI uses)
    ``derandomize=True`` -- every run draws the same examples, so a run is
    reproducible and never flaky; ``max_examples=30`` (individual tests may
    ask for fewer when one example is expensive); ``deadline=None`` (two
    shared CI cores make per-example timing meaningless -- the pytest timeout
    bounds the run instead); ``print_blob=True`` (a failure prints the blob to
    reproduce it with ``@reproduce_failure``); no example database.
``thorough``
    Not derandomized, ``max_examples=1000``: a long random search for a
    developer's machine.  The statistical tests budget their false-failure
    probability for up to 1000 examples per test (see
    ``tests/properties.py``), so even this profile fails a correct
    implementation with probability below 1e-6 per test.

Select a profile with the environment variable
``REINFORCE_EDU_HYPOTHESIS_PROFILE`` (or ``HYPOTHESIS_PROFILE``), for example
``REINFORCE_EDU_HYPOTHESIS_PROFILE=thorough pytest tests/test_properties.py``.
Without either, ``ci`` is loaded, whether or not ``CI=true`` is set.

The tests directory is put on ``sys.path`` so that test modules can import
the shared helpers (``helpers``, ``properties``, ``broken_implementations``; the Hypothesis strategies are
the public module :mod:`reinforce_edu.strategies`)
whichever pytest import mode is used.

Tests that need an extra
------------------------
Every test is marked with the extras of ``pyproject.toml`` it needs (``torch``, ``plot``, ``symbolic``,
``grading``, ``gym``, ``llm``: :mod:`reinforce_edu.extras`), read from the imports of its file, followed through
the test helpers and the package's own modules (:func:`extras_needed`).  So ``pytest -m "not llm"`` leaves out
the language-model tests, and a contributor who installed only some extras (``pip install -e ".[torch]"
pytest``) still runs every test whose extras are there: the files that need a missing one are not collected,
and the run says which, with the pip command.  Under ``CI=true`` nothing is left out: a missing extra is an
error (CI installs the ``test`` extra, which has them all).

The order of a run
------------------
Under pytest-xdist (``-n auto --dist loadscope`` in ``pyproject.toml``; ``auto`` is one worker more than the cores,
:func:`pytest_xdist_auto_num_workers`) each module runs whole on one worker, and the workers take the longest modules
first (:data:`SLOWEST_FIRST`), so that they finish close together; a serial run
(``-n 0``) keeps the files' order.  OpenMP threads wait asleep (``OMP_WAIT_POLICY=PASSIVE`` unless it is set), so a
waiting torch thread does not take the other worker's core.
"""

from __future__ import annotations

import ast
import functools
import importlib.util
import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))

# OpenMP threads (torch's intra-op pool, and the torchrun ranks and grading children, which inherit the variable)
# wait asleep instead of spinning: with two xdist workers on two cores a spinning torch thread takes the other
# worker's core (test_sequence_training.py: 17.3 s of CPU with the default wait, 9.9 s with PASSIVE, run side by
# side, load 9-13).  How a thread waits changes no number.  Set before anything imports torch (OpenMP reads it
# once, when it starts; pytest imports this file first, in the controller and in every worker); a value set by hand
# is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from reinforce_edu.extras import EXTRA_OF_MODULE, install_command  # noqa: E402 (after the path is set)

#: Extras a test is marked with (``fast``: the tests of numba's compiled engine; without numba the package runs
#: its numpy engine, which the other tests exercise).
TEST_EXTRAS = ("torch", "plot", "symbolic", "grading", "fast", "gym", "llm", "book")
#: The extra of each optional module a test imports: the package's (reinforce_edu/extras.py), and the book's tools
#: that the tests of the book's extensions import.
EXTRA_OF = {**EXTRA_OF_MODULE, "yaml": "book", "sphinx": "book", "docutils": "book", "nbformat": "book",
            "myst_parser": "book", "myst_nb": "book"}


@functools.lru_cache(maxsize=None)  # asked for the same names again and again: once per file that imports them
def _source_of(module: str) -> Path | None:
    """The file of a package module (``reinforce_edu.x``) or a test helper (``helpers``), else ``None``."""
    parts = module.split(".")
    if parts[0] == "reinforce_edu":
        base = ROOT.joinpath(*parts)
    elif len(parts) == 1 and (TESTS / f"{module}.py").exists():
        base = TESTS / module
    else:
        return None
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.exists():
            return candidate
    return None


@functools.lru_cache(maxsize=None)
def _top_level_imports(path: Path) -> tuple[str, ...]:
    """The modules a file imports at its top (under a top-level ``try`` or ``if`` too), as absolute names."""
    tree = ast.parse(path.read_text())
    package = _package_of(path)
    nodes = list(tree.body)
    for node in tree.body:
        if isinstance(node, (ast.If, ast.Try)):
            nodes.extend(ast.walk(node))
    found = []
    for node in nodes:
        if isinstance(node, ast.Import):
            found.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            found.append(stem)
            found.extend(f"{stem}.{alias.name}" for alias in node.names)  # a submodule imported by name
    return tuple(found)


def _package_of(path: Path) -> str:
    """The package a file's relative imports start from (``reinforce_edu.grading`` for its modules)."""
    try:
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
    except ValueError:
        return ""
    return ".".join(parts if parts[-1] == "__init__" and parts.pop() is not None else parts[:-1])


@functools.lru_cache(maxsize=None)
def extras_needed(path: Path) -> frozenset[str]:
    """The extras a file needs: those of the optional modules that it, or a package module or test helper it
    imports (at the top, transitively), imports at the top."""
    needed, seen, todo = set(), set(), [path]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        seen.add(current)
        for module in _top_level_imports(current):
            extra = EXTRA_OF.get(module.split(".")[0])
            if extra in TEST_EXTRAS:
                needed.add(extra)
            source = _source_of(module)
            if source is not None:
                todo.append(source)
                if source.name == "__init__.py" and "." in module:  # a package's modules import it first
                    todo.append(source)
            for parent in _parents(module):
                todo.append(parent)
    return frozenset(needed)


@functools.lru_cache(maxsize=None)
def _parents(module: str) -> tuple[Path, ...]:
    """The ``__init__.py`` files Python runs before ``module`` (``reinforce_edu.grading`` for ``...grading.x``)."""
    parts = module.split(".")
    found = []
    for i in range(1, len(parts)):
        source = _source_of(".".join(parts[:i]))
        if source is not None and source.name == "__init__.py":
            found.append(source)
    return tuple(found)


@functools.lru_cache(maxsize=None)
def _installed(extra: str) -> bool:
    return all(importlib.util.find_spec(module) is not None for module, wanted in EXTRA_OF.items() if wanted == extra)


def _missing(path: Path) -> list[str]:
    return sorted(extra for extra in extras_needed(path) if not _installed(extra))


def _command(extra: str) -> str:
    return install_command(extra) if extra != "book" else "pip install -e '.[book]'"


_LEFT_OUT: dict[str, list[str]] = {}

#: The test modules that take longest, longest first (seconds of one worker in a full run on the quiet machine,
#: 22 Dec 2026; the time a module waits on a sandbox's or a launch's timeout counts).  Under pytest-xdist
#: (``--dist loadscope --no-loadscope-reorder`` in pyproject.toml) a module runs whole on one worker and the workers
#: take the modules in this order, the others after them in file order: the long modules start first and the short
#: ones fill in at the end, so the workers finish close together (longest processing time first).  xdist's own
#: order, by number of tests, started the two-process TRL launches (18 tests, about 60 s) after 600 of the 1,000 s
#: of a loaded run.  An out-of-date order costs time, never a result.
SLOWEST_FIRST = (
    "test_trl_distributed.py",  # 46: two torchrun launches of two ranks, accelerate's launchers, a forked launch
    "test_grading_attacks.py",  # 34: batches as another user; the stopped grader waits out its 15 s timeout
    "test_grading.py",  # 28
    "test_grading_solutions.py",  # 24: every solution, starter and wrong file graded, two at a time
    "test_reinforce.py",  # 20: the notes' loop trained to within 1%
    "test_grading_hostile.py",  # 16: most of it waiting out the timeouts of looping students
    "test_properties.py",  # 12
    "test_grading_official.py",  # 11: bubblewrap sandboxes
    "test_grading_batches.py",  # 11
    "test_grading_mutants.py",  # 10
    "test_symbolic_derivations.py",  # 9
    "test_gradescope.py",  # 9
    "test_book_threads.py",  # 8: two fresh interpreters running torch
    "test_grading_plausible.py",  # 8
    "test_trl_grpo.py",  # 7: TRL's trainer built for every cross-check and training run
    "test_properties_catch_bugs.py",  # 7
    "test_gym_training.py",  # 6
    "test_sampling.py",  # 6
    "test_grading_secret.py",  # 5
)
_UNKNOWN = sorted(name for name in SLOWEST_FIRST if not (TESTS / name).exists())
if _UNKNOWN:
    raise ValueError(f"SLOWEST_FIRST names test modules that do not exist: {_UNKNOWN}")


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist, which a contributor may not have installed
def pytest_xdist_auto_num_workers(config):
    """``-n auto`` (pyproject.toml's addopts): one worker more than the cores this process may use.  The grading and
    launch tests spend much of their time waiting (on a sandbox's timeout, a stopped grader, a launch that must be
    killed: about 70 of the 390 worker-seconds of a full run on 2 cores); meanwhile the extra worker computes.  On
    the 2-core machine a full run took 189-212 s with two workers and 179 s with three (22 Dec 2026)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return cores + 1


def pytest_configure(config):
    for extra in TEST_EXTRAS:
        config.addinivalue_line("markers", f"{extra}: needs the {extra!r} extra ({_command(extra)})")


def pytest_ignore_collect(collection_path, config):
    """Leave out a file whose extras are not installed (never under ``CI=true``, where that is an error)."""
    path = Path(collection_path)
    if path.suffix != ".py" or not path.name.startswith("test_"):
        return None
    missing = _missing(path)
    if not missing:
        return None
    if os.environ.get("CI", "").lower() == "true":
        raise pytest.UsageError(
            f"{path.name} needs the extras {missing}, which are not installed; CI runs every test: "
            f"install the test extra (pip install -e \".[test]\")"
        )
    _LEFT_OUT[path.name] = missing
    return True


def pytest_collection_modifyitems(config, items):
    """Mark every test with the extras its file needs; leave out (outside CI) a test marked by hand with an extra
    that is missing (a test whose code imports it inside a function, which the file's imports do not show)."""
    kept, left_out = [], []
    for item in items:
        for extra in sorted(extras_needed(Path(item.fspath))):
            item.add_marker(getattr(pytest.mark, extra))
        missing = sorted({mark.name for mark in item.iter_markers() if mark.name in TEST_EXTRAS}
                         - {extra for extra in TEST_EXTRAS if _installed(extra)})
        if not missing:
            kept.append(item)
            continue
        if os.environ.get("CI", "").lower() == "true":
            raise pytest.UsageError(f"{item.nodeid} needs the extras {missing}, which are not installed")
        left_out.append(item)
        _LEFT_OUT[item.nodeid] = missing
    if left_out:
        config.hook.pytest_deselected(items=left_out)
        items[:] = kept
    if os.environ.get("PYTEST_XDIST_WORKER"):  # the order the workers report is the order xdist hands modules out
        rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
        items.sort(key=lambda item: rank.get(Path(item.fspath).name, len(rank)))  # stable: a module stays whole


def pytest_report_header(config):
    missing = [extra for extra in TEST_EXTRAS if not _installed(extra)]
    if missing:
        commands = "; ".join(_command(extra) for extra in missing)
        return [f"extras not installed: {missing}: the tests that need them are not collected ({commands})"]
    return None


def pytest_terminal_summary(terminalreporter):
    """Say which test files were left out for a missing extra (read from the files, so that it also holds when
    pytest-xdist's workers did the collecting)."""
    left_out = {path.name: _missing(path) for path in sorted(TESTS.glob("test_*.py")) if _missing(path)}
    left_out.update(_LEFT_OUT)
    if left_out:
        terminalreporter.section("not run: the extras they need are not installed (pip install -e '.[test]')")
        for name, missing in sorted(left_out.items()):
            terminalreporter.line(f"{name}: needs {', '.join(missing)}")


try:
    from hypothesis import HealthCheck, settings
except ModuleNotFoundError:  # the grading extra is not installed: the tests that need Hypothesis are left out
    settings = None

#: Upper bound on the examples a test runs under any registered profile (the statistical budget assumes it).
MAX_EXAMPLES_ANY_PROFILE = 1000

PROFILES = ("ci", "thorough")
_requested = os.environ.get("REINFORCE_EDU_HYPOTHESIS_PROFILE") or os.environ.get("HYPOTHESIS_PROFILE") or "ci"
if _requested not in PROFILES:
    raise ValueError(
        f"unknown Hypothesis profile {_requested!r} (from REINFORCE_EDU_HYPOTHESIS_PROFILE / HYPOTHESIS_PROFILE); "
        f"valid profiles are {PROFILES}"
    )
if settings is not None:
    settings.register_profile(
        "ci",
        derandomize=True,
        max_examples=30,
        deadline=None,
        print_blob=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    settings.register_profile(
        "thorough",
        derandomize=False,
        max_examples=MAX_EXAMPLES_ANY_PROFILE,
        deadline=None,
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    settings.load_profile(_requested)
