"""The filters as a real log drives them (issue #16): straight across the singular circle
without freezing (Python and C, NEES inside its band after the crossing), landmarks
addressed by id, a delta covariance given as its diagonal, and per-detection noise."""

import ctypes

import numpy as np
import pytest
from cbuild import build_shared, generated_sources
from fuzz.cwrap import CFilter

from anglestate.generated.py import pose_ekf
from anglestate.runtime import AngularStateEKF, PoseEKF, bearings_from_pose, layout_scale, reliability
from anglestate.runtime.consistency import chi2_quantile, nees_bounds, pose_nees
from anglestate.runtime.filters import SingularGeometryError
from anglestate.runtime.triangulation import DEFAULT_EPSILON

# The issue's layout (a real log's triplet: two reflectors 18 cm apart, one 3 m away).
LANDMARKS = np.array([[0.68229930, -4.44548076], [0.85921958, -4.46828256], [3.12152032, -2.29425932]])
HEADING = 0.3  # the ray from the circle's centre the robot drives along, and its heading
STEP = 0.002  # m per odometry tick (0.2 m/s at 100 Hz)
BEARING_SIGMA = 1e-3
ODOMETRY_SIGMA = 2e-4
INITIAL_SIGMA = (0.01, 0.01, 0.005)


def _circle(landmarks):
    (ax, ay), (bx, by), (cx, cy) = landmarks
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / d
    uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / d
    return np.array([ux, uy]), float(np.hypot(ax - ux, ay - uy))


CENTRE, RADIUS = _circle(LANDMARKS)


def _start(inside):
    """The pose `inside` m inside the circle on the ray at HEADING, facing along it."""
    return np.array([*(CENTRE + (RADIUS - inside) * np.array([np.cos(HEADING), np.sin(HEADING)])), HEADING])


def crossing_run(rng, steps=240, inside=0.2, noise=True):
    """Straight out across the circle (crossing at step inside/STEP), odometry every tick,
    a detection every 4th tick (landmarks in turn). Returns truth (steps + 1, 3), the
    measured deltas, the detections {step: (landmark, bearing)}, the start estimate."""
    q = ODOMETRY_SIGMA**2 * np.eye(3)
    p0 = np.diag(np.square(INITIAL_SIGMA))
    truth = [_start(inside)]
    true_delta = np.array([STEP, 0.0, 0.0])
    for _ in range(steps):
        truth.append(pose_ekf.pose_compose(truth[-1], true_delta)[0])
    truth = np.array(truth)
    deltas = np.tile(true_delta, (steps, 1))
    start = truth[0].copy()
    if noise:
        deltas = deltas + rng.multivariate_normal(np.zeros(3), q, steps)
        start = start + rng.multivariate_normal(np.zeros(3), p0)
    detections = {}
    for count, step in enumerate(range(3, steps, 4)):
        landmark = count % 3
        bearing = float(bearings_from_pose(truth[step + 1], LANDMARKS)[landmark])
        detections[step] = (landmark, bearing + (rng.normal(0.0, BEARING_SIGMA) if noise else 0.0))
    return truth, deltas, detections, start, p0, q


def run_python(run, cls=AngularStateEKF):
    truth, deltas, detections, start, p0, q = run
    ekf = cls(LANDMARKS, start, p0, BEARING_SIGMA)
    poses, covariances, modes = [ekf.pose], [ekf.pose_covariance], [getattr(ekf, "mode", None)]
    for step, delta in enumerate(deltas):
        ekf.predict(delta, q)
        if step in detections:
            ekf.update(*detections[step])
        pose, covariance = ekf.pose_and_covariance()
        poses.append(pose)
        covariances.append(covariance)
        modes.append(getattr(ekf, "mode", None))
    return np.array(poses), np.array(covariances), modes


def run_c(c_filter, run):
    truth, deltas, detections, start, p0, q = run
    assert c_filter.init(LANDMARKS, start, p0, BEARING_SIGMA, 0.0, DEFAULT_EPSILON) == 0
    status, pose, covariance = c_filter.pose()
    assert status == 0
    poses, covariances, modes = [pose], [covariance], [c_filter.mode]
    for step, delta in enumerate(deltas):
        assert c_filter.predict(delta, q) == 0, step
        if step in detections:
            assert c_filter.update(*detections[step])[0] == 0, step
        status, pose, covariance = c_filter.pose()
        assert status == 0, step
        poses.append(pose)
        covariances.append(covariance)
        modes.append(c_filter.mode)
    return np.array(poses), np.array(covariances), modes


def _error(estimates, truth):
    error = estimates - truth
    error[..., 2] = (error[..., 2] + np.pi) % (2 * np.pi) - np.pi
    return error


