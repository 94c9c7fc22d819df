"""anglestate's symbolic side: the sympy models and the code generator.

It imports sympy (with its mpmath) and jinja2, the `derive` extra. The casadi cross-checks
are in verify/.
"""

from . import cache  # noqa: F401  (first: it notes derive/ and templates/ as they are when the code is loaded)
