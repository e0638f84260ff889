"""Offer each executed page as a ``.ipynb`` in the theme's download menu.

sphinx-book-theme lists ``.ipynb`` next to ``.md`` only when a launch service
(Binder, JupyterHub, Colab, Thebe) is configured, and this book configures none:
it must work offline. This extension does the same copy the theme does in that
case: the notebook that MyST-NB executed (``_build/jupyter_execute/<page>.ipynb``,
with its outputs) goes to ``_build/html/_sources/<page>.ipynb`` and the download
menu links to it. Pages without code cells (no executed notebook) keep ``.md`` only.
"""

from __future__ import annotations

from pathlib import Path
from shutil import copy2

from sphinx.application import Sphinx


def add_notebook_download(app: Sphinx, pagename: str, templatename, context, doctree) -> None:
    if app.builder.format != "html" or doctree is None:
        return
    executed = Path(app.outdir).parent / "jupyter_execute" / f"{pagename}.ipynb"
    if not executed.is_file():
        return
    target = Path(app.outdir) / "_sources" / f"{pagename}.ipynb"
    target.parent.mkdir(parents=True, exist_ok=True)
    copy2(executed, target)
    # Read by sphinx-book-theme's header buttons (html-page-context, priority 501).
    context["ipynb_source"] = f"{pagename}.ipynb"


def setup(app: Sphinx) -> dict:
    app.connect("html-page-context", add_notebook_download, priority=500)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
