#!/usr/bin/env python3
"""Open every page of the built book in a real (headless) Chromium and check it.

Usage::

    python book/browser_check.py [HTML_DIR] [--screenshots DIR] [--chromium PATH] [--axe PATH]

``HTML_DIR`` defaults to ``book/_build/html`` (next to this script). Every ``.html``
page under it (except ``_static``, ``_sources``, ``_images`` and ``reports``) is
opened from ``file://`` three times: at 1280x900 in light mode, at 1280x900 in dark
mode, and at phone size (390x844, a touch screen) in light mode. The light desktop
run checks (a)-(f) and (l); every run checks (g)-(i); the phone run checks (j) and (k):

(a) math: on a page with ``.math`` elements, MathJax has finished
    (``MathJax.startup.promise``), every ``.math`` element holds an
    ``mjx-container``, there is no ``mjx-merror``, and no raw TeX
    (``\\(``, ``\\[``, ``$$``, ``\\begin``) is left in the visible text;
(b) images: every ``<img>`` has loaded (``naturalWidth > 0``) and has an alt text that is
    not empty, not a file name or path and not a hash (``BAD_ALT``), unless it is decorative;
(c) no console errors and no uncaught page errors (none is ignored: the one every
    page used to log, "Identifier 'THEBE_JS_URL' has already been declared", is
    gone, see ``book/_ext/html_a11y.py``);
(d) no network: every request the page makes is ``file:``, ``data:``,
    ``blob:`` or ``about:``; anything else is recorded, blocked, and fails;
(e) links: every ``<a href>`` to a local file points at an existing file and,
    for a ``.html`` target with ``#anchor``, the anchor id exists there;
(f) search: ``search.html?q=Bellman`` lists at least one result;
(g) axe-core (``AXE_VERSION``, from npm: ``npm install --no-save axe-core@AXE_VERSION``
    at the repository root; ``.ci/run`` does it) with its default rules: no critical
    or serious violation, and no moderate or minor one except those listed in
    ``AXE_ALLOWED`` with their reason (each one checked to be what the reason says); the
    colour-contrast nodes axe could not compute ("incomplete") are listed by axe's reason;
    the dark run also asserts ``html[data-theme="dark"]``;
(h) keyboard: no formula is a Tab stop (MathJax's ``inTabOrder`` is off), and every
    visible control that takes the focus shows a focus ring (an outline of at least
    2 px whose colour is at least 3:1 against the page, or a box shadow), and an outline
    ring is not cut away on two or more sides by an ancestor that clips (overflow other
    than visible: an output block's pre inside ``div.output``, a summary in ``details``);
(i) MathJax's explorer cannot break a page: with a stored ``MathJax-Menu-Settings``
    that turns it (and "collapsible") on and "Include Hidden MathML" off, every formula
    is still typeset and has its hidden MathML copy, nothing
    is requested from ``mathmaps``, and the menu items are disabled (on the pages
    with math);
(j) phone: nothing is wider than the screen (the page never pans sideways);
(k) phone: tapping the visible sidebar toggle opens the chapter list (a modal dialog
    with the book's chapter links), and on a page with contents the secondary toggle
    opens them;
(l) on ``EXPANDED_PAGE`` (light run): every solution toggle opened is named by its hint
    and title ("Click to hide: Solution to Exercise 13.1"), and axe runs again with the
    solutions shown and with the Ctrl+K search dialog open (focus inside); Enter on the
    "Math settings" button opens MathJax's menu with the focus in it, and Escape gives the
    focus back to the button.

A full-page screenshot of each content page goes to ``--screenshots`` (default
``book/_build/screenshots/<page>.png``), and at phone size the first screen and the
open chapter list go to ``<screenshots>/phone/<page>.png`` and ``<page>-chapters.png``.
A summary table is printed, then the axe totals of each run; the exit status is 1
with a list of failures if any check failed, 2 if the check could not run at all.
"""

from __future__ import annotations

import argparse
import json
import re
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
# axe-core, pinned (.ci/run installs the same version; tests/test_browser_check.py holds them equal).
AXE_VERSION = "4.14.1"
DEFAULT_AXE = BOOK_DIR.parent / "node_modules" / "axe-core" / "axe.min.js"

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

