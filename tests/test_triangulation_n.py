"""Triangulation of n >= 3 bearings (issue #12, part 2): missing bearings, per-bearing
sigma, the sensor mount; the maximum-likelihood pose checked against an independent
optimizer of the same likelihood, its covariance against Monte Carlo, its Jacobian against
finite differences (docs/triangulation-n.md)."""

import math

import numpy as np
import pytest

import anglestate.runtime as rt
from anglestate.generated.py import triangulation as generated
from anglestate.runtime import triangulation as tri
from anglestate.verify import checks

MOUNT = (0.2, 0.05, 0.1)


def _layout(rng, n, scale=5.0):
    """n landmarks spread around a square room: at least 1 m apart."""
    while True:
        points = rng.uniform(-scale, scale, (n, 2))
        gaps = np.linalg.norm(points[:, None] - points[None], axis=-1) + np.eye(n) * 1e9
        if gaps.min() >= 1.0:
            return points


def _poses(rng, landmarks, count, clearance=1.0):
    """count poses inside the layout's box, at least ``clearance`` from every landmark."""
    found = []
    while len(found) < count:
        position = rng.uniform(-3.5, 3.5, 2)
        if np.linalg.norm(landmarks - position, axis=-1).min() >= clearance:
            found.append([*position, rng.uniform(-np.pi, np.pi)])
    return np.array(found)


