"""Process models: angular-state prediction, pose-EKF motion and bearing, omniwheel odometry.

Every Jacobian is checked against central differences of the generated function and
against casadi AD of an independent reference (derive/references/), as its spec declares
(verify/spec_checks.py); here those checks run seeded on ≥ 1000 samples, and each is shown
able to fail on a plausible mistake. The sympy → casadi printing check
(verify/sympy_casadi.py) is run as well.
"""

import mpmath
import numpy as np
import pytest
import sympy as sp

from anglestate.derive import domains
from anglestate.derive import omniwheel as omniwheel_model
from anglestate.generated.py import angular_state as generated_angular_state
from anglestate.generated.py import omniwheel as generated_omniwheel
from anglestate.generated.py import pose_ekf as generated_pose_ekf
from anglestate.runtime.triangulation import bearings_from_pose, wrap_angle
from anglestate.verify import checks, rows, spec_checks
from anglestate.verify import sympy_casadi as cm

SEED = 20240917
SAMPLES = 1500
UNIT_ROUNDOFF = 2.0**-53
PROCESS_MODELS = ["angular_state_predict", "bearing_prediction", "pose_compose", "bearing_to_landmark"]
PROCESS_MODELS += ["omniwheel_displacement", "omniwheel_twist", "omniwheel_wheel_rates"]

NEW_CHECKS = [
    checks.check_omniwheel_covariance,  # Σ_Δ = J diag(k|Δφ| + floor) Jᵀ
    checks.check_omniwheel_kinematics_inverse,  # twist ∘ wheel rates = identity
    checks.check_omniwheel_integration,  # Δ vs quadrature; half steps compose
]
F_FD = "angular_state_predict.state_jacobian vs central FD of ∂bearings_next/∂bearings, h = 5e-05"
G_FD = "angular_state_predict.noise_jacobian vs central FD of ∂bearings_next/∂delta, h = 0.0003"
COMPOSE_STATE_FD = "pose_compose.state_jacobian vs central FD of ∂pose_next/∂pose, h = 0.001"
COMPOSE_NOISE_FD = "pose_compose.noise_jacobian vs central FD of ∂pose_next/∂delta, h = 0.001"
BEARING_FD = "bearing_to_landmark.jacobian vs central FD of ∂bearing/∂pose, h = 0.0005"
OMNIWHEEL_FD = "omniwheel_displacement.jacobian vs central FD of ∂delta/∂wheel_increments, h = 0.003"


def _rows(result):
    return result if isinstance(result, list) else [result]


def _by_name(rows):
    return {row.name: row for row in rows}


def _spec_rows(name, samples=1000):
    """{row name: row} of the spec's own rows: its reference rows and its FD rows."""
    return _by_name(spec_checks.rows(np.random.default_rng(SEED), samples, [name]))


def _model_row(name, output, samples=1000):
    """The verify row of the generated ``name``'s ``output`` against its independent reference."""
    (versus,) = [c.versus for c in spec_checks.specs()[name].compared if c.output == output]
    return _spec_rows(name, samples)[f"{name}.{output} vs {versus}"]


@pytest.mark.parametrize("check", NEW_CHECKS, ids=lambda c: c.__name__)
def test_check_passes(check):
    for row in _rows(check(np.random.default_rng(SEED), SAMPLES)):
        assert row.samples >= 1000, row
        assert row.passed, row


def test_spec_and_autodiff_rows_pass():
    found = cm.process_model_autodiff_checks(samples=SAMPLES, seed=SEED)
    found += spec_checks.rows(np.random.default_rng(SEED), SAMPLES, PROCESS_MODELS)
    names = {row.name for row in found}
    assert {
        "F (∂d/∂p·H⁻¹) vs AD of the converted sympy θ'",
        "angular_state_predict.state_jacobian vs AD of those bearings",
        "angular_state_predict.noise_jacobian vs AD of those bearings",
        "pose_compose.state_jacobian vs AD of the SE(2) product",
        "bearing_to_landmark.jacobian vs AD of the atan2 definition",
        "omniwheel_displacement.jacobian vs AD of that integral",
        F_FD,
        G_FD,
        COMPOSE_STATE_FD,
        COMPOSE_NOISE_FD,
        BEARING_FD,
        OMNIWHEEL_FD,
    } <= names
    for row in found:
        assert row.samples >= 1000, row
        assert row.passed, row


