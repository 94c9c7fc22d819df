"""Angular-state EKF and pose EKF: exact tracking without noise, NEES consistency over
100 Monte Carlo runs, gating, and clear errors that leave the filter as it was."""

import numpy as np
import pytest
from filter_runs import LANDMARKS, START, make_run, run_filter

from anglestate.runtime import bearings_from_pose, wrap_angle
from anglestate.runtime.consistency import nees_bounds, pose_nees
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


@pytest.fixture(scope="module")
def monte_carlo_nees():
    rng = np.random.default_rng(20261212)
    runs = 100
    nees = {cls: [] for cls in FILTERS}
    for _ in range(runs):
        run = make_run(rng)
        for cls in FILTERS:
            estimates, covariances = run_filter(cls, run)
            nees[cls].append(pose_nees(estimates, run.true_poses, covariances))
    return runs, {cls: np.mean(values, axis=0) for cls, values in nees.items()}


@pytest.mark.parametrize("cls", FILTERS)
def test_average_nees_inside_95_percent_bounds(cls, monte_carlo_nees):
    runs, average = monte_carlo_nees
    low, high = nees_bounds(runs, 3, 0.95)
    inside = np.mean((average[cls] >= low) & (average[cls] <= high))
    print(
        f"{cls.__name__}: averaged NEES inside [{low:.3f}, {high:.3f}] at {inside:.1%} of "
        f"{len(average[cls])} steps, mean {average[cls].mean():.3f}"
    )
    assert inside >= 0.90


def test_an_overconfident_filter_fails_the_nees_test():
    """The NEES test can fail: the same runs with odometry noise under-reported 100×."""
    rng = np.random.default_rng(7)
    values = []
    for _ in range(30):
        run = make_run(rng)
        run.delta_covariance = run.delta_covariance / 100
        estimates, covariances = run_filter(PoseEKF, run)
        values.append(pose_nees(estimates, run.true_poses, covariances))
    low, high = nees_bounds(30, 3, 0.95)
    average = np.mean(values, axis=0)
    assert np.mean((average >= low) & (average <= high)) < 0.5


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
            "delta_covariance must be positive semidefinite",
        ),
        (lambda: ekf.predict([0.01, 0.0, 0.0], np.full((3, 3), np.nan)), "delta_covariance must be finite"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message):
            call()
        np.testing.assert_array_equal(ekf.pose, pose)
        np.testing.assert_array_equal(ekf.pose_covariance, covariance)


@pytest.mark.parametrize("cls", FILTERS)
def test_bad_construction_is_refused(cls):
    with pytest.raises(ValueError, match="pose_covariance must be positive semidefinite"):
        cls(LANDMARKS, START, -P0, 1e-3)
    with pytest.raises(ValueError, match="bearing_sigma must be a positive finite number"):
        cls(LANDMARKS, START, P0, 0.0)
    with pytest.raises(ValueError, match="landmarks must be finite"):
        cls(LANDMARKS * np.nan, START, P0, 1e-3)


def test_angular_filter_reports_singular_geometry():
    lms = np.array([[0.0, 1.0], [-np.sqrt(0.75), -0.5], [np.sqrt(0.75), -0.5]])
    on_circle = np.array([np.cos(0.4), np.sin(0.4), 0.0])
    with pytest.raises(SingularGeometryError, match="circle through the landmarks"):
        AngularStateEKF(lms, on_circle, P0, 1e-3)
    ekf = AngularStateEKF(lms, [0.2, 0.1, 0.0], P0, 1e-3)
    ekf._bearings = bearings_from_pose(on_circle, lms)  # no public way onto the circle: set the state
    covariance = ekf.bearing_covariance
    with pytest.raises(SingularGeometryError, match="cannot predict"):
        ekf.predict([0.01, 0.0, 0.0], np.eye(3) * 1e-8)
    np.testing.assert_array_equal(ekf.bearings, bearings_from_pose(on_circle, lms))
    np.testing.assert_array_equal(ekf.bearing_covariance, covariance)
    with pytest.raises(SingularGeometryError):
        _ = ekf.pose


def test_angular_filter_needs_three_distinct_landmarks():
    with pytest.raises(ValueError, match="exactly 3 landmarks"):
        AngularStateEKF(LANDMARKS[:2], START, P0, 1e-3)
    with pytest.raises(ValueError, match="landmarks must be distinct"):
        AngularStateEKF(LANDMARKS[[0, 0, 2]], START, P0, 1e-3)


def test_pose_filter_takes_any_number_of_landmarks():
    lms = np.vstack([LANDMARKS, [[5.0, 5.0]]])
    ekf = PoseEKF(lms, START, P0, 1e-3)
    assert ekf.update(3, bearings_from_pose(START, lms)[3]) is True
