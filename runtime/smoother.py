"""Fixed-interval Rauch–Tung–Striebel smoothing of a pose filter's recorded steps.

A StepLog holds a filter's run as entries, one per prediction: the state x_i = (pose, c)
before it (c the up to MAX_CALIBRATION calibration states, ``count`` of them in use) with
its joint covariance P_i, and the prediction's terms: Δ_i (at the filter's c), Σ_i,
D_i = ∂Δ/∂c and the states' random walk Q_c,i. Between entries i and i + 1 of a track (a
segment): pose' = pose ⊕ Δ_i (+ D_i (c − c_i)), c' = c (+ walk), then the updates since. A
segment's last entry (its end) has no prediction after it. With the generated pose_compose
kernel's F = ∂(pose ⊕ Δ)/∂pose and G = ∂(pose ⊕ Δ)/∂Δ, vectorized over the entries, the
backward pass (the extended RTS smoother: Rauch, Tung & Striebel 1965; Särkkä 2013,
Bayesian Filtering and Smoothing, Alg. 9.1 / 9.3) is

    F_a = [[F, G D], [0, I]],   Q_a = [[G Σ Gᵀ, 0], [0, Q_c]]
    x⁻ = (pose ⊕ Δ, c),   P⁻ = F_a P Fₐᵀ + Q_a,   C = P F_aᵀ (P⁻)⁻¹
    x^s_i = x_i + C (x^s_{i+1} − x⁻),   P^s_i = P_i + C (P^s_{i+1} − P⁻) Cᵀ

from the segment's end (x^s = x, P^s = P) back to its start; the heading residual is
wrapped to (−π, π]. States beyond an entry's count stand in as independent unit variances
with F_a = I and Q_a = 0 there (C is the identity on them and couples them to nothing), so
calibration states appended within a track (set_calibration: independent of the pose, at
their prior) smooth exactly; they are zero in the output.
"""

import numpy as np

from ..generated.py import registry
from ..generated.py._helpers import _wrap_angle_float
from .triangulation import wrap_angle

POSE = 3
CALIBRATION = 3
"""The calibration states an entry can hold (the filters' MAX_CALIBRATION)."""
STATE = POSE + CALIBRATION

CHUNK = 4096
"""Entries by which a StepLog grows, and the backward pass's block of vectorized entries."""

ROW = (
    ("pose", (POSE,)),
    ("pose_covariance", (POSE, POSE)),
    ("calibration", (CALIBRATION,)),
    ("calibration_covariance", (CALIBRATION, CALIBRATION)),
    ("cross", (POSE, CALIBRATION)),
    ("delta", (3,)),
    ("sigma", (3, 3)),
    ("jacobian", (3, CALIBRATION)),
    ("walk", (CALIBRATION, CALIBRATION)),
)
"""An entry's float64 row, in order (63 floats): the pose and its covariance, c, Pc and
cov(pose, c) (padded to 3 × 3), Δ, Σ, D (padded) and Q_c (padded)."""
_OFFSETS = {}
_width = 0
for _name, _shape in ROW:
    _OFFSETS[_name] = (_width, _shape)
    _width += int(np.prod(_shape))
WIDTH = _width
_ENTRY_COLUMNS = (
    ("values", (WIDTH,), np.float64),
    ("count", (), np.int8),
    ("last", (), np.bool_),
    ("segment", (), np.int32),
)
_MEASUREMENT_COLUMNS = (
    ("entry", (), np.int64),
    ("landmark", (2,), np.float64),
    ("bearing", (), np.float64),
    ("variance", (), np.float64),
)


def _bytes(columns):
    return sum(int(np.prod(shape, dtype=int)) * np.dtype(dtype).itemsize for _, shape, dtype in columns)


BYTES_PER_ENTRY = _bytes(_ENTRY_COLUMNS)
"""Bytes a StepLog holds per entry (510: 63 float64, the count, the last-entry flag, the segment)."""
BYTES_PER_MEASUREMENT = _bytes(_MEASUREMENT_COLUMNS)
"""Bytes a StepLog holds per fused detection (40)."""

