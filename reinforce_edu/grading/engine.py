r"""Running the checks of an exercise against one submission.

Everything here runs in the grader's own process: Hypothesis generates and
shrinks the inputs, the reference computes the expected values, and the
student's return values (plain data from the sandbox) are validated,
converted and compared.  The student's code runs only in the
:class:`~reinforce_edu.grading.sandbox.Sandbox` child.

Hypothesis settings: a fixed seed per check (``Exercise.seed``; it overrides
``derandomize=True``, which is set as well), no example database, a modest
``max_examples``, no deadline (the sandbox enforces time) and every health
check off (a slow student function is the student's problem, not the
strategy's).  So the same submission always meets the same inputs: the replay
command ``--check NAME --seed SEED`` reproduces a failure exactly.

A check stops at the first timeout, crash or ``NotImplementedError`` without
shrinking (each would cost a time limit or a restart per attempt); a wrong
answer or an exception is shrunk for at most ``shrink_calls`` more calls (a
count, so the reported input does not depend on the machine's speed), and the
smallest failing input found is reported.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from hypothesis import HealthCheck, Phase, Verbosity, given
from hypothesis import seed as hypothesis_seed
from hypothesis import settings as hypothesis_settings
from hypothesis.errors import Flaky

from .outputs import WrongOutput, describe_plain
from .sandbox import CallResult, Limits, Sandbox, to_plain
from .spec import Check, Exercise, FunctionSpec, Mistake

#: Statuses of a check result.
PASSED, FAILED = "passed", "failed"


@dataclass
class GradeSettings:
    """How a submission is graded.

    Attributes
    ----------
    limits : Limits
        Per-call time limit, memory limit, ... of the student's process.
    check_budget : float
        Seconds one check may take in all (its examples, shrinking included).
    shrink_calls : int
        Calls of the student's function spent shrinking a failure; then the
        smallest failing input found so far is reported.  A count, not a time,
        so that the report does not depend on the machine's speed or load.
    shrink_budget : float
        Wall-clock safety net on shrinking (seconds), for pathologically slow machines.
    max_examples : int, optional
        Overrides every check's ``max_examples`` (for quick runs).
    only : tuple of str, optional
        Run only the checks with these names.
    seed : int, optional
        Overrides the seed of the checks that run (with ``only``: replay).
    show_hidden : bool
        Report hidden checks in full (instructors, Gradescope).
    secret : bytes, optional
        The official grade's secret: with one, the checks draw their inputs from seeds derived from it, which a
        student cannot know in advance; ``None`` (practice mode) keeps the fixed, replayable seeds.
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


@dataclass
class Outcome:
    """One call of the student's function on one case, judged."""

    case: dict
    #: "passed", "wrong", "wrong_type", "error", "timeout", "crashed", "protocol", "not_implemented" or "unavailable".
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
    reason: str  # "passed", "wrong", "wrong_type", "error", "timeout", "crashed", "not_implemented", "missing", ...
    summary: str
    details: list[str] = field(default_factory=list)
    mistake: str | None = None
    counterexample: dict | None = None
    code: list[str] = field(default_factory=list)
    seed: int | None = None
    examples_run: int = 0
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return self.status == PASSED


class _Stop(BaseException):
    """Ends a Hypothesis run at once (BaseException: Hypothesis does not catch it or shrink)."""

    def __init__(self, outcome: Outcome | None, reason: str = ""):
        super().__init__(reason)
        self.outcome = outcome
        self.reason = reason


class _Failure(Exception):
    """A failing example: Hypothesis shrinks these."""

    def __init__(self, outcome: Outcome):
        super().__init__(outcome.message)
        self.outcome = outcome


def evaluate(function: FunctionSpec, case: dict, box: Sandbox) -> Outcome:
    """Build the arguments, compute the reference, call the student, and compare (in the grader's process)."""
    args, kwargs = function.build(case)
    expected = function.reference(*args, **kwargs)
    call: CallResult = box.call(function.name, args, kwargs)
    outcome = Outcome(case, "passed", expected=expected, args=args, kwargs=kwargs, seconds=call.seconds)
    if call.status != "ok":
        outcome.traceback = call.traceback
        if call.status == "error":
            outcome.status = "not_implemented" if call.error_type == "NotImplementedError" else "error"
            if call.error_type == "MemoryError":
                call.error = f"MemoryError: your code needed more memory than the limit ({box.limits.memory_mb} MB)"
        else:
            kept = ("timeout", "crashed", "unavailable", "protocol")
            outcome.status = call.status if call.status in kept else "crashed"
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
    return outcome


