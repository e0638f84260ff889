"""The package's layering, checked on its import graph.

The library is built in floors, and an import may only point down (or sideways inside one floor, as long as
no circle forms):

1. the data model and its validation (``validation``, ``mdp``, ``returns``, ``gridworld``, ``sequences``);
2. exact solvers, enumeration and sampling (``policies``, ``trajectories``, ``sampling``, ``values``,
   ``objective``, ...);
3. estimators, losses and trainers (``baselines``, ``loss``, ``runs``, ``trainer``, ``symbolic`` ...);
4. plotting, strategies, grading and the command line.

The book sits on top of all of them.  The graph is read from the source with :mod:`ast` (no import is
executed), so a test here fails the day a module imports upward, a circle appears, or an import is hidden
inside a function without a reason.  ``python tests/test_layering.py`` prints the graph's size.
"""

from __future__ import annotations

import ast
import functools
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "reinforce_edu"

#: The floor of every module (a package's modules share the floor of the package).
LAYERS: dict[str, int] = {
    # 1. data model
    "validation": 0,
    "extras": 0,  # require(module, extra): the optional parts and their pip commands
    "arrays": 0,  # numpy or torch, duck-typed: imports nothing of ours
    "equation_index": 0,  # the book's equations and the docstrings that cite them, read with ast
    "reachability": 1,  # graph searches on an MDP's support, duck-typed on the MDP (mdp re-exports three)
    "mdp": 1,
    "mdp_rules": 1,  # the one validator of an MDP, on its CSR form
    "operators": 1,  # P and P_pi as numpy or torch operators
    "returns": 1,
    "softmax": 1,  # the softmax policy and its score: world-free numpy (policies re-exports them)
    "sequences": 1,
    # 2. exact solvers, enumeration, sampling
    "gridworld": 2,  # GridWorld.walk returns a Trajectory
    "policies": 2,
    "trajectories": 2,
    "sampling": 2,
    "rollout_kernels": 2,  # numba: imported by sampling on the first batch
    "values": 2,
    "objective": 2,
    "envs": 2,
    "gymnasium_grid": 2,
    "worlds": 2,
    "monte_carlo": 2,
    "occupancy": 2,
    "solver_kernel": 2,  # the live-state form the solvers iterate on
    "solvers": 2,
    # 3. estimators, losses, trainers, derivations
    "baselines": 3,
    "loss": 3,
    "records": 3,  # torch-free run records (the plotting reads them; greedy_path is read from policy_models on use)
    "scoring": 2,  # exact scores of a policy table
    "runs": 3,
    "policy_models": 3,
    "trainer": 3,
    "reinforce": 3,
    "gym_training": 3,
    "group_estimators": 3,
    "group_analysis": 3,
    "ppo_clip": 3,
    "loss_aggregation": 3,  # TRL's loss_type normalisations, numpy or torch (duck-typed; imports no torch)
    "gradient_variance": 3,
    "sequence_training": 3,
    "trl_grpo": 3,
    "symbolic": 3,
    # 4. plotting, strategies, grading, command line
    "plotting": 4,
    "strategies": 4,
    "grading": 4,
    "cli": 4,
    "display": 4,
    "__main__": 4,
}

#: Third-party modules that may be imported inside a function (an optional dependency, an extra of pyproject.toml:
#: reinforce_edu/extras.py, or a heavy one that a torch-free or matplotlib-free path must not pay for); each such
#: import carries a comment saying why.
OPTIONAL_IMPORTS = {
    "gymnasium", "torch", "matplotlib", "tqdm", "trl", "transformers", "tokenizers", "datasets", "IPython", "numba",
    "sympy", "hypothesis",
}
#: Standard-library modules that exist on POSIX only (the grader's sandbox imports them where it needs them).
POSIX_ONLY = {"fcntl", "resource", "ctypes"}  # ctypes: prctl, a Linux call

#: Parts of a core dependency that are slow to import and used by few functions (the one linear solve, the
#: reachability search): imported where they are used, so that ``import reinforce_edu`` and the start of every
#: ``reinforce-edu grade`` do not pay for them (checked by ``test_the_deferred_scipy_parts_load_on_first_use``).
DEFERRED_IMPORTS = {"scipy.sparse.linalg", "scipy.linalg.lapack", "scipy.sparse.csgraph"}

#: What ``import reinforce_edu`` must not pull in.
HEAVY_MODULES = ("torch", "matplotlib", "sympy", "hypothesis", "gymnasium", "numba")


def module_name(path: Path) -> str:
    """``reinforce_edu/grading/engine.py`` -> ``grading.engine``; a package's ``__init__`` is the package."""
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


