"""The calibration models written again. The speed law from its definition: the commanded
displacement's twist ξ = log(Δ) (the SE(2) logarithm, in closed form), the law applied to the
twist's speed, ξ' = (a g ξx, a g ξy, ξψ) with g = 1 − T|ω|, and Δ' = exp(ξ') as the
Gauss–Legendre integral of omniwheel.twist_integral (so the claim that the law scales Δ's
translation is checked, not assumed). The wheel radius errors as wheels of radius r·(1 + e_j)
in the wheel equations, solved. Derivatives by AD."""

import casadi as ca

from .omniwheel import twist_integral, wheel_matrix


def _log(delta):
    """ξ with exp(ξ) = Δ: ξψ = Δψ, (ξx, ξy) = V(Δψ)⁻¹ (Δx, Δy), V = [[s, −(1 − c)], [1 − c, s]] / Δψ."""
    angle = delta[2]
    half = angle / 2
    cot = ca.if_else(ca.fabs(angle) < 1e-8, 1 - half * half / 3, half * ca.cos(half) / ca.sin(half))
    x = cot * delta[0] + half * delta[1]
    y = -half * delta[0] + cot * delta[1]
    return ca.vertcat(x, y, angle)


def speed_law_displacement(delta, rate, law):
    factor = 1 - law[1] * rate
    twist = _log(delta)
    moved = twist_integral(ca.vertcat(law[0] * factor * twist[0], law[0] * factor * twist[1], twist[2]))
    return {"delta_next": moved, "jacobian": ca.jacobian(moved, law), "factor": factor}


def omniwheel_radius_displacement(wheel_increments, geometry, encoder_noise, radius_errors):
    radii = geometry[0] * (1 + radius_errors)
    twist = ca.solve(wheel_matrix(geometry), radii * wheel_increments)
    delta = twist_integral(twist)
    jacobian = ca.jacobian(delta, wheel_increments)
    variances = encoder_noise[0] * ca.fabs(wheel_increments) + encoder_noise[1]
    return {
        "delta": delta,
        "jacobian": jacobian,
        "covariance": jacobian @ ca.diag(variances) @ jacobian.T,
        "radius_jacobian": ca.jacobian(delta, radius_errors),
    }
