"""book/_ext/latex_fixes.py: the PDF's code sizes, long tables, index entries and figures' alt text.

The whole PDF is built and checked in CI (.ci/run, stage pdf, book/pdf_check.py); these tests need no TeX:
they call the fixes on small doctrees, and build a small Sphinx project with the LaTeX builder (no xelatex)
to read the .tex it writes.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from docutils import nodes
from docutils.utils import new_document
from sphinx import addnodes

BOOK = Path(__file__).resolve().parents[1] / "book"
spec = importlib.util.spec_from_file_location("latex_fixes", BOOK / "_ext" / "latex_fixes.py")
latex_fixes = importlib.util.module_from_spec(spec)
spec.loader.exec_module(latex_fixes)


@pytest.mark.parametrize("longest, size", [
    (80, None), (96, None), (97, "\\footnotesize"), (108, "\\footnotesize"), (109, None),
    (123, None), (300, None),
])
def test_code_is_shrunk_to_the_footnote_size_at_most_and_a_block_that_wraps_anyway_not_at_all(longest, size):
    assert latex_fixes.code_size("short line\n" + "x" * longest + "\n") == size


def test_a_long_code_block_gets_its_size_around_it_and_a_short_one_nothing():
    doc = new_document("x")
    doc += nodes.literal_block("", "y" * 100)
    doc += nodes.literal_block("", "short")
    latex_fixes.smaller_long_code(doc)
    kinds = [(type(n).__name__, n.astext()) for n in doc.children]
    assert kinds == [("raw", "\\begingroup\\fvset{fontsize=\\footnotesize}\n"), ("literal_block", "y" * 100),
                     ("raw", "\\endgroup\n"), ("literal_block", "short")]


def test_every_column_of_a_long_table_keeps_its_longest_word():
    # the notation's first table: symbol, meaning, in code, "defined in" (cells "ch. 7"); the old widths gave
    # the last column 11 of 136 parts of the line, and its header printed as "de- / fined / in"
    natural, widest = [40.0, 120.0, 110.0, 10.0], [12.0, 14.0, 30.0, 7.0 * latex_fixes.BOLD]
    widths = latex_fixes.column_widths(natural, widest)
    assert sum(widths) == pytest.approx(latex_fixes.LINE_CHARS)
    for width, word in zip(widths, widest):
        assert width >= word + latex_fixes.CELL_PADDING - 1e-9
    assert widths[1] > widths[0] and widths[2] > widths[3]


def test_a_cells_longest_piece_breaks_at_spaces_hyphens_and_underscores():
    cell = nodes.entry("", nodes.paragraph("", "", nodes.literal("", "eq-expectations-mighty-twenty"),
                                           nodes.Text(" and value_iteration")))
    natural, widest = latex_fixes.cell_widths(cell)
    assert natural == len("eq-expectations-mighty-twenty and value_iteration")
    assert widest == len("expectations-")


def test_a_long_tables_header_keeps_its_words_whole():
    def row(*cells):
        return nodes.row("", *[nodes.entry("", nodes.paragraph("", text)) for text in cells])

    # the notation's tables: the old widths gave "defined in" 11 of 136 parts of the line ("de- / fined / in")
    group = nodes.tgroup(cols=4)
    for _ in range(4):
        group += nodes.colspec(colwidth=1)
    group += nodes.thead("", row("symbol", "meaning", "in code", "defined in"))
    group += nodes.tbody("", *[row("pi(a | s), V", "a long meaning " * 8, "policy[s, a] " * 9, "ch. 7")
                               for _ in range(32)])
    doc = new_document("x")
    doc += nodes.table("", group)
    latex_fixes.wrap_long_tables(doc)
    widths = [spec["colwidth"] for spec in group.children if isinstance(spec, nodes.colspec)]
    widths = [latex_fixes.LINE_CHARS * w / sum(widths) for w in widths]  # \X{w}{sum}: shares of the line
    assert widths[3] >= len("defined") * latex_fixes.BOLD + latex_fixes.CELL_PADDING - 0.1


def _long_table(rows: int, caption: str | None) -> nodes.table:
    table = nodes.table()
    if caption:
        table += nodes.title("", caption)
    group = nodes.tgroup(cols=1)
    group += nodes.colspec(colwidth=1)
    body = nodes.tbody()
    for i in range(rows):
        body += nodes.row("", nodes.entry("", nodes.paragraph("", f"row {i}")))
    group += body
    table += group
    return table


def test_a_long_table_gets_its_guard_and_without_a_caption_no_table_number():
    doc = new_document("x")
    doc += _long_table(32, None)
    doc += _long_table(32, "The 32 trajectories")
    doc += _long_table(5, None)
    latex_fixes.long_tables_start_well(doc)
    raws = [n.astext() for n in doc.children if isinstance(n, nodes.raw)]
    assert raws == ["\\begingroup\\spxlongtablesetup\\spxuncaptionedtable\n", "\\endgroup\n",
                    "\\begingroup\\spxlongtablesetup\n", "\\endgroup\n"]


@pytest.mark.parametrize("term, words", [
    ("policy π_θ(a | s)", ["policy"]), ("state sₜ and action aₜ", ["state", "action"]),
    ("Monte Carlo estimate Ĵ_N", ["Monte Carlo"]), ("transition probability P(s′ | s, a)",
                                                           ["transition probability"]),
    ("horizon H", ["horizon"]), ("surrogate J̃(θ)", ["surrogate objective"]),
])
def test_a_glossary_term_is_indexed_by_its_words(term, words):
    assert latex_fixes.glossary_index_words(term) == words


def test_glossary_entries_are_not_main_and_other_entries_are_left_alone():
    doc = new_document("x")
    glossary_index = addnodes.index(entries=[("single", "policy π_θ(a | s)", "term-policy", "main", None)])
    doc += nodes.term("", "policy π_θ(a | s)", glossary_index)
    chapter_index = addnodes.index(entries=[("single", "REINFORCE", "index-0", "main", None)])
    doc += chapter_index
    latex_fixes.glossary_index_entries(doc)
    assert glossary_index["entries"] == [("single", "policy", "term-policy", "", None)]
    assert chapter_index["entries"] == [("single", "REINFORCE", "index-0", "main", None)]


def _latex_build(tmp_path: Path, page: str) -> str:
    from sphinx.cmd.build import build_main

    src = tmp_path / "src"
    src.mkdir()
    (src / "conf.py").write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(BOOK / '_ext')!r})\n"
        "extensions = ['myst_parser', 'latex_fixes']\n"
        "latex_documents = [('index', 'small.tex', 'Small', 'x', 'manual')]\n", encoding="utf-8")
    (src / "index.md").write_text(page, encoding="utf-8")
    (src / "grid.png").write_bytes(
        bytes.fromhex("89504e470d0a1a0a0000000d49484452000000010000000108060000001f15c489"
                      "0000000d4944415478da63f8cfc0f01f0005000201a0e0c4ae0000000049454e44ae426082"))
    assert build_main(["-q", "-b", "latex", str(src), str(tmp_path / "out")]) == 0
    return (tmp_path / "out" / "small.tex").read_text(encoding="utf-8")


def test_an_images_alt_text_goes_into_the_pdf_as_its_alt(tmp_path):
    alt = "The grid world: start at (0, 0), exits +5 and +4, a penalty of -1; 100% of it in policy_evaluation"
    tex = _latex_build(tmp_path, f"# Page\n\n![{alt}](grid.png)\n\n![](grid.png)\n")
    wrapped = "\\BeginAccSupp{method=pdfstringdef,unicode,Alt={The grid world: start at (0, 0), exits +5 and +4, " \
              "a penalty of -1; 100\\% of it in policy\\textunderscore{}evaluation}}\\sphinxincludegraphics"
    assert wrapped in tex
    assert tex.count("\\BeginAccSupp") == 1 and tex.count("\\EndAccSupp{}") == 1  # the image without an alt
    assert tex.count("\\sphinxincludegraphics") == 2


def test_greek_with_a_subscript_in_a_title_is_math_in_the_pdf():
    """Chapter 8's opening set "The policy π_θ" in capitals: "Π_Θ" with a raw underscore (referee finding 6)."""
    doc = new_document("x")
    section = nodes.section()
    section += nodes.title("", "The policy π_θ")
    section += nodes.paragraph("", "the policy π_θ in the text stays")
    doc += section
    latex_fixes.greek_math_in_titles(doc)
    title = section[0]
    assert [type(n).__name__ for n in title.children] == ["Text", "raw"]
    assert title[1].astext() == "\\texorpdfstring{\\protect\\(\\pi_\\theta\\protect\\)}{πθ}"
    assert section[1].astext() == "the policy π_θ in the text stays"


