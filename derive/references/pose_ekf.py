"""The pose EKF's models written again: pose ⊕ Δ as the product of homogeneous SE(2)
matrices T(pose)·T(Δ) read back as (x, y, ψ) (ψ = ψ0 + Δψ, unwrapped), and the bearing
θ = atan2(yl − y, xl − x) − ψ, the definition; the Jacobians by AD."""

import casadi as ca

from .se2 import matrix


def compose(pose, delta):
    """pose ⊕ Δ from the product of homogeneous matrices; heading ψ + Δψ (unwrapped)."""
    product = matrix(pose) @ matrix(delta)
    return ca.vertcat(product[0, 2], product[1, 2], pose[2] + delta[2])


def bearing(pose, landmark):
    """θ = atan2(yl − y, xl − x) − ψ (unwrapped)."""
    return ca.atan2(landmark[1] - pose[1], landmark[0] - pose[0]) - pose[2]


def pose_compose(pose, delta):
    composed = compose(pose, delta)
    return {
        "pose_next": composed,
        "state_jacobian": ca.jacobian(composed, pose),
        "noise_jacobian": ca.jacobian(composed, delta),
    }


def bearing_to_landmark(pose, landmark):
    value = bearing(pose, landmark)
    return {"bearing": value, "jacobian": ca.jacobian(value, pose)}
