"""The pose-state steps both filters take: the pose EKF always, the angular-state filter in
pose mode (its state then the sensor pose).

    predict  pose' = pose ⊕ Δ, P' = F P Fᵀ + G Σ Gᵀ (pose_compose, propagated_covariance)
    update   the bearing of a landmark from the sensor at pose ⊕ mount (mounted_bearing;
             bearing_to_landmark when unmounted), ν = wrap(z − h), the gate, then
             pose + K ν with ψ wrapped and the Joseph form (bearing_update)

Each returns a status and the results; nothing is committed here.
"""

from .checks import gated, still_psd
from .kernels import bearing_to_landmark, bearing_update, mounted_bearing, pose_compose, propagated_covariance
from .language import (
    ERR_INDEFINITE,
    ERR_ON_LANDMARK,
    ERR_OVERFLOW,
    MAX_ANGLE,
    NAN,
    OK,
    Int,
    Real,
    Returns,
    all_finite,
    fabs,
    isfinite,
    wrap_angle,
    zeros,
)


def pose_predict(pose: Real[3], covariance: Real[9], delta: Real[3], sigma: Real[9]) -> Returns(
    status=Int, pose=Real[3], covariance=Real[9]
):
    """pose ⊕ Δ and F P Fᵀ + G Σ Gᵀ: ERR_OVERFLOW when not finite, ERR_INDEFINITE when the
    covariance is indefinite beyond rounding."""
    moved, f, g = pose_compose(pose, delta)
    propagated = propagated_covariance(f, covariance, g, sigma)
    if not (all_finite(moved) and all_finite(propagated)):
        return ERR_OVERFLOW, moved, propagated
    if not still_psd(propagated):
        return ERR_INDEFINITE, moved, propagated
    return OK, moved, propagated


def pose_bearing_update(
    pose: Real[3],
    covariance: Real[9],
    point: Real[2],
    mount: Real[3],
    mounted: Int,
    bearing: Real,
    noise: Real,
    gate_threshold: Real,
) -> Returns(
    status=Int, accepted=Int, nis=Real, pose=Real[3], covariance=Real[9], row=Real[3], innovation=Real, variance=Real
):
    """A bearing z (sensor frame) of the landmark at `point` with variance `noise`: accepted 0
    when the gate refuses it (nis set), ERR_ON_LANDMARK when the sensor is on it,
    ERR_OVERFLOW / ERR_INDEFINITE when the update would not be finite / positive
    semidefinite; else the updated pose (ψ wrapped) and covariance; and the measurement's
    row h, innovation ν and variance S (for the calibration blocks and the likelihood)."""
    if mounted:
        predicted, row = mounted_bearing(pose, point, mount)
    else:
        predicted, row = bearing_to_landmark(pose, point)
    if not (isfinite(predicted) and all_finite(row)):
        # the bearing of the sensor's own position is undefined
        return ERR_ON_LANDMARK, 0, 0.0, pose, covariance, row, 0.0, NAN
    innovation = wrap_angle(bearing - predicted)
    variance, nis, moved, updated = bearing_update(pose, covariance, row, innovation, noise)
    if not isfinite(variance):
        return ERR_OVERFLOW, 0, nis, pose, covariance, row, innovation, variance
    if gated(nis, gate_threshold):
        return OK, 0, nis, pose, covariance, row, innovation, variance
    if not fabs(moved[2]) <= MAX_ANGLE:
        # the covariance has lost all meaning for an angle
        return ERR_OVERFLOW, 0, nis, pose, covariance, row, innovation, variance
    result = zeros(3)
    result[0] = moved[0]
    result[1] = moved[1]
    result[2] = wrap_angle(moved[2])
    if not (all_finite(result) and all_finite(updated)):
        return ERR_OVERFLOW, 0, nis, pose, covariance, row, innovation, variance
    if not still_psd(updated):
        return ERR_INDEFINITE, 0, nis, pose, covariance, row, innovation, variance
    return OK, 1, nis, result, updated, row, innovation, variance
