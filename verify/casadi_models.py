"""Independent casadi models of every generated function, for automatic-differentiation checks.

Nothing here is converted from the sympy models under derive/: each value is written again
in casadi's own symbols from the equations (mathematics.md, the paper), by a route chosen
to share no algebra with derive/, and each derivative output is casadi's algorithmic
differentiation (``ca.jacobian``) of that independent value. So a comparison of a
generated kernel with its model checks the model and its derivatives at once: a wrong
formula in derive/ fails the value rows, a wrong derivative the derivative rows.

The independent formulations:

* **bearing** (``bearing_to_landmark``): θ = atan2(yl − y, xl − x) − ψ, the definition.
* **pose ⊕ Δ** (``pose_compose``): the product of the homogeneous 3×3 SE(2) matrices
  T(pose)·T(Δ), read back as (x, y, ψ) (ψ = ψ0 + Δψ, unwrapped).
* **triangulation** (every ``triangulate*`` and ``pose_*`` function): *heading first, by
  line intersection*, not the circles of derive/triangulation.py. The robot sees landmark i
  along the world direction ψ + θi, so it lies on the line through Li with normal
  ni = R(ψ)·(−sin θi, cos θi): ni·(Li − p) = 0 for i = 1, 2, 3. Three linear equations in
  p (two unknowns) are consistent only when det[ni, ni·Li] = 0; with
  ni·Li = cos ψ·(n0i·Li) + sin ψ·(n0i × Li) and det[R n0i] = det[n0i] that reads
  cos ψ·A + sin ψ·B = 0 with A = det[n0i, n0i·Li], B = det[n0i, n0i × Li]. So
  ψ = atan2(−A, B) up to π; p is the least-squares (here exact) intersection of the three
  lines, (NᵀN)⁻¹Nᵀc, which stays well posed when two lines are parallel (the robot in line
  with two landmarks: ToTal's pseudo-singularity). The π is resolved by the sign of
  (L1 − p)·(cos(ψ + θ1), sin(ψ + θ1)) (a branch that adds a constant, so AD is unaffected).
  A = B = 0 exactly on the circle through the landmarks, the true singularity.
  Reliability 1/|D|: D = 4·(C12 − C23) × (C23 − C31) with Cij the circumcentre of
  (Li, Lj, p), each from the textbook circumcentre formula (|D| is 8 × the area of the
  triangle of the centres, mathematics.md).
  J, the Hessian diagonal, J diag(σ²) Jᵀ and ½ Σk ∂²pose/∂θk² σk² are AD of that pose.
* **angular-state prediction**: the bearings seen after the displacement,
  θi' = atan2(Li − p') − ψ' with (p', ψ') = pose(θ) ⊕ Δ (pose by the line intersection,
  ⊕ by the SE(2) matrices), not the paper's atan2(di sin θi − Δy, di cos θi − Δx) − Δψ.
  F = ∂θ'/∂θ and G = ∂θ'/∂Δ by AD through the triangulation.
* **omniwheel**: the wheel equations r·φ̇j = −sin αj·u + cos αj·v + R·ω, αj = γ + 2π(j−1)/3,
  assembled as a matrix M and solved by ``ca.solve`` (twist) or applied (wheel rates); the
  displacement of a constant twist (a, b, c) = r·M⁻¹·Δφ as the integral
  ∫₀¹ R(c·t)·(a, b) dt by 24-point Gauss–Legendre quadrature (no sinc, no series branch;
  exact to rounding for |c| ≲ 6: the error is below |c|⁴⁸/48! relative), Δψ = c.
  ∂Δ/∂Δφ by AD, Σ_Δ = J diag(k·|Δφj| + floor) Jᵀ.
* **the sensor mount** (``sensor_pose``, ``robot_pose``, ``sensor_displacement``,
  ``mounted_bearing``): every pose its homogeneous SE(2) matrix T, composition the matrix
  product, every inverse a ``ca.solve`` (not the closed-form inverse), each heading read
  back from the rotation block as atan2(T10, T00) (so compared modulo 2π):
  T(s) = T(p)·T(m); T(p) = T(s)·T(m)⁻¹, solved as T(m)ᵀ·Xᵀ = T(s)ᵀ; T(Δs) = T(m)⁻¹·T(Δ)·T(m),
  solved as T(m)·X = T(Δ)·T(m); and the mounted bearing as the direction of the landmark
  in the sensor frame, q = (T(p)·T(m))⁻¹·(xl, yl, 1) (solved), θ = atan2(qy, qx): no
  sensor position, no subtraction of headings.
* **one landmark's bearing prediction** (``bearing_prediction``): the landmark at
  d·(cos θ, sin θ) in the robot frame before the move, mapped into the frame after it,
  q = T(Δ)⁻¹·(d cos θ, d sin θ, 1) (solved), θ' = atan2(qy, qx): not the paper's
  atan2(d sin θ − Δy, d cos θ − Δx) − Δψ. Its three derivatives by AD.
* **differential drive** (verify/casadi_differential_drive.py).

Interface, for registry-parametrized tests: ``MODELS`` maps each generated function name to
a builder; ``builder()`` returns a ``casadi.Function`` with exactly the generated kernel's
input and output names, in order, flat row-major sizes. ``compare(name, kernel, inputs)``
evaluates both and returns the worst error per output, measured as ``OUTPUTS[name]``
states, to be held against ``TOLERANCES[name]``. ``sample_inputs(name, rng, n)`` draws
inputs on which those tolerances hold.

Wrapped angle outputs (every heading and bearing the generated code returns) are compared
modulo 2π: the models never wrap, and nothing is differentiated through a wrap.
"""

