"""The filters' per-step path on plain floats (issue #14): the fast argument checks take
float64 arrays and lists of numbers and hand anything else, or anything wrong, to the full
checks, so every form of an argument gives the same state and every refusal the same
message; se2's one-row fast path is the batch path to the bit."""

import numpy as np
import pytest

from anglestate.runtime import AngularStateEKF, PoseEKF, se2

LANDMARKS = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
START = [1.25, 0.0, 1.5708]
P0 = np.diag([4e-4, 4e-4, 1e-4])


def _run(cls, delta, sigma, bearing):
    ekf = cls(LANDMARKS, START, P0, 1e-3, gate_probability=0.9999)
    for _ in range(5):
        ekf.predict(delta, sigma)
        ekf.update(1, bearing)
    return (
        (ekf.bearings if isinstance(ekf, AngularStateEKF) else ekf.pose).tobytes(),
        (ekf.bearing_covariance if isinstance(ekf, AngularStateEKF) else ekf.pose_covariance).tobytes(),
        ekf.last_nis,
    )


@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
def test_every_form_of_an_argument_gives_the_same_state(cls):
    bearing = float(np.arctan2(-2.0, -3.5 - 1.25) - 1.5708)
    want = _run(cls, np.array([0.01, 0.0, 0.002]), np.diag([1e-6, 1e-6, 1e-7]), bearing)
    forms = [
        ([0.01, 0, 0.002], [1e-6, 1e-6, 1e-7], np.float64(bearing)),
        ((0.01, 0.0, 0.002), np.array([1e-6, 1e-6, 1e-7]), bearing),
        (np.array([0.01, 0.0, 0.002]).tolist(), np.diag([1e-6, 1e-6, 1e-7]).tolist(), bearing),
        (np.array([[0.01, 0.0, 0.002]])[0], np.diag([1e-6, 1e-6, 1e-7]).astype(np.float64), np.array(bearing)),
    ]
    for delta, sigma, z in forms:
        assert _run(cls, delta, sigma, z) == want


@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
@pytest.mark.parametrize(
    ("delta", "sigma", "message"),
    [
        (np.array([np.nan, 0.0, 0.0]), np.eye(3) * 1e-8, "delta must be finite"),
        ([0.0, 0.0, 2e9], np.eye(3) * 1e-8, "delta[2] (the heading change) must be at most"),
        (["0.1", 0.0, 0.0], np.eye(3) * 1e-8, "delta must hold real numbers"),
        ([10**400, 0, 0], np.eye(3) * 1e-8, "delta must hold real numbers"),
        (
            [0.0, 0.0, 0.0],
            np.array([[1e-8, 1e-9, 0], [0, 1e-8, 0], [0, 0, 1e-8]]),
            "delta_covariance must be symmetric",
        ),
        ([0.0, 0.0, 0.0], np.diag([1e-8, -1e-8, 1e-8]), "delta_covariance must be symmetric and positive semidefinite"),
        ([0.0, 0.0, 0.0], np.array([1e-8, -1e-8, 1e-8]), "delta_covariance given as a diagonal"),
    ],
)
def test_refusals_keep_their_messages_and_leave_the_filter(cls, delta, sigma, message):
    ekf = cls(LANDMARKS, START, P0, 1e-3)
    before = ekf.pose.tobytes(), ekf.pose_covariance.tobytes()
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        ekf.predict(delta, sigma)
    assert (ekf.pose.tobytes(), ekf.pose_covariance.tobytes()) == before


def test_se2_one_row_is_the_batch_to_the_bit():
    rng = np.random.default_rng(7)
    deltas = np.concatenate([rng.normal(0.0, 0.05, (500, 3)), [[0.0, 0.0, 0.0], [0.01, 0.0, 1e-300]]])
    for delta in deltas:
        twist = se2.log(delta)
        assert twist.tobytes() == se2.log(delta[None])[0].tobytes()
        assert se2.exp(twist).tobytes() == se2.exp(twist[None])[0].tobytes()
