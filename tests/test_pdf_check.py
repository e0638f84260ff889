"""book/pdf_check.py fails on a broken PDF: fake text, logs and image counts.

The real PDF is checked in CI (.ci/run, stage pdf); these tests only show that each
check can fail. They need no TeX and no poppler (text and image count are given).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BOOK = Path(__file__).resolve().parents[1] / "book"
spec = importlib.util.spec_from_file_location("pdf_check", BOOK / "pdf_check.py")
pdf_check = importlib.util.module_from_spec(spec)
spec.loader.exec_module(pdf_check)

CLEAN_LOG = "Overfull \\hbox (1.5pt too wide) in paragraph at lines 10--11\nOutput written on x.pdf\n"


def titles() -> list[str]:
    pages = pdf_check.toc_pages(BOOK)[1:]
    return [pdf_check.plain_title(pdf_check.page_title(BOOK / f"{p}.md")) for p in pages]


N_BACK = len([p for p in pdf_check.toc_pages(BOOK) if Path(p).name in pdf_check.BACK_MATTER_PAGES])
ENTRY = "Williams, R. J. Simple statistical gradient-following algorithms for connectionist reinforcement learning."


def parts() -> list[str]:
    """The parts as LaTeX prints them: "Part I <title>"; the back matter unnumbered."""
    out = []
    for caption in pdf_check.toc_captions(BOOK):
        m = pdf_check.PART_PREFIX.match(caption)
        out.append(f"Part {m.group(1)}\n\n{caption[m.end():]}" if m else caption)
    return out


LABEL = "Wil92"
MAIN = pdf_check.index_main_chapters(BOOK)
CHAPTER_PAGES = [p for p in pdf_check.toc_pages(BOOK)[1:] if Path(p).name not in pdf_check.BACK_MATTER_PAGES]


def index_text() -> str:
    return "INDEX\n\n" + "\n".join(f"{term}, {main_page(term)}" for term in pdf_check.INDEX_TERMS) + "\n"


def main_page(term: str) -> int:
    """Chapter k starts on page 10 k (fake_toc); a term's main page is the first page of its chapter."""
    return 10 * (CHAPTER_PAGES.index(MAIN[term]) + 1)


def fake_toc() -> str:
    lines = [f"\\contentsline {{chapter}}{{\\numberline {{{k}}}x}}{{{10 * k}}}{{chapter.{k}}}%"
             for k in range(1, len(CHAPTER_PAGES) + 1)]
    back = [f"\\contentsline {{chapter}}{{{name}}}{{{BACK_START + 10 * i}}}{{chapter*.{i}}}%"
            for i, name in enumerate(("Notation", "References"))]
    return "\n".join(lines + [f"\\contentsline {{part}}{{Back matter}}{{{10 * len(CHAPTER_PAGES) + 10}}}{{x}}%"]
                     + back)


BACK_START = 10 * len(CHAPTER_PAGES) + 12  # the notation's first page in fake_toc


HYPHEN = "\\sphinxhyphen{}"


def fake_ind() -> str:
    """makeindex's output for the key terms, as Sphinx writes it (a hyphen as \\sphinxhyphen{})."""
    return "\n".join(f"  \\item \\spxentry{{{term.replace('-', HYPHEN)}}}, "
                     f"\\hyperindexformat{{\\spxpagem}}{{{main_page(term)}}}" for term in pdf_check.INDEX_TERMS)


FAKE_TEX = f"\\bibitem[{LABEL}]{{williams1992}}\n"


def good_text() -> str:
    toc = "\n".join(titles())
    chapters = titles()[:-N_BACK]
    body = "\n\nsome prose\n\n".join(f"Chapter {i}. {t}" for i, t in enumerate(chapters, 1))
    body = parts()[0] + "\n\n" + body + "\n\n" + parts()[-1] + "\n\n" + "\n\n".join(parts()[1:-1])
    body += "\n\nNotation\n\nsymbol meaning in code defined in\n\nReferences\n\nThe works the book relies on.\n\n"
    body += f"[{LABEL}] " + ENTRY + "\n\n" + index_text()
    solutions = "".join(f"Solution to Exercise {i}.1\n" for i in range(pdf_check.count_solutions(BOOK)))
    return f"Contents\n{toc}\n\n{solutions}\n{body}\n"


