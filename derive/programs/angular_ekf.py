"""The angular-state EKF (Font-Llagunes & Batlle 2009, Section 4) over 3 <= n <= MAX_LANDMARKS
mapped landmarks, with the laser's mount on the robot.

    basis      the state is the bearings of three of the landmarks (the basis, indices
               i < j < k): at init the triplet whose circle is the most standard deviations
               (first order) from the start, the first in lexicographic order among equals
    frame      everything inside is in the sensor frame: the start s = p ⊕ m with Js C Jsᵀ,
               the odometry Δ' = m⁻¹ ⊕ Δ ⊕ m with A Σ Aᵀ, the output p = s ⊕ m⁻¹ with Jr C Jrᵀ
    predict    θ' = f(θ, Δ'), P' = F P Fᵀ + G Σ' Gᵀ (angular_state_predict)
    update     a basis landmark k: z = θ_k, h = e_k (basis_bearing_update_k); any other
               landmark j: its bearing from the triangulated sensor pose, h = h_j J
               (bearing_update); the χ² gate, the Joseph form
    switch     after a committed angular step nearer than margin_leave standard deviations
               to the basis circle, when another triplet is the best: the basis becomes it
               (θ = bearings of the pose, P = H (J P Jᵀ) Hᵀ)
    pose mode  where a step would end less than margin_enter standard deviations from the
               basis circle, or with bearings that do not triangulate, it is taken on the
               sensor pose instead (pose ⊕ Δ', the nonlinear bearing: pose_steps.py); the
               filter goes back to the best triplet once more than margin_leave from it
    calibration  up to MAX_CALIBRATION states c appended (set_calibration, calibration.py):
               their cross-covariance is kept with the state (C = cov(θ, c)) and with the
               sensor pose (J C), and follows every change of variables (A C)

Every step keeps the sensor pose, its covariance and (angular mode) the triangulation
Jacobian of the state, so that a pose read or a derived update does not triangulate again.
Every function returns OK or an error status and leaves the filter unchanged on an error.
"""

from .calibration import (
    calibrated_pose_predict,
    calibrated_step,
    calibration_after_update,
    checked_prior,
    checked_step_terms,
)
from .checks import checked_covariance, checked_step, gated, still_psd, valid_variance, variance_of
from .kernels import (
    angular_state_predict,
    basis_bearing_update_0,
    basis_bearing_update_1,
    basis_bearing_update_2,
    bearing_to_landmark,
    bearing_update,
    circle_clearance,
    circle_form,
    propagated_covariance,
    robot_pose,
    sensor_displacement,
    sensor_pose,
    transformed_covariance,
    transformed_cross,
    triangulate_with_jacobian,
    triplet_circle_ratio,
)
from .language import (
    BEARING_MODE,
    CIRCLE_MARGIN_ENTER,
    CIRCLE_MARGIN_LEAVE,
    COINCIDENT,
    ERR_ARGUMENT,
    ERR_COINCIDENT,
    ERR_INDEFINITE,
    ERR_INDEX,
    ERR_NONFINITE,
    ERR_ON_LANDMARK,
    ERR_OVERFLOW,
    ERR_SINGULAR,
    INFINITY,
    MAX_ANGLE,
    MAX_LANDMARKS,
    NAN,
    OK,
    POSE_MODE,
    Int,
    Optional,
    Real,
    Ref,
    Returns,
    all_finite,
    clear,
    export,
    fabs,
    fmax,
    isfinite,
    izeros,
    nans,
    struct,
    wrap_angle,
    zeros,
)
from .pose_steps import pose_bearing_update, pose_predict

PREFIX = "anglestate_angular_ekf"


