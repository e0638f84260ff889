"""Tests of reinforce_edu.symbolic.identities: deciding zero exactly, the Derivation record, and the package surface."""

from __future__ import annotations

import pathlib

import sympy as sp

from reinforce_edu import symbolic as S
from reinforce_edu.symbolic import causality, derivations, exact, identities, policies, trajectories, worlds

FIFTH, HALF = sp.Rational(1, 5), sp.Rational(1, 2)


def test_derivation_prints_as_latex_markdown_and_text():
    d = S.sum_of_trajectory_probabilities()
    latex = d.latex()
    assert latex.startswith("\\begin{aligned}") and latex.endswith("\\end{aligned}") and "\\checkmark" in latex
    assert d._repr_latex_().startswith("$$") and "holds" in str(d) and d.title in d.markdown()
    wrong = S.verify_identity(S.EPSILON, 1 - S.EPSILON, "a wrong identity")
    assert not wrong.holds and "does not hold" in wrong.latex() and "DOES NOT HOLD" in str(wrong)


def test_is_zero_proves_and_disproves():
    x, y = sp.symbols("x y", positive=True)
    assert S.is_zero(x / (x + y) + y / (x + y) - 1)
    assert S.is_zero(sp.log(x * y) - sp.log(x) - sp.log(y))
    assert not S.is_zero(x / (x + y) - 1)
    assert not S.is_zero(sp.Rational(1, 10**30))


def test_every_public_name_is_documented():
    for name in S.__all__:
        obj = getattr(S, name)
        if callable(obj) and not isinstance(obj, sp.Basic):
            assert obj.__doc__, name
    for path in sorted(pathlib.Path(S.__file__).parent.glob("*.py")):
        text = path.read_text(encoding="utf-8")
        assert not any(marker in text for marker in ("TODO", "FIXME", "XXX", "NotImplementedError")), path.name


def test_the_package_re_exports_every_public_name_of_its_modules():
    submodules = (identities, worlds, policies, trajectories, exact, derivations, causality)
    assert sorted(S.__all__) == sorted(name for module in submodules for name in module.__all__)
    for module in submodules:
        for name in module.__all__:
            assert getattr(S, name) is getattr(module, name), name
