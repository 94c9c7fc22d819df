"""The angular-state EKF (Font-Llagunes & Batlle 2009) and the pose-state EKF baseline.

Both take the same calls:

    ekf.predict(delta, delta_covariance)      # body-frame (Δx, Δy, Δψ), its 3×3 covariance or diagonal
    accepted = ekf.update(landmark, bearing)  # landmark index (or id), measured bearing (rad)
    ekf.update(landmark, bearing, sigma)      # with this detection's own standard deviation
    ekf.pose, ekf.pose_covariance             # (3,), (3, 3) at the current time

Each filter's steps are written once, as a program (derive/programs/pose_filter.py,
angular_ekf.py) printed as C and as Python: ``backend="c"`` calls the C build through ctypes
(runtime/cprogram.py, built once by runtime/cbuild.py), ``backend="python"`` the Python
printing, ``backend="auto"`` (the default) the C when a compiler is there, else the Python.
The two give the same results to the bit and the same errors: a step returns a status,
mapped to its exception by runtime/status.py. This module checks the arguments first, so
that a bad one raises a ValueError naming it; a refused step leaves the filter exactly as it
was. Angles are wrapped to (−π, π], the covariance update is the Joseph form, and an
optional Mahalanobis gate (χ²₁ at ``gate_probability``) refuses a bearing without touching
the state: update then returns False.
"""

import math

import numpy as np

from ..generated.py import angular_ekf, pose_filter
from . import cbuild, cprogram
from .filter_base import BearingFilter, covariance_floats, delta_covariance_floats, padded_floats
from .mount import ZERO_MOUNT
from .status import SingularGeometryError, error_for
from .triangulation import DEFAULT_EPSILON, MAX_ANGLE
from .validation import finite_array, real_array, real_scalar

__all__ = ["MAX_ANGLE", "AngularStateEKF", "PoseEKF", "SingularGeometryError"]

BACKENDS = ("auto", "python", "c")

MAX_CALIBRATION = pose_filter.MAX_CALIBRATION
"""The calibration states a filter can carry (set_calibration)."""

BEARING_MODE = "bearings"
POSE_MODE = "pose"
_MODES = {angular_ekf.BEARING_MODE: BEARING_MODE, angular_ekf.POSE_MODE: POSE_MODE}

DEFAULT_CIRCLE_MARGIN = (angular_ekf.CIRCLE_MARGIN_ENTER, angular_ekf.CIRCLE_MARGIN_LEAVE)
"""(enter, leave) of the angular-state filter's pose mode, in standard deviations of the
distance to the circle through its basis landmarks (see AngularStateEKF)."""

_PROGRAMS = {}


