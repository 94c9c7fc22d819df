"""The generated backends against each other, on each spec's domain (tests/test_registry.py).

* ``c_rows`` / ``c_error``: the C kernel ``anglestate_<name>_kernel`` gives the NumPy
  kernel's outputs on the same inputs (it needs a C compiler).
* ``scalar_rows``: the scalar Python kernel (``registry.scalar_kernel``) gives the NumPy
  kernel's outputs, to the bit where both compute the same operations.

Inputs are drawn from each spec's domain (verify/spec_checks.py ``sample``), so a new spec
is checked without a line of test code. Each function is the registry's (generated/py/
registry.py), its spec the one of the same name.
"""

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

from ..runtime.triangulation import wrap_angle
from .rows import CheckRow
from .spec_checks import sample

C_TOLERANCE = 1e-12
"""Worst |C − NumPy| / max(1, largest |NumPy| entry of the output in that sample): the two
backends round differently only where their sin/cos differ (a few ulps), amplified by the
conditioning of well-conditioned samples; small entries of a large matrix carry the
rounding of its large ones."""


# ---- C against NumPy ---------------------------------------------------------------

C_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")


def c_compiler():
    """Path of gcc or cc, or None."""
    return shutil.which("gcc") or shutil.which("cc")


def build_c_library(c_folder, output, compiler=None):
    """The generated C of ``c_folder`` compiled (by ``compiler``, else gcc or cc) into the
    shared library ``output`` and loaded; RuntimeError with the compiler's message when it
    fails or there is none."""
    compiler = compiler or c_compiler()
    if compiler is None:
        raise RuntimeError("no C compiler (gcc or cc) on PATH")
    sources = sorted(str(p) for p in Path(c_folder).glob("*.c"))
    command = [compiler, *C_FLAGS, f"-I{c_folder}", *sources, "-o", str(output), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{result.stderr}")
    return ctypes.CDLL(str(output))


def c_outputs(library, function, inputs):
    """The C kernel's outputs for each row of inputs: a list of (n, size) arrays."""
    c_function = getattr(library, f"anglestate_{function.name}_kernel")
    c_function.restype = None
    pointer = ctypes.POINTER(ctypes.c_double)
    n = len(inputs[0])
    outputs = [np.empty((n, a.size)) for a in function.outputs]
    for row in range(n):
        arguments = [np.ascontiguousarray(x[row]) for x in inputs]
        c_function(*[a.ctypes.data_as(pointer) for a in arguments], *[o[row].ctypes.data_as(pointer) for o in outputs])
    return outputs


def compare_outputs(function, kernel, got, inputs):
    """How another backend's outputs ``got`` ((n, size) arrays) compare with the NumPy
    kernel's on the same inputs: (worst |got − NumPy| over every entry, angles modulo 2π,
    relative to max(1, the output's largest |entry| in that sample); every entry
    bit-identical, NaN places included; the same NaN places)."""
    with np.errstate(all="ignore"):
        expected = [e.reshape(len(inputs[0]), -1) for e in kernel(*inputs)]
    worst, exact, same_nan = 0.0, True, True
    for argument, value, want in zip(function.outputs, got, expected):
        same_nan &= bool(np.array_equal(np.isnan(value), np.isnan(want)))
        exact &= bool(np.array_equal(value, want, equal_nan=True))
        difference = value - want
        difference[:, list(argument.angles)] = wrap_angle(difference[:, list(argument.angles)])
        with np.errstate(invalid="ignore"):
            scale = np.maximum(1.0, np.nanmax(np.abs(want), axis=-1, initial=0.0))[:, None]
            error = np.abs(difference) / scale
        worst = max(worst, float(np.nanmax(error, initial=0.0)))
    return worst, exact and same_nan, same_nan


def c_error(library, function, kernel, inputs):
    """(worst error, same NaN places) of the C kernel against the NumPy kernel
    (compare_outputs)."""
    worst, _, same_nan = compare_outputs(function, kernel, c_outputs(library, function, inputs), inputs)
    return worst, same_nan


def c_rows(functions, specs, kernels, library, rng, samples):
    """One CheckRow per function printed for C: its C kernel against its NumPy kernel, on
    its spec's domain (``specs``: {name: Spec})."""
    rows = []
    for name, function in functions.items():
        if "c" not in function.backends or "py" not in function.backends:
            continue
        worst, same_nan = c_error(library, function, kernels[name], sample(specs[name], rng, samples))
        row = CheckRow(f"{name}: C kernel vs NumPy kernel", samples, worst if same_nan else np.inf, C_TOLERANCE)
        rows.append(row)
    return rows


SCALAR_TOLERANCE = C_TOLERANCE
"""Worst |scalar − NumPy| / max(1, the output's largest |entry| in that sample), for
modules whose NumPy sines and cosines are not the C's (the triangulation's half-angle
_sin_cos_tangent, libm's atan2): a few ulps of sin and cos, amplified by the conditioning
as for C against NumPy (measured worst 1.3e-14 over 500 samples). Where
NumPy computes with _sin_cos (and _atan2 for exact_atan2 modules), the scalar kernel's
operations are NumPy's on floats: bit-identical, checked as such."""

BIT_IDENTICAL_MODULES = ("angular_state", "pose_ekf", "omniwheel", "differential_drive", "mount")
"""The modules whose scalar kernels reproduce the NumPy kernels to the bit (every sin and
cos from _sin_cos, atan2 in the filters' state from _atan2; the triangulation's NumPy
module takes its sines from np.tan of the half angle, so it agrees within SCALAR_TOLERANCE)."""


def scalar_outputs(scalar, function, inputs):
    """The scalar kernel's outputs for each row of inputs: a list of (n, size) arrays."""
    n = len(inputs[0])
    outputs = [np.empty((n, a.size)) for a in function.outputs]
    rows = [x.tolist() for x in inputs]
    for row in range(n):
        results = scalar(*[r[row] for r in rows])
        for out, value in zip(outputs, results):
            out[row] = value
    return outputs


def scalar_error(function, kernel, scalar, inputs):
    """(worst error, bit-identical, same NaN places) of the scalar kernel against the NumPy
    kernel (compare_outputs)."""
    return compare_outputs(function, kernel, scalar_outputs(scalar, function, inputs), inputs)


def scalar_rows(functions, specs, kernels, scalars, rng, samples):
    """One CheckRow per function printed for the scalar backend: its scalar kernel against
    its NumPy kernel on its spec's domain, 0 required for the bit-identical modules,
    SCALAR_TOLERANCE else."""
    rows = []
    for name, function in functions.items():
        if "scalar" not in function.backends or "py" not in function.backends:
            continue
        worst, exact, same_nan = scalar_error(function, kernels[name], scalars[name], sample(specs[name], rng, samples))
        if function.module in BIT_IDENTICAL_MODULES:
            rows.append(
                CheckRow(f"{name}: scalar kernel vs NumPy kernel (bits)", samples, 0.0 if exact else np.inf, 0.0)
            )
        else:
            row = CheckRow(
                f"{name}: scalar kernel vs NumPy kernel", samples, worst if same_nan else np.inf, SCALAR_TOLERANCE
            )
            rows.append(row)
    return rows
