"""Calibration states appended to both filters (derive/programs/calibration.py, issue 27).

The pose filter with the driven speed law's (a, T) is a plain EKF on the augmented state
(x, y, ψ, a, T): checked against one written here in NumPy from its definition (F_a =
[[F, G D], [0, I]], H_a = [h, 0], the Joseph form on the 5 × 5), both backends. The
angular-state filter carries the same states through its changes of variables (basis
switches, pose mode: tests/test_filter_backends.py runs both backends with them to the bit
over 50 seeds and across the circle); its estimates agree with the pose filter's. Without
states (or with none appended) each filter is the one without calibration, to the bit. The
states converge to the law that drove the robot.
"""

import copy

import numpy as np
import pytest
from test_c_filter_n import GATE_PROBABILITY, MOUNT, P0, SIGMA, _layout, _true_bearing

from anglestate.generated.py import registry
from anglestate.runtime import cbuild
from anglestate.runtime.calibration import SpeedLaw
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.filters import AngularStateEKF, PoseEKF

LAW = (1.05, 0.8)  # the robot drives a·v·(1 − T|ω|)
PRIOR = ([1.0, 0.0], [[0.1**2, 0.0], [0.0, 1.5**2]])
DT = 0.1
ODOMETRY = np.diag([4e-6, 4e-6, 1e-5])
STEPS = 600
BACKENDS = ["python", "c"] if cbuild.compiler() is not None else ["python"]

compose = registry.scalar_kernel("pose_compose")
MODEL = SpeedLaw()


def _drive(seed, n, steps=STEPS):
    """A robot commanded at v, ω (the odometry: the commanded displacements with noise)
    that drives the law's speed; one bearing a step from a laser at MOUNT."""
    rng = np.random.default_rng(seed)
    landmarks = _layout(rng, n, 2.5)
    truth = np.array([2.5, 0.0, np.pi / 2])
    start = truth + rng.normal(0.0, np.sqrt(np.diag(P0)))
    commands, detections = [], []
    for k in range(steps):
        v, w = 0.5, 0.2 + 0.3 * np.sin(0.05 * k)
        commanded = np.array([v * DT * np.sinc(w * DT / 2 / np.pi) * np.cos(w * DT / 2),
                              v * DT * np.sinc(w * DT / 2 / np.pi) * np.sin(w * DT / 2), w * DT])  # fmt: skip
        driven, _, _ = MODEL.step(commanded.tolist(), [0.0] * 9, abs(w), LAW)
        truth = np.array(compose(truth, driven)[0])
        commands.append((commanded + rng.normal(0.0, np.sqrt(np.diag(ODOMETRY))), abs(w)))
        j = int(rng.integers(0, n))
        detections.append((j, _true_bearing(truth, MOUNT, landmarks[j]) + rng.normal(0.0, SIGMA)))
    return landmarks, start, commands, detections, truth


def _filter(cls, landmarks, start, backend, calibrated=True):
    ekf = cls(landmarks, start, P0, SIGMA, mount=MOUNT, gate_probability=GATE_PROBABILITY, backend=backend)
    if calibrated:
        ekf.set_calibration(*PRIOR)
    return ekf


def _step(ekf, command, rate, calibrated=True):
    values = ekf.calibration if len(ekf.calibration) else PRIOR[0]
    delta, sigma, jacobian = MODEL.step(command.tolist(), ODOMETRY.reshape(9).tolist(), rate, values)
    if calibrated:
        ekf.predict_calibrated(delta, np.reshape(sigma, (3, 3)), jacobian)
    else:
        ekf.predict(delta, np.reshape(sigma, (3, 3)))
    return delta, sigma, jacobian


