"""The pose-state EKF (the paper's baseline) over 1 <= n <= MAX_LANDMARKS mapped landmarks,
with the laser's mount on the robot.

    state    the robot pose (x, y, ψ), ψ wrapped to (−π, π], and its covariance P
    predict  pose' = pose ⊕ Δ, P' = F P Fᵀ + G Σ Gᵀ (pose_compose, propagated_covariance)
    update   the bearing of landmark i from the sensor at pose ⊕ mount (mounted_bearing;
             bearing_to_landmark for the zero mount), ν = wrap(z − h), S = h P hᵀ + R,
             the χ²₁ gate ν²/S > gate_threshold refuses it, else pose + K ν (ψ wrapped)
             and the Joseph form (bearing_update)
    calibration  up to MAX_CALIBRATION states c appended (set_calibration): predict_calibrated
             takes D = ∂Δ/∂c and a random walk Q_c, every update moves c, C, Pc too
             (calibration.py)
    odometry predict_odometry: up to ODOMETRY_RUN odom rows in one call, each predicted
             with the [odometry] model's covariance of its twist (odometry.py)

Every step returns OK or an error status and leaves the filter unchanged on an error; a
detection the gate refuses is OK with accepted 0. After each step the covariance must
still be positive semidefinite beyond rounding (ERR_INDEFINITE otherwise).
"""

from .calibration import (
    calibrated_pose_predict,
    calibration_after_update,
    checked_prior,
    checked_step_terms,
)
from .checks import checked_covariance, checked_step, valid_variance, variance_of
from .kernels import displacement_twist
from .language import (
    ERR_ARGUMENT,
    ERR_INDEX,
    ERR_NONFINITE,
    MAX_ANGLE,
    MAX_LANDMARKS,
    NAN,
    ODOMETRY_ROW,
    ODOMETRY_RUN,
    OK,
    Int,
    Optional,
    Real,
    Ref,
    Returns,
    all_finite,
    clear,
    export,
    fabs,
    isfinite,
    struct,
    wrap_angle,
    zeros,
)
from .odometry import checked_duration, checked_noise, odometry_noise
from .pose_steps import pose_bearing_update, pose_predict

PREFIX = "anglestate_pose_ekf"


@struct("anglestate_pose_ekf")
class PoseEkf:
    """The pose EKF. Caller-owned and opaque: fill it with init, read it with state."""

    count: Int  # number of landmarks, 1 .. MAX_LANDMARKS
    landmarks: Real[2 * MAX_LANDMARKS]  # x1 y1 x2 y2 ... (m)
    pose: Real[3]  # robot x, y (m), psi (rad), psi wrapped
    covariance: Real[9]  # P, row-major
    bearing_variance: Real  # R = bearing_sigma^2 (rad^2)
    gate_threshold: Real  # the chi^2 gate on nu^2 / S; <= 0: off
    mount: Real[3]  # the sensor's pose in the robot frame
    mounted: Int  # 0 for the zero mount
    last_nis: Real  # nu^2 / S of the last update that was not refused (NaN before)
    last_variance: Real  # its S = h P h^T + R (rad^2; NaN before)
    calibration_count: Int  # calibration states appended to the pose, 0 .. MAX_CALIBRATION
    calibration: Real[3]  # c (unused entries zero)
    calibration_covariance: Real[9]  # Pc, row-major 3 x 3
    cross: Real[9]  # C = cov(pose, c), row-major 3 x 3


@export
def init(
    ekf: PoseEkf,
    count: Int,
    landmarks: Real[...],
    pose: Real[3],
    pose_covariance: Real[9],
    bearing_sigma: Real,
    gate_threshold: Real,
    mount: Optional[Real[3]],
) -> Int:
    """Start from a robot pose (psi wrapped) and its covariance (symmetrized): count
    landmarks x1 y1 ... (finite), bearing_sigma > 0 with a normal square, a finite gate
    threshold (<= 0: no gate), the mount (NULL: the zero mount). On error ekf is untouched."""
    if count < 1 or count > MAX_LANDMARKS:
        return ERR_ARGUMENT
    if not all_finite(landmarks, 2 * count) or not all_finite(pose) or not isfinite(bearing_sigma):
        return ERR_NONFINITE
    if not isfinite(gate_threshold):
        return ERR_NONFINITE
    if mount is not None and not all_finite(mount):
        return ERR_NONFINITE
    if not fabs(pose[2]) <= MAX_ANGLE:
        return ERR_ARGUMENT
    if mount is not None and not fabs(mount[2]) <= MAX_ANGLE:
        return ERR_ARGUMENT
    variance = variance_of(bearing_sigma)
    if variance == 0.0:
        return ERR_ARGUMENT
    status, covariance = checked_covariance(pose_covariance)
    if status != OK:
        return status
    clear(ekf)
    ekf.count = count
    for i in range(2 * count):
        ekf.landmarks[i] = landmarks[i]
    ekf.pose[0] = pose[0]
    ekf.pose[1] = pose[1]
    ekf.pose[2] = wrap_angle(pose[2])
    ekf.covariance = covariance
    ekf.bearing_variance = variance
    ekf.gate_threshold = gate_threshold
    if mount is not None:
        ekf.mount = mount
        ekf.mounted = mount[0] != 0.0 or mount[1] != 0.0 or mount[2] != 0.0
    ekf.last_nis = NAN
    ekf.last_variance = NAN
    return OK


