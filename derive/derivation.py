"""What anglestate generates: one small function per spec, and the list of modules.

Read top to bottom like PX4's EKF2 derivation.py: each ``compute_*`` builds the sympy
expressions of one generated function from the models in this package, and declares how
`anglestate verify` checks it: its independent reference (derive/references/), the metric
and tolerance of each output against it, its domain (derive/domains.py) and the
finite-difference step and tolerance of each derivative. ``modules()`` lists what
``anglestate generate`` writes under generated/.

The tolerances come from error bounds at the domain's conditioning and sit one to two
orders of magnitude above the worst errors measured over many seeds (the comments give
both), so a correct model does not fail them; they are not probabilistic.
"""

import sympy as sp

from . import (
    angular_state,
    bearing_fit,
    calibration,
    differential_drive,
    domains,
    ekf_steps,
    in_place,
    metrics,
    omniwheel,
    pose_ekf,
    position_sigma,
    se2,
    translate,
    trigonometry,
)
from . import mount as mounting
from . import references as ref
from . import triangulation as tri
from .codegen import (
    Argument,
    Checked,
    Compared,
    Derivative,
    Module,
    Spec,
    generate_files,
    intermediate_symbols,
    output,
    template_environment,
)
from .functions import Fabs, Sinc, WrapAngle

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

TRIANGULATION_POSE = Compared("pose", "line-intersection pose", metrics.POSE, 1e-11)
"""m / rad (measured 4e-13 over 3 × 20 000 samples). The inputs are bearings rounded to
ε·|θ| ≲ 3e-15 rad (|θ| ≲ 5π with the added turns), amplified by |J| ≲ 1e2 at a 15 %
margin from the circle: ≈ 3e-13 on either side, whichever formula. A formula error of any
kind is orders larger (the clamped ToTal's 8e-7 m at a collinear robot is the smallest
real one we know); this tolerance is 20 × the measured rounding."""

TRIANGULATION_RELIABILITY = Compared("reliability", "1/|D| from circumcentres at that pose", metrics.RELIABILITY, 2e-12)
"""Measured 7e-14 over 6 × 20 000: |D| is a difference of products of size ℓ⁴ that
cancels towards the circle, and the reference's circumcentres divide by thin triangles
when the robot is nearly in line with two landmarks, where 1/|D| → 0 (plain relative
errors reach 1e-10 there, on both sides, against an mpmath reference)."""

POSE_DERIVATIVES = 5e-12
"""J, the Hessian diagonal, the covariance and the bias against AD of the line-intersection
pose, SCALED (measured 1e-13 … 5.5e-13 over 50 × 2000): one more factor of the conditioning on each
side than the pose; a 1e-5 relative error in one Hessian row (tests/test_autodiff.py) is
1e6 × above."""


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
        reference=ref.triangulation.triangulate,
        compared=(TRIANGULATION_POSE, TRIANGULATION_RELIABILITY),
        domain=domains.triangulation,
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
        # FD error O(h⁴·f⁽⁵⁾ + δf/h) (RELATIVE: absolute below 1), on bearings without added
        # turns (whose rounding ε·|θ|·|J| in δf would dominate at h = 5e-5): measured ≤ 2.9e-10
        # over 50 × 2000 (at h = 1e-4 truncation near the 15 % margin gives 1.5e-9)
        derivatives=(
            Derivative("jacobian", "pose", "bearings", step=5e-5, tolerance=1e-8, domain=domains.triangulation_seen),
        ),
        reference=ref.triangulation.triangulate_with_jacobian,
        compared=(
            TRIANGULATION_POSE,
            Compared("jacobian", "AD of the line-intersection pose", metrics.SCALED, POSE_DERIVATIVES),
            TRIANGULATION_RELIABILITY,
        ),
        domain=domains.triangulation,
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
        derivatives=(
            # FD of the generated J's column k along θk, on bearings without added turns:
            # measured ≤ 9.6e-9 over 50 × 2000 at h = 5e-5 (at 1e-4 the truncation of the
            # configurations near the 15 % margin reaches 1.5e-7 on some seeds)
            Derivative(
                "hessian_diagonal",
                "jacobian",
                "bearings",
                source="triangulate_with_jacobian",
                diagonal=True,
                step=5e-5,
                tolerance=1e-7,
                domain=domains.triangulation_seen,
            ),
            # second differences of the pose, where truncation h⁴·f⁽⁶⁾/90 and rounding
            # 16ε·|f|/(3h²) balance at h = 3e-4, on bearings without added turns: measured
            # ≤ 5.6e-8 of the sample's scale over 50 × 2000 (2e-4 gave 1.2e-7, 5e-4 1.9e-7)
            Derivative(
                "hessian_diagonal",
                "pose",
                "bearings",
                source="triangulate",
                order=2,
                diagonal=True,
                step=3e-4,
                metric=metrics.SCALED_ABOVE_ONE,
                tolerance=1e-6,
                domain=domains.triangulation_seen,
            ),
        ),
        reference=ref.triangulation.pose_hessian_diagonal,
        compared=(
            Compared("hessian_diagonal", "AD² of the line-intersection pose", metrics.SCALED, POSE_DERIVATIVES),
            TRIANGULATION_RELIABILITY,
        ),
        domain=domains.triangulation,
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
        reference=ref.triangulation.pose_covariance,
        compared=(
            Compared("covariance", "J Σ Jᵀ, J by AD of the line-intersection pose", metrics.SCALED, POSE_DERIVATIVES),
            TRIANGULATION_RELIABILITY,
        ),
        domain=domains.triangulation_with_noise,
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
        reference=ref.triangulation.pose_bias,
        compared=(
            Compared("bias", "½ Σ ∂²pose σ², AD² of the line-intersection pose", metrics.SCALED, POSE_DERIVATIVES),
            TRIANGULATION_RELIABILITY,
        ),
        domain=domains.triangulation_with_noise,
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
        reference=ref.triangulation.triangulate,
        compared=(TRIANGULATION_POSE, TRIANGULATION_RELIABILITY),
        domain=domains.triangulation_regular_forms,
    )