@pytest.fixture(scope="module")
def c_filter(tmp_path_factory):
    directory = tmp_path_factory.mktemp("real_log_c")
    library = build_shared(generated_sources(), directory, name="ekf")
    return CFilter(library, ctypes.c_double)


# ---- 1. never freeze at the singular circle -------------------------------------------


def test_the_issues_reproduction_no_longer_freezes():
    """Start 5 cm inside the circle, σ = 0.01, and drive out 2 mm a step: before the fix
    step 24 could not be read (1/|D| = 3.7e25) and every predict from step 25 on raised.
    Now all 125 steps predict and read a finite pose, within a few standard deviations
    of the exact dead-reckoned track, and the filter is back on its bearings after."""
    start = _start(0.05)
    ekf = AngularStateEKF(LANDMARKS, start, np.diag([1e-4, 1e-4, 1e-5]), 0.01)
    q = np.diag([1e-8, 1e-8, 1e-8])
    truth, modes, worst = start.copy(), [], 0.0
    for _ in range(125):
        ekf.predict((0.002, 0.0, 0.0), q)
        truth = pose_ekf.pose_compose(truth, np.array([0.002, 0.0, 0.0]))[0]
        pose, covariance = ekf.pose_and_covariance()
        assert np.isfinite(pose).all() and np.isfinite(covariance).all()
        worst = max(worst, float(np.abs(_error(pose, truth)).max()))
        modes.append(ekf.mode)
    assert "pose" in modes and modes[-1] == "bearings"
    crossing = round(0.05 / 0.002)
    assert modes[crossing] == "pose" and ekf.degraded is False
    assert worst < 1e-9  # noise-free: the estimate is the true track, whatever the mode


def test_noise_free_crossing_tracks_to_1e_6_in_python_and_c(c_filter):
    run = crossing_run(np.random.default_rng(0), noise=False)
    truth = run[0]
    distance = np.hypot(*(truth[:, :2] - CENTRE).T) - RADIUS
    assert distance[0] < -0.19 and distance[-1] > 0.27  # straight across the circle
    assert reliability(bearings_from_pose(truth[100], LANDMARKS), LANDMARKS) * layout_scale(LANDMARKS) > 1e12
    for estimates, _, modes in (run_python(run), run_c(c_filter, run)):
        assert np.abs(_error(estimates, truth)).max() < 1e-6
        assert "pose" in modes and modes[0] == modes[-1] == "bearings"


def test_crossing_in_c_matches_python_step_by_step(c_filter):
    run = crossing_run(np.random.default_rng(3))
    python, python_covariances, python_modes = run_python(run)
    c, c_covariances, c_modes = run_c(c_filter, run)
    assert python_modes == c_modes and "pose" in c_modes
    assert np.abs(_error(c, python)).max() < 1e-9
    scale = np.abs(python_covariances).max(axis=(1, 2))
    assert (np.abs(c_covariances - python_covariances).max(axis=(1, 2)) <= 1e-9 * scale).all()


def _nees_inside(runs, estimates_of, crossing):
    nees = [pose_nees(*estimates_of(run)) for run in runs]
    average = np.mean(nees, axis=0)
    low, high = nees_bounds(len(runs), 3, 0.95)
    after = average[crossing:]
    return float(np.mean((after >= low) & (after <= high))), float(after.mean())


def test_crossing_nees_is_inside_its_band_after_the_crossing_python():
    """20 Monte Carlo runs (Python is slow on a loaded machine; C below runs 100)."""
    rng = np.random.default_rng(20261217)
    runs = [crossing_run(rng) for _ in range(20)]

    def estimates_of(run):
        estimates, covariances, _ = run_python(run)
        return estimates, run[0], covariances

    inside, mean = _nees_inside(runs, estimates_of, crossing=100)
    print(f"Python crossing: averaged NEES inside the 95 % band at {inside:.1%} of steps after it, mean {mean:.2f}")
    assert inside >= 0.90


def test_crossing_nees_is_inside_its_band_after_the_crossing_c(c_filter):
    rng = np.random.default_rng(20261218)
    runs = [crossing_run(rng) for _ in range(100)]

    def estimates_of(run):
        estimates, covariances, _ = run_c(c_filter, run)
        return estimates, run[0], covariances

    inside, mean = _nees_inside(runs, estimates_of, crossing=100)
    print(f"C crossing: averaged NEES inside the 95 % band at {inside:.1%} of steps after it, mean {mean:.2f}")
    assert inside >= 0.90


def test_an_overconfident_crossing_fails_the_nees_test(c_filter):
    """The band can fail: the same runs with the odometry noise under-reported 100×."""
    rng = np.random.default_rng(5)
    runs = [crossing_run(rng) for _ in range(30)]

    def estimates_of(run):
        truth, deltas, detections, start, p0, q = run
        estimates, covariances, _ = run_c(c_filter, (truth, deltas, detections, start, p0, q / 100))
        return estimates, truth, covariances

    inside, _ = _nees_inside(runs, estimates_of, crossing=100)
    assert inside < 0.5