def program(module, state_class, backend):
    """The program of a filter in a backend ("auto": "c" when a compiler builds it, else
    "python"), made once per process; CBuildError for "c" without a compiler."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
    if backend == "auto":
        backend = "c" if cbuild.available() else "python"
    key = (module.__name__, backend)
    if key not in _PROGRAMS:
        if backend == "c":
            _PROGRAMS[key] = cprogram.c_program(module)
        else:
            _PROGRAMS[key] = cprogram.python_program(module, state_class)
    return _PROGRAMS[key]


class _ProgramFilter(BearingFilter):
    """A filter whose state is a program's struct: the steps common to both filters."""

    _module = None  # the generated program module
    _state_class = None

    def _start(self, backend):
        self._program = program(self._module, self._state_class, backend)
        self.backend = self._program.backend
        self._state = self._program.new_state()

    def _check(self, status, step, argument="an input"):
        if status:
            raise error_for(status, step, argument)

    def predict(self, delta, delta_covariance):
        """pose (or θ) ← f(·, Δ), P ← F P Fᵀ + G Σ_Δ Gᵀ (Σ_Δ (3, 3) or its diagonal (3,))."""
        self._predict_floats(self._delta_floats(delta), delta_covariance_floats(delta_covariance))

    def _predict_floats(self, delta, sigma):
        """predict on arguments already checked: delta 3 finite floats (|Δψ| <= MAX_ANGLE),
        sigma the 9 floats of Σ_Δ (runtime.localizer makes them so)."""
        status = self._program.predict(self._state, delta, sigma)
        if status:
            raise error_for(status, "predict", "delta_covariance")

    def update(self, landmark, bearing, sigma=None):
        """Fuse a detection of a landmark (an index, or an id when the filter has
        landmark_ids) at bearing z (sensor frame), with standard deviation sigma (the
        filter's bearing_sigma when None). Returns False when the gate refuses it."""
        i = self._program_landmark(self._landmark_index(landmark))
        z = self._bearing(bearing)
        status, accepted = self._program.update_variance(self._state, i, z, self._detection_variance(sigma))
        if status:
            raise error_for(status, "update", "bearing")
        return accepted == 1

    def _program_landmark(self, index):
        """The program's landmark for map index ``index`` (the same but in PoseEKF over a
        large map)."""
        return index

    def set_calibration(self, values, covariance):
        """Append k = len(values) <= 3 calibration states c to the state (values the prior
        mean, covariance its (k, k) covariance), independent of the pose; k = 0 removes
        them. predict_calibrated then estimates them from the detections
        (derive/programs/calibration.py)."""
        try:
            shape = np.shape(values)
        except ValueError:
            shape = None
        if shape is None or len(shape) != 1:
            raise ValueError(
                f"calibration values must be a vector of at most {MAX_CALIBRATION} numbers, got {values!r}"
            )
        mean = finite_array("calibration values", real_array("calibration values", values, shape))
        count = len(mean)
        if count > MAX_CALIBRATION:
            raise ValueError(f"at most {MAX_CALIBRATION} calibration states, got {count}")
        padded = np.zeros(3)
        padded[:count] = mean
        prior = padded_floats("calibration covariance", covariance, count, count)
        self._check(
            self._program.set_calibration(self._state, count, padded.tolist(), prior),
            "set_calibration",
            "the calibration prior",
        )

    def predict_calibrated(self, delta, delta_covariance, calibration_jacobian, calibration_noise=None):
        """predict with the calibration states: ``delta`` = Δ(c) of the caller's odometry
        model at the filter's current c, ``calibration_jacobian`` D = ∂Δ/∂c (3, k), and
        ``calibration_noise`` the states' random walk over the step ((k, k); None: none)."""
        count = len(self.calibration)
        jacobian = padded_floats("calibration_jacobian", calibration_jacobian, 3, count)
        noise = (
            [0.0] * 9
            if calibration_noise is None
            else padded_floats("calibration_noise", calibration_noise, count, count)
        )
        status = self._program.predict_calibrated(
            self._state, self._delta_floats(delta), delta_covariance_floats(delta_covariance), jacobian, noise
        )
        if status:
            raise error_for(status, "predict", "delta_covariance or calibration_noise")

    def _predict_calibrated_floats(self, delta, sigma, jacobian, noise):
        """predict_calibrated on arguments already checked (the localizer's calibrator):
        delta 3 floats, sigma, jacobian (D padded to 3 × 3) and noise (Q_c padded) 9 floats each."""
        status = self._program.predict_calibrated(self._state, delta, sigma, jacobian, noise)
        if status:
            raise error_for(status, "predict", "delta_covariance or calibration_noise")

    def calibration_state(self):
        """(c (k,), Pc (k, k), cov(robot pose, c) (3, k)): the calibration states, copies."""
        _, count, values, covariance, cross = self._program.calibration_state(self._state)
        return (
            np.array(values[:count]),
            np.array(covariance).reshape(3, 3)[:count, :count],
            np.array(cross).reshape(3, 3)[:, :count],
        )

    @property
    def last_innovation_variance(self):
        """S = h P hᵀ + R of the last update the gate did not stop from computing (None before one)."""
        return self.last_innovation()[1]

    def last_innovation(self):
        """(ν²/S, S) of the last update the gate did not stop from computing (each None
        before one), from one program call."""
        _, nis, variance = self._program.last_innovation(self._state)
        return (None if nis != nis else nis), (None if variance != variance else variance)

    @property
    def calibration(self):
        """The calibration states c (k,) (empty without any)."""
        return self.calibration_state()[0]

    @property
    def pose(self):
        return self.pose_and_covariance()[0]

    @property
    def pose_covariance(self):
        return self.pose_and_covariance()[1]

    def __copy__(self):
        copied = type(self).__new__(type(self))
        copied.__dict__.update(self.__dict__)
        copied._state = self._program.copy_state(self._state)
        return copied

    def __deepcopy__(self, memo):
        return self.__copy__()

    def __getstate__(self):
        state = dict(self.__dict__)
        del state["_program"]
        if self.backend == "c":
            state["_state"] = bytes(self._state)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._program = program(self._module, self._state_class, self.backend)
        if self.backend == "c":
            buffer = self._program.new_state()
            buffer_bytes = memoryview(buffer).cast("B")
            buffer_bytes[: len(state["_state"])] = state["_state"]
            self._state = buffer


