r"""Reports: the text table a student reads, Gradescope's results.json, the instructor's CSV.

Everything in a report is built by the grader's process from its own
comparisons.  What the student's process printed appears only in the
"output of your code" block, cleaned of escape codes, truncated, and with
every line prefixed by ``| `` so that no printed line can pass for the
grader's own (a printed "TOTAL 10/10" stays visibly inside that block).

Hidden checks show their points and pass/fail in the student's view, never
their name, inputs or hint; ``show_hidden=True`` (instructors, and the
Gradescope results, whose "hidden" visibility Gradescope itself enforces)
shows them in full.
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
from dataclasses import dataclass, field
from typing import Sequence

from .engine import CheckResult
from .sandbox import clean_output
from .spec import Exercise


@dataclass
class Report:
    """The grading of one exercise file."""

    exercise: Exercise
    source: str
    results: list[CheckResult]
    output: str = ""
    replay: str = ""
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    missing: bool = False
    #: One line: official mode (how the code was contained) or practice mode.
    mode: str = ""

    @property
    def score(self) -> int:
        return sum(r.score for r in self.results)

    @property
    def max_score(self) -> int:
        return sum(r.points for r in self.results)

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.results) and not self.missing

    def __repr__(self) -> str:
        return f"<Report {self.exercise.id} {self.source}: {self.score}/{self.max_score} points>"

    # ---------------------------------------------------------------- text
    def label(self, result: CheckResult, index: int, show_hidden: bool) -> str:
        """A check's name in every report: a hidden one is "hidden check N", with its name for instructors."""
        if result.hidden:
            return f"hidden check {index + 1}" + (f" ({result.name})" if show_hidden else "")
        return result.name

    def text(self, show_hidden: bool = False) -> str:
        """The table (check, points, result), the total, then the feedback of each failed check."""
        exercise = self.exercise
        chapters = " and ".join(str(c.number) for c in exercise.chapters)
        word = "chapters" if len(exercise.chapters) > 1 else "chapter"
        lines = [f"{exercise.filename}: {exercise.title} ({word} {chapters})", f"  graded: {self.source}"]
        if self.mode:
            lines.append(f"  {self.mode}")
        labels = [self.label(r, i, show_hidden) for i, r in enumerate(self.results)]
        width = max([len(label) for label in labels] + [len("check")])
        lines.append(f"  {'check':<{width}}  {'points':>6}  result")
        for label, result in zip(labels, self.results):
            mark = "pass" if result.passed else "FAIL"
            lines.append(f"  {label:<{width}}  {f'{result.score}/{result.points}':>6}  {mark}")
        lines.append(f"  {'total':<{width}}  {f'{self.score}/{self.max_score}':>6}  "
                     + ("all checks pass" if self.passed else f"{sum(not r.passed for r in self.results)} failed"))
        for label, result in zip(labels, self.results):
            if result.passed:
                continue
            lines.append("")
            if result.hidden and not show_hidden:
                lines.append(f"FAIL {label} ({_points(result.points)}): {_hidden_summary(result)}")
                continue
            lines.append(f"FAIL {label} ({_points(result.points)}) - {result.title}")
            lines.append(f"  {result.summary}")
            lines.extend("  " + line for line in result.details)
            if result.replay and result.reason not in ("not_implemented", "missing", "import_error"):
                lines.append(f"  replay: {self.replay_command(result)}")
        if self.output.strip():
            lines.append("")
            lines.append("output of your code (stdout and stderr; shown for information, never parsed):")
            lines.append(clean_output(self.output))
        return "\n".join(lines)

    def replay_command(self, result: CheckResult) -> str:
        """The command that reruns one check: ``replay`` is a template with {check}, {seed} and {options} (the
        result's own ``--check NAME --seed SEED``, or ``--case JSON`` when the seed is an official secret's)."""
        template = self.replay or f"reinforce-edu grade {self.source} {{options}}"
        return template.format(check=result.name, seed=result.seed, options=result.replay)

    # ---------------------------------------------------------- gradescope
    def gradescope_tests(self, show_hidden: bool = True, prefix: bool = False) -> list[dict]:
        """Gradescope ``tests`` entries (name, score, max_score, status, output, visibility, number)."""
        tests = []
        for i, result in enumerate(self.results):
            name = self.label(result, i, show_hidden) + f": {result.title}" * (not result.hidden or show_hidden)
            if prefix:
                name = f"{self.exercise.id} {name}"
            if result.passed:
                output = result.summary
            elif result.hidden and not show_hidden:
                output = _hidden_summary(result)
            else:
                output = "\n".join([result.summary, *result.details]
                                   + ([f"replay: {self.replay_command(result)}"] if result.replay else []))
            tests.append({
                "name": name,
                "number": f"{self.exercise.number}.{i + 1}",
                "score": float(result.score),
                "max_score": float(result.points),
                "status": "passed" if result.passed else "failed",
                "output": output,
                "visibility": "hidden" if result.hidden else "visible",
            })
        return tests


def _points(n: int) -> str:
    return f"{n} point" + ("" if n == 1 else "s")


