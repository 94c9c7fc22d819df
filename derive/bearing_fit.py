"""One bearing's terms of the normal equations of the maximum-likelihood pose.

A bearing h(p) predicted from the pose p solved for (unwrapped), measured as θ with weight
w = 1/σ² (any common scale):

    r = wrap(θ − h(p)),   cost w·r²,
    H = ∂h/∂p (1×3),      N = w·HᵀH,   g = w·Hᵀr,   S = w·r·∇²h,

so that over the bearings of a pose, (ΣN)·Δ = Σg is the Gauss–Newton step and
(ΣN − ΣS)·Δ = Σg the Newton step of the cost Σ w·r² (whose Hessian is 2·Σ w·(HᵀH − r·∇²h)).
N and S are symmetric and given as their upper triangles (00, 01, 02, 11, 12, 22). H and
∇²h are derivatives of the unwrapped h, never of the wrap. The runtime sums the terms of
a pose's bearings (runtime/pose_solver.py); the C n-bearing triangulation does the same.
"""

import sympy as sp

from .functions import WrapAngle

UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
"""The entries of a symmetric 3×3 kept, in order."""


def upper(matrix):
    """The upper triangle of a symmetric 3×3 as a column, in UPPER's order."""
    return sp.Matrix([matrix[i, j] for i, j in UPPER])


def normal_terms(bearing, pose, measured, weight):
    """(intermediates, {output: expression}) of one bearing's terms: the predicted bearing
    (wrapped), the residual, the Jacobian row H, the cost, N, g and S (module docs), with
    ``bearing`` the unwrapped h in the symbols ``pose``."""
    row = sp.Matrix([bearing]).jacobian(sp.Matrix(pose))
    hessian = sp.hessian(bearing, pose)
    residual_symbol = sp.Symbol("residual_value", real=True)
    h = sp.Matrix(row)
    definitions = ((residual_symbol, WrapAngle(measured - bearing)),)
    for k, entry in enumerate(row):
        if not entry.is_number:  # a constant (∂θ/∂ψ = −1 without an offset) stays one: its products fold
            h[k] = sp.Symbol(f"row_{k}", real=True)
            definitions += ((h[k], entry),)
    r = residual_symbol
    return definitions, {
        "bearing": WrapAngle(bearing),
        "residual": WrapAngle(measured - bearing),  # r's own expression: marked as an angle
        "jacobian": h,
        "cost": weight * r * r,
        "normal": upper(weight * h.T * h),
        "gradient": weight * r * h.T,
        "curvature": upper(weight * r * hessian),
    }
