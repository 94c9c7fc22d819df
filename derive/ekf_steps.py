"""The filters' linear-algebra steps, shared by both EKFs and every backend.

Each is a 3×3 block with a symmetric covariance: read from its upper triangle (the entries
P[0,0], P[0,1], P[0,2], P[1,1], P[1,2], P[2,2]) and written with each pair (i, j), (j, i)
from one expression, so that the result is exactly symmetric by construction.

    propagated covariance   P' = F P Fᵀ + G Σ Gᵀ                 (the prediction)
    transformed covariance  C' = A C Aᵀ                          (a change of variables)
    bearing update          S = h P hᵀ + R,  ν²/S,  K = P h / S,
                            x' = x + K ν (unwrapped),
                            P' = (I − K hᵀ) P (I − K hᵀ)ᵀ + R K Kᵀ  (Joseph form)
    circle clearance        g(p) = α uₓ + β u_y + γ |u|², u = p − L₁ (zero on the circle
                            through three landmarks), ∇gᵀ C ∇g and σ² ∇gᵀ J Jᵀ ∇g

With calibration states c (up to three: the odometry's, appended to the state; their
covariance Pc and the cross-covariance C = cov(x, c), 3×3 with unused columns zero):

    calibrated propagation  x' = f(x, Δ(c)), B = G D (D = ∂Δ/∂c):
                            P' = F P Fᵀ + G Σ Gᵀ + F C Bᵀ + B Cᵀ Fᵀ + B Pc Bᵀ, C' = F C + B Pc
    calibration update      (h on x only) K_c = Cᵀ h / S, c' = c + K_c ν,
                            C' = (I − K hᵀ) C, Pc' = Pc − (Cᵀ h)(Cᵀ h)ᵀ / S
    joint pivots            the L D Lᵀ pivots of [[P, C], [Cᵀ, Pc]] / scale + tolerance·I

The Joseph form keeps P' positive semidefinite whatever the rounding of K (Bucy & Joseph
1968); with h = e_k (a basis bearing of the angular state) the same expressions lose their
zero terms. Derivation: docs/mathematics.md, "The filter steps".
"""

import sympy as sp

from .functions import Fabs
from .triangulation import landmark_points

UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
"""The entries a symmetric 3×3 is read from and computed for."""


def symmetric(flat):
    """The symmetric 3×3 of a flat row-major symbol list, from its upper triangle."""
    m = sp.zeros(3, 3)
    for i, j in UPPER:
        m[i, j] = m[j, i] = flat[3 * i + j]
    return m


def mirrored(matrix):
    """A 3×3 whose (j, i) entries are its (i, j) entries (the same expressions)."""
    m = sp.zeros(3, 3)
    for i, j in UPPER:
        m[i, j] = m[j, i] = matrix[i, j]
    return m


def _unstaged(prefix, matrix):
    return matrix


def propagated_covariance(f, p, g, sigma, stage=_unstaged):
    """F P Fᵀ + G Σ Gᵀ (P, Σ symmetric), upper triangle mirrored, in the stages F P, G Σ,
    (F P) Fᵀ, (G Σ) Gᵀ and their sum (``stage(prefix, matrix)`` names a stage's entries:
    derivation.py's intermediate symbols, which keep the generated code to this order)."""
    fpf = stage("fpf", mirrored(stage("fp", f * p) * f.T))
    gsg = stage("gsg", mirrored(stage("gs", g * sigma) * g.T))
    return mirrored(fpf + gsg)


def transformed_covariance(a, c, stage=_unstaged):
    """A C Aᵀ (C symmetric), upper triangle mirrored, in the stages A C and (A C) Aᵀ."""
    return mirrored(stage("ac", a * c) * a.T)


def bearing_update(state, p, h, innovation, noise, stage=_unstaged):
    """(S, ν²/S, x + K ν, Joseph P') of a scalar bearing measurement with row h, in the
    stages P h, S = hᵀ (P h) + R, K = (P h)/S, A = I − K hᵀ, M = A P, then M Aᵀ + R K Kᵀ: the
    product of A is formed before it meets P, as the Joseph form must be evaluated (an
    expanded form cancels where P is nearly singular and h large)."""
    h = sp.Matrix(h)
    ph = stage("ph", p * h)
    variance = stage("variance", sp.Matrix([(h.T * ph)[0, 0] + noise]))[0, 0]
    gain = stage("gain", ph / variance)
    a = stage("a", sp.eye(3) - gain * h.T)
    m = stage("m", a * p)
    covariance = mirrored(m * a.T + noise * gain * gain.T)
    return variance, innovation * innovation / variance, sp.Matrix(state) + gain * innovation, covariance