# Folders of the build that hold assets, not pages.
SKIP_DIRS = {"_static", "_sources", "_images", "reports", "_downloads"}
# Generated pages that get every check but no screenshot.
NO_SCREENSHOT = {"search.html", "genindex.html"}
LOCAL_SCHEMES = {"file", "data", "blob", "about"}

SEARCH_QUERY = "Bellman"
# (l) the page opened again in the light run with every solution shown, the search dialog open and
# MathJax's menu posted from the "Math settings" button (a chapter with solutions and formulas).
EXPANDED_PAGE = "chapters/13_variance.html"
# An alt text that is a file name or path, or a hash (Sphinx's image names), says nothing.
BAD_ALT = re.compile(r"(^|/)[^\s/]+\.(png|svg|jpe?g|gif|webp)$|^[0-9a-f]{16,}$|[/\\]_images[/\\]", re.I)
NAV_TIMEOUT_MS = 30_000
MATHJAX_TIMEOUT_MS = 15_000
IMAGE_TIMEOUT_MS = 10_000
SEARCH_TIMEOUT_MS = 15_000
VIEWPORT = {"width": 1280, "height": 900}
PHONE = {"width": 390, "height": 844}
IMPACTS = ("critical", "serious", "moderate", "minor")

# The moderate and minor axe findings the book keeps, each with its reason. A listed rule passes
# only on the nodes its test accepts; any other violation of any impact fails.
AXE_ALLOWED = {
    "empty-table-header": (
        "a header cell that holds only a formula (a table of returns headed by G_t, r_t, ...): "
        "MathJax draws the glyphs with CSS, so axe sees no text, but the cell has a name, the "
        "hidden MathML copy that screen readers read (checked: every such cell has one, not empty)",
        "math-only-header"),
}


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
    run: str = "light"
    controls: int = 0
    toggles: int = 0
    axe: dict[str, int] = field(default_factory=dict)
    axe_excused: dict[str, int] = field(default_factory=dict)
    axe_incomplete: dict[str, int] = field(default_factory=dict)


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
  return imgs.map(img => ({src: img.getAttribute('src') || '', ok: img.complete && img.naturalWidth > 0,
                          alt: img.getAttribute('alt'),
                          decorative: img.getAttribute('role') === 'presentation'
                                      || !!img.closest('[aria-hidden="true"]')}));
}
"""

JS_LINKS = """
() => Array.from(document.querySelectorAll('a[href]')).map(a => ({
  raw: a.getAttribute('href'), abs: a.href,
}))
"""


# (g) axe-core, after MathJax: the violations, each node with what the allow-list tests need.
JS_AXE = """
async () => {
  // preload off: from file:// axe's fetch of the style sheets is refused (a console error per sheet)
  const result = await axe.run(document, {resultTypes: ['violations', 'incomplete'], preload: false});
  // axe's "needs review" colour-contrast nodes (a background image, a gradient, text over other
  // elements): each is kept with axe's reason, so the report lists them.
  const incomplete = [];
  for (const v of result.incomplete) {
    if (v.id !== 'color-contrast') continue;
    for (const n of v.nodes) {
      const check = (n.any || []).concat(n.all || [], n.none || []).find(c => c.message) || {};
      incomplete.push({target: n.target.join(' '), reason: (check.message || 'no reason given').slice(0, 120)});
    }
  }
  const violations = result.violations.map(v => ({
    id: v.id, impact: v.impact, help: v.help,
    nodes: v.nodes.map(n => {
      let el = null;
      try { el = document.querySelector(n.target[0]); } catch (e) { el = null; }
      const mml = el ? Array.from(el.querySelectorAll('mjx-assistive-mml')).map(m => m.textContent.trim()) : [];
      const ownText = el ? Array.from(el.childNodes).some(c => c.nodeType === 3 && c.textContent.trim()) : false;
      return {target: n.target.join(' '), html: n.html.slice(0, 160),
              summary: (n.failureSummary || '').split('\\n').slice(1).join(' ').trim().slice(0, 200),
              mathOnly: !!el && mml.length > 0 && mml.every(t => t.length > 0) && !ownText
                        && el.querySelectorAll('mjx-container').length === mml.length};
    }),
  }));
  return {violations: violations, incomplete: incomplete};
}
"""

# (h) keyboard: formulas in the Tab order, and the focus ring of every visible focusable control.
JS_FOCUS = """
() => {
  const parse = c => {
    const m = c.match(/rgba?\\(([^)]+)\\)/);
    if (!m) return null;
    const p = m[1].split(',').map(Number);
    return {r: p[0], g: p[1], b: p[2], a: p.length > 3 ? p[3] : 1};
  };
  const lum = c => {
    const f = v => { v /= 255; return v <= 0.04045 ? v / 12.92 : Math.pow((v + 0.055) / 1.055, 2.4); };
    return 0.2126 * f(c.r) + 0.7152 * f(c.g) + 0.0722 * f(c.b);
  };
  const ratio = (a, b) => {
    const x = lum(a), y = lum(b);
    return (Math.max(x, y) + 0.05) / (Math.min(x, y) + 0.05);
  };
  const background = el => {
    for (let e = el; e; e = e.parentElement) {
      const c = parse(getComputedStyle(e).backgroundColor);
      if (c && c.a > 0.5) return c;
    }
    return {r: 255, g: 255, b: 255, a: 1};
  };
  const describe = el => {
    const name = el.getAttribute('aria-label') || el.getAttribute('title') || el.textContent || '';
    return el.tagName.toLowerCase() + (el.id ? '#' + el.id : '') + ' "'
      + name.trim().replace(/\\s+/g, ' ').slice(0, 40) + '"';
  };
  // A display too wide for its column scrolls, and a keyboard can scroll it only from the Tab order:
  // those are Tab stops on purpose (_static/a11y.js); any other formula is one too many.
  const tabFormulas = Array.from(document.querySelectorAll('mjx-container'))
    .filter(m => m.tabIndex >= 0 && m.getAttribute('tabindex') !== null && m.scrollWidth <= m.clientWidth).length;
  const selector = 'a[href], button:not([disabled]), summary, input:not([type=hidden]):not([disabled]), '
    + 'select, textarea, [tabindex]:not([tabindex="-1"])';
  const focusable = Array.from(document.querySelectorAll(selector))
    .filter(el => el.tabIndex >= 0 && el.getClientRects().length > 0
                  && getComputedStyle(el).visibility === 'visible'
                  && !el.closest('[inert], dialog:not([open]), [aria-hidden="true"]'));
  // The ring's box (outline-offset + outline-width around the border box) against the box left by
  // every ancestor that clips (overflow other than visible): a ring cut away on two or more sides is
  // not seen (an output block's pre inside div.output {overflow: auto} changed 0 pixels on focus).
  // An element scrolled out of its own scroller is not judged (scrolling it in shows the ring).
  const clipOf = el => {
    let box = {left: -1e9, top: -1e9, right: 1e9, bottom: 1e9};
    for (let a = el.parentElement; a && a !== document.documentElement; a = a.parentElement) {
      const st = getComputedStyle(a);
      if (st.overflowX === 'visible' && st.overflowY === 'visible') continue;
      const r = a.getBoundingClientRect();
      const left = r.left + a.clientLeft, top = r.top + a.clientTop;
      if (st.overflowX !== 'visible') {
        box.left = Math.max(box.left, left); box.right = Math.min(box.right, left + a.clientWidth);
      }
      if (st.overflowY !== 'visible') {
        box.top = Math.max(box.top, top); box.bottom = Math.min(box.bottom, top + a.clientHeight);
      }
    }
    return box;
  };
  const clippedSides = (el, s) => {
    const r = el.getBoundingClientRect();
    const clip = clipOf(el);
    if (r.left < clip.left - 1 || r.top < clip.top - 1
        || r.right > clip.right + 1 || r.bottom > clip.bottom + 1) return 0;
    const out = (parseFloat(s.outlineOffset) || 0) + (parseFloat(s.outlineWidth) || 0);
    if (out <= 0) return 0;  // an inset ring lies inside the element's own box
    let sides = 0;
    if (r.left - out < clip.left - 0.5 && r.left <= clip.left + 0.5) sides++;
    if (r.right + out > clip.right + 0.5 && r.right >= clip.right - 0.5) sides++;
    if (r.top - out < clip.top - 0.5 && r.top <= clip.top + 0.5) sides++;
    if (r.bottom + out > clip.bottom + 0.5 && r.bottom >= clip.bottom - 0.5) sides++;
    return sides;
  };
  const noRing = [];
  for (const el of focusable) {
    el.focus({preventScroll: true});
    if (document.activeElement !== el) continue;
    const s = getComputedStyle(el);
    const width = parseFloat(s.outlineWidth) || 0;
    const color = parse(s.outlineColor);
    const outlined = s.outlineStyle !== 'none' && width >= 2 && color && color.a > 0
                     && ratio(color, background(el)) >= 3;
    const shadow = s.boxShadow && s.boxShadow !== 'none';
    if (!(outlined || shadow)) {
      noRing.push(describe(el) + ' (outline ' + s.outlineStyle + ' ' + s.outlineWidth + ' ' + s.outlineColor + ')');
    } else if (outlined && !shadow) {
      const sides = clippedSides(el, s);
      if (sides >= 2) {
        noRing.push(describe(el) + ' (its ring is clipped on ' + sides + ' sides by an overflow ancestor)');
      }
    }
  }
  if (document.activeElement) document.activeElement.blur();
  return {tabFormulas: tabFormulas, controls: focusable.length, noRing: noRing};
}
"""

# (i) the MathJax menu after a stored "explorer on": what it did with it.
JS_EXPLORER = """
() => {
  const menu = MathJax.startup.document.menu;
  const item = id => menu.menu.findID('Accessibility', id);
  return {stored: JSON.parse(localStorage.getItem('MathJax-Menu-Settings') || '{}'),
          explorerOn: !!menu.settings.explorer, collapsibleOn: !!menu.settings.collapsible,
          assistiveOn: !!menu.settings.assistiveMml,
          withoutMml: Array.from(document.querySelectorAll('mjx-container'))
            .filter(m => !m.querySelector('mjx-assistive-mml')).length,
          activateDisabled: !!(item('Activate') && item('Activate').disabled),
          collapsibleDisabled: !!(item('Collapsible') && item('Collapsible').disabled)};
}
"""
STORED_EXPLORER_ON = ("localStorage.setItem('MathJax-Menu-Settings', "
                      "JSON.stringify({explorer: true, collapsible: true, assistiveMml: false}));")
DARK_MODE = "localStorage.setItem('mode', 'dark'); localStorage.setItem('theme', 'dark');"

# (j) phone: the page's width, and what sticks out (outside any element that scrolls on its own).
JS_WIDTH = """
() => {
  const width = window.innerWidth;
  const inScroller = el => {
    for (let p = el.parentElement; p && p !== document.body; p = p.parentElement) {
      const s = getComputedStyle(p);
      if (s.overflowX !== 'visible' || s.position === 'fixed') return true;
    }
    return false;
  };
  const wide = [];
  if (document.documentElement.scrollWidth > width) {
    for (const el of document.body.querySelectorAll('*')) {
      const r = el.getBoundingClientRect();
      if (r.right > width + 1 && r.width > 0 && getComputedStyle(el).position !== 'fixed' && !inScroller(el)) {
        wide.push(el.tagName.toLowerCase() + (el.id ? '#' + el.id : '') + '.' + String(el.className).split(' ')[0]
                  + ' (right edge ' + Math.round(r.right) + ' px)');
        if (wide.length >= 3) break;
      }
    }
  }
  return {width: width, scrollWidth: document.documentElement.scrollWidth, wide: wide};
}
"""

# (k) phone: a sidebar dialog's state after a tap on a toggle.
JS_DIALOG = """
(id) => {
  const d = document.getElementById(id);
  if (!d) return {exists: false};
  const links = Array.from(d.querySelectorAll('a[href]')).filter(a => a.getClientRects().length > 0);
  const r = d.getBoundingClientRect();
  return {exists: true, open: d.open, modal: d.matches(':modal'), links: links.length,
          onScreen: r.width > 0 && r.left >= -1 && r.right <= window.innerWidth + 1};
}
"""
JS_VISIBLE_TOGGLE = """
(kind) => Array.from(document.querySelectorAll('.' + kind)).findIndex(b => b.getClientRects().length > 0
  && getComputedStyle(b).visibility === 'visible')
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