@export
def set_landmark(ekf: PoseEkf, landmark: Int, x: Real, y: Real) -> Int:
    """Move landmark `landmark` (0-based, below the count) to (x, y) (finite). The pose and
    its covariance do not depend on the landmarks, so a map of more than MAX_LANDMARKS is
    served by loading the one a detection names into a slot first (runtime.filters.PoseEKF).
    On error ekf is untouched."""
    if landmark < 0 or landmark >= ekf.count:
        return ERR_INDEX
    if not isfinite(x) or not isfinite(y):
        return ERR_NONFINITE
    ekf.landmarks[2 * landmark] = x
    ekf.landmarks[2 * landmark + 1] = y
    return OK


def calibrated(ekf: PoseEkf, delta: Real[3], sigma: Real[9], jacobian: Real[9], noise: Real[9]) -> Int:
    """The prediction with the calibration blocks, its arguments checked."""
    status, pose, covariance, cross, grown = calibrated_pose_predict(
        ekf.pose, ekf.covariance, ekf.cross, ekf.calibration_covariance, delta, sigma, jacobian, noise
    )
    if status != OK:
        return status
    ekf.pose = pose
    ekf.covariance = covariance
    ekf.cross = cross
    ekf.calibration_covariance = grown
    return OK


@export
def predict(ekf: PoseEkf, delta: Real[3], delta_covariance: Real[9]) -> Int:
    """pose <- pose (+) delta, P <- F P F^T + G Sigma G^T: delta the robot's body-frame
    displacement (finite, |dpsi| <= MAX_ANGLE), Sigma its covariance (symmetric PSD).
    With calibration states, the step as predict_calibrated with D = 0 and Q_c = 0."""
    status, sigma = checked_step(delta, delta_covariance)
    if status != OK:
        return status
    if ekf.calibration_count > 0:
        none = zeros(9)
        return calibrated(ekf, delta, sigma, none, none)
    status, pose, covariance = pose_predict(ekf.pose, ekf.covariance, delta, sigma)
    if status != OK:
        return status
    ekf.pose = pose
    ekf.covariance = covariance
    return OK


@export
def predict_calibrated(
    ekf: PoseEkf,
    delta: Real[3],
    delta_covariance: Real[9],
    calibration_jacobian: Real[9],
    calibration_noise: Real[9],
) -> Int:
    """predict with the calibration states: delta = Delta(c) at the filter's c (the caller's
    model), D = d Delta / d c (row-major 3 x 3, columns beyond the count ignored), Q_c the
    states' random walk over the step (a covariance); P, C, Pc by the augmented F
    [[F, G D], [0, I]]."""
    status, sigma = checked_step(delta, delta_covariance)
    if status != OK:
        return status
    status, jacobian, noise = checked_step_terms(ekf.calibration_count, calibration_jacobian, calibration_noise)
    if status != OK:
        return status
    return calibrated(ekf, delta, sigma, jacobian, noise)


@export
def odometry_covariance(twist: Real[3], duration: Real, noise: Real[4]) -> Returns(status=Int, covariance=Real[9]):
    """The [odometry] model's covariance (row-major) of a displacement of constant twist
    over `duration` s (odometry.py): noise = along, cross, heading, heading_per_second
    (finite, >= 0), twist and duration finite."""
    status = checked_noise(noise)
    if status == OK and not all_finite(twist):
        status = ERR_NONFINITE
    if status == OK:
        status = checked_duration(duration)
    covariance = odometry_noise(twist, duration, noise)
    return status, covariance


@export
def predict_odometry(
    ekf: PoseEkf, count: Int, start: Real, times: Real[...], deltas: Real[...], noise: Real[4]
) -> Returns(status=Int, taken=Int, states=Real[ODOMETRY_ROW * ODOMETRY_RUN]):
    """count (0 .. ODOMETRY_RUN) odom rows in one call: row k stamped times[k] (s), its
    displacement deltas[3k : 3k + 3] over the interval since the row before (since `start`
    for the first), predicted with the covariance odometry_covariance gives of its twist
    (displacement_twist) over that interval, one row after the other; after row k,
    states[ODOMETRY_ROW k ...] holds its time, the pose (3), its covariance (9, row-major)
    and the row's covariance's diagonal (3). Stops at the first row that fails: its status,
    taken the rows done, the filter as after them, the states beyond them 0."""
    states = zeros(ODOMETRY_ROW * ODOMETRY_RUN)
    if count < 0 or count > ODOMETRY_RUN:
        return ERR_ARGUMENT, 0, states
    status = checked_noise(noise)
    if status != OK:
        return status, 0, states
    previous = start
    for k in range(count):
        delta = deltas[3 * k : 3 * k + 3]
        duration = times[k] - previous
        status = checked_duration(duration)
        if status != OK:
            return status, k, states
        if not all_finite(delta):
            return ERR_NONFINITE, k, states
        twist = displacement_twist(delta)
        sigma = odometry_noise(twist, duration, noise)
        status = predict(ekf, delta, sigma)
        if status != OK:
            return status, k, states
        at = ODOMETRY_ROW * k
        states[at] = times[k]
        for i in range(3):
            states[at + 1 + i] = ekf.pose[i]
        for i in range(9):
            states[at + 4 + i] = ekf.covariance[i]
        states[at + 13] = sigma[0]
        states[at + 14] = sigma[4]
        states[at + 15] = sigma[8]
        previous = times[k]
    return OK, count, states


