"""Angular-state EKF and pose EKF: exact tracking without noise, NEES consistency over
2000 independent runs (a 10 % miscalibration fails with probability ≥ 0.974), gating, and
clear errors that leave the filter as it was. The truth is built in closed form
(tests/filter_runs.py), not with the generated models the filters use."""

import numpy as np
import pytest
from filter_runs import LANDMARKS, START, final_pose_and_covariance, make_run, run_filter

from anglestate.generated.py import angular_ekf, pose_filter
from anglestate.runtime import bearings_from_pose, wrap_angle
from anglestate.runtime.consistency import pose_nees
from anglestate.runtime.filters import AngularStateEKF, PoseEKF, SingularGeometryError

FILTERS = [AngularStateEKF, PoseEKF]
P0 = np.diag([0.02**2, 0.02**2, 0.01**2])


def _pose_error(estimates, truth):
    error = estimates - truth
    error[..., 2] = wrap_angle(error[..., 2])
    return error


@pytest.mark.parametrize("cls", FILTERS)
def test_noise_free_run_tracks_the_true_pose(cls):
    run = make_run(np.random.default_rng(0), noise=False)
    estimates, _ = run_filter(cls, run)
    assert np.abs(_pose_error(estimates, run.true_poses)).max() < 1e-6


@pytest.mark.parametrize("cls", FILTERS)
def test_noise_free_run_from_an_offset_start_converges(cls):
    run = make_run(np.random.default_rng(0), steps=1200, noise=False)
    run.initial_pose = START + np.array([0.01, -0.008, 0.004])
    estimates, _ = run_filter(cls, run)
    error = np.abs(_pose_error(estimates, run.true_poses))
    assert error[0].max() > 5e-3
    assert error[-1].max() < 1e-6


NEES_RUNS, NEES_STEPS = 2000, 12
NEES_FALSE_ALARM = 1e-3


def nees_test(nees, false_alarm=NEES_FALSE_ALARM):
    """(consistent, low, high): the two-sided χ² test of a consistent filter's NEES.

    ``nees`` holds one pose NEES per independent run (each at the end of its run), so
    under consistency their sum is χ² with 3·runs degrees of freedom; it is accepted
    inside the (α/2, 1 − α/2) quantiles. Returns the bounds on the mean NEES."""
    from scipy import stats

    dof = 3 * len(nees)
    low, high = stats.chi2.ppf(false_alarm / 2, dof), stats.chi2.ppf(1 - false_alarm / 2, dof)
    total = float(np.sum(nees))
    return low <= total <= high, low / len(nees), high / len(nees)


def nees_power(runs, scale, false_alarm=NEES_FALSE_ALARM):
    """Probability that nees_test rejects a filter whose true error covariance is
    ``scale`` times the one it reports (its NEES ~ scale·χ²₃)."""
    from scipy import stats

    dof = 3 * runs
    low, high = stats.chi2.ppf(false_alarm / 2, dof), stats.chi2.ppf(1 - false_alarm / 2, dof)
    return float(stats.chi2.cdf(low / scale, dof) + stats.chi2.sf(high / scale, dof))


@pytest.fixture(scope="module")
def final_nees():
    """One pose NEES per filter for each of NEES_RUNS independent runs: NEES_STEPS ticks
    of odometry with a detection on every tick (landmarks in turn), starting at a random
    point of the circle, truth in closed form (filter_runs). The filter's assumed noise is
    the noise drawn."""
    rng = np.random.default_rng(20261212)
    nees = {cls: [] for cls in FILTERS}
    for _ in range(NEES_RUNS):
        run = make_run(rng, steps=NEES_STEPS, detect_every=1, phase=rng.uniform(0, 2 * np.pi))
        for cls in FILTERS:
            pose, covariance = final_pose_and_covariance(cls, run)
            nees[cls].append(float(pose_nees(pose, run.true_poses[-1], covariance)))
    return {cls: np.array(values) for cls, values in nees.items()}


def test_nees_test_has_the_stated_power():
    """False alarm 1e-3 (two-sided); with 2000 runs (6000 degrees of freedom) a filter whose
    covariance is 10 % too small (true error covariance 1.1 P) fails with probability
    0.974, one 10 % too large (0.9 P) with 0.993 (and 1 / 1.1 P with 0.972)."""
    assert nees_power(NEES_RUNS, 1.0) == pytest.approx(NEES_FALSE_ALARM, rel=1e-6)
    assert round(nees_power(NEES_RUNS, 1.1), 3) == 0.974
    assert round(nees_power(NEES_RUNS, 0.9), 3) == 0.993
    assert round(nees_power(NEES_RUNS, 1 / 1.1), 3) == 0.972