@struct("anglestate_angular_ekf")
class AngularEkf:
    """The angular-state EKF. Caller-owned and opaque: fill it with init, read it with state and pose."""

    count: Int  # number of landmarks, 3 .. MAX_LANDMARKS
    landmarks: Real[2 * MAX_LANDMARKS]  # x1 y1 x2 y2 ... (m)
    basis: Int[3]  # indices i < j < k of the basis landmarks
    basis_landmarks: Real[6]  # their coordinates, as the kernels take them
    bearings: Real[3]  # the state theta (rad, sensor frame), wrapped; in pose mode those of the pose
    covariance: Real[9]  # P, row-major; in pose mode H C H^T
    bearing_variance: Real  # R = bearing_sigma^2 (rad^2)
    gate_threshold: Real  # the chi^2 gate on nu^2 / S; <= 0: off
    epsilon: Real  # singular threshold, relative
    singular_threshold: Real  # epsilon l^2 of the basis (m^2)
    mode: Int  # BEARING_MODE or POSE_MODE
    sensor_pose: Real[3]  # the sensor pose: the state in pose mode, else the triangulation of theta
    sensor_covariance: Real[9]  # its covariance (J P J^T in angular mode)
    jacobian: Real[9]  # J = d pose / d theta of that triangulation (NaN in pose mode)
    circle: Real[5]  # x1, y1, alpha, beta, gamma of the basis circle
    margin_enter: Real  # pose mode below this many sigmas from the circle
    margin_leave: Real  # switch / back to the bearings beyond this many
    mount: Real[3]  # the sensor's pose in the robot frame
    mounted: Int  # 0 for the zero mount: no transforms at all
    switches: Int  # how many times the basis changed
    last_nis: Real  # nu^2 / S of the last update that was not refused (NaN before)
    last_variance: Real  # its S = h P h^T + R (rad^2; NaN before)
    calibration_count: Int  # calibration states appended to the state, 0 .. MAX_CALIBRATION
    calibration: Real[3]  # c (unused entries zero)
    calibration_covariance: Real[9]  # Pc, row-major 3 x 3
    cross: Real[9]  # C = cov(theta, c), row-major 3 x 3; in pose mode that of the bearings of the pose
    sensor_cross: Real[9]  # cov(sensor pose, c): J C in angular mode, the state's in pose mode


# ---- geometry ------------------------------------------------------------------------


def distinct(landmarks: Real[...], count: Int) -> Int:
    """No two landmarks closer than COINCIDENT x max(1 m, largest |coordinate|)."""
    size = 1.0
    for i in range(2 * count):
        size = fmax(size, fabs(landmarks[i]))
    gap = COINCIDENT * size
    gap = gap * gap
    found = 1
    for i in range(count):
        for j in range(i + 1, count):
            dx = landmarks[2 * i] - landmarks[2 * j]
            dy = landmarks[2 * i + 1] - landmarks[2 * j + 1]
            if not dx * dx + dy * dy > gap:
                found = 0
    return found


def make_basis(landmarks: Real[...], indices: Int[3], epsilon: Real) -> Returns(
    points=Real[6], threshold=Real, circle=Real[5]
):
    """A triplet's coordinates, its singular threshold epsilon l^2 (l^2 the largest squared
    distance between two of them) and its circle form."""
    points = zeros(6)
    for m in range(3):
        points[2 * m] = landmarks[2 * indices[m]]
        points[2 * m + 1] = landmarks[2 * indices[m] + 1]
    largest = 0.0
    for i in range(3):
        for j in range(i + 1, 3):
            dx = points[2 * i] - points[2 * j]
            dy = points[2 * i + 1] - points[2 * j + 1]
            largest = fmax(largest, dx * dx + dy * dy)
    circle = circle_form(points)
    return points, largest * epsilon, circle


def best_basis(landmarks: Real[...], count: Int, pose: Real[3], covariance: Real[9]) -> Int[3]:
    """The triplet i < j < k whose circle is the most standard deviations (first order,
    g^2 / grad g^T C grad g, NaN counted as -inf) from the pose, the first in lexicographic
    order among equals; (0, 1, 2) for three landmarks. Equal means within 1e-9 relative:
    concyclic landmarks (a symmetric layout) give one circle, whose ratios then differ by
    rounding alone, and rounding must not choose the basis."""
    best = izeros(3)
    best[1] = 1
    best[2] = 2
    if count == 3:
        return best
    best_ratio = 0.0
    first = 1
    triplet = zeros(6)
    for i in range(count - 2):
        triplet[0] = landmarks[2 * i]
        triplet[1] = landmarks[2 * i + 1]
        for j in range(i + 1, count - 1):
            triplet[2] = landmarks[2 * j]
            triplet[3] = landmarks[2 * j + 1]
            for k in range(j + 1, count):
                triplet[4] = landmarks[2 * k]
                triplet[5] = landmarks[2 * k + 1]
                ratio = triplet_circle_ratio(triplet, pose, covariance)
                if ratio != ratio:
                    ratio = -INFINITY
                margin = 1e-9 * fabs(best_ratio)
                if best_ratio == -INFINITY:
                    margin = 0.0  # -inf + inf would be NaN
                if first or ratio > best_ratio + margin:
                    first = 0
                    best_ratio = ratio
                    best[0] = i
                    best[1] = j
                    best[2] = k
    return best


def same_basis(a: Int[3], b: Int[3]) -> Int:
    return a[0] == b[0] and a[1] == b[1] and a[2] == b[2]


