"""The checks every generated function gets from its spec alone (generated/py/registry.py).

* ``check_derivative``: each ``Derivative`` a spec declares agrees with a fourth-order
  central difference of the output it differentiates (wrapped outputs differenced
  modulo 2π, never through the wrap). ``anglestate verify`` has a row of each.
* ``c_rows`` / ``c_error``: the C kernel ``anglestate_<name>_kernel`` gives the NumPy
  kernel's outputs on the same inputs (tests/test_registry.py; it needs a C compiler).
* ``scalar_rows``: the scalar Python kernel (``registry.scalar_kernel``) gives the NumPy
  kernel's outputs, to the bit where both compute the same operations.

Inputs are drawn by input name (``sample_inputs``), so a new spec whose inputs reuse the
known names is checked without a line of test code.
"""

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

from ..runtime.triangulation import bearings_from_pose, wrap_angle
from .checks import CheckRow, omniwheel_inputs, random_configurations

FD_STEP = 1e-4
"""Step of the first-order differences (rad, m): the truncation error h⁴·f⁽⁵⁾/30 and the
rounding ε·|f|/h are both below 1e-11 of the derivative's scale here."""

FD_SECOND_STEP = 3e-4
"""Step of the second-order differences, where truncation h⁴·f⁽⁶⁾/90 and rounding
16ε·|f|/(3h²) balance: worst 4e-8 of the scale over 6 × 2000 triangulations (1e-3 gave
up to 1.4e-6, the truncation of ill-conditioned samples)."""

FD_TOLERANCE = {False: 1e-7, True: 1e-6}
"""Worst |declared − difference| / max(1, largest |declared| of the sample), first order
and second-order diagonal. Measured worst errors sit 25 times (second order) to three
orders (first order) below; a derivative wrong by 1e-6 of its scale, or an entry off by a
sign, fails."""

C_TOLERANCE = 1e-12
"""Worst |C − NumPy| / max(1, largest |NumPy| entry of the output in that sample): the two
backends round differently only where their sin/cos differ (a few ulps), amplified by the
conditioning of well-conditioned samples; small entries of a large matrix carry the
rounding of its large ones."""


def sample_inputs(function, rng, n):
    """n inputs of a registry function, flat (n, size) arrays in its input order, drawn by
    input name: bearings to landmarks from well-conditioned triangulation geometries
    (verify.checks.random_configurations); a pose in [−1, 1]² with any heading; landmarks
    without bearings 2 to 5 m from the origin; a displacement delta of up to 5 cm and
    0.05 rad; a noise sigma in [1e-3, 1e-2]; a landmark distance of 0.5 to 10 m, a single
    bearing in [−π, π], a sensor mount within 0.3 m of the centre at any yaw; omniwheel increments, geometry and encoder
    noise as verify.checks.omniwheel_inputs; differential-drive geometry, increments,
    twists, intervals and noise models in their physical ranges (below); anything else
    standard normal."""
    names = [a.name for a in function.inputs]
    drawn = {}
    if "bearings" in names and "landmarks" in names:
        landmarks, poses = random_configurations(rng, n)
        drawn["landmarks"] = landmarks.reshape(n, -1)
        drawn["bearings"] = bearings_from_pose(poses, landmarks)
    if "wheel_increments" in names or "geometry" in names:
        increments, geometry = omniwheel_inputs(rng, n)
        drawn["wheel_increments"], drawn["geometry"] = increments, geometry
        drawn["encoder_noise"] = np.column_stack([rng.uniform(1e-4, 1e-2, n), rng.uniform(0.0, 1e-6, n)])
    if {"drive_geometry", "drive_twist", "drive_wheel_increments", "interval"} & set(names):
        # differential drive: r 3-15 cm, track 0.2-0.6 m, increments up to 1 rad and speeds
        # up to 1.5 m/s and 3 rad/s over 5-100 ms, a quarter of them turning by < 1e-3 rad
        # (the series branch of sinc), positive noise models
        drawn["drive_geometry"] = np.column_stack([rng.uniform(0.03, 0.15, n), rng.uniform(0.2, 0.6, n)])
        increments = rng.uniform(-1.0, 1.0, (n, 2))
        straight = rng.random(n) < 0.25
        increments[straight, 1] = increments[straight, 0] + rng.uniform(-1e-3, 1e-3, straight.sum())
        drawn["drive_wheel_increments"] = increments
        twist = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-3.0, 3.0, n)])
        twist[straight, 1] = rng.uniform(-1e-2, 1e-2, straight.sum())
        drawn["drive_twist"] = twist
        drawn["interval"] = rng.uniform(0.005, 0.1, (n, 1))
        drawn["wheel_noise"] = np.column_stack([rng.uniform(1e-4, 1e-2, n), rng.uniform(0.0, 1e-6, n)])
        drawn["axis_noise"] = np.column_stack(
            [
                rng.uniform(1e-4, 1e-2, n),
                rng.uniform(0.0, 1e-8, n),
                rng.uniform(1e-4, 1e-2, n),
                rng.uniform(0.0, 1e-8, n),
            ]
        )
    inputs = []
    for argument in function.inputs:
        if argument.name in drawn:
            value = drawn[argument.name]
        elif argument.name in ("pose", "sensor_pose"):
            value = np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        elif argument.name in ("landmark", "landmarks"):
            count = argument.size // 2
            radius, angle = rng.uniform(2, 5, (n, count)), rng.uniform(-np.pi, np.pi, (n, count))
            value = np.stack([radius * np.cos(angle), radius * np.sin(angle)], -1).reshape(n, -1)
        elif argument.name == "delta":
            value = rng.uniform(-0.05, 0.05, (n, 3))
        elif argument.name == "sigma":
            value = rng.uniform(1e-3, 1e-2, (n, argument.size))
        elif argument.name == "distance":
            value = rng.uniform(0.5, 10.0, (n, argument.size))
        elif argument.name == "bearing":
            value = rng.uniform(-np.pi, np.pi, (n, argument.size))
        elif argument.name == "mount":
            value = np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        else:
            value = rng.standard_normal((n, argument.size))
        inputs.append(np.ascontiguousarray(value, dtype=float).reshape(n, argument.size))
    return inputs


