"""The peers of issue 15 (experiment/peers.py): the iterated pose EKF and the pose UKF track
noise-free runs (the heading through ±π included), the IEKF with one iteration is the pose
EKF, and the UKF is filterpy's UnscentedKalmanFilter step by step (where filterpy, the
bench extra, is installed)."""

import dataclasses
import math

import numpy as np
import pytest

from anglestate.experiment import comparison, peers, simulator
from anglestate.experiment.scenario import default_scenario
from anglestate.runtime.filters import PoseEKF
from anglestate.runtime.triangulation import bearings_from_pose, wrap_angle

LINE = {"type": "line", "speed": 1.5, "heading": "tangent", "start": (-2.5, -1.0), "end": (2.5, 1.5)}
CIRCLE = {"type": "circle", "speed": 1.0, "heading": "tangent", "center": (0.0, 0.0), "size": 1.5}


def _noise_free(scenario):
    scenario = dataclasses.replace(
        scenario,
        noise_gain=0.0,
        noise_floor=1e-16,
        wheel_radius_error=(0.0,) * len(scenario.wheel_radius_error),
        sensor_sigma=1e-9,
        initial_sigma=(1e-9, 1e-9, 1e-9),
    )
    run = simulator.simulate_run(scenario, 0)
    run.initial_pose = run.true_poses[0].copy()
    run.detection_bearings = run.true_detection_bearings.copy()
    return scenario, run


@pytest.mark.parametrize(
    "scenario",
    [
        dataclasses.replace(default_scenario(), trajectory=LINE),
        dataclasses.replace(default_scenario(), trajectory=CIRCLE),  # the heading crosses ±π
        dataclasses.replace(  # a mounted laser, four landmarks
            default_scenario(),
            trajectory=LINE,
            mount=(0.2, -0.1, 0.6),
            landmarks=default_scenario().landmarks + ((1.0, 3.0),),
        ),
    ],
    ids=["line", "circle", "mounted-four"],
)
@pytest.mark.parametrize("cls", [peers.IteratedPoseEKF, peers.PoseUKF], ids=["iekf", "ukf"])
def test_peers_track_a_noise_free_run(cls, scenario):
    scenario, run = _noise_free(scenario)
    track = comparison._filter_track(cls, scenario, run)
    error = track.poses - run.true_poses
    error[:, 2] = wrap_angle(error[:, 2])
    assert np.isfinite(error).all()
    assert np.abs(error[:, :2]).max() < 1e-6 and np.abs(error[:, 2]).max() < 1e-6
    if scenario.trajectory is CIRCLE:
        assert np.abs(np.diff(run.true_poses[:, 2])).max() > 6  # it did wrap


def test_iekf_with_one_iteration_is_the_pose_ekf():
    scenario = default_scenario()
    run = simulator.simulate_run(scenario, 3)
    one = comparison._filter_track(lambda *a, **k: peers.IteratedPoseEKF(*a, iterations=1, **k), scenario, run)
    ekf = comparison._filter_track(PoseEKF, scenario, run)
    np.testing.assert_allclose(one.poses, ekf.poses, rtol=0, atol=1e-12)
    np.testing.assert_allclose(one.covariances, ekf.covariances, rtol=1e-12, atol=1e-20)


def test_iekf_iterates_where_the_bearing_is_nonlinear():
    """From 0.3 m off, the first update's Gauss-Newton steps change the pose (more than one
    iteration) and end on a pose whose bearing residual is smaller than the EKF's."""
    landmarks = np.array(default_scenario().landmarks)
    truth = np.array([0.5, 0.2, 0.3])
    start = truth + np.array([0.3, -0.3, 0.2])
    p0 = np.diag([0.09, 0.09, 0.04])
    z = float(bearings_from_pose(truth[None], landmarks)[0, 0])
    iekf = peers.IteratedPoseEKF(landmarks, start, p0, 1e-3)
    ekf = PoseEKF(landmarks, start, p0, 1e-3)
    assert iekf.update(0, z) and ekf.update(0, z)
    assert iekf.last_iterations > 2
    residual = [abs(wrap_angle(z - bearings_from_pose(f.pose[None], landmarks)[0, 0])) for f in (iekf, ekf)]
    assert residual[0] < residual[1]