class LandmarkSlots:
    """Which map landmark each of a program's ``count`` landmark slots holds (slot k starts
    with map index k); a landmark not held goes into the slot loaded longest ago."""

    __slots__ = ("slot_of", "held", "next")

    def __init__(self, count):
        self.slot_of = {k: k for k in range(count)}
        self.held = list(range(count))
        self.next = 0

    def slot(self, index):
        """(slot, whether the landmark must be loaded into it first) of map index ``index``."""
        slot = self.slot_of.get(index)
        if slot is not None:
            return slot, False
        slot = self.next
        del self.slot_of[self.held[slot]]
        self.held[slot], self.slot_of[index] = index, slot
        self.next = (slot + 1) % len(self.held)
        return slot, True

    def copy(self):
        copied = LandmarkSlots(0)
        copied.slot_of, copied.held, copied.next = dict(self.slot_of), list(self.held), self.next
        return copied


class PoseEKF(_ProgramFilter):
    """The standard EKF on the robot pose (x, y, ψ): pose' = pose ⊕ Δ, and the nonlinear
    bearing measurement θi = atan2(yi − sy, xi − sx) − (ψ + mψ) from the sensor at
    (sx, sy, ψ + mψ) = pose ⊕ mount. Any number of landmarks: the program holds up to
    MAX_LANDMARKS (32); on a larger map it holds that many slots and an update first loads the
    landmark it names into one (LandmarkSlots, the program's set_landmark): the same update,
    as the pose and its covariance do not depend on the landmarks."""

    _module = pose_filter
    _state_class = pose_filter.PoseEkf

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
        backend="auto",
    ):
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon, landmark_ids, mount)
        count = min(len(self.landmarks), pose_filter.MAX_LANDMARKS)
        self._slots = None if count == len(self.landmarks) else LandmarkSlots(count)
        start = self._start_pose(pose)
        covariance = covariance_floats("pose_covariance", pose_covariance)
        self._start(backend)
        status = self._program.init(
            self._state,
            count,
            self.landmarks[:count].reshape(-1).tolist(),
            start,
            covariance,
            math.sqrt(self.bearing_variance),
            0.0 if self._gate is None else self._gate,
            self.mount,
        )
        self._check(status, "init", "pose_covariance")

    def __copy__(self):
        copied = super().__copy__()
        if self._slots is not None:  # the copy loads its own landmarks into its own slots
            copied._slots = self._slots.copy()
        return copied

    def _program_landmark(self, index):
        if self._slots is None:
            return index
        slot, load = self._slots.slot(index)
        if load:
            x, y = self.landmarks[index].tolist()
            self._check(self._program.set_landmark(self._state, slot, x, y), "update", "landmark")
        return slot

    ODOMETRY_RUN, ODOMETRY_ROW = pose_filter.ODOMETRY_RUN, pose_filter.ODOMETRY_ROW
    """The most odom rows ``_predict_odometry`` takes in one call, the floats it gives a row."""

    def _predict_odometry(self, start, times, deltas, noise):
        """Up to ODOMETRY_RUN odom rows in one program call (its predict_odometry): times a
        float a row (the first's interval starting at ``start``), deltas 3 floats a row
        (finite, |Δψ| < π), noise the [odometry] model's (along, cross, heading,
        heading_per_second). (taken, states): the rows predicted before the first the
        filter refused (its state as after them), and after each its time, the pose (3),
        covariance (9) and the row's noise diagonal (3), ODOMETRY_ROW floats a row. The
        same steps as ``_predict_floats`` of each row with the covariance
        runtime.localizer.interval's model gives it."""
        _, taken, states = self._program.predict_odometry(self._state, len(times), start, times, deltas, noise)
        return taken, states

    def pose_and_covariance(self):
        """(pose (3,), covariance (3, 3)), copies."""
        pose, covariance = self.pose_and_covariance_floats()
        return np.array(pose), np.array(covariance).reshape(3, 3)

    def pose_and_covariance_floats(self):
        """(pose 3 floats, covariance 9 floats row-major): ``pose_and_covariance`` as the
        program gives it (no arrays made: the localizer's trajectory written as it goes)."""
        _, pose, covariance, _ = self._program.state(self._state)
        return pose, covariance

    @property
    def last_nis(self):
        """ν²/S of the last update the gate did not stop from computing (None before one)."""
        return self.last_innovation()[0]


