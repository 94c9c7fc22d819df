"""Planar rigid motions in NumPy: compose, inverse, and the exp/log of a constant twist.

Poses and displacements are (..., 3) arrays (x, y, ψ). ``exp`` is the displacement after
moving with a constant body twist (a, b, c) = (u, v, ω)·Δt; it is the same closed form as
derive/omniwheel.displacement_from_twist. ``log`` inverts it, which is how the simulator
turns a true displacement into wheel increments and splits an odometry interval at a
detection instant (exp(s·log Δ) is the displacement after the fraction s).
"""

import numpy as np

from ..generated.py import registry
from .triangulation import wrap_angle

_pose_compose = registry.kernel("pose_compose")


def _sinc(x):
    return np.sinc(np.asarray(x, dtype=float) / np.pi)


def compose(pose, delta):
    """pose ⊕ Δ, heading wrapped (the generated pose-EKF motion model)."""
    return _pose_compose(np.asarray(pose, dtype=float), np.asarray(delta, dtype=float))[0]


def between(start, end):
    """The displacement Δ with start ⊕ Δ = end, in the frame of start."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    c, s = np.cos(start[..., 2]), np.sin(start[..., 2])
    dx, dy = end[..., 0] - start[..., 0], end[..., 1] - start[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(end[..., 2] - start[..., 2])], axis=-1)


def _v_matrix_terms(c):
    """sinc(c) and (1 − cos c)/c = (c/2)·sinc²(c/2), both exact at c = 0."""
    half = 0.5 * c
    return _sinc(c), half * _sinc(half) ** 2


def exp(twist):
    """Displacement of a constant twist (a, b, c): Δx = a·S − b·C, Δy = a·C + b·S, Δψ = c."""
    twist = np.asarray(twist, dtype=float)
    a, b, c = twist[..., 0], twist[..., 1], twist[..., 2]
    s_term, c_term = _v_matrix_terms(c)
    return np.stack([a * s_term - b * c_term, a * c_term + b * s_term, c], axis=-1)


def log(delta):
    """The constant twist (a, b, c) whose exp is Δ (|Δψ| < π): solves the 2×2 system of exp."""
    delta = np.asarray(delta, dtype=float)
    c = delta[..., 2]
    s_term, c_term = _v_matrix_terms(c)
    det = s_term * s_term + c_term * c_term
    a = (s_term * delta[..., 0] + c_term * delta[..., 1]) / det
    b = (-c_term * delta[..., 0] + s_term * delta[..., 1]) / det
    return np.stack([a, b, c], axis=-1)
