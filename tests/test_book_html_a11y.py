"""The book's HTML fixes for screen readers (book/_ext/html_a11y.py) and the axe judgement of
book/browser_check.py, without a book build or a browser.

The built book is checked in a real Chromium by book/browser_check.py (CI stage browser); these tests
show that each piece of logic does what it says and can fail: a repeated inline script is dropped and
nothing else is, the code-cell toggle and the bibliography get the markup the browser check's axe run
relies on, axe's critical and serious findings always fail while the one kept minor rule passes only
on the cells it is kept for, and .ci/run installs the axe-core version the check pins.
"""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

from docutils.core import publish_parts
from docutils.writers.html5_polyglot import HTMLTranslator, Writer
from sphinx.builders.html._assets import _JavaScript

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(name, module)  # dataclasses look their module up here
    spec.loader.exec_module(module)
    return module


html_a11y = _load("html_a11y", BOOK / "_ext" / "html_a11y.py")
browser_check = _load("browser_check", BOOK / "browser_check.py")

THEBE = 'const THEBE_JS_URL = "https://unpkg.com/thebe@0.8.2/lib/index.js"'


def test_a_repeated_inline_script_is_dropped_and_the_rest_kept_in_order():
    # What Sphinx 7.4 hands the page: the inline script registered after the builder was made,
    # once with the name None and again with '' (prepare_writing), and the files around it.
    scripts = [_JavaScript("_static/doctools.js", priority=200), _JavaScript(None, body=THEBE),
               _JavaScript("_static/sphinx-thebe.js", **{"async": "async"}),
               _JavaScript("", body="var togglebuttonSelector = '.toggle'"), _JavaScript("", body=THEBE),
               _JavaScript(None, body="var togglebuttonSelector = '.toggle'"), _JavaScript("_static/a11y.js")]
    kept = html_a11y.drop_repeated_inline_scripts(scripts)
    assert [s.attributes.get("body", s.filename) for s in kept] == [
        "_static/doctools.js", THEBE, "_static/sphinx-thebe.js", "var togglebuttonSelector = '.toggle'",
        "_static/a11y.js"]
    assert [s for s in kept if THEBE in s.attributes.get("body", "")] == [scripts[1]]


def test_inline_scripts_that_differ_in_body_or_attributes_are_all_kept():
    scripts = [_JavaScript(None, body="let a = 1"), _JavaScript(None, body="let b = 1"),
               _JavaScript(None, body="let a = 1", type="module"), _JavaScript("x.js"), _JavaScript("x.js")]
    # Files are Sphinx's business (it refuses a file twice); only inline bodies are compared here.
    assert html_a11y.drop_repeated_inline_scripts(scripts) == scripts


class _Body:
    def __init__(self):
        self.body: list[str] = []


def test_the_code_cell_toggle_is_named_by_the_words_it_shows():
    translator = _Body()
    node = {"classes": ["above-input"], "prompt_show": "Show code cell source", "prompt_hide": "Hide <code>"}
    html_a11y.visit_hide_cell_input(translator, node)
    html_a11y.depart_hide_cell_input(translator, node)
    html = "".join(translator.body)
    assert "aria-label" not in html
    assert "<summary>" in html and '<details class="admonition hide above-input">' in html
    assert ">Show code cell source</p>" in html and "Hide &lt;code&gt;" in html
    assert html.endswith("</details>\n")


class _Translator(HTMLTranslator):
    visit_citation = html_a11y.visit_citation
    depart_citation = html_a11y.depart_citation


class _Writer(Writer):
    def __init__(self):
        super().__init__()
        self.translator_class = _Translator


BIBLIOGRAPHY = """
Text [W92]_ and [S18]_.

.. [W92] Williams, Simple statistical gradient-following algorithms.
.. [S18] Sutton and Barto, Reinforcement Learning: An Introduction.

A paragraph between two lists.

.. [K02] Kakade, A natural policy gradient.
"""


def test_the_bibliography_is_a_list_of_list_items():
    body = publish_parts(BIBLIOGRAPHY, writer=_Writer(), settings_overrides={"report_level": 5})["body"]
    assert "doc-biblioentry" not in body
    assert body.count('<div role="list" class="citation-list">') == 2  # one per run of citations
    assert body.count('role="listitem"') == 3
    # every list item sits inside a list, and each list closes after its last item
    for chunk in body.split('<div role="list" class="citation-list">')[1:]:
        assert chunk.count('role="listitem"') == chunk.split("A paragraph")[0].count('role="listitem"')
    plain = publish_parts(BIBLIOGRAPHY, writer_name="html5", settings_overrides={"report_level": 5})["body"]
    assert plain.count('role="doc-biblioentry"') == 3  # docutils' own markup, which axe rejects


def _result() -> object:
    return browser_check.PageResult(name="chapters/09.html", run="light")


def _node(target: str, math_only: bool = False) -> dict:
    return {"target": target, "html": f"<th>{target}</th>", "summary": "", "mathOnly": math_only}