import functools

import casadi as ca
import numpy as np

from . import casadi_differential_drive

GAUSS_LEGENDRE_NODES = 24

# --------------------------------------------------------------------------------------
# The independent models, in casadi SX
# --------------------------------------------------------------------------------------


def _rotation(angle):
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def _se2(x, y, angle):
    """Homogeneous 3×3 matrix of the pose (x, y, angle)."""
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s, x), ca.horzcat(s, c, y), ca.horzcat(0, 0, 1))


def compose_model(pose, delta):
    """pose ⊕ Δ from the product of homogeneous matrices; heading ψ + Δψ (unwrapped)."""
    product = _se2(pose[0], pose[1], pose[2]) @ _se2(delta[0], delta[1], delta[2])
    return ca.vertcat(product[0, 2], product[1, 2], pose[2] + delta[2])


def bearing_model(pose, landmark):
    """θ = atan2(yl − y, xl − x) − ψ (unwrapped)."""
    return ca.atan2(landmark[1] - pose[1], landmark[0] - pose[0]) - pose[2]


def _det3(rows):
    """Determinant of a 3×3 given as three rows of three SX scalars (cofactor expansion)."""
    (a, b, c), (d, e, f), (g, h, i) = rows
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def line_intersection_pose(bearings, landmarks):
    """(x, y, ψ unwrapped) from three bearings by heading-first line intersection (module doc)."""
    points = [ca.vertcat(landmarks[2 * i], landmarks[2 * i + 1]) for i in range(3)]
    normals0 = [ca.vertcat(-ca.sin(bearings[i]), ca.cos(bearings[i])) for i in range(3)]
    dots = [normals0[i][0] * points[i][0] + normals0[i][1] * points[i][1] for i in range(3)]
    crosses = [normals0[i][0] * points[i][1] - normals0[i][1] * points[i][0] for i in range(3)]
    a = _det3([(normals0[i][0], normals0[i][1], dots[i]) for i in range(3)])
    b = _det3([(normals0[i][0], normals0[i][1], crosses[i]) for i in range(3)])
    heading = ca.atan2(-a, b)
    rotation = _rotation(heading)
    normals = ca.horzcat(*[rotation @ n for n in normals0]).T  # 3×2, row i = ni
    offsets = ca.vertcat(*[ca.dot(normals[i, :].T, points[i]) for i in range(3)])
    position = ca.solve(normals.T @ normals, normals.T @ offsets)
    # The lines fix ψ modulo π: the right one looks at landmark 1 forwards, not backwards.
    direction = ca.vertcat(ca.cos(heading + bearings[0]), ca.sin(heading + bearings[0]))
    ahead = ca.dot(points[0] - position, direction)
    heading = ca.if_else(ahead >= 0, heading, heading + np.pi)
    return ca.vertcat(position, heading)


def _circumcentre(p, q, r):
    """Centre of the circle through three points (2-vectors), the textbook formula, as
    (numerator 2-vector, denominator): centre = numerator/denominator, and the
    denominator (twice the signed area of the triangle) is 0 for collinear points."""
    d = 2 * (p[0] * (q[1] - r[1]) + q[0] * (r[1] - p[1]) + r[0] * (p[1] - q[1]))
    sp, sq, sr = ca.dot(p, p), ca.dot(q, q), ca.dot(r, r)
    ux = sp * (q[1] - r[1]) + sq * (r[1] - p[1]) + sr * (p[1] - q[1])
    uy = sp * (r[0] - q[0]) + sq * (p[0] - r[0]) + sr * (q[0] - p[0])
    return ca.vertcat(ux, uy), d


def reliability_model(position, landmarks):
    """1/|D| with D = 4·(C12 − C23) × (C23 − C31), Cij the circumcentre of (Li, Lj, p).

    With Cij = Nij/dij: 1/|D| = |d12·d23²·d31| / |4·U × V|, U = N12·d23 − N23·d12,
    V = N23·d31 − N31·d23, so a robot in line with two landmarks (dij = 0, a circle
    become a line, D infinite) mostly gives the right 0 instead of 0/0; there (exactly
    collinear) it may still be 0/0, and it is not compared (sample_inputs never is)."""
    points = [ca.vertcat(landmarks[2 * i], landmarks[2 * i + 1]) for i in range(3)]
    n12, d12 = _circumcentre(points[0], points[1], position)
    n23, d23 = _circumcentre(points[1], points[2], position)
    n31, d31 = _circumcentre(points[2], points[0], position)
    u, v = n12 * d23 - n23 * d12, n23 * d31 - n31 * d23
    return ca.fabs(d12 * d23 * d23 * d31) / ca.fabs(4 * (u[0] * v[1] - u[1] * v[0]))


def _row_major(matrix):
    """An SX matrix flattened row-major (casadi reshapes column-major)."""
    return ca.reshape(matrix.T, matrix.numel(), 1)


def _jacobian_row_major(value, argument):
    return _row_major(ca.jacobian(value, argument))