def _difference(function, kernel, inputs, name, wrt, offsets, step, component):
    """{m: output ``name`` at input ``wrt`` moved by m·step along ``component``, minus the
    output at m = 0 (wrapped entries modulo 2π)} for m in offsets, each (n, size)."""
    position = [a.name for a in function.inputs].index(wrt)
    output = function.output_index(name)
    angles = list(function.outputs[output].angles)

    def at(m):
        moved = list(inputs)
        moved[position] = inputs[position].copy()
        moved[position][:, component] += m * step
        with np.errstate(all="ignore"):
            return kernel(*moved)[output].reshape(len(inputs[0]), -1)

    base = at(0)
    differences = {}
    for m in offsets:
        d = at(m) - base
        d[:, angles] = wrap_angle(d[:, angles])
        differences[m] = d
    return differences


def finite_difference(function, kernel, inputs, derivative):
    """The derivative a ``Derivative`` declares, by central differences: (n, len(of), len(wrt))."""
    size = function.input(derivative.wrt).size
    columns = []
    for k in range(size):
        if derivative.second_diagonal:
            d = _difference(function, kernel, inputs, derivative.of, derivative.wrt, (-2, -1, 1, 2), FD_SECOND_STEP, k)
            columns.append((16 * (d[1] + d[-1]) - (d[2] + d[-2])) / (12 * FD_SECOND_STEP**2))
        else:
            d = _difference(function, kernel, inputs, derivative.of, derivative.wrt, (-2, -1, 1, 2), FD_STEP, k)
            columns.append((8 * (d[1] - d[-1]) - (d[2] - d[-2])) / (12 * FD_STEP))
    return np.stack(columns, -1)


def derivative_error(functions, kernels, name, derivative, inputs):
    """Worst |declared − difference| / max(1, largest |declared| of the sample) of one
    declared derivative of function ``name`` on inputs."""
    function, source = functions[name], functions[derivative.source]
    by_name = dict(zip([a.name for a in function.inputs], inputs))
    source_inputs = [by_name[a.name] for a in source.inputs]
    with np.errstate(all="ignore"):
        declared = kernels[name](*inputs)[function.output_index(derivative.output)]
    estimate = finite_difference(source, kernels[derivative.source], source_inputs, derivative)
    declared = declared.reshape(estimate.shape)
    scale = np.maximum(1.0, np.abs(declared).reshape(len(declared), -1).max(-1))[:, None, None]
    return float(np.max(np.abs(declared - estimate) / scale))


def check_derivative(functions, kernels, name, derivative, rng, samples):
    """A CheckRow of one declared derivative against its finite difference."""
    function = functions[name]
    inputs = sample_inputs(function, rng, samples)
    worst = derivative_error(functions, kernels, name, derivative, inputs)
    order = "∂²/∂x² diagonal" if derivative.second_diagonal else "∂/∂x"
    label = f"{name}: {derivative.output} = {order} of {derivative.source}.{derivative.of} by {derivative.wrt}"
    return CheckRow(f"{label} vs central FD", samples, worst, FD_TOLERANCE[derivative.second_diagonal])


def derivative_rows(functions, kernels, rng, samples):
    """One CheckRow per declared derivative of every function."""
    return [
        check_derivative(functions, kernels, name, derivative, rng, samples)
        for name, function in functions.items()
        for derivative in function.derivatives
    ]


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


def c_rows(functions, kernels, library, rng, samples):
    """One CheckRow per function printed for C: its C kernel against its NumPy kernel."""
    rows = []
    for name, function in functions.items():
        if "c" not in function.backends or "py" not in function.backends:
            continue
        worst, same_nan = c_error(library, function, kernels[name], sample_inputs(function, rng, samples))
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


def scalar_rows(functions, kernels, scalars, rng, samples):
    """One CheckRow per function printed for the scalar backend: its scalar kernel against
    its NumPy kernel, 0 required for the bit-identical modules, SCALAR_TOLERANCE else."""
    rows = []
    for name, function in functions.items():
        if "scalar" not in function.backends or "py" not in function.backends:
            continue
        worst, exact, same_nan = scalar_error(
            function, kernels[name], scalars[name], sample_inputs(function, rng, samples)
        )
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
