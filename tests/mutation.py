r"""Mutation testing of the grader: how many wrong solutions does it catch?  (A development tool: not installed.)

An AST mutator of our own (mutmut and cosmic-ray mutate files on disk and run a
test command; the grader instead takes functions and a score).  From a
reference solution (``tests/solutions/exNN_*.py``) :func:`mutants` makes every
single-point change of these kinds:

* ``constant``: a number ``c`` becomes ``c + 1`` and ``c - 1`` (``0`` and ``1`` swap too);
* ``operator``: ``+ -``, ``* /``, ``** *`` swapped; a comparison made strict or
  non-strict, or reversed; ``and``/``or`` swapped; ``max``/``min`` swapped;
* ``dropped_term``: ``a + b`` (or ``-``, ``*``, ``/``) replaced by ``a`` or by ``b``;
  a unary minus dropped;
* ``index``: a subscript ``x[i]`` shifted to ``x[i + 1]`` and ``x[i - 1]``;
* ``axis``: ``axis=k`` changed to the other axis or ``None``;
* ``dtype``: ``float`` / ``dtype=float`` changed to ``int`` or ``np.float32``.

A mutant is *equivalent* when it agrees with the reference on every case of a
large seeded sample of the exercise's domain (:func:`domain_sample`:
``EQUIVALENCE_SAMPLE`` generated cases per check, plus every explicit case), in
its numbers and in the documented types (its result's type, its arguments left
unchanged); the rest must lose points when graded by the grader's own checks
(:func:`~reinforce_edu.grading.engine.run_checks`).  For speed the mutant runs
in the grader's process (:class:`InProcessBox`, with a per-call wall-clock
alarm) instead of a forked sandbox; inputs, reference values, comparisons and
scores are the grader's.

``benchmarks/bench_mutation.py`` runs every mutant of every exercise and prints
the kill rate; ``tests/test_grading_mutants.py`` runs a small seeded subset.
"""

from __future__ import annotations

import ast
import copy
import random
import signal
import time
import traceback
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

from reinforce_edu.grading.child import _changed, _snapshot, describe_type
from reinforce_edu.grading.domains import generate
from reinforce_edu.grading.engine import CheckRunner, GradeSettings, evaluate, with_types
from reinforce_edu.grading.sandbox import CallResult, Limits, to_plain
from reinforce_edu.grading.spec import Exercise, FunctionSpec
from reinforce_edu.mdp import TabularMDP

#: Generated cases per check in the equivalence sample (seeded: :data:`EQUIVALENCE_SEED`).
EQUIVALENCE_SAMPLE = 100
#: Seed of the equivalence sample (different from every check's grading seed).
EQUIVALENCE_SEED = 20_261_214
#: Wall-clock limit of one in-process call of a mutant (seconds).
CALL_TIMEOUT = 2.0


@dataclass(frozen=True)
class Mutant:
    """One single-point change of a solution's source."""

    kind: str
    line: int
    description: str
    source: str


# ------------------------------------------------------------------ the mutator
_SWAPS = {ast.Add: [ast.Sub], ast.Sub: [ast.Add], ast.Mult: [ast.Div], ast.Div: [ast.Mult], ast.Pow: [ast.Mult],
          ast.FloorDiv: [ast.Div], ast.Mod: [ast.FloorDiv]}
_COMPARE = {ast.Lt: [ast.LtE, ast.Gt], ast.LtE: [ast.Lt, ast.GtE], ast.Gt: [ast.GtE, ast.Lt],
            ast.GtE: [ast.Gt, ast.LtE], ast.Eq: [ast.NotEq], ast.NotEq: [ast.Eq]}
_DROPPABLE = (ast.Add, ast.Sub, ast.Mult, ast.Div)