def compute_triangulate_font_llagunes():
    b, lm = BEARINGS.symbols(), LANDMARKS.symbols()
    position = tri.font_llagunes_position(b, lm)
    return Spec(
        "triangulate_font_llagunes",
        "The paper's Eq. A.7 (singular where the robot is on the normal to L2L3 at L2).",
        (BEARINGS, LANDMARKS),
        (output("pose", (3,), POSE_DOC, tri.wrapped_pose(position, b, lm)),),
        reference=ref.triangulation.triangulate_font_llagunes,
        compared=(TRIANGULATION_POSE,),
        domain=domains.triangulation_regular_forms,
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
        # FD of θ' (RELATIVE: |F| ≲ 10, |G| ≲ 2 here): truncation h⁴·|f⁽⁵⁾|/30 plus rounding
        # ≈ 1.5·δf/h, δf ≈ 1e-15 rad the evaluation noise of θ'. F: f⁽⁵⁾ from the
        # triangulation's fifth derivatives, up to ~2e8 at 15-18 % of the radius: at
        # h = 5e-5 truncation ≲ 5e-11, rounding ≈ 3e-11 (measured 6e-11 over 20 000). G: θ'
        # depends on Δ only through atan2 of the landmark at d' ≳ 0.2 m, |f⁽⁵⁾| ≤ 24/d'⁵
        # ≈ 7.5e4: at h = 3e-4 truncation ≤ 2e-11, rounding ≈ 1.8e-12 (measured 2e-12).
        derivatives=(
            Derivative("state_jacobian", "bearings_next", "bearings", step=5e-5, tolerance=1e-9),
            Derivative("noise_jacobian", "bearings_next", "delta", step=3e-4, tolerance=1e-10),
        ),
        reference=ref.angular_state.angular_state_predict,
        # θ' 1e-12 rad (measured 1.2e-14: the triangulated position error ≲ 3e-13 m enters
        # times |Δ|/d² ≲ 0.05); F 1e-11 (measured 3.3e-13, it carries J); G 1e-12 (2.4e-14)
        compared=(
            Compared("bearings_next", "bearings from line-intersection pose ⊕ Δ", metrics.ANGLE, 1e-12),
            Compared("state_jacobian", "AD of those bearings", metrics.SCALED, 1e-11),
            Compared("noise_jacobian", "AD of those bearings", metrics.SCALED, 1e-12),
            TRIANGULATION_RELIABILITY,
        ),
        domain=domains.angular_state,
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
        # FD at h = 1e-4 of atan2 of a landmark d' ≳ 0.3 m away: truncation h⁴·(4!/d'⁵)/30
        # ≲ 3e-15, rounding ≈ 1.5·ε·|θ'|/h ≲ 1e-11 (measured ≤ 6.8e-12 over 50 × 2000)
        derivatives=(
            Derivative("bearing_jacobian", "bearing_next", "bearing", tolerance=1e-9),
            Derivative("distance_jacobian", "bearing_next", "distance", tolerance=1e-9),
            Derivative("noise_jacobian", "bearing_next", "delta", tolerance=1e-9),
        ),
        reference=ref.angular_state.bearing_prediction,
        # measured ≤ 9e-16 (d ≥ 0.5 m, |Δ| ≲ 0.2 m). ∂θ'/∂d is a single entry
        # ≈ (Δ across the landmark's direction)/d², which passes through 0 where the robot
        # moves along that direction: compared in rad/m (ABSOLUTE), not relative to itself.
        compared=(
            Compared(
                "bearing_next", "atan2 of the landmark mapped into the moved frame (solved)", metrics.ANGLE, 1e-14
            ),
            Compared("bearing_jacobian", "AD of that atan2", metrics.SCALED, 1e-14),
            Compared("distance_jacobian", "AD of that atan2", metrics.ABSOLUTE, 1e-14),
            Compared("noise_jacobian", "AD of that atan2", metrics.SCALED, 1e-14),
        ),
        domain=domains.landmark_bearing_and_delta,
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
        # FD: linear in (x, y, Δx, Δy), trigonometric in ψ, |f⁽⁵⁾| ≲ |Δ| ≲ 1: at h = 1e-3
        # truncation ≲ 3e-14; rounding ≈ 1.5·ε·|pose|/h ≲ 1.3e-12 (measured 7.4e-13)
        derivatives=(
            Derivative("state_jacobian", "pose_next", "pose", step=1e-3, tolerance=1e-10),
            Derivative("noise_jacobian", "pose_next", "delta", step=1e-3, tolerance=1e-10),
        ),
        reference=ref.pose_ekf.pose_compose,
        # measured ≤ 9e-16: a handful of flops, no conditioning
        compared=(
            Compared("pose_next", "SE(2) matrix product", metrics.POSE, 1e-14),
            Compared("state_jacobian", "AD of the SE(2) product", metrics.SCALED, 1e-14),
            Compared("noise_jacobian", "AD of the SE(2) product", metrics.SCALED, 1e-14),
        ),
        domain=domains.pose_and_delta,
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
        # FD of atan2 of a landmark d ≥ 0.5 m away: its n-th derivative is at most
        # (n − 1)!/dⁿ, |f⁽⁵⁾| ≤ 768, at h = 5e-4 truncation ≤ 1.6e-12; rounding ≈ 1.5·ε·π/h
        # ≈ 1e-12 (measured 2.3e-12 over 50 × 2000)
        derivatives=(Derivative("jacobian", "bearing", "pose", step=5e-4, tolerance=1e-10),),
        reference=ref.pose_ekf.bearing_to_landmark,
        compared=(
            Compared("bearing", "atan2 definition", metrics.ANGLE, 1e-14),
            Compared("jacobian", "AD of the atan2 definition", metrics.SCALED, 1e-14),
        ),
        domain=domains.pose_and_landmark,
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
        # FD of Δ = (a·sinc c − b·(c/2)·sinc²(c/2), a·(c/2)·sinc²(c/2) + b·sinc c, c), SCALED
        # (the sample's max |J| ≥ 0.013): |Δ⁽⁵⁾| ≲ 2r·κ⁴ + |(a, b)|·κ⁵ ≲ 5e-3 (κ = r/(3R)
        # ≤ 1/3), truncation h⁴·|Δ⁽⁵⁾|/30 ≲ 1.3e-14 m at h = 3e-3 rad; rounding ≈ 1.5·3ε|Δ|/h
        # ≲ 1e-13 m; so ≲ 8e-12 relative (measured 4e-12, in the |c| ≤ 2 class). Both the
        # series branch of sinc' (|x| < 0.1) and the quotient are exercised.
        derivatives=(
            Derivative("jacobian", "delta", "wheel_increments", step=3e-3, metric=metrics.SCALED, tolerance=1e-10),
        ),
        reference=ref.omniwheel.omniwheel_displacement,
        # measured ≤ 4e-15: a 3×3 solve of condition √2 in scaled units, a 24-term sum, and
        # the generated sinc series / quotient at ~1e-15
        compared=(
            Compared("delta", "Gauss-Legendre integral of the solved twist", metrics.SCALED, 5e-14),
            Compared("jacobian", "AD of that integral", metrics.SCALED, 5e-14),
            Compared("covariance", "J diag(k|Δφ| + floor) Jᵀ, J by AD", metrics.SCALED, 5e-14),
        ),
        domain=domains.omniwheel_displacement,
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
        reference=ref.omniwheel.omniwheel_twist,
        compared=(Compared("twist", "ca.solve of the wheel equations", metrics.SCALED, 5e-14),),
        domain=domains.omniwheel_rates,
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
        reference=ref.omniwheel.omniwheel_wheel_rates,
        compared=(Compared("wheel_rates", "the wheel equations applied", metrics.SCALED, 5e-14),),
        domain=domains.omniwheel_twist,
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
        # FD at h = 1e-4: the arc's rounding ε·|Δ|/h ≲ 1e-12 (measured ≤ 1.4e-12 over 50 × 2000)
        derivatives=(Derivative("jacobian", "delta", "drive_wheel_increments", tolerance=1e-9),),
        reference=ref.differential_drive.differential_drive_displacement,
        # measured ≤ 4.1e-16 (Δ) and 3.4e-15 (J, Σ_Δ) over 50 × 2000: the series below
        # |θ| = 1e-2 and the closed forms above it agree to rounding
        compared=(
            Compared("delta", "the arc of the wheel equations", metrics.SCALED, 1e-14),
            Compared("jacobian", "AD of that arc", metrics.SCALED, 1e-12),
            Compared("covariance", "J diag(k|Δφ| + floor) Jᵀ, J by AD", metrics.SCALED, 1e-12),
        ),
        domain=domains.drive_wheel_increments,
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
        # FD at h = 1e-4 (measured ≤ 3.9e-13 over 50 × 2000)
        derivatives=(Derivative("jacobian", "delta", "drive_twist", tolerance=1e-9),),
        reference=ref.differential_drive.differential_drive_twist_displacement,
        compared=(
            Compared("delta", "the arc of v·dt, ω·dt", metrics.SCALED, 1e-14),
            Compared("jacobian", "AD of that arc", metrics.SCALED, 1e-12),
            Compared("covariance", "G diag(σs², σθ²) Gᵀ, G by AD", metrics.SCALED, 1e-12),
        ),
        domain=domains.drive_twist_interval,
    )