def _hessian_diagonal(pose, bearings):
    """[a, k] = ∂²pose_a/∂θk², 3×3, by AD twice."""
    return ca.vertcat(*[ca.diag(ca.hessian(pose[a], bearings)[0]).T for a in range(3)])


def _build(name, inputs, outputs):
    """casadi Function ``name`` of SX vectors {input name: size} with outputs
    ``outputs(*symbols)`` -> {output name: SX}, names and order as given."""
    symbols = [ca.SX.sym(input_name, size) for input_name, size in inputs.items()]
    values = outputs(*symbols)
    return ca.Function(name, symbols, list(values.values()), list(inputs), list(values))


TRIANGULATION_INPUTS = {"bearings": 3, "landmarks": 6}
MOMENT_INPUTS = {"bearings": 3, "landmarks": 6, "sigma": 3}


def _pose_and_reliability(bearings, landmarks):
    pose = line_intersection_pose(bearings, landmarks)
    return pose, reliability_model(pose[:2], landmarks)


def build_triangulate(name="triangulate"):
    def outputs(bearings, landmarks):
        pose, reliability = _pose_and_reliability(bearings, landmarks)
        return {"pose": pose, "reliability": reliability}

    return _build(name, TRIANGULATION_INPUTS, outputs)


def build_triangulate_font_llagunes():
    return _build(
        "triangulate_font_llagunes", TRIANGULATION_INPUTS, lambda b, lm: {"pose": line_intersection_pose(b, lm)}
    )


def build_triangulate_with_jacobian():
    def outputs(bearings, landmarks):
        pose, reliability = _pose_and_reliability(bearings, landmarks)
        return {"pose": pose, "jacobian": _jacobian_row_major(pose, bearings), "reliability": reliability}

    return _build("triangulate_with_jacobian", TRIANGULATION_INPUTS, outputs)


def build_pose_hessian_diagonal():
    def outputs(bearings, landmarks):
        pose, reliability = _pose_and_reliability(bearings, landmarks)
        return {"hessian_diagonal": _row_major(_hessian_diagonal(pose, bearings)), "reliability": reliability}

    return _build("pose_hessian_diagonal", TRIANGULATION_INPUTS, outputs)


def build_pose_covariance():
    def outputs(bearings, landmarks, sigma):
        pose, reliability = _pose_and_reliability(bearings, landmarks)
        jacobian = ca.jacobian(pose, bearings)
        covariance = jacobian @ ca.diag(sigma * sigma) @ jacobian.T
        return {"covariance": _row_major(covariance), "reliability": reliability}

    return _build("pose_covariance", MOMENT_INPUTS, outputs)


def build_pose_bias():
    def outputs(bearings, landmarks, sigma):
        pose, reliability = _pose_and_reliability(bearings, landmarks)
        bias = 0.5 * _hessian_diagonal(pose, bearings) @ (sigma * sigma)
        return {"bias": bias, "reliability": reliability}

    return _build("pose_bias", MOMENT_INPUTS, outputs)


def build_angular_state_predict():
    def outputs(bearings, landmarks, delta):
        pose, reliability = _pose_and_reliability(bearings, landmarks)
        moved = compose_model(pose, delta)
        predicted = ca.vertcat(
            *[bearing_model(moved, ca.vertcat(landmarks[2 * i], landmarks[2 * i + 1])) for i in range(3)]
        )
        return {
            "bearings_next": predicted,
            "state_jacobian": _jacobian_row_major(predicted, bearings),
            "noise_jacobian": _jacobian_row_major(predicted, delta),
            "reliability": reliability,
        }

    return _build("angular_state_predict", {"bearings": 3, "landmarks": 6, "delta": 3}, outputs)


def build_pose_compose():
    def outputs(pose, delta):
        composed = compose_model(pose, delta)
        return {
            "pose_next": composed,
            "state_jacobian": _jacobian_row_major(composed, pose),
            "noise_jacobian": _jacobian_row_major(composed, delta),
        }

    return _build("pose_compose", {"pose": 3, "delta": 3}, outputs)


def build_bearing_to_landmark():
    def outputs(pose, landmark):
        bearing = bearing_model(pose, landmark)
        return {"bearing": bearing, "jacobian": _jacobian_row_major(bearing, pose)}

    return _build("bearing_to_landmark", {"pose": 3, "landmark": 2}, outputs)


def _matrix(pose):
    return _se2(pose[0], pose[1], pose[2])


def _pose_of(matrix):
    """(x, y, ψ) read from a homogeneous matrix, ψ = atan2(T10, T00) in (−π, π]."""
    return ca.vertcat(matrix[0, 2], matrix[1, 2], ca.atan2(matrix[1, 0], matrix[0, 0]))


def build_sensor_pose():
    def outputs(pose, mount):
        sensor = _pose_of(_matrix(pose) @ _matrix(mount))
        return {"sensor_pose": sensor, "jacobian": _jacobian_row_major(sensor, pose)}

    return _build("sensor_pose", {"pose": 3, "mount": 3}, outputs)


def build_robot_pose():
    def outputs(sensor_pose, mount):
        robot = _pose_of(ca.solve(_matrix(mount).T, _matrix(sensor_pose).T).T)
        return {"pose": robot, "jacobian": _jacobian_row_major(robot, sensor_pose)}

    return _build("robot_pose", {"sensor_pose": 3, "mount": 3}, outputs)


