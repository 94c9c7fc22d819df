"""casadi automatic differentiation of the sympy model vs the generated J = H⁻¹ and Hessian."""

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from anglestate.derive.functions import Fabs, WrapAngle
from anglestate.generated.py import triangulation as generated
from anglestate.runtime.triangulation import bearings_from_pose
from anglestate.verify import casadi_models as cm
from anglestate.verify.checks import random_configurations

SEED = 20240611
X, Y, Z = sp.symbols("x y z", real=True)


def _convert_and_evaluate(expression, point):
    """Evaluate expression at point {symbol: value} through the casadi converter."""
    symbols = list(point)
    sx = ca.SX.sym("v", len(symbols))
    converted = cm.sympy_to_casadi(expression, {s: sx[i] for i, s in enumerate(symbols)})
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
    [
        sp.exp(X),
        sp.tan(X),
        sp.Abs(X),
        Fabs(X),
        WrapAngle(X),
        X**Y,
        X ** sp.Rational(1, 3),
        sp.pi * X,
        sp.Max(X, Y),
    ],
)
def test_converter_refuses_unsupported(expression):
    sx = ca.SX.sym("v", 2)
    with pytest.raises(cm.UnsupportedExpression):
        cm.sympy_to_casadi(expression, {X: sx[0], Y: sx[1]})


def test_converter_refuses_unmapped_symbol():
    with pytest.raises(cm.UnsupportedExpression, match="z"):
        cm.sympy_to_casadi(X + Z, {X: ca.SX.sym("x")})


def test_model_heading_is_not_wrapped():
    _, _, pose = cm.sympy_pose_model()
    assert not any(expr.has(WrapAngle) for expr in pose)


def test_autodiff_checks_pass():
    rows = cm.autodiff_checks(samples=1000, seed=SEED)
    names = [row.name for row in rows]
    assert "jacobian vs casadi AD" in names and "hessian diagonal vs casadi AD" in names
    for row in rows:
        assert row.samples == 1000
        assert row.passed, row


def _casadi_on_random(n, seed):
    landmarks, poses = random_configurations(np.random.default_rng(seed), n)
    bearings = bearings_from_pose(poses, landmarks)
    return poses, bearings, landmarks.reshape(n, 6), cm.evaluate_casadi(bearings, landmarks.reshape(n, 6))


def test_casadi_pose_recovers_truth():
    poses, _, _, (pose, _, _) = _casadi_on_random(500, SEED + 1)
    assert np.abs(pose[:, :2] - poses[:, :2]).max() < 1e-9
    heading_error = np.angle(np.exp(1j * (pose[:, 2] - poses[:, 2])))
    assert np.abs(heading_error).max() < 1e-9


def test_casadi_jacobian_sum_rules():
    # Only bearing differences enter the position; ψ = atan2(·) − θ1 shifts with a common θ.
    _, _, _, (_, jacobian, hessian) = _casadi_on_random(500, SEED + 2)
    row_sums = jacobian.sum(axis=-1)
    scale = np.maximum(1.0, np.abs(jacobian).max(axis=-1))
    assert (np.abs(row_sums - [0.0, 0.0, -1.0]) / scale).max() < 1e-10
    assert np.abs(jacobian).max() > 1.0  # not trivially satisfied by a zero matrix
    assert np.abs(hessian).max() > 1.0


def test_comparison_detects_transposed_jacobian(monkeypatch):
    original = generated.triangulate_with_jacobian

    def transposed(bearings, landmarks):
        pose, jacobian, reliability = original(bearings, landmarks)
        return pose, np.swapaxes(jacobian, -1, -2), reliability

    monkeypatch.setattr(generated, "triangulate_with_jacobian", transposed)
    rows = {row.name: row for row in cm.autodiff_checks(samples=200, seed=SEED)}
    assert not rows["jacobian vs casadi AD"].passed
    assert rows["jacobian vs casadi AD"].worst > 1e3 * cm.JACOBIAN_TOLERANCE
    assert rows["hessian diagonal vs casadi AD"].passed


def test_comparison_detects_wrong_hessian(monkeypatch):
    original = generated.pose_hessian_diagonal

    def scaled_heading_row(bearings, landmarks):
        hessian, reliability = original(bearings, landmarks)
        hessian = hessian.copy()
        hessian[..., 2, :] *= 1.0 + 1e-5  # a subtle error in one row only
        return hessian, reliability

    monkeypatch.setattr(generated, "pose_hessian_diagonal", scaled_heading_row)
    rows = {row.name: row for row in cm.autodiff_checks(samples=200, seed=SEED)}
    assert not rows["hessian diagonal vs casadi AD"].passed
    assert rows["jacobian vs casadi AD"].passed


def test_non_finite_results_fail():
    assert cm.worst_relative_error([1.0, np.nan], [1.0, 2.0]) == float("inf")
    assert cm.worst_relative_error([1.0, 2.0], [1.0, 2.0]) == 0.0
