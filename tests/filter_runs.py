"""Seeded runs of a robot moving with a constant twist, odometry at 100 Hz and one bearing
detection every few ticks (landmarks in turn), for the filter tests.

The truth comes from outside the generated models: the constant twist (0.5 m/s, 0.4 rad/s)
is a circle of radius 1.25 m about the origin, so the true pose at time t is written in
closed form (``true_pose``), the true odometry increment is the SE(2) exponential of the
twist (``displacement``, numpy here), and the true bearings are atan2 of the closed-form
pose (``true_bearings``). Neither the generated pose_compose that PoseEKF predicts with nor
the runtime's bearings_from_pose takes part."""

import dataclasses

import numpy as np

LANDMARKS = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
START = np.array([1.25, 0.0, np.pi / 2])
TWIST = np.array([0.5, 0.0, 0.4])  # m/s, m/s, rad/s: a circle of radius 1.25 m
RADIUS = TWIST[0] / TWIST[2]


def true_pose(t, phase=0.0):
    """Pose (..., 3) at time t on the circle, started at angle ``phase`` about the origin
    (phase 0: START), heading tangent to it, ψ wrapped to (−π, π]."""
    angle = phase + TWIST[2] * np.asarray(t, dtype=float)
    heading = np.angle(np.exp(1j * (angle + np.pi / 2)))
    return np.stack([RADIUS * np.cos(angle), RADIUS * np.sin(angle), heading], axis=-1)


def true_bearings(pose):
    """θi = atan2(yi − y, xi − x) − ψ, wrapped (numpy, written here)."""
    pose = np.asarray(pose, dtype=float)
    dx = LANDMARKS[:, 0] - pose[..., None, 0]
    dy = LANDMARKS[:, 1] - pose[..., None, 1]
    return np.angle(np.exp(1j * (np.arctan2(dy, dx) - pose[..., None, 2])))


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
    phase=0.0,
    noise_scale=1.0,
):
    """A run starting at ``phase`` on the circle (0: START). The filter is told the noise
    covariances built from the sigmas; the noise drawn has variances ``noise_scale`` times
    those (1: a calibrated filter)."""
    true_delta = displacement(TWIST, dt)
    delta_covariance = np.diag(np.square(odometry_sigma))
    initial_covariance = np.diag(np.square(initial_sigma))
    poses = true_pose(dt * np.arange(steps + 1), phase)
    deltas = np.tile(true_delta, (steps, 1))
    initial = poses[0].copy()
    root = np.sqrt(noise_scale)
    if noise:
        deltas = deltas + root * rng.multivariate_normal(np.zeros(3), delta_covariance, steps)
        initial = poses[0] + root * rng.multivariate_normal(np.zeros(3), initial_covariance)
    detections = {}
    for count, step in enumerate(range(detect_every - 1, steps, detect_every)):
        landmark = count % 3
        bearing = true_bearings(poses[step + 1])[landmark]
        if noise:
            bearing += root * rng.normal(0.0, bearing_sigma)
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


def final_pose_and_covariance(cls, run, **options):
    """The filter's pose and covariance after the whole run (no per-step pose: cheaper)."""
    ekf = cls(LANDMARKS, run.initial_pose, run.initial_covariance, run.bearing_sigma, **options)
    for step, delta in enumerate(run.deltas):
        ekf.predict(delta, run.delta_covariance)
        if step in run.detections:
            ekf.update(*run.detections[step])
    return ekf.pose_and_covariance()