def triangulated(bearings: Real[3], covariance: Real[9], points: Real[6], threshold: Real) -> Returns(
    found=Int, pose=Real[3], pose_covariance=Real[9], jacobian=Real[9]
):
    """The sensor pose, J P J^T and J of basis bearings; found 0 when they are singular
    (|D| <= epsilon l^2, NaN included) or a result is not finite."""
    pose, jacobian, reliability = triangulate_with_jacobian(bearings, points)
    pose_covariance = transformed_covariance(jacobian, covariance)
    if not (reliability * threshold < 1.0 and all_finite(jacobian) and all_finite(pose)):
        return 0, pose, pose_covariance, jacobian
    return all_finite(pose_covariance), pose, pose_covariance, jacobian


def clear_of_circle(
    circle: Real[5], pose: Real[3], covariance: Real[9], margin: Real, jacobian: Real[9], variance: Real
) -> Int:
    """More than `margin` standard deviations (first order) from the circle: g^2 > margin^2
    grad g^T C grad g, C the smaller (in that direction) of the pose covariance and one
    triangulation's sensor noise sigma^2 J J^T: a test of the geometry, not of a large
    covariance alone."""
    value_squared, spread, sensor_spread = circle_clearance(circle, pose, covariance, jacobian, variance)
    if sensor_spread < spread:
        spread = sensor_spread
    return value_squared > margin * margin * spread


def bearings_of(pose: Real[3], covariance: Real[9], points: Real[6]) -> Returns(
    status=Int, bearings=Real[3], transformed=Real[9], h=Real[9]
):
    """The bearings of a sensor pose to three landmarks, H C H^T and H: ERR_ON_LANDMARK when
    a bearing or its row is not finite, ERR_OVERFLOW when H C H^T is not."""
    bearings = zeros(3)
    h = zeros(9)
    for m in range(3):
        bearing, row = bearing_to_landmark(pose, points[2 * m : 2 * m + 2])
        bearings[m] = bearing
        h[3 * m] = row[0]
        h[3 * m + 1] = row[1]
        h[3 * m + 2] = row[2]
    transformed = transformed_covariance(h, covariance)
    if not (all_finite(bearings) and all_finite(h)):
        return ERR_ON_LANDMARK, bearings, transformed, h
    if not all_finite(transformed):
        return ERR_OVERFLOW, bearings, transformed, h
    return OK, bearings, transformed, h


# ---- committing a step ------------------------------------------------------------------


def set_basis(ekf: AngularEkf, indices: Int[3], points: Real[6], threshold: Real, circle: Real[5]) -> None:
    ekf.basis = indices
    ekf.basis_landmarks = points
    ekf.singular_threshold = threshold
    ekf.circle = circle


def keep_state(
    ekf: AngularEkf,
    bearings: Real[3],
    covariance: Real[9],
    pose: Real[3],
    pose_covariance: Real[9],
    jacobian: Real[9],
) -> None:
    """An angular state and its triangulation."""
    ekf.bearings = bearings
    ekf.covariance = covariance
    ekf.sensor_pose = pose
    ekf.sensor_covariance = pose_covariance
    ekf.jacobian = jacobian


def angular_ok(ekf: Ref[AngularEkf], bearings: Real[3], covariance: Real[9]) -> Returns(
    ok=Int, pose=Real[3], pose_covariance=Real[9], jacobian=Real[9]
):
    """An angular result that may be kept: triangulable with the basis and clear of its
    circle by margin_enter; its triangulation."""
    found, pose, pose_covariance, jacobian = triangulated(
        bearings, covariance, ekf.basis_landmarks, ekf.singular_threshold
    )
    if not found:
        return 0, pose, pose_covariance, jacobian
    away = clear_of_circle(ekf.circle, pose, pose_covariance, ekf.margin_enter, jacobian, ekf.bearing_variance)
    return away, pose, pose_covariance, jacobian


def keep_cross(ekf: AngularEkf, cross: Real[9], jacobian: Real[9]) -> None:
    """An angular state's cross-covariance C and the sensor pose's, J C."""
    ekf.cross = cross
    sensor = transformed_cross(jacobian, cross)
    ekf.sensor_cross = sensor


