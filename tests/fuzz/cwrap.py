"""ctypes wrapper of the C angular-state EKF (runtime/c/anglestate_angular_ekf.h) for the
C filter, hostile and long-run tests; the struct mirrors the header's default layout and
lives in Python memory."""

import ctypes

import numpy as np

MAX_LANDMARKS = 32  # ANGLESTATE_MAX_LANDMARKS, the header's default


def struct_type(real, max_landmarks=MAX_LANDMARKS):
    """The struct of a build with ANGLESTATE_MAX_LANDMARKS = max_landmarks."""
    MAX_LANDMARKS = max_landmarks  # noqa: N806

    class AngularEKF(ctypes.Structure):
        _fields_ = [
            ("count", ctypes.c_int),
            ("landmarks", real * (2 * MAX_LANDMARKS)),
            ("basis", ctypes.c_int * 3),
            ("basis_landmarks", real * 6),
            ("bearings", real * 3),
            ("covariance", real * 9),
            ("bearing_variance", real),
            ("gate_threshold", real),
            ("epsilon", real),
            ("singular_threshold", real),
            ("mode", ctypes.c_int),
            ("sensor_pose", real * 3),
            ("sensor_covariance", real * 9),
            ("jacobian", real * 9),
            ("circle", real * 5),
            ("margin_enter", real),
            ("margin_leave", real),
            ("mount", real * 3),
            ("mounted", ctypes.c_int),
            ("switches", ctypes.c_long),
        ]

    return AngularEKF


class CFilter:
    """One filter on a loaded build (real = c_double or c_float); arrays in, arrays out."""

    def __init__(self, lib, real, max_landmarks=MAX_LANDMARKS):
        self.lib, self.real = lib, real
        self.struct_type = struct_type(real, max_landmarks)
        self.state = self.struct_type()
        p, r, s = ctypes.POINTER(real), real, ctypes.POINTER(self.struct_type)
        for name, argtypes in {
            "anglestate_angular_ekf_init": [s, ctypes.c_int, p, p, p, r, r, r, p],
            "anglestate_angular_ekf_predict": [s, p, p],
            "anglestate_angular_ekf_update": [s, ctypes.c_int, r, ctypes.POINTER(ctypes.c_int)],
            "anglestate_angular_ekf_update_sigma": [s, ctypes.c_int, r, r, ctypes.POINTER(ctypes.c_int)],
            "anglestate_angular_ekf_set_circle_margin": [s, r, r],
            "anglestate_angular_ekf_pose": [s, p, p],
        }.items():
            function = getattr(lib, name)
            function.argtypes, function.restype = argtypes, ctypes.c_int
        lib.anglestate_angular_ekf_size.argtypes = []
        lib.anglestate_angular_ekf_size.restype = ctypes.c_size_t

    def array(self, values):
        values = np.asarray(values, dtype=float).ravel()
        return (self.real * values.size)(*values)

    def init(self, landmarks, pose, covariance, sigma, gate, epsilon, count=None, mount=None):
        """mount None passes NULL (the zero mount)."""
        landmarks = np.asarray(landmarks, dtype=float).ravel()
        count = landmarks.size // 2 if count is None else count
        return self.lib.anglestate_angular_ekf_init(
            ctypes.byref(self.state),
            count,
            self.array(landmarks),
            self.array(pose),
            self.array(covariance),
            sigma,
            gate,
            epsilon,
            None if mount is None else self.array(mount),
        )

    def predict(self, delta, covariance):
        return self.lib.anglestate_angular_ekf_predict(
            ctypes.byref(self.state), self.array(delta), self.array(covariance)
        )

    def update(self, landmark, bearing, sigma=None):
        accepted = ctypes.c_int(-1)
        if sigma is None:
            status = self.lib.anglestate_angular_ekf_update(
                ctypes.byref(self.state), landmark, bearing, ctypes.byref(accepted)
            )
        else:
            status = self.lib.anglestate_angular_ekf_update_sigma(
                ctypes.byref(self.state), landmark, bearing, sigma, ctypes.byref(accepted)
            )
        return status, accepted.value

    def set_circle_margin(self, enter, leave):
        return self.lib.anglestate_angular_ekf_set_circle_margin(ctypes.byref(self.state), enter, leave)

    @property
    def mode(self):
        """The mode, "bearings" or "pose", as Python's AngularStateEKF.mode."""
        return ("bearings", "pose")[self.state.mode]

    def pose(self):
        pose, covariance = (self.real * 3)(), (self.real * 9)()
        status = self.lib.anglestate_angular_ekf_pose(ctypes.byref(self.state), pose, covariance)
        return status, np.array(pose[:]), np.array(covariance[:]).reshape(3, 3)

    @property
    def bearings(self):
        return np.array(self.state.bearings[:3])

    @property
    def covariance(self):
        return np.array(self.state.covariance[:9]).reshape(3, 3)

    @property
    def basis(self):
        """The basis landmarks' indices, as Python's AngularStateEKF.basis."""
        return tuple(self.state.basis[:3])

    @property
    def switches(self):
        return int(self.state.switches)

    def raw(self):
        return bytes(self.state)