def without_solutions(text: str) -> str:
    return text.replace("Solution to Exercise", "Exercise")


@pytest.fixture
def book(tmp_path: Path):
    latex, html = tmp_path / "latex", tmp_path / "html"
    latex.mkdir()
    for page in pdf_check.toc_pages(BOOK):
        (html / page).parent.mkdir(parents=True, exist_ok=True)
        (html / f"{page}.html").write_text('<p><img src="a.png"/></p>', encoding="utf-8")
    n_figures = len(pdf_check.toc_pages(BOOK))

    def run(text: str = None, log: str = CLEAN_LOG, images: int = n_figures, extra=(), tex: str = FAKE_TEX,
            ind: str = None):
        (tmp_path / "text.txt").write_text(good_text() if text is None else text, encoding="utf-8")
        (latex / "reinforce-edu.log").write_text(log, encoding="utf-8")
        (latex / "reinforce-edu.tex").write_text(tex, encoding="utf-8")
        (latex / "reinforce-edu.ind").write_text(fake_ind() if ind is None else ind, encoding="utf-8")
        (latex / "reinforce-edu.toc").write_text(fake_toc(), encoding="utf-8")
        return pdf_check.main(["--latex-dir", str(latex), "--html-dir", str(html), "--book-dir", str(BOOK),
                               "--text", str(tmp_path / "text.txt"), "--images", str(images), *extra])

    return run, n_figures


def test_a_good_pdf_passes(book):
    run, _ = book
    assert run() == 0


def test_a_missing_chapter_fails(book):
    run, _ = book
    assert run(text=good_text().replace(titles()[4], "")) == 1


def test_chapters_out_of_order_fail(book):
    run, _ = book
    t = titles()
    text = good_text()
    body_start = text.index("Chapter 1. ")
    body = text[body_start:].replace(t[2], "@@").replace(t[3], t[2]).replace("@@", t[3])
    assert run(text=text[:body_start] + body) == 1


def test_missing_back_matter_fails(book):
    run, _ = book
    assert run(text=good_text().replace("Notation", "Symbols")) == 1


def test_missing_references_page_fails(book):
    run, _ = book
    assert run(text=good_text().replace("References", "Literature")) == 1


def test_references_page_without_entries_fails(book):
    run, _ = book
    assert run(text=good_text().replace(ENTRY, "")) == 1


def test_entries_only_before_the_references_page_fail(book):
    run, _ = book
    text = good_text().replace(ENTRY, "")
    assert run(text=text.replace("Chapter 1. ", ENTRY + "\nChapter 1. ", 1)) == 1


def test_part_number_printed_twice_fails(book):
    run, _ = book
    caption = pdf_check.toc_captions(BOOK)[0]
    m = pdf_check.PART_PREFIX.match(caption)
    assert run(text=good_text().replace(parts()[0], f"Part {m.group(1)}\n\n{caption}")) == 1


def test_numbered_back_matter_part_fails(book):
    run, _ = book
    n = sum(1 for c in pdf_check.toc_captions(BOOK) if pdf_check.PART_PREFIX.match(c))
    back = pdf_check.toc_captions(BOOK)[-1]
    assert run(text=good_text().replace(back, f"Part {pdf_check.roman(n + 1)}\n\n{back}")) == 1


def test_missing_part_fails(book):
    run, _ = book
    assert run(text=good_text().replace(parts()[1], "")) == 1


def test_numbered_back_matter_fails(book):
    run, _ = book
    n = len(titles()) - N_BACK
    assert run(text=good_text().replace("\nNotation\n", f"\nChapter {n + 1}. Notation\n")) == 1


def test_a_chapter_title_only_in_the_contents_fails(book):
    run, _ = book
    t = titles()
    assert run(text=good_text().replace(f"Chapter 5. {t[4]}", "Chapter 5.")) == 1


