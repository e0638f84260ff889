r"""Running the checks of an exercise against one submission.

Everything here runs in the grader's own process: the cases are drawn (:mod:`~reinforce_edu.grading.domains`),
the reference computes the expected values, and the student's return values (plain data from the sandbox) are
validated, converted and compared.  The student's code runs only in the
:class:`~reinforce_edu.grading.sandbox.Sandbox` child.

A check runs its explicit cases first (the worked numbers and the task's boundaries: all of them, since every
wrong answer helps name the mistake), then ``count`` generated cases until one fails.  A generated failure is
run once more (a function whose answer changes is told so) and shrunk for at most ``shrink_calls`` more calls (a
count, so the reported input does not depend on the machine's speed); the smallest failing input found, explicit
or generated, is reported.  A check stops at the first timeout, crash or ``NotImplementedError`` (each would cost
a time limit or a restart per case).

Seeds: without a secret (practice mode) a check's generated cases come from a fixed seed (``Exercise.seed``), so
the same submission always meets the same inputs and ``--check NAME --seed SEED`` replays a failure exactly.  With
the official grade's secret (``GradeSettings.secret``) every generated case, visible checks' and hidden checks'
alike, comes from a keyed hash of the secret: the seed is never printed (it would tell a student the inputs of
the next official run), and the replay command passes the failing input itself (``--case``), which reproduces
the failure in practice mode.
"""

from __future__ import annotations

import json
import shlex
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .confinement import Limits, check_seconds
from .domains import generate, shrink
from .outputs import WrongOutput, describe_result
from .spec import Check, Exercise, FunctionSpec, Mistake, NoDefiniteAnswer
from .wire import to_plain

#: Statuses of a check result.
PASSED, FAILED = "passed", "failed"
#: Outcomes that end a check at once: each would cost a time limit or a restart per case.
_STOPS = ("timeout", "crashed", "protocol", "not_implemented", "unavailable")


@dataclass
class GradeSettings:
    """How a submission is graded.

    Attributes
    ----------
    limits : Limits
        Per-call time limit, memory limit, ... of the student's process.
    check_budget : float
        Seconds one check may take in all (its cases, shrinking included).
    shrink_calls : int
        Calls of the student's function spent shrinking a failure; then the
        smallest failing input found so far is reported.  A count, not a time,
        so that the report does not depend on the machine's speed or load.
    shrink_budget : float
        Wall-clock safety net on shrinking (seconds), for pathologically slow machines.
    max_examples : int, optional
        Overrides every check's count of generated cases (for quick runs).
    only : tuple of str, optional
        Run only the checks with these names.
    seed : int, optional
        Overrides the seed of the checks that run (with ``only``: replay).
    show_hidden : bool
        Report hidden checks in full (instructors, Gradescope).
    secret : bytes, optional
        The official grade's secret: with one, the checks draw their inputs from seeds derived from it, which a
        student cannot know in advance; ``None`` (practice mode) keeps the fixed, replayable seeds.
    cases : tuple of dict, optional
        Run exactly these cases (the ``--case`` of a replay line) instead of the check's own.
    """

    limits: Limits = field(default_factory=Limits)
    check_budget: float = 20.0
    shrink_calls: int = 60
    shrink_budget: float = 15.0
    max_examples: int | None = None
    only: tuple[str, ...] | None = None
    seed: int | None = None
    show_hidden: bool = False
    secret: bytes | None = None
    cases: tuple[dict, ...] | None = None

    def __post_init__(self) -> None:
        # a budget that is not a positive number of seconds fails every check of an honest student, or (nan, inf)
        # waits for ever on a stopped grader process
        for name in ("check_budget", "shrink_budget"):
            check_seconds(getattr(self, name), f"GradeSettings.{name}")


@dataclass
class Outcome:
    """One call of the student's function on one case, judged."""

    case: dict
    #: "passed", "wrong", "wrong_type", "mutated", "error", "timeout", "crashed", "protocol", "not_implemented" or
    #: "unavailable".
    status: str
    message: str = ""
    expected: Any = None
    got: Any = None
    plain: Any = None
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)
    traceback: str = ""
    seconds: float = 0.0


