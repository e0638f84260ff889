"""Three markup fixes in the HTML the book's stack writes, for screen readers and a clean console.

Each one mends the cause at build time, so the page is right without JavaScript:

1. **Scripts written twice.** Sphinx 7.4 re-adds, when it starts writing, every script an extension
   registered after the builder was made (``StandaloneHTMLBuilder.prepare_writing``), and an inline
   one (no file, only a body) comes back as a second copy: its name turns from ``None`` into ``''``
   and the copy no longer compares equal. sphinx-thebe's inline ``const THEBE_JS_URL = ...`` then
   runs twice on every page and throws "Identifier 'THEBE_JS_URL' has already been declared"
   (sphinx-togglebutton's ``var togglebuttonSelector`` is doubled too, silently). Each page keeps the
   first copy of an inline script (:func:`drop_repeated_inline_scripts`).
2. **The code-cell toggles** (MyST-NB's ``hide-input``) are ``<summary aria-label="Toggle hidden
   content">`` around the visible words "Show code cell source": the name a voice-control user cannot
   say (WCAG 2.5.3, label in name). The summary here has no ``aria-label``, so its name is the words
   it shows ("Show code cell source" / "Hide code cell source").
3. **The bibliography** (docutils' HTML5 writer): ``<div role="list">`` holding ``<div
   role="doc-biblioentry">`` entries, a role deprecated by DPUB-ARIA 1.1 that does not count as a
   list item (axe: aria-required-children, critical; aria-deprecated-role). Each entry here is a
   ``role="listitem"`` of that list, which is what DPUB-ARIA 1.1 asks for instead.
"""

from __future__ import annotations

from html import escape

from docutils import nodes
from sphinx.application import Sphinx


def drop_repeated_inline_scripts(scripts: list) -> list:
    """``scripts`` without a second copy of any inline script (same body and attributes).

    ``scripts`` are Sphinx's ``_JavaScript`` assets (``str`` subclasses with ``.filename`` and
    ``.attributes``); a script with a file is kept as it is (Sphinx already refuses to add one twice).
    """
    seen: set[tuple] = set()
    kept = []
    for script in scripts:
        attributes = getattr(script, "attributes", {}) or {}
        if not getattr(script, "filename", None) and attributes.get("body"):
            key = tuple(sorted((name, str(value)) for name, value in attributes.items()))
            if key in seen:
                continue
            seen.add(key)
        kept.append(script)
    return kept


def _dedupe_page_scripts(app: Sphinx, pagename: str, templatename, context, doctree) -> None:
    scripts = context.get("script_files")
    if isinstance(scripts, list):
        # The builder's own list (restored for every page): change it in place for this page.
        scripts[:] = drop_repeated_inline_scripts(scripts)


def visit_hide_cell_input(self, node) -> None:
    """MyST-NB's ``visit_HideCellInput`` without the ``aria-label`` that hides the visible words."""
    classes = " ".join(node["classes"])
    self.body.append(f'<details class="admonition hide {classes}">\n')
    self.body.append("<summary>\n")
    self.body.append(f'<p class="collapsed admonition-title">{escape(node["prompt_show"])}</p>\n')
    self.body.append(f'<p class="expanded admonition-title">{escape(node["prompt_hide"])}</p>\n')
    self.body.append("</summary>\n")


def depart_hide_cell_input(self, node) -> None:
    self.body.append("</details>\n")


def visit_citation(self, node) -> None:
    """docutils' ``visit_citation`` with ``role="listitem"`` in place of ``doc-biblioentry``."""
    if not isinstance(node.previous_sibling(), type(node)):
        self.body.append('<div role="list" class="citation-list">\n')
    self.body.append(self.starttag(node, "div", classes=[node.tagname], role="listitem"))


def depart_citation(self, node) -> None:
    self.body.append("</div>\n")
    if not isinstance(node.next_node(descend=False, siblings=True), type(node)):
        self.body.append("</div>\n")


def setup(app: Sphinx) -> dict:
    # After MyST-NB has registered its node (this extension is loaded after it).
    app.setup_extension("myst_nb")
    from myst_nb.sphinx_ import HideCodeCellNode

    app.add_node(HideCodeCellNode, override=True, html=(visit_hide_cell_input, depart_hide_cell_input))
    app.add_node(nodes.citation, override=True, html=(visit_citation, depart_citation))
    # Last, after every extension has added its scripts for the page.
    app.connect("html-page-context", _dedupe_page_scripts, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