def test_fewer_images_than_html_figures_fails(book):
    run, n = book
    assert run(images=n - 1) == 1


def test_unresolved_reference_in_text_fails(book):
    run, _ = book
    assert run(text=good_text() + "see Exercise ??.\n") == 1


def test_unresolved_citation_in_text_fails(book):
    run, _ = book
    assert run(text=good_text() + "REINFORCE [?] with reward-to-go\n") == 1


@pytest.mark.parametrize(
    "line",
    [
        "LaTeX Warning: Reference `chapters/07:ex-1' on page 60 undefined on input line 4599.",
        "LaTeX Warning: Citation `sutton2018' on page 3 undefined on input line 12.",
        "LaTeX Warning: There were undefined references.",
        "Missing character: There is no ₜ (U+209C) in font [FreeSerifBold.otf]/OT:script=latn;!",
    ],
)
def test_log_problems_fail(book, line):
    run, _ = book
    assert run(log=CLEAN_LOG + line + "\n") == 1


def test_overfull_box_over_the_limit_fails(book):
    run, _ = book
    wide = "Overfull \\hbox (88.06831pt too wide) detected at line 6157\n"
    assert run(log=CLEAN_LOG + wide) == 1
    assert run(log=CLEAN_LOG + wide, extra=["--max-overfull-pt", "100"]) == 0


def test_a_missing_solution_fails(book):
    run, _ = book
    assert run(text=good_text().replace("Solution to Exercise 0.1", "")) == 1


def test_teacher_build_fails_if_a_solution_is_present(book):
    run, _ = book
    assert run(text=without_solutions(good_text()), extra=["--no-solutions"]) == 0
    assert run(text=without_solutions(good_text()) + "Solution to Exercise 3.1\n", extra=["--no-solutions"]) == 1
    phrase = "the inverse-CDF rule returns the first action"
    assert run(text=good_text() + phrase, extra=["--absent", phrase]) == 1


# ---------------------------------------------------------------- the PDF as a printed book (issue 23, point 4)
def test_code_broken_inside_a_word_fails(book):
    run, _ = book
    at_a_space = "Q(start, a): {'→': 5.0, '↑':␣\n↪5.0}\n"
    assert run(text=good_text() + at_a_space) == 0
    inside_a_word = "ValueError: ... raise ma\n↪x_sweeps\n"  # verbatimforcewraps=true in the old PDF
    assert run(text=good_text() + inside_a_word) == 1


def test_a_long_table_without_its_caption_or_its_guard_fails(book):
    run, _ = book
    assert run(text=good_text().replace("Notation", "Table 10.1 – continued from previous page\n\nNotation")) == 1
    captioned = "Table 10.1: The 32 trajectories\n\nTable 10.1 – continued from previous page\n"
    assert run(text=good_text().replace("some prose", captioned, 1)) == 0
    longtable = "\\begin{savenotes}\\sphinxatlongtablestart\n\\begin{longtable}{ll}\n"
    assert run(tex=FAKE_TEX + longtable) == 1
    assert run(tex=FAKE_TEX + "\\begingroup\\spxlongtablesetup\n" + longtable) == 0


@pytest.mark.parametrize("change", [
    ("symbols", "Table 16.1 – continued from previous page"),          # a numbered table in the back matter
    ("defined in", "de- fined in"),                                     # the notation's broken header
    ("The works the book relies on.", "The works the book relies on. Entries are in book/references.bib; "
     "cite one in a chapter with {cite}`key` (parenthetical)."),       # the old note to authors
])
def test_back_matter_with_numbers_a_broken_header_or_author_notes_fails(book, change):
    run, _ = book
    text = good_text().replace("symbol meaning", "symbols meaning") if change[0] == "symbols" else good_text()
    assert change[0] in text
    assert run(text=text.replace(change[0], change[1], 1)) == 1


def test_an_unclean_bibliography_label_fails(book):
    run, _ = book
    assert run(tex=FAKE_TEX.replace(LABEL, "ACGalle+24"), text=good_text().replace(LABEL, "ACGalle+24")) == 1
    assert run(tex=FAKE_TEX.replace(LABEL, "ACG+24"), text=good_text().replace(LABEL, "ACG+24")) == 0
    assert run(text=good_text().replace(f"[{LABEL}]", "")) == 1  # a label that is not printed


