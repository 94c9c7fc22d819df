"""A time-stamped localizer over either filter (issue #13): odometry rows and detections
with their own time stamps, late detections, unidentified reflectors, start-up and recovery.

    loc = Localizer(landmarks, ids, filter="angular", bearing_sigma=0.01, ...)
    loc.add_odometry(t, dx, dy, dpsi, row=12)     # body-frame displacement since the previous odom row
    loc.add_bearing(t, landmark_id_or_None, bearing, row=13)
    loc.finish()                                   # flush the latency buffer
    loc.trajectory                                 # [(t, pose or None, covariance or None, state)], one per odom row
    loc.counts                                     # dict of counts (docs/localize.md)

Time. Rows are buffered and processed in time order once the newest time stamp seen is
``latency`` seconds past them (buffer and replay): data in order, or out of order by at
most ``latency``, gives exactly the same operations as a plain predict/update loop over
the sorted rows. A row that would sort before one already processed (time going back by
more than the window), a row with a NaN, and a detection of an id not on the map are
"bad rows": with ``bad_rows="error"`` (the default) the first raises LocalizerError
naming the row; with ``"skip"`` each is skipped and counted (``skipped_late``,
``skipped_nonfinite``, ``skipped_unknown_id``). Nothing else is dropped.

Odometry. An odom row at t_k carries Δ, the displacement over (t_{k−1}, t_k]. Its
covariance (body frame) is the [odometry] model: with the constant twist ξ = log Δ
(runtime.se2), the arc length L = |(ξx, ξy)| and the turn |ξψ|,
Σ = along·L·u uᵀ + cross·L·(I − u uᵀ) in (x, y) (u the direction of travel), heading·|ξψ|
+ heading_per_second·(t_k − t_{k−1}) in ψ. A detection at t in the interval splits it at
s = (t − t_{k−1}) / (t_k − t_{k−1}): the part exp(s ξ) with the model's covariance of its
own length, turn and duration, then the rest. The model is linear in length, turn and
time, so the parts' variances add up to the whole interval's. Detections before the first
odom row are taken with the robot still; the first odom row starts the clock (its
displacement is applied at its time). ``odometry_delay`` (s, default 0) is added to every
odom row's time: odometry that reports commands the robot carries out later (MRCLAM's
v, ω lead its motion by about 0.2 s) or a clock offset between odometry and sensor; the
trajectory rows are at the shifted times.

Detections. With an id, the filter's update (its χ² gate may refuse it: ``gated``).
Without one, association (runtime.association.gate_candidates): the mapped landmarks in
view (sensor range, field of view) whose predicted bearing has the detection inside its
gate; exactly one is ``associated`` and fused, two or more are ``ambiguous`` and
refused, none is ``rejected`` (a spurious reflection). A detection the filter's
geometry cannot take (on a landmark) is counted ``singular``.

Start-up and recovery. Without an initial pose, or once the track is lost, the
localizer keeps the last ``startup_window`` seconds of detections with the odometry
between them and, at each detection, tries to find the pose now: with ids by
triangulating three detections of distinct landmarks (their bearings carried to the
current heading by the odometry) and Gauss-Newton over all of the window's detections;
without ids from the hypotheses of which mapped landmarks three detections saw,
verified against the others (association.pose_without_ids). The filter then starts there
with the solution's covariance plus the odometry's over the window. Lost: ``lost_after``
detections in a row refused (gated, rejected or ambiguous) with none accepted, or a mean
NIS over the last ``nis_window`` accepted detections above its 99.9 % χ² bound; counted
in ``lost``, then the start-up runs again (``initializations`` counts each start).
"""

import heapq
import math

import numpy as np

from . import se2
from .association import (
    compose_floats,
    gate_candidates,
    inverse_floats,
    joint_associations,
    pose_with_ids,
    pose_without_ids,
)
from .consistency import chi2_quantile
from .filters import AngularStateEKF, PoseEKF, SingularGeometryError, gate_threshold
from .mount import checked_mount

FILTERS = {"angular": AngularStateEKF, "pose": PoseEKF}

