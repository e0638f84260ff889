"""Every public name of ``reinforce_edu`` has a worked example, and pytest runs it.

Issue 20, item 3: each name in ``reinforce_edu.__all__`` has an ``Examples`` section (on the Figure 1 numbers)
in its docstring -- a constant in the docstring of the module that defines it -- and the module is one of the
``testpaths`` of ``[tool.pytest.ini_options]`` in pyproject.toml, whose ``--doctest-modules`` runs the examples
with the tests.  The checks below can fail: a made-up docstring without examples is caught.
"""

from __future__ import annotations

import doctest
import inspect
import re
from pathlib import Path

import pytest

import reinforce_edu

ROOT = Path(__file__).resolve().parent.parent


def examples_of(doc: str | None) -> list[doctest.Example]:
    """The ``>>>`` examples of a docstring's ``Examples`` section (numpydoc: a title underlined with dashes)."""
    if not doc:
        return []
    match = re.search(r"^\s*Examples\n\s*-{8,}\n(.*?)(?=^\s*[A-Z][A-Za-z ]+\n\s*-{3,}\n|\Z)", doc, re.S | re.M)
    if not match:
        return []
    return doctest.DocTestParser().get_examples(inspect.cleandoc(match.group(1)))


def home_module(name: str):
    """The module that defines a public name (for a constant: the module whose namespace holds it first)."""
    value = getattr(reinforce_edu, name)
    module = getattr(value, "__module__", None)
    if module and module.startswith("reinforce_edu") and (inspect.isfunction(value) or inspect.isclass(value)):
        return __import__(module, fromlist=["_"])
    for submodule in ("gridworld",):  # where the action constants are defined
        candidate = __import__(f"reinforce_edu.{submodule}", fromlist=["_"])
        if getattr(candidate, name, None) is value:
            return candidate
    raise AssertionError(f"cannot tell where reinforce_edu.{name} is defined")


def doctest_paths() -> set[str]:
    """The module files listed in pyproject.toml's pytest testpaths (read as text: tomllib is Python 3.11+)."""
    text = (ROOT / "pyproject.toml").read_text()
    block = re.search(r"\[tool\.pytest\.ini_options\](.*?)(?=^\[)", text, re.S | re.M).group(1)
    paths = re.search(r"testpaths\s*=\s*\[(.*?)\]", block, re.S).group(1)
    return set(re.findall(r'"([^"]+)"', paths))


@pytest.mark.parametrize("name", reinforce_edu.__all__)
def test_every_public_name_has_an_example_that_pytest_runs(name):
    value = getattr(reinforce_edu, name)
    module = home_module(name)
    if inspect.isfunction(value) or inspect.isclass(value):
        examples = examples_of(inspect.getdoc(value))
        assert examples, f"reinforce_edu.{name} has no Examples section with >>> lines"
    else:  # a constant: the defining module's Examples use it
        examples = examples_of(module.__doc__)
        assert any(re.search(rf"\b{name}\b", example.source) for example in examples), (
            f"{module.__name__}'s module Examples do not use the constant {name}"
        )
    relative = str(Path(module.__file__).resolve().relative_to(ROOT))
    assert relative in doctest_paths(), f"{relative} is not in pyproject.toml's testpaths: its examples never run"
    assert "--doctest-modules" in (ROOT / "pyproject.toml").read_text()


def test_the_example_check_catches_a_docstring_without_examples():
    assert examples_of("A function.\n\nParameters\n----------\nx : int\n") == []
    assert examples_of("A function.\n\nExamples\n--------\nJust words, no prompt.\n") == []
    assert len(examples_of("A function.\n\nExamples\n--------\n>>> 1 + 1\n2\n")) == 1
    # an Examples section followed by another section: only the examples count
    assert len(examples_of("Examples\n--------\n>>> 1\n1\n\nNotes\n-----\n>>> 2\n2\n")) == 1
