"""A module imported when a test first uses it, not when pytest collects the test file.

Every pytest-xdist worker imports every test module to collect it, so a module-level ``import trl`` makes each
worker import the whole Hugging Face stack (trl, transformers, datasets: about 4 s of CPU) before its first test,
also the worker that never runs a TRL test.  ``trl_grpo = Deferred("reinforce_edu.trl_grpo")`` at the top of a test
file gives a stand-in whose attributes are the module's, imported at the first attribute a test reads.

tests/conftest.py marks a file with the extras it needs by reading its top-level imports, which no longer show a
deferred module: a file that defers one names its extras itself (``pytestmark = [pytest.mark.llm]``).
"""

from __future__ import annotations

import importlib


class Deferred:
    """Stands for the module ``name``: reading an attribute imports it (once; then Python's module cache)."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attribute: str):
        if attribute.startswith("_"):
            # pytest's collection asks every global of a test module for __test__, _mock_name and the like, doctest's
            # finder for __wrapped__: answering them would import the module at collection after all
            raise AttributeError(f"{self!r} answers no private or dunder name ({attribute}): import the module")
        return getattr(importlib.import_module(self._name), attribute)

    def __repr__(self) -> str:
        return f"<deferred import of {self._name}>"