def test_axe_critical_and_serious_findings_fail_whatever_the_rule():
    result = _result()
    browser_check.judge_axe([
        {"id": "aria-required-children", "impact": "critical", "help": "children", "nodes": [_node(".citation-list")]},
        {"id": "empty-table-header", "impact": "serious", "help": "header", "nodes": [_node("th", math_only=True)]},
    ], result)
    assert result.axe == {"critical": 1, "serious": 1}
    assert len(result.failures) == 2 and "aria-required-children" in result.failures[0]
    assert result.axe_excused == {}


def test_the_kept_minor_rule_passes_only_on_math_only_header_cells():
    result = _result()
    browser_check.judge_axe([
        {"id": "empty-table-header", "impact": "minor", "help": "header",
         "nodes": [_node("th:nth-child(1)", math_only=True), _node("th:nth-child(2)", math_only=True),
                   _node("th:nth-child(3)")]},
    ], result)
    assert result.axe == {"minor": 3}
    assert result.axe_excused == {"empty-table-header": 2}
    assert len(result.failures) == 1 and "th:nth-child(3)" in result.failures[0]


def test_an_unlisted_moderate_or_minor_finding_fails():
    result = _result()
    browser_check.judge_axe([
        {"id": "region", "impact": "moderate", "help": "landmarks", "nodes": [_node(".brand")]},
        {"id": "aria-deprecated-role", "impact": "minor", "help": "role", "nodes": [_node("#id8", math_only=True)]},
    ], result)
    assert result.axe == {"moderate": 1, "minor": 1} and result.axe_excused == {}
    assert [f.split()[2] for f in result.failures] == ["region", "aria-deprecated-role"]


def test_axe_totals_add_up_per_run():
    light, dark = _result(), browser_check.PageResult(name="intro.html", run="dark")
    light.axe, dark.axe = {"minor": 2, "serious": 1}, {"minor": 3}
    other = browser_check.PageResult(name="intro.html", run="light")
    other.axe = {"minor": 1}
    totals = browser_check.axe_totals([light, dark, other])
    assert totals == {"light": {"critical": 0, "serious": 1, "moderate": 0, "minor": 3},
                      "dark": {"critical": 0, "serious": 0, "moderate": 0, "minor": 3}}


def test_ci_installs_the_axe_core_version_the_check_pins():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    (line,) = [ln for ln in ci.splitlines() if ln.startswith("AXE_VERSION=")]
    version = subprocess.run(["bash", "-c", line + '; printf %s "$AXE_VERSION"'], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
    assert version == browser_check.AXE_VERSION
    assert re.fullmatch(r"\d+\.\d+\.\d+", version)  # a pinned version, not a range
    assert 'npm install --no-save --no-package-lock --no-audit --no-fund "axe-core@${AXE_VERSION}"' in ci
    assert browser_check.DEFAULT_AXE == ROOT / "node_modules" / "axe-core" / "axe.min.js"
    # the README's command for a contributor installs the same version
    assert f"npm install --no-save axe-core@{version}" in (ROOT / "README.md").read_text(encoding="utf-8")


def test_the_check_refuses_loudly_without_axe(tmp_path, capsys):
    html = tmp_path / "html"
    html.mkdir()
    (html / "search.html").write_text("<html></html>", encoding="utf-8")
    chromium = tmp_path / "chromium"
    chromium.write_text("", encoding="utf-8")
    code = browser_check.main([str(html), "--chromium", str(chromium), "--axe", str(tmp_path / "none.js")])
    assert code == 2
    assert f"npm install --no-save axe-core@{browser_check.AXE_VERSION}" in capsys.readouterr().err


def test_axe_incomplete_contrast_nodes_are_counted_by_reason_and_do_not_fail():
    result = _result()
    reason = "Element's background color could not be determined because it's partially obscured"
    browser_check.judge_axe([], result, incomplete=[{"target": "a", "reason": reason},
                                                    {"target": "b", "reason": reason}])
    assert result.axe_incomplete == {reason: 2} and result.failures == [] and result.axe == {}


def test_an_alt_text_that_is_a_file_name_or_a_hash_is_refused():
    bad = ["../_images/7fb1a864ab3b6dfaa78d9c72ebbb74c263a4a5d9048b641caf73629d109d098d.png",
           "7fb1a864ab3b6dfaa78d9c72", "logo.svg", "figure.PNG"]
    good = ["A 4 by 4 grid, start (0, 0), other moves −1. Returns G_0 to G_3: 2, 3, 4 and 5.",
            "Exact J over 10,000 episodes, rising from 0.39 to 1.98", "reinforce-edu - Home"]
    assert all(browser_check.BAD_ALT.search(alt) for alt in bad)
    assert not any(browser_check.BAD_ALT.search(alt) for alt in good)


def test_the_static_script_names_toggles_keeps_hidden_mathml_and_opens_the_math_menu():
    script = (BOOK / "_static" / "a11y.js").read_text(encoding="utf-8")
    assert 'hint + ": " + text' in script and 'attributeFilter: ["data-toggle-hint"]' in script
    assert "settings.assistiveMml = true" in script
    assert "Math settings" in script and "menu.post(button)" in script
    css = (BOOK / "_static" / "a11y.css").read_text(encoding="utf-8")
    assert "outline-offset: -3px !important" in css and "pre[tabindex]:focus-visible" in css
