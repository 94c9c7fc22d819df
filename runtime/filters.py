"""The angular-state EKF (Font-Llagunes & Batlle 2009) and the pose-state EKF baseline.

Both take the same calls:

    ekf.predict(delta, delta_covariance)      # body-frame (Δx, Δy, Δψ), its 3×3 covariance or diagonal
    accepted = ekf.update(landmark, bearing)  # landmark index (or id), measured bearing (rad)
    ekf.update(landmark, bearing, sigma)      # with this detection's own standard deviation
    ekf.pose, ekf.pose_covariance             # (3,), (3, 3) at the current time

Angles are wrapped to (−π, π] (states and innovations), the covariance update is in
Joseph form and symmetrized, and an optional Mahalanobis gate (χ² with one degree of
freedom at ``gate_probability``) rejects a bearing without touching the state: update
then returns False. Bad input raises ValueError naming the argument and leaves the filter
exactly as it was (bearings or pose, covariance and ``last_nis``): a landmark index that is
not an integer in range, a bearing or delta that is not a finite real number (bool and
strings are refused), an angle (bearing, Δψ, initial heading) beyond MAX_ANGLE, a
covariance that is not finite, symmetric and positive semidefinite, a bearing_sigma whose
square is not a positive normal float, a gate_probability outside (0, 1), and a step whose
result would overflow or leave the covariance indefinite beyond rounding (numbers that
span more than double precision). SingularGeometryError (a ValueError) is raised where the
geometry, not the input, is at fault.
"""

import itertools
import math

import numpy as np

from ..generated.py import registry
from ..generated.py._helpers import _wrap_angle_float
from .mount import ZERO_MOUNT, checked_mount, is_zero, robot_pose_floats, sensor_displacement_floats, sensor_pose_floats
from .triangulation import DEFAULT_EPSILON, MAX_ANGLE, distinct_landmarks, layout_scale, wrap_angle
from .validation import finite_array, positive_scalar, real_array, real_scalar

# MAX_ANGLE (runtime.triangulation) is also the largest |bearing|, |Δψ| and |initial
# heading| the filters take: angles may be unwrapped, but the spacing of doubles at 1e16
# is 2 rad, so such an angle cannot be wrapped (wrap_angle(1e16) is 2.0).


_angular_state_predict = registry.kernel("angular_state_predict")
_bearing_to_landmark = registry.kernel("bearing_to_landmark")
_pose_compose = registry.kernel("pose_compose")
_triangulate_with_jacobian = registry.kernel("triangulate_with_jacobian")

# The per-step calls use the scalar backend (plain floats): NumPy's per-call overhead on
# 3-element arrays was almost all of a step's cost (issue #14).
_angular_state_predict_scalar = registry.scalar_kernel("angular_state_predict")
_bearing_to_landmark_scalar = registry.scalar_kernel("bearing_to_landmark")
_mounted_bearing_scalar = registry.scalar_kernel("mounted_bearing")
_pose_compose_scalar = registry.scalar_kernel("pose_compose")
_triangulate_with_jacobian_scalar = registry.scalar_kernel("triangulate_with_jacobian")
_isfinite = math.isfinite


def _all_finite(values):
    """True when every float of a flat sequence is finite."""
    return all(map(_isfinite, values))


def _product(a, p):
    """A P of flat row-major 3×3 float sequences (each entry summed k = 0, 1, 2)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = p
    return (
        a0 * p0 + a1 * p3 + a2 * p6, a0 * p1 + a1 * p4 + a2 * p7, a0 * p2 + a1 * p5 + a2 * p8,
        a3 * p0 + a4 * p3 + a5 * p6, a3 * p1 + a4 * p4 + a5 * p7, a3 * p2 + a4 * p5 + a5 * p8,
        a6 * p0 + a7 * p3 + a8 * p6, a6 * p1 + a7 * p4 + a8 * p7, a6 * p2 + a7 * p5 + a8 * p8,
    )  # fmt: skip


def _sandwich(a, p):
    """A P Aᵀ of flat row-major 3×3 float sequences, P symmetric, as a flat list: (A P)
    once, then each pair i <= j once and mirrored, exactly symmetric (the C filter's
    ekf_sandwich, the same operations in the same order)."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = _product(a, p)
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    c01, c02 = m0 * a3 + m1 * a4 + m2 * a5, m0 * a6 + m1 * a7 + m2 * a8
    c12 = m3 * a6 + m4 * a7 + m5 * a8
    return [
        m0 * a0 + m1 * a1 + m2 * a2, c01, c02,
        c01, m3 * a3 + m4 * a4 + m5 * a5, c12,
        c02, c12, m6 * a6 + m7 * a7 + m8 * a8,
    ]  # fmt: skip


def _propagated(f, p, g, sigma):
    """F P Fᵀ + G Σ Gᵀ, exactly symmetric, flat (the C's ekf_sandwich + ekf_add_sandwich)."""
    return [x + y for x, y in zip(_sandwich(f, p), _sandwich(g, sigma))]


def _symmetrized_flat(m):
    """0.5 (M + Mᵀ) off the diagonal of a flat 3×3 (the C's ekf_symmetrize)."""
    a01, a02, a12 = 0.5 * (m[1] + m[3]), 0.5 * (m[2] + m[6]), 0.5 * (m[5] + m[7])
    return [m[0], a01, a02, a01, m[4], a12, a02, a12, m[8]]


