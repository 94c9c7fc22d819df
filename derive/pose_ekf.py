"""The pose-state EKF models (the baseline the paper compares with).

Motion: pose' = pose ⊕ Δ, composing the body-frame displacement Δ = (Δx, Δy, Δψ):
    x' = x + cosψ·Δx − sinψ·Δy,  y' = y + sinψ·Δx + cosψ·Δy,  ψ' = ψ + Δψ.
Measurement: the bearing to landmark (xl, yl), θ = atan2(yl − y, xl − x) − ψ, nonlinear,
with Jacobian row [(yl − y)/d², −(xl − x)/d², −1].
"""

import sympy as sp

from .triangulation import bearing


def compose(pose, delta):
    """pose ⊕ Δ (heading unwrapped)."""
    x, y, psi = pose
    dx, dy, dpsi = delta
    c, s = sp.cos(psi), sp.sin(psi)
    return sp.Matrix([x + c * dx - s * dy, y + s * dx + c * dy, psi + dpsi])


def compose_jacobians(pose, delta):
    """(∂(pose ⊕ Δ)/∂pose, ∂(pose ⊕ Δ)/∂Δ)."""
    composed = compose(pose, delta)
    return composed.jacobian(sp.Matrix(pose)), composed.jacobian(sp.Matrix(delta))


def bearing_measurement(pose, landmark):
    """(θ unwrapped, its 1×3 Jacobian with respect to the pose)."""
    value = bearing(landmark, pose[:2], pose[2])
    return value, sp.Matrix([value]).jacobian(sp.Matrix(pose))