def test_verify_lists_the_process_model_rows():
    found = checks.run_all(samples=200, seed=SEED, monte_carlo=20_000, configurations=2)
    names = [row.name for row in found]
    for expected in (
        F_FD,
        "angular_state_predict.state_jacobian vs AD of those bearings",
        OMNIWHEEL_FD,
        "omniwheel_displacement.jacobian vs AD of that integral",
        BEARING_FD,
        "omniwheel Δ(Δφ/2) ⊕ Δ(Δφ/2) = Δ(Δφ)",
    ):
        assert expected in names
    assert len(set(names)) == len(names)
    assert all(row.passed for row in found), rows.format_table(found)


# ---------------------------------------------------------------- angular-state prediction


def _angular_inputs(n, seed, sigma=0.05):
    rng = np.random.default_rng(seed)
    landmarks, poses = domains.random_configurations(rng, n)
    return landmarks, poses, bearings_from_pose(poses, landmarks), rng.normal(0.0, sigma, (n, 3))


def test_state_jacobian_is_not_diagonal():
    # Off-diagonal F comes only through d(θ): ∂θi'/∂di·∂di/∂θk, with ∂θi'/∂di ∝ |Δ|.
    landmarks, _, bearings, delta = _angular_inputs(2000, SEED)
    _, state_jacobian, _, _ = generated_angular_state.angular_state_predict(bearings, landmarks.reshape(-1, 6), delta)
    off_diagonal = np.abs(state_jacobian * (1 - np.eye(3))).max(axis=(-1, -2))
    assert np.median(off_diagonal) > 1e-2  # measured ≈ 0.06 at σ_Δ = 0.05
    assert (off_diagonal > 1e-6).mean() > 0.99


def test_zero_displacement_gives_identity_and_the_continuous_model():
    # Δ = 0: θ' = θ, F = I (∂θ'/∂d = 0) and G rows = (sinθ/d, −cosθ/d, −1), the
    # continuous model dθ/dt = (u sinθ − v cosθ)/d − ω of mathematics.md, d the true distance.
    landmarks, poses, bearings, _ = _angular_inputs(1000, SEED + 1)
    predicted, state_jacobian, noise_jacobian, _ = generated_angular_state.angular_state_predict(
        bearings, landmarks.reshape(-1, 6), np.zeros((1000, 3))
    )
    assert np.abs(wrap_angle(predicted - bearings)).max() < 1e-13
    assert np.abs(state_jacobian - np.eye(3)).max() < 1e-12
    distance = np.linalg.norm(landmarks - poses[:, None, :2], axis=-1)
    expected = np.stack([np.sin(bearings) / distance, -np.cos(bearings) / distance, -np.ones_like(bearings)], axis=-1)
    assert np.abs(noise_jacobian - expected).max() < 1e-12


def test_diagonal_only_state_jacobian_fails(monkeypatch):
    real = generated_angular_state.angular_state_predict

    def diagonal_only(*args):
        predicted, state_jacobian, noise_jacobian, reliability = real(*args)
        return predicted, state_jacobian * np.eye(3), noise_jacobian, reliability

    monkeypatch.setattr(generated_angular_state, "angular_state_predict", diagonal_only)
    own = _spec_rows("angular_state_predict")
    ad = _by_name(cm.process_model_autodiff_checks(1000, SEED))
    model = own["angular_state_predict.state_jacobian vs AD of those bearings"]
    for row in (own[F_FD], ad["F (∂d/∂p·H⁻¹) vs AD of the converted sympy θ'"], model):
        assert not row.passed and row.worst > 1e3 * row.tolerance, row
    assert own[G_FD].passed
    assert own["angular_state_predict.noise_jacobian vs AD of those bearings"].passed


