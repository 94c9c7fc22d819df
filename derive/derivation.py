"""What anglestate generates: one small function per spec, and the list of modules.

Read top to bottom like PX4's EKF2 derivation.py: each ``compute_*`` builds the sympy
expressions of one generated function from the models in this package; ``MODULES`` lists
what ``anglestate generate`` writes under generated/.
"""

import sympy as sp

from . import angular_state, differential_drive, ekf_steps, in_place, omniwheel, pose_ekf, program, trigonometry
from . import mount as mounting
from . import triangulation as tri
from .codegen import (
    Argument,
    Checked,
    Derivative,
    Module,
    Spec,
    generate_files,
    intermediate_symbols,
    output,
    template_environment,
)
from .functions import Fabs, WrapAngle

BEARINGS = Argument("bearings", (3,), "bearings θ1, θ2, θ3 to landmarks 1..3 in the robot frame (rad)")
LANDMARKS = Argument("landmarks", (3, 2), "landmark positions x1, y1, x2, y2, x3, y3 (m)")
SIGMA = Argument("sigma", (3,), "standard deviations σ1, σ2, σ3 of the bearing noise (rad)")

POSE = Argument("pose", (3,), "pose x, y (m), heading ψ (rad)")
DELTA = Argument(
    "delta",
    (3,),
    "body-frame displacement Δx, Δy (m), Δψ (rad) over one odometry interval, in the robot frame at its start",
)
LANDMARK = Argument("landmark", (2,), "one landmark position x, y (m)")
MOUNT = Argument("mount", (3,), "the sensor's pose in the robot frame: mx, my (m), mψ (rad)")
SENSOR_POSE = Argument("sensor_pose", (3,), "the sensor's pose x, y (m), heading ψ (rad) in the world frame")
BEARING = Argument("bearing", (1,), "one landmark's bearing θ before the displacement (rad)")
DISTANCE = Argument("distance", (1,), "that landmark's distance d before the displacement (m)")
WHEEL_INCREMENTS = Argument("wheel_increments", (3,), "wheel-angle increments Δφ1..3 over the interval (rad)")
WHEEL_RATES = Argument("wheel_rates", (3,), "wheel rates φ̇1..3 (rad/s)")
TWIST = Argument("twist", (3,), "body twist u, v (m/s), ω (rad/s)")
GEOMETRY = Argument(
    "geometry",
    (3,),
    "wheel radius r (m), centre-to-wheel distance R (m), angle γ of wheel 1 (rad); wheel j at γ + 2π(j−1)/3",
)
ENCODER_NOISE = Argument("encoder_noise", (2,), "encoder variance model k (rad), floor (rad²): σφj² = k·|Δφj| + floor")

DRIVE_WHEEL_INCREMENTS = Argument(
    "drive_wheel_increments", (2,), "left and right wheel-angle increments ΔφL, ΔφR over the interval (rad)"
)
DRIVE_WHEEL_RATES = Argument("drive_wheel_rates", (2,), "left and right wheel rates φ̇L, φ̇R (rad/s)")
DRIVE_TWIST = Argument("drive_twist", (2,), "forward speed v (m/s) and yaw rate ω (rad/s)")
INTERVAL = Argument("interval", (1,), "duration dt of the interval (s)")
DRIVE_GEOMETRY = Argument("drive_geometry", (2,), "wheel radius r (m), track width b (m, between the wheels)")
WHEEL_NOISE = Argument("wheel_noise", (2,), "encoder variance model k (rad), floor (rad²): σφ² = k·|Δφ| + floor")
AXIS_NOISE = Argument(
    "axis_noise",
    (4,),
    "arc variance model ks (m), floor_s (m²), kθ (rad), floor_θ (rad²): σs² = ks·|s| + floor_s, σθ² = kθ·|θ| + floor_θ",
)

CHECKED_DEFAULT_EPSILON = Checked(
    points="landmarks", reliability="reliability", angles=("bearings",), default_epsilon=True, origin=1
)
"""The checked C entry points of the triangulation, anglestate_<name>(_eps); the kernels
measure the landmarks from L2 (origin 1)."""
CHECKED_WITH_SIGMA = Checked(
    points="landmarks", reliability="reliability", angles=("bearings",), nonnegative=("sigma",), origin=1
)
"""The same contract with a noise σ, which must be >= 0; only anglestate_<name>_eps."""

POSE_DOC = "pose x, y (m) and heading ψ (rad) wrapped to (−π, π]"
RELIABILITY_DOC = (
    "1/|D|, Pierlot's reliability (1/m²); on the circle through the landmarks (the "
    "true singularity) infinite, NaN, or finite but far above any threshold (|D| is "
    "then rounding, a few ulps of the layout's squared size), and +inf where the "
    "bearings admit no consistent pose (their differences reproduced only modulo π)"
)


POSITION = sp.Matrix(sp.symbols("position_x position_y", real=True))


