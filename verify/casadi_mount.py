"""Independent casadi models of the sensor mount (derive/mount.py) and of one landmark's
bearing prediction (derive/angular_state.py), written from the frames, not converted from
sympy, and their AD Jacobians (a block for verify/casadi_models.py's MODELS).

Every pose is its homogeneous SE(2) matrix T(x, y, ψ); composing is the matrix product,
inverting is ``ca.solve`` (a linear solve, not the closed-form inverse), and a heading is
read back from the matrix as atan2(T[1, 0], T[0, 0]) (so it is compared modulo 2π):

* **sensor pose**: T(s) = T(p)·T(m).
* **robot pose**: T(p) = T(s)·T(m)⁻¹, solved as T(m)ᵀ·Xᵀ = T(s)ᵀ.
* **sensor displacement**: T(Δs) = T(m)⁻¹·T(Δ)·T(m), solved as T(m)·X = T(Δ)·T(m).
* **mounted bearing**: the landmark in the sensor frame, q = (T(p)·T(m))⁻¹·(xl, yl, 1)
  (solved), and θ = atan2(qy, qx): no sensor position, no subtraction of headings.
* **bearing prediction**: the landmark at d·(cos θ, sin θ) in the robot frame before the
  move, mapped into the frame after it, q = T(Δ)⁻¹·(d cos θ, d sin θ, 1) (solved), and
  θ' = atan2(qy, qx): not the paper's atan2(d sin θ − Δy, d cos θ − Δx) − Δψ.
"""

import casadi as ca
import numpy as np


def _se2(x, y, angle):
    """Homogeneous 3×3 matrix of the pose (x, y, angle)."""
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s, x), ca.horzcat(s, c, y), ca.horzcat(0, 0, 1))


def _matrix(pose):
    return _se2(pose[0], pose[1], pose[2])


def _pose_of(matrix):
    """(x, y, ψ) read from a homogeneous matrix, ψ = atan2(T10, T00) in (−π, π]."""
    return ca.vertcat(matrix[0, 2], matrix[1, 2], ca.atan2(matrix[1, 0], matrix[0, 0]))


def _row_major(matrix):
    return ca.reshape(matrix.T, matrix.numel(), 1)


def _jacobian(value, argument):
    return _row_major(ca.jacobian(value, argument))


def _build(name, inputs, outputs):
    symbols = [ca.SX.sym(input_name, size) for input_name, size in inputs.items()]
    values = outputs(*symbols)
    return ca.Function(name, symbols, list(values.values()), list(inputs), list(values))


def build_sensor_pose():
    def outputs(pose, mount):
        sensor = _pose_of(_matrix(pose) @ _matrix(mount))
        return {"sensor_pose": sensor, "jacobian": _jacobian(sensor, pose)}

    return _build("sensor_pose", {"pose": 3, "mount": 3}, outputs)


def build_robot_pose():
    def outputs(sensor_pose, mount):
        robot = _pose_of(ca.solve(_matrix(mount).T, _matrix(sensor_pose).T).T)
        return {"pose": robot, "jacobian": _jacobian(robot, sensor_pose)}

    return _build("robot_pose", {"sensor_pose": 3, "mount": 3}, outputs)


def build_mounted_bearing():
    def outputs(pose, landmark, mount):
        seen = ca.solve(_matrix(pose) @ _matrix(mount), ca.vertcat(landmark[0], landmark[1], 1))
        bearing = ca.atan2(seen[1], seen[0])
        return {"bearing": bearing, "jacobian": _jacobian(bearing, pose)}

    return _build("mounted_bearing", {"pose": 3, "landmark": 2, "mount": 3}, outputs)


def build_sensor_displacement():
    def outputs(delta, mount):
        moved = _matrix(delta) @ _matrix(mount)
        displacement = _pose_of(ca.solve(_matrix(mount), moved))
        return {"sensor_delta": displacement, "jacobian": _jacobian(displacement, delta)}

    return _build("sensor_displacement", {"delta": 3, "mount": 3}, outputs)


