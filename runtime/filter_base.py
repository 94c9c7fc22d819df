"""What every bearing filter shares: its landmarks, mount, bearing noise and gate, and the
checks of its arguments, each a ValueError naming the argument and the bad value.

The filters take: landmarks (n, 2), finite; a mount (x, y, yaw), finite, |yaw| <= MAX_ANGLE;
bearing_sigma whose square is a positive normal float; gate_probability None (no gate) or in
(0, 1), the χ²₁ quantile becoming the gate on ν²/S; epsilon > 0; landmark_ids None or one
distinct integer per landmark; a delta (3,) finite with |Δψ| <= MAX_ANGLE; a delta covariance
(3, 3) or its diagonal (3,) of variances; a bearing finite with |z| <= MAX_ANGLE; a landmark
an index in range, or an id of landmark_ids. Whether a covariance is symmetric positive
semidefinite is the filter step's own check (derive/programs/checks.py), one rule for every
backend.
"""

import math

import numpy as np

from ..generated.py import registry
from .consistency import chi2_quantile
from .mount import ZERO_MOUNT, checked_mount, is_zero, robot_pose_floats, sensor_displacement_floats, sensor_pose_floats
from .triangulation import MAX_ANGLE
from .validation import finite_array, positive_scalar, real_array, real_scalar

_transformed = registry.scalar_kernel("transformed_covariance")
_isfinite = math.isfinite


def all_finite(values):
    """Every float of a flat sequence finite."""
    return all(map(_isfinite, values))


def vector(name, value, size):
    """A finite float64 (size,) array, or ValueError naming it."""
    array = finite_array(name, real_array(name, value, (size,)))
    if array.ndim != 1:
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    return array


def angle(name, value):
    """An angle entry already known to be finite: refuse one beyond MAX_ANGLE."""
    if abs(value) > MAX_ANGLE:
        raise ValueError(
            f"{name} must be at most {MAX_ANGLE:g} rad in magnitude, got {value!r}: "
            "an angle that large has lost the precision to be wrapped"
        )
    return value


def fast_vector(value, size):
    """value as a list of ``size`` finite Python floats when it plainly is one (a float64
    array of that shape, or a list or tuple of floats and ints), else None: the full checks
    then run and name what is wrong."""
    if type(value) is np.ndarray:
        if value.dtype != np.float64 or value.shape != (size,):
            return None
        values = value.tolist()
    elif type(value) in (list, tuple) and len(value) == size:
        values = list(value)
        for v in values:
            if type(v) is not float and type(v) is not int:
                return None
        try:
            values = [float(v) for v in values]
        except OverflowError:  # an int beyond float: the full checks refuse it
            return None
    else:
        return None
    return values if all_finite(values) else None


def covariance_floats(name, value):
    """A finite (3, 3) covariance as 9 floats, row-major (its symmetry and definiteness are
    the step's to check)."""
    matrix = finite_array(name, real_array(name, value, (3, 3)))
    if matrix.ndim != 2:
        raise ValueError(f"{name} must have shape (3, 3), got {matrix.shape}")
    return matrix.reshape(9).tolist()


def padded_floats(name, value, rows, columns):
    """A finite (rows, columns) array (rows, columns <= 3) as the 9 floats of a row-major
    3 × 3 with zeros around it (the calibration blocks' layout)."""
    try:
        shape = np.shape(value)
    except ValueError:  # ragged
        shape = None
    if shape != (rows, columns):
        raise ValueError(f"{name} must have shape ({rows}, {columns}), got {shape if shape is not None else value!r}")
    matrix = finite_array(name, real_array(name, value, (rows, columns)))
    padded = np.zeros((3, 3))
    padded[:rows, :columns] = matrix
    return padded.reshape(9).tolist()


def delta_covariance_floats(value):
    """delta_covariance, a (3, 3) matrix or its diagonal (3,) of non-negative variances, as 9 floats."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (3, 3):
        flat = value.reshape(9).tolist()
        if all_finite(flat):
            return flat
    try:
        shape = np.shape(value)
    except Exception:  # ragged: let covariance_floats name it
        shape = None
    if shape == (3,):
        diagonal = finite_array("delta_covariance", real_array("delta_covariance", value, (3,)))
        if (diagonal < 0).any():
            raise ValueError(
                f"delta_covariance given as a diagonal must be non-negative variances, got {diagonal.tolist()}"
            )
        d0, d1, d2 = diagonal.tolist()
        return [d0, 0.0, 0.0, 0.0, d1, 0.0, 0.0, 0.0, d2]
    return covariance_floats("delta_covariance", value)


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
    return chi2_quantile(value, 1)


def integral_id(value, what="landmark id"):
    """An integral id as an int: ints, NumPy integers and integral floats (6.0 from a CSV)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ValueError(f"{what} must be an integer, got {value!r}")
    if isinstance(value, (int, np.integer)):
        return int(value)
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{what} must be an integer, got {value!r}") from None
    if not (np.isfinite(number) and number == np.floor(number) and abs(number) < 2.0**53):
        raise ValueError(f"{what} must be an integer, got {value!r}")
    return int(number)


