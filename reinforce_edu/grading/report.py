r"""Reports: the text table a student reads, Gradescope's results.json, the instructor's CSV.

Everything in a report is built by the grader's process from its own
comparisons.  What the student's process printed appears only in the
"output of your code" block, cleaned of escape codes, truncated, and with
every line prefixed by ``| `` so that no printed line can pass for the
grader's own (a printed "TOTAL 10/10" stays visibly inside that block).

Hidden checks show their points and pass/fail in the student's view, never
their name, inputs or hint; ``show_hidden=True`` (instructors, and the
Gradescope results, whose "hidden" visibility Gradescope itself enforces)
shows them in full.  Text that comes from a student (names, exception
messages, type names) has its control characters removed before it reaches
a terminal or a file (:func:`clean_text`), and no CSV cell can start a formula
(:func:`safe_cell`).
"""

from __future__ import annotations

import csv
import json
import os
import re
import tempfile
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:  # types only: this module imports nothing of the grader at run time (the sandbox uses it)
    from .engine import CheckResult
    from .spec import Exercise

def clean_output(text: str, max_lines: int = 30, max_chars: int = 3000) -> str:
    """The child's output made safe to show: escape codes removed, truncated, each line prefixed ``| ``."""
    text = clean_text(text)
    lines = []
    for line in text.splitlines():  # runs of one repeated line shown once, with a count
        if lines and line == lines[-1][0]:
            lines[-1][1] += 1
        else:
            lines.append([line, 1])
    lines = [line if count == 1 else f"{line}   [printed {count} times in a row]" for line, count in lines]
    truncated = len(lines) > max_lines or len(text) > max_chars
    shown, size = [], 0
    for line in lines[:max_lines]:
        line = line[:200]
        size += len(line)
        if size > max_chars:
            break
        shown.append("| " + line)
    if truncated:
        shown.append(f"| ... (output truncated; {len(lines)} line{'' if len(lines) == 1 else 's'} in all)")
    return "\n".join(shown)



_ESCAPES = re.compile(r"\x1b(\[[0-9;?]*[ -/]*[@-~]|\][^\x07\x1b]*(\x07|\x1b\\)?|[@-_])|[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def clean_text(text: str) -> str:
    """``text`` without terminal escape sequences and control characters (newlines and tabs kept); what UTF-8
    cannot hold (a lone surrogate from a file name that is not UTF-8) shown as ``\\udcff``."""
    text = str(text).encode("utf-8", "backslashreplace").decode("utf-8")
    return _ESCAPES.sub("", text.replace("\r\n", "\n").replace("\r", "\n"))


def safe_cell(value):
    """A CSV cell that no spreadsheet reads as a formula: text starting with = + - @, a tab or CR gets a quote."""
    if not isinstance(value, str):
        return value
    text = " ".join(clean_text(value).split("\n"))
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") or value[:1] in ("\t", "\r") else text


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
    #: Lines under the mode: the secret of the hidden inputs, files not graded, a refusal, ...
    notes: list[str] = field(default_factory=list)
    #: What the instructor should look at (the static scan, and what the sandbox's guard saw).
    flags: list[str] = field(default_factory=list)
    #: Set when the grader, not the student's code, failed (the sandbox did not start, a file unreadable...).
    grader_error: str = ""
    #: An official grade for credit: what the student's code printed (which can carry the hidden inputs it was
    #: called with) is for the instructor only, never in a student's view.
    private_output: bool = False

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
        lines = [f"{exercise.filename}: {exercise.title} ({word} {chapters})",
                 f"  {'not graded' if self.missing else 'graded'}: {self.source}"]
        lines += [f"  {line}" for line in [self.mode, *self.notes] if line]
        if self.grader_error:
            lines.append(f"  GRADER ERROR: {self.grader_error} (not your code's fault; no grade was given)")
        if show_hidden:
            lines += [f"  flagged for the instructor: {flag}" for flag in self.flags]
        labels = [self.label(r, i, show_hidden) for i, r in enumerate(self.results)]
        width = max([len(label) for label in labels] + [len("check")])
        lines.append(f"  {'check':<{width}}  {'points':>6}  result")
        for label, result in zip(labels, self.results):
            mark = "pass" if result.passed else "grader error" if self.grader_error else "FAIL"
            lines.append(f"  {label:<{width}}  {f'{result.score}/{result.points}':>6}  {mark}")
        state = "all checks pass" if self.passed else f"{sum(not r.passed for r in self.results)} failed"
        lines.append(f"  {'total':<{width}}  {f'{self.score}/{self.max_score}':>6}  {state}" if not self.grader_error
                     else f"  {'total':<{width}}  {'-':>6}  no grade (grader error)")
        for label, result in zip(labels, self.results):
            if result.passed or self.grader_error:  # the grader error, said once above, is all there is to say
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
        shown = []
        for line in lines:  # a newline in a student's text (a message, a type name) continues, visibly, its line
            first, *rest = clean_text(line).split("\n")
            shown += [first, *(f"{' ' * (len(first) - len(first.lstrip(' ')))}| {part}" for part in rest)]
        if self.output.strip() and self.private_output and not show_hidden:
            shown += ["", PRIVATE_OUTPUT]
        elif self.output.strip():
            shown += ["", "output of your code (stdout and stderr; shown for information, never parsed):",
                      clean_output(self.output)]
        return "\n".join(shown)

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
                "output": clean_text(output),
                "visibility": "hidden" if result.hidden else "visible",
            })
        return tests


