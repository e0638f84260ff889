#!/usr/bin/env python3
"""Open every page of the built book in a real (headless) Chromium and check it.

Usage::

    python book/browser_check.py [HTML_DIR] [--screenshots DIR] [--chromium PATH]

``HTML_DIR`` defaults to ``book/_build/html`` (next to this script). Every ``.html``
page under it (except ``_static``, ``_sources``, ``_images`` and ``reports``) is
opened from ``file://`` and checked for:

(a) math: on a page with ``.math`` elements, MathJax has finished
    (``MathJax.startup.promise``), every ``.math`` element holds an
    ``mjx-container``, there is no ``mjx-merror``, and no raw TeX
    (``\\(``, ``\\[``, ``$$``, ``\\begin``) is left in the visible text;
(b) images: every ``<img>`` has loaded (``naturalWidth > 0``);
(c) no console errors and no uncaught page errors (except the one known
    harmless Jupyter Book 1.0.4 message, see ``IGNORED_ERRORS``);
(d) no network: every request the page makes is ``file:``, ``data:``,
    ``blob:`` or ``about:``; anything else is recorded, blocked, and fails;
(e) links: every ``<a href>`` to a local file points at an existing file and,
    for a ``.html`` target with ``#anchor``, the anchor id exists there;
(f) search: ``search.html?q=Bellman`` lists at least one result.

A full-page screenshot of each content page goes to ``--screenshots``
(default ``book/_build/screenshots/<page>.png``). A summary table is printed;
the exit status is 1 with a list of failures if any check failed, 2 if the
check could not run at all.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

from playwright.sync_api import Error as PlaywrightError
from playwright.sync_api import TimeoutError as PlaywrightTimeout
from playwright.sync_api import sync_playwright

BOOK_DIR = Path(__file__).resolve().parent
DEFAULT_HTML_DIR = BOOK_DIR / "_build" / "html"
DEFAULT_CHROMIUM = "/usr/bin/chromium"

# The flags keep Chromium from calling home (this machine has no network: without
# them it keeps trying, and every try is a refused connection).
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]

# Jupyter Book 1.0.4 (sphinx-thebe) emits its thebe configuration script twice, so
# every page logs this one SyntaxError. It is harmless (thebe is disabled); ignore
# exactly this message and nothing else.
IGNORED_ERRORS = ("Identifier 'THEBE_JS_URL' has already been declared",)

# Folders of the build that hold assets, not pages.
SKIP_DIRS = {"_static", "_sources", "_images", "reports", "_downloads"}
# Generated pages that get every check but no screenshot.
NO_SCREENSHOT = {"search.html", "genindex.html"}
LOCAL_SCHEMES = {"file", "data", "blob", "about"}

SEARCH_QUERY = "Bellman"
NAV_TIMEOUT_MS = 30_000
MATHJAX_TIMEOUT_MS = 15_000
IMAGE_TIMEOUT_MS = 10_000
SEARCH_TIMEOUT_MS = 15_000
VIEWPORT = {"width": 1280, "height": 900}


@dataclass
class PageResult:
    """What was seen on one page; ``failures`` empty means the page passed."""

    name: str
    math_elements: int = 0
    mjx_containers: int = 0
    images: int = 0
    links_checked: int = 0
    requests: int = 0
    search_results: int | None = None
    seconds: float = 0.0
    failures: list[str] = field(default_factory=list)


class _IdCollector(HTMLParser):
    """Collects every ``id`` (and ``<a name>``) in an HTML document."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.ids: set[str] = set()

    def handle_starttag(self, tag, attrs):
        for key, value in attrs:
            if value and (key == "id" or (tag == "a" and key == "name")):
                self.ids.add(value)


_ID_CACHE: dict[Path, set[str]] = {}


def anchors_of(path: Path) -> set[str]:
    """The set of anchor ids defined in the HTML file ``path`` (cached)."""
    if path not in _ID_CACHE:
        parser = _IdCollector()
        parser.feed(path.read_text(encoding="utf-8", errors="replace"))
        _ID_CACHE[path] = parser.ids
    return _ID_CACHE[path]


def is_redirect(path: Path) -> str | None:
    """The target of a ``<meta http-equiv="refresh">`` stub page, else None."""
    head = path.read_text(encoding="utf-8", errors="replace")[:2000].lower()
    if 'http-equiv="refresh"' not in head:
        return None
    marker = "url="
    start = head.find(marker)
    if start < 0:
        return ""
    return head[start + len(marker):].split('"')[0].strip()


