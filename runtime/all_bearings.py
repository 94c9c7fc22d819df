"""The angular-state EKF with every mapped landmark's bearing in the state: the design
the default AngularStateEKF (a basis triplet) was measured against (docs/angular-state-n.md).

The state is θ = (θ1..θn), the bearings of all n landmarks in the sensor frame, with an
n×n covariance P. Odometry propagates every bearing with the generated per-landmark
model (bearing_prediction: θi' = atan2(di sinθi − Δy', di cosθi − Δx') − Δψ', Δ' the
sensor's displacement), di from the triangulated pose, so that
    F = diag(∂θ'/∂θ) + diag(∂θ'/∂d) ∂d/∂s J,   G = ∂θ'/∂Δ',
J = (HᵀH)⁻¹Hᵀ the triangulation's Jacobian (H = ∂θ/∂s, n×3). A detection of landmark i
is the linear z = θi + noise for every landmark. The pose is the Gauss–Newton
least-squares fit of the n bearings (runtime.pose_solver's, warm-started at the last pose), carried to the robot
through the mount, its covariance J P Jᵀ. P has rank 3 (the bearings of one pose span a
3-dimensional manifold) and stays in its tangent: every update moves θ along P's columns.
The n×n algebra costs O(n²) to O(n³) a step where the triplet design costs O(1).
"""

import math

import numpy as np

from ..generated.py import registry
from .filter_base import MAX_ANGLE, BearingFilter, covariance_floats, delta_covariance_floats
from .mount import ZERO_MOUNT
from .status import SingularGeometryError
from .triangulation import DEFAULT_EPSILON, distinct_landmarks, fit_rows, layout_scale, wrap_angle

_bearing_to_landmark = registry.kernel("bearing_to_landmark")
_bearing_prediction = registry.kernel("bearing_prediction")


def _symmetrized(matrix):
    """0.5 (M + Mᵀ): removes the rounding asymmetry of a covariance product."""
    return 0.5 * (matrix + matrix.T)


def _finite(what, *arrays):
    """Refuse a step whose result overflowed (the filter is left unchanged)."""
    if not all(np.isfinite(a).all() for a in arrays):
        raise ValueError(
            f"{what} would make the state or its covariance overflow (not finite); the filter is unchanged"
        )


def _covariance(name, value):
    """A finite, symmetric, positive semidefinite 3×3 (relative tolerance 1e-9), symmetrized."""
    matrix = np.array(covariance_floats(name, value)).reshape(3, 3)
    scale = max(float(np.abs(matrix).max()), np.finfo(float).tiny)
    normalized = matrix / scale
    if (
        float(np.abs(normalized - normalized.T).max()) > 1e-9
        or float(np.linalg.eigvalsh(_symmetrized(normalized))[0]) < -1e-9
    ):
        raise ValueError(f"{name} must be symmetric and positive semidefinite (to 1e-09 of its largest entry)")
    return _symmetrized(matrix)