def judge_axe(violations: list[dict], result: PageResult, state: str = "",
              incomplete: list[dict] = ()) -> None:
    """(g) Count axe's violating nodes by impact; fail on any that ``AXE_ALLOWED`` does not excuse.

    axe's incomplete colour-contrast nodes ("needs review") are counted by axe's reason and listed
    in the summary (they do not fail: axe could not compute them, e.g. text over a gradient).
    """
    for node in incomplete:
        result.axe_incomplete[node["reason"]] = result.axe_incomplete.get(node["reason"], 0) + 1
    for violation in violations:
        impact = violation["impact"] or "minor"
        allowed = AXE_ALLOWED.get(violation["id"])
        for node in violation["nodes"]:
            result.axe[impact] = result.axe.get(impact, 0) + 1
            excused = (impact in ("moderate", "minor") and allowed is not None
                       and allowed[1] == "math-only-header" and node.get("mathOnly"))
            if excused:
                result.axe_excused[violation["id"]] = result.axe_excused.get(violation["id"], 0) + 1
                continue
            result.failures.append(
                f"axe {impact} {violation['id']}{state} ({violation['help']}): {node['target']} "
                f"{node['summary'] or node['html']}")


def check_toggles(page, result: PageResult, shot_dir: Path | None, rel: str) -> None:
    """(k) tap the visible sidebar toggles; their dialogs must open, modal, with links in them."""
    for kind, dialog_id, what in (("primary-toggle", "pst-primary-sidebar-modal", "chapter list"),
                                  ("secondary-toggle", "pst-secondary-sidebar-modal", "page contents")):
        index = page.evaluate(JS_VISIBLE_TOGGLE, kind)
        if index < 0:
            if kind == "primary-toggle":
                result.failures.append("phone: no visible sidebar toggle")
            continue  # a page without sections has no contents button
        page.locator(f".{kind}").nth(index).tap()
        try:
            page.wait_for_function(f"() => document.getElementById('{dialog_id}').open", timeout=3_000)
        except PlaywrightTimeout:
            pass
        state = page.evaluate(JS_DIALOG, dialog_id)
        if not (state.get("open") and state.get("modal") and state.get("onScreen") and state.get("links", 0) > 0):
            result.failures.append(f"phone: tapping the visible {kind} does not open the {what} ({state})")
            continue
        result.toggles += 1
        if kind == "primary-toggle" and shot_dir is not None:
            page.wait_for_timeout(300)  # the dialog slides in
            shot = shot_dir / "phone" / Path(rel).with_name(Path(rel).stem + "-chapters.png")
            shot.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(shot))
        page.keyboard.press("Escape")
        try:
            page.wait_for_function(f"() => !document.getElementById('{dialog_id}').open", timeout=3_000)
        except PlaywrightTimeout:
            result.failures.append(f"phone: Escape does not close the {what}")