def _hidden_summary(result: CheckResult) -> str:
    kind = {"wrong": "a wrong result", "wrong_type": "a result of the wrong type", "error": "an exception",
            "timeout": "a timeout", "crashed": "a crash", "protocol": "a protocol violation",
            "not_implemented": "NotImplementedError",
            "missing": "a missing function", "import_error": "an import error"}.get(result.reason, "a failure")
    return f"a hidden check failed ({kind}); its input is not shown. Check the task's rules for all valid inputs."


def summary_table(reports: Sequence[Report]) -> str:
    """One line per graded exercise (its points and what failed), for the end of a report on several files."""
    width = max(len(r.exercise.filename) for r in reports)
    lines = [f"{'exercise':<{width}}  {'points':>7}  result"]
    for report in reports:
        failed = [r for r in report.results if not r.passed]
        if report.missing:
            state = "not submitted"
        elif failed and all(r.reason == "not_implemented" for r in failed):
            state = "not written yet"
        elif failed:
            state = f"{len(failed)} of {len(report.results)} checks failed"
        else:
            state = "all checks pass"
        lines.append(f"{report.exercise.filename:<{width}}  {f'{report.score}/{report.max_score}':>7}  {state}")
    return "\n".join(lines)


def total_line(reports: Sequence[Report]) -> str:
    score = sum(r.score for r in reports)
    maximum = sum(r.max_score for r in reports)
    passed = sum(r.passed for r in reports)
    return f"TOTAL {score}/{maximum} points; {passed} of {len(reports)} exercises pass every check"


def gradescope_results(reports: Sequence[Report], show_hidden: bool = True, seconds: float | None = None) -> dict:
    """A Gradescope ``results.json`` document for one or more graded exercises.

    The top-level ``score`` is the grader's own sum of the checks' scores;
    ``output`` carries the (cleaned, truncated) printed output of the student's
    code, clearly labelled.
    """
    tests = []
    for report in reports:
        tests.extend(report.gradescope_tests(show_hidden, prefix=len(reports) > 1))
    printed = [f"{r.exercise.filename}:\n{clean_output(r.output)}" for r in reports if r.output.strip()]
    output = total_line(reports)
    modes = list(dict.fromkeys(r.mode for r in reports if r.mode))
    if modes:
        output += "\n" + "\n".join(modes)
    if printed:
        output += "\n\nOutput of your code (for information):\n" + "\n".join(printed)
    document = {
        "score": float(sum(r.score for r in reports)),
        "output": output,
        "visibility": "visible",
        "stdout_visibility": "hidden",
        "tests": tests,
    }
    if seconds is not None:
        document["execution_time"] = round(seconds, 3)
    return document


def write_json(path: str, document: dict) -> None:
    """Write JSON atomically, by the grader's own process: a private temporary file in the same folder, renamed."""
    _write_atomically(path, lambda stream: (json.dump(document, stream, indent=2, ensure_ascii=False),
                                            stream.write("\n")), newline=None)


def write_csv(path: str, header: list[str], rows: list[list]) -> None:
    """Write the CSV atomically (a temporary file in the same folder, renamed into place)."""
    def write(stream):
        writer = csv.writer(stream)
        writer.writerow(header)
        writer.writerows(rows)
    _write_atomically(path, write, newline="")


def _write_atomically(path: str, write, newline: str | None) -> None:
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=directory, prefix=f".{os.path.basename(path)}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8", newline=newline) as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        try:
            os.unlink(temporary)
        except OSError:
            pass
        raise


@dataclass
class InstructorSummary:
    """What instructor mode produced: one row per student, their status and the flags to look at."""

    csv_path: str
    json_paths: dict[str, str] = field(default_factory=dict)
    rows: list[list] = field(default_factory=list)
    header: list[str] = field(default_factory=list)
    statuses: dict[str, str] = field(default_factory=dict)
    flags: dict[str, list[str]] = field(default_factory=dict)
    mode: str = ""

    def as_json(self) -> dict:
        """``grades.json``: the mode, and per student the scores, the status, the flags and the report file."""
        students = []
        for row in self.rows:
            student = row[0]
            students.append({"student": student, "scores": dict(zip(self.header[1:-2], row[1:-2])),
                             "total": row[-2], "max": row[-1], "status": self.statuses.get(student, ""),
                             "flags": self.flags.get(student, []),
                             "report": os.path.basename(self.json_paths.get(student, ""))})
        return {"mode": self.mode, "header": self.header, "students": students}

    def table(self) -> str:
        """The closing table: every student, their total and their status (and flags)."""
        lines = [self.mode] if self.mode else []
        width = max([len("student")] + [len(str(row[0])) for row in self.rows])
        lines.append(f"{'student':<{width}}  {'points':>9}  status")
        for row in self.rows:
            student = row[0]
            flags = self.flags.get(student, [])
            note = f"; {len(flags)} flag(s) for the instructor" if flags else ""
            lines.append(f"{student:<{width}}  {f'{row[-2]}/{row[-1]}':>9}  {self.statuses.get(student, '')}{note}")
            lines.extend(f"{'':<{width}}  {'':>9}    flag: {flag}" for flag in flags)
        return "\n".join(lines)
