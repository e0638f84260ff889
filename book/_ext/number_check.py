"""No number typed in by hand: every numeric value in the prose comes from a cell or from the ledger.

The rule (book/CONTRIBUTING.md explains it for authors): a numeric value in the prose of a page (text, headings,
titles, inline and display math alike) must either be produced by a code cell on that page through a glue role
(``{glue:text}`name```, ``{glue:}`name```, ``{glue:md}`name```), or be listed in the page's entry of
``book/number_ledger.yml`` as an outside constant, with the words that stand next to it and its source. On every
build this extension reads the MyST source of every page of the book and emits one Sphinx warning (an error under
``-W``) per typed-in value, per glue role whose name no code cell of the page sets, and per ledger entry that no
longer matches an occurrence on its page (so the ledger cannot rot), each with the file and line.

What counts as a numeric value:

* a number with a fractional part (``0.99``, ``.5``, ``3.5``) or in scientific notation (``1e-6``);
* a percentage (``12%``, ``12\\%``, ``12 per cent``), even of one digit (``2%``);
* an integer of two or more digits (``10``, ``10,000``, the ``20`` of ``x_{20}``), also after an underscore
  (``V_12``) and after ``x`` between two numbers (the ``17`` of ``16x17``);
* a fraction of numbers, however short: ``3/4``, ``\\tfrac45``, ``\\frac98``, ``\\frac{3}{4 \\cdot 3}``, ``¾``
  (read as one value, ``3/4``, ``4/5``, ``9/8``, ``3/(4\\cdot3)``, ``3/4``);
* a power of a number, however short: ``10^5``, ``10^{-3}``, ``4^{20}``, ``10⁶`` (read as one value, ``10^5``,
  ``10^-3``, ``4^20``, ``10^6``): the exponent is part of the value (a subscript squared, ``G_0^2``, is not a
  power of a number).

What does not count (structure, not values):

* an integer of one digit written alone (not in a fraction, a percentage or a power of a number): a count, an
  index, an exponent of a letter (``x^2``), a coordinate in the notes' notation such as ``(2, 3)``, the world's
  rewards ``+5``, ``+4``, ``-1`` (the notes' Figure 1, quoted on every page);
* a digit inside a name: after a letter (``k3``, ``GPT2``, ``F12`` as a name), or in a fraction with a letter
  (``\\frac{1}{K-1}`` is a formula, not a value);
* chapter, section, part, figure, table, equation, exercise and finding numbers in references ("chapter 12",
  "ch. 14", "Figure 1", "equation (3.2)", "Exercise 4.1", "F12"): the number after the word, which does not start
  with a 0 (so "figure 0.45" is a value), and the chapter-number column of a table of contents (a number alone
  in a table cell next to a ``{doc}`` link).  The word "step" is not a reference: "step 37" is a value;
* a year in a citation or a date: a four-digit 19xx/20xx after a month ("February 2026"), after an author's name
  ("Williams 1992", "Sutton et al. (2000)", "Kool, 2019") or after a venue's acronym ("AAMAS 2020");
* everything in code cells and code blocks, inline code, directive options and the arguments of figure and glue
  directives, the targets of roles (``{eq}``, ``{numref}``, ``{ref}``, ``{doc}``, ``{cite}``, ``{glue:...}``; the
  content of ``{math}``, ``{sub}``, ``{sup}``, ``{term}`` and ``{abbr}`` *is* prose and is checked), labels
  ``(name)=``, ``\\tag``/``\\label`` in math, URLs and link targets, HTML tags and comments outside math (a ``<``
  inside ``$...$`` is a comparison, not a tag), and the YAML front matter.

The ledger, ``book/number_ledger.yml``::

    skip:                       # pages not checked (patterns of docnames), each with a comment saying why
      - chapters/15_*
    chapters:
      chapters/02_mdp:          # a docname, as in _toc.yml
        - value: "0.9"          # as the check reads it (a string: quote it): "10^-3", "3/4", "12%"
          context: "discount"   # words that stand next to the value (in its paragraph)
          source: "the notes' discount for their worked trajectory"

A ledger entry covers the occurrences of its value on its page whose neighbourhood (the occurrence's paragraph, at
most five lines each way, case ignored, spaces folded) contains its ``context``: the same digits standing for
another quantity elsewhere on the page need an entry of their own.  An entry without a non-empty ``source``
or ``context``, a repeated (value, context) pair, or an unknown key is rejected (the build stops with a message
naming the entry).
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
_ARGUMENT_NOT_PROSE = {"figure", "image", "glue:figure", "glue:math", "glue", "glue:any", "glue:md", "include",
                       "bibliography"}
#: Roles whose content is prose (kept and checked); every other role's content is a target and is blanked.
_PROSE_ROLES = {"math", "sub", "sup", "term", "abbr"}
_ROLE = re.compile(r"\{([a-zA-Z0-9:_-]+)\}`([^`]*)`", re.S)
_GLUE_ROLE = re.compile(r"\{glue(?::[a-z]*)?\}`([^`]*)`")
_GLUE_DIRECTIVE = re.compile(r"^\s*(?:`{3,}|:{3,})\{glue(?::[a-z]*)?\}\s+(\S+)")
_GLUE_CALL = re.compile(r"\bglue\(\s*(f?)(\"|')(.*?)\2")
_INLINE_CODE = re.compile(r"``.*?``|`[^`]*`", re.S)
_URL = re.compile(r"https?://\S+|\]\([^)]*\)|\]:\s*\S+")
_LABEL = re.compile(r"^\([^)]*\)=\s*$")
_COMMENT = re.compile(r"<!--.*?-->", re.S)
_HTML_TAG = re.compile(r"</?[a-zA-Z][a-zA-Z0-9-]*(?:\s[^<>\n]*)?/?>")
_MATH_SPAN = re.compile(r"\$\$.+?\$\$|(?<![\\$])\$(?!\$)[^$\n]+?(?<!\\)\$", re.S)
_TEX_LABEL = re.compile(r"\\(?:tag|label|eqref|ref)\{[^}]*\}")
_REFERENCE = re.compile(
    r"(?:\b(?i:chapters?|ch\.|chs\.|sections?|sec\.|parts?|figures?|fig\.|tables?|equations?|eqs?\.|exercises?)"
    r"|\bF(?=\d))"
    r"\s*\(?(?:[1-9][0-9]*|[IVX]+)(?:[.\-–][0-9]+)*\)?"
    r"(?:\s*(?:,|and|or|to|–|-)\s*\(?[1-9][0-9]*(?:\.[0-9]+)*\)?)*"
    r"|§\s*[0-9]+(?:\.[0-9]+)*",
)
_MONTHS = "January|February|March|April|May|June|July|August|September|October|November|December"
_SURNAME = r"[A-Z][a-z]+(?:[-'][A-Z]?[a-z]+)*"
_YEAR = re.compile(
    r"(?:\b(?:" + _MONTHS + r")\s+"  # a date
    r"|\b" + _SURNAME + r"(?:\s+(?:and|&)\s+" + _SURNAME + r")?(?:\s+et\s+al\.)?,?\s+\(?"  # an author's name
    r"|\b[A-Z]{3,}\s+"  # a venue's acronym: AAMAS 2020, ICLR 2019
    r")(?:19|20)\d\d[a-z]?\)?(?!\d)"
)
_TOC_ROW = re.compile(r"^(\s*\|\s*)(\d+)(\s*\|\s*\{doc\})")
# A number (not after a letter, a digit, a backslash or a period): sci notation, thousands, decimal, integer.
_NUMBER = r"\d+(?:\.\d+)?[eE][-+]?\d+|\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d*\.\d+|\d+"
_TOKEN = re.compile(r"(?<![A-Za-z0-9\\.])(" + _NUMBER + r")(?:\s*\\?%|\s+per\s?cent\b)?", re.I)
# An arithmetic expression of numbers only (a part of a fraction that is a value).
_NUMERIC = r"\s*\(?\s*\d+(?:\.\d+)?(?:\s*(?:\\cdot|\\times|[-+*])\s*\d+(?:\.\d+)?)*\s*\)?\s*"
_FRACTION = re.compile(
    r"\\[dt]?frac\s*(?:\{(" + _NUMERIC + r")\}|(\d))\s*(?:\{(" + _NUMERIC + r")\}|(\d))"  # \frac{3}{4}, \tfrac45
    r"|(?<![A-Za-z0-9\\./])(\d+(?:\.\d+)?)\s*/\s*(\d+(?:\.\d+)?)(?![\w.])"  # 3/4, 1/9
)
_SUPERSCRIPTS = {"⁰": "0", "¹": "1", "²": "2", "³": "3", "⁴": "4", "⁵": "5", "⁶": "6", "⁷": "7", "⁸": "8",
                 "⁹": "9", "⁻": "-"}
_POWER = re.compile(
    r"(?<![A-Za-z0-9\\._])(?<!_\{)(\d+(?:\.\d+)?)\s*(?:\^\s*(?:\{\s*(-?\s*\d+)\s*\}|(-?\d))|([" + "".join(_SUPERSCRIPTS)
    + r"]+))"
)
_VULGAR = {"½": "1/2", "⅓": "1/3", "⅔": "2/3", "¼": "1/4", "¾": "3/4", "⅕": "1/5", "⅖": "2/5", "⅗": "3/5",
           "⅘": "4/5", "⅙": "1/6", "⅚": "5/6", "⅐": "1/7", "⅛": "1/8", "⅜": "3/8", "⅝": "5/8", "⅞": "7/8",
           "⅑": "1/9", "⅒": "1/10"}
_VULGAR_CHAR = re.compile("[" + "".join(_VULGAR) + "]")
_DIMENSION_X = re.compile(r"(?<=\d)[x×](?=\d)")  # the x of 16x17: the second number is read too


@dataclass(frozen=True)
class TypedNumber:
    """A numeric value typed into the prose: its line (1-based), as read, the source line and its neighbourhood."""

    line: int
    value: str
    context: str
    window: str = ""


def normalize(value: str) -> str:
    """A value as the ledger writes it: ``12\\%`` and ``12 %`` become ``12%``, ``10^{-3}`` becomes ``10^-3``."""
    value = re.sub(r"\s+", "", str(value)).replace("\\%", "%")
    return re.sub(r"\^\{(-?\d+)\}", r"^\1", value)


def fold(text: str) -> str:
    """Text as a context is matched against it: case ignored, runs of white space as one space."""
    return re.sub(r"\s+", " ", text).strip().lower()


def _blank(match: re.Match) -> str:
    """The match replaced by spaces, newlines kept (so offsets still map to the same lines)."""
    return re.sub(r"[^\n]", " ", match.group(0))


def _blank_span(text: str, start: int, end: int) -> str:
    return text[:start] + re.sub(r"[^\n]", " ", text[start:end]) + text[end:]


def _walk(source: str):
    """``(line_number, text, kind)`` for every line: kind is "prose", "code" (a code cell or block) or "skip"."""
    lines = source.splitlines()
    start = 0
    if lines and lines[0].strip() == "---":
        for i in range(1, len(lines)):
            if lines[i].strip() == "---":
                start = i + 1
                break
    for number in range(1, start + 1):
        yield number, lines[number - 1], "skip"
    fence = None  # the closing fence of a code block we are inside
    open_directives: list[str] = []  # the closing fences of the (prose) directives we are inside
    in_options = False  # just after a directive's opening line, where its :options: are
    for number, line in enumerate(lines[start:], start=start + 1):
        stripped = line.strip()
        if fence is not None:
            if stripped == fence:
                fence = None
                yield number, line, "skip"
            else:
                yield number, line, "code"
            continue
        if stripped in open_directives:  # a directive closes (and any inside it left open)
            del open_directives[len(open_directives) - 1 - open_directives[::-1].index(stripped):]
            in_options = False
            yield number, line, "skip"
            continue
        match = _FENCE.match(stripped)
        if match:
            marker, name, argument = match.groups()
            name = (name or "").strip("{}").strip()
            if name in _CODE_DIRECTIVES or (marker[0] in "`~" and not name):
                fence = marker
                in_options = False
                yield number, line, "skip"
                continue
            if not name:
                yield number, line, "skip"
                continue  # a bare ::: that closes nothing we track
            open_directives.append(marker)
            in_options = True
            if name not in _ARGUMENT_NOT_PROSE:
                yield number, " " * (len(line) - len(argument)) + argument, "prose"  # a directive's title
            else:
                yield number, line, "skip"
            continue
        if in_options and re.match(r"^:[\w-]+:", stripped):
            yield number, line, "skip"
            continue  # a directive option (:label:, :class:, :width:)
        in_options = False
        if _LABEL.match(stripped):
            yield number, line, "skip"
            continue
        yield number, _TOC_ROW.sub(lambda m: m.group(1) + " " * len(m.group(2)) + m.group(3), line), "prose"


def _prose_lines(source: str):
    """``(line_number, text)`` for every line of prose: front matter, code and directive options dropped."""
    for number, text, kind in _walk(source):
        if kind == "prose":
            yield number, text


def _code(source: str) -> str:
    """The code of the page's code cells and code blocks, one string."""
    return "\n".join(text for _, text, kind in _walk(source) if kind == "code")


