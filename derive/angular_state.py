"""The angular-state process model (paper, Section 4).

The state is the vector of bearings θ = (θ1, θ2, θ3). Over one odometry interval the
robot moves by the body-frame displacement Δ = (Δx, Δy, Δψ), expressed in the old robot
frame. Landmark i, at distance di and bearing θi before the move, is then at
(di·cosθi − Δx, di·sinθi − Δy) in the old frame, so exactly
    θi' = atan2(di·sinθi − Δy, di·cosθi − Δx) − Δψ
(differentiated as θi plus the turn of that vector from the old direction; turned_bearing).
di is not in the state: it comes from triangulating θ, so F = ∂θ'/∂θ has off-diagonal
terms through ∂di/∂θ = ∂di/∂p · J (J the triangulation Jacobian). G = ∂θ'/∂Δ maps the
odometry covariance into the process noise Q = G Σ_Δ Gᵀ. A detection of landmark i
measures z = θi + noise: H = eᵢᵀ, linear, so it needs no generated code.
Derivation: docs/mathematics.md, "The angular-state EKF".
"""

import sympy as sp

from .triangulation import landmark_points


def predicted_bearing(bearing, distance, delta):
    """θ' = atan2(d·sinθ − Δy, d·cosθ − Δx) − Δψ (unwrapped)."""
    dx, dy, dpsi = delta
    return sp.atan2(distance * sp.sin(bearing) - dy, distance * sp.cos(bearing) - dx) - dpsi


def turned_bearing(bearing, distance, delta):
    """The same angle modulo 2π as θ + atan2(sinθ·Δx − cosθ·Δy, d − cosθ·Δx − sinθ·Δy) − Δψ:
    the moved landmark's components across and along its old direction, so that the
    atan2 is of the turn. The process model differentiates this form: without
    displacement the turn's components are exactly (0, d), so F = I exactly, whatever the
    rounding of sinθ and cosθ. The value comes from the plain form, which stays exact for
    huge displacements. Why both: docs/mathematics.md, "The turned form, F and G".
    """
    dx, dy, dpsi = delta
    sine, cosine = sp.sin(bearing), sp.cos(bearing)
    return bearing + sp.atan2(sine * dx - cosine * dy, distance - cosine * dx - sine * dy) - dpsi


def landmark_distances(position, landmarks):
    """di = |Li − p| for the three landmarks."""
    return [sp.sqrt((lx - position[0]) ** 2 + (ly - position[1]) ** 2) for lx, ly in landmark_points(landmarks)]


def distance_jacobian(position, landmarks, distances, pose_jacobian):
    """∂d/∂θ = ∂d/∂p · J[:2, :], with ∂di/∂p = −(Li − p)/di."""
    rows = []
    for (lx, ly), d in zip(landmark_points(landmarks), distances):
        dd_dp = sp.Matrix([[-(lx - position[0]) / d, -(ly - position[1]) / d]])
        rows.append(dd_dp * pose_jacobian[:2, :])
    return sp.Matrix.vstack(*rows)


def landmark_process_model(bearing, distance, delta):
    """One landmark's prediction with its distance d an input of its own: (θ' unwrapped,
    ∂θ'/∂θ, ∂θ'/∂d, ∂θ'/∂Δ as a 1×3 row), the value of the plain form, the derivatives
    of the turned form. process_model holds each di as a symbol in the same way."""
    turned = turned_bearing(bearing, distance, delta)
    return (
        predicted_bearing(bearing, distance, delta),
        turned.diff(bearing),
        turned.diff(distance),
        sp.Matrix([turned]).jacobian(sp.Matrix(delta)),
    )


def process_model(bearings, distances, delta, distance_jac):
    """(θ' unwrapped, F = ∂θ'/∂θ, G = ∂θ'/∂Δ), distances held as symbols so that
    F = diag(∂θi'/∂θi) + diag(∂θi'/∂di)·∂d/∂θ; F and G of the turned form."""
    landmarks = [landmark_process_model(t, d, delta) for t, d in zip(bearings, distances)]
    predicted = sp.Matrix([value for value, _, _, _ in landmarks])
    direct = sp.diag(*[by_bearing for _, by_bearing, _, _ in landmarks])
    through_distance = sp.diag(*[by_distance for _, _, by_distance, _ in landmarks])
    state_jacobian = direct + through_distance * distance_jac
    noise_jacobian = sp.Matrix.vstack(*[by_delta for _, _, _, by_delta in landmarks])
    return predicted, state_jacobian, noise_jacobian
