"""LaTeX-only fixes for the PDF edition (the HTML builder is not touched).

1. sphinx-exercise labels an exercise in LaTeX only as ``exercise:<label>``, but a
   ``{ref}`` to it from another page resolves to Sphinx's usual
   ``<docname>:<label>``, so the PDF printed "Exercise ??". The exercise's LaTeX
   visitor is wrapped to write the usual label as well.

2. Parts. sphinx-jupyterbook-latex turns each caption of _toc.yml into a ``\\part``,
   which LaTeX numbers itself: "Part I — The world before the gradient" printed as
   "Part I / Part I — The world ...". In the PDF a caption "Part <N> — <title>" loses
   its prefix (LaTeX's own "Part <N>" stays, checked to be the same numeral); a caption
   without that prefix (the back matter) is an unnumbered part, and from there on
   nothing is numbered (the HTML does not number the back matter either). The HTML
   sidebar keeps the captions as they are.

3. Bibliography. Sphinx's LaTeX writer moves every citation to one bibliography at the
   end of the document, which the document class opens with a chapter of its own
   ("Bibliography"). It is moved to the end of the page that holds the
   ``{bibliography}`` directive (references.md), and the preamble of _config.yml
   drops the extra chapter heading, so the entries are printed on the references page.

4. Long tables. A table of more than 30 rows becomes a longtable, which Sphinx gives
   "l" columns that never wrap (the notation's glossary ran 446 pt off the page). Such a
   table gets column widths in proportion to its longest cells (capped), so it wraps;
   one whose "l" columns fit the line is left alone. (The preamble also lets a line
   break after an underscore, for code names in narrow cells.)

5. Wide tables. A table whose cells, side by side, are wider than the line (a data frame of a
   dozen settings, the notation's table of equations and the functions that compute them) is
   set in the footnote size, or the script size when it is more than two and a half lines wide
   or has ten columns or more, so that its columns wrap less
   and nothing runs into the margin.

6. Code at its own size. Code and outputs wrap only at spaces (the preamble of _config.yml turns off
   Sphinx's breaks inside words and at punctuation). A block whose longest line does not fit the line in
   the code's usual size (\\small) is set in the footnote size if that fits it; never smaller (the script
   size is too small to read), and a block too long even for the footnote size keeps the usual size and wraps
   at spaces.

7. Long tables start with their caption (or, without one, with no "Table N.M" of a table that has no
   number: the notation's "Table 16.1 -- continued"), never with a header and two rows at the foot of a
   page (\\Needspace), and their narrow columns keep whole words: every column is at least as wide as its
   longest word (the header's included, "defined in"), the rest of the line is shared in proportion to
   the cells' lengths, and the cells are set ragged right instead of justified.

8. The index. A term of the glossary is indexed by its words, without its symbol ("policy", not
   "policy π_θ(a | s)" with a raw underscore in typewriter), and not as the main entry: the main entry (in
   bold) is the chapter's `{index}` entry where the term is defined.

9. Figures' alt text. Each image's ``alt`` becomes the PDF's /Alt of the image (accsupp's
   \\BeginAccSupp around \\includegraphics), which a screen reader of the PDF reads out.

10. Greek with a subscript in a title ("The policy π_θ"). The chapter opening sets its title in capitals,
   which turned "π_θ" into "Π_Θ" with a raw underscore. In the PDF such a symbol is math (LaTeX's
   capitals leave math alone) and its bookmark reads "πθ". A title's math keeps a plain-text bookmark
   ("One step: s –a→ s′", not hyperref's "s a s'").

11. The intro (no \\chapter: its title is the book's) has its title in its footers, not "CONTENTS", and its
   headings stay with the text below them (\\Needspace).

12. Short inline code (up to TIED_CODE_CHARS characters) is not broken at its spaces; no inline code breaks at
   . , ; / (sphinxsetup inlineliteralwraps=false in _config.yml).
"""

from __future__ import annotations

import re
import unicodedata

from docutils import nodes
from sphinx import addnodes
from sphinx.application import Sphinx
from sphinx.builders.latex.nodes import thebibliography
from sphinx.util import logging

