"""Seeded runs of a robot moving with a constant twist, odometry at 100 Hz and one bearing
detection every few ticks (landmarks in turn), for the filter tests."""

import dataclasses

import numpy as np

from anglestate.generated.py import pose_ekf
from anglestate.runtime import bearings_from_pose

LANDMARKS = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
START = np.array([1.25, 0.0, np.pi / 2])
TWIST = np.array([0.5, 0.0, 0.4])  # m/s, m/s, rad/s: a circle of radius 1.25 m


@dataclasses.dataclass
class Run:
    true_poses: np.ndarray  # (steps + 1, 3), index 0 the start
    deltas: np.ndarray  # (steps, 3) measured odometry
    detections: dict  # step -> (landmark, bearing), after that step's predict
    delta_covariance: np.ndarray
    bearing_sigma: float
    initial_pose: np.ndarray
    initial_covariance: np.ndarray


def displacement(twist, dt):
    """Exact body-frame displacement of a constant twist over dt (SE(2) exponential)."""
    a, b, c = np.asarray(twist) * dt
    if c == 0:
        return np.array([a, b, 0.0])
    return np.array([(a * np.sin(c) - b * (1 - np.cos(c))) / c, (a * (1 - np.cos(c)) + b * np.sin(c)) / c, c])


def make_run(
    rng,
    steps=400,
    dt=0.01,
    detect_every=4,
    odometry_sigma=(2e-4, 2e-4, 2e-4),
    bearing_sigma=1e-3,
    initial_sigma=(0.02, 0.02, 0.01),
    noise=True,
):
    true_delta = displacement(TWIST, dt)
    delta_covariance = np.diag(np.square(odometry_sigma))
    initial_covariance = np.diag(np.square(initial_sigma))
    poses = [START]
    for _ in range(steps):
        poses.append(pose_ekf.pose_compose(poses[-1], true_delta)[0])
    poses = np.array(poses)
    deltas = np.tile(true_delta, (steps, 1))
    initial = START.copy()
    if noise:
        deltas = deltas + rng.multivariate_normal(np.zeros(3), delta_covariance, steps)
        initial = START + rng.multivariate_normal(np.zeros(3), initial_covariance)
    detections = {}
    for count, step in enumerate(range(detect_every - 1, steps, detect_every)):
        landmark = count % 3
        bearing = bearings_from_pose(poses[step + 1], LANDMARKS)[landmark]
        if noise:
            bearing += rng.normal(0.0, bearing_sigma)
        detections[step] = (landmark, float(bearing))
    return Run(poses, deltas, detections, delta_covariance, bearing_sigma, initial, initial_covariance)


def run_filter(cls, run, **options):
    """Estimates (steps + 1, 3) and covariances (steps + 1, 3, 3), index 0 the start."""
    ekf = cls(LANDMARKS, run.initial_pose, run.initial_covariance, run.bearing_sigma, **options)
    poses, covariances = [ekf.pose], [ekf.pose_covariance]
    for step, delta in enumerate(run.deltas):
        ekf.predict(delta, run.delta_covariance)
        if step in run.detections:
            ekf.update(*run.detections[step])
        pose, covariance = ekf.pose_and_covariance()
        poses.append(pose)
        covariances.append(covariance)
    return np.array(poses), np.array(covariances)
