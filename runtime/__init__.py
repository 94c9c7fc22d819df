"""anglestate's runtime: NumPy only, consuming the generated code in anglestate.generated."""

from .cbuild import CBuildError
from .consistency import chi2_quantile, nees, nees_bounds, nis, pose_nees
from .filters import AngularStateEKF, PoseEKF, SingularGeometryError
from .odometry import DifferentialDriveOdometry, OmniwheelOdometry
from .triangulation import (
    DEFAULT_EPSILON,
    bearings_from_pose,
    layout_scale,
    pose_bias,
    pose_covariance,
    reliability,
    triangulate,
    triangulate_with_jacobian,
    wrap_angle,
)

__all__ = [
    "DEFAULT_EPSILON",
    "AngularStateEKF",
    "CBuildError",
    "DifferentialDriveOdometry",
    "OmniwheelOdometry",
    "PoseEKF",
    "SingularGeometryError",
    "bearings_from_pose",
    "chi2_quantile",
    "layout_scale",
    "nees",
    "nees_bounds",
    "nis",
    "pose_bias",
    "pose_covariance",
    "pose_nees",
    "reliability",
    "triangulate",
    "triangulate_with_jacobian",
    "wrap_angle",
]
