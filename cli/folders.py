"""Output folders of the commands, proved writable before any work."""

import sys
from pathlib import Path


def folder_problem(path):
    """(the folder, created with its parents, and None) or (the folder, why it cannot be
    written): a file in its place, or the OSError's reason."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        return folder, "it is a file, not a folder"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".anglestate-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        return folder, error.strerror or str(error)
    return folder, None


def writable_folder(path):
    """Create the folder (and parents) and prove it can be written, before any work."""
    folder, reason = folder_problem(path)
    if reason:
        sys.exit(f"anglestate: cannot write to the output folder {folder}: {reason}")
    return folder
