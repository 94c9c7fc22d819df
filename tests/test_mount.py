"""The sensor mount (runtime/mount.py over the generated mount module, derive/mount.py).

Round trips, the sensor odometry against the compositions it stands for, a zero mount
giving its input back to the bit, the scalar and NumPy paths agreeing, refused mounts,
and the symbolic identities behind the closed forms. The registry tests
(tests/test_registry.py) add finite differences, C and scalar against NumPy, and the
independent casadi references (derive/references/mount.py) of every mount spec.
"""

import math

import numpy as np
import pytest
import sympy as sp

from anglestate.derive import mount as model
from anglestate.derive.pose_ekf import compose
from anglestate.generated.py import registry
from anglestate.runtime import mount
from anglestate.runtime.triangulation import wrap_angle

SEED = 20261217
SAMPLES = 2000

pose_compose = registry.kernel("pose_compose")
mounted_bearing = registry.kernel("mounted_bearing")
mounted_bearing_scalar = registry.scalar_kernel("mounted_bearing")


def _poses(rng, n, extent=5.0):
    """Poses with x, y ~ U[±extent] m and headings in (−π, π]."""
    return np.column_stack([rng.uniform(-extent, extent, (n, 2)), wrap_angle(rng.uniform(-np.pi, np.pi, n))])


def _mounts(rng, n):
    """Mounts with mx, my ~ U[±0.5] m, mψ ~ U[±π]."""
    return np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


def _deltas(rng, n):
    return rng.normal(0.0, 0.3, (n, 3))


def _pose_error(a, b):
    """Largest |Δx|, |Δy| and wrapped |Δψ| over the rows."""
    difference = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    difference[..., 2] = wrap_angle(difference[..., 2])
    return float(np.abs(difference).max())


@pytest.fixture
def rng():
    return np.random.default_rng(SEED)


# ---- round trips and compositions --------------------------------------------------


def test_robot_to_sensor_to_robot_round_trips_to_1e_15(rng):
    poses, mounts = _poses(rng, SAMPLES), _mounts(rng, SAMPLES)
    sensors, _ = mount.sensor_pose(poses, mounts)
    back, _ = mount.robot_pose(sensors, mounts)
    assert _pose_error(back, poses) <= 1e-15
    again, _ = mount.sensor_pose(back, mounts)
    assert _pose_error(again, sensors) <= 1e-15


def test_the_jacobians_of_the_round_trip_are_inverse(rng):
    poses, mounts = _poses(rng, SAMPLES), _mounts(rng, SAMPLES)
    sensors, forward = mount.sensor_pose(poses, mounts)
    _, backward = mount.robot_pose(sensors, mounts)
    np.testing.assert_allclose(backward @ forward, np.broadcast_to(np.eye(3), forward.shape), rtol=0, atol=1e-15)


def test_sensor_odometry_moves_the_sensor_as_the_robot_moves(rng):
    """(p ⊕ Δ) ⊕ m == (p ⊕ m) ⊕ Δs: the sensor after the robot's move is where the sensor
    displacement takes the sensor."""
    poses, mounts, deltas = _poses(rng, SAMPLES), _mounts(rng, SAMPLES), _deltas(rng, SAMPLES)
    moved, _, _ = pose_compose(poses, deltas)
    after, _ = mount.sensor_pose(moved, mounts)
    sensors, _ = mount.sensor_pose(poses, mounts)
    displacement, _ = mount.sensor_displacement(deltas, mounts)
    predicted, _, _ = pose_compose(sensors, displacement)
    assert _pose_error(after, predicted) <= 1e-12
    np.testing.assert_array_equal(displacement[:, 2], deltas[:, 2])  # the turn passes unchanged


def _inverse(m):
    """m⁻¹ = (−R(−mψ)(mx, my), −mψ), written out here."""
    x, y, yaw = m
    c, s = math.cos(yaw), math.sin(yaw)
    return (-(c * x + s * y), -(c * y - s * x), -yaw)


