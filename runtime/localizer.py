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
current heading by the odometry) and Gauss-Newton over all of the window's detections,
and the filter starts there with the solution's covariance plus the odometry's over the
window. Without ids, hypotheses of which mapped landmarks three detections saw, scored
against the window (association.hypotheses_without_ids), become candidates, each tracked
by its own filter and scored by the predictive log-likelihood of the later detections;
the best is adopted once it has ``confirm`` associations and leads every other by
``lead`` nats (docs/localize.md). Lost: ``lost_after``
detections in a row refused (gated or rejected; ambiguous ones count neither way), or a mean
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
    hypotheses_without_ids,
    inverse_floats,
    joint_associations,
    near,
    pose_with_ids,
    predictive_log_likelihood,
)
from .consistency import chi2_quantile
from .filter_base import gate_threshold
from .filters import AngularStateEKF, PoseEKF, SingularGeometryError
from .mount import checked_mount

FILTERS = {"angular": AngularStateEKF, "pose": PoseEKF}

TRACKING = "tracking"
SEARCHING = "searching"

_DETECTION, _ODOM = 0, 1  # sort order at equal times: a detection at t_k belongs to (t_{k-1}, t_k]


WINDOW_DETECTIONS = 60
"""At most this many of the latest detections are kept for the start-up."""

ATTEMPT_EVERY = 3
"""Without ids new hypotheses are sought every this many detections (each try costs about
2730 hypotheses × the window for 15 landmarks)."""

MAX_CANDIDATES = 64
"""Without ids the start-up tracks at most this many candidate poses, found together."""

REFUSED_SHARE = 0.25
"""A candidate dies once more than this share of the detections it decided (with at least
three) were refused: no landmark of its map in the gate, or its filter's gate."""

CLUTTER = 0.05
"""The share of spurious detections the start-up's likelihoods assume."""

PRUNE = 20.0
"""nats: a candidate whose log-likelihood falls this far (or ``lead``, if more) below the
best one's dies."""


class _Candidate:
    """A pose hypothesis of the start-up without ids, tracked by its own filter until the
    later detections pick one: the log-likelihood of the detections since it was born
    (each predicted by its filter before the update), associated and refused counts."""

    __slots__ = ("filter", "log_likelihood", "associated", "refused")

    def __init__(self, filter):
        self.filter = filter
        self.log_likelihood = 0.0
        self.associated = 0
        self.refused = 0

    @property
    def dead(self):
        """Too many refusals, or a score that is no longer a number (a filter that failed)."""
        refused = self.refused >= 3 and self.refused > REFUSED_SHARE * (self.associated + self.refused)
        return refused or not math.isfinite(self.log_likelihood)


def _well_determined(covariance):
    """Whether a start-up solution's position is known well enough to start a filter: its
    standard deviation below START_SIGMA in x and y."""
    return bool(np.sqrt(max(covariance[0, 0], covariance[1, 1])) < START_SIGMA)


START_SIGMA = 0.5
"""m: a start-up solution with a larger position standard deviation waits for more
detections."""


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
        return np.array(self.flat(float(twist[0]), float(twist[1]), float(twist[2]), dt)).reshape(3, 3)

    def flat(self, a, b, c, dt):
        """Σ of ``covariance`` as 9 Python floats, row by row, for floats a, b, c and dt."""
        length = math.hypot(a, b)
        sxx = syy = sxy = 0.0
        if length > 0.0:
            ux, uy = a / length, b / length
            va, vc = self.along * length, self.cross * length
            sxx = va * ux * ux + vc * uy * uy
            syy = va * uy * uy + vc * ux * ux
            sxy = (va - vc) * ux * uy
        spp = self.heading * abs(c) + self.heading_per_second * max(dt, 0.0)
        return [sxx, sxy, 0.0, sxy, syy, 0.0, 0.0, 0.0, spp]


