"""The [odometry] noise model of an odom row, and a run of odom rows taken in one call.

An odom row carries Δ, the body-frame displacement over dt seconds. With the constant
twist ξ = log Δ (displacement_twist), the arc length L = |(ξx, ξy)| and u = (ξx, ξy) / L
the direction of travel, its covariance is (docs/localize.md, "The odometry model")

    Σ = along·L·u uᵀ + cross·L·(I − u uᵀ) in (x, y),  heading·|ξψ| + heading_per_second·max(dt, 0) in ψ

with noise = (along, cross, heading, heading_per_second), each >= 0. L is computed scaled
by max(|ξx|, |ξy|) so that it does not overflow before Σ does.
"""

from .language import ERR_ARGUMENT, ERR_NONFINITE, OK, Int, Real, Returns, all_finite, fabs, fmax, isfinite, sqrt, zeros


def odometry_noise(twist: Real[3], duration: Real, noise: Real[4]) -> Returns(covariance=Real[9]):
    """Σ of a displacement of constant twist (a, b, c) over `duration` s, row-major."""
    a = twist[0]
    b = twist[1]
    sigma = zeros(9)
    scale = fmax(fabs(a), fabs(b))
    if scale > 0.0:
        x = a / scale
        y = b / scale
        norm = sqrt(x * x + y * y)
        length = scale * norm
        ux = x / norm
        uy = y / norm
        va = noise[0] * length
        vc = noise[1] * length
        sigma[0] = va * ux * ux + vc * uy * uy
        sigma[4] = va * uy * uy + vc * ux * ux
        sigma[1] = (va - vc) * ux * uy
        sigma[3] = sigma[1]
    sigma[8] = noise[2] * fabs(twist[2]) + noise[3] * fmax(duration, 0.0)
    return sigma


def checked_noise(noise: Real[4]) -> Int:
    """The model's four variances: ERR_NONFINITE unless finite, ERR_ARGUMENT if one is negative."""
    if not all_finite(noise):
        return ERR_NONFINITE
    if not (noise[0] >= 0.0 and noise[1] >= 0.0 and noise[2] >= 0.0 and noise[3] >= 0.0):
        return ERR_ARGUMENT
    return OK


def checked_duration(duration: Real) -> Int:
    """An odom row's duration: finite."""
    if not isfinite(duration):
        return ERR_NONFINITE
    return OK