def test_noise_jacobian_with_a_swapped_column_fails(monkeypatch):
    real = generated_angular_state.angular_state_predict

    def swapped(*args):
        predicted, state_jacobian, noise_jacobian, reliability = real(*args)
        return predicted, state_jacobian, noise_jacobian[..., [1, 0, 2]], reliability

    monkeypatch.setattr(generated_angular_state, "angular_state_predict", swapped)
    assert not _spec_rows("angular_state_predict", 300)[G_FD].passed
    assert not _model_row("angular_state_predict", "noise_jacobian", 300).passed
    assert not _by_name(cm.process_model_autodiff_checks(300, SEED))[
        "printing: angular-state G vs AD of the converted sympy θ'"
    ].passed


def test_casadi_model_differentiates_through_the_triangulation():
    # The AD model has no distance symbol: d is a function of θ, so ∂θ'/∂θ is not diagonal.
    bearings, landmarks, delta, predicted = cm.sympy_angular_state_model()
    assert all(e.free_symbols <= set(bearings) | set(landmarks) | set(delta) for e in predicted)
    assert predicted[0].has(bearings[1]) and predicted[0].has(bearings[2])


# ---------------------------------------------------------------- pose EKF


def test_transposed_compose_jacobian_fails(monkeypatch):
    real = generated_pose_ekf.pose_compose

    def transposed(*args):
        pose, state_jacobian, noise_jacobian = real(*args)
        return pose, np.swapaxes(state_jacobian, -1, -2), noise_jacobian

    monkeypatch.setattr(generated_pose_ekf, "pose_compose", transposed)
    own = _spec_rows("pose_compose", 300)
    assert not own[COMPOSE_STATE_FD].passed
    assert own[COMPOSE_NOISE_FD].passed
    assert not _model_row("pose_compose", "state_jacobian", 300).passed
    assert _model_row("pose_compose", "noise_jacobian", 300).passed


def test_bearing_jacobian_sign_error_fails(monkeypatch):
    real = generated_pose_ekf.bearing_to_landmark

    def wrong_sign(*args):
        value, jacobian = real(*args)
        return value, jacobian * np.array([1.0, -1.0, 1.0])

    monkeypatch.setattr(generated_pose_ekf, "bearing_to_landmark", wrong_sign)
    assert not _spec_rows("bearing_to_landmark", 300)[BEARING_FD].passed
    assert not _model_row("bearing_to_landmark", "jacobian", 300).passed


# ---------------------------------------------------------------- omniwheel


def _omniwheel(n, seed):
    rng = np.random.default_rng(seed)
    increments, geometry = domains.omniwheel_inputs(rng, n)
    return increments, geometry, np.tile([1e-4, 1e-8], (n, 1))


def test_omniwheel_inputs_cover_the_sinc_branches():
    increments, geometry, noise = _omniwheel(2000, SEED)
    delta, _, _ = generated_omniwheel.omniwheel_displacement(increments, geometry, noise)
    c = delta[:, 2]
    kind = np.arange(2000) % len(domains.OMNIWHEEL_ROTATION_CLASSES)
    assert np.all(c[kind == 0] == 0.0)  # exactly no rotation
    assert (np.hypot(delta[kind == 0, 0], delta[kind == 0, 1]) > 0).all()  # but translating
    tiny = np.abs(c[kind == 1])
    assert tiny.min() > 0 and tiny.max() < 1e-8
    for x in (np.abs(c), np.abs(c) / 2):  # sinc(c) and sinc(c/2)
        assert (x[kind >= 2] < 0.1).sum() > 100 and (x[kind >= 2] >= 0.1).sum() > 100
    at_switch = np.abs(c[kind == 3])
    near = np.abs(at_switch - 0.1) < 1e-6
    assert (at_switch[near] < 0.1).any() and (at_switch[near] >= 0.1).any()
    assert (c > 0).any() and (c < 0).any()


def test_omniwheel_matrices_are_inverse():
    gamma, big_r = sp.symbols("gamma R", real=True)
    m = sp.lambdify((gamma, big_r), omniwheel_model.inverse_kinematics_matrix(gamma, big_r), "numpy")
    m_inv = sp.lambdify((gamma, big_r), omniwheel_model.forward_kinematics_matrix(gamma, big_r), "numpy")
    rng = np.random.default_rng(SEED)
    worst = 0.0
    for g, r in zip(rng.uniform(-np.pi, np.pi, 1000), rng.uniform(0.05, 1.0, 1000)):
        a, b = np.array(m(g, r), dtype=float), np.array(m_inv(g, r), dtype=float)
        worst = max(worst, np.abs(a @ b - np.eye(3)).max(), np.abs(b @ a - np.eye(3)).max())
        # and the same convention as the numpy matrix the checks build independently
        assert np.abs(a - domains.omniwheel_matrix(np.array([0.05, r, g]))).max() < 1e-15
    assert worst < 1e-14


