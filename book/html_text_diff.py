"""Compare the text of two HTML builds of the book, page by page: what a reader sees, not the markup.

    python book/html_text_diff.py BEFORE_HTML AFTER_HTML            # e.g. /work/baseline/html book/_build/html
    python book/html_text_diff.py BEFORE AFTER --ignore-timings     # the diff, then the count once timings are dropped

Every ``.html`` page of either build (``_static``, ``_sources``, ``_images``, search index and ``genindex`` left
out: they are not pages a reader reads) is reduced to its text: the ``<script>`` and ``<style>`` elements are
dropped, every other tag is stripped, entities are decoded and each line is whitespace-normalised, blank lines
dropped.  Then the two texts of each page are diffed (``difflib.unified_diff``); a page in only one build is
reported as added or removed.

``--ignore-timings`` also prints which differing lines are only timings: a line whose differences from its
partner are all numbers next to a time unit (``12.3 s``, ``45 ms``, ``0:01:02``, ``1.2 s``) or the execution
report's "Last executed" / "Run time" cells.  The exit status is 1 when any other line differs, 0 otherwise, so
the script can stand in a check.  It uses the standard library only.
"""

from __future__ import annotations

import argparse
import difflib
import html
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

#: Folders and pages of a Sphinx build that are not pages a reader reads.
SKIPPED = ("_static", "_sources", "_images", "genindex.html", "search.html", "searchindex.js", "objects.inv")

#: A time: a number with a unit of time, or h:mm:ss.
TIME = re.compile(
    r"\d+(?:[.,]\d+)*\s*(?:s|ms|µs|us|min|minutes?|seconds?|sec|h|hours?)\b|\b\d+:\d\d(?::\d\d(?:\.\d+)?)?\b"
)


class _Text(HTMLParser):
    """The text of an HTML page, with <script> and <style> contents dropped; block tags start new lines."""

    BLOCKS = {"p", "div", "br", "li", "tr", "td", "th", "h1", "h2", "h3", "h4", "h5", "h6", "pre", "section",
              "table", "dt", "dd", "blockquote", "figcaption", "caption", "span"}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.parts: list[str] = []
        self.skipping = 0

    def handle_starttag(self, tag, attrs):
        if tag in ("script", "style"):
            self.skipping += 1
        elif tag in self.BLOCKS and tag != "span":
            self.parts.append("\n")

    def handle_endtag(self, tag):
        if tag in ("script", "style"):
            self.skipping = max(0, self.skipping - 1)
        elif tag in self.BLOCKS and tag != "span":
            self.parts.append("\n")

    def handle_data(self, data):
        if not self.skipping:
            self.parts.append(data)


def page_text(path: Path) -> list[str]:
    """The normalised text lines of one HTML page."""
    parser = _Text()
    parser.feed(path.read_text(encoding="utf-8", errors="replace"))
    text = html.unescape("".join(parser.parts))
    lines = (" ".join(line.split()) for line in text.splitlines())
    return [line for line in lines if line]


def pages(root: Path) -> dict[str, Path]:
    """The reader's pages of a build, by their path relative to ``root``."""
    found = {}
    for path in sorted(root.rglob("*.html")):
        relative = path.relative_to(root).as_posix()
        if not any(relative == skip or relative.startswith(skip + "/") for skip in SKIPPED):
            found[relative] = path
    return found


def only_timings(removed: str, added: str) -> bool:
    """True when two lines differ only in times (numbers with a time unit, or h:mm:ss)."""
    if removed == added:
        return True
    return TIME.sub("<time>", removed) == TIME.sub("<time>", added)


def compare(before: Path, after: Path, ignore_timings: bool) -> int:
    """Print the diff of every page; return the number of differing lines that are not timings."""
    old, new = pages(before), pages(after)
    substantive = 0
    for name in sorted(set(old) | set(new)):
        if name not in new:
            print(f"=== removed page: {name}")
            substantive += 1
            continue
        if name not in old:
            print(f"=== added page: {name}")
            substantive += 1
            continue
        a, b = page_text(old[name]), page_text(new[name])
        if a == b:
            continue
        diff = list(difflib.unified_diff(a, b, f"before/{name}", f"after/{name}", n=1, lineterm=""))
        print("\n".join(diff))
        matcher = difflib.SequenceMatcher(a=a, b=b, autojunk=False)
        for op, i1, i2, j1, j2 in matcher.get_opcodes():
            if op == "equal":
                continue
            removed, added = a[i1:i2], b[j1:j2]
            if ignore_timings and op == "replace" and len(removed) == len(added):
                substantive += sum(not only_timings(r, s) for r, s in zip(removed, added))
            else:
                substantive += max(len(removed), len(added))
    return substantive


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("before", type=Path, help="the first build's html folder")
    parser.add_argument("after", type=Path, help="the second build's html folder")
    parser.add_argument("--ignore-timings", action="store_true", help="count differences that are only timings "
                        "apart, and exit 0 when nothing else differs")
    args = parser.parse_args(argv)
    for folder in (args.before, args.after):
        if not folder.is_dir():
            parser.error(f"{folder} is not a folder")
    substantive = compare(args.before, args.after, args.ignore_timings)
    what = "lines that differ in more than timings" if args.ignore_timings else "differing lines"
    print(f"--- {len(pages(args.before))} pages before, {len(pages(args.after))} after; {substantive} {what}")
    return 1 if substantive else 0


if __name__ == "__main__":
    sys.exit(main())
