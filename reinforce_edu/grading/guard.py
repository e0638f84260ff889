r"""The import guard: the library's own implementation of the functions to write, out of the student's reach.

Installed by a fresh interpreter in the sandbox (:func:`reinforce_edu.grading.child.main`) before anything of
the library is imported.  Standard library only: the sandbox loads this file beside ``child.py`` without
importing the grading package.
"""

import importlib.machinery
import os
import sys


class Guard:
    """Keeps the library's own implementation of the functions to write out of the student's reach, and tells.

    ``targets`` maps a library module to the names it defines that the
    submission must write itself (``{"reinforce_edu.returns":
    ["discounted_returns"]}``).  A meta-path finder, first on ``sys.meta_path``
    before anything of the library is imported, replaces each of those
    functions by a *tripwire* as soon as its module has run, whoever imported
    it (the grader's unpickling or the student), so the original is never held
    by the process.  Calling a tripwire raises and flags.  An audit hook, which
    cannot be removed, flags what goes around the finder: importing a library
    module with the finder removed, reading a target module's source or
    bytecode, and walking the interpreter's objects with ``gc``.
    """

    def __init__(self, targets: dict, files: list, package_parent: str | None):
        self.targets = {module: set(names) for module, names in targets.items()}
        self.stems = {os.path.splitext(os.path.basename(path))[0] for path in files}
        self.package_parent, self.ours, self.seen = package_parent, 0, set()
        self.inodes = set()  # the target files and their bytecode, by inode: whatever path reaches them
        for path in files:
            folder = os.path.join(os.path.dirname(path), "__pycache__")
            stem = os.path.splitext(os.path.basename(path))[0]
            cached = [os.path.join(folder, name) for name in (os.listdir(folder) if os.path.isdir(folder) else ())
                      if name.split(".")[0] == stem]
            for item in [path, *cached]:
                try:
                    found = os.stat(item)
                    self.inodes.add((found.st_dev, found.st_ino))
                except OSError:
                    continue

    def install(self, send) -> None:
        """First on ``sys.meta_path`` and an audit hook; ``send`` tells the grader of a flag."""
        guard = self

        class Finder:
            @staticmethod
            def find_spec(name, path=None, target=None):
                if name.split(".")[0] != "reinforce_edu":
                    return None
                if name == "reinforce_edu" and guard.package_parent:
                    spec = importlib.machinery.PathFinder.find_spec(name, [guard.package_parent])
                else:
                    spec = next((s for f in sys.meta_path if f is not Finder and hasattr(f, "find_spec")
                                 for s in [f.find_spec(name, path, target)] if s is not None), None)
                if spec is not None and spec.loader is not None and name in guard.targets:
                    spec.loader = _ScrubbingLoader(spec.loader, guard)
                return spec

        self.finder, self._send = Finder, send  # bound now, before the student's code
        sys.meta_path.insert(0, Finder)
        sys.addaudithook(self._audit)

    def flag(self, text: str) -> None:
        if text not in self.seen and len(self.seen) < 20:
            self.seen.add(text)
            self._send({"type": "flag", "text": text})

    def scrub(self, module) -> None:
        for name in self.targets.get(module.__name__, ()):
            if callable(module.__dict__.get(name)):
                module.__dict__[name] = self._tripwire(module.__name__, name)

    def _tripwire(self, module: str, name: str):
        def tripwire(*args, **kwargs):
            self.flag(f"called the library's own {name} ({module}), the function it had to write")
            raise RuntimeError(f"the library's own {name} ({module}) is not available while this exercise is "
                               f"graded: write {name} yourself")

        tripwire.__name__ = tripwire.__qualname__ = name
        tripwire.__module__ = module
        return tripwire

    def _audit(self, event: str, args: tuple) -> None:
        if self.ours:
            return
        try:
            if event == "import" and args[0] in self.targets and sys.meta_path[:1] != [self.finder]:
                self.flag(f"imported {args[0]} after removing the grader's import guard")
            elif event in ("gc.get_objects", "gc.get_referrers", "gc.get_referents"):
                self.flag(f"searched the interpreter's objects ({event})")
            elif event in ("open", "subprocess.Popen", "os.exec", "os.posix_spawn", "os.system"):
                folder = args[2] if event == "subprocess.Popen" and len(args) > 2 and args[2] else None  # its cwd
                for item in (args[:1] if event == "open" else args[:2]):
                    for text in (item if isinstance(item, (list, tuple)) else [item]):
                        seen = [text] + ([os.path.join(os.fsdecode(folder), os.fsdecode(text))]
                                         if folder is not None and isinstance(text, (str, bytes)) else [])
                        if any(self._is_target_file(path) for path in seen):
                            how = "read" if event == "open" else "ran a program on"
                            self.flag(f"{how} the library's own source of a function it had to write ({text})")
        except Exception:
            pass

    def _is_target_file(self, item) -> bool:
        """A target's source or bytecode: by its path, or by its inode (relative paths, symbolic links, an fd)."""
        text = os.fsdecode(item) if isinstance(item, (str, bytes, os.PathLike)) else ""
        if "reinforce_edu" in text and os.path.basename(text).split(".")[0] in self.stems:
            return True
        try:
            found = os.stat(item) if text else os.fstat(item) if isinstance(item, int) else None
        except (OSError, ValueError, TypeError):
            return False
        return found is not None and (found.st_dev, found.st_ino) in self.inodes


class _ScrubbingLoader:
    """A loader that runs the real one (as the grader's own work), then replaces the target functions."""

    def __init__(self, loader, guard: Guard):
        self.loader, self.guard = loader, guard

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module) -> None:
        self.guard.ours += 1
        try:
            self.loader.exec_module(module)
        finally:
            self.guard.ours -= 1
        self.guard.scrub(module)

    def __getattr__(self, name):
        return getattr(self.loader, name)