def build_sensor_displacement():
    def outputs(delta, mount):
        displacement = _pose_of(ca.solve(_matrix(mount), _matrix(delta) @ _matrix(mount)))
        return {"sensor_delta": displacement, "jacobian": _jacobian_row_major(displacement, delta)}

    return _build("sensor_displacement", {"delta": 3, "mount": 3}, outputs)


def build_mounted_bearing():
    def outputs(pose, landmark, mount):
        seen = ca.solve(_matrix(pose) @ _matrix(mount), ca.vertcat(landmark[0], landmark[1], 1))
        bearing = ca.atan2(seen[1], seen[0])
        return {"bearing": bearing, "jacobian": _jacobian_row_major(bearing, pose)}

    return _build("mounted_bearing", {"pose": 3, "landmark": 2, "mount": 3}, outputs)


def build_bearing_prediction():
    def outputs(bearing, distance, delta):
        landmark = ca.vertcat(distance * ca.cos(bearing), distance * ca.sin(bearing), 1)
        seen = ca.solve(_matrix(delta), landmark)
        predicted = ca.atan2(seen[1], seen[0])
        return {
            "bearing_next": predicted,
            "bearing_jacobian": _jacobian_row_major(predicted, bearing),
            "distance_jacobian": _jacobian_row_major(predicted, distance),
            "noise_jacobian": _jacobian_row_major(predicted, delta),
        }

    return _build("bearing_prediction", {"bearing": 1, "distance": 1, "delta": 3}, outputs)


def wheel_matrix(geometry):
    """M (3×3) with r·φ̇ = M·(u, v, ω): rows [−sin αj, cos αj, R], αj = γ + 2π(j−1)/3."""
    big_r, gamma = geometry[1], geometry[2]
    rows = []
    for j in range(3):
        alpha = gamma + 2 * np.pi * j / 3
        rows.append(ca.horzcat(-ca.sin(alpha), ca.cos(alpha), big_r))
    return ca.vertcat(*rows)


def twist_integral(twist):
    """(Δx, Δy, Δψ) of the constant body twist (a, b, c) over unit time: ∫₀¹ R(c·t)(a, b) dt
    by Gauss–Legendre quadrature, Δψ = c."""
    nodes, weights = np.polynomial.legendre.leggauss(GAUSS_LEGENDRE_NODES)
    a, b, c = twist[0], twist[1], twist[2]
    dx = dy = 0
    for node, weight in zip(nodes, weights):
        angle = c * float((node + 1) / 2)
        dx = dx + float(weight / 2) * (a * ca.cos(angle) - b * ca.sin(angle))
        dy = dy + float(weight / 2) * (a * ca.sin(angle) + b * ca.cos(angle))
    return ca.vertcat(dx, dy, c)


def build_omniwheel_displacement():
    def outputs(wheel_increments, geometry, encoder_noise):
        twist = ca.solve(wheel_matrix(geometry), geometry[0] * wheel_increments)
        delta = twist_integral(twist)
        jacobian = ca.jacobian(delta, wheel_increments)
        variances = encoder_noise[0] * ca.fabs(wheel_increments) + encoder_noise[1]
        covariance = jacobian @ ca.diag(variances) @ jacobian.T
        return {"delta": delta, "jacobian": _row_major(jacobian), "covariance": _row_major(covariance)}

    return _build("omniwheel_displacement", {"wheel_increments": 3, "geometry": 3, "encoder_noise": 2}, outputs)


def build_omniwheel_twist():
    return _build(
        "omniwheel_twist",
        {"wheel_rates": 3, "geometry": 3},
        lambda rates, geometry: {"twist": ca.solve(wheel_matrix(geometry), geometry[0] * rates)},
    )


def build_omniwheel_wheel_rates():
    return _build(
        "omniwheel_wheel_rates",
        {"twist": 3, "geometry": 3},
        lambda twist, geometry: {"wheel_rates": wheel_matrix(geometry) @ twist / geometry[0]},
    )


MODELS = {
    "triangulate": build_triangulate,
    "triangulate_with_jacobian": build_triangulate_with_jacobian,
    "pose_hessian_diagonal": build_pose_hessian_diagonal,
    "pose_covariance": build_pose_covariance,
    "pose_bias": build_pose_bias,
    "triangulate_total": functools.partial(build_triangulate, "triangulate_total"),
    "triangulate_font_llagunes": build_triangulate_font_llagunes,
    "angular_state_predict": build_angular_state_predict,
    "pose_compose": build_pose_compose,
    "bearing_to_landmark": build_bearing_to_landmark,
    "omniwheel_displacement": build_omniwheel_displacement,
    "omniwheel_twist": build_omniwheel_twist,
    "omniwheel_wheel_rates": build_omniwheel_wheel_rates,
    "sensor_pose": build_sensor_pose,
    "robot_pose": build_robot_pose,
    "sensor_displacement": build_sensor_displacement,
    "mounted_bearing": build_mounted_bearing,
    "bearing_prediction": build_bearing_prediction,
}
"""{generated function name: builder() -> casadi.Function}, one per generated function."""


@functools.cache
def model(name):
    """MODELS[name](), built once."""
    return MODELS[name]()


