"""Calibration states appended to a filter's state: up to three numbers c the odometry
depends on (a speed law's scale and turn factor, a wheel radius' scale), estimated with it.

The filter keeps c, its covariance Pc and the cross-covariance C = cov(x, c) (3 × 3, the
columns beyond the count zero, so that the blocks of unused states stay zero exactly):

    predict  x' = f(x, Δ(c)) with D = ∂Δ/∂c from the caller, B = G D:
             P', C' by calibrated_propagated_covariance; Pc' = Pc + Q_c (a random walk)
    update   a measurement on x alone: c', C', Pc' by calibration_update
    check    the joint covariance [[P, C], [Cᵀ, Pc]] positive semidefinite beyond rounding
             (joint_pivots, as still_psd for P alone)

derive/ekf_steps.py and docs/mathematics.md derive the blocks.
"""

from .checks import checked_covariance
from .kernels import (
    calibrated_propagated_covariance,
    calibration_update,
    joint_pivots,
    largest_entry,
    pose_compose,
)
from .language import (
    COVARIANCE_TOLERANCE,
    ERR_ARGUMENT,
    ERR_INDEFINITE,
    ERR_NONFINITE,
    ERR_OVERFLOW,
    MAX_CALIBRATION,
    OK,
    Int,
    Real,
    Returns,
    all_finite,
    fmax,
    zeros,
)


def masked_columns(m: Real[9], count: Int) -> Real[9]:
    """A row-major 3 × 3 with the columns from `count` on set to zero."""
    kept = zeros(9)
    for i in range(3):
        for j in range(count):
            kept[3 * i + j] = m[3 * i + j]
    return kept


def masked_square(m: Real[9], count: Int) -> Real[9]:
    """A row-major 3 × 3 with the rows and columns from `count` on set to zero."""
    kept = zeros(9)
    for i in range(count):
        for j in range(count):
            kept[3 * i + j] = m[3 * i + j]
    return kept


def joint_psd(covariance: Real[9], cross: Real[9], calibration_covariance: Real[9]) -> Int:
    """[[P, C], [Cᵀ, Pc]] (finite, P and Pc symmetric) is positive semidefinite beyond
    rounding; the zero matrix is."""
    scale = largest_entry(covariance)
    cross_scale = largest_entry(cross)
    calibration_scale = largest_entry(calibration_covariance)
    scale = fmax(scale, fmax(cross_scale, calibration_scale))
    if scale == 0.0:
        return 1
    pivots = joint_pivots(covariance, cross, calibration_covariance, scale, COVARIANCE_TOLERANCE)
    positive = 1
    for k in range(6):
        if not pivots[k] > 0.0:
            positive = 0
    return positive


def checked_prior(count: Int, values: Real[3], covariance: Real[9]) -> Returns(
    status=Int, values=Real[3], covariance=Real[9]
):
    """A calibration prior: 0 <= count <= MAX_CALIBRATION (ERR_ARGUMENT), finite values
    (ERR_NONFINITE) and a covariance handed in as any (checked_covariance); the entries
    beyond the count zero."""
    if count < 0 or count > MAX_CALIBRATION:
        return ERR_ARGUMENT, values, covariance
    if not all_finite(values):
        return ERR_NONFINITE, values, covariance
    status, symmetrized = checked_covariance(covariance)
    if status != OK:
        return status, values, covariance
    kept = zeros(3)
    for i in range(count):
        kept[i] = values[i]
    prior = masked_square(symmetrized, count)
    return OK, kept, prior


def checked_step_terms(count: Int, jacobian: Real[9], noise: Real[9]) -> Returns(
    status=Int, jacobian=Real[9], noise=Real[9]
):
    """A prediction's D = ∂Δ/∂c (finite) and Q_c (a covariance), the entries beyond the count zero."""
    if not all_finite(jacobian):
        return ERR_NONFINITE, jacobian, noise
    status, symmetrized = checked_covariance(noise)
    if status != OK:
        return status, jacobian, noise
    kept = masked_columns(jacobian, count)
    walk = masked_square(symmetrized, count)
    return OK, kept, walk


def calibrated_step(
    f: Real[9],
    g: Real[9],
    covariance: Real[9],
    sigma: Real[9],
    cross: Real[9],
    calibration_covariance: Real[9],
    jacobian: Real[9],
    noise: Real[9],
) -> Returns(status=Int, covariance=Real[9], cross=Real[9], calibration_covariance=Real[9]):
    """P', C', Pc' of a step with state Jacobian F, noise Jacobian G: ERR_OVERFLOW when not
    finite, ERR_INDEFINITE when the joint covariance is indefinite beyond rounding."""
    propagated, moved_cross = calibrated_propagated_covariance(
        f, covariance, g, sigma, cross, calibration_covariance, jacobian
    )
    grown = zeros(9)
    for i in range(9):
        grown[i] = calibration_covariance[i] + noise[i]
    if not (all_finite(propagated) and all_finite(moved_cross) and all_finite(grown)):
        return ERR_OVERFLOW, propagated, moved_cross, grown
    if not joint_psd(propagated, moved_cross, grown):
        return ERR_INDEFINITE, propagated, moved_cross, grown
    return OK, propagated, moved_cross, grown


def calibrated_pose_predict(
    pose: Real[3],
    covariance: Real[9],
    cross: Real[9],
    calibration_covariance: Real[9],
    delta: Real[3],
    sigma: Real[9],
    jacobian: Real[9],
    noise: Real[9],
) -> Returns(status=Int, pose=Real[3], covariance=Real[9], cross=Real[9], calibration_covariance=Real[9]):
    """pose ⊕ Δ with the calibration blocks (pose_compose's F and G)."""
    moved, f, g = pose_compose(pose, delta)
    if not all_finite(moved):
        return ERR_OVERFLOW, moved, covariance, cross, calibration_covariance
    status, propagated, moved_cross, grown = calibrated_step(
        f, g, covariance, sigma, cross, calibration_covariance, jacobian, noise
    )
    return status, moved, propagated, moved_cross, grown


def calibration_after_update(
    covariance: Real[9],
    cross: Real[9],
    calibration_covariance: Real[9],
    calibration: Real[3],
    row: Real[3],
    innovation: Real,
    noise: Real,
    updated: Real[9],
) -> Returns(status=Int, calibration=Real[3], cross=Real[9], calibration_covariance=Real[9]):
    """c', C', Pc' of an accepted measurement (row h on x, the prior P, C, Pc); `updated` is
    the x-block P' the update keeps, checked with them."""
    moved, moved_cross, reduced = calibration_update(
        covariance, cross, calibration_covariance, calibration, row, innovation, noise
    )
    if not (all_finite(moved) and all_finite(moved_cross) and all_finite(reduced)):
        return ERR_OVERFLOW, moved, moved_cross, reduced
    if not joint_psd(updated, moved_cross, reduced):
        return ERR_INDEFINITE, moved, moved_cross, reduced
    return OK, moved, moved_cross, reduced