def test_pose_mode_is_flagged_and_reads_like_the_pose_ekf():
    """In pose mode the pose is the state (no triangulation), bearings are those of the
    pose and P = H C Hᵀ; from the same start both filters then give the same numbers."""
    start = _start(0.002)
    p0 = np.diag([1e-4, 1e-4, 1e-5])
    ekf = AngularStateEKF(LANDMARKS, start, p0, BEARING_SIGMA)
    reference = PoseEKF(LANDMARKS, start, p0, BEARING_SIGMA)
    assert ekf.mode == "pose" and ekf.degraded
    for step in range(5):
        for f in (ekf, reference):
            f.predict([STEP, 0.0, 0.0], np.eye(3) * 1e-8)
            f.update(step % 3, float(bearings_from_pose(start, LANDMARKS)[step % 3]))
    assert ekf.mode == "pose"
    np.testing.assert_allclose(ekf.pose, reference.pose, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ekf.pose_covariance, reference.pose_covariance, rtol=0, atol=1e-18)
    np.testing.assert_allclose(ekf.bearings, bearings_from_pose(ekf.pose, LANDMARKS), atol=1e-15)


def test_a_detection_no_pose_reproduces_is_not_fatal():
    """Gross bearings (up to ±3 rad off, no gate) from 0.5 m inside the circle with a
    5 cm prior: where the linear update would leave bearings that admit no consistent
    pose (the triangulation refuses them), the detection is fused in pose mode instead;
    nothing raises and the pose stays readable."""
    from anglestate.runtime import triangulate, wrap_angle

    start = _start(0.5)
    rng = np.random.default_rng(0)
    inconsistent = 0
    for trial in range(120):
        ekf = AngularStateEKF(LANDMARKS, start, np.diag([0.05**2, 0.05**2, 0.02**2]), BEARING_SIGMA)
        i = trial % 3
        z = float(bearings_from_pose(start, LANDMARKS)[i]) + rng.uniform(-3.0, 3.0)
        p, theta = ekf.bearing_covariance, ekf.bearings
        linear = theta + p[:, i] / (p[i, i] + BEARING_SIGMA**2) * wrap_angle(z - theta[i])
        inconsistent += bool(np.isnan(triangulate(linear, LANDMARKS)).any())
        assert ekf.update(i, z) is True
        pose, covariance = ekf.pose_and_covariance()
        assert np.isfinite(pose).all() and np.isfinite(covariance).all()
    assert inconsistent > 20  # the case was exercised


def test_a_start_exactly_on_the_circle_is_still_refused():
    on_circle = np.array([*(CENTRE + RADIUS * np.array([np.cos(2.0), np.sin(2.0)])), 0.0])
    with pytest.raises(SingularGeometryError):
        AngularStateEKF(LANDMARKS, on_circle, np.eye(3) * 1e-4, BEARING_SIGMA)


def test_circle_margin_is_checked():
    for bad in [(2.0, 1.0), (-1.0, 2.0), (1.0, np.inf), "x", (1.0,)]:
        with pytest.raises(ValueError, match="circle_margin"):
            AngularStateEKF(LANDMARKS, _start(0.5), np.eye(3) * 1e-4, BEARING_SIGMA, circle_margin=bad)


# ---- 2. landmarks by id ---------------------------------------------------------------

IDS = [14, 8, 20]


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_an_id_addressed_run_gives_the_same_numbers(cls):
    run = crossing_run(np.random.default_rng(11), steps=120)
    truth, deltas, detections, start, p0, q = run
    by_index = cls(LANDMARKS, start, p0, BEARING_SIGMA)
    by_id = cls(LANDMARKS, start, p0, BEARING_SIGMA, landmark_ids=IDS)
    for step, delta in enumerate(deltas):
        by_index.predict(delta, q)
        by_id.predict(delta, q)
        if step in detections:
            landmark, bearing = detections[step]
            identifier = IDS[landmark] if step % 8 else float(IDS[landmark])  # 8.0 from a CSV too
            assert by_index.update(landmark, bearing) == by_id.update(identifier, bearing)
        a, b = by_index.pose_and_covariance(), by_id.pose_and_covariance()
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert by_id.landmark_ids == tuple(IDS)


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_bad_ids_are_one_clear_error(cls):
    ekf = cls(LANDMARKS, _start(0.5), np.eye(3) * 1e-4, BEARING_SIGMA, landmark_ids=IDS)
    before = ekf.pose_and_covariance()
    for bad, message in [
        (0, "landmark id 0 is not one of"),
        (9, "landmark id 9 is not one of"),
        (8.5, "landmark id must be an integer, got 8.5"),
        (np.nan, "landmark id must be an integer, got nan"),
        ("8", "landmark id must be an integer, got '8'"),
        (True, "landmark id must be an integer, got True"),
    ]:
        with pytest.raises(ValueError, match=message):
            ekf.update(bad, 0.1)
        after = ekf.pose_and_covariance()
        assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])
    assert ekf.update(np.int64(8), float(bearings_from_pose(_start(0.5), LANDMARKS)[1]))
    for ids, message in [
        ([1, 2], "one id per landmark"),
        ([1, 1, 2], "must be distinct, got 1 twice"),
        ([1, 2.5, 3], r"landmark_ids\[1\] must be an integer"),
        (5, "sequence of 3 integers"),
    ]:
        with pytest.raises(ValueError, match=message):
            cls(LANDMARKS, _start(0.5), np.eye(3) * 1e-4, BEARING_SIGMA, landmark_ids=ids)
    plain = cls(LANDMARKS, _start(0.5), np.eye(3) * 1e-4, BEARING_SIGMA)
    with pytest.raises(ValueError, match="landmark index 8 is out of range"):
        plain.update(8, 0.1)  # without ids an index is an index, as before


