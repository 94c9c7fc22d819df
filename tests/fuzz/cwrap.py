"""The C angular-state EKF (generated/c/anglestate_angular_ekf.h) on a test build, through
the generated ctypes binding (generated/py/angular_ekf_ctypes.py) for the C filter, hostile
and long-run tests: arrays in, arrays out, the state an opaque buffer read through the
filter's own accessors (its layout is the header's alone)."""

import numpy as np

from anglestate.generated.py import angular_ekf_ctypes

MAX_LANDMARKS = 32  # ANGLESTATE_MAX_LANDMARKS, the header's default


class CFilter:
    """One filter on a loaded build (real = c_double or c_float)."""

    def __init__(self, lib, real):
        self.lib, self.real = lib, real
        self.binding = angular_ekf_ctypes.bind(lib, real)
        self.state = self.binding.new_state()
        self.size = int(lib.anglestate_angular_ekf_size())

    def init(self, landmarks, pose, covariance, sigma, gate, epsilon, count=None, mount=None):
        """mount None passes NULL (the zero mount)."""
        landmarks = np.asarray(landmarks, dtype=float).ravel()
        count = landmarks.size // 2 if count is None else count
        return self.binding.init(
            self.state,
            count,
            landmarks.tolist(),
            np.asarray(pose, dtype=float).ravel().tolist(),
            np.asarray(covariance, dtype=float).ravel().tolist(),
            float(sigma),
            float(gate),
            float(epsilon),
            None if mount is None else np.asarray(mount, dtype=float).tolist(),
        )

    def predict(self, delta, covariance):
        return self.binding.predict(
            self.state,
            np.asarray(delta, dtype=float).ravel().tolist(),
            np.asarray(covariance, dtype=float).ravel().tolist(),
        )

    def update(self, landmark, bearing, sigma=None):
        if sigma is None:
            return self.binding.update(self.state, landmark, float(bearing))
        return self.binding.update_sigma(self.state, landmark, float(bearing), float(sigma))

    def set_circle_margin(self, enter, leave):
        return self.binding.set_circle_margin(self.state, float(enter), float(leave))

    def _read(self):
        return self.binding.state(self.state)

    @property
    def mode(self):
        """The mode, "bearings" or "pose", as Python's AngularStateEKF.mode."""
        return ("bearings", "pose")[self._read()[1]]

    def pose(self):
        status, pose, covariance = self.binding.pose(self.state)
        return status, np.array(pose), np.array(covariance).reshape(3, 3)

    @property
    def bearings(self):
        return np.array(self._read()[3])

    @property
    def covariance(self):
        return np.array(self._read()[4]).reshape(3, 3)

    @property
    def basis(self):
        """The basis landmarks' indices, as Python's AngularStateEKF.basis."""
        return tuple(self._read()[2])

    @property
    def switches(self):
        return int(self._read()[5])

    def raw(self):
        return bytes(memoryview(self.state).cast("B")[: self.size])
