"""A spec's reference as a casadi Function, and its values on sample inputs.

``function(spec)`` calls ``spec.reference`` on casadi SX column vectors named and sized
as the spec's inputs (flat, row-major) and returns ``casadi.Function`` ``spec.name`` with
exactly the spec's input and output names, in order, each output flattened row-major;
``evaluate(spec, inputs)`` maps it over n samples in one call.
"""

import casadi as ca
import numpy as np

_FUNCTIONS = {}


def row_major(value):
    """An SX of any shape as a column, row-major (casadi reshapes column-major)."""
    value = ca.SX(value)
    return ca.reshape(value.T, value.numel(), 1)


def function(spec):
    """The casadi Function of ``spec.reference``, built once per spec name and reference;
    ValueError naming the spec when the reference's outputs are not the spec's."""
    inputs = tuple((a.name, a.size) for a in spec.inputs)
    outputs = tuple((o.argument.name, o.argument.size) for o in spec.outputs)
    key = (spec.name, spec.reference, inputs, outputs)
    if key not in _FUNCTIONS:
        symbols = [ca.SX.sym(name, size) for name, size in inputs]
        values = spec.reference(*symbols)
        names = [name for name, _ in outputs]
        if list(values) != names:
            raise ValueError(f"spec {spec.name}: its reference returns {list(values)}, its outputs are {names}")
        flat = [row_major(values[name]) for name in names]
        sizes = [int(v.numel()) for v in flat]
        if sizes != [size for _, size in outputs]:
            raise ValueError(f"spec {spec.name}: its reference's output sizes are {sizes}, its outputs' {outputs}")
        _FUNCTIONS[key] = ca.Function(spec.name, symbols, flat, [name for name, _ in inputs], names)
    return _FUNCTIONS[key]


def evaluate(spec, inputs):
    """The reference's outputs [(n, size)] on inputs [(n, size)] in the spec's input order."""
    n = len(inputs[0])
    mapped = function(spec).map(n)
    results = mapped(*[ca.DM(np.ascontiguousarray(np.asarray(a, dtype=float).reshape(n, -1).T)) for a in inputs])
    results = results if isinstance(results, (tuple, list)) else (results,)
    return [np.asarray(r).T.reshape(n, -1) for r in results]
