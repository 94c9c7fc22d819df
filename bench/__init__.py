"""anglestate's benchmark suite: `anglestate bench [--quick] [--output FILE.json]`.

``add_arguments(parser)`` and ``run(args) -> int`` are the command-line glue (``cli``,
light to import); ``suite`` has the groups, ``timing`` how rows are measured.
"""

from .cli import add_arguments, run

__all__ = ["add_arguments", "run"]