class CheckRunner:
    """Runs one check of one exercise against one submission's sandbox."""

    def __init__(self, exercise: Exercise, check: Check, box: Sandbox, settings: GradeSettings):
        self.exercise, self.check, self.box, self.settings = exercise, check, box, settings
        self.failures: list[Outcome] = []
        self.first_failure: float | None = None
        self.calls_at_first_failure = 0
        self.examples_run = 0
        self.seed = settings.seed if settings.seed is not None else exercise.seed(check)

    def _evaluate(self, case: dict) -> Outcome:
        self.examples_run += 1
        outcome = evaluate(self.check.function, case, self.box)
        if outcome.status not in ("passed",):
            if len(self.failures) >= 30:
                del self.failures[5]  # keep the first ones and the most recent (smallest) ones
            self.failures.append(outcome)
            if self.first_failure is None:
                self.first_failure = time.monotonic()
                self.calls_at_first_failure = self.examples_run
        return outcome

    def run(self) -> CheckResult:
        started = time.monotonic()
        try:
            result = self._run()
        except Exception as error:  # a grader bug must cost the student nothing more than this check, and never crash
            result = self._result(FAILED, "internal_error",
                                  f"the grader failed on this check ({type(error).__name__}: {error}); "
                                  "no points were given. Please report this.", [])
        result.seconds = time.monotonic() - started
        result.examples_run = self.examples_run
        return result

    def _run(self) -> CheckResult:
        problem = self.box.start()
        if problem is not None:
            return self._unavailable(problem.message, problem.traceback)
        status = self.box.functions.get(self.check.function.name, "missing")
        if status != "ok":
            what = "is not a function" if status == "not callable" else "is not defined"
            return self._result(FAILED, "missing", f"{self.check.function.name} {what} in your file; "
                                f"write {self.check.function.signature}", [])
        if self.check.examples:
            first = None
            for case in self.check.examples:  # all of them (they are few): every wrong answer helps name the mistake
                outcome = self._evaluate(case)
                if outcome.status != "passed":
                    first = first or outcome
                    if outcome.status not in ("wrong", "wrong_type", "error"):
                        break  # a timeout or crash: do not pay for it once per example
            if first is not None:
                return self._failed(first, shrunk=False)
            return self._result(PASSED, "passed", f"{len(self.check.examples)} worked example(s) right", [])
        return self._run_property()

    def _run_property(self) -> CheckResult:
        deadline = time.monotonic() + self.settings.check_budget
        max_examples = self.settings.max_examples or self.check.max_examples

        @hypothesis_settings(max_examples=max_examples, derandomize=True, database=None, deadline=None,
                             suppress_health_check=list(HealthCheck), verbosity=Verbosity.quiet,
                             report_multiple_bugs=False, print_blob=False,
                             phases=(Phase.explicit, Phase.generate, Phase.shrink))
        @hypothesis_seed(self.seed)
        @given(self.check.strategy)
        def prop(case):
            now = time.monotonic()
            if now > deadline:
                raise _Stop(None, "budget")
            if self.first_failure is not None and (
                    self.examples_run - self.calls_at_first_failure >= self.settings.shrink_calls
                    or now - self.first_failure > self.settings.shrink_budget):
                raise _Stop(None, "shrunk enough")
            outcome = self._evaluate(case)
            if outcome.status == "passed":
                return
            if outcome.status in ("timeout", "crashed", "protocol", "not_implemented", "unavailable"):
                raise _Stop(outcome)
            raise _Failure(outcome)

        try:
            prop()
        except _Stop as stop:
            if stop.outcome is not None:
                return self._failed(stop.outcome, shrunk=False)
            if self.failures:  # the budget ran out while shrinking: the smallest failure so far
                return self._failed(self.failures[-1], shrunk=True)
            return self._result(FAILED, "timeout",
                                f"the check's time budget of {self.settings.check_budget:g} s ran out "
                                f"after {self.examples_run} inputs: your function is too slow on these tiny inputs", [])
        except _Failure as failure:
            return self._failed(failure.outcome, shrunk=True)
        except Flaky:
            outcome = self.failures[-1] if self.failures else None
            if outcome is None:
                raise
            return self._failed(outcome, shrunk=False, note="Your function gave different answers for the same input: "
                                "it must not depend on randomness or on state left over from earlier calls.")
        except BaseException as error:
            failure = _find_failure(error)
            if failure is not None:
                return self._failed(failure.outcome, shrunk=True)
            raise
        return self._result(PASSED, "passed", f"{self.examples_run} generated inputs right", [])

    # ------------------------------------------------------------ reporting
    def _result(self, status, reason, summary, details, **extra) -> CheckResult:
        check = self.check
        return CheckResult(self.exercise.id, check.name, check.title, check.points,
                           check.points if status == PASSED else 0, check.hidden, status, reason, summary, details,
                           seed=self.seed if check.strategy is not None else None, **extra)

    def _unavailable(self, message: str, trace: str) -> CheckResult:
        details = [line for line in trace.strip().splitlines()] if trace.strip() else []
        return self._result(FAILED, "import_error", f"your file could not be loaded: {message}", details)

    def _failed(self, outcome: Outcome, shrunk: bool, note: str = "") -> CheckResult:
        check, function = self.check, self.check.function
        reason = outcome.status
        if reason == "not_implemented":
            summary = f"{function.name} is not written yet (it raises NotImplementedError)"
        elif reason == "unavailable":
            return self._unavailable(outcome.message, "")
        elif reason == "timeout":
            summary = f"timed out: {outcome.message}"
        elif reason == "crashed":
            summary = f"your process died: {outcome.message}"
        elif reason == "protocol":
            summary = f"your process broke the grader's protocol: {outcome.message}"
        elif reason == "error":
            summary = f"raised {outcome.message}"
        elif reason == "wrong_type":
            summary = f"wrong type of result: {outcome.message}"
        else:
            summary = f"wrong result: {outcome.message}"
        details: list[str] = []
        code = function.code(outcome.case)
        if reason != "not_implemented":
            shrunk_label = "smallest failing input (shrunk by Hypothesis)"
            default = shrunk_label if shrunk and check.strategy is not None else "failing input"
            label = {"timeout": "the input that timed out", "crashed": "the input it was running",
                     "protocol": "the input it was running"}.get(reason, default)
            details.append(f"{label}, as code you can run:")
            details.extend("    " + line for line in code)
            if reason in ("wrong", "wrong_type"):
                details.append(f"expected: {function.output.show(outcome.expected)}")
                got = function.output.show(outcome.got) if outcome.got is not None else describe_plain(outcome.plain)
                details.append(f"got:      {got}")
            if reason == "error" and outcome.traceback.strip():
                details.append("traceback (your code):")
                details.extend("    " + line for line in outcome.traceback.rstrip().splitlines()[-12:])
        mistake = self._recognise() if reason in ("wrong", "wrong_type") else None
        if mistake is not None:
            details.append(f"recognised mistake: {mistake.description}")
        if note:
            details.append(note)
        details.append(f"rule: {check.hint}")
        details.append(f"read: {check.chapter.link(check.anchor)}")
        return self._result(FAILED, reason, summary, details, mistake=mistake.key if mistake else None,
                            counterexample=outcome.case, code=code)

    def _recognise(self) -> Mistake | None:
        """The known mistake that reproduces the student's output on every wrong answer seen.

        Shrunk inputs are small, and on small inputs two mistakes can give the
        same numbers (with two samples, ddof=0 and dividing by n agree).  When
        several candidates remain, a short probe run on fresh inputs of the same
        check (seed + 1) keeps only the candidates that still reproduce the
        student's answers where the candidates disagree with each other.
        """
        wrong = [o for o in self.failures if o.status in ("wrong", "wrong_type")]
        if not wrong:
            return None
        function = self.check.function
        sample = wrong[:5] + wrong[-10:] if len(wrong) > 15 else wrong
        candidates = [m for m in function.mistakes if all(_reproduces(function, m, o) for o in sample)]
        if len(candidates) > 1 and self.check.strategy is not None:
            candidates = self._probe(candidates)
        if not candidates and all(_float32_only(o) for o in sample):
            return FLOAT32_PRECISION
        return candidates[0] if candidates else None

    def _probe(self, candidates: list[Mistake]) -> list[Mistake]:
        function = self.check.function
        remaining = list(candidates)
        stop_at = time.monotonic() + 2.0

        @hypothesis_settings(max_examples=30, derandomize=True, database=None, deadline=None,
                             suppress_health_check=list(HealthCheck), verbosity=Verbosity.quiet,
                             phases=(Phase.generate,))
        @hypothesis_seed(self.seed + 1)
        @given(self.check.strategy)
        def probe(case):
            if len(remaining) <= 1 or time.monotonic() > stop_at:
                raise _Stop(None, "done")
            args, kwargs = function.build(case)
            answers = []
            for mistake in remaining:
                try:
                    answers.append(_as_plain(mistake.variant(*args, **kwargs)))
                except Exception:
                    answers.append(None)
            if all(a == answers[0] for a in answers):
                return
            outcome = evaluate(function, case, self.box)
            if outcome.status not in ("wrong", "wrong_type"):
                return
            remaining[:] = [m for m in remaining if _reproduces(function, m, outcome)]

        try:
            probe()
        except _Stop:
            pass
        except Exception:
            return candidates
        return remaining


def _reproduces(function: FunctionSpec, mistake: Mistake, outcome: Outcome) -> bool:
    """Does the wrong variant give the same (plain) answer the student gave on this input?"""
    try:
        value = mistake.variant(*outcome.args, **outcome.kwargs)
        plain = _as_plain(value)
    except Exception:
        return False
    output = function.output
    try:
        mine = output.read(plain, outcome.expected)
    except WrongOutput as error:
        return outcome.status == "wrong_type" and _same_problem(str(error), outcome.message)
    if outcome.status != "wrong":
        return False
    return output.agrees(mine, outcome.got)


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


def _same_problem(a: str, b: str) -> bool:
    return a.split(":")[0] == b.split(":")[0]


def _as_plain(value: Any) -> Any:
    """A trusted (grader-computed) value as the same plain data a child would send."""
    return to_plain(value)


def _find_failure(error: BaseException) -> _Failure | None:
    """A _Failure inside an exception group (Hypothesis may wrap it)."""
    if isinstance(error, _Failure):
        return error
    for inner in getattr(error, "exceptions", ()):
        found = _find_failure(inner)
        if found is not None:
            return found
    return None


def run_checks(exercise: Exercise, box: Sandbox, settings: GradeSettings) -> list[CheckResult]:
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