logger = logging.getLogger(__name__)

PART_PREFIX = re.compile(r"^Part\s+([IVXLCDM]+)\s*[—–:-]\s*")
NUMBERING_OFF = "\\setcounter{secnumdepth}{-2}\n"  # \part, \chapter, ... unnumbered from here on


def roman(n: int) -> str:
    out = ""
    for value, letters in ((1000, "M"), (900, "CM"), (500, "D"), (400, "CD"), (100, "C"), (90, "XC"),
                           (50, "L"), (40, "XL"), (10, "X"), (9, "IX"), (5, "V"), (4, "IV"), (1, "I")):
        while n >= value:
            out, n = out + letters, n - value
    return out


def latex_parts(app: Sphinx, doctree: nodes.document) -> None:
    """Strip "Part N — " from numbered parts; parts without it, and all after, unnumbered."""
    numbered, numbering_off = 0, False
    for start in doctree.findall(addnodes.start_of_file):
        name = start.get("docname")
        if name in app.env.found_docs or not start.children or not isinstance(start[0], nodes.section):
            continue  # a page, not a part made from a toc caption
        section = start[0]
        if not section.children or not isinstance(section[0], nodes.title):
            continue
        title = section[0]
        caption = title.astext()
        m = PART_PREFIX.match(caption)
        if m is None:
            if not numbering_off:
                start.insert(0, nodes.raw("", NUMBERING_OFF, format="latex"))
                numbering_off = True
            continue
        numbered += 1
        if numbering_off or m.group(1) != roman(numbered):
            logger.warning(f"PDF: part caption {caption!r} is not LaTeX's Part {roman(numbered)}"
                           + (" (it follows an unnumbered part)" if numbering_off else ""))
        title.children = []
        title += nodes.Text(caption[m.end():])


def bibliography_to_references_page(app: Sphinx, doctree: nodes.document) -> None:
    """Move the collected bibliography to the end of the page with {bibliography}."""
    try:
        pages = {key.docname for key in app.env.get_domain("cite").bibliographies}
    except Exception:  # sphinxcontrib-bibtex not loaded
        return
    bibs = list(doctree.findall(thebibliography))
    if not bibs or len(pages) != 1:
        return
    (page,) = pages
    for start in doctree.findall(addnodes.start_of_file):
        if start.get("docname") == page:
            section = start[0] if start.children and isinstance(start[0], nodes.section) else start
            for bib in bibs:
                bib.parent.remove(bib)
                section += bib
            return


LONG_TABLE_ROWS = 30  # Sphinx's LaTeX writer: more rows than this -> longtable
LINE_CHARS = 90       # about as many characters of the body font fit on a line


def cell_widths(entry: nodes.Element) -> tuple[float, float]:
    """(natural width, widest unbreakable piece) of a table cell, in characters.
    Inline math counts as its source's length / 1.6 and does not break; a line may break at a space, and after
    a hyphen or an underscore (the preamble allows both, in inline code too)."""
    natural, widest = 0.0, 0.0
    for node in entry.findall(lambda n: isinstance(n, (nodes.math, nodes.Text))):
        if isinstance(node, nodes.math):
            w = len(node.astext()) / 1.6
            natural, widest = natural + w, max(widest, w)
        elif not any(isinstance(a, nodes.math) for a in _ancestors(node)):
            text = node.astext()
            natural += len(text)
            widest = max([widest] + [len(piece) for piece in BREAKS.split(text)])
    return natural, widest


BREAKS = re.compile(r"\s+|(?<=[-_])")


def _ancestors(node: nodes.Node):
    while node.parent is not None:
        node = node.parent
        yield node


CELL_PADDING = 2.5  # the two \\tabcolsep of a cell, in characters
BOLD = 1.2          # a header's bold word is wider than the same word in a cell