def evaluate(name, *arrays):
    """The model's outputs on row arrays (n, size) (or single rows), one mapped call;
    each output as (n, size), flat row-major."""
    arrays = [np.atleast_2d(np.asarray(a, dtype=float)) for a in arrays]
    n = max(a.shape[0] for a in arrays)
    arrays = [np.broadcast_to(a, (n, a.shape[-1])) for a in arrays]
    mapped = model(name).map(n)
    results = mapped(*[ca.DM(np.ascontiguousarray(a.T)) for a in arrays])
    results = results if isinstance(results, (tuple, list)) else (results,)
    return [np.asarray(r).T.reshape(n, -1) for r in results]


# --------------------------------------------------------------------------------------
# Comparing a kernel with its model
# --------------------------------------------------------------------------------------

POSE = "pose"
"""(x, y, ψ): the largest of |Δx|, |Δy| (m) and the wrapped |Δψ| (rad), absolute."""
ANGLE = "angle"
"""Angles: |wrap(kernel − model)| (rad), absolute: the kernel wraps, the model does not."""
SCALED = "scaled"
"""Matrices and vectors: max |kernel − model| over a sample's entries divided by that
sample's max |model| (its own scale; a matrix error relative to its norm)."""
ABSOLUTE = "absolute"
"""Small derivatives with no scale of their own (a single entry that passes through 0, as
∂θ'/∂d): |kernel − model| in the output's units."""
RELATIVE = "relative"
"""Positive scalars: |kernel/model − 1|."""
RELIABILITY = "reliability"
"""The reliability 1/|D| (1/m²): |kernel − model| / max(model, 1/ℓ²), ℓ² the layout's
largest squared landmark distance: relative, except where 1/|D| falls below 1/ℓ² (the
robot nearly in line with two landmarks, where 1/|D| → 0 and both sides lose relative
accuracy like ε/|sin Δθ|; there the error is absolute in units of 1/ℓ²)."""


OUTPUTS = {
    "triangulate": {"pose": POSE, "reliability": RELIABILITY},
    "triangulate_with_jacobian": {"pose": POSE, "jacobian": SCALED, "reliability": RELIABILITY},
    "pose_hessian_diagonal": {"hessian_diagonal": SCALED, "reliability": RELIABILITY},
    "pose_covariance": {"covariance": SCALED, "reliability": RELIABILITY},
    "pose_bias": {"bias": SCALED, "reliability": RELIABILITY},
    "triangulate_total": {"pose": POSE, "reliability": RELIABILITY},
    "triangulate_font_llagunes": {"pose": POSE},
    "angular_state_predict": {
        "bearings_next": ANGLE,
        "state_jacobian": SCALED,
        "noise_jacobian": SCALED,
        "reliability": RELIABILITY,
    },
    "pose_compose": {"pose_next": POSE, "state_jacobian": SCALED, "noise_jacobian": SCALED},
    "bearing_to_landmark": {"bearing": ANGLE, "jacobian": SCALED},
    "omniwheel_displacement": {"delta": SCALED, "jacobian": SCALED, "covariance": SCALED},
    "omniwheel_twist": {"twist": SCALED},
    "omniwheel_wheel_rates": {"wheel_rates": SCALED},
    "sensor_pose": {"sensor_pose": POSE, "jacobian": SCALED},
    "robot_pose": {"pose": POSE, "jacobian": SCALED},
    "sensor_displacement": {"sensor_delta": POSE, "jacobian": SCALED},
    "mounted_bearing": {"bearing": ANGLE, "jacobian": SCALED},
    "bearing_prediction": {
        "bearing_next": ANGLE,
        "bearing_jacobian": SCALED,
        "distance_jacobian": ABSOLUTE,
        "noise_jacobian": SCALED,
    },
}
"""{function: {output: metric}}, the metric each output is compared with. ∂θ'/∂d of the
bearing prediction is a single entry ≈ (Δ across the landmark's direction)/d², which
passes through 0 where the robot moves along that direction: compared in rad/m (ABSOLUTE),
not relative to itself."""


def layout_scale(landmarks):
    """ℓ² (n,): the largest squared distance between two of the three landmarks (n, 6)."""
    points = np.asarray(landmarks, dtype=float).reshape(-1, 3, 2)
    return np.max([((points[:, i] - points[:, (i + 1) % 3]) ** 2).sum(-1) for i in range(3)], axis=0)


def output_error(metric, value, reference, landmarks=None):
    """Worst error of ``value`` against ``reference`` (both (n, size)) under ``metric``
    (RELIABILITY needs the flat ``landmarks`` (n, 6)); inf when anything is non-finite."""
    value = np.asarray(value, dtype=float).reshape(len(reference), -1)
    reference = np.asarray(reference, dtype=float).reshape(len(reference), -1)
    difference = value - reference
    if metric == POSE:
        difference[:, 2] = np.mod(difference[:, 2] + np.pi, 2 * np.pi) - np.pi
        error = np.abs(difference)
    elif metric == ANGLE:
        error = np.abs(np.mod(difference + np.pi, 2 * np.pi) - np.pi)
    elif metric == SCALED:
        error = np.abs(difference) / np.abs(reference).max(axis=-1, keepdims=True)
    elif metric == ABSOLUTE:
        error = np.abs(difference)
    elif metric == RELATIVE:
        error = np.abs(value / reference - 1.0)
    elif metric == RELIABILITY:
        floor = 1.0 / layout_scale(landmarks)[:, None]
        error = np.abs(difference) / np.maximum(reference, floor)
    else:
        raise ValueError(f"unknown metric {metric!r}")
    if not np.isfinite(error).all():
        return float("inf")
    return float(error.max()) if error.size else 0.0