JS_EXPAND_SOLUTIONS = """
async () => {
  const buttons = Array.from(document.querySelectorAll('button.toggle-button'));
  for (const b of buttons) if (b.getAttribute('aria-expanded') !== 'true') b.click();
  await new Promise(resolve => setTimeout(resolve, 50));  // a11y.js renames them from a MutationObserver
  return buttons.map(b => ({name: b.getAttribute('aria-label') || '', hint: b.dataset.toggleHint || '',
                            expanded: b.getAttribute('aria-expanded')}));
}
"""


def check_expanded(page, result: PageResult, axe_source: str) -> None:
    """(l) solutions shown, the search dialog open, MathJax's menu opened from the keyboard."""
    toggles = page.evaluate(JS_EXPAND_SOLUTIONS)
    if not toggles:
        result.failures.append("expanded: no solution toggle on the page")
    for t in toggles:
        if t["expanded"] != "true" or not t["name"].startswith(t["hint"] + ": ") or not t["hint"]:
            result.failures.append(f"expanded: a solution toggle's name is not its hint and title: {t}")
            break
    judge_axe(page.evaluate(JS_AXE)["violations"], result, " (solutions shown)")

    page.keyboard.press("Control+k")
    try:
        page.wait_for_function("() => { const d = document.getElementById('pst-search-dialog');"
                               " return d && d.open && d.contains(document.activeElement); }", timeout=3_000)
        judge_axe(page.evaluate(JS_AXE)["violations"], result, " (search dialog open)")
    except PlaywrightTimeout:
        result.failures.append("expanded: Ctrl+K does not open the search dialog with the focus in it")
    page.keyboard.press("Escape")

    button = page.locator("#a11y-math-settings")
    if button.count() != 1:
        result.failures.append("expanded: no 'Math settings' button on a page with formulas")
        return
    button.focus()
    page.keyboard.press("Enter")
    try:
        page.wait_for_function("() => { const m = document.querySelector('.CtxtMenu_Menu');"
                               " return m && m.contains(document.activeElement); }", timeout=3_000)
    except PlaywrightTimeout:
        result.failures.append("expanded: Enter on 'Math settings' does not open MathJax's menu with the focus in it")
        return
    page.keyboard.press("Escape")
    try:  # the menu hands the focus back when it has closed, as the steps above wait for theirs
        page.wait_for_function("() => document.activeElement && document.activeElement.id === 'a11y-math-settings'",
                               timeout=3_000)
    except PlaywrightTimeout:
        result.failures.append("expanded: Escape in MathJax's menu does not return the focus to 'Math settings'")


