"""The public Python triangulation API: shapes, broadcasting, NaN flags, clear errors."""

import subprocess
import sys

import numpy as np
import pytest

import anglestate.runtime as rt
from anglestate.runtime.validation import nonnegative_array, real_scalar
from anglestate.verify import checks

LANDMARKS = checks.PIERLOT_LANDMARKS


def _bearings(pose, landmarks=LANDMARKS):
    return rt.bearings_from_pose(pose, landmarks)


def test_runtime_does_not_import_the_symbolic_stack():
    code = (
        "import sys, anglestate.runtime, anglestate.cli, anglestate.verify.checks; "
        "bad = [m for m in ('sympy', 'casadi', 'jinja2') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_shapes_and_batch_broadcasting():
    rng = np.random.default_rng(0)
    lms, poses = checks.random_configurations(rng, 24)
    bearings = _bearings(poses, lms)
    assert rt.triangulate(bearings[0], lms[0]).shape == (3,)
    assert rt.triangulate(bearings.reshape(4, 6, 3), lms.reshape(4, 6, 3, 2)).shape == (4, 6, 3)
    pose, jac = rt.triangulate_with_jacobian(bearings.reshape(2, 12, 3), lms.reshape(2, 12, 3, 2))
    assert pose.shape == (2, 12, 3) and jac.shape == (2, 12, 3, 3)
    assert rt.pose_covariance(bearings, lms, 0.01).shape == (24, 3, 3)
    assert rt.pose_bias(bearings, lms, [0.01, 0.02, 0.03]).shape == (24, 3)
    assert rt.reliability(bearings, lms).shape == (24,)
    # one layout for a batch of bearings
    single = _bearings(poses[:5], lms[0])
    np.testing.assert_allclose(rt.triangulate(single, lms[0])[:, :2], poses[:5, :2], atol=1e-9)


def test_batch_larger_than_a_chunk_matches_row_by_row(monkeypatch):
    rng = np.random.default_rng(1)
    lms, poses = checks.random_configurations(rng, 50)
    bearings = _bearings(poses, lms)
    monkeypatch.setattr("anglestate.runtime.triangulation.CHUNK", 7)
    batched = rt.triangulate(bearings, lms)
    for n in range(50):
        np.testing.assert_array_equal(batched[n], rt.triangulate(bearings[n], lms[n]))


def test_empty_batch():
    assert rt.triangulate(np.zeros((0, 3)), LANDMARKS).shape == (0, 3)
    pose, jac = rt.triangulate_with_jacobian(np.zeros((0, 3)), LANDMARKS)
    assert pose.shape == (0, 3) and jac.shape == (0, 3, 3)


def test_int_and_float32_inputs_are_computed_in_double():
    pose = np.array([0.1, -0.2, 0.3])
    bearings = _bearings(pose)
    out32 = rt.triangulate(bearings.astype(np.float32), LANDMARKS.astype(np.float32))
    assert out32.dtype == np.float64
    assert np.abs(out32 - pose).max() < 1e-5
    assert np.isfinite(rt.triangulate(np.array([0, 2, 4]), LANDMARKS.round() + [[0, 0], [0, 0], [1, 0]])).all()


def test_heading_wrapped_to_half_open_interval():
    for psi in (np.pi, -np.pi, np.pi - 1e-12, 3 * np.pi):
        pose = np.array([0.2, 0.1, psi])
        out = rt.triangulate(_bearings(pose) + 4 * np.pi, LANDMARKS)
        assert -np.pi < out[2] <= np.pi
        assert abs(rt.wrap_angle(out[2] - psi)) < 1e-12
    assert rt.wrap_angle(-np.pi) == np.pi and rt.wrap_angle(np.pi) == np.pi


def test_singular_and_non_finite_rows_are_nan_not_exceptions():
    # landmarks exactly on the unit circle (Pierlot's 0.866 is only close to it)
    lms = np.array([[0.0, 1.0], [-np.sqrt(0.75), -0.5], [np.sqrt(0.75), -0.5]])
    on_circle = np.array([np.cos(0.3), np.sin(0.3), 0.2])
    good = np.array([0.3, -0.2, 1.0])
    bearings = np.stack(
        [_bearings(good, lms), _bearings(on_circle, lms), [np.nan, 0.1, 0.2], [np.inf, 0.1, 0.2], _bearings(good, lms)]
    )
    pose = rt.triangulate(bearings, lms)
    assert np.isnan(pose[1:4]).all()
    np.testing.assert_allclose(pose[[0, 4]], [good, good], atol=1e-12)
    pose, jac = rt.triangulate_with_jacobian(bearings, lms)
    assert np.isnan(jac[1:4]).all() and np.isfinite(jac[[0, 4]]).all()
    assert np.isnan(rt.pose_covariance(bearings, lms, 0.01)[1:4]).all()
    assert np.isnan(rt.pose_bias(bearings, lms, 0.01)[1:4]).all()
    rel = rt.reliability(bearings, lms)
    assert np.isnan(rel[2:4]).all() and rel[1] > 1e9 and rel[0] < 10


@pytest.mark.parametrize("size", [1e-3, 1.0, 1e6])
def test_epsilon_sets_the_singular_threshold(size):
    """Singular where |D| <= epsilon·ℓ²: epsilon is relative, the same at any layout size."""
    near = np.array([1.05 * np.cos(0.3), 1.05 * np.sin(0.3), 0.0])  # 5 % outside the circle
    landmarks = size * LANDMARKS
    bearings = _bearings(np.array([size, size, 1.0]) * near, landmarks)
    relative = 1.0 / (rt.reliability(bearings, landmarks) * rt.layout_scale(landmarks))
    assert np.isfinite(rt.triangulate(bearings, landmarks, epsilon=0.5 * relative)).all()
    assert np.isnan(rt.triangulate(bearings, landmarks, epsilon=2.0 * relative)).all()
    batch = np.stack([landmarks, landmarks])  # per-row landmarks take the same threshold
    assert np.isfinite(rt.triangulate(bearings, batch, epsilon=0.5 * relative)).all()
    assert np.isnan(rt.triangulate(bearings, batch, epsilon=2.0 * relative)).all()


def test_layout_scale_is_the_largest_squared_gap():
    landmarks = np.array([[0.0, 0.0], [3.0, 4.0], [1.0, 0.0]])
    assert rt.layout_scale(landmarks) == 25.0
    assert rt.layout_scale(landmarks.reshape(6)) == 25.0
    assert rt.layout_scale(np.stack([landmarks, 2 * landmarks])).tolist() == [25.0, 100.0]


@pytest.mark.parametrize("pair", [(0, 1), (1, 2), (0, 2)])
def test_coincident_landmarks_are_singular(pair):
    lms = LANDMARKS.copy()
    lms[pair[1]] = lms[pair[0]] + [1e-12, 0.0]
    bearings = _bearings(np.array([0.1, 0.2, 0.3]), lms)
    assert np.isnan(rt.triangulate(bearings, lms)).all()
    assert np.isinf(rt.reliability(bearings, lms))
    lms[pair[1]] = lms[pair[0]] + [1e-6, 0.0]  # close, but distinct: not flagged by the layout test
    assert np.isfinite(rt.reliability(_bearings(np.array([0.1, 0.2, 0.3]), lms), lms))


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: rt.triangulate(np.zeros((5, 2)), LANDMARKS), r"bearings must have shape \(\.\.\., 3\), got \(5, 2\)"),
        (lambda: rt.triangulate(np.zeros(3), np.zeros((2, 2))), r"landmarks must have shape \(\.\.\., 3, 2\)"),
        (
            lambda: rt.triangulate(np.zeros(3), [[0, np.nan], [1, 0], [0, 1]]),
            r"landmarks must be finite, got nan at index \(0, 1\)",
        ),
        (
            lambda: rt.triangulate(np.array(["a", "b", "c"]), LANDMARKS),
            r"bearings must hold real numbers, got dtype <U1",
        ),
        (lambda: rt.triangulate(np.zeros(3, dtype=complex), LANDMARKS), r"bearings must hold real numbers"),
        (
            lambda: rt.triangulate(np.array([None, 1, 2], dtype=object), LANDMARKS),
            r"bearings must hold real numbers, got dtype object",
        ),
        (lambda: rt.triangulate([[0, 1], [2]], LANDMARKS), r"bearings is not an array of numbers"),
        (
            lambda: rt.triangulate(np.zeros(3), LANDMARKS, epsilon=0.0),
            r"epsilon must be a positive finite number, got 0.0",
        ),
        (lambda: rt.triangulate(np.zeros(3), LANDMARKS, epsilon="x"), r"epsilon must be a positive number, got 'x'"),
        (lambda: rt.pose_covariance(np.zeros(3), LANDMARKS, -0.1), r"sigma must be non-negative, got -0.1"),
        (
            lambda: rt.pose_covariance(np.zeros(3), LANDMARKS, [0.1, 0.2]),
            r"sigma must be a scalar or have shape \(\.\.\., 3\)",
        ),
        (lambda: rt.pose_bias(np.zeros(3), LANDMARKS, np.inf), r"sigma must be finite, got inf"),
        (lambda: rt.triangulate(np.zeros((4, 3)), np.zeros((3, 3, 2))), r"shape|broadcast"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_bearings_consistent_only_modulo_pi_are_flagged_not_triangulated():
    """The circle construction fixes bearing differences modulo π only: a bearing turned
    by π gives the same circles, hence a finite pose that reproduces no input. It is NaN."""
    rng = np.random.default_rng(5)
    lms, poses = checks.random_configurations(rng, 300)
    bearings = _bearings(poses, lms)
    np.testing.assert_allclose(rt.triangulate(bearings, lms)[:, :2], poses[:, :2], atol=1e-9)
    for k in range(3):
        flipped = bearings.copy()
        flipped[:, k] += np.pi
        assert np.isnan(rt.triangulate(flipped, lms)).all(), k
        assert np.isinf(rt.reliability(flipped, lms)).all(), k
    # two flipped bearings: pair (1, 3) agrees, the others do not
    both = bearings + [np.pi, 0.0, np.pi]
    assert np.isnan(rt.triangulate(both, lms)).all()
    # all three flipped is a consistent set: the same position, the heading turned by π
    turned = rt.triangulate(bearings + np.pi, lms)
    np.testing.assert_allclose(turned[:, :2], poses[:, :2], atol=1e-9)
    np.testing.assert_allclose(rt.wrap_angle(turned[:, 2] - poses[:, 2] - np.pi), 0.0, atol=1e-9)


def test_a_standard_deviation_may_be_zero_and_a_scalar_is_every_entry():
    """nonnegative_array (runtime/validation.py): zero is non-negative (a noise-free input),
    a scalar fills (size,), integers become float64."""
    assert np.array_equal(nonnegative_array("sigma", 0, 3), [0.0, 0.0, 0.0])
    scalar = nonnegative_array("sigma", 2, 3)
    assert scalar.dtype == np.float64 and scalar.tolist() == [2.0, 2.0, 2.0]
    rows = nonnegative_array("sigma", [[0.0, 0.1, 0.0], [1, 0, 2]], 3)
    assert rows.dtype == np.float64 and rows.tolist() == [[0.0, 0.1, 0.0], [1.0, 0.0, 2.0]]
    bearings = _bearings(np.array([0.3, -0.2, 0.1]))
    assert np.isfinite(rt.pose_covariance(bearings, LANDMARKS, [0.0, 0.0, 0.01])).all()


@pytest.mark.parametrize(
    "value, message",
    [
        (None, r"^sigma must be a scalar or have shape \(\.\.\., 3\), got None$"),
        ([[0, 1], [2]], r"^sigma is not an array of numbers: "),
        (["a", "b", "c"], r"^sigma must hold real numbers, got dtype <U1$"),
        ([0.1, 0.2], r"^sigma must be a scalar or have shape \(\.\.\., 3\), got \(2,\)$"),
        ([0.1, np.nan, 0.1], r"^sigma must be finite, got nan at index \(1,\)$"),
        ([[0.5, 0.0, -1.0], [-2.0, 1.0, 1.0]], r"^sigma must be non-negative, got -1\.0$"),  # the first negative
    ],
)
def test_a_bad_standard_deviation_is_named_with_what_is_wrong(value, message):
    with pytest.raises(ValueError, match=message):
        nonnegative_array("sigma", value, 3)


def test_a_real_scalar_is_a_number_or_a_0_d_real_array_and_anything_else_is_named():
    """real_scalar (runtime/validation.py): ints, floats, NumPy real scalars and 0-d real
    arrays as a float; a bool or complex 0-d array refused like True (float() takes both),
    as is what float() refuses; the message names the argument and the value."""
    for value, number in ((np.array(2.5), 2.5), (np.array(3), 3.0), (np.float32(1.5), 1.5), (7, 7.0)):
        assert real_scalar("x", value) == number and type(real_scalar("x", value)) is float
    for value, shown in (
        (np.array(True), r"array\(True\)"),
        (np.array(1 + 2j), r"array\(1\.\+2\.j\)"),
        (True, "True"),
        ("1e-9", "'1e-9'"),
        ([1, 2], r"\[1, 2\]"),  # float() refuses it
    ):
        with pytest.raises(ValueError, match=rf"^x must be a real number, got {shown}$"):
            real_scalar("x", value)