_ZEROS_3, _ZEROS_9 = (0.0,) * 3, (0.0,) * 9
_pose_compose = registry.kernel("pose_compose")


def joint_floats(pose, covariance, calibration=None):
    """An entry's state in the filters' float layout: (pose 3, covariance 9, count, c 3,
    Pc 9, cov(pose, c) 9), the calibration blocks padded to 3 × 3 (as the filters'
    calibration API); calibration (c (k,), Pc (k, k), cov(pose, c) (3, k)) or None."""
    pose, covariance = np.asarray(pose, dtype=float), np.asarray(covariance, dtype=float)
    if pose.shape != (3,) or covariance.shape != (3, 3):
        raise ValueError(
            f"an entry's pose must have shape (3,) and its covariance (3, 3), got {pose.shape}, {covariance.shape}"
        )
    pose, covariance = pose.tolist(), covariance.reshape(9).tolist()
    if calibration is None:
        return pose, covariance, 0, _ZEROS_3, _ZEROS_9, _ZEROS_9
    values, calibration_covariance, cross = (np.asarray(v, dtype=float) for v in calibration)
    count = len(values)
    if count > CALIBRATION or calibration_covariance.shape != (count, count) or cross.shape != (3, count):
        raise ValueError(
            f"calibration must be (c (k,), Pc (k, k), cov(pose, c) (3, k)) with k <= {CALIBRATION}, "
            f"got shapes {values.shape}, {calibration_covariance.shape}, {cross.shape}"
        )
    pad = [0.0] * (CALIBRATION - count)
    padded_covariance = [x for row in calibration_covariance.tolist() for x in row + pad] + pad * CALIBRATION
    padded_cross = [x for row in cross.tolist() for x in row + pad]
    return pose, covariance, count, values.tolist() + pad, padded_covariance, padded_cross


def padded_floats(matrix, rows, columns):
    """A (rows, columns) matrix (rows, columns <= 3) as the 9 floats of a row-major 3 × 3
    with zeros around it (None: zeros)."""
    if matrix is None:
        return _ZEROS_9
    padded = np.zeros((3, 3))
    padded[:rows, :columns] = np.reshape(matrix, (rows, columns))
    return padded.reshape(9).tolist()


class _Columns:
    """Named arrays of one length, grown by CHUNK rows; ``view(name)`` the rows so far."""

    def __init__(self, columns):
        self.size = 0
        self.arrays = {name: np.zeros((0,) + shape, dtype) for name, shape, dtype in columns}

    def append(self):
        """The index of a new row (zeros)."""
        i = self.size
        if i == len(next(iter(self.arrays.values()))):
            for name, array in self.arrays.items():
                grown = np.zeros((len(array) + CHUNK,) + array.shape[1:], array.dtype)
                grown[:i] = array
                self.arrays[name] = grown
        self.size = i + 1
        return i

    def view(self, name):
        return self.arrays[name][: self.size]

    @property
    def nbytes(self):
        return sum(array.nbytes for array in self.arrays.values())