def compute_differential_drive_twist():
    rates, geometry = DRIVE_WHEEL_RATES.symbols(), DRIVE_GEOMETRY.symbols()
    return Spec(
        "differential_drive_twist",
        "Forward kinematics: v = r·(φ̇R + φ̇L)/2, ω = r·(φ̇R − φ̇L)/b.",
        (DRIVE_WHEEL_RATES, DRIVE_GEOMETRY),
        (output("twist", (2,), DRIVE_TWIST.doc, differential_drive.twist_from_wheel_rates(rates, *geometry)),),
        reference=ref.differential_drive.differential_drive_twist,
        # a 2×2 solve against the closed form: measured ≤ 1.5e-15 over 50 × 2000
        compared=(Compared("twist", "ca.solve of the wheel equations", metrics.SCALED, 5e-14),),
        domain=domains.drive_wheel_rates,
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
        reference=ref.differential_drive.differential_drive_wheel_rates,
        # a 2×2 product: measured ≤ 2.2e-16 over 50 × 2000
        compared=(Compared("wheel_rates", "the wheel equations applied", metrics.SCALED, 5e-14),),
        domain=domains.drive_twist,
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
        # the mount's FD rows at h = 1e-4: rounding ≈ 1.5·ε·|pose|/h with |pose| ≲ 8 m
        # (≲ 1.3e-11), truncation of the trigonometry in ψ ≲ h⁴/30 (measured ≤ 2.1e-11 over
        # 50 × 2000, the mounted bearing's)
        derivatives=(Derivative("jacobian", "sensor_pose", "pose", tolerance=1e-9),),
        reference=ref.mount.sensor_pose,
        # the mount's poses and displacements: measured ≤ 9e-16, their Jacobians ≤ 4e-16
        # (a handful of flops and a 3×3 solve, as pose ⊕ Δ)
        compared=(
            Compared("sensor_pose", "SE(2) product T(p)·T(m)", metrics.POSE, 1e-14),
            Compared("jacobian", "AD of that product", metrics.SCALED, 1e-14),
        ),
        domain=domains.pose_and_mount,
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
        derivatives=(Derivative("jacobian", "pose", "sensor_pose", tolerance=1e-9),),
        reference=ref.mount.robot_pose,
        compared=(
            Compared("pose", "SE(2) T(s)·T(m)⁻¹, solved", metrics.POSE, 1e-14),
            Compared("jacobian", "AD of that product", metrics.SCALED, 1e-14),
        ),
        domain=domains.sensor_pose_and_mount,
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
        derivatives=(Derivative("jacobian", "sensor_delta", "delta", tolerance=1e-9),),
        reference=ref.mount.sensor_displacement,
        compared=(
            Compared("sensor_delta", "SE(2) T(m)⁻¹·T(Δ)·T(m), solved", metrics.POSE, 1e-14),
            Compared("jacobian", "AD of that product", metrics.SCALED, 1e-14),
        ),
        domain=domains.delta_and_mount,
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
        derivatives=(Derivative("jacobian", "bearing", "pose", tolerance=1e-9),),
        reference=ref.mount.mounted_bearing,
        # measured 2.7e-15 rad, 3e-15 for the row: the rounding of positions up to ~15 m
        # divided by a landmark as close as 0.5 m
        compared=(
            Compared("bearing", "atan2 of the landmark in the sensor frame (T(p)·T(m) solved)", metrics.ANGLE, 3e-14),
            Compared("jacobian", "AD of that atan2", metrics.SCALED, 3e-14),
        ),
        domain=domains.mounted_landmark,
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
        reference=ref.ekf_steps.propagated_covariance,
        # measured ≤ 1.3e-15 (seeds 1-6, 2000 samples each)
        compared=(Compared("covariance_next", "F P Fᵀ + G Σ Gᵀ as products", metrics.SCALED, 1e-13),),
        domain=domains.propagated_covariance,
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
        reference=ref.ekf_steps.transformed_covariance,
        # measured ≤ 3.7e-15
        compared=(Compared("covariance_next", "A C Aᵀ as products", metrics.SCALED, 1e-13),),
        domain=domains.transformed_covariance,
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
        reference=ref.ekf_steps.bearing_update,
        # measured ≤ 1.1e-15 (S), 5.2e-16 (ν²/S), 2.2e-16 (x'), 3.5e-12 (P': the reference's
        # P − K S Kᵀ cancels where the update removes most of P) over seeds 1-6
        compared=(
            Compared("innovation_variance", "hᵀ P h + R", metrics.RELATIVE, 1e-13),
            Compared("nis", "ν²/S", metrics.RELATIVE, 1e-13),
            Compared("state_next", "x + K ν", metrics.RELATIVE, 1e-14),
            Compared("covariance_next", "the optimal-gain form P − K S Kᵀ", metrics.SCALED, 1e-10),
        ),
        domain=domains.bearing_update,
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
        reference=getattr(ref.ekf_steps, f"basis_bearing_update_{k}"),
        # measured 0 (S), ≤ 2.2e-16 (ν²/S, x'), 7.9e-13 (P', the reference cancelling) over seeds 1-6
        compared=(
            Compared("innovation_variance", "P_kk + R", metrics.RELATIVE, 1e-14),
            Compared("nis", "ν²/S", metrics.RELATIVE, 1e-13),
            Compared("state_next", "x + K ν", metrics.RELATIVE, 1e-14),
            Compared("covariance_next", "the optimal-gain form P − K S Kᵀ", metrics.SCALED, 1e-10),
        ),
        domain=domains.basis_bearing_update,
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
        reference=ref.ekf_steps.largest_entry,
        # max and |·| are exact: measured 0
        compared=(Compared("scale", "casadi's mmax of |m|", metrics.RELATIVE, 1e-15),),
        domain=domains.matrices,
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
        reference=ref.ekf_steps.covariance_symmetry,
        # exact operations (max, |·|, a sum halved): measured 0
        compared=(
            Compared("scale", "max |m|", metrics.RELATIVE, 1e-15),
            Compared("asymmetry", "max |m − mᵀ|", metrics.RELATIVE, 1e-15),
            Compared("symmetrized", "(m + mᵀ)/2", metrics.SCALED, 1e-15),
        ),
        domain=domains.matrices,
        backends=("c", "scalar", "py"),
    )


