"""Every figure says what it shows: its alt text from the code that drew it, and a check on every image.

1. **Alt text from the figure's own description.**  A figure cell ends with
   ``glue("fig-name", as_image(ax), display=False)`` (``reinforce_edu.plotting.as_image``): the glued output
   carries the PNG and, as its ``text/plain``, the description the plotting functions wrote from their inputs.
   MyST-NB keeps every representation of an output in a ``mime_bundle`` container until the builder picks one
   (``SelectMimeType``, a post-transform); when the doctree is read, this extension copies the ``text/plain``
   beside an image into the image's ``alt`` (an ``:alt:`` given in the page wins).  The doctree is what the HTML
   and the LaTeX builders both read, so both editions get the same alt text.
   A ``{glue:figure}`` that takes its figure from another page is filled in later, by MyST-NB's post-transform
   ``ReplacePendingGlueReferences`` (priority 5): a post-transform just before it (priority 4) reads the glued
   output's ``text/plain`` from MyST-NB's glue cache, and one just after it (priority 6) makes that the alt.
2. **The check**, at ``doctree-resolved`` (after every post-transform, so after MyST-NB's glue: nothing added
   late slips through).  Every image of every page, and every ``<img>`` in raw HTML (a ``text/html`` output
   included), must have an alt text that says something (not empty, not a file name or a path, not a hash, not
   a repr like matplotlib's ``<Figure size ...>`` or ``<pkg.Foo object at 0x...>``) and reads well aloud (no
   backslash, brace or ``$`` of TeX, no hyphen-minus for a minus sign, no e-notation, at most
   :data:`MAX_ALT_CHARACTERS` characters), and an image must sit in a figure with a non-empty caption.  Each
   failure is a warning with the page and the line, so an error under ``-W``.

The caption is written in the prose of the page (the content of ``{glue:figure}``), where the number check
(``_ext/number_check.py``) reads it like any other sentence.
"""

from __future__ import annotations

import html
import re

from docutils import nodes
from sphinx.transforms.post_transforms import SphinxPostTransform
from sphinx.util import logging

logger = logging.getLogger(__name__)

#: The text/plain of a matplotlib Figure that nobody described: never an alt text.
DEFAULT_FIGURE_TEXT = re.compile(r"^<Figure size [^>]*>$")
#: An image file name or path (what Sphinx writes as alt when there is none).
FILE_NAME = re.compile(r"(^|[/\\])[^\s/\\]+\.(png|jpe?g|gif|svg|pdf|webp)$", re.IGNORECASE)
#: A hash (hex digits, perhaps with a file extension): what MyST-NB names an output image.
HASH = re.compile(r"^[0-9a-f]{16,}(\.[A-Za-z]+)?$", re.IGNORECASE)


#: A Python repr (``<PIL.PngImagePlugin.PngImageFile ... at 0x7f...>``): what an undescribed object prints.
REPR = re.compile(r"^<[^<>]*>$|\bat 0x[0-9a-f]+", re.IGNORECASE)
#: The longest alt text the check accepts.  An alt text is read aloud in one go (a screen reader cannot skip
#: inside it): the point first, then at most a clause per panel; the caption and the prose carry the rest.
MAX_ALT_CHARACTERS = 650
#: What does not read well aloud: (pattern, why).
STYLE_PROBLEMS = [
    (re.compile(r"\\"), "a backslash (TeX left in the text)"),
    (re.compile(r"[{}]"), "a brace (TeX left in the text)"),
    (re.compile(r"\$"), "a dollar sign (TeX left in the text)"),
    (re.compile(r"(^|[\s(=\[:;,])-\d"), "a hyphen-minus before a digit (write the minus sign −)"),
    (re.compile(r"\d[eE][−+-]?\d"), "e-notation (write the number, or a bound such as below 10⁻⁴)"),
]


def alt_style_problem(alt: str) -> str | None:
    """Why ``alt``, an alt text, does not read well aloud (a short reason), or None."""
    for pattern, why in STYLE_PROBLEMS:
        found = pattern.search(alt)
        if found:
            start = max(found.start() - 20, 0)
            return f"{why}: ...{alt[start:found.end() + 20]}..."
    if len(alt) > MAX_ALT_CHARACTERS:
        return (f"{len(alt)} characters, more than {MAX_ALT_CHARACTERS}: say the point first and at most a clause "
                "per panel")
    return None