def calibrated_propagated_covariance(f, p, g, sigma, cross, pc, d, stage=_unstaged):
    """(P', C') of a prediction with calibration states: B = G D, then P' = F P Fᵀ + G Σ Gᵀ
    + M + Mᵀ + (B Pc) Bᵀ with M = (F C) Bᵀ (upper triangle mirrored) and C' = F C + B Pc, in
    the stages F P, (F P) Fᵀ, G Σ, (G Σ) Gᵀ, B, F C, B Pc, M. The augmented state's F is
    [[F, B], [0, I]]: this is its F P Fᵀ + Q written by blocks."""
    b = stage("b", g * d)
    fpf = stage("fpf", mirrored(stage("fp", f * p) * f.T))
    gsg = stage("gsg", mirrored(stage("gs", g * sigma) * g.T))
    fc = stage("fc", f * cross)
    bpc = stage("bpc", b * pc)
    m = stage("m", fc * b.T)
    return mirrored(fpf + gsg + m + m.T + bpc * b.T), fc + bpc


def calibration_update(p, cross, pc, calibration, h, innovation, noise, stage=_unstaged):
    """(c', C', Pc') of a scalar measurement with row h on x alone (the calibration does not
    enter it): S = hᵀ P h + R, K = P h / S, u = Cᵀ h, c' = c + u ν / S, C' = C − K uᵀ and
    Pc' = Pc − u uᵀ / S, in the stages P h, S, K, u. The augmented Joseph form's blocks: its
    x-block is the plain update's, and for the optimal gain (I − K hᵀ) P h = R K makes the
    cross terms collapse to these."""
    h = sp.Matrix(h)
    ph = stage("ph", p * h)
    variance = stage("variance", sp.Matrix([(h.T * ph)[0, 0] + noise]))[0, 0]
    gain = stage("gain", ph / variance)
    u = stage("u", cross.T * h)
    moved = sp.Matrix(calibration) + u * (innovation / variance)
    reduced = sp.zeros(3, 3)
    for i, j in UPPER:
        reduced[i, j] = reduced[j, i] = pc[i, j] - u[i] * u[j] / variance
    return moved, cross - gain * u.T, reduced


def joint_pivots(p, cross, pc, scale, tolerance, stage=_unstaged):
    """The six pivots of the L D Lᵀ factorization of A = [[P, C], [Cᵀ, Pc]] / scale +
    tolerance·I: all positive exactly when the lowest eigenvalue of the joint covariance is
    above −tolerance·scale (up to rounding). A is scaled first (every entry at most
    1 + tolerance); each column of L is a stage."""
    joint = sp.zeros(6, 6)
    for i in range(3):
        for j in range(3):
            joint[i, j], joint[i, 3 + j], joint[3 + j, i], joint[3 + i, 3 + j] = (
                p[i, j],
                cross[i, j],
                cross[i, j],
                pc[i, j],
            )
    entries = [joint[i, j] / scale + (tolerance if i == j else 0) for i in range(6) for j in range(i, 6)]
    upper = stage("scaled", sp.Matrix(entries))
    a = sp.zeros(6, 6)
    k = 0
    for i in range(6):
        for j in range(i, 6):
            a[i, j] = a[j, i] = upper[k]
            k += 1
    pivots, lower = [], sp.zeros(6, 6)
    for j in range(6):
        d = a[j, j] - sum((lower[j, k] ** 2 * pivots[k] for k in range(j)), sp.S.Zero)
        d = stage(f"d{j}", sp.Matrix([d]))[0]
        pivots.append(d)
        if j < 5:
            column = [
                (a[i, j] - sum((lower[i, k] * lower[j, k] * pivots[k] for k in range(j)), sp.S.Zero)) / d
                for i in range(j + 1, 6)
            ]
            column = stage(f"l{j}", sp.Matrix(column))
            for i, value in zip(range(j + 1, 6), column):
                lower[i, j] = value
    return sp.Matrix(pivots)


