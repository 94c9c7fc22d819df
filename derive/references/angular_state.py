"""The angular-state prediction written again.

* ``angular_state_predict``: the bearings seen after the displacement,
  θi' = atan2(Li − p') − ψ' with (p', ψ') = pose(θ) ⊕ Δ (the pose by the line
  intersection of triangulation.py, ⊕ by the SE(2) matrices of pose_ekf.py), not the
  paper's atan2(di sin θi − Δy, di cos θi − Δx) − Δψ. F = ∂θ'/∂θ and G = ∂θ'/∂Δ by AD
  through the triangulation.
* ``bearing_prediction`` (one landmark, its distance an input): the landmark at
  d·(cos θ, sin θ) in the robot frame before the move, mapped into the frame after it,
  q = T(Δ)⁻¹·(d cos θ, d sin θ, 1) (solved), θ' = atan2(qy, qx): not the paper's
  atan2(d sin θ − Δy, d cos θ − Δx) − Δψ. Its three derivatives by AD.
"""

import casadi as ca

from . import pose_ekf
from .se2 import matrix
from .triangulation import line_intersection_pose, reliability_model


def angular_state_predict(bearings, landmarks, delta):
    pose = line_intersection_pose(bearings, landmarks)
    moved = pose_ekf.compose(pose, delta)
    predicted = ca.vertcat(
        *[pose_ekf.bearing(moved, ca.vertcat(landmarks[2 * i], landmarks[2 * i + 1])) for i in range(3)]
    )
    return {
        "bearings_next": predicted,
        "state_jacobian": ca.jacobian(predicted, bearings),
        "noise_jacobian": ca.jacobian(predicted, delta),
        "reliability": reliability_model(pose[:2], landmarks),
    }


def bearing_prediction(bearing, distance, delta):
    landmark = ca.vertcat(distance * ca.cos(bearing), distance * ca.sin(bearing), 1)
    seen = ca.solve(matrix(delta), landmark)
    predicted = ca.atan2(seen[1], seen[0])
    return {
        "bearing_next": predicted,
        "bearing_jacobian": ca.jacobian(predicted, bearing),
        "distance_jacobian": ca.jacobian(predicted, distance),
        "noise_jacobian": ca.jacobian(predicted, delta),
    }