def test_sensor_odometry_jacobian_is_the_chain_of_compositions(rng):
    """∂Δs/∂Δ against the product of pose_compose's Jacobians of m⁻¹ ⊕ (Δ ⊕ m), the
    chain runtime/mount.py computed before the mount was a generated module."""
    mounts, deltas = _mounts(rng, SAMPLES), _deltas(rng, SAMPLES)
    inverses = np.array([_inverse(m) for m in mounts.tolist()])
    moved, outer, _ = pose_compose(deltas, mounts)
    chained, _, inner = pose_compose(inverses, moved)
    displacement, jacobian = mount.sensor_displacement(deltas, mounts)
    assert _pose_error(displacement, chained) <= 1e-15
    np.testing.assert_allclose(jacobian, inner @ outer, rtol=0, atol=1e-15)


def test_robot_pose_is_the_composition_with_the_inverse_mount(rng):
    sensors, mounts = _poses(rng, SAMPLES), _mounts(rng, SAMPLES)
    inverses = np.array([_inverse(m) for m in mounts.tolist()])
    chained, chained_jacobian, _ = pose_compose(sensors, inverses)
    robot, jacobian = mount.robot_pose(sensors, mounts)
    assert _pose_error(robot, chained) <= 1e-15
    np.testing.assert_allclose(jacobian, chained_jacobian, rtol=0, atol=1e-15)


def test_the_mounted_bearing_is_the_bearing_from_the_sensor_pose(rng):
    poses, mounts = _poses(rng, SAMPLES, 1.0), _mounts(rng, SAMPLES)
    angle = rng.uniform(-np.pi, np.pi, SAMPLES)
    landmarks = rng.uniform(2.0, 5.0, (SAMPLES, 1)) * np.column_stack([np.cos(angle), np.sin(angle)])
    sensors, _ = mount.sensor_pose(poses, mounts)
    expected, _ = registry.kernel("bearing_to_landmark")(sensors, landmarks)
    bearing, jacobian = mounted_bearing(poses, landmarks, mounts)
    assert np.abs(wrap_angle(bearing - expected)).max() <= 1e-14
    assert np.all((bearing > -np.pi) & (bearing <= np.pi))
    assert jacobian.shape == (SAMPLES, 1, 3)


# ---- a zero mount --------------------------------------------------------------------


def _identity_flat():
    return tuple(np.eye(3).reshape(-1).tolist())


def test_a_zero_mount_gives_the_input_back_to_the_bit(rng):
    zero = np.zeros(3)
    poses, deltas = _poses(rng, SAMPLES), _deltas(rng, SAMPLES)
    sensors, jacobian = mount.sensor_pose(poses, zero)
    np.testing.assert_array_equal(sensors, poses)
    np.testing.assert_array_equal(jacobian, np.broadcast_to(np.eye(3), jacobian.shape))
    robots, jacobian = mount.robot_pose(poses, zero)
    np.testing.assert_array_equal(robots, poses)
    np.testing.assert_array_equal(jacobian, np.broadcast_to(np.eye(3), jacobian.shape))
    displacement, jacobian = mount.sensor_displacement(deltas, zero)
    np.testing.assert_array_equal(displacement, deltas)
    np.testing.assert_array_equal(jacobian, np.broadcast_to(np.eye(3), jacobian.shape))
    for pose, delta in zip(poses.tolist()[:200], deltas.tolist()[:200]):
        for function, value in (
            (mount.sensor_pose_floats, pose),
            (mount.robot_pose_floats, pose),
            (mount.sensor_displacement_floats, delta),
        ):
            out, jacobian = function(value, mount.ZERO_MOUNT)
            assert out == tuple(value) and jacobian == _identity_flat(), function.__name__


def test_a_zero_mount_leaves_an_unwrapped_turn_alone():
    delta = [0.01, -0.02, 7.5]  # more than 2π: the displacement's turn is never wrapped
    assert mount.sensor_displacement_floats(delta, mount.ZERO_MOUNT)[0] == tuple(delta)
    assert mount.sensor_displacement_floats(delta, (0.2, -0.1, 1.0))[0][2] == 7.5