def bad_alt(alt: str | None) -> str | None:
    """Why ``alt`` is not an alt text (a short reason), or None when it is one."""
    text = (alt or "").strip()
    if not text:
        return "no alt text"
    if DEFAULT_FIGURE_TEXT.match(text):
        return f"matplotlib's default text {text!r}, not a description"
    if REPR.search(text):
        return f"a Python repr ({text[:60]!r}), not a description"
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
    for raw in doctree.findall(nodes.raw):
        if "html" not in raw.get("format", ""):
            continue
        for tag in re.findall(r"<img\b[^>]*>", raw.astext(), re.IGNORECASE):
            found = re.search(r"""\balt\s*=\s*(["'])(.*?)\1""", tag, re.IGNORECASE | re.DOTALL)
            reason = bad_alt(html.unescape(found.group(2)) if found else None)
            if reason is None:
                reason = alt_style_problem(html.unescape(found.group(2)))
            if reason is not None:
                problems.append((raw, f"an <img> in raw HTML has {reason}: give it an alt that says what it shows"))
    for image in doctree.findall(nodes.image):
        reason = bad_alt(image.get("alt"))
        if reason is None:
            style = alt_style_problem(image["alt"])
            if style is not None:
                problems.append((image, f"image {image.get('uri', '?')!r}: its alt text has {style}"))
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


def _location(node: nodes.Node):
    """``(source, line)`` of ``node`` or of its nearest ancestor that knows it."""
    while node is not None:
        if node.line:
            return (node.source or "", node.line)
        node = node.parent
    return None


def check_figures(app, doctree: nodes.document, docname: str) -> None:
    """``doctree-resolved``: a warning for every figure that fails the check (after every post-transform)."""
    for node, problem in figure_problems(doctree):
        location = _location(node) or docname
        logger.warning(problem, location=location, type="figures", subtype="alt")


def read_descriptions(app, doctree: nodes.document) -> None:
    """``doctree-read``: the alt text of every image of an output bundle, from the bundle's description."""
    alt_from_descriptions(doctree)


#: The attribute of a figure that holds the description of the glued output MyST-NB will put in it.
GLUED_ALT = "figures_glued_alt"


class RememberGluedDescriptions(SphinxPostTransform):
    """Before MyST-NB fills a ``{glue:figure}`` from another page: note the glued output's ``text/plain``."""

    default_priority = 4

    def run(self, **kwargs) -> None:
        try:
            from myst_nb.ext.glue.crossref import read_glue_cache
            from myst_nb.ext.glue.utils import PendingGlueReference
        except ImportError:  # no MyST-NB: nothing is glued
            return
        config = getattr(self.env, "mystnb_config", None)
        if config is None:  # MyST-NB not loaded: nothing is glued
            return
        folder = config.output_folder
        for node in list(self.document.findall(PendingGlueReference)):
            if node.gtype == "text" or node.parent is None:
                continue
            output = read_glue_cache(folder, node.refdoc).get(node.key, {})
            text = str(output.get("data", {}).get("text/plain", "")).strip()
            if text and not DEFAULT_FIGURE_TEXT.match(text):
                node.parent[GLUED_ALT] = text


class AltFromGluedDescriptions(SphinxPostTransform):
    """After MyST-NB filled a ``{glue:figure}`` from another page: its image's alt is the noted description."""

    default_priority = 6

    def run(self, **kwargs) -> None:
        for image in self.document.findall(nodes.image):
            if image.get("alt"):
                continue
            parent = image.parent
            while parent is not None and GLUED_ALT not in parent.attributes:
                parent = parent.parent
            if parent is not None:
                image["alt"] = parent[GLUED_ALT]


def setup(app):
    app.connect("doctree-read", read_descriptions)
    app.add_post_transform(RememberGluedDescriptions)
    app.add_post_transform(AltFromGluedDescriptions)
    app.connect("doctree-resolved", check_figures)
    return {"version": "1.1", "parallel_read_safe": True, "parallel_write_safe": True}