def commit_bearings(
    ekf: AngularEkf,
    bearings: Real[3],
    covariance: Real[9],
    pose: Real[3],
    pose_covariance: Real[9],
    jacobian: Real[9],
    cross: Real[9],
) -> None:
    """Commit an angular result, then switch the basis when nearer than margin_leave to its
    circle and another triplet is the best (kept only when its bearings triangulate and
    their covariance H C H^T is positive semidefinite beyond rounding: a triplet of far,
    nearly aligned landmarks makes H ill-conditioned, and its rounding can leave H C H^T
    indefinite, which the next step would refuse)."""
    keep_state(ekf, bearings, covariance, pose, pose_covariance, jacobian)
    if ekf.calibration_count > 0:
        keep_cross(ekf, cross, jacobian)
    if ekf.count == 3:
        return
    if clear_of_circle(ekf.circle, pose, pose_covariance, ekf.margin_leave, jacobian, ekf.bearing_variance):
        return
    best = best_basis(ekf.landmarks, ekf.count, pose, pose_covariance)
    if same_basis(best, ekf.basis):
        return
    points, threshold, circle = make_basis(ekf.landmarks, best, ekf.epsilon)
    status, switched, transformed, h = bearings_of(pose, pose_covariance, points)
    if status != OK or not still_psd(transformed):
        return  # keep the basis (its H C H^T would not be a covariance); the next step goes to pose mode if it must
    found, switched_pose, switched_covariance, switched_jacobian = triangulated(
        switched, transformed, points, threshold
    )
    if not found:
        return
    set_basis(ekf, best, points, threshold, circle)
    keep_state(ekf, switched, transformed, switched_pose, switched_covariance, switched_jacobian)
    if ekf.calibration_count > 0:
        switched_cross = transformed_cross(h, ekf.sensor_cross)
        keep_cross(ekf, switched_cross, switched_jacobian)
    ekf.switches += 1


def commit_pose(ekf: AngularEkf, pose: Real[3], covariance: Real[9], sensor_cross: Real[9]) -> Int:
    """Commit a pose-mode result (sensor pose, covariance, cross-covariance) in the best
    basis (its bearings, H C H^T and H C_s beside it), back in angular mode when clear of
    that basis' circle by margin_leave. ERR_OVERFLOW / ERR_INDEFINITE (nothing stored) when
    H C H^T is not finite / positive semidefinite."""
    best = best_basis(ekf.landmarks, ekf.count, pose, covariance)
    points, threshold, circle = make_basis(ekf.landmarks, best, ekf.epsilon)
    status, bearings, transformed, h = bearings_of(pose, covariance, points)
    if status != OK or not (all_finite(pose) and all_finite(covariance)):
        return ERR_OVERFLOW
    if not still_psd(transformed):
        return ERR_INDEFINITE
    mode = POSE_MODE
    found, back_pose, back_covariance, back_jacobian = triangulated(bearings, transformed, points, threshold)
    leave = ekf.margin_leave
    if (
        found
        and clear_of_circle(circle, pose, covariance, leave, back_jacobian, ekf.bearing_variance)
        and clear_of_circle(circle, back_pose, back_covariance, leave, back_jacobian, ekf.bearing_variance)
    ):
        mode = BEARING_MODE
    if not same_basis(best, ekf.basis):
        ekf.switches += 1
    set_basis(ekf, best, points, threshold, circle)
    ekf.mode = mode
    if mode == BEARING_MODE:
        keep_state(ekf, bearings, transformed, back_pose, back_covariance, back_jacobian)
    else:
        unknown = nans(9)  # no triangulation in pose mode
        keep_state(ekf, bearings, transformed, pose, covariance, unknown)
    if ekf.calibration_count > 0:
        cross = transformed_cross(h, sensor_cross)
        if mode == BEARING_MODE:
            keep_cross(ekf, cross, back_jacobian)
        else:
            ekf.cross = cross
            ekf.sensor_cross = sensor_cross
    return OK


# ---- the entry points -------------------------------------------------------------------


