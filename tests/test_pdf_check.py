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


def good_text() -> str:
    toc = "\n".join(titles())
    chapters = titles()[:-N_BACK]
    body = "\n\nsome prose\n\n".join(f"Chapter {i}. {t}" for i, t in enumerate(chapters, 1))
    body = parts()[0] + "\n\n" + body + "\n\n" + parts()[-1] + "\n\n" + "\n\n".join(parts()[1:-1])
    body += "\n\nNotation\n\nsymbols\n\nReferences\n\nThe works the book relies on.\n\n" + ENTRY + "\n"
    solutions = "".join(f"Solution to Exercise {i}.1\n" for i in range(pdf_check.count_solutions(BOOK)))
    return f"Contents\n{toc}\n\n{body}\n{solutions}"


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

    def run(text: str = None, log: str = CLEAN_LOG, images: int = n_figures, extra=()):
        (tmp_path / "text.txt").write_text(good_text() if text is None else text, encoding="utf-8")
        (latex / "reinforce-edu.log").write_text(log, encoding="utf-8")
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
