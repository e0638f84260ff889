"""No number typed in by hand: every numeric value in the prose comes from a cell or from the ledger.

The rule (book/CONTRIBUTING.md explains it for authors): a numeric value in the prose of a page (text, headings,
titles, inline and display math alike) must either be produced by a code cell on that page through a glue role
(``{glue:text}`name```, ``{glue:}`name```, ``{glue:math}`name```), or be listed in the page's entry of
``book/number_ledger.yml`` as an outside constant, with its source. On every build this extension reads the MyST
source of every page of the book and emits one Sphinx warning (an error under ``-W``) per typed-in value, with
the file and line, and one per ledger entry whose value no longer occurs on its page (so the ledger cannot rot).

What counts as a numeric value:

* a number with a fractional part (``0.99``, ``.5``, ``3.5``) or in scientific notation (``1e-6``);
* a percentage (``12%``, ``12\\%``), even of one digit (``2%``);
* an integer of two or more digits (``10``, ``10,000``, the ``20`` of ``4^{20}``, the ``10`` of ``10^{-3}``).

What does not count (structure, not values):

* an integer of one digit written alone: a count, an index, an exponent, a coordinate in the notes'
  notation such as ``(2, 3)``, the world's rewards ``+5``, ``+4``, ``-1`` (the notes' Figure 1, quoted on
  every page);
* chapter, section, part, figure, table, equation, exercise, step and finding numbers in references
  ("chapter 12", "ch. 14", "Figure 1", "equation (3.2)", "Exercise 4.1", "F12"), and the chapter-number column
  of a table of contents (a number alone in a table cell next to a ``{doc}`` link);
* a year in a citation (a four-digit 19xx/20xx after an author's name or a month);
* everything in code cells and code blocks, inline code, directive options and the arguments of figure and
  glue directives, the targets of roles (``{eq}``, ``{numref}``, ``{ref}``, ``{doc}``, ``{cite}``,
  ``{glue:...}``; the content of a ``{math}`` role *is* checked), labels ``(name)=``, ``\\tag``/``\\label``
  in math, URLs and link targets, HTML tags and comments, and the YAML front matter.

The ledger, ``book/number_ledger.yml``::

    skip:                       # pages not checked (patterns of docnames), each with a comment saying why
      - chapters/15_*
    chapters:
      chapters/02_mdp:          # a docname, as in _toc.yml
        - value: "0.9"          # as written in the prose (a string: quote it)
          source: "the notes' discount for their worked trajectory"

A ledger entry covers every occurrence of its value on its page. An entry without a non-empty ``source``,
a duplicated value, or an unknown key is rejected (the build stops with a message naming the entry).
"""

from __future__ import annotations

import fnmatch
import re
from dataclasses import dataclass
from pathlib import Path

LEDGER_NAME = "number_ledger.yml"

# ---------------------------------------------------------------------------------------------------------
# The scanner
# ---------------------------------------------------------------------------------------------------------

_FENCE = re.compile(r"^(`{3,}|~{3,}|:{3,})\s*(\{[^}]*\})?(.*)$")
# Directives whose body is not prose (skipped like code), and those whose argument is not prose.
_CODE_DIRECTIVES = {"code-cell", "code", "code-block", "raw", "literalinclude", "mermaid", "graphviz"}
_ARGUMENT_NOT_PROSE = {"figure", "image", "glue:figure", "glue:math", "glue", "glue:any", "include", "bibliography"}
_MATH_ROLE = re.compile(r"\{math\}`([^`]*)`")
_ROLE = re.compile(r"\{[a-zA-Z0-9:_-]+\}`[^`]*`", re.S)
_INLINE_CODE = re.compile(r"``.*?``|`[^`]*`", re.S)
_URL = re.compile(r"https?://\S+|\]\([^)]*\)|\]:\s*\S+")
_LABEL = re.compile(r"^\([^)]*\)=\s*$")
_COMMENT = re.compile(r"<!--.*?-->", re.S)
_HTML_TAG = re.compile(r"</?[a-zA-Z][^>\n]*>")
_TEX_LABEL = re.compile(r"\\(?:tag|label|eqref|ref)\{[^}]*\}")
_REFERENCE = re.compile(
    r"\b(?:chapters?|ch\.|chs\.|sections?|sec\.|parts?|figures?|fig\.|tables?|equations?|eqs?\.|exercises?|"
    r"steps?|F)\s*\(?[0-9IVX]+(?:[.\-–][0-9]+)*\)?"
    r"(?:\s*(?:,|and|or|to|–|-)\s*\(?[0-9]+(?:\.[0-9]+)*\)?)*"
    r"|§\s*[0-9]+(?:\.[0-9]+)*",
    re.I,
)
_MONTHS = "January|February|March|April|May|June|July|August|September|October|November|December"
_YEAR = re.compile(
    r"(?:\b(?:" + _MONTHS + r")\s+|[A-Z][a-zA-Z&.\- ]*[a-z.],?\s*(?:et al\.?)?,?\s*\(?)(?:19|20)\d\d[a-z]?\)?"
)
_TOC_ROW = re.compile(r"^(\s*\|\s*)(\d+)(\s*\|\s*\{doc\})")
_TOKEN = re.compile(
    r"(?<![\w\\.])(\d+(?:\.\d+)?[eE][-+]?\d+|\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d*\.\d+|\d+)(?:\s*\\?%)?"
)


