"""Verification of the derivations: finite differences, Monte Carlo and casadi AD checks of
the generated code (`anglestate verify`). Above the runtime; the runtime never imports it."""
