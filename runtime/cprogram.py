"""A filter program called the same way in either printing (derive/translate/).

``python_program(module, state_class)`` and ``c_program(module)`` return objects with one
function per entry point of the program (init, predict, update, ...), each taking the same
arguments and returning the same results: the Python printing's functions themselves, or
the generated ctypes binding of the C printing (generated/py/<program>_ctypes.py) on the
library runtime/cbuild.py builds; and ``new_state()``, ``copy_state(state)``, ``backend``.
"""

import importlib
import types

from . import cbuild


def python_program(module, state_class):
    """The Python printing of a program: its module's entry points and its state class."""
    program = types.SimpleNamespace(**vars(module))
    program.new_state = state_class
    program.copy_state = state_class.copy
    program.backend = "python"
    return program


def c_program(module, lib=None):
    """The C printing of a program, through its ctypes binding (CBuildError without a compiler)."""
    binding = importlib.import_module(f"{module.__name__}_ctypes")
    program = binding.bind(cbuild.library() if lib is None else lib)
    program.backend = "c"
    return program
