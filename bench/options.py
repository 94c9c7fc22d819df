"""The options of `anglestate bench`, importable without NumPy or a compiler."""

import argparse
import os
from pathlib import Path

GROUPS = ("c", "numpy", "filters", "localize", "smooth", "simulate", "plan", "generate", "ops")


def _groups(text):
    groups = tuple(g.strip() for g in text.split(",") if g.strip())
    unknown = [g for g in groups if g not in GROUPS]
    if unknown or not groups:
        raise argparse.ArgumentTypeError(f"unknown group(s) {unknown}; choose from {', '.join(GROUPS)}")
    return groups


def add_arguments(parser):
    """Add the options of `anglestate bench` to an argparse parser; returns the parser."""
    parser.add_argument("--quick", action="store_true", help="smaller sizes and fewer rounds (well under a minute)")
    parser.add_argument("--output", metavar="FILE.json", help="also write the rows as JSON")
    parser.add_argument(
        "--only",
        metavar="GROUPS",
        type=_groups,
        default=GROUPS,
        help=f"comma-separated groups to run, of {', '.join(GROUPS)} (default: all)",
    )
    return parser


class OutputError(ValueError):
    """A --output path the JSON could not be written to; the message is one line."""


def check_output_file(path):
    """Make sure ``--output FILE.json`` can be written before any timing: not a folder, its
    folder existing (created if needed) and writable, the file writable if it exists. Raises
    OutputError naming the path and what is wrong. Leaves no file behind (a folder it had to
    create stays). Returns the path."""
    target = Path(path)
    if str(path).endswith(("/", os.sep)) or target.is_dir():
        raise OutputError(f"--output {path} is a folder; give a file path such as {target / 'bench.json'}")
    parent = target.parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"--output {path}: {parent} is a file, not a folder")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"--output {path}: cannot create the folder {parent}: {error.strerror or error}") from None
    existed = target.exists()
    try:
        with open(target, "a", encoding="utf-8"):  # append: an existing file is left as it is
            pass
        if not existed:
            target.unlink()
    except OSError as error:
        raise OutputError(f"--output {path}: cannot write the file: {error.strerror or error}") from None
    return path