@functools.lru_cache(maxsize=None)
def _modules() -> tuple[tuple[str, Path], ...]:
    return tuple((module_name(path), path) for path in sorted(PACKAGE.rglob("*.py")) if module_name(path))


def modules() -> dict[str, Path]:
    """Every module of the package by name (read once per test session)."""
    return dict(_modules())


def _resolve(current: str, is_package: bool, node: ast.ImportFrom) -> list[str]:
    """The package modules an ``ImportFrom`` node names (relative or absolute)."""
    if node.level == 0:
        if not (node.module or "").startswith("reinforce_edu"):
            return []
        base = node.module.split(".")[1:]
    else:
        here = current.split(".") if current else []
        package = here if is_package else here[:-1]
        base = package[: len(package) - (node.level - 1)] + (node.module.split(".") if node.module else [])
    known = modules()
    targets = []
    for alias in node.names:
        candidate = ".".join(base + [alias.name])
        targets.append(candidate if candidate in known else ".".join(base))
    return [t for t in targets if t != current]


@functools.lru_cache(maxsize=None)
def imports_of(name: str, path: Path) -> list[tuple[str, ast.stmt, bool]]:
    """``(target, node, at_top)`` for every import in a module; ``target`` is a package module or a
    third-party top-level name; ``at_top`` is False for an import inside a function or class body."""
    tree = ast.parse(path.read_text())
    is_package = path.name == "__init__.py"
    top = {id(node) for node in tree.body}
    # an import under a top-level ``if``/``try`` (e.g. TYPE_CHECKING) still counts as a top-level import
    for node in tree.body:
        if isinstance(node, (ast.If, ast.Try)):
            top.update(id(child) for child in ast.walk(node))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            at_top = id(node) in top
            targets = _resolve(name, is_package, node)
            if not targets and node.level == 0:
                targets = [(node.module or "").split(".")[0]]
            found.extend((target, node, at_top) for target in targets)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                target = ".".join(parts[1:]) if parts[0] == "reinforce_edu" else parts[0]
                found.append((target, node, id(node) in top))
    return found


def internal_graph() -> dict[str, set[str]]:
    known = modules()
    graph: dict[str, set[str]] = {name: set() for name in known}
    for name, path in known.items():
        for target, _, _ in imports_of(name, path):
            if target in known and target != name:
                graph[name].add(target)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph[node]):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def layer(name: str) -> int:
    top = name.split(".")[0] if name else ""
    if top not in LAYERS:
        raise KeyError(f"module {name!r} has no floor in LAYERS (tests/test_layering.py): give it one")
    return LAYERS[top]


def summary() -> str:
    graph = internal_graph()
    arrows = sum(len(targets) for targets in graph.values())
    return f"{len(graph)} modules, {arrows} import arrows, {len(circles(graph))} circles"


# --------------------------------------------------------------------------------------------------- tests
def test_every_module_has_a_floor():
    for name in modules():
        if name:
            layer(name)


def test_no_import_circles():
    assert circles(internal_graph()) == []


def test_imports_point_down():
    upward = [
        f"{name} (floor {layer(name)}) imports {target} (floor {layer(target)})"
        for name, targets in internal_graph().items()
        if name
        for target in targets
        if target and layer(target) > layer(name)
    ]
    assert upward == []


def heavy_modules() -> set[str]:
    """Package modules that import an optional dependency at module level, directly or through another module:
    importing one of them inside a function is importing that dependency late."""
    known = modules()
    direct = {
        name
        for name, path in known.items()
        if any(at_top and target.split(".")[0] in OPTIONAL_IMPORTS for target, _, at_top in imports_of(name, path))
    }
    graph = internal_graph()
    heavy = set(direct)
    changed = True
    while changed:
        changed = False
        for name, targets in graph.items():
            if name not in heavy and targets & heavy:
                heavy.add(name)
                changed = True
    return heavy


#: The command line's subcommands that it loads only when they run (``LazyParser``): the grader's own parser is light
#: (no torch, no Hypothesis), but ``reinforce-edu train --help`` has no reason to import the grading package either.
LAZY_SUBCOMMANDS = {("cli", "grading.cli"), ("cli", "grading.gradescope")}

#: Package modules imported where they are used so that ``reinforce-edu grade`` loads only what the exercise being
#: graded needs (no MDP, hence no scipy, for ex02, ex07, ex11-ex15, ex17, ex18): ``train``'s choices in the command
#: line, and the worlds and trajectories the grader builds for the exercises that have them (checked by
#: ``tests/test_grading.py::test_grading_a_torch_free_solution_loads_no_heavy_library_and_one_without_a_world_neither_``
#: ``mdp_nor_scipy``).
GRADER_DEFERRED = {
    ("cli", "baselines"), ("cli", "worlds"), ("cli", "gymnasium_grid"), ("grading.domains", "gridworld"),
    ("grading.domains", "mdp"), ("grading.spec", "trajectories"), ("grading.exercises._common", "mdp"),
}