@dataclass
class CheckResult:
    """The result of one check: points earned and the feedback."""

    exercise: str
    name: str
    title: str
    points: int
    score: int
    hidden: bool
    status: str  # PASSED or FAILED
    reason: str  # "passed", "wrong", "wrong_type", "mutated", "error", "timeout", "crashed", "not_implemented", ...
    summary: str
    details: list[str] = field(default_factory=list)
    mistake: str | None = None
    counterexample: dict | None = None
    code: list[str] = field(default_factory=list)
    #: The seed of the generated cases (practice mode only; never shown under a secret).
    seed: int | None = None
    #: The options that rerun the failure: ``--check NAME --seed SEED`` or ``--check NAME --case JSON``.
    replay: str = ""
    examples_run: int = 0
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return self.status == PASSED


def evaluate(function: FunctionSpec, case: dict, box: Any, contract: bool = False) -> Outcome:
    """Build the arguments, compute the reference, call the student, and judge (in the grader's process).

    With ``contract`` the judgement is the whole contract: the right numbers, of the documented type (the result's
    type, as the child saw it), with the caller's arrays unchanged by the call.
    """
    args, kwargs = function.build(case)
    expected = function.reference(*args, **kwargs)
    call = box.call(function.name, args, kwargs)  # a sandbox.CallResult (not imported: sandbox imports report)
    outcome = Outcome(case, "passed", expected=expected, args=args, kwargs=kwargs, seconds=call.seconds)
    if call.status != "ok":
        outcome.traceback = call.traceback
        if call.status == "error":
            outcome.status = "not_implemented" if call.error_type == "NotImplementedError" else "error"
            if call.error_type == "MemoryError":
                call.error = f"MemoryError: your code needed more memory than the limit ({box.limits.memory_mb} MB)"
        else:
            outcome.status = call.status if call.status in _STOPS else "crashed"
        outcome.message = call.error
        return outcome
    outcome.plain = call.value
    try:
        outcome.got = function.output.read(call.value, expected)
    except WrongOutput as error:
        outcome.status, outcome.message = "wrong_type", str(error)
        return outcome
    difference = function.output.disagreement(expected, outcome.got)
    if difference is not None:
        outcome.status, outcome.message = "wrong", difference
    elif contract:
        problem = function.returns.problem(call.kind, call.value, expected)
        changed = _changed(function, call.mutated) if problem is None else ""
        if problem is not None or changed:
            outcome.status, outcome.message = ("wrong_type", problem) if problem else ("mutated", changed)
            outcome.got = None
    return outcome


def _changed(function: FunctionSpec, mutated: tuple[str, ...]) -> str:
    """What the call changed of the caller's arguments (``mutated``: positions or keyword names), "" when nothing."""
    positional = [p.name for p in function.params if not p.keyword]
    names = [positional[int(m)] if m.isdigit() and int(m) < len(positional) else m for m in mutated]
    if not names:
        return ""
    return (f"your function changed its argument{'s' if len(names) > 1 else ''} {', '.join(names)}: the caller's "
            "data must be left as it was (work on a copy: np.array(x, dtype=float) copies, np.asarray(x, dtype=float) "
            "does not when x is already a float array; list.reverse(), list.sort() and x -= ... change x itself)")


def _documented(outcome: Outcome) -> bool:
    """A failure of the documented contract only (the numbers were right): the result's type or a changed input."""
    return outcome.status == "mutated" or (outcome.status == "wrong_type" and outcome.got is None
                                           and outcome.message.startswith("the task asks for"))


def _group(outcome: Outcome) -> str:
    """Failures of one kind: a shrunk case must fail the way the original did."""
    if _documented(outcome):
        return "documented"
    if outcome.status in ("wrong", "wrong_type"):
        return "wrong"
    return outcome.status + ":" + outcome.message.split(":")[0] if outcome.status == "error" else outcome.status


