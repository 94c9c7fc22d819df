"""The filters' linear-algebra steps written again from their definitions, in casadi: the
propagation F P Fᵀ + G Σ Gᵀ and the change of variables A C Aᵀ as plain products; the
scalar update in its optimal-gain form P − K S Kᵀ (equal to the Joseph form for K = P h/S
in exact arithmetic, by another route); the L D Lᵀ pivots from the leading minors; the
circle form as the determinant it stands for, its gradient by AD."""

import casadi as ca


def square(flat):
    """A row-major flat 9-vector as a 3×3."""
    return ca.reshape(flat, 3, 3).T


def propagated_covariance(state_jacobian, covariance, noise_jacobian, noise_covariance):
    f, p, g, s = (square(v) for v in (state_jacobian, covariance, noise_jacobian, noise_covariance))
    return {"covariance_next": f @ p @ f.T + g @ s @ g.T}


def transformed_covariance(jacobian, covariance):
    a = square(jacobian)
    return {"covariance_next": a @ square(covariance) @ a.T}


def _update(state, covariance, row, innovation, noise):
    p = square(covariance)
    variance = row.T @ p @ row + noise
    gain = p @ row / variance
    return {
        "innovation_variance": variance,
        "nis": innovation * innovation / variance,
        "state_next": state + gain * innovation,
        "covariance_next": p - gain @ gain.T * variance,
    }


def bearing_update(state, covariance, row, innovation, noise):
    return _update(state, covariance, row, innovation, noise)


def _basis_update(k):
    def reference(state, covariance, innovation, noise):
        row = ca.DM([1.0 if j == k else 0.0 for j in range(3)])
        return _update(state, covariance, row, innovation, noise)

    return reference


basis_bearing_update_0, basis_bearing_update_1, basis_bearing_update_2 = (_basis_update(k) for k in range(3))


def largest_entry(matrix):
    return {"scale": ca.mmax(ca.fabs(matrix))}


def covariance_symmetry(matrix):
    m = square(matrix)
    return {"scale": ca.mmax(ca.fabs(m)), "asymmetry": ca.mmax(ca.fabs(m - m.T)), "symmetrized": (m + m.T) / 2}


def covariance_pivots(covariance, scale, tolerance):
    """The pivots of A = C / scale + tolerance·I from its leading principal minors:
    d0 = A00, d1 = M2 / M1, d2 = M3 / M2 (Mk the k × k minor)."""
    a = square(covariance) / scale + tolerance * ca.DM.eye(3)
    minors = [a[0, 0], ca.det(a[:2, :2]), ca.det(a)]
    return {"pivots": ca.vertcat(minors[0], minors[1] / minors[0], minors[2] / minors[1])}


def _form(landmarks, position):
    """g(p) = det | u, |u|² ; b, |b|² ; c, |c|² |, u = p − L1, b = L2 − L1, c = L3 − L1."""
    u = position - landmarks[0:2]
    b, c = landmarks[2:4] - landmarks[0:2], landmarks[4:6] - landmarks[0:2]
    rows = [ca.horzcat(v[0], v[1], ca.dot(v, v)) for v in (u, b, c)]
    return ca.det(ca.vertcat(*rows))


def circle_form(landmarks):
    """(x1, y1, α, β, γ): g(L1 + u) = α uₓ + β u_y + γ |u|², read off the determinant by AD at u = 0."""
    u = ca.SX.sym("u", 2)
    g = _form(landmarks, landmarks[0:2] + u)
    gradient = ca.substitute(ca.gradient(g, u), u, ca.DM.zeros(2))
    curvature = ca.substitute(ca.hessian(g, u)[0][0, 0], u, ca.DM.zeros(2)) / 2
    return {"circle": ca.vertcat(landmarks[0], landmarks[1], gradient, curvature)}


def _clearance_terms(circle, position, covariance):
    g = circle[2] * (position[0] - circle[0]) + circle[3] * (position[1] - circle[1])
    g = g + circle[4] * ((position[0] - circle[0]) ** 2 + (position[1] - circle[1]) ** 2)
    gradient = ca.gradient(g, position)
    c = square(covariance)[:2, :2]
    return g, gradient, gradient.T @ c @ gradient


def circle_clearance(circle, pose, covariance, jacobian, variance):
    position = ca.SX.sym("position", 2)
    g, gradient, spread = _clearance_terms(circle, position, covariance)
    j = square(jacobian)[:2, :]
    sensor = variance * gradient.T @ (j @ j.T) @ gradient
    values = [ca.substitute(v, position, pose[0:2]) for v in (g * g, spread, sensor)]
    return dict(zip(("value_squared", "spread", "sensor_spread"), values))


def triplet_circle_ratio(landmarks, pose, covariance):
    position = ca.SX.sym("position", 2)
    g = _form(landmarks, position)
    gradient = ca.gradient(g, position)
    spread = gradient.T @ square(covariance)[:2, :2] @ gradient
    return {"ratio": ca.substitute(g * g / spread, position, pose[0:2])}


def _joint(covariance, cross, calibration_covariance):
    p, c, pc = square(covariance), square(cross), square(calibration_covariance)
    return ca.vertcat(ca.horzcat(p, c), ca.horzcat(c.T, pc))


def calibrated_propagated_covariance(
    state_jacobian, covariance, noise_jacobian, noise_covariance, cross, calibration_covariance, calibration_jacobian
):
    """The augmented state (x, c): F_a = [[F, G D], [0, I]], Q_a = [[G Σ Gᵀ, 0], [0, 0]], F_a P_a F_aᵀ + Q_a."""
    f, g, d = square(state_jacobian), square(noise_jacobian), square(calibration_jacobian)
    fa = ca.vertcat(ca.horzcat(f, g @ d), ca.horzcat(ca.DM.zeros(3, 3), ca.DM.eye(3)))
    ga = ca.vertcat(g, ca.DM.zeros(3, 3))
    joint = fa @ _joint(covariance, cross, calibration_covariance) @ fa.T + ga @ square(noise_covariance) @ ga.T
    return {"covariance_next": joint[:3, :3], "cross_next": joint[:3, 3:]}


def calibration_update(covariance, cross, calibration_covariance, calibration, row, innovation, noise):
    """The augmented update with H = [h, 0] in its optimal-gain form P_a − K S Kᵀ."""
    joint = _joint(covariance, cross, calibration_covariance)
    h = ca.vertcat(row, ca.DM.zeros(3, 1))
    variance = h.T @ joint @ h + noise
    gain = joint @ h / variance
    updated = joint - gain @ gain.T * variance
    return {
        "calibration_next": calibration + gain[3:] * innovation,
        "cross_next": updated[:3, 3:],
        "calibration_covariance_next": updated[3:, 3:],
    }


def joint_pivots(covariance, cross, calibration_covariance, scale, tolerance):
    """The pivots from the leading principal minors of the scaled, shifted joint matrix."""
    a = _joint(covariance, cross, calibration_covariance) / scale + tolerance * ca.DM.eye(6)
    minors = [ca.det(a[:k, :k]) for k in range(1, 7)]
    return {"pivots": ca.vertcat(minors[0], *[minors[k] / minors[k - 1] for k in range(1, 6)])}


def transformed_cross(jacobian, cross):
    return {"cross_next": square(jacobian) @ square(cross)}
