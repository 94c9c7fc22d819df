"""SE(2) in casadi for the references: every pose its homogeneous 3×3 matrix T, composition
the matrix product, a heading read back from the rotation block; and the specs of the se2
module written again: between as T(start)⁻¹·T(end) solved, the displacement of a constant
twist as its Gauss–Legendre integral (omniwheel.twist_integral), its twist by solving the
integral's 2×2 system V(c)·(a, b) = Δ_xy."""

import casadi as ca

from .omniwheel import twist_integral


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


def between(start, end):
    """T(start)⁻¹·T(end), solved (not the closed-form inverse)."""
    return pose_of(ca.solve(matrix(start), matrix(end)))


def twist_matrix(turn):
    """V(c) with exp(a, b, c)_xy = V(c)·(a, b): its columns the quadrature integrals of the
    unit twists (1, 0, c) and (0, 1, c) (omniwheel.twist_integral: no sinc)."""
    forward, sideways = twist_integral(ca.vertcat(1, 0, turn)), twist_integral(ca.vertcat(0, 1, turn))
    return ca.horzcat(forward[:2], sideways[:2])


def pose_between(start, end):
    return {"delta": between(start, end)}


def twist_displacement(twist):
    return {"delta": twist_integral(twist)}


def displacement_twist(delta):
    position = ca.solve(twist_matrix(delta[2]), delta[:2])
    return {"twist": ca.vertcat(position, delta[2])}
