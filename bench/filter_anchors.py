"""The filter rows' anchors: filterpy's ExtendedKalmanFilter running the same models as the
candidates, like for like.

Each anchor is handed the scalar kernels the Python filters use (registry.scalar_kernel,
generated/py/<module>_scalar.py), evaluates each model once per step (the motion in
``predict_x``, filterpy's hook for a nonlinear motion; the bearing once per update, its
value and row handed to ``update``'s Hx and HJacobian, which filterpy calls at the same
prior state), wraps the innovation as the candidates do (``residual``), and runs the same
run (bench/inputs.FilterRun): the same start, odometry, detections and noise, no gate.

- pose EKF: state (x, y, ψ); predict pose ⊕ Δ (pose_compose: F, G), Q = G Σ Gᵀ; update
  the bearing θi = atan2(yi − y, xi − x) − ψ (bearing_to_landmark: value and row).
- angular-state EKF (three landmarks, no mount, the paper's filter): state the three
  bearings, started at the bearings of the start pose with P = H C Hᵀ; predict
  θ' = f(θ, Δ) (angular_state_predict: F, G), Q = G Σ Gᵀ; update z = θi (H = e_i); and the
  pose once per step, triangulate_with_jacobian and J P Jᵀ, which the filter exists to
  give. The candidate does more per step than this: it triangulates after the prediction
  and after the update (its circle margin and pose mode need both) and tests the
  covariance; the anchor does what a filterpy user needs for the pose at every step.

``None`` from each maker when filterpy (the bench extra) is missing.
"""

import numpy as np

from ..generated.py import registry


def _wrap(a):
    """a wrapped to (−π, π] by floor-mod, as the filters wrap an innovation."""
    return a - 2.0 * np.pi * np.ceil((a - np.pi) / (2.0 * np.pi))


def _residual(z, predicted):
    return _wrap(z - predicted)


def _filterpy():
    try:
        from filterpy.kalman import ExtendedKalmanFilter
    except ImportError:
        return None
    return ExtendedKalmanFilter


def pose_ekf(run):
    """A callable running ``run`` with filterpy's EKF on the pose model, or None."""
    base = _filterpy()
    if base is None:
        return None
    compose, bearing = registry.scalar_kernel("pose_compose"), registry.scalar_kernel("bearing_to_landmark")

    class PoseModelEKF(base):
        def predict_x(self, u):
            """x ← x ⊕ Δ, F and Q = G Σ Gᵀ from the same one evaluation."""
            delta, sigma = u
            pose, f, g = compose(self.x[:, 0].tolist(), delta.tolist())
            g = np.array(g).reshape(3, 3)
            self.F, self.Q = np.array(f).reshape(3, 3), g @ sigma @ g.T
            self.x = np.array(pose).reshape(3, 1)

    landmarks = [p.tolist() for p in run.landmarks]

    def go():
        ekf = PoseModelEKF(3, 1)
        ekf.x = np.array(run.initial_pose, dtype=float).reshape(3, 1)
        ekf.P = run.initial_covariance.copy()
        ekf.R = np.array([[run.bearing_sigma**2]])
        for delta, sigma, (landmark, z) in zip(run.deltas, run.step_covariances, run.detections):
            ekf.predict((delta, sigma))
            predicted, row = bearing(ekf.x[:, 0].tolist(), landmarks[landmark])  # once per update
            h, hx = np.array(row).reshape(1, 3), np.array([[predicted]])
            ekf.update(np.array([[z]]), lambda x, h=h: h, lambda x, hx=hx: hx, residual=_residual)
        return ekf

    return go


def angular_ekf(run):
    """A callable running ``run`` (three landmarks, no mount) with filterpy's EKF on the
    angular-state model, or None."""
    base = _filterpy()
    if base is None:
        return None
    from ..generated.py import angular_ekf as program

    predict = registry.scalar_kernel("angular_state_predict")
    triangulate = registry.scalar_kernel("triangulate_with_jacobian")
    transformed = registry.scalar_kernel("transformed_covariance")
    points = run.landmarks.reshape(-1).tolist()
    rows = [np.eye(3)[i : i + 1] for i in range(3)]  # H = e_i

    class AngularModelEKF(base):
        def predict_x(self, u):
            """θ ← f(θ, Δ), F and Q = G Σ Gᵀ from the same one evaluation."""
            delta, sigma = u
            bearings, f, g, _ = predict(self.x[:, 0].tolist(), points, delta.tolist())
            g = np.array(g).reshape(3, 3)
            self.F, self.Q = np.array(f).reshape(3, 3), g @ sigma @ g.T
            self.x = np.array(bearings).reshape(3, 1)

    def go():
        ekf = AngularModelEKF(3, 1)
        status, bearings, covariance, _ = program.bearings_of(
            run.initial_pose.tolist(), run.initial_covariance.reshape(-1).tolist(), points
        )
        assert status == program.OK
        ekf.x = np.array(bearings).reshape(3, 1)
        ekf.P = np.array(covariance).reshape(3, 3)
        ekf.R = np.array([[run.bearing_sigma**2]])
        for delta, sigma, (landmark, z) in zip(run.deltas, run.step_covariances, run.detections):
            ekf.predict((delta, sigma))
            h = rows[landmark]
            ekf.update(np.array([[z]]), lambda x, h=h: h, lambda x, h=h: h @ x, residual=_residual)
            theta = ekf.x[:, 0].tolist()
            pose, jacobian, _ = triangulate(theta, points)  # the pose at every step: J P Jᵀ
            ekf.pose, ekf.pose_covariance = pose, transformed(jacobian, ekf.P.reshape(-1).tolist())[0]
        return ekf

    return go