class AllBearingsEKF(BearingFilter):
    """The angular-state EKF over all n landmarks' bearings (module docs). The same calls
    as AngularStateEKF: predict(delta, delta_covariance), update(landmark, bearing, sigma),
    pose, pose_covariance, pose_and_covariance()."""

    def __init__(
        self,
        landmarks,
        pose,
        pose_covariance,
        bearing_sigma,
        *,
        mount=ZERO_MOUNT,
        gate_probability=None,
        epsilon=DEFAULT_EPSILON,
        landmark_ids=None,
    ):
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon, landmark_ids, mount)
        if len(self.landmarks) < 3:
            raise ValueError(f"AllBearingsEKF needs at least 3 landmarks, got {len(self.landmarks)}")
        if not distinct_landmarks(self.landmarks):
            raise ValueError("landmarks must be distinct: two of them coincide")
        self._scale = float(layout_scale(self.landmarks))
        pose = self._start_pose(pose)
        pose[2] = float(wrap_angle(pose[2]))
        covariance = _covariance("pose_covariance", pose_covariance)
        sensor, covariance = self._to_sensor(pose, covariance.reshape(9).tolist())
        sensor, covariance = np.array(sensor), np.array(covariance).reshape(3, 3)
        with np.errstate(all="ignore"):
            bearings, h = _bearing_to_landmark(sensor, self.landmarks)
            h = h.reshape(-1, 3)
            transformed = h @ covariance @ h.T
        if not (np.isfinite(bearings).all() and np.isfinite(h).all()):
            raise SingularGeometryError("the start pose is on a landmark: its bearing is undefined")
        if not np.isfinite(transformed).all():
            raise ValueError("pose_covariance is too large: H P Hᵀ (the bearing covariance) overflows")
        self._bearings, self._covariance = bearings, _symmetrized(transformed)
        self._sensor = sensor
        self._last = None
        self.last_nis = None  # ν²/S of the last update

    @property
    def bearings(self):
        """The state θ (n,), sensor frame, wrapped to (−π, π]."""
        return self._bearings.copy()

    @property
    def bearing_covariance(self):
        """The state covariance P (n, n), of rank 3."""
        return self._covariance.copy()

    def _triangulated(self, bearings):
        """(sensor pose, J (3, n)): the least-squares fit of the bearings by the solver of
        runtime.pose_solver, warm-started at the last pose (triangulation.fit_rows, equal
        weights); SingularGeometryError when it cannot be fitted."""
        if self._last is not None and self._last[0] is bearings:
            return self._last[1]
        pose, jacobian, _ = fit_rows(
            bearings[None], self.landmarks, start=self._sensor[None], scale=self._scale, epsilon=self.epsilon
        )
        if np.isnan(pose).any():
            raise SingularGeometryError("the bearings cannot be fitted: no consistent least-squares pose")
        result = (pose[0], jacobian[0])
        self._last = (bearings, result)
        return result

    def predict(self, delta, delta_covariance):
        """θ ← f(θ, Δ'), P ← F P Fᵀ + G Σ' Gᵀ (Δ' = mount⁻¹ ⊕ Δ ⊕ mount, Σ' its covariance)."""
        delta, sigma = self._sensor_delta(self._delta_floats(delta), delta_covariance_floats(delta_covariance))
        sensor, jacobian = self._triangulated(self._bearings)
        offset = self.landmarks - sensor[:2]
        distance = np.hypot(offset[:, 0], offset[:, 1])
        distance_jacobian = (-offset / distance[:, None]) @ jacobian[:2]  # ∂d/∂θ (n, n)
        with np.errstate(all="ignore"):
            bearings, along, through, noise = _bearing_prediction(
                self._bearings[:, None], distance[:, None], np.array(delta)
            )
        f = np.diag(along.reshape(-1)) + through.reshape(-1, 1) * distance_jacobian
        g = noise.reshape(-1, 3)
        covariance = _symmetrized(f @ self._covariance @ f.T + g @ np.array(sigma).reshape(3, 3) @ g.T)
        bearings = bearings.reshape(-1)
        _finite("predict", bearings, covariance)
        self._bearings, self._covariance = bearings, covariance
        self._sensor = sensor  # the warm start of the next fit

    def update(self, landmark, bearing, sigma=None):
        """Fuse z = θi + noise (H = eᵢᵀ) for any landmark i. Returns False when gated out."""
        i = self._landmark_index(landmark)
        z = self._bearing(bearing)
        noise = self._detection_variance(sigma)
        p = self._covariance
        innovation = float(wrap_angle(z - self._bearings[i]))
        variance = float(p[i, i]) + noise
        with np.errstate(all="ignore"):
            nis = float(np.float64(innovation) * innovation / np.float64(variance))
        if self._gate is not None and nis > self._gate:
            self.last_nis = nis
            return False
        gain = p[:, i] / variance
        moved = self._bearings + gain * innovation
        if not np.abs(moved).max() <= MAX_ANGLE:
            raise ValueError(
                "update would move an angle beyond MAX_ANGLE: the covariance is too large; the filter is unchanged"
            )
        joseph = p - np.outer(gain, p[i])
        joseph = joseph - np.outer(joseph[:, i], gain) + noise * np.outer(gain, gain)
        covariance = _symmetrized(joseph)
        bearings = wrap_angle(moved)
        _finite("update", bearings, covariance)
        if not math.isfinite(nis):
            raise ValueError("update would make the state or its covariance overflow (not finite)")
        self._bearings, self._covariance, self.last_nis = bearings, covariance, nis
        return True

    def pose_and_covariance(self):
        """(robot pose (3,), covariance (3, 3)): the fit of θ and J P Jᵀ through the mount."""
        sensor, jacobian = self._triangulated(self._bearings)
        return self._to_robot(
            sensor.tolist(), _symmetrized(jacobian @ self._covariance @ jacobian.T).reshape(9).tolist()
        )

    @property
    def pose(self):
        return self.pose_and_covariance()[0]

    @property
    def pose_covariance(self):
        return self.pose_and_covariance()[1]