class StepLog:
    """A filter's recorded steps and the detections it fused: arrays grown by CHUNK rows
    (BYTES_PER_ENTRY per entry, BYTES_PER_MEASUREMENT per detection). ``step`` appends a
    state and the prediction that follows it, ``end`` a segment's last state,
    ``measurement`` a detection fused into the state of the next entry. The entries' ROW
    fields (``pose`` (n, 3), ..., ``walk`` (n, 3, 3): views of their float64 rows),
    ``count``, ``last``, ``segment``, and the detections' ``entry``, ``landmark``,
    ``bearing``, ``variance`` are the rows so far; ``states()`` and ``covariances()`` the
    joint x and P; ``mount`` the sensor's pose in the robot frame (the detections' bearings
    are the sensor's)."""

    def __init__(self, mount=(0.0, 0.0, 0.0)):
        self.mount = tuple(float(v) for v in mount)
        self._segment = 0
        self._entries = _Columns(_ENTRY_COLUMNS)
        self._measurements = _Columns(_MEASUREMENT_COLUMNS)

    def __len__(self):
        return self._entries.size

    def __getattr__(self, name):
        entries = self.__dict__.get("_entries")
        if entries is not None and name in _OFFSETS:
            return self._field(name, 0, entries.size)
        for columns in (entries, self.__dict__.get("_measurements")):
            if columns is not None and name in columns.arrays:
                return columns.view(name)
        raise AttributeError(name)

    def _field(self, name, start, stop):
        """Entries start..stop−1 of a ROW field (a view)."""
        offset, shape = _OFFSETS[name]
        return self._entries.arrays["values"][start:stop, offset : offset + int(np.prod(shape))].reshape((-1,) + shape)

    def states(self, start=0, stop=None):
        """x = (pose, c) (m, STATE) of entries start..stop−1 (all: None)."""
        stop = len(self) if stop is None else stop
        return np.concatenate([self._field("pose", start, stop), self._field("calibration", start, stop)], axis=1)

    def covariances(self, start=0, stop=None):
        """The joint covariances [[P, C], [Cᵀ, Pc]] (m, STATE, STATE) of entries start..stop−1."""
        stop = len(self) if stop is None else stop
        cross = self._field("cross", start, stop)
        top = np.concatenate([self._field("pose_covariance", start, stop), cross], axis=2)
        bottom = np.concatenate([np.swapaxes(cross, 1, 2), self._field("calibration_covariance", start, stop)], axis=2)
        return np.concatenate([top, bottom], axis=1)

    @property
    def segments(self):
        """How many segments have ended."""
        return self._segment

    @property
    def nbytes(self):
        """Bytes held by the arrays (their capacity)."""
        return self._entries.nbytes + self._measurements.nbytes

    def step(self, state, delta, sigma, jacobian=_ZEROS_9, walk=_ZEROS_9):
        """An entry: the state before a prediction (joint_floats' layout) and the
        prediction's Δ (3 floats), Σ (9), D and Q_c (9 each, padded 3 × 3; zeros: an
        uncalibrated prediction)."""
        return self._append(state, list(delta) + list(sigma) + list(jacobian) + list(walk), False)

    def end(self, state):
        """A segment's last entry (no prediction after it); the next entry starts a new one."""
        i = self._append(state, [0.0] * 30, True)
        self._segment += 1
        return i

    def _append(self, state, prediction, last):
        pose, covariance, count, values, calibration_covariance, cross = state
        row = [*pose, *covariance, *values, *calibration_covariance, *cross, *prediction]
        if len(row) != WIDTH or not 0 <= count <= CALIBRATION:
            raise ValueError(
                f"step log entry {len(self)}: expected pose 3, covariance 9, count <= {CALIBRATION}, c 3, Pc 9, "
                f"cross 9, delta 3, sigma 9, jacobian 9, walk 9 floats, got {len(row)} floats and count {count!r}"
            )
        i = self._entries.append()
        arrays = self._entries.arrays
        try:
            arrays["values"][i] = row
        except (TypeError, ValueError) as error:
            self._entries.size = i
            raise ValueError(f"step log entry {i}: {error}") from None
        arrays["count"][i] = count
        arrays["last"][i] = last
        arrays["segment"][i] = self._segment
        return i

    def measurement(self, landmark, bearing, variance):
        """A detection of the landmark at (x, y) (m), bearing (rad, sensor frame), variance
        (rad²), fused into the state the next entry holds."""
        k = self._measurements.append()
        arrays = self._measurements.arrays
        arrays["entry"][k] = len(self)
        arrays["landmark"][k] = landmark
        arrays["bearing"][k] = bearing
        arrays["variance"][k] = variance
        return k


