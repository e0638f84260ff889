r"""What a figure shows, in words: the alt text of every figure, written by the code that drew it.

A picture is of no use to a reader who cannot see it, and only the code that drew it knows what it shows.  So
every plotting function of :mod:`reinforce_edu.plotting` ends by attaching a *description* to the Axes (or the
Figure) it drew on: one to three plain sentences built from its inputs, saying what is plotted, the numbers
that matter and the trend ("Exact J of the notes' loop over 10,000 episodes, rising from 0.39 to 1.98; the
optimum 2 dashed").  Nothing is typed in by hand, so the words change the day the data do.

=======================  ==================================================================================
name                     what it does
=======================  ==================================================================================
:func:`describe`         attach a description to an Axes or a Figure (the last step of a plotting function)
:func:`description_of`   read it back; for a figure of several described panels, one sentence group per panel
:func:`as_image`         the figure as an IPython display object: its PNG and, as its text, the description
:func:`plain`            matplotlib mathtext (``r"$\pi_\theta(a \mid s)$"``) as plain text (``π_θ(a | s)``)
:func:`number`           a number as a description writes it (``2``, ``1.98``, ``−10``, ``10,000``)
:func:`trend`            how a curve goes: "rises from 0.39 to 1.98", with a peak or a low when it turns
=======================  ==================================================================================

How the book uses it: a figure cell ends with ``glue("fig-name", as_image(ax), display=False)`` and the page
shows it with a ``{glue:figure}`` whose caption is written in the prose.  The object's PNG is what the
notebook's inline backend would have drawn (the same bytes), and its ``text/plain`` (what Jupyter shows where
an image cannot be shown) is the description; the book's extension ``book/_ext/figures.py`` makes that text the
image's ``alt``, and fails the build when a figure has no caption or no real alt text.
"""

from __future__ import annotations

import io
import re
from typing import Any, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

__all__ = ["FigureImage", "as_image", "describe", "description_of"]

#: The minus sign a screen reader reads as "minus" (a hyphen-minus before a digit it may read as "dash").
MINUS = "\u2212"
#: The attribute of an Axes or a Figure that holds its description.
DESCRIPTION_ATTRIBUTE = "reinforce_edu_description"

