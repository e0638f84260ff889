r"""The student's files: one rule finds them (``--instructor``, Gradescope, a folder), a private copy holds them.

**The discovery rule** (:func:`discover`, the only one): an exercise is graded
from the one file named exactly like its starter (``ex07_softmax_policy.py``),
at the top of the folder or in a sub-folder; if several have that name, the
one nearest the top (then the first in alphabetical order) is graded and the
others are reported.  Everything else is reported, never silently chosen or
ignored: files that look like an exercise but are named otherwise
(``ex07.py``, ``ex02_returns_old.py``), notebooks (``.ipynb``: save them as the
starter's ``.py``), symbolic links (never followed), files that are not
regular files, and files over :data:`~reinforce_edu.grading.flags.MAX_FILE_BYTES`
(refused with a message, not "not submitted").  Folders of tools
(:data:`JUNK_FOLDERS`: ``.git``, ``__MACOSX``, ``__pycache__``, ...) are skipped; other
hidden folders and folders more than :data:`MAX_DEPTH` deep are not searched, and said.

:func:`private_copy` copies a student's ``.py`` files (no symbolic link, no
FIFO, bounded in number and size), readable but not writable by the student
account, so their own helper files import as in their folder;
:func:`batch_folder` makes the working folder the copies live in, where the
student account can reach them even when ``TMPDIR`` is private.
"""

from __future__ import annotations

import os
import re
import stat
import tempfile
from dataclasses import dataclass, field
from typing import Iterable, Sequence

from .exercises import EXERCISES, MODULES, get
from .flags import MAX_FILE_BYTES
from .spec import Exercise

_NUMBERED = re.compile(r"^ex(\d{1,2})(?:_|$)")


def exercise_for_file(path: str) -> Exercise:
    """The exercise a file named on the command line belongs to, from its name.

    ``ex03_trajectory_probability.py``, ``ex03.py``, ``ex3_mine.py`` and
    ``trajectory_probability.py`` all name exercise 3.  In a folder only the
    starter's exact name counts (:func:`discover`).
    """
    stem = os.path.splitext(os.path.basename(path))[0]
    match = _NUMBERED.match(stem)
    try:
        return get(str(int(match.group(1))) if match else stem)  # by its number: that exercise's module only
    except ValueError:
        pass
    names = ", ".join(f"{module}.py" for module in MODULES)
    raise ValueError(f"cannot tell which exercise {path!r} is from its name; name it like the starter files ({names}) "
                     "or pass --exercise")


#: Folders that are never a student's work (version control, editors, zip tools, caches): skipped without a note.
JUNK_FOLDERS = frozenset({".git", ".svn", ".hg", ".idea", ".vscode", ".ipynb_checkpoints", ".DS_Store", ".Trash",
                          ".cache", ".venv", "__MACOSX", "__pycache__"})

#: What a private copy of a student's folder may hold.
MAX_COPIED_FILES, MAX_COPIED_BYTES, MAX_DEPTH = 200, 16 << 20, 4


@dataclass
class Discovery:
    """What :func:`discover` found: ``files`` (exercise id -> path), ``refused`` (exercise id -> why) and ``notes``."""

    files: dict[str, str] = field(default_factory=dict)
    refused: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def discover(folder: str, exercises: Sequence[Exercise]) -> Discovery:
    """The files of ``folder`` to grade for ``exercises``, by the one discovery rule (see the module)."""
    found, wanted = Discovery(), {e.filename: e for e in exercises}
    everyone = {e.filename: e for e in EXERCISES}
    candidates: dict[str, list[str]] = {}
    unsearched: list[str] = []
    for current, subfolders, names in os.walk(folder):
        depth = os.path.relpath(current, folder).count(os.sep) + (current != folder)
        for name in sorted(subfolders):
            rel = _rel(current, name, folder)
            if os.path.islink(os.path.join(current, name)):
                found.notes.append(f"not followed: {rel}/ is a symbolic link")
            elif name not in JUNK_FOLDERS and (depth >= MAX_DEPTH or name.startswith((".", "__"))):
                unsearched.append(rel + "/")
            elif name in everyone:
                found.notes.append(f"not graded: {rel} is a folder, not a file")
        subfolders[:] = sorted(d for d in subfolders if not d.startswith((".", "__")) and depth < MAX_DEPTH
                               and not os.path.islink(os.path.join(current, d)))
        for name in sorted(names):
            path, rel = os.path.join(current, name), _rel(current, name, folder)
            mode = os.lstat(path).st_mode
            if stat.S_ISLNK(mode):
                if name.endswith((".py", ".ipynb")):
                    found.notes.append(f"not followed: {rel} is a symbolic link")
            elif name in wanted and not stat.S_ISREG(mode):
                found.notes.append(f"not graded: {rel} is not a regular file")
            elif name in wanted:
                candidates.setdefault(wanted[name].id, []).append(rel)
            elif name in everyone:
                found.notes.append(f"not graded: {rel} ({everyone[name].id} is not an exercise of this grading)")
            elif name.endswith(".ipynb"):
                found.notes.append(f"not graded: the notebook {rel} (save it as a .py file named like the starter, "
                                   "for example ex07_softmax_policy.py)")
            elif name.lower().endswith(".py"):
                try:
                    like = exercise_for_file(name.lower())  # EX02_RETURNS.PY is said too, never just "not submitted"
                except ValueError:
                    continue  # a helper module: copied, importable, not graded
                if like in exercises:
                    found.notes.append(f"not graded: {rel} (only a file named exactly {like.filename} is graded "
                                       f"for {like.id})")
    if unsearched:
        found.notes.append(f"not searched: {', '.join(unsearched[:5])}{' ...' * (len(unsearched) > 5)} "
                           f"({len(unsearched)} hidden folder(s) or folder(s) more than {MAX_DEPTH} deep)")
    for exercise_id, paths in candidates.items():
        paths.sort(key=lambda p: (p.count("/"), p))
        chosen = paths[0]
        found.notes += [f"not graded: {other} (another {os.path.basename(chosen)}, {chosen}, is nearer the top)"
                        for other in paths[1:]]
        size = os.lstat(os.path.join(folder, chosen)).st_size
        if size > MAX_FILE_BYTES:
            found.refused[exercise_id] = (f"{chosen} is {size:,} bytes, over the {MAX_FILE_BYTES:,} bytes a "
                                          "submission file may have: refused, not graded")
        else:
            found.files[exercise_id] = os.path.join(folder, chosen)
    return found