def _replacements(node: ast.AST, parent: ast.AST | None) -> list[tuple[str, str, Callable[[ast.AST], ast.AST]]]:
    """``(kind, description, make)`` for every mutation of ``node``; ``make(copy_of_node)`` returns the new node."""
    out: list[tuple[str, str, Callable[[ast.AST], ast.AST]]] = []
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        value = node.value
        news = [value + 1, value - 1] + ([1 - value] if value in (0, 1) else [])
        for new in dict.fromkeys(new for new in news if new != value):
            out.append(("constant", f"{value!r} -> {new!r}", lambda n, new=new: ast.Constant(new)))
    elif isinstance(node, ast.BinOp):
        for op in _SWAPS.get(type(node.op), []):
            out.append(("operator", f"{type(node.op).__name__} -> {op.__name__}",
                        lambda n, op=op: ast.BinOp(n.left, op(), n.right)))
        if isinstance(node.op, _DROPPABLE):
            out.append(("dropped_term", f"{ast.unparse(node)} -> {ast.unparse(node.left)}", lambda n: n.left))
            out.append(("dropped_term", f"{ast.unparse(node)} -> {ast.unparse(node.right)}", lambda n: n.right))
    elif isinstance(node, ast.AugAssign):
        for op in _SWAPS.get(type(node.op), []):
            out.append(("operator", f"{type(node.op).__name__}= -> {op.__name__}=",
                        lambda n, op=op: ast.AugAssign(n.target, op(), n.value)))
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        out.append(("dropped_term", f"-{ast.unparse(node.operand)} -> {ast.unparse(node.operand)}",
                    lambda n: n.operand))
    elif isinstance(node, ast.Compare) and len(node.ops) == 1:
        for op in _COMPARE.get(type(node.ops[0]), []):
            out.append(("operator", f"{type(node.ops[0]).__name__} -> {op.__name__}",
                        lambda n, op=op: ast.Compare(n.left, [op()], n.comparators)))
    elif isinstance(node, ast.BoolOp):
        other = ast.Or if isinstance(node.op, ast.And) else ast.And
        out.append(("operator", f"{type(node.op).__name__} -> {other.__name__}",
                    lambda n, other=other: ast.BoolOp(other(), n.values)))
    elif isinstance(node, ast.Subscript) and isinstance(node.ctx, ast.Load) and not isinstance(node.slice, ast.Slice):
        for delta, name in ((1, "+ 1"), (-1, "- 1")):
            out.append(("index", f"{ast.unparse(node)} -> index {name}",
                        lambda n, delta=delta: ast.Subscript(n.value, _shift(n.slice, delta), n.ctx)))
    elif isinstance(node, ast.keyword) and node.arg == "axis":
        for new in ("0", "1", "-1", "None"):
            if new != ast.unparse(node.value):
                out.append(("axis", f"axis={ast.unparse(node.value)} -> axis={new}",
                            lambda n, new=new: ast.keyword("axis", ast.parse(new, mode="eval").body)))
    elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load):
        if node.id == "float":
            for new in ("int", "np.float32"):
                out.append(("dtype", f"float -> {new}", lambda n, new=new: ast.parse(new, mode="eval").body))
        elif node.id in ("max", "min") and isinstance(parent, ast.Call) and parent.func is node:
            other = "min" if node.id == "max" else "max"
            out.append(("operator", f"{node.id} -> {other}", lambda n, other=other: ast.Name(other, ast.Load())))
    elif isinstance(node, ast.Attribute) and node.attr in ("max", "min", "sum", "mean") \
            and isinstance(parent, ast.Call):
        for new in {"max": ("min",), "min": ("max",), "sum": ("mean",), "mean": ("sum",)}[node.attr]:
            out.append(("operator", f".{node.attr} -> .{new}",
                        lambda n, new=new: ast.Attribute(n.value, new, n.ctx)))
    return out


def _shift(index: ast.AST, delta: int) -> ast.AST:
    """``i`` -> ``i + delta``; in a tuple index ``[s, a]`` the first entry is shifted."""
    if isinstance(index, ast.Tuple) and index.elts:
        return ast.Tuple([_shift(index.elts[0], delta)] + index.elts[1:], ast.Load())
    op = ast.Add() if delta > 0 else ast.Sub()
    return ast.BinOp(index, op, ast.Constant(abs(delta)))


