"""anglestate's symbolic side: sympy models, the code generator, casadi cross-checks.

The only package of anglestate that imports sympy, casadi and jinja2 (the `derive` extra).
"""
