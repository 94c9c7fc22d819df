"""Kinematics and odometry of a robot on three omnidirectional wheels (SPHERIK-3×3).

Wheel j sits at angle αj = γ + 2π(j−1)/3 around the centre (counter-clockwise), at
distance R from it, with radius r; its drive direction is tangent to that circle.
Convention used here (docs/mathematics.md, "Three omnidirectional wheels"):
    r·φ̇j = −sin(αj)·u + cos(αj)·v + R·ω,
so a positive rate of every wheel turns the robot counter-clockwise. ros2_controllers'
omni_wheel_drive_controller counts wheel rates with the opposite sign; the runtime offers
it as an option by negating the increments (OmniwheelOdometry(convention="ros2")).
"""

import sympy as sp

from .functions import Fabs, Sinc


def wheel_angles(gamma):
    """αj = γ + 2π(j−1)/3, j = 1..3."""
    return [gamma + 2 * sp.pi * j / 3 for j in range(3)]


def inverse_kinematics_matrix(gamma, base_radius):
    """M with r·φ̇ = M·(u, v, ω): rows [−sin αj, cos αj, R]."""
    return sp.Matrix([[-sp.sin(a), sp.cos(a), base_radius] for a in wheel_angles(gamma)])


def forward_kinematics_matrix(gamma, base_radius):
    """M⁻¹, so that (u, v, ω) = r·M⁻¹·φ̇. For wheels 120° apart column j of M⁻¹ is
    (−2 sin αj/3, 2 cos αj/3, 1/(3R)): (M·M⁻¹)ij = (2/3)·cos(αi − αj) + 1/3 = δij."""
    angles = wheel_angles(gamma)
    return sp.Matrix(
        [
            [-2 * sp.sin(a) / 3 for a in angles],
            [2 * sp.cos(a) / 3 for a in angles],
            [1 / (3 * base_radius) for _ in angles],
        ]
    )


def body_increment(wheel_increments, wheel_radius, gamma, base_radius):
    """(u, v, ω)·Δt = r·M⁻¹·Δφ: the twist integrated over the interval."""
    return wheel_radius * forward_kinematics_matrix(gamma, base_radius) * sp.Matrix(wheel_increments)


def displacement_from_twist(twist):
    """Body-frame displacement after moving with a constant twist (a, b, c) = (u, v, ω)·Δt:
    Δx = a·sinc(c) − b·(c/2)·sinc²(c/2),  Δy = a·(c/2)·sinc²(c/2) + b·sinc(c),  Δψ = c
    (the SE(2) exponential; (1 − cos c)/c = (c/2)·sinc²(c/2), exact at c = 0)."""
    a, b, c = twist
    half = c / 2
    arc = half * Sinc(half) * Sinc(half)
    return sp.Matrix([a * Sinc(c) - b * arc, a * arc + b * Sinc(c), c])


def displacement_covariance(jacobian, wheel_variances):
    """Σ_Δ = G diag(σφj²) Gᵀ with G = ∂Δ/∂Δφ (independent wheel encoders)."""
    return jacobian * sp.diag(*wheel_variances) * jacobian.T


def encoder_variances(wheel_increments, noise_gain, noise_floor):
    """σφj² = k·|Δφj| + floor (rad²) per wheel."""
    return [noise_gain * Fabs(d) + noise_floor for d in wheel_increments]
