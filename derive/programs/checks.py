"""What both filters check: an input covariance, a step's covariance, a variance, the gate.

A covariance handed in (the start, Σ_Δ of an odometry step) must be finite, symmetric
and positive semidefinite to COVARIANCE_TOLERANCE relative to its largest entry; a
covariance a step computes must still be positive semidefinite beyond rounding (it fails
only when its numbers span more than the real type's precision). Both tests factor
m / max|m_ij| + tolerance·I as L D Lᵀ (covariance_pivots): every pivot is positive exactly
when the lowest eigenvalue of m is above −tolerance·max|m_ij| (up to rounding).
docs/c-filter.md.
"""

from .kernels import covariance_pivots, covariance_symmetry, largest_entry
from .language import (
    COVARIANCE_TOLERANCE,
    ERR_ARGUMENT,
    ERR_COVARIANCE,
    ERR_NONFINITE,
    MAX_ANGLE,
    MIN_NORMAL,
    OK,
    REAL_MAX,
    Int,
    Real,
    Returns,
    all_finite,
    fabs,
)


def still_psd(m: Real[9]) -> Int:
    """A step's covariance (finite, symmetric) is positive semidefinite beyond rounding; the zero matrix is."""
    scale = largest_entry(m)
    if scale == 0.0:
        return 1
    pivots = covariance_pivots(m, scale, COVARIANCE_TOLERANCE)
    return pivots[0] > 0.0 and pivots[1] > 0.0 and pivots[2] > 0.0


def checked_covariance(m: Real[9]) -> Returns(status=Int, covariance=Real[9]):
    """An input covariance: ERR_NONFINITE unless finite, ERR_COVARIANCE unless symmetric
    (max |m_ij − m_ji| <= COVARIANCE_TOLERANCE·max|m_ij|) and positive semidefinite;
    the symmetrized matrix ½(m + mᵀ), which the filter uses."""
    if not all_finite(m):
        return ERR_NONFINITE, m
    scale, asymmetry, symmetrized = covariance_symmetry(m)
    if scale == 0.0:
        return OK, symmetrized
    if not asymmetry <= COVARIANCE_TOLERANCE * scale:
        return ERR_COVARIANCE, symmetrized
    pivots = covariance_pivots(symmetrized, scale, COVARIANCE_TOLERANCE)
    if not (pivots[0] > 0.0 and pivots[1] > 0.0 and pivots[2] > 0.0):
        return ERR_COVARIANCE, symmetrized
    return OK, symmetrized


def checked_step(delta: Real[3], delta_covariance: Real[9]) -> Returns(status=Int, sigma=Real[9]):
    """An odometry step's arguments: delta finite with |dpsi| <= MAX_ANGLE, Sigma a covariance."""
    if not all_finite(delta):
        return ERR_NONFINITE, delta_covariance
    if not fabs(delta[2]) <= MAX_ANGLE:
        return ERR_ARGUMENT, delta_covariance
    return checked_covariance(delta_covariance)


def variance_of(sigma: Real) -> Real:
    """sigma² of a sigma > 0 whose square is a positive normal real, else 0."""
    variance = sigma * sigma
    if not (sigma > 0.0 and variance >= MIN_NORMAL and variance <= REAL_MAX):
        return 0.0
    return variance


def valid_variance(variance: Real) -> Int:
    """A measurement variance is a positive normal real."""
    return variance >= MIN_NORMAL and variance <= REAL_MAX


def gated(nis: Real, threshold: Real) -> Int:
    """The χ² gate refuses a detection: ν²/S above the threshold (a threshold <= 0: no gate).
    Every update of both filters asks this, and nothing else, whether to take a detection."""
    return threshold > 0.0 and nis > threshold
