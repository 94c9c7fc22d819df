"""The laser's mount on the robot: robot and sensor poses, robot and sensor displacements.

The mount m = (mx, my, mψ) is the sensor's pose in the robot frame (REP-103: x forward,
y left). A bearing is measured in the sensor frame from the sensor's position, so the
angular state and the triangulation live in the sensor frame:

    sensor pose        s = p ⊕ m
    robot pose         p = s ⊕ m⁻¹
    sensor odometry    Δs = m⁻¹ ⊕ Δ ⊕ m   (the robot displacement Δ seen from the sensor)

Each function returns the value and its Jacobian with respect to its first argument
(3×3), which carries a covariance across (C' = J C Jᵀ). Two forms: ``*_floats`` on flat
Python float sequences for the filters' per-step calls (the generated scalar kernels), and
NumPy batches (..., 3) (the generated NumPy kernels); both are the generated specs
sensor_pose, robot_pose and sensor_displacement of derive/mount.py, bit for bit the same.
A zero mount gives the input back exactly (headings already in (−π, π]) and identity
Jacobians. docs/mount.md.
"""

from ..generated.py import registry
from .validation import MAX_ANGLE, finite_array, real_array

_sensor_pose = registry.kernel("sensor_pose")
_robot_pose = registry.kernel("robot_pose")
_sensor_displacement = registry.kernel("sensor_displacement")
_sensor_pose_scalar = registry.scalar_kernel("sensor_pose")
_robot_pose_scalar = registry.scalar_kernel("robot_pose")
_sensor_displacement_scalar = registry.scalar_kernel("sensor_displacement")

ZERO_MOUNT = (0.0, 0.0, 0.0)


def checked_mount(mount):
    """mount as a tuple of three finite floats, |mψ| <= MAX_ANGLE, or ValueError naming it."""
    if mount is None:
        return ZERO_MOUNT
    array = finite_array("mount", real_array("mount", mount, (3,)))
    if array.ndim != 1:
        raise ValueError(f"mount must have shape (3,) (x, y in m, yaw in rad), got {array.shape}")
    x, y, yaw = array.tolist()
    if abs(yaw) > MAX_ANGLE:
        raise ValueError(f"mount[2] (the yaw) must be at most {MAX_ANGLE:g} rad in magnitude, got {yaw!r}")
    return (x, y, yaw)


def is_zero(mount):
    """True for the mount at the robot's centre, facing forward (every step is then skipped)."""
    return mount[0] == 0.0 and mount[1] == 0.0 and mount[2] == 0.0


def sensor_pose_floats(pose, mount):
    """(s = p ⊕ m, ∂s/∂p flat 3×3) of float sequences."""
    return _sensor_pose_scalar(pose, mount)


def robot_pose_floats(sensor, mount):
    """(p = s ⊕ m⁻¹, ∂p/∂s flat 3×3) of float sequences."""
    return _robot_pose_scalar(sensor, mount)


def sensor_displacement_floats(delta, mount):
    """(Δs = m⁻¹ ⊕ Δ ⊕ m, ∂Δs/∂Δ flat 3×3) of float sequences."""
    return _sensor_displacement_scalar(delta, mount)


def _batch(name, value):
    return real_array(name, value, (3,))


def sensor_pose(pose, mount):
    """(s = p ⊕ m (..., 3), ∂s/∂p (..., 3, 3)) of batches."""
    return _sensor_pose(_batch("pose", pose), _batch("mount", mount))


def robot_pose(sensor, mount):
    """(p = s ⊕ m⁻¹ (..., 3), ∂p/∂s (..., 3, 3)) of batches."""
    return _robot_pose(_batch("sensor pose", sensor), _batch("mount", mount))


def sensor_displacement(delta, mount):
    """(Δs = m⁻¹ ⊕ Δ ⊕ m (..., 3), ∂Δs/∂Δ (..., 3, 3)) of batches."""
    return _sensor_displacement(_batch("delta", delta), _batch("mount", mount))
