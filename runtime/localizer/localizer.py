"""The localizer: its parts composed (the package docstring draws them).

    loc = Localizer(landmarks, ids, LocalizerConfig.from_toml("CONFIG.toml"))
    loc.add_odometry(t, dx, dy, dpsi, row=12)     # body-frame displacement since the previous odom row
    loc.add_bearing(t, landmark_id_or_None, bearing, row=13)
    loc.finish()                                   # flush the latency buffer
    loc.trajectory                                 # [(t, pose or None, covariance or None, state)], one per odom row
    loc.counts                                     # dict of counts (docs/localize.md)

Each detection, in time order: kept in the start-up window; with a track, associated and
fused (associator), then judged by the track monitor (a loss drops the track and trims the
window); without one, taken by the hypothesis search's candidates, and a start tried
(initializer: with ids, or new candidates without). Each part of the odometry moves the
dead reckoning, the track's filter and every candidate's.
"""

import math

import numpy as np

from ..association import near
from ..filters import PoseEKF, SingularGeometryError
from .associator import Associator
from .calibrator import Calibrator
from .config import LocalizerConfig
from .event_queue import EventQueue
from .initializer import Initializer
from .interval import IntervalSplitter, OdometryNoise
from .landmarks import LandmarkMap
from .monitor import TrackMonitor
from .noise import BearingNoise
from .recorder import Recorder
from .recovery import Recovery
from .search import HypothesisSearch
from .smoothing import Smoothing
from .view import BearingSpan
from .window import StartWindow