@export
def init_with_margins(
    ekf: AngularEkf,
    count: Int,
    landmarks: Real[...],
    pose: Real[3],
    pose_covariance: Real[9],
    bearing_sigma: Real,
    gate_threshold: Real,
    epsilon: Real,
    mount: Optional[Real[3]],
    margin_enter: Real,
    margin_leave: Real,
) -> Int:
    """Start from a robot pose estimate: s = pose (+) mount with covariance Js C Js^T, the
    basis the triplet farthest (in standard deviations) from its circle, theta = the
    bearings of s, P = H C H^T; in pose mode when less than margin_enter from the circle.
    count landmarks x1 y1 ... (finite, distinct), bearing_sigma > 0 with a normal square,
    a finite gate threshold (<= 0: no gate), epsilon > 0, the mount (NULL: zero), the
    margins finite with 0 <= enter <= leave. A start whose bearings do not triangulate is
    refused (ERR_SINGULAR; ERR_ON_LANDMARK on a landmark; ERR_COINCIDENT for a map with two
    landmarks in one place). On error ekf is untouched."""
    if count < 3 or count > MAX_LANDMARKS:
        return ERR_ARGUMENT
    m = zeros(3)
    if mount is not None:
        m[0] = mount[0]
        m[1] = mount[1]
        m[2] = mount[2]
    if not (all_finite(landmarks, 2 * count) and all_finite(pose) and all_finite(m)):
        return ERR_NONFINITE
    if not (isfinite(bearing_sigma) and isfinite(gate_threshold) and isfinite(margin_enter)):
        return ERR_NONFINITE
    if not (isfinite(epsilon) and isfinite(margin_leave)):
        return ERR_NONFINITE
    if not (epsilon > 0.0 and fabs(pose[2]) <= MAX_ANGLE and fabs(m[2]) <= MAX_ANGLE):
        return ERR_ARGUMENT
    if not (0.0 <= margin_enter and margin_enter <= margin_leave):
        return ERR_ARGUMENT
    variance = variance_of(bearing_sigma)
    if variance == 0.0:
        return ERR_ARGUMENT
    status, covariance = checked_covariance(pose_covariance)
    if status != OK:
        return status
    if not distinct(landmarks, count):
        return ERR_COINCIDENT
    start = zeros(3)
    start[0] = pose[0]
    start[1] = pose[1]
    start[2] = wrap_angle(pose[2])
    mounted = m[0] != 0.0 or m[1] != 0.0 or m[2] != 0.0
    if mounted:
        sensor, js = sensor_pose(start, m)
        sensor_covariance = transformed_covariance(js, covariance)
        if not (all_finite(sensor) and all_finite(sensor_covariance)):
            return ERR_OVERFLOW  # the start through the mount overflows
    else:
        sensor = start
        sensor_covariance = covariance
    best = best_basis(landmarks, count, sensor, sensor_covariance)
    points, threshold, circle = make_basis(landmarks, best, epsilon)
    status, bearings, transformed, h = bearings_of(sensor, sensor_covariance, points)
    if status != OK:
        return status
    found, triangulated_pose, triangulated_covariance, jacobian = triangulated(bearings, transformed, points, threshold)
    if not found:
        return ERR_SINGULAR
    clear(ekf)
    ekf.count = count
    for i in range(2 * count):
        ekf.landmarks[i] = landmarks[i]
    ekf.bearing_variance = variance
    ekf.gate_threshold = gate_threshold
    ekf.epsilon = epsilon
    ekf.margin_enter = margin_enter
    ekf.margin_leave = margin_leave
    ekf.mount = m
    ekf.mounted = mounted
    ekf.last_nis = NAN
    ekf.last_variance = NAN
    set_basis(ekf, best, points, threshold, circle)
    ekf.mode = BEARING_MODE
    keep_state(ekf, bearings, transformed, triangulated_pose, triangulated_covariance, jacobian)
    if not clear_of_circle(circle, triangulated_pose, triangulated_covariance, margin_enter, jacobian, variance):
        ekf.mode = POSE_MODE  # near the circle: start in pose mode
        unknown = nans(9)
        keep_state(ekf, bearings, transformed, sensor, sensor_covariance, unknown)
    return OK


@export
def init(
    ekf: AngularEkf,
    count: Int,
    landmarks: Real[...],
    pose: Real[3],
    pose_covariance: Real[9],
    bearing_sigma: Real,
    gate_threshold: Real,
    epsilon: Real,
    mount: Optional[Real[3]],
) -> Int:
    """init_with_margins with CIRCLE_MARGIN_ENTER and CIRCLE_MARGIN_LEAVE (4 and 8)."""
    return init_with_margins(
        ekf,
        count,
        landmarks,
        pose,
        pose_covariance,
        bearing_sigma,
        gate_threshold,
        epsilon,
        mount,
        CIRCLE_MARGIN_ENTER,
        CIRCLE_MARGIN_LEAVE,
    )


@export
def set_circle_margin(ekf: AngularEkf, enter: Real, leave: Real) -> Int:
    """The pose-mode and switch margins (standard deviations; finite, 0 <= enter <= leave)."""
    if not (isfinite(enter) and isfinite(leave)):
        return ERR_NONFINITE
    if not (0.0 <= enter and enter <= leave):
        return ERR_ARGUMENT
    ekf.margin_enter = enter
    ekf.margin_leave = leave
    return OK


