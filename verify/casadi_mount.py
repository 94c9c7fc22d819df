"""Independent casadi models of the sensor mount (derive/mount.py) and of one landmark's
bearing prediction (derive/angular_state.py), written from the frames, not converted from
sympy, and their AD Jacobians (a block for verify/casadi_models.py's MODELS).

Every pose is its homogeneous SE(2) matrix T(x, y, ψ); composing is the matrix product,
inverting is ``ca.solve`` (a linear solve, not the closed-form inverse), and a heading is
read back from the matrix as atan2(T[1, 0], T[0, 0]) (so it is compared modulo 2π):

* **sensor displacement**: T(Δs) = T(m)⁻¹·T(Δ)·T(m), solved as T(m)·X = T(Δ)·T(m).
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
    "sensor_displacement": build_sensor_displacement,
    "bearing_prediction": build_bearing_prediction,
}
"""{generated function name: builder() -> casadi.Function}; casadi_models.py merges them."""

OUTPUTS = {
    "sensor_displacement": {"sensor_delta": "pose", "jacobian": "scaled"},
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
    "sensor_displacement": {"sensor_delta": 1e-14, "jacobian": 1e-14},
    "bearing_prediction": {
        "bearing_next": 1e-14,
        "bearing_jacobian": 1e-14,
        "distance_jacobian": 1e-14,
        "noise_jacobian": 1e-14,
    },
}
"""{function: {output: tolerance}} on sample_inputs (measured: see sample_inputs)."""


def sample_inputs(name, rng, n):
    """Inputs (n, size) in the model's input order on which TOLERANCES hold.

    Mount: mx, my ~ U[±0.5] m, mψ ~ U[±π]. Sensor displacement: Δ ~ N(0, 0.3²) (turns up
    to ~1 rad). Bearing prediction: θ ~ U[±π] plus a random multiple of 2π (unwrapped
    input), d ~ U[0.5, 10] m, Δ ~ N(0, 0.05²) (the moved landmark stays ≥ 0.3 m away)."""
    mount = np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    if name == "sensor_displacement":
        return [rng.normal(0.0, 0.3, (n, 3)), mount]
    if name == "bearing_prediction":
        bearing = rng.uniform(-np.pi, np.pi, (n, 1)) + 2 * np.pi * rng.integers(-2, 3, (n, 1))
        return [bearing, rng.uniform(0.5, 10.0, (n, 1)), rng.normal(0.0, 0.05, (n, 3))]
    raise KeyError(name)
