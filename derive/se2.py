"""Planar rigid motions the runtime needs beyond composition: between, and the logarithm.

Poses compose as a ⊕ b (pose_ekf.compose) with the inverse a⁻¹ (mount.inverse). Each
closed form is checked here, when it is built, to be what it stands for:

    between   Δ = a⁻¹ ⊕ b = (R(−aψ)·(b_xy − a_xy), bψ − aψ)        (checked against the composition)
    exp       Δ = (V(c)·(a, b), c), V(c) = [[S, −C], [C, S]]      (omniwheel.displacement_from_twist)
    log       ξ = (V(c)⁻¹·Δ_xy, c) = ((S·Δx + C·Δy)/(S² + C²), (S·Δy − C·Δx)/(S² + C²), Δψ)

with S = sinc c and C = (1 − cos c)/c = (c/2)·sinc²(c/2), so exp and log are exact and
smooth through c = 0 (the one small-angle rule: sinc, exact at 0). log inverts exp for
|Δψ| < 2π, where S² + C² = sinc²(c/2) > 0 (checked: exp(log Δ) = Δ).
"""

import sympy as sp

from .functions import Sinc
from .mount import _require_equal, inverse, rotation
from .omniwheel import displacement_from_twist as exp
from .pose_ekf import compose

__all__ = ["between", "exp", "log"]


def between(start, end):
    """Δ = start⁻¹ ⊕ end = (R(−ψs)·(end_xy − start_xy), ψe − ψs) (heading unwrapped): the
    displacement from start to end in the frame of start."""
    position = rotation(-start[2]) * (sp.Matrix(end[:2]) - sp.Matrix(start[:2]))
    closed = sp.Matrix([position[0], position[1], end[2] - start[2]])
    _require_equal(closed, compose(inverse(start), end), "the displacement start⁻¹ ⊕ end")
    return closed


def log(delta):
    """The constant twist ξ = (a, b, c) whose exp is Δ: the 2×2 system V(c)·(a, b) = Δ_xy
    solved in closed form, c = Δψ."""
    d0, d1, c = delta
    half = c / 2
    s, v = Sinc(c), half * Sinc(half) * Sinc(half)
    determinant = s * s + v * v
    twist = sp.Matrix([(s * d0 + v * d1) / determinant, (s * d1 - v * d0) / determinant, c])
    back = exp(list(twist)) - sp.Matrix(delta)
    if any(sp.cancel(e) != 0 for e in back):
        raise ArithmeticError("derive/se2.py: exp(log Δ) is not Δ")
    return twist
