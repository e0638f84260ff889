r"""What an exercise is, as data: functions to write, their parameters, checks with points, known mistakes.

An :class:`Exercise` is one starter file in ``exercises/``.  It asks for one or
more functions (:class:`FunctionSpec`); each is graded by several
:class:`Check`\ s, and each check is worth points, so that a failed check
points at one rule of the task.  A check runs its explicit ``examples`` (the
worked numbers of the book, and the boundaries of the task) and the cases its
``generator`` draws (:mod:`~reinforce_edu.grading.domains`); either way an input
is a *case*, a dict of plain data (lists, numbers, strings) that the function
spec turns into the arguments, of the types the task states (:class:`Param`:
``build``), and into Python code a student can paste to replay it (``code``).

A :class:`Mistake` is a known-wrong variant of the reference (the sign of the
loss flipped, :math:`r_t` used instead of :math:`G_t`, ...).  When a check
fails, the grader computes every variant on the failing inputs; a variant that
reproduces the student's numbers on all of them is named in the feedback.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from .cases import lit, policy_code, preamble, world_code, world_imports
from .domains import build_world, case_seed, policy_from_weights
from .outputs import Output, Returns

if TYPE_CHECKING:  # imported where a trajectory is built (below): the grader starts without the MDP and scipy
    from ..trajectories import Trajectory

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
        The wrong computation; same arguments as the reference.  Where the mistake gives no definite answer (its
        iteration never converges, so what a submission returns depends on where it stops), it raises
        :class:`NoDefiniteAnswer`, and that input neither shows the mistake nor rules it out.
    """

    key: str
    description: str
    variant: Callable[..., Any]


class NoDefiniteAnswer(Exception):
    """Raised by a :class:`Mistake`'s variant on an input where the mistake has no one answer to compare with."""


#: How a :class:`Param` turns its entry of a case into an argument.
KINDS = ("value", "array", "world", "policy", "trajectory")


@dataclass(frozen=True)
class Param:
    """One parameter of a graded function: how its entry of a case becomes the argument the task documents.

    Attributes
    ----------
    name : str
        The parameter's name (the variable in the replay code).
    kind : str
        ``"value"`` (a number, bool or ``None``, passed as it is), ``"array"`` (a sequence of numbers: see
        ``containers``), ``"world"`` (a world spec, passed as its :class:`~reinforce_edu.mdp.TabularMDP`),
        ``"policy"`` (integer weights, passed as a numpy array of probabilities (S, A)) or ``"trajectory"`` (a
        :class:`~reinforce_edu.trajectories.Trajectory` from the case's ``states`` and ``actions``).
    key : str, optional
        The case's entry (default: ``name``).
    containers : tuple of str
        What the task allows for an array: ``"ndarray"`` (a numpy array of ``dtype``), ``"list"`` (nested lists, ints
        kept as ints) or ``"tuple"``.  With several, each case says which one in ``case["types"][name]`` (the
        engine cycles through all of them), the first by default.
    dtype : str
        The numpy dtype of an ``"ndarray"`` (``"float"`` or ``"bool"``).
    keyword : bool
        Passed by keyword.
    """

    name: str
    kind: str = "value"
    key: str | None = None
    containers: tuple[str, ...] = ("ndarray",)
    dtype: str = "float"
    keyword: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"parameter {self.name!r}: kind must be one of {KINDS}, got {self.kind!r}")

    @property
    def entry(self) -> str:
        return self.key or self.name

    def container(self, case: dict) -> str:
        return case.get("types", {}).get(self.name, self.containers[0])

    def build(self, case: dict) -> Any:
        value = case[self.entry]
        if self.kind == "world":
            return build_world(value)
        if self.kind == "policy":
            return policy_from_weights(value)
        if self.kind == "trajectory":
            return _trajectory(case)
        if self.kind == "array" and value is not None:
            container = self.container(case)
            if container == "ndarray":
                return np.array(value, dtype=self.dtype)
            return tuple(value) if container == "tuple" else _copy(value)
        return value

    def lines(self, case: dict) -> list[str]:
        """The replay lines that build this argument (none for a value shown inline)."""
        value = case[self.entry]
        if self.kind == "world":
            return world_code(value, self.name)
        if self.kind == "policy":
            return policy_code(value, self.name)
        if self.kind == "trajectory":
            t = _trajectory(case)
            return [f"{self.name} = Trajectory(states={lit(t.states)}, actions={lit(t.actions)}, "
                    f"rewards={lit(t.rewards)})"]
        if self.kind == "array" and value is not None:
            container = self.container(case)
            if container == "ndarray":
                dtype = ", dtype=bool" if self.dtype == "bool" else ", dtype=float" if _has_int(value) else ""
                return [f"{self.name} = np.array({lit(value)}{dtype})"]
            return [f"{self.name} = {lit(tuple(value)) if container == 'tuple' else lit(value)}"]
        return []

    def shown(self, case: dict) -> str:
        """How the call shows this argument: its variable, or the value itself."""
        value = case[self.entry]
        inline = self.kind == "value" or (self.kind == "array" and value is None)
        text = lit(value) if inline else self.name
        return f"{self.name}={text}" if self.keyword else text