class CheckRunner:
    """Runs one check of one exercise against one submission's sandbox."""

    def __init__(self, exercise: Exercise, check: Check, box: Any, settings: GradeSettings):
        self.exercise, self.check, self.box, self.settings = exercise, check, box, settings
        self.failures: list[Outcome] = []
        self.examples_run = 0
        self.seed = settings.seed if settings.seed is not None else exercise.seed(check, settings.secret)

    def _evaluate(self, case: dict) -> Outcome:
        self.examples_run += 1
        outcome = evaluate(self.check.function, case, self.box, contract=self.check.contract)
        if outcome.status != "passed":
            if len(self.failures) >= 30:
                del self.failures[5]  # keep the first ones and the most recent (smallest) ones
            self.failures.append(outcome)
        return outcome

    def run(self) -> CheckResult:
        started = time.monotonic()
        try:
            result = self._run()
        except Exception as error:  # a grader bug never crashes the run: the report makes it a grader error, no grade
            result = self._result(FAILED, "internal_error",
                                  f"the grader failed on this check ({type(error).__name__}: {error}); "
                                  "no grade was given. Please report this.", [])
        result.seconds = time.monotonic() - started
        result.examples_run = self.examples_run
        return result

    def generated(self, seed: int | None = None, count: int | None = None) -> list[tuple[list[int], dict]]:
        """The check's generated cases (with their choices), each argument in one of its documented containers."""
        check = self.check
        if check.generator is None:
            return []
        count = count if count is not None else self.settings.max_examples or check.count
        cases = generate(check.generator, self.seed if seed is None else seed, count)
        return [(choices, with_types(check.function, case, i)) for i, (choices, case) in enumerate(cases)]

    def _run(self) -> CheckResult:
        problem = self.box.start()
        if problem is not None:
            return self._unavailable(problem.message, problem.traceback)
        function = self.check.function
        status = self.box.functions.get(function.name, "missing")
        if status != "ok":
            what = "is not a function" if status == "not callable" else "is not defined"
            return self._result(FAILED, "missing", f"{function.name} {what} in your file; write {function.signature}",
                                [])
        deadline = time.monotonic() + self.settings.check_budget
        explicit = self.settings.cases if self.settings.cases is not None else self.check.examples
        for case in self.settings.cases or ():
            try:
                args, kwargs = function.build(case)
                function.reference(*args, **kwargs)
            except Exception as error:  # a hand-edited --case: say so, do not blame the grader
                return self._result(FAILED, "bad_case", f"the input given with --case is not an input of this check "
                                    f"({type(error).__name__}: {error}); copy it from the replay line", [])
        failed: list[Outcome] = []
        for case in explicit:
            outcome = self._evaluate(case)
            if outcome.status in _STOPS:
                return self._failed(outcome, shrunk=False)
            if outcome.status != "passed":
                failed.append(outcome)
            if time.monotonic() > deadline:
                return self._out_of_time(failed)
        generated = self.generated() if self.settings.cases is None else []
        shrunk = None
        for choices, case in generated:
            if time.monotonic() > deadline:
                return self._out_of_time(failed)
            outcome = self._evaluate(case)
            if outcome.status in _STOPS:
                return self._failed(outcome, shrunk=False)
            if outcome.status == "passed":
                continue
            again = evaluate(function, case, self.box, contract=self.check.contract)
            if again.status == "passed" or again.message != outcome.message:
                return self._failed(outcome, shrunk=False, note="Your function gave different answers for the "
                                    "same input: it must not depend on randomness or on state left over from "
                                    "earlier calls.")
            shrunk = self._shrunk(choices, outcome, case.get("types"))
            failed.append(shrunk)
            break
        if failed:
            smallest = min(failed, key=lambda o: (len(json.dumps(o.case, sort_keys=True)), json.dumps(o.case)))
            return self._failed(smallest, shrunk=smallest is shrunk)
        count = len(explicit) + len(generated)
        what = "right, of the documented types, inputs unchanged" if self.check.contract else "right"
        return self._result(PASSED, "passed", f"{count} inputs: {what}", [])

    def _shrunk(self, choices: list[int], first: Outcome, types: dict | None) -> Outcome:
        """The smallest case found that fails the way ``first`` did (``first`` itself when none is smaller)."""
        group, found = _group(first), [first]
        check = self.check

        def generator(d):
            case = check.generator(d)
            return {**case, "types": dict(types)} if types else case

        def fails(case: dict) -> bool:
            outcome = self._evaluate(case)
            if outcome.status != "passed" and _group(outcome) == group:
                found.append(outcome)
                return True
            return False

        _, case = shrink(generator, choices, fails, self.settings.shrink_calls, self.settings.shrink_budget)
        return next((o for o in reversed(found) if o.case == case), first)

    def _out_of_time(self, failed: list[Outcome]) -> CheckResult:
        if failed:
            return self._failed(failed[0], shrunk=False)
        return self._result(FAILED, "timeout", f"the check's time budget of {self.settings.check_budget:g} s ran out "
                            f"after {self.examples_run} inputs: your function is too slow on these small inputs", [])

    # ------------------------------------------------------------ reporting
    def _result(self, status, reason, summary, details, **extra) -> CheckResult:
        check = self.check
        practice = self.settings.secret is None or self.settings.seed is not None
        seed = self.seed if check.generator is not None and practice else None
        return CheckResult(self.exercise.id, check.name, check.title, check.points,
                           check.points if status == PASSED else 0, check.hidden, status, reason, summary, details,
                           seed=seed, **extra)

    def _unavailable(self, message: str, trace: str) -> CheckResult:
        return self._result(FAILED, "import_error", f"your file could not be loaded: {message}",
                            trace.strip().splitlines())

    def _failed(self, outcome: Outcome, shrunk: bool, note: str = "") -> CheckResult:
        check, function = self.check, self.check.function
        reason = outcome.status
        summary = {
            "not_implemented": f"{function.name} is not written yet (it raises NotImplementedError)",
            "timeout": f"timed out: {outcome.message}", "crashed": f"your process died: {outcome.message}",
            "protocol": f"your process broke the grader's protocol: {outcome.message}",
            "error": f"raised {outcome.message}", "wrong_type": f"wrong type of result: {outcome.message}",
            "mutated": f"changed its input: {outcome.message}",
        }.get(reason, f"wrong result: {outcome.message}")
        if reason == "unavailable":
            return self._unavailable(outcome.message, "")
        details: list[str] = []
        code = function.code(outcome.case)
        if reason != "not_implemented":
            default = "smallest failing input found (shrunk)" if shrunk else "failing input"
            label = {"timeout": "the input that timed out", "crashed": "the input it was running",
                     "protocol": "the input it was running"}.get(reason, default)
            details.append(f"{label}, as code you can run:")
            details.extend("    " + line for line in code)
            if reason in ("wrong", "wrong_type") and not _documented(outcome):
                details.append(f"expected: {function.output.show(outcome.expected)}")
                got = function.output.show(outcome.got) if outcome.got is not None else describe_result(outcome.plain)
                details.append(f"got:      {got}")
            if reason == "error" and outcome.traceback.strip():
                details.append("traceback (your code):")
                details.extend("    " + line for line in outcome.traceback.rstrip().splitlines()[-12:])
        mistake = self._recognise() if reason in ("wrong", "wrong_type") and not _documented(outcome) else None
        if mistake is not None:
            details.append(f"recognised mistake: {mistake.description}")
        if note:
            details.append(note)
        details.append(f"rule: {check.hint}")
        details.append(f"read: {check.chapter.link(check.anchor)}")
        result = self._result(FAILED, reason, summary, details, mistake=mistake.key if mistake else None,
                              counterexample=outcome.case, code=code)
        if reason != "not_implemented":
            if self.settings.cases is not None or (check.generator is not None and result.seed is None):
                result.replay = f"--check {check.name} --case {shlex.quote(json.dumps(outcome.case))}"
            else:
                result.replay = f"--check {check.name}" + (f" --seed {result.seed}" if result.seed is not None else "")
        return result

    def _recognise(self) -> Mistake | None:
        """The known mistake that reproduces the student's output on every wrong answer seen.

        Shrunk inputs are small, and on small inputs two mistakes can give the
        same numbers (with two samples, ddof=0 and dividing by n agree).  When
        several candidates remain, a short probe on fresh cases of the same
        check (seed + 1) keeps only the candidates that still reproduce the
        student's answers where the candidates disagree with each other.
        """
        wrong = [o for o in self.failures if o.status in ("wrong", "wrong_type") and not _documented(o)]
        if not wrong:
            return None
        function = self.check.function
        sample = wrong[:5] + wrong[-10:] if len(wrong) > 15 else wrong
        candidates = [m for m in function.mistakes if _reproduces_all(function, m, sample)]
        if len(candidates) > 1 and self.check.generator is not None:
            candidates = self._probe(candidates)
        if not candidates and all(_float32_only(o) for o in sample):
            return FLOAT32_PRECISION
        return candidates[0] if candidates else None

    def _probe(self, candidates: list[Mistake]) -> list[Mistake]:
        function = self.check.function
        remaining = list(candidates)
        stop_at = time.monotonic() + 2.0
        for _, case in self.generated(seed=self.seed + 1, count=30):
            if len(remaining) <= 1 or time.monotonic() > stop_at:
                break
            args, kwargs = function.build(case)
            answers = []
            for mistake in remaining:
                try:
                    answers.append(to_plain(mistake.variant(*args, **kwargs)))
                except Exception:
                    answers.append(None)
            if all(a == answers[0] for a in answers):
                continue
            outcome = evaluate(function, case, self.box)
            if outcome.status in ("wrong", "wrong_type"):
                remaining[:] = [m for m in remaining if _reproduces(function, m, outcome) is not False]
            elif outcome.status == "passed":  # right here: a candidate wrong here is not the student's mistake
                remaining[:] = [m for m, answer in zip(remaining, answers) if _right(function, answer, outcome)]
        return remaining or candidates