def compute_covariance_pivots():
    stages = _Stages()
    pivots = ekf_steps.ldl_pivots(_symmetric(COVARIANCE), SCALE.symbols()[0], TOLERANCE.symbols()[0], stages)
    return Spec(
        "covariance_pivots",
        "The L D Lᵀ pivots of c / scale + tolerance·I: all positive when c is positive semidefinite to the tolerance.",
        (COVARIANCE, SCALE, TOLERANCE),
        (output("pivots", (3,), "d0, d1, d2", pivots),),
        stages.definitions,
        reference=ref.ekf_steps.covariance_pivots,
        # measured ≤ 9.1e-13 (the minors' ratios lose digits with the conditioning, up to 1e4)
        compared=(Compared("pivots", "ratios of the leading minors", metrics.RELATIVE, 1e-10),),
        domain=domains.covariance_pivots,
        backends=("c", "scalar", "py"),
    )


def compute_circle_form():
    return Spec(
        "circle_form",
        "The circle form (x₁, y₁, α, β, γ) of three landmarks: g(p) = 0 on the circle through them.",
        (LANDMARKS,),
        (output("circle", (5,), CIRCLE.doc, ekf_steps.circle_form(LANDMARKS.symbols())),),
        reference=ref.ekf_steps.circle_form,
        # measured 0: the same products, by AD of the determinant
        compared=(Compared("circle", "AD of the determinant at landmark 1", metrics.SCALED, 1e-14),),
        domain=domains.circle_form,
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
        reference=ref.ekf_steps.circle_clearance,
        # measured 0 (g², spread), ≤ 2.4e-15 (sensor spread)
        compared=(
            Compared("value_squared", "g² of the form", metrics.RELATIVE, 1e-13),
            Compared("spread", "∇gᵀ C ∇g, ∇g by AD", metrics.RELATIVE, 1e-13),
            Compared("sensor_spread", "σ² ∇gᵀ J Jᵀ ∇g, ∇g by AD", metrics.RELATIVE, 1e-13),
        ),
        domain=domains.circle_clearance,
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
        reference=ref.ekf_steps.triplet_circle_ratio,
        # measured ≤ 2.5e-14 (g from the determinant against the expanded form)
        compared=(Compared("ratio", "g²/(∇gᵀ C ∇g) of the determinant", metrics.RELATIVE, 1e-12),),
        domain=domains.triplet_circle_ratio,
        backends=("c", "scalar", "py"),
    )


START = Argument("start", (3,), "the start pose x, y (m), heading ψ (rad)")
END = Argument("end", (3,), "the end pose x, y (m), heading ψ (rad)")
UNIT_TWIST = Argument("twist", (3,), "a constant body twist over the interval (u, v, ω)·Δt: a, b (m), c (rad)")
OFFSET = Argument(
    "offset", (3,), "the sensor's pose when it measured, in the frame of the pose solved for: fx, fy (m), fψ (rad)"
)
MEASURED = Argument("measured", (1,), "the measured bearing z (rad, in the sensor frame)")
WEIGHT = Argument("weight", (1,), "the bearing's weight w = 1/σ² (any common scale; 0: not used)")