@pytest.mark.parametrize("tex, bookmark", [
    ("s \\xrightarrow{a} s'", "s –a→ s′"), ("G_t", "Gₜ"), ("r_t", "rₜ"), ("\\gamma^t", "γᵗ"), ("(2, 3)", "(2, 3)"),
    ("Q", "Q"), ("\\pi_\\theta", "π_θ"),
])
def test_a_titles_math_gets_a_plain_text_bookmark(tex, bookmark):
    """Referee finding 13: the bookmark "2.2 One step: s a s'" had lost its arrow."""
    assert latex_fixes.tex_bookmark(tex) == bookmark


def test_an_intro_heading_before_a_table_needs_the_tables_lines():
    """Referee finding 10: "Map of the book" stood at the foot of a page, its table on the next."""
    section = nodes.section()
    heading = nodes.paragraph("", "Map of the book")
    table = nodes.table("", nodes.tgroup("", nodes.tbody("", *[nodes.row() for _ in range(18)])))
    section += [nodes.paragraph("", "text"), heading, nodes.raw("", "\\begingroup\\footnotesize\n", format="latex"),
                table]
    assert latex_fixes.root_header_needs(heading) == 4 + 27
    assert latex_fixes.root_header_needs(section[0]) == 8


def test_short_inline_code_keeps_its_spaces_and_long_code_or_code_in_a_table_does_not():
    """Referee finding 5: `max(m.sum(), 1)` printed as "max(m." / "sum(), 1)"."""
    doc = new_document("x")
    short, long_ = nodes.literal("", "max(m.sum(), 1)"), nodes.literal("", "a = b " * 10)
    doc += nodes.paragraph("", "", short, long_)
    cell = nodes.literal("", "policy[s, a]")
    row = nodes.row("", nodes.entry("", nodes.paragraph("", "", cell)))
    doc += nodes.table("", nodes.tgroup("", nodes.tbody("", row)))
    latex_fixes.tie_short_inline_code(doc)
    assert short.astext() == "max(m.sum(),\u00a01)"
    assert long_.astext() == "a = b " * 10 and cell.astext() == "policy[s, a]"
