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
"""

from __future__ import annotations

import re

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
    Inline math counts as its source's length / 1.6 and does not break."""
    natural, widest = 0.0, 0.0
    for node in entry.findall(lambda n: isinstance(n, (nodes.math, nodes.Text))):
        if isinstance(node, nodes.math):
            w = len(node.astext()) / 1.6
            natural, widest = natural + w, max(widest, w)
        elif not any(isinstance(a, nodes.math) for a in _ancestors(node)):
            text = node.astext()
            natural += len(text)
            widest = max([widest] + [len(word) for word in text.split()])
    return natural, widest


def _ancestors(node: nodes.Node):
    while node.parent is not None:
        node = node.parent
        yield node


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
            for i, entry in enumerate(row.children[: len(specs)]):
                n, w = cell_widths(entry)
                natural[i], widest[i] = max(natural[i], n), max(widest[i], w)
        if sum(natural) + 2 * len(specs) <= LINE_CHARS:
            continue  # its "l" columns fit
        for spec, n, w in zip(specs, natural, widest):
            spec["colwidth"] = max(round(min(n, 50)), round(w) + 4)  # + the cell's padding
        table["classes"].append("colwidths-given")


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
    small_wide_tables(doctree)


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
    app.connect("doctree-resolved", fix_latex_doctree)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