@pytest.mark.parametrize("cls", FILTERS)
def test_nees_is_consistent(cls, final_nees):
    consistent, low, high = nees_test(final_nees[cls])
    print(
        f"{cls.__name__}: mean NEES {final_nees[cls].mean():.4f} over {NEES_RUNS} runs, "
        f"accepted in [{low:.4f}, {high:.4f}]"
    )
    assert consistent, (final_nees[cls].mean(), low, high)


@pytest.mark.parametrize("cls", FILTERS)
@pytest.mark.parametrize("scale", [1.1, 1 / 1.1])
def test_a_ten_percent_miscalibration_fails_the_nees_test(cls, scale, final_nees):
    """A filter told noise variances 1/scale times the true ones (P0, odometry and bearing
    alike) computes the same gains and estimates with its covariance scaled by 1/scale
    (test_miscalibrated_filter_scales_only_its_covariance), so its NEES on these runs is
    scale × the calibrated one: 10 % overconfident (scale 1.1) or underconfident fails."""
    consistent, _, _ = nees_test(scale * final_nees[cls])
    assert not consistent


@pytest.mark.parametrize("cls", FILTERS)
def test_miscalibrated_filter_scales_only_its_covariance(cls):
    """Scaling P0, Q and R by c leaves every EKF gain, hence every estimate, unchanged and
    scales P by c (no gate): checked by running the filter miscalibrated on a few runs."""
    rng = np.random.default_rng(11)
    c = 1 / 1.1
    for _ in range(5):
        run = make_run(rng, steps=NEES_STEPS, detect_every=1, phase=rng.uniform(0, 2 * np.pi))
        pose, covariance = final_pose_and_covariance(cls, run)
        run.initial_covariance = c * run.initial_covariance
        run.delta_covariance = c * run.delta_covariance
        run.bearing_sigma = np.sqrt(c) * run.bearing_sigma
        scaled_pose, scaled_covariance = final_pose_and_covariance(cls, run)
        np.testing.assert_allclose(scaled_pose, pose, rtol=0, atol=1e-12)
        np.testing.assert_allclose(scaled_covariance, c * covariance, rtol=1e-9, atol=0)


@pytest.mark.parametrize("cls", FILTERS)
def test_gate_rejects_an_outlier_and_leaves_the_state(cls):
    ekf = cls(LANDMARKS, START, P0, 1e-3, gate_probability=0.999)
    bearing = bearings_from_pose(START, LANDMARKS)[1]
    pose, covariance = ekf.pose_and_covariance()
    assert ekf.update(1, bearing + 0.5) is False
    np.testing.assert_array_equal(ekf.pose, pose)
    np.testing.assert_array_equal(ekf.pose_covariance, covariance)
    assert ekf.update(1, bearing + 1e-3) is True
    assert np.trace(ekf.pose_covariance) < np.trace(covariance)


@pytest.mark.parametrize("cls", FILTERS)
def test_innovation_is_wrapped(cls):
    start = np.array([0.3, 0.2, 0.1])
    bearing = bearings_from_pose(start, LANDMARKS)[0]
    a = cls(LANDMARKS, start, P0, 1e-3)
    b = cls(LANDMARKS, start, P0, 1e-3)
    a.update(0, bearing + 1e-3)
    b.update(0, bearing + 1e-3 + 2 * np.pi)
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-12)