def _joseph_flat(p, k, h, variance):
    """(I − K hᵀ) P (I − K hᵀ)ᵀ + R K Kᵀ, symmetrized, flat (K, h 3-vectors): every
    entry of both products, as the C's ekf_pose_update."""
    k0, k1, k2 = k
    h0, h1, h2 = h
    a = (
        1.0 - k0 * h0, 0.0 - k0 * h1, 0.0 - k0 * h2,
        0.0 - k1 * h0, 1.0 - k1 * h1, 0.0 - k1 * h2,
        0.0 - k2 * h0, 0.0 - k2 * h1, 1.0 - k2 * h2,
    )  # fmt: skip
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = _product(a, p)
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    return _symmetrized_flat([
        m0 * a0 + m1 * a1 + m2 * a2 + variance * (k0 * k0), m0 * a3 + m1 * a4 + m2 * a5 + variance * (k0 * k1),
        m0 * a6 + m1 * a7 + m2 * a8 + variance * (k0 * k2), m3 * a0 + m4 * a1 + m5 * a2 + variance * (k1 * k0),
        m3 * a3 + m4 * a4 + m5 * a5 + variance * (k1 * k1), m3 * a6 + m4 * a7 + m5 * a8 + variance * (k1 * k2),
        m6 * a0 + m7 * a1 + m8 * a2 + variance * (k2 * k0), m6 * a3 + m7 * a4 + m8 * a5 + variance * (k2 * k1),
        m6 * a6 + m7 * a7 + m8 * a8 + variance * (k2 * k2),
    ])  # fmt: skip


def _joseph_unit(p, k, i, variance):
    """The Joseph form for h = e_i in its rank-one steps, as the C's ekf_update: M = P − K
    P[i, :], M − M[:, i] Kᵀ + R K Kᵀ, symmetrized, flat."""
    row = p[3 * i : 3 * i + 3]
    m = [p[3 * r + c] - k[r] * row[c] for r in range(3) for c in range(3)]
    return _symmetrized_flat(
        [m[3 * r + c] - m[3 * r + i] * k[c] + variance * (k[r] * k[c]) for r in range(3) for c in range(3)]
    )


def _div(x, y):
    """x / y of floats, IEEE inf or NaN for y = 0 (where Python raises), as NumPy does."""
    if y != 0.0:
        return x / y
    with np.errstate(all="ignore"):
        return float(np.float64(x) / np.float64(y))


def _matrix(flat):
    return np.array(flat).reshape(3, 3)


def _fast_vector(value, size):
    """value as a list of ``size`` finite Python floats when it plainly is one (a float64
    array of that shape, or a list or tuple of floats and ints), else None: the full
    checks then run and name what is wrong."""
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
    return values if _all_finite(values) else None


def _fast_delta_covariance(value):
    """delta_covariance as a flat list when it is plainly valid (a float64 (3,) diagonal of
    non-negative variances, or a (3, 3) float64 matrix, exactly symmetric, whose LDLᵀ
    pivots are positive), else None: _delta_covariance then checks it and names the fault."""
    if type(value) is not np.ndarray or value.dtype != np.float64:
        return None
    if value.shape == (3,):
        d0, d1, d2 = value.tolist()
        if not (_isfinite(d0) and _isfinite(d1) and _isfinite(d2) and d0 >= 0.0 and d1 >= 0.0 and d2 >= 0.0):
            return None
        return [d0, 0.0, 0.0, 0.0, d1, 0.0, 0.0, 0.0, d2]
    if value.shape != (3, 3):
        return None
    m = value.reshape(9).tolist()
    if not _all_finite(m) or m[1] != m[3] or m[2] != m[6] or m[5] != m[7]:
        return None
    if m[1] == 0.0 and m[2] == 0.0 and m[5] == 0.0:
        return m if m[0] >= 0.0 and m[4] >= 0.0 and m[8] >= 0.0 else None
    d0 = m[0]
    if not d0 > 0.0:
        return None
    l10, l20 = m[1] / d0, m[2] / d0
    d1 = m[4] - l10 * m[1]
    if not d1 > 0.0:
        return None
    l21 = (m[5] - l20 * m[1]) / d1
    return m if m[8] - l20 * m[2] - l21 * l21 * d1 > 0.0 else None


class SingularGeometryError(ValueError):
    """The bearings cannot be triangulated: the robot is on or near the circle through
    the landmarks (|D| <= epsilon·ℓ², ℓ the largest landmark gap; see
    runtime.triangulation.DEFAULT_EPSILON). The angular-state filter raises it only for a
    start there (or on a landmark) and for bearings set from outside onto the circle: its
    own steps go to pose mode near the circle instead (AngularStateEKF)."""


def _vector(name, value, size):
    array = finite_array(name, real_array(name, value, (size,)))
    if array.ndim != 1:
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    return array


def _angle(name, value):
    """An angle entry already known to be finite: refuse one beyond MAX_ANGLE."""
    if abs(value) > MAX_ANGLE:
        raise ValueError(
            f"{name} must be at most {MAX_ANGLE:g} rad in magnitude, got {value!r}: "
            "an angle that large has lost the precision to be wrapped"
        )
    return value


def _wrappable(what, angles):
    """Refuse a step that would move an angle beyond MAX_ANGLE before wrapping it (a gain
    times innovation that large means the covariance has lost all meaning for an angle;
    wrapping it would give garbage, not even in (−π, π])."""
    largest = max(abs(float(a)) for a in angles) if len(angles) else 0.0
    if any(a != a for a in angles):
        largest = math.nan
    if not largest <= MAX_ANGLE:
        raise ValueError(
            f"{what} would move an angle to {largest:.3g} rad, beyond MAX_ANGLE: the covariance "
            "is too large for a linear update of an angle; the filter is unchanged"
        )


def _finite_result(what, *arrays):
    """Refuse a step whose result overflowed (the filter is left unchanged)."""
    if not all(_all_finite(a) if type(a) is list else np.isfinite(a).all() for a in arrays):
        raise ValueError(
            f"{what} would make the state or its covariance overflow (not finite); the filter is unchanged"
        )


