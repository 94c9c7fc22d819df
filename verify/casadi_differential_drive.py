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


def wheel_model():
    increments, geometry = ca.SX.sym("drive_wheel_increments", 2), ca.SX.sym("drive_geometry", 2)
    r, b = geometry[0], geometry[1]
    s = r * (increments[1] + increments[0]) / 2
    theta = r * (increments[1] - increments[0]) / b
    delta = _arc(s, theta)
    return ca.Function(
        "differential_drive_displacement",
        [increments, geometry],
        [delta, _row_major(ca.jacobian(delta, increments))],
        ["drive_wheel_increments", "drive_geometry"],
        ["delta", "jacobian"],
    )


def twist_model():
    twist, interval = ca.SX.sym("drive_twist", 2), ca.SX.sym("interval", 1)
    delta = _arc(twist[0] * interval[0], twist[1] * interval[0])
    return ca.Function(
        "differential_drive_twist_displacement",
        [twist, interval],
        [delta, _row_major(ca.jacobian(delta, twist))],
        ["drive_twist", "interval"],
        ["delta", "jacobian"],
    )


MODELS = {"differential_drive_displacement": wheel_model, "differential_drive_twist_displacement": twist_model}
"""name -> a builder of the casadi Function (its first inputs those of the generated
function, in order; outputs delta and the row-major Jacobian the spec declares)."""


def evaluate(name, *arrays):
    """(delta (n, 3), jacobian (n, 6)) of MODELS[name] on row arrays (n, k)."""
    function = MODELS[name]()
    n = len(arrays[0])
    mapped = function.map(n)
    outputs = mapped(*[np.asarray(a, dtype=float).T for a in arrays])
    return tuple(np.array(o).T for o in outputs)