def _has_int(value: Any) -> bool:
    """Does plain data hold an int (then ``np.array`` needs ``dtype=float`` to build the float array graded)?"""
    if isinstance(value, list):
        return any(_has_int(v) for v in value)
    return isinstance(value, int) and not isinstance(value, bool)


def _copy(value: Any) -> Any:
    return [_copy(v) for v in value] if isinstance(value, list) else value


def _trajectory(case: dict) -> Trajectory:
    # here, not at the top: an exercise that builds no world grades without loading the MDP (and scipy)
    from ..trajectories import Trajectory

    mdp = build_world(case["world"])
    states, actions = case["states"], case["actions"]
    rewards = [float(mdp.rewards[states[t], actions[t], states[t + 1]]) for t in range(len(actions))]
    return Trajectory(tuple(states), tuple(actions), tuple(rewards), terminated=bool(mdp.terminal[states[-1]]))


@dataclass(frozen=True)
class FunctionSpec:
    """One function a student writes.

    Attributes
    ----------
    name : str
        The function's name in the starter file.
    signature : str
        How it is called, for messages (``"discounted_returns(rewards, gamma)"``).
    params : tuple of Param
        Its parameters, in order: how a case becomes the arguments (:meth:`build`) and replay code (:meth:`code`).
    reference : callable
        The correct answer, computed in the grader's process only.
    output : Output
        How the return value is read and compared.
    returns : Returns
        The result's documented type (judged by the exercise's ``contract`` check).
    mistakes : tuple of Mistake
        Known-wrong variants, most specific first.
    note : callable, optional
        ``note(case)``: a comment for the call line of the replay code.
    """

    name: str
    signature: str
    params: tuple[Param, ...]
    reference: Callable[..., Any]
    output: Output
    returns: Returns
    mistakes: tuple[Mistake, ...] = ()
    note: Callable[[dict], str] | None = None

    def build(self, case: dict) -> tuple[tuple, dict]:
        """``(args, kwargs)`` of one call, of the types the task documents."""
        args = tuple(p.build(case) for p in self.params if not p.keyword)
        return args, {p.name: p.build(case) for p in self.params if p.keyword}

    def code(self, case: dict) -> list[str]:
        """Python lines that build the same arguments and make the call (a student can replay a failure)."""
        lines, names, numpy = [], set(), False
        for p in self.params:
            lines.extend(p.lines(case))
            if p.kind == "world":
                names |= world_imports(case[p.entry])
                numpy |= case[p.entry]["kind"] == "tabular"
            elif p.kind == "policy" or (p.kind == "array" and case[p.entry] is not None
                                        and p.container(case) == "ndarray"):
                numpy = True
            if p.kind == "trajectory":
                names.add("Trajectory")
        call = f"{self.name}({', '.join(p.shown(case) for p in self.params)})"
        note = self.note(case) if self.note is not None else ""
        return preamble(names, numpy) + lines + [call + (f"  # {note}" if note else "")]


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
        Explicit cases, always run: the notes' worked numbers, and the boundaries of the rule.
    generator : callable, optional
        ``generator(d) -> case`` (:class:`~reinforce_edu.grading.domains.Draw`): ``count`` generated cases, a
        failing one shrunk to the smallest found.
    count : int
        Generated cases (before shrinking).
    hidden : bool
        Counted in the score, but its name, inputs and hint are not shown to the student.
    contract : bool
        Judges the documented types instead of the numbers: the result's type (``function.returns``) and the
        caller's arrays left unchanged by the call.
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
    generator: Callable[[Any], dict] | None = None
    count: int = 20
    hidden: bool = False
    contract: bool = False
    anchor: str | None = None

    def __post_init__(self) -> None:
        if self.generator is None and not self.examples:
            raise ValueError(f"check {self.name!r} needs examples= or a generator=")
        if self.points <= 0:
            raise ValueError(f"check {self.name!r} must be worth a positive number of points, got {self.points}")


@dataclass(frozen=True)
class Exercise:
    """One starter file of ``exercises/`` and its checks.

    Attributes
    ----------
    number : int
        1 to 20; the file is ``exercises/ex{number:02d}_{slug}.py``.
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

    def seed(self, check: Check, secret: bytes | None = None) -> int:
        """The seed of a check's generated cases: fixed (replayable) without a secret, unknowable with one."""
        return case_seed(self.id, check.name, secret)


def pick(exercises: Sequence[Exercise], name: str) -> Exercise:
    """Find an exercise by id (``"ex03"``, ``"3"``), key, slug, file name or function name."""
    text = str(name).strip().removesuffix(".py")
    for exercise in exercises:
        if text in (exercise.id, exercise.key, exercise.slug, exercise.filename[:-3], str(exercise.number)):
            return exercise
    for exercise in exercises:
        if text in exercise.function_names:
            return exercise
    valid = ", ".join(f"{e.id} ({e.key})" for e in exercises)
    raise ValueError(f"unknown exercise {name!r}; valid exercises are {valid}")
