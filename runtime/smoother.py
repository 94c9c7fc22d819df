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

_ENTRY_FIELDS = (
    ("state", (STATE,), np.float64),
    ("covariance", (STATE, STATE), np.float64),
    ("delta", (3,), np.float64),
    ("sigma", (3, 3), np.float64),
    ("jacobian", (3, CALIBRATION), np.float64),
    ("walk", (CALIBRATION, CALIBRATION), np.float64),
    ("count", (), np.int8),
    ("last", (), np.bool_),
    ("segment", (), np.int32),
)
_MEASUREMENT_FIELDS = (
    ("entry", (), np.int64),
    ("landmark", (2,), np.float64),
    ("bearing", (), np.float64),
    ("variance", (), np.float64),
)


def _bytes(fields):
    return sum(int(np.prod(shape, dtype=int)) * np.dtype(dtype).itemsize for _, shape, dtype in fields)


BYTES_PER_ENTRY = _bytes(_ENTRY_FIELDS)
"""Bytes a StepLog holds per entry (582: 72 float64, the count, the last-entry flag, the segment)."""
BYTES_PER_MEASUREMENT = _bytes(_MEASUREMENT_FIELDS)
"""Bytes a StepLog holds per fused detection (40)."""

_pose_compose = registry.kernel("pose_compose")


class _Columns:
    """Named arrays of one length, grown by CHUNK rows; ``view(name)`` the rows so far."""

    def __init__(self, fields):
        self.size = 0
        self.arrays = {name: np.zeros((0,) + shape, dtype) for name, shape, dtype in fields}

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
    """A filter's recorded steps and the detections it fused: float64 arrays grown by
    CHUNK rows (BYTES_PER_ENTRY per entry, BYTES_PER_MEASUREMENT per detection). ``step``
    appends a state and the prediction that follows it, ``end`` a segment's last state,
    ``measurement`` a detection fused into the state of the next entry. The entries'
    arrays (``state``, ``covariance``, ``delta``, ``sigma``, ``jacobian``, ``walk``,
    ``count``, ``last``, ``segment``) and the detections' (``entry``, ``landmark``,
    ``bearing``, ``variance``) are views of the rows so far; ``mount`` the sensor's pose
    in the robot frame (the detections' bearings are the sensor's)."""

    def __init__(self, mount=(0.0, 0.0, 0.0)):
        self.mount = tuple(float(v) for v in mount)
        self._segment = 0
        self._entries = _Columns(_ENTRY_FIELDS)
        self._measurements = _Columns(_MEASUREMENT_FIELDS)

    def __len__(self):
        return self._entries.size

    def __getattr__(self, name):
        for columns in (self.__dict__.get("_entries"), self.__dict__.get("_measurements")):
            if columns is not None and name in columns.arrays:
                return columns.view(name)
        raise AttributeError(name)

    @property
    def segments(self):
        """How many segments have ended."""
        return self._segment

    @property
    def nbytes(self):
        """Bytes held by the arrays (their capacity)."""
        return self._entries.nbytes + self._measurements.nbytes

    def _next(self, pose, covariance, calibration):
        """The next entry's index, its state and covariance written: pose (3,), covariance
        (3, 3) and calibration (c (k,), Pc (k, k), cov(pose, c) (3, k)) or None."""
        count = 0 if calibration is None else len(calibration[0])
        if count > CALIBRATION:
            raise ValueError(f"at most {CALIBRATION} calibration states, got {count}")
        i = self._entries.append()
        arrays = self._entries.arrays
        state, joint = arrays["state"][i], arrays["covariance"][i]
        try:
            state[:POSE] = pose
            joint[:POSE, :POSE] = covariance
            if count:
                values, calibration_covariance, cross = calibration
                end = POSE + count
                state[POSE:end] = values
                joint[POSE:end, POSE:end] = calibration_covariance
                joint[:POSE, POSE:end] = cross
                joint[POSE:end, :POSE] = np.transpose(cross)
        except ValueError as error:
            self._entries.size = i
            raise ValueError(
                f"step log entry {i}: pose (3,), covariance (3, 3), calibration (c, Pc, cross): {error}"
            ) from None
        arrays["count"][i] = count
        arrays["segment"][i] = self._segment
        return i

    def step(self, pose, covariance, calibration, delta, sigma, jacobian=None, walk=None):
        """An entry: the state before a prediction (see _next) and the prediction's Δ (3,),
        Σ (3, 3), D (3, k) and Q_c (k, k) (None: an uncalibrated prediction)."""
        i = self._next(pose, covariance, calibration)
        arrays = self._entries.arrays
        count = arrays["count"][i]
        try:
            arrays["delta"][i] = delta
            arrays["sigma"][i] = np.reshape(sigma, (3, 3))
            if jacobian is not None:
                arrays["jacobian"][i, :, :count] = np.reshape(jacobian, (3, count))
            if walk is not None:
                arrays["walk"][i, :count, :count] = np.reshape(walk, (count, count))
        except ValueError as error:
            self._entries.size = i
            raise ValueError(
                f"step log entry {i}: delta (3,), sigma (3, 3), jacobian (3, {count}), walk: {error}"
            ) from None
        return i

    def end(self, pose, covariance, calibration):
        """A segment's last entry (no prediction after it); the next entry starts a new one."""
        i = self._next(pose, covariance, calibration)
        self._entries.arrays["last"][i] = True
        self._segment += 1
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
    for name in ("state", "covariance", "delta", "sigma", "jacobian", "walk"):
        bad = ~np.isfinite(getattr(log, name).reshape(n, -1)).all(axis=1)
        if bad.any():
            raise ValueError(f"step log entry {int(np.argmax(bad))}: {name} is not finite")
    entry = log.entry
    if len(entry) and (entry.max() >= n or (np.diff(entry) < 0).any()):
        raise ValueError(f"step log detections must belong to entries in order (0..{n - 1}), got entry {entry.max()}")