def _still_psd(what, matrix, tolerance=1e-9):
    """Refuse a step whose (symmetric, finite, 3×3) covariance came out indefinite beyond
    rounding: the LDLᵀ pivots of m / max|m| + tolerance·I must be positive, which holds
    when the lowest eigenvalue is above −tolerance × max|m_ij| (the C filter's input test).
    It fails only when the numbers span more than double precision (a 1e150 covariance
    meeting a 1e-6 bearing variance)."""
    flat = matrix.reshape(9).tolist() if isinstance(matrix, np.ndarray) else matrix
    scale = max(map(abs, flat))
    if scale == 0.0:
        return
    a00, a01, a02, _, a11, a12, _, _, a22 = flat
    a00, a01, a02, a11, a12, a22 = a00 / scale, a01 / scale, a02 / scale, a11 / scale, a12 / scale, a22 / scale
    d0 = a00 + tolerance
    ok = d0 > 0.0
    if ok:
        l10, l20 = a01 / d0, a02 / d0
        d1 = a11 + tolerance - l10 * a01
        ok = d1 > 0.0
        if ok:
            l21 = (a12 - l20 * a01) / d1
            ok = a22 + tolerance - l20 * a02 - l21 * l21 * d1 > 0.0
    if not ok:
        raise ValueError(
            f"{what} would leave the covariance indefinite (an eigenvalue below "
            f"-{tolerance:g} x its largest entry {scale:.3g}): its numbers span more than "
            "double precision; the filter is unchanged"
        )


def _symmetrized(matrix):
    """0.5 (M + Mᵀ): removes the rounding asymmetry of a covariance product."""
    return 0.5 * (matrix + matrix.T)


def _covariance(name, value, size, tolerance=1e-9):
    """A finite symmetric positive semidefinite (size, size) matrix, symmetrized."""
    matrix = finite_array(name, real_array(name, value, (size, size)))
    if matrix.ndim != 2:
        raise ValueError(f"{name} must have shape ({size}, {size}), got {matrix.shape}")
    scale = max(float(np.abs(matrix).max()), np.finfo(float).tiny)
    normalized = matrix / scale  # entries up to 1: nothing below can overflow
    asymmetry = float(np.abs(normalized - normalized.T).max())
    if asymmetry > tolerance:
        raise ValueError(f"{name} must be symmetric, got an asymmetry of {asymmetry * scale:.3g}")
    lowest = float(np.linalg.eigvalsh(_symmetrized(normalized))[0])
    if lowest < -tolerance:
        raise ValueError(f"{name} must be positive semidefinite, got an eigenvalue of {lowest * scale:.3g}")
    return 0.5 * matrix + 0.5 * matrix.T


def _delta_covariance(value):
    """delta_covariance as a 3×3 matrix or as its diagonal (3,) of variances."""
    try:
        shape = np.shape(value)
    except Exception:  # ragged: let _covariance name it
        shape = None
    if shape == (3,):
        diagonal = finite_array("delta_covariance", real_array("delta_covariance", value, (3,)))
        if (diagonal < 0).any():
            raise ValueError(
                f"delta_covariance given as a diagonal must be non-negative variances, got {diagonal.tolist()}"
            )
        return np.diag(diagonal)
    return _covariance("delta_covariance", value, 3)


def _landmark_ids(value, count):
    """landmark_ids as a tuple of distinct ints (one per landmark), or None."""
    if value is None:
        return None
    try:
        ids = list(value)
    except TypeError:
        raise ValueError(f"landmark_ids must be a sequence of {count} integers, got {value!r}") from None
    if len(ids) != count:
        raise ValueError(f"landmark_ids must have one id per landmark ({count}), got {len(ids)}")
    checked = [_integral_id(identifier, f"landmark_ids[{k}]") for k, identifier in enumerate(ids)]
    if len(set(checked)) != count:
        duplicate = next(i for i in checked if checked.count(i) > 1)
        raise ValueError(f"landmark_ids must be distinct, got {duplicate} twice")
    return tuple(checked)


def _integral_id(value, what="landmark id"):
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


def _landmarks(value):
    landmarks = finite_array("landmarks", real_array("landmarks", value, (2,)))
    if landmarks.ndim != 2 or landmarks.shape[0] < 1:
        raise ValueError(f"landmarks must have shape (n, 2), got {landmarks.shape}")
    return landmarks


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
    from .consistency import chi2_quantile

    return chi2_quantile(value, 1)


def _joseph(covariance, gain, h_row, variance):
    """(I − K H) P (I − K H)ᵀ + K R Kᵀ, symmetrized."""
    a = np.eye(len(gain)) - np.outer(gain, h_row)
    updated = a @ covariance @ a.T + variance * np.outer(gain, gain)
    return _symmetrized(updated)


def _backend_class(cls, backend, name):
    """The class __new__ makes for ``backend``: cls itself for "python", the C-backed
    subclass ``name`` of runtime/cfilter.py for "c" (whose __init__ then runs)."""
    if backend == "python":
        return cls
    if backend != "c":
        raise ValueError(f'backend must be "python" or "c", got {backend!r}')
    from . import cfilter

    target = getattr(cfilter, name)
    if not issubclass(target, cls):
        raise ValueError(f'backend="c" makes a {name}, not a {cls.__name__}')
    return target