@export
def set_calibration(ekf: PoseEkf, count: Int, values: Real[3], covariance: Real[9]) -> Int:
    """Append `count` calibration states (0 .. MAX_CALIBRATION; 0 removes them) with the
    prior c = values, Pc = covariance (a covariance; entries beyond the count ignored),
    independent of the pose (C = 0)."""
    status, kept, prior = checked_prior(count, values, covariance)
    if status != OK:
        return status
    ekf.calibration_count = count
    ekf.calibration = kept
    ekf.calibration_covariance = prior
    independent = zeros(9)
    ekf.cross = independent
    return OK


def fuse(ekf: PoseEkf, landmark: Int, bearing: Real, noise: Real) -> Returns(status=Int, accepted=Int):
    """The bearing z (sensor frame) of landmark `landmark` with variance `noise`."""
    if landmark < 0 or landmark >= ekf.count:
        return ERR_INDEX, 0
    if not isfinite(bearing):
        return ERR_NONFINITE, 0
    if not fabs(bearing) <= MAX_ANGLE:
        return ERR_ARGUMENT, 0
    point = ekf.landmarks[2 * landmark : 2 * landmark + 2]
    status, accepted, nis, pose, covariance, row, innovation, variance = pose_bearing_update(
        ekf.pose, ekf.covariance, point, ekf.mount, ekf.mounted, bearing, noise, ekf.gate_threshold
    )
    if status != OK:
        return status, 0
    if accepted and ekf.calibration_count > 0:
        status, moved, cross, reduced = calibration_after_update(
            ekf.covariance, ekf.cross, ekf.calibration_covariance, ekf.calibration, row, innovation, noise, covariance
        )
        if status != OK:
            return status, 0
        ekf.calibration = moved
        ekf.cross = cross
        ekf.calibration_covariance = reduced
    ekf.last_nis = nis
    ekf.last_variance = variance
    if accepted:
        ekf.pose = pose
        ekf.covariance = covariance
    return OK, accepted


@export
def update(ekf: PoseEkf, landmark: Int, bearing: Real) -> Returns(status=Int, accepted=Int):
    """The bearing (sensor frame, may be unwrapped) of landmark `landmark` (0-based) with
    the filter's bearing variance. Gated out: accepted 0, state unchanged, last_nis set."""
    return fuse(ekf, landmark, bearing, ekf.bearing_variance)


@export
def update_sigma(ekf: PoseEkf, landmark: Int, bearing: Real, sigma: Real) -> Returns(status=Int, accepted=Int):
    """The same with this detection's own standard deviation sigma (rad)."""
    if not isfinite(sigma):
        return ERR_NONFINITE, 0
    variance = variance_of(sigma)
    if variance == 0.0:
        return ERR_ARGUMENT, 0
    return fuse(ekf, landmark, bearing, variance)


@export
def update_variance(ekf: PoseEkf, landmark: Int, bearing: Real, variance: Real) -> Returns(status=Int, accepted=Int):
    """The same with this detection's own variance sigma^2 (rad^2, a positive normal real)."""
    if not isfinite(variance):
        return ERR_NONFINITE, 0
    if not valid_variance(variance):
        return ERR_ARGUMENT, 0
    return fuse(ekf, landmark, bearing, variance)


@export
def state(
    ekf: Ref[PoseEkf],
) -> Returns(status=Int, pose=Real[3], pose_covariance=Real[9], last_nis=Real):
    """The robot pose, its covariance and the last NIS (copies)."""
    return OK, ekf.pose, ekf.covariance, ekf.last_nis


@export
def calibration_state(
    ekf: Ref[PoseEkf],
) -> Returns(status=Int, count=Int, calibration=Real[3], calibration_covariance=Real[9], cross=Real[9]):
    """The calibration states: their count, c, Pc and C = cov(pose, c) (copies)."""
    return OK, ekf.calibration_count, ekf.calibration, ekf.calibration_covariance, ekf.cross


@export
def last_innovation(ekf: Ref[PoseEkf]) -> Returns(status=Int, nis=Real, variance=Real):
    """nu^2 / S and S of the last update that was not refused (NaN before one)."""
    return OK, ekf.last_nis, ekf.last_variance