def build_bearing_prediction():
    def outputs(bearing, distance, delta):
        landmark = ca.vertcat(distance * ca.cos(bearing), distance * ca.sin(bearing), 1)
        seen = ca.solve(_matrix(delta), landmark)
        predicted = ca.atan2(seen[1], seen[0])
        return {
            "bearing_next": predicted,
            "bearing_jacobian": _jacobian(predicted, bearing),
            "distance_jacobian": _jacobian(predicted, distance),
            "noise_jacobian": _jacobian(predicted, delta),
        }

    return _build("bearing_prediction", {"bearing": 1, "distance": 1, "delta": 3}, outputs)


MODELS = {
    "sensor_pose": build_sensor_pose,
    "robot_pose": build_robot_pose,
    "sensor_displacement": build_sensor_displacement,
    "mounted_bearing": build_mounted_bearing,
    "bearing_prediction": build_bearing_prediction,
}
"""{generated function name: builder() -> casadi.Function}; casadi_models.py merges them."""

OUTPUTS = {
    "sensor_pose": {"sensor_pose": "pose", "jacobian": "scaled"},
    "robot_pose": {"pose": "pose", "jacobian": "scaled"},
    "sensor_displacement": {"sensor_delta": "pose", "jacobian": "scaled"},
    "mounted_bearing": {"bearing": "angle", "jacobian": "scaled"},
    "bearing_prediction": {
        "bearing_next": "angle",
        "bearing_jacobian": "scaled",
        "distance_jacobian": "absolute",
        "noise_jacobian": "scaled",
    },
}
"""{function: {output: metric}} (casadi_models' POSE, ANGLE, SCALED, ABSOLUTE): ∂θ'/∂d is a
single entry ≈ (Δ across the landmark's direction)/d², which passes through 0 where the
robot moves along that direction, so it is compared in rad/m, not relative to itself."""

REFERENCES = {
    "sensor_pose": {"sensor_pose": "SE(2) product T(p)·T(m)", "jacobian": "AD of that product"},
    "robot_pose": {"pose": "SE(2) T(s)·T(m)⁻¹, solved", "jacobian": "AD of that product"},
    "mounted_bearing": {
        "bearing": "atan2 of the landmark in the sensor frame (T(p)·T(m) solved)",
        "jacobian": "AD of that atan2",
    },
    "sensor_displacement": {
        "sensor_delta": "SE(2) T(m)⁻¹·T(Δ)·T(m), solved",
        "jacobian": "AD of that product",
    },
    "bearing_prediction": {
        "bearing_next": "atan2 of the landmark mapped into the moved frame (solved)",
        "bearing_jacobian": "AD of that atan2",
        "distance_jacobian": "AD of that atan2",
        "noise_jacobian": "AD of that atan2",
    },
}
"""{function: {output: the independent reference}} (verify row names)."""

TOLERANCES = {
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
"""{function: {output: tolerance}} on sample_inputs, in the units of OUTPUTS' metrics.

Measured, the worst over 3 × 20 000 samples (seeds 0-2): poses and displacements ≤ 9e-16
and their Jacobians ≤ 4e-16 (a handful of flops, no conditioning: 1e-14 is the pose_compose
tolerance); the bearing prediction ≤ 9e-16 (d ≥ 0.5 m, |Δ| ≲ 0.2 m); the mounted bearing
2.7e-15 rad and 3e-15 for its row, the rounding of positions up to ~15 m divided by a
landmark as close as 0.5 m, hence 3e-14."""


def sample_inputs(name, rng, n):
    """Inputs (n, size) in the model's input order on which TOLERANCES hold.

    Mount: mx, my ~ U[±0.5] m, mψ ~ U[±π]. Poses (robot or sensor): x, y ~ U[±5] m,
    ψ ~ U[±π]. Mounted bearing: the landmark 0.5 to 10 m from the sensor in any direction.
    Sensor displacement: Δ ~ N(0, 0.3²) (turns up
    to ~1 rad). Bearing prediction: θ ~ U[±π] plus a random multiple of 2π (unwrapped
    input), d ~ U[0.5, 10] m, Δ ~ N(0, 0.05²) (the moved landmark stays ≥ 0.3 m away)."""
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
    if name == "bearing_prediction":
        bearing = rng.uniform(-np.pi, np.pi, (n, 1)) + 2 * np.pi * rng.integers(-2, 3, (n, 1))
        return [bearing, rng.uniform(0.5, 10.0, (n, 1)), rng.normal(0.0, 0.05, (n, 3))]
    raise KeyError(name)
