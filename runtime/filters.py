"""The angular-state EKF (Font-Llagunes & Batlle 2009) and the pose-state EKF baseline.

Both take the same calls:

    ekf.predict(delta, delta_covariance)      # body-frame (Δx, Δy, Δψ) and its 3×3 covariance
    accepted = ekf.update(landmark, bearing)  # landmark index, measured bearing (rad)
    ekf.pose, ekf.pose_covariance             # (3,), (3, 3) at the current time

Angles are wrapped to (−π, π] (states and innovations), the covariance update is in
Joseph form and symmetrized, and an optional Mahalanobis gate (χ² with one degree of
freedom at ``gate_probability``) rejects a bearing without touching the state: update
then returns False. Bad input raises ValueError naming the argument and leaves the filter
exactly as it was (bearings or pose, covariance and ``last_nis``): a landmark index that is
not an integer in range, a bearing or delta that is not a finite real number (bool and
strings are refused), an angle (bearing, Δψ, initial heading) beyond MAX_ANGLE, a
covariance that is not finite, symmetric and positive semidefinite, a bearing_sigma whose
square is not a positive normal float, a gate_probability outside (0, 1), and a step whose
result would overflow or leave the covariance indefinite beyond rounding (numbers that
span more than double precision). SingularGeometryError (a ValueError) is raised where the
geometry, not the input, is at fault.
"""

import numpy as np

from ..generated.py import registry
from .triangulation import DEFAULT_EPSILON, MAX_ANGLE, distinct_landmarks, layout_scale, wrap_angle
from .validation import finite_array, positive_scalar, real_array, real_scalar

# MAX_ANGLE (runtime.triangulation) is also the largest |bearing|, |Δψ| and |initial
# heading| the filters take: angles may be unwrapped, but the spacing of doubles at 1e16
# is 2 rad, so such an angle cannot be wrapped (wrap_angle(1e16) is 2.0).


_angular_state_predict = registry.kernel("angular_state_predict")
_bearing_to_landmark = registry.kernel("bearing_to_landmark")
_pose_compose = registry.kernel("pose_compose")
_triangulate_with_jacobian = registry.kernel("triangulate_with_jacobian")


class SingularGeometryError(ValueError):
    """The bearings cannot be triangulated: the robot is on or near the circle through
    the landmarks (|D| <= epsilon·ℓ², ℓ the largest landmark gap; see
    runtime.triangulation.DEFAULT_EPSILON). The angular-state filter refuses to predict or to
    report a pose there rather than return a wrong one."""


def _vector(name, value, size):
    array = finite_array(name, real_array(name, value, (size,)))
    if array.ndim != 1:
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    return array


def _angle(name, value):
    """An angle entry already known to be finite: refuse one beyond MAX_ANGLE."""
    if abs(value) > MAX_ANGLE:
        raise ValueError(
            f"{name} must be at most {MAX_ANGLE:g} rad in magnitude, got {value!r}: "
            "an angle that large has lost the precision to be wrapped"
        )
    return value


def _wrappable(what, angles):
    """Refuse a step that would move an angle beyond MAX_ANGLE before wrapping it (a gain
    times innovation that large means the covariance has lost all meaning for an angle;
    wrapping it would give garbage, not even in (−π, π])."""
    largest = float(np.max(np.abs(angles)))
    if not largest <= MAX_ANGLE:
        raise ValueError(
            f"{what} would move an angle to {largest:.3g} rad, beyond MAX_ANGLE: the covariance "
            "is too large for a linear update of an angle; the filter is unchanged"
        )


def _finite_result(what, *arrays):
    """Refuse a step whose result overflowed (the filter is left unchanged)."""
    if not all(np.isfinite(a).all() for a in arrays):
        raise ValueError(
            f"{what} would make the state or its covariance overflow (not finite); the filter is unchanged"
        )