@pytest.mark.parametrize("cls", FILTERS)
def test_bad_input_raises_and_keeps_the_state(cls):
    ekf = cls(LANDMARKS, START, P0, 1e-3)
    pose, covariance = ekf.pose_and_covariance()
    cases = [
        (lambda: ekf.update(3, 0.1), "landmark index 3 is out of range"),
        (lambda: ekf.update(-1, 0.1), "landmark index -1 is out of range"),
        (lambda: ekf.update(1.0, 0.1), "landmark must be an integer index"),
        (lambda: ekf.update(0, np.nan), "bearing must be finite"),
        (lambda: ekf.update(0, "x"), "bearing must be a number"),
        (lambda: ekf.predict([0.01, np.inf, 0.0], np.eye(3) * 1e-8), "delta must be finite"),
        (lambda: ekf.predict([0.01, 0.0], np.eye(3) * 1e-8), r"delta must have shape \(\.\.\., 3\)"),
        (
            lambda: ekf.predict([0.01, 0.0, 0.0], [[1, 2, 0], [0, 1, 0], [0, 0, 1]]),
            "delta_covariance must be symmetric",
        ),
        (
            lambda: ekf.predict([0.01, 0.0, 0.0], np.diag([1e-8, -1e-6, 1e-8])),
            "delta_covariance must be symmetric and positive semidefinite",
        ),
        (lambda: ekf.predict([0.01, 0.0, 0.0], np.full((3, 3), np.nan)), "delta_covariance must be finite"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message):
            call()
        np.testing.assert_array_equal(ekf.pose, pose)
        np.testing.assert_array_equal(ekf.pose_covariance, covariance)


@pytest.mark.parametrize("program", [pose_filter.PoseEkf, angular_ekf.AngularEkf])
def test_the_programs_copy_is_every_field_and_shares_no_list(program):
    """The Python printing's copy() is the C's struct assignment: every field of the
    original, each list a new one (so stepping one leaves the other). Every field is given
    its own value first (a zero filter would hide a field the copy drops)."""
    original = program()
    for k, name in enumerate(program.__slots__):
        value = getattr(original, name)
        if isinstance(value, list):
            setattr(original, name, [type(v)(100 * k + i + 1) for i, v in enumerate(value)])
        else:
            setattr(original, name, type(value)(k + 1) + (0.5 if isinstance(value, float) else 0))
    twin = original.copy()
    assert type(twin) is program
    for name in program.__slots__:
        value = getattr(original, name)
        assert getattr(twin, name) == value and type(getattr(twin, name)) is type(value), name
        if isinstance(value, list):
            assert getattr(twin, name) is not value, name
            getattr(twin, name)[0] = -1
            assert value[0] != -1, name  # the original's list untouched


@pytest.mark.parametrize("cls", FILTERS)
def test_bad_construction_is_refused(cls):
    with pytest.raises(ValueError, match="pose_covariance must be symmetric and positive semidefinite"):
        cls(LANDMARKS, START, -P0, 1e-3)
    with pytest.raises(ValueError, match="bearing_sigma must be a positive finite number"):
        cls(LANDMARKS, START, P0, 0.0)
    with pytest.raises(ValueError, match="landmarks must be finite"):
        cls(LANDMARKS * np.nan, START, P0, 1e-3)


def test_angular_filter_reports_singular_geometry():
    """A start on the circle through the landmarks is refused. (A step cannot end there: it
    goes to pose mode first, and the filter keeps the triangulation of the state it holds,
    so no later step meets an untriangulable state.)"""
    lms = np.array([[0.0, 1.0], [-np.sqrt(0.75), -0.5], [np.sqrt(0.75), -0.5]])
    on_circle = np.array([np.cos(0.4), np.sin(0.4), 0.0])
    with pytest.raises(SingularGeometryError, match="circle through the landmarks"):
        AngularStateEKF(lms, on_circle, P0, 1e-3)


def test_angular_filter_needs_three_distinct_landmarks():
    with pytest.raises(ValueError, match="at least 3 landmarks, got 2"):
        AngularStateEKF(LANDMARKS[:2], START, P0, 1e-3)
    with pytest.raises(ValueError, match="landmarks must be distinct"):
        AngularStateEKF(LANDMARKS[[0, 0, 2]], START, P0, 1e-3)


def test_pose_filter_takes_any_number_of_landmarks():
    lms = np.vstack([LANDMARKS, [[5.0, 5.0]]])
    ekf = PoseEKF(lms, START, P0, 1e-3)
    assert ekf.update(3, bearings_from_pose(START, lms)[3]) is True


def test_a_predict_whose_covariance_overflows_is_refused_as_an_overflow():
    """A finite pose whose propagated covariance overflows (a step's covariance at 1.7e308):
    predict refuses it as an overflow, the filter unchanged (the Python program: the pose and
    the covariance are each checked, not either)."""
    landmarks = np.array([[4.0, 0.0], [0.0, 4.0], [-4.0, 0.0], [0.0, -4.0]])
    ekf = PoseEKF(landmarks, [0.3, 0.2, 0.1], np.diag([1e-4, 1e-4, 1e-5]), 1e-3, backend="python")
    before = ekf.pose_and_covariance()
    huge = np.array([[1.7e308, 1.7e308, 0.0], [1.7e308, 1.7e308, 0.0], [0.0, 0.0, 1.7e308]])
    with pytest.raises(ValueError, match="overflow"):
        ekf.predict([0.05, 0.0, 0.01], huge)
    after = ekf.pose_and_covariance()
    assert after[0].tobytes() == before[0].tobytes() and after[1].tobytes() == before[1].tobytes()
