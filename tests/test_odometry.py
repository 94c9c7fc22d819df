"""OmniwheelOdometry: kinematics, both sign conventions, covariance, input checks."""

import numpy as np
import pytest

from anglestate.runtime import consistency as cs
from anglestate.runtime.odometry import CONVENTIONS, OmniwheelOdometry

R_WHEEL, R_BASE = 0.03, 0.15
GAMMAS = (0.0, 0.4, -2.5, np.pi / 6)


def _alphas(gamma):
    return gamma + 2 * np.pi * np.arange(3) / 3


def _fd_jacobian(odometry, increments, h=1e-6):
    columns = []
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        columns.append((odometry.increment(increments + step)[0] - odometry.increment(increments - step)[0]) / (2 * h))
    return np.stack(columns, axis=1)


@pytest.mark.parametrize("gamma", GAMMAS)
def test_pure_rotation(gamma):
    odometry = OmniwheelOdometry(R_WHEEL, R_BASE, gamma)
    for dphi in (0.7, -0.2, 25.0):
        delta, covariance = odometry.increment([dphi] * 3)
        np.testing.assert_allclose(delta[:2], 0.0, atol=1e-15)
        assert delta[2] == pytest.approx(R_WHEEL * dphi / R_BASE, rel=1e-14)
    # A positive increment on every wheel turns the robot counter-clockwise...
    assert odometry.increment([1.0, 1.0, 1.0])[0][2] > 0
    # ...clockwise in the ROS 2 convention.
    ros2 = OmniwheelOdometry(R_WHEEL, R_BASE, gamma, convention="ros2")
    assert ros2.increment([1.0, 1.0, 1.0])[0][2] == pytest.approx(-R_WHEEL / R_BASE, rel=1e-14)


@pytest.mark.parametrize("gamma", GAMMAS)
def test_pure_translation_along_x(gamma):
    odometry = OmniwheelOdometry(R_WHEEL, R_BASE, gamma)
    distance = 0.4
    # r·Δφj = −sin αj·Δx for a straight move along the body x axis.
    increments = -np.sin(_alphas(gamma)) * distance / R_WHEEL
    np.testing.assert_allclose(odometry.wheel_rates([distance, 0.0, 0.0]), increments, rtol=1e-14, atol=1e-14)
    delta, _ = odometry.increment(increments)
    np.testing.assert_allclose(delta, [distance, 0.0, 0.0], atol=1e-15)
    ros2 = OmniwheelOdometry(R_WHEEL, R_BASE, gamma, convention="ros2")
    np.testing.assert_allclose(ros2.increment(increments)[0], [-distance, 0.0, 0.0], atol=1e-15)


