"""What every spec declares for verification, run on its generated NumPy kernel.

For each spec of ``derive.derivation.modules()`` (derive/codegen.py ``Spec``), on inputs
drawn from its ``domain``:

* each output against the spec's independent ``reference`` (derive/references/),
  measured by its ``Compared`` metric and held to its tolerance;
* each declared ``Derivative`` against a fourth-order central difference of the output it
  differentiates (of this spec's kernel or of its ``source``'s), wrapped entries
  differenced modulo 2π (never through the wrap), measured by the Derivative's metric
  against the declared output and held to its tolerance.

A new spec is verified by its declarations alone. The kernels are looked up by name in the
generated registry when a check runs (``kernels`` overrides them: tests hand in broken ones).
"""

import functools

import numpy as np

from ..derive import derivation
from ..derive.references import model
from ..generated.py import registry
from .rows import CheckRow


@functools.cache
def specs():
    """{name: Spec} of every generated function, in the order of the modules (derived once)."""
    return {spec.name: spec for module in derivation.modules() for spec in module.specs}


def sample(spec, rng, n, domain=None):
    """n inputs from the spec's domain (or ``domain``): (n, size) arrays in the spec's input
    order; a ValueError naming the spec when the domain does not give each input once, n rows."""
    drawn = (domain or spec.domain)(rng, n)
    names = [a.name for a in spec.inputs]
    if sorted(drawn) != sorted(names):
        raise ValueError(f"spec {spec.name}: its domain draws {sorted(drawn)}, its inputs are {names}")
    inputs = []
    for argument in spec.inputs:
        value = np.asarray(drawn[argument.name], dtype=float)
        if value.size != n * argument.size:
            raise ValueError(
                f"spec {spec.name}: domain input {argument.name} has shape {value.shape}, not n = {n} rows"
            )
        inputs.append(np.ascontiguousarray(value).reshape(n, argument.size))
    return inputs


def _evaluate(kernel, inputs):
    with np.errstate(all="ignore"):
        outputs = kernel(*inputs)
    return outputs if isinstance(outputs, (tuple, list)) else (outputs,)


def _by_name(spec, inputs):
    return dict(zip([a.name for a in spec.inputs], inputs))


def reference_rows(spec, kernel, inputs):
    """One CheckRow per output: ``kernel`` against the spec's reference on ``inputs``."""
    expected = model.evaluate(spec, inputs)
    got = _evaluate(kernel, inputs)
    names = [o.argument.name for o in spec.outputs]
    if len(got) != len(names):
        raise ValueError(f"spec {spec.name}: the kernel returned {len(got)} outputs, the spec has {names}")
    values = dict(zip(names, zip(got, expected)))
    by_name = _by_name(spec, inputs)
    return [
        CheckRow(
            f"{spec.name}.{c.output} vs {c.versus}",
            len(inputs[0]),
            c.metric.worst(*values[c.output], by_name),
            c.tolerance,
        )
        for c in spec.compared
    ]


STENCIL = (-2, -1, 1, 2)
"""The offsets, in steps, of the fourth-order central differences."""


def _differences(spec, kernel, inputs, derivative, component):
    """(offsets (n, 4), differences (n, 4, size of ``of``)): input ``derivative.wrt`` moved
    along ``component`` by m·step for m in STENCIL, each offset as realised in floating
    point ((x + m·h) − x, exact), and output ``derivative.of`` there minus at m = 0,
    wrapped entries modulo 2π (never differenced through the wrap)."""
    position = [a.name for a in spec.inputs].index(derivative.wrt)
    index = [o.argument.name for o in spec.outputs].index(derivative.of)
    angles = list(spec.outputs[index].angles)
    n, x = len(inputs[0]), inputs[position][:, component]

    def at(moved_x):
        moved = list(inputs)
        moved[position] = inputs[position].copy()
        moved[position][:, component] = moved_x
        return np.asarray(_evaluate(kernel, moved)[index], dtype=float).reshape(n, -1)

    base = at(x)
    offsets, differences = [], []
    for m in STENCIL:
        moved_x = x + m * derivative.step
        d = at(moved_x) - base
        d[:, angles] = np.mod(d[:, angles] + np.pi, 2 * np.pi) - np.pi
        offsets.append(moved_x - x)
        differences.append(d)
    return np.stack(offsets, -1), np.stack(differences, 1)


