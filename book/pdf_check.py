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
6. Code breaks only at spaces: a continued line of code ("↪" at its start) follows a line that ends with the
   visible space "␣" of a break at a space, never a word cut in two; and no line of a code block of the
   LaTeX (sphinxVerbatim) is printed cut inside a name ("reward_to_" / "go=False)") without a mark.
7. Long tables: every "Table N.M – continued from previous page" follows the caption "Table N.M" (a table
   without a caption continues as "(continued)"), and in the LaTeX every longtable starts with
   \\spxlongtablesetup (caption, header and the first rows kept together, \\Needspace); in the PDF
   (pdftotext -layout) no long table starts with its header and fewer than three lines of rows on a page
   that ends with "continues on next page".
8. Back matter: after the notation's title no "Table N.M" or "Figure N.M" (it is unnumbered); its tables'
   header reads "defined in" (no "de- fined"); no note to authors in the PDF (AUTHOR_NOTES, no pointer to
   book/CONTRIBUTING.md on any page, and in the back matter no path into book/ or tests/ and no role syntax
   like {cite}).
9. Bibliography labels: each \\bibitem label of the LaTeX is clean (letters, an optional "+", two digits,
   an optional letter: "ACG+24", never "ACGalle+24" from a TeX accent) and printed in the references.
