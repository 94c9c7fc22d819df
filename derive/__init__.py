"""anglestate's symbolic side: the sympy models, the code generator, and what each spec
declares for verification (the independent casadi references of references/, the metrics,
the sampling domains).

It imports sympy (with its mpmath), jinja2 and casadi, the `derive` extra; metrics.py and
domains.py need numpy alone. verify/ runs the checks.
"""

from . import cache  # noqa: F401  (first: it notes derive/ and templates/ as they are when the code is loaded)