def compare(name, kernel, inputs):
    """{output name: worst error} of ``kernel(*inputs)`` against the independent model on
    the same inputs (arrays (n, size) in the model's input order), each output measured by
    OUTPUTS[name]; hold them against TOLERANCES[name]. ``kernel`` returns the outputs in the
    generated order, any shapes with n leading rows (a generated NumPy function qualifies)."""
    expected = evaluate(name, *inputs)
    with np.errstate(all="ignore"):
        got = kernel(*inputs)
    got = got if isinstance(got, (tuple, list)) else (got,)
    names = list(OUTPUTS[name])
    if len(got) != len(names):
        raise ValueError(f"{name}: kernel returned {len(got)} outputs, the model has {len(names)} ({names})")
    landmarks = inputs[1] if any(m == RELIABILITY for m in OUTPUTS[name].values()) else None
    return {
        output: output_error(OUTPUTS[name][output], value, reference, landmarks)
        for output, value, reference in zip(names, got, expected)
    }


_CONFIGURATION_FUNCTIONS = ("triangulate", "pose_hessian", "pose_covariance", "pose_bias", "angular")


def sample_inputs(name, rng, n):
    """Inputs (a list of (n, size) arrays, the model's input order) on which TOLERANCES hold.

    Triangulation: checks.random_configurations (random layouts, the robot ≥ 15 % of the
    radius from the circle through the landmarks), exact bearings plus random multiples of
    2π (unwrapped input), σ ~ U[1e-4, 2e-2] rad. The published ToTal and Eq. A.7 only away
    from their own pseudo-singularities (|sin| of bearing differences ≥ 0.05, the robot
    ≥ 0.25 m off the normal to L2L3 at L2), where they are exact. Angular state: those
    bearings with Δ ~ N(0, 0.05²). pose ⊕ Δ: (x, y) ~ U[±5] m, ψ ~ U[±π], Δ ~ N(0, 0.3²)
    (rotations up to ~1 rad). Bearing: a robot and a landmark ≥ 0.5 m apart. Omniwheel:
    checks.omniwheel_inputs (the rotation classes either side of the sinc series switch),
    encoder k ~ U[1e-5, 1e-3] rad, floor ~ U[1e-8, 1e-6] rad². The mount and one
    landmark's bearing prediction: _mount_inputs.
    """
    from . import checks

    if name in ("triangulate_total", "triangulate_font_llagunes"):
        landmarks, poses = checks.random_configurations(rng, 2 * n + 16, min_bearing_sine=0.05)
        keep = checks.font_llagunes_regular(poses, landmarks, 0.25)
        while keep.sum() < n:  # pragma: no cover - about 80 % pass
            more_landmarks, more_poses = checks.random_configurations(rng, 2 * n, min_bearing_sine=0.05)
            landmarks, poses = np.concatenate([landmarks, more_landmarks]), np.concatenate([poses, more_poses])
            keep = checks.font_llagunes_regular(poses, landmarks, 0.25)
        landmarks, poses = landmarks[keep][:n], poses[keep][:n]
    elif name.startswith(_CONFIGURATION_FUNCTIONS + ("bearing",)):
        landmarks, poses = checks.random_configurations(rng, n)
    if name == "bearing_to_landmark":
        return [poses, landmarks[:, 0]]
    if name.startswith(_CONFIGURATION_FUNCTIONS):
        bearings = checks.bearings_from_pose(poses, landmarks) + 2 * np.pi * rng.integers(-2, 3, (n, 3))
        inputs = [bearings, landmarks.reshape(n, 6)]
        if name in ("pose_covariance", "pose_bias"):
            inputs.append(rng.uniform(1e-4, 2e-2, (n, 3)))
        if name == "angular_state_predict":
            inputs.append(rng.normal(0.0, 0.05, (n, 3)))
        return inputs
    if name == "pose_compose":
        pose = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        return [pose, rng.normal(0.0, 0.3, (n, 3))]
    if name == "omniwheel_displacement":
        increments, geometry = checks.omniwheel_inputs(rng, n)
        noise = np.column_stack([rng.uniform(1e-5, 1e-3, n), rng.uniform(1e-8, 1e-6, n)])
        return [increments, geometry, noise]
    if name == "omniwheel_twist":
        return [rng.uniform(-20, 20, (n, 3)), checks.omniwheel_inputs(rng, n)[1]]
    if name == "omniwheel_wheel_rates":
        twist = np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.uniform(-3, 3, n)])
        return [twist, checks.omniwheel_inputs(rng, n)[1]]
    if name in _MOUNT_FUNCTIONS:
        return _mount_inputs(name, rng, n)
    if name.startswith("differential_drive"):
        from ..generated.py import registry
        from .registry_checks import sample_inputs as by_name

        return by_name(registry.FUNCTIONS[name], rng, n)
    raise KeyError(name)


_MOUNT_FUNCTIONS = ("sensor_pose", "robot_pose", "sensor_displacement", "mounted_bearing", "bearing_prediction")


