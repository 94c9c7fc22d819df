"""The program translator: the filters written once (derive/programs/), printed as C99 and as Python.

A program (derive/programs/, its vocabulary in derive/programs/language.py) is restricted,
annotated Python: structs of fixed-size fields, functions on scalars and fixed-size
arrays, calls to the generated kernels (the specs of derive/derivation.py), ``if``,
``for i in range(...)``, ``while``, ``return``. ``load`` reads one with ``ast`` and checks
its types; ``render`` prints every program through the templates (c_printer.py and
python_printer.py print each function). Both printings keep every expression's tree, so
the two backends perform the same operations in the same order; with the C built at
-ffp-contract=off and double, a step gives the same bits in both
(tests/test_filter_backends.py).

What each construct becomes:

    x = y (arrays)          C: a copy into x's storage     Python: a rebinding (arrays are
                                                            values; see language.py)
    a, b = f(...)           C: a = f(..., b) (the first result returned when it is a
                            scalar, the others written through out-parameters)
    a, b = kernel(...)      C: anglestate_<kernel>_body(..., a, b) (static inline,
                            generated/c/anglestate_<module>_inline.h)
                            Python: the scalar backend's kernel
    x / y                   C: x / y                       Python: _div(x, y) (IEEE: inf, NaN)
    s.f, s.f[i]             C: s->f, s->f[i]               Python: s.f, s.f[i]
    a[i : i + n]            C: &a[i] (a view)              Python: a[i:i + n] (a copy)

An exported function is ``<PREFIX>_<name>`` in C; it returns ERR_ARGUMENT for a NULL
pointer argument (its array outputs NaN, scalar outputs 0), and skips NULL
out-parameters. Static functions are prefixed by their module's short name.

The parts: model.py (the statuses, constants, types and the Program), reader.py (``load``:
parse and check), checker.py (the types of every expression), printer.py (what both
printings share), c_printer.py, python_printer.py, render.py (the templates' context and
filters, ``render``).
"""

from .model import PROGRAMS, PROGRAMS_DIR, STATUSES, ProgramError
from .reader import load
from .render import FILTERS, render

__all__ = ["FILTERS", "PROGRAMS", "PROGRAMS_DIR", "STATUSES", "ProgramError", "load", "render"]