def check(log):
    """The log's entries well formed: finite, and every segment closed by an end entry
    (ValueError naming the first bad entry)."""
    n = len(log)
    if n and not log.last[-1]:
        raise ValueError(f"step log entry {n - 1} is a prediction with no state after it (its segment has no end)")
    for name, _ in ROW:
        bad = ~np.isfinite(getattr(log, name).reshape(n, -1)).all(axis=1)
        if bad.any():
            raise ValueError(f"step log entry {int(np.argmax(bad))}: {name} is not finite")
    entry = log.entry
    if len(entry) and (entry.max() >= n or (np.diff(entry) < 0).any()):
        raise ValueError(f"step log detections must belong to entries in order (0..{n - 1}), got entry {entry.max()}")


def _transition(log, start, stop):
    """(x⁻, P⁻, C, x, P) of the predictions of entries start..stop−1, vectorized: pose_compose's
    F and G, the augmented F_a and Q_a; the unused states zero in x and unit variances in P."""
    used = _used(log.count[start:stop])
    state = log.states(start, stop) * used
    covariance = log.covariances(start, stop) * (used[:, :, None] & used[:, None, :])
    diagonal = np.arange(POSE, STATE)
    covariance[:, diagonal, diagonal] += ~used[:, POSE:]
    moved, f, g = _pose_compose(state[:, :POSE], log.delta[start:stop])
    calibrated = used[:, None, POSE:]
    m = stop - start
    fa = np.zeros((m, STATE, STATE))
    fa[:, :POSE, :POSE] = f
    fa[:, :POSE, POSE:] = g @ (log.jacobian[start:stop] * calibrated)
    fa[:, diagonal, diagonal] = 1.0
    qa = np.zeros((m, STATE, STATE))
    qa[:, :POSE, :POSE] = g @ log.sigma[start:stop] @ np.swapaxes(g, 1, 2)
    qa[:, POSE:, POSE:] = log.walk[start:stop] * calibrated * np.swapaxes(calibrated, 1, 2)
    predicted = fa @ covariance @ np.swapaxes(fa, 1, 2) + qa
    predicted = 0.5 * (predicted + np.swapaxes(predicted, 1, 2))
    cross = fa @ covariance  # F_a P: Cᵀ = (P⁻)⁻¹ F_a P (P and P⁻ symmetric)
    try:
        gain = np.swapaxes(np.linalg.solve(predicted, cross), 1, 2)
    except np.linalg.LinAlgError:  # a singular P⁻ (no noise where P is singular): the least-squares gain
        gain = np.swapaxes(np.linalg.pinv(predicted, hermitian=True) @ cross, 1, 2)
    mean = state.copy()
    mean[:, :POSE] = moved
    return mean, predicted, gain, state, covariance


def _used(count):
    """(n, STATE) bool: the pose and the first ``count`` calibration states of each entry."""
    return np.concatenate([np.ones((len(count), POSE), bool), np.arange(CALIBRATION)[None, :] < count[:, None]], axis=1)


def rts(log):
    """The smoothed states (n, STATE) and covariances (n, STATE, STATE) of a StepLog's
    entries (states beyond each entry's count zero); ValueError for a malformed log."""
    check(log)
    n = len(log)
    smoothed = log.states()
    smoothed_covariance = log.covariances()
    ends = log.last
    stop = n - 1  # entries stop.. are done; the last entry is an end
    while stop > 0:
        start = max(stop - CHUNK, 0)
        mean, predicted, gain, states, covariance = _transition(log, start, stop)
        for j in range(stop - start - 1, -1, -1):
            i = start + j
            if ends[i]:
                continue
            residual = smoothed[i + 1] - mean[j]
            residual[2] = _wrap_angle_float(float(residual[2]))
            c = gain[j]
            smoothed[i] = states[j] + c @ residual
            smoothed_covariance[i] = covariance[j] + c @ (smoothed_covariance[i + 1] - predicted[j]) @ c.T
        stop = start
    used = _used(log.count)
    smoothed *= used
    smoothed_covariance *= used[:, :, None] & used[:, None, :]
    smoothed[:, 2] = wrap_angle(smoothed[:, 2])
    return smoothed, smoothed_covariance