def _position_stage(bearings, landmarks):
    """Intermediates (position_x, position_y) of the two-circle form and rotated_0..5 of
    the rotated landmark vectors (shared by the heading and the consistency terms), the
    wrapped pose and the reliability 1/|D|, +∞ where the bearings admit no consistent pose."""
    (x, y), reliability = tri.homogeneous_position_and_reliability(bearings, landmarks)
    rotated_matrix, rotated_definitions = intermediate_symbols(
        "rotated", sp.Matrix(tri.rotated_landmark_vectors(POSITION, bearings, landmarks))
    )
    rotated = [tuple(rotated_matrix.row(i)) for i in range(3)]
    pose = tri.wrapped_pose(POSITION, bearings, landmarks, rotated)
    reliability = tri.flagged_reliability(reliability, tri.bearing_consistency(rotated, landmarks))
    return ((POSITION[0], x), (POSITION[1], y)) + rotated_definitions, pose, reliability


def _jacobian_stage(landmarks):
    """Intermediates jacobian_0..8 = H⁻¹ at the position, and J as a matrix of them."""
    jacobian, definitions = intermediate_symbols("jacobian", tri.pose_jacobian(POSITION, landmarks))
    return definitions, jacobian


def compute_triangulate():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position, pose, reliability = _position_stage(b, lm)
    return Spec(
        "triangulate",
        "Pose from three bearings, two-circle homogeneous ToTal form (no pseudo-singularity).",
        (BEARINGS, LANDMARKS),
        (output("pose", (3,), POSE_DOC, pose), output("reliability", (), RELIABILITY_DOC, reliability)),
        position,
        in_place="bearings",
        checked=CHECKED_DEFAULT_EPSILON,
        casadi=True,
    )


def compute_triangulate_with_jacobian():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position, pose, reliability = _position_stage(b, lm)
    jacobian_definitions, jacobian = _jacobian_stage(lm)
    return Spec(
        "triangulate_with_jacobian",
        "Pose and J = ∂(x, y, ψ)/∂θ = H⁻¹ at the triangulated pose.",
        (BEARINGS, LANDMARKS),
        (
            output("pose", (3,), POSE_DOC, pose),
            output("jacobian", (3, 3), "row-major ∂pose/∂bearings", jacobian),
            output("reliability", (), RELIABILITY_DOC, reliability),
        ),
        position + jacobian_definitions,
        in_place="bearings",
        checked=CHECKED_DEFAULT_EPSILON,
        derivatives=(Derivative("jacobian", "pose", "bearings"),),
        casadi=True,
    )


def compute_pose_hessian_diagonal():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position, _, reliability = _position_stage(b, lm)
    jacobian_definitions, jacobian = _jacobian_stage(lm)
    hessian = tri.pose_hessian_diagonal(POSITION, lm, jacobian)
    return Spec(
        "pose_hessian_diagonal",
        "Second derivatives ∂²pose/∂θk² (row: pose component, column: k).",
        (BEARINGS, LANDMARKS),
        (
            output("hessian_diagonal", (3, 3), "row-major [a, k] = ∂²pose_a/∂θk²", hessian),
            output("reliability", (), RELIABILITY_DOC, reliability),
        ),
        position + jacobian_definitions,
        derivatives=(Derivative("hessian_diagonal", "pose", "bearings", "triangulate", True),),
        casadi=True,
    )


def compute_pose_covariance():
    b, lm, sigma = BEARINGS.symbols(), LANDMARKS.symbols(), SIGMA.symbols()
    position, _, reliability = _position_stage(b, lm)
    jacobian_definitions, jacobian = _jacobian_stage(lm)
    covariance = tri.first_order_covariance(jacobian, sigma)
    return Spec(
        "pose_covariance",
        "First-order pose covariance J diag(σ²) Jᵀ (paper, Section 3).",
        (BEARINGS, LANDMARKS, SIGMA),
        (
            output("covariance", (3, 3), "row-major pose covariance (m², m·rad, rad²)", covariance),
            output("reliability", (), RELIABILITY_DOC, reliability),
        ),
        position + jacobian_definitions,
        in_place="bearings",
        checked=CHECKED_WITH_SIGMA,
        casadi=True,
    )


def compute_pose_bias():
    b, lm, sigma = BEARINGS.symbols(), LANDMARKS.symbols(), SIGMA.symbols()
    position, _, reliability = _position_stage(b, lm)
    jacobian_definitions, jacobian = _jacobian_stage(lm)
    bias = tri.second_order_bias(tri.pose_hessian_diagonal(POSITION, lm, jacobian), sigma)
    return Spec(
        "pose_bias",
        "Second-order pose bias ½ Σk ∂²pose/∂θk² σk² (paper, Section 3).",
        (BEARINGS, LANDMARKS, SIGMA),
        (
            output("bias", (3,), "expected pose error E[pose_est − pose] (m, m, rad)", bias),
            output("reliability", (), RELIABILITY_DOC, reliability),
        ),
        position + jacobian_definitions,
        in_place="bearings",
        checked=CHECKED_WITH_SIGMA,
        casadi=True,
    )


