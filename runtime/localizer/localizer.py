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

from ..filters import SingularGeometryError
from .associator import Associator
from .calibrator import Calibrator
from .config import LocalizerConfig
from .event_queue import EventQueue
from .initializer import Initializer
from .interval import IntervalSplitter, OdometryNoise
from .landmarks import LandmarkMap
from .monitor import TrackMonitor
from .recorder import Recorder
from .search import HypothesisSearch
from .window import StartWindow


class Localizer:
    """landmarks (n, 2) and ids (the map's integer ids; None: detections name landmarks by
    index), config a LocalizerConfig (None: every default); record keeps every detection's
    decision in ``decisions``; sink(t, pose, covariance, state), if given, takes each
    trajectory row instead of ``trajectory`` (recorder.Recorder). ``add_odometry``,
    ``add_bearing``: event_queue.EventQueue's."""

    def __init__(self, landmarks, ids=None, config=None, *, record=False, sink=None):
        config = LocalizerConfig() if config is None else config
        if not isinstance(config, LocalizerConfig):
            raise TypeError(f"config must be a LocalizerConfig, got {type(config).__name__}")
        self.config = config
        self.map = LandmarkMap(landmarks, ids)
        self.recorder = Recorder(record, sink)
        self.associator = Associator(self.map, config)
        self.window = StartWindow(config.association.startup_window, config.sensor.mount)
        self.initializer = Initializer(self.map, config, self.associator.gate(1))
        self.search = HypothesisSearch(self.map, config, self.associator)
        self.monitor = TrackMonitor(config.filter.lost_after, config.filter.nis_window)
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
        self.log_likelihood = 0.0  # of the identified detections while tracking (LIKELIHOOD_CLUTTER)
        self.filter = None  # the track's filter, None while searching
        if config.initial is not None:
            self._start(np.array(config.initial.pose), config.initial.covariance(), None)
            self.recorder.known_from_start()

    def finish(self):
        """Process everything still buffered (the end of the log). Detections after the last
        odom row are taken with the robot still."""
        self.queue.release()
        self.splitter.finish()
        return self

    @property
    def trajectory(self):
        return self.recorder.trajectory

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
        the predictive log-likelihood of the identified detections and (with a
        [calibration] model) the states' estimates {name: [value, sigma]}."""
        summary = self.recorder.summary(self.splitter.start_time)
        summary["log_likelihood"] = self.log_likelihood
        if self.calibrator is not None:
            summary["calibration"] = self.calibrator.summary(self.filter)
        return summary

    # ----------------------------------------------------------------------------------
    # Processing, in time order (the event queue's and the splitter's callbacks)
    # ----------------------------------------------------------------------------------

    def _odometry(self, t, delta, row):
        self._split(t, delta)
        self._row(t, self.filter)

    def _move(self, delta, sigma, dt):
        """Dead reckoning and every filter's prediction over a part of an odometry interval
        of dt s: delta 3 floats, sigma its covariance's 9 floats (both checked by the event
        queue and made by the [odometry] model), taken through the [calibration] model."""
        if self.calibrator is not None:
            delta, sigma = self.calibrator.step(self.filter, delta, sigma, dt)
        elif self.filter is not None:
            self.filter._predict_floats(delta, sigma)
        self._reckon(delta, sigma)
        if self.search.candidates:
            self.search.predict(delta, sigma)

    def _detection(self, t, index, bearing, row, instant=None, entry=None):
        counts = self.recorder.counts
        counts["without_id" if index is None else "with_id"] += 1
        self.window.add(t, index, bearing)
        if self.filter is None:
            counts["while_searching"] += 1
            self.recorder.decide(row, "searching", index)
            adopted = self.search.verify(index, bearing, instant, entry)
            if adopted is not None:
                self._adopt(adopted, t)
            else:
                self._try_start(t)
            return
        try:
            outcome, index = self.associator.associate(self.filter, index, bearing, instant, entry)
        except SingularGeometryError:
            counts["singular"] += 1
            self.recorder.decide(row, "singular", index)
            return
        accepted = outcome in ("accepted", "associated")
        if index is not None and outcome in ("accepted", "gated"):
            self.log_likelihood += _log_likelihood(self.filter)
        if self.calibrator is not None:
            self.calibrator.observe(self.filter)
        if accepted:
            counts["accepted"] += 1
        if outcome != "accepted":
            counts[outcome] += 1
        self.recorder.decide(row, outcome, index if accepted else None)
        if outcome == "ambiguous":
            return  # no evidence either way: neither a refusal nor an acceptance for the loss test
        since = self.monitor.observe(t, accepted, self.filter.last_nis if accepted else None)
        if since is not None:
            self.recorder.lost(t)
            if self.calibrator is not None:
                self.calibrator.drop(self.filter)
            self.filter = None
            self.window.keep_since(since)

    def _try_start(self, t):
        detections = self.initializer.due(self.window)
        if detections is None:
            return
        if self.initializer.identifies(detections):
            start = self.initializer.with_ids(detections)
            if start is not None:
                self._start(*start, t)
        elif not self.search.candidates:
            self.search.spawn(detections.subset(detections.indices < 0), self.initializer.new_filter)

    def _start(self, pose, covariance, t):
        filter = self.initializer.new_filter(pose, covariance)
        if filter is not None:
            self._adopt(filter, t)

    def _adopt(self, filter, t):
        self.filter = filter
        self.search.clear()
        self.monitor.reset()
        self.recorder.started(t)


LIKELIHOOD_CLUTTER = 0.01
"""The share of detections the predictive log-likelihood takes as clutter, uniform over 2π:
log((1 − ε) N(ν; 0, S) + ε / 2π) per identified detection, so that a few wild bearings do
not decide it (odometry delay and model choices compare by it: runtime.localizer.delay)."""


def _log_likelihood(filter):
    """The last update's predictive log-likelihood (its ν²/S and S)."""
    nis, variance = filter.last_nis, filter.last_innovation_variance
    if nis is None or variance is None or not variance > 0.0:
        return 0.0
    density = math.exp(-0.5 * nis) / math.sqrt(2.0 * math.pi * variance)
    return math.log((1.0 - LIKELIHOOD_CLUTTER) * density + LIKELIHOOD_CLUTTER / (2.0 * math.pi))