class AugmentedEKF:
    """The pose EKF on (x, y, ψ, c) from its definition, in NumPy."""

    def __init__(self, landmarks, start, gate):
        self.landmarks, self.gate = landmarks, gate
        self.x = np.concatenate([start, PRIOR[0]])
        self.p = np.zeros((5, 5))
        self.p[:3, :3], self.p[3:, 3:] = P0, PRIOR[1]

    def predict(self, delta, sigma, jacobian):
        pose, f, g = (np.array(v) for v in compose(self.x[:3], delta))
        f, g = f.reshape(3, 3), g.reshape(3, 3)
        fa = np.eye(5)
        fa[:3, :3], fa[:3, 3:] = f, g @ np.array(jacobian)
        ga = np.zeros((5, 3))
        ga[:3] = g
        self.x[:3] = pose
        self.p = fa @ self.p @ fa.T + ga @ np.reshape(sigma, (3, 3)) @ ga.T

    def update(self, index, bearing):
        predicted, row = registry.scalar_kernel("mounted_bearing")(self.x[:3], self.landmarks[index], MOUNT)
        h = np.concatenate([row, [0.0, 0.0]])
        nu = np.angle(np.exp(1j * (bearing - predicted)))
        s = h @ self.p @ h + SIGMA**2
        if nu * nu / s > self.gate:
            return False
        k = self.p @ h / s
        a = np.eye(5) - np.outer(k, h)
        self.x = self.x + k * nu
        self.x[2] = np.angle(np.exp(1j * self.x[2]))
        self.p = a @ self.p @ a.T + SIGMA**2 * np.outer(k, k)
        return True


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_pose_filter_with_calibration_states_is_the_augmented_ekf(backend):
    landmarks, start, commands, detections, _ = _drive(3, 8)
    ekf = _filter(PoseEKF, landmarks, start, backend)
    reference = AugmentedEKF(landmarks, start, chi2_quantile(GATE_PROBABILITY, 1))
    worst = 0.0
    for (command, rate), (j, bearing) in zip(commands, detections):
        delta, sigma, jacobian = _step(ekf, command, rate)
        reference.predict(delta, sigma, jacobian)
        assert ekf.update(j, bearing) == reference.update(j, bearing)
        values, covariance, cross = ekf.calibration_state()
        pose, pose_covariance = ekf.pose_and_covariance()
        joint = np.block([[pose_covariance, cross], [cross.T, covariance]])
        worst = max(worst, np.abs(np.concatenate([pose, values]) - reference.x).max())
        assert np.allclose(joint, reference.p, rtol=1e-7, atol=1e-12 * np.abs(reference.p).max())
    assert worst < 1e-9


@pytest.mark.parametrize("n", [3, 8])
def test_the_angular_filter_carries_the_states_alike_in_both_backends_and_as_the_pose_filter(n):
    landmarks, start, commands, detections, truth = _drive(11, n)
    filters = [_filter(AngularStateEKF, landmarks, start, backend) for backend in BACKENDS]
    pose_filter = _filter(PoseEKF, landmarks, start, "python")
    for (command, rate), (j, bearing) in zip(commands, detections):
        for ekf in filters + [pose_filter]:
            _step(ekf, command, rate)
            ekf.update(j, bearing)
        states = [[a.tobytes() for a in ekf.calibration_state()] + [ekf.pose.tobytes()] for ekf in filters]
        assert all(state == states[0] for state in states[1:])
    values, covariance, _ = filters[0].calibration_state()
    reference, reference_covariance, _ = pose_filter.calibration_state()
    sigma = np.sqrt(np.diag(reference_covariance))
    assert np.all(np.abs(values - reference) < 0.2 * sigma), (values, reference, sigma)
    assert np.allclose(np.sqrt(np.diag(covariance)), sigma, rtol=0.1)


@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
def test_the_states_converge_to_the_law_that_drove_the_robot(cls):
    found = []
    for seed in range(5):
        landmarks, start, commands, detections, _ = _drive(20 + seed, 8, steps=1500)
        ekf = _filter(cls, landmarks, start, BACKENDS[-1])
        for (command, rate), (j, bearing) in zip(commands, detections):
            _step(ekf, command, rate)
            ekf.update(j, bearing)
        values, covariance, _ = ekf.calibration_state()
        sigma = np.sqrt(np.diag(covariance))
        assert np.all(sigma < np.sqrt(np.diag(PRIOR[1])) / 5)  # learned, not the prior
        found.append((values - LAW) / sigma)
    z = np.array(found)
    assert np.all(np.abs(z) < 4.0), z  # each within 4σ of the law
    assert np.mean(z**2) < 4.0, z  # and consistent on average (E z² = 1)