def compute_triangulate_total():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position, det = tri.total_position_and_determinant(b, lm)
    return Spec(
        "triangulate_total",
        "Published ToTal (cot clamped to ±1e8), kept as a reference form.",
        (BEARINGS, LANDMARKS),
        (
            output("pose", (3,), POSE_DOC, tri.wrapped_pose(position, b, lm)),
            output("reliability", (), RELIABILITY_DOC, Fabs(1 / det)),
        ),
        casadi=True,
    )


def compute_triangulate_font_llagunes():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position = tri.font_llagunes_position(b, lm)
    return Spec(
        "triangulate_font_llagunes",
        "The paper's Eq. A.7 (singular where the robot is on the normal to L2L3 at L2).",
        (BEARINGS, LANDMARKS),
        (output("pose", (3,), POSE_DOC, tri.wrapped_pose(position, b, lm)),),
        casadi=True,
    )


def compute_angular_state_predict():
    b, lm, delta = BEARINGS.symbols(), LANDMARKS.symbols(), DELTA.symbols()
    position, _, reliability = _position_stage(b, lm)
    jacobian_definitions, jacobian = _jacobian_stage(lm)
    distances, distance_definitions = intermediate_symbols(
        "distance", sp.Matrix(angular_state.landmark_distances(POSITION, lm))
    )
    distance_jac = angular_state.distance_jacobian(POSITION, lm, distances, jacobian)
    predicted, state_jac, noise_jac = angular_state.process_model(b, distances, delta, distance_jac)
    wrapped = sp.Matrix([WrapAngle(t) for t in predicted])
    return Spec(
        "angular_state_predict",
        "Angular-state prediction θ' = f(θ, Δ) with F = ∂f/∂θ (through d(θ)) and G = ∂f/∂Δ.",
        (BEARINGS, LANDMARKS, DELTA),
        (
            output("bearings_next", (3,), "predicted bearings, wrapped to (−π, π]", wrapped),
            output("state_jacobian", (3, 3), "row-major F = ∂θ'/∂θ", state_jac),
            output("noise_jacobian", (3, 3), "row-major G = ∂θ'/∂Δ", noise_jac),
            output("reliability", (), RELIABILITY_DOC, reliability),
        ),
        position + jacobian_definitions + distance_definitions,
        derivatives=(
            Derivative("state_jacobian", "bearings_next", "bearings"),
            Derivative("noise_jacobian", "bearings_next", "delta"),
        ),
        casadi=True,
    )


def compute_bearing_prediction():
    bearing, distance, delta = BEARING.symbols()[0], DISTANCE.symbols()[0], DELTA.symbols()
    predicted, by_bearing, by_distance, by_delta = angular_state.landmark_process_model(bearing, distance, delta)
    return Spec(
        "bearing_prediction",
        "One landmark's prediction θ' = atan2(d·sinθ − Δy, d·cosθ − Δx) − Δψ, d an input, with its derivatives.",
        (BEARING, DISTANCE, DELTA),
        (
            output("bearing_next", (1,), "predicted bearing, wrapped to (−π, π]", WrapAngle(predicted)),
            output("bearing_jacobian", (1, 1), "∂θ'/∂θ at fixed d", sp.Matrix([by_bearing])),
            output("distance_jacobian", (1, 1), "∂θ'/∂d", sp.Matrix([by_distance])),
            output("noise_jacobian", (1, 3), "∂θ'/∂Δ", by_delta),
        ),
        derivatives=(
            Derivative("bearing_jacobian", "bearing_next", "bearing"),
            Derivative("distance_jacobian", "bearing_next", "distance"),
            Derivative("noise_jacobian", "bearing_next", "delta"),
        ),
        casadi=True,
    )


def compute_pose_compose():
    pose, delta = POSE.symbols(), DELTA.symbols()
    composed = pose_ekf.compose(pose, delta)
    state_jac, noise_jac = pose_ekf.compose_jacobians(pose, delta)
    wrapped = sp.Matrix([composed[0], composed[1], WrapAngle(composed[2])])
    return Spec(
        "pose_compose",
        "Pose-EKF motion pose ⊕ Δ and its Jacobians.",
        (POSE, DELTA),
        (
            output("pose_next", (3,), POSE_DOC, wrapped),
            output("state_jacobian", (3, 3), "row-major ∂(pose ⊕ Δ)/∂pose", state_jac),
            output("noise_jacobian", (3, 3), "row-major ∂(pose ⊕ Δ)/∂Δ", noise_jac),
        ),
        derivatives=(
            Derivative("state_jacobian", "pose_next", "pose"),
            Derivative("noise_jacobian", "pose_next", "delta"),
        ),
        casadi=True,
    )


