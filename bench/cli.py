"""The command-line glue of `anglestate bench`, importable without NumPy or a compiler:
``add_arguments(parser)`` adds the options, ``run(args)`` runs the suite (imported then)."""

from .options import GROUPS, add_arguments

__all__ = ["GROUPS", "add_arguments", "run"]


def run(args):
    """Run the suite for parsed arguments, print the table (and write the JSON); returns 0."""
    from . import suite

    return suite.run(args)