@dataclass(frozen=True)
class TypedNumber:
    """A numeric value typed into the prose: its line (1-based, in the source file), as written, and the line."""

    line: int
    value: str
    context: str


def normalize(value: str) -> str:
    """A value as the ledger writes it: ``12\\%`` and ``12 %`` become ``12%``."""
    return re.sub(r"\s+", "", str(value)).replace("\\%", "%")


def _blank(match: re.Match) -> str:
    """The match replaced by spaces, newlines kept (so offsets still map to the same lines)."""
    return re.sub(r"[^\n]", " ", match.group(0))


def _prose_lines(source: str):
    """``(line_number, text)`` for every line of prose: front matter, code and directive options dropped."""
    lines = source.splitlines()
    start = 0
    if lines and lines[0].strip() == "---":
        for i in range(1, len(lines)):
            if lines[i].strip() == "---":
                start = i + 1
                break
    fence = None  # the closing fence of a code block we are inside
    open_directives: list[str] = []  # the closing fences of the (prose) directives we are inside
    in_options = False  # just after a directive's opening line, where its :options: are
    for number, line in enumerate(lines[start:], start=start + 1):
        stripped = line.strip()
        if fence is not None:
            if stripped == fence:
                fence = None
            continue
        if stripped in open_directives:  # a directive closes (and any inside it left open)
            del open_directives[len(open_directives) - 1 - open_directives[::-1].index(stripped):]
            in_options = False
            continue
        match = _FENCE.match(stripped)
        if match:
            marker, name, argument = match.groups()
            name = (name or "").strip("{}").strip()
            if name in _CODE_DIRECTIVES or (marker[0] in "`~" and not name):
                fence = marker
                in_options = False
                continue
            if not name:
                continue  # a bare ::: that closes nothing we track
            open_directives.append(marker)
            in_options = True
            if name and name not in _ARGUMENT_NOT_PROSE:
                yield number, " " * (len(line) - len(argument)) + argument  # a directive's title is prose
            continue
        if in_options and re.match(r"^:[\w-]+:", stripped):
            continue  # a directive option (:label:, :class:, :width:)
        in_options = False
        if _LABEL.match(stripped):
            continue
        yield number, _TOC_ROW.sub(lambda m: m.group(1) + " " * len(m.group(2)) + m.group(3), line)


def typed_numbers(source: str) -> list[TypedNumber]:
    """Every numeric value typed into the prose of ``source`` (a MyST markdown page), in order."""
    text = _COMMENT.sub(_blank, source)
    lines = text.splitlines()
    keep = dict(_prose_lines(text))
    prose = "\n".join(keep.get(i + 1, "") for i in range(len(lines)))
    # The content of a {math} role is math in the prose: keep it, drop the role's name and backticks.
    prose = _MATH_ROLE.sub(lambda m: " " * 7 + m.group(1) + " ", prose)
    for pattern in (_ROLE, _INLINE_CODE, _URL, _HTML_TAG, _TEX_LABEL, _REFERENCE, _YEAR):
        prose = pattern.sub(_blank, prose)
    found = []
    original = source.splitlines()
    for match in _TOKEN.finditer(prose):
        token = match.group(1)
        digits = token.replace(",", "")
        if digits.isdigit() and len(digits) < 2 and "%" not in match.group(0):
            continue  # a single digit: structure (a count, an index, a coordinate), not a value
        line = prose.count("\n", 0, match.start()) + 1
        found.append(TypedNumber(line, normalize(match.group(0)), original[line - 1].strip()))
    return found


# ---------------------------------------------------------------------------------------------------------
# The ledger
# ---------------------------------------------------------------------------------------------------------


class LedgerError(ValueError):
    """The ledger breaks its rules (an entry without a source, a duplicated value, an unknown key)."""


@dataclass(frozen=True)
class Ledger:
    skip: tuple[str, ...]  # docname patterns that are not checked
    entries: dict[str, dict[str, str]]  # docname -> value -> source

    def skipped(self, docname: str) -> bool:
        return any(fnmatch.fnmatchcase(docname, pattern) for pattern in self.skip)