def _mount_inputs(name, rng, n):
    """sample_inputs of the mount and of one landmark's bearing prediction.

    Mount: mx, my ~ U[±0.5] m, mψ ~ U[±π]. Poses (robot or sensor): x, y ~ U[±5] m,
    ψ ~ U[±π]. Mounted bearing: the landmark 0.5 to 10 m from the sensor, in any direction.
    Sensor displacement: Δ ~ N(0, 0.3²) (turns up to ~1 rad). Bearing prediction:
    θ ~ U[±π] plus a random multiple of 2π (unwrapped input), d ~ U[0.5, 10] m,
    Δ ~ N(0, 0.05²) (the moved landmark stays ≥ 0.3 m away)."""
    mount = np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    pose = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    if name in ("sensor_pose", "robot_pose"):
        return [pose, mount]
    if name == "mounted_bearing":
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        sensor = pose[:, :2] + np.column_stack([c * mount[:, 0] - s * mount[:, 1], s * mount[:, 0] + c * mount[:, 1]])
        radius, angle = rng.uniform(0.5, 10.0, n), rng.uniform(-np.pi, np.pi, n)
        return [pose, sensor + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)]), mount]
    if name == "sensor_displacement":
        return [rng.normal(0.0, 0.3, (n, 3)), mount]
    bearing = rng.uniform(-np.pi, np.pi, (n, 1)) + 2 * np.pi * rng.integers(-2, 3, (n, 1))
    return [bearing, rng.uniform(0.5, 10.0, (n, 1)), rng.normal(0.0, 0.05, (n, 3))]


_LINES = "line-intersection pose"
_CIRCUMCENTRES = "1/|D| from circumcentres at that pose"
REFERENCES = {
    "triangulate": {"pose": _LINES, "reliability": _CIRCUMCENTRES},
    "triangulate_with_jacobian": {"pose": _LINES, "jacobian": f"AD of the {_LINES}", "reliability": _CIRCUMCENTRES},
    "pose_hessian_diagonal": {"hessian_diagonal": f"AD² of the {_LINES}", "reliability": _CIRCUMCENTRES},
    "pose_covariance": {"covariance": f"J Σ Jᵀ, J by AD of the {_LINES}", "reliability": _CIRCUMCENTRES},
    "pose_bias": {"bias": f"½ Σ ∂²pose σ², AD² of the {_LINES}", "reliability": _CIRCUMCENTRES},
    "triangulate_total": {"pose": _LINES, "reliability": _CIRCUMCENTRES},
    "triangulate_font_llagunes": {"pose": _LINES},
    "angular_state_predict": {
        "bearings_next": "bearings from line-intersection pose ⊕ Δ",
        "state_jacobian": "AD of those bearings",
        "noise_jacobian": "AD of those bearings",
        "reliability": _CIRCUMCENTRES,
    },
    "pose_compose": {
        "pose_next": "SE(2) matrix product",
        "state_jacobian": "AD of the SE(2) product",
        "noise_jacobian": "AD of the SE(2) product",
    },
    "bearing_to_landmark": {"bearing": "atan2 definition", "jacobian": "AD of the atan2 definition"},
    "omniwheel_displacement": {
        "delta": "Gauss-Legendre integral of the solved twist",
        "jacobian": "AD of that integral",
        "covariance": "J diag(k|Δφ| + floor) Jᵀ, J by AD",
    },
    "omniwheel_twist": {"twist": "ca.solve of the wheel equations"},
    "omniwheel_wheel_rates": {"wheel_rates": "the wheel equations applied"},
    "sensor_pose": {"sensor_pose": "SE(2) product T(p)·T(m)", "jacobian": "AD of that product"},
    "robot_pose": {"pose": "SE(2) T(s)·T(m)⁻¹, solved", "jacobian": "AD of that product"},
    "sensor_displacement": {
        "sensor_delta": "SE(2) T(m)⁻¹·T(Δ)·T(m), solved",
        "jacobian": "AD of that product",
    },
    "mounted_bearing": {
        "bearing": "atan2 of the landmark in the sensor frame (T(p)·T(m) solved)",
        "jacobian": "AD of that atan2",
    },
    "bearing_prediction": {
        "bearing_next": "atan2 of the landmark mapped into the moved frame (solved)",
        "bearing_jacobian": "AD of that atan2",
        "distance_jacobian": "AD of that atan2",
        "noise_jacobian": "AD of that atan2",
    },
}
"""{function: {output: the independent reference it is compared with}} (verify row names)."""