def step(ekf: AngularEkf, delta: Real[3], sigma: Real[9], jacobian: Real[9], noise: Real[9]) -> Int:
    """The prediction on checked arguments (the calibration blocks when the filter has
    states: D and Q_c through the mount as A D and Q_c)."""
    if ekf.mounted:
        moved, a = sensor_displacement(delta, ekf.mount)
        moved_sigma = transformed_covariance(a, sigma)
        moved_jacobian = transformed_cross(a, jacobian)
    else:
        moved = delta
        moved_sigma = sigma
        moved_jacobian = jacobian
    calibrated = ekf.calibration_count > 0
    if ekf.mode == BEARING_MODE:
        bearings, f, g, reliability = angular_state_predict(ekf.bearings, ekf.basis_landmarks, moved)
        if reliability * ekf.singular_threshold < 1.0 and all_finite(f) and all_finite(bearings) and all_finite(g):
            if calibrated:
                status, covariance, cross, grown = calibrated_step(
                    f, g, ekf.covariance, moved_sigma, ekf.cross, ekf.calibration_covariance, moved_jacobian, noise
                )
                if status == ERR_INDEFINITE:
                    return ERR_INDEFINITE
                finite = status == OK
            else:
                covariance = propagated_covariance(f, ekf.covariance, g, moved_sigma)
                cross = ekf.cross
                grown = ekf.calibration_covariance
                finite = all_finite(covariance)
                if finite and not still_psd(covariance):
                    return ERR_INDEFINITE
            if finite:
                ok, pose, pose_covariance, triangulation = angular_ok(ekf, bearings, covariance)
                if ok:
                    commit_bearings(ekf, bearings, covariance, pose, pose_covariance, triangulation, cross)
                    ekf.calibration_covariance = grown
                    return OK
    # pose mode, or an angular step that would end near the circle: from the kept sensor pose
    if calibrated:
        status, pose, pose_covariance, sensor_cross, grown = calibrated_pose_predict(
            ekf.sensor_pose,
            ekf.sensor_covariance,
            ekf.sensor_cross,
            ekf.calibration_covariance,
            moved,
            moved_sigma,
            moved_jacobian,
            noise,
        )
        if status != OK:
            return status
        status = commit_pose(ekf, pose, pose_covariance, sensor_cross)
        if status == OK:
            ekf.calibration_covariance = grown
        return status
    status, pose, pose_covariance = pose_predict(ekf.sensor_pose, ekf.sensor_covariance, moved, moved_sigma)
    if status != OK:
        return status
    return commit_pose(ekf, pose, pose_covariance, ekf.sensor_cross)


@export
def predict(ekf: AngularEkf, delta: Real[3], delta_covariance: Real[9]) -> Int:
    """Odometry: delta' = mount^-1 (+) delta (+) mount, Sigma' = A Sigma A^T; theta' =
    f(theta, delta'), P' = F P F^T + G Sigma' G^T; in pose mode, or when the angular step
    would end near the circle or singular, s' = s (+) delta' from the kept sensor pose.
    delta the robot's body-frame displacement (finite, |dpsi| <= MAX_ANGLE), Sigma its
    covariance (symmetric positive semidefinite). With calibration states, the step as
    predict_calibrated with D = 0 and Q_c = 0."""
    status, sigma = checked_step(delta, delta_covariance)
    if status != OK:
        return status
    none = zeros(9)
    return step(ekf, delta, sigma, none, none)


@export
def predict_calibrated(
    ekf: AngularEkf,
    delta: Real[3],
    delta_covariance: Real[9],
    calibration_jacobian: Real[9],
    calibration_noise: Real[9],
) -> Int:
    """predict with the calibration states: delta = Delta(c) at the filter's c (the caller's
    model), D = d Delta / d c of the robot's displacement (row-major 3 x 3, columns beyond
    the count ignored), Q_c the states' random walk over the step (a covariance)."""
    status, sigma = checked_step(delta, delta_covariance)
    if status != OK:
        return status
    status, jacobian, noise = checked_step_terms(ekf.calibration_count, calibration_jacobian, calibration_noise)
    if status != OK:
        return status
    return step(ekf, delta, sigma, jacobian, noise)


@export
def set_calibration(ekf: AngularEkf, count: Int, values: Real[3], covariance: Real[9]) -> Int:
    """Append `count` calibration states (0 .. MAX_CALIBRATION; 0 removes them) with the
    prior c = values, Pc = covariance (a covariance; entries beyond the count ignored),
    independent of the state (C = 0)."""
    status, kept, prior = checked_prior(count, values, covariance)
    if status != OK:
        return status
    ekf.calibration_count = count
    ekf.calibration = kept
    ekf.calibration_covariance = prior
    independent = zeros(9)
    ekf.cross = independent
    ekf.sensor_cross = independent
    return OK


