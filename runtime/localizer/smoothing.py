"""The smoothing part: the track's steps recorded for a fixed-interval smoother
(runtime.smoother), and the smoothed trajectory, one row per odom row.

Before each prediction of the track's filter: its state (pose, calibration states) and
joint covariance, as pose_and_covariance and calibration_state give them (for the angular-state
filter the robot pose's marginal, the pose mode's or the triangulated bearings':
docs/localize.md says why the smoother runs in the pose space); after it, the prediction's
Δ, Σ, and with calibration states D = ∂Δ/∂c and their random walk; each detection fused
into it (for an iterated smoother or a batch peer: the landmark, bearing and variance). A
detection fused before the track's first prediction is in its first state. A track ends when the
localizer's filter is no longer the one recorded (a loss, a replacement, the log's end):
its last state closes its segment. Each odom row maps to the entry that holds the state at
its time (the next one recorded for its track), or to none while searching.
"""

import numpy as np

from ..smoother import StepLog, joint_floats, rts
from .recorder import SEARCHING, TRACKING


class Smoothing:
    """A StepLog of the localizer's track and the trajectory rows' entries; landmarks (n, 2)
    the map, mount the sensor's; calibrated: the track's filter may carry calibration states."""

    def __init__(self, landmarks, mount, calibrated=True):
        self.landmarks = landmarks
        self.calibrated = calibrated
        self.log = StepLog(mount)
        self._filter = None  # the filter whose segment is open
        self._opened = 0  # the entry at which it opened
        self._state = None  # its state before the prediction in progress
        self._rows = np.zeros(0, np.int64)
        self._row_count = 0

    def before(self, filter):
        """Before a part of the odometry: the track's filter (or None)."""
        self._follow(filter)
        self._state = None if filter is None else _state(filter, self.calibrated)

    def after(self, delta, sigma, terms=None):
        """After the track's prediction with Δ (3 floats) and Σ (9 floats); ``terms`` (D, Q_c)
        (9 floats each, 3 × 3 padded) when it carried calibration states."""
        if self._state is None:
            return
        if terms is None:
            self.log.step(self._state, delta, sigma)
        else:
            self.log.step(self._state, delta, sigma, *terms)
        self._state = None

    def measured(self, filter, index, bearing):
        """After the track's filter fused a detection of the landmark at map index ``index``."""
        if filter is self._filter and len(self.log) > self._opened:
            self.log.measurement(self.landmarks[index], bearing, filter.bearing_variance)

    def row(self, filter):
        """After an odom row's trajectory row, written with filter (or None)."""
        self._follow(filter)
        if self._row_count == len(self._rows):
            self._rows = np.concatenate([self._rows, np.zeros(max(len(self._rows), 1024), np.int64)])
        self._rows[self._row_count] = -1 if filter is None else len(self.log)
        self._row_count += 1

    def finish(self):
        """The log's end: the open segment closed."""
        self._follow(None)

    def _follow(self, filter):
        if filter is self._filter:
            return
        if self._filter is not None:
            self.log.end(_state(self._filter, self.calibrated))
        self._filter = filter
        self._opened = len(self.log)

    @property
    def entries(self):
        """Per trajectory row so far, the entry holding its state (−1: searching)."""
        return self._rows[: self._row_count]

    def trajectory(self, rows, states=None, covariances=None):
        """The smoothed trajectory: rows (t, pose, covariance, state) like the localizer's
        trajectory (its times), where tracking the entries' smoothed states (rts; or the
        given per-entry states (n, ≥ 3) and covariances (n, ≥ 3, ≥ 3), None: none)."""
        self.finish()
        if len(rows) != self._row_count:
            raise ValueError(f"the trajectory has {len(rows)} rows, the smoothing part mapped {self._row_count}")
        if states is None:
            states, covariances = rts(self.log)
        smoothed = []
        for (t, *_), entry in zip(rows, self.entries.tolist()):
            if entry < 0:
                smoothed.append((t, None, None, SEARCHING))
            else:
                covariance = None if covariances is None else covariances[entry, :3, :3].copy()
                smoothed.append((t, states[entry, :3].copy(), covariance, TRACKING))
        return smoothed


def _state(filter, calibrated):
    """A filter's state now in the StepLog's layout (runtime.smoother.joint_floats); its
    calibration states asked for only when it may carry some."""
    pose, covariance = filter.pose_and_covariance()
    if calibrated:
        values, calibration_covariance, cross = filter.calibration_state()
        if len(values):
            return joint_floats(pose, covariance, (values, calibration_covariance, cross))
    return joint_floats(pose, covariance)