def test_arc_matches_the_se2_exponential():
    odometry = OmniwheelOdometry(R_WHEEL, R_BASE, 0.3)
    u, v, w = 0.2, -0.1, 0.8
    delta, _ = odometry.increment(odometry.wheel_rates([u, v, w]))
    # Integrate the constant twist numerically in the start frame.
    steps = 20000
    x = y = psi = 0.0
    dt = 1.0 / steps
    for _ in range(steps):
        mid = psi + 0.5 * w * dt
        x += (u * np.cos(mid) - v * np.sin(mid)) * dt
        y += (u * np.sin(mid) + v * np.cos(mid)) * dt
        psi += w * dt
    np.testing.assert_allclose(delta, [x, y, psi], rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("gamma", GAMMAS)
def test_ros2_convention_is_the_negated_wheel_sign(gamma):
    rng = np.random.default_rng(5)
    ours = OmniwheelOdometry(R_WHEEL, R_BASE, gamma)
    ros2 = OmniwheelOdometry(R_WHEEL, R_BASE, gamma, convention="ros2")
    rates = rng.normal(size=(8, 3))
    np.testing.assert_allclose(ros2.twist(rates), -ours.twist(rates), rtol=1e-14, atol=1e-15)
    twists = rng.normal(size=(8, 3))
    np.testing.assert_allclose(ros2.wheel_rates(twists), -ours.wheel_rates(twists), rtol=1e-14)
    # ros2_controllers' omni_wheel_drive_controller, compute_robot_velocity(): rows
    # (sin θ, −cos θ, −R), θ = 2πi/3 + wheel_offset, V = A⁻¹·(r·φ̇).
    theta = _alphas(gamma)
    a = np.stack([np.sin(theta), -np.cos(theta), -np.full(3, R_BASE)], axis=1)
    expected = np.linalg.solve(a, (R_WHEEL * rates).T).T
    np.testing.assert_allclose(ros2.twist(rates), expected, rtol=1e-12, atol=1e-15)
    for increments in rng.normal(size=(5, 3)):
        d_ros2, c_ros2 = ros2.increment(increments)
        d_ours, c_ours = ours.increment(-increments)
        np.testing.assert_allclose(d_ros2, d_ours, rtol=1e-15, atol=1e-16)
        np.testing.assert_allclose(c_ros2, c_ours, rtol=1e-15, atol=1e-30)
        # Same wheel readings, opposite motion: the twist flips exactly.
        np.testing.assert_allclose(ros2.twist(increments), -ours.twist(increments), atol=1e-16)


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_twist_and_wheel_rates_are_inverse(convention):
    rng = np.random.default_rng(6)
    for gamma in GAMMAS:
        odometry = OmniwheelOdometry(R_WHEEL, R_BASE, gamma, convention=convention)
        twists = rng.normal(size=(4, 5, 3))
        np.testing.assert_allclose(odometry.twist(odometry.wheel_rates(twists)), twists, rtol=1e-12, atol=1e-14)
        rates = rng.normal(size=(10, 3))
        np.testing.assert_allclose(odometry.wheel_rates(odometry.twist(rates)), rates, rtol=1e-12, atol=1e-14)
        assert odometry.twist([1.0, 2.0, 3.0]).shape == (3,)


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_covariance_is_the_propagated_encoder_noise(convention):
    rng = np.random.default_rng(7)
    k, floor = 3e-4, 2e-8
    odometry = OmniwheelOdometry(R_WHEEL, R_BASE, 0.9, noise_gain=k, noise_floor=floor, convention=convention)
    for increments in [np.zeros(3), np.array([1.0, 1.0, 1.0]), *rng.normal(scale=3, size=(6, 3))]:
        delta, covariance = odometry.increment(increments)
        assert delta.shape == (3,) and covariance.shape == (3, 3)
        assert np.array_equal(covariance, covariance.T)
        assert np.linalg.eigvalsh(covariance).min() > 0
        jacobian = _fd_jacobian(odometry, increments)
        expected = jacobian @ np.diag(k * np.abs(increments) + floor) @ jacobian.T
        np.testing.assert_allclose(covariance, expected, rtol=1e-6, atol=1e-6 * np.abs(expected).max())
    # No noise, no covariance; the defaults are small but positive.
    silent = OmniwheelOdometry(R_WHEEL, R_BASE, noise_gain=0, noise_floor=0.0)
    assert not silent.increment([1.0, 2.0, 3.0])[1].any()
    default = OmniwheelOdometry(R_WHEEL, R_BASE)
    assert 0 < default.noise_gain < 1e-2 and 0 < default.noise_floor < 1e-4


def test_covariance_is_consistent_in_monte_carlo():
    """Noisy encoders: the displacement errors' NEES averages to 3 against Σ_Δ."""
    rng = np.random.default_rng(8)
    k, floor = 1e-4, 1e-8
    odometry = OmniwheelOdometry(R_WHEEL, R_BASE, 0.2, noise_gain=k, noise_floor=floor)
    increments = np.array([4.0, -1.0, 2.5])
    delta, covariance = odometry.increment(increments)
    sigma = np.sqrt(k * np.abs(increments) + floor)
    runs = 2000
    errors = np.array([odometry.increment(increments + sigma * rng.normal(size=3))[0] - delta for _ in range(runs)])
    average = cs.nees(errors, covariance).mean()
    low, high = cs.nees_bounds(runs, 3, 0.999)
    assert low < average < high


BAD_CONSTRUCTOR = [
    ({"wheel_radius": 0.0}, "wheel_radius"),
    ({"wheel_radius": -0.03}, "wheel_radius"),
    ({"wheel_radius": np.nan}, "wheel_radius"),
    ({"wheel_radius": np.inf}, "wheel_radius"),
    ({"wheel_radius": "big"}, "wheel_radius"),
    ({"base_radius": 0}, "base_radius"),
    ({"base_radius": -1.0}, "base_radius"),
    ({"base_radius": np.inf}, "base_radius"),
    ({"gamma": np.nan}, "gamma"),
    ({"gamma": -np.inf}, "gamma"),
    ({"gamma": None}, "gamma"),
    ({"noise_gain": -1e-6}, "noise_gain"),
    ({"noise_gain": np.nan}, "noise_gain"),
    ({"noise_floor": -1e-12}, "noise_floor"),
    ({"noise_floor": np.inf}, "noise_floor"),
    ({"convention": "ROS2"}, "convention"),
    ({"convention": None}, "convention"),
]


@pytest.mark.parametrize("change, name", BAD_CONSTRUCTOR)
def test_constructor_refuses_bad_arguments(change, name):
    arguments = {"wheel_radius": R_WHEEL, "base_radius": R_BASE, "gamma": 0.0}
    arguments.update(change)
    with pytest.raises(ValueError, match=name) as info:
        OmniwheelOdometry(**arguments)
    if name == "convention":
        assert "anglestate" in str(info.value) and "ros2" in str(info.value)
    else:
        assert str(change[name]) in str(info.value)  # the offending value is shown


@pytest.mark.parametrize(
    "increments",
    [
        [1.0, 2.0],
        [1.0, 2.0, 3.0, 4.0],
        [[1.0, 2.0]],
        [1.0, np.nan, 3.0],
        [np.inf, 0, 0],
        [1 + 1j, 0, 0],
        [True, False, True],
        ["a", "b", "c"],
        1.0,
        None,
        [[1, 2], [3]],
    ],
)
def test_increment_refuses_bad_increments(increments):
    odometry = OmniwheelOdometry(R_WHEEL, R_BASE)
    with pytest.raises(ValueError, match="wheel_angle_increments"):
        odometry.increment(increments)


def test_increment_takes_a_batch_of_intervals():
    odometry = OmniwheelOdometry(R_WHEEL, R_BASE, 0.3)
    batch = np.random.default_rng(3).normal(0.0, 0.2, (5, 3))
    deltas, covariances = odometry.increment(batch)
    assert deltas.shape == (5, 3) and covariances.shape == (5, 3, 3)
    for row, delta, covariance in zip(batch, deltas, covariances):
        one_delta, one_covariance = odometry.increment(row)
        np.testing.assert_array_equal(delta, one_delta)
        np.testing.assert_array_equal(covariance, one_covariance)


def test_kinematics_refuse_bad_inputs():
    odometry = OmniwheelOdometry(R_WHEEL, R_BASE)
    for bad in ([1.0, 2.0], [np.nan, 0.0, 0.0], ["x", "y", "z"]):
        with pytest.raises(ValueError, match="wheel_rates"):
            odometry.twist(bad)
        with pytest.raises(ValueError, match="twist"):
            odometry.wheel_rates(bad)


def test_accepts_integers_and_reports_its_parameters():
    odometry = OmniwheelOdometry(1, 2, 0, noise_gain=0, noise_floor=0, convention="ros2")
    delta, _ = odometry.increment(np.array([1, 1, 1]))
    assert delta[2] == pytest.approx(-0.5)
    assert "convention='ros2'" in repr(odometry)
    with pytest.raises(AttributeError):
        odometry.wheel_radius = 3.0