def _prose_text(source: str) -> str:
    """The page with everything that is not prose (or is a target, a tag, a reference, a year) blanked."""
    text = _COMMENT.sub(_blank, source)
    lines = text.splitlines()
    keep = dict(_prose_lines(text))
    prose = "\n".join(keep.get(i + 1, "") for i in range(len(lines)))

    def role(match: re.Match) -> str:
        name, content = match.group(1), match.group(2)
        if name in _PROSE_ROLES:
            if name in ("term", "abbr"):
                content = re.sub(r"\s*[<(][^<>()]*[>)]\s*$", lambda m: " " * len(m.group(0)), content)
            return " " * (len(name) + 3) + content + " "  # {name}` and the closing backtick become spaces
        return _blank(match)

    prose = _ROLE.sub(role, prose)
    for pattern in (_INLINE_CODE, _URL, _TEX_LABEL):
        prose = pattern.sub(_blank, prose)
    math = [m.span() for m in _MATH_SPAN.finditer(prose)]
    for tag in list(_HTML_TAG.finditer(prose)):
        if not any(a < tag.end() and tag.start() < b for a, b in math):  # a "<" in math is a comparison
            prose = _blank_span(prose, *tag.span())
    for pattern in (_REFERENCE, _YEAR):
        prose = pattern.sub(_blank, prose)
    return _DIMENSION_X.sub(" ", prose)