def _still_psd(what, matrix, tolerance=1e-9):
    """Refuse a step whose (symmetric, finite, 3×3) covariance came out indefinite beyond
    rounding: the LDLᵀ pivots of m / max|m| + tolerance·I must be positive, which holds
    when the lowest eigenvalue is above −tolerance × max|m_ij| (the C filter's input test).
    It fails only when the numbers span more than double precision (a 1e150 covariance
    meeting a 1e-6 bearing variance)."""
    scale = float(np.abs(matrix).max())
    if scale == 0.0:
        return
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = (matrix / scale).tolist()
    d0 = a00 + tolerance
    ok = d0 > 0.0
    if ok:
        l10, l20 = a01 / d0, a02 / d0
        d1 = a11 + tolerance - l10 * a01
        ok = d1 > 0.0
        if ok:
            l21 = (a12 - l20 * a01) / d1
            ok = a22 + tolerance - l20 * a02 - l21 * l21 * d1 > 0.0
    if not ok:
        raise ValueError(
            f"{what} would leave the covariance indefinite (an eigenvalue below "
            f"-{tolerance:g} x its largest entry {scale:.3g}): its numbers span more than "
            "double precision; the filter is unchanged"
        )


def _symmetrized(matrix):
    """0.5 (M + Mᵀ): removes the rounding asymmetry of a covariance product."""
    return 0.5 * (matrix + matrix.T)


def _covariance(name, value, size, tolerance=1e-9):
    """A finite symmetric positive semidefinite (size, size) matrix, symmetrized."""
    matrix = finite_array(name, real_array(name, value, (size, size)))
    if matrix.ndim != 2:
        raise ValueError(f"{name} must have shape ({size}, {size}), got {matrix.shape}")
    scale = max(float(np.abs(matrix).max()), np.finfo(float).tiny)
    normalized = matrix / scale  # entries up to 1: nothing below can overflow
    asymmetry = float(np.abs(normalized - normalized.T).max())
    if asymmetry > tolerance:
        raise ValueError(f"{name} must be symmetric, got an asymmetry of {asymmetry * scale:.3g}")
    lowest = float(np.linalg.eigvalsh(_symmetrized(normalized))[0])
    if lowest < -tolerance:
        raise ValueError(f"{name} must be positive semidefinite, got an eigenvalue of {lowest * scale:.3g}")
    return 0.5 * matrix + 0.5 * matrix.T


def _landmarks(value):
    landmarks = finite_array("landmarks", real_array("landmarks", value, (2,)))
    if landmarks.ndim != 2 or landmarks.shape[0] < 1:
        raise ValueError(f"landmarks must have shape (n, 2), got {landmarks.shape}")
    return landmarks


def gate_threshold(probability):
    """χ²₁ quantile for a Mahalanobis gate, or None when gating is off."""
    if probability is None:
        return None
    try:
        value = real_scalar("gate_probability", probability)
    except ValueError:
        value = None
    if value is None or not 0.0 < value < 1.0:
        raise ValueError(f"gate_probability must be None or a probability in (0, 1), got {probability!r}")
    from .consistency import chi2_quantile

    return chi2_quantile(value, 1)


def _joseph(covariance, gain, h_row, variance):
    """(I − K H) P (I − K H)ᵀ + K R Kᵀ, symmetrized."""
    a = np.eye(len(gain)) - np.outer(gain, h_row)
    updated = a @ covariance @ a.T + variance * np.outer(gain, gain)
    return _symmetrized(updated)


class _BearingFilter:
    """What both filters share: landmarks, bearing noise, the gate, argument checks."""

    def __init__(self, landmarks, bearing_sigma, gate_probability, epsilon):
        self.landmarks = _landmarks(landmarks)
        sigma = positive_scalar("bearing_sigma", bearing_sigma)
        self.bearing_variance = sigma * sigma  # a float product: inf, not OverflowError
        if not np.finfo(float).tiny <= self.bearing_variance < np.inf:
            raise ValueError(
                f"bearing_sigma must have a square that is a positive normal float "
                f"(about 1.5e-154 to 1.3e154 rad), got {bearing_sigma!r}"
            )
        self.gate_probability = gate_probability
        self._gate = gate_threshold(gate_probability)
        self.epsilon = positive_scalar("epsilon", epsilon)
        self.last_nis = None  # normalized innovation squared of the last update

    def _landmark_index(self, landmark):
        if isinstance(landmark, (bool, np.bool_)) or not isinstance(landmark, (int, np.integer)):
            raise ValueError(f"landmark must be an integer index, got {landmark!r}")
        if not 0 <= landmark < len(self.landmarks):
            raise ValueError(
                f"landmark index {landmark} is out of range for "
                f"{len(self.landmarks)} landmarks (0..{len(self.landmarks) - 1})"
            )
        return int(landmark)

    def _bearing(self, bearing):
        try:
            value = real_scalar("bearing", bearing)
        except ValueError:
            raise ValueError(f"bearing must be a number, got {bearing!r}") from None
        if not np.isfinite(value):
            raise ValueError(f"bearing must be finite, got {value}")
        return _angle("bearing", value)

    def _delta(self, delta):
        delta = _vector("delta", delta, 3)
        _angle("delta[2] (the heading change)", float(delta[2]))
        return delta

    def _start_pose(self, pose):
        pose = _vector("pose", pose, 3).copy()
        _angle("pose[2] (the heading)", float(pose[2]))
        pose[2] = wrap_angle(pose[2])
        return pose

    def _nis(self, innovation, innovation_variance):
        """(nis, gated out?) without touching the filter."""
        nis = innovation * innovation / innovation_variance
        return nis, self._gate is not None and nis > self._gate