def _reference_sinc(x):
    """sin(x)/x and (x cos x − sin x)/x² in mpmath, with 40 digits more than the
    cancellation of x cos x − sin x ≈ −x³/3 against x costs (2·|log10 x| digits)."""
    if x == 0:
        return 1.0, 0.0
    with mpmath.workdps(40 + int(2 * max(0.0, -np.log10(abs(x))))):
        v = mpmath.mpf(float(x))
        return float(mpmath.sin(v) / v), float((v * mpmath.cos(v) - mpmath.sin(v)) / v**2)


def test_sinc_helpers_match_mpmath():
    """_sinc to 1e-15 relative for |x| ≤ 2; _sinc_derivative to 1e-14 relative below the
    series switch (4-term series: truncation 30x⁸/11! ≤ 7.5e-15 at 0.1) and to its
    rounding bound 15ε/x² + 4ε above it: x·cos x − sin x ≈ −x³/3 cancels, and libm's
    cos, sin (< 1 ulp) and the product leave ≈ 5ε·x of error in the numerator. At
    x = 0.1⁺ that bound is 1.7e-13 and the measured error is ≈ 4.5e-14: the quotient side
    just above the switch is *not* good to 1e-14 (more series terms and a higher switch
    would be)."""
    rng = np.random.default_rng(SEED)
    below = np.concatenate([10.0 ** rng.uniform(-300, -1.0001, 400), np.nextafter(0.1, 0.0) - np.arange(100) * 1e-17])
    above = np.concatenate([rng.uniform(0.1, 2.0, 400), 0.1 + np.arange(100) * 1e-17])
    for points in (below, above):
        points *= rng.choice([-1.0, 1.0], points.size)
    x = np.concatenate([[0.0, -0.0], below, above])
    reference = np.array([_reference_sinc(v) for v in x])
    sinc, derivative = generated_omniwheel._sinc(x), generated_omniwheel._sinc_derivative(x)
    assert sinc[0] == 1.0 and derivative[0] == 0.0 and sinc[1] == 1.0
    assert np.all(np.abs(sinc - reference[:, 0]) <= 1e-15 * np.abs(reference[:, 0]))
    nonzero = x != 0
    relative = np.abs(derivative[nonzero] - reference[nonzero, 1]) / np.abs(reference[nonzero, 1])
    series = np.abs(x[nonzero]) < 0.1
    assert relative[series].max() <= 1e-14
    bound = 15 * UNIT_ROUNDOFF / x[nonzero][~series] ** 2 + 4 * UNIT_ROUNDOFF
    assert np.all(relative[~series] <= bound)
    assert relative[~series].max() > 1e-15  # the quotient side was actually reached


def test_fd_and_ad_detect_a_wrong_sinc_derivative(monkeypatch):
    real = generated_omniwheel._sinc_derivative

    def short_series(x):  # drops the x⁵ and x⁷ terms: 1.2e-8 relative at 0.1, series side only
        x = np.asarray(x, dtype=float)
        return np.where(np.abs(x) < 0.1, x * (-1.0 / 3.0 + x * x / 30.0), real(x))

    def series_everywhere(x):  # wrong on the quotient side only
        x = np.asarray(x, dtype=float)
        x2 = x * x
        return x * (-1.0 / 3.0 + x2 * (1.0 / 30.0 + x2 * (-1.0 / 840.0 + x2 / 45360.0)))

    for wrong in (short_series, series_everywhere, np.zeros_like):
        monkeypatch.setattr(generated_omniwheel, "_sinc_derivative", wrong)
        own = _spec_rows("omniwheel_displacement")
        fd, ad = own[OMNIWHEEL_FD], own["omniwheel_displacement.jacobian vs AD of that integral"]
        printing = _by_name(cm.process_model_autodiff_checks(1000, SEED))[
            "printing: omniwheel ∂Δ/∂Δφ vs AD of the converted sympy Δ"
        ]
        assert not fd.passed and not ad.passed and not printing.passed, (wrong, fd, ad, printing)


