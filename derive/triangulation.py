"""Three-landmark triangulation and its error propagation, as sympy expressions.

Bearings θ1..θ3 (robot frame) to landmarks (x1, y1), (x2, y2), (x3, y3) give the pose
(x, y, ψ). Three position forms are built:

* ``homogeneous_position_and_reliability`` (the default): two of ToTal's circles
  (Pierlot & Van Droogenbroeck, T-RO 2014), their centres multiplied through by
  s12 = sin(θ2−θ1) and s23 = sin(θ3−θ2). Every cot becomes a cos/sin pair, and the one
  remaining division is by |E|², which vanishes only on the circle through the three
  landmarks, so a robot in line with two landmarks (s = 0, where ToTal has an infinite
  cot) is triangulated exactly, without clamping.
* ``total_position_and_determinant``: the published ToTal with cot clamped to ±1e8.
* ``font_llagunes_position``: the paper's Appendix, Eq. A.7 (circle intersection in a
  frame at landmark 2 whose x' axis points at landmark 3).

Derivatives do not differentiate these forms: by the inverse function theorem
J = ∂pose/∂θ = H⁻¹ with H = ∂θ/∂pose, whose rows [(yi − y)/di², −(xi − x)/di², −1] are
evaluated at the triangulated pose. Second derivatives follow from ∂J/∂p = −J (∂H/∂p) J.
The derivations and the reasons for each form: docs/mathematics.md, "Triangulation" and
"Derivatives of the triangulation".
"""

import sympy as sp

from .functions import Fabs, InfinityUnlessPositive, WrapAngle

COT_CLAMP = sp.Float(1e8)


def bearing(landmark, position, heading):
    """θ = atan2(yl − y, xl − x) − ψ, unwrapped (docs/mathematics.md, "Conventions")."""
    return sp.atan2(landmark[1] - position[1], landmark[0] - position[0]) - heading


def landmark_points(landmarks):
    """Split the flat (x1, y1, x2, y2, x3, y3) into three points."""
    return [(landmarks[2 * i], landmarks[2 * i + 1]) for i in range(3)]


def bearing_difference_sin_cos(bearings):
    """(s12, c12), (s23, c23), (s31, c31) for θ2−θ1, θ3−θ2, θ1−θ3.

    The third pair comes from the first two by the angle-sum identities, since
    θ1 − θ3 = −((θ2 − θ1) + (θ3 − θ2)): two sin/cos pairs instead of three.
    """
    t1, t2, t3 = bearings
    s12, c12 = sp.sin(t2 - t1), sp.cos(t2 - t1)
    s23, c23 = sp.sin(t3 - t2), sp.cos(t3 - t2)
    s31 = -(s12 * c23 + c12 * s23)
    c31 = c12 * c23 - s12 * s23
    return (s12, c12), (s23, c23), (s31, c31)


def homogeneous_position_and_reliability(bearings, landmarks):
    """Position (x, y) and Pierlot's reliability 1/|D| from two of ToTal's circles, in
    homogeneous form (no sine divides).

    With x1' = x1 − x2, y1' = y1 − y2, x3' = x3 − x2, y3' = y3 − y2, the circle centres
    relative to landmark 2, scaled by the sines of their bearing differences:
      C12 = (X12, Y12) = (s12·x1' + c12·y1', s12·y1' − c12·x1')
      C23 = (X23, Y23) = (s23·x3' − c23·y3', s23·y3' + c23·x3')
    The robot is landmark 2's mirror image in the line of centres: with
    E = s23·C12 − s12·C23 and JE = (−E_y, E_x),
      (x, y) = L2 + (C12 × C23)·JE/|E|²,
      1/|D| = |s12·s23·s31·(C12 × C23)| / |K31·|E|²|,
    K31 = s31·(x1'x3' + y1'y3') + c31·(x1'y3' − x3'y1'). E = 0 only on the circle through
    the three landmarks or at landmark 2; a robot in line with two landmarks is exact.
    Source: ToTal (Pierlot & Van Droogenbroeck 2014); derivation in docs/mathematics.md,
    "The two-circle homogeneous form" and "Reliability and the relative singular threshold".
    """
    (l1x, l1y), (l2x, l2y), (l3x, l3y) = landmark_points(landmarks)
    (s12, c12), (s23, c23), (s31, c31) = bearing_difference_sin_cos(bearings)
    x1, y1 = l1x - l2x, l1y - l2y
    x3, y3 = l3x - l2x, l3y - l2y
    X12, Y12 = s12 * x1 + c12 * y1, s12 * y1 - c12 * x1
    X23, Y23 = s23 * x3 - c23 * y3, s23 * y3 + c23 * x3
    ex, ey = s23 * X12 - s12 * X23, s23 * Y12 - s12 * Y23
    cross = X12 * Y23 - Y12 * X23
    squared = ex * ex + ey * ey
    ratio = cross / squared
    K31 = s31 * (x1 * x3 + y1 * y3) + c31 * (x1 * y3 - x3 * y1)
    reliability = Fabs(s12 * s23 * s31 * cross / (K31 * squared))
    return (l2x - ratio * ey, l2y + ratio * ex), reliability