# ---- 3 (filters' part). a delta covariance given as its diagonal -----------------------


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_predict_takes_the_diagonal_of_the_covariance(cls):
    a = cls(LANDMARKS, _start(0.5), np.eye(3) * 1e-4, BEARING_SIGMA)
    b = cls(LANDMARKS, _start(0.5), np.eye(3) * 1e-4, BEARING_SIGMA)
    diagonal = [4e-8, 1e-8, 2e-8]
    a.predict([STEP, 0.0, 0.001], np.diag(diagonal))
    b.predict([STEP, 0.0, 0.001], diagonal)
    assert np.array_equal(a.pose_covariance, b.pose_covariance)
    before = b.pose_and_covariance()
    for bad, message in [
        ([1e-8, -1e-8, 1e-8], "must be non-negative variances"),
        ([1e-8, np.nan, 1e-8], "delta_covariance must be finite"),
        ([1e-8, 1e-8], r"delta_covariance must have shape \(\.\.\., 3, 3\)"),
    ]:
        with pytest.raises(ValueError, match=message):
            b.predict([STEP, 0.0, 0.0], bad)
        assert np.array_equal(before[1], b.pose_covariance)


# ---- 4. per-detection noise -----------------------------------------------------------


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_a_detection_with_its_own_sigma_is_fused_with_it(cls):
    start = _start(0.5)
    bearing = float(bearings_from_pose(start, LANDMARKS)[2]) + 2e-3
    default = cls(LANDMARKS, start, np.eye(3) * 1e-4, BEARING_SIGMA)
    own = cls(LANDMARKS, start, np.eye(3) * 1e-4, BEARING_SIGMA)
    reference = cls(LANDMARKS, start, np.eye(3) * 1e-4, 5e-3)
    assert own.update(2, bearing, sigma=5e-3) and reference.update(2, bearing)
    assert default.update(2, bearing, sigma=None)
    assert np.array_equal(own.pose_covariance, reference.pose_covariance)
    assert np.array_equal(own.pose, reference.pose)
    assert not np.array_equal(default.pose, reference.pose)
    before = own.pose_and_covariance()
    for bad in (0.0, -1e-3, np.nan, "1e-3", 1e-160):
        with pytest.raises(ValueError, match="sigma must"):
            own.update(2, bearing, sigma=bad)
        assert np.array_equal(own.pose_covariance, before[1])


def test_the_c_filter_takes_a_per_detection_sigma(c_filter):
    start = _start(0.5)
    p0 = np.eye(3) * 1e-4
    bearing = float(bearings_from_pose(start, LANDMARKS)[0]) + 2e-3
    python = AngularStateEKF(LANDMARKS, start, p0, BEARING_SIGMA, gate_probability=0.999, backend="python")
    gate = float(chi2_quantile(0.999, 1))
    assert c_filter.init(LANDMARKS, start, p0, BEARING_SIGMA, gate, DEFAULT_EPSILON) == 0
    assert c_filter.update(0, bearing, sigma=4e-3) == (0, int(python.update(0, bearing, sigma=4e-3)))
    assert np.abs(c_filter.covariance - python.bearing_covariance).max() < 1e-18
    assert np.abs(c_filter.bearings - python.bearings).max() < 1e-15
    before = c_filter.raw()
    for bad, status in [(0.0, 3), (-1.0, 3), (np.nan, 1), (np.inf, 1), (1e-170, 3)]:
        assert c_filter.update(0, bearing, sigma=bad) == (status, 0)
        assert c_filter.raw() == before
