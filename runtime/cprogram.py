"""A filter program called the same way in either printing (derive/program.py).

``python_program(module, state_class)`` and ``c_program(module)`` return objects with one
function per entry point of the generated module's ``EXPORTS`` (init, predict, update, ...),
each taking the same arguments and returning the same results: the Python functions
themselves, or a ctypes call of ``<PREFIX>_<name>`` in the library runtime/cbuild.py builds
(the state an opaque buffer of ``<PREFIX>_size()`` bytes: its layout lives in the generated
header alone), plus ``new_state()`` and ``copy_state(state)``.
"""

import ctypes
import types

from . import cbuild

_REAL, _INT = ctypes.c_double, ctypes.c_int


def python_program(module, state_class):
    """The Python printing of a program: its module's entry points and its state class."""
    program = types.SimpleNamespace(**{name: getattr(module, name) for name in module.EXPORTS})
    program.new_state = state_class
    program.copy_state = state_class.copy
    program.backend = "python"
    return program


def _input(kind, size):
    """A converter from a Python argument to the ctypes argument of one parameter."""
    if kind in ("state", "int"):
        return None  # passed as it is (a ctypes buffer; a Python int is a C int)
    if kind == "real":
        return _REAL
    if size is None:  # an array of any length: a fresh one per call
        return lambda values: (_REAL * len(values))(*values)
    buffer = ((_REAL if kind in ("reals", "optional") else _INT) * size)()

    def fill(values):
        buffer[:] = values
        return buffer

    if kind == "optional":
        return lambda values: None if values is None else fill(values)
    return fill


def _output(kind, size):
    """(ctypes object, argument passed, reader) of one out-parameter."""
    if kind in ("int", "real"):
        cell = (_INT if kind == "int" else _REAL)()
        return ctypes.byref(cell), lambda: cell.value
    buffer = ((_REAL if kind == "reals" else _INT) * size)()
    return buffer, lambda: tuple(buffer)


def _entry(function, parameters, results):
    """A Python callable with the entry point's arguments and results."""
    returns_value = bool(results) and results[0][1] in ("int", "real")
    function.restype = ({"int": _INT, "real": _REAL}[results[0][1]]) if returns_value else None
    outputs = [_output(kind, size) for _, kind, size in results[1 if returns_value else 0 :]]
    arguments = [argument for argument, _ in outputs]
    readers = [reader for _, reader in outputs]
    converters = [_input(kind, size) for _, kind, size in parameters]

    def call(*values):
        converted = [value if c is None else c(value) for c, value in zip(converters, values)]
        result = function(*converted, *arguments)
        if not readers:
            return result
        read = [reader() for reader in readers]
        return (result, *read) if returns_value else (read[0] if len(read) == 1 else tuple(read))

    return call


def c_program(module, lib=None):
    """The C printing of a program, called through ctypes (CBuildError without a compiler)."""
    lib = cbuild.library() if lib is None else lib
    size_of = lib[f"{module.PREFIX}_size"]
    size_of.restype, size_of.argtypes = ctypes.c_size_t, []
    size = size_of()
    words = (size + 7) // 8  # 8-byte words: the buffer aligned as the struct's reals

    def new_state():
        return (ctypes.c_double * words)()

    def copy_state(state):
        copied = new_state()
        ctypes.memmove(copied, state, size)
        return copied

    program = types.SimpleNamespace(
        **{
            name: _entry(lib[f"{module.PREFIX}_{name}"], parameters, results)
            for name, (parameters, results) in module.EXPORTS.items()
        }
    )
    program.new_state, program.copy_state, program.backend = new_state, copy_state, "c"
    return program