def parse_ledger(data) -> Ledger:
    """Check and read the ledger's YAML data (``None`` for an empty file)."""
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise LedgerError(f"the ledger must be a mapping with keys 'skip' and 'chapters', got {type(data).__name__}")
    unknown = set(data) - {"skip", "chapters"}
    if unknown:
        raise LedgerError(f"the ledger's top-level keys are 'skip' and 'chapters'; unknown: {sorted(unknown)}")
    skip = data.get("skip") or []
    if not isinstance(skip, list) or not all(isinstance(p, str) and p for p in skip):
        raise LedgerError(f"'skip' must be a list of docname patterns, got {skip!r}")
    chapters = data.get("chapters") or {}
    if not isinstance(chapters, dict):
        raise LedgerError(f"'chapters' must map a docname to a list of entries, got {type(chapters).__name__}")
    entries: dict[str, dict[str, str]] = {}
    for docname, items in chapters.items():
        if not isinstance(items, list):
            raise LedgerError(f"chapter {docname!r}: expected a list of {{value, source}} entries, got {items!r}")
        entries[docname] = {}
        for index, item in enumerate(items):
            where = f"chapter {docname!r}, entry {index}"
            if not isinstance(item, dict) or set(item) - {"value", "source"}:
                raise LedgerError(f"{where}: an entry has exactly the keys 'value' and 'source', got {item!r}")
            value = item.get("value")
            if not isinstance(value, str) or not normalize(value):
                raise LedgerError(
                    f"{where}: 'value' must be the number as written, quoted as a string, got {value!r}"
                )
            source = item.get("source")
            if not isinstance(source, str) or not source.strip():
                raise LedgerError(
                    f"{where} (value {value!r}): every ledger entry needs a non-empty 'source' "
                    f"saying where the constant comes from, got {source!r}"
                )
            key = normalize(value)
            if key in entries[docname]:
                raise LedgerError(f"{where}: the value {value!r} is listed twice")
            entries[docname][key] = source.strip()
    return Ledger(tuple(skip), entries)


def load_ledger(path: Path) -> Ledger:
    import yaml

    return parse_ledger(yaml.safe_load(Path(path).read_text(encoding="utf-8")) if Path(path).is_file() else None)


@dataclass(frozen=True)
class Problem:
    """One thing the check reports: a file, a line and a message."""

    path: str
    line: int
    message: str


def ledger_line(ledger_text: str, docname: str, value: str) -> int:
    """The line of the ledger on which ``docname``'s entry for ``value`` is written (1 if not found)."""
    in_chapter = False
    for number, line in enumerate(ledger_text.splitlines(), start=1):
        if re.match(rf"^\s+{re.escape(docname)}\s*:", line):
            in_chapter = True
        elif (in_chapter and re.match(r"^\s{0,3}\S", line)
              and not line.lstrip().startswith(("-", "#", "value", "source"))):
            in_chapter = False
        if in_chapter and re.search(r"value:\s*['\"]?" + re.escape(value) + r"['\"]?\s*$", line):
            return number
    return 1


def check_page(source: str, docname: str, ledger: Ledger) -> tuple[list[TypedNumber], list[str]]:
    """The typed numbers of one page that the ledger does not cover, and the page's unused ledger values."""
    allowed = ledger.entries.get(docname, {})
    hits = typed_numbers(source)
    unlisted = [hit for hit in hits if hit.value not in allowed]
    seen = {hit.value for hit in hits}
    unused = [value for value in allowed if value not in seen]
    return unlisted, unused


def check_book(book: Path, docnames: dict[str, Path], ledger: Ledger, ledger_path: Path) -> list[Problem]:
    """Every problem of the book: ``docnames`` maps each page's docname to its source file."""
    problems = []
    ledger_text = ledger_path.read_text(encoding="utf-8") if ledger_path.is_file() else ""
    for docname in sorted(set(ledger.entries) - set(docnames)):
        problems.append(Problem(str(ledger_path), ledger_line(ledger_text, docname, ""),
                                f"number ledger: {docname!r} is not a page of the book"))
    for docname, path in sorted(docnames.items()):
        if ledger.skipped(docname) or path.suffix != ".md":
            continue
        unlisted, unused = check_page(path.read_text(encoding="utf-8"), docname, ledger)
        for hit in unlisted:
            problems.append(Problem(
                str(path), hit.line,
                f"typed-in number {hit.value!r}: glue it from the cell that computes it "
                f"({{glue:text}}`name`) or list it in {LEDGER_NAME} under {docname} with its source "
                f"(book/CONTRIBUTING.md) [{hit.context[:90]}]",
            ))
        for value in unused:
            problems.append(Problem(
                str(ledger_path), ledger_line(ledger_text, docname, value),
                f"number ledger: {docname} lists {value!r}, which no longer occurs in its prose; remove the entry",
            ))
    return problems


# ---------------------------------------------------------------------------------------------------------
# Sphinx
# ---------------------------------------------------------------------------------------------------------


def _check(app, env, docnames) -> None:
    from sphinx.errors import ExtensionError
    from sphinx.util import logging

    logger = logging.getLogger(__name__)
    book = Path(app.srcdir)
    ledger_path = book / LEDGER_NAME
    try:
        ledger = load_ledger(ledger_path)
    except LedgerError as error:
        raise ExtensionError(f"{ledger_path}: {error}") from error
    pages = {name: Path(env.doc2path(name)) for name in env.found_docs}
    for problem in check_book(book, pages, ledger, ledger_path):
        logger.warning(problem.message, location=f"{problem.path}:{problem.line}",
                       type="numbers", subtype="typed")


def setup(app) -> dict:
    # Before any page is read, on every build (also an incremental one): all pages are checked, not only
    # the ones that changed.
    app.connect("env-before-read-docs", _check)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
