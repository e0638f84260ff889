"""The package's optional parts, and the one way to import them: :func:`require`.

The core (``import reinforce_edu``: the MDP, the exact solvers, enumeration, sampling, Monte Carlo) needs
numpy and scipy only.  Everything else is an *extra* of ``pyproject.toml``, installed by name:

==========  ============================================  ===================================================
extra       installs                                      for
==========  ============================================  ===================================================
``torch``   torch, tqdm                                   the trainers, the policy models, the losses, the
                                                          gradient estimators
``plot``    matplotlib                                    :mod:`reinforce_edu.plotting`
``symbolic`` sympy                                        :mod:`reinforce_edu.symbolic` (the derivations)
``grading`` hypothesis                                    :mod:`reinforce_edu.strategies` (the grader itself
                                                          needs only the core)
``fast``    numba                                         the compiled step loop of ``rollout_batch`` (without
                                                          it a numpy engine draws the same episodes)
``gym``     gymnasium                                     :mod:`reinforce_edu.envs` as a ``gymnasium.Env``,
                                                          FrozenLake and CliffWalking
``llm``     trl, transformers, tokenizers, datasets       :mod:`reinforce_edu.trl_grpo`
==========  ============================================  ===================================================

``exercises`` is what the graded exercises need (``grading`` alone: no torch, no language-model
stack); ``test`` and ``book`` install every extra.

A module that needs an extra imports it at its top as usual and, when the import fails, calls
:func:`require`, which raises an ``ImportError`` that gives the pip command::

    try:
        import torch
    except ModuleNotFoundError:
        torch = require("torch", "torch")
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: The extra that installs each optional top-level module.
EXTRA_OF_MODULE = {
    "torch": "torch",
    "tqdm": "torch",
    "matplotlib": "plot",
    "sympy": "symbolic",
    "hypothesis": "grading",
    "numba": "fast",
    "gymnasium": "gym",
    "trl": "llm",
    "transformers": "llm",
    "tokenizers": "llm",
    "datasets": "llm",
}

#: The extras of ``pyproject.toml`` that install one part of the package (``exercises``, ``test``, ``book``,
#: ``bench`` and ``dev`` are collections of these plus tools).
EXTRAS = ("torch", "plot", "symbolic", "grading", "fast", "gym", "llm")


def install_command(extra: str) -> str:
    """The pip command that installs ``extra`` (from PyPI; from a clone of the repository it is
    ``pip install -e ".[extra]"``)."""
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; valid extras are {EXTRAS}")
    return f"pip install 'reinforce-edu[{extra}]'"


def require(module: str, extra: str) -> ModuleType:
    """Import and return ``module``, an optional dependency, or raise an ``ImportError`` that says which extra
    installs it and gives the pip command.

    Only the absence of ``module`` itself (or of its top-level package) becomes that message; an error raised
    while an installed ``module`` imports is passed on unchanged.

    Examples
    --------
    >>> require("numpy", "torch").__name__
    'numpy'
    >>> require("a_module_that_is_not_there", "plot")
    Traceback (most recent call last):
    ...
    ImportError: this part of reinforce_edu needs the optional dependency a_module_that_is_not_there (the extra \
'plot'); install it with: pip install 'reinforce-edu[plot]' (from a clone: pip install -e ".[plot]")
    """
    command = install_command(extra)
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as error:
        if error.name is not None and error.name != module and not module.startswith(error.name + "."):
            raise  # something the installed module itself imports is missing: not ours to explain
        raise ImportError(
            f"this part of reinforce_edu needs the optional dependency {module} (the extra {extra!r}); install it "
            f'with: {command} (from a clone: pip install -e ".[{extra}]")'
        ) from None
