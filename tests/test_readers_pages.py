"""Readers' pages speak to readers: no notes to authors, no "((4.5))", READMEs that tell the truth.

* The book's pages (intro, chapters, notation, references) hold no note to the book's authors: no path into
  ``tests/`` or ``.ci/``, no "CI", no role written out as code (```` ``{cite}`key` `` ````); those notes live in
  book/CONTRIBUTING.md.
* ``({eq}`label`)`` prints "((4.5))" (``{eq}`` brings its own parentheses): book/_ext/reader_pages.py warns
  on it in every build (an error under -W), shown here on a small Sphinx project; no page has one.
* exercises/README.md counts the exercises there are (exercises/ex*.py), lists each one, and names only
  files and pages that exist.
* README.md tells a Linux user how to get a CPU build of torch before the first set-up command, keeps the
  set-up commands CI greps for, and keeps the measurement history (issue numbers, "before the redesign") in
  benchmarks/README.md.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"
READER_PAGES = [BOOK / "intro.md", BOOK / "notation.md", BOOK / "references.md",
                *sorted((BOOK / "chapters").glob("*.md"))]
NUMBER_WORDS = {10: "ten", 11: "eleven", 12: "twelve", 13: "thirteen", 14: "fourteen", 15: "fifteen",
                16: "sixteen", 17: "seventeen", 18: "eighteen", 19: "nineteen", 20: "twenty", 21: "twenty-one",
                22: "twenty-two", 23: "twenty-three", 24: "twenty-four", 25: "twenty-five"}


def prose_lines(text: str) -> list[tuple[int, str]]:
    """(line number, line) of a MyST page outside code cells and code blocks."""
    out, fence = [], None
    for number, line in enumerate(text.splitlines(), 1):
        if fence is None:
            m = re.match(r"^(`{3,}|~{3,})\s*(\{code-cell\}|\{code-block\}|\{code\}|python|text|bash|yaml|md)?\s*", line)
            if m and m.group(2):
                fence = m.group(1)
                continue
            out.append((number, line))
        elif line.strip() == fence:
            fence = None
    return out


AUTHOR_NOTE = re.compile(
    r"\btests/|\.ci/|\bCI\b|``[^`]*\{[a-z:-]+\}[^`]*``|`\{[a-z:-]+\}`"
    r"|cite one in a chapter|fails when an (?:entry|equation)"
)


def author_notes(text: str) -> list[str]:
    return [f"{n}: {line.strip()}" for n, line in prose_lines(text) if AUTHOR_NOTE.search(line)]


@pytest.mark.parametrize("page", READER_PAGES, ids=lambda p: p.stem)
def test_a_readers_page_has_no_note_to_authors(page):
    assert author_notes(page.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("old", [
    # the notes that stood on the readers' pages before (newcomer review 3, section 5.8), word for word
    "A test\n(`tests/test_notation.py`) fails when an entry names a symbol that the chapter it\npoints to",
    "Entries are in `book/references.bib`; cite one in a chapter with `` {cite}`key` `` (parenthetical)",
    "`trl` {glue:text}`trl_declared`, and CI runs this chapter's cross-check",
    "test suite (`tests/test_trl_distributed.py`) runs all three `scale_rewards`",
])
def test_the_old_notes_to_authors_are_caught(old):
    assert author_notes("Some prose.\n\n" + old + "\n")


def test_code_cells_are_not_prose():
    page = "Prose.\n\n```{code-cell} ipython3\n# see tests/test_x.py\n```\n\nMore prose.\n"
    assert author_notes(page) == []


DOUBLED = re.compile(r"\(\s*\{eq\}`[^`]*`|\{eq\}`[^`]*`\s*\)")


@pytest.mark.parametrize("page", READER_PAGES, ids=lambda p: p.stem)
def test_no_equation_reference_between_parentheses_in_the_sources(page):
    found = [f"{n}: {line.strip()}" for n, line in prose_lines(page.read_text(encoding="utf-8"))
             if DOUBLED.search(line)]
    assert found == []


def _reader_pages_extension():
    spec = importlib.util.spec_from_file_location("reader_pages", BOOK / "_ext" / "reader_pages.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _build(tmp_path: Path, page: str) -> tuple[int, str]:
    """A small Sphinx project (MyST, the book's math_eqref_format, the extension), built with -W."""
    from sphinx.cmd.build import build_main

    src = tmp_path / "src"
    src.mkdir()
    (src / "conf.py").write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(BOOK / '_ext')!r})\n"
        "extensions = ['myst_parser', 'reader_pages']\n"
        "myst_enable_extensions = ['dollarmath', 'amsmath']\n"
        "math_numfig = True\nnumfig = True\nmath_eqref_format = '({number})'\n", encoding="utf-8")
    (src / "index.md").write_text(page, encoding="utf-8")
    log = tmp_path / "warnings.txt"
    status = build_main(["-q", "-b", "html", "-W", "-w", str(log), str(src), str(tmp_path / "out")])
    return status, log.read_text(encoding="utf-8") if log.exists() else ""


PAGE = "# A page\n\n$$\nG_t = r_t + G_{t+1}\n$$ (eq-return)\n\n"


