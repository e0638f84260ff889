r"""Showing a SymPy-checked derivation on a book page (chapters 12 to 14).

A :class:`~reinforce_edu.symbolic.Derivation` carries a title, whether SymPy
proved it (``holds``), plain-text notes and LaTeX steps of an ``aligned``
environment, each of the form ``left & = right && \text{comment}``.
:func:`derivation_markdown` turns it into Markdown (one displayed equation per
step, its comment in italics below it); :func:`show_derivation` displays that
in a notebook.
"""

from __future__ import annotations


def derivation_markdown(derivation) -> str:
    """Markdown for ``derivation``: title and verdict, the notes as a list, then one ``$$`` block per step."""
    verdict = "holds ✓" if derivation.holds else "does not hold"
    lines = [f"**{derivation.title}** — checked by SymPy: {verdict}", ""]
    lines += [f"- {note}" for note in derivation.notes]
    for step in derivation.steps:
        equation, _, comment = step.partition("&&")  # "lhs & = rhs && \text{comment}"
        lines += ["", "$$", equation.replace("&", ""), "$$"]
        comment = comment.strip()
        if comment.startswith("\\text{") and comment.endswith("}"):
            lines += ["", f"*({comment[6:-1]})*"]
    return "\n".join(lines)


def show_derivation(derivation) -> None:
    """Display :func:`derivation_markdown` of ``derivation`` in a notebook (IPython's ``display``)."""
    from IPython.display import Markdown, display  # optional: only a notebook (the book) has IPython

    display(Markdown(derivation_markdown(derivation)))
