"""Kinematics and odometry of a differential-drive robot (two wheels on one axle).

Left and right wheels of radius r sit on the axle at ±b/2 from the centre (b the track
width, the centre midway between the contact points); x forward, y left (REP-103). A
positive rate on both wheels drives forward; the right wheel faster turns
counter-clockwise. With wheel rates φ̇L, φ̇R (rad/s):

    v = r·(φ̇R + φ̇L)/2,    ω = r·(φ̇R − φ̇L)/b,
    φ̇L = (v − ω·b/2)/r,    φ̇R = (v + ω·b/2)/r.

Over an interval with a constant twist (v, ω) (the exact arc, not Euler) the robot
travels the arc length s = v·dt and turns by θ = ω·dt. In the robot frame at the start
of the interval the displacement is

    Δx = s·sinc(θ),   Δy = s·(1 − cos θ)/θ = s·(θ/2)·sinc²(θ/2),   Δψ = θ,

with sinc(x) = sin(x)/x (1 at 0), so it is exact and smooth through ω → 0 (a straight
line); 1 − cos θ = 2 sin²(θ/2) gives the second form. From wheel-angle increments
ΔφL, ΔφR the same holds with s = r·(ΔφR + ΔφL)/2 and θ = r·(ΔφR − ΔφL)/b.

Noise, two models, each propagated to Σ_Δ = G Σ Gᵀ through G = ∂Δ/∂(noisy inputs):
* per wheel: independent encoders, σφ² = k·|Δφ| + floor (rad²) for each wheel;
* per axis (a twist log): independent arc length and turn, σs² = ks·|s| + floor_s (m²),
  σθ² = kθ·|θ| + floor_θ (rad²).
"""

import sympy as sp

from .functions import Fabs
from .omniwheel import displacement_from_twist


def twist_from_wheel_rates(rates, wheel_radius, track_width):
    """(v, ω) = (r·(φ̇R + φ̇L)/2, r·(φ̇R − φ̇L)/b) from (φ̇L, φ̇R)."""
    left, right = rates
    return sp.Matrix([wheel_radius * (right + left) / 2, wheel_radius * (right - left) / track_width])


def wheel_rates_from_twist(twist, wheel_radius, track_width):
    """(φ̇L, φ̇R) = ((v − ω·b/2)/r, (v + ω·b/2)/r) from (v, ω)."""
    v, omega = twist
    return sp.Matrix([(v - omega * track_width / 2) / wheel_radius, (v + omega * track_width / 2) / wheel_radius])


def arc_displacement(arc_length, turn):
    """Body-frame displacement of the arc (s, θ): the SE(2) exponential of the twist
    (s, 0, θ) (omniwheel.displacement_from_twist), Δx = s·sinc(θ), Δy = s·(θ/2)·sinc²(θ/2),
    Δψ = θ."""
    return displacement_from_twist((arc_length, 0, turn))


def wheel_variances(increments, noise_gain, noise_floor):
    """σφ² = k·|Δφ| + floor (rad²) per wheel."""
    return [noise_gain * Fabs(d) + noise_floor for d in increments]


def axis_variances(arc_length, turn, noise):
    """(σs², σθ²) = (ks·|s| + floor_s, kθ·|θ| + floor_θ); noise = (ks, floor_s, kθ, floor_θ)."""
    return [noise[0] * Fabs(arc_length) + noise[1], noise[2] * Fabs(turn) + noise[3]]


def displacement_covariance(jacobian, variances):
    """Σ_Δ = G diag(variances) Gᵀ."""
    return jacobian * sp.diag(*variances) * jacobian.T
