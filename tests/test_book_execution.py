"""The book's parallel executor (book/_ext/parallel_execute.py): a page's printed text does not depend on where the
kernel happened to cut a stream."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import nbformat
import pytest

BOOK = Path(__file__).resolve().parent.parent / "book"


@pytest.fixture(scope="module")
def executor():
    spec = importlib.util.spec_from_file_location("parallel_execute", BOOK / "_ext" / "parallel_execute.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _stream(name: str, text: str):
    return nbformat.v4.new_output("stream", name=name, text=text)


def test_consecutive_pieces_of_one_stream_are_joined_and_nothing_else_moves(executor):
    figure = nbformat.v4.new_output("display_data", data={"text/plain": "<Figure>"})
    cell = nbformat.v4.new_code_cell("...", outputs=[
        _stream("stdout", "E[X] ="), _stream("stdout", " 7/2 = 3.5\n"), figure, _stream("stdout", "after\n"),
        _stream("stderr", "warn"), _stream("stderr", "ing\n"), _stream("stdout", "last\n")])
    notebook = nbformat.v4.new_notebook(cells=[cell, nbformat.v4.new_markdown_cell("text")])
    assert executor.join_streams(notebook) == 2
    assert [(o["output_type"], o.get("name"), o.get("text")) for o in cell["outputs"]] == [
        ("stream", "stdout", "E[X] = 7/2 = 3.5\n"), ("display_data", None, None), ("stream", "stdout", "after\n"),
        ("stream", "stderr", "warning\n"), ("stream", "stdout", "last\n")]
    assert executor.join_streams(notebook) == 0  # joined once, nothing left to join


def test_a_print_the_kernel_sends_in_two_pieces_reaches_the_page_as_one(executor, tmp_path):
    # the kernel's output thread sends what was written so far at a flush; a slow str() mid-print is one such cut
    code = "import sys, time\nprint('E[X] =', end=' ')\nsys.stdout.flush()\ntime.sleep(0.5)\nprint('7/2 = 3.5')"
    notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code)])
    notebook.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    executed, _, error = executor._execute(notebook, str(tmp_path), 120, False)
    assert error is None
    assert [(o["name"], o["text"]) for o in executed.cells[0].outputs] == [("stdout", "E[X] = 7/2 = 3.5\n")]


def test_the_kernels_threads_wait_asleep_unless_the_environment_says_otherwise(executor, monkeypatch):
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    executor.kernel_environment()
    assert os.environ["OMP_WAIT_POLICY"] == "PASSIVE"
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    executor.kernel_environment()
    assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"  # a setting of the caller's is kept

