"""Every figure says what it shows: the check of book/_ext/figures.py, on planted bad figures and on the book.

The extension copies the description that reinforce_edu.plotting wrote for a figure (the ``text/plain`` of its
output) into the image's ``alt``, and warns (an error under ``-W``) when an image's alt is missing, empty, a file
name or path, a hash or matplotlib's ``<Figure size ...>``, or when an image has no figure with a caption.
These tests build tiny Sphinx projects with planted bad figures and show the build failing on each, a good
figure passing, the alt being taken from a MyST-NB output bundle, and every figure cell of the book showing its
figure through ``as_image`` and a ``{glue:figure}`` with a caption.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest
from docutils import nodes

BOOK = Path(__file__).resolve().parents[1] / "book"


def _load_extension():
    spec = importlib.util.spec_from_file_location("figures", BOOK / "_ext" / "figures.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("figures", module)
    spec.loader.exec_module(module)
    return module


figures = _load_extension()

A_PNG = bytes.fromhex(
    "89504e470d0a1a0a0000000d49484452000000010000000108060000001f15c4890000000d4944415478da63f8cfc0f01f0005"
    "0001ff5a3ee2f30000000049454e44ae426082"
)
GOOD_ALT = "A 4 by 4 grid with a path of 4 moves from (0, 0) to the +5 terminal at (3, 1)."


def build(tmp_path: Path, body: str):
    """Build a one-page Sphinx project (reStructuredText) with the extension; return (status, warnings)."""
    from io import StringIO

    from sphinx.application import Sphinx
    from sphinx.util.docutils import docutils_namespace

    source = tmp_path / "src"
    source.mkdir()
    (source / "conf.py").write_text(f"import sys\nsys.path.insert(0, {str(BOOK / '_ext')!r})\n"
                                    "extensions = ['figures']\n", encoding="utf-8")
    (source / "plot.png").write_bytes(A_PNG)
    (source / "index.rst").write_text("Page\n====\n\n" + body + "\n", encoding="utf-8")
    warnings = StringIO()
    with docutils_namespace():  # each app registers its nodes and directives afresh, and removes them after
        app = Sphinx(str(source), str(source), str(tmp_path / "out"), str(tmp_path / "doctrees"), "html",
                     status=None, warning=warnings, freshenv=True)
        app.build()
    return app.statuscode, warnings.getvalue()


@pytest.mark.parametrize(
    ("body", "complaint"),
    [
        (".. image:: plot.png", "has no alt text"),
        (".. figure:: plot.png\n\n   A caption.", "has no alt text"),
        (".. figure:: plot.png\n   :alt: _images/plot.png\n\n   A caption.", "a file name or path"),
        (".. figure:: plot.png\n   :alt: plot.png\n\n   A caption.", "a file name or path"),
        (".. figure:: plot.png\n   :alt: 7fb1a864ab3b6dfaa78d9c72ebbb74c263a4a5d9048b641caf73629d109d098d\n\n"
         "   A caption.", "a hash"),
        (".. figure:: plot.png\n   :alt: <Figure size 640x480 with 1 Axes>\n\n   A caption.", "matplotlib's default"),
        (".. figure:: plot.png\n   :alt: a plot\n\n   A caption.", "too short"),
        (f".. image:: plot.png\n   :alt: {GOOD_ALT}", "is not in a figure"),
        (f".. figure:: plot.png\n   :alt: {GOOD_ALT}", "has no caption"),
    ],
)
def test_a_planted_bad_figure_is_a_warning(tmp_path, body, complaint):
    status, warnings = build(tmp_path, body)
    assert complaint in warnings, warnings
    assert "index.rst" in warnings  # the page (and line) of the figure


def test_a_good_figure_passes(tmp_path):
    status, warnings = build(tmp_path, f".. figure:: plot.png\n   :alt: {GOOD_ALT}\n\n   The worked path.")
    assert status == 0 and "figures" not in warnings and "alt" not in warnings, warnings


def test_a_bad_figure_fails_the_build_under_W(tmp_path):
    from sphinx.cmd.build import build_main

    source = tmp_path / "src"
    source.mkdir()
    (source / "conf.py").write_text(f"import sys\nsys.path.insert(0, {str(BOOK / '_ext')!r})\n"
                                    "extensions = ['figures']\n", encoding="utf-8")
    (source / "plot.png").write_bytes(A_PNG)
    (source / "index.rst").write_text("Page\n====\n\n.. image:: plot.png\n", encoding="utf-8")
    assert build_main(["-W", "-q", "-b", "html", str(source), str(tmp_path / "out")]) != 0
    (source / "index.rst").write_text(f"Page\n====\n\n.. figure:: plot.png\n   :alt: {GOOD_ALT}\n\n   A caption.\n",
                                      encoding="utf-8")
    assert build_main(["-W", "-q", "-E", "-b", "html", str(source), str(tmp_path / "out2")]) == 0


def _bundle(text: str | None, alt: str | None = None) -> nodes.container:
    """A MyST-NB mime bundle as the doctree holds it before the builder picks a type."""
    image = nodes.image(uri="_build/jupyter_execute/0123abcd.png")
    if alt is not None:
        image["alt"] = alt
    bundle = nodes.container(nb_element="mime_bundle")
    bundle += nodes.container("", image, mime_type="image/png")
    if text is not None:
        bundle += nodes.container("", nodes.literal_block(text, text), mime_type="text/plain")
    return bundle


def test_the_alt_comes_from_the_text_of_the_output():
    document = nodes.document(None, None)
    good, default, explicit, bare = (_bundle(GOOD_ALT), _bundle("<Figure size 640x480 with 1 Axes>"),
                                     _bundle(GOOD_ALT, alt="Given in the page, and kept."), _bundle(None))
    for bundle in (good, default, explicit, bare):
        document += nodes.figure("", bundle, nodes.caption("", "A caption."))
    figures.alt_from_descriptions(document)
    alts = [next(iter(b.findall(nodes.image))).get("alt") for b in (good, default, explicit, bare)]
    assert alts == [GOOD_ALT, None, "Given in the page, and kept.", None]
    problems = figures.figure_problems(document)
    assert [str(p) for _, p in problems if "no alt text" in p] and len(problems) == 2  # default, bare


def test_bad_alt_reasons():
    assert figures.bad_alt(GOOD_ALT) is None
    assert "no alt" in figures.bad_alt("   ")
    assert "hash" in figures.bad_alt("f7bb8ee498ae540fb310d80d49969ffeb2f886661db1e6f17c94f23b9269a568.png")
    assert "file name" in figures.bad_alt("../_images/f7bb.png")


# ------------------------------------------------------------------ the book's own figure cells
CELL = re.compile(r"```\{code-cell\}[^\n]*\n(.*?)\n```", re.S)
PLOT_CALL = re.compile(r"\b(draw_(grid|agent_environment_loop|causal_chain|computation_graph)|plot_\w+)\(")


def _pages():
    return sorted([BOOK / "intro.md", *(BOOK / "chapters").glob("*.md")])


@pytest.mark.parametrize("page", _pages(), ids=lambda p: p.stem)
def test_every_figure_cell_of_the_book_is_shown_with_its_description_and_a_caption(page):
    text = page.read_text(encoding="utf-8")
    glued = set()
    for cell in CELL.findall(text):
        if PLOT_CALL.search(cell):
            assert "plt.show()" not in cell, f"{page.name}: a figure cell shows its figure without alt text"
            names = re.findall(r'glue\("(fig-[\w-]+)", as_image\(', cell)
            assert names, f"{page.name}: a figure cell does not glue as_image(...):\n{cell}"
            glued.update(names)
    shown = dict(re.findall(r"```\{glue:figure\} (fig-[\w-]+)\n(?::[^\n]*\n)*\n(.*?)\n```", text, re.S))
    assert set(shown) == glued, page.name
    for name, caption in shown.items():
        assert len(caption.split()) >= 8, f"{page.name}: the caption of {name} does not say what it shows"


def test_bad_alt_rejects_what_an_undescribed_object_prints():
    assert "repr" in figures.bad_alt("<reinforce_edu.plotting.FigureImage object at 0x7f3a2c1d5e10>")
    assert "repr" in figures.bad_alt("<PIL.PngImagePlugin.PngImageFile image mode=RGBA size=640x480 at 0x7F3A>")


@pytest.mark.parametrize("alt, why", [
    (r"J(\theta) rises from 0 to 2 over training", "backslash"),
    ("V_{H-t}(s_t) is the value of the remaining steps", "brace"),
    ("The loss $\\ell$ falls from 3 to 1 during training", "backslash"),
    ("The loss ell falls from $3 to 1 during training", "dollar"),
    ("A random episode with a total reward -5 at the end", "hyphen-minus"),
    ("The largest change falls from 3.8 to 7.9e−11 on a log scale", "e-notation"),
    ("A long alt text that goes on. " * 30, "characters"),
])
def test_alt_style_problems_name_what_does_not_read_well_aloud(alt, why):
    assert why in figures.alt_style_problem(alt)
    assert figures.alt_style_problem(GOOD_ALT) is None
    assert figures.alt_style_problem("Returns fall from −5 to −10, and below 10⁻⁴ at the end (K = 4).") is None


def test_an_img_in_raw_html_is_checked_too():
    document = nodes.document(None, None)
    document += nodes.raw("", '<p><img src="plot.png"></p>', format="html")
    document += nodes.raw("", f'<img src="plot.png" alt="{GOOD_ALT}">', format="html")
    problems = [problem for _, problem in figures.figure_problems(document)]
    assert len(problems) == 1 and "raw HTML" in problems[0] and "no alt text" in problems[0]


def test_a_figure_glued_from_another_page_gets_the_description_after_myst_nb_fills_it():
    """C1: MyST-NB's post-transform (priority 5) puts the image in late; the note taken before it (priority 4)
    becomes its alt after it (priority 6), and the check runs at doctree-resolved, after both."""
    from docutils.utils import new_document

    document = new_document("page")
    figure = nodes.figure("", nodes.image(uri="../_images/0123abcd.png"), nodes.caption("", "A caption."))
    figure[figures.GLUED_ALT] = GOOD_ALT
    document += figure
    assert figures.RememberGluedDescriptions.default_priority < 5 < figures.AltFromGluedDescriptions.default_priority
    figures.AltFromGluedDescriptions(document).run()
    assert next(iter(document.findall(nodes.image)))["alt"] == GOOD_ALT
    assert figures.figure_problems(document) == []