def _part(text: str) -> str:
    return re.sub(r"\s+", "", text)


def typed_numbers(source: str) -> list[TypedNumber]:
    """Every numeric value typed into the prose of ``source`` (a MyST markdown page), in order."""
    prose = _prose_text(source)
    original = source.splitlines()
    found: list[tuple[int, str]] = []  # (offset, value)
    for match in _FRACTION.finditer(prose):
        if match.group(5) is not None:
            value = f"{match.group(5)}/{match.group(6)}"
        else:
            top = _part(match.group(1) if match.group(1) is not None else match.group(2))
            bottom = _part(match.group(3) if match.group(3) is not None else match.group(4))
            bottom = bottom if re.fullmatch(r"\d+(?:\.\d+)?", bottom) or bottom.startswith("(") else f"({bottom})"
            value = f"{top}/{bottom}"
        found.append((match.start(), value))
        prose = _blank_span(prose, *match.span())
    for match in _POWER.finditer(prose):
        if match.group(4) is not None:
            exponent = "".join(_SUPERSCRIPTS[c] for c in match.group(4))
        else:
            exponent = _part(match.group(2) if match.group(2) is not None else match.group(3))
        found.append((match.start(), f"{match.group(1)}^{exponent}"))
        prose = _blank_span(prose, *match.span())
    for match in _VULGAR_CHAR.finditer(prose):
        found.append((match.start(), _VULGAR[match.group(0)]))
    for match in _TOKEN.finditer(prose):
        token = match.group(1)
        digits = token.replace(",", "")
        percent = match.group(0) != token
        if digits.isdigit() and len(digits) < 2 and not percent:
            continue  # a single digit: structure (a count, an index, a coordinate), not a value
        found.append((match.start(), token + "%" if percent else token))
    hits = []
    for offset, value in sorted(found):
        line = prose.count("\n", 0, offset) + 1
        hits.append(TypedNumber(line, normalize(value), original[line - 1].strip(), fold(_paragraph(original, line))))
    return hits