def with_types(function: FunctionSpec, case: dict, index: int) -> dict:
    """``case`` with a documented container for each array that allows several, cycling through all of them."""
    choices = [p for p in function.params if len(p.containers) > 1 and p.entry in case
               and p.name not in case.get("types", {})]
    if not choices:
        return case
    types, radix = dict(case.get("types", {})), 1
    for p in choices:
        types[p.name] = p.containers[(index // radix) % len(p.containers)]
        radix *= len(p.containers)
    return {**case, "types": types}


def _reproduces_all(function: FunctionSpec, mistake: Mistake, outcomes) -> bool:
    """Does the variant reproduce every outcome where it has a definite answer, and at least one?"""
    verdicts = [_reproduces(function, mistake, o) for o in outcomes]
    return True in verdicts and False not in verdicts


def _reproduces(function: FunctionSpec, mistake: Mistake, outcome: Outcome) -> bool | None:
    """Does the wrong variant give the same (plain) answer the student gave on this input?  ``None`` where the
    mistake has no definite answer (its variant raised :class:`NoDefiniteAnswer`)."""
    try:
        plain = to_plain(mistake.variant(*outcome.args, **outcome.kwargs))  # as a child would send it
    except NoDefiniteAnswer:
        return None
    except Exception:
        return False
    output = function.output
    try:
        mine = output.read(plain, outcome.expected)
    except WrongOutput as error:
        return outcome.status == "wrong_type" and str(error).split(":")[0] == outcome.message.split(":")[0]
    if outcome.status != "wrong":
        return False
    return output.agrees(mine, outcome.got)


def _right(function: FunctionSpec, plain: Any, outcome: Outcome) -> bool:
    """Is a variant's (plain) answer right where the student's was?"""
    try:
        return function.output.agrees(outcome.expected, function.output.read(plain, outcome.expected))
    except WrongOutput:
        return False


#: Recognised on any numeric output: right to float32 precision only (the variant is never called).
FLOAT32_PRECISION = Mistake(
    "float32_precision", "your numbers are right only to float32 precision (about 7 significant digits): they were "
    "computed in float32 (np.float32, dtype=np.float32, or a torch tensor's default dtype); compute in float64 "
    "(Python floats, np.float64, dtype=torch.float64), which the grader compares to about 1e-7 relative",
    lambda *args, **kwargs: None)


def _numbers(value: Any) -> np.ndarray | None:
    try:
        array = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        return None
    return array if array.size and np.all(np.isfinite(array)) else None


def _float32_only(outcome: Outcome) -> bool:
    """Is a wrong answer exactly float32 numbers that agree with the expected ones to float32 precision?"""
    if outcome.status != "wrong":
        return False
    got, expected = _numbers(outcome.got), _numbers(outcome.expected)
    if got is None or expected is None or got.shape != expected.shape:
        return False
    is_float32 = bool(np.all(got.astype(np.float32).astype(np.float64) == got))
    scale = max(1.0, float(np.max(np.abs(expected))))
    return is_float32 and bool(np.all(np.abs(got - expected) <= 2e-6 * scale))


def run_checks(exercise: Exercise, box: Any, settings: GradeSettings) -> list[CheckResult]:
    """Every selected check of ``exercise`` against the submission in ``box``, in order.

    A file that cannot be loaded (a syntax error, an exception at import) is
    reported once, by the first check; the others say only that they did not run.
    """
    checks = exercise.checks
    if settings.only:
        checks = tuple(exercise.check_named(name) for name in settings.only)
    results: list[CheckResult] = []
    for check in checks:
        if results and results[0].reason == "import_error":
            runner = CheckRunner(exercise, check, box, settings)
            results.append(runner._result(FAILED, "import_error", "not run: your file could not be loaded "
                                          "(the error is shown once, under the first check)", []))
            continue
        results.append(CheckRunner(exercise, check, box, settings).run())
    return results
