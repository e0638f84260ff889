"""The table of symbols (book/notation.md) lists exactly what the chapters use, each where it is defined.

Every row of the tables in ``book/notation.md`` names one or more symbols (each written
``$...$`` in the first column) and the chapter that defines them (``{ref}`ch. N <label>```
in the last column).  The tests check that

* each referenced chapter label exists;
* each symbol occurs in the mathematics of the chapter the row points to (so it also
  occurs in some chapter), as a whole symbol: ``H`` matches ``$H$`` or ``$V_{H-t}$`` but
  not the ``H`` of ``\\mathcal{H}`` or of a word;
* no symbol is listed twice (one symbol, one meaning);

and that the matcher itself rejects a symbol the book does not use.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

BOOK = Path(__file__).resolve().parents[1] / "book"
MATH = re.compile(r"\$\$(.+?)\$\$|\$([^$]+?)\$|\{math\}`([^`]+)`", re.DOTALL)


def _strip(text: str) -> str:
    """Whitespace removed, and \\lvert / \\rvert written as | (tables need the former, prose uses the latter)."""
    return re.sub(r"\s+", "", text).replace("\\lvert", "|").replace("\\rvert", "|")


def chapter_math() -> dict[str, str]:
    """label -> all the mathematics of that chapter (display, inline and {math} roles), whitespace removed."""
    found = {}
    for path in sorted((BOOK / "chapters").glob("*.md")):
        text = path.read_text(encoding="utf-8")
        label = re.search(r"^\((ch-[\w-]+)\)=\s*$", text, re.MULTILINE)
        assert label, f"{path.name} has no (ch-...)= label"
        found[label.group(1)] = " ".join(_strip("".join(m)) for m in MATH.findall(text))
    return found


def notation_rows() -> list[tuple[list[str], str, int]]:
    """(symbols, chapter label, line number) for every table row of notation.md."""
    rows = []
    for number, line in enumerate((BOOK / "notation.md").read_text(encoding="utf-8").splitlines(), 1):
        if not line.startswith("| $"):
            continue
        cells = line.strip().strip("|").split("|")
        label = re.search(r"<(ch-[\w-]+)>", cells[-1])
        symbols = [_strip(s) for s in re.findall(r"\$([^$]+)\$", cells[0])]
        rows.append((symbols, label.group(1) if label else "", number))
    return rows


def occurs(symbol: str, math: str) -> bool:
    """Does ``symbol`` (whitespace removed) occur in ``math`` as a whole symbol?"""
    # Not a letter of a longer name or command, nor the argument of a font command (the H of \\mathcal{H}).
    fonts = "".join(rf"(?<!\\{font}\{{)" for font in ("mathcal", "mathbb", "mathrm", "operatorname", "text"))
    before = r"(?<![A-Za-z\\])" + fonts if symbol[0].isalpha() else ""
    after = r"(?![A-Za-z])" if symbol[-1].isalpha() else ""
    return re.search(before + re.escape(symbol) + after, math) is not None


MATH_BY_CHAPTER = chapter_math()
ROWS = notation_rows()
SYMBOLS = [(symbol, label, line) for symbols, label, line in ROWS for symbol in symbols]


def test_the_tables_are_read():
    # Guard against a parser that silently finds nothing: the book has dozens of symbols in every chapter file.
    assert len(MATH_BY_CHAPTER) == len(list((BOOK / "chapters").glob("*.md"))) >= 15
    assert len(ROWS) >= 40 and all(symbols for symbols, _, _ in ROWS)


@pytest.mark.parametrize("symbols, label, line", ROWS, ids=[f"line {line}" for _, _, line in ROWS])
def test_every_row_points_to_a_chapter(symbols, label, line):
    assert label in MATH_BY_CHAPTER, f"notation.md:{line}: {symbols} points to {label!r}, not a chapter label"


@pytest.mark.parametrize("symbol, label, line", SYMBOLS, ids=[s for s, _, _ in SYMBOLS])
def test_every_symbol_appears_where_notation_says_it_is_defined(symbol, label, line):
    where = [other for other, math in MATH_BY_CHAPTER.items() if occurs(symbol, math)]
    assert where, f"notation.md:{line}: ${symbol}$ appears in no chapter"
    assert label in where, (f"notation.md:{line}: ${symbol}$ is said to be defined in {label}, "
                            f"but occurs only in {where}")


def test_no_symbol_is_listed_twice():
    seen: dict[str, int] = {}
    for symbol, _, line in SYMBOLS:
        assert symbol not in seen, f"${symbol}$ is listed on lines {seen[symbol]} and {line} of notation.md"
        seen[symbol] = line


def test_the_matcher_rejects_symbols_the_book_does_not_use():
    book = " ".join(MATH_BY_CHAPTER.values())
    assert not occurs(r"\Xi_t", book)
    assert occurs("G_t", "G_t=r_t+\\gammaG_{t+1}")
    assert not occurs("H", "\\mathcal{H}(\\pi)") and not occurs("H", "Hello")
    assert occurs("H", "V^\\pi_{H-t}")
