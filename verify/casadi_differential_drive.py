"""Independent casadi models of the differential-drive odometry (derive/differential_drive.py),
written from the equations, not converted from sympy, and their AD Jacobians, for
comparison with the generated functions (a block for verify/casadi_models.py's MODELS).

    s = r·(ΔφR + ΔφL)/2, θ = r·(ΔφR − ΔφL)/b  (wheels)   or   s = v·dt, θ = ω·dt  (twist)
    Δx = s·sin θ/θ,  Δy = 2 s·sin²(θ/2)/θ,  Δψ = θ

with the Taylor series of sin θ/θ and 2 sin²(θ/2)/θ below |θ| = 1e-2 (truncation below
1e-16 relative there; above it, neither quotient cancels).
"""

import casadi as ca
import numpy as np

SERIES_BELOW = 1e-2


def _arc(s, theta):
    """(Δx, Δy, Δψ) of the arc (s, θ), casadi SX."""
    t2 = theta * theta
    sinc_series = 1 - t2 / 6 + t2 * t2 / 120 - t2 * t2 * t2 / 5040
    versine_series = theta / 2 - theta * t2 / 24 + theta * t2 * t2 / 720 - theta * t2 * t2 * t2 / 40320
    small = ca.fabs(theta) < SERIES_BELOW
    sinc = ca.if_else(small, sinc_series, ca.sin(theta) / theta)
    versine = ca.if_else(small, versine_series, 2 * ca.sin(theta / 2) ** 2 / theta)
    return ca.vertcat(s * sinc, s * versine, theta)


def _row_major(jacobian):
    return ca.reshape(jacobian.T, jacobian.numel(), 1)


def _arc_jacobian(s, theta):
    """∂(Δx, Δy, Δψ)/∂(s, θ) at (s, θ), by AD of the arc."""
    arc_s, arc_theta = ca.SX.sym("s"), ca.SX.sym("theta")
    arc = _arc(arc_s, arc_theta)
    jacobian = ca.Function("arc_jacobian", [arc_s, arc_theta], [ca.jacobian(arc, ca.vertcat(arc_s, arc_theta))])
    return jacobian(s, theta)


def wheel_model():
    """Δ from the wheel increments, ∂Δ/∂Δφ by AD, Σ_Δ = J diag(k·|Δφ| + floor) Jᵀ."""
    increments, geometry = ca.SX.sym("drive_wheel_increments", 2), ca.SX.sym("drive_geometry", 2)
    noise = ca.SX.sym("wheel_noise", 2)
    r, b = geometry[0], geometry[1]
    s = r * (increments[1] + increments[0]) / 2
    theta = r * (increments[1] - increments[0]) / b
    delta = _arc(s, theta)
    jacobian = ca.jacobian(delta, increments)
    variances = ca.diag(noise[0] * ca.fabs(increments) + noise[1])
    return ca.Function(
        "differential_drive_displacement",
        [increments, geometry, noise],
        [delta, _row_major(jacobian), _row_major(jacobian @ variances @ jacobian.T)],
        ["drive_wheel_increments", "drive_geometry", "wheel_noise"],
        ["delta", "jacobian", "covariance"],
    )


def twist_model():
    """Δ of (v, ω) over dt, ∂Δ/∂(v, ω) by AD, Σ_Δ = G diag(ks·|s| + fs, kθ·|θ| + fθ) Gᵀ with
    G = ∂Δ/∂(s, θ) by AD."""
    twist, interval, noise = ca.SX.sym("drive_twist", 2), ca.SX.sym("interval", 1), ca.SX.sym("axis_noise", 4)
    s, theta = twist[0] * interval[0], twist[1] * interval[0]
    delta = _arc(s, theta)
    g = _arc_jacobian(s, theta)
    variances = ca.diag(ca.vertcat(noise[0] * ca.fabs(s) + noise[1], noise[2] * ca.fabs(theta) + noise[3]))
    return ca.Function(
        "differential_drive_twist_displacement",
        [twist, interval, noise],
        [delta, _row_major(ca.jacobian(delta, twist)), _row_major(g @ variances @ g.T)],
        ["drive_twist", "interval", "axis_noise"],
        ["delta", "jacobian", "covariance"],
    )


MODELS = {"differential_drive_displacement": wheel_model, "differential_drive_twist_displacement": twist_model}
"""name -> a builder of the casadi Function with the generated function's inputs and
outputs (delta, the row-major Jacobian the spec declares, the covariance); casadi_models.py
merges them into its MODELS."""

OUTPUTS = {name: {"delta": "scaled", "jacobian": "scaled", "covariance": "scaled"} for name in MODELS}
REFERENCES = {
    "differential_drive_displacement": {
        "delta": "the arc of the wheel equations",
        "jacobian": "AD of that arc",
        "covariance": "J diag(k|Δφ| + floor) Jᵀ, J by AD",
    },
    "differential_drive_twist_displacement": {
        "delta": "the arc of v·dt, ω·dt",
        "jacobian": "AD of that arc",
        "covariance": "G diag(σs², σθ²) Gᵀ, G by AD",
    },
}
TOLERANCES = {name: {"delta": 1e-14, "jacobian": 1e-12, "covariance": 1e-12} for name in MODELS}
"""Measured 1e-15 (Δ) and 1e-12 (J) before the covariance was added: the series below
|θ| = 1e-2 and the closed forms above it agree to rounding."""


def evaluate(name, *arrays):
    """(delta (n, 3), jacobian (n, 6)) of MODELS[name] on row arrays (n, k)."""
    function = MODELS[name]()
    n = len(arrays[0])
    mapped = function.map(n)
    outputs = mapped(*[np.asarray(a, dtype=float).T for a in arrays])
    return tuple(np.array(o).T for o in outputs)