class _BearingFilter:
    """What both filters share: landmarks, bearing noise, the gate, argument checks."""

    def __init__(self, landmarks, bearing_sigma, gate_probability, epsilon, landmark_ids=None, mount=ZERO_MOUNT):
        self.landmarks = _landmarks(landmarks)
        self.mount = checked_mount(mount)
        self._mounted = not is_zero(self.mount)
        self._landmark_rows = [tuple(row) for row in self.landmarks.tolist()]
        self.bearing_variance = self._variance("bearing_sigma", bearing_sigma)
        self.landmark_ids = _landmark_ids(landmark_ids, len(self.landmarks))
        self._index_of_id = None if self.landmark_ids is None else {i: k for k, i in enumerate(self.landmark_ids)}
        self.gate_probability = gate_probability
        self._gate = gate_threshold(gate_probability)
        self.epsilon = positive_scalar("epsilon", epsilon)
        self.last_nis = None  # normalized innovation squared of the last update

    @staticmethod
    def _variance(name, sigma):
        """sigma² for a positive sigma whose square is a positive normal float."""
        value = positive_scalar(name, sigma)
        variance = value * value  # a float product: inf, not OverflowError
        if not np.finfo(float).tiny <= variance < np.inf:
            raise ValueError(
                f"{name} must have a square that is a positive normal float "
                f"(about 1.5e-154 to 1.3e154 rad), got {sigma!r}"
            )
        return variance

    def _detection_variance(self, sigma):
        return self.bearing_variance if sigma is None else self._variance("sigma", sigma)

    def _landmark_index(self, landmark):
        if type(landmark) is int and self._index_of_id is None and 0 <= landmark < len(self._landmark_rows):
            return landmark
        if self._index_of_id is not None:
            identifier = _integral_id(landmark)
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

    def _bearing(self, bearing):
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
        return _angle("bearing", value)

    def _delta(self, delta):
        delta = _vector("delta", delta, 3)
        _angle("delta[2] (the heading change)", float(delta[2]))
        return delta

    def _delta_floats(self, delta):
        """delta as a list of 3 floats (the checks of _delta)."""
        values = _fast_vector(delta, 3)
        if values is None or not -MAX_ANGLE <= values[2] <= MAX_ANGLE:
            values = self._delta(delta).tolist()
        return values

    @staticmethod
    def _sigma_floats(delta_covariance):
        """delta_covariance as a flat list of 9 floats (the checks of _delta_covariance)."""
        values = _fast_delta_covariance(delta_covariance)
        if values is None:
            values = _delta_covariance(delta_covariance).reshape(9).tolist()
        return values

    def _start_pose(self, pose):
        pose = _vector("pose", pose, 3).copy()
        _angle("pose[2] (the heading)", float(pose[2]))
        pose[2] = wrap_angle(pose[2])
        return pose

    def _to_sensor(self, pose, covariance):
        """(s = p ⊕ mount, Js C Jsᵀ) of a robot pose (3,) and covariance (3, 3)."""
        if not self._mounted:
            return pose, covariance
        sensor, jacobian = sensor_pose_floats(pose.tolist(), self.mount)
        transformed = _sandwich(jacobian, covariance.reshape(9).tolist())
        _finite_result("the start through the mount", list(sensor), transformed)
        return np.array(sensor), _matrix(transformed)

    def _to_robot(self, sensor, covariance):
        """(p = s ⊕ mount⁻¹, Jr C Jrᵀ), copies, of a sensor pose and its covariance."""
        if not self._mounted:
            return sensor.copy(), covariance.copy()
        robot, jacobian = robot_pose_floats(sensor.tolist(), self.mount)
        return np.array(robot), _matrix(_symmetrized_flat(_sandwich(jacobian, covariance.reshape(9).tolist())))

    def _sensor_delta(self, delta, sigma):
        """(Δ' = mount⁻¹ ⊕ Δ ⊕ mount, A Σ Aᵀ) of flat float lists: the sensor's displacement."""
        if not self._mounted:
            return delta, sigma
        moved, jacobian = sensor_displacement_floats(delta, self.mount)
        return list(moved), _sandwich(jacobian, sigma)

    def _nis(self, innovation, innovation_variance):
        """(nis, gated out?) without touching the filter."""
        nis = _div(innovation * innovation, innovation_variance)
        return nis, self._gate is not None and nis > self._gate


BEARING_MODE = "bearings"
POSE_MODE = "pose"

DEFAULT_CIRCLE_MARGIN = (4.0, 8.0)
"""(enter, leave) of the angular-state filter's pose mode, in standard deviations of the
distance to the circle through the landmarks (see AngularStateEKF)."""


def _circle_form(flat_landmarks):
    """(x1, y1, α, β, γ) of g(p) = α u_x + β u_y + γ |u|², u = p − landmark 1: zero exactly on
    the circle through the three landmarks (their line when collinear), the determinant
    | u, |u|² ; b', |b'|² ; c', |c'|² | with b', c' landmarks 2 and 3 relative to landmark 1."""
    x1, y1, x2, y2, x3, y3 = (float(v) for v in flat_landmarks)
    bx, by, cx, cy = x2 - x1, y2 - y1, x3 - x1, y3 - y1
    b2, c2 = bx * bx + by * by, cx * cx + cy * cy
    return x1, y1, by * c2 - cy * b2, cx * b2 - bx * c2, bx * cy - by * cx


def _circle_terms(form, pose, covariance):
    """(g, ∂g/∂x, ∂g/∂y, ∇gᵀ C ∇g) of the circle form(s) (x1, y1, α, β, γ) at the pose: floats
    for one form, arrays for _triplet_circle_forms' (the same operations either way)."""
    x1, y1, alpha, beta, gamma = form
    ux, uy = float(pose[0]) - x1, float(pose[1]) - y1
    g = alpha * ux + beta * uy + gamma * (ux * ux + uy * uy)
    gx, gy = alpha + 2.0 * gamma * ux, beta + 2.0 * gamma * uy
    c00, c01, c11 = float(covariance[0, 0]), float(covariance[0, 1]), float(covariance[1, 1])
    return g, gx, gy, gx * gx * c00 + 2.0 * gx * gy * c01 + gy * gy * c11


def _clear_of_circle(form, pose, covariance, margin, jacobian=None, bearing_variance=0.0):
    """True when the pose is more than ``margin`` standard deviations from the circle
    through the landmarks, to first order: g² > margin² ∇gᵀ C ∇g (C the position covariance).

    With the triangulation's ``jacobian`` J (flat 3×3) the standard deviation is the
    smaller of the pose covariance's and that of one triangulation of the sensor's own
    noise, σ² J Jᵀ: the test is then of the geometry, not of a large covariance alone. A
    start 0.3 m off, far from the circle in what the bearings resolve, keeps the angular
    state (where it converges; pose mode is the pose EKF, which does not)."""
    g, gx, gy, spread = _circle_terms(form, pose, covariance)
    if jacobian is not None:
        j0, j1, j2, j3, j4, j5 = jacobian[:6]
        t00, t01, t11 = j0 * j0 + j1 * j1 + j2 * j2, j0 * j3 + j1 * j4 + j2 * j5, j3 * j3 + j4 * j4 + j5 * j5
        sensor = bearing_variance * (gx * gx * t00 + 2.0 * gx * gy * t01 + gy * gy * t11)
        if sensor < spread:
            spread = sensor
    return bool(g * g > margin * margin * spread)  # Python floats: inf on overflow, no warning


