"""Planar rigid motions: compose, between, and the exp/log of a constant twist.

Poses and displacements are (..., 3) arrays (x, y, ψ), evaluated by the generated kernels
(pose_compose of derive/pose_ekf.py, pose_between, twist_displacement and
displacement_twist of derive/se2.py). ``exp`` is the displacement after moving with a
constant body twist (a, b, c) = (u, v, ω)·Δt, exact through c = 0 (sinc); ``log`` inverts
it, which is how the simulator turns a true displacement into wheel increments and splits
an odometry interval at a detection instant (exp(s·log Δ) is the displacement after the
fraction s). The ``*_floats`` forms take and return Python floats, by the generated scalar
kernels, for per-step calls (NumPy's per-call overhead on 0-d arrays is most of their cost).
"""

import numpy as np

from ..generated.py import registry

_pose_compose = registry.kernel("pose_compose")
_between = registry.kernel("pose_between")
_exp = registry.kernel("twist_displacement")
_log = registry.kernel("displacement_twist")
_exp_scalar = registry.scalar_kernel("twist_displacement")
_log_scalar = registry.scalar_kernel("displacement_twist")


def compose(pose, delta):
    """pose ⊕ Δ, heading wrapped (the generated pose-EKF motion model)."""
    return _pose_compose(np.asarray(pose, dtype=float), np.asarray(delta, dtype=float))[0]


def between(start, end):
    """The displacement Δ = start⁻¹ ⊕ end, in the frame of start, heading wrapped."""
    return _between(np.asarray(start, dtype=float), np.asarray(end, dtype=float))[0]


def exp_floats(a, b, c):
    """exp of one twist on Python floats, as 3 floats."""
    return _exp_scalar((a, b, c))[0]


def log_floats(d0, d1, c):
    """log of one displacement on Python floats (|c| < 2π), as 3 floats."""
    return _log_scalar((d0, d1, c))[0]


def exp(twist):
    """Displacement (..., 3) of constant twists (a, b, c) (..., 3)."""
    twist = np.asarray(twist, dtype=float)
    if twist.shape == (3,):
        return np.array(exp_floats(*twist.tolist()))
    return _exp(twist)[0]


def log(delta):
    """The constant twists (a, b, c) (..., 3) whose exp are the displacements Δ (|Δψ| < 2π)."""
    delta = np.asarray(delta, dtype=float)
    if delta.shape == (3,):
        return np.array(log_floats(*delta.tolist()))
    return _log(delta)[0]