def list_pages(html_dir: Path) -> list[Path]:
    """Every HTML page of the book, sorted, without asset folders."""
    pages = []
    for path in sorted(html_dir.rglob("*.html")):
        rel = path.relative_to(html_dir)
        if rel.parts[0] in SKIP_DIRS:
            continue
        pages.append(path)
    return pages


# JavaScript run in the page ---------------------------------------------------------

JS_WAIT_MATHJAX = """
async () => {
  if (!(window.MathJax && MathJax.startup && MathJax.startup.promise)) return false;
  await MathJax.startup.promise;
  return true;
}
"""

JS_MATH_REPORT = r"""
() => {
  const maths = Array.from(document.querySelectorAll('.math'));
  const untypeset = maths.filter(m => !m.querySelector('mjx-container'))
                         .map(m => (m.id ? '#' + m.id + ' ' : '') + m.textContent.trim().slice(0, 60));
  const rawTex = [];
  const texMarks = ['\\(', '\\)', '\\[', '\\]', '$$', '\\begin{'];
  for (const m of maths) {
    const text = m.innerText || '';
    if (texMarks.some(t => text.includes(t))) rawTex.push(text.trim().slice(0, 60));
  }
  // Raw TeX in ordinary prose (outside code and math), e.g. a $$ block MyST did not parse.
  const clone = document.querySelector('main') || document.body;
  const walker = document.createTreeWalker(clone, NodeFilter.SHOW_TEXT);
  let node;
  while ((node = walker.nextNode())) {
    if (node.parentElement.closest('pre, code, .math, mjx-container, script, style, kbd, samp, .highlight')) continue;
    const text = node.textContent;
    if (text.includes('$$') || text.includes('\\begin{') || /\\\(|\\\[/.test(text)) {
      rawTex.push('prose: ' + text.trim().slice(0, 60));
    }
  }
  // MathJax's noundefined extension shows an unknown macro as red text, not as an error.
  const undefinedMacros = [];
  if (window.MathJax && MathJax.startup && MathJax.startup.document && MathJax.startup.toMML) {
    for (const item of MathJax.startup.document.math) {
      const mml = MathJax.startup.toMML(item.root);
      for (const hit of mml.matchAll(/<mtext mathcolor="red">(\\[^<]*)<\/mtext>/g)) undefinedMacros.push(hit[1]);
    }
  }
  return {
    undefinedMacros: undefinedMacros,
    math: maths.length,
    containers: document.querySelectorAll('mjx-container').length,
    merrors: Array.from(document.querySelectorAll('mjx-merror')).map(e => e.textContent.slice(0, 80)),
    untypeset: untypeset,
    rawTex: rawTex,
  };
}
"""

JS_IMAGES = """
async (timeoutMs) => {
  const imgs = Array.from(document.images);
  for (const img of imgs) { if (img.loading === 'lazy') img.loading = 'eager'; }
  const settle = img => img.complete ? Promise.resolve() : new Promise(resolve => {
    img.addEventListener('load', resolve, {once: true});
    img.addEventListener('error', resolve, {once: true});
  });
  await Promise.race([
    Promise.all(imgs.map(settle)),
    new Promise(resolve => setTimeout(resolve, timeoutMs)),
  ]);
  return imgs.map(img => ({src: img.getAttribute('src') || '', ok: img.complete && img.naturalWidth > 0}));
}
"""

JS_LINKS = """
() => Array.from(document.querySelectorAll('a[href]')).map(a => ({
  raw: a.getAttribute('href'), abs: a.href,
}))
"""


# Checks ----------------------------------------------------------------------------


def check_links(links: list[dict], page_path: Path, html_dir: Path, result: PageResult) -> None:
    """(e) every link to a local file resolves; anchors exist in .html targets."""
    for link in links:
        parts = urlsplit(link["abs"])
        if parts.scheme != "file":
            continue  # external links cannot be checked offline; mailto: etc.
        target = Path(unquote(parts.path))
        fragment = unquote(parts.fragment)
        result.links_checked += 1
        where = f"link {link['raw']!r}"
        if target.is_dir():
            target = target / "index.html"
        if not target.exists():
            result.failures.append(f"{where}: file {target} does not exist")
            continue
        try:
            target.relative_to(html_dir)
        except ValueError:
            result.failures.append(f"{where}: points outside the built book ({target})")
            continue
        if fragment and target.suffix == ".html" and fragment not in anchors_of(target):
            rel = target.relative_to(html_dir)
            result.failures.append(f"{where}: no id {fragment!r} in {rel}")


