"""The odometry between detections: the [odometry] noise model and the interval splitter.

An odom row at t_k carries Δ, the displacement over (t_{k−1}, t_k]. Its covariance (body
frame) is the [odometry] model: with the constant twist ξ = log Δ (runtime.se2), the arc
length L = |(ξx, ξy)| and the turn |ξψ|, Σ = along·L·u uᵀ + cross·L·(I − u uᵀ) in (x, y)
(u the direction of travel), heading·|ξψ| + heading_per_second·(t_k − t_{k−1}) in ψ. A
detection at t in the interval splits it at s = (t − t_{k−1}) / (t_k − t_{k−1}): the part
exp(s ξ) with the model's covariance of its own length, turn and duration, then the rest.
The model is linear in length, turn and time, so the parts' variances add up to the whole
interval's, and the parts compose to Δ exactly. Detections before the first odom row are
taken with the robot still; the first odom row starts the clock (its displacement is
applied at its time).
"""

import numpy as np

from ...generated.py import registry
from ...generated.py.pose_filter import odometry_noise as _odometry_noise
from .. import se2


class OdometryNoise:
    """The [odometry] model (config.OdometryConfig): variances of an odom row's
    (dx, dy, dpsi) in the body frame, as the filter program computes them
    (derive/programs/odometry.py; the C filter's predict_odometry takes the same)."""

    __slots__ = ("variances",)

    def __init__(self, config):
        self.variances = (config.along, config.cross, config.heading, config.heading_per_second)

    def covariance(self, twist, dt):
        """Σ (3, 3) of a displacement with constant twist (a, b, c) over dt seconds."""
        return np.array(self.flat(float(twist[0]), float(twist[1]), float(twist[2]), dt)).reshape(3, 3)

    def flat(self, a, b, c, dt):
        """Σ of ``covariance`` as 9 Python floats, row by row, for floats a, b, c and dt."""
        return _odometry_noise((a, b, c), dt, self.variances)


def split_interval(delta, dt, fractions, noise):
    """The parts of an odometry interval cut at increasing fractions in [0, 1]:
    [(Δ_part (3,), Σ_part (3, 3), dt_part)], one more than the cuts. The parts compose to Δ
    (constant twist); a single part (no cuts) is Δ itself."""
    delta = tuple(float(v) for v in np.asarray(delta, dtype=float))
    return [
        (np.array(part), np.array(sigma).reshape(3, 3), share)
        for part, sigma, share in _split_floats(delta, float(dt), fractions, noise)
    ]


_log = registry.scalar_kernel("displacement_twist")


def _twist_floats(delta):
    """se2.log of a displacement (3 floats, |Δψ| < π) as 3 floats (se2.log_floats)."""
    return _log(delta)[0]


def _split_floats(delta, dt, fractions, noise):
    """split_interval on Python floats: [(Δ_part 3 floats, Σ_part 9 floats, dt_part)]."""
    a, b, c = _twist_floats(delta)
    if not len(fractions):
        return [(delta, noise.flat(a, b, c, dt), dt)]
    parts, previous = [], 0.0
    for s in list(fractions) + [1.0]:
        share = s - previous
        pa, pb, pc = a * share, b * share, c * share
        parts.append((se2.exp_floats(pa, pb, pc), noise.flat(pa, pb, pc, dt * share), dt * share))
        previous = s
    return parts


def _instants(pending):
    """For each pending detection (t, index, bearing, row), time-sorted: the list of the
    unidentified detections of its instant (the same time stamp: one camera image, one
    laser sweep's cluster), or None when it has an id or is alone in its instant."""
    instants, current = [], None
    for entry in pending:
        if entry[1] is not None:
            instants.append(None)
            continue
        if current is None or entry[0] != current[0][0]:
            current = []
        current.append(entry)
        instants.append(current)
    return [group if group is not None and len(group) > 1 else None for group in instants]


class IntervalSplitter:
    """Holds the detections released inside the odometry interval in progress; when the
    odom row that ends it comes, calls move(Δ_part 3 floats, Σ_part 9 floats, dt_part s) and
    detect(t, index, bearing, row, instant, entry) in time order: each detection after the
    part of the interval up to its time, with the unidentified detections of its instant
    (or None). ``start_time``: the log's first time (its first odom row, or an earlier
    detection)."""

    def __init__(self, noise, move, detect):
        self.noise = noise
        self._move = move
        self._detect = detect
        self._pending = []  # detections waiting for the odom row that ends their interval
        self._t_odom = None  # time of the last odom row
        self.start_time = None

    @property
    def clear(self):
        """The interval in progress holds no detection and the clock has started: the next
        odom row is one part, Δ itself with the model's covariance (``ran`` then)."""
        return not self._pending and self._t_odom is not None

    @property
    def time(self):
        """The last odom row's time (None before the first)."""
        return self._t_odom

    def ran(self, t):
        """Odom rows up to the one at t were taken whole (while ``clear``) by the caller."""
        self._t_odom = t

    def detection(self, t, index, bearing, row):
        """A detection released by the event queue (map index or None, bearing rad)."""
        self._pending.append((t, index, bearing, row))

    def odometry(self, t, delta):
        """The odom row ending the interval at t: Δ (3 floats) since the previous one."""
        pending = self._pending
        if not pending and self._t_odom is not None:  # no detection in the interval: one part
            dt = t - self._t_odom
            self._move(delta, self.noise.flat(*_twist_floats(delta), dt), dt)
            self._t_odom = t
            return
        if self.start_time is None:
            self.start_time = t if not pending else min(t, pending[0][0])
        if self._t_odom is None:  # the first odom row starts the clock
            for td, index, bearing, drow in pending:
                self._detect(td, index, bearing, drow)
            self._pending = []
            self._t_odom = t
            self._move(delta, self.noise.flat(*_twist_floats(delta), 0.0), 0.0)
            return
        start, dt = self._t_odom, t - self._t_odom  # a detection in the interval (else the first branch)
        fractions = [min(max((td - start) / dt, 0.0), 1.0) if dt > 0 else 1.0 for td, *_ in pending]
        parts = _split_floats(delta, dt, [s for s in fractions if s < 1.0], self.noise)
        instants = _instants(pending)
        k = 0  # the parts moved
        for j, (s, (td, index, bearing, drow)) in enumerate(zip(fractions, pending)):
            # a detection inside the interval after the part up to its cut, one at the
            # interval's end (its odom row's time) after all of it
            k = self._move_parts(parts, k, k + 1 if s < 1.0 else len(parts))
            self._detect(td, index, bearing, drow, instants[j], pending[j])
        self._move_parts(parts, k, len(parts))
        self._pending = []
        self._t_odom = t

    def _move_parts(self, parts, first, stop):
        """Move parts[first:stop] ((Δ, Σ, dt) each); returns stop."""
        for part, covariance, share in parts[first:stop]:
            self._move(part, covariance, share)
        return stop

    def finish(self):
        """The detections after the last odom row, taken with the robot still (at that row's
        time if they are earlier)."""
        pending = self._pending
        if pending:
            t_last = self._t_odom if self._t_odom is not None else pending[0][0]
            for t, index, bearing, row in pending:
                self._detect(max(t, t_last), index, bearing, row)
            self._pending = []
