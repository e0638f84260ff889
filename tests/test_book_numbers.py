"""No number typed in by hand: the check of book/_ext/number_check.py, on the book and on fake chapters.

The rule (book/CONTRIBUTING.md): a numeric value in the prose of a page is produced by a cell (a glue
role) or listed with its source in book/number_ledger.yml. The Sphinx extension applies it on every
build; these tests show that it passes on every page of the book, that it fails on a chapter with a
typed-in value, that it does not count what is structure (equation, chapter and finding numbers,
coordinates, single digits, years), and that the ledger rejects an entry without a source and reports
an entry that no longer occurs.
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
    assert all(source.strip() for entries in ledger.entries.values() for source in entries.values())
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
```

With $\\gamma =$ {glue:text}`gamma` the worked return is {glue:text}`G0:.3f`.
"""


def test_a_chapter_with_only_glued_numbers_passes():
    assert _values(FAKE) == []
    assert nc.check_page(FAKE, "chapters/99_fake", EMPTY) == ([], [])


def test_a_typed_in_value_fails_with_its_line():
    typed = FAKE + "\nThe loop discounts with $\\gamma = 0.99$ and runs 10,000 episodes.\n"
    unlisted, _ = nc.check_page(typed, "chapters/99_fake", EMPTY)
    assert [(hit.value, hit.line) for hit in unlisted] == [("0.99", 17), ("10,000", 17)]


def test_the_book_check_reports_a_typed_in_value_as_a_problem(tmp_path):
    page = tmp_path / "chapters" / "99_fake.md"
    page.parent.mkdir()
    page.write_text(FAKE + "\nThe slip is 0.2 here.\n", encoding="utf-8")
    problems = nc.check_book(tmp_path, {"chapters/99_fake": page}, EMPTY, tmp_path / nc.LEDGER_NAME)
    assert len(problems) == 1
    assert problems[0].path == str(page) and problems[0].line == 17 and "'0.2'" in problems[0].message


@pytest.mark.parametrize(
    "sentence, value",
    [
        ("a step cost of $-10$", "10"),
        ("within 2% of the optimum", "2%"),
        ("within 2\\% of the optimum", "2%"),
        ("$$\n0.8 \\, V(s'_1) + 0.2 \\, V(s'_2)\n$$", "0.8"),
        ("a tolerance of $10^{-10}$", "10"),
        ("a rate of 1e-3", "1e-3"),
        ("the {math}`\\gamma = 0.99` of the notes", "0.99"),
        (":::{note} A title with 0.5 in it\nbody\n:::", "0.5"),
        ("| 0.25 | a hand-made table |", "0.25"),
        ("about 4^{20} trajectories", "20"),
    ],
)
def test_what_counts(sentence, value):
    assert value in _values(sentence), _values(sentence)


@pytest.mark.parametrize(
    "sentence",
    [
        "as chapter 12 showed, and chapters 11 and 12 agree",
        "see equation (3.2) and Exercise 4.1, Figure 1, Table 2, step 3",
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


def test_a_ledger_entry_covers_its_value():
    ledger = nc.parse_ledger({"chapters": {"chapters/99_fake": [{"value": "0.99", "source": "the notes' gamma"}]}})
    typed = FAKE + "\nThe notes' $\\gamma = 0.99$.\n"
    assert nc.check_page(typed, "chapters/99_fake", ledger) == ([], [])
    # ... on its own page only
    assert [hit.value for hit in nc.check_page(typed, "chapters/98_other", ledger)[0]] == ["0.99"]


@pytest.mark.parametrize("source", [None, "", "   "])
def test_a_ledger_entry_without_a_source_is_rejected(source):
    entry = {"value": "0.99"} if source is None else {"value": "0.99", "source": source}
    with pytest.raises(nc.LedgerError, match=r"chapters/99_fake.*entry 0.*'0.99'.*non-empty 'source'"):
        nc.parse_ledger({"chapters": {"chapters/99_fake": [entry]}})


@pytest.mark.parametrize(
    "data, message",
    [
        ({"chapters": {"c": [{"value": 0.99, "source": "s"}]}}, "quoted as a string"),
        ({"chapters": {"c": [{"value": "1", "source": "s"}, {"value": "1", "source": "t"}]}}, "listed twice"),
        ({"chapters": {"c": [{"value": "1", "source": "s", "note": "x"}]}}, "exactly the keys"),
        ({"chapter": {}}, "unknown"),
        ({"skip": "chapters/15_*"}, "list of docname patterns"),
    ],
)
def test_a_malformed_ledger_is_rejected(data, message):
    with pytest.raises(nc.LedgerError, match=message):
        nc.parse_ledger(data)


def test_a_ledger_entry_that_no_longer_occurs_is_reported(tmp_path):
    page = tmp_path / "chapters" / "99_fake.md"
    page.parent.mkdir()
    page.write_text(FAKE, encoding="utf-8")
    ledger_path = tmp_path / nc.LEDGER_NAME
    ledger_path.write_text(
        "chapters:\n  chapters/99_fake:\n    - value: \"0.99\"\n      source: \"the notes' gamma\"\n", encoding="utf-8"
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