#: How far (in lines, each way) the neighbourhood of an occurrence reaches inside its paragraph.
WINDOW_LINES = 5


def _paragraph(lines: list[str], line: int) -> str:
    """The neighbourhood of line ``line`` (1-based): its paragraph (up to a blank line or a fence), at most
    :data:`WINDOW_LINES` lines each way."""
    def boundary(text: str) -> bool:
        return not text.strip() or bool(_FENCE.match(text.strip())) or text.strip() == "$$"

    first = last = line - 1
    while first > 0 and line - 1 - first < WINDOW_LINES and not boundary(lines[first - 1]):
        first -= 1
    while last < len(lines) - 1 and last - (line - 1) < WINDOW_LINES and not boundary(lines[last + 1]):
        last += 1
    return " ".join(lines[first:last + 1])


def glue_names(source: str) -> list[str]:
    """The names the page's code cells set with ``glue("name", ...)``; an f-string name is a pattern (``.+``)."""
    names = []
    for match in _GLUE_CALL.finditer(_code(source)):
        name = match.group(3)
        names.append(re.sub(r"\\\{[^}]*\\\}", ".+", re.escape(name)) if match.group(1) else re.escape(name))
    return names


def glue_uses(source: str) -> list[tuple[int, str]]:
    """``(line, name)`` of every glue role and glue directive in the prose (the name without its format)."""
    uses = []
    for number, text, kind in _walk(_COMMENT.sub(_blank, source)):
        if kind == "code":
            continue
        for match in _GLUE_ROLE.finditer(text):
            uses.append((number, match.group(1).split(":")[0].strip()))
        directive = _GLUE_DIRECTIVE.match(text)
        if directive:
            uses.append((number, directive.group(1).split(":")[0].strip()))
    return uses