#: What a student reads instead of their printed output in an official grade.
PRIVATE_OUTPUT = ("output of your code: not shown in an official grade (it could carry the hidden inputs); "
                  "your instructor has it, and the practice grade shows it")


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
        if report.grader_error:
            state = "no grade (grader error)"
        elif report.missing:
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
    errors = [r.exercise.id for r in reports if r.grader_error]
    if errors:
        return f"TOTAL: no grade (grader error in {', '.join(errors)}; not the code's fault)"
    score = sum(r.score for r in reports)
    maximum = sum(r.max_score for r in reports)
    passed = sum(r.passed for r in reports)
    return f"TOTAL {score}/{maximum} points; {passed} of {len(reports)} exercises pass every check"


def gradescope_results(reports: Sequence[Report], show_hidden: bool = True, seconds: float | None = None) -> dict:
    """A Gradescope ``results.json`` document for one or more graded exercises.

    The top-level ``score`` is the grader's own sum of the checks' scores;
    ``output`` carries the (cleaned, truncated) printed output of the student's
    code, clearly labelled, except in an official grade (``private_output``):
    there it is only in a hidden test (instructors only; with ``show_hidden``),
    since Gradescope shows the top-level ``output`` to the student.
    """
    tests = []
    for report in reports:
        tests.extend(report.gradescope_tests(show_hidden, prefix=len(reports) > 1))
    printed = [f"{r.exercise.filename}:\n{clean_output(r.output)}" for r in reports if r.output.strip()]
    private = any(r.private_output for r in reports)
    output = total_line(reports)
    errors = [f"GRADER ERROR ({r.exercise.id}): {r.grader_error}; no grade" for r in reports if r.grader_error]
    lines = list(dict.fromkeys([*errors, *(line for r in reports for line in [r.mode, *r.notes] if line)]))
    if lines:
        output += "\n" + "\n".join(lines)
    flags = [f"{r.exercise.id}: {flag}" for r in reports for flag in r.flags]
    if flags and show_hidden:  # for instructors only: Gradescope never shows a hidden test to students
        tests.append({"name": "flags for the instructor", "score": 0.0, "max_score": 0.0, "status": "failed",
                      "output": clean_text("\n".join(flags)), "visibility": "hidden"})
    if printed and private and show_hidden:
        tests.append({"name": "output of the student's code (for the instructor)", "score": 0.0, "max_score": 0.0,
                      "status": "passed", "output": clean_text("\n".join(printed)), "visibility": "hidden"})
    if printed:
        output += "\n\n" + (PRIVATE_OUTPUT if private else "Output of your code (for information):\n"
                            + "\n".join(printed))
    document = {
        "score": float(sum(r.score for r in reports)),  # dropped below on a grader error: never a 0 to record
        "output": clean_text(output),
        "visibility": "visible",
        "stdout_visibility": "hidden",
        "tests": tests,
    }
    if seconds is not None:
        document["execution_time"] = round(seconds, 3)
    if any(r.grader_error for r in reports):
        del document["score"]
    return document


def write_json(path: str, document: dict) -> None:
    """Write JSON atomically, by the grader's own process: a private temporary file in the same folder, renamed."""
    _write_atomically(path, lambda stream: (json.dump(document, stream, indent=2, ensure_ascii=False),
                                            stream.write("\n")), newline=None)


def remove_results(path: str) -> None:
    """Remove the results file at ``path``, if there is one: a grader error leaves none, so that no score is recorded
    (Gradescope sums the tests' scores when ``"score"`` is absent, so any file would record a 0)."""
    if os.path.lexists(path):
        os.remove(path)


def write_csv(path: str, header: list[str], rows: list[list]) -> None:
    """Write the CSV atomically (a temporary file in the same folder, renamed into place); no cell is a formula."""
    def write(stream):
        writer = csv.writer(stream)
        writer.writerow([safe_cell(cell) for cell in header])
        writer.writerows([safe_cell(cell) for cell in row] for row in rows)
    _write_atomically(path, write, newline="")


