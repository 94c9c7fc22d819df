"""The odometry models whose parameters the filters estimate as calibration states
(derive/calibration.py derives them; a filter's set_calibration / predict_calibrated carry
them): each turns one odometry step and the current estimate c into (Δ(c), Σ(c), D = ∂Δ/∂c).

    SpeedLaw     MRCLAM-style commanded odometry: v' = a·v·max(0, 1 − T|ω|), c = (a, T)
    WheelRadii   wheel encoders of an omniwheel robot: true radius = r·(1 + e_j), c = e
"""

import numpy as np

from ..generated.py import registry


class SpeedLaw:
    """The driven speed law (a, T) of docs/logs.md as calibration states: a commanded
    displacement Δ over an interval with |ω| = rate becomes (a g Δx, a g Δy, Δψ),
    g = 1 − T|ω| (cut at 0: a robot turning faster than 1/T stands), and its covariance
    S Σ Sᵀ with S = diag(a g, a g, 1) (the commanded noise scaled with the motion)."""

    names = ("scale", "turn_factor")

    def __init__(self):
        self._kernel = registry.scalar_kernel("speed_law_displacement")

    def step(self, delta, sigma, rate, c):
        """(Δ' 3 floats, Σ' 9 floats, D 3 × 2 nested lists) for the step Δ (3 floats) with
        covariance Σ (9 floats) at |ω| = rate and c = (a, T)."""
        moved, jacobian, factor = self._kernel(delta, (rate,), (c[0], c[1]))
        if not factor > 0.0:
            return [0.0, 0.0, delta[2]], [0.0] * 8 + [sigma[8]], [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]
        k = c[0] * factor
        scale = (k, k, 1.0)
        scaled = [sigma[3 * i + j] * scale[i] * scale[j] for i in range(3) for j in range(3)]
        return list(moved), scaled, [list(jacobian[0:2]), list(jacobian[2:4]), list(jacobian[4:6])]


class WheelRadii:
    """Relative wheel radius errors e of a three-omniwheel robot (true radius r·(1 + e_j))
    as calibration states: the generated omniwheel_radius_displacement of the increments."""

    names = ("radius_error_1", "radius_error_2", "radius_error_3")

    def __init__(self, geometry, encoder_noise):
        self.geometry = np.asarray(geometry, dtype=float)
        self.encoder_noise = np.asarray(encoder_noise, dtype=float)

    def step(self, increments, c):
        """(Δ (..., 3), Σ_Δ (..., 3, 3), D (..., 3, 3)) for wheel increments (..., 3) at c (..., 3)."""
        kernel = registry.kernel("omniwheel_radius_displacement")
        increments = np.asarray(increments, dtype=float)
        shape = increments.shape[:-1]
        delta, _, covariance, jacobian = kernel(
            increments,
            np.broadcast_to(self.geometry, shape + (3,)),
            np.broadcast_to(self.encoder_noise, shape + (2,)),
            np.broadcast_to(np.asarray(c, dtype=float), shape + (3,)),
        )
        return delta, covariance, jacobian
