"""The omniwheel written again: the wheel equations r·φ̇j = −sin αj·u + cos αj·v + R·ω,
αj = γ + 2π(j−1)/3, assembled as a matrix M and solved by ``ca.solve`` (twist) or applied
(wheel rates); the displacement of a constant twist (a, b, c) = r·M⁻¹·Δφ as the integral
∫₀¹ R(c·t)·(a, b) dt by 24-point Gauss–Legendre quadrature (no sinc, no series branch;
exact to rounding for |c| ≲ 6: the error is below |c|⁴⁸/48! relative), Δψ = c.
∂Δ/∂Δφ by AD, Σ_Δ = J diag(k·|Δφj| + floor) Jᵀ."""

import casadi as ca
import numpy as np

GAUSS_LEGENDRE_NODES = 24


def wheel_matrix(geometry):
    """M (3×3) with r·φ̇ = M·(u, v, ω): rows [−sin αj, cos αj, R], αj = γ + 2π(j−1)/3."""
    big_r, gamma = geometry[1], geometry[2]
    rows = []
    for j in range(3):
        alpha = gamma + 2 * np.pi * j / 3
        rows.append(ca.horzcat(-ca.sin(alpha), ca.cos(alpha), big_r))
    return ca.vertcat(*rows)


def twist_integral(twist):
    """(Δx, Δy, Δψ) of the constant body twist (a, b, c) over unit time: ∫₀¹ R(c·t)(a, b) dt
    by Gauss–Legendre quadrature, Δψ = c."""
    nodes, weights = np.polynomial.legendre.leggauss(GAUSS_LEGENDRE_NODES)
    a, b, c = twist[0], twist[1], twist[2]
    dx = dy = 0
    for node, weight in zip(nodes, weights):
        angle = c * float((node + 1) / 2)
        dx = dx + float(weight / 2) * (a * ca.cos(angle) - b * ca.sin(angle))
        dy = dy + float(weight / 2) * (a * ca.sin(angle) + b * ca.cos(angle))
    return ca.vertcat(dx, dy, c)


def omniwheel_displacement(wheel_increments, geometry, encoder_noise):
    twist = ca.solve(wheel_matrix(geometry), geometry[0] * wheel_increments)
    delta = twist_integral(twist)
    jacobian = ca.jacobian(delta, wheel_increments)
    variances = encoder_noise[0] * ca.fabs(wheel_increments) + encoder_noise[1]
    return {"delta": delta, "jacobian": jacobian, "covariance": jacobian @ ca.diag(variances) @ jacobian.T}


def omniwheel_twist(wheel_rates, geometry):
    return {"twist": ca.solve(wheel_matrix(geometry), geometry[0] * wheel_rates)}


def omniwheel_wheel_rates(twist, geometry):
    return {"wheel_rates": wheel_matrix(geometry) @ twist / geometry[0]}