10. The index: each term of INDEX_TERMS is in the index (makeindex's .ind and the PDF's last pages), with
   its main (bold) page inside the chapter whose `{index}` entry marks it main ("!term"); no index entry
   holds a raw underscore or a symbol of the glossary ("π_θ(a | s)"), and none points only at the back
   matter (a glossary word with no chapter's entry). Wrapped lines of the .ind keep their pages.
11. Equation references: no "((4.5)" in the text (an {eq} between parentheses).
12. Structure: the PDF has the metadata (Title, Subject, Keywords), a bookmark for every chapter (hyperref's
   .out) and one figure alt text (/Alt) for every image `pdfimages` counts, and no fewer than the HTML has
   images with a real alt (not empty, not a file name).

Needs poppler-utils (pdftotext, pdfimages). Only the standard library.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import unicodedata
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


def plain_math_letters(text: str) -> str:
    """Math letters as letters ("𝜋𝜃", U+1D70B, as "πθ"), one character for one: positions in the text stay."""
    def plain(c: str) -> str:
        n = unicodedata.normalize("NFKC", c)
        return n if len(n) == 1 else c
    return re.sub("[\U0001d400-\U0001d7ff]", lambda m: plain(m.group(0)), text)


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
    """Match a title in pdftotext output: words in order; math/subscripts may be split, and a symbol with its
    subscript may be printed as math, without the "_" ("π_θ" as "πθ")."""
    words = re.findall(r"[^\W_]+", plain_title(title))
    pattern = re.escape(words[0]) if words else ""
    for before, word in zip(words, words[1:]):
        pattern += (r"[\W_]*" if min(len(before), len(word)) == 1 else r"[\W_]+") + re.escape(word)
    return re.compile(pattern, re.IGNORECASE)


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


AUTHOR_NOTES = (  # notes to the book's authors that once stood on readers' pages (book/CONTRIBUTING.md has them)
    "cite one in a chapter with",
    "fails when an entry names a symbol",
    "fails when an equation the library computes",
)
AUTHOR_POINTERS = ("CONTRIBUTING.md", "CONTRIBUTING", "developers' guide")
# The book's key terms: each must be in the index, its main page in the chapter whose {index} entry marks it "!".
INDEX_TERMS = (
    "REINFORCE", "baseline", "Bellman equation", "GRPO", "softmax", "return", "policy gradient",
    "value function", "trajectory", "Monte Carlo", "advantage", "Markov decision process", "discount factor",
    "policy", "action value", "value iteration", "reward-to-go", "RLOO", "log-derivative trick",
    "policy gradient theorem", "expected return", "surrogate objective", "KL penalty", "importance ratio",
    "TRL", "logits",
)
CLEAN_LABEL = re.compile(r"^[A-Za-z]{1,5}\+?\d{2}[a-z]?$")
INDEX_DIRECTIVE = re.compile(r"^```\{index\}\s*(.+?)\s*$", re.M)


def code_wraps(text: str, source: list[str] | None = None) -> list[str]:
    """Continued code lines ("↪") broken inside a word: the line before does not end with the visible space "␣"
    of a break at a space, nor (pdftotext does not always print the "␣" just before) does the continued text
    follow a space in a code line of the LaTeX (`source`)."""
    lines = text.splitlines()
    bad = []
    for i, line in enumerate(lines[1:], 1):
        if not line.lstrip().startswith("↪"):
            continue
        rest = line.strip()[1:].strip()
        found = [src for src in (source or ()) if rest and rest in src]
        if lines[i - 1].rstrip().endswith("␣"):
            continue
        if any(src[k - 1] == " " for src in found for k in occurrences(src, rest) if k > 0):
            continue
        bad.append(f"{lines[i - 1].rstrip()[-30:]} / {line.strip()[:30]}")
    return bad


def occurrences(text: str, part: str) -> list[int]:
    return [m.start() for m in re.finditer(re.escape(part), text)]


PYGZ = {"us": "_", "ob": "{", "cb": "}", "bs": "\\", "ca": "^", "am": "&", "lt": "<", "gt": ">", "sh": "#",
        "pc": "%", "dl": "$", "hy": "-", "sq": "'", "dq": '"', "ti": "~", "at": "@", "lb": "[", "rb": "]"}
VERBATIM = re.compile(r"\\begin\{sphinxVerbatim\}(?:\[[^\n]*\])?\n(.*?)\\end\{sphinxVerbatim\}", re.S)


def verbatim_lines(tex: str) -> list[str]:
    """The lines of the LaTeX's code blocks and outputs as printed (Pygments' mark-up removed)."""
    lines = []
    for body in VERBATIM.findall(tex):
        for line in body.splitlines():
            line = re.sub(r"\\PYGZ(\w\w)\{\}", lambda m: "\0" + m.group(1) + "\0", line)
            line = re.sub(r"\\PYG\{[^{}]*\}", "", line).replace("{", "").replace("}", "")
            line = re.sub(r"\0(\w\w)\0", lambda m: PYGZ.get(m.group(1), ""), line)
            if line.strip():
                lines.append(line.strip())
    return lines


def code_cut_in_words(text: str, source: list[str]) -> list[str]:
    """Printed lines that are a code line of the LaTeX cut inside a name: the printed line is the start of the
    source line, which goes on, and the characters either side of the cut are letters, digits or "_"."""
    starts: dict[str, list[str]] = {}
    for line in source:
        if len(line) > 12:
            starts.setdefault(line[:12], []).append(line)
    whole = set(source)
    bad = []
    for printed in text.splitlines():
        p = printed.strip()
        if p in whole:
            continue
        for line in starts.get(p[:12], ()) if len(p) >= 12 else ():
            cut = line[len(p) - 1:len(p) + 1].replace("_", "a")
            if len(line) > len(p) and line.startswith(p) and cut.isalnum():
                bad.append(f"{p[-30:]} / {line[len(p):len(p) + 30]}")
                break
    return bad


def check_code_wraps(text: str, tex: str = "") -> list[str]:
    source = verbatim_lines(tex)
    bad = code_wraps(text, source)
    cut = code_cut_in_words(text, source)
    print(f"  code lines of the LaTeX printed cut inside a name (no mark): {len(cut)}")
    bad += cut
    continued = sum(1 for line in text.splitlines() if line.lstrip().startswith("↪"))
    print(f"  continued code lines: {continued}, of them broken inside a word: {len(bad)}")
    return [f"code broken inside a word: {b!r}" for b in bad[:10]] + (
        [f"... and {len(bad) - 10} more"] if len(bad) > 10 else [])


def check_long_tables(text: str, tex: str) -> list[str]:
    problems = []
    flat = normalise(text)
    continued = list(re.finditer(r"Table (\d+\.\d+) [–-] continued from previous page", flat))
    for m in continued:
        if not re.search(rf"Table {re.escape(m.group(1))}:", flat[:m.start()]):
            problems.append(f"Table {m.group(1)} continues from a previous page but its caption is not before it")
    starts = [m.start() for m in re.finditer(r"\\begin\{longtable\}", tex)]
    unguarded = [s for s in starts if "\\spxlongtablesetup" not in tex[max(0, s - 600):s]]
    print(f"  long tables: {len(starts)}, continued pages with a number: {len(continued)}, "
          f"without the caption-and-rows guard: {len(unguarded)}")
    problems += [f"a longtable at character {s} of the LaTeX without \\spxlongtablesetup" for s in unguarded]
    return problems


LONGTABLE = re.compile(r"\\begin\{longtable\}(.*?)\\endfirsthead", re.S)


def long_table_headers(tex: str) -> list[list[str]]:
    """Each longtable's header as words of its first two cells (\\sphinxstyletheadfamily ... &)."""
    headers = []
    for head in LONGTABLE.findall(tex):
        cells = [re.sub(r"\\([#%&_$])", r"\1", re.sub(r"\\[A-Za-z]+|[{}]", " ", c)).split()
                 for c in head.split("\\sphinxstyletheadfamily")[1:3]]
        words = [c[0].rstrip("&") for c in cells if c]
        if words:
            headers.append(words)
    return headers


def orphaned_table_starts(pages: list[str], headers: list[list[str]], min_lines: int = 3) -> list[str]:
    """Pages (pdftotext -layout) where a long table starts and breaks ("continues on next page") with fewer than
    `min_lines` lines of rows under its header: a header and a row or two left at the foot of a page."""
    bad = []
    for number, page in enumerate(pages, 1):
        lines = page.splitlines()
        marks = [i for i, line in enumerate(lines) if "continues on next page" in line]
        if not marks or "continued from previous page" in page or "(continued)" in page:
            continue
        for words in headers:
            pattern = re.compile(r"^\s*" + r"\s+".join(re.escape(w) for w in words) + r"\b")
            heads = [i for i, line in enumerate(lines) if pattern.match(line) and i < marks[-1]]
            if heads:
                rows = [line for line in lines[heads[-1] + 1:marks[-1]] if line.strip()]
                if len(rows) < min_lines:
                    bad.append(f"page {number}: the table headed {' '.join(words)!r} starts with {len(rows)} "
                               f"line(s) of rows before it continues on the next page")
                break
    return bad


def check_long_table_starts(pages: list[str], tex: str) -> list[str]:
    headers = long_table_headers(tex)
    bad = orphaned_table_starts(pages, headers)
    print(f"  long tables' first pages with a header and fewer than 3 lines of rows: {len(bad)} "
          f"(headers read from the LaTeX: {len(headers)})")
    return bad


def check_back_matter(text: str, back_start: int | None) -> list[str]:
    problems = []
    flat = normalise(text)
    for note in AUTHOR_NOTES:
        if note in flat:
            problems.append(f"a note to authors in the PDF: {note!r}")
    for mark in AUTHOR_POINTERS:  # on any page: a reader of the book has no use for the authors' guide
        if mark in flat:
            problems.append(f"a pointer to the authors' guide in the PDF: {mark!r}")
    if back_start is None:
        return problems + ["the back matter's start was not found"]
    back = normalise(text[back_start:])
    numbered = re.findall(r"\b(?:Table|Figure) \d+\.\d+", back)
    print(f"  back matter: {len(back)} characters, numbered tables or figures in it: {len(numbered)}")
    problems += [f"a numbered table or figure in the back matter: {n!r}" for n in sorted(set(numbered))]
    if re.search(r"\bde-\s*fined\b", back) or "defined in" not in back:
        problems.append('the notation\'s header "defined in" is broken (or missing)')
    for mark in ("tests/", "book/", "{cite}", "{cite:t}", ".bib"):
        if mark in back:
            problems.append(f"an author's note in the back matter: {mark!r} occurs")
    return problems


def check_labels(text: str, tex: str) -> list[str]:
    labels = re.findall(r"\\bibitem\[([^\]]*)\]", tex)
    bad = [label for label in labels if not CLEAN_LABEL.match(label)]
    missing = [label for label in labels if f"[{label}]" not in text]
    print(f"  bibliography labels: {len(labels)}, unclean: {bad}, not printed: {missing}")
    return ([f"an unclean bibliography label: [{label}]" for label in bad]
            + [f"a bibliography label not printed in the PDF: [{label}]" for label in missing])


def index_main_chapters(book_dir: Path) -> dict[str, str]:
    """term -> the page of _toc.yml whose {index} directive marks it main ("!term")."""
    found: dict[str, str] = {}
    for page in toc_pages(book_dir):
        for line in INDEX_DIRECTIVE.findall((book_dir / f"{page}.md").read_text(encoding="utf-8")):
            for entry in line.split(","):
                entry = entry.strip()
                if entry.startswith("!"):
                    found.setdefault(entry[1:].strip(), page)
    return found


def chapter_pages(toc: str, book_dir: Path) -> dict[str, tuple[int, int]]:
    """page of _toc.yml -> (first, last) printed page of its chapter, from LaTeX's .toc."""
    starts = [int(m.group(1)) for m in re.finditer(r"\\contentsline \{chapter\}\{.*\}\{(\d+)\}\{chapter", toc)]
    ends = [int(m.group(1)) for m in re.finditer(r"\\contentsline \{(?:chapter|part)\}\{.*\}\{(\d+)\}\{", toc)]
    pages = toc_pages(book_dir)[1:]
    out = {}
    for page, first in zip(pages, starts):
        later = [e for e in ends if e > first]
        out[page] = (first, (min(later) - 1) if later else 10**6)
    return out


def index_items(ind: str) -> dict[str, list[tuple[int, bool]]]:
    """makeindex's .ind: top-level term -> [(page, main)]; a main page is \\spxpagem (bold)."""
    items: dict[str, list[tuple[int, bool]]] = {}
    # makeindex wraps a long line: the pages go on in an indented line that starts no new item
    ind = re.sub(r"\n[ \t]+(?![ \t]|\\(?:item|subitem|subsubitem|indexspace|begin|end)\b)", " ", ind)
    for m in re.finditer(r"^\s*\\item \\spxentry\{((?:[^{}]|\{\})*)\}(.*)$", ind, re.M):
        rest = m.group(2)
        pages = [(int(n), True) for n in re.findall(r"\\hyperindexformat\{\\spxpagem\}\{(\d+)\}", rest)]
        pages += [(int(n), False) for n in re.findall(r"\\hyperpage\{(\d+)\}", rest)]
        items[m.group(1).replace("\\sphinxhyphen{}", "-")] = pages
    return items


def check_index(text: str, ind: str, toc: str, book_dir: Path, after: int = 0) -> list[str]:
    """The key terms in the index (`after`: where the back matter starts; the index is the first "Index" after
    it)."""
    problems = []
    main = index_main_chapters(book_dir)
    ranges = chapter_pages(toc, book_dir)
    items = index_items(ind)
    heading = re.compile(r"^\s*INDEX\s*$", re.M | re.I).search(text, after)
    index_text = normalise(text[heading.start():]) if heading else ""
    ok = 0
    for term in INDEX_TERMS:
        page = main.get(term)
        if page is None:
            problems.append(f"index term {term!r}: no chapter marks it main ({{index}} !{term})")
            continue
        if term not in items:
            problems.append(f"index term {term!r} is not in the index (.ind)")
            continue
        first, last = ranges.get(page, (0, -1))
        mains = [p for p, is_main in items[term] if is_main]
        if not any(first <= p <= last for p in mains):
            problems.append(f"index term {term!r}: main pages {mains}, not in {page} (pages {first}-{last})")
            continue
        if term not in index_text:
            problems.append(f"index term {term!r} is not printed in the PDF's index")
            continue
        ok += 1
    back = [ranges[p][0] for p in ranges if Path(p).name in BACK_MATTER_PAGES]
    only_back = sorted(name for name, pages in items.items()
                       if back and pages and all(p >= min(back) for p, _ in pages))
    print(f"  index entries whose pages all lie in the back matter (from page {min(back, default='-')}): "
          f"{len(only_back)}")
    problems += [f"an index entry points only at the back matter (define it in a chapter): {name!r}"
                 for name in only_back]
    raw = [name for name in items if "\\_" in name or "_" in name or re.search(r"[\u0370-\u03ff\u2080-\u209c]", name)]
    print(f"  index: {len(items)} entries; key terms with their main page in their chapter: {ok} of "
          f"{len(INDEX_TERMS)}; entries with raw symbols: {len(raw)}")
    problems += [f"an index entry with a raw symbol: {name!r}" for name in raw]
    return problems


def check_eqrefs(text: str) -> list[str]:
    doubled = re.findall(r".{0,30}\(\(\d+\.\d+\)\)?.{0,10}", normalise(text))
    print(f"  equation references in double parentheses: {len(doubled)}")
    return [f"an equation reference in double parentheses: ...{d}..." for d in doubled]


def pdf_alt_texts(pdf: Path) -> list[str]:
    """The /Alt strings of the PDF (accsupp writes them in the page content, compressed or not)."""
    import zlib

    data = pdf.read_bytes()
    chunks = [data]
    for m in re.finditer(rb"stream\r?\n", data):
        end = data.find(b"endstream", m.end())
        try:
            chunks.append(zlib.decompress(data[m.end():end]))
        except zlib.error:
            continue
    alts = []
    for chunk in chunks:
        for m in re.finditer(rb"/Alt\s*(<[0-9A-Fa-f\s]*>|\((?:\\.|[^\\)])*\))", chunk):
            s = m.group(1)
            if s.startswith(b"<"):
                raw = bytes.fromhex(re.sub(rb"\s", b"", s[1:-1]).decode())
                alts.append(raw[2:].decode("utf-16-be", "replace") if raw[:2] == b"\xfe\xff" else raw.decode("latin-1"))
            else:
                raw = pdf_literal(s[1:-1])
                alts.append(raw[2:].decode("utf-16-be", "replace") if raw[:2] == b"\xfe\xff" else raw.decode("latin-1"))
    return alts


def pdf_literal(s: bytes) -> bytes:
    """A PDF literal string's bytes: its escapes (\\ddd octal, \\n, \\(, \\), \\\\) decoded."""
    simple = {b"n": b"\n", b"r": b"\r", b"t": b"\t", b"b": b"\b", b"f": b"\f"}
    return re.sub(rb"\\([0-7]{1,3}|.)", lambda m: bytes([int(m.group(1), 8)]) if m.group(1)[:1].isdigit()
                  else simple.get(m.group(1), m.group(1)), s, flags=re.S)


FILE_ALT = re.compile(r"(^|/)[\w.-]*\.(png|jpe?g|svg|gif|pdf)$|^[0-9a-f]{32,}", re.I)


def html_alts(html_dir: Path, book_dir: Path) -> list[str]:
    """The alt of every <img> of the toc's pages that says something (not empty, not a file name or a hash)."""
    alts = []
    for page in toc_pages(book_dir):
        html = (html_dir / f"{page}.html").read_text(encoding="utf-8")
        for m in re.finditer(r"<img\b[^>]*?\balt=\"([^\"]*)\"", html):
            alt = m.group(1).strip()
            if alt and not FILE_ALT.search(alt):
                alts.append(alt)
    return alts


def bookmark_titles(out: str) -> list[str]:
    """The titles of hyperref's bookmarks (.out): octal escapes decoded, UTF-16 where it says so."""
    titles = []
    for m in re.finditer(r"^\\BOOKMARK \[\d+\]\[[^]]*\]\{[^}]*\}\{(.*)\}\{[^}]*\}%", out, re.M):
        raw = re.sub(r"\\([0-7]{3})", lambda o: chr(int(o.group(1), 8)), m.group(1)).encode("latin-1", "replace")
        titles.append(raw[2:].decode("utf-16-be", "replace") if raw[:2] == b"\xfe\xff" else raw.decode("latin-1"))
    return titles


def check_structure(pdf: Path, latex_dir: Path, name: str, book_dir: Path, html_dir: Path) -> list[str]:
    problems = []
    info = subprocess.run(["pdfinfo", str(pdf)], check=True, capture_output=True, text=True).stdout
    fields = dict(line.split(":", 1) for line in info.splitlines() if ":" in line)
    for field in ("Title", "Subject", "Keywords"):
        if not fields.get(field, "").strip():
            problems.append(f"PDF metadata: no {field}")
    out = latex_dir / f"{name}.out"
    bookmarks = bookmark_titles(out.read_text(encoding="utf-8", errors="replace")) if out.is_file() else []
    pages = [p for p in toc_pages(book_dir)[1:] if Path(p).name not in BACK_MATTER_PAGES]
    missing = [p for p in pages
               if not any(title_pattern(page_title(book_dir / f"{p}.md")).search(b) for b in bookmarks)]
    alts, wanted = pdf_alt_texts(pdf), html_alts(html_dir, book_dir)
    print(f"  metadata: Title {fields.get('Title', '').strip()!r}, Subject and Keywords "
          f"{'set' if fields.get('Subject', '').strip() and fields.get('Keywords', '').strip() else 'missing'}; "
          f"chapter bookmarks missing: {len(missing)}; figure alt texts in the PDF: {len(alts)}, "
          f"HTML images with a real alt: {len(wanted)}")
    problems += [f"no bookmark for the chapter {p}" for p in missing]
    problems += check_alt_count(len(alts), pdf_images(pdf), len(wanted))
    return problems


def check_alt_count(alts: int, images: int, wanted: int) -> list[str]:
    """Every image drawn in the PDF has an /Alt (a PDF without any alt text fails, whatever the HTML has),
    and there are no fewer than the HTML's images with a real alt."""
    problems = []
    if alts < images:
        problems.append(f"the PDF has {alts} figure alt texts for {images} images")
    if alts < wanted:
        problems.append(f"the PDF has {alts} figure alt texts, the HTML {wanted} images with a real alt")
    return problems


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
    text = plain_math_letters(text)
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

    def latex_file(suffix: str) -> str:
        path = args.latex_dir / f"{args.name}{suffix}"
        return path.read_text(encoding="utf-8", errors="replace") if path.is_file() else ""

    tex = latex_file(".tex")
    print("6. code breaks at spaces only")
    problems += check_code_wraps(text, tex)
    print("7. long tables")
    problems += check_long_tables(text, tex)
    if args.text is None:
        layout = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], check=True, capture_output=True,
                                text=True).stdout
        problems += check_long_table_starts(layout.split("\f"), tex)
    print("8. back matter and notes to authors")
    back = [found_at[p] for p in toc_pages(args.book_dir) if Path(p).name in BACK_MATTER_PAGES and p in found_at]
    problems += check_back_matter(text, min(back) if back else None)
    print("9. bibliography labels")
    problems += check_labels(text, tex)
    print("10. the index")
    problems += check_index(text, latex_file(".ind"), latex_file(".toc"), args.book_dir, max(back, default=0))
    print("11. equation references")
    problems += check_eqrefs(text)
    if args.text is None:
        print("12. document structure: metadata, bookmarks, alt text")
        problems += check_structure(pdf, args.latex_dir, args.name, args.book_dir, args.html_dir)

    for p in problems:
        print("FAIL:", p)
    print("PDF check", "FAILED" if problems else "passed", f"({len(problems)} problems)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
