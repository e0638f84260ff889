r"""Where each of the book's equations lives in the library, read from the docstrings.

Every function that computes an equation of the book names its label in its docstring, between double backticks
(``eq-bellman-general``, ``eq-trajectory-probability``, ...).  This module reads those citations from the source
files with :mod:`ast` (no module is imported, so neither torch nor the language-model stack is loaded), and the
book's labels from its MyST chapters (``$$ ... $$ (eq-label)``), so that the book can print the table "equation
-> function" that :file:`book/notation.md` shows, and ``tests/test_equation_index.py`` can check that every
equation the library computes is cited by the function that computes it.

Examples
--------
>>> citations = equation_citations()
>>> "reinforce_edu.values.bellman_operator" in citations["eq-bellman-general"]
True
>>> "reinforce_edu.trajectories.trajectory_probability" in citations["eq-trajectory-probability"]
True
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

__all__ = ["LABEL", "book_equations", "equation_citations", "equation_table"]

#: An equation label of the book, as written in code and in MyST.
LABEL = re.compile(r"\beq-[a-z0-9]+(?:-[a-z0-9]+)*\b")

#: The package folder.
PACKAGE = Path(__file__).resolve().parent


def _documented(tree: ast.Module, module: str):
    """``(qualified name, docstring)`` for a module's classes, functions and methods (a module docstring describes
    its module, it computes nothing: it does not count)."""
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            yield f"{module}.{node.name}", ast.get_docstring(node) or ""
            if isinstance(node, ast.ClassDef):
                for member in node.body:
                    if isinstance(member, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        yield f"{module}.{node.name}.{member.name}", ast.get_docstring(member) or ""


def equation_citations(package: Path | str | None = None) -> dict[str, tuple[str, ...]]:
    """``label -> qualified names`` of the class, function or method docstrings that cite the label.

    Parameters
    ----------
    package : path, optional
        The package folder (default: this package's).  Every ``.py`` file below it is parsed, none imported
        (this module, which only talks about labels, left out).

    Returns
    -------
    dict of str to tuple of str
        Sorted names such as ``"reinforce_edu.values.bellman_operator"``.
    """
    package = PACKAGE if package is None else Path(package)
    found: dict[str, set[str]] = {}
    for path in sorted(package.rglob("*.py")):
        if path.resolve() == Path(__file__).resolve():
            continue
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for name, doc in _documented(tree, ".".join(parts)):
            for label in LABEL.findall(doc):
                found.setdefault(label, set()).add(name)
    return {label: tuple(sorted(names)) for label, names in sorted(found.items())}


def book_equations(book: Path | str) -> list[tuple[str, str, str]]:
    """``(label, chapter label, chapter title)`` of every labelled display equation of the book, in book order.

    A labelled equation is a MyST display ``$$ ... $$ (eq-label)``; the chapters are ``book/chapters/*.md`` in
    file order, each with its ``(ch-...)=`` label and ``# Title``.
    """
    out = []
    for path in sorted(Path(book, "chapters").glob("*.md")):
        text = path.read_text(encoding="utf-8")
        chapter = re.search(r"^\((ch-[\w-]+)\)=\s*\n#\s+(.+)$", text, re.M)
        label, title = (chapter.group(1), chapter.group(2).strip()) if chapter else (path.stem, path.stem)
        for match in re.finditer(r"^\s*\$\$\s*\((eq-[\w-]+)\)\s*$", text, re.M):
            out.append((match.group(1), label, title))
    return out


def equation_table(book: Path | str, citations: dict[str, tuple[str, ...]] | None = None) -> str:
    """The Markdown table "equation -> the functions that compute it", one row per equation of the book.

    Functions are written without the package prefix (``values.bellman_operator``); an equation that no code
    cites gets an em dash.

    Examples
    --------
    >>> import tempfile
    >>> book = Path(tempfile.mkdtemp())
    >>> (book / "chapters").mkdir()
    >>> page = "(ch-bellman)=\\n# Values\\n\\n$$\\nV = T V\\n$$ (eq-bellman-general)\\n"
    >>> _ = (book / "chapters" / "04_values.md").write_text(page)
    >>> print(equation_table(book, {"eq-bellman-general": ("reinforce_edu.values.bellman_operator",)}))
    | equation | chapter | computed by |
    |---|---|---|
    | `eq-bellman-general` | Values | `values.bellman_operator` |
    """
    citations = equation_citations() if citations is None else citations
    rows = ["| equation | chapter | computed by |", "|---|---|---|"]
    for label, _, title in book_equations(book):
        names = [name.removeprefix("reinforce_edu.") for name in citations.get(label, ())]
        cell = ", ".join(f"`{name}`" for name in names) if names else "—"
        rows.append(f"| `{label}` | {title} | {cell} |")
    return "\n".join(rows)