BETWEEN_DOC = "Δx, Δy (m), Δψ (rad, wrapped to (−π, π]) of end in the frame of start"
TWIST_DELTA_DOC = "Δx, Δy (m), Δψ (rad) in the frame at the start of the interval"


def compute_pose_between():
    delta = se2.between(START.symbols(), END.symbols())
    return Spec(
        "pose_between",
        "The displacement Δ = start⁻¹ ⊕ end = (R(−ψs)·(end_xy − start_xy), ψe − ψs).",
        (START, END),
        (output("delta", (3,), BETWEEN_DOC, _wrapped_heading(delta)),),
        reference=ref.se2.pose_between,
        # measured ≤ 3.6e-15 (m, rad) over 20 × 2000: a difference of positions up to 5 m
        # (≲ 2e-15) rotated (a few ε more)
        compared=(Compared("delta", "SE(2) T(start)⁻¹·T(end), solved", metrics.POSE, 5e-14),),
        domain=domains.pose_pair,
    )


def compute_twist_displacement():
    twist = UNIT_TWIST.symbols()
    half_sinc, sinc = sp.Symbol("half_sinc", real=True), Sinc(twist[2] / 2)
    delta = se2.exp(twist).xreplace({sinc: half_sinc})  # sinc(c/2) once: it is squared
    return Spec(
        "twist_displacement",
        "The displacement of a constant twist (exp): Δ = (a·S − b·C, a·C + b·S, c), S = sinc c, C = (c/2)·sinc²(c/2).",
        (UNIT_TWIST,),
        (output("delta", (3,), TWIST_DELTA_DOC, delta),),
        ((half_sinc, sinc),),
        reference=ref.se2.twist_displacement,
        # measured ≤ 7.3e-16 of the sample's scale over 20 × 2000 (the omniwheel's Δ, whose
        # formula it is, is held to 5e-14 too)
        compared=(Compared("delta", "Gauss-Legendre integral of the twist", metrics.SCALED, 5e-14),),
        domain=domains.twists,
    )


def compute_displacement_twist():
    twist = se2.log(DELTA.symbols())
    return Spec(
        "displacement_twist",
        "The constant twist of a displacement (log, |Δψ| < 2π): ((S·Δx + C·Δy), (S·Δy − C·Δx))/(S² + C²), Δψ.",
        (DELTA,),
        (output("twist", (3,), UNIT_TWIST.doc, twist),),
        reference=ref.se2.displacement_twist,
        # measured ≤ 8.1e-16 of the sample's scale over 20 × 2000: a 2×2 solve of condition
        # ≤ 1/sinc(3/2)² ≈ 1.7
        compared=(Compared("twist", "the integral's 2×2 system solved", metrics.SCALED, 5e-14),),
        domain=domains.twist_displacements,
    )


def compute_detection_bearing(with_jacobian):
    pose, offset, landmark = POSE.symbols(), OFFSET.symbols(), LANDMARK.symbols()
    value = mounting.mounted_bearing(pose, landmark, offset)
    sensor = mounting.sensor_pose(pose, offset)
    distance = sp.sqrt((landmark[0] - sensor[0]) ** 2 + (landmark[1] - sensor[1]) ** 2)
    bearing = output("bearing", (), "bearing in the sensor frame, wrapped to (−π, π]", WrapAngle(value))
    jacobian = output("jacobian", (1, 3), "∂θ/∂(x, y, ψ) of the pose", sp.Matrix([value]).jacobian(sp.Matrix(pose)))
    distance = output("range", (), "the landmark's distance from the sensor (m)", distance)
    # measured over 20 × 2000: 3.1e-15 rad, 1.9e-15 m, and 1.2e-14 for the row, whose ψ
    # entry −1 + H_xy·∂s/∂ψ carries offsets up to ~4 m over landmarks as close as 0.5 m
    compared = (
        Compared("bearing", "atan2 of the landmark in the sensor frame (T(p)·T(f) solved)", metrics.ANGLE, 3e-14),
        Compared("jacobian", "AD of that atan2", metrics.SCALED, 3e-13),
        Compared("range", "|q| of the landmark in the sensor frame", metrics.RELATIVE, 3e-14),
    )
    if not with_jacobian:  # the hypotheses' scoring evaluates it over hypotheses × detections × landmarks
        return Spec(
            "detection_bearing",
            "A detection's bearing θ = atan2(yl − sy, xl − sx) − (ψ + fψ) from the sensor at s = p ⊕ f, and the "
            "range |L − s|.",
            (POSE, OFFSET, LANDMARK),
            (bearing, distance),
            reference=ref.bearing_fit.detection_bearing,
            compared=(compared[0], compared[2]),
            domain=domains.detection,
        )
    return Spec(
        "detection_bearing_jacobian",
        "A detection's bearing θ from the sensor at s = p ⊕ f (detection_bearing), ∂θ/∂p and the range |L − s|.",
        (POSE, OFFSET, LANDMARK),
        (bearing, jacobian, distance),
        in_place="landmark",  # the association's: one pose and mount, every mapped landmark
        # as mounted_bearing's at h = 1e-4, offsets up to ~4 m: measured ≤ 1.8e-11 over 20 × 2000
        derivatives=(Derivative("jacobian", "bearing", "pose", tolerance=1e-9),),
        reference=ref.bearing_fit.detection_bearing_jacobian,
        compared=compared,
        domain=domains.detection,
    )


NORMAL_TERMS_DOC = (
    ("bearing", "the predicted bearing θ (rad, sensor frame), wrapped to (−π, π]"),
    ("residual", "r = wrap(z − θ) (rad)"),
    ("jacobian", "H = ∂θ/∂(x, y, ψ) of the pose solved for"),
    ("cost", "w·r²"),
    ("normal", "N = w·HᵀH, upper triangle 00 01 02 11 12 22"),
    ("gradient", "g = w·Hᵀ·r"),
    ("curvature", "S = w·r·∇²θ, upper triangle 00 01 02 11 12 22"),
)