def _triplet_circle_forms(landmarks):
    """(indices (m, 3), x1, y1, α, β, γ (m,)) of _circle_form for every triplet i < j < k
    of the landmarks (n, 2), in itertools.combinations order, the same operations."""
    indices = np.array(list(itertools.combinations(range(len(landmarks)), 3)), dtype=np.intp)
    points = landmarks[indices]
    x1, y1 = points[:, 0, 0], points[:, 0, 1]
    bx, by = points[:, 1, 0] - x1, points[:, 1, 1] - y1
    cx, cy = points[:, 2, 0] - x1, points[:, 2, 1] - y1
    b2, c2 = bx * bx + by * by, cx * cx + cy * cy
    return indices, (x1, y1, by * c2 - cy * b2, cx * b2 - bx * c2, bx * cy - by * cx)


def _circle_ratios(forms, pose, covariance):
    """g² / (∇gᵀ C ∇g) of every triplet's circle form at the pose: the squared number of
    standard deviations (first order) from each triplet's circle (+inf for a zero spread)."""
    g, _, _, spread = _circle_terms(forms, pose, covariance)
    with np.errstate(all="ignore"):
        ratio = (g * g) / spread
    return np.where(np.isnan(ratio), -np.inf, ratio)


class _Basis:
    """One triplet of landmarks (indices i < j < k) as the angular state's basis: its
    points, the flat layout the generated kernels take, the singular threshold ε·ℓ² and
    the circle form."""

    def __init__(self, landmarks, indices, epsilon):
        self.indices = tuple(int(i) for i in indices)
        self.points = landmarks[list(self.indices)]
        self.flat = self.points.reshape(6)
        self.flat_list = self.flat.tolist()
        self.threshold = float(layout_scale(self.flat)) * epsilon
        self.circle = _circle_form(self.flat)


