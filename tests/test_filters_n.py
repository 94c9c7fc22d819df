"""Both filters over n landmarks with the laser mounted off the robot's centre: exact
tracking without noise while the visible set changes, the basis triplet switched before
its circle (never pose mode while another triplet is clear), the derived-bearing update
against the pose EKF's, NEES consistency, and the mount's checks.

The truth is written here in closed form (a circle at constant twist; the sensor pose
p ⊕ m and the bearings in numpy), not with the generated models the filters use."""

import numpy as np
import pytest

from anglestate.runtime import wrap_angle
from anglestate.runtime.all_bearings import AllBearingsEKF
from anglestate.runtime.consistency import pose_nees
from anglestate.runtime.filters import AngularStateEKF, PoseEKF

MOUNT = (0.2, 0.05, 0.1)
FIELD_OF_VIEW = np.deg2rad(120.0)
TWIST = np.array([0.5, 0.0, 0.25])  # m/s, m/s, rad/s: a circle of radius 2 m
RADIUS = TWIST[0] / TWIST[2]
DT = 0.01
FILTERS = [AngularStateEKF, PoseEKF, AllBearingsEKF]


def layout(n, seed=0):
    """n landmarks on a jittered ellipse around the robot's circle."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False) + 0.3
    return np.c_[6.0 * np.cos(angles), 5.0 * np.sin(angles)] + rng.normal(0.0, 0.5, (n, 2))


def true_pose(t):
    angle = TWIST[2] * np.asarray(t, dtype=float)
    return np.stack([RADIUS * np.cos(angle), RADIUS * np.sin(angle), wrap_angle(angle + np.pi / 2)], axis=-1)


def sensor_pose(pose, mount=MOUNT):
    """s = p ⊕ m, written out."""
    x, y, psi = pose
    c, s = np.cos(psi), np.sin(psi)
    return np.array([x + c * mount[0] - s * mount[1], y + s * mount[0] + c * mount[1], psi + mount[2]])


def sensor_bearings(pose, landmarks, mount=MOUNT):
    s = sensor_pose(pose, mount)
    return wrap_angle(np.arctan2(landmarks[:, 1] - s[1], landmarks[:, 0] - s[0]) - s[2])


def displacement(dt):
    a, b, c = TWIST * dt
    return np.array([(a * np.sin(c) - b * (1 - np.cos(c))) / c, (a * (1 - np.cos(c)) + b * np.sin(c)) / c, c])


def _error(estimate, truth):
    error = np.asarray(estimate) - truth
    error[..., 2] = wrap_angle(error[..., 2])
    return error


def run(cls, landmarks, steps, rng=None, odometry_sigma=2e-4, bearing_sigma=1e-3, initial_sigma=0.02, every=3):
    """(filter, worst |error|, changes of the visible set, final NEES). Without rng no noise;
    a detection every ``every`` ticks, of the visible landmarks in turn."""
    noise = rng is not None
    q = np.full(3, odometry_sigma**2)
    p0 = np.diag(np.square([initial_sigma, initial_sigma, initial_sigma / 2]))
    start = true_pose(0.0)
    if noise:
        start = start + rng.multivariate_normal(np.zeros(3), p0)
    ekf = cls(landmarks, start, p0 if noise else p0 * 1e-10, bearing_sigma, mount=MOUNT)
    worst, changes, visible, turn = 0.0, 0, None, 0
    for step in range(1, steps + 1):
        delta = displacement(DT)
        if noise:
            delta = delta + rng.normal(0.0, odometry_sigma, 3)
        ekf.predict(delta, q if noise else q * 1e-10)
        truth = true_pose(step * DT)
        bearings = sensor_bearings(truth, landmarks)
        seen = tuple(np.flatnonzero(np.abs(bearings) < FIELD_OF_VIEW / 2))
        changes += seen != visible
        visible = seen
        if step % every == 0 and seen:
            j = seen[turn % len(seen)]
            turn += 1
            z = bearings[j] + (rng.normal(0.0, bearing_sigma) if noise else 0.0)
            ekf.update(int(j), float(z))
        worst = max(worst, float(np.abs(_error(ekf.pose, truth)).max()))
    pose, covariance = ekf.pose_and_covariance()
    return ekf, worst, changes - 1, float(pose_nees(pose, true_pose(steps * DT), covariance))


@pytest.mark.parametrize("cls", FILTERS)
def test_noise_free_n8_mounted_tracks_the_true_pose_while_the_visible_set_changes(cls):
    ekf, worst, changes, _ = run(cls, layout(8), 3000)
    assert changes >= 10
    assert worst < 1e-6


def test_the_basis_switches_before_its_circle_and_pose_mode_never_starts():
    """Drive straight across the circle of the start basis: the filter must leave that
    basis before the circle, for another triplet, and stay in the angular state."""
    landmarks = layout(8, seed=2)
    p0 = np.diag([0.05**2, 0.05**2, 0.02**2])
    start = np.array([0.0, 0.0, 0.0])
    ekf = AngularStateEKF(landmarks, start, p0, 1e-3, mount=MOUNT)
    first = ekf.basis
    a, b, c = landmarks[list(first)]
    # the circumcentre and radius of the start basis
    d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    ux = ((a @ a) * (b[1] - c[1]) + (b @ b) * (c[1] - a[1]) + (c @ c) * (a[1] - b[1])) / d
    uy = ((a @ a) * (c[0] - b[0]) + (b @ b) * (a[0] - c[0]) + (c @ c) * (b[0] - a[0])) / d
    centre, radius = np.array([ux, uy]), float(np.hypot(*(a - [ux, uy])))
    offset = start[:2] - centre
    inside = float(offset @ offset) < radius * radius
    if inside:  # any direction crosses it: along x, 1 m beyond the crossing
        direction = np.array([1.0, 0.0])
        b = float(direction @ offset)
        distance = -b + np.sqrt(b * b - (float(offset @ offset) - radius * radius)) + 1.0
    else:  # towards the centre, 0.5 m beyond the crossing
        direction = -offset / np.linalg.norm(offset)
        distance = np.linalg.norm(offset) - radius + 0.5
    heading = float(np.arctan2(direction[1], direction[0]))
    ekf = AngularStateEKF(landmarks, [0.0, 0.0, heading], p0, 1e-3, mount=MOUNT)
    first = ekf.basis
    steps = int(distance / 0.005)
    pose = np.array([0.0, 0.0, heading])
    modes = set()
    for _ in range(steps):
        ekf.predict([0.005, 0.0, 0.0], np.full(3, 1e-12))
        pose = pose + [0.005 * np.cos(heading), 0.005 * np.sin(heading), 0.0]
        modes.add(ekf.mode)
        assert np.abs(_error(ekf.pose, pose)).max() < 1e-6
    on_first_circle = np.linalg.norm(pose[:2] - centre) - radius
    assert (on_first_circle > 0) == inside  # the path did cross the start basis's circle
    assert ekf.switches >= 1 and ekf.basis != first
    assert modes == {"bearings"}


def _derived_and_pose_updates(innovation):
    landmarks = layout(6, seed=1)
    pose = np.array([0.4, -0.3, 0.7])
    p0 = np.array([[4e-4, 1e-4, 2e-5], [1e-4, 3e-4, -1e-5], [2e-5, -1e-5, 1e-4]])
    angular = AngularStateEKF(landmarks, pose, p0, 2e-3, mount=MOUNT)
    other = next(j for j in range(6) if j not in angular.basis)
    reference = PoseEKF(landmarks, pose, p0, 2e-3, mount=MOUNT)
    z = float(sensor_bearings(pose, landmarks)[other]) + innovation
    assert angular.update(other, z) and reference.update(other, z)
    assert angular.last_nis == pytest.approx(reference.last_nis, rel=1e-9)
    covariance = reference.pose_covariance
    return (
        np.abs(angular.pose_covariance - covariance).max() / np.abs(covariance).max(),
        np.abs(_error(angular.pose, reference.pose)).max(),
    )


def test_a_derived_bearing_update_is_the_pose_ekfs_update_to_first_order():
    """With H = h_j J the update of a landmark outside the basis is the pose EKF's to first
    order: the same covariance at zero innovation (J P⁺ Jᵀ = C − C hᵀ h C / S), and
    differences that shrink like the innovation (covariance, J re-evaluated at the moved
    state) and like its square (pose, the triangulation's curvature)."""
    covariance_at_zero, pose_at_zero = _derived_and_pose_updates(0.0)
    assert covariance_at_zero < 1e-12 and pose_at_zero < 1e-15
    covariance_large, pose_large = _derived_and_pose_updates(1e-3)
    covariance_small, pose_small = _derived_and_pose_updates(1e-4)
    assert 0.0 < covariance_large < 1e-3 and 0.05 < covariance_small / covariance_large < 0.15
    assert 0.0 < pose_large < 1e-5 and 0.005 < pose_small / pose_large < 0.015


def test_three_landmarks_with_a_zero_mount_are_the_unmounted_filter_bit_for_bit():
    landmarks = layout(3)
    p0 = np.diag([1e-4, 1e-4, 1e-5])
    filters = [
        AngularStateEKF(landmarks, [0.3, 0.2, 0.1], p0, 1e-3),
        AngularStateEKF(landmarks, [0.3, 0.2, 0.1], p0, 1e-3, mount=(0.0, 0.0, 0.0)),
    ]
    rng = np.random.default_rng(5)
    for step in range(200):
        delta, z = rng.normal(0.0, 0.01, 3), float(rng.normal(0.0, 1.0))
        for ekf in filters:
            ekf.predict(delta, np.full(3, 1e-6))
            ekf.update(step % 3, z)
    np.testing.assert_array_equal(filters[0].pose_covariance, filters[1].pose_covariance)
    np.testing.assert_array_equal(filters[0].bearings, filters[1].bearings)


@pytest.mark.parametrize(("cls", "runs"), [(AngularStateEKF, 100), (PoseEKF, 100), (AllBearingsEKF, 30)])
def test_nees_over_independent_mounted_runs_is_consistent(cls, runs):
    """The final NEES of independent noisy runs (n = 8, the mount, a 120° field of view):
    their sum is χ² with 3·runs degrees of freedom; two-sided at 1e-3 false alarm (fewer
    runs of the all-bearings design, whose n×n steps cost four times more)."""
    from scipy import stats

    landmarks = layout(8)
    rng = np.random.default_rng(11)
    total = sum(run(cls, landmarks, 300, rng)[3] for _ in range(runs))
    dof = 3 * runs
    assert stats.chi2.ppf(5e-4, dof) <= total <= stats.chi2.ppf(1 - 5e-4, dof), total / runs


@pytest.mark.parametrize("cls", FILTERS)
@pytest.mark.parametrize(
    ("mount", "message"),
    [
        ((0.1, 0.0), r"mount must have shape \(\.\.\., 3\)"),
        ((0.1, np.nan, 0.0), "mount must be finite"),
        ((0.1, 0.0, 1e17), r"mount\[2\] \(the yaw\) must be at most"),
        ("0.2", "mount must hold real numbers"),
    ],
)
def test_a_bad_mount_is_refused_by_name(cls, mount, message):
    with pytest.raises(ValueError, match=message):
        cls(layout(4), [0.0, 0.0, 0.0], np.eye(3) * 1e-4, 1e-3, mount=mount)


def test_the_design_comparison_runs_every_design_on_a_short_warehouse():
    import dataclasses

    from anglestate.experiment import designs
    from anglestate.experiment.scenario import embedded_scenario

    table = designs.compare(dataclasses.replace(embedded_scenario("warehouse"), duration=4.0), 2)
    assert set(table) == {"triplet", "all", "pose"}
    reference = table["pose"]["position_rmse_m"]
    for row in table.values():
        assert row["lost"] == 0 and row["us_per_tick"] > 0
        assert 0.0 < row["position_rmse_m"] < 0.02
        assert abs(row["position_rmse_m"] - reference) < 0.2 * reference


def test_a_bad_start_keeps_the_angular_state_and_converges_in_every_run():
    """The paper's claim: from 0.3 m and 0.2 rad off, the angular state converges (the pose
    EKF does not). A large covariance alone must not send the filter to pose mode far from
    the circle (it did, before the clearance took the sensor's own resolution: 3 of these
    20 runs then stayed 25-30 mm off, the pose EKF's lock-out behind its gate)."""
    from anglestate.experiment.comparison import _filter_track
    from anglestate.experiment.scenario import embedded_scenario
    from anglestate.experiment.simulator import simulate_run

    scenario = embedded_scenario("bad-start")
    worst = 0.0
    for index in range(20):
        run = simulate_run(scenario, index)
        made = []

        def make(*args, **kwargs):
            made.append(AngularStateEKF(*args, **kwargs))
            return made[-1]

        track = _filter_track(make, scenario, run)
        error = _error(track.poses, run.true_poses)[len(run.times) // 2 :]  # the second half
        worst = max(worst, float(np.sqrt(np.mean(np.hypot(error[:, 0], error[:, 1]) ** 2))))
        assert made[-1].mode == "bearings"
    assert worst < 2e-3, worst


def test_a_filter_that_refuses_a_step_stops_there_and_the_rest_of_the_run_counts_as_lost():
    """experiment.comparison: a step the filter refuses (runtime.status raises ValueError)
    ends its track at that tick with the reason, instead of ending the whole experiment."""
    from anglestate.experiment.comparison import _filter_track
    from anglestate.experiment.scenario import embedded_scenario
    from anglestate.experiment.simulator import simulate_run

    scenario = embedded_scenario("default")
    run = simulate_run(scenario, 0, duration=2.0)
    refused = len(run.detection_ticks) // 2  # the detection whose update is refused
    tick = int(run.detection_ticks[refused])

    class Refusing(PoseEKF):
        updates = 0

        def update(self, landmark, bearing, sigma=None):
            if self.updates == refused:
                raise ValueError("update would leave the covariance indefinite (ANGLESTATE_ERR_INDEFINITE)")
            self.updates += 1
            return super().update(landmark, bearing, sigma)

    track = _filter_track(Refusing, scenario, run)
    assert track.stopped == f"tick {tick}: update would leave the covariance indefinite (ANGLESTATE_ERR_INDEFINITE)"
    assert np.isfinite(track.poses[: tick + 1]).all() and np.isnan(track.poses[tick + 1 :]).all()
    assert _filter_track(PoseEKF, scenario, run).stopped is None


def test_the_all_bearings_filter_without_a_mount_starts_where_it_is_told():
    """AllBearingsEKF with no mount (the robot is the sensor): its pose and covariance at
    the start are the ones given, through the bearings of four landmarks and back."""
    landmarks = np.array([[4.0, 0.0], [0.0, 4.0], [-4.0, 0.0], [0.0, -4.0]])
    p0 = np.diag([1e-4, 2e-4, 1e-5])
    pose, covariance = AllBearingsEKF(landmarks, [0.3, 0.2, 0.1], p0, 1e-3).pose_and_covariance()
    assert pose.dtype == float and covariance.shape == (3, 3)
    assert np.allclose(pose, [0.3, 0.2, 0.1], atol=1e-9)
    assert np.allclose(covariance, p0, rtol=1e-6, atol=1e-12)