def check_page(context, page_path: Path, html_dir: Path, shot_dir: Path | None, run: str,
               axe_source: str, query: str | None = None) -> PageResult:
    """Open one page in ``run`` ("light", "dark" or "phone") and check it (see the module docstring)."""
    rel = page_path.relative_to(html_dir).as_posix()
    result = PageResult(name=rel + (f"?q={query}" if query else ""), run=run)
    start = time.perf_counter()
    page = context.new_page()
    errors: list[str] = []
    requests: list[str] = []

    def on_console(msg):
        if msg.type == "error":
            loc = msg.location or {}
            src = loc.get("url", "").rsplit("/", 1)[-1]
            errors.append(f"console error: {msg.text}" + (f" ({src}:{loc.get('lineNumber')})" if src else ""))

    def on_pageerror(exc):
        text = str(exc)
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
            # (i) a stored "explorer on" (the dark run stores it before every page) changed nothing
            if run == "dark" and loads_mathjax and report["containers"]:
                state = page.evaluate(JS_EXPLORER)
                if state["explorerOn"] or state["collapsibleOn"] or state["stored"].get("explorer"):
                    result.failures.append(f"MathJax explorer is on after a stored setting: {state}")
                if not state["assistiveOn"] or state["withoutMml"]:
                    result.failures.append(
                        "MathJax's hidden MathML is off after a stored assistiveMml: false "
                        f"({state['withoutMml']} formulas without it)")
                if not (state["activateDisabled"] and state["collapsibleDisabled"]):
                    result.failures.append(f"MathJax menu lets the reader turn the explorer on: {state}")

        if run == "light":
            # (b) images
            images = page.evaluate(JS_IMAGES, IMAGE_TIMEOUT_MS)
            result.images = len(images)
            for img in images:
                if not img["ok"]:
                    result.failures.append(f"image did not load: {img['src']!r}")
                alt = (img["alt"] or "").strip()
                if img["decorative"]:
                    continue
                if not alt:
                    result.failures.append(f"image without alt text: {img['src']!r}")
                elif BAD_ALT.search(alt) or alt == img["src"] or alt.endswith(img["src"].rsplit("/", 1)[-1]):
                    result.failures.append(f"image alt is a file name or hash: {alt[:80]!r}")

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

        # (g) axe-core on the page as the reader has it (MathJax done, search results in)
        page.add_script_tag(content=axe_source)
        version = page.evaluate("() => window.axe && axe.version")
        if version != AXE_VERSION:
            result.failures.append(f"axe-core {version} was loaded, not the pinned {AXE_VERSION}")
        if run == "dark":
            theme = page.evaluate("() => document.documentElement.dataset.theme")
            if theme != "dark":
                result.failures.append(f"dark run: html[data-theme] is {theme!r}, not 'dark'")
        axe_report = page.evaluate(JS_AXE)
        judge_axe(axe_report["violations"], result, incomplete=axe_report["incomplete"])

        # (h) keyboard
        if run in ("light", "dark"):
            # One real Tab first: the walk's focus() calls then count as keyboard focus (:focus-visible).
            page.keyboard.press("Tab")
            focus = page.evaluate(JS_FOCUS)
            result.controls = focus["controls"]
            if focus["tabFormulas"]:
                result.failures.append(f"{focus['tabFormulas']} formulas are Tab stops (MathJax inTabOrder)")
            for item in focus["noRing"]:
                result.failures.append(f"no visible focus ring on {item}")
        if run == "light" and rel == EXPANDED_PAGE and query is None:
            check_expanded(page, result, axe_source)

        if run == "phone":
            # (j) nothing pans sideways
            width = page.evaluate(JS_WIDTH)
            if width["scrollWidth"] > width["width"]:
                result.failures.append(
                    f"phone: the page is {width['scrollWidth']} px wide on a {width['width']} px screen; "
                    f"sticking out: {', '.join(width['wide']) or 'unknown'}")
            if shot_dir is not None and query is None and rel not in NO_SCREENSHOT:
                shot = shot_dir / "phone" / Path(rel).with_suffix(".png")
                shot.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(shot))
            # (k) the sidebar toggles
            if query is None:
                check_toggles(page, result, shot_dir, rel)
        elif run == "light" and shot_dir is not None and query is None and rel not in NO_SCREENSHOT:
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
    # (d) network (and, (i), nothing fetched for MathJax's speech engine)
    result.requests = len(requests)
    for req_url in requests:
        if urlsplit(req_url).scheme not in LOCAL_SCHEMES:
            result.failures.append(f"network request: {req_url}")
        elif "/sre/mathmaps/" in req_url or "/a11y/explorer" in req_url:
            result.failures.append(f"MathJax loads its speech engine: {req_url}")
    result.seconds = time.perf_counter() - start
    return result