def test_a_missing_index_term_or_one_outside_its_chapter_fails(book):
    run, _ = book
    term = "REINFORCE"
    assert run(ind=fake_ind().replace(f"\\spxentry{{{term}}}", "\\spxentry{something else}")) == 1
    wrong_page = f"\\spxentry{{{term}}}, \\hyperindexformat{{\\spxpagem}}{{{main_page(term) + 10}}}"
    right_page = f"\\spxentry{{{term}}}, \\hyperindexformat{{\\spxpagem}}{{{main_page(term)}}}"
    assert run(ind=fake_ind().replace(right_page, wrong_page)) == 1
    assert run(text=good_text().replace(f"\n{term}, ", "\nsomething, ")) == 1  # not printed in the index


def test_an_index_entry_with_the_glossarys_raw_symbols_fails(book):
    run, _ = book
    old_entry = "  \\item \\spxentry{policy π\\_θ(a \\textbar {} s)}, \\hyperindexformat{\\spxpagem}{171}\n"
    assert run(ind=fake_ind() + "\n" + old_entry) == 1


def test_double_parentheses_fail(book):
    run, _ = book
    assert run(text=good_text() + "with its formula ((15.3) with TRL's advantage scaling\n") == 1
    assert run(text=good_text() + "the return ((4.5)), a number\n") == 1
    assert run(text=good_text() + "the return (4.5), a number\n") == 0


def test_bookmark_titles_are_decoded():
    out = ("\\BOOKMARK [0][-]{chapter.8}{\\376\\377\\0008\\000\\040\\000T\\000h\\000e\\000\\040\\000p\\000o"
           "\\000l\\000i\\000c\\000y\\000\\040\\003\\300\\000\\137\\003\\270}{part.1}% 59\n"
           "\\BOOKMARK [1][-]{section.8.1}{8.1\\040One\\040symbol}{chapter.8}% 60\n")
    assert pdf_check.bookmark_titles(out) == ["8 The policy π_θ", "8.1 One symbol"]


def test_alt_texts_are_read_from_the_pdf_and_file_names_are_not_alt_texts(tmp_path):
    import zlib

    stream = zlib.compress(b"q /Span<</Alt<FEFF0041002000670072006900640020>>>BDC Q")
    pdf = tmp_path / "x.pdf"
    pdf.write_bytes(b"%PDF-1.5\n1 0 obj<</Length 9>>stream\n" + stream + b"\nendstream\nendobj\n"
                    b"2 0 obj<</S/Span/Alt(plain text)>>endobj\n"
                    b"3 0 obj<</Alt(\\376\\377\\000(\\000-\\0001\\000\\051)>>endobj\n")  # as xdvipdfmx writes it
    assert sorted(pdf_check.pdf_alt_texts(pdf)) == ["(-1)", "A grid ", "plain text"]
    for alt in ("../_images/7fb1a864ab3b6dfaa78d9c72ebbb74c263a4a5d9048b641caf73629d109d098d.png", "figure.png"):
        assert pdf_check.FILE_ALT.search(alt)
    assert not pdf_check.FILE_ALT.search("Exact J of the notes' loop over 10,000 episodes, rising from 0.39 to 1.98")


CODE_TEX = ("\\begin{sphinxVerbatim}[commandchars=\\\\\\{\\}]\n"
            "\\PYG{n}{estimates}\\PYG{o}{=}\\PYG{n}{grad}\\PYG{p}{(}\\PYG{l+s+s2}{\\PYGZdq{}}\\PYG{l+s+s2}{mean}"
            "\\PYG{l+s+s2}{\\PYGZdq{}}\\PYG{p}{,} \\PYG{n}{reward\\PYGZus{}to\\PYGZus{}go}\\PYG{o}{=}"
            "\\PYG{k+kc}{False}\\PYG{p}{)}\n\\end{sphinxVerbatim}\n")