_TRIANGULATION_TOLERANCES = {
    "pose": 1e-11,
    "jacobian": 5e-12,
    "hessian_diagonal": 5e-12,
    "covariance": 5e-12,
    "bias": 5e-12,
    "reliability": 2e-12,
}
TOLERANCES = {
    name: {output: _TRIANGULATION_TOLERANCES[output] for output in OUTPUTS[name]}
    for name in (
        "triangulate",
        "triangulate_with_jacobian",
        "pose_hessian_diagonal",
        "pose_covariance",
        "pose_bias",
        "triangulate_total",
        "triangulate_font_llagunes",
    )
}
TOLERANCES.update(
    {
        "angular_state_predict": {
            "bearings_next": 1e-12,
            "state_jacobian": 1e-11,
            "noise_jacobian": 1e-12,
            "reliability": 2e-12,
        },
        "pose_compose": {"pose_next": 1e-14, "state_jacobian": 1e-14, "noise_jacobian": 1e-14},
        "bearing_to_landmark": {"bearing": 1e-14, "jacobian": 1e-14},
        "omniwheel_displacement": {"delta": 5e-14, "jacobian": 5e-14, "covariance": 5e-14},
        "omniwheel_twist": {"twist": 5e-14},
        "omniwheel_wheel_rates": {"wheel_rates": 5e-14},
        "sensor_pose": {"sensor_pose": 1e-14, "jacobian": 1e-14},
        "robot_pose": {"pose": 1e-14, "jacobian": 1e-14},
        "sensor_displacement": {"sensor_delta": 1e-14, "jacobian": 1e-14},
        "mounted_bearing": {"bearing": 3e-14, "jacobian": 3e-14},
        "bearing_prediction": {
            "bearing_next": 1e-14,
            "bearing_jacobian": 1e-14,
            "distance_jacobian": 1e-14,
            "noise_jacobian": 1e-14,
        },
    }
)
"""{function: {output: tolerance}} on sample_inputs, in the units of OUTPUTS' metrics.

Why these scales (measured: the worst over 3 × 20 000 samples per function, seeds 0-2):

* Triangulation pose, 1e-11 m / rad (measured 4e-13). The inputs are bearings rounded to
  ε·|θ| ≲ 3e-15 rad (|θ| ≲ 5π with the added turns), amplified by |J| ≲ 1e2 at a 15 %
  margin from the circle: ≈ 3e-13 on either side, whichever formula. A formula error of
  any kind is orders larger (the clamped ToTal's 8e-7 m at a collinear robot is the
  smallest real one we know); this tolerance is 20 × the measured rounding.
* J, the Hessian diagonal, covariance and bias, 5e-12 of the sample's largest entry
  (measured 1.1e-13 … 3.3e-13): one more factor of the conditioning on each side; a
  1e-5 relative error in one Hessian row (tests/test_autodiff.py) is 1e6 × above.
* Reliability 1/|D|, 2e-12 (RELIABILITY: relative, absolute in units of 1/ℓ² below
  1/ℓ²; measured 7e-14 over 6 × 20 000): |D| is a difference of products of size ℓ⁴ that
  cancels towards the circle, and the model's circumcentres divide by thin triangles
  when the robot is nearly in line with two landmarks, where 1/|D| → 0 (plain relative
  errors reach 1e-10 there, on both sides, against an mpmath reference).
* Angular state: θ' 1e-12 rad (measured 1.2e-14: the triangulated position error
  ≲ 3e-13 m enters times |Δ|/d² ≲ 0.05), F 1e-11 (measured 3.3e-13, it carries J), G and
  θ' 1e-12 (measured 2.4e-14).
* pose ⊕ Δ, bearing: 1e-14 (measured ≤ 9e-16: a handful of flops, no conditioning).
* Omniwheel: 5e-14 (measured ≤ 4e-15: a 3×3 solve of condition √2 in scaled units, a
  24-term sum, and the generated sinc series / quotient at ~1e-15).
* Mount: poses and displacements 1e-14 (measured ≤ 9e-16, their Jacobians ≤ 4e-16: a
  handful of flops and a 3×3 solve, as pose ⊕ Δ); the mounted bearing 3e-14 (measured
  2.7e-15 rad, 3e-15 for its row: the rounding of positions up to ~15 m divided by a
  landmark as close as 0.5 m). Bearing prediction 1e-14 (measured ≤ 9e-16: d ≥ 0.5 m,
  |Δ| ≲ 0.2 m).
"""

for _table, _more in (
    (MODELS, casadi_differential_drive.MODELS),
    (OUTPUTS, casadi_differential_drive.OUTPUTS),
    (REFERENCES, casadi_differential_drive.REFERENCES),
    (TOLERANCES, casadi_differential_drive.TOLERANCES),
):
    _table.update(_more)  # the differential drive's models (verify/casadi_differential_drive.py)


def check_rows(rng, samples, names=None, kernels=None):
    """One CheckRow per (function, output): the generated NumPy kernel (or ``kernels[name]``)
    against its independent casadi model on ``sample_inputs``; the row names the reference."""
    from ..generated.py import registry
    from .checks import CheckRow

    rows = []
    for name in names or [n for n, f in registry.FUNCTIONS.items() if f.casadi]:
        kernel = (kernels or {}).get(name) or registry.kernel(name)
        errors = compare(name, kernel, sample_inputs(name, rng, samples))
        for output, worst in errors.items():
            rows.append(
                CheckRow(
                    f"{name}.{output} vs {REFERENCES[name][output]}",
                    samples,
                    worst,
                    TOLERANCES[name][output],
                )
            )
    return rows


def __getattr__(name):
    """bench/ builds casadi's C of the *converted* sympy pose model (a baseline of the same
    formula, not an independent one) through ``casadi_models.casadi_pose_model`` and
    ``sympy_pose_model``; those now live in sympy_casadi.py and are forwarded lazily, so
    importing this module still imports no sympy."""
    if name in ("casadi_pose_model", "sympy_pose_model"):
        from . import sympy_casadi

        return getattr(sympy_casadi, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
