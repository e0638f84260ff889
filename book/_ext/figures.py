"""Every figure says what it shows: its alt text from the code that drew it, and a check on every image.

1. **Alt text from the figure's own description.**  A figure cell ends with
   ``glue("fig-name", as_image(ax), display=False)`` (``reinforce_edu.plotting.as_image``): the glued output
   carries the PNG and, as its ``text/plain``, the description the plotting functions wrote from their inputs.
   MyST-NB keeps every representation of an output in a ``mime_bundle`` container until the builder picks one
   (``SelectMimeType``, a post-transform); when the doctree is read, this extension copies the ``text/plain``
   beside an image into the image's ``alt`` (an ``:alt:`` given in the page wins).  The doctree is what the HTML
   and the LaTeX builders both read, so both editions get the same alt text.
2. **The check.**  Every image of every page must have an alt text that says something (not empty, not a file
   name or a path, not a hash, not matplotlib's ``<Figure size ...>``), and must sit in a figure with a
   non-empty caption.  Each failure is a warning with the page and the line, so an error under ``-W``.

The caption is written in the prose of the page (the content of ``{glue:figure}``), where the number check
(``_ext/number_check.py``) reads it like any other sentence.
"""

from __future__ import annotations

import re

from docutils import nodes
from sphinx.util import logging

logger = logging.getLogger(__name__)

#: The text/plain of a matplotlib Figure that nobody described: never an alt text.
DEFAULT_FIGURE_TEXT = re.compile(r"^<Figure size [^>]*>$")
#: An image file name or path (what Sphinx writes as alt when there is none).
FILE_NAME = re.compile(r"(^|[/\\])[^\s/\\]+\.(png|jpe?g|gif|svg|pdf|webp)$", re.IGNORECASE)
#: A hash (hex digits, perhaps with a file extension): what MyST-NB names an output image.
HASH = re.compile(r"^[0-9a-f]{16,}(\.[A-Za-z]+)?$", re.IGNORECASE)


def bad_alt(alt: str | None) -> str | None:
    """Why ``alt`` is not an alt text (a short reason), or None when it is one."""
    text = (alt or "").strip()
    if not text:
        return "no alt text"
    if DEFAULT_FIGURE_TEXT.match(text):
        return f"matplotlib's default text {text!r}, not a description"
    if HASH.match(text):
        return f"a hash ({text!r}), not a description"
    if FILE_NAME.search(text) or ("/" in text and " " not in text):
        return f"a file name or path ({text!r}), not a description"
    if len(text.split()) < 3:
        return f"too short to say what the figure shows ({text!r})"
    return None


def _text_of_bundle(bundle: nodes.Element) -> str | None:
    """The ``text/plain`` representation kept in a MyST-NB ``mime_bundle`` container, if any."""
    for child in bundle.children:
        if isinstance(child, nodes.container) and child.get("mime_type") == "text/plain":
            return child.astext().strip()
    return None


def alt_from_descriptions(doctree: nodes.document) -> None:
    """Copy the ``text/plain`` of each output bundle into the ``alt`` of the bundle's images (when unset)."""
    for bundle in doctree.findall(nodes.container):
        if bundle.get("nb_element") != "mime_bundle":
            continue
        text = _text_of_bundle(bundle)
        if not text or DEFAULT_FIGURE_TEXT.match(text):
            continue
        for image in bundle.findall(nodes.image):
            if not image.get("alt"):
                image["alt"] = text


def _caption_of(image: nodes.image) -> str | None:
    parent = image.parent
    while parent is not None and not isinstance(parent, nodes.figure):
        parent = parent.parent
    if parent is None:
        return None
    for child in parent.children:
        if isinstance(child, nodes.caption):
            return child.astext().strip()
    return ""


def figure_problems(doctree: nodes.document) -> list[tuple[nodes.image, str]]:
    """``(image, problem)`` for every image of ``doctree`` whose alt text or caption is missing or not real.

    An image in a MyST-NB bundle that also holds another image type (a PDF beside a PNG) is checked like any
    other: whichever the builder picks, it must have said what it shows.
    """
    problems = []
    for image in doctree.findall(nodes.image):
        reason = bad_alt(image.get("alt"))
        if reason is not None:
            problems.append((image, f"image {image.get('uri', '?')!r} has {reason}: its figure must say what "
                                    "it shows (draw it with reinforce_edu.plotting and show it with as_image)"))
        caption = _caption_of(image)
        if caption is None:
            problems.append((image, f"image {image.get('uri', '?')!r} is not in a figure: show it with a "
                                    "{glue:figure} (or {figure}) whose caption says what it shows"))
        elif not caption:
            problems.append((image, f"the figure of image {image.get('uri', '?')!r} has no caption: write one "
                                    "sentence in the {glue:figure} that says what the figure shows"))
    return problems


def _location(app, docname: str, node: nodes.Node):
    line = node.line
    parent = node.parent
    while line is None and parent is not None:
        line, parent = parent.line, parent.parent
    return (docname, line) if line else docname


def check_figures(app, doctree: nodes.document) -> None:
    """``doctree-read``: alt text from the descriptions, then a warning for every figure that fails the check."""
    alt_from_descriptions(doctree)
    docname = app.env.docname
    for image, problem in figure_problems(doctree):
        logger.warning(problem, location=_location(app, docname, image), type="figures", subtype="alt")


def setup(app):
    app.connect("doctree-read", check_figures)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}