def check_page(context, page_path: Path, html_dir: Path, shot_dir: Path | None,
               query: str | None = None) -> PageResult:
    """Open one page and run checks (a)-(e) on it; (f) too when ``query`` is given."""
    rel = page_path.relative_to(html_dir).as_posix()
    result = PageResult(name=rel + (f"?q={query}" if query else ""))
    start = time.perf_counter()
    page = context.new_page()
    errors: list[str] = []
    requests: list[str] = []

    def on_console(msg):
        if msg.type == "error" and not any(s in msg.text for s in IGNORED_ERRORS):
            loc = msg.location or {}
            src = loc.get("url", "").rsplit("/", 1)[-1]
            errors.append(f"console error: {msg.text}" + (f" ({src}:{loc.get('lineNumber')})" if src else ""))

    def on_pageerror(exc):
        text = str(exc)
        if not any(s in text for s in IGNORED_ERRORS):
            errors.append(f"page error: {text.splitlines()[0] if text else exc!r}")

    def on_request(req):
        requests.append(req.url)

    page.on("console", on_console)
    page.on("pageerror", on_pageerror)
    page.on("request", on_request)
    page.on("websocket", lambda ws: requests.append(ws.url))
    page.on("requestfailed", lambda req: errors.append(
        f"request failed: {req.url} ({req.failure})") if urlsplit(req.url).scheme == "file" else None)

    url = page_path.as_uri() + (f"?q={query}" if query else "")
    try:
        page.goto(url, wait_until="load", timeout=NAV_TIMEOUT_MS)

        # (a) math
        has_math = page.evaluate("() => document.querySelector('.math') !== null")
        loads_mathjax = page.evaluate(
            "() => Array.from(document.scripts).some(s => /mathjax/i.test(s.src || ''))")
        if has_math and not loads_mathjax:
            # Sphinx adds MathJax only to pages whose own content has math; math in a
            # page *title* also shows in every page's sidebar, where it stays raw TeX.
            result.failures.append(
                "page has .math elements but loads no MathJax script (math in a page or "
                "section title shows in other pages' navigation: keep titles free of $...$)")
        if has_math:
            if loads_mathjax:
                try:
                    page.wait_for_function(
                        "() => window.MathJax && MathJax.startup && MathJax.startup.promise",
                        timeout=MATHJAX_TIMEOUT_MS)
                    page.evaluate(JS_WAIT_MATHJAX)
                except PlaywrightTimeout:
                    result.failures.append(
                        f"MathJax did not start within {MATHJAX_TIMEOUT_MS / 1000:.0f} s")
            report = page.evaluate(JS_MATH_REPORT)
            result.math_elements = report["math"]
            result.mjx_containers = report["containers"]
            if report["containers"] == 0:
                result.failures.append("page has math but no mjx-container: MathJax typeset nothing")
            for item in report["untypeset"]:
                result.failures.append(f"math element not typeset: {item!r}")
            for item in report["merrors"]:
                result.failures.append(f"MathJax error (mjx-merror): {item!r}")
            for item in report["undefinedMacros"]:
                result.failures.append(f"undefined TeX macro (shown in red): {item!r}")
            for item in report["rawTex"]:
                result.failures.append(f"raw TeX visible: {item!r}")

        # (b) images
        images = page.evaluate(JS_IMAGES, IMAGE_TIMEOUT_MS)
        result.images = len(images)
        for img in images:
            if not img["ok"]:
                result.failures.append(f"image did not load: {img['src']!r}")

        # (e) links
        check_links(page.evaluate(JS_LINKS), page_path, html_dir, result)

        # (f) search
        if query is not None:
            selector = "#search-results ul.search li"
            try:
                page.wait_for_selector(selector, timeout=SEARCH_TIMEOUT_MS)
                result.search_results = page.locator(selector).count()
            except PlaywrightTimeout:
                summary = page.evaluate(
                    "() => (document.querySelector('#search-results') || {}).innerText || ''")
                result.search_results = 0
                result.failures.append(
                    f"search for {query!r} listed no result within {SEARCH_TIMEOUT_MS / 1000:.0f} s"
                    f" (page says: {summary.strip()[:100]!r})")

        if shot_dir is not None and query is None and rel not in NO_SCREENSHOT:
            shot = shot_dir / Path(rel).with_suffix(".png")
            shot.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(shot), full_page=True)
        # Let late errors (deferred scripts) arrive before judging (c) and (d).
        page.wait_for_timeout(50)
    except PlaywrightTimeout as exc:
        result.failures.append(f"timed out: {str(exc).splitlines()[0]}")
    except PlaywrightError as exc:
        result.failures.append(f"browser error: {str(exc).splitlines()[0]}")
    finally:
        page.close()

    # (c) console and page errors
    result.failures.extend(errors)
    # (d) network
    result.requests = len(requests)
    for req_url in requests:
        if urlsplit(req_url).scheme not in LOCAL_SCHEMES:
            result.failures.append(f"network request: {req_url}")
    result.seconds = time.perf_counter() - start
    return result