def compute_bearing_to_landmark():
    pose, landmark = POSE.symbols(), LANDMARK.symbols()
    value, jac = pose_ekf.bearing_measurement(pose, landmark)
    return Spec(
        "bearing_to_landmark",
        "Bearing θ = atan2(yl − y, xl − x) − ψ and its Jacobian row.",
        (POSE, LANDMARK),
        (
            output("bearing", (), "bearing in the robot frame, wrapped to (−π, π]", WrapAngle(value)),
            output("jacobian", (1, 3), "∂θ/∂(x, y, ψ)", jac),
        ),
        derivatives=(Derivative("jacobian", "bearing", "pose"),),
        casadi=True,
    )


def compute_omniwheel_displacement():
    dphi, geometry, noise = WHEEL_INCREMENTS.symbols(), GEOMETRY.symbols(), ENCODER_NOISE.symbols()
    r, big_r, gamma = geometry
    twist, twist_definitions = intermediate_symbols("twist", omniwheel.body_increment(dphi, r, gamma, big_r))
    delta = omniwheel.displacement_from_twist(twist)
    jacobian = delta.jacobian(twist) * sp.Matrix([d for _, d in twist_definitions]).jacobian(sp.Matrix(dphi))
    jac_symbols, jac_definitions = intermediate_symbols("jacobian", jacobian)
    covariance = omniwheel.displacement_covariance(jac_symbols, omniwheel.encoder_variances(dphi, noise[0], noise[1]))
    return Spec(
        "omniwheel_displacement",
        "Body-frame displacement from wheel increments (constant twist), ∂Δ/∂Δφ and Σ_Δ.",
        (WHEEL_INCREMENTS, GEOMETRY, ENCODER_NOISE),
        (
            output("delta", (3,), "Δx, Δy (m), Δψ (rad) in the robot frame at the start", delta),
            output("jacobian", (3, 3), "row-major ∂Δ/∂Δφ", jac_symbols),
            output("covariance", (3, 3), "row-major Σ_Δ = G diag(k·|Δφ| + floor) Gᵀ", covariance),
        ),
        twist_definitions + jac_definitions,
        derivatives=(Derivative("jacobian", "delta", "wheel_increments"),),
        casadi=True,
    )


def compute_omniwheel_twist():
    rates, geometry = WHEEL_RATES.symbols(), GEOMETRY.symbols()
    r, big_r, gamma = geometry
    twist = omniwheel.body_increment(rates, r, gamma, big_r)
    return Spec(
        "omniwheel_twist",
        "Forward kinematics: (u, v, ω) = r·M⁻¹·φ̇.",
        (WHEEL_RATES, GEOMETRY),
        (output("twist", (3,), TWIST.doc, twist),),
        casadi=True,
    )


def compute_omniwheel_wheel_rates():
    twist, geometry = TWIST.symbols(), GEOMETRY.symbols()
    r, big_r, gamma = geometry
    rates = omniwheel.inverse_kinematics_matrix(gamma, big_r) * sp.Matrix(twist) / r
    return Spec(
        "omniwheel_wheel_rates",
        "Inverse kinematics: φ̇ = M·(u, v, ω)/r, rows of M [−sin αj, cos αj, R].",
        (TWIST, GEOMETRY),
        (output("wheel_rates", (3,), WHEEL_RATES.doc, rates),),
        casadi=True,
    )


def compute_differential_drive_displacement():
    dphi, geometry, noise = DRIVE_WHEEL_INCREMENTS.symbols(), DRIVE_GEOMETRY.symbols(), WHEEL_NOISE.symbols()
    r, b = geometry
    arc, arc_definitions = intermediate_symbols("arc", differential_drive.twist_from_wheel_rates(dphi, r, b))
    delta = differential_drive.arc_displacement(arc[0], arc[1])
    jacobian = delta.jacobian(arc) * sp.Matrix([d for _, d in arc_definitions]).jacobian(sp.Matrix(dphi))
    jac_symbols, jac_definitions = intermediate_symbols("jacobian", jacobian)
    covariance = differential_drive.displacement_covariance(
        jac_symbols, differential_drive.wheel_variances(dphi, noise[0], noise[1])
    )
    return Spec(
        "differential_drive_displacement",
        "Body-frame displacement of a differential drive from its wheel increments (exact arc), ∂Δ/∂Δφ and Σ_Δ.",
        (DRIVE_WHEEL_INCREMENTS, DRIVE_GEOMETRY, WHEEL_NOISE),
        (
            output("delta", (3,), "Δx, Δy (m), Δψ (rad) in the robot frame at the start", delta),
            output("jacobian", (3, 2), "row-major ∂Δ/∂(ΔφL, ΔφR)", jac_symbols),
            output("covariance", (3, 3), "row-major Σ_Δ = G diag(k·|Δφ| + floor) Gᵀ", covariance),
        ),
        arc_definitions + jac_definitions,
        derivatives=(Derivative("jacobian", "delta", "drive_wheel_increments"),),
        casadi=True,
    )


