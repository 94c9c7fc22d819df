"""Benchmark inputs: the Pierlot layout with random poses, and a filter run.

Triangulation (docs/references.md, Pierlot & Van Droogenbroeck 2014): beacons (0, 1),
(−0.866, −0.5), (0.866, −0.5); positions uniform in [−2, 2]²; here the heading is uniform
in (−π, π] too (the paper used heading 0), and the bearings are precomputed.

Filter: a robot on a circle of radius 1.25 m (0.5 m/s, 0.4 rad/s) among landmarks
(0, 4), (−3.5, −2), (3.5, −2); odometry at 100 Hz with noise, and one bearing detection
after every prediction (landmarks in turn), so a step is one predict and one update.
The mounted runs (MountedFilterRun) drive the same robot among 3, 8 or 32 landmarks with the
laser at FILTER_MOUNT on it.
"""

import numpy as np

from ..generated.py import pose_ekf, registry
from ..runtime.triangulation import bearings_from_pose

PIERLOT_LANDMARKS = np.array([[0.0, 1.0], [-0.866, -0.5], [0.866, -0.5]])

FILTER_LANDMARKS = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
FILTER_START = np.array([1.25, 0.0, np.pi / 2])
FILTER_TWIST = np.array([0.5, 0.0, 0.4])
FILTER_DT = 0.01
ODOMETRY_SIGMA = np.array([2e-4, 2e-4, 2e-4])
BEARING_SIGMA = 1e-3
INITIAL_SIGMA = np.array([0.02, 0.02, 0.01])


def pierlot_inputs(n, seed=20140601):
    """(bearings (n, 3), landmarks (3, 2), poses (n, 3)) on the Pierlot layout."""
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(-2.0, 2.0, n), rng.uniform(-2.0, 2.0, n), rng.uniform(-np.pi, np.pi, n)])
    bearings = bearings_from_pose(poses, PIERLOT_LANDMARKS)
    return np.ascontiguousarray(bearings), PIERLOT_LANDMARKS.copy(), poses


def _displacement(twist, dt):
    a, b, c = np.asarray(twist) * dt
    return np.array([(a * np.sin(c) - b * (1 - np.cos(c))) / c, (a * (1 - np.cos(c)) + b * np.sin(c)) / c, c])


def step_covariances(deltas, true_delta):
    """Each step's own Σ_Δ (steps, 3, 3): diag(ODOMETRY_SIGMA²) scaled by the squared ratio of
    the step's measured travel to the true one, as odometry noise grows with the distance.
    A filter is handed a new Σ_Δ every step in use (the localizer computes one per part), so
    a shortcut that skips the checks of a Σ_Δ equal to the last one never applies; with one
    constant Σ_Δ the hand-written C filters of 6395f2f took that shortcut and these rows
    measured it instead of the step."""
    travel = np.hypot(deltas[:, 0], deltas[:, 1]) / np.hypot(true_delta[0], true_delta[1])
    return np.diag(ODOMETRY_SIGMA**2)[None] * (travel**2)[:, None, None]


class FilterRun:
    """A seeded run: deltas (steps, 3), detections [(landmark, bearing)] one per step."""

    def __init__(self, steps, seed=20090101):
        rng = np.random.default_rng(seed)
        true_delta = _displacement(FILTER_TWIST, FILTER_DT)
        self.delta_covariance = np.diag(ODOMETRY_SIGMA**2)
        self.initial_covariance = np.diag(INITIAL_SIGMA**2)
        self.bearing_sigma = BEARING_SIGMA
        self.landmarks = FILTER_LANDMARKS.copy()
        self.initial_pose = FILTER_START + rng.normal(0.0, INITIAL_SIGMA)
        pose = FILTER_START.copy()
        deltas, detections = [], []
        for step in range(steps):
            pose = pose_ekf.pose_compose(pose, true_delta)[0]
            deltas.append(true_delta + rng.normal(0.0, ODOMETRY_SIGMA))
            landmark = step % 3
            bearing = bearings_from_pose(pose, FILTER_LANDMARKS)[landmark] + rng.normal(0.0, BEARING_SIGMA)
            detections.append((landmark, float(bearing)))
        self.deltas = np.array(deltas)
        self.step_covariances = step_covariances(self.deltas, true_delta)
        self.detections = detections

    @property
    def steps(self):
        return len(self.deltas)

    def run(self, cls):
        """Construct a filter of class ``cls`` and run every predict + update."""
        ekf = cls(self.landmarks, self.initial_pose, self.initial_covariance, self.bearing_sigma)
        for delta, sigma, (landmark, bearing) in zip(self.deltas, self.step_covariances, self.detections):
            ekf.predict(delta, sigma)
            ekf.update(landmark, bearing)
        return ekf

    mount = np.zeros(3)

    def run_doubles(self):
        """The run as one run block of bench/c/harness.c's filter input: steps, count,
        landmarks, mount, pose, pose covariance, bearing sigma, delta covariance, then per
        step delta, landmark index, bearing."""
        head = np.concatenate(
            [
                [self.steps, len(self.landmarks)],
                self.landmarks.ravel(),
                self.mount,
                self.initial_pose,
                self.initial_covariance.ravel(),
                [self.bearing_sigma],
                self.delta_covariance.ravel(),
            ]
        )
        steps = np.column_stack([self.deltas, [d[0] for d in self.detections], [d[1] for d in self.detections]])
        return np.concatenate([head, steps.ravel()])

    def as_doubles(self):
        """This run alone as bench/c/harness.c's filter input."""
        return filter_input([self])