TAYLOR_POWERS = np.arange(1, 5)
TAYLOR_FACTORIALS = np.array([1.0, 2.0, 6.0, 24.0])


def finite_difference(spec, kernel, inputs, derivative):
    """The derivative a ``Derivative`` declares, by fourth-order central differences of
    ``spec``'s kernel (the Derivative's source): (n, size of ``of``, size of ``wrt``), or
    with ``diagonal`` and order 1, (n, rows of ``of``, size of ``wrt``).

    The differences f(x + dm) − f(x) at the four realised offsets dm are fitted by
    Σj dmʲ/j!·f⁽ʲ⁾, j = 1..4 (a 4×4 solve per sample). At offsets of exactly m·h that is
    the textbook stencil (8(f₁ − f₋₁) − (f₂ − f₋₂))/12h, or (16(f₁ + f₋₁) − (f₂ + f₋₂)
    − 30f₀)/12h² for the second derivative, error O(h⁴·f⁽⁵⁾ + ε·|f|/h); the fit keeps
    that where x + m·h rounds (an unwrapped bearing of 10 rad moves by m·h only to
    ~2e-15 rad, which a second difference would divide by h²)."""
    size = next(a.size for a in spec.inputs if a.name == derivative.wrt)
    n, h = len(inputs[0]), derivative.step
    columns = []
    for k in range(size):
        offsets, differences = _differences(spec, kernel, inputs, derivative, k)
        taylor = (offsets / h)[:, :, None] ** TAYLOR_POWERS / TAYLOR_FACTORIALS  # (n, offsets, terms), ≈ mʲ/j!
        terms = np.linalg.solve(taylor, differences)  # (n, terms, size of of): hʲ·f⁽ʲ⁾
        column = terms[:, derivative.order - 1] / h**derivative.order
        if derivative.diagonal and derivative.order == 1:
            column = column.reshape(n, -1, size)[:, :, k]
        columns.append(column)
    return np.stack(columns, -1)


def derivative_row(spec, derivative, inputs, specs, kernels):
    """A CheckRow of one declared derivative of ``spec`` against its finite difference."""
    source = specs[derivative.source or spec.name]
    by_name = _by_name(spec, inputs)
    declared = _evaluate(kernels[spec.name], inputs)[[o.argument.name for o in spec.outputs].index(derivative.output)]
    estimate = finite_difference(source, kernels[source.name], [by_name[a.name] for a in source.inputs], derivative)
    worst = derivative.metric.worst(estimate, np.asarray(declared).reshape(estimate.shape), by_name)
    of = f"{derivative.of}" if derivative.source in (None, spec.name) else f"{derivative.source}.{derivative.of}"
    if derivative.order == 2:
        label = f"∂²{of}/∂{derivative.wrt}² (diagonal)"
    elif derivative.diagonal:
        label = f"∂{of}[:, k]/∂{derivative.wrt}_k"
    else:
        label = f"∂{of}/∂{derivative.wrt}"
    name = f"{spec.name}.{derivative.output} vs central FD of {label}, h = {derivative.step:g}"
    return CheckRow(name, len(inputs[0]), worst, derivative.tolerance)


def spec_rows(spec, rng, samples, specs, kernels):
    """The reference rows and the derivative rows of one spec, on one draw of its domain
    (and one of each Derivative's own domain)."""
    inputs = sample(spec, rng, samples)
    rows = reference_rows(spec, kernels[spec.name], inputs)
    for d in spec.derivatives:
        at = inputs if d.domain is None else sample(spec, rng, samples, d.domain)
        rows.append(derivative_row(spec, d, at, specs, kernels))
    return rows


class Kernels(dict):
    """{name: NumPy kernel}: the given ones, else the registry's, looked up when asked."""

    def __missing__(self, name):
        return registry.kernel(name)


def rows(rng, samples, names=None, kernels=None):
    """Every spec's rows (or those of ``names``), each spec on its own generator drawn from
    ``rng`` (so its rows do not depend on which others run); ``kernels`` ({name: kernel})
    replaces registry kernels."""
    all_specs, kernels = specs(), Kernels(kernels or {})
    found = []
    for name, spec in all_specs.items():
        seed = int(rng.integers(2**31))
        if names is None or name in names:
            found += spec_rows(spec, np.random.default_rng(seed), samples, all_specs, kernels)
    return found