def missing_glue(source: str) -> list[tuple[int, str]]:
    """The glue roles of the page whose name no ``glue(...)`` call of its code cells sets."""
    patterns = [re.compile(p) for p in glue_names(source)]
    return [(line, name) for line, name in glue_uses(source)
            if "::" not in name and not any(p.fullmatch(name) for p in patterns)]


# ---------------------------------------------------------------------------------------------------------
# The ledger
# ---------------------------------------------------------------------------------------------------------


class LedgerError(ValueError):
    """The ledger breaks its rules (an entry without a source or a context, a repeated entry, an unknown key)."""


@dataclass(frozen=True)
class LedgerEntry:
    value: str  # normalized
    context: str  # as written
    source: str

    def covers(self, hit: TypedNumber) -> bool:
        return hit.value == self.value and fold(self.context) in hit.window


@dataclass(frozen=True)
class Ledger:
    skip: tuple[str, ...]  # docname patterns that are not checked
    entries: dict[str, tuple[LedgerEntry, ...]]  # docname -> entries

    def skipped(self, docname: str) -> bool:
        return any(fnmatch.fnmatchcase(docname, pattern) for pattern in self.skip)


def _text(item, key, where, hint):
    value = item.get(key)
    if not isinstance(value, str) or not value.strip():
        raise LedgerError(f"{where}: every ledger entry needs a non-empty '{key}' ({hint}), got {value!r}")
    return value.strip()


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
    entries: dict[str, tuple[LedgerEntry, ...]] = {}
    for docname, items in chapters.items():
        if not isinstance(items, list):
            raise LedgerError(f"chapter {docname!r}: expected a list of {{value, context, source}} entries, "
                              f"got {items!r}")
        page: list[LedgerEntry] = []
        for index, item in enumerate(items):
            where = f"chapter {docname!r}, entry {index}"
            if not isinstance(item, dict) or set(item) - {"value", "context", "source"}:
                raise LedgerError(f"{where}: an entry has exactly the keys 'value', 'context' and 'source', "
                                  f"got {item!r}")
            value = item.get("value")
            if not isinstance(value, str) or not normalize(value):
                raise LedgerError(
                    f"{where}: 'value' must be the number as written, quoted as a string, got {value!r}"
                )
            where = f"{where} (value {value!r})"
            context = _text(item, "context", where, "words that stand next to the value on the page")
            source = _text(item, "source", where, "saying where the constant comes from")
            entry = LedgerEntry(normalize(value), context, source)
            if any(e.value == entry.value and fold(e.context) == fold(entry.context) for e in page):
                raise LedgerError(f"{where}: the value {value!r} with the context {context!r} is listed twice")
            page.append(entry)
        entries[docname] = tuple(page)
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