class AngularStateEKF(_BearingFilter):
    """EKF whose state is the vector of bearings θ to the landmarks (paper, Section 4).

    Odometry propagates every bearing (θi' = atan2(di sinθi − Δy, di cosθi − Δx) − Δψ,
    di from triangulating θ); a detection of landmark i is the linear measurement
    z = θi + noise; the pose at any time is the triangulation of θ, its covariance J P Jᵀ.
    Three landmarks (the triangulation is the three-landmark closed form).
    """

    def __init__(
        self, landmarks, pose, pose_covariance, bearing_sigma, *, gate_probability=None, epsilon=DEFAULT_EPSILON
    ):
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon)
        if len(self.landmarks) != 3:
            raise ValueError(f"AngularStateEKF needs exactly 3 landmarks for now, got {len(self.landmarks)}")
        if not distinct_landmarks(self.landmarks.reshape(6)):
            raise ValueError("landmarks must be distinct: two of them coincide")
        self._flat_landmarks = self.landmarks.reshape(6)
        self._singular_threshold = float(layout_scale(self._flat_landmarks)) * self.epsilon
        pose = self._start_pose(pose)
        covariance = _covariance("pose_covariance", pose_covariance, 3)
        with np.errstate(all="ignore"):
            bearings, h = _bearing_to_landmark(pose, self.landmarks)
            h = h.reshape(3, 3)
            if not (np.isfinite(bearings).all() and np.isfinite(h).all()):
                raise SingularGeometryError("the start pose is on a landmark: its bearing is undefined")
            self._bearings = bearings
            transformed = h @ covariance @ h.T
        if not np.isfinite(transformed).all():
            raise ValueError("pose_covariance is too large: H P Hᵀ (the bearing covariance) overflows")
        self._covariance = _symmetrized(transformed)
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
        """|D| <= epsilon·ℓ² (true for NaN), as runtime.triangulate flags a row."""
        return not (reliability * self._singular_threshold < 1.0)

    def predict(self, delta, delta_covariance):
        """θ ← f(θ, Δ), P ← F P Fᵀ + G Σ_Δ Gᵀ."""
        delta = self._delta(delta)
        sigma = _covariance("delta_covariance", delta_covariance, 3)
        with np.errstate(all="ignore"):
            bearings, f, g, reliability = _angular_state_predict(self._bearings, self._flat_landmarks, delta)
            if self._singular(reliability) or not (
                np.isfinite(f).all() and np.isfinite(bearings).all() and np.isfinite(g).all()
            ):
                raise SingularGeometryError(
                    f"cannot predict: the bearings are singular to triangulate (1/|D| = {float(reliability):.3g})"
                )
            covariance = f @ self._covariance @ f.T + g @ sigma @ g.T
            covariance = _symmetrized(covariance)
        _finite_result("predict", covariance)
        _still_psd("predict", covariance)
        self._bearings = bearings
        self._covariance = covariance

    def update(self, landmark, bearing):
        """Fuse a detection z = θi + noise (H = eᵢᵀ). Returns False when gated out."""
        i = self._landmark_index(landmark)
        z = self._bearing(bearing)
        innovation = float(wrap_angle(z - self._bearings[i]))
        variance = self._covariance[i, i] + self.bearing_variance
        nis, gated_out = self._nis(innovation, variance)
        if gated_out:
            self.last_nis = nis
            return False
        gain = self._covariance[:, i] / variance
        h_row = np.zeros(3)
        h_row[i] = 1.0
        with np.errstate(all="ignore"):
            moved = self._bearings + gain * innovation
            _wrappable("update", moved)
            bearings = wrap_angle(moved)
            covariance = _joseph(self._covariance, gain, h_row, self.bearing_variance)
        _finite_result("update", bearings, covariance)
        _still_psd("update", covariance)
        self._bearings, self._covariance, self.last_nis = bearings, covariance, nis
        return True

    def pose_and_covariance(self):
        """(pose (3,), covariance J P Jᵀ (3, 3)) by triangulating the state."""
        with np.errstate(all="ignore"):
            pose, jacobian, reliability = _triangulate_with_jacobian(self._bearings, self._flat_landmarks)
        if self._singular(reliability) or not np.isfinite(jacobian).all():
            raise SingularGeometryError(
                f"the bearings are singular to triangulate (1/|D| = {float(reliability):.3g}): "
                "the robot is on or near the circle through the landmarks"
            )
        with np.errstate(all="ignore"):
            covariance = jacobian @ self._covariance @ jacobian.T
        if not np.isfinite(covariance).all():
            raise SingularGeometryError(
                "the pose covariance J P Jᵀ overflows: the geometry is too ill-conditioned to report a pose"
            )
        return pose, _symmetrized(covariance)

    @property
    def pose(self):
        return self.pose_and_covariance()[0]

    @property
    def pose_covariance(self):
        return self.pose_and_covariance()[1]