def test_twist_convention_counter_clockwise():
    # Equal positive wheel rates turn the robot counter-clockwise in place (mathematics.md).
    geometry = np.array([0.05, 0.2, 0.3])
    (twist,) = generated_omniwheel.omniwheel_twist(np.array([1.0, 1.0, 1.0]), geometry)
    assert abs(twist[0]) < 1e-15 and abs(twist[1]) < 1e-15
    assert twist[2] == pytest.approx(0.05 / 0.2)


def test_ros_sign_convention_negates_the_rotation():
    """ROS 2's omni_wheel_drive_controller counts wheel rates with the opposite sign, so
    switching conventions negates every increment. Tested: Δψ(−Δφ) = −Δψ(Δφ) bitwise
    (twist_2 is a sum of sign-symmetric products), the twist is negated, and the
    displacement becomes the *inverse* motion, Δ(Δφ) ⊕ Δ(−Δφ) = 0, which is not −Δ(Δφ)
    once Δψ ≠ 0 (its translation is −R(−Δψ)·(Δx, Δy)): negate increments, not Δ."""
    increments, geometry, noise = _omniwheel(1500, SEED + 3)
    forward, _, _ = generated_omniwheel.omniwheel_displacement(increments, geometry, noise)
    backward, _, _ = generated_omniwheel.omniwheel_displacement(-increments, geometry, noise)
    assert np.array_equal(backward[:, 2], -forward[:, 2])
    (twist,) = generated_omniwheel.omniwheel_twist(increments, geometry)
    (negated,) = generated_omniwheel.omniwheel_twist(-increments, geometry)
    assert np.array_equal(negated, -twist)
    round_trip, _, _ = generated_pose_ekf.pose_compose(forward, backward)
    scale = np.abs(twist[:, :2]).max(-1) + np.abs(twist[:, 2])
    assert (np.abs(round_trip).max(-1) / scale).max() < 1e-14
    c = forward[:, 2:]
    rotated = np.column_stack(
        [
            np.cos(c[:, 0]) * forward[:, 0] + np.sin(c[:, 0]) * forward[:, 1],
            -np.sin(c[:, 0]) * forward[:, 0] + np.cos(c[:, 0]) * forward[:, 1],
        ]
    )
    assert (np.abs(backward[:, :2] + rotated).max(-1) / scale).max() < 1e-14
    turning = np.abs(c[:, 0]) > 0.1
    assert (np.abs(backward[turning, :2] + forward[turning, :2]).max(-1) > 1e-4).all()


def test_covariance_check_detects_a_missing_floor(monkeypatch):
    real = generated_omniwheel.omniwheel_displacement

    def no_floor(increments, geometry, noise):
        return real(increments, geometry, noise * np.array([1.0, 0.0]))

    monkeypatch.setattr(generated_omniwheel, "omniwheel_displacement", no_floor)
    assert not checks.check_omniwheel_covariance(np.random.default_rng(SEED), 300).passed


def test_integration_check_detects_a_straight_line_displacement(monkeypatch):
    # Δ = (a, b, c) (no arc) is right to first order only: the quadrature must see it.
    real = generated_omniwheel.omniwheel_displacement

    def straight(increments, geometry, noise):
        delta, jacobian, covariance = real(increments, geometry, noise)
        (twist,) = generated_omniwheel.omniwheel_twist(increments, geometry)
        return twist, jacobian, covariance

    monkeypatch.setattr(generated_omniwheel, "omniwheel_displacement", straight)
    found = checks.check_omniwheel_integration(np.random.default_rng(SEED), 300)
    assert not any(row.passed for row in found)


