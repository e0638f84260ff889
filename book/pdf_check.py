"""Check the PDF edition after `jupyter-book build book/ --builder pdflatex`.

    python book/pdf_check.py [--latex-dir book/_build/latex] [--html-dir book/_build/html]
                             [--book-dir book] [--max-overfull-pt 2.0]
                             [--absent TEXT ...]

Checks, each printed with its numbers; exit code 1 if any fails:

1. pdftotext shows every chapter of book/_toc.yml as "Chapter <n>. <title>" with the
   number of the HTML, in the order of the table of contents, no extra numbered chapter,
   and the back matter (Notation, References), unnumbered, after the last chapter, in
   toc order. The parts: a caption "Part <N> — <title>" as "Part <N> <title>" (LaTeX's
   numeral, the caption's prefix not doubled); a caption without it (Back matter) as an
   unnumbered part (no "Part <N+1>").
1b. The references page holds its bibliography: at least one title of
   book/references.bib appears after the page's title.
2. `pdfimages -list` counts at least as many images (type "image"; soft masks not
   counted) as the HTML build has figures (<img> in the chapter pages of the HTML).
3. No "??" (undefined reference) and no "[?]" (undefined citation) in the text; the
   LaTeX log reports no undefined reference or citation and no missing glyph
   ("Missing character").
4. No overfull \\hbox in the LaTeX log wider than --max-overfull-pt (default 2 pt).
5. Solutions: "Solution to Exercise" appears once per {solution} of the pages; with
   --no-solutions (the teacher's build, hide_solutions: true) it appears nowhere.
   --absent TEXT: TEXT does not occur in the PDF.

Needs poppler-utils (pdftotext, pdfimages). Only the standard library.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

OVERFULL_HBOX = re.compile(r"Overfull \\hbox \((\d+(?:\.\d+)?)pt too wide\)[^\n]*")
UNDEFINED = re.compile(
    r"(LaTeX Warning: (?:Hyper reference|Reference|Citation) `[^']*' on page \S+ undefined"
    r"|There were undefined (?:references|citations)"
    r"|Missing character: [^\n]*)"
)
BACK_MATTER_PAGES = ("notation", "references")  # unnumbered, after the chapters, in toc order
REFERENCES_PAGE = "references"
PART_PREFIX = re.compile(r"^Part\s+([IVXLCDM]+)\s*[—–:-]\s*")


def normalise(text: str) -> str:
    """One space between words, no soft hyphens; quotes as ASCII (titles in the toc)."""
    text = text.replace("\u00ad", "").replace("’", "'").replace("‘", "'")
    return re.sub(r"\s+", " ", text).strip()


def toc_captions(book_dir: Path) -> list[str]:
    """The parts' captions of _toc.yml, in order."""
    captions = []
    for line in (book_dir / "_toc.yml").read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\s*-?\s*caption:\s*(.+?)\s*$", line)
        if m:
            captions.append(m.group(1).strip("\"'"))
    return captions


def bib_titles(book_dir: Path) -> list[str]:
    """The titles of book/references.bib (braces dropped)."""
    bib = book_dir / "references.bib"
    if not bib.is_file():
        return []
    titles = re.findall(r"^\s*title\s*=\s*\{(.*)\}\s*,?\s*$", bib.read_text(encoding="utf-8"), re.M)
    return [t.replace("{", "").replace("}", "") for t in titles]


def toc_pages(book_dir: Path) -> list[str]:
    """Pages of _toc.yml in order (root first). A small reader for the jb-book format."""
    pages = []
    for line in (book_dir / "_toc.yml").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].rstrip()
        m = re.match(r"^\s*(?:-\s*)?(?:root|file):\s*(\S+)\s*$", line)
        if m:
            pages.append(m.group(1))
    return pages


def page_title(path: Path) -> str:
    """The first level-1 heading of a MyST page (outside code cells)."""
    in_code = False
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            in_code = not in_code
            continue
        if not in_code and line.startswith("# "):
            return line[2:].strip()
    raise ValueError(f"{path}: no '# ' title")


def plain_title(title: str) -> str:
    """A MyST title as pdftotext shows it: $...$ math and `code` as plain text."""
    title = title.replace("`", "")
    title = re.sub(r"\$([^$]*)\$", lambda m: m.group(1), title)
    title = title.replace("\\theta", "θ").replace("\\pi", "π").replace("\\gamma", "γ")
    return re.sub(r"[\\{}]", "", title)


def title_pattern(title: str) -> re.Pattern:
    """Match a title in pdftotext output: words in order; math/subscripts may be split."""
    words = re.findall(r"\w+", plain_title(title))
    return re.compile(r"\W+".join(re.escape(w) for w in words), re.IGNORECASE)