def landmark_ids(value, count):
    """landmark_ids as a tuple of distinct ints (one per landmark), or None."""
    if value is None:
        return None
    try:
        ids = list(value)
    except TypeError:
        raise ValueError(f"landmark_ids must be a sequence of {count} integers, got {value!r}") from None
    if len(ids) != count:
        raise ValueError(f"landmark_ids must have one id per landmark ({count}), got {len(ids)}")
    checked = [integral_id(identifier, f"landmark_ids[{k}]") for k, identifier in enumerate(ids)]
    if len(set(checked)) != count:
        duplicate = next(i for i in checked if checked.count(i) > 1)
        raise ValueError(f"landmark_ids must be distinct, got {duplicate} twice")
    return tuple(checked)


def variance_of(name, sigma):
    """sigma² for a positive sigma whose square is a positive normal float."""
    value = positive_scalar(name, sigma)
    variance = value * value  # a float product: inf, not OverflowError
    if not np.finfo(float).tiny <= variance < np.inf:
        raise ValueError(
            f"{name} must have a square that is a positive normal float (about 1.5e-154 to 1.3e154 rad), got {sigma!r}"
        )
    return variance


class BearingFilter:
    """Landmarks, mount, bearing noise, gate and epsilon, checked; the argument checks of
    the steps. Subclasses hold the state."""

    def __init__(self, landmarks, bearing_sigma, gate_probability, epsilon, ids=None, mount=ZERO_MOUNT):
        landmarks = finite_array("landmarks", real_array("landmarks", landmarks, (2,)))
        if landmarks.ndim != 2 or landmarks.shape[0] < 1:
            raise ValueError(f"landmarks must have shape (n, 2), got {landmarks.shape}")
        self.landmarks = landmarks
        self.mount = checked_mount(mount)
        self._mounted = not is_zero(self.mount)
        self.bearing_variance = variance_of("bearing_sigma", bearing_sigma)
        self.landmark_ids = landmark_ids(ids, len(landmarks))
        self._index_of_id = None if self.landmark_ids is None else {i: k for k, i in enumerate(self.landmark_ids)}
        self.gate_probability = gate_probability
        self._gate = gate_threshold(gate_probability)
        self.epsilon = positive_scalar("epsilon", epsilon)

    def _detection_variance(self, sigma):
        return self.bearing_variance if sigma is None else variance_of("sigma", sigma)

    def _landmark_index(self, landmark):
        if type(landmark) is int and self._index_of_id is None and 0 <= landmark < len(self.landmarks):
            return landmark
        if self._index_of_id is not None:
            identifier = integral_id(landmark)
            if identifier not in self._index_of_id:
                raise ValueError(
                    f"landmark id {landmark!r} is not one of this filter's landmark ids {list(self.landmark_ids)}"
                )
            return self._index_of_id[identifier]
        if isinstance(landmark, (bool, np.bool_)) or not isinstance(landmark, (int, np.integer)):
            raise ValueError(f"landmark must be an integer index, got {landmark!r}")
        if not 0 <= landmark < len(self.landmarks):
            raise ValueError(
                f"landmark index {landmark} is out of range for "
                f"{len(self.landmarks)} landmarks (0..{len(self.landmarks) - 1})"
            )
        return int(landmark)

    @staticmethod
    def _bearing(bearing):
        if isinstance(bearing, float):  # float and np.float64
            value = float(bearing)
            if _isfinite(value) and -MAX_ANGLE <= value <= MAX_ANGLE:
                return value
        try:
            value = real_scalar("bearing", bearing)
        except ValueError:
            raise ValueError(f"bearing must be a number, got {bearing!r}") from None
        if not np.isfinite(value):
            raise ValueError(f"bearing must be finite, got {value}")
        return angle("bearing", value)

    @staticmethod
    def _delta_floats(delta):
        """delta as a list of 3 floats: finite, |Δψ| <= MAX_ANGLE."""
        values = fast_vector(delta, 3)
        if values is None or not -MAX_ANGLE <= values[2] <= MAX_ANGLE:
            values = vector("delta", delta, 3).tolist()
            angle("delta[2] (the heading change)", values[2])
        return values

    @staticmethod
    def _start_pose(pose):
        """The start pose (3,) as floats, finite, |heading| <= MAX_ANGLE (wrapped by the step)."""
        values = vector("pose", pose, 3).tolist()
        angle("pose[2] (the heading)", values[2])
        return values

    # ---- the mount, for filters written in Python alone (AllBearingsEKF) ----------------

    def _to_sensor(self, pose, covariance):
        """(s = p ⊕ mount, Js C Jsᵀ) of a robot pose and covariance (flat floats)."""
        if not self._mounted:
            return list(pose), list(covariance)
        sensor, jacobian = sensor_pose_floats(pose, self.mount)
        (transformed,) = _transformed(jacobian, covariance)
        return list(sensor), list(transformed)

    def _to_robot(self, sensor, covariance):
        """(p = s ⊕ mount⁻¹, Jr C Jrᵀ) as arrays (3,), (3, 3)."""
        if self._mounted:
            sensor, jacobian = robot_pose_floats(sensor, self.mount)
            (covariance,) = _transformed(jacobian, covariance)
        return np.array(sensor, dtype=float), np.array(covariance, dtype=float).reshape(3, 3)

    def _sensor_delta(self, delta, sigma):
        """(Δ' = mount⁻¹ ⊕ Δ ⊕ mount, A Σ Aᵀ) of flat float lists: the sensor's displacement."""
        if not self._mounted:
            return delta, sigma
        moved, jacobian = sensor_displacement_floats(delta, self.mount)
        (transformed,) = _transformed(jacobian, sigma)
        return list(moved), list(transformed)
