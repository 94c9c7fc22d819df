"""SE(2) in casadi for the references: every pose its homogeneous 3×3 matrix T, composition
the matrix product, a heading read back from the rotation block."""

import casadi as ca


def rotation(angle):
    """R(angle), 2×2."""
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def matrix(pose):
    """T(x, y, ψ) = [[R(ψ), (x, y)], [0, 0, 1]] of a pose (3-vector)."""
    c, s = ca.cos(pose[2]), ca.sin(pose[2])
    return ca.vertcat(ca.horzcat(c, -s, pose[0]), ca.horzcat(s, c, pose[1]), ca.horzcat(0, 0, 1))


def pose_of(transform):
    """(x, y, ψ) read from a homogeneous matrix, ψ = atan2(T10, T00) in (−π, π]."""
    return ca.vertcat(transform[0, 2], transform[1, 2], ca.atan2(transform[1, 0], transform[0, 0]))