@pytest.mark.parametrize("sentence", [
    "the return that followed the action\n({eq}`eq-return`), a number measured after the episode.",  # ch. 9
    "the discounted sum of the rewards from $t$ on, $G_t$ ({eq}`eq-return`).",                       # ch. 11
    "one sample ({eq}`eq-return` and more).",
])
def test_the_extension_fails_the_build_on_doubled_parentheses(tmp_path, sentence):
    status, warnings = _build(tmp_path, PAGE + sentence + "\n")
    assert status != 0
    assert "equation reference between parentheses prints them twice" in warnings
    assert "index.md" in warnings


def test_the_extension_passes_a_reference_without_parentheses(tmp_path):
    status, warnings = _build(tmp_path, PAGE + "the return {eq}`eq-return`, a number measured (after) the episode.\n")
    assert (status, warnings.strip()) == (0, "")


def test_the_extension_is_quiet_when_the_format_has_no_parentheses():
    from docutils import nodes
    from docutils.utils import new_document
    from sphinx import addnodes

    module = _reader_pages_extension()
    doc = new_document("x")
    ref = addnodes.pending_xref("", refdomain="math", reftype="eq", reftarget="eq-return")
    doc += nodes.paragraph("", "", nodes.Text("the return ("), ref, nodes.Text("), measured"))
    assert len(module.doubled_parentheses(doc, "({number})")) == 1
    assert module.doubled_parentheses(doc, "Eq. {number}") == []


def test_the_extension_runs_in_every_build():
    import yaml

    config = yaml.safe_load((BOOK / "_config.yml").read_text(encoding="utf-8"))
    assert config["sphinx"]["local_extensions"].get("reader_pages") == "_ext"
    assert "(" in config["sphinx"]["config"]["math_eqref_format"]


# ------------------------------------------------------------------ exercises/README.md
EXERCISES = ROOT / "exercises"


def exercise_files() -> list[str]:
    return sorted(p.name for p in EXERCISES.glob("ex*.py"))


def test_the_exercises_readme_counts_the_exercises_there_are():
    readme = (EXERCISES / "README.md").read_text(encoding="utf-8")
    n = len(exercise_files())
    first = next(line for line in readme.splitlines() if line.strip() and not line.startswith("#"))
    word = first.split()[0].lower()
    assert word in (NUMBER_WORDS[n], str(n)), f"the README opens with {first!r}; there are {n} exercises"


def test_the_exercises_readme_lists_each_exercise_once():
    readme = (EXERCISES / "README.md").read_text(encoding="utf-8")
    listed = re.findall(r"^\| `(ex\d\d_\w+\.py)` \|", readme, re.M)
    assert listed == exercise_files()


def test_the_exercises_readme_names_only_files_that_exist():
    readme = (EXERCISES / "README.md").read_text(encoding="utf-8")
    assert "the book's README" not in readme  # there is no book/README.md
    paths = set(re.findall(r"`((?:exercises|tests|book|reinforce_edu|benchmarks)/[\w./-]*?)`", readme))
    missing = []
    for path in sorted(paths):
        if path.startswith("book/_build/") or "NN_" in path or "<" in path:
            continue  # built by the book's command (checked below) or a pattern
        if not (ROOT / path).exists():
            missing.append(path)
    assert missing == []
    chapters = {p.stem for p in (BOOK / "chapters").glob("*.md")}
    read_lines = re.findall(r"book/_build/html/chapters/(\w+)\.html", readme)
    assert read_lines and all(name in chapters for name in read_lines)


# ------------------------------------------------------------------ README.md
README = ROOT / "README.md"


def ci_commands() -> dict[str, str]:
    run = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    return dict(re.findall(r"^(README_\w+_COMMAND)='(.*)'$", run, re.M))


def test_the_readme_keeps_the_commands_ci_runs_word_for_word():
    lines = README.read_text(encoding="utf-8").splitlines()
    commands = ci_commands()
    assert set(commands) == {"README_TEST_COMMAND", "README_BOOK_COMMAND", "README_LAUNCH_COMMAND"}
    for name, command in commands.items():
        assert command in lines, name


def test_a_linux_user_reads_about_the_cpu_build_before_the_first_set_up_command():
    text = README.read_text(encoding="utf-8")
    commands = ci_commands()
    first = min(text.index("\n" + commands[k] + "\n") for k in ("README_TEST_COMMAND", "README_BOOK_COMMAND"))
    cpu = text.find("https://download.pytorch.org/whl/cpu")
    linux = text.find("Linux")
    assert 0 <= linux < first and 0 <= cpu < first, "the CPU index is given only after the set-up commands"


def test_the_readme_has_no_measurement_history():
    text = README.read_text(encoding="utf-8")
    history = re.findall(r"\bissues? \d+\b|before the (?:library's )?redesign|\bthe first run of\b|\bwent from\b",
                         text, re.I)
    assert history == []
    bench = (ROOT / "benchmarks" / "README.md").read_text(encoding="utf-8")
    assert "973 tests in 108 s" in bench and "1.89 s" in bench  # the history moved there