def _normal_terms_spec(name, doc, inputs, bearing, pose, **declared):
    """A Spec of one bearing's normal-equation terms (derive/bearing_fit.py), θ = ``bearing``
    in the ``pose`` symbols, z and w the MEASURED and WEIGHT inputs."""
    measured, weight = MEASURED.symbols()[0], WEIGHT.symbols()[0]
    definitions, values = bearing_fit.normal_terms(bearing, pose, measured, weight)
    shapes = dict(bearing=(), residual=(), jacobian=(1, 3), cost=(), normal=(6,), gradient=(3,), curvature=(6,))
    outputs = tuple(output(key, shapes[key], text, values[key]) for key, text in NORMAL_TERMS_DOC)
    return Spec(name, doc, inputs, outputs, definitions, **declared)


def _normal_terms_compared(tolerance, residual_tolerance):
    """The rows of a normal-terms spec: θ, r, H and N to ``tolerance`` (angles, or relative
    to the sample's largest entry); the terms carrying r absolutely to ``residual_tolerance``:
    r = wrap(z − θ) cancels (its error is a few ε·π rad, not relative to r), and on the
    domains w ≤ 1 and |r| ≤ π bound what multiplies it, with |H| and |∇²θ| (≤ 2/d and
    2/d² at d ≥ 0.5 m without an offset; an offset f adds |f|/d and |f|²/d²)."""
    return (
        Compared("bearing", "atan2 of the landmark in the sensor frame (solved)", metrics.ANGLE, tolerance),
        Compared("residual", "atan2(sin, cos) of z − θ", metrics.ANGLE, tolerance),
        Compared("jacobian", "AD of that atan2", metrics.SCALED, tolerance),
        Compared("cost", "w·r²", metrics.ABSOLUTE, residual_tolerance),
        Compared("normal", "w·HᵀH, H by AD", metrics.SCALED, tolerance),
        Compared("gradient", "w·Hᵀr, H by AD", metrics.ABSOLUTE, residual_tolerance),
        Compared("curvature", "w·r·∇²θ, ∇²θ by AD", metrics.ABSOLUTE, residual_tolerance),
    )


def compute_bearing_normal_terms():
    pose, landmark = SENSOR_POSE.symbols(), LANDMARK.symbols()
    return _normal_terms_spec(
        "bearing_normal_terms",
        "One bearing's terms of the ML pose's normal equations at a sensor pose: θ, r, H, w·r², w·HᵀH, w·Hᵀr, w·r·∇²θ.",
        (SENSOR_POSE, LANDMARK, MEASURED, WEIGHT),
        tri.bearing(landmark, pose[:2], pose[2]),
        pose,
        in_place="sensor_pose",
        # FD of atan2 of a landmark ≥ 0.5 m away, as bearing_to_landmark's (measured 2.2e-12)
        derivatives=(Derivative("jacobian", "bearing", "sensor_pose", step=5e-4, tolerance=1e-10),),
        reference=ref.bearing_fit.bearing_normal_terms,
        # measured over 20 × 2000: θ, r, H, N ≤ 5.2e-15; w·r², g, S ≤ 2e-14 absolute
        compared=_normal_terms_compared(3e-14, 1e-12),
        domain=domains.bearing_terms,
    )


def compute_detection_normal_terms():
    pose, offset, landmark = POSE.symbols(), OFFSET.symbols(), LANDMARK.symbols()
    return _normal_terms_spec(
        "detection_normal_terms",
        "One detection's terms of the ML pose's normal equations, the sensor at pose ⊕ offset: θ, r, H, w·r², "
        "w·HᵀH, w·Hᵀr, w·r·∇²θ.",
        (POSE, OFFSET, LANDMARK, MEASURED, WEIGHT),
        mounting.mounted_bearing(pose, landmark, offset),
        pose,
        in_place="pose",
        # as detection_bearing's (measured 1.9e-11)
        derivatives=(Derivative("jacobian", "bearing", "pose", tolerance=1e-9),),
        reference=ref.bearing_fit.detection_normal_terms,
        # measured over 20 × 2000: θ, r ≤ 3.6e-15, H, N ≤ 1.5e-14 (offsets, as
        # detection_bearing's row); w·r², g ≤ 2.5e-14, S ≤ 1.7e-13 absolute (|f|²/d² ≤ 64)
        compared=_normal_terms_compared(3e-13, 1e-11),
        domain=domains.detection_terms,
    )


CROSS = Argument("cross", (3, 3), "row-major cross-covariance C = cov(x, c), 3 × 3 (unused columns zero)")
CALIBRATION_COVARIANCE = Argument(
    "calibration_covariance", (3, 3), "symmetric covariance Pc of the calibration states (upper triangle read)"
)
CALIBRATION_JACOBIAN = Argument("calibration_jacobian", (3, 3), "row-major D = ∂Δ/∂c of the step's displacement")
CALIBRATION = Argument("calibration", (3,), "the calibration states c (unused ones zero)")


def compute_calibrated_propagated_covariance():
    f, g, d, cross = _matrix(STATE_JACOBIAN), _matrix(NOISE_JACOBIAN), _matrix(CALIBRATION_JACOBIAN), _matrix(CROSS)
    p, sigma, pc = _symmetric(COVARIANCE), _symmetric(NOISE_COVARIANCE), _symmetric(CALIBRATION_COVARIANCE)
    stages = _Stages()
    covariance, cross_next = ekf_steps.calibrated_propagated_covariance(f, p, g, sigma, cross, pc, d, stages)
    return Spec(
        "calibrated_propagated_covariance",
        "The prediction's covariance and cross-covariance with calibration states c (x' = f(x, Δ(c)), B = G D).",
        (
            STATE_JACOBIAN,
            COVARIANCE,
            NOISE_JACOBIAN,
            NOISE_COVARIANCE,
            CROSS,
            CALIBRATION_COVARIANCE,
            CALIBRATION_JACOBIAN,
        ),
        (
            output("covariance_next", (3, 3), "row-major F P Fᵀ + G Σ Gᵀ + F C Bᵀ + B Cᵀ Fᵀ + B Pc Bᵀ", covariance),
            output("cross_next", (3, 3), "row-major F C + B Pc", cross_next),
        ),
        stages.definitions,
        reference=ref.ekf_steps.calibrated_propagated_covariance,
        # measured ≤ 1.3e-15 (P'), 5.8e-16 (C') over seeds 1-4
        compared=(
            Compared("covariance_next", "the augmented F P Fᵀ + Q, 6 × 6", metrics.SCALED, 1e-13),
            Compared("cross_next", "its upper-right block", metrics.SCALED, 1e-13),
        ),
        domain=domains.calibrated_propagated_covariance,
        backends=("c", "scalar", "py"),
    )


