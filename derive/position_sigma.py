"""The planner's score (anglestate plan, plan/model.py): the position accuracy of the
n-bearing ML pose from its information.

The bearings' unit-weight information of the robot pose (x, y, ψ) is N = Σ h hᵀ
(h = ∂θ/∂(x, y, ψ), one row per reflector in view), the ML covariance σb² N⁻¹. Its position
block is σb² S⁻¹ with S the Schur complement of n_ψψ:

    S = N_pp − n_pψ n_pψᵀ / n_ψψ,
    σ = σb / sqrt(λmin(S)),   λmin = det S / λmax,   λmax = tr S / 2 + sqrt((s00 − s11)²/4 + s01²),
    radius = σb sqrt(tr S⁻¹) = σb sqrt(tr S / det S)    (the RMS position error),

σ the square root of the largest eigenvalue of the position covariance (λmin by det/λmax:
no cancellation). For the runtime's singular rule the same of the sensor pose s (the laser
at m: p = s ⊕ m⁻¹, J = ∂p/∂s = [[1, 0, j0], [0, 1, j1], [0, 0, 1]]): N_s = Jᵀ N J, its Schur
complement S_s, and the squared position GDOP tr(S_s⁻¹) (plan/model.py compares it with
ℓ²/ε). Derivation: docs/plan.md, The model.
"""

import sympy as sp


def _unstaged(prefix, matrix):
    return matrix


def information_matrix(entries):
    """The symmetric 3×3 N of its entries n00, n01, n02, n11, n12, n22."""
    n00, n01, n02, n11, n12, n22 = entries
    return sp.Matrix([[n00, n01, n02], [n01, n11, n12], [n02, n12, n22]])


def schur(n, stage=_unstaged):
    """(s00, s01, s11) of S = N_pp − n_pψ n_pψᵀ / n_ψψ, in the stages n_pψ / n_ψψ and S."""
    ratio = stage("ratio", sp.Matrix([n[0, 2] / n[2, 2], n[1, 2] / n[2, 2]]))
    return stage(
        "schur", sp.Matrix([n[0, 0] - n[0, 2] * ratio[0], n[0, 1] - n[0, 2] * ratio[1], n[1, 1] - n[1, 2] * ratio[1]])
    )


def position_sigma(entries, to_robot, bearing_sigma, stage=_unstaged):
    """(S's entries (3,), σ, radius, tr(S_s⁻¹)) of the information ``entries`` (6), the
    Jacobian entries ``to_robot`` (j0, j1) and σb."""
    n = information_matrix(entries)
    s = schur(n, stage)
    s00, s01, s11 = s
    moments = stage("moments", sp.Matrix([s00 * s11 - s01 * s01, s00 + s11]))
    det, trace = moments
    largest = stage("largest", sp.Matrix([trace / 2 + sp.sqrt((s00 - s11) ** 2 / 4 + s01 * s01)]))[0]
    sigma = bearing_sigma / sp.sqrt(det / largest)
    radius = bearing_sigma * sp.sqrt(trace / det)
    j0, j1 = to_robot  # N_s = Jᵀ N J: the same N_pp, its last column N_pp j + n_pψ, jᵀ N_pp j + 2 jᵀ n_pψ + n_ψψ
    m02, m12 = n[0, 0] * j0 + n[0, 1] * j1 + n[0, 2], n[0, 1] * j0 + n[1, 1] * j1 + n[1, 2]
    column = stage("sensor", sp.Matrix([m02, m12, j0 * (m02 + n[0, 2]) + j1 * (m12 + n[1, 2]) + n[2, 2]]))
    sensor = sp.Matrix([[n[0, 0], n[0, 1], column[0]], [n[0, 1], n[1, 1], column[1]], list(column)])
    t00, t01, t11 = schur(sensor, lambda prefix, m: stage(f"sensor_{prefix}", m))
    gdop2 = (t00 + t11) / (t00 * t11 - t01 * t01)
    return s, sigma, radius, gdop2