def column_widths(natural: list[float], widest: list[float], line: float = LINE_CHARS) -> list[float]:
    """Widths (characters, cell padding included) that fill the line: each column at least its widest word
    (a header's already widened by BOLD), the rest of the line shared in proportion to the columns' natural
    widths (capped at 50)."""
    floor = [w + CELL_PADDING for w in widest]
    share = [min(n, 50.0) + CELL_PADDING for n in natural]
    fixed: set[int] = set()
    while True:
        room = line - sum(floor[i] for i in fixed)
        free = [i for i in range(len(share)) if i not in fixed]
        total = sum(share[i] for i in free) or 1.0
        widths = [floor[i] if i in fixed else room * share[i] / total for i in range(len(share))]
        short = [i for i in free if widths[i] < floor[i]]
        if not short:
            return widths
        fixed.update(short)


def wrap_long_tables(doctree: nodes.document) -> None:
    """A longtable wider than the line: \\X{w}{total} (wrapping) columns, w from the cells."""
    for table in doctree.findall(nodes.table):
        groups = [g for g in table.children if isinstance(g, nodes.tgroup)]
        if len(groups) != 1 or "colwidths-given" in table["classes"]:
            continue
        specs = [c for c in groups[0].children if isinstance(c, nodes.colspec)]
        rows = list(groups[0].findall(nodes.row))
        if len(rows) <= LONG_TABLE_ROWS or not specs:
            continue
        natural, widest = [2.0] * len(specs), [2.0] * len(specs)
        for row in rows:
            bold = BOLD if isinstance(row.parent, nodes.thead) else 1.0  # a header's word is wider
            for i, entry in enumerate(row.children[: len(specs)]):
                n, w = cell_widths(entry)
                natural[i], widest[i] = max(natural[i], n), max(widest[i], w * bold)
        if sum(natural) + 2 * len(specs) <= LINE_CHARS:
            continue  # its "l" columns fit
        for spec, width in zip(specs, column_widths(natural, widest)):
            spec["colwidth"] = max(1, round(10 * width))  # tenths of a character: \\X{w}{sum} keeps the ratios
        table["classes"].append("colwidths-given")


def long_tables_start_well(doctree: nodes.document) -> None:
    """Before a longtable: room for its caption, header and a few rows (\\Needspace), ragged-right cells and,
    without a caption, a "continued" line that names no table number."""
    for table in list(doctree.findall(nodes.table)):
        rows = list(table.findall(nodes.row))
        if len(rows) <= LONG_TABLE_ROWS or table.parent is None:
            continue
        captioned = any(isinstance(c, nodes.title) for c in table.children)
        before = "\\begingroup\\spxlongtablesetup" + ("" if captioned else "\\spxuncaptionedtable") + "\n"
        parent = table.parent
        parent.insert(parent.index(table), nodes.raw("", before, format="latex"))
        parent.insert(parent.index(table) + 1, nodes.raw("", "\\endgroup\n", format="latex"))


# Characters of a code line that fit the text width at each size (DejaVu Sans Mono at Scale=0.84, 10 pt class,
# 453 pt of text less the frame's padding): \small is the code's usual size (fvset in _config.yml).
# Smaller than \footnotesize is too small to read (the script size is about 5.9 pt of mono).
CODE_SIZES = ((96, None), (108, "\\footnotesize"))


def code_size(text: str) -> str | None:
    """The size a code block is set in: None (the usual) if its longest line fits, else the footnote size if
    that fits it; a block whose longest line does not fit even that keeps the usual size and wraps at spaces
    (shrinking a block that wraps anyway only makes it harder to read)."""
    longest = max((len(line.expandtabs(8)) for line in text.splitlines()), default=0)
    for chars, size in CODE_SIZES:
        if longest <= chars:
            return size
    return None


def smaller_long_code(doctree: nodes.document) -> None:
    """A code block (a cell's source or output) with a line too long for the line: a smaller size."""
    for block in list(doctree.findall(nodes.literal_block)):
        size = code_size(block.astext())
        if size is None or block.parent is None:
            continue
        parent = block.parent
        parent.insert(parent.index(block), nodes.raw("", f"\\begingroup\\fvset{{fontsize={size}}}\n", format="latex"))
        parent.insert(parent.index(block) + 1, nodes.raw("", "\\endgroup\n", format="latex"))


