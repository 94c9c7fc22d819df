"""Planar rigid motions in NumPy: compose, inverse, and the exp/log of a constant twist.

Poses and displacements are (..., 3) arrays (x, y, ψ). ``exp`` is the displacement after
moving with a constant body twist (a, b, c) = (u, v, ω)·Δt; it is the same closed form as
derive/omniwheel.displacement_from_twist. ``log`` inverts it, which is how the simulator
turns a true displacement into wheel increments and splits an odometry interval at a
detection instant (exp(s·log Δ) is the displacement after the fraction s).
"""

import math

import numpy as np

from ..generated.py import registry
from ..generated.py._helpers import _sinc_float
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


def _v_matrix_terms_float(c):
    """_v_matrix_terms of one float, on Python floats (one step of a filter loop: NumPy's
    per-call overhead on 0-d arrays was most of the simulator's odometry split)."""
    half = 0.5 * c
    sinc_half = _sinc_float(half)
    return _sinc_float(c), half * (sinc_half * sinc_half)


def exp_floats(a, b, c):
    """exp of one twist on Python floats (c finite), the same operations as exp."""
    s_term, c_term = _v_matrix_terms_float(c)
    return (a * s_term - b * c_term, a * c_term + b * s_term, c)


def log_floats(d0, d1, c):
    """log of one displacement on Python floats (c finite), the same operations as log;
    None where its 2×2 system is singular."""
    s_term, c_term = _v_matrix_terms_float(c)
    det = s_term * s_term + c_term * c_term
    if det == 0.0:
        return None
    return ((s_term * d0 + c_term * d1) / det, (-c_term * d0 + s_term * d1) / det, c)


def exp(twist):
    """Displacement of a constant twist (a, b, c): Δx = a·S − b·C, Δy = a·C + b·S, Δψ = c."""
    twist = np.asarray(twist, dtype=float)
    if twist.shape == (3,):
        a, b, c = twist.tolist()
        if math.isfinite(c):
            return np.array(exp_floats(a, b, c))
    a, b, c = twist[..., 0], twist[..., 1], twist[..., 2]
    s_term, c_term = _v_matrix_terms(c)
    return np.stack([a * s_term - b * c_term, a * c_term + b * s_term, c], axis=-1)


def log(delta):
    """The constant twist (a, b, c) whose exp is Δ (|Δψ| < π): solves the 2×2 system of exp."""
    delta = np.asarray(delta, dtype=float)
    if delta.shape == (3,):
        d0, d1, c = delta.tolist()
        if math.isfinite(c):
            twist = log_floats(d0, d1, c)
            if twist is not None:
                return np.array(twist)
    c = delta[..., 2]
    s_term, c_term = _v_matrix_terms(c)
    det = s_term * s_term + c_term * c_term
    a = (s_term * delta[..., 0] + c_term * delta[..., 1]) / det
    b = (-c_term * delta[..., 0] + s_term * delta[..., 1]) / det
    return np.stack([a, b, c], axis=-1)