LANDMARK_CLEARANCE = sp.Float(1e-9)
"""Positions closer to a landmark than about this fraction of the layout are refused."""


def bearing_consistency(rotated, landmarks):
    """r1·r2 − ρ·g and r2·r3 − ρ·g, with ri the rotated landmark vectors
    (rotated_landmark_vectors), g = |L1 − L2|² + |L3 − L2|² and ρ = LANDMARK_CLEARANCE:
    positive when the position reproduces each bearing difference modulo 2π and is not
    within about ρ·ℓ/2 of a landmark (ℓ the largest landmark gap).

    ri·rj = |ui|·|uj|·cos(e) with ui = Li − p and e the angle by which the position misses
    θj − θi: negative where the circle construction matched the difference only modulo π.
    Why, and the landmark clearance: docs/mathematics.md, "The consistency terms".
    """
    (x1, y1), (x2, y2), (x3, y3) = landmark_points(landmarks)
    clearance = LANDMARK_CLEARANCE * ((x1 - x2) ** 2 + (y1 - y2) ** 2 + (x3 - x2) ** 2 + (y3 - y2) ** 2)
    r1, r2, r3 = rotated
    return (r1[0] * r2[0] + r1[1] * r2[1] - clearance, r2[0] * r3[0] + r2[1] * r3[1] - clearance)


def flagged_reliability(reliability, consistency):
    """The reliability, made +∞ where a consistency term is not positive."""
    return reliability + InfinityUnlessPositive(*consistency)


def total_position_and_determinant(bearings, landmarks):
    """Published ToTal: cot clamped to ±1e8, x = x2 + k31'(y12' − y23')/D, y = y2 + k31'(x23' − x12')/D."""
    t1, t2, t3 = bearings
    (l1x, l1y), (l2x, l2y), (l3x, l3y) = landmark_points(landmarks)

    def clamped_cot(angle):
        return sp.Max(-COT_CLAMP, sp.Min(COT_CLAMP, sp.cos(angle) / sp.sin(angle)))

    x1, y1 = l1x - l2x, l1y - l2y
    x3, y3 = l3x - l2x, l3y - l2y
    t12, t23 = clamped_cot(t2 - t1), clamped_cot(t3 - t2)
    t31 = sp.Max(-COT_CLAMP, sp.Min(COT_CLAMP, (1 - t12 * t23) / (t12 + t23)))
    x12, y12 = x1 + t12 * y1, y1 - t12 * x1
    x23, y23 = x3 - t23 * y3, y3 + t23 * x3
    x31, y31 = (x3 + x1) + t31 * (y3 - y1), (y3 + y1) - t31 * (x3 - x1)
    k31 = x1 * x3 + y1 * y3 + t31 * (x1 * y3 - x3 * y1)
    det = (x12 - x23) * (y23 - y31) - (y12 - y23) * (x23 - x31)
    inv_det = 1 / det
    return (l2x + k31 * (y12 - y23) * inv_det, l2y + k31 * (x23 - x12) * inv_det), det


def font_llagunes_position(bearings, landmarks):
    """Paper Eq. A.7: α = θ2−θ1, β = θ3−θ2, frame at landmark 2 with x' toward landmark 3,
    η = (x3' − x1' − y1'·cotα)/(x3'·cotβ − y1' + x1'·cotα), xR' = x3'(1 − η·cotβ)/(1 + η²),
    yR' = −η·xR', rotated back by φ = atan2(y3 − y2, x3 − x2). Singular where xR' → 0."""
    t1, t2, t3 = bearings
    (l1x, l1y), (l2x, l2y), (l3x, l3y) = landmark_points(landmarks)
    phi = sp.atan2(l3y - l2y, l3x - l2x)
    cphi, sphi = sp.cos(phi), sp.sin(phi)
    x3p = (l3x - l2x) * cphi + (l3y - l2y) * sphi
    x1p = (l1x - l2x) * cphi + (l1y - l2y) * sphi
    y1p = -(l1x - l2x) * sphi + (l1y - l2y) * cphi
    cot_a = sp.cos(t2 - t1) / sp.sin(t2 - t1)
    cot_b = sp.cos(t3 - t2) / sp.sin(t3 - t2)
    eta = (x3p - x1p - y1p * cot_a) / (x3p * cot_b - y1p + x1p * cot_a)
    xr = x3p * (1 - eta * cot_b) / (1 + eta * eta)
    yr = -eta * xr
    return l2x + xr * cphi - yr * sphi, l2y + xr * sphi + yr * cphi