def compute_differential_drive_twist_displacement():
    twist, interval, noise = DRIVE_TWIST.symbols(), INTERVAL.symbols(), AXIS_NOISE.symbols()
    arc, arc_definitions = intermediate_symbols("arc", sp.Matrix([twist[0] * interval[0], twist[1] * interval[0]]))
    delta = differential_drive.arc_displacement(arc[0], arc[1])
    arc_jacobian, arc_jacobian_definitions = intermediate_symbols("arc_jacobian", delta.jacobian(arc))
    jacobian = arc_jacobian * interval[0]  # ∂Δ/∂(v, ω) = ∂Δ/∂(s, θ)·dt
    covariance = differential_drive.displacement_covariance(
        arc_jacobian, differential_drive.axis_variances(arc[0], arc[1], noise)
    )
    return Spec(
        "differential_drive_twist_displacement",
        "Body-frame displacement of a constant twist (v, ω) over dt (exact arc), ∂Δ/∂(v, ω) and Σ_Δ of the "
        "per-axis noise model.",
        (DRIVE_TWIST, INTERVAL, AXIS_NOISE),
        (
            output("delta", (3,), "Δx, Δy (m), Δψ (rad) in the robot frame at the start", delta),
            output("jacobian", (3, 2), "row-major ∂Δ/∂(v, ω)", jacobian),
            output(
                "covariance",
                (3, 3),
                "row-major Σ_Δ = G diag(σs², σθ²) Gᵀ, G = ∂Δ/∂(s, θ), s = v·dt, θ = ω·dt",
                covariance,
            ),
        ),
        arc_definitions + arc_jacobian_definitions,
        derivatives=(Derivative("jacobian", "delta", "drive_twist"),),
        casadi=True,
    )


def compute_differential_drive_twist():
    rates, geometry = DRIVE_WHEEL_RATES.symbols(), DRIVE_GEOMETRY.symbols()
    return Spec(
        "differential_drive_twist",
        "Forward kinematics: v = r·(φ̇R + φ̇L)/2, ω = r·(φ̇R − φ̇L)/b.",
        (DRIVE_WHEEL_RATES, DRIVE_GEOMETRY),
        (output("twist", (2,), DRIVE_TWIST.doc, differential_drive.twist_from_wheel_rates(rates, *geometry)),),
    )


def compute_differential_drive_wheel_rates():
    twist, geometry = DRIVE_TWIST.symbols(), DRIVE_GEOMETRY.symbols()
    return Spec(
        "differential_drive_wheel_rates",
        "Inverse kinematics: φ̇L = (v − ω·b/2)/r, φ̇R = (v + ω·b/2)/r.",
        (DRIVE_TWIST, DRIVE_GEOMETRY),
        (
            output(
                "wheel_rates", (2,), DRIVE_WHEEL_RATES.doc, differential_drive.wheel_rates_from_twist(twist, *geometry)
            ),
        ),
    )


def _wrapped_heading(pose):
    return sp.Matrix([pose[0], pose[1], WrapAngle(pose[2])])


def compute_sensor_pose():
    pose, mount = POSE.symbols(), MOUNT.symbols()
    sensor = mounting.sensor_pose(pose, mount)
    return Spec(
        "sensor_pose",
        "Sensor pose s = p ⊕ m and ∂s/∂p.",
        (POSE, MOUNT),
        (
            output(
                "sensor_pose",
                (3,),
                "sensor pose x, y (m) and heading ψ + mψ (rad) wrapped to (−π, π]",
                _wrapped_heading(sensor),
            ),
            output("jacobian", (3, 3), "row-major ∂s/∂p", sensor.jacobian(sp.Matrix(pose))),
        ),
        derivatives=(Derivative("jacobian", "sensor_pose", "pose"),),
        casadi=True,
    )


def compute_robot_pose():
    sensor, mount = SENSOR_POSE.symbols(), MOUNT.symbols()
    pose = mounting.robot_pose(sensor, mount)
    return Spec(
        "robot_pose",
        "Robot pose p = s ⊕ m⁻¹ = (s_xy − R(sψ − mψ)·m_xy, sψ − mψ) and ∂p/∂s.",
        (SENSOR_POSE, MOUNT),
        (
            output("pose", (3,), POSE_DOC, _wrapped_heading(pose)),
            output("jacobian", (3, 3), "row-major ∂p/∂s", pose.jacobian(sp.Matrix(sensor))),
        ),
        derivatives=(Derivative("jacobian", "pose", "sensor_pose"),),
        casadi=True,
    )