def print_table(results: list[PageResult]) -> None:
    header = (f"{'page':<44} {'run':<5} {'math':>9} {'img':>4} {'links':>5} {'reqs':>4} {'ctrls':>5} "
              f"{'axe c/s/m/n':>11} {'s':>5}  status")
    print(header)
    print("-" * len(header))
    for r in results:
        math = f"{r.mjx_containers}/{r.math_elements}" if r.math_elements else "-"
        axe = "/".join(str(r.axe.get(k, 0)) for k in IMPACTS)
        status = "ok" if not r.failures else f"FAIL ({len(r.failures)})"
        name = r.name if r.search_results is None else f"{r.name} ({r.search_results} hits)"
        print(f"{name[:44]:<44} {r.run:<5} {math:>9} {r.images:>4} {r.links_checked:>5} {r.requests:>4} "
              f"{r.controls:>5} {axe:>11} {r.seconds:>5.2f}  {status}")


def axe_totals(results: list[PageResult]) -> dict[str, dict[str, int]]:
    """Violating nodes per run and impact (the redirect stub is not a page and is not counted)."""
    totals: dict[str, dict[str, int]] = {}
    for r in results:
        run = totals.setdefault(r.run, dict.fromkeys(IMPACTS, 0))
        for impact, count in r.axe.items():
            run[impact] = run.get(impact, 0) + count
    return totals