def compute_calibration_update():
    p, pc, cross = _symmetric(COVARIANCE), _symmetric(CALIBRATION_COVARIANCE), _matrix(CROSS)
    stages = _Stages()
    moved, cross_next, reduced = ekf_steps.calibration_update(
        p,
        cross,
        pc,
        CALIBRATION.symbols(),
        MEASUREMENT_ROW.symbols(),
        INNOVATION.symbols()[0],
        NOISE.symbols()[0],
        stages,
    )
    return Spec(
        "calibration_update",
        "What a scalar measurement on x (row h) does to the calibration states: c', C' and Pc'.",
        (COVARIANCE, CROSS, CALIBRATION_COVARIANCE, CALIBRATION, MEASUREMENT_ROW, INNOVATION, NOISE),
        (
            output("calibration_next", (3,), "c + (Cᵀ h) ν / S", moved),
            output("cross_next", (3, 3), "row-major (I − K hᵀ) C", cross_next),
            output("calibration_covariance_next", (3, 3), "row-major Pc − (Cᵀ h)(Cᵀ h)ᵀ / S", reduced),
        ),
        stages.definitions,
        reference=ref.ekf_steps.calibration_update,
        # measured ≤ 2.2e-16 (c'), 7.1e-14 (C'), 4.7e-14 (Pc': the reference's P − K S Kᵀ
        # cancels where the update removes most of the covariance) over seeds 1-4
        compared=(
            Compared("calibration_next", "the augmented update's x + K ν", metrics.RELATIVE, 1e-13),
            Compared("cross_next", "the augmented P − K S Kᵀ, upper-right block", metrics.SCALED, 1e-11),
            Compared("calibration_covariance_next", "its lower-right block", metrics.SCALED, 1e-11),
        ),
        domain=domains.calibration_update,
        backends=("c", "scalar", "py"),
    )


def compute_joint_pivots():
    p, pc, cross = _symmetric(COVARIANCE), _symmetric(CALIBRATION_COVARIANCE), _matrix(CROSS)
    stages = _Stages()
    pivots = ekf_steps.joint_pivots(p, cross, pc, SCALE.symbols()[0], TOLERANCE.symbols()[0], stages)
    return Spec(
        "joint_pivots",
        "The L D Lᵀ pivots of [[P, C], [Cᵀ, Pc]] / scale + tolerance·I: all positive when the joint covariance is "
        "positive semidefinite to the tolerance.",
        (COVARIANCE, CROSS, CALIBRATION_COVARIANCE, SCALE, TOLERANCE),
        (output("pivots", (6,), "d0 … d5", pivots),),
        stages.definitions,
        reference=ref.ekf_steps.joint_pivots,
        # measured ≤ 4.1e-10 over seeds 1-4: the reference's determinants of 6 × 6 minors
        # (conditioning up to 1e4, squared in a determinant ratio) lose the digits
        compared=(Compared("pivots", "ratios of the leading minors", metrics.RELATIVE, 4e-8),),
        domain=domains.joint_pivots,
        backends=("c", "scalar", "py"),
    )


def compute_transformed_cross():
    a, cross = _matrix(CHANGE_JACOBIAN), _matrix(CROSS)
    return Spec(
        "transformed_cross",
        "A cross-covariance through a change of variables of x, A C.",
        (CHANGE_JACOBIAN, CROSS),
        (output("cross_next", (3, 3), "row-major A C", a * cross),),
        reference=ref.ekf_steps.transformed_cross,
        # measured 0: the same products in the same order
        compared=(Compared("cross_next", "A C as a product", metrics.SCALED, 1e-14),),
        domain=domains.transformed_cross,
        backends=("c", "scalar", "py"),
    )


RATE = Argument("rate", (1,), "|ω| of the interval's turn (rad/s)")
LAW = Argument("law", (2,), "the speed law's scale a and turn factor T (s): v' = a·v·(1 − T|ω|)")
RADIUS_ERRORS = Argument("radius_errors", (3,), "relative wheel radius errors e1..3: true radius = r·(1 + e_j)")


def compute_speed_law_displacement():
    delta, law = DELTA.symbols(), LAW.symbols()
    moved, jacobian, factor = calibration.speed_law(delta, RATE.symbols()[0], law)
    return Spec(
        "speed_law_displacement",
        "A commanded displacement under the driven speed law (a, T): (a g Δx, a g Δy, Δψ), g = 1 − T|ω|; ∂/∂(a, T).",
        (DELTA, RATE, LAW),
        (
            output("delta_next", (3,), "Δx, Δy scaled by a·g, Δψ (the law's displacement for g > 0)", moved),
            output("jacobian", (3, 2), "row-major ∂Δ'/∂(a, T)", jacobian),
            output("factor", (), "g = 1 − T|ω| (the runtime cuts the law at g <= 0)", factor),
        ),
        derivatives=(Derivative("jacobian", "delta_next", "law", tolerance=1e-9),),
        reference=ref.calibration.speed_law_displacement,
        # measured ≤ 2.2e-16: the same two products
        compared=(
            Compared("delta_next", "a·v·(1 − T|ω|) by AD's primal", metrics.SCALED, 1e-14),
            Compared("jacobian", "AD of it", metrics.SCALED, 1e-14),
            Compared("factor", "1 − T|ω|", metrics.RELATIVE, 1e-14),
        ),
        domain=domains.speed_law_displacement,
    )