class PoseEKF(_BearingFilter):
    """The standard EKF on the pose (x, y, ψ): pose' = pose ⊕ Δ, and the nonlinear bearing
    measurement θi = atan2(yi − y, xi − x) − ψ. Any number of landmarks."""

    def __init__(
        self, landmarks, pose, pose_covariance, bearing_sigma, *, gate_probability=None, epsilon=DEFAULT_EPSILON
    ):
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon)
        self._pose = self._start_pose(pose)
        self._covariance = _covariance("pose_covariance", pose_covariance, 3)

    def predict(self, delta, delta_covariance):
        """pose ← pose ⊕ Δ, P ← F P Fᵀ + G Σ_Δ Gᵀ."""
        delta = self._delta(delta)
        sigma = _covariance("delta_covariance", delta_covariance, 3)
        with np.errstate(all="ignore"):
            pose, f, g = _pose_compose(self._pose, delta)
            covariance = f @ self._covariance @ f.T + g @ sigma @ g.T
            covariance = _symmetrized(covariance)
        _finite_result("predict", pose, covariance)
        _still_psd("predict", covariance)
        self._pose = pose
        self._covariance = covariance

    def update(self, landmark, bearing):
        """Fuse a bearing to landmark i through its Jacobian row. Returns False when gated out."""
        i = self._landmark_index(landmark)
        z = self._bearing(bearing)
        with np.errstate(all="ignore"):
            predicted, h = _bearing_to_landmark(self._pose, self.landmarks[i])
            h_row = h.reshape(3)
            if not (np.isfinite(predicted) and np.isfinite(h_row).all()):
                raise SingularGeometryError(f"the robot is at landmark {i}: its bearing is undefined")
            innovation = float(wrap_angle(z - predicted))
            variance = float(h_row @ self._covariance @ h_row) + self.bearing_variance
        _finite_result("update", variance)
        nis, gated_out = self._nis(innovation, variance)
        if gated_out:
            self.last_nis = nis
            return False
        with np.errstate(all="ignore"):
            gain = self._covariance @ h_row / variance
            pose = self._pose + gain * innovation
            _wrappable("update", pose[2:])
            pose[2] = wrap_angle(pose[2])
            covariance = _joseph(self._covariance, gain, h_row, self.bearing_variance)
        _finite_result("update", pose, covariance)
        _still_psd("update", covariance)
        self._pose, self._covariance, self.last_nis = pose, covariance, nis
        return True

    @property
    def pose(self):
        return self._pose.copy()

    @property
    def pose_covariance(self):
        return self._covariance.copy()

    def pose_and_covariance(self):
        return self.pose, self.pose_covariance
