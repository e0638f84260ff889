"""Every equation of the book that the library computes is cited by the function that computes it.

``reinforce_edu.equation_index`` reads the citations (``eq-...`` labels in docstrings) and the book's labelled
equations; book/notation.md prints the table "equation -> function" from them.  Here every labelled equation of
the book is accounted for: it is cited by the function named in :data:`COMPUTED_BY` (found by name anywhere in the
package, so a module split does not break the test), or it is listed in :data:`NO_CODE` with the reason no code
computes it, or in :data:`OWNED_ELSEWHERE` while the engineer who owns the computing function adds the citation.
Every label cited in code exists in the book.  The checks can fail: a made-up citation and a made-up equation
are caught.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import pytest

from reinforce_edu.equation_index import LABEL, book_equations, equation_citations, equation_table

BOOK = Path(__file__).resolve().parents[1] / "book"

#: label -> the name of a function (or class) that computes it and must cite it.
COMPUTED_BY = {
    "eq-kl": "sequence_kl",
    "eq-split-relation": "factor",
    "eq-mdp-step": "sample_trajectory",
    "eq-returns-trajectory": "Trajectory",
    "eq-returns-undiscounted": "net_return",
    "eq-returns-recursion": "discounted_returns",
    "eq-return": "discounted_returns",
    "eq-bellman-simple": "bellman_operator",
    "eq-bellman-step-cost": "bellman_operator",
    "eq-bellman-discount": "bellman_operator",
    "eq-bellman-value-iteration": "value_iteration",
    "eq-bellman-horizon": "policy_evaluation",
    "eq-bellman-general-expectation": "bellman_operator",
    "eq-bellman-general": "bellman_operator",
    "eq-expectation": "trajectory_moments",
    "eq-expectations-conditional": "bellman_backup",
    "eq-expectations-backup": "bellman_backup",
    "eq-expectations-eighty-twenty": "bellman_backup",
    "eq-v-def": "policy_evaluation",
    "eq-q-def": "action_values",
    "eq-v-from-q": "v_from_q",
    "eq-q-from-v": "q_from_v",
    "eq-epsilon-greedy": "epsilon_greedy",
    "eq-softmax": "softmax",
    "eq-inverse-cdf": "sample_actions",
    "eq-causal-chain": "draw_causal_chain",
    "eq-notes-objective": "fixed_sample_surrogate",
    "eq-notes-objective-expectation": "estimate_surrogate_objective",
    "eq-expected-return": "exact_expected_return",
    "eq-trajectory-probability": "trajectory_probability",
    "eq-notes-objective-expanded": "surrogate_objective_by_enumeration",
    "eq-monte-carlo": "estimate_expected_return",
    "eq-standard-error": "estimate_expected_return",
    "eq-reinforce-loss": "reinforce_loss",
    "eq-softmax-gradient": "softmax_score",
    "eq-log-derivative": "log_derivative_trick",
    "eq-policy-gradient": "expected_return_gradient",
    "eq-policy-gradient-q": "surrogate_gradient_fixed_sampling",
    "eq-tabular-softmax-gradient": "expected_visits",
    "eq-reward-to-go": "reward_to_go",
    "eq-baseline": "batch_mean_baseline",
    "eq-sequence-log-prob": "exact_kl_moments",
    "eq-group-update": "answer_weights",
}

#: Equations that no code computes, and why.
NO_CODE = {
    "eq-rl-problem-supervised": "supervised learning, the contrast of chapter 1: the library has no supervised model",
}

#: Equations a function computes whose docstring its owner cites on another branch of issue 20 (P1 owns
#: group_estimators): label -> that function.  Remove an entry once its citation is in.
OWNED_ELSEWHERE = {
    "eq-clipped-surrogate": "exact_clipped_update",
    "eq-k3": "k3_kl_estimate",
}


@lru_cache(maxsize=1)
def library_citations() -> dict[str, tuple[str, ...]]:
    return equation_citations()


def cited_by(name: str, citations: dict[str, tuple[str, ...]]) -> set[str]:
    """The labels cited by every function or class of that (unqualified) name in the package."""
    return {label for label, names in citations.items() if any(n.rsplit(".", 1)[-1] == name for n in names)}


def defined_names() -> set[str]:
    """The unqualified names of every function and class of the package (read with ast, nothing imported)."""
    import ast

    package = Path(__file__).resolve().parents[1] / "reinforce_edu"
    names = set()
    for path in package.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                names.add(node.name)
    return names


def test_every_equation_of_the_book_is_accounted_for_and_cited_by_the_function_that_computes_it():
    citations = library_citations()
    labels = [label for label, _, _ in book_equations(BOOK)]
    assert len(labels) == len(set(labels)), "an equation label is defined twice"
    known = set(COMPUTED_BY) | set(NO_CODE) | set(OWNED_ELSEWHERE)
    assert set(labels) - known == set(), "a new equation: say which function computes it, or why none does"
    assert known - set(labels) == set(), "a listed equation is no longer in the book"
    missing = [f"{label} is not cited by {name}" for label, name in COMPUTED_BY.items()
               if label not in cited_by(name, citations)]
    assert missing == []
    assert set(NO_CODE) & set(citations) == set(), "an equation listed as needing no code is cited by some code"
    names = defined_names()
    for label, name in OWNED_ELSEWHERE.items():
        assert name in names, f"{name} (said to compute {label}) is not a function of the package"
        assert label not in cited_by(name, citations), f"{label} is cited by {name} now: move it to COMPUTED_BY"


def test_every_label_cited_in_code_is_an_equation_of_the_book():
    labels = {label for label, _, _ in book_equations(BOOK)}
    assert sorted(set(library_citations()) - labels) == []


def test_the_table_has_one_row_per_equation_and_names_the_functions():
    table = equation_table(BOOK, library_citations()).splitlines()
    assert len(table) == 2 + len(book_equations(BOOK))
    row = next(line for line in table if line.startswith("| `eq-bellman-general` |"))
    assert "`values.bellman_operator`" in row and "`solvers.solve`" in row
    assert next(line for line in table if "`eq-rl-problem-supervised`" in line).endswith("| — |")


def test_the_checks_catch_a_made_up_citation_and_a_missing_one(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "m.py").write_text('def f():\n    """Computes ``eq-made-up``."""\n\n\ndef g():\n    """Nothing."""\n')
    citations = equation_citations(package)
    assert citations == {"eq-made-up": ("pkg.m.f",)}
    assert "eq-made-up" not in {label for label, _, _ in book_equations(BOOK)}  # would fail the test above
    assert cited_by("g", citations) == set()  # g computes nothing it cites: COMPUTED_BY naming g would fail
    assert LABEL.findall("see ``eq-bellman-general`` and eq-k3.") == ["eq-bellman-general", "eq-k3"]


@pytest.mark.parametrize("label", sorted(NO_CODE))
def test_equations_without_code_say_why(label):
    assert len(NO_CODE[label]) > 20