def _transition(log, start, stop):
    """(x⁻, P⁻, C) of the predictions of entries start..stop−1 (none an end), vectorized:
    pose_compose's F and G, the augmented F_a and Q_a, the unused states as unit variances."""
    state = log.state[start:stop]
    covariance = log.covariance[start:stop].copy()
    count = log.count[start:stop]
    unused = np.arange(CALIBRATION)[None, :] >= count[:, None]
    diagonal = np.arange(POSE, STATE)
    covariance[:, diagonal, diagonal] += unused
    moved, f, g = _pose_compose(state[:, :POSE], log.delta[start:stop])
    m = stop - start
    fa = np.zeros((m, STATE, STATE))
    fa[:, :POSE, :POSE] = f
    fa[:, :POSE, POSE:] = g @ log.jacobian[start:stop]
    fa[:, diagonal, diagonal] = 1.0
    qa = np.zeros((m, STATE, STATE))
    qa[:, :POSE, :POSE] = g @ log.sigma[start:stop] @ np.swapaxes(g, 1, 2)
    qa[:, POSE:, POSE:] = log.walk[start:stop]
    predicted = fa @ covariance @ np.swapaxes(fa, 1, 2) + qa
    predicted = 0.5 * (predicted + np.swapaxes(predicted, 1, 2))
    cross = fa @ covariance  # F_a P: Cᵀ = (P⁻)⁻¹ F_a P (P and P⁻ symmetric)
    try:
        gain = np.swapaxes(np.linalg.solve(predicted, cross), 1, 2)
    except np.linalg.LinAlgError:  # a singular P⁻ (no noise where P is singular): the least-squares gain
        gain = np.swapaxes(np.linalg.pinv(predicted, hermitian=True) @ cross, 1, 2)
    mean = state.copy()
    mean[:, :POSE] = moved
    return mean, predicted, gain, covariance


def rts(log):
    """The smoothed states (n, STATE) and covariances (n, STATE, STATE) of a StepLog's
    entries (states beyond each entry's count zero); ValueError for a malformed log."""
    check(log)
    n = len(log)
    smoothed = log.state.copy()
    smoothed_covariance = log.covariance.copy()
    ends = log.last
    stop = n - 1  # entries stop.. are done; the last entry is an end
    while stop > 0:
        start = max(stop - CHUNK, 0)
        mean, predicted, gain, covariance = _transition(log, start, stop)
        states = log.state[start:stop]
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
    unused = np.arange(CALIBRATION)[None, :] >= log.count[:, None]
    smoothed[:, POSE:][unused] = 0.0
    mask = np.concatenate([np.ones((n, POSE), bool), ~unused], axis=1)
    smoothed_covariance *= mask[:, :, None] & mask[:, None, :]
    smoothed[:, 2] = wrap_angle(smoothed[:, 2])
    return smoothed, smoothed_covariance
