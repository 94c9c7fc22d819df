"""Atomic output folders: a command's files written beside the folder, then renamed into it.

    staged = Staging(folder, owned=NAMES)   # a hidden folder .anglestate-staging-* next to the outputs
    write(staged.path("summary.json"))      # every file written under its own name, in the staging folder
    staged.commit()                         # the folder made, each file renamed into it (os.replace),
                                            # the owned names this run did not write removed
    staged.discard()                        # on failure or SIGINT: nothing of this run is left

A file is renamed whole (os.replace is atomic on one file system), so a reader, or an
interrupted run, sees the previous run's file or this run's, never a truncated one. The
staging folder sits in the output folder when it exists, else in its nearest existing
ancestor (so that a failed run creates nothing and the renames stay on one file system).
Only ``owned`` names are ever removed: the files this command writes, never anything else.
"""

import os
import shutil
import tempfile
from pathlib import Path


class OutputError(ValueError):
    """An output folder that cannot be used; the message is one line."""


def _existing_ancestor(folder):
    for candidate in (folder, *folder.parents):
        if candidate.exists():
            return candidate
    return Path(".")


def check_folder(path, inputs=()):
    """The output folder as a Path, proved usable without creating it: not a file, its
    nearest existing ancestor writable, and holding none of ``inputs`` (paths or None)
    directly; else OutputError."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"cannot write to the output folder {folder}: it is a file, not a folder")
    ancestor = _existing_ancestor(folder)
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write to the output folder {folder}: {ancestor} is not a writable folder")
    if folder.is_dir():
        for name in inputs:
            if name is not None and Path(name).exists() and Path(name).resolve().parent == folder.resolve():
                raise OutputError(f"the output folder {folder} holds the input {name}; choose another --output")
    return folder


class Staging:
    """A run's outputs, staged for one commit into ``folder`` (see the module docstring)."""

    def __init__(self, folder, owned=()):
        self.folder = Path(folder)
        self.owned = tuple(owned)
        self.removed = []
        ancestor = _existing_ancestor(self.folder)
        try:
            self.root = Path(tempfile.mkdtemp(prefix=".anglestate-staging-", dir=ancestor))
        except OSError as error:
            raise OutputError(f"cannot write to the output folder {self.folder}: {error.strerror or error}") from None

    def path(self, name):
        """Where to write the output file ``name`` (a bare file name)."""
        return self.root / name

    def commit(self):
        """Create the folder and rename every staged file into it; remove the owned names
        this run did not write (listed in ``removed``). Returns the final paths."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            written = sorted(p.name for p in self.root.iterdir())
            for name in written:
                os.replace(self.root / name, self.folder / name)
            for name in self.owned:
                stale = self.folder / name
                if name not in written and stale.is_file():
                    stale.unlink()
                    self.removed.append(stale)
        except OSError as error:
            raise OutputError(f"cannot write to the output folder {self.folder}: {error.strerror or error}") from None
        finally:
            self.discard()
        return [self.folder / name for name in written]

    def discard(self):
        """Remove the staging folder and whatever is still in it."""
        shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, kind, error, trace):
        self.discard()
        return False
