"""The recorder: what the localizer reports (docs/localize.md).

``trajectory``: (t, pose (3,) or None, covariance (3, 3) or None, state) per odom row, state
TRACKING or SEARCHING; ``counts`` (COUNTS); ``events``: (t, "start" | "lost"), in the
summary as ``track_events``; with ``record`` the ``decisions`` (row, outcome, landmark
index or None) per detection; ``suspicions`` and ``losses``: (t, pose (3,), covariance
(3, 3)) of the track when the monitor doubted it and when a rival replaced it, before any
inflation (recovery.py). With a ``sink`` the trajectory rows go to it instead of the list
(their pose and covariance as flat floats), and with a ``sink_rows`` too the rows of a run
of odometry taken in one call go to it at once.
"""

import math

import numpy as np

TRACKING = "tracking"
SEARCHING = "searching"

COUNTS = (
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
    "refused",
    "while_searching",
    "skipped_late",
    "skipped_nonfinite",
    "skipped_unknown_id",
    "skipped_implausible",
    "initializations",
    "suspicions",
    "lost",
)


class Recorder:
    """The localizer's output; ``first_pose_time`` the time of the first start (−inf: an
    initial pose, known from the start)."""

    def __init__(self, record=False, sink=None, sink_rows=None):
        self.trajectory = []
        self._sink = sink
        self._sink_rows = sink_rows
        self.tracked_rows = 0  # trajectory rows with a pose (the verdict's tracked share)
        self.counts = dict.fromkeys(COUNTS, 0)
        self.events = []
        self.suspicions = []
        self.losses = []
        self.decisions = [] if record else None
        self.first_pose_time = None

    def row(self, t, filter):
        """The trajectory row at t: filter's pose, or SEARCHING without a filter; kept in
        ``trajectory``, or with a ``sink`` passed to sink(t, pose 3 floats, covariance 9
        floats row-major, state) (the filter's pose_and_covariance_floats; None, None
        while searching) and not kept (a trajectory written as it goes)."""
        if filter is None:
            if self._sink is None:
                self.trajectory.append((t, None, None, SEARCHING))
            else:
                self._sink(t, None, None, SEARCHING)
            return
        self.tracked_rows += 1
        if self._sink is None:
            pose, covariance = filter.pose_and_covariance()
            self.trajectory.append((t, pose, covariance, TRACKING))
        else:
            pose, covariance = filter.pose_and_covariance_floats()
            self._sink(t, pose, covariance, TRACKING)

    def rows(self, states, count, stride):
        """``row`` of the track's filter after each of ``count`` odom rows taken in one
        program call: states ``stride`` floats a row starting with its time, the pose (3)
        and its covariance (9, row-major). With a ``sink_rows`` beside the sink, passed to
        sink_rows(states, count, stride, TRACKING) at once."""
        self.tracked_rows += count
        if self._sink_rows is not None:
            self._sink_rows(states, count, stride, TRACKING)
            return
        for at in range(0, stride * count, stride):
            t, pose, covariance = states[at], states[at + 1 : at + 4], states[at + 4 : at + 13]
            if self._sink is None:
                self.trajectory.append((t, np.array(pose), np.array(covariance).reshape(3, 3), TRACKING))
            else:
                self._sink(t, pose, covariance, TRACKING)

    def decide(self, row, outcome, index):
        """A detection's outcome (kept with ``record``)."""
        if self.decisions is not None:
            self.decisions.append((row, outcome, index))

    def started(self, t):
        """A filter started at t (None: at the initial pose)."""
        self.counts["initializations"] += 1
        if t is not None:
            self.events.append((t, "start"))
            if self.first_pose_time is None:
                self.first_pose_time = t

    def known_from_start(self):
        """An initial pose was given: the first pose is the log's start."""
        self.first_pose_time = -math.inf

    def suspected(self, t, pose, covariance):
        """The track doubted at t, where it was (before any inflation)."""
        self.counts["suspicions"] += 1
        self.events.append((t, "suspicion"))
        self.suspicions.append((t, pose, covariance))

    def lost(self, t, pose, covariance):
        """The track declared lost at t (a rival replaced it), where it was (before any
        inflation)."""
        self.counts["lost"] += 1
        self.events.append((t, "lost"))
        self.losses.append((t, pose, covariance))

    def summary(self, start_time):
        """The counts, the first pose's time after the log's start (start_time), the
        start/suspicion/loss events (``track_events``), and the suspicions and losses
        [{t, pose, covariance}]."""
        found = self.first_pose_time
        if found == -math.inf:
            found = start_time
        return {
            "counts": dict(self.counts),
            "first_pose_after_s": None if found is None else (0.0 if start_time is None else found - start_time),
            "track_events": [{"t": t, "event": kind} for t, kind in self.events],
            "suspicions": _states(self.suspicions),
            "losses": _states(self.losses),
        }


def _states(records):
    return [{"t": t, "pose": pose.tolist(), "covariance": covariance.tolist()} for t, pose, covariance in records]
