"""Mutation score of the grader: every AST mutant of every reference solution in tests/solutions.

Each mutant (``tests/mutation.py``, a development tool beside the tests: constants off by one, swapped operators,
a dropped term, a shifted index, a changed axis, a changed dtype) is first compared with the reference on a seeded
sample of the exercise's domain (``EQUIVALENCE_SAMPLE`` generated cases per check plus every explicit case), in its
numbers and its documented types; those that agree everywhere are dropped as equivalent.  The rest are graded by the
grader's own checks; a mutant is killed when it loses at least one point.  The goal is a kill rate of at least 95 %
in every exercise.

    .venv/bin/python benchmarks/bench_mutation.py [EXERCISE ...] [--survivors]
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time

TESTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests")
sys.path.insert(0, TESTS)

from mutation import EQUIVALENCE_SAMPLE, EQUIVALENCE_SEED, score_exercise  # noqa: E402  (tests/mutation.py)

from reinforce_edu.grading.exercises import EXERCISES  # noqa: E402
from reinforce_edu.grading.spec import pick  # noqa: E402

SOLUTIONS = os.path.join(TESTS, "solutions")
GOAL = 0.95


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("exercises", nargs="*", help="exercise ids (default: all of them)")
    parser.add_argument("--survivors", action="store_true", help="list every surviving mutant")
    options = parser.parse_args(argv)
    chosen = [pick(EXERCISES, name) for name in options.exercises] or list(EXERCISES)
    print(f"equivalence sample: {EQUIVALENCE_SAMPLE} generated cases per check + every worked example, "
          f"seed {EQUIVALENCE_SEED}")
    print("| exercise | mutants | equivalent | killed | survived | kill rate |")
    print("|---|---:|---:|---:|---:|---:|")
    worst, total_live, total_killed, started = 1.0, 0, 0, time.monotonic()
    survivors = []
    for exercise in chosen:
        path = glob.glob(os.path.join(SOLUTIONS, f"{exercise.id}_*.py"))[0]
        with open(path, encoding="utf-8") as handle:
            score = score_exercise(exercise, handle.read())
        killed = score.count("killed") + score.count("broken")
        live = len(score.results) - score.count("equivalent")
        total_live, total_killed = total_live + live, total_killed + killed
        worst = min(worst, score.kill_rate)
        print(f"| {exercise.id} {exercise.key} | {len(score.results)} | {score.count('equivalent')} | {killed} | "
              f"{score.count('survived')} | {100 * score.kill_rate:.1f} % |", flush=True)
        survivors += [(exercise.id, r) for r in score.results if r.status == "survived"]
    print(f"| all | | | {total_killed} | {total_live - total_killed} | "
          f"{100 * total_killed / max(total_live, 1):.1f} % |")
    print(f"lowest kill rate {100 * worst:.1f} % (goal {100 * GOAL:.0f} % in every exercise); "
          f"{time.monotonic() - started:.0f} s")
    if options.survivors:
        for exercise_id, result in survivors:
            print(f"survived: {exercise_id} line {result.mutant.line} {result.mutant.kind}: "
                  f"{result.mutant.description}")
    return 0 if worst >= GOAL else 1


if __name__ == "__main__":
    sys.exit(main())
