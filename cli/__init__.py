"""The `anglestate` command line, above every other layer: generate, verify, simulate, errormap, bench."""

from .main import main

__all__ = ["main"]