FILTER_MOUNT = np.array([0.2, 0.05, 0.1])
"""The laser's pose in the robot frame of the mounted filter runs (m, m, rad)."""


def filter_layout(count, seed=20261217):
    """count landmarks: the filter run's three for 3, else seeded uniform in [-6, 6]² m,
    none within 0.5 m of the robot's circle (radius 1.25 m) nor of another."""
    if count == 3:
        return FILTER_LANDMARKS.copy()
    rng = np.random.default_rng(seed + count)
    points = []
    while len(points) < count:
        p = rng.uniform(-6.0, 6.0, 2)
        if abs(np.hypot(*p) - 1.25) < 0.5 or any(np.hypot(*(p - q)) < 0.5 for q in points):
            continue
        points.append(p)
    return np.array(points)


class MountedFilterRun(FilterRun):
    """FilterRun's robot and odometry among ``count`` landmarks (filter_layout) seen by a
    laser at FILTER_MOUNT: the bearings are measured from the sensor pose pose ⊕ mount,
    one per step, landmarks in turn."""

    def __init__(self, steps, count, seed=20090101):
        rng = np.random.default_rng(seed)
        true_delta = _displacement(FILTER_TWIST, FILTER_DT)
        self.mount = FILTER_MOUNT.copy()
        self.delta_covariance = np.diag(ODOMETRY_SIGMA**2)
        self.initial_covariance = np.diag(INITIAL_SIGMA**2)
        self.bearing_sigma = BEARING_SIGMA
        self.landmarks = filter_layout(count)
        self.initial_pose = FILTER_START + rng.normal(0.0, INITIAL_SIGMA)
        compose = registry.scalar_kernel("pose_compose")  # plain floats: the same poses, faster
        poses, pose, step_delta = [], FILTER_START.tolist(), true_delta.tolist()
        for _ in range(steps):
            pose = list(compose(pose, step_delta)[0])
            poses.append(pose)
        self.deltas = true_delta + rng.normal(0.0, ODOMETRY_SIGMA, (steps, 3))
        self.step_covariances = step_covariances(self.deltas, true_delta)
        sensors = pose_ekf.pose_compose(np.array(poses), np.broadcast_to(self.mount, (steps, 3)))[0]
        landmarks = np.arange(steps) % count
        bearings = bearings_from_pose(sensors, self.landmarks)[np.arange(steps), landmarks]
        bearings = bearings + rng.normal(0.0, BEARING_SIGMA, steps)
        self.detections = [(int(k), float(b)) for k, b in zip(landmarks, bearings)]

    def run(self, cls):
        ekf = cls(self.landmarks, self.initial_pose, self.initial_covariance, self.bearing_sigma, mount=self.mount)
        for delta, sigma, (landmark, bearing) in zip(self.deltas, self.step_covariances, self.detections):
            ekf.predict(delta, sigma)
            ekf.update(landmark, bearing)
        return ekf


def filter_input(runs):
    """The runs as bench/c/harness.c's filter input (little-endian doubles): their number,
    then each run's block; run 0 is the anchor's (n = 3, no mount)."""
    return np.concatenate([[len(runs)], *(run.run_doubles() for run in runs)]).astype("<f8")