def check_titles(text: str, book_dir: Path, found_at: dict | None = None) -> list[str]:
    """Each chapter as "Chapter <n>. <title>" (its opening and running heads), n = its
    number in the HTML, in toc order; then the back matter, unnumbered. found_at gets
    the position of each back-matter page's title (toc order)."""
    problems = []
    found_at = {} if found_at is None else found_at
    pages = toc_pages(book_dir)[1:]
    chapters = [p for p in pages if Path(p).name not in BACK_MATTER_PAGES]
    pos = 0
    for number, page in enumerate(chapters, 1):
        title = page_title(book_dir / f"{page}.md")
        pattern = re.compile(rf"Chapter\s+{number}\.?\s+" + title_pattern(title).pattern, re.IGNORECASE)
        m = pattern.search(text, pos)
        if m is None:
            problems.append(f"'Chapter {number}. {title}' ({page}) not found after character {pos} (toc order)")
        else:
            pos = m.end()
            print(f"  ok  Chapter {number}. {title!r} ({page}) at character {m.start()}")
    extra = re.search(rf"Chapter\s+{len(chapters) + 1}\b", text)
    if extra:
        problems.append(f"a chapter numbered {len(chapters) + 1}: the HTML has {len(chapters)} numbered chapters")
    for page in [p for p in pages if Path(p).name in BACK_MATTER_PAGES]:
        title = page_title(book_dir / f"{page}.md")
        m = title_pattern(title).search(text, pos)
        if m is None:
            problems.append(f"back matter page {title!r} ({page}) not found after the last chapter (toc order)")
        else:
            pos = m.end()
            found_at[page] = m.start()
            print(f"  ok  {title} (back matter, unnumbered) at character {m.start()}")
    return problems


def check_parts(text: str, book_dir: Path) -> list[str]:
    """"Part <N> — <title>" prints as "Part <N> <title>"; a caption without the prefix is unnumbered."""
    problems = []
    numbered = 0
    for caption in toc_captions(book_dir):
        m = PART_PREFIX.match(caption)
        rest = caption[m.end():] if m else caption
        words = r"\W+".join(re.escape(w) for w in re.findall(r"\w+", rest))
        if m:
            numbered += 1
            found = re.search(rf"Part\s+{m.group(1)}\s+{words}", text, re.IGNORECASE)
            shown = f"Part {m.group(1)} {rest}"
        else:
            found = re.search(words, text, re.IGNORECASE)
            shown = f"{rest} (unnumbered)"
        if found is None:
            problems.append(f"part {shown!r} (caption {caption!r}) not found")
        else:
            print(f"  ok  part {shown!r} at character {found.start()}")
    doubled = re.search(r"Part\s+[IVXLCDM]+\s+Part\s+[IVXLCDM]+\s*[—–]", text)
    if doubled:
        problems.append(f"a part's number printed twice: {normalise(doubled.group(0))!r}")
    extra = roman(numbered + 1)
    if re.search(rf"\bPart\s+{extra}\b", text):
        problems.append(f"a 'Part {extra}': the toc has {numbered} numbered parts")
    return problems


def roman(n: int) -> str:
    out = ""
    for value, letters in ((1000, "M"), (900, "CM"), (500, "D"), (400, "CD"), (100, "C"), (90, "XC"),
                           (50, "L"), (40, "XL"), (10, "X"), (9, "IX"), (5, "V"), (4, "IV"), (1, "I")):
        while n >= value:
            out, n = out + letters, n - value
    return out


def check_references(text: str, book_dir: Path, found_at: dict) -> list[str]:
    """The references page (its title where check_titles found it, after the chapters
    and the notation) is followed by at least one entry of references.bib."""
    page = next((p for p in toc_pages(book_dir) if Path(p).name == REFERENCES_PAGE), None)
    if page is None:
        print("  (no references page in _toc.yml)")
        return []
    title = page_title(book_dir / f"{page}.md")
    if page not in found_at:
        return [f"references page {title!r} not found after the chapters"]
    after = text[found_at[page]:]
    titles = bib_titles(book_dir)
    found = [t for t in titles if title_pattern(t).search(after)]
    print(f"  bibliography entries on the references page: {len(found)} of {len(titles)} titles of references.bib")
    if not found:
        return [f"no entry of references.bib after the references page's title {title!r}"]
    return []


def html_figures(html_dir: Path, book_dir: Path) -> int:
    count = 0
    for page in toc_pages(book_dir):
        html = html_dir / f"{page}.html"
        if not html.is_file():
            raise FileNotFoundError(f"{html}: build the HTML first")
        count += len(re.findall(r"<img\b", html.read_text(encoding="utf-8")))
    return count


