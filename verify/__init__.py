"""Verification of the generated code (`anglestate verify`): each spec against its
independent reference and its declared derivatives (spec_checks.py), the identities and
Monte Carlo (checks.py), the printing checks (sympy_casadi.py), the backends against each
other (registry_checks.py). Above the runtime; the runtime never imports it."""
