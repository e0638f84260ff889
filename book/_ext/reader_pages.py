"""Every build: a reference to an equation between parentheses is a warning (an error under -W).

``{eq}`` prints the equation's number in the format ``math_eqref_format`` of _config.yml, which is
``"({number})"``: the parentheses come with the number. Written inside parentheses of its own,
``the return ({eq}`eq-return`)``, it prints "the return ((4.5))" in the HTML and in the PDF. The check
looks at the parsed page (so it also sees the Markdown a cell prints), at every ``{eq}``: if the format
opens with "(" and the text just before the reference ends with "(", or the format closes with ")" and
the text just after it starts with ")", it warns with the page and line. Write
``the return {eq}`eq-return``` instead (book/CONTRIBUTING.md).
"""

from __future__ import annotations

from docutils import nodes
from sphinx import addnodes
from sphinx.application import Sphinx
from sphinx.util import logging

logger = logging.getLogger(__name__)


def _text_before(node: nodes.Node) -> str:
    index = node.parent.index(node)
    return node.parent[index - 1].astext() if index > 0 else ""


def _text_after(node: nodes.Node) -> str:
    parent = node.parent
    index = parent.index(node)
    return parent[index + 1].astext() if index + 1 < len(parent) else ""


def doubled_parentheses(doctree: nodes.Node, eqref_format: str) -> list[tuple[nodes.Node, str]]:
    """(node, what it prints) for every {eq} reference that prints two parentheses in a row."""
    opens, closes = eqref_format.lstrip().startswith("("), eqref_format.rstrip().endswith(")")
    if not (opens or closes):
        return []
    found = []
    for ref in doctree.findall(addnodes.pending_xref):
        if ref.get("refdomain") != "math" or ref.get("reftype") != "eq" or ref.parent is None:
            continue
        before, after = _text_before(ref), _text_after(ref)
        if (opens and before.rstrip().endswith("(")) or (closes and after.lstrip().startswith(")")):
            shown = eqref_format.format(number="N")
            found.append((ref, f"{before.rstrip()[-20:]}{shown}{after.lstrip()[:20]}"))
    return found


def check_doctree(app: Sphinx, doctree: nodes.document) -> None:
    for ref, shown in doubled_parentheses(doctree, app.config.math_eqref_format or "({number})"):
        logger.warning(
            f"an equation reference between parentheses prints them twice: ...{shown}... "
            f"({{eq}} already prints math_eqref_format {app.config.math_eqref_format!r}; drop the parentheses "
            "around it)",
            location=ref,
        )


def setup(app: Sphinx) -> dict:
    app.connect("doctree-read", check_doctree)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