def compute_sensor_displacement():
    delta, mount = DELTA.symbols(), MOUNT.symbols()
    displacement = mounting.sensor_displacement(delta, mount)
    return Spec(
        "sensor_displacement",
        "Sensor displacement Δs = m⁻¹ ⊕ Δ ⊕ m = (R(−mψ)·(Δ_xy + (R(Δψ) − I)·m_xy), Δψ) and ∂Δs/∂Δ.",
        (DELTA, MOUNT),
        (
            output(
                "sensor_delta",
                (3,),
                "Δx, Δy (m), Δψ (rad) of the sensor in its frame at the start; Δψ is the robot's, unwrapped",
                displacement,
            ),
            output("jacobian", (3, 3), "row-major ∂Δs/∂Δ", displacement.jacobian(sp.Matrix(delta))),
        ),
        derivatives=(Derivative("jacobian", "sensor_delta", "delta"),),
        casadi=True,
    )


def compute_mounted_bearing():
    pose, landmark, mount = POSE.symbols(), LANDMARK.symbols(), MOUNT.symbols()
    value = mounting.mounted_bearing(pose, landmark, mount)
    return Spec(
        "mounted_bearing",
        "Bearing in the sensor frame θ = atan2(yl − sy, xl − sx) − (ψ + mψ), s = p ⊕ m, and ∂θ/∂p.",
        (POSE, LANDMARK, MOUNT),
        (
            output("bearing", (), "bearing in the sensor frame, wrapped to (−π, π]", WrapAngle(value)),
            output("jacobian", (1, 3), "∂θ/∂(x, y, ψ) of the robot pose", sp.Matrix([value]).jacobian(sp.Matrix(pose))),
        ),
        derivatives=(Derivative("jacobian", "bearing", "pose"),),
        casadi=True,
    )


COVARIANCE = Argument("covariance", (3, 3), "symmetric covariance P (row-major; its upper triangle is read)")
STATE_JACOBIAN = Argument("state_jacobian", (3, 3), "row-major F = ∂x'/∂x of the step")
NOISE_JACOBIAN = Argument("noise_jacobian", (3, 3), "row-major G = ∂x'/∂Δ of the step")
NOISE_COVARIANCE = Argument(
    "noise_covariance", (3, 3), "symmetric covariance Σ of Δ (row-major; its upper triangle is read)"
)
CHANGE_JACOBIAN = Argument("jacobian", (3, 3), "row-major Jacobian A of a change of variables")
STATE = Argument("state", (3,), "the filter's state x (pose, or bearings), before the update")
MEASUREMENT_ROW = Argument("row", (3,), "the measurement's Jacobian row h = ∂θ/∂x")
INNOVATION = Argument("innovation", (1,), "the innovation ν = wrap(z − h(x)) (rad)")
NOISE = Argument("noise", (1,), "the measurement variance R (rad²)")
CIRCLE = Argument("circle", (5,), "x₁, y₁, α, β, γ of the circle form g(p) = α uₓ + β u_y + γ |u|², u = p − L₁")
TRIANGULATION_JACOBIAN = Argument("jacobian", (3, 3), "row-major triangulation Jacobian J = ∂pose/∂θ")
VARIANCE = Argument("variance", (1,), "σ², the variance of one bearing (rad²)")

UPDATE_OUTPUTS_DOC = (
    ("innovation_variance", "S = h P hᵀ + R (rad²)"),
    ("nis", "ν²/S, the normalized innovation squared"),
    ("state_next", "x + K ν with K = P h / S (angles not wrapped)"),
    ("covariance_next", "row-major (I − K hᵀ) P (I − K hᵀ)ᵀ + R K Kᵀ, exactly symmetric"),
)


def _symmetric(argument):
    return ekf_steps.symmetric(argument.symbols())


def _matrix(argument):
    return sp.Matrix(3, 3, argument.symbols())


class _Stages:
    """``stage(prefix, matrix)`` for ekf_steps: the matrix's entries as intermediate symbols
    ``prefix_i``, their definitions collected for the Spec (a stage of zeros and ones, as
    with h = e_k, stays an expression: nothing to name)."""

    def __init__(self):
        self.definitions = ()

    def __call__(self, prefix, matrix):
        named = sp.Matrix(matrix)
        for k, entry in enumerate(matrix):
            if not entry.is_number:  # a 0 or a 1 stays a number: the products of e_k lose their terms
                named[k] = sp.Symbol(f"{prefix}_{k}", real=True)
                self.definitions += ((named[k], entry),)
        return named


def compute_propagated_covariance():
    f, g = _matrix(STATE_JACOBIAN), _matrix(NOISE_JACOBIAN)
    p, sigma = _symmetric(COVARIANCE), _symmetric(NOISE_COVARIANCE)
    stages = _Stages()
    covariance = ekf_steps.propagated_covariance(f, p, g, sigma, stages)
    return Spec(
        "propagated_covariance",
        "The prediction's covariance F P Fᵀ + G Σ Gᵀ, exactly symmetric.",
        (STATE_JACOBIAN, COVARIANCE, NOISE_JACOBIAN, NOISE_COVARIANCE),
        (output("covariance_next", (3, 3), "row-major F P Fᵀ + G Σ Gᵀ", covariance),),
        stages.definitions,
        backends=("c", "scalar", "py"),
    )


