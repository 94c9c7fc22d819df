"""The differential drive written again: the kinematics from the wheel equations
r·φ̇L = v − ω·b/2, r·φ̇R = v + ω·b/2 (a 2×2 matrix W, solved by ``ca.solve`` for the twist or
applied for the wheel rates), and the displacement as the arc (s, θ) of a constant twist:

    s = r·(ΔφR + ΔφL)/2, θ = r·(ΔφR − ΔφL)/b  (wheels)   or   s = v·dt, θ = ω·dt  (twist)
    Δx = s·sin θ/θ,  Δy = 2 s·sin²(θ/2)/θ,  Δψ = θ

with the Taylor series of sin θ/θ and 2 sin²(θ/2)/θ below |θ| = 1e-2 (truncation below
1e-16 relative there; above it, neither quotient cancels). Jacobians by AD; covariances
G diag(σ²) Gᵀ with G by AD.
"""

import casadi as ca

SERIES_BELOW = 1e-2


def wheel_matrix(geometry):
    """W with r·(φ̇L, φ̇R) = W·(v, ω): rows [1, −b/2] and [1, b/2]."""
    half = geometry[1] / 2
    return ca.vertcat(ca.horzcat(1, -half), ca.horzcat(1, half))


def arc(s, theta):
    """(Δx, Δy, Δψ) of the arc (s, θ)."""
    t2 = theta * theta
    sinc_series = 1 - t2 / 6 + t2 * t2 / 120 - t2 * t2 * t2 / 5040
    versine_series = theta / 2 - theta * t2 / 24 + theta * t2 * t2 / 720 - theta * t2 * t2 * t2 / 40320
    small = ca.fabs(theta) < SERIES_BELOW
    sinc = ca.if_else(small, sinc_series, ca.sin(theta) / theta)
    versine = ca.if_else(small, versine_series, 2 * ca.sin(theta / 2) ** 2 / theta)
    return ca.vertcat(s * sinc, s * versine, theta)


def _arc_jacobian(s, theta):
    """∂(Δx, Δy, Δψ)/∂(s, θ) at (s, θ), by AD of the arc."""
    arc_s, arc_theta = ca.SX.sym("s"), ca.SX.sym("theta")
    jacobian = ca.jacobian(arc(arc_s, arc_theta), ca.vertcat(arc_s, arc_theta))
    return ca.Function("arc_jacobian", [arc_s, arc_theta], [jacobian])(s, theta)


def differential_drive_displacement(drive_wheel_increments, drive_geometry, wheel_noise):
    r, b = drive_geometry[0], drive_geometry[1]
    left, right = drive_wheel_increments[0], drive_wheel_increments[1]
    delta = arc(r * (right + left) / 2, r * (right - left) / b)
    jacobian = ca.jacobian(delta, drive_wheel_increments)
    variances = ca.diag(wheel_noise[0] * ca.fabs(drive_wheel_increments) + wheel_noise[1])
    return {"delta": delta, "jacobian": jacobian, "covariance": jacobian @ variances @ jacobian.T}


def differential_drive_twist_displacement(drive_twist, interval, axis_noise):
    s, theta = drive_twist[0] * interval[0], drive_twist[1] * interval[0]
    delta = arc(s, theta)
    g = _arc_jacobian(s, theta)
    variances = ca.diag(
        ca.vertcat(axis_noise[0] * ca.fabs(s) + axis_noise[1], axis_noise[2] * ca.fabs(theta) + axis_noise[3])
    )
    return {"delta": delta, "jacobian": ca.jacobian(delta, drive_twist), "covariance": g @ variances @ g.T}


def differential_drive_twist(drive_wheel_rates, drive_geometry):
    return {"twist": ca.solve(wheel_matrix(drive_geometry), drive_geometry[0] * drive_wheel_rates)}


def differential_drive_wheel_rates(drive_twist, drive_geometry):
    return {"wheel_rates": wheel_matrix(drive_geometry) @ drive_twist / drive_geometry[0]}