class AngularStateEKF(_ProgramFilter):
    """EKF whose state is a vector of bearings θ (paper, Section 4), over any 3 <= n <= 32
    mapped landmarks (derive/programs/angular_ekf.py, which documents every step).

    The state is the bearings of a *basis*, three of the landmarks (``basis``, their
    indices), measured in the sensor frame from the laser's position (``mount`` is the
    laser's pose in the robot frame; the robot pose stays the estimated and reported pose).
    Odometry propagates the basis bearings; a detection of a basis landmark is the linear
    measurement z = θi + noise; a detection of any other landmark j is the bearing of j
    from the triangulated sensor pose, with H = h_j J. The pose at any time is the
    triangulation of θ, carried to the robot through the mount; its covariance J P Jᵀ.
    With three landmarks the basis is all of them and the filter is the paper's.

    Near the circle through the basis landmarks the bearings stop determining the pose:
    below ``circle_margin[1]`` standard deviations from it the filter switches to the
    triplet farthest from its own circle (``switches`` counts them); where no triplet is
    clear it runs in *pose mode* (``mode == "pose"``, ``degraded`` True) on the sensor pose,
    as PoseEKF does, entering it when a step would leave the pose less than
    ``circle_margin[0]`` standard deviations from the basis circle and leaving it once more
    than ``circle_margin[1]`` from the best triplet's. In pose mode ``bearings`` and
    ``bearing_covariance`` are those of the pose (H C Hᵀ).
    """

    _module = angular_ekf
    _state_class = angular_ekf.AngularEkf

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
        circle_margin=DEFAULT_CIRCLE_MARGIN,
        backend="auto",
    ):
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon, landmark_ids, mount)
        count = len(self.landmarks)
        if count < 3:
            raise ValueError(f"AngularStateEKF needs at least 3 landmarks, got {count}")
        if count > angular_ekf.MAX_LANDMARKS:
            raise ValueError(f"AngularStateEKF takes at most {angular_ekf.MAX_LANDMARKS} landmarks, got {count}")
        try:
            enter, leave = (real_scalar("circle_margin", m) for m in circle_margin)
        except (TypeError, ValueError):
            raise ValueError(f"circle_margin must be two numbers (enter, leave), got {circle_margin!r}") from None
        if not (math.isfinite(leave) and 0.0 <= enter <= leave):
            raise ValueError(f"circle_margin must be finite with 0 <= enter <= leave, got {circle_margin!r}")
        self.circle_margin = (enter, leave)
        start = self._start_pose(pose)
        covariance = covariance_floats("pose_covariance", pose_covariance)
        self._start(backend)
        status = self._program.init_with_margins(
            self._state,
            count,
            self.landmarks.reshape(-1).tolist(),
            start,
            covariance,
            math.sqrt(self.bearing_variance),
            0.0 if self._gate is None else self._gate,
            self.epsilon,
            self.mount,
            enter,
            leave,
        )
        self._check(status, "init", "pose_covariance")

    def pose_and_covariance(self):
        """(robot pose (3,), covariance (3, 3)): the triangulated state's (J P Jᵀ) or the
        pose mode's, carried from the sensor to the robot through the mount."""
        pose, covariance = self.pose_and_covariance_floats()
        return np.array(pose), np.array(covariance).reshape(3, 3)

    def pose_and_covariance_floats(self):
        """(pose 3 floats, covariance 9 floats row-major): ``pose_and_covariance`` as the
        program gives it (no arrays made)."""
        _, pose, covariance = self._program.pose(self._state)
        return pose, covariance

    def _read(self):
        return self._program.state(self._state)

    @property
    def bearings(self):
        """The state θ (3,) of the basis landmarks, sensor frame, wrapped (in pose mode, those of the pose)."""
        return np.array(self._read()[3])

    @property
    def bearing_covariance(self):
        """The state covariance P (3, 3) (in pose mode H C Hᵀ)."""
        return np.array(self._read()[4]).reshape(3, 3)

    @property
    def basis(self):
        """The indices (i, j, k) of the three landmarks whose bearings are the state."""
        return tuple(int(i) for i in self._read()[2])

    @property
    def mode(self):
        """ "bearings" (the angular state) or "pose" (near the singular circle)."""
        return _MODES[self._read()[1]]

    @property
    def degraded(self):
        """True in pose mode."""
        return self.mode == POSE_MODE

    @property
    def switches(self):
        """How many times the basis changed."""
        return int(self._read()[5])

    @property
    def last_nis(self):
        """ν²/S of the last update the gate did not stop from computing (None before one)."""
        return self.last_innovation()[0]