def compute_omniwheel_radius_displacement():
    dphi, geometry, noise, errors = (
        WHEEL_INCREMENTS.symbols(),
        GEOMETRY.symbols(),
        ENCODER_NOISE.symbols(),
        RADIUS_ERRORS.symbols(),
    )
    r, big_r, gamma = geometry
    scaled = calibration.scaled_increments(dphi, errors)
    twist, twist_definitions = intermediate_symbols("twist", omniwheel.body_increment(scaled, r, gamma, big_r))
    delta = omniwheel.displacement_from_twist(twist)
    by_twist = delta.jacobian(twist)
    twist_values = sp.Matrix([d for _, d in twist_definitions])
    jacobian = by_twist * twist_values.jacobian(sp.Matrix(dphi))
    jac_symbols, jac_definitions = intermediate_symbols("jacobian", jacobian)
    radius_jacobian = by_twist * twist_values.jacobian(sp.Matrix(errors))
    covariance = omniwheel.displacement_covariance(jac_symbols, omniwheel.encoder_variances(dphi, noise[0], noise[1]))
    return Spec(
        "omniwheel_radius_displacement",
        "omniwheel_displacement on wheels of radius r·(1 + e_j): Δ, ∂Δ/∂Δφ, Σ_Δ and ∂Δ/∂e.",
        (WHEEL_INCREMENTS, GEOMETRY, ENCODER_NOISE, RADIUS_ERRORS),
        (
            output("delta", (3,), "Δx, Δy (m), Δψ (rad) in the robot frame at the start", delta),
            output("jacobian", (3, 3), "row-major ∂Δ/∂Δφ", jac_symbols),
            output("covariance", (3, 3), "row-major Σ_Δ = G diag(k·|Δφ| + floor) Gᵀ", covariance),
            output("radius_jacobian", (3, 3), "row-major ∂Δ/∂e", radius_jacobian),
        ),
        twist_definitions + jac_definitions,
        # the FD of omniwheel_displacement's (step and tolerance): the same function of (1 + e)∘Δφ
        derivatives=(
            Derivative("jacobian", "delta", "wheel_increments", step=3e-3, metric=metrics.SCALED, tolerance=1e-10),
            Derivative("radius_jacobian", "delta", "radius_errors", step=3e-3, metric=metrics.SCALED, tolerance=1e-10),
        ),
        reference=ref.calibration.omniwheel_radius_displacement,
        compared=(
            Compared("delta", "Gauss-Legendre integral of the solved twist", metrics.SCALED, 5e-14),
            Compared("jacobian", "AD of that integral", metrics.SCALED, 5e-14),
            Compared("covariance", "J diag(k|Δφ| + floor) Jᵀ, J by AD", metrics.SCALED, 5e-14),
            Compared("radius_jacobian", "AD of that integral in e", metrics.SCALED, 5e-14),
        ),
        domain=domains.omniwheel_radius_displacement,
    )


INFORMATION = Argument(
    "information", (6,), "the unit-weight pose information N = Σ h hᵀ of the bearings: n00, n01, n02, n11, n12, n22"
)
TO_ROBOT = Argument(
    "to_robot", (2,), "the entries j0, j1 ((0, 2), (1, 2)) of J = ∂p/∂s, the robot pose's in the sensor's"
)
BEARING_SIGMA = Argument("bearing_sigma", (1,), "σb, the bearings' standard deviation (rad)")


def compute_position_sigma():
    stages = _Stages()
    schur, sigma, radius, gdop2 = position_sigma.position_sigma(
        INFORMATION.symbols(), TO_ROBOT.symbols(), BEARING_SIGMA.symbols()[0], stages
    )
    return Spec(
        "position_sigma",
        "The ML pose's position accuracy from its information N: S = N_pp − n_pψ n_pψᵀ / n_ψψ, σ, radius, tr(S_s⁻¹).",
        (INFORMATION, TO_ROBOT, BEARING_SIGMA),
        (
            output("schur", (3,), "s00, s01, s11 of S, the inverse of the position block of N⁻¹", schur),
            output("sigma", (), "σb / sqrt(λmin(S)): the position covariance's largest axis (m)", sigma),
            output("radius", (), "σb sqrt(tr S⁻¹): the RMS position error (m)", radius),
            output("sensor_gdop2", (), "tr(S_s⁻¹) of the sensor pose's N_s = Jᵀ N J (m²)", gdop2),
        ),
        stages.definitions,
        reference=ref.position_sigma.position_sigma,
        compared=(
            Compared("schur", "the inverse of N⁻¹'s position block", metrics.SCALED, 1e-8),
            Compared("sigma", "σb sqrt(λmax) of N⁻¹'s position block", metrics.RELATIVE, 1e-8),
            Compared("radius", "σb sqrt(tr) of N⁻¹'s position block", metrics.RELATIVE, 1e-8),
            Compared("sensor_gdop2", "tr of (Jᵀ N J)⁻¹'s position block", metrics.RELATIVE, 1e-8),
        ),
        domain=domains.position_sigma,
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
                compute_calibrated_propagated_covariance(),
                compute_calibration_update(),
                compute_joint_pivots(),
                compute_transformed_cross(),
            ),
        ),
        Module(
            "se2",
            "Planar rigid motions: the displacement between two poses, the exp and log of a constant twist.",
            (compute_pose_between(), compute_twist_displacement(), compute_displacement_twist()),
        ),
        Module(
            "bearing_fit",
            "The bearings of detections and one bearing's terms of the normal equations of the ML pose.",
            (
                compute_detection_bearing(with_jacobian=False),
                compute_detection_bearing(with_jacobian=True),
                compute_bearing_normal_terms(),
                compute_detection_normal_terms(),
            ),
            tangent_sin_cos=True,
        ),
        Module(
            "calibration",
            "The odometry models whose parameters the filters estimate: the driven speed law, wheel radius errors.",
            (compute_speed_law_displacement(), compute_omniwheel_radius_displacement()),
        ),
        Module(
            "planning",
            "The planner's score: the position accuracy of the n-bearing ML pose from its information.",
            (compute_position_sigma(),),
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
        "statuses": translate.STATUSES,
    }


def render_programs(directory=translate.PROGRAMS_DIR):
    """{path: text} of the filter programs alone, read from ``directory`` (a test prints a
    changed copy of derive/programs/ to show every backend follows it)."""
    return translate.render(modules(), template_environment(constants()), directory)  # the same as generate's


def generate(**options):
    """{path relative to generated/: text} for everything anglestate generates, the filter
    programs included; ``options`` go to generate_files (``render``: derive/generate.py's
    cached, parallel rendering)."""
    every = modules()
    files = generate_files(every, STATIC_TEMPLATES, constants(), **options)
    files.update(translate.render(every, template_environment(constants())))
    return dict(sorted(files.items()))