SYMBOL_WORD = re.compile(r"^[A-Za-z][A-Za-z-]+$")


def glossary_index_words(term: str) -> list[str]:
    """The words of a glossary term without its symbols: "policy π_θ(a | s)" -> ["policy"], "state sₜ and
    action aₜ" -> ["state", "action"], "Monte Carlo estimate Ĵ_N" -> ["Monte Carlo"]."""
    out = []
    for part in re.split(r"\s+and\s+", term):
        words = [w for w in part.split() if SYMBOL_WORD.match(w)]
        if words:
            name = " ".join(words)
            out.append(GLOSSARY_INDEX_NAMES.get(name, name))
    return out


# A glossary word whose chapter entry reads differently: one index entry, not two ("surrogate, 169" beside
# "surrogate objective, 67").
GLOSSARY_INDEX_NAMES = {"surrogate": "surrogate objective", "Monte Carlo estimate": "Monte Carlo"}


def glossary_index_entries(doctree: nodes.document) -> None:
    """A glossary term's index entry: its words, not the main entry (the chapter that defines it is)."""
    for index in list(doctree.findall(addnodes.index)):
        if not isinstance(index.parent, nodes.term):
            continue
        entries = []
        for kind, text, target, _main, key in index["entries"]:
            words = glossary_index_words(text) if kind == "single" else [text]
            entries += [(kind, word, target, "", key) for word in words]
        index["entries"] = entries


def natural_width(table: nodes.table) -> float:
    """The characters of a table's widest row, cell by cell at their natural widths (0 if it has no rows)."""
    widths: list[float] = []
    for row in table.findall(nodes.row):
        for i, entry in enumerate(e for e in row.children if isinstance(e, nodes.entry)):
            if i == len(widths):
                widths.append(0.0)
            widths[i] = max(widths[i], cell_widths(entry)[0])
    return sum(widths) + 2 * len(widths)


def small_wide_tables(doctree: nodes.document) -> None:
    """A table wider than the line, in the footnote or the script size (raw LaTeX around it: the HTML never sees
    it)."""
    for table in list(doctree.findall(nodes.table)):
        width = natural_width(table)
        if width > LINE_CHARS and table.parent is not None:
            columns = max((len(row.children) for row in table.findall(nodes.row)), default=0)
            size = "\\scriptsize" if width > 2.5 * LINE_CHARS or columns >= 10 else "\\footnotesize"
            parent = table.parent
            parent.insert(parent.index(table), nodes.raw("", f"\\begingroup{size}\n", format="latex"))
            parent.insert(parent.index(table) + 1, nodes.raw("", "\\endgroup\n", format="latex"))


def fix_latex_doctree(app: Sphinx, doctree: nodes.document, docname: str) -> None:
    if app.builder.format != "latex":
        return
    latex_parts(app, doctree)
    bibliography_to_references_page(app, doctree)
    wrap_long_tables(doctree)
    long_tables_start_well(doctree)
    small_wide_tables(doctree)
    smaller_long_code(doctree)
    glossary_index_entries(doctree)
    greek_math_in_titles(doctree)
    tie_short_inline_code(doctree)
    if docname == app.config.root_doc:
        intro_running_heads(doctree)


TIED_CODE_CHARS = 30  # inline code up to this long is never broken at its spaces (about a third of the line)


def tie_short_inline_code(doctree: nodes.document) -> None:
    """Short inline code in the text keeps its spaces unbreakable (no-break spaces, which the LaTeX writer writes as
    ~): `max(m.sum(), 1)` printed as "max(m.sum()," / "1)". Longer code, and code in a table's narrow cells,
    still breaks at its spaces."""
    for literal in list(doctree.findall(nodes.literal)):
        text = literal.astext()
        plain = all(isinstance(c, nodes.Text) for c in literal.children)
        if " " not in text or len(text) > TIED_CODE_CHARS or not plain:
            continue
        if not any(isinstance(a, nodes.table) for a in _ancestors(literal)):
            literal[:] = [nodes.Text(text.replace(" ", "\u00a0"))]


