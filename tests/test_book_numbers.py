"""No number typed in by hand: the check of book/_ext/number_check.py, on the book and on fake chapters.

The rule (book/CONTRIBUTING.md): a numeric value in the prose of a page is produced by a cell (a glue
role) or listed with its source in book/number_ledger.yml. The Sphinx extension applies it on every
build; these tests show that it passes on every page of the book, that it fails on a chapter with a
typed-in value, that it does not count what is structure (equation, chapter and finding numbers,
coordinates, single digits, years), and that the ledger rejects an entry without a source or a context
and reports an entry that no longer occurs.  The second referee's report (section 9) found nine ways
to get a wrong number past the check; each has a test below that plants the wrong value in a copy of
a real chapter and shows the check failing on it.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
import yaml

BOOK = Path(__file__).resolve().parents[1] / "book"


def _load_check():
    spec = importlib.util.spec_from_file_location("number_check", BOOK / "_ext" / "number_check.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("number_check", module)  # dataclasses look their module up here
    spec.loader.exec_module(module)
    return module


nc = _load_check()


def _toc_docnames() -> list[str]:
    toc = yaml.safe_load((BOOK / "_toc.yml").read_text(encoding="utf-8"))
    names = [toc["root"]]
    for part in toc.get("parts", []):
        names += [chapter["file"] for chapter in part["chapters"]]
    return names


def _values(source: str) -> list[str]:
    return [hit.value for hit in nc.typed_numbers(source)]


EMPTY = nc.parse_ledger(None)

# ----------------------------------------------------------------------------------------------------
# The book itself
# ----------------------------------------------------------------------------------------------------


def test_the_extension_runs_in_every_build():
    config = yaml.safe_load((BOOK / "_config.yml").read_text(encoding="utf-8"))
    assert config["sphinx"]["local_extensions"].get("number_check") == "_ext"


@pytest.mark.parametrize("docname", _toc_docnames())
def test_every_page_passes(docname):
    ledger = nc.load_ledger(BOOK / nc.LEDGER_NAME)
    path = BOOK / f"{docname}.md"
    assert path.is_file(), path
    problems = nc.check_book(BOOK, {docname: path}, ledger, BOOK / nc.LEDGER_NAME)
    # A ledger chapter other than this one shows up as "not a page of the book" here: keep only this page's.
    problems = [p for p in problems if "is not a page of the book" not in p.message]
    assert problems == [], "\n".join(f"{p.path}:{p.line}: {p.message}" for p in problems)


def test_the_ledger_names_only_pages_of_the_book_and_every_entry_has_a_source():
    ledger = nc.load_ledger(BOOK / nc.LEDGER_NAME)
    pages = set(_toc_docnames())
    assert set(ledger.entries) <= pages
    assert all(e.source.strip() and e.context.strip() for entries in ledger.entries.values() for e in entries)
    pages_by_name = {name: BOOK / f"{name}.md" for name in pages}
    problems = nc.check_book(BOOK, pages_by_name, ledger, BOOK / nc.LEDGER_NAME)
    assert problems == [], "\n".join(f"{p.path}:{p.line}: {p.message}" for p in problems)


# ----------------------------------------------------------------------------------------------------
# Fake chapters: the check must be able to fail
# ----------------------------------------------------------------------------------------------------

FAKE = """---
jupytext:
  text_representation:
    format_name: myst
---

(ch-fake)=
# A fake chapter

```{code-cell} ipython3
gamma = 0.9
glue("gamma", gamma, display=False)
glue("G0", 2.0, display=False)
```

