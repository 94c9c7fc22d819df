"""The options of `anglestate bench`, importable without NumPy or a compiler."""

import argparse

GROUPS = ("c", "numpy", "filters", "generate", "ops")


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