def _filterpy_ukf(scenario, run):
    """filterpy's UnscentedKalmanFilter on the run, set up as PoseUKF (Merwe points alpha 1,
    beta 2, kappa 0; circular means; wrapped residuals and state addition; Q = G Σ Gᵀ at the
    prior mean; fresh sigma points of (x, P) before each update, as PoseUKF draws them);
    the pose after every tick."""
    kalman = pytest.importorskip("filterpy.kalman")
    from anglestate.generated.py import registry

    compose = registry.scalar_kernel("pose_compose")
    landmarks = np.array(scenario.landmarks)

    def fx(x, dt, delta):
        return np.array(compose(list(x), list(delta))[0])

    def hx(x, landmark):
        return bearings_from_pose(np.asarray(x)[None], landmarks[landmark][None])[0]

    def z_mean(sigmas, wm):
        return np.array([math.atan2(wm @ np.sin(sigmas[:, 0]), wm @ np.cos(sigmas[:, 0]))])

    def add(x, dx):
        out = x + dx
        out[2] = wrap_angle(out[2])
        return out

    points = kalman.MerweScaledSigmaPoints(3, alpha=1.0, beta=2.0, kappa=0.0, subtract=peers.pose_residual)
    ukf = kalman.UnscentedKalmanFilter(
        dim_x=3,
        dim_z=1,
        dt=1.0,
        hx=hx,
        fx=fx,
        points=points,
        x_mean_fn=peers.circular_pose_mean,
        z_mean_fn=z_mean,
        residual_x=peers.pose_residual,
        residual_z=lambda a, b: wrap_angle(np.asarray(a) - np.asarray(b)),
        state_add=add,
    )
    ukf.x = run.initial_pose.copy()
    ukf.P = np.diag(np.square(scenario.initial_sigma))
    ukf.R = np.array([[scenario.sensor_sigma**2]])
    by_tick = np.searchsorted(run.detection_ticks, np.arange(len(run.deltas) + 1))
    dt = run.times[1] - run.times[0]
    poses = [ukf.x.copy()]

    def predict(delta, sigma):
        g = np.array(compose(list(ukf.x), list(delta))[2]).reshape(3, 3)
        ukf.Q = g @ sigma @ g.T
        ukf.predict(delta=delta)

    for k in range(len(run.deltas)):
        twist, done = simulator.se2.log(run.deltas[k]), 0.0
        for m in range(by_tick[k], by_tick[k + 1]):
            s = min(max((run.detection_times[m] - run.times[k]) / dt, done), 1.0)
            predict(simulator.se2.exp((s - done) * twist), (s - done) * run.delta_covariances[k])
            ukf.sigmas_f = points.sigma_points(ukf.x, ukf.P)
            ukf.update(np.array([run.detection_bearings[m]]), landmark=int(run.detection_landmarks[m]))
            done = s
        delta = simulator.se2.exp((1.0 - done) * twist) if done else run.deltas[k]
        predict(delta, (1.0 - done) * run.delta_covariances[k])
        poses.append(ukf.x.copy())
    return np.array(poses), ukf.P


def test_pose_ukf_is_filterpys_unscented_kalman_filter():
    scenario = dataclasses.replace(default_scenario(), duration=3.0, gate_probability=None)
    run = simulator.simulate_run(scenario, 2)
    reference, final_covariance = _filterpy_ukf(scenario, run)
    track = comparison._filter_track(peers.PoseUKF, scenario, run)
    difference = track.poses - reference
    difference[:, 2] = wrap_angle(difference[:, 2])
    assert np.abs(difference).max() < 1e-10
    np.testing.assert_allclose(track.covariances[-1], final_covariance, rtol=1e-8, atol=1e-18)
    # and it is not trivially so: the pose EKF differs from it by far more than that
    ekf = comparison._filter_track(PoseEKF, scenario, run)
    assert np.abs(ekf.poses - reference)[:, :2].max() > 1e-9
