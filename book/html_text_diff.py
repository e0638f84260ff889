"""Compare the text of two HTML builds of the book, page by page: what a reader sees, not the markup.

    python book/html_text_diff.py BEFORE_HTML AFTER_HTML            # e.g. /work/baseline/html book/_build/html
    python book/html_text_diff.py BEFORE AFTER --ignore-timings     # the diff, then the count once timings are dropped

Every ``.html`` page of either build (``_static``, ``_sources``, ``_images``, search index and ``genindex`` left
out: they are not pages a reader reads) is reduced to its text: the ``<script>`` and ``<style>`` elements are
dropped, every other tag is stripped, entities are decoded and each line is whitespace-normalised, blank lines
dropped.  Then the two texts of each page are diffed (``difflib.unified_diff``); a page in only one build is
reported as added or removed.

``--ignore-timings`` sorts the differing lines into three kinds and counts each:

* *timings*: the line and its partner differ only in numbers with a unit of time (``12.3 s``, ``45 ms``,
  ``0:01:02``);
* *numbers only*: they differ only in numbers (no word changed), e.g. a table cell of seconds or a speed-up
  ratio, which the text around them says are timings; listed for a reader to confirm;
* *text*: anything else (a line added, removed, or with words changed).

The exit status is 0 when every difference is a timing, 2 when numbers-only lines remain (to be confirmed), and 1
when a text line differs, so the script can stand in a check.  It uses the standard library only.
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

#: A number as a page prints it: 1,234.5, -0.25, 1e-6, 12%.
NUMBER = re.compile(r"[-+−]?\d[\d,]*(?:\.\d+)?(?:e[-+]?\d+)?%?")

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


def kind_of_change(removed: str, added: str) -> str:
    """``"timing"``, ``"numbers only"`` or ``"text"``: how a line and its partner differ."""
    if TIME.sub("<time>", removed) == TIME.sub("<time>", added):
        return "timing"
    if NUMBER.sub("<number>", removed) == NUMBER.sub("<number>", added):
        return "numbers only"
    return "text"


def compare(before: Path, after: Path) -> dict[str, list[str]]:
    """Print the diff of every page; return the differing lines by kind (``"timing"``, ``"numbers only"``,
    ``"text"``), each as ``page: before -> after``."""
    old, new = pages(before), pages(after)
    kinds: dict[str, list[str]] = {"timing": [], "numbers only": [], "text": []}
    for name in sorted(set(old) | set(new)):
        if name not in new or name not in old:
            print(f"=== {'removed' if name not in new else 'added'} page: {name}")
            kinds["text"].append(f"{name}: the whole page")
            continue
        a, b = page_text(old[name]), page_text(new[name])
        if a == b:
            continue
        print("\n".join(difflib.unified_diff(a, b, f"before/{name}", f"after/{name}", n=1, lineterm="")))
        matcher = difflib.SequenceMatcher(a=a, b=b, autojunk=False)
        for op, i1, i2, j1, j2 in matcher.get_opcodes():
            removed, added = a[i1:i2], b[j1:j2]
            if op == "equal":
                continue
            if op == "replace" and len(removed) == len(added):
                for r, s in zip(removed, added):
                    kinds[kind_of_change(r, s)].append(f"{name}: {r!r} -> {s!r}")
            else:
                kinds["text"].extend(f"{name}: {'-' if line in removed else '+'} {line!r}" for line in removed + added)
    return kinds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("before", type=Path, help="the first build's html folder")
    parser.add_argument("after", type=Path, help="the second build's html folder")
    parser.add_argument("--ignore-timings", action="store_true", help="sort the differences into timings, numbers "
                        "only and text; exit 0 when all are timings, 2 when numbers-only lines remain, 1 on text")
    args = parser.parse_args(argv)
    for folder in (args.before, args.after):
        if not folder.is_dir():
            parser.error(f"{folder} is not a folder")
    kinds = compare(args.before, args.after)
    print(f"--- {len(pages(args.before))} pages before, {len(pages(args.after))} after")
    if not args.ignore_timings:
        total = sum(len(lines) for lines in kinds.values())
        print(f"--- {total} differing lines")
        return 1 if total else 0
    for kind, lines in kinds.items():
        print(f"--- {len(lines)} differing lines of kind {kind!r}")
        if kind != "timing":
            for line in lines:
                print(f"    {line}")
    return 1 if kinds["text"] else 2 if kinds["numbers only"] else 0


if __name__ == "__main__":
    sys.exit(main())