def split_interval(delta, dt, fractions, noise):
    """The parts of an odometry interval cut at increasing fractions in [0, 1]:
    [(Δ_part (3,), Σ_part (3, 3), dt_part)], one more than the cuts. The parts compose to Δ
    (constant twist); a single part (no cuts) is Δ itself."""
    delta = tuple(float(v) for v in np.asarray(delta, dtype=float))
    return [
        (np.array(part), np.array(sigma).reshape(3, 3), share)
        for part, sigma, share in _split_floats(delta, float(dt), fractions, noise)
    ]


def _twist_floats(delta):
    """se2.log of a displacement (3 floats, |Δψ| < π) as 3 floats."""
    twist = se2.log_floats(*delta)
    return twist if twist is not None else tuple(se2.log(np.array(delta)).tolist())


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
        min_inliers=12,
        confirm=30,
        lead=15.0,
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
        self.confirm = int(confirm)
        self.lead = float(lead)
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
        self._candidates = []  # _Candidate: the start-up's hypotheses without ids
        self._joint = (None, {})  # (instant, {id(filter): (filter, decisions)}) of joint association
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
            self._move(delta, self.noise.flat(*_twist_floats(delta), 0.0))
            self._emit(t)
            return
        start, dt = self._t_odom, t - self._t_odom
        pending = self._pending
        if not pending:
            self._move(delta, self.noise.flat(*_twist_floats(delta), dt))
        else:
            fractions = [min(max((td - start) / dt, 0.0), 1.0) if dt > 0 else 1.0 for td, *_ in pending]
            cuts = [s for s in fractions if s < 1.0]
            parts = _split_floats(delta, dt, cuts, self.noise)
            k = 0
            instants = _instants(pending)
            for j, (s, (td, index, bearing, drow)) in enumerate(zip(fractions, pending)):
                if s < 1.0:
                    part, covariance, _ = parts[k]
                    self._move(part, covariance)
                    k += 1
                self._detection(td, index, bearing, drow, instant=instants[j], entry=pending[j])
            for part, covariance, _ in parts[k:]:
                self._move(part, covariance)
            self._pending = []
        self._t_odom = t
        self._emit(t)

    def _move(self, delta, sigma):
        """Dead reckoning and every filter's prediction over a part of an odometry interval:
        delta 3 floats, sigma its covariance's 9 floats (both checked by add_odometry and
        made by the [odometry] model)."""
        self._odometry_pose = compose_floats(self._odometry_pose, delta)
        self._odometry_variance += sigma[0] + sigma[4]
        self._heading_variance += sigma[8]
        if self.filter is not None:
            self.filter._predict_floats(delta, sigma)
        for candidate in self._candidates:
            try:
                candidate.filter._predict_floats(delta, sigma)
            except ValueError:  # this candidate's filter cannot go on: _verify drops it
                candidate.log_likelihood = math.nan

    def _emit(self, t):
        if self.filter is None:
            self.trajectory.append((t, None, None, SEARCHING))
        else:
            pose, covariance = self.filter.pose_and_covariance()
            self.trajectory.append((t, pose, covariance, TRACKING))

    def _joint_for(self, filter, instant):
        """The joint association of an instant's unidentified detections against filter's
        pose, decided once (at the first of them): {id(entry): (outcome, landmark index)}."""
        if self._joint[0] is not instant:
            self._joint = (instant, {})
        cached = self._joint[1].get(id(filter))
        if cached is None or cached[0] is not filter:
            pose, covariance = filter.pose_and_covariance()
            decided = joint_associations(
                pose,
                covariance,
                self.landmarks,
                self.mount,
                [p[2] for p in instant],
                self.bearing_sigma**2,
                self._joint_gate,
                self.sensor_range,
                self.field_of_view,
            )
            cached = self._joint[1][id(filter)] = (filter, {id(p): d for p, d in zip(instant, decided)})
        return cached[1]

    def _joint_gate(self, dof):
        gate = self._joint_gates.get(dof)
        if gate is None:
            gate = self._joint_gates[dof] = chi2_quantile(self.gate_probability, dof)
        return gate

    def _detection(self, t, index, bearing, row, instant=None, entry=None):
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
            self._verify(t, index, bearing, instant, entry)
            if self.filter is None:
                self._try_start(t)
            return
        try:
            outcome, index = self._associate(self.filter, index, bearing, instant, entry)
        except SingularGeometryError:
            self.counts["singular"] += 1
            self._decide(row, "singular", index)
            return
        accepted = outcome in ("accepted", "associated")
        if accepted:
            self.counts["accepted"] += 1
            self._nis.append(self.filter.last_nis)
            if len(self._nis) > self.nis_window:
                self._nis.pop(0)
        if outcome != "accepted":
            self.counts[outcome] += 1
        self._decide(row, outcome, index if accepted else None)
        if outcome == "ambiguous":
            return  # no evidence either way: neither a refusal nor an acceptance for the loss test
        self._track(t, accepted)

    def _associate(self, filter, index, bearing, instant, entry):
        """Associate a detection against filter's pose and fuse it: (outcome, landmark
        index), outcome accepted or gated (with an id), associated, ambiguous or rejected
        (without one; an association the filter's gate refuses is rejected)."""
        if index is not None:
            return ("accepted" if self._fuse(filter, index, bearing) else "gated"), index
        if instant is not None:
            outcome, index = self._joint_for(filter, instant)[id(entry)]
        else:
            candidates, _ = self._against(gate_candidates, filter, bearing, self._gate)
            if len(candidates) == 0:
                outcome, index = "rejected", None
            elif len(candidates) > 1:
                outcome, index = "ambiguous", None
            else:
                outcome, index = "associated", int(candidates[0])
        if outcome == "associated" and not self._fuse(filter, index, bearing):
            outcome = "rejected"
        return outcome, index

    def _against(self, function, filter, bearing, parameter):
        """function(pose, covariance, landmarks, mount, bearing, variance, parameter, sensor
        range, field of view) at filter's pose: gate_candidates (parameter the gate) or
        predictive_log_likelihood (the clutter share)."""
        pose, covariance = filter.pose_and_covariance()
        return function(
            pose,
            covariance,
            self.landmarks,
            self.mount,
            bearing,
            self.bearing_sigma**2,
            parameter,
            self.sensor_range,
            self.field_of_view,
        )

    def _decide(self, row, outcome, index):
        if self.decisions is not None:
            self.decisions.append((row, outcome, index))

    def _fuse(self, filter, index, bearing):
        return filter.update(index if self.ids is None else self.ids[index], bearing)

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
        """Times, offsets F_j = (O_now⁻¹ ⊕ O_j) ⊕ mount, bearings, indices and odometry
        variance since each detection (position, heading), of the window's detections."""
        now_inverse = inverse_floats(self._odometry_pose)
        times, offsets, bearings, indices, drift, turn = [], [], [], [], [], []
        for t, pose, index, bearing, variance, heading in self._window:
            times.append(t)
            offsets.append(compose_floats(compose_floats(now_inverse, pose), self.mount))
            bearings.append(bearing)
            indices.append(-1 if index is None else index)
            drift.append(self._odometry_variance - variance)
            turn.append(self._heading_variance - heading)
        arrays = times, offsets, bearings, indices, drift, turn
        return tuple(np.array(a) for a in arrays)

    def _try_start(self, t):
        self._since_attempt += 1
        known_count = sum(1 for entry in self._window if entry[2] is not None)
        if known_count < 3 and self._since_attempt < ATTEMPT_EVERY:
            return  # the hypotheses of unidentified detections are costly: every few detections
        self._since_attempt = 0
        times, offsets, bearings, indices, drift, turn = self._window_arrays()
        known = indices >= 0
        result = None
        if known.sum() >= 3 and len(set(indices[known].tolist())) >= 3:
            found = pose_with_ids(
                offsets[known], self.landmarks[indices[known]], bearings[known], self.bearing_sigma, gate=self._gate
            )
            if found is not None:
                pose, covariance, inliers = found
                if inliers.sum() >= max(4, self.min_inliers // 3) and len(set(indices[known][inliers].tolist())) >= 3:
                    result = pose, covariance, float(drift[known][inliers].max())
        elif (~known).sum() >= self.min_inliers and not self._candidates:
            unknown = ~known
            self._spawn(times[unknown], offsets[unknown], bearings[unknown], drift[unknown], turn[unknown])
        if result is None:
            return
        pose, covariance, variance = result
        if _well_determined(covariance):  # else wait for more detections
            self._start(pose, self._inflated(covariance, variance), t)

    def _spawn(self, times, offsets, bearings, drift, turn):
        """New candidates from the window's unidentified detections (tracked by _verify)."""
        instants = np.cumsum(np.diff(times, prepend=-math.inf) > 0.0)
        # each detection's tolerance: 3 sigma of its bearing with the odometry's drift
        # since (heading, and position over a typical range of 3 m)
        loose = 3.0 * np.sqrt(self.bearing_sigma**2 + turn + drift / 9.0)
        tight = 3.0 * np.sqrt(self.bearing_sigma**2 + drift / 9.0)
        found = hypotheses_without_ids(
            offsets,
            bearings,
            self.landmarks,
            self.bearing_sigma,
            self.sensor_range,
            self.field_of_view,
            min_inliers=self.min_inliers,
            limit=MAX_CANDIDATES,
            tolerance=(loose, tight),
            instants=instants,
        )
        for pose, covariance, assignment, _ in found:  # distinct poses, best first
            if not _well_determined(covariance):
                continue
            variance = float(drift[assignment >= 0].max())
            filter = self._new_filter(pose, self._inflated(covariance, variance))
            if filter is not None:
                self._candidates.append(_Candidate(filter))

    def _verify(self, t, index, bearing, instant, entry):
        """A detection while searching, for every candidate: its predictive log-likelihood,
        then associate, fuse, count; drop the dead (refusals, a failed filter, or PRUNE nats
        below the best) and the duplicates; adopt the best once it has ``confirm`` associations and leads
        every other candidate by ``lead`` nats (a candidate left alone leads by any amount)."""
        if not self._candidates:
            return
        for candidate in self._candidates:
            try:
                candidate.log_likelihood += self._against(predictive_log_likelihood, candidate.filter, bearing, CLUTTER)
                outcome, _ = self._associate(candidate.filter, index, bearing, instant, entry)
            except ValueError:  # SingularGeometryError too: a pose no filter can use
                candidate.log_likelihood = math.nan
                continue
            if outcome in ("accepted", "associated"):
                candidate.associated += 1
            elif outcome != "ambiguous":
                candidate.refused += 1
        alive = sorted((c for c in self._candidates if not c.dead), key=lambda c: -c.log_likelihood)
        kept, poses = [], []
        prune = max(PRUNE, self.lead)  # the runner-up is kept until the best leads by ``lead``
        for candidate in alive:  # two candidates that met are one: keep the likelier
            pose = candidate.filter.pose_and_covariance()[0]
            if candidate.log_likelihood < alive[0].log_likelihood - prune:
                break
            if not any(near(pose, other) for other in poses):
                kept.append(candidate)
                poses.append(pose)
        self._candidates = kept
        if not kept:
            return
        best = kept[0]
        lead = best.log_likelihood - kept[1].log_likelihood if len(kept) > 1 else math.inf
        if best.associated >= self.confirm and lead >= self.lead:
            self._adopt(best.filter, t)

    @staticmethod
    def _inflated(covariance, variance):
        """A start's covariance: twice the solution's, plus the odometry's position
        variance over the window and a floor."""
        return 2.0 * covariance + np.diag([variance, variance, 0.0]) + np.diag([1e-4, 1e-4, 1e-4])

    def _new_filter(self, pose, covariance):
        try:
            return FILTERS[self.filter_type](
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
            return None

    def _start(self, pose, covariance, t):
        filter = self._new_filter(pose, covariance)
        if filter is not None:
            self._adopt(filter, t)

    def _adopt(self, filter, t):
        self.filter = filter
        self._candidates = []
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
