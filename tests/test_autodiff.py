"""The independent references (derive/references/) against every generated function,
each shown able to fail on a realistic defect; and the printing check (verify/sympy_casadi.py),
the sympy → casadi converter."""

import ast
import inspect
import pathlib
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from anglestate.derive import domains, metrics, references
from anglestate.derive.functions import Fabs, WrapAngle
from anglestate.derive.references import model
from anglestate.generated.py import omniwheel, pose_ekf, registry, triangulation
from anglestate.verify import checks, spec_checks
from anglestate.verify import sympy_casadi as sc

SEED = 20240611
SAMPLES = 1500
X, Y, Z = sp.symbols("x y z", real=True)
SPECS = spec_checks.specs()


def _kernel(name):
    return registry.kernel(name)


# --------------------------------------------------------------------------------------
# The independent references
# --------------------------------------------------------------------------------------


def test_every_generated_function_has_a_spec_with_a_reference():
    assert set(SPECS) == set(registry.FUNCTIONS)
    for spec in SPECS.values():
        assert spec.reference.__module__.startswith("anglestate.derive.references."), spec.name


@pytest.mark.parametrize("name", sorted(SPECS))
def test_reference_signature_is_the_kernels(name):
    """Input names and order from the kernel's signature; output names, order and flat
    sizes from what the kernel returns on one row of the spec's domain."""
    spec = SPECS[name]
    function = model.function(spec)
    kernel = _kernel(name)
    inputs = [p for p in inspect.signature(kernel).parameters if p != "out"]
    assert function.name() == name
    assert function.name_in() == inputs
    assert function.name_out() == [c.output for c in spec.compared] == [o.argument.name for o in spec.outputs]
    rows = [a[:1] for a in spec_checks.sample(spec, np.random.default_rng(SEED), 4)]
    assert [function.size1_in(i) for i in range(function.n_in())] == [a.shape[-1] for a in rows]
    outputs = kernel(*rows)
    outputs = outputs if isinstance(outputs, tuple) else (outputs,)
    sizes = [int(np.prod(np.shape(o)[1:])) for o in outputs]
    assert [function.size1_out(i) for i in range(function.n_out())] == sizes
    assert all(function.size2_out(i) == 1 for i in range(function.n_out()))