TRACKING = "tracking"
SEARCHING = "searching"

_DETECTION, _ODOM = 0, 1  # sort order at equal times: a detection at t_k belongs to (t_{k-1}, t_k]


WINDOW_DETECTIONS = 60
"""At most this many of the latest detections are kept for the start-up."""

ATTEMPT_EVERY = 3
"""Without ids the start-up is tried every this many detections (each try costs about
2730 hypotheses × the window for 15 landmarks)."""


class LocalizerError(ValueError):
    """A row the localizer cannot take (bad_rows="error"); the message names the row."""


class OdometryNoise:
    """The [odometry] model: variances of an odom row's (dx, dy, dpsi) in the body frame."""

    __slots__ = ("along", "cross", "heading", "heading_per_second")

    def __init__(self, along=5e-3, cross=1e-3, heading=1e-2, heading_per_second=1e-4):
        for name, value in (
            ("along", along),
            ("cross", cross),
            ("heading", heading),
            ("heading_per_second", heading_per_second),
        ):
            value = float(value)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"odometry noise {name} must be a non-negative number, got {value!r}")
            setattr(self, name, value)

    def covariance(self, twist, dt):
        """Σ (3, 3) of a displacement with constant twist (a, b, c) over dt seconds."""
        a, b, c = float(twist[0]), float(twist[1]), float(twist[2])
        length = math.hypot(a, b)
        sxx = syy = sxy = 0.0
        if length > 0.0:
            ux, uy = a / length, b / length
            va, vc = self.along * length, self.cross * length
            sxx = va * ux * ux + vc * uy * uy
            syy = va * uy * uy + vc * ux * ux
            sxy = (va - vc) * ux * uy
        spp = self.heading * abs(c) + self.heading_per_second * max(dt, 0.0)
        return np.array([[sxx, sxy, 0.0], [sxy, syy, 0.0], [0.0, 0.0, spp]])


def split_interval(delta, dt, fractions, noise):
    """The parts of an odometry interval cut at increasing fractions in [0, 1]:
    [(Δ_part (3,), Σ_part (3, 3), dt_part)], one more than the cuts. The parts compose to Δ
    (constant twist); a single part (no cuts) is Δ itself."""
    delta = np.asarray(delta, dtype=float)
    twist = se2.log(delta)
    if not len(fractions):
        return [(delta, noise.covariance(twist, dt), dt)]
    parts, previous = [], 0.0
    for s in list(fractions) + [1.0]:
        share = s - previous
        part_twist = twist * share
        parts.append((se2.exp(part_twist), noise.covariance(part_twist, dt * share), dt * share))
        previous = s
    return parts


