"""Peers a user would pick instead of the angular state: an iterated EKF and an unscented
Kalman filter, both on the robot pose (x, y, ψ), with the same calls as the runtime's
filters (predict(Δ, Σ_Δ), update(landmark, bearing), pose_and_covariance()) and the
same models: the motion pose ⊕ Δ (generated pose_compose) and the bearing from the sensor
at pose ⊕ mount (generated bearing_to_landmark, or mounted_bearing with a mount).

* ``IteratedPoseEKF``: PoseEKF whose bearing update is Gauss–Newton on the posterior
  (Bell & Cathey 1993): x_{i+1} = x̂ + K_i (z − h(x_i) − H_i (x̂ − x_i)), K_i = P H_iᵀ
  (H_i P H_iᵀ + R)⁻¹, H_i the Jacobian at the iterate, until the step is below
  ``tolerance`` or after ``iterations``; the covariance is the Joseph form at the last
  iterate. The gate (the pose EKF's χ² test) is applied to the first innovation. With one
  iteration it is the pose EKF.
* ``PoseUKF``: the unscented Kalman filter of Wan & van der Merwe, with the scaled sigma
  points of filterpy's MerweScaledSigmaPoints (alpha, beta, kappa; defaults 1, 2, 0: the
  2n points at ±√n columns of the Cholesky factor, the centre point weighted in the
  covariance only) and filterpy's UnscentedKalmanFilter equations: predict pushes the
  points through pose ⊕ Δ and adds Q = G Σ_Δ Gᵀ (G at the mean); update pushes fresh
  points of the current (x, P) through the bearing. Headings: the mean of headings (and of
  bearings) is the circular mean atan2(Σ w sin, Σ w cos), and every residual is wrapped to
  (−π, π]. It is written here on NumPy, not imported from filterpy: the experiment layer
  may not import filterpy (tests/test_layers.py); tests/test_peers.py checks it against
  filterpy's UnscentedKalmanFilter step by step where filterpy is installed.
"""

import math

import numpy as np

from ..generated.py import registry
from ..generated.py._helpers import _wrap_angle_float
from ..runtime.filter_base import BearingFilter, covariance_floats, delta_covariance_floats, gate_threshold
from ..runtime.mount import ZERO_MOUNT, checked_mount, is_zero
from ..runtime.triangulation import DEFAULT_EPSILON, wrap_angle

_mounted_bearing_scalar = registry.scalar_kernel("mounted_bearing")
_bearing_to_landmark_scalar = registry.scalar_kernel("bearing_to_landmark")
_pose_compose_scalar = registry.scalar_kernel("pose_compose")
_propagated_covariance = registry.scalar_kernel("propagated_covariance")
_transformed_covariance = registry.scalar_kernel("transformed_covariance")
_bearing_update = registry.scalar_kernel("bearing_update")
_wrap = _wrap_angle_float


def _symmetrized(m):
    """0.5 (M + Mᵀ) off the diagonal of a flat 3×3."""
    a01, a02, a12 = 0.5 * (m[1] + m[3]), 0.5 * (m[2] + m[6]), 0.5 * (m[5] + m[7])
    return [m[0], a01, a02, a01, m[4], a12, a02, a12, m[8]]