def intro_running_heads(doctree: nodes.document) -> None:
    """The intro has no \\chapter (its title is the book's): its pages' footers kept the table of contents'
    mark ("CONTENTS"). They show the intro's title instead."""
    section = next(iter(doctree.findall(nodes.section)), None)
    if section is None or not section.children or not isinstance(section[0], nodes.title):
        return
    title = pdf_alt(section[0].astext())
    section.insert(1, nodes.raw("", f"\\markboth{{{title}}}{{{title}}}\n", format="latex"))


def visit_root_header_kept_with_its_text(self, node) -> None:
    """A heading of the intro (sphinx-jupyterbook-latex sets it as a line in large bold) never stands alone at
    the foot of a page ("Map of the book" on one page, its table on the next)."""
    from sphinx_jupyterbook_latex.nodes import visit_RootHeader

    self.body.append(f"\n\\Needspace{{{root_header_needs(node)}\\baselineskip}}\n")
    visit_RootHeader(self, node)


def root_header_needs(node: nodes.Element) -> int:
    """Lines a heading of the intro needs below it: a few of text, or all of a table that follows it (a table
    does not break across pages: the heading went to the foot of one page and its table to the next)."""
    parent = node.parent
    siblings = parent.children[parent.index(node) + 1:] if parent is not None else []
    # the first sibling that prints something (not the raw \\begingroup of a wide table's size, not a target)
    following = next((n for n in siblings if not isinstance(n, (nodes.raw, nodes.target, addnodes.index))), None)
    table = next(iter(following.findall(nodes.table)), None) if isinstance(following, nodes.Element) else None
    if table is None:
        return 8
    return min(45, 4 + (3 * len(list(table.findall(nodes.row)))) // 2)


def keep_root_headers_with_their_text(app: Sphinx) -> None:
    if app.builder.format != "latex":
        return
    try:
        from sphinx_jupyterbook_latex.nodes import RootHeader, depart_RootHeader
    except ImportError:
        return
    app.add_node(RootHeader, override=True, latex=(visit_root_header_kept_with_its_text, depart_RootHeader))


GREEK_SUBSCRIPT = re.compile(r"([\u0370-\u03ff])_([\u0370-\u03ff\w])")


def greek_tex(c: str) -> str:
    """A Greek letter as its TeX command (π -> \\pi, Θ -> \\Theta); anything else as it is."""
    name = unicodedata.name(c, "")
    if not name.startswith("GREEK "):
        return c
    word = name.split()[-1].lower()
    return "\\" + (word.capitalize() if "CAPITAL" in name else word)


def title_math(text: str) -> list[nodes.Node]:
    """A title's text with each Greek letter and its subscript as math (a PDF bookmark without the "_")."""
    parts: list[nodes.Node] = []
    last = 0
    for m in GREEK_SUBSCRIPT.finditer(text):
        if m.start() > last:
            parts.append(nodes.Text(text[last:m.start()]))
        tex = greek_tex(m.group(1)) + "_" + greek_tex(m.group(2))
        pdf = "\\texorpdfstring{\\protect\\(" + tex + "\\protect\\)}{" + m.group(1) + m.group(2) + "}"
        parts.append(nodes.raw("", pdf, format="latex"))
        last = m.end()
    if last < len(text):
        parts.append(nodes.Text(text[last:]))
    return parts


SUBSCRIPTS = dict(zip("0123456789aehijklmnoprstuvx", "₀₁₂₃₄₅₆₇₈₉ₐₑₕᵢⱼₖₗₘₙₒₚᵣₛₜᵤᵥₓ"))
SUPERSCRIPTS = dict(zip("0123456789nt", "⁰¹²³⁴⁵⁶⁷⁸⁹ⁿᵗ"))


def tex_bookmark(tex: str) -> str:
    """A title's math as the plain text of its PDF bookmark: "s \\xrightarrow{a} s'" -> "s –a→ s′", "G_t" -> "Gₜ",
    "\\gamma^t" -> "γᵗ" (hyperref drops the math and keeps "s a s'")."""
    out = re.sub(r"\\xrightarrow\{([^{}]*)\}", r"–\1→", tex).replace("'", "′")
    out = re.sub(r"_\{?(\w)\}?", lambda m: SUBSCRIPTS.get(m.group(1), "_" + m.group(1)), out)
    out = re.sub(r"\^\{?(\w)\}?", lambda m: SUPERSCRIPTS.get(m.group(1), "^" + m.group(1)), out)

    def letter(m: re.Match) -> str:
        name = m.group(1)
        case = "CAPITAL" if name[0].isupper() else "SMALL"
        try:
            return unicodedata.lookup(f"GREEK {case} LETTER {name.upper()}")
        except KeyError:
            return m.group(0)

    out = re.sub(r"\\([A-Za-z]+)\s*", letter, out)
    return " ".join(out.replace("{", "").replace("}", "").split())


def greek_math_in_titles(doctree: nodes.document) -> None:
    for title in list(doctree.findall(nodes.title)):
        for text in list(title.findall(nodes.Text)):
            if GREEK_SUBSCRIPT.search(text) and not isinstance(text.parent, (nodes.literal, nodes.raw)):
                text.parent.replace(text, title_math(str(text)))
        for math in list(title.findall(nodes.math)):
            tex = math.astext()
            math.parent.replace(math, nodes.raw("", "\\texorpdfstring{\\protect\\(" + tex + "\\protect\\)}{"
                                                + tex_bookmark(tex) + "}", format="latex"))


def alt_text(node: nodes.Element) -> str:
    """The image's alt text, one line; empty where the node has none."""
    return " ".join(str(node.get("alt", "")).split())


PDF_STRING_ESCAPES = {"\\": "\\textbackslash{}", "{": "\\{", "}": "\\}", "%": "\\%", "#": "\\#", "&": "\\&",
                      "_": "\\textunderscore{}", "~": "\\textasciitilde{}", "^": "\\textasciicircum{}", "$": "\\$"}


def pdf_alt(alt: str) -> str:
    """An alt text as the argument of accsupp's Alt (a PDF string through hyperref's \\pdfstringdef): TeX's
    special characters escaped with the commands \\pdfstringdef knows, everything else (-, Unicode) as it is."""
    return "".join(PDF_STRING_ESCAPES.get(c, c) for c in alt)


def visit_image_with_alt(self, node: nodes.image) -> None:
    """Sphinx's image, wrapped in \\BeginAccSupp{...Alt={<alt>}} ... \\EndAccSupp{} when the node has an alt."""
    from sphinx.writers.latex import LaTeXTranslator

    start = len(self.body)
    LaTeXTranslator.visit_image(self, node)
    alt = alt_text(node)
    if not alt:
        return
    for i in range(start, len(self.body)):
        if "\\sphinxincludegraphics" in self.body[i] or "\\includegraphics" in self.body[i]:
            self.body[i] = ("\\BeginAccSupp{method=pdfstringdef,unicode,Alt={" + pdf_alt(alt) + "}}"
                            + self.body[i] + "\\EndAccSupp{}")
            return


def depart_image(self, node: nodes.image) -> None:
    from sphinx.writers.latex import LaTeXTranslator

    LaTeXTranslator.depart_image(self, node)


def setup(app: Sphinx) -> dict:
    from sphinx_exercise import nodes as ex

    def visit_exercise(self, node) -> None:
        label = node.attributes.get("label")
        docname = node.get("docname") or self.builder.env.sphinx_exercise_registry[label]["docname"]
        self.body.append("\\phantomsection\\label{" + self.idescape(f"{docname}:{label}") + "}")
        ex.visit_exercise_enumerable_node(self, node)

    app.setup_extension("sphinx_exercise")
    app.add_node(
        ex.exercise_enumerable_node,
        override=True,
        latex=(visit_exercise, ex.depart_exercise_enumerable_node),
    )
    app.add_node(nodes.image, override=True, latex=(visit_image_with_alt, depart_image))
    app.connect("doctree-resolved", fix_latex_doctree)
    app.connect("builder-inited", keep_root_headers_with_their_text)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