def pdf_images(pdf: Path) -> int:
    listing = subprocess.run(["pdfimages", "-list", str(pdf)], check=True, capture_output=True, text=True).stdout
    rows = listing.splitlines()[2:]  # two header lines
    return sum(1 for row in rows if len(row.split()) > 2 and row.split()[2] == "image")


def check_log(log: str, max_overfull_pt: float) -> list[str]:
    problems = [f"LaTeX log: {m.group(0).strip()}" for m in UNDEFINED.finditer(log)]
    widths = [(float(m.group(1)), m.group(0)) for m in OVERFULL_HBOX.finditer(log)]
    too_wide = [line for width, line in widths if width > max_overfull_pt]
    problems += [f"LaTeX log (limit {max_overfull_pt} pt): {line}" for line in too_wide]
    widest = max((w for w, _ in widths), default=0.0)
    print(f"  overfull hboxes: {len(widths)}, widest {widest:.2f} pt, limit {max_overfull_pt} pt")
    return problems


def check_text(text: str, absent: list[str]) -> list[str]:
    problems = []
    for mark in ("??", "[?]"):
        n = text.count(mark)
        if n:
            i = text.index(mark)
            problems.append(f'"{mark}" occurs {n} times in the text, first: ...'
                            f'{normalise(text[max(0, i - 60):i + 10])}...')
    for phrase in absent:
        if normalise(phrase) in normalise(text):
            problems.append(f"text that must be absent is present: {phrase!r}")
    return problems


def count_solutions(book_dir: Path) -> int:
    return sum(
        len(re.findall(r"^[`:]{3,}\{solution\}", (book_dir / f"{p}.md").read_text(encoding="utf-8"), re.M))
        for p in toc_pages(book_dir)
    )


def check_solutions(text: str, book_dir: Path, hidden: bool) -> list[str]:
    expected = 0 if hidden else count_solutions(book_dir)
    found = len(re.findall(r"Solution to Exercise", text))
    print(f"  solutions in the PDF: {found}, expected {expected}" + (" (hide_solutions)" if hidden else ""))
    if found != expected:
        return [f"{found} solutions in the PDF, expected {expected}"]
    return []


def main(argv: list[str] | None = None) -> int:
    here = Path(__file__).resolve().parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--latex-dir", type=Path, default=here / "_build" / "latex")
    ap.add_argument("--html-dir", type=Path, default=here / "_build" / "html")
    ap.add_argument("--book-dir", type=Path, default=here)
    ap.add_argument("--name", default="reinforce-edu", help="name of the .pdf/.log in --latex-dir")
    ap.add_argument("--max-overfull-pt", type=float, default=2.0)
    ap.add_argument("--absent", action="append", default=[], help="text that must not be in the PDF")
    ap.add_argument("--no-solutions", action="store_true", help="the teacher's build: no solution may appear")
    ap.add_argument("--text", type=Path, help="use this text instead of pdftotext (tests)")
    ap.add_argument("--images", type=int, help="use this image count instead of pdfimages (tests)")
    args = ap.parse_args(argv)

    pdf = args.latex_dir / f"{args.name}.pdf"
    log = args.latex_dir / f"{args.name}.log"
    if args.text is not None:
        text = args.text.read_text(encoding="utf-8")
    else:
        text = subprocess.run(["pdftotext", str(pdf), "-"], check=True, capture_output=True, text=True).stdout
    problems: list[str] = []

    print("1. chapter titles in toc order, back matter, parts")
    found_at: dict = {}
    problems += check_titles(text, args.book_dir, found_at)
    problems += check_parts(text, args.book_dir)

    print("1b. the references page and its bibliography")
    problems += check_references(text, args.book_dir, found_at)

    print("2. images")
    figures = html_figures(args.html_dir, args.book_dir)
    images = args.images if args.images is not None else pdf_images(pdf)
    print(f"  PDF images: {images}, HTML figures (<img> in the toc's pages): {figures}")
    if images < figures:
        problems.append(f"the PDF has {images} images, the HTML {figures} figures")

    print("5. exercises' solutions")
    problems += check_solutions(text, args.book_dir, args.no_solutions)

    print("3./4. references, glyphs, overfull boxes")
    problems += check_text(text, args.absent)
    problems += check_log(log.read_text(encoding="utf-8", errors="replace"), args.max_overfull_pt)

    for p in problems:
        print("FAIL:", p)
    print("PDF check", "FAILED" if problems else "passed", f"({len(problems)} problems)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
