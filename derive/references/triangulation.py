"""The triangulation written again: heading first, by line intersection, not the circles
of derive/triangulation.py.

The robot sees landmark i along the world direction ψ + θi, so it lies on the line through
Li with normal ni = R(ψ)·(−sin θi, cos θi): ni·(Li − p) = 0 for i = 1, 2, 3. Three linear
equations in p (two unknowns) are consistent only when det[ni, ni·Li] = 0; with
ni·Li = cos ψ·(n0i·Li) + sin ψ·(n0i × Li) and det[R n0i] = det[n0i] that reads
cos ψ·A + sin ψ·B = 0 with A = det[n0i, n0i·Li], B = det[n0i, n0i × Li]. So
ψ = atan2(−A, B) up to π; p is the least-squares (here exact) intersection of the three
lines, (NᵀN)⁻¹Nᵀc, which stays well posed when two lines are parallel (the robot in line
with two landmarks: ToTal's pseudo-singularity). The π is resolved by the sign of
(L1 − p)·(cos(ψ + θ1), sin(ψ + θ1)) (a branch that adds a constant, so AD is unaffected).
A = B = 0 exactly on the circle through the landmarks, the true singularity.

Reliability 1/|D|: D = 4·(C12 − C23) × (C23 − C31) with Cij the circumcentre of
(Li, Lj, p), each from the textbook circumcentre formula (|D| is 8 × the area of the
triangle of the centres, mathematics.md). J, the Hessian diagonal, J diag(σ²) Jᵀ and
½ Σk ∂²pose/∂θk² σk² are AD of that pose.
"""

import casadi as ca
import numpy as np

from .se2 import rotation


def _det3(rows):
    """Determinant of a 3×3 given as three rows of three SX scalars (cofactor expansion)."""
    (a, b, c), (d, e, f), (g, h, i) = rows
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _points(landmarks):
    return [ca.vertcat(landmarks[2 * i], landmarks[2 * i + 1]) for i in range(3)]


def line_intersection_pose(bearings, landmarks):
    """(x, y, ψ unwrapped) from three bearings by heading-first line intersection."""
    points = _points(landmarks)
    normals0 = [ca.vertcat(-ca.sin(bearings[i]), ca.cos(bearings[i])) for i in range(3)]
    dots = [normals0[i][0] * points[i][0] + normals0[i][1] * points[i][1] for i in range(3)]
    crosses = [normals0[i][0] * points[i][1] - normals0[i][1] * points[i][0] for i in range(3)]
    a = _det3([(normals0[i][0], normals0[i][1], dots[i]) for i in range(3)])
    b = _det3([(normals0[i][0], normals0[i][1], crosses[i]) for i in range(3)])
    heading = ca.atan2(-a, b)
    turn = rotation(heading)
    normals = ca.horzcat(*[turn @ n for n in normals0]).T  # 3×2, row i = ni
    offsets = ca.vertcat(*[ca.dot(normals[i, :].T, points[i]) for i in range(3)])
    position = ca.solve(normals.T @ normals, normals.T @ offsets)
    # The lines fix ψ modulo π: the right one looks at landmark 1 forwards, not backwards.
    direction = ca.vertcat(ca.cos(heading + bearings[0]), ca.sin(heading + bearings[0]))
    ahead = ca.dot(points[0] - position, direction)
    heading = ca.if_else(ahead >= 0, heading, heading + np.pi)
    return ca.vertcat(position, heading)


def _circumcentre(p, q, r):
    """Centre of the circle through three points (2-vectors), the textbook formula, as
    (numerator 2-vector, denominator): centre = numerator/denominator, and the
    denominator (twice the signed area of the triangle) is 0 for collinear points."""
    d = 2 * (p[0] * (q[1] - r[1]) + q[0] * (r[1] - p[1]) + r[0] * (p[1] - q[1]))
    sp, sq, sr = ca.dot(p, p), ca.dot(q, q), ca.dot(r, r)
    ux = sp * (q[1] - r[1]) + sq * (r[1] - p[1]) + sr * (p[1] - q[1])
    uy = sp * (r[0] - q[0]) + sq * (p[0] - r[0]) + sr * (q[0] - p[0])
    return ca.vertcat(ux, uy), d


def reliability_model(position, landmarks):
    """1/|D| with D = 4·(C12 − C23) × (C23 − C31), Cij the circumcentre of (Li, Lj, p).

    With Cij = Nij/dij: 1/|D| = |d12·d23²·d31| / |4·U × V|, U = N12·d23 − N23·d12,
    V = N23·d31 − N31·d23, so a robot in line with two landmarks (dij = 0, a circle
    become a line, D infinite) mostly gives the right 0 instead of 0/0; there (exactly
    collinear) it may still be 0/0, and it is not compared (no domain draws it)."""
    points = _points(landmarks)
    n12, d12 = _circumcentre(points[0], points[1], position)
    n23, d23 = _circumcentre(points[1], points[2], position)
    n31, d31 = _circumcentre(points[2], points[0], position)
    u, v = n12 * d23 - n23 * d12, n23 * d31 - n31 * d23
    return ca.fabs(d12 * d23 * d23 * d31) / ca.fabs(4 * (u[0] * v[1] - u[1] * v[0]))


def hessian_diagonal(pose, bearings):
    """[a, k] = ∂²pose_a/∂θk², 3×3, by AD twice."""
    return ca.vertcat(*[ca.diag(ca.hessian(pose[a], bearings)[0]).T for a in range(3)])


def _pose_and_reliability(bearings, landmarks):
    pose = line_intersection_pose(bearings, landmarks)
    return pose, reliability_model(pose[:2], landmarks)


def triangulate(bearings, landmarks):
    """The pose and its reliability (every form of the triangulation: triangulate and the
    published ToTal, triangulate_total)."""
    pose, reliability = _pose_and_reliability(bearings, landmarks)
    return {"pose": pose, "reliability": reliability}


def triangulate_font_llagunes(bearings, landmarks):
    return {"pose": line_intersection_pose(bearings, landmarks)}


def triangulate_with_jacobian(bearings, landmarks):
    pose, reliability = _pose_and_reliability(bearings, landmarks)
    return {"pose": pose, "jacobian": ca.jacobian(pose, bearings), "reliability": reliability}


def pose_hessian_diagonal(bearings, landmarks):
    pose, reliability = _pose_and_reliability(bearings, landmarks)
    return {"hessian_diagonal": hessian_diagonal(pose, bearings), "reliability": reliability}


def pose_covariance(bearings, landmarks, sigma):
    pose, reliability = _pose_and_reliability(bearings, landmarks)
    jacobian = ca.jacobian(pose, bearings)
    return {"covariance": jacobian @ ca.diag(sigma * sigma) @ jacobian.T, "reliability": reliability}


def pose_bias(bearings, landmarks, sigma):
    pose, reliability = _pose_and_reliability(bearings, landmarks)
    return {"bias": 0.5 * hessian_diagonal(pose, bearings) @ (sigma * sigma), "reliability": reliability}
