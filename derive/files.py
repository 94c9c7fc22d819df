"""Comparing and writing the generated files: no sympy, no jinja2, so that a cached run
(derive/cache.py) needs neither."""

import difflib
from pathlib import Path


def _existing_files(root):
    root = Path(root)
    if not root.is_dir():
        return {}
    return {
        p.relative_to(root).as_posix(): p.read_text(encoding="utf-8")
        for p in sorted(root.rglob("*"))
        if p.is_file() and "__pycache__" not in p.parts
    }


def stale_diff(files, root):
    """Unified diff between the generated files and what is in root ('' when identical)."""
    existing = _existing_files(root)
    chunks = []
    for path in sorted(set(files) | set(existing)):
        old, new = existing.get(path), files.get(path)
        if old == new:
            continue
        chunks.extend(
            difflib.unified_diff(
                [] if old is None else old.splitlines(keepends=True),
                [] if new is None else new.splitlines(keepends=True),
                fromfile=f"{path} (on disk)" if old is not None else "/dev/null",
                tofile=f"{path} (regenerated)" if new is not None else "/dev/null",
            )
        )
    return "".join(chunks)


def write_files(files, root):
    """Write the files under root and remove files there that are no longer generated."""
    root = Path(root)
    for path in set(_existing_files(root)) - set(files):
        (root / path).unlink()
    for path, text in files.items():
        target = root / path
        target.parent.mkdir(parents=True, exist_ok=True)
        if not target.exists() or target.read_text(encoding="utf-8") != text:
            target.write_text(text, encoding="utf-8")