@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
@pytest.mark.parametrize("backend", BACKENDS)
def test_without_states_the_filter_is_the_one_without_calibration(cls, backend):
    landmarks, start, commands, detections, _ = _drive(7, 8, steps=200)
    plain = _filter(cls, landmarks, start, backend, calibrated=False)
    removed = _filter(cls, landmarks, start, backend)
    removed.set_calibration([], np.zeros((0, 0)))
    for (command, rate), (j, bearing) in zip(commands, detections):
        for ekf in (plain, removed):
            _step(ekf, command, rate, calibrated=False)
            ekf.update(j, bearing)
        assert plain.pose.tobytes() == removed.pose.tobytes()
        assert plain.pose_covariance.tobytes() == removed.pose_covariance.tobytes()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
def test_a_plain_predict_keeps_the_states_and_carries_their_cross_covariance(cls, backend):
    """With calibration states a plain predict leaves them and their covariance, moves
    their cross-covariance with the pose, and is predict_calibrated with D = 0 and Q_c = 0
    to the bit (both backends)."""
    landmarks, start, commands, detections, _ = _drive(5, 8, steps=50)
    ekf = _filter(cls, landmarks, start, backend)
    for (command, rate), (j, bearing) in zip(commands, detections):
        _step(ekf, command, rate)
        ekf.update(j, bearing)
    twin = copy.deepcopy(ekf) if backend == "python" else None
    before = ekf.calibration_state()
    ekf.predict([0.05, 0.0, 0.01], ODOMETRY)
    after = ekf.calibration_state()
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])
    assert not np.array_equal(before[2], after[2])  # cov(pose, c) moved with the pose
    if twin is not None:
        twin.predict_calibrated([0.05, 0.0, 0.01], ODOMETRY, np.zeros((3, 2)), np.zeros((2, 2)))
        assert ekf.pose.tobytes() == twin.pose.tobytes()
        assert ekf.pose_covariance.tobytes() == twin.pose_covariance.tobytes()
        assert all(a.tobytes() == b.tobytes() for a, b in zip(ekf.calibration_state(), twin.calibration_state()))


@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
@pytest.mark.parametrize(
    "call, message",
    [
        (lambda f: f.set_calibration([1.0, 0.0, 0.0, 0.0], np.eye(4)), "at most 3 calibration states"),
        (lambda f: f.set_calibration([[1.0]], np.eye(1)), "calibration values must be a vector"),
        (lambda f: f.set_calibration([np.nan], np.eye(1)), "calibration values must be finite"),
        (lambda f: f.set_calibration([1.0, 0.0], np.eye(3)), r"calibration covariance must have shape \(2, 2\)"),
        (lambda f: f.set_calibration([1.0, 0.0], [[1.0, 2.0], [2.0, 1.0]]), "must be symmetric and positive"),
        (lambda f: f.predict_calibrated([0.1, 0, 0], ODOMETRY, np.zeros((3, 3))), r"must have shape \(3, 2\)"),
        (lambda f: f.predict_calibrated([0.1, 0, 0], ODOMETRY, np.full((3, 2), np.nan)), "must be finite"),
        (lambda f: f.predict_calibrated([0.1, 0, 0], ODOMETRY, np.zeros((3, 2)), -np.eye(2)), "positive semidef"),
    ],
)
def test_bad_calibration_arguments_are_refused_naming_them(cls, call, message):
    landmarks, start, *_ = _drive(1, 8, steps=1)
    ekf = _filter(cls, landmarks, start, BACKENDS[-1])
    before = [a.tobytes() for a in ekf.calibration_state()] + [ekf.pose.tobytes()]
    with pytest.raises(ValueError, match=message):
        call(ekf)
    assert [a.tobytes() for a in ekf.calibration_state()] + [ekf.pose.tobytes()] == before