class Localizer:
    """See the module docstring. landmarks (n, 2); ids the map's integer ids (None: the
    detections name landmarks by index). initial: (pose (3,), covariance (3, 3)) or None
    (start-up). filter: "angular" or "pose"."""

    def __init__(
        self,
        landmarks,
        ids=None,
        *,
        filter="angular",
        bearing_sigma=0.01,
        gate_probability=0.99,
        odometry=None,
        mount=(0.0, 0.0, 0.0),
        sensor_range=(0.0, 30.0),
        field_of_view=2.0 * math.pi,
        latency=0.5,
        bad_rows="error",
        initial=None,
        lost_after=20,
        nis_window=30,
        startup_window=10.0,
        min_inliers=6,
        margin=2,
        record=False,
        odometry_delay=0.0,
        backend="python",
    ):
        if filter not in FILTERS:
            raise ValueError(f"filter must be one of {', '.join(FILTERS)}, got {filter!r}")
        if backend not in ("python", "c"):
            raise ValueError(f"backend must be 'python' or 'c', got {backend!r}")
        self.backend = backend
        if bad_rows not in ("error", "skip"):
            raise ValueError(f"bad_rows must be 'error' or 'skip', got {bad_rows!r}")
        self.landmarks = np.asarray(landmarks, dtype=float).reshape(-1, 2)
        self.ids = None if ids is None else [int(i) for i in ids]
        self._index = {i: k for k, i in enumerate(self.ids or range(len(self.landmarks)))}
        self.filter_type = filter
        self.bearing_sigma = float(bearing_sigma)
        self.gate_probability = gate_probability
        self._gate = gate_threshold(gate_probability)
        self.noise = odometry if odometry is not None else OdometryNoise()
        self.mount = checked_mount(mount)
        self.sensor_range = tuple(float(v) for v in sensor_range)
        self.field_of_view = float(field_of_view)
        self.latency = float(latency)
        self.odometry_delay = float(odometry_delay)
        if not math.isfinite(self.odometry_delay):
            raise ValueError(f"odometry_delay must be a finite number of seconds, got {odometry_delay!r}")
        self.bad_rows = bad_rows
        self.lost_after = int(lost_after)
        self.nis_window = int(nis_window)
        self._nis_bound = chi2_quantile(0.999, self.nis_window) / self.nis_window
        self.startup_window = float(startup_window)
        self.min_inliers = int(min_inliers)
        self.margin = int(margin)
        self.filter = None
        self.decisions = [] if record else None  # (row, outcome, landmark index or None) per detection
        self.trajectory = []
        self.counts = dict.fromkeys(
            (
                "odom_rows",
                "bearing_rows",
                "with_id",
                "without_id",
                "accepted",
                "gated",
                "associated",
                "ambiguous",
                "rejected",
                "singular",
                "while_searching",
                "skipped_late",
                "skipped_nonfinite",
                "skipped_unknown_id",
                "initializations",
                "lost",
            ),
            0,
        )
        self.first_pose_time = None
        self.start_time = None
        self.events = []  # (t, kind) of initializations and losses
        self._heap = []
        self._sequence = 0
        self._newest = -math.inf
        self._last_key = None
        self._pending = []  # detections waiting for the odom row that ends their interval
        self._t_odom = None  # time of the last processed odom row
        self._odometry_pose = (0.0, 0.0, 0.0)  # dead reckoning, for the start-up window
        self._odometry_variance = 0.0  # position variance accumulated by the odometry model
        self._heading_variance = 0.0  # and heading variance
        self._since_attempt = 0
        self._window = []  # (t, odometry pose, landmark index or None, bearing, accumulated variance)
        self._joint = None  # (t, decisions) of the last instant's unidentified detections
        self._joint_gates = {}
        self._refused_run = 0
        self._refused_since = None
        self._refused_run_lost = False
        self._nis = []
        if initial is not None:
            pose, covariance = initial
            self._start(np.asarray(pose, dtype=float), np.asarray(covariance, dtype=float), None)
            self.first_pose_time = -math.inf  # known from the start

    # ----------------------------------------------------------------------------------
    # Input
    # ----------------------------------------------------------------------------------

    def _bad(self, kind, row, message):
        if self.bad_rows == "error":
            where = f"row {row}" if row is not None else "a row"
            raise LocalizerError(f"{where}: {message}")
        self.counts[kind] += 1

    def add_odometry(self, t, dx, dy, dpsi, row=None):
        """An odom row: the body-frame displacement (dx, dy m, dpsi rad) over the interval
        since the previous odom row, ending at t (s)."""
        values = (float(t) + self.odometry_delay, float(dx), float(dy), float(dpsi))
        self.counts["odom_rows"] += 1
        if not all(map(math.isfinite, values)):
            return self._bad("skipped_nonfinite", row, f"odom row at t={t!r} has a non-finite value {values}")
        if abs(values[3]) >= math.pi:
            return self._bad("skipped_nonfinite", row, f"odom row at t={t!r}: |dpsi| must be below pi, got {dpsi!r}")
        self._push(values[0], _ODOM, (values[1], values[2], values[3]), row)

    def add_bearing(self, t, landmark, bearing, row=None):
        """A detection at t (s): landmark id (None: an unidentified reflector), bearing (rad)
        in the sensor frame."""
        self.counts["bearing_rows"] += 1
        t, bearing = float(t), float(bearing)
        if not (math.isfinite(t) and math.isfinite(bearing)):
            return self._bad("skipped_nonfinite", row, f"bearing row has a non-finite time or bearing ({t}, {bearing})")
        index = None
        if landmark is not None:
            try:
                identifier = int(landmark)
                known = identifier == landmark and identifier in self._index
            except (TypeError, ValueError, OverflowError):
                known = False
            if not known:
                return self._bad(
                    "skipped_unknown_id", row, f"landmark id {landmark!r} is not on the map ({len(self._index)} ids)"
                )
            index = self._index[identifier]
        self._push(t, _DETECTION, (index, bearing), row)

    def _push(self, t, kind, payload, row):
        key = (t, kind)
        if self._last_key is not None and key < self._last_key:
            return self._bad(
                "skipped_late",
                row,
                f"time {t!r} s is before {self._last_key[0]!r} s, already processed: "
                f"more than the latency window ({self.latency:g} s) late",
            )
        heapq.heappush(self._heap, (t, kind, self._sequence, payload, row))
        self._sequence += 1
        if t > self._newest:
            self._newest = t
        self._release(self._newest - self.latency)

    def _release(self, until):
        heap = self._heap
        while heap and heap[0][0] <= until:
            t, kind, _, payload, row = heapq.heappop(heap)
            self._last_key = (t, kind)
            if kind == _ODOM:
                self._odometry(t, payload, row)
            else:
                self._pending.append((t, payload[0], payload[1], row))

    def finish(self):
        """Process everything still buffered (the end of the log). Detections after the last
        odom row are taken with the robot still."""
        self._release(math.inf)
        if self._pending:
            t_last = self._t_odom if self._t_odom is not None else self._pending[0][0]
            for t, index, bearing, row in self._pending:
                self._detection(max(t, t_last), index, bearing, row)
            self._pending = []
        return self

    # ----------------------------------------------------------------------------------
    # Processing (time order)
    # ----------------------------------------------------------------------------------

    def _odometry(self, t, delta, row):
        if self.start_time is None:
            self.start_time = t if not self._pending else min(t, self._pending[0][0])
        if self._t_odom is None:  # the first odom row starts the clock
            for td, index, bearing, drow in self._pending:
                self._detection(td, index, bearing, drow)
            self._pending = []
            self._t_odom = t
            self._move(delta, self.noise.covariance(se2.log(np.asarray(delta)), 0.0))
            self._emit(t)
            return
        start, dt = self._t_odom, t - self._t_odom
        pending = self._pending
        if not pending:
            self._move(delta, self.noise.covariance(se2.log(np.asarray(delta)), dt))
        else:
            fractions = [min(max((td - start) / dt, 0.0), 1.0) if dt > 0 else 1.0 for td, *_ in pending]
            cuts = [s for s in fractions if s < 1.0]
            parts = split_interval(delta, dt, cuts, self.noise)
            k, previous = 0, None
            for j, (s, (td, index, bearing, drow)) in enumerate(zip(fractions, pending)):
                if s < 1.0:
                    part, covariance, _ = parts[k]
                    self._move(part, covariance)
                    k += 1
                group = self._group(pending, j, previous)
                self._detection(td, index, bearing, drow, group=group, entry=pending[j])
                previous = td
            for part, covariance, _ in parts[k:]:
                self._move(part, covariance)
            self._pending = []
        self._t_odom = t
        self._emit(t)

    def _move(self, delta, covariance):
        delta = [float(v) for v in delta]
        self._odometry_pose = compose_floats(self._odometry_pose, delta)
        self._odometry_variance += float(covariance[0, 0] + covariance[1, 1])
        self._heading_variance += float(covariance[2, 2])
        if self.filter is not None:
            self.filter.predict(delta, covariance)

    def _emit(self, t):
        if self.filter is None:
            self.trajectory.append((t, None, None, SEARCHING))
        else:
            pose, covariance = self.filter.pose_and_covariance()
            self.trajectory.append((t, pose, covariance, TRACKING))

    def _group(self, pending, j, previous):
        """The unidentified detections at pending[j]'s instant, decided jointly once (at the
        first of them): a dict row -> (outcome, landmark index), or None."""
        t = pending[j][0]
        if pending[j][1] is not None or self.filter is None:
            return None
        if t == previous and self._joint is not None and self._joint[0] == t:
            return self._joint[1]
        same = [p for p in pending[j:] if p[0] == t and p[1] is None]
        if len(same) < 2:
            self._joint = None
            return None
        pose, covariance = self.filter.pose_and_covariance()
        decided = joint_associations(
            pose,
            covariance,
            self.landmarks,
            self.mount,
            [p[2] for p in same],
            self.bearing_sigma**2,
            self._joint_gate,
            self.sensor_range,
            self.field_of_view,
        )
        self._joint = (t, {id(p): d for p, d in zip(same, decided)})
        return self._joint[1]

    def _joint_gate(self, dof):
        gate = self._joint_gates.get(dof)
        if gate is None:
            gate = self._joint_gates[dof] = chi2_quantile(self.gate_probability, dof)
        return gate

    def _detection(self, t, index, bearing, row, group=None, entry=None):
        if index is None:
            self.counts["without_id"] += 1
        else:
            self.counts["with_id"] += 1
        self._window.append((t, self._odometry_pose, index, bearing, self._odometry_variance, self._heading_variance))
        while self._window and (self._window[0][0] < t - self.startup_window or len(self._window) > WINDOW_DETECTIONS):
            self._window.pop(0)
        if self.filter is None:
            self.counts["while_searching"] += 1
            self._decide(row, "searching", index)
            self._try_start(t)
            return
        accepted = None
        try:
            if index is None and group is not None:
                outcome, index = group[id(entry)]
                accepted = False
                if outcome == "associated":
                    accepted = self._update(index, bearing)
                    outcome = "associated" if accepted else "rejected"
            elif index is None:
                pose, covariance = self.filter.pose_and_covariance()
                candidates, _ = gate_candidates(
                    pose,
                    covariance,
                    self.landmarks,
                    self.mount,
                    bearing,
                    self.bearing_sigma**2,
                    self._gate,
                    self.sensor_range,
                    self.field_of_view,
                )
                if len(candidates) == 0:
                    outcome, accepted = "rejected", False
                elif len(candidates) > 1:
                    outcome, accepted = "ambiguous", False
                else:
                    index = int(candidates[0])
                    accepted = self._update(index, bearing)
                    outcome = "associated" if accepted else "rejected"
            else:
                accepted = self._update(index, bearing)
                outcome = "accepted" if accepted else "gated"
        except SingularGeometryError:
            self.counts["singular"] += 1
            self._decide(row, "singular", index)
            return
        if outcome != "accepted":
            self.counts[outcome] += 1
        self._decide(row, outcome, index if accepted else None)
        if outcome == "ambiguous":
            return  # no evidence either way: neither a refusal nor an acceptance for the loss test
        self._track(t, accepted)

    def _decide(self, row, outcome, index):
        if self.decisions is not None:
            self.decisions.append((row, outcome, index))

    def _update(self, index, bearing):
        landmark = index if self.ids is None else self.ids[index]
        accepted = self.filter.update(landmark, bearing)
        if accepted:
            self.counts["accepted"] += 1
            self._nis.append(self.filter.last_nis)
            if len(self._nis) > self.nis_window:
                self._nis.pop(0)
        return accepted

    def _track(self, t, accepted):
        if accepted:
            self._refused_run = 0
        else:
            if self._refused_run == 0:
                self._refused_since = t
            self._refused_run += 1
        lost = self._refused_run_lost = self._refused_run >= self.lost_after
        if len(self._nis) == self.nis_window and sum(self._nis) / self.nis_window > self._nis_bound:
            lost = True
        if lost:
            self.counts["lost"] += 1
            self.events.append((t, "lost"))
            self.filter = None
            self._nis = []
            self._refused_run = 0
            # the start-up keeps only what came after the trouble began: the odometry
            # before it may be what went wrong
            since = self._refused_since if self._refused_run_lost else t - 1.0
            self._window = [entry for entry in self._window if entry[0] >= since]

    # ----------------------------------------------------------------------------------
    # Start-up
    # ----------------------------------------------------------------------------------

    def _window_arrays(self):
        """Offsets F_j = (O_now⁻¹ ⊕ O_j) ⊕ mount, bearings, indices and odometry variance
        since each detection, of the window's detections."""
        now_inverse = inverse_floats(self._odometry_pose)
        offsets, bearings, indices, drift, turn = [], [], [], [], []
        for _, pose, index, bearing, variance, heading in self._window:
            offsets.append(compose_floats(compose_floats(now_inverse, pose), self.mount))
            bearings.append(bearing)
            indices.append(-1 if index is None else index)
            drift.append(self._odometry_variance - variance)
            turn.append(self._heading_variance - heading)
        return np.array(offsets), np.array(bearings), np.array(indices), np.array(drift), np.array(turn)

    def _try_start(self, t):
        self._since_attempt += 1
        known_count = sum(1 for entry in self._window if entry[2] is not None)
        if known_count < 3 and self._since_attempt < ATTEMPT_EVERY:
            return  # the hypotheses of unidentified detections are costly: every few detections
        self._since_attempt = 0
        offsets, bearings, indices, drift, turn = self._window_arrays()
        known = indices >= 0
        result = None
        if known.sum() >= 3 and len(set(indices[known].tolist())) >= 3:
            found = pose_with_ids(
                offsets[known], self.landmarks[indices[known]], bearings[known], self.bearing_sigma, gate=self._gate
            )
            if found is not None:
                pose, covariance, inliers = found
                if inliers.sum() >= max(4, self.min_inliers // 2) and len(set(indices[known][inliers].tolist())) >= 3:
                    result = pose, covariance, float(drift[known][inliers].max())
        elif (~known).sum() >= self.min_inliers:
            unknown = ~known
            # each detection's tolerance: 3 sigma of its bearing with the odometry's drift
            # since (heading, and position over a typical range of 3 m)
            spread = np.sqrt(self.bearing_sigma**2 + turn[unknown] + drift[unknown] / 9.0)
            found = pose_without_ids(
                offsets[unknown],
                bearings[unknown],
                self.landmarks,
                self.bearing_sigma,
                self.sensor_range,
                self.field_of_view,
                min_inliers=self.min_inliers,
                margin=self.margin,
                tolerance=3.0 * spread,
            )
            if found is not None:
                pose, covariance, assignment, _, _ = found
                used = assignment >= 0
                if len(set(assignment[used].tolist())) >= 3:
                    result = pose, covariance, float(drift[unknown][used].max())
        if result is None:
            return
        pose, covariance, variance = result
        if not (np.sqrt(max(covariance[0, 0], covariance[1, 1])) < 0.5):
            return  # too poorly determined yet: wait for more detections
        inflated = 2.0 * covariance + np.diag([variance, variance, 0.0]) + np.diag([1e-4, 1e-4, 1e-4])
        self._start(pose, inflated, t)

    def _start(self, pose, covariance, t):
        kind = FILTERS[self.filter_type]
        try:
            self.filter = kind(
                self.landmarks,
                pose,
                covariance,
                self.bearing_sigma,
                mount=self.mount,
                gate_probability=self.gate_probability,
                landmark_ids=self.ids,
                backend=self.backend,
            )
        except SingularGeometryError:
            self.filter = None
            return
        self.counts["initializations"] += 1
        self._refused_run = 0
        self._nis = []
        if t is not None:
            self.events.append((t, "start"))
            if self.first_pose_time is None:
                self.first_pose_time = t

    def summary(self):
        """The counts, the first pose's time after the log's start and the start/loss events."""
        found = self.first_pose_time
        if found == -math.inf:
            found = self.start_time
        return {
            "counts": dict(self.counts),
            "first_pose_after_s": None
            if found is None
            else (0.0 if self.start_time is None else found - self.start_time),
            "events": [{"t": t, "event": kind} for t, kind in self.events],
        }
