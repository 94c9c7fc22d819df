"""The calibrator: the [calibration] model's states, estimated by the track's filter.

The states c (the speed law's a, T) start at their prior. Every part of the odometry is
taken at the current estimate: Δ(c), Σ(c) for the dead reckoning and the candidates, and
for the track's filter with D = ∂Δ/∂c and the random walk, once the track carries the
states (set_calibration: from its start, or once its position σ is below settle_sigma).
The estimate outlives a track: a lost track's c and Pc are where the next one starts.
"""

import math

from ..calibration import SpeedLaw

MODELS = {"speed_law": SpeedLaw}


class Calibrator:
    """config a CalibrationConfig whose model is not "none"."""

    def __init__(self, config):
        self.model = MODELS[config.model]()
        priors = (config.scale, config.turn_factor)
        self.values = [mean for mean, _ in priors]
        self.covariance = [[0.0] * len(priors) for _ in priors]
        for i, (_, sigma) in enumerate(priors):
            self.covariance[i][i] = sigma * sigma
        self.walk = config.random_walk
        self.settle = config.settle_sigma
        self._carried = None  # the filter that carries the states

    def step(self, filter, delta, sigma, dt):
        """Δ(c) and Σ(c) (3 and 9 floats) of a part of the odometry (dt s) at the current
        estimate, and the track's filter (or None) predicted with them: (Δ(c), Σ(c), terms),
        terms (D, Q_c) (9 floats each, 3 × 3 padded) when the filter carries the states, else None."""
        values = self.current(filter)
        rate = abs(delta[2]) / dt if dt > 0.0 else 0.0
        moved, moved_sigma, jacobian = self.model.step(delta, sigma, rate, values)
        terms = None
        if filter is not None:
            if filter is self._carried:
                walk = [self.walk[0] * dt, 0.0, 0.0, 0.0, self.walk[1] * dt, 0.0, 0.0, 0.0, 0.0]
                flat = [jacobian[i][j] if j < 2 else 0.0 for i in range(3) for j in range(3)]
                filter._predict_calibrated_floats(moved, moved_sigma, flat, walk)
                terms = (flat, walk)
            else:
                filter._predict_floats(moved, moved_sigma)
        return moved, moved_sigma, terms

    def current(self, filter):
        """The estimate c: the carrying filter's, else the one kept."""
        if filter is not None and filter is self._carried:
            return filter.calibration.tolist()
        return self.values

    def observe(self, filter):
        """After a detection: the track's filter takes the states once it is settled."""
        if filter is None or filter is self._carried:
            return
        if self.settle > 0.0:
            _, covariance = filter.pose_and_covariance()
            spread = covariance[:2, :2]
            largest = 0.5 * (spread[0, 0] + spread[1, 1]) + math.hypot(
                0.5 * (spread[0, 0] - spread[1, 1]), spread[0, 1]
            )
            if not largest < self.settle * self.settle:
                return
        filter.set_calibration(self.values, self.covariance)
        self._carried = filter

    def drop(self, filter):
        """The track ends: its estimate is kept for the next one."""
        if filter is not None and filter is self._carried:
            values, covariance, _ = filter.calibration_state()
            self.values = values.tolist()
            self.covariance = covariance.tolist()
            self._carried = None

    def summary(self, filter):
        """{name: [estimate, sigma]} of the states at the end (the track's, else the kept)."""
        if filter is not None and filter is self._carried:
            values, covariance, _ = filter.calibration_state()
            values, covariance = values.tolist(), covariance.tolist()
        else:
            values, covariance = self.values, self.covariance
        return {
            name: [value, math.sqrt(max(covariance[i][i], 0.0))]
            for i, (name, value) in enumerate(zip(self.model.names, values))
        }
