"""The odometry models whose parameters the filters estimate (calibration states c), each
a displacement Δ(c) with D = ∂Δ/∂c (derive/programs/calibration.py appends c to the state).

The driven speed law (MRCLAM's commands against the ground truth, docs/logs.md): the robot
drives a·v·g in place of the commanded speed v, g = 1 − T|ω|, with ω unchanged. Over an
interval with a constant turn the SE(2) exponential is linear in the translation, so the
law scales the commanded displacement's (Δx, Δy) by a·g:
    Δ'(a, T) = (a g Δx, a g Δy, Δψ),  ∂Δ'/∂a = (g Δx, g Δy, 0),  ∂Δ'/∂T = −a|ω| (Δx, Δy, 0).
The law is cut at zero (a robot turning faster than 1/T stands): where g <= 0 the runtime
takes Δ' = (0, 0, Δψ) and D = 0; these expressions are the other side.

Wheel radius errors e (true radius = nominal × (1 + e_j)): wheel j turning by Δφj moves the
robot as a nominal wheel turning by (1 + e_j)·Δφj, so with the omniwheel displacement
Δ(Δφ) (derive/omniwheel.py) Δ(e) = Δ((1 + e)∘Δφ), ∂Δ/∂e_j = (∂Δ/∂Δφ)_j · Δφj.
"""

import sympy as sp


def speed_law(delta, rate, law):
    """(Δ', ∂Δ'/∂(a, T) (3 × 2), g): the commanded displacement under the speed law (a, T)
    at the interval's |ω| = rate."""
    a, t = law
    factor = 1 - t * rate
    moved = sp.Matrix([a * factor * delta[0], a * factor * delta[1], delta[2]])
    return moved, moved.jacobian(sp.Matrix(law)), factor


def scaled_increments(wheel_increments, radius_errors):
    """(1 + e_j)·Δφj: the increments of nominal wheels that move the robot as the true ones."""
    return [(1 + e) * d for d, e in zip(wheel_increments, radius_errors)]