def test_a_zero_mount_bearing_is_the_plain_bearing_to_the_bit(rng):
    poses = _poses(rng, SAMPLES, 1.0)
    angle = rng.uniform(-np.pi, np.pi, SAMPLES)
    landmarks = rng.uniform(2.0, 5.0, (SAMPLES, 1)) * np.column_stack([np.cos(angle), np.sin(angle)])
    plain = registry.kernel("bearing_to_landmark")(poses, landmarks)
    mounted = mounted_bearing(poses, landmarks, np.zeros(3))
    for want, got in zip(plain, mounted):
        np.testing.assert_array_equal(got, want)


# ---- the scalar and NumPy paths ------------------------------------------------------


def test_the_scalar_and_numpy_paths_are_bit_identical(rng):
    poses, mounts, deltas = _poses(rng, 500), _mounts(rng, 500), _deltas(rng, 500)
    mounts[:, 2] += 2 * np.pi * rng.integers(-2, 3, 500)  # unwrapped mount yaws
    batches = {
        mount.sensor_pose_floats: mount.sensor_pose(poses, mounts),
        mount.robot_pose_floats: mount.robot_pose(poses, mounts),
        mount.sensor_displacement_floats: mount.sensor_displacement(deltas, mounts),
    }
    for function, (values, jacobians) in batches.items():
        first = deltas if function is mount.sensor_displacement_floats else poses
        for k, (row, m) in enumerate(zip(first.tolist(), mounts.tolist())):
            value, jacobian = function(row, m)
            assert value == tuple(values[k].tolist()), (function.__name__, k)
            assert jacobian == tuple(jacobians[k].reshape(-1).tolist()), (function.__name__, k)
    landmarks = rng.uniform(-5.0, 5.0, (500, 2))
    bearings, rows = mounted_bearing(poses, landmarks, mounts)
    for k in range(500):
        bearing, row = mounted_bearing_scalar(poses[k].tolist(), landmarks[k].tolist(), mounts[k].tolist())
        assert bearing == bearings[k] and row == tuple(rows[k].reshape(-1).tolist()), k


def test_batches_broadcast_one_mount_over_many_poses(rng):
    poses, one = _poses(rng, 50), _mounts(rng, 1)[0]
    together, jacobians = mount.sensor_pose(poses, one)
    assert together.shape == (50, 3) and jacobians.shape == (50, 3, 3)
    for k in range(50):
        np.testing.assert_array_equal(together[k], mount.sensor_pose(poses[k], one)[0])


# ---- refused mounts ------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad",
    [
        [0.1, 0.2],
        [[0.1, 0.2, 0.3]],
        [0.1, float("nan"), 0.0],
        [0.1, 0.0, float("inf")],
        [0.0, 0.0, 2e9],
        ["0.1", "0.2", "0.3"],
        [True, False, True],
        [1j, 0.0, 0.0],
        [[0.1], [0.2, 0.3]],
        "mount",
    ],
)
def test_a_bad_mount_raises_a_value_error_naming_it(bad):
    with pytest.raises(ValueError, match="mount"):
        mount.checked_mount(bad)


@pytest.mark.parametrize("function", [mount.sensor_pose, mount.robot_pose, mount.sensor_displacement])
@pytest.mark.parametrize("bad", [[0.1, 0.2], np.zeros((4, 2)), ["a", "b", "c"], [True, True, False]])
def test_batches_refuse_a_bad_mount_naming_it(function, bad):
    with pytest.raises(ValueError, match="mount"):
        function(np.zeros(3), bad)


def test_a_good_mount_is_taken_as_floats():
    assert mount.checked_mount(None) == mount.ZERO_MOUNT
    assert mount.checked_mount(np.array([1, 2, 3])) == (1.0, 2.0, 3.0)
    assert mount.is_zero(mount.checked_mount([0, 0, 0])) and not mount.is_zero((0.0, 0.0, 1e-300))


# ---- the symbolic identities ---------------------------------------------------------


def _symbols(name):
    return list(sp.symbols(f"{name}_0:3", real=True))