def _write_atomically(path: str, write, newline: str | None) -> None:
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=directory, prefix=f".{os.path.basename(path)}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8", errors="backslashreplace", newline=newline) as stream:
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
    """What a batch produced: one row per student (scores, total, maximum, status, flags) and the class summary.

    ``scores[student][exercise id]`` is ``None`` where the grader failed (a grader error is never a 0).
    """

    out: str
    exercises: list
    mode: str = ""
    scores: dict[str, dict] = field(default_factory=dict)
    maxima: dict[str, int] = field(default_factory=dict)
    statuses: dict[str, str] = field(default_factory=dict)
    flags: dict[str, list[str]] = field(default_factory=dict)
    json_paths: dict[str, str] = field(default_factory=dict)
    checks: dict[str, dict] = field(default_factory=dict)

    @property
    def csv_path(self) -> str:
        return os.path.join(self.out, "grades.csv")

    @property
    def header(self) -> list[str]:
        return ["student", *(e.id for e in self.exercises), "total", "max", "status", "flags"]

    @property
    def rows(self) -> list[list]:
        """A row per student; a grader error leaves its cell and the total empty, never 0."""
        rows = []
        for student, scores in self.scores.items():
            cells = [scores.get(e.id) for e in self.exercises]
            total = "" if None in cells else sum(cells)
            rows.append([student, *("" if c is None else c for c in cells), total,
                         sum(self.maxima.get(e.id, e.max_points) for e in self.exercises), self.statuses[student],
                         "; ".join(self.flags.get(student, []))])
        return rows

    def record(self, student: str, results: dict) -> None:
        """Count one student's check results (``{exercise id: [(check name, points, passed or None)]}``)."""
        for exercise_id, checks in results.items():
            for name, points, passed in checks:
                tally = self.checks.setdefault((exercise_id, name), {"points": points, "passed": 0, "failed": 0,
                                                                     "not submitted": 0, "grader error": 0})
                tally["passed" if passed is True else "failed" if passed is False else passed] += 1

    def write(self, documents: dict[str, dict], feedback: dict[str, dict]) -> None:
        """grades.csv, summary.csv, grades.json, one JSON per student and a student-safe copy in feedback/."""
        for student, document in documents.items():
            write_json(self.json_paths[student], document)
            name = os.path.basename(self.json_paths[student])
            write_json(os.path.join(self.out, "feedback", name), feedback[student])
            _write_atomically(os.path.join(self.out, "feedback", name[:-5] + ".txt"),
                              lambda stream, s=student: stream.write(feedback[s].get("text", "") + "\n"), newline=None)
        write_json(os.path.join(self.out, "grades.json"), self.as_json())
        write_csv(self.csv_path, self.header, self.rows)
        summary = [[exercise_id, name, tally["points"], tally["passed"], tally["failed"], tally["not submitted"],
                    tally["grader error"]] for (exercise_id, name), tally in self.checks.items()]
        write_csv(os.path.join(self.out, "summary.csv"),
                  ["exercise", "check", "points", "passed", "failed", "not submitted", "grader error"], summary)

    def as_json(self) -> dict:
        """``grades.json``: the mode, and per student the scores, the status, the flags and the report file."""
        students = [{"student": row[0], "scores": dict(zip([e.id for e in self.exercises], row[1:-4])),
                     "total": row[-4], "max": row[-3], "status": clean_text(row[-2]),
                     "flags": [clean_text(f) for f in self.flags.get(row[0], [])],
                     "report": os.path.basename(self.json_paths.get(row[0], ""))} for row in self.rows]
        return {"mode": self.mode, "header": self.header, "students": students}

    def table(self) -> str:
        """The closing table: every student, their total and their status (and flags); safe for a terminal."""
        lines = self.mode.split("\n") if self.mode else []
        names = {student: clean_text(student).replace("\n", " ") for student in self.scores}
        width = max([len("student")] + [len(name) for name in names.values()])
        lines.append(f"{'student':<{width}}  {'points':>9}  status")
        for row in self.rows:
            student, flags = row[0], self.flags.get(row[0], [])
            note = f"; {len(flags)} flag(s) for the instructor" if flags else ""
            lines.append(f"{names[student]:<{width}}  {f'{row[-4]}/{row[-3]}':>9}  {row[-2]}{note}")
            lines.extend(f"{'':<{width}}  {'':>9}    flag: {flag}" for flag in flags)
        return "\n".join(clean_text(line).replace("\n", " ") for line in lines)
