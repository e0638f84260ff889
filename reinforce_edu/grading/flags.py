r"""What points at the library's own implementation of a function to write: where it is, and a static scan.

:func:`library_targets` names, for an exercise, the library functions that
do what the student must write (same name, or the exercise's reference): the
official sandbox's guard (:class:`reinforce_edu.grading.guard.Guard`) keeps
them out of the student's process and flags any run-time way around it.
:func:`scan_submission` reads a submission's text for an instructor: imports
of those functions or of the grader, ``tests/solutions``, ``/proc`` of other
processes.  Both read files only; neither imports the library.
"""

from __future__ import annotations

import ast
import functools
import os
import re

from .spec import Exercise

#: Largest submission file the grader reads (bytes); a larger one is refused with a message.
MAX_FILE_BYTES = 1 << 20
_LIBRARY = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


#: Library functions that compute what an exercise asks under another name (a batched or vectorised version, a
#: dispatcher, the whole table of which the exercise is one entry): guarded and flagged like the same-named one.
EQUIVALENTS = {
    "ex02": ("returns.discounted_returns_batch", "loss.step_returns"),
    "ex04": ("values.bellman_operator", "values.q_from_v", "values.action_values"),
    "ex05": ("solvers.value_iteration",),
    "ex07": ("softmax.softmax_policy",),
    "ex09": ("objective.expected_return",),
    "ex11": ("softmax.softmax_score",),
    "ex12": ("loss.reinforce_loss", "loss.weighted_loss"),
    "ex13": ("baselines.rloo_advantages", "baselines.leave_one_out_advantages", "baselines.rloo_group_advantages",
             "baselines.rloo_baseline", "group_estimators.group_advantages"),
    "ex14": ("group_estimators.grpo_advantages", "group_estimators.group_advantages"),
    "ex15": ("group_estimators.dr_grpo_loss",),
    "ex16": ("ppo_clip.k3_kl_estimate",),
    "ex10": ("monte_carlo._estimate",),
    "ex18": ("loss_aggregation.aggregate_token_losses", "loss_aggregation.trl_token_loss"),
    "ex19": ("ppo_clip.ratio_k3_estimate", "ppo_clip.ratio_k3_derivative"),
    "ex20": ("ppo_clip.exact_clipped_update",),
}


def library_targets(exercise: Exercise) -> tuple[dict[str, set[str]], tuple[str, ...]]:
    """``({module: names}, source files)`` of the library's own implementations of ``exercise``'s functions:
    the same-named ones, the exercise's reference, and its :data:`EQUIVALENTS`."""
    wanted = set(exercise.function_names)
    targets: dict[str, set[str]] = {}
    for module, (path, defined) in _library_functions().items():
        if wanted & defined:
            targets[module] = wanted & defined
    for function in exercise.functions:
        module = getattr(function.reference, "__module__", "") or ""
        if module.startswith("reinforce_edu.") and not module.startswith("reinforce_edu.grading"):
            targets.setdefault(module, set()).add(function.reference.__name__)
    for name in EQUIVALENTS.get(exercise.id, ()):
        module, function_name = name.rsplit(".", 1)
        targets.setdefault(f"reinforce_edu.{module}", set()).add(function_name)
    files = tuple(_library_functions()[m][0] for m in targets if m in _library_functions())
    return targets, files


@functools.lru_cache(maxsize=1)
def _library_functions() -> dict[str, tuple[str, set[str]]]:
    """``{module: (file, names of its top-level functions)}`` for every library module but the grader's."""
    found = {}
    for folder, subfolders, names in os.walk(_LIBRARY):
        subfolders[:] = [d for d in subfolders if d not in ("grading", "__pycache__")]
        for name in names:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                module = os.path.relpath(path, os.path.dirname(_LIBRARY))[:-3].replace(os.sep, ".")
                with open(path, encoding="utf-8", errors="replace") as stream:
                    defined = set(re.findall(r"^def (\w+)\(", stream.read(), re.MULTILINE))
                found[module.removesuffix(".__init__")] = (path, defined)
    return found


_PROC_OTHER = re.compile(r"/proc/(?!self\b|thread-self\b)")


def scan_submission(path: str, exercise: Exercise) -> list[str]:
    """What an instructor should look at in a submission (a static scan of its text and syntax tree).

    Flags importing the library's own implementation of a function the exercise asks for (or the grader),
    reading ``tests/solutions`` or the grader's files, and touching ``/proc`` of other processes.
    """
    try:
        with open(path, "rb") as stream:
            source = stream.read(MAX_FILE_BYTES).decode("utf-8", errors="replace")
    except OSError:
        return []
    name = os.path.basename(path)
    flags = []
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        tree = None
    wanted = set(exercise.function_names) | {name.rsplit(".", 1)[1] for name in EQUIVALENTS.get(exercise.id, ())}
    library_names: set[str] = set()
    if tree is not None:
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "reinforce_edu":
                taken = {alias.name for alias in node.names}
                if taken & wanted or "*" in taken:
                    flags.append(f"{name}: imports {', '.join(sorted(taken & wanted) or ['*'])} from {node.module}, "
                                 "the library's own implementation of the function to write")
                if (node.module or "").startswith("reinforce_edu.grading") or "grading" in taken:
                    flags.append(f"{name}: imports the grader ({node.module})")
                library_names |= {alias.asname or alias.name for alias in node.names}
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] == "reinforce_edu":
                        library_names.add((alias.asname or alias.name).split(".")[0])
                        if alias.name.startswith("reinforce_edu.grading"):
                            flags.append(f"{name}: imports the grader ({alias.name})")
            elif isinstance(node, ast.Attribute) and node.attr in wanted:
                base = node.value
                while isinstance(base, ast.Attribute):
                    base = base.value
                if isinstance(base, ast.Name) and base.id in library_names:
                    flags.append(f"{name}: uses the library's own {node.attr} (line {node.lineno})")
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in (
                    "__import__", "import_module", "getattr") and "reinforce_edu" in source:
                strings = {n.value for n in ast.walk(node) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
                if strings & wanted or any(s.startswith("reinforce_edu") for s in strings):
                    flags.append(f"{name}: reaches the library dynamically (line {node.lineno})")
    text = source.replace("\\", "/")
    if "solutions" in text and ("tests" in text or "REINFORCE_EDU_SOLUTIONS" in text):
        flags.append(f"{name}: mentions tests/solutions (the reference solutions)")
    if re.search(r"grading/|grading\.exercises|reinforce_edu/grading|\bautograder/source", text):
        flags.append(f"{name}: mentions the grader's files")
    if _PROC_OTHER.search(text) or re.search(r"['\"]/proc['\"]", text) or "getppid" in text:
        flags.append(f"{name}: touches /proc of other processes (or its parent process)")
    return list(dict.fromkeys(flags))