class IteratedPoseEKF(BearingFilter):
    """The pose EKF with an iterated (Gauss–Newton) bearing update: PoseEKF's arguments plus
    ``iterations`` (most Gauss–Newton steps, default 10) and ``tolerance`` (the step norm
    that stops them, default 1e-12). The prediction and the final Joseph form are the
    generated kernels PoseEKF's program calls, so one iteration is PoseEKF's update."""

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
        iterations=10,
        tolerance=1e-12,
    ):
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon, landmark_ids, mount)
        self._landmark_rows = [tuple(row) for row in self.landmarks.tolist()]
        self._pose = self._start_pose(pose)
        self._pose[2] = _wrap(self._pose[2])
        self._covariance = _symmetrized(covariance_floats("pose_covariance", pose_covariance))
        self.iterations = int(iterations)
        self.tolerance = float(tolerance)
        self.last_iterations = 0
        self.last_nis = None

    def _bearing_and_row(self, pose, i):
        if self._mounted:
            return _mounted_bearing_scalar(pose, self._landmark_rows[i], self.mount)
        return _bearing_to_landmark_scalar(pose, self._landmark_rows[i])

    def predict(self, delta, delta_covariance):
        pose, f, g = _pose_compose_scalar(self._pose, self._delta_floats(delta))
        (covariance,) = _propagated_covariance(f, self._covariance, g, delta_covariance_floats(delta_covariance))
        if not all(map(math.isfinite, list(pose) + list(covariance))):
            raise ValueError("predict would make the state or its covariance overflow (not finite)")
        self._pose, self._covariance = list(pose), list(covariance)

    def update(self, landmark, bearing, sigma=None):
        i = self._landmark_index(landmark)
        z = self._bearing(bearing)
        noise = self._detection_variance(sigma)
        prior, p = self._pose, self._covariance
        iterate = prior
        for count in range(1, self.iterations + 1):
            predicted, h = self._bearing_and_row(iterate, i)
            offset = (prior[0] - iterate[0], prior[1] - iterate[1], _wrap(prior[2] - iterate[2]))
            innovation = _wrap(z - predicted - (h[0] * offset[0] + h[1] * offset[1] + h[2] * offset[2]))
            variance, nis, moved, covariance = _bearing_update(prior, p, h, (innovation,), (noise,))
            if count == 1:
                self.last_nis = nis
                if self._gate is not None and nis > self._gate:
                    return False
            moved = [moved[0], moved[1], _wrap(moved[2])]
            step = math.hypot(moved[0] - iterate[0], moved[1] - iterate[1], _wrap(moved[2] - iterate[2]))
            iterate = moved
            if step <= self.tolerance:
                break
        self.last_iterations = count
        if not all(map(math.isfinite, iterate + list(covariance))):  # the Joseph form at the last linearization
            raise np.linalg.LinAlgError("the iterated update diverged")
        self._pose, self._covariance = iterate, list(covariance)
        return True

    def pose_and_covariance(self):
        return np.array(self._pose), np.array(self._covariance).reshape(3, 3)

    @property
    def pose(self):
        return np.array(self._pose)

    @property
    def pose_covariance(self):
        return np.array(self._covariance).reshape(3, 3)


def merwe_weights(n, alpha, beta, kappa):
    """(λ, Wm, Wc) of MerweScaledSigmaPoints(n, alpha, beta, kappa) as filterpy computes them."""
    lam = alpha * alpha * (n + kappa) - n
    wm = np.full(2 * n + 1, 0.5 / (n + lam))
    wc = wm.copy()
    wm[0] = lam / (n + lam)
    wc[0] = lam / (n + lam) + (1.0 - alpha * alpha + beta)
    return lam, wm, wc


def circular_pose_mean(points, wm):
    """Weighted mean of poses, the heading as atan2(Σ w sin ψ, Σ w cos ψ)."""
    mean = wm @ points
    mean[2] = math.atan2(float(wm @ np.sin(points[:, 2])), float(wm @ np.cos(points[:, 2])))
    return mean


