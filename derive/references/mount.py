"""The sensor mount written again: every pose its homogeneous SE(2) matrix T, composition
the matrix product, every inverse a ``ca.solve`` (not the closed-form inverse), each
heading read back from the rotation block as atan2(T10, T00) (so compared modulo 2π):
T(s) = T(p)·T(m); T(p) = T(s)·T(m)⁻¹, solved as T(m)ᵀ·Xᵀ = T(s)ᵀ;
T(Δs) = T(m)⁻¹·T(Δ)·T(m), solved as T(m)·X = T(Δ)·T(m); and the mounted bearing as the
direction of the landmark in the sensor frame, q = (T(p)·T(m))⁻¹·(xl, yl, 1) (solved),
θ = atan2(qy, qx): no sensor position, no subtraction of headings. Jacobians by AD."""

import casadi as ca

from .se2 import matrix, pose_of


def sensor_pose(pose, mount):
    sensor = pose_of(matrix(pose) @ matrix(mount))
    return {"sensor_pose": sensor, "jacobian": ca.jacobian(sensor, pose)}


def robot_pose(sensor_pose, mount):
    robot = pose_of(ca.solve(matrix(mount).T, matrix(sensor_pose).T).T)
    return {"pose": robot, "jacobian": ca.jacobian(robot, sensor_pose)}


def sensor_displacement(delta, mount):
    displacement = pose_of(ca.solve(matrix(mount), matrix(delta) @ matrix(mount)))
    return {"sensor_delta": displacement, "jacobian": ca.jacobian(displacement, delta)}


def mounted_bearing(pose, landmark, mount):
    seen = ca.solve(matrix(pose) @ matrix(mount), ca.vertcat(landmark[0], landmark[1], 1))
    bearing = ca.atan2(seen[1], seen[0])
    return {"bearing": bearing, "jacobian": ca.jacobian(bearing, pose)}
