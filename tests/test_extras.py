"""Tests of reinforce_edu.extras: the extras of pyproject.toml, and require's message with the pip command."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib  # Python 3.11+
except ModuleNotFoundError:  # Python 3.10: the TOML reader pip ships
    from pip._vendor import tomli as tomllib

from reinforce_edu.extras import EXTRA_OF_MODULE, EXTRAS, install_command, require

PYPROJECT = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
OPTIONAL = PYPROJECT["project"]["optional-dependencies"]


def _names(requirements: list[str]) -> set[str]:
    """Distribution names of requirement strings, with the package's own extras expanded."""
    names = set()
    for requirement in requirements:
        own = re.fullmatch(r"reinforce-edu\[(.+)\]", requirement)
        if own:
            for extra in own.group(1).split(","):
                names |= _names(OPTIONAL[extra.strip()])
        else:
            names.add(re.split(r"[<>=!~\[ ;]", requirement, maxsplit=1)[0].lower())
    return names


def test_the_core_is_numpy_and_scipy():
    assert _names(PYPROJECT["project"]["dependencies"]) == {"numpy", "scipy"}


def test_every_extra_installs_the_modules_it_is_named_for():
    for module, extra in EXTRA_OF_MODULE.items():
        assert extra in EXTRAS and extra in OPTIONAL, extra
        assert module in _names(OPTIONAL[extra]), (module, extra)


def test_the_test_and_book_extras_install_every_extra_and_the_exercises_no_torch():
    every = set().union(*(_names(OPTIONAL[extra]) for extra in EXTRAS))
    assert every <= _names(OPTIONAL["test"]) and every <= _names(OPTIONAL["book"])
    assert _names(OPTIONAL["book"]) <= _names(OPTIONAL["test"])  # the README's test command runs the book's tests too
    assert _names(OPTIONAL["exercises"]) == {"hypothesis"}  # the grader alone: no torch, no language models


def test_a_missing_module_names_its_extra_and_the_pip_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "sympy", None)  # makes `import sympy` fail
    with pytest.raises(ImportError, match=re.escape("pip install 'reinforce-edu[symbolic]'")):
        require("sympy", "symbolic")
    assert require("numpy", "torch").__name__ == "numpy"  # present: returned whatever the extra
    with pytest.raises(ValueError, match=r"unknown extra 'gpu'; valid extras are \('torch'"):
        install_command("gpu")


def test_an_error_inside_an_installed_module_is_not_disguised(tmp_path, monkeypatch):
    (tmp_path / "broken_dependency.py").write_text("import a_module_that_does_not_exist\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="a_module_that_does_not_exist"):
        require("broken_dependency", "plot")


def test_a_module_of_a_missing_extra_fails_at_import_with_the_pip_command():
    """In a fresh interpreter where torch cannot be imported, importing the trainer says how to install it."""
    code = ("import sys; sys.modules['torch'] = None\n"
            "try:\n    import reinforce_edu.trainer\nexcept ImportError as error:\n    print(error)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "needs the optional dependency torch (the extra 'torch')" in run.stdout
    assert "pip install 'reinforce-edu[torch]'" in run.stdout