def test_the_closed_forms_are_the_compositions():
    pose, mount_, delta = _symbols("p"), _symbols("m"), _symbols("d")
    assert all(model._vanishes(e) for e in compose(mount_, model.inverse(mount_)))
    assert all(model._vanishes(e) for e in compose(model.inverse(mount_), mount_))
    sensor = model.sensor_pose(pose, mount_)  # robot_pose checks its closed form on these expressions too
    assert all(model._vanishes(e) for e in model.robot_pose(sensor, mount_) - sp.Matrix(pose))
    displacement = model.sensor_displacement(delta, mount_)
    assert displacement[2] == delta[2]  # mψ cancels: the sensor turns by the robot's turn
    lhs = compose(compose(pose, delta), mount_)
    rhs = compose(model.sensor_pose(pose, mount_), displacement)
    assert all(model._vanishes(e) for e in lhs - rhs)
    assert all(sp.simplify(e) == 0 for e in model.robot_pose(sensor, mount_) - sp.Matrix(pose))  # by sympy alone


def test_vanishes_is_exact_on_the_pythagorean_identity_and_refuses_the_rest():
    a, b = sp.symbols("a b", real=True)
    assert model._vanishes(sp.sin(a + b) ** 2 + sp.cos(a + b) ** 2 - 1)
    assert not model._vanishes(sp.sin(a) ** 2 + sp.cos(b) ** 2 - 1)
    assert not model._vanishes(sp.sin(a) - a)


def test_a_wrong_closed_form_is_refused():
    mount_, delta = _symbols("m"), _symbols("d")
    with pytest.raises(ArithmeticError, match="sensor displacement"):
        model._require_equal(
            sp.Matrix(delta), compose(model.inverse(mount_), compose(delta, mount_)), "the sensor displacement"
        )


def test_the_mounted_bearing_is_measured_in_the_sensor_frame():
    pose, mount_, landmark = _symbols("p"), _symbols("m"), list(sp.symbols("l_0:2", real=True))
    value = model.mounted_bearing(pose, landmark, mount_)
    at = {pose[0]: 0.3, pose[1]: -0.2, pose[2]: 0.7, mount_[0]: 0.25, mount_[1]: 0.1, mount_[2]: -0.4}
    at.update({landmark[0]: 3.0, landmark[1]: 1.5})
    sensor = compose(pose, mount_).subs(at)
    direction = np.array([float(landmark[0].subs(at) - sensor[0]), float(landmark[1].subs(at) - sensor[1])])
    # the landmark's direction rotated into the sensor frame
    c, s = np.cos(float(sensor[2])), np.sin(float(sensor[2]))
    expected = np.arctan2(-s * direction[0] + c * direction[1], c * direction[0] + s * direction[1])
    assert abs(float(wrap_angle(float(value.subs(at)) - expected))) < 1e-14


# ---- the per-landmark prediction of the angular state -------------------------------


def test_the_per_landmark_prediction_is_a_row_of_the_three_landmark_one(rng):
    """bearing_prediction(θi, di, Δ) against angular_state_predict's row i, with di from
    the pose the bearings come from: the same θ' and G rows, and F's diagonal."""
    from anglestate.verify.checks import bearings_from_pose, random_configurations

    landmarks, poses = random_configurations(rng, 300)
    bearings = bearings_from_pose(poses, landmarks)
    deltas = rng.uniform(-0.05, 0.05, (300, 3))
    predicted, _, noise, _ = registry.kernel("angular_state_predict")(bearings, landmarks.reshape(300, 6), deltas)
    distances = np.hypot(*(landmarks - poses[:, None, :2]).transpose(2, 0, 1))
    prediction = registry.kernel("bearing_prediction")
    for i in range(3):
        value, by_bearing, by_distance, by_delta = prediction(bearings[:, i : i + 1], distances[:, i : i + 1], deltas)
        assert np.abs(wrap_angle(value[:, 0] - predicted[:, i])).max() <= 1e-12
        np.testing.assert_allclose(by_delta[:, 0], noise[:, i], rtol=0, atol=1e-12)
        assert by_bearing.shape == by_distance.shape == (300, 1, 1)