With $\\gamma =$ {glue:text}`gamma` the worked return is {glue:text}`G0:.3f`.
"""


def test_a_chapter_with_only_glued_numbers_passes():
    assert _values(FAKE) == []
    assert nc.check_page(FAKE, "chapters/99_fake", EMPTY) == ([], [])


def test_a_typed_in_value_fails_with_its_line():
    typed = FAKE + "\nThe loop discounts with $\\gamma = 0.99$ and runs 10,000 episodes.\n"
    unlisted, _ = nc.check_page(typed, "chapters/99_fake", EMPTY)
    assert [(hit.value, hit.line) for hit in unlisted] == [("0.99", 18), ("10,000", 18)]


def test_the_book_check_reports_a_typed_in_value_as_a_problem(tmp_path):
    page = tmp_path / "chapters" / "99_fake.md"
    page.parent.mkdir()
    page.write_text(FAKE + "\nThe slip is 0.2 here.\n", encoding="utf-8")
    problems = nc.check_book(tmp_path, {"chapters/99_fake": page}, EMPTY, tmp_path / nc.LEDGER_NAME)
    assert len(problems) == 1
    assert problems[0].path == str(page) and problems[0].line == 18 and "'0.2'" in problems[0].message


@pytest.mark.parametrize(
    "sentence, value",
    [
        ("a step cost of $-10$", "10"),
        ("within 2% of the optimum", "2%"),
        ("within 2\\% of the optimum", "2%"),
        ("$$\n0.8 \\, V(s'_1) + 0.2 \\, V(s'_2)\n$$", "0.8"),
        ("a tolerance of $10^{-10}$", "10^-10"),
        ("a rate of 1e-3", "1e-3"),
        ("the {math}`\\gamma = 0.99` of the notes", "0.99"),
        (":::{note} A title with 0.5 in it\nbody\n:::", "0.5"),
        ("| 0.25 | a hand-made table |", "0.25"),
        ("about 4^{20} trajectories", "4^20"),
        ("about $4^{20}$ trajectories", "4^20"),
        ("with $\\tfrac45$", "4/5"),
        ("with $\\frac{9}{8}$ and", "9/8"),
        ("exactly $3/4$ of it", "3/4"),
        ("a share of ¾", "3/4"),
        ("a rate of $10^{-3}$", "10^-3"),
        ("about 10⁶ tokens", "10^6"),
        ("$= \\frac{3}{4 \\cdot 3}$", "3/(4\\cdot3)"),
        ("about 5 percent of them", "5%"),
        ("{sub}`0.37` and", "0.37"),
        ("$V_12$", "12"),
    ],
)
def test_what_counts(sentence, value):
    assert value in _values(sentence), _values(sentence)


@pytest.mark.parametrize(
    "sentence",
    [
        "as chapter 12 showed, and chapters 11 and 12 agree",
        "see equation (3.2) and Exercise 4.1, Figure 1, Table 2, step 3",
        "the formula $\\frac{1}{K-1}$ and $\\frac{K-1}{K H}$, $x^2$ and $G_0^2$",
        "the k3 estimator and the GPT2 model (names)",
        "AAMAS 2020 and Kool, 2019 and Liu et al. (2025)",
        "the cell $(2, 3)$ and the move from $(0, 0)$ with $\\gamma = 1$",
        "finding F12 of the review",
        "Williams (1992) and Sutton et al., 2000, in February 2026",
        "the returns $2, 3, 4, 5$ and the rewards $+5$, $+4$, $-1$",
        "`slippery_world(0.2)` and {eq}`eq-12` and {glue:text}`x:.2f`",
        "```{code-cell} ipython3\nx = 0.99\n```",
        "```python\nlr = 0.02\n```",
        "```{figure} plot_10.png\n:width: 80%\n\nA caption.\n```",
        "<!-- a comment with 0.5 -->",
        "[a link](https://example.org/page/2024/0.5)",
        "| 12 | {doc}`chapters/12_gradient_flow` | the gradient |",
        "$$\nG_t = r_t + \\gamma G_{t+1} \\tag{3.2}\n$$",
    ],
)
def test_what_does_not_count(sentence):
    assert _values(sentence) == []


def test_a_fence_that_closes_a_directive_does_not_open_a_code_block():
    source = "```{math}\nx = 1\n```\n\nA typed 0.75 after the directive.\n"
    assert _values(source) == ["0.75"]


# ----------------------------------------------------------------------------------------------------
# The ledger
# ----------------------------------------------------------------------------------------------------


def _entry(value, context, source="the notes' gamma"):
    return {"value": value, "context": context, "source": source}


def test_a_ledger_entry_covers_its_value_next_to_its_context():
    ledger = nc.parse_ledger({"chapters": {"chapters/99_fake": [_entry("0.99", "\\gamma = 0.99")]}})
    typed = FAKE + "\nThe notes' $\\gamma = 0.99$.\n"
    assert nc.check_page(typed, "chapters/99_fake", ledger) == ([], [])
    # ... on its own page only
    assert [hit.value for hit in nc.check_page(typed, "chapters/98_other", ledger)[0]] == ["0.99"]
    # ... and next to its context only: the same digits for another quantity are not covered
    other = typed + "\nA cosine above 0.99 in every row.\n"
    assert [hit.value for hit in nc.check_page(other, "chapters/99_fake", ledger)[0]] == ["0.99"]


@pytest.mark.parametrize("field", ["source", "context"])
@pytest.mark.parametrize("text", [None, "", "   "])
def test_a_ledger_entry_without_a_source_or_a_context_is_rejected(field, text):
    entry = _entry("0.99", "discount")
    if text is None:
        del entry[field]
    else:
        entry[field] = text
    with pytest.raises(nc.LedgerError, match=rf"chapters/99_fake.*entry 0.*'0.99'.*non-empty '{field}'"):
        nc.parse_ledger({"chapters": {"chapters/99_fake": [entry]}})


@pytest.mark.parametrize(
    "data, message",
    [
        ({"chapters": {"c": [{"value": 0.99, "context": "x", "source": "s"}]}}, "quoted as a string"),
        ({"chapters": {"c": [_entry("1", "x"), _entry("1", "X", "t")]}}, "listed twice"),
        ({"chapters": {"c": [{**_entry("1", "x"), "note": "x"}]}}, "exactly the keys"),
        ({"chapter": {}}, "unknown"),
        ({"skip": "chapters/15_*"}, "list of docname patterns"),
    ],
)
def test_a_malformed_ledger_is_rejected(data, message):
    with pytest.raises(nc.LedgerError, match=message):
        nc.parse_ledger(data)


def test_the_same_value_may_be_listed_with_two_contexts():
    ledger = nc.parse_ledger({"chapters": {"c": [_entry("10", "step cost"), _entry("10", "scaled by")]}})
    assert len(ledger.entries["c"]) == 2


def test_a_ledger_entry_that_no_longer_occurs_is_reported(tmp_path):
    page = tmp_path / "chapters" / "99_fake.md"
    page.parent.mkdir()
    page.write_text(FAKE, encoding="utf-8")
    ledger_path = tmp_path / nc.LEDGER_NAME
    ledger_path.write_text(
        "chapters:\n  chapters/99_fake:\n    - value: \"0.99\"\n      context: \"gamma\"\n"
        "      source: \"the notes' gamma\"\n", encoding="utf-8"
    )
    ledger = nc.load_ledger(ledger_path)
    problems = nc.check_book(tmp_path, {"chapters/99_fake": page}, ledger, ledger_path)
    assert len(problems) == 1
    assert problems[0].path == str(ledger_path) and problems[0].line == 3
    assert "no longer occurs" in problems[0].message


def test_a_skipped_page_is_not_read(tmp_path):
    page = tmp_path / "chapters" / "15_fake.md"
    page.parent.mkdir()
    page.write_text("A typed 0.5.\n", encoding="utf-8")
    ledger = nc.parse_ledger({"skip": ["chapters/15_*"]})
    assert nc.check_book(tmp_path, {"chapters/15_fake": page}, ledger, tmp_path / nc.LEDGER_NAME) == []
    assert len(nc.check_book(tmp_path, {"chapters/15_fake": page}, EMPTY, tmp_path / nc.LEDGER_NAME)) == 1


# ----------------------------------------------------------------------------------------------------
# The holes of the second referee's report (section 9): a wrong value planted in a copy of a chapter
# ----------------------------------------------------------------------------------------------------

LEDGER = nc.load_ledger(BOOK / nc.LEDGER_NAME)


def _planted(docname: str, old: str, new: str) -> list[str]:
    """The values the check reports on a copy of the chapter with ``old`` replaced by ``new`` (once)."""
    source = (BOOK / f"{docname}.md").read_text(encoding="utf-8")
    assert old in source, f"{docname} no longer contains {old!r}: update the test"
    assert nc.check_page(source, docname, LEDGER)[0] == []  # the real chapter passes
    unlisted, _ = nc.check_page(source.replace(old, new, 1), docname, LEDGER)
    return [hit.value for hit in unlisted]


@pytest.mark.parametrize(
    "docname, old, new, caught",
    [
        # 1. short fractions, in LaTeX, with a slash, in Unicode, and a percentage in words
        ("chapters/02_mdp", "$\\gamma =$ {glue:text}`alive_threshold`", "$\\gamma = \\tfrac34$", "3/4"),
        ("chapters/13_variance", "\\frac98", "\\frac89", "8/9"),
        ("chapters/15_language_models", "exactly {glue:text}`batch_mean_fraction` of", "exactly $2/3$ of", "2/3"),
        ("chapters/15_language_models", "exactly {glue:text}`batch_mean_fraction` of", "exactly ⅔ of", "2/3"),
        ("chapters/13_variance", "within {glue:text}`gap_pct:.0f`% of", "within about 5 percent of", "5%"),
        # 2. a value of the page's ledger reused for another quantity
        ("chapters/11_training_loop", "The habit matters for long episodes", "It is 10 times faster. The habit "
         "matters for long episodes", "10"),
        ("chapters/04_values_bellman", "**1. The discount encodes doubt about the future.**",
         "Value iteration stops after 100 sweeps.\n\n**1. The discount encodes doubt about the future.**", "100"),
        ("chapters/09_objective_trajectory", "from $0.4$ to {glue:text}`raised_p`", "from $0.5$ to 0.6", "0.5"),
        # 3. exponents under a ledgered base, and superscripts
        ("chapters/15_language_models", "about $10^5$ tokens", "about $10^9$ tokens", "10^9"),
        ("chapters/11_training_loop", "rate $10^{-3}$", "rate $10^{-4}$", "10^-4"),
        ("chapters/15_language_models", "about $10^5$ tokens", "about 10⁶ tokens", "10^6"),
        # 4. four-digit numbers that look like years
        ("chapters/16_trl", "Every setting raises $J$", "TRL samples 2048 tokens per step. Every setting raises $J$",
         "2048"),
        ("chapters/13_variance", "Variance is the price", "Training used 1950 episodes. Variance is the price",
         "1950"),
        ("chapters/11_training_loop", "The habit matters", "The loop ran 2048 episodes. The habit matters", "2048"),
        # 5. numbers after "step" or "figure"
        ("chapters/12_gradient_flow", "The horizon matters.", "The return is largest at step 37. The horizon "
         "matters.", "37"),
        ("chapters/12_gradient_flow", "The horizon matters.", "It falls after steps 12 to 15. The horizon matters.",
         "12"),
        ("chapters/12_gradient_flow", "The horizon matters.", "See figure 0.45. The horizon matters.", "0.45"),
        # 6. math between < and > on one line
        ("chapters/15_language_models", "Two things stand out.",
         "When $x<y$ the weight is 0.37 and when $z>1$ it is not. Two things stand out.", "0.37"),
        # 7. numbers after an underscore, and the second number of 16x17
        ("chapters/15_language_models", "Two things stand out.", "A value $V_12$. Two things stand out.", "12"),
        ("chapters/15_language_models", "Two things stand out.", "A grid of 16x17 cells. Two things stand out.",
         "17"),
        # 8. roles other than {math} whose content is prose
        ("chapters/15_language_models", "Two things stand out.", "{sub}`0.37` Two things stand out.", "0.37"),
        ("chapters/15_language_models", "Two things stand out.", "{term}`0.37 of them <notation>` Two things "
         "stand out.", "0.37"),
    ],
)
def test_a_wrong_value_planted_in_a_chapter_is_caught(docname, old, new, caught):
    assert caught in _planted(docname, old, new)


def test_a_glue_name_that_no_cell_sets_is_caught():
    """9. A glue role whose name no glue(...) call of the page's code cells sets (a typo, a removed cell)."""
    source = (BOOK / "chapters/01_rl_problem.md").read_text(encoding="utf-8")
    assert nc.missing_glue(source) == []
    name = "p_goal"
    assert f"{{glue:text}}`{name}" in source
    broken = source.replace(f"{{glue:text}}`{name}", "{glue:text}`p_goall", 1)
    assert [name for _, name in nc.missing_glue(broken)] == ["p_goall"]
    problems = [p.message for p in _book_problems_of("chapters/01_rl_problem", broken)]
    assert any("glue name 'p_goall'" in message for message in problems)


