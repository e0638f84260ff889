"""reinforce_edu.display: a derivation record becomes the Markdown a book page shows."""

from reinforce_edu import symbolic
from reinforce_edu.display import derivation_markdown
from reinforce_edu.symbolic import Derivation


def test_markdown_has_title_verdict_notes_and_one_block_per_step():
    record = Derivation("A title", "x = x", 0, 0, True, steps=(r"a & = b && \text{why}", r"b & = c"), notes=("n1",))
    text = derivation_markdown(record)
    assert text.startswith("**A title** — checked by SymPy: holds ✓")
    assert "- n1" in text
    assert text.count("$$") == 4 and "a  = b" in text and "*(why)*" in text and "b  = c" in text
    assert "&" not in text


def test_a_failed_check_says_so():
    record = Derivation("T", "x = y", 0, 1, False)
    assert "does not hold" in derivation_markdown(record)


def test_a_real_derivation_renders():
    text = derivation_markdown(symbolic.softmax_log_derivative(n_actions=2))
    assert "holds ✓" in text and "$$" in text