def private_copy(folder: str, copy: str, required: Iterable[str] = (), notes: list[str] | None = None) -> str:
    """Copy the ``.py`` files of ``folder`` (no symbolic link, bounded) to ``copy``, readable, not writable, by others.

    ``required`` (paths under ``folder``) are copied first, and an ``OSError`` is raised when one cannot be read
    (the caller's grader error); other files are helpers, copied while the bounds allow, those the required files
    import first.  Helpers left out are said in one line appended to ``notes``.
    """
    os.mkdir(copy, 0o755)
    required = [os.path.relpath(p, folder) for p in required]
    helpers = []
    for current, subfolders, names in os.walk(folder):
        depth = os.path.relpath(current, folder).count(os.sep) + (current != folder)
        subfolders[:] = sorted(d for d in subfolders if not d.startswith((".", "__")) and depth < MAX_DEPTH)
        helpers += [_rel(current, n, folder) for n in sorted(names) if n.endswith(".py")]
    copied, size = 0, 0

    def copy_one(rel: str) -> bytes:
        nonlocal copied, size
        source, target = os.path.join(folder, rel), os.path.join(copy, rel)
        descriptor = os.open(source, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        with os.fdopen(descriptor, "rb") as stream:
            if not stat.S_ISREG(os.fstat(stream.fileno()).st_mode):
                raise OSError(f"{rel} is not a regular file")
            data = stream.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES or copied >= MAX_COPIED_FILES or size + len(data) > MAX_COPIED_BYTES:
            raise OSError(f"{rel} is over the size limit")
        for parent in reversed([os.path.dirname(target)] + _ancestors(os.path.dirname(target), copy)):
            if not os.path.isdir(parent):
                os.mkdir(parent, 0o755)
        with open(target, "xb") as stream:
            stream.write(data)
        os.chmod(target, 0o644)
        copied, size = copied + 1, size + len(data)
        return data

    imported = set()
    for rel in required:  # an OSError here is the caller's grader error
        text = copy_one(rel).decode("utf-8", errors="replace")
        imported |= {part for name in _IMPORTS.findall(text) for part in name.split(".")}
    skipped = []
    for rel in sorted((h for h in helpers if h not in required),  # those the graded files import first
                      key=lambda rel: not set(rel[:-3].replace("/", ".").split(".")) & imported):
        try:
            copy_one(rel)
        except OSError:
            skipped.append(rel)
    if skipped and notes is not None:
        shown = ", ".join(skipped[:3]) + ", ..." * (len(skipped) > 3)
        notes.append(f"not copied: {len(skipped)} helper file(s) ({shown}), unreadable or past a copy's bounds "
                     f"({MAX_COPIED_FILES} files, {MAX_COPIED_BYTES >> 20} MiB, {MAX_FILE_BYTES:,} bytes a file): "
                     "importing them fails")
    return copy


_IMPORTS = re.compile(r"^\s*(?:from|import)\s+([\w.]+)", re.MULTILINE)


def batch_folder() -> str:
    """A new working folder (0711: the student account may pass, not list) with a 0700 ``private`` sub-folder.

    It is made where every folder on the way can be passed by other users (``TMPDIR`` if so, else ``/tmp``,
    ``/var/tmp`` or ``/dev/shm``), so the student account reaches its copy even when ``TMPDIR`` is private.
    """
    bases = [tempfile.gettempdir(), "/tmp", "/var/tmp", "/dev/shm"]
    base = next((b for b in bases if os.path.isdir(b) and os.access(b, os.W_OK) and all(
        os.stat(p).st_mode & stat.S_IXOTH for p in [b, *_ancestors(b, "/")])), tempfile.gettempdir())
    work = tempfile.mkdtemp(prefix="reinforce-edu-batch-", dir=base)
    os.mkdir(os.path.join(work, "private"), 0o700)
    os.chmod(work, 0o711)
    return work


def _rel(current: str, name: str, folder: str) -> str:
    return os.path.relpath(os.path.join(current, name), folder).replace(os.sep, "/")


def _ancestors(path: str, stop: str) -> list[str]:
    found = []
    while path not in (stop, "/", "") and os.path.dirname(path) != path:
        path = os.path.dirname(path)
        if path != stop:
            found.append(path)
    return found