def largest_entry(entries, stage=_unstaged):
    """max |m_ij| over the given entries, three at a time (the maxima of each three a stage)."""
    triples = [entries[k : k + 3] for k in range(0, len(entries), 3)]
    if len(triples) == 1:
        return sp.Max(*[Fabs(e) for e in entries])
    parts = stage("largest", sp.Matrix([sp.Max(*[Fabs(e) for e in triple]) for triple in triples]))
    return sp.Max(*parts)


def symmetry(m, stage=_unstaged):
    """(max |m_ij|, max |m_ij − m_ji|, ½(m + mᵀ)) of a full 3×3."""
    pairs = [(i, j) for i, j in UPPER if i != j]
    symmetrized = sp.zeros(3, 3)
    for i, j in UPPER:
        symmetrized[i, j] = symmetrized[j, i] = m[i, j] if i == j else sp.Rational(1, 2) * (m[i, j] + m[j, i])
    return largest_entry(list(m), stage), largest_entry([m[i, j] - m[j, i] for i, j in pairs]), symmetrized


def ldl_pivots(c, scale, tolerance, stage=_unstaged):
    """The pivots d0, d1, d2 of the L D Lᵀ factorization of a = c / scale + tolerance·I (c
    symmetric): all positive exactly when the lowest eigenvalue of c is above
    −tolerance·scale (up to rounding). In the stages a (every entry at most 1 + tolerance:
    nothing after it can overflow, whatever the scale), l10 and l20, d1."""
    upper = stage("scaled", sp.Matrix([c[i, j] / scale + (tolerance if i == j else 0) for i, j in UPPER]))
    a = sp.zeros(3, 3)
    for (i, j), entry in zip(UPPER, upper):
        a[i, j] = a[j, i] = entry
    d0 = a[0, 0]
    l10, l20 = stage("column", sp.Matrix([a[0, 1] / d0, a[0, 2] / d0]))
    d1 = stage("d1", sp.Matrix([a[1, 1] - l10 * a[0, 1]]))[0]
    l21 = (a[1, 2] - l20 * a[0, 1]) / d1
    return sp.Matrix([d0, d1, a[2, 2] - l20 * a[0, 2] - l21 * l21 * d1])


def circle_form(landmarks):
    """(x₁, y₁, α, β, γ) of g(p) = α uₓ + β u_y + γ |u|², u = p − L₁: the determinant
    | u, |u|² ; b, |b|² ; c, |c|² | with b = L₂ − L₁, c = L₃ − L₁, zero exactly on the circle
    through the three landmarks (their line when collinear)."""
    (x1, y1), (x2, y2), (x3, y3) = landmark_points(landmarks)
    bx, by, cx, cy = x2 - x1, y2 - y1, x3 - x1, y3 - y1
    b2, c2 = bx * bx + by * by, cx * cx + cy * cy
    return sp.Matrix([x1, y1, by * c2 - cy * b2, cx * b2 - bx * c2, bx * cy - by * cx])


def circle_terms(circle, position, c):
    """(g, ∇g, ∇gᵀ C ∇g) of a circle form at a position, C the 2×2 position covariance."""
    x1, y1, alpha, beta, gamma = circle
    ux, uy = position[0] - x1, position[1] - y1
    g = alpha * ux + beta * uy + gamma * (ux * ux + uy * uy)
    gradient = sp.Matrix([alpha + 2 * gamma * ux, beta + 2 * gamma * uy])
    return g, gradient, (gradient.T * c[:2, :2] * gradient)[0, 0]


def circle_clearance(circle, pose, covariance, jacobian, variance):
    """(g², ∇gᵀ C ∇g, σ² ∇gᵀ (J Jᵀ)[:2, :2] ∇g): the squared value of the circle form and its
    first-order variance from the pose covariance C and from one triangulation of the
    sensor's own noise (J the triangulation Jacobian, σ² the bearing variance)."""
    g, gradient, spread = circle_terms(circle, pose, covariance)
    jj = jacobian[:2, :] * jacobian[:2, :].T
    return g * g, spread, variance * (gradient.T * jj * gradient)[0, 0]