def basis_position(basis: Int[3], landmark: Int) -> Int:
    """Where a landmark is in the basis (0, 1, 2), or -1."""
    for k in range(3):
        if basis[k] == landmark:
            return k
    return -1


def angular_update(ekf: Ref[AngularEkf], landmark: Int, bearing: Real, noise: Real) -> Returns(
    status=Int, accepted=Int, nis=Real, bearings=Real[3], covariance=Real[9], h=Real[3], innovation=Real, variance=Real
):
    """The linear update of a basis bearing (h = e_k), or of another landmark's bearing from
    the kept sensor pose (h = h_j J): accepted 0 when gated out; the bearings wrapped; h and
    the innovation (for the calibration blocks)."""
    k = basis_position(ekf.basis, landmark)
    h = zeros(3)
    if k >= 0:
        h[k] = 1.0
        innovation = wrap_angle(bearing - ekf.bearings[k])
        if k == 0:
            variance, nis, moved, covariance = basis_bearing_update_0(ekf.bearings, ekf.covariance, innovation, noise)
        elif k == 1:
            variance, nis, moved, covariance = basis_bearing_update_1(ekf.bearings, ekf.covariance, innovation, noise)
        else:
            variance, nis, moved, covariance = basis_bearing_update_2(ekf.bearings, ekf.covariance, innovation, noise)
    else:
        point = ekf.landmarks[2 * landmark : 2 * landmark + 2]
        predicted, row = bearing_to_landmark(ekf.sensor_pose, point)
        if not (isfinite(predicted) and all_finite(row)):
            return ERR_ON_LANDMARK, 0, 0.0, ekf.bearings, ekf.covariance, h, 0.0, NAN
        for c in range(3):
            h[c] = row[0] * ekf.jacobian[c] + row[1] * ekf.jacobian[3 + c] + row[2] * ekf.jacobian[6 + c]
        innovation = wrap_angle(bearing - predicted)
        variance, nis, moved, covariance = bearing_update(ekf.bearings, ekf.covariance, h, innovation, noise)
    if not isfinite(variance):
        return ERR_OVERFLOW, 0, nis, ekf.bearings, ekf.covariance, h, innovation, variance
    if gated(nis, ekf.gate_threshold):
        return OK, 0, nis, ekf.bearings, ekf.covariance, h, innovation, variance
    bearings = zeros(3)
    for i in range(3):
        if not fabs(moved[i]) <= MAX_ANGLE:
            # the covariance has blown up
            return ERR_OVERFLOW, 0, nis, ekf.bearings, ekf.covariance, h, innovation, variance
        bearings[i] = wrap_angle(moved[i])
    if not (all_finite(bearings) and all_finite(covariance)):
        return ERR_OVERFLOW, 0, nis, ekf.bearings, ekf.covariance, h, innovation, variance
    if not still_psd(covariance):
        return ERR_INDEFINITE, 0, nis, ekf.bearings, ekf.covariance, h, innovation, variance
    return OK, 1, nis, bearings, covariance, h, innovation, variance


def fuse(ekf: AngularEkf, landmark: Int, bearing: Real, noise: Real) -> Returns(status=Int, accepted=Int):
    """A bearing z (sensor frame) of landmark `landmark` with variance `noise`: the angular
    update, kept when clear of the circle; else (or in pose mode) the pose-mode update from
    the kept sensor pose. The calibration states move with either."""
    if landmark < 0 or landmark >= ekf.count:
        return ERR_INDEX, 0
    if not isfinite(bearing):
        return ERR_NONFINITE, 0
    if not fabs(bearing) <= MAX_ANGLE:
        return ERR_ARGUMENT, 0
    calibrated = ekf.calibration_count > 0
    if ekf.mode == BEARING_MODE:
        status, accepted, nis, bearings, covariance, h, innovation, variance = angular_update(
            ekf, landmark, bearing, noise
        )
        if status != OK:
            return status, 0
        if not accepted:
            ekf.last_nis = nis
            ekf.last_variance = variance
            return OK, 0
        moved = ekf.calibration
        cross = ekf.cross
        reduced = ekf.calibration_covariance
        if calibrated:
            status, moved, cross, reduced = calibration_after_update(
                ekf.covariance, ekf.cross, ekf.calibration_covariance, ekf.calibration, h, innovation, noise, covariance
            )
            if status != OK:
                return status, 0
        ok, pose, pose_covariance, jacobian = angular_ok(ekf, bearings, covariance)
        if ok:
            commit_bearings(ekf, bearings, covariance, pose, pose_covariance, jacobian, cross)
            ekf.calibration = moved
            ekf.calibration_covariance = reduced
            ekf.last_nis = nis
            ekf.last_variance = variance
            return OK, 1
    point = ekf.landmarks[2 * landmark : 2 * landmark + 2]
    status, accepted, nis, pose, pose_covariance, row, innovation, variance = pose_bearing_update(
        ekf.sensor_pose, ekf.sensor_covariance, point, ekf.mount, 0, bearing, noise, ekf.gate_threshold
    )
    if status != OK:
        return status, 0
    if not accepted:
        ekf.last_nis = nis
        ekf.last_variance = variance
        return OK, 0
    moved = ekf.calibration
    sensor_cross = ekf.sensor_cross
    reduced = ekf.calibration_covariance
    if calibrated:
        status, moved, sensor_cross, reduced = calibration_after_update(
            ekf.sensor_covariance,
            ekf.sensor_cross,
            ekf.calibration_covariance,
            ekf.calibration,
            row,
            innovation,
            noise,
            pose_covariance,
        )
        if status != OK:
            return status, 0
    status = commit_pose(ekf, pose, pose_covariance, sensor_cross)
    if status != OK:
        return status, 0
    ekf.calibration = moved
    ekf.calibration_covariance = reduced
    ekf.last_nis = nis
    ekf.last_variance = variance
    return OK, 1


