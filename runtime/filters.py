"""The angular-state EKF (Font-Llagunes & Batlle 2009) and the pose-state EKF baseline.

Both take the same calls:

    ekf.predict(delta, delta_covariance)      # body-frame (Δx, Δy, Δψ) and its 3×3 covariance
    accepted = ekf.update(landmark, bearing)  # landmark index, measured bearing (rad)
    ekf.pose, ekf.pose_covariance             # (3,), (3, 3) at the current time

Angles are wrapped to (−π, π] (states and innovations), the covariance update is in
Joseph form and symmetrized, and an optional Mahalanobis gate (χ² with one degree of
freedom at ``gate_probability``) rejects a bearing without touching the state: update
then returns False. Bad input (landmark index out of range, non-finite numbers, a
covariance that is not symmetric positive semidefinite) raises ValueError and leaves the
filter as it was.
"""

import numpy as np

from ..generated.py import angular_state as generated_angular
from ..generated.py import pose_ekf as generated_pose
from ..generated.py import triangulation as generated_triangulation
from .triangulation import DEFAULT_EPSILON, distinct_landmarks, wrap_angle
from .validation import finite_array, positive_scalar, real_array


class SingularGeometryError(ValueError):
    """The bearings cannot be triangulated: the robot is on or near the circle through
    the landmarks (|D| <= epsilon). The angular-state filter refuses to predict or to
    report a pose there rather than return a wrong one."""


def _vector(name, value, size):
    array = finite_array(name, real_array(name, value, (size,)))
    if array.ndim != 1:
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    return array


def _covariance(name, value, size, tolerance=1e-9):
    """A finite symmetric positive semidefinite (size, size) matrix, symmetrized."""
    matrix = finite_array(name, real_array(name, value, (size, size)))
    if matrix.ndim != 2:
        raise ValueError(f"{name} must have shape ({size}, {size}), got {matrix.shape}")
    scale = max(float(np.abs(matrix).max()), np.finfo(float).tiny)
    asymmetry = float(np.abs(matrix - matrix.T).max())
    if asymmetry > tolerance * scale:
        raise ValueError(f"{name} must be symmetric, got an asymmetry of {asymmetry:.3g}")
    matrix = 0.5 * (matrix + matrix.T)
    lowest = float(np.linalg.eigvalsh(matrix)[0])
    if lowest < -tolerance * scale:
        raise ValueError(f"{name} must be positive semidefinite, got an eigenvalue of {lowest:.3g}")
    return matrix


def _landmarks(value):
    landmarks = finite_array("landmarks", real_array("landmarks", value, (2,)))
    if landmarks.ndim != 2 or landmarks.shape[0] < 1:
        raise ValueError(f"landmarks must have shape (n, 2), got {landmarks.shape}")
    return landmarks


def gate_threshold(probability):
    """χ²₁ quantile for a Mahalanobis gate, or None when gating is off."""
    if probability is None:
        return None
    from .consistency import chi2_quantile

    return chi2_quantile(float(probability), 1)


def _joseph(covariance, gain, h_row, variance):
    """(I − K H) P (I − K H)ᵀ + K R Kᵀ, symmetrized."""
    a = np.eye(len(gain)) - np.outer(gain, h_row)
    updated = a @ covariance @ a.T + variance * np.outer(gain, gain)
    return 0.5 * (updated + updated.T)


class _BearingFilter:
    """What both filters share: landmarks, bearing noise, the gate, argument checks."""

    def __init__(self, landmarks, bearing_sigma, gate_probability, epsilon):
        self.landmarks = _landmarks(landmarks)
        self.bearing_variance = positive_scalar("bearing_sigma", bearing_sigma) ** 2
        self.gate_probability = gate_probability
        self._gate = gate_threshold(gate_probability)
        self.epsilon = positive_scalar("epsilon", epsilon)
        self.last_nis = None  # normalized innovation squared of the last update

    def _landmark_index(self, landmark):
        if isinstance(landmark, (bool, np.bool_)) or not isinstance(landmark, (int, np.integer)):
            raise ValueError(f"landmark must be an integer index, got {landmark!r}")
        if not 0 <= landmark < len(self.landmarks):
            raise ValueError(f"landmark index {landmark} is out of range for "
                             f"{len(self.landmarks)} landmarks (0..{len(self.landmarks) - 1})")
        return int(landmark)

    def _bearing(self, bearing):
        try:
            value = float(bearing)
        except (TypeError, ValueError):
            raise ValueError(f"bearing must be a number, got {bearing!r}") from None
        if not np.isfinite(value):
            raise ValueError(f"bearing must be finite, got {value}")
        return value

    def _gated_out(self, innovation, innovation_variance):
        self.last_nis = innovation * innovation / innovation_variance
        return self._gate is not None and self.last_nis > self._gate


