r"""What an exercise is, as data: functions to write, checks with points, known mistakes.

An :class:`Exercise` is one starter file in ``exercises/``.  It asks for one or
more functions (:class:`FunctionSpec`); each is graded by several
:class:`Check`\ s, and each check is worth points, so that a failed check
points at one rule of the task.  A check either runs fixed ``examples`` (the
worked numbers of the book) or a Hypothesis ``strategy`` that generates small
inputs; either way an input is a *case*, a dict of plain data (lists, numbers,
strings) that the function spec turns into the arguments (``build``) and into
Python code a student can paste to replay it (``code``).

A :class:`Mistake` is a known-wrong variant of the reference (the sign of the
loss flipped, :math:`r_t` used instead of :math:`G_t`, ...).  When a check
fails, the grader computes every variant on the failing inputs; a variant that
reproduces the student's numbers on all of them is named in the feedback.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from .outputs import Output

#: Where the book's pages are built (the links in the feedback point there).
BOOK_HTML = "book/_build/html/chapters"


@dataclass(frozen=True)
class Chapter:
    """A chapter of the book: its number, file name (without suffix) and title."""

    number: int
    slug: str
    title: str

    @property
    def html(self) -> str:
        """The built page, relative to the repository root."""
        return f"{BOOK_HTML}/{self.slug}.html"

    @property
    def source(self) -> str:
        """The MyST source of the page."""
        return f"book/chapters/{self.slug}.md"

    def link(self, anchor: str | None = None) -> str:
        """``chapter N, "Title" (book/_build/html/chapters/NN_slug.html#anchor)``."""
        target = self.html + (f"#{anchor}" if anchor else "")
        return f'chapter {self.number}, "{self.title}" ({target})'


#: The chapters of book/_toc.yml, in order; each title is the page's heading in ASCII, up to its first colon
#: (tests/test_grading.py checks the table against _toc.yml and the pages).
CHAPTERS: dict[int, Chapter] = {
    chapter.number: chapter
    for chapter in (
        Chapter(1, "01_rl_problem", "RL is a different kind of learning problem"),
        Chapter(2, "02_mdp", "The Markov decision process"),
        Chapter(3, "03_trajectories_returns", "Trajectories and returns"),
        Chapter(4, "04_values_bellman", "Values and the Bellman equation"),
        Chapter(5, "05_general_bellman", "The general Bellman equation and expectations"),
        Chapter(6, "06_v_versus_q", "V versus Q"),
        Chapter(7, "07_neural_stochastic", "Why neural networks, and why stochastic policies"),
        Chapter(8, "08_policy", "The policy pi_theta"),
        Chapter(9, "09_objective_trajectory", "The objective from one trajectory"),
        Chapter(10, "10_objective_expectation", "The objective as an expectation"),
        Chapter(11, "11_training_loop", "The REINFORCE training loop"),
        Chapter(12, "12_gradient_flow", "How the gradient flows"),
        Chapter(13, "13_variance", "Reward-to-go, baselines and variance"),
        Chapter(14, "14_surrogate", "What the notes' J really is"),
        Chapter(15, "15_language_models", "From grid worlds to language models"),
        Chapter(16, "16_trl", "The same algorithm in TRL"),
        Chapter(17, "17_distributed", "GRPO on several processes"),
    )
}


@dataclass(frozen=True)
class Mistake:
    """A classic wrong answer, recognised by reproducing it.

    Attributes
    ----------
    key : str
        Short name used in reports and tests (``"sign"``, ``"r_t_instead_of_G_t"``).
    description : str
        What the submission did, in the book's notation, and what it should do.
    variant : callable
        The wrong computation; same arguments as the reference.
    """

    key: str
    description: str
    variant: Callable[..., Any]


@dataclass(frozen=True)
class FunctionSpec:
    """One function a student writes.

    Attributes
    ----------
    name : str
        The function's name in the starter file.
    signature : str
        How it is called, for messages (``"discounted_returns(rewards, gamma)"``).
    build : callable
        ``build(case) -> (args, kwargs)``: the arguments of one call, built from a case.
    code : callable
        ``code(case) -> list of str``: Python lines that build the same arguments
        and make the call, so a student can replay a failing input.
    reference : callable
        The correct answer, computed in the grader's process only.
    output : Output
        How the return value is read and compared.
    mistakes : tuple of Mistake
        Known-wrong variants, most specific first.
    """

    name: str
    signature: str
    build: Callable[[dict], tuple[tuple, dict]]
    code: Callable[[dict], list[str]]
    reference: Callable[..., Any]
    output: Output
    mistakes: tuple[Mistake, ...] = ()


@dataclass(frozen=True)
class Check:
    """One graded property of one function.

    Attributes
    ----------
    name : str
        Identifier, unique within the exercise (``--check NAME`` reruns it).
    title : str
        One line: what the check tests.
    points : int
        What passing it is worth.
    function : FunctionSpec
    hint : str
        The rule the check tests, in the book's notation (shown on failure).
    chapter : Chapter
        Where the rule is explained.
    examples : tuple of dict
        Fixed cases (for example the notes' worked numbers); or
    strategy : hypothesis strategy, optional
        Generates cases; the grader shrinks a failing one to the smallest it finds.
    max_examples : int
        Examples Hypothesis tries (before shrinking).
    hidden : bool
        Counted in the score, but its name, inputs and hint are not shown to the student.
    anchor : str, optional
        Section anchor on the chapter page.
    """

    name: str
    title: str
    points: int
    function: FunctionSpec
    hint: str
    chapter: Chapter
    examples: tuple[dict, ...] = ()
    strategy: Any = None
    max_examples: int = 40
    hidden: bool = False
    anchor: str | None = None

    def __post_init__(self) -> None:
        if (self.strategy is None) == (not self.examples):
            raise ValueError(f"check {self.name!r} needs exactly one of examples= or strategy=")
        if self.points <= 0:
            raise ValueError(f"check {self.name!r} must be worth a positive number of points, got {self.points}")

    @property
    def kind(self) -> str:
        """``"examples"`` or ``"property"``."""
        return "examples" if self.examples else "property"


@dataclass(frozen=True)
class Exercise:
    """One starter file of ``exercises/`` and its checks.

    Attributes
    ----------
    number : int
        1 to 17; the file is ``exercises/ex{number:02d}_{slug}.py``.
    slug : str
        File name after the number (``"trajectory_probability"``).
    key : str
        The name ``check(key, ...)`` takes in a notebook.
    title : str
    chapters : tuple of Chapter
    functions : tuple of FunctionSpec
    checks : tuple of Check
    """

    number: int
    slug: str
    key: str
    title: str
    chapters: tuple[Chapter, ...]
    functions: tuple[FunctionSpec, ...]
    checks: tuple[Check, ...] = field(default=())

    def __post_init__(self) -> None:
        names = [check.name for check in self.checks]
        if len(set(names)) != len(names):
            raise ValueError(f"exercise {self.id} has repeated check names: {names}")

    @property
    def id(self) -> str:
        """``"ex03"``."""
        return f"ex{self.number:02d}"

    @property
    def filename(self) -> str:
        """``"ex03_trajectory_probability.py"``."""
        return f"{self.id}_{self.slug}.py"

    @property
    def function_names(self) -> tuple[str, ...]:
        return tuple(function.name for function in self.functions)

    @property
    def max_points(self) -> int:
        return sum(check.points for check in self.checks)

    def check_named(self, name: str) -> Check:
        """The check called ``name`` (the valid names are listed when it does not exist)."""
        for check in self.checks:
            if check.name == name:
                return check
        raise ValueError(f"exercise {self.id} has no check {name!r}; its checks are {[c.name for c in self.checks]}")

    def seed(self, check: Check) -> int:
        """The fixed Hypothesis seed of a check: the same inputs on every run and every machine."""
        return zlib.crc32(f"{self.id}/{check.name}".encode()) % 1_000_000


def pick(exercises: Sequence[Exercise], name: str) -> Exercise:
    """Find an exercise by id (``"ex03"``, ``"3"``), key, slug, file name or function name."""
    text = str(name).strip()
    if text.endswith(".py"):
        text = text[:-3]
    for exercise in exercises:
        if text in (exercise.id, exercise.key, exercise.slug, exercise.filename[:-3], str(exercise.number)):
            return exercise
    for exercise in exercises:
        if text in exercise.function_names:
            return exercise
    valid = ", ".join(f"{e.id} ({e.key})" for e in exercises)
    raise ValueError(f"unknown exercise {name!r}; valid exercises are {valid}")