def test_f_string_glue_names_are_patterns():
    source = ("```{code-cell} ipython3\nfor a in range(4):\n    glue(f\"ex2_g{a}\", a)\n```\n\n"
              "It is {glue:text}`ex2_g3`.\n")
    assert nc.missing_glue(source) == []
    assert nc.missing_glue(source.replace("ex2_g3", "ex3_g3")) == [(6, "ex3_g3")]


def _book_problems_of(docname, source, tmp=None):
    import tempfile

    with tempfile.TemporaryDirectory() as directory:
        page = Path(directory) / f"{docname}.md"
        page.parent.mkdir(parents=True)
        page.write_text(source, encoding="utf-8")
        return nc.check_book(BOOK, {docname: page}, LEDGER, BOOK / nc.LEDGER_NAME)


def test_what_is_still_exempt_is_what_contributing_lists():
    """The exemptions that remain (book/CONTRIBUTING.md, "What is still exempt"): numbers in words, single
    digits alone, inline code, a digit after a letter, a mis-wired glue name that exists."""
    contributing = (BOOK / "CONTRIBUTING.md").read_text(encoding="utf-8")
    section = contributing.split("### What is still exempt", 1)[1].split("\n## ", 1)[0]
    for phrase in ("in words", "single digit", "inline code", "after a letter", "exists"):
        assert phrase in section.lower(), phrase
    assert _values("eight of them, nine of them") == []
    assert _values("stops after 7 sweeps, and V(start) = 3") == []
    assert _values("`slip=0.3` and `max_steps=250`") == []
    assert _values("GPT2 has L12 layers") == []