def _wrapped(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ---- an independent optimizer of the same likelihood (nothing from runtime.triangulation)


def _model(pose, landmarks):
    return np.arctan2(landmarks[:, 1] - pose[1], landmarks[:, 0] - pose[0]) - pose[2]


def _whitened(pose, bearings, landmarks, sigma):
    keep = np.isfinite(bearings)
    return _wrapped(bearings[keep] - _model(pose, landmarks[keep])) / sigma[keep]


def _whitened_jacobian(pose, bearings, landmarks, sigma):
    """∂/∂pose of _whitened, by hand: ∂atan2(dy, dx)/∂(x, y) = (dy, −dx)/d², ∂/∂ψ = −1."""
    keep = np.isfinite(bearings)
    dx, dy = landmarks[keep, 0] - pose[0], landmarks[keep, 1] - pose[1]
    d2 = dx * dx + dy * dy
    return -np.column_stack([dy / d2, -dx / d2, -np.ones(dx.size)]) / sigma[keep, None]


def _reference_fit(bearings, landmarks, sigma, start):
    """argmin Σ (wrap(θi − hi)/σi)² from start: scipy's least_squares (Levenberg–Marquardt)
    when importable, then Gauss–Newton steps by np.linalg.lstsq on the Jacobian written
    above until they stop moving (scipy's xtol stop can leave 1e-8 m on the table)."""
    sigma = np.broadcast_to(np.asarray(sigma, dtype=float), bearings.shape)
    pose = np.array(start, dtype=float)
    try:
        from scipy.optimize import least_squares
    except ImportError:  # pragma: no cover - scipy is in the test environment here
        least_squares = None
    if least_squares is not None:
        arguments = (bearings, landmarks, sigma)
        pose = least_squares(_whitened, pose, jac=_whitened_jacobian, args=arguments, method="lm", xtol=1e-15).x
    for _ in range(100):
        step = np.linalg.lstsq(
            -_whitened_jacobian(pose, bearings, landmarks, sigma),
            _whitened(pose, bearings, landmarks, sigma),
            rcond=None,
        )[0]
        pose = pose + step
        if np.abs(step).max() < 1e-14:
            break
    return np.array([pose[0], pose[1], _wrapped(pose[2])])


# ---- three bearings: unchanged -------------------------------------------------------


def test_three_bearings_are_the_generated_kernels_bit_for_bit():
    rng = np.random.default_rng(20)
    landmarks, poses = checks.random_configurations(rng, 400)
    bearings = rt.bearings_from_pose(poses, landmarks) + rng.normal(0, 1e-3, (400, 3))
    flat = landmarks.reshape(-1, 6)
    expected_pose, expected_reliability = generated.triangulate(bearings, flat)
    pose = rt.triangulate(bearings, landmarks)
    assert np.isfinite(pose).all()
    assert np.array_equal(pose, expected_pose)
    expected = generated.triangulate_with_jacobian(bearings, flat)
    pose, jacobian = rt.triangulate_with_jacobian(bearings, landmarks)
    assert np.array_equal(pose, expected[0]) and np.array_equal(jacobian, expected[1])
    sigma = rng.uniform(1e-4, 1e-3, 3)
    covariance = rt.pose_covariance(bearings, landmarks, sigma)
    assert np.array_equal(covariance, generated.pose_covariance(bearings, flat, np.broadcast_to(sigma, (400, 3)))[0])
    # sigma does not change a three-bearing pose or Jacobian; the zero mount changes nothing
    for keywords in (dict(sigma=sigma), dict(mount=(0, 0, 0)), dict(mount=[0.0, -0.0, 0.0], sigma=1e-3)):
        assert np.array_equal(rt.triangulate(bearings, landmarks, **keywords), pose), keywords
        with_jacobian = rt.triangulate_with_jacobian(bearings, landmarks, **keywords)
        assert np.array_equal(with_jacobian[0], pose) and np.array_equal(with_jacobian[1], jacobian), keywords
    assert np.array_equal(rt.pose_covariance(bearings, landmarks, sigma, mount=(0, 0, 0)), covariance)
    assert np.array_equal(rt.reliability(bearings, landmarks), expected_reliability)
    assert np.array_equal(
        rt.bearings_from_pose(poses, landmarks, mount=(0, 0, 0)), rt.bearings_from_pose(poses, landmarks)
    )


def test_zero_mount_is_no_mount_for_n_bearings():
    rng = np.random.default_rng(21)
    landmarks = _layout(rng, 6)
    poses = _poses(rng, landmarks, 50)
    bearings = rt.bearings_from_pose(poses, landmarks) + rng.normal(0, 1e-3, (50, 6))
    plain = rt.triangulate_with_jacobian(bearings, landmarks, sigma=1e-3)
    zero = rt.triangulate_with_jacobian(bearings, landmarks, sigma=1e-3, mount=(0.0, 0.0, 0.0))
    assert np.array_equal(plain[0], zero[0]) and np.array_equal(plain[1], zero[1])


# ---- more bearings: the maximum-likelihood pose ----------------------------------------


@pytest.mark.parametrize("per_bearing_sigma", [False, True])
def test_six_noisy_bearings_match_an_independent_fit_of_the_likelihood(per_bearing_sigma):
    rng = np.random.default_rng(22 + per_bearing_sigma)
    worst = 0.0
    for _ in range(12):
        landmarks = _layout(rng, 6)
        truth = _poses(rng, landmarks, 1)[0]
        sigma = rng.uniform(5e-4, 5e-3, 6) if per_bearing_sigma else np.full(6, 2e-3)
        bearings = rt.bearings_from_pose(truth, landmarks) + rng.normal(0, 1, 6) * sigma
        pose = rt.triangulate(bearings, landmarks, sigma=sigma if per_bearing_sigma else None)
        reference = _reference_fit(bearings, landmarks, sigma, truth)
        error = np.abs(np.append(pose[:2] - reference[:2], _wrapped(pose[2] - reference[2]))).max()
        worst = max(worst, error)
        # the fit is not the truth: the agreement is the optimizer's, not the data's
        assert np.abs(pose[:2] - truth[:2]).max() > 1e-6
    print(f"\nworst |pose − independent fit| ({'per-bearing' if per_bearing_sigma else 'equal'} sigma): {worst:.2e}")
    assert worst <= 1e-9


def test_weights_matter_for_more_than_three_bearings():
    rng = np.random.default_rng(24)
    landmarks = _layout(rng, 5)
    truth = _poses(rng, landmarks, 1)[0]
    bearings = rt.bearings_from_pose(truth, landmarks) + rng.normal(0, 5e-3, 5)
    sigma = np.array([1e-3, 1e-3, 1e-2, 1e-3, 3e-2])
    weighted = rt.triangulate(bearings, landmarks, sigma=sigma)
    equal = rt.triangulate(bearings, landmarks)
    assert np.abs(weighted - equal).max() > 1e-6  # a different likelihood, a different pose
    assert np.array_equal(rt.triangulate(bearings, landmarks, sigma=7e-3), equal)  # only ratios matter
    reference = _reference_fit(bearings, landmarks, sigma, truth)
    assert np.abs(weighted - reference).max() <= 1e-9


def test_covariance_matches_monte_carlo():
    """20000 seeded samples: the standard error of a standard deviation estimated from N
    Gaussian samples is about 1/sqrt(2N) = 0.5 %, so 3 % is six of them."""
    rng = np.random.default_rng(25)
    landmarks = _layout(rng, 6)
    truth = np.array([0.4, -0.7, 0.9])
    sigma = np.array([1e-3, 2e-3, 1e-3, 1.5e-3, 3e-3, 1e-3])
    for mount in (None, MOUNT):
        exact = rt.bearings_from_pose(truth, landmarks, mount=mount)
        predicted = rt.pose_covariance(exact, landmarks, sigma, mount=mount)
        samples = exact + rng.normal(0, 1, (20000, 6)) * sigma
        poses = rt.triangulate(samples, landmarks, sigma=sigma, mount=mount)
        assert np.isfinite(poses).all()
        error = np.column_stack([poses[:, :2] - truth[:2], _wrapped(poses[:, 2] - truth[2])])
        ratio = error.std(axis=0) / np.sqrt(np.diag(predicted))
        print(f"\nMonte Carlo / predicted standard deviation (x, y, psi), mount {mount}: {np.round(ratio, 4)}")
        assert np.abs(ratio - 1).max() <= 0.03
        correlation = np.corrcoef(error[:, 0], error[:, 1])[0, 1]
        predicted_correlation = predicted[0, 1] / math.sqrt(predicted[0, 0] * predicted[1, 1])
        assert abs(correlation - predicted_correlation) <= 0.03


def test_noise_free_eight_bearings_with_a_mount_missing_and_too_few():
    rng = np.random.default_rng(26)
    landmarks = _layout(rng, 8)
    truth = _poses(rng, landmarks, 200)
    bearings = rt.bearings_from_pose(truth, landmarks, mount=MOUNT)
    # the sensor bearings are not the robot's: without the mount the pose is wrong
    assert np.abs(rt.triangulate(bearings, landmarks)[:, :2] - truth[:, :2]).max() > 0.01
    pose = rt.triangulate(bearings, landmarks, mount=MOUNT)
    assert np.abs(pose[:, :2] - truth[:, :2]).max() <= 1e-9
    assert np.abs(_wrapped(pose[:, 2] - truth[:, 2])).max() <= 1e-9
    assert (pose[:, 2] > -np.pi).all() and (pose[:, 2] <= np.pi).all()
    # missing bearings: any 3 to 7 of them, per row
    missing = bearings.copy()
    keep = np.array([rng.permutation(8) < rng.integers(3, 8) for _ in range(200)])
    missing[~keep] = np.nan
    pose = rt.triangulate(missing, landmarks, mount=MOUNT)
    finite = np.isfinite(pose).all(-1)
    assert finite[keep.sum(-1) > 3].all()
    assert finite.mean() > 0.95  # three bearings may put the robot on their circle
    assert np.abs(pose[finite, :2] - truth[finite, :2]).max() <= 1e-9
    # two finite bearings (or none): a NaN row, never an exception
    two = bearings.copy()
    two[:, 2:] = np.nan
    assert np.isnan(rt.triangulate(two, landmarks, mount=MOUNT)).all()
    pose, jacobian = rt.triangulate_with_jacobian(np.full(8, np.nan), landmarks)
    assert np.isnan(pose).all() and np.isnan(jacobian).all()
    assert np.isnan(rt.reliability(two, landmarks)).all()


def test_three_finite_of_n_is_the_closed_form_on_them():
    rng = np.random.default_rng(27)
    landmarks = _layout(rng, 6)
    truth = _poses(rng, landmarks, 30)
    bearings = rt.bearings_from_pose(truth, landmarks) + rng.normal(0, 1e-3, (30, 6))
    chosen = [1, 3, 4]
    three = np.full_like(bearings, np.nan)
    three[:, chosen] = bearings[:, chosen]
    pose, jacobian = rt.triangulate_with_jacobian(three, landmarks)
    closed, closed_jacobian = rt.triangulate_with_jacobian(bearings[:, chosen], landmarks[chosen])
    assert np.array_equal(pose, closed, equal_nan=True)
    assert np.array_equal(jacobian[:, :, chosen], closed_jacobian, equal_nan=True)
    assert (jacobian[:, :, [0, 2, 5]][np.isfinite(pose).all(-1)] == 0).all()
    assert np.array_equal(rt.reliability(three, landmarks), rt.reliability(bearings[:, chosen], landmarks[chosen]))
    sigma = rng.uniform(1e-3, 2e-3, 6)
    assert np.array_equal(
        rt.pose_covariance(three, landmarks, sigma),
        rt.pose_covariance(bearings[:, chosen], landmarks[chosen], sigma[chosen]),
        equal_nan=True,
    )


@pytest.mark.parametrize("mount", [None, MOUNT])
def test_jacobian_matches_finite_differences(mount):
    """At consistent bearings (zero residual) ∂pose/∂θ = (HᵀWH)⁻¹HᵀW exactly; central
    differences of triangulate with h = 1e-6 rad agree to their truncation, ~1e-9."""
    rng = np.random.default_rng(28)
    landmarks = _layout(rng, 6)
    sigma = rng.uniform(1e-3, 4e-3, 6)
    for truth in _poses(rng, landmarks, 5):
        bearings = rt.bearings_from_pose(truth, landmarks, mount=mount)
        bearings[2] = np.nan  # a missing one: a zero column
        _, jacobian = rt.triangulate_with_jacobian(bearings, landmarks, sigma=sigma, mount=mount)
        assert (jacobian[:, 2] == 0).all()
        h = 1e-6
        for k in (0, 1, 3, 4, 5):
            up, down = bearings.copy(), bearings.copy()
            up[k] += h
            down[k] -= h
            difference = rt.triangulate(up, landmarks, sigma=sigma, mount=mount) - rt.triangulate(
                down, landmarks, sigma=sigma, mount=mount
            )
            difference[2] = _wrapped(difference[2])
            np.testing.assert_allclose(
                difference / (2 * h), jacobian[:, k], atol=1e-6 * max(1.0, np.abs(jacobian).max())
            )
        # a common rotation of every bearing only turns the (sensor's) heading
        if mount is None:
            assert np.abs(jacobian[:2].sum(-1)).max() <= 1e-9 and abs(jacobian[2].sum() + 1) <= 1e-9


def test_rows_are_independent_of_their_batch():
    rng = np.random.default_rng(29)
    landmarks = _layout(rng, 7)
    truth = _poses(rng, landmarks, 40)
    bearings = rt.bearings_from_pose(truth, landmarks) + rng.normal(0, 2e-3, (40, 7))
    bearings[::5, 3] = np.nan
    pose, jacobian = rt.triangulate_with_jacobian(bearings, landmarks)
    for row in (0, 5, 17, 39):
        single_pose, single_jacobian = rt.triangulate_with_jacobian(bearings[row], landmarks)
        assert np.array_equal(pose[row], single_pose) and np.array_equal(jacobian[row], single_jacobian)
    # per-row landmarks broadcast like shared ones
    tiled = np.broadcast_to(landmarks, (40, 7, 2))
    assert np.array_equal(rt.triangulate(bearings, tiled), pose)
    assert rt.triangulate(bearings.reshape(4, 10, 7), landmarks).shape == (4, 10, 3)
    assert rt.triangulate(np.zeros((0, 7)), landmarks).shape == (0, 3)


def test_reliability_of_more_bearings_is_the_relative_position_gdop():
    rng = np.random.default_rng(30)
    landmarks = _layout(rng, 6)
    truth = _poses(rng, landmarks, 20)
    bearings = rt.bearings_from_pose(truth, landmarks)
    value = rt.reliability(bearings, landmarks)
    for k in range(20):
        d = landmarks - truth[k, :2]
        h = np.column_stack([d[:, 1], -d[:, 0]]) / (d * d).sum(-1)[:, None]
        h = np.column_stack([h, -np.ones(6)])
        gdop2 = np.trace(np.linalg.inv(h.T @ h)[:2, :2])
        np.testing.assert_allclose(value[k], gdop2 / tri.layout_scale(landmarks) ** 2, rtol=1e-9)


def test_singular_and_degenerate_rows_are_nan():
    # every landmark and the robot on one circle: the position is not determined
    angles = np.array([0.1, 1.3, 2.2, 3.9, 5.0])
    landmarks = 3.0 * np.column_stack([np.cos(angles), np.sin(angles)])
    robot = np.array([3.0 * np.cos(4.5), 3.0 * np.sin(4.5), 0.3])
    bearings = rt.bearings_from_pose(robot, landmarks)
    assert np.isnan(rt.triangulate(bearings, landmarks)).all()
    assert rt.reliability(bearings, landmarks) * tri.layout_scale(landmarks) * tri.DEFAULT_EPSILON >= 1
    # the robot on a landmark: that bearing is undefined
    landmarks = _layout(np.random.default_rng(31), 5)
    on = np.array([*landmarks[2], 0.4])
    bearings = rt.bearings_from_pose(on, landmarks)
    assert np.isnan(rt.triangulate(bearings, landmarks)).all()


def test_explicit_weights_and_a_start_agree_with_the_batch():
    """fit_rows (weights 1/σ², a warm start, the closed-form start where that fails: the
    filters' and the C's entry) against the public batch functions with sigma."""
    rng = np.random.default_rng(32)
    landmarks = _layout(rng, 6)
    truth = _poses(rng, landmarks, 60)
    bearings = rt.bearings_from_pose(truth, landmarks, mount=MOUNT) + rng.normal(0, 1e-3, (60, 6))
    bearings[::4, 1] = np.nan
    bearings[::9, [0, 3, 5]] = np.nan
    sigma = rng.uniform(5e-4, 2e-3, 6)
    pose, jacobian = rt.triangulate_with_jacobian(bearings, landmarks, sigma=sigma)
    covariance = rt.pose_covariance(bearings, landmarks, sigma)
    scale = float(rt.layout_scale(landmarks))
    for start in (None, truth + [0.01, -0.02, 0.01]):
        found, found_jacobian, information = tri.fit_rows(
            bearings, landmarks, weights=1 / sigma**2, start=start, scale=scale
        )
        assert (np.isnan(found).any(-1) == np.isnan(pose).any(-1)).all()
        good = np.isfinite(pose).all(-1)
        assert np.abs(_wrapped(found[good] - pose[good])).max() <= 1e-11
        np.testing.assert_allclose(found_jacobian[good], jacobian[good], atol=1e-8)
        np.testing.assert_allclose(np.linalg.inv(information[good]), covariance[good], rtol=1e-8, atol=1e-14)
    assert np.isnan(tri.fit_rows(np.array([[0.1, np.nan, np.nan, 0.2, np.nan, np.nan]]), landmarks)[0]).all()


# ---- hostile input ----------------------------------------------------------------------

FIVE = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0], [4.0, 3.0], [-4.0, 2.5]])
FIVE_BEARINGS = np.zeros(5)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE[:4]), r"landmarks must have shape \(\.\.\., 5, 2\), got \(4, 2\)"),
        (lambda: rt.triangulate(np.zeros(4), FIVE), r"landmarks must have shape \(\.\.\., 4, 2\), got \(5, 2\)"),
        (
            lambda: rt.triangulate(np.zeros(2), FIVE[:2]),
            r"bearings must have shape \(\.\.\., n\) with n >= 3, got \(2,\)",
        ),
        (lambda: rt.triangulate(np.zeros((4, 2)), FIVE[:3]), r"bearings must have shape \(\.\.\., 3\), got \(4, 2\)"),
        (lambda: rt.triangulate(np.float64(1.0), FIVE), r"bearings must have shape \(\.\.\., 5\), got \(\)"),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE.ravel()), r"landmarks must have shape"),
        (
            lambda: rt.triangulate(FIVE_BEARINGS, np.where(FIVE == 4.0, np.nan, FIVE)),
            r"landmarks must be finite, got nan",
        ),
        (
            lambda: rt.triangulate(FIVE_BEARINGS, np.where(FIVE == 4.0, np.inf, FIVE)),
            r"landmarks must be finite, got inf",
        ),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE.astype(complex)), r"landmarks must hold real numbers"),
        (lambda: rt.triangulate(FIVE_BEARINGS.astype(bool), FIVE), r"bearings must hold real numbers"),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE, sigma=-1e-3), r"sigma must be non-negative, got -0.001"),
        (
            lambda: rt.triangulate(FIVE_BEARINGS, FIVE, sigma=[1e-3] * 4),
            r"sigma must be a scalar or have shape \(\.\.\., 5\)",
        ),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE, sigma=[1e-3, 0, 1e-3, 1e-3, 1e-3]), r"sigma must be positive"),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE, sigma=np.nan), r"sigma must be finite"),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE, sigma="1e-3"), r"sigma must hold real numbers"),
        (
            lambda: rt.triangulate(np.zeros((4, 5)), FIVE, sigma=np.ones((3, 5))),
            r"the batch shapes of bearings, landmarks, sigma do not broadcast",
        ),
        (lambda: rt.triangulate(np.zeros(3), FIVE[:3], sigma=-1.0), r"sigma must be non-negative"),
        (
            lambda: rt.triangulate(np.zeros(3), FIVE[:3], sigma=[1.0, 2.0]),
            r"sigma must be a scalar or have shape \(\.\.\., 3\)",
        ),
        (
            lambda: rt.pose_covariance(FIVE_BEARINGS, FIVE, None),
            r"sigma must be a scalar or have shape \(\.\.\., 5\), got None",
        ),
        (lambda: rt.pose_covariance(FIVE_BEARINGS, FIVE, -1.0), r"sigma must be non-negative"),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE, mount=(0.1, 0.2)), r"mount must have shape \(\.\.\., 3\)"),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE, mount=(0.1, np.nan, 0.0)), r"mount must be finite"),
        (lambda: rt.triangulate(np.zeros(3), FIVE[:3], mount="abc"), r"mount must hold real numbers"),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE, mount=np.zeros((2, 3))), r"mount must have shape \(3,\)"),
        (lambda: rt.bearings_from_pose([0, 0, 0], FIVE, mount=(1, 2)), r"mount must have shape"),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE, epsilon=0.0), r"epsilon must be a positive finite number"),
        (lambda: rt.triangulate(FIVE_BEARINGS, FIVE, epsilon=True), r"epsilon must be a positive number"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_hostile_bearings_are_nan_rows_not_exceptions():
    values = np.array(
        [
            [np.inf, 0.1, 0.2, 0.3, 0.4],
            [-np.inf, np.nan, np.nan, 0.3, 0.4],
            [1e300, 0.1, 0.2, 0.3, 0.4],  # beyond MAX_ANGLE: missing
            [0.0, 0.0, 0.0, 0.0, 0.0],  # no pose sees these (all on one line from the robot)
        ]
    )
    with np.errstate(all="raise"):  # no floating-point warning escapes either
        pose, jacobian = rt.triangulate_with_jacobian(values, FIVE)
        covariance = rt.pose_covariance(values, FIVE, 1e-3)
    assert np.isnan(pose[1]).all() and np.isnan(jacobian[1]).all() and np.isnan(covariance[1]).all()
    for row in range(4):
        assert np.isnan(pose[row]).all() or np.isfinite(pose[row]).all()
        assert np.isnan(covariance[row]).all() or np.isfinite(covariance[row]).all()