class Localizer:
    """landmarks (n, 2) and ids (the map's integer ids; None: detections name landmarks by
    index), config a LocalizerConfig (None: every default); record keeps every detection's
    decision in ``decisions``; smooth records the track's steps for ``smoothed()``;
    sink(t, pose, covariance, state), if given, takes each trajectory row instead of
    ``trajectory``, pose and covariance as 3 and 9 floats, and sink_rows(states, count,
    stride, state) beside it the rows of a run of odometry at once (recorder.Recorder).
    ``add_odometry``, ``add_bearing``: event_queue.EventQueue's; ``add_odometry_run``
    consecutive odom rows at once."""

    def __init__(self, landmarks, ids=None, config=None, *, record=False, smooth=False, sink=None, sink_rows=None):
        config = LocalizerConfig() if config is None else config
        if not isinstance(config, LocalizerConfig):
            raise TypeError(f"config must be a LocalizerConfig, got {type(config).__name__}")
        self.config = config
        self.map = LandmarkMap(landmarks, ids)
        self.recorder = Recorder(record, sink, sink_rows)
        calibrated = config.calibration.model != "none"
        self.smoothing = Smoothing(self.map.xy, config.sensor.mount, calibrated) if smooth else None
        self.associator = Associator(self.map, config)
        self.window = StartWindow(config.association.startup_window, config.sensor.mount)
        self.initializer = Initializer(self.map, config, self.associator.gate(1))
        self.search = HypothesisSearch(self.map, config, self.associator)
        self.monitor = TrackMonitor(config.filter.lost_after, config.filter.nis_window)
        self.recovery = Recovery(config, self.initializer.new_filter, self.associator.fuse)
        self.splitter = IntervalSplitter(OdometryNoise(config.odometry), self._move, self._detection)
        self.queue = EventQueue(
            config.filter.latency,
            config.odometry.delay,
            config.filter.bad_rows,
            self.map.index,
            self.recorder.counts,
            self._odometry,
            self.splitter.detection,
            (config.odometry.max_speed, config.odometry.max_turn_rate),
        )
        self.add_odometry = self.queue.add_odometry
        self.add_bearing = self.queue.add_bearing
        self._reckon, self._split, self._row = self.window.move, self.splitter.odometry, self.recorder.row
        self.calibrator = None if config.calibration.model == "none" else Calibrator(config.calibration)
        self.log_likelihood = 0.0  # of the decided detections while tracking (LIKELIHOOD_CLUTTER)
        self.bearing_noise = BearingNoise(self.associator.gate(1), config.filter.bearing_sigma**2)
        self.view = BearingSpan(config.sensor.field_of_view)
        self.filter = None  # the track's filter, None while searching
        self._refused_step = None  # the track's filter, when it refused a prediction
        if config.initial is not None:
            self._start(np.array(config.initial.pose), config.initial.covariance(), None)
            self.recorder.known_from_start()

    def add_odometry_run(self, times, deltas, line=None):
        """Consecutive odom rows: times, their displacements (dx, dy, dpsi of each in one flat
        list), line the first's row number (the others' follow it); as ``add_odometry`` of
        each. While the track's filter alone takes them (``_odometry_run``) they go to it
        ODOMETRY_RUN at a time in one program call: the same steps and results."""
        count, k = len(times), 0
        while k < count:
            taken = self._odometry_run(times, deltas, k, min(count, k + _RUN))
            if not taken:
                row = None if line is None else line + k
                self.add_odometry(times[k], deltas[3 * k], deltas[3 * k + 1], deltas[3 * k + 2], row)
                taken = 1
            k += taken

    def _odometry_run(self, times, deltas, start, stop):
        """Rows start .. stop of a run in one call of the track's filter (its
        _predict_odometry: the pose filter's program), when nothing else needs them one by
        one: a track, no [calibration], no smoothing, no rival, no uninflated copy, no
        detection in the interval, and every row released as it comes and good
        (EventQueue.run_release). How many rows it took: 0 when it does not apply or the
        first row is refused (that row then goes the one-by-one way)."""
        track = self.filter
        if (
            track is None
            or self.calibrator is not None
            or self.smoothing is not None
            or self.search.candidates
            or self._refused_step is not None
            or not self.recovery.idle
            or not self.splitter.clear
            or not hasattr(track, "_predict_odometry")
        ):
            return 0
        at = self.queue.run_release(times, deltas, start, stop)
        if at is None:
            return 0
        moves = deltas[3 * start : 3 * stop]
        taken, states = track._predict_odometry(self.splitter.time, at, moves, self.splitter.noise.variances)
        if taken:
            self.queue.released(at, taken)
            self.splitter.ran(at[taken - 1])
            self.window.move_run(moves, states, taken, _ROW)
            self.recorder.rows(states, taken, _ROW)
        return taken

    def finish(self):
        """Process everything still buffered (the end of the log). Detections after the last
        odom row are taken with the robot still."""
        self.queue.release()
        self.splitter.finish()
        return self

    @property
    def trajectory(self):
        return self.recorder.trajectory

    def smoothed(self):
        """The fixed-interval smoothed trajectory (rows as ``trajectory``'s; smooth=True)."""
        if self.smoothing is None:
            raise ValueError("smoothed() needs a Localizer made with smooth=True")
        return self.smoothing.trajectory(self.trajectory)

    @property
    def counts(self):
        return self.recorder.counts

    @property
    def decisions(self):
        return self.recorder.decisions

    @property
    def first_pose_time(self):
        return self.recorder.first_pose_time

    def summary(self):
        """The counts, the first pose's time after the log's start, the start/loss events,
        the predictive log-likelihood of the detections decided while tracking and (with a
        [calibration] model) the states' estimates {name: [value, sigma]}, and the bearing
        noise estimated from the fused detections' innovations (noise.BearingNoise; None
        with fewer than MIN_DETECTIONS of them) and the span of every detection's bearing
        against the configured field of view (view.BearingSpan; None without one)."""
        summary = self.recorder.summary(self.splitter.start_time)
        summary["log_likelihood"] = self.log_likelihood
        summary["bearing_noise"] = self.bearing_noise.estimate()
        summary["bearing_span"] = self.view.summary()
        if self.calibrator is not None:
            summary["calibration"] = self.calibrator.summary(self.filter)
        return summary

    # ----------------------------------------------------------------------------------
    # Processing, in time order (the event queue's and the splitter's callbacks)
    # ----------------------------------------------------------------------------------

    def _odometry(self, t, delta, row):
        self._split(t, delta)
        if self._refused_step is not None:
            self._refused_prediction(t)
        self._row(t, self.filter)
        if self.smoothing is not None:
            self.smoothing.row(self.filter)

    def _move(self, delta, sigma, dt):
        """Dead reckoning and every filter's prediction over a part of an odometry interval
        of dt s: delta 3 floats, sigma its covariance's 9 floats (both checked by the event
        queue and made by the [odometry] model), taken through the [calibration] model."""
        if self.smoothing is not None:
            self.smoothing.before(self.filter)
        terms = None
        track = self.filter
        try:
            if self.calibrator is not None:
                delta, sigma, terms = self.calibrator.step(track, delta, sigma, dt)
            elif track is not None:
                track._predict_floats(delta, sigma)
        except ValueError:  # the track's filter refused the step (its state unchanged)
            if track is None:
                raise
            self._refused_step = track
            self.filter = None  # the rest of the interval without it; _odometry records the loss
            if self.calibrator is not None:
                delta, sigma, terms = self.calibrator.step(None, delta, sigma, dt)
        if self.smoothing is not None:
            self.smoothing.after(delta, sigma, terms)
        self._reckon(delta, sigma)
        if self.search.candidates:
            self.search.predict(delta, sigma)
        self.recovery.predict(delta, sigma)

    def _detection(self, t, index, bearing, row, instant=None, entry=None):
        counts = self.recorder.counts
        counts["without_id" if index is None else "with_id"] += 1
        self.view.add(bearing)
        self.window.add(t, index, bearing)
        track = self.filter
        if track is None:
            counts["while_searching"] += 1
            self.recorder.decide(row, "searching", index)
            adopted = self.search.verify(index, bearing, instant, entry)
            if adopted is not None:
                self._adopt(adopted, t)
            else:
                self._seek(t)
            return
        identified, rivals = index, self.search.candidates
        score = self.search.score(track, index, bearing) if rivals else None  # before the update
        try:
            outcome, index = self.associator.associate(track, index, bearing, instant, entry)
        except ValueError as error:  # singular geometry, or an update the filter refused: unchanged
            outcome = "singular" if isinstance(error, SingularGeometryError) else "refused"
            counts[outcome] += 1
            self.recorder.decide(row, outcome, index)
            return
        accepted = outcome in ("accepted", "associated")
        if accepted and self.smoothing is not None:
            self.smoothing.measured(self.filter, index, bearing)
        nis = None  # the update's ν²/S (the monitor's, once it was accepted)
        if outcome in ("accepted", "gated", "associated"):
            nis, variance = track.last_innovation()
            self.log_likelihood += _log_likelihood(nis, variance)
            if accepted:
                self.bearing_noise.add(nis, variance)
        elif outcome == "rejected":
            self.log_likelihood += _CLUTTER_LOG
        if self.calibrator is not None:
            self.calibrator.observe(track)
        if accepted:
            counts["accepted"] += 1
        if outcome != "accepted":
            counts[outcome] += 1
        self.recorder.decide(row, outcome, index if accepted else None)
        self.recovery.follow(identified, bearing)
        if rivals:
            rival = self.search.verify(identified, bearing, instant, entry, (track, score))
            if rival is not None:
                self._replace(rival, t)
                return
        if outcome != "ambiguous":  # ambiguous: no evidence either way for the monitor
            since = self.monitor.observe(t, accepted, nis if accepted else None)
            if since is not None:
                self._suspect(t, since, identified is not None)
        if self.recovery.seeking(bool(self.search.candidates)):
            self._seek(t)

    def _refused_prediction(self, t):
        """The track's filter refused an odometry step (a covariance indefinite beyond
        rounding, a singular geometry): it cannot be carried on, so the track is lost at t
        with its last state, and the start-up begins again from the window."""
        track, self._refused_step = self._refused_step, None
        self.recorder.counts["refused"] += 1
        pose, covariance = self.recovery.before_inflation(track)
        self.recorder.lost(t, pose, covariance)
        if self.calibrator is not None:
            self.calibrator.drop(track)

    def _suspect(self, t, since, identified):
        """The monitor doubts the track: recorded, kept (inflated on an identified
        detection), and rivals sought from the detections since ``since``."""
        track = self.filter
        self.filter, (pose, covariance) = self.recovery.suspect(track, identified)
        if self.filter is not track and self.calibrator is not None:
            self.calibrator.drop(track)  # its states go on in the remade filter
        self.recorder.suspected(t, pose, covariance)
        self.window.keep_since(since)

    def _seek(self, t):
        """A start from the window when one is due: without a track it starts the track (with
        ids) or the hypothesis search; beside one a start with ids becomes a rival unless it
        is the track's pose, and without ids, once the track has been doubted, the search's
        candidates are rivals."""
        detections = self.initializer.due(self.window)
        if detections is None:
            return
        if self.initializer.identifies(detections):
            start = self.initializer.with_ids(detections)
            if start is None:
                return
            if self.filter is None and not self.config.recovery.candidate_starts:
                self._start(*start, t)
                return
            known = [self.filter] * (self.filter is not None) + [c.filter for c in self.search.candidates]
            if not any(near(start[0], f.pose_and_covariance()[0]) for f in known):
                rival = self.initializer.new_filter(*start)
                if rival is not None:
                    self.search.add(rival)
        elif not self.search.candidates and (self.filter is None or self.recovery.doubted):
            self.search.spawn(detections.subset(detections.indices < 0), self.initializer.new_filter)

    def _start(self, pose, covariance, t):
        filter = self.initializer.new_filter(pose, covariance)
        if filter is not None:
            self._adopt(filter, t)

    def _replace(self, rival, t):
        """A rival took over: the track is declared lost, the rival is the new track."""
        pose, covariance = self.recovery.before_inflation(self.filter)
        self.recorder.lost(t, pose, covariance)
        if self.calibrator is not None:
            self.calibrator.drop(self.filter)
        self._adopt(rival, t)

    def _adopt(self, filter, t):
        self.filter = filter
        self.search.adopted(filter)
        self.monitor.reset()
        self.recorder.started(t)
        self.recovery.started()


_RUN, _ROW = PoseEKF.ODOMETRY_RUN, PoseEKF.ODOMETRY_ROW  # rows of a _predict_odometry call, floats a row

LIKELIHOOD_CLUTTER = 0.01
"""The share of detections the predictive log-likelihood takes as clutter, uniform over 2π:
log((1 − ε) N(ν; 0, S) + ε / 2π) per detection fused or gated (with an id, or associated
without one), log(ε / 2π) per unidentified detection no landmark explains (rejected;
ambiguous ones count neither way), so that a few wild bearings do not decide it (odometry
delay and model choices compare by it: runtime.localizer.delay)."""
_CLUTTER_LOG = math.log(LIKELIHOOD_CLUTTER / (2.0 * math.pi))


def _log_likelihood(nis, variance):
    """An update's predictive log-likelihood from its ν²/S and S (None: none)."""
    if nis is None or variance is None or not variance > 0.0:
        return 0.0
    density = math.exp(-0.5 * nis) / math.sqrt(2.0 * math.pi * variance)
    return math.log((1.0 - LIKELIHOOD_CLUTTER) * density + LIKELIHOOD_CLUTTER / (2.0 * math.pi))