def pose_residual(a, b):
    """a − b with the heading wrapped (broadcasts over rows)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[..., 2] = wrap_angle(d[..., 2])
    return d


def _cholesky_upper(a, scale):
    """Rows of the upper Cholesky factor U of scale·A (UᵀU = scale·A), A a flat symmetric
    3×3; LinAlgError when it is not positive definite."""
    a00, a01, a02, a11, a12, a22 = (scale * a[0], scale * a[1], scale * a[2], scale * a[4], scale * a[5], scale * a[8])
    if not a00 > 0.0:
        raise np.linalg.LinAlgError("the UKF covariance is not positive definite")
    u00 = math.sqrt(a00)
    u01, u02 = a01 / u00, a02 / u00
    d1 = a11 - u01 * u01
    if not d1 > 0.0:
        raise np.linalg.LinAlgError("the UKF covariance is not positive definite")
    u11 = math.sqrt(d1)
    u12 = (a12 - u01 * u02) / u11
    d2 = a22 - u02 * u02 - u12 * u12
    if not d2 > 0.0:
        raise np.linalg.LinAlgError("the UKF covariance is not positive definite")
    return ((u00, u01, u02), (0.0, u11, u12), (0.0, 0.0, math.sqrt(d2)))


class PoseUKF:
    """An unscented Kalman filter on the robot pose (see the module): the runtime filters'
    calls and arguments, plus alpha, beta, kappa of the sigma points. Plain floats per
    step (the generated scalar kernels), as the runtime filters."""

    def __init__(
        self,
        landmarks,
        pose,
        pose_covariance,
        bearing_sigma,
        *,
        mount=ZERO_MOUNT,
        gate_probability=None,
        alpha=1.0,
        beta=2.0,
        kappa=0.0,
    ):
        self.landmarks = np.array(landmarks, dtype=float)
        self._landmark_rows = [tuple(row) for row in self.landmarks.tolist()]
        self.mount = checked_mount(mount)
        self._mounted = not is_zero(self.mount)
        self.bearing_variance = float(bearing_sigma) ** 2
        self._gate = gate_threshold(gate_probability)
        self._lam, wm, wc = merwe_weights(3, alpha, beta, kappa)
        self._wm, self._wc = wm.tolist(), wc.tolist()
        pose = [float(v) for v in pose]
        pose[2] = _wrap(pose[2])
        self._pose = pose
        self._covariance = [float(v) for v in np.asarray(pose_covariance, dtype=float).reshape(9)]
        self.last_nis = None

    def _points(self):
        """The 2n + 1 sigma points of (pose, P), headings wrapped (sigma_points)."""
        x = self._pose
        rows = _cholesky_upper(self._covariance, 3.0 + self._lam)
        points = [list(x)]
        for sign in (1.0, -1.0):
            for u in rows:
                points.append([x[0] + sign * u[0], x[1] + sign * u[1], _wrap(x[2] + sign * u[2])])
        return points

    def _circular_mean(self, angles):
        wm = self._wm
        return math.atan2(
            sum(w * math.sin(a) for w, a in zip(wm, angles)), sum(w * math.cos(a) for w, a in zip(wm, angles))
        )

    def predict(self, delta, delta_covariance):
        sigma = np.asarray(delta_covariance, dtype=float)
        sigma = (np.diag(sigma) if sigma.ndim == 1 else sigma).reshape(9).tolist()
        delta = [float(v) for v in delta]
        moved = [list(_pose_compose_scalar(point, delta)[0]) for point in self._points()]
        wm, wc = self._wm, self._wc
        mean = [sum(w * m[0] for w, m in zip(wm, moved)), sum(w * m[1] for w, m in zip(wm, moved))]
        mean.append(self._circular_mean([m[2] for m in moved]))
        g = _pose_compose_scalar(self._pose, delta)[2]
        covariance = list(_transformed_covariance(g, sigma)[0])
        for w, m in zip(wc, moved):
            d = (m[0] - mean[0], m[1] - mean[1], _wrap(m[2] - mean[2]))
            for r in range(3):
                for c in range(3):
                    covariance[3 * r + c] += w * d[r] * d[c]
        self._pose = mean
        self._covariance = _symmetrized(covariance)

    def _bearing_of(self, point, i):
        if self._mounted:
            return _mounted_bearing_scalar(point, self._landmark_rows[i], self.mount)[0]
        return _bearing_to_landmark_scalar(point, self._landmark_rows[i])[0]

    def update(self, landmark, bearing, sigma=None):
        i = int(landmark)
        noise = self.bearing_variance if sigma is None else float(sigma) ** 2
        points = self._points()
        predicted = [self._bearing_of(point, i) for point in points]
        mean = self._circular_mean(predicted)
        wc, x = self._wc, self._pose
        variance, cross = noise, [0.0, 0.0, 0.0]
        for w, point, z in zip(wc, points, predicted):
            dz = _wrap(z - mean)
            variance += w * dz * dz
            cross[0] += w * (point[0] - x[0]) * dz
            cross[1] += w * (point[1] - x[1]) * dz
            cross[2] += w * _wrap(point[2] - x[2]) * dz
        innovation = _wrap(float(bearing) - mean)
        self.last_nis = innovation * innovation / variance
        if self._gate is not None and self.last_nis > self._gate:
            return False
        gain = [c / variance for c in cross]
        self._pose = [x[0] + gain[0] * innovation, x[1] + gain[1] * innovation, _wrap(x[2] + gain[2] * innovation)]
        p = self._covariance
        self._covariance = _symmetrized(
            [p[3 * r + c] - variance * gain[r] * gain[c] for r in range(3) for c in range(3)]
        )
        return True

    def pose_and_covariance(self):
        return np.array(self._pose), np.array(self._covariance).reshape(3, 3)

    @property
    def pose(self):
        return np.array(self._pose)

    @property
    def pose_covariance(self):
        return np.array(self._covariance).reshape(3, 3)