def test_references_are_written_in_casadi_not_converted():
    """The reference modules import casadi, numpy and each other only: no sympy, nothing
    else of derive/ (checked on their sources, and in a fresh interpreter)."""
    folder = pathlib.Path(references.__file__).parent
    for path in sorted(folder.glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                assert {a.name for a in node.names} <= {"casadi", "numpy"}, (path.name, ast.dump(node))
            elif isinstance(node, ast.ImportFrom):
                assert node.level == 1 or node.module in ("casadi", "numpy"), (path.name, node.module)
    code = (
        "import sys, casadi as ca; from anglestate.derive.references import triangulation as t;"
        " b, lm, s = ca.SX.sym('b', 3), ca.SX.sym('lm', 6), ca.SX.sym('s', 3);"
        " f = ca.Function('f', [b, lm, s], [t.pose_bias(b, lm, s)['bias']]);"
        " f([0.1, 2.0, 4.0], [0, 1, -1, 0, 1, 0], [1e-3] * 3);"
        " print('sympy' in sys.modules, sorted(m for m in sys.modules if m.startswith('anglestate.derive.')"
        " and not m.startswith('anglestate.derive.references') and m != 'anglestate.derive.cache'))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["False", "[]"]


def test_independent_references_pass():
    rows = spec_checks.rows(np.random.default_rng(SEED), SAMPLES)
    assert len(rows) == sum(len(s.compared) + len(s.derivatives) for s in SPECS.values())
    for row in rows:
        assert row.samples == SAMPLES, row
        assert row.passed, row
        assert row.worst > 0 or any(name in row.name for name in EXACT), row  # really compared


EXACT = (
    "bearing_to_landmark.bearing",
    # exact operations on both sides: max and |·|, a sum halved, P_kk + R
    "largest_entry.scale",
    "covariance_symmetry.",
    ".innovation_variance vs P_kk + R",
    # the form's coefficients, and g, ∇g of given coefficients, are the same few products either way
    "circle_form.circle",
    "circle_clearance.value_squared",
    "circle_clearance.spread",
    # A C is the same nine sums of three products on both sides; 1 − T|ω| one product and a difference
    "transformed_cross.cross_next",
    "speed_law_displacement.factor",
)
"""Rows whose worst error is 0 because the reference's operations are the kernel's exact ones."""


def test_line_intersection_recovers_the_true_pose_where_total_is_pseudo_singular():
    """The reference is exact in line with two landmarks and for every heading (the π of
    the line intersection resolved), independently of the generated code."""
    rng = np.random.default_rng(SEED)
    spec = SPECS["triangulate"]
    for landmarks, poses in (
        domains.random_configurations(rng, 2000),
        checks.collinear_configurations(rng, 2000),
    ):
        bearings = domains.bearings_from_pose(poses, landmarks)
        pose, reliability = model.evaluate(spec, [bearings, landmarks.reshape(-1, 6)])
        assert metrics.POSE.worst(pose, poses, {}) < 1e-11
    # In line with two landmarks one circle is a line: |D| = ∞ (ToTal's cot) and 1/|D| = 0,
    # which the reference's circumcentres give as 0 or as 0/0 (no domain draws those lines).
    generated = triangulation.triangulate(bearings, landmarks.reshape(-1, 6))[1]
    finite = np.isfinite(reliability[:, 0])
    assert finite.mean() > 0.9 and reliability[finite].max() < 1e-12 and generated.max() < 1e-12


def test_reference_jacobian_sum_rules():
    # Only bearing differences enter the position; ψ shifts with a common θ.
    spec = SPECS["triangulate_with_jacobian"]
    _, jacobian, _ = model.evaluate(spec, spec_checks.sample(spec, np.random.default_rng(SEED), 500))
    jacobian = jacobian.reshape(-1, 3, 3)
    scale = np.maximum(1.0, np.abs(jacobian).max(axis=-1))
    assert (np.abs(jacobian.sum(axis=-1) - [0.0, 0.0, -1.0]) / scale).max() < 1e-10
    assert np.abs(jacobian).max() > 1.0


def _replace(outputs, index, value):
    outputs = list(outputs)
    outputs[index] = value
    return tuple(outputs)


def _transposed_jacobian(out, inputs):
    return _replace(out, 1, np.swapaxes(out[1], -1, -2))


def _hessian_row_off(out, inputs):
    hessian = out[0].copy()
    hessian[..., 2, :] *= 1 + 1e-5
    return _replace(out, 0, hessian)


def _covariance_with_sigma_not_squared(out, inputs):
    bearings, landmarks, sigma = inputs
    _, jacobian, _ = triangulation.triangulate_with_jacobian(bearings, landmarks)
    return _replace(out, 0, np.einsum("nik,nk,njk->nij", jacobian, sigma, jacobian))


def _bias_without_half(out, inputs):
    return _replace(out, 0, 2 * out[0])


def _reliability_off(out, inputs):
    return _replace(out, len(out) - 1, out[-1] * (1 + 1e-6))


def _heading_off_by_pi(out, inputs):  # the π of the line intersection unresolved
    pose = out[0].copy()
    pose[:, 2] += np.pi
    return _replace(out, 0, pose)


def _f_without_distance_derivative(out, inputs):  # d(θ) treated as a constant
    state = out[1].copy()
    state[:, ~np.eye(3, dtype=bool)] = 0.0
    return _replace(out, 1, state)


def _compose_rotated_the_wrong_way(out, inputs):
    pose, delta = inputs
    wrong = pose_ekf.pose_compose(pose, delta * [1.0, -1.0, 1.0])[0]
    return _replace(out, 0, wrong)


def _compose_state_jacobian_missing_heading_term(out, inputs):
    state = out[1].copy()
    state[:, 0, 2] = 0.0
    return _replace(out, 1, state)


def _bearing_jacobian_sign(out, inputs):
    return _replace(out, 1, out[1] * [1.0, 1.0, -1.0])


def _omniwheel_ros2_sign(out, inputs):  # the other convention's Δ
    increments, geometry, noise = inputs
    return omniwheel.omniwheel_displacement(-increments, geometry, noise)


def _omniwheel_jacobian_off(out, inputs):
    return _replace(out, 1, out[1] * (1 + 1e-9))


def _omniwheel_covariance_without_floor(out, inputs):
    increments, geometry, noise = inputs
    return _replace(out, 2, omniwheel.omniwheel_displacement(increments, geometry, noise * [1.0, 0.0])[2])


def _wheels_relabelled(out, inputs):  # wheel 1 taken at γ + 120°
    twist, geometry = inputs
    return omniwheel.omniwheel_wheel_rates(twist, geometry + [0.0, 0.0, 2 * np.pi / 3])


def _twist_wrong_radius(out, inputs):  # r² instead of r
    rates, geometry = inputs
    return (out[0] * geometry[:, :1],)


BROKEN = [
    ("triangulate_with_jacobian", "jacobian", _transposed_jacobian),
    ("pose_hessian_diagonal", "hessian_diagonal", _hessian_row_off),
    ("pose_covariance", "covariance", _covariance_with_sigma_not_squared),
    ("pose_bias", "bias", _bias_without_half),
    ("triangulate", "reliability", _reliability_off),
    ("triangulate", "pose", _heading_off_by_pi),
    ("triangulate_font_llagunes", "pose", _heading_off_by_pi),
    ("angular_state_predict", "state_jacobian", _f_without_distance_derivative),
    ("pose_compose", "pose_next", _compose_rotated_the_wrong_way),
    ("pose_compose", "state_jacobian", _compose_state_jacobian_missing_heading_term),
    ("bearing_to_landmark", "jacobian", _bearing_jacobian_sign),
    ("omniwheel_displacement", "delta", _omniwheel_ros2_sign),
    ("omniwheel_displacement", "jacobian", _omniwheel_jacobian_off),
    ("omniwheel_displacement", "covariance", _omniwheel_covariance_without_floor),
    ("omniwheel_wheel_rates", "wheel_rates", _wheels_relabelled),
    ("omniwheel_twist", "twist", _twist_wrong_radius),
]


@pytest.mark.parametrize("name, output, sabotage", BROKEN, ids=[f"{n}.{o}:{s.__name__}" for n, o, s in BROKEN])
def test_a_broken_kernel_fails_its_reference_row(name, output, sabotage):
    kernel = _kernel(name)

    def broken(*inputs):
        return sabotage(kernel(*inputs), inputs)

    rows = {r.name: r for r in spec_checks.rows(np.random.default_rng(SEED), 400, [name], {name: broken})}
    (versus,) = [c.versus for c in SPECS[name].compared if c.output == output]
    row = rows[f"{name}.{output} vs {versus}"]
    assert not row.passed, row
    assert row.worst > 10 * row.tolerance, row


def test_a_kernel_with_the_wrong_outputs_is_refused():
    spec = SPECS["triangulate"]
    inputs = spec_checks.sample(spec, np.random.default_rng(SEED), 3)
    with pytest.raises(ValueError, match="triangulate: the kernel returned 1 outputs"):
        spec_checks.reference_rows(spec, lambda b, lm: triangulation.triangulate(b, lm)[:1], inputs)


def test_non_finite_results_fail():
    reference = np.ones((2, 3))
    landmarks = np.tile([0.0, 1.0, -1.0, 0.0, 1.0, 0.0], (2, 1))
    for metric in (metrics.POSE, metrics.ANGLE, metrics.SCALED, metrics.RELATIVE, metrics.RELIABILITY):
        assert metric.worst(reference, reference, {"landmarks": landmarks}) == 0.0
        bad = reference.copy()
        bad[1, 1] = np.nan
        assert metric.worst(bad, reference, {"landmarks": landmarks}) == float("inf")


def test_angles_compare_modulo_two_pi():
    assert metrics.ANGLE.worst([[np.pi - 1e-3]], [[-np.pi + 1e-3]], {}) == pytest.approx(2e-3)
    assert metrics.POSE.worst([[1.0, 2.0, 3.0 + 2 * np.pi]], [[1.0, 2.0, 3.0]], {}) < 1e-15


# --------------------------------------------------------------------------------------
# The printing check: sympy models converted to casadi
# --------------------------------------------------------------------------------------


def _convert_and_evaluate(expression, point):
    """Evaluate expression at point {symbol: value} through the casadi converter."""
    symbols = list(point)
    sx = ca.SX.sym("v", len(symbols))
    converted = sc.sympy_to_casadi(expression, {s: sx[i] for i, s in enumerate(symbols)})
    function = ca.Function("f", [sx], [converted])
    return float(function([point[s] for s in symbols]))


@pytest.mark.parametrize(
    "expression",
    [
        X + 2 * Y - sp.Rational(3, 7) * Z,
        X * Y * Z + sp.Float(0.25) * X,
        X**3 / Y**2 - 1 / Z,
        sp.sqrt(X**2 + Y**2) + (X**2 + Z**2) ** sp.Rational(-3, 2),
        sp.sin(X - Y) * sp.cos(2 * Z) + sp.atan2(Y - Z, X),
        sp.atan2(-Y, -X) - sp.sin(X) ** 2 / (1 + sp.cos(Y) ** 2),
    ],
)
def test_converter_matches_sympy(expression):
    rng = np.random.default_rng(SEED)
    for _ in range(5):
        point = dict(zip((X, Y, Z), rng.uniform(0.3, 2.0, 3) * rng.choice([-1, 1], 3)))
        expected = float(expression.evalf(30, subs=point))
        assert _convert_and_evaluate(expression, point) == pytest.approx(expected, rel=1e-13, abs=1e-14)


@pytest.mark.parametrize(
    "expression",
    [sp.exp(X), sp.tan(X), sp.Abs(X), Fabs(X), WrapAngle(X), X**Y, X ** sp.Rational(1, 3), sp.pi * X, sp.Max(X, Y)],
)
def test_converter_refuses_unsupported(expression):
    sx = ca.SX.sym("v", 2)
    with pytest.raises(sc.UnsupportedExpression):
        sc.sympy_to_casadi(expression, {X: sx[0], Y: sx[1]})


def test_converter_refuses_unmapped_symbol():
    with pytest.raises(sc.UnsupportedExpression, match="z"):
        sc.sympy_to_casadi(X + Z, {X: ca.SX.sym("x")})


def test_printing_model_heading_is_not_wrapped():
    _, _, pose = sc.sympy_pose_model()
    assert not any(expr.has(WrapAngle) for expr in pose)


def test_printing_rows_pass_and_say_what_they_are():
    rows = sc.autodiff_checks(samples=1000, seed=SEED) + sc.process_model_autodiff_checks(1000, SEED)
    for row in rows:
        assert row.samples == 1000
        assert row.passed, row
        assert row.name.startswith("printing:") or "converted sympy" in row.name, row.name


def test_printing_check_detects_transposed_jacobian(monkeypatch):
    original = triangulation.triangulate_with_jacobian

    def transposed(bearings, landmarks):
        pose, jacobian, reliability = original(bearings, landmarks)
        return pose, np.swapaxes(jacobian, -1, -2), reliability

    monkeypatch.setattr(triangulation, "triangulate_with_jacobian", transposed)
    rows = sc.autodiff_checks(samples=200, seed=SEED)
    assert not rows[1].passed and rows[1].worst > 1e3 * sc.JACOBIAN_TOLERANCE
    assert rows[2].passed


def test_printing_check_detects_a_heading_off_by_a_microradian(monkeypatch):
    original = triangulation.triangulate_with_jacobian

    def shifted(bearings, landmarks):
        pose, jacobian, reliability = original(bearings, landmarks)
        return pose + [0.0, 0.0, 1e-6], jacobian, reliability

    monkeypatch.setattr(triangulation, "triangulate_with_jacobian", shifted)
    assert not sc.autodiff_checks(samples=200, seed=SEED)[0].passed


def test_printing_check_detects_wrong_hessian(monkeypatch):
    original = triangulation.pose_hessian_diagonal

    def scaled_heading_row(bearings, landmarks):
        hessian, reliability = original(bearings, landmarks)
        hessian = hessian.copy()
        hessian[..., 2, :] *= 1.0 + 1e-7
        return hessian, reliability

    monkeypatch.setattr(triangulation, "pose_hessian_diagonal", scaled_heading_row)
    rows = sc.autodiff_checks(samples=200, seed=SEED)
    assert not rows[2].passed
    assert rows[1].passed


def test_worst_relative_error_of_non_finite_is_inf():
    assert sc.worst_relative_error([1.0, np.nan], [1.0, 2.0]) == float("inf")
    assert sc.worst_relative_error([1.0, 2.0], [1.0, 2.0]) == 0.0
