"""The laser's mount on the robot: sensor and robot poses, sensor odometry, the mounted bearing.

Poses compose as a ⊕ b = (a_xy + R(a_ψ)·b_xy, a_ψ + b_ψ) (pose_ekf.compose), with the
inverse m⁻¹ = (−R(−mψ)·m_xy, −mψ). The mount m = (mx, my, mψ) is the sensor's pose in the
robot frame (REP-103: x forward, y left). Each closed form below is checked here, when it
is built, to be the composition it stands for (``_require_equal``):

    sensor pose      s = p ⊕ m      = (p_xy + R(ψ)·m_xy, ψ + mψ)
    robot pose       p = s ⊕ m⁻¹    = (s_xy − R(sψ − mψ)·m_xy, sψ − mψ)
    sensor odometry  Δs = m⁻¹ ⊕ Δ ⊕ m = (R(−mψ)·(Δ_xy + (R(Δψ) − I)·m_xy), Δψ)
    mounted bearing  θ = atan2(yl − sy, xl − sx) − (ψ + mψ), (sx, sy) = s_xy

In Δs the mount's yaw cancels from the heading exactly (−mψ + Δψ + mψ = Δψ), so the
sensor turns by what the robot turns and Δψ passes through unwrapped. Derivation:
docs/mount.md.
"""

import sympy as sp

from .pose_ekf import compose
from .triangulation import bearing


def rotation(angle):
    """R(angle), the 2×2 counter-clockwise rotation."""
    c, s = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[c, -s], [s, c]])


def inverse(pose):
    """pose⁻¹ = (−R(−ψ)·(x, y), −ψ), so that pose ⊕ pose⁻¹ = pose⁻¹ ⊕ pose = 0."""
    position = -rotation(-pose[2]) * sp.Matrix(pose[:2])
    return [position[0], position[1], -pose[2]]


def _vanishes(expression):
    """expression == 0 identically. The angle sums expanded, it is a polynomial in the
    sines and cosines of symbols a; it vanishes when its remainder modulo every
    sin²a + cos²a − 1 does (those relations are their own Gröbner basis, so the test is
    exact). Generation's calls, on plain symbols, are zero after the expansion alone."""
    expanded = sp.expand(sp.expand_trig(expression))
    if expanded == 0:
        return True
    calls = sorted(expanded.atoms(sp.sin, sp.cos), key=sp.default_sort_key)
    names = {call: sp.Dummy() for call in calls}
    polynomial = expanded.xreplace(names)
    relations = [
        names[sp.sin(a)] ** 2 + names[sp.cos(a)] ** 2 - 1
        for a in sorted({call.args[0] for call in calls}, key=sp.default_sort_key)
        if sp.sin(a) in names and sp.cos(a) in names
    ]
    if not relations:
        return False
    generators = [names[call] for call in calls] + sorted(polynomial.free_symbols - set(names.values()), key=str)
    return sp.reduced(polynomial, relations, *generators)[1] == 0


def _require_equal(closed, composed, what):
    """Raise unless the closed form equals the composition."""
    difference = sp.Matrix(closed) - sp.Matrix(composed)
    if not all(_vanishes(e) for e in difference):
        raise ArithmeticError(f"derive/mount.py: the closed form of {what} is not the composition")


def sensor_pose(pose, mount):
    """s = p ⊕ m (heading unwrapped)."""
    return compose(pose, mount)


def robot_pose(sensor, mount):
    """p = s ⊕ m⁻¹ = (s_xy − R(sψ − mψ)·m_xy, sψ − mψ) (heading unwrapped): one rotation, by
    the robot's own heading, instead of R(sψ)·R(−mψ)."""
    heading = sensor[2] - mount[2]
    position = sp.Matrix(sensor[:2]) - rotation(heading) * sp.Matrix(mount[:2])
    closed = sp.Matrix([position[0], position[1], heading])
    _require_equal(closed, compose(sensor, inverse(mount)), "the robot pose s ⊕ m⁻¹")
    return closed


def sensor_displacement(delta, mount):
    """Δs = m⁻¹ ⊕ Δ ⊕ m = (R(−mψ)·(Δ_xy + (R(Δψ) − I)·m_xy), Δψ), the robot displacement Δ
    seen from the sensor, both in their frames at the start of the interval."""
    chained = compose(inverse(mount), compose(delta, mount))
    if chained[2] != delta[2]:  # sympy cancels −mψ + (Δψ + mψ) on construction
        raise ArithmeticError(f"derive/mount.py: the sensor's turn is {chained[2]}, not Δψ")
    turned = (rotation(delta[2]) - sp.eye(2)) * sp.Matrix(mount[:2])
    position = rotation(-mount[2]) * (sp.Matrix(delta[:2]) + turned)
    closed = sp.Matrix([position[0], position[1], delta[2]])
    _require_equal(closed, chained, "the sensor displacement m⁻¹ ⊕ Δ ⊕ m")
    return closed


def mounted_bearing(pose, landmark, mount):
    """θ = atan2(yl − sy, xl − sx) − (ψ + mψ), measured in the sensor frame from the
    sensor's position s = p ⊕ m (unwrapped)."""
    sensor = sensor_pose(pose, mount)
    return bearing(landmark, sensor[:2], pose[2] + mount[2])