def print_table(results: list[PageResult]) -> None:
    header = f"{'page':<44} {'math':>9} {'img':>4} {'links':>5} {'reqs':>4} {'search':>6} {'s':>5}  status"
    print(header)
    print("-" * len(header))
    for r in results:
        math = f"{r.mjx_containers}/{r.math_elements}" if r.math_elements else "-"
        search = "-" if r.search_results is None else str(r.search_results)
        status = "ok" if not r.failures else f"FAIL ({len(r.failures)})"
        print(f"{r.name[:44]:<44} {math:>9} {r.images:>4} {r.links_checked:>5} {r.requests:>4} "
              f"{search:>6} {r.seconds:>5.2f}  {status}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("html_dir", nargs="?", type=Path, default=DEFAULT_HTML_DIR,
                        help="built HTML folder (default: %(default)s)")
    parser.add_argument("--screenshots", type=Path, default=None,
                        help="where screenshots go (default: HTML_DIR/../screenshots)")
    parser.add_argument("--no-screenshots", action="store_true", help="take no screenshots")
    parser.add_argument("--chromium", default=DEFAULT_CHROMIUM,
                        help="Chromium executable (default: %(default)s)")
    parser.add_argument("--query", default=SEARCH_QUERY, help="search test word (default: %(default)s)")
    args = parser.parse_args(argv)

    html_dir = args.html_dir.resolve()
    if not (html_dir / "search.html").is_file():
        print(f"browser_check: {html_dir} is not a built book (no search.html); "
              "build it with: jupyter-book build book/", file=sys.stderr)
        return 2
    if not Path(args.chromium).is_file():
        print(f"browser_check: no Chromium at {args.chromium}; install it with: "
              "apt-get install -y chromium", file=sys.stderr)
        return 2
    shot_dir = None if args.no_screenshots else (args.screenshots or html_dir.parent / "screenshots").resolve()

    results: list[PageResult] = []
    redirect_failures: list[str] = []
    start = time.perf_counter()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=args.chromium, headless=True, args=CHROMIUM_ARGS)
        context = browser.new_context(viewport=VIEWPORT, service_workers="block")
        # Nothing may leave the machine: block (and, via the request log, report) it.
        context.route(lambda url: urlsplit(url).scheme not in LOCAL_SCHEMES,
                      lambda route: route.abort())
        context.set_default_timeout(NAV_TIMEOUT_MS)
        for page_path in list_pages(html_dir):
            target = is_redirect(page_path)
            if target is not None:
                # A redirect stub (index.html -> intro.html): check its target exists only.
                dest = (page_path.parent / target.split("#")[0]).resolve()
                if not target or not dest.is_file():
                    redirect_failures.append(
                        f"{page_path.relative_to(html_dir)}: redirect to missing {target!r}")
                continue
            results.append(check_page(context, page_path, html_dir, shot_dir))
        results.append(check_page(context, html_dir / "search.html", html_dir, shot_dir, query=args.query))
        browser.close()
    elapsed = time.perf_counter() - start

    print_table(results)
    failures = redirect_failures + [f"{r.name}: {msg}" for r in results for msg in r.failures]
    print(f"\n{len(results)} pages checked in {elapsed:.1f} s"
          + (f"; screenshots in {shot_dir}" if shot_dir else ""))
    if failures:
        print(f"\nbrowser_check FAILED: {len(failures)} problem(s):")
        for msg in failures:
            print(f"  - {msg}")
        return 1
    print("browser_check passed: math typeset, images loaded, no console errors, "
          "no network requests, internal links and anchors resolve, search works.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