def _docstrings(tree: ast.AST) -> set[int]:
    """ids of the docstring nodes (never mutated)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef)) and node.body and isinstance(node.body[0], ast.Expr):
            found.add(id(node.body[0].value))
    return found


def _parents(tree: ast.AST) -> dict[int, tuple[ast.AST, str, int | None]]:
    parents = {}
    for node in ast.walk(tree):
        for name, value in ast.iter_fields(node):
            if isinstance(value, list):
                for i, child in enumerate(value):
                    if isinstance(child, ast.AST):
                        parents[id(child)] = (node, name, i)
            elif isinstance(value, ast.AST):
                parents[id(value)] = (node, name, None)
    return parents


def mutants(source: str) -> list[Mutant]:
    """Every single-point mutant of ``source`` (in a fixed order), each as new source text."""
    tree = ast.parse(source)
    skip = _docstrings(tree)
    parents = _parents(tree)
    plan = []
    for index, node in enumerate(ast.walk(tree)):
        if id(node) in skip:
            continue
        parent = parents.get(id(node), (None, "", None))[0]
        if isinstance(parent, ast.keyword) and parent.arg == "axis":
            continue  # the axis mutation handles these
        for k, (kind, description, _) in enumerate(_replacements(node, parent)):
            plan.append((index, k, kind, description, getattr(node, "lineno", getattr(parent, "lineno", 0))))
    out, seen = [], {ast.unparse(tree)}
    for index, k, kind, description, line in plan:
        mutated = copy.deepcopy(tree)
        nodes = list(ast.walk(mutated))
        target = nodes[index]
        mutated_parents = _parents(mutated)
        parent, name, position = mutated_parents[id(target)]
        new = _replacements(target, parent)[k][2](copy.deepcopy(target))
        if position is None:
            setattr(parent, name, new)
        else:
            getattr(parent, name)[position] = new
        text = ast.unparse(ast.fix_missing_locations(mutated))
        if text in seen:
            continue
        seen.add(text)
        out.append(Mutant(kind, line, description, text))
    return out


# ------------------------------------------------------------------ running a mutant
class _CallTimeout(Exception):
    pass


def _alarm(signum, frame):
    raise _CallTimeout()


class InProcessBox:
    """The :class:`~reinforce_edu.grading.sandbox.Sandbox` interface, calling functions in this process.

    For trusted code only (mutants of the reference solutions): each call gets
    fresh copies of its arguments (an immutable MDP is shared), a wall-clock alarm of ``timeout`` seconds,
    and its value converted by the sandbox's own ``to_plain``.
    """

    def __init__(self, functions: dict[str, Callable], timeout: float = CALL_TIMEOUT):
        self._functions = functions
        self.functions = {name: "ok" if callable(f) else "not callable" for name, f in functions.items()}
        self.limits = Limits(timeout=timeout)

    def start(self):
        return None

    def close(self) -> str:
        return ""

    def call(self, function: str, args: tuple, kwargs: dict) -> CallResult:
        started = time.monotonic()
        previous = signal.signal(signal.SIGALRM, _alarm)
        try:
            try:
                signal.setitimer(signal.ITIMER_REAL, self.limits.timeout)
                args, kwargs = tuple(_fresh(a) for a in args), {k: _fresh(v) for k, v in kwargs.items()}
                before = _snapshot(args, kwargs)  # what the sandbox's child does: the arguments the call changed
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)  # mutants divide by zero; the result says so
                    value = self._functions[function](*args, **kwargs)
                plain, kind, mutated = to_plain(value), describe_type(value), tuple(_changed(before, _snapshot(args,
                                                                                                              kwargs)))
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)  # an alarm that fires in here is caught just below
        except _CallTimeout:
            return CallResult("timeout", error=f"no answer within {self.limits.timeout:g} s",
                              seconds=time.monotonic() - started)
        except BaseException as error:  # a mutant may raise anything (the alarm is off by now)
            return CallResult("error", error=f"{type(error).__name__}: {error}", error_type=type(error).__name__,
                              traceback=traceback.format_exc(limit=-5), seconds=time.monotonic() - started)
        finally:
            signal.signal(signal.SIGALRM, previous)
        return CallResult("ok", value=plain, seconds=time.monotonic() - started, kind=kind, mutated=mutated)


def _fresh(value: Any) -> Any:
    """A deep copy; an immutable object (a ``TabularMDP``, whose arrays are read-only) is passed as it is."""
    if isinstance(value, TabularMDP):
        return value
    return copy.deepcopy(value)


def load(source: str, names: tuple[str, ...]) -> dict[str, Any]:
    """The functions ``names`` of a module's source, executed in a fresh namespace."""
    namespace: dict[str, Any] = {"__name__": "mutant"}
    exec(compile(source, "<mutant>", "exec"), namespace)  # noqa: S102 - mutants of our own reference solutions
    return {name: namespace.get(name) for name in names}