def print_axe_totals(results: list[PageResult]) -> None:
    print("\naxe-core " + AXE_VERSION + " violating nodes (critical / serious / moderate / minor):")
    for run, counts in axe_totals(results).items():
        pages = sum(1 for r in results if r.run == run)
        print(f"  {run:<5} {pages} pages: " + " / ".join(str(counts[k]) for k in IMPACTS))
    excused: dict[str, int] = {}
    for r in results:
        for rule, count in r.axe_excused.items():
            excused[rule] = excused.get(rule, 0) + count
    for rule, count in excused.items():
        print(f"  kept on purpose: {rule}, {count} nodes over all runs: {AXE_ALLOWED[rule][0]}")
    incomplete: dict[str, int] = {}
    for r in results:
        for reason, count in r.axe_incomplete.items():
            incomplete[reason] = incomplete.get(reason, 0) + count
    if incomplete:
        print(f"  colour contrast axe could not compute (needs review), {sum(incomplete.values())} nodes:")
        for reason, count in sorted(incomplete.items(), key=lambda kv: -kv[1]):
            print(f"    {count:>5}  {reason}")


RUNS = (
    # name, viewport, phone (mobile, touch), scripts run before every page
    ("light", VIEWPORT, False, ()),
    ("dark", VIEWPORT, False, (DARK_MODE, STORED_EXPLORER_ON)),
    ("phone", PHONE, True, ()),
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("html_dir", nargs="?", type=Path, default=DEFAULT_HTML_DIR,
                        help="built HTML folder (default: %(default)s)")
    parser.add_argument("--screenshots", type=Path, default=None,
                        help="where screenshots go (default: HTML_DIR/../screenshots)")
    parser.add_argument("--no-screenshots", action="store_true", help="take no screenshots")
    parser.add_argument("--chromium", default=DEFAULT_CHROMIUM,
                        help="Chromium executable (default: %(default)s)")
    parser.add_argument("--axe", type=Path, default=DEFAULT_AXE,
                        help="axe-core's axe.min.js (default: %(default)s)")
    parser.add_argument("--query", default=SEARCH_QUERY, help="search test word (default: %(default)s)")
    parser.add_argument("--json", type=Path, default=None, help="also write the results to this JSON file")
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
    if not args.axe.is_file():
        print(f"browser_check: no axe-core at {args.axe}; install it at the repository root with: "
              f"npm install --no-save axe-core@{AXE_VERSION}", file=sys.stderr)
        return 2
    axe_source = args.axe.read_text(encoding="utf-8")
    shot_dir = None if args.no_screenshots else (args.screenshots or html_dir.parent / "screenshots").resolve()

    results: list[PageResult] = []
    redirect_failures: list[str] = []
    pages = []
    for page_path in list_pages(html_dir):
        target = is_redirect(page_path)
        if target is not None:
            # A redirect stub (index.html -> intro.html): check its target exists only.
            dest = (page_path.parent / target.split("#")[0]).resolve()
            if not target or not dest.is_file():
                redirect_failures.append(f"{page_path.relative_to(html_dir)}: redirect to missing {target!r}")
            continue
        pages.append(page_path)
    start = time.perf_counter()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=args.chromium, headless=True, args=CHROMIUM_ARGS)
        for run, viewport, phone, init_scripts in RUNS:
            context = browser.new_context(viewport=viewport, is_mobile=phone, has_touch=phone,
                                          service_workers="block")
            for script in init_scripts:
                context.add_init_script(script)
            # Nothing may leave the machine: block (and, via the request log, report) it.
            context.route(lambda url: urlsplit(url).scheme not in LOCAL_SCHEMES,
                          lambda route: route.abort())
            context.set_default_timeout(NAV_TIMEOUT_MS)
            for page_path in pages:
                results.append(check_page(context, page_path, html_dir, shot_dir, run, axe_source))
            if run in ("light", "dark"):
                results.append(check_page(context, html_dir / "search.html", html_dir, shot_dir, run,
                                          axe_source, query=args.query))
            context.close()
        browser.close()
    elapsed = time.perf_counter() - start

    print_table(results)
    print_axe_totals(results)
    failures = redirect_failures + [f"{r.name} [{r.run}]: {msg}" for r in results for msg in r.failures]
    if args.json:
        args.json.write_text(json.dumps({"seconds": elapsed, "axe": axe_totals(results),
                                         "failures": failures}, indent=1), encoding="utf-8")
    print(f"\n{len(pages)} pages checked in {len(RUNS)} runs ({len(results)} page loads) in {elapsed:.1f} s"
          + (f"; screenshots in {shot_dir} (phone size: {shot_dir / 'phone'})" if shot_dir else ""))
    if failures:
        print(f"\nbrowser_check FAILED: {len(failures)} problem(s):")
        for msg in failures:
            print(f"  - {msg}")
        return 1
    print("browser_check passed: math typeset, images loaded, no console errors, no network requests, "
          "internal links and anchors resolve, search works; axe-core finds no violation in light, dark "
          "or phone runs beyond the listed ones; no formula is a Tab stop and every control shows a focus "
          "ring; a stored MathJax explorer setting breaks nothing; at phone size nothing pans sideways and "
          "the sidebar toggles open the chapter list and the page contents; no focus ring is clipped; every "
          "image has a real alt; with solutions shown and the search dialog open axe finds nothing; "
          "MathJax's menu opens from the keyboard.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