def test_a_code_line_of_the_latex_cut_inside_a_name_fails(book):
    """Finding 1 of the referee: `reward_to_` / `go=False)` with no mark, which check 6's "↪" never saw."""
    run, _ = book
    assert pdf_check.verbatim_lines(CODE_TEX) == ['estimates=grad("mean", reward_to_go=False)']
    cut = good_text() + '\nestimates=grad("mean", reward_to_\ngo=False)\n'
    at_a_space = good_text() + '\nestimates=grad("mean",\nreward_to_go=False)\n'
    assert run(text=at_a_space, tex=FAKE_TEX + CODE_TEX) == 0
    assert run(text=cut, tex=FAKE_TEX + CODE_TEX) == 1


def test_images_without_alt_texts_fail_even_when_the_html_has_none():
    """Finding 3 of the referee: a PDF with no /Alt passed because the HTML had no good alt either (0 >= 0)."""
    assert pdf_check.check_alt_count(alts=44, images=44, wanted=44) == []
    assert pdf_check.check_alt_count(alts=0, images=44, wanted=0)
    assert pdf_check.check_alt_count(alts=40, images=44, wanted=40)
    assert pdf_check.check_alt_count(alts=44, images=44, wanted=45)


def test_an_index_entry_only_in_the_back_matter_or_with_its_pages_on_a_wrapped_line_is_read(book):
    """Referee finding 4: "action, 169" pointed only at the glossary; finding 8: a wrapped .ind line lost its
    pages ("leave-one-out baseline" parsed as no pages)."""
    run, _ = book
    glossary_only = f"  \\item \\spxentry{{action}}, \\hyperpage{{{BACK_START + 1}}}\n"
    assert run(ind=fake_ind() + "\n" + glossary_only) == 1
    also_in_a_chapter = f"  \\item \\spxentry{{action}}, \\hyperpage{{20}}, \\hyperpage{{{BACK_START + 1}}}\n"
    assert run(ind=fake_ind() + "\n" + also_in_a_chapter) == 0
    wrapped = ("  \\item \\spxentry{leave-one-out baseline}, \n"
               "\t\t\\hyperindexformat{\\spxpagem}{111}, \\hyperpage{112}\n"
               "  \\item \\spxentry{loss}, \\hyperpage{90}\n")
    assert pdf_check.index_items(wrapped) == {"leave-one-out baseline": [(111, True), (112, False)],
                                              "loss": [(90, False)]}


def test_a_pointer_to_the_authors_guide_in_a_chapter_fails(book):
    """Referee finding 8: the intro's pointer to book/CONTRIBUTING.md (PDF p. 8) passed: only the back matter
    was read."""
    run, _ = book
    note = "What it does not read is listed in the repository's book/CONTRIBUTING.md: numbers in words"
    assert run(text=good_text().replace("Chapter 1. ", note + "\n\nChapter 1. ", 1)) == 1


LONG_TABLE_TEX = ("\\begin{longtable}{lll}\n\\sphinxtoprule\n\\sphinxstyletheadfamily \n\\sphinxAtStartPar\nequation\n"
                  "&\\sphinxstyletheadfamily \n\\sphinxAtStartPar\nchapter\n\\\\\n\\endfirsthead\n")


def test_a_long_table_that_starts_with_its_header_and_a_row_at_the_foot_of_a_page_fails():
    """Referee finding 8: check 7 only read the LaTeX for the guard; this reads the PDF's pages."""
    headers = pdf_check.long_table_headers(LONG_TABLE_TEX)
    assert headers == [["equation", "chapter"]]
    orphan = "prose\n\n   equation     chapter     computed by\n   eq-mdp-step  The MDP  envs\n" \
             "                                    continues on next page\n\n   175\n"
    kept = orphan.replace("   eq-mdp-step", "   eq-a  x  y\n   eq-b  x  y\n   eq-mdp-step")
    continued = "(continued)\n" + orphan
    assert pdf_check.orphaned_table_starts([orphan], headers)
    assert pdf_check.orphaned_table_starts([kept], headers) == []
    assert pdf_check.orphaned_table_starts([continued], headers) == []