def compute_transformed_covariance():
    a, c = _matrix(CHANGE_JACOBIAN), _symmetric(COVARIANCE)
    stages = _Stages()
    covariance = ekf_steps.transformed_covariance(a, c, stages)
    return Spec(
        "transformed_covariance",
        "A covariance through a change of variables, A C Aᵀ, exactly symmetric.",
        (CHANGE_JACOBIAN, COVARIANCE),
        (output("covariance_next", (3, 3), "row-major A C Aᵀ", covariance),),
        stages.definitions,
        backends=("c", "scalar", "py"),
    )


def _update_outputs(values):
    variance, nis, state, covariance = values
    (v, nv), (n, nd), (s, sd), (c, cd) = UPDATE_OUTPUTS_DOC
    return (
        output(v, (), nv, variance),
        output(n, (), nd, nis),
        output(s, (3,), sd, state),
        output(c, (3, 3), cd, covariance),
    )


def compute_bearing_update():
    state, p, h = STATE.symbols(), _symmetric(COVARIANCE), MEASUREMENT_ROW.symbols()
    stages = _Stages()
    values = ekf_steps.bearing_update(state, p, h, INNOVATION.symbols()[0], NOISE.symbols()[0], stages)
    return Spec(
        "bearing_update",
        "A scalar bearing measurement with Jacobian row h: S, ν²/S, the moved state and the Joseph-form covariance.",
        (STATE, COVARIANCE, MEASUREMENT_ROW, INNOVATION, NOISE),
        _update_outputs(values),
        stages.definitions,
        backends=("c", "scalar", "py"),
    )


def compute_basis_bearing_update(k):
    state, p = STATE.symbols(), _symmetric(COVARIANCE)
    row = [1 if j == k else 0 for j in range(3)]
    stages = _Stages()
    values = ekf_steps.bearing_update(state, p, row, INNOVATION.symbols()[0], NOISE.symbols()[0], stages)
    return Spec(
        f"basis_bearing_update_{k}",
        f"bearing_update with h = e_{k}: the linear measurement z = θ_{k} of the angular state's basis bearing {k}.",
        (STATE, COVARIANCE, INNOVATION, NOISE),
        _update_outputs(values),
        stages.definitions,
        backends=("c", "scalar", "py"),
    )


MATRIX = Argument("matrix", (3, 3), "a 3×3 matrix, row-major (every entry read)")
SCALE = Argument("scale", (1,), "max |c_ij| of the covariance, > 0")
TOLERANCE = Argument("tolerance", (1,), "the relative tolerance of the test")


def compute_largest_entry():
    stages = _Stages()
    scale = ekf_steps.largest_entry(MATRIX.symbols(), stages)
    return Spec(
        "largest_entry",
        "max |m_ij| of a 3×3 (its scale).",
        (MATRIX,),
        (output("scale", (), "max |m_ij|", scale),),
        stages.definitions,
        backends=("c", "scalar", "py"),
    )


def compute_covariance_symmetry():
    stages = _Stages()
    scale, asymmetry, symmetrized = ekf_steps.symmetry(_matrix(MATRIX), stages)
    return Spec(
        "covariance_symmetry",
        "A covariance handed in: its scale max |m_ij|, its asymmetry max |m_ij − m_ji| and ½(m + mᵀ).",
        (MATRIX,),
        (
            output("scale", (), "max |m_ij|", scale),
            output("asymmetry", (), "max |m_ij − m_ji|", asymmetry),
            output("symmetrized", (3, 3), "row-major ½(m + mᵀ)", symmetrized),
        ),
        stages.definitions,
        backends=("c", "scalar", "py"),
    )


def compute_covariance_pivots():
    pivots = ekf_steps.ldl_pivots(_symmetric(COVARIANCE), SCALE.symbols()[0], TOLERANCE.symbols()[0])
    return Spec(
        "covariance_pivots",
        "The L D Lᵀ pivots of c / scale + tolerance·I: all positive when c is positive semidefinite to the tolerance.",
        (COVARIANCE, SCALE, TOLERANCE),
        (output("pivots", (3,), "d0, d1, d2", pivots),),
        backends=("c", "scalar", "py"),
    )


def compute_circle_form():
    return Spec(
        "circle_form",
        "The circle form (x₁, y₁, α, β, γ) of three landmarks: g(p) = 0 on the circle through them.",
        (LANDMARKS,),
        (output("circle", (5,), CIRCLE.doc, ekf_steps.circle_form(LANDMARKS.symbols())),),
        backends=("c", "scalar", "py"),
    )