def ledger_line(ledger_text: str, docname: str, value: str, context: str | None = None) -> int:
    """The line of the ledger on which ``docname``'s entry for ``value`` (with ``context``) is written (1 if not
    found)."""
    in_chapter = False
    candidate = 1
    lines = ledger_text.splitlines()
    for number, line in enumerate(lines, start=1):
        if re.match(rf"^\s+{re.escape(docname)}\s*:", line):
            in_chapter = True
            candidate = number if candidate == 1 and not value else candidate
        elif (in_chapter and re.match(r"^\s{0,3}\S", line)
              and not line.lstrip().startswith(("-", "#", "value", "source", "context"))):
            in_chapter = False
        if in_chapter and value and re.search(r"value:\s*['\"]?" + re.escape(value) + r"['\"]?\s*$", line):
            following = " ".join(lines[number:number + 3])
            if context is None or context in following:
                return number
    return candidate


def check_page(source: str, docname: str, ledger: Ledger) -> tuple[list[TypedNumber], list[LedgerEntry]]:
    """The typed numbers of one page that the ledger does not cover, and the page's unused ledger entries."""
    allowed = ledger.entries.get(docname, ())
    hits = typed_numbers(source)
    unlisted = [hit for hit in hits if not any(entry.covers(hit) for entry in allowed)]
    unused = [entry for entry in allowed if not any(entry.covers(hit) for hit in hits)]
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
        source = path.read_text(encoding="utf-8")
        unlisted, unused = check_page(source, docname, ledger)
        for hit in unlisted:
            problems.append(Problem(
                str(path), hit.line,
                f"typed-in number {hit.value!r}: glue it from the cell that computes it "
                f"({{glue:text}}`name`) or list it in {LEDGER_NAME} under {docname} with a context and its source "
                f"(book/CONTRIBUTING.md) [{hit.context[:90]}]",
            ))
        for entry in unused:
            problems.append(Problem(
                str(ledger_path), ledger_line(ledger_text, docname, entry.value, entry.context),
                f"number ledger: {docname} lists {entry.value!r} next to {entry.context!r}, which no longer occurs "
                f"in its prose; remove the entry or correct its context",
            ))
        for line, name in missing_glue(source):
            problems.append(Problem(
                str(path), line,
                f"glue name {name!r} is not set by any glue(...) call in a code cell of {docname}",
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