class AngularStateEKF(_BearingFilter):
    """EKF whose state is a vector of bearings θ (paper, Section 4), over any n >= 3
    mapped landmarks.

    The state is the bearings of a *basis*, three of the landmarks (``basis``, their
    indices), measured in the sensor frame from the laser's position (``mount`` is the
    laser's pose in the robot frame; the robot pose stays the estimated and reported
    pose). Odometry propagates the basis bearings (θi' = atan2(di sinθi − Δy', di cosθi
    − Δx') − Δψ', di from triangulating θ, Δ' = mount⁻¹ ⊕ Δ ⊕ mount the displacement of
    the sensor); a detection of a basis landmark is the linear measurement z = θi + noise;
    a detection of any other landmark j is the bearing of j from the triangulated sensor
    pose, with H = h_j J (J the triangulation Jacobian). The pose at any time is the
    triangulation of θ, carried to the robot through the mount; its covariance J P Jᵀ.
    With three landmarks the basis is all of them and the filter is the paper's.

    The bearings stop determining the pose near the circle through the basis landmarks
    (J grows like 1/distance). After every step the filter measures, to first order, how
    many standard deviations of the pose covariance the pose is from that circle; below
    ``circle_margin[1]`` it switches to the triplet farthest from its own circle in
    those units, if that one is farther (θ' = bearings of the pose to the new basis,
    P' = H' (J P Jᵀ) H'ᵀ: an exact state transformation, the covariance through its
    Jacobian). When no triplet is clear, it runs in *pose mode* (``mode == "pose"``,
    ``degraded`` True): its state is the sensor pose and its covariance, propagated by
    pose ⊕ Δ' and updated with the nonlinear bearing, as PoseEKF does. It enters pose
    mode when a step would leave the pose less than ``circle_margin[0]`` standard
    deviations from the basis circle, or would leave bearings that cannot be triangulated
    (|D| <= epsilon·ℓ², or no consistent pose): that step is taken in pose mode from the
    triangulated start instead. It leaves pose mode for the best triplet (θ = bearings of
    the pose, P = H C Hᵀ) once the pose is more than ``circle_margin[1]`` standard
    deviations from that triplet's circle. In pose mode ``bearings`` and
    ``bearing_covariance`` are those of the pose (H C Hᵀ, singular on the circle), and
    ``pose``, ``pose_covariance`` the state itself: they never raise.
    """

    def __new__(cls, *args, backend="python", **kwargs):
        return object.__new__(_backend_class(cls, backend, "CAngularStateEKF"))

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
        backend="python",
    ):
        """backend "python" (this class) or "c": the C filter through runtime/cfilter.py
        (CAngularStateEKF; the same results to rounding and the same errors, needs a C
        compiler, at most 32 landmarks)."""
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon, landmark_ids, mount)
        count = len(self.landmarks)
        if count < 3:
            raise ValueError(f"AngularStateEKF needs at least 3 landmarks, got {count}")
        if not distinct_landmarks(self.landmarks):
            raise ValueError("landmarks must be distinct: two of them coincide")
        try:
            enter, leave = (real_scalar("circle_margin", m) for m in circle_margin)
        except (TypeError, ValueError):
            raise ValueError(f"circle_margin must be two numbers (enter, leave), got {circle_margin!r}") from None
        if not (np.isfinite(leave) and 0.0 <= enter <= leave):
            raise ValueError(f"circle_margin must be finite with 0 <= enter <= leave, got {circle_margin!r}")
        self.circle_margin = (enter, leave)
        self._bases = {}
        self._triplets = _triplet_circle_forms(self.landmarks) if count > 3 else None
        self.switches = 0  # how many times the basis changed
        pose = self._start_pose(pose)
        covariance = _covariance("pose_covariance", pose_covariance, 3)
        pose, covariance = self._to_sensor(pose, covariance)
        self._set_basis(self._best_basis(pose, covariance))
        with np.errstate(all="ignore"):
            bearings, h = _bearing_to_landmark(pose, self._basis.points)
            if not (np.isfinite(bearings).all() and np.isfinite(h).all()):
                raise SingularGeometryError("the start pose is on a landmark: its bearing is undefined")
            h = h.reshape(3, 3)
            transformed = h @ covariance @ h.T
        if not np.isfinite(transformed).all():
            raise ValueError("pose_covariance is too large: H P Hᵀ (the bearing covariance) overflows")
        self._bearings = bearings
        self._covariance = _symmetrized(transformed)
        self._mode, self._pose, self._pose_covariance = BEARING_MODE, None, None
        triangulated = self._triangulated(self._bearings, self._covariance)
        if triangulated is None:  # refuse a singular start, with the reason
            self._raise_singular()
        if not self._clear(self._basis.circle, triangulated, enter):
            self._mode, self._pose, self._pose_covariance = POSE_MODE, pose, covariance

    @property
    def bearings(self):
        """The state θ (3,) of the basis landmarks, in the sensor frame, wrapped to (−π, π]
        (in pose mode, the bearings of the pose)."""
        return self._bearings.copy()

    @property
    def bearing_covariance(self):
        """The state covariance P (3, 3) (in pose mode H C Hᵀ)."""
        return self._covariance.copy()

    @property
    def basis(self):
        """The indices (i, j, k) of the three landmarks whose bearings are the state."""
        return self._basis.indices

    @property
    def mode(self):
        """The mode: "bearings" (the angular state) or "pose" (near the singular circle)."""
        return self._mode

    @property
    def degraded(self):
        """True in pose mode."""
        return self._mode == POSE_MODE

    def _basis_of(self, indices):
        """The _Basis of a triplet, made once per filter."""
        basis = self._bases.get(indices)
        if basis is None:
            basis = self._bases[indices] = _Basis(self.landmarks, indices, self.epsilon)
        return basis

    def _set_basis(self, indices):
        self._basis = self._basis_of(indices)
        self._last_triangulation = None

    def _best_basis(self, pose, covariance):
        """The triplet whose circle is the most standard deviations from the pose (the
        first in combinations order among equals); (0, 1, 2) for three landmarks."""
        if self._triplets is None:
            return (0, 1, 2)
        indices, forms = self._triplets
        return tuple(int(i) for i in indices[int(np.argmax(_circle_ratios(forms, pose, covariance)))])

    def _bearings_of(self, pose, covariance, basis=None):
        """(θ, H C Hᵀ) of a sensor pose and its covariance for the basis landmarks."""
        basis = basis or self._basis
        with np.errstate(all="ignore"):
            bearings, h = _bearing_to_landmark(pose, basis.points)
            h = h.reshape(3, 3)
            return bearings, _symmetrized(h @ covariance @ h.T)

    def _singular(self, reliability):
        """|D| <= epsilon·ℓ² (true for NaN), as runtime.triangulate flags a row."""
        return not (reliability * self._basis.threshold < 1.0)

    def _clear(self, form, triangulated, margin, pose=None, covariance=None):
        """_clear_of_circle of a triangulation (pose, covariance, J), or of another pose and
        covariance with that triangulation's J."""
        if pose is None:
            pose, covariance = triangulated[0], triangulated[1]
        return _clear_of_circle(form, pose, covariance, margin, triangulated[2], self.bearing_variance)

    def _triangulated(self, bearings, covariance):
        """(sensor pose, J P Jᵀ, J flat) of bearings, or None when they are singular or it
        overflows (the last result is kept: a pose read after a step does not triangulate
        again)."""
        cached = self._last_triangulation
        if cached is not None and cached[0] is bearings and cached[1] is covariance:
            return cached[2]
        result = self._triangulate(bearings, covariance)
        self._last_triangulation = (bearings, covariance, result)
        return result

    def _triangulate(self, bearings, covariance):
        pose, jacobian, reliability = _triangulate_with_jacobian_scalar(bearings.tolist(), self._basis.flat_list)
        if self._singular(reliability) or not (_all_finite(jacobian) and _all_finite(pose)):
            return None
        pose_covariance = _sandwich(jacobian, covariance.reshape(9).tolist())
        if not _all_finite(pose_covariance):
            return None
        return np.array(pose), _matrix(_symmetrized_flat(pose_covariance)), jacobian

    def _raise_singular(self):
        with np.errstate(all="ignore"):
            _, jacobian, reliability = _triangulate_with_jacobian(self._bearings, self._basis.flat)
        if self._singular(reliability) or not np.isfinite(jacobian).all():
            raise SingularGeometryError(
                f"the bearings are singular to triangulate (1/|D| = {float(reliability):.3g}): "
                "the robot is on or near the circle through the landmarks"
            )
        raise SingularGeometryError(
            "the pose covariance J P Jᵀ overflows: the geometry is too ill-conditioned to report a pose"
        )

    def _pose_state(self):
        """The sensor pose and its covariance the pose-mode steps start from (None: singular)."""
        if self._mode == POSE_MODE:
            return self._pose, self._pose_covariance
        return self._triangulated(self._bearings, self._covariance)

    def _commit_pose(self, what, pose, covariance):
        """Commit a pose-mode result: back to the angular state, in the best basis, when
        clear of its circle."""
        indices = self._best_basis(pose, covariance)
        basis = self._basis_of(indices)
        bearings, transformed = self._bearings_of(pose, covariance, basis)
        _finite_result(what, pose, covariance, bearings, transformed)
        _still_psd(what, transformed)  # the bearing covariance H C Hᵀ kept beside the pose
        previous = self._basis
        self._set_basis(indices)
        mode = POSE_MODE
        back = self._triangulated(bearings, transformed)
        leave = self.circle_margin[1]
        if (
            back is not None
            and self._clear(basis.circle, back, leave, pose, covariance)
            and self._clear(basis.circle, back, leave)
        ):
            mode = BEARING_MODE
        if basis is not previous:
            self.switches += 1
        self._bearings, self._covariance = bearings, transformed
        if mode == BEARING_MODE:
            self._mode, self._pose, self._pose_covariance = BEARING_MODE, None, None
        else:
            self._mode, self._pose, self._pose_covariance = POSE_MODE, pose, covariance

    def _angular_ok(self, bearings, covariance):
        """An angular result that may be kept: triangulable and clear of the circle."""
        triangulated = self._triangulated(bearings, covariance)
        return triangulated is not None and self._clear(self._basis.circle, triangulated, self.circle_margin[0])

    def _commit_bearings(self, bearings, covariance):
        """Commit an angular result, then switch the basis if its circle is nearer than
        circle_margin[1] standard deviations and another triplet's is farther."""
        self._bearings, self._covariance = bearings, covariance
        if self._triplets is None:
            return
        triangulated = self._triangulated(bearings, covariance)  # _angular_ok triangulated them
        if self._clear(self._basis.circle, triangulated, self.circle_margin[1]):
            return
        pose, pose_covariance = triangulated[0], triangulated[1]
        indices = self._best_basis(pose, pose_covariance)
        if indices == self._basis.indices:
            return
        basis = self._basis_of(indices)
        switched, transformed = self._bearings_of(pose, pose_covariance, basis)
        if not (_all_finite(switched.tolist()) and np.isfinite(transformed).all()):
            return  # keep the basis; the next step goes to pose mode if it must
        previous = self._basis
        self._set_basis(indices)
        if self._triangulated(switched, transformed) is None:
            self._set_basis(previous.indices)
            return
        self._bearings, self._covariance = switched, transformed
        self.switches += 1

    def predict(self, delta, delta_covariance):
        """θ ← f(θ, Δ'), P ← F P Fᵀ + G Σ' Gᵀ with Δ' = mount⁻¹ ⊕ Δ ⊕ mount and Σ' its
        covariance; in pose mode pose ← pose ⊕ Δ'.

        delta is the robot's body-frame displacement, delta_covariance Σ_Δ (3, 3) or its
        diagonal (3,)."""
        self._predict_floats(self._delta_floats(delta), self._sigma_floats(delta_covariance))

    def _predict_floats(self, delta, sigma):
        """predict on arguments already checked: delta 3 finite floats (|Δψ| < π), sigma the
        9 floats of a symmetric PSD Σ_Δ (runtime.localizer makes them so)."""
        delta, sigma = self._sensor_delta(delta, sigma)
        reliability = math.nan
        if self._mode == BEARING_MODE:
            bearings, f, g, reliability = _angular_state_predict_scalar(
                self._bearings.tolist(), self._basis.flat_list, delta
            )
            ok = not self._singular(reliability) and (_all_finite(f) and _all_finite(bearings) and _all_finite(g))
            if ok:
                covariance = _propagated(f, self._covariance.reshape(9).tolist(), g, sigma)
                ok = _all_finite(covariance)
            if ok:
                _still_psd("predict", covariance)
                bearings, covariance = np.array(bearings), _matrix(covariance)
                if self._angular_ok(bearings, covariance):
                    self._commit_bearings(bearings, covariance)
                    return
        start = self._pose_state()
        if start is None:  # only a state set from outside: the filter keeps the bearings
            raise SingularGeometryError(
                f"cannot predict: the bearings are singular to triangulate (1/|D| = {float(reliability):.3g})"
            )
        pose, f, g = _pose_compose_scalar(start[0].tolist(), delta)
        covariance = _propagated(f, start[1].reshape(9).tolist(), g, sigma)
        _finite_result("predict", list(pose), covariance)
        _still_psd("predict", covariance)
        self._commit_pose("predict", np.array(pose), _matrix(covariance))

    def _basis_update(self, k, z, noise):
        """The linear update of basis bearing k: (bearings, covariance, nis), bearings None
        when gated out."""
        state, p = self._bearings.tolist(), self._covariance.reshape(9).tolist()
        innovation = _wrap_angle_float(z - state[k])
        variance = p[4 * k] + noise
        nis, gated_out = self._nis(innovation, variance)
        if gated_out:
            return None, None, nis
        gain = [_div(p[3 * j + k], variance) for j in range(3)]
        moved = [b + g * innovation for b, g in zip(state, gain)]
        _wrappable("update", moved)
        bearings = [_wrap_angle_float(m) for m in moved]
        covariance = _joseph_unit(p, gain, k, noise)
        return bearings, covariance, nis

    def _derived_update(self, i, z, noise):
        """The update of the bearing of landmark i outside the basis, h(θ) = bearing of i
        from the triangulated sensor pose, H = h_i J: (bearings, covariance, nis)."""
        triangulated = self._triangulated(self._bearings, self._covariance)
        if triangulated is None:
            self._raise_singular()
        predicted, h_row = _bearing_to_landmark_scalar(triangulated[0].tolist(), self._landmark_rows[i])
        if not (_isfinite(predicted) and _all_finite(h_row)):
            raise SingularGeometryError(f"the sensor is at landmark {i}: its bearing is undefined")
        j = triangulated[2]
        h = [h_row[0] * j[c] + h_row[1] * j[3 + c] + h_row[2] * j[6 + c] for c in range(3)]
        state, p = self._bearings.tolist(), self._covariance.reshape(9).tolist()
        innovation = _wrap_angle_float(z - predicted)
        ph = [p[3 * r] * h[0] + p[3 * r + 1] * h[1] + p[3 * r + 2] * h[2] for r in range(3)]
        variance = h[0] * ph[0] + h[1] * ph[1] + h[2] * ph[2] + noise
        _finite_result("update", [variance])
        nis, gated_out = self._nis(innovation, variance)
        if gated_out:
            return None, None, nis
        gain = [_div(x, variance) for x in ph]
        moved = [b + g * innovation for b, g in zip(state, gain)]
        _wrappable("update", moved)
        bearings = [_wrap_angle_float(m) for m in moved]
        covariance = _joseph_flat(p, gain, h, noise)
        return bearings, covariance, nis

    def update(self, landmark, bearing, sigma=None):
        """Fuse a detection of a landmark at bearing z (sensor frame). Returns False when
        gated out.

        landmark is an index, or an id when the filter has landmark_ids; sigma (rad) is
        this detection's standard deviation, the filter's bearing_sigma when None. A basis
        landmark is the linear z = θk + noise (H = e_kᵀ), any other the bearing from the
        triangulated pose. In pose mode, or when the angular update would leave the
        bearings near the circle or inconsistent, the detection is fused as PoseEKF does
        (nonlinear bearing)."""
        i = self._landmark_index(landmark)
        z = self._bearing(bearing)
        noise = self._detection_variance(sigma)
        if self._mode == BEARING_MODE:
            indices = self._basis.indices
            if i in indices:
                bearings, covariance, nis = self._basis_update(indices.index(i), z, noise)
            else:
                bearings, covariance, nis = self._derived_update(i, z, noise)
            if bearings is None:
                self.last_nis = nis
                return False
            _finite_result("update", bearings, covariance)
            _still_psd("update", covariance)
            bearings, covariance = np.array(bearings), _matrix(covariance)
            start = None
            if not self._angular_ok(bearings, covariance):
                start = self._triangulated(self._bearings, self._covariance)
            if start is None:  # clear of the circle (or a start set from outside)
                self._commit_bearings(bearings, covariance)
                self.last_nis = nis
                return True
        else:
            start = (self._pose, self._pose_covariance)
        pose, covariance, nis = _pose_update(self, start[0], start[1], i, z, noise)
        if pose is None:
            self.last_nis = nis
            return False
        self._commit_pose("update", pose, covariance)
        self.last_nis = nis
        return True

    def pose_and_covariance(self):
        """(robot pose (3,), covariance (3, 3)): the triangulated state's (J P Jᵀ) or the
        pose mode's, carried from the sensor to the robot through the mount."""
        if self._mode == POSE_MODE:
            return self._to_robot(self._pose, self._pose_covariance)
        triangulated = self._triangulated(self._bearings, self._covariance)
        if triangulated is None:
            self._raise_singular()
        return self._to_robot(triangulated[0], triangulated[1])

    @property
    def pose(self):
        return self.pose_and_covariance()[0]

    @property
    def pose_covariance(self):
        return self.pose_and_covariance()[1]