# ------------------------------------------------------------------ equivalence and kills
def domain_sample(exercise: Exercise, n: int = EQUIVALENCE_SAMPLE,
                  seed: int = EQUIVALENCE_SEED) -> dict[str, list[tuple[FunctionSpec, dict]]]:
    """Per function name, ``(function spec, case)`` pairs: every explicit case and ``n`` generated cases per check."""
    sample: dict[str, list[tuple[FunctionSpec, dict]]] = {name: [] for name in exercise.function_names}
    for k, check in enumerate(exercise.checks):
        cases = list(check.examples)
        if check.generator is not None:
            cases += [with_types(check.function, case, i)
                      for i, (_, case) in enumerate(generate(check.generator, seed + k, n))]
        sample[check.function.name].extend((check.function, case) for case in cases)
    return sample


def _agrees(function: FunctionSpec, case: dict, box: InProcessBox) -> bool:
    """The mutant's numbers and its documented types are the reference's on this case."""
    return all(evaluate(function, case, box, contract).status == "passed" for contract in (False, True))


@dataclass
class MutantResult:
    mutant: Mutant
    status: str  # "killed", "survived", "equivalent", "broken" (does not load: counted as killed)
    score: int = 0
    max_points: int = 0
    failed_checks: list[str] = field(default_factory=list)


def judge(exercise: Exercise, mutant: Mutant, sample: dict[str, list[tuple[FunctionSpec, dict]]],
          settings: GradeSettings | None = None, timeout: float = CALL_TIMEOUT) -> MutantResult:
    """Equivalent (agrees on the whole sample), else killed or survived under the grader's checks.

    The checks run in order until one is failed (no shrinking: a failure is a failure whatever input shows it).
    """
    try:
        functions = load(mutant.source, exercise.function_names)
    except Exception:
        return MutantResult(mutant, "broken")
    box = InProcessBox(functions, timeout)
    equivalent = all(_agrees(function, case, box) for cases in sample.values() for function, case in cases)
    if equivalent:
        return MutantResult(mutant, "equivalent")
    settings = settings or GradeSettings(shrink_calls=0)
    failed = []
    for check in exercise.checks:  # the grader's own check runner; the first lost point decides
        result = CheckRunner(exercise, check, box, settings).run()
        if not result.passed:
            failed.append(result.name)
            break
    return MutantResult(mutant, "killed" if failed else "survived", 0, exercise.max_points, failed)


@dataclass
class ExerciseScore:
    exercise: str
    results: list[MutantResult]

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.results)

    @property
    def kill_rate(self) -> float:
        """Killed / non-equivalent (a mutant that does not even load counts as killed)."""
        live = [r for r in self.results if r.status != "equivalent"]
        killed = [r for r in live if r.status in ("killed", "broken")]
        return len(killed) / len(live) if live else 1.0


def score_exercise(exercise: Exercise, source: str, *, subset: int | None = None, seed: int = 0,
                   n: int = EQUIVALENCE_SAMPLE, timeout: float = CALL_TIMEOUT) -> ExerciseScore:
    """Judge every mutant of ``source`` (or a seeded random ``subset`` of them), each call within ``timeout`` s."""
    all_mutants = mutants(source)
    if subset is not None and subset < len(all_mutants):
        all_mutants = random.Random(seed).sample(all_mutants, subset)
    sample = domain_sample(exercise, n)
    return ExerciseScore(exercise.id, [judge(exercise, m, sample, timeout=timeout) for m in all_mutants])
