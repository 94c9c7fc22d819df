"""The laser's mount on the robot: robot and sensor poses, robot and sensor displacements.

The mount m = (mx, my, mψ) is the sensor's pose in the robot frame (REP-103: x forward,
y left). A bearing is measured in the sensor frame from the sensor's position, so the
angular state and the triangulation live in the sensor frame:

    sensor pose        s = p ⊕ m
    robot pose         p = s ⊕ m⁻¹
    sensor odometry    Δs = m⁻¹ ⊕ Δ ⊕ m   (the robot displacement Δ seen from the sensor)

Each function returns the value and its Jacobian with respect to its first argument
(3×3), which carries a covariance across (C' = J C Jᵀ). Two forms: ``*_floats`` on flat
Python float sequences for the filters' per-step calls, and NumPy batches (..., 3).
docs/mathematics.md, "The sensor mount".
"""

import math

import numpy as np

from ..generated.py import registry
from .triangulation import MAX_ANGLE
from .validation import finite_array, real_array

_pose_compose = registry.kernel("pose_compose")
_pose_compose_scalar = registry.scalar_kernel("pose_compose")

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


def inverse_floats(mount):
    """m⁻¹ = (−R(−mψ)(mx, my), −mψ)."""
    x, y, yaw = mount
    c, s = math.cos(yaw), math.sin(yaw)
    return (-(c * x + s * y), -(c * y - s * x), -yaw)


def sensor_pose_floats(pose, mount):
    """(s = p ⊕ m, ∂s/∂p flat 3×3) of float sequences."""
    sensor, jacobian, _ = _pose_compose_scalar(pose, mount)
    return sensor, jacobian


def robot_pose_floats(sensor, mount):
    """(p = s ⊕ m⁻¹, ∂p/∂s flat 3×3) of float sequences."""
    robot, jacobian, _ = _pose_compose_scalar(sensor, inverse_floats(mount))
    return robot, jacobian


def _product(a, b):
    return tuple(sum(a[3 * r + k] * b[3 * k + c] for k in range(3)) for r in range(3) for c in range(3))


def sensor_displacement_floats(delta, mount):
    """(Δs = m⁻¹ ⊕ Δ ⊕ m, ∂Δs/∂Δ flat 3×3) of float sequences."""
    moved, outer, _ = _pose_compose_scalar(delta, mount)  # Δ ⊕ m and ∂/∂Δ
    displacement, _, inner = _pose_compose_scalar(inverse_floats(mount), moved)  # m⁻¹ ⊕ (Δ ⊕ m), ∂/∂(Δ ⊕ m)
    return displacement, _product(inner, outer)


def _batch(name, value):
    return real_array(name, value, (3,))


def _inverse(mount):
    mount = np.asarray(mount, dtype=float)
    c, s = np.cos(mount[..., 2]), np.sin(mount[..., 2])
    x, y = mount[..., 0], mount[..., 1]
    return np.stack([-(c * x + s * y), -(c * y - s * x), -mount[..., 2]], axis=-1)


def sensor_pose(pose, mount):
    """(s = p ⊕ m (..., 3), ∂s/∂p (..., 3, 3)) of batches."""
    sensor, jacobian, _ = _pose_compose(_batch("pose", pose), _batch("mount", mount))
    return sensor, jacobian


def robot_pose(sensor, mount):
    """(p = s ⊕ m⁻¹ (..., 3), ∂p/∂s (..., 3, 3)) of batches."""
    robot, jacobian, _ = _pose_compose(_batch("sensor pose", sensor), _inverse(_batch("mount", mount)))
    return robot, jacobian


def sensor_displacement(delta, mount):
    """(Δs = m⁻¹ ⊕ Δ ⊕ m (..., 3), ∂Δs/∂Δ (..., 3, 3)) of batches."""
    mount = _batch("mount", mount)
    moved, outer, _ = _pose_compose(_batch("delta", delta), mount)
    displacement, _, inner = _pose_compose(_inverse(mount), moved)
    return displacement, inner @ outer