@export
def update(ekf: AngularEkf, landmark: Int, bearing: Real) -> Returns(status=Int, accepted=Int):
    """A bearing detection z (sensor frame, may be unwrapped) of landmark `landmark`
    (0-based, any of the count) with the filter's bearing variance. Gated out: accepted 0,
    the state unchanged, last_nis set, OK."""
    return fuse(ekf, landmark, bearing, ekf.bearing_variance)


@export
def update_sigma(ekf: AngularEkf, landmark: Int, bearing: Real, sigma: Real) -> Returns(status=Int, accepted=Int):
    """The same with this detection's own standard deviation sigma (rad)."""
    if not isfinite(sigma):
        return ERR_NONFINITE, 0
    variance = variance_of(sigma)
    if variance == 0.0:
        return ERR_ARGUMENT, 0
    return fuse(ekf, landmark, bearing, variance)


@export
def update_variance(ekf: AngularEkf, landmark: Int, bearing: Real, variance: Real) -> Returns(status=Int, accepted=Int):
    """The same with this detection's own variance sigma^2 (rad^2, a positive normal real)."""
    if not isfinite(variance):
        return ERR_NONFINITE, 0
    if not valid_variance(variance):
        return ERR_ARGUMENT, 0
    return fuse(ekf, landmark, bearing, variance)


@export
def pose(ekf: Ref[AngularEkf]) -> Returns(status=Int, pose=Real[3], pose_covariance=Real[9]):
    """The robot pose and its covariance: the kept sensor pose carried through the mount,
    p = s (+) mount^-1, Jr C Jr^T (a copy for the zero mount)."""
    if not ekf.mounted:
        return OK, ekf.sensor_pose, ekf.sensor_covariance
    robot, jacobian = robot_pose(ekf.sensor_pose, ekf.mount)
    covariance = transformed_covariance(jacobian, ekf.sensor_covariance)
    return OK, robot, covariance


@export
def state(
    ekf: Ref[AngularEkf],
) -> Returns(status=Int, mode=Int, basis=Int[3], bearings=Real[3], covariance=Real[9], switches=Int, last_nis=Real):
    """The mode, the basis, the state and its covariance, the switches, the last NIS (copies)."""
    return OK, ekf.mode, ekf.basis, ekf.bearings, ekf.covariance, ekf.switches, ekf.last_nis


@export
def calibration_state(
    ekf: Ref[AngularEkf],
) -> Returns(status=Int, count=Int, calibration=Real[3], calibration_covariance=Real[9], cross=Real[9]):
    """The calibration states: their count, c, Pc and C = cov(robot pose, c), the sensor
    pose's carried through the mount (copies)."""
    if not ekf.mounted:
        return OK, ekf.calibration_count, ekf.calibration, ekf.calibration_covariance, ekf.sensor_cross
    robot, jacobian = robot_pose(ekf.sensor_pose, ekf.mount)
    cross = transformed_cross(jacobian, ekf.sensor_cross)
    return OK, ekf.calibration_count, ekf.calibration, ekf.calibration_covariance, cross


@export
def last_innovation(ekf: Ref[AngularEkf]) -> Returns(status=Int, nis=Real, variance=Real):
    """nu^2 / S and S of the last update that was not refused (NaN before one)."""
    return OK, ekf.last_nis, ekf.last_variance