# mathtext commands the book's titles and labels use, as the characters a screen reader reads.
_SYMBOLS = {
    r"\pi": "π", r"\theta": "θ", r"\gamma": "γ", r"\epsilon": "ε", r"\varepsilon": "ε", r"\tau": "τ",
    r"\sigma": "σ", r"\mu": "μ", r"\beta": "β", r"\alpha": "α", r"\lambda": "λ", r"\rho": "ρ", r"\Psi": "Ψ",
    r"\Delta": "Δ", r"\delta": "δ", r"\phi": "φ", r"\nu": "ν", r"\ell": "ℓ", r"\top": "ᵀ", r"\eta": "η",
    r"\nabla": "∇", r"\partial": "∂", r"\sum": "Σ", r"\mid": "|",
    r"\cdot": "·", r"\times": "×", r"\pm": "±", r"\le": "≤", r"\ge": "≥", r"\leq": "≤", r"\geq": "≥",
    r"\approx": "≈", r"\infty": "∞", r"\to": "→", r"\rightarrow": "→", r"\uparrow": "↑", r"\leftarrow": "←",
    r"\downarrow": "↓", r"\log": "log", r"\max": "max", r"\min": "min", r"\ln": "ln", r"\exp": "exp",
    r"\sqrt": "√", r"\mathbb": "", r"\mathrm": "", r"\text": "", r"\hat": "", r"\tilde": "", r"\bar": "",
    r"\left": "", r"\right": "", r"\,": " ", r"\;": " ", r"\!": "", r"\quad": " ", r"\|": "‖",
}
_SUBSCRIPTS = str.maketrans("₀₁₂₃₄₅₆₇₈₉ₜ", "0123456789t")
_ARROW_WORDS = {"→": "right", "↑": "up", "←": "left", "↓": "down"}
_SUPERSCRIPTS = dict(zip("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))
_COMMAND = re.compile(r"\\[A-Za-z]+|\\[,;!|]")
_ACCENTS = {"tilde": "\u0303", "hat": "\u0302", "bar": "\u0304"}
# The end of a sentence in a description: a full stop before a capital letter (never inside a number).
_SENTENCE_END = re.compile(r"(?<=\.)\s+(?=[A-Z])")


def plain(text: str) -> str:
    r"""``text`` with its mathtext (``$...$``) as plain characters: ``$\pi_\theta(a \mid s)$`` -> ``π_θ(a | s)``.

    Greek letters and the usual operators become their Unicode characters, braces and the dollar signs go, and
    an unknown command loses its backslash; the result is for reading aloud, not for typesetting.

    Examples
    --------
    >>> plain(r"exact $J(\pi_\theta)$ with $\gamma = 0.99$")
    'exact J(π_θ) with γ = 0.99'
    """
    def convert(match: re.Match) -> str:
        command = match.group(0)
        return _SYMBOLS.get(command, command[1:])

    math = re.compile(r"\$([^$]*)\$")
    # An accent on one letter stays on it (J̃, Ĵ: the surrogate is not J), as a combining character.
    accents = re.compile(r"\\(tilde|hat|bar)\s*\{?([A-Za-z])\}?")
    text = re.sub(r"\$[^$]*\$", lambda m: accents.sub(lambda a: a.group(2) + _ACCENTS[a.group(1)], m.group(0)),
                  str(text))
    def math_text(body: str) -> str:
        body = _COMMAND.sub(convert, body).replace("^*", "*")
        body = re.sub(r"_\{([^{}]{2,})\}", r"_(\1)", body)  # V_{H-t}: V_(H−t), as the book's s_(t+1)
        body = body.replace("{", "").replace("}", "")
        return body.replace("-", MINUS)  # inside math a hyphen is always a minus

    text = math.sub(lambda m: math_text(m.group(1)), str(text))
    text = re.sub(r"\bs\.e\.", "standard errors", text)  # "± 2 s.e.": the abbreviation is not read as words
    # Unicode subscripts as the book's plain notation (G₀ -> G_0, sₜ -> s_t): one notation in a figure's alt.
    text = re.sub(r"([A-Za-zα-ωΑ-Ω)])([₀-₉ₜ]+)", lambda m: m.group(1) + "_" + m.group(2).translate(_SUBSCRIPTS), text)
    # Outside math, a hyphen before a digit after a space, a bracket or "=" is a minus ("reward -5", "= -2").
    text = re.sub(r"(^|[\s(=\[])-(?=\d)", lambda m: m.group(1) + MINUS, text)
    text = re.sub(r"(?<=\s)-(?=\s)", MINUS, text)  # "J(θ) - J(0)": a difference
    return re.sub(r"\s+", " ", text.replace("\n", " ")).strip()


def number(value: float, decimals: int = 2) -> str:
    """``value`` as a description writes it, with a true minus sign: whole numbers without decimals (``2``,
    ``10,000``), others rounded to ``decimals`` decimals without trailing zeros (``1.98``, ``0.5``), and values
    too small for that with two significant digits (``0.0031``), and below ``1e-4`` as a bound (``below 10⁻⁴``,
    never e-notation), never as a false ``0`` (only rounding noise below ``1e-12`` is ``0``)."""
    value = float(value)
    if value != value:
        return "not a number"
    if abs(value) < 1e-12:  # zero, or rounding noise of a zero (2e-16)
        text = "0"
    elif abs(value) < 1e-4:  # never e-notation (a screen reader says "7.9 e minus 11"): a bound instead
        exponent = int(np.floor(np.log10(abs(value)))) + 1
        power = "10" + "".join(_SUPERSCRIPTS[c] for c in str(exponent))
        return f"below {power}" if value > 0 else f"above −{power}"
    elif abs(value) < 0.5 * 10 ** (-decimals):
        text = f"{value:.2g}"
    elif abs(value - round(value)) < 1e-9 and abs(value) < 1e15:
        text = f"{int(round(value)):,}"
    elif abs(value) >= 1000:
        text = f"{value:,.0f}"
    else:
        text = f"{value:.{decimals}f}".rstrip("0").rstrip(".")
    return text.replace("-", "\u2212")


def numbers(values: Sequence[float], decimals: int = 2) -> str:
    """Several numbers as a list in words: ``"1, 2 and 3"``."""
    texts = [number(v, decimals) for v in values]
    return texts[0] if len(texts) == 1 else ", ".join(texts[:-1]) + " and " + texts[-1]


def trend(xs: Sequence[float], ys: Sequence[float], x_name: str = "x", decimals: int = 2,
          at: str | None = None) -> str:
    """How a curve goes, in words: "rises from 0.39 to 1.98", "falls from 4 to 0.5", or, with a turn in the
    middle, "rises from 0 to a peak of 2.3 at x = 0.4, then falls to 1" (the ends and the extreme between).

    A big reversal inside a curve that ends where it was going is said too: "rises from −10.3 to 1.27, dropping
    on the way from −0.3 to −1.45 at x = 640" (a setback of more than a tenth of the curve's
    span).  ``at`` words a place on the x axis, with ``{}`` for the number ("after {} episodes", "at sweep
    {}"); by default "at x_name = ...".
    """
    def where(x: float) -> str:
        return at.format(number(x, decimals)) if at else f"at {x_name} = {number(x, decimals)}"

    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    keep = np.isfinite(xs) & np.isfinite(ys)
    xs, ys = xs[keep], ys[keep]
    if len(ys) == 0:
        return "has no finite point"
    first, last = ys[0], ys[-1]
    span = float(ys.max() - ys.min())
    if span <= 1e-12:
        return f"stays at {number(first, decimals)}"
    top, bottom = int(np.argmax(ys)), int(np.argmin(ys))
    tolerance = 0.05 * span
    if 0 < top < len(ys) - 1 and ys[top] - max(first, last) > tolerance:
        return (f"{'rises' if ys[top] > first else 'moves'} from {number(first, decimals)} to a peak of "
                f"{number(ys[top], decimals)} {where(xs[top])}, then falls to {number(last, decimals)}")
    if 0 < bottom < len(ys) - 1 and min(first, last) - ys[bottom] > tolerance:
        return (f"{'falls' if ys[bottom] < first else 'moves'} from {number(first, decimals)} to a low of "
                f"{number(ys[bottom], decimals)} {where(xs[bottom])}, then rises to {number(last, decimals)}")
    rising = last > first
    word = "rises" if rising else "falls"
    text = f"{word} from {number(first, decimals)} to {number(last, decimals)}"
    # The largest setback against the overall direction: a fall from a running high (rising curve) or a rise
    # from a running low (falling curve).
    signed_ys = ys if rising else -ys
    running = np.maximum.accumulate(signed_ys)
    setback = running - signed_ys
    end = int(np.argmax(setback))
    if setback[end] > 0.1 * span:
        start = int(np.flatnonzero(signed_ys[:end + 1] == running[end])[-1])
        text += (f", {'dropping' if rising else 'climbing'} on the way from {number(ys[start], decimals)} to "
                 f"{number(ys[end], decimals)} {where(xs[end])}")
    return text


def describe(target: Axes | Figure, text: str) -> Axes | Figure:
    """Attach ``text`` (plain sentences, no mathtext) as the description of ``target``, and return ``target``.

    A Figure's own description takes the place of its panels' (see :func:`description_of`).

    Raises
    ------
    TypeError
        When ``target`` is not a matplotlib Axes or Figure, or ``text`` not a string.
    ValueError
        When ``text`` is empty.
    """
    if not isinstance(target, (Axes, Figure)):
        raise TypeError(f"a description belongs to a matplotlib Axes or Figure, got {type(target).__name__}")
    if not isinstance(text, str):
        raise TypeError(f"a description must be a str, got {type(text).__name__}")
    text = " ".join(text.split())
    if not text:
        raise ValueError("a description must say what the figure shows, got an empty string")
    # An action arrow as its word: a screen reader reads "→" as "rightwards arrow", or not at all.
    text = re.sub(r"[→↑←↓]", lambda m: _ARROW_WORDS[m.group(0)], text)
    setattr(target, DESCRIPTION_ATTRIBUTE, text)
    return target


def _panel_names(axes: list[Axes]) -> list[str]:
    """``left``/``right``, ``top``/``bottom`` (with ``middle``) by where the panels sit; else ``panel k``."""
    boxes = [ax.get_position() for ax in axes]
    n = len(axes)
    words = {2: ["first", "second"], 3: ["first", "middle", "last"]}.get(n)
    if words is not None:
        if all(abs(b.y0 - boxes[0].y0) < 0.05 for b in boxes):
            order = sorted(range(n), key=lambda i: boxes[i].x0)
            names = {2: ["left", "right"], 3: ["left", "middle", "right"]}[n]
            return [names[order.index(i)] for i in range(n)]
        if all(abs(b.x0 - boxes[0].x0) < 0.05 for b in boxes):
            order = sorted(range(n), key=lambda i: -boxes[i].y0)
            names = {2: ["top", "bottom"], 3: ["top", "middle", "bottom"]}[n]
            return [names[order.index(i)] for i in range(n)]
    return [f"panel {k + 1}" for k in range(n)]


def _is_colorbar(ax: Axes) -> bool:
    """Whether ``ax`` is the Axes of a colorbar (a key to another panel, not a panel)."""
    return hasattr(ax, "_colorbar") or ax.get_label() == "<colorbar>"


def description_of(target: Axes | Figure) -> str:
    """The description of an Axes, or of a Figure: its own, else its described panels in order.

    A figure of several described panels reads "Two panels. Left, titled "...": ... Right, ...": each panel is
    named by where it sits and by its title, so that the description of one panel never needs to know the
    others.

    Raises
    ------
    ValueError
        When nothing in ``target`` was described (a figure drawn by hand: pass ``alt=`` to :func:`as_image`),
        or when a figure without a description of its own has a panel (an Axes that is not a colorbar) without
        one: its alt text would leave that panel out without a word.
    """
    own = getattr(target, DESCRIPTION_ATTRIBUTE, None)
    if own:
        return own
    if isinstance(target, Axes):
        raise ValueError("this Axes has no description: draw it with a reinforce_edu.plotting function, "
                         "or attach one with describe(ax, text)")
    if not isinstance(target, Figure):
        raise TypeError(f"expected a matplotlib Axes or Figure, got {type(target).__name__}")
    panels = [ax for ax in target.axes if not _is_colorbar(ax) and ax.get_visible()]
    silent = [ax for ax in panels if not getattr(ax, DESCRIPTION_ATTRIBUTE, None)]
    described = [ax for ax in panels if getattr(ax, DESCRIPTION_ATTRIBUTE, None)]
    if silent and described:  # a panel dropped without notice would make the alt text lie by omission
        titles = ", ".join(repr(plain(ax.get_title())) if ax.get_title() else "untitled" for ax in silent)
        raise ValueError(f"{len(silent)} of the {len(panels)} panels of this figure have no description "
                         f"({titles}): describe each (describe(ax, text)), or describe the whole figure "
                         "(describe(figure, text) or as_image(figure, alt=...))")
    if not described:
        raise ValueError("no panel of this figure has a description: draw them with reinforce_edu.plotting "
                         "functions, attach one with describe(ax, text), or pass alt= to as_image")
    if len(described) == 1:
        return getattr(described[0], DESCRIPTION_ATTRIBUTE)
    count = {2: "Two", 3: "Three", 4: "Four", 5: "Five", 6: "Six"}.get(len(described), str(len(described)))
    sentences = [_SENTENCE_END.split(getattr(ax, DESCRIPTION_ATTRIBUTE)) for ax in described]
    # What every panel says (the same world, the same kind of plot) is said once, before the panels.
    common = [sentence for sentence in sentences[0] if all(sentence in other for other in sentences[1:])]
    # A sentence every panel starts alike ("A 4 by 4 grid, start (0, 0), other moves ..."): the shared
    # clauses once, before the panels, and each panel keeps only the clauses of its own.
    firsts = [next((k for k, sentence in enumerate(own) if sentence not in common), None) for own in sentences]
    shared = _shared_clauses([own[k] for own, k in zip(sentences, firsts)]) if None not in firsts else []
    if shared:
        common = common + [", ".join(shared) + "."]
        for own, k in zip(sentences, firsts):
            rest = ", ".join(own[k].split(", ")[len(shared):])
            own[k] = rest[:1].upper() + rest[1:]
    parts = [f"{count} panels" + (f"; in each: {' '.join(common)}" if common else ".")]
    for name, ax, own in zip(_panel_names(described), described, sentences):
        title = plain(ax.get_title())
        label = f'{name.capitalize()}, titled "{title}": ' if title else f"{name.capitalize()}: "
        rest = [sentence for sentence in own if sentence and sentence not in common]
        if rest and title:  # "Other moves −10" under the title "step cost −10": the title said it
            clauses = rest[0].rstrip(".").split(", ")
            if clauses[0].startswith("Other moves ") and clauses[0].removeprefix("Other moves ") in title:
                rest[0] = ", ".join(clauses[1:])
                rest[0] = rest[0][:1].upper() + rest[0][1:]
                rest = [sentence for sentence in rest if sentence]
        parts.append(label + (_one_sentence(rest) or "as above."))
    return " ".join(parts)


def _shared_clauses(first_sentences: list[str]) -> list[str]:
    """The leading clauses (split at ", ") that every one of ``first_sentences`` shares, when at least two are
    shared and every sentence has a clause left after them."""
    clauses = [sentence.rstrip(".").split(", ") for sentence in first_sentences]
    shared = []
    for parts in zip(*clauses):
        if any(part != parts[0] for part in parts):
            break
        shared.append(parts[0])
    if len(shared) < 2 or any(len(c) <= len(shared) for c in clauses):
        return []
    return shared


def _one_sentence(sentences: list[str]) -> str:
    """A panel's sentences as one sentence: joined with semicolons (a screen reader pauses at each)."""
    pieces = [s.strip().rstrip(".") for s in sentences if s.strip()]
    if not pieces:
        return ""
    def lower(piece: str) -> str:  # "A path", "Policy arrows": lower case; "V(s)", "RLOO", "Q": as they are
        word = piece.split(" ", 1)[0].rstrip(":,;")
        return piece[:1].lower() + piece[1:] if word.isalpha() and (word == "A" or word[1:].islower()) else piece

    joined = pieces[0] + "".join("; " + lower(p) for p in pieces[1:])
    return joined + "."


def _figure_of(target: Any) -> Figure:
    if isinstance(target, Figure):
        return target
    if isinstance(target, Axes):
        return target.figure
    raise TypeError(f"expected a matplotlib Axes or Figure, got {type(target).__name__}")


def _png(figure: Figure) -> bytes | str:
    """The PNG of ``figure`` as the running notebook's inline backend draws it (the same bytes), else as
    IPython prints a figure (``bbox_inches="tight"``), else as matplotlib saves one."""
    try:
        from IPython import get_ipython  # optional: the notebook has IPython, a script may not
        from IPython.core.pylabtools import print_figure  # (the same optional IPython)
    except ModuleNotFoundError:  # no IPython: a plain PNG
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", bbox_inches="tight")
        return buffer.getvalue()
    shell = get_ipython()
    if shell is not None:
        try:  # the inline backend's own formatter (its dpi and print_figure_kwargs)
            return shell.display_formatter.formatters["image/png"].lookup_by_type(Figure)(figure)
        except KeyError:
            pass
    return print_figure(figure, "png", bbox_inches="tight")


class FigureImage:
    """A finished figure as a notebook shows it: its PNG, and its description as its text and alt text.

    Made by :func:`as_image`.  ``figure`` is the matplotlib Figure, ``alt`` the description.  In IPython the
    object displays as the PNG (``image/png``) with ``alt`` as its ``text/plain``; ``repr()`` is ``alt``.
    """

    def __init__(self, figure: Figure, alt: str):
        self.figure = figure
        self.alt = alt

    def _repr_mimebundle_(self, include: Any = None, exclude: Any = None) -> dict[str, Any]:
        return {"image/png": _png(self.figure), "text/plain": self.alt}

    def __repr__(self) -> str:
        return self.alt


def as_image(target: Axes | Figure, alt: str | None = None, lead: str | None = None) -> FigureImage:
    """The figure of ``target`` (an Axes stands for its figure) as a :class:`FigureImage` whose alt text is the
    figure's description (:func:`description_of`), or ``alt`` when given.

    ``lead``, one sentence built by the caller from its numbers, goes first: the point of a figure of several
    panels ("As the step cost grows from 0.01 to 10, the start's value falls from 4.97 to −21"), before what
    each panel shows.

    The figure is closed in pyplot (``plt.close``), so a notebook shows it once, through the returned object,
    and not a second time at the end of the cell.

    Raises
    ------
    ValueError
        When ``alt`` is not given and nothing in the figure was described.
    """
    figure = _figure_of(target)
    if alt is not None:
        describe(figure, alt)
    text = description_of(figure)
    if lead:
        lead = " ".join(lead.split())
        text = lead + ("" if lead.endswith(".") else ".") + " " + text
    plt.close(figure)
    return FigureImage(figure, text)
