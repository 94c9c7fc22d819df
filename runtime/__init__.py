"""anglestate's runtime: NumPy only, consuming the generated code in anglestate.generated."""

from .triangulation import (
    DEFAULT_EPSILON,
    bearings_from_pose,
    pose_bias,
    pose_covariance,
    reliability,
    triangulate,
    triangulate_with_jacobian,
    wrap_angle,
)

__all__ = [
    "DEFAULT_EPSILON",
    "bearings_from_pose",
    "pose_bias",
    "pose_covariance",
    "reliability",
    "triangulate",
    "triangulate_with_jacobian",
    "wrap_angle",
]
