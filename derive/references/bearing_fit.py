"""The bearings of detections and one bearing's normal-equation terms written again: the
landmark's direction in the sensor frame, q = T(s)⁻¹·(xl, yl, 1) solved with s = p or
T(s) = T(p)·T(f) (a detection's offset f), θ = atan2(qy, qx) and the range |q|; the residual
wrapped as atan2(sin(z − θ), cos(z − θ)) (not the floor-mod); H and ∇²θ by AD (``ca.jacobian``,
``ca.hessian``) of that θ; then N = w·HᵀH, g = w·Hᵀr, S = w·r·∇²θ as matrix products, their
upper triangles read row by row."""

import casadi as ca

from .se2 import matrix


def seen(transform, landmark):
    """(bearing, range) of a landmark from a sensor whose homogeneous matrix is transform."""
    q = ca.solve(transform, ca.vertcat(landmark[0], landmark[1], 1))
    return ca.atan2(q[1], q[0]), ca.sqrt(q[0] * q[0] + q[1] * q[1])


def _upper(matrix_3x3):
    return ca.vertcat(*[matrix_3x3[i, j] for i in range(3) for j in range(i, 3)])


def _terms(bearing, pose, measured, weight):
    difference = measured[0] - bearing
    residual = ca.atan2(ca.sin(difference), ca.cos(difference))
    row = ca.jacobian(bearing, pose)
    hessian, _ = ca.hessian(bearing, pose)
    return {
        "bearing": bearing,
        "residual": residual,
        "jacobian": row,
        "cost": weight[0] * residual * residual,
        "normal": _upper(weight[0] * (row.T @ row)),
        "gradient": weight[0] * residual * row.T,
        "curvature": _upper(weight[0] * residual * hessian),
    }


def detection_bearing(pose, offset, landmark):
    bearing, distance = seen(matrix(pose) @ matrix(offset), landmark)
    return {"bearing": bearing, "range": distance}


def detection_bearing_jacobian(pose, offset, landmark):
    bearing, distance = seen(matrix(pose) @ matrix(offset), landmark)
    return {"bearing": bearing, "jacobian": ca.jacobian(bearing, pose), "range": distance}


def bearing_normal_terms(sensor_pose, landmark, measured, weight):
    return _terms(seen(matrix(sensor_pose), landmark)[0], sensor_pose, measured, weight)


def detection_normal_terms(pose, offset, landmark, measured, weight):
    return _terms(seen(matrix(pose) @ matrix(offset), landmark)[0], pose, measured, weight)
