"""anglestate's symbolic side: sympy models, the code generator, casadi cross-checks.

The only package of anglestate that imports sympy, casadi and jinja2 (the `derive` extra).
"""

from . import cache  # noqa: F401  (first: it notes derive/ and templates/ as they are when the code is loaded)
