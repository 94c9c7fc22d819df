"""What both filters check: an input covariance, a step's covariance, a variance.

A covariance handed in (the start, Σ_Δ of an odometry step) must be finite, symmetric
and positive semidefinite to COVARIANCE_TOLERANCE relative to its largest entry; a
covariance a step computes must still be positive semidefinite beyond rounding (it fails
only when its numbers span more than the real type's precision). Both tests factor
m / max|m_ij| + tolerance·I as L D Lᵀ: every pivot is positive exactly when the lowest
eigenvalue of m is above −tolerance·max|m_ij| (up to rounding). docs/c-filter.md.
"""

from .language import (
    COVARIANCE_TOLERANCE,
    ERR_COVARIANCE,
    ERR_NONFINITE,
    MIN_NORMAL,
    OK,
    REAL_MAX,
    Int,
    Real,
    Returns,
    all_finite,
    fabs,
    fmax,
    zeros,
)


def pivots_positive(m: Real[9], scale: Real) -> Int:
    """The L D Lᵀ pivots of m / scale + COVARIANCE_TOLERANCE·I are all positive (m symmetric, scale > 0)."""
    tolerance = COVARIANCE_TOLERANCE
    a01 = m[1] / scale
    a02 = m[2] / scale
    d0 = m[0] / scale + tolerance
    if not d0 > 0.0:
        return 0
    l10 = a01 / d0
    l20 = a02 / d0
    d1 = m[4] / scale + tolerance - l10 * a01
    if not d1 > 0.0:
        return 0
    l21 = (m[5] / scale - l20 * a01) / d1
    return m[8] / scale + tolerance - l20 * a02 - l21 * l21 * d1 > 0.0


def largest_magnitude(m: Real[9]) -> Real:
    """max |m_ij|."""
    scale = 0.0
    for i in range(9):
        scale = fmax(scale, fabs(m[i]))
    return scale


def still_psd(m: Real[9]) -> Int:
    """A step's covariance (finite, symmetric) is positive semidefinite beyond rounding; the zero matrix is."""
    scale = largest_magnitude(m)
    if scale == 0.0:
        return 1
    return pivots_positive(m, scale)


def checked_covariance(m: Real[9]) -> Returns(status=Int, covariance=Real[9]):
    """An input covariance: ERR_NONFINITE unless finite, ERR_COVARIANCE unless symmetric
    (max |m_ij − m_ji| <= COVARIANCE_TOLERANCE·max|m_ij|) and positive semidefinite;
    the symmetrized matrix ½(m + mᵀ), which the filter uses."""
    out = zeros(9)
    if not all_finite(m):
        return ERR_NONFINITE, out
    scale = 0.0
    asymmetry = 0.0
    for i in range(3):
        for j in range(3):
            scale = fmax(scale, fabs(m[3 * i + j]))
            asymmetry = fmax(asymmetry, fabs(m[3 * i + j] - m[3 * j + i]))
            out[3 * i + j] = 0.5 * (m[3 * i + j] + m[3 * j + i])
    if scale == 0.0:
        return OK, out
    if not asymmetry <= COVARIANCE_TOLERANCE * scale:
        return ERR_COVARIANCE, out
    if not pivots_positive(out, scale):
        return ERR_COVARIANCE, out
    return OK, out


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