@pytest.mark.parametrize("x", [0.0, 1e-9, -1e-9, 0.05, np.nextafter(0.1, 0.0), 0.1, -0.1, 0.3, 1.0, -2.5])
def test_converter_sinc_value_and_derivative(x):
    # The converted Sinc and its AD derivative against mpmath, exact at 0 and next to it.
    import casadi as ca

    from anglestate.derive.functions import Sinc

    symbol = sp.Symbol("x", real=True)
    sx = ca.SX.sym("x")
    value = cm.sympy_to_casadi(Sinc(2 * symbol) / 2, {symbol: sx})
    function = ca.Function("f", [sx], [value, ca.jacobian(value, sx)])
    got_value, got_derivative = (float(v) for v in function(x / 2))
    expected_value, expected_derivative = _reference_sinc(x)
    assert got_value == pytest.approx(expected_value / 2, rel=1e-15, abs=0.0)
    # d/dy [sinc(2y)/2] = sinc'(2y); AD of the quotient keeps ≈ 3ε/x² relative above 0.1
    tolerance = 1e-15 if abs(x) < 0.1 else 6 * UNIT_ROUNDOFF / x**2 + 4 * UNIT_ROUNDOFF
    assert got_derivative == pytest.approx(expected_derivative, rel=tolerance, abs=1e-300)


def test_prediction_without_displacement_has_f_exactly_identity():
    """F = I to the bit when Delta = 0, whatever the rounding of sin and cos (F and G are
    differentiated from the turned form, derive/angular_state.py), and G's rows are
    (sin/d, -cos/d, -1): a huge covariance then passes through F P F^T untouched."""
    rng = np.random.default_rng(5)
    landmarks = np.array([0.0, 4.0, -3.5, -2.0, 3.5, -2.0])
    for _ in range(200):
        pose = np.array([*rng.uniform(-1.5, 1.5, 2), rng.uniform(-np.pi, np.pi)])
        bearings = bearings_from_pose(pose, landmarks.reshape(3, 2))
        _, state_jacobian, noise_jacobian, _ = generated_angular_state.angular_state_predict(
            bearings, landmarks, np.zeros(3)
        )
        assert np.array_equal(state_jacobian.reshape(3, 3), np.eye(3))
        distances = np.hypot(landmarks[0::2] - pose[0], landmarks[1::2] - pose[1])
        expected = np.stack([np.sin(bearings) / distances, -np.cos(bearings) / distances, -np.ones(3)], -1)
        assert np.abs(noise_jacobian.reshape(3, 3) - expected).max() <= 1e-12


# ---- every process-model row fails a realistic defect (besides the ones above) ----


def test_geometry_row_detects_a_heading_change_of_the_wrong_sign(monkeypatch):
    real = generated_angular_state.angular_state_predict

    def wrong_sign(bearings, landmarks, delta):
        return real(bearings, landmarks, delta * np.array([1.0, 1.0, -1.0]))

    monkeypatch.setattr(generated_angular_state, "angular_state_predict", wrong_sign)
    assert not _model_row("angular_state_predict", "bearings_next", 300).passed
    assert not _by_name(cm.process_model_autodiff_checks(300, SEED))[
        "printing: angular-state θ' vs the converted sympy model"
    ].passed


def test_transposed_noise_jacobian_fails(monkeypatch):
    real = generated_pose_ekf.pose_compose

    def transposed(*args):
        pose, state_jacobian, noise_jacobian = real(*args)
        return pose, state_jacobian, np.swapaxes(noise_jacobian, -1, -2)

    monkeypatch.setattr(generated_pose_ekf, "pose_compose", transposed)
    own = _spec_rows("pose_compose", 300)
    assert not own[COMPOSE_NOISE_FD].passed
    assert own[COMPOSE_STATE_FD].passed
    assert not _model_row("pose_compose", "noise_jacobian", 300).passed


def test_kinematics_round_trip_detects_wheels_out_of_order(monkeypatch):
    real = generated_omniwheel.omniwheel_twist

    def reordered(rates, geometry):  # wheels 2 and 3 exchanged
        return real(rates[..., [0, 2, 1]], geometry)

    monkeypatch.setattr(generated_omniwheel, "omniwheel_twist", reordered)
    assert not checks.check_omniwheel_kinematics_inverse(np.random.default_rng(SEED), 300).passed
    assert not _model_row("omniwheel_twist", "twist", 300).passed