class AngularStateEKF(_BearingFilter):
    """EKF whose state is the vector of bearings θ to the landmarks (paper, Section 4).

    Odometry propagates every bearing (θi' = atan2(di sinθi − Δy, di cosθi − Δx) − Δψ,
    di from triangulating θ); a detection of landmark i is the linear measurement
    z = θi + noise; the pose at any time is the triangulation of θ, its covariance J P Jᵀ.
    Three landmarks (the triangulation is the three-landmark closed form).
    """

    def __init__(self, landmarks, pose, pose_covariance, bearing_sigma, *,
                 gate_probability=None, epsilon=DEFAULT_EPSILON):
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon)
        if len(self.landmarks) != 3:
            raise ValueError(f"AngularStateEKF needs exactly 3 landmarks for now, got {len(self.landmarks)}")
        if not distinct_landmarks(self.landmarks.reshape(6)):
            raise ValueError("landmarks must be distinct: two of them coincide")
        self._flat_landmarks = self.landmarks.reshape(6)
        pose = _vector("pose", pose, 3)
        covariance = _covariance("pose_covariance", pose_covariance, 3)
        bearings, h = generated_pose.bearing_to_landmark(pose, self.landmarks)
        h = h.reshape(3, 3)
        self._bearings = bearings
        self._covariance = h @ covariance @ h.T
        self._covariance = 0.5 * (self._covariance + self._covariance.T)
        self.pose_and_covariance()  # refuse a singular start

    @property
    def bearings(self):
        """The state θ (3,), wrapped to (−π, π]."""
        return self._bearings.copy()

    @property
    def bearing_covariance(self):
        """The state covariance P (3, 3)."""
        return self._covariance.copy()

    def _singular(self, reliability):
        return not (reliability * self.epsilon < 1.0)

    def predict(self, delta, delta_covariance):
        """θ ← f(θ, Δ), P ← F P Fᵀ + G Σ_Δ Gᵀ."""
        delta = _vector("delta", delta, 3)
        sigma = _covariance("delta_covariance", delta_covariance, 3)
        with np.errstate(all="ignore"):
            bearings, f, g, reliability = generated_angular.angular_state_predict(
                self._bearings, self._flat_landmarks, delta)
        if self._singular(reliability) or not (np.isfinite(f).all() and np.isfinite(bearings).all()):
            raise SingularGeometryError(
                f"cannot predict: the bearings are singular to triangulate (1/|D| = {float(reliability):.3g})")
        covariance = f @ self._covariance @ f.T + g @ sigma @ g.T
        self._bearings = bearings
        self._covariance = 0.5 * (covariance + covariance.T)

    def update(self, landmark, bearing):
        """Fuse a detection z = θi + noise (H = eᵢᵀ). Returns False when gated out."""
        i = self._landmark_index(landmark)
        z = self._bearing(bearing)
        innovation = float(wrap_angle(z - self._bearings[i]))
        variance = self._covariance[i, i] + self.bearing_variance
        if self._gated_out(innovation, variance):
            return False
        gain = self._covariance[:, i] / variance
        h_row = np.zeros(3)
        h_row[i] = 1.0
        self._bearings = wrap_angle(self._bearings + gain * innovation)
        self._covariance = _joseph(self._covariance, gain, h_row, self.bearing_variance)
        return True

    def pose_and_covariance(self):
        """(pose (3,), covariance J P Jᵀ (3, 3)) by triangulating the state."""
        with np.errstate(all="ignore"):
            pose, jacobian, reliability = generated_triangulation.triangulate_with_jacobian(
                self._bearings, self._flat_landmarks)
        if self._singular(reliability) or not np.isfinite(jacobian).all():
            raise SingularGeometryError(
                f"the bearings are singular to triangulate (1/|D| = {float(reliability):.3g}): "
                "the robot is on or near the circle through the landmarks")
        covariance = jacobian @ self._covariance @ jacobian.T
        return pose, 0.5 * (covariance + covariance.T)

    @property
    def pose(self):
        return self.pose_and_covariance()[0]

    @property
    def pose_covariance(self):
        return self.pose_and_covariance()[1]


class PoseEKF(_BearingFilter):
    """The standard EKF on the pose (x, y, ψ): pose' = pose ⊕ Δ, and the nonlinear bearing
    measurement θi = atan2(yi − y, xi − x) − ψ. Any number of landmarks."""

    def __init__(self, landmarks, pose, pose_covariance, bearing_sigma, *,
                 gate_probability=None, epsilon=DEFAULT_EPSILON):
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon)
        pose = _vector("pose", pose, 3).copy()
        pose[2] = wrap_angle(pose[2])
        self._pose = pose
        self._covariance = _covariance("pose_covariance", pose_covariance, 3)

    def predict(self, delta, delta_covariance):
        """pose ← pose ⊕ Δ, P ← F P Fᵀ + G Σ_Δ Gᵀ."""
        delta = _vector("delta", delta, 3)
        sigma = _covariance("delta_covariance", delta_covariance, 3)
        pose, f, g = generated_pose.pose_compose(self._pose, delta)
        covariance = f @ self._covariance @ f.T + g @ sigma @ g.T
        self._pose = pose
        self._covariance = 0.5 * (covariance + covariance.T)

    def update(self, landmark, bearing):
        """Fuse a bearing to landmark i through its Jacobian row. Returns False when gated out."""
        i = self._landmark_index(landmark)
        z = self._bearing(bearing)
        predicted, h = generated_pose.bearing_to_landmark(self._pose, self.landmarks[i])
        h_row = h.reshape(3)
        if not (np.isfinite(predicted) and np.isfinite(h_row).all()):
            raise SingularGeometryError(f"the robot is at landmark {i}: its bearing is undefined")
        innovation = float(wrap_angle(z - predicted))
        variance = float(h_row @ self._covariance @ h_row) + self.bearing_variance
        if self._gated_out(innovation, variance):
            return False
        gain = self._covariance @ h_row / variance
        pose = self._pose + gain * innovation
        pose[2] = wrap_angle(pose[2])
        self._pose = pose
        self._covariance = _joseph(self._covariance, gain, h_row, self.bearing_variance)
        return True

    @property
    def pose(self):
        return self._pose.copy()

    @property
    def pose_covariance(self):
        return self._covariance.copy()

    def pose_and_covariance(self):
        return self.pose, self.pose_covariance