def rotated_landmark_vectors(position, bearings, landmarks):
    """ri = R(−(θi − θ1))·(Li − p), i = 1..3: each landmark's vector from p turned by its
    bearing's difference to θ1. For bearings that admit a pose, all three point along
    ψ + θ1 (landmark i is seen at the world angle ψ + θi), with lengths di. The rotations
    reuse the sin/cos pairs of the bearing differences."""
    (s12, c12), _, (s31, c31) = bearing_difference_sin_cos(bearings)
    rotations = [(0, 1), (s12, c12), (-s31, c31)]  # sin, cos of θi − θ1
    vectors = []
    for (lx, ly), (s, c) in zip(landmark_points(landmarks), rotations):
        ux, uy = lx - position[0], ly - position[1]
        vectors.append((c * ux + s * uy, c * uy - s * ux))
    return vectors


def unwrapped_heading(rotated, bearings):
    """ψ = atan2(v) − θ1 with v = r1 + r2 + r3, the rotated landmark vectors' sum
    (unwrapped; wrap only the output).

    v is the distance-weighted sum of the three directions of ψ + θ1. For bearings that
    admit a pose this equals atan2(y1 − y, x1 − x) − θ1, but far landmarks dominate, so
    the heading stays accurate next to landmark 1 (where its direction is lost).
    """
    vx = sum(r[0] for r in rotated)
    vy = sum(r[1] for r in rotated)
    return sp.atan2(vy, vx) - bearings[0]


def wrapped_pose(position, bearings, landmarks, rotated=None):
    """(x, y, wrap(ψ)) as a 3-vector; ``rotated`` the rotated landmark vectors if they are
    named already."""
    rotated = rotated or rotated_landmark_vectors(position, bearings, landmarks)
    return sp.Matrix([position[0], position[1], WrapAngle(unwrapped_heading(rotated, bearings))])


def bearing_jacobian(position, landmarks):
    """H = ∂θ/∂(x, y, ψ): rows [(yi − y)/di², −(xi − x)/di², −1]."""
    rows = []
    for lx, ly in landmark_points(landmarks):
        dx, dy = lx - position[0], ly - position[1]
        inv_d2 = 1 / (dx * dx + dy * dy)
        rows.append([dy * inv_d2, -dx * inv_d2, -1])
    return sp.Matrix(rows)


def inverse_3x3(matrix):
    """M⁻¹ = adj(M)/det(M) from explicit 2×2 cofactors, det expanded along the first row.

    Written out because sympy's adjugate() simplifies the entries, which is slow for these.
    """
    m = matrix

    def cofactor(i, j):
        rows = [r for r in range(3) if r != i]
        cols = [c for c in range(3) if c != j]
        minor = m[rows[0], cols[0]] * m[rows[1], cols[1]] - m[rows[0], cols[1]] * m[rows[1], cols[0]]
        return minor if (i + j) % 2 == 0 else -minor

    adj = sp.Matrix(3, 3, lambda i, j: cofactor(j, i))
    inv_det = 1 / sum(m[0, j] * adj[j, 0] for j in range(3))
    return adj * inv_det


def pose_jacobian(position, landmarks):
    """J = ∂(x, y, ψ)/∂θ = H⁻¹ evaluated at the triangulated position."""
    return inverse_3x3(bearing_jacobian(position, landmarks))


def pose_hessian_diagonal(position, landmarks, jacobian):
    """Column k holds ∂²pose/∂θk² = Σ_m (∂J/∂p_m)[:, k] J[m, k], with ∂J/∂p_m = −J (∂H/∂p_m) J.

    H does not depend on ψ, so m runs over x and y only. ``jacobian`` is J at ``position``
    (pass symbols to keep the expressions staged); ``position`` must be two symbols.
    """
    h = bearing_jacobian(position, landmarks)
    dj = [-jacobian * h.diff(p) * jacobian for p in position]
    columns = [sum((dj[m][:, k] * jacobian[m, k] for m in range(2)), sp.zeros(3, 1)) for k in range(3)]
    return sp.Matrix.hstack(*columns)


def first_order_covariance(jacobian, sigma):
    """Cov(pose) ≈ J diag(σ1², σ2², σ3²) Jᵀ (paper, Section 3)."""
    return jacobian * sp.diag(*[s * s for s in sigma]) * jacobian.T


def second_order_bias(hessian_diagonal, sigma):
    """E[δpose] ≈ ½ Σk (∂²pose/∂θk²) σk² (paper, Section 3)."""
    return sum((hessian_diagonal[:, k] * sigma[k] * sigma[k] for k in range(3)), sp.zeros(3, 1)) / 2