def _pose_update(ekf, pose, covariance, i, z, noise, mount=None):
    """The pose EKF's bearing update of (pose, covariance): (pose, covariance, nis), pose
    None when gated out. With a mount the pose is the robot's and the bearing is measured
    from the sensor at pose ⊕ mount (the generated mounted_bearing); without, the pose is
    the sensor's.
    Raises as the filters do (nothing is committed here)."""
    pose = pose.tolist()
    p = covariance.reshape(9).tolist()
    if mount is None:
        predicted, h_row = _bearing_to_landmark_scalar(pose, ekf._landmark_rows[i])
    else:
        predicted, h_row = _mounted_bearing_scalar(pose, ekf._landmark_rows[i], mount)
    if not (_isfinite(predicted) and _all_finite(h_row)):
        raise SingularGeometryError(f"the sensor is at landmark {i}: its bearing is undefined")
    innovation = _wrap_angle_float(z - predicted)
    h0, h1, h2 = h_row
    ph = [p[0] * h0 + p[1] * h1 + p[2] * h2, p[3] * h0 + p[4] * h1 + p[5] * h2, p[6] * h0 + p[7] * h1 + p[8] * h2]
    variance = h0 * ph[0] + h1 * ph[1] + h2 * ph[2] + noise
    _finite_result("update", [variance])
    nis, gated_out = ekf._nis(innovation, variance)
    if gated_out:
        return None, None, nis
    gain = [_div(x, variance) for x in ph]
    moved = [x + k * innovation for x, k in zip(pose, gain)]
    _wrappable("update", moved[2:])
    moved[2] = _wrap_angle_float(moved[2])
    updated = _joseph_flat(p, gain, h_row, noise)
    _finite_result("update", moved, updated)
    _still_psd("update", updated)
    return np.array(moved), _matrix(updated), nis