def test_no_hidden_imports():
    """An import inside a function is only of an optional dependency (or of a package module that imports one, or
    of a POSIX-only module, or a subcommand of the command line), with a comment on its line or the one above
    saying why."""
    allowed = OPTIONAL_IMPORTS | POSIX_ONLY | heavy_modules()
    bad = []
    for name, path in modules().items():
        lines = path.read_text().splitlines()
        for target, node, at_top in imports_of(name, path):
            if at_top or (name, target) in LAZY_SUBCOMMANDS | GRADER_DEFERRED:
                continue
            line = lines[node.lineno - 1]
            above = lines[node.lineno - 2] if node.lineno >= 2 else ""
            commented = "#" in line or above.strip().startswith("#")
            deferred = isinstance(node, ast.ImportFrom) and node.level == 0 and node.module in DEFERRED_IMPORTS
            if not (target in allowed or target.split(".")[0] in allowed or deferred) or not commented:
                bad.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: {line.strip()}")
    assert bad == []


def test_the_layering_test_sees_a_circle_and_an_upward_arrow():
    """The checks above can fail: a made-up graph with a circle and an upward arrow is caught."""
    graph = {"mdp": {"values"}, "values": {"mdp", "trainer"}, "trainer": set()}
    assert circles(graph) == [["mdp", "values"]]
    assert layer("trainer") > layer("values")


@functools.lru_cache(maxsize=None)
def _loaded_by_import() -> frozenset[str]:
    """The top-level modules in ``sys.modules`` after ``import reinforce_edu`` and a use of every name of its
    ``__all__`` (each is imported on first use) in a fresh interpreter."""
    code = ("import sys, reinforce_edu as rl; [getattr(rl, name) for name in rl.__all__]; "
            "print(' '.join(sorted({name.split('.')[0] for name in sys.modules})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return frozenset(out.split())


@pytest.mark.parametrize("heavy", HEAVY_MODULES)
def test_import_is_light(heavy):
    """``import reinforce_edu`` loads the exact core only (none of the HEAVY_MODULES: torch, numba, ...)."""
    assert "numpy" in _loaded_by_import()  # the fresh interpreter did import the package
    assert heavy not in _loaded_by_import(), f"import reinforce_edu imported {heavy}"


def test_top_level_names_exist_and_are_exactly_all():
    import reinforce_edu

    assert sorted(reinforce_edu._HOMES) == sorted(reinforce_edu.__all__)  # each name has one home module
    for name in reinforce_edu.__all__:
        home = importlib.import_module(f"reinforce_edu.{reinforce_edu._HOMES[name]}")
        assert getattr(reinforce_edu, name) is getattr(home, name), name
    public = {n for n in vars(reinforce_edu) if not n.startswith("_")} - {
        name for name in modules() if name and "." not in name
    }
    assert sorted(public) == sorted(reinforce_edu.__all__)  # once used, exactly the names of __all__
    assert set(reinforce_edu.__all__) <= set(dir(reinforce_edu))
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        reinforce_edu.no_such_name  # noqa: B018


if __name__ == "__main__":
    print(summary())
    for component in circles(internal_graph()):
        print("circle:", " <-> ".join(component))


def test_the_deferred_scipy_parts_load_on_first_use():
    """Building a world loads scipy.sparse but none of the deferred parts of scipy (nor scipy.linalg, which
    scipy.sparse.linalg pulls in); the one linear solve then loads them."""
    code = ("import sys, reinforce_edu as rl; w = rl.figure1_world(); print(' '.join(sorted(sys.modules))); "
            "rl.policy_evaluation(w, rl.uniform_policy(w)); print(' '.join(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    built, after_a_solve = (set(line.split()) for line in out.splitlines())
    assert "scipy.sparse" in built and "reinforce_edu.mdp" in built
    assert built.isdisjoint(DEFERRED_IMPORTS | {"scipy.linalg"}), built & (DEFERRED_IMPORTS | {"scipy.linalg"})
    assert "scipy.linalg.lapack" in after_a_solve  # the solve itself still finds it (dense LU: 16 states)


#: Issue 20, item 1: one idea per module, and no module longer than this.
MAX_MODULE_LINES = 600


def test_no_module_is_over_600_lines():
    long = {str(path.relative_to(PACKAGE.parent)): n for _, path in _modules()
            if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES}
    assert long == {}, long