def compute_circle_clearance():
    circle, pose = CIRCLE.symbols(), POSE.symbols()
    c, j = _symmetric(COVARIANCE), _matrix(TRIANGULATION_JACOBIAN)
    g2, spread, sensor = ekf_steps.circle_clearance(circle, pose, c, j, VARIANCE.symbols()[0])
    return Spec(
        "circle_clearance",
        "How far a pose is from a circle, to first order: g², ∇gᵀ C ∇g, and σ² ∇gᵀ J Jᵀ ∇g.",
        (CIRCLE, POSE, COVARIANCE, TRIANGULATION_JACOBIAN, VARIANCE),
        (
            output("value_squared", (), "g(p)², the squared circle form at the position", g2),
            output("spread", (), "∇gᵀ C ∇g, its variance from the pose covariance (position block)", spread),
            output("sensor_spread", (), "σ² ∇gᵀ (J Jᵀ) ∇g, its variance from one triangulation's noise", sensor),
        ),
        backends=("c", "scalar", "py"),
    )


def compute_triplet_circle_ratio():
    c = _symmetric(COVARIANCE)
    g, _, spread = ekf_steps.circle_terms(ekf_steps.circle_form(LANDMARKS.symbols()), POSE.symbols(), c)
    return Spec(
        "triplet_circle_ratio",
        "g²/(∇gᵀ C ∇g): how many standard deviations squared a pose is from three landmarks' circle.",
        (LANDMARKS, POSE, COVARIANCE),
        (output("ratio", (), "g²/(∇gᵀ C ∇g) (+inf for a zero spread, NaN for 0/0)", g * g / spread),),
        backends=("c", "scalar", "py"),
    )


def modules():
    """Every generated module, in the order they are written."""
    return (
        Module(
            "triangulation",
            "Three-landmark triangulation, its Jacobian, covariance and bias.",
            (
                compute_triangulate(),
                compute_triangulate_with_jacobian(),
                compute_pose_hessian_diagonal(),
                compute_pose_covariance(),
                compute_pose_bias(),
                compute_triangulate_total(),
                compute_triangulate_font_llagunes(),
            ),
            tangent_sin_cos=True,
        ),
        Module(
            "angular_state",
            "Angular-state EKF process model (paper, Section 4).",
            (compute_angular_state_predict(), compute_bearing_prediction()),
            exact_atan2=True,
        ),
        Module(
            "pose_ekf",
            "Pose-state EKF motion and bearing measurement models.",
            (compute_pose_compose(), compute_bearing_to_landmark()),
            exact_atan2=True,
        ),
        Module(
            "omniwheel",
            "Three-omniwheel kinematics and odometry (SPHERIK-3×3).",
            (compute_omniwheel_displacement(), compute_omniwheel_twist(), compute_omniwheel_wheel_rates()),
        ),
        Module(
            "differential_drive",
            "Differential-drive kinematics and odometry (two wheels on one axle).",
            (
                compute_differential_drive_displacement(),
                compute_differential_drive_twist_displacement(),
                compute_differential_drive_twist(),
                compute_differential_drive_wheel_rates(),
            ),
        ),
        Module(
            "mount",
            "The laser's mount on the robot: sensor and robot poses, sensor odometry, the mounted bearing.",
            (compute_sensor_pose(), compute_robot_pose(), compute_sensor_displacement(), compute_mounted_bearing()),
            exact_atan2=True,
        ),
        Module(
            "ekf_steps",
            "The filters' steps: covariance propagation and checks, the bearing update (Joseph form), the circle.",
            (
                compute_propagated_covariance(),
                compute_transformed_covariance(),
                compute_bearing_update(),
                *(compute_basis_bearing_update(k) for k in range(3)),
                compute_largest_entry(),
                compute_covariance_symmetry(),
                compute_covariance_pivots(),
                compute_circle_form(),
                compute_circle_clearance(),
                compute_triplet_circle_ratio(),
            ),
        ),
    )


STATIC_TEMPLATES = {
    "py/package_init.py.jinja": "__init__.py",
    "py/subpackage_init.py.jinja": "py/__init__.py",
    "py/helpers.py.jinja": "py/_helpers.py",
    "py/registry.py.jinja": "py/registry.py",
    "py/status.py.jinja": "py/status.py",
    "c/anglestate_common.h.jinja": "c/anglestate_common.h",
    "c/anglestate.h.jinja": "c/anglestate.h",
}


def constants():
    """The numbers the static templates' hand-written helpers print."""
    return {
        "trig": trigonometry.constants(),
        "wrap_angle": in_place.WRAP_ANGLE,
        "sin_cos_tangent": in_place.SIN_COS_TANGENT,
        "statuses": program.STATUSES,
    }


def render_programs(directory=program.PROGRAMS_DIR):
    """{path: text} of the filter programs alone, read from ``directory`` (a test prints a
    changed copy of derive/programs/ to show every backend follows it)."""
    return program.render(modules(), template_environment(constants()), directory)  # the same as generate's


def generate(**options):
    """{path relative to generated/: text} for everything anglestate generates, the filter
    programs included; ``options`` go to generate_files (``render``: derive/generate.py's
    cached, parallel rendering)."""
    every = modules()
    files = generate_files(every, STATIC_TEMPLATES, constants(), **options)
    files.update(program.render(every, template_environment(constants())))
    return dict(sorted(files.items()))