class PoseEKF(_BearingFilter):
    """The standard EKF on the robot pose (x, y, ψ): pose' = pose ⊕ Δ, and the nonlinear
    bearing measurement θi = atan2(yi − sy, xi − sx) − (ψ + mψ) from the sensor at
    (sx, sy, ψ + mψ) = pose ⊕ mount. Any number of landmarks."""

    def __new__(cls, *args, backend="python", **kwargs):
        return object.__new__(_backend_class(cls, backend, "CPoseEKF"))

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
        backend="python",
    ):
        """backend "python" (this class) or "c": the C pose EKF through runtime/cfilter.py
        (CPoseEKF; the same results to rounding and the same errors, needs a C compiler, at
        most 32 landmarks)."""
        super().__init__(landmarks, bearing_sigma, gate_probability, epsilon, landmark_ids, mount)
        self._pose = self._start_pose(pose)
        self._covariance = _covariance("pose_covariance", pose_covariance, 3)

    def predict(self, delta, delta_covariance):
        """pose ← pose ⊕ Δ, P ← F P Fᵀ + G Σ_Δ Gᵀ (Σ_Δ (3, 3) or its diagonal (3,))."""
        self._predict_floats(self._delta_floats(delta), self._sigma_floats(delta_covariance))

    def _predict_floats(self, delta, sigma):
        """predict on arguments already checked (AngularStateEKF._predict_floats)."""
        pose, f, g = _pose_compose_scalar(self._pose.tolist(), delta)
        covariance = _propagated(f, self._covariance.reshape(9).tolist(), g, sigma)
        _finite_result("predict", list(pose), covariance)
        _still_psd("predict", covariance)
        self._pose = np.array(pose)
        self._covariance = _matrix(covariance)

    def update(self, landmark, bearing, sigma=None):
        """Fuse a bearing (sensor frame) to landmark i (an index, or an id when the filter
        has landmark_ids) through its Jacobian row, with standard deviation sigma (the
        filter's bearing_sigma when None). Returns False when gated out."""
        i = self._landmark_index(landmark)
        z = self._bearing(bearing)
        noise = self._detection_variance(sigma)
        mount = self.mount if self._mounted else None
        pose, covariance, nis = _pose_update(self, self._pose, self._covariance, i, z, noise, mount)
        self.last_nis = nis
        if pose is None:
            return False
        self._pose, self._covariance = pose, covariance
        return True

    @property
    def pose(self):
        return self._pose.copy()

    @property
    def pose_covariance(self):
        return self._covariance.copy()

    def pose_and_covariance(self):
        return self.pose, self.pose_covariance
