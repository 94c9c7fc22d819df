"""The start-up window: the latest detections with the dead-reckoned odometry at each.

Dead reckoning composes every part of the odometry (O ← O ⊕ Δ) and sums its position
variance (Σxx + Σyy) and heading variance (Σψψ). Each detection is kept with the
reckoning at its time, for ``seconds`` and at most WINDOW_DETECTIONS of them. The start-up
writes detection j relative to the pose P wanted now: the sensor was at P ⊕ Fj,
Fj = (O_now⁻¹ ⊕ O_j) ⊕ mount, with the odometry's variance accumulated since.
"""

from typing import NamedTuple

import numpy as np

from ..association import compose_floats, inverse_floats

WINDOW_DETECTIONS = 60
"""At most this many of the latest detections are kept for the start-up."""


class WindowDetections(NamedTuple):
    """The window's detections as arrays (m,): times, offsets F_j (m, 3), bearings,
    landmark indices (−1: unidentified), the odometry's position and heading variance
    accumulated since each."""

    times: np.ndarray
    offsets: np.ndarray
    bearings: np.ndarray
    indices: np.ndarray
    drift: np.ndarray
    turn: np.ndarray

    def subset(self, mask):
        """The detections where mask is true."""
        return WindowDetections(*(a[mask] for a in self))


class StartWindow:
    """Dead reckoning (``move``) and the window of detections (``add``)."""

    def __init__(self, seconds, mount):
        self.seconds = float(seconds)
        self.mount = mount
        self._entries = []  # (t, odometry pose, landmark index or None, bearing, position variance, heading variance)
        self._pose = (0.0, 0.0, 0.0)
        self._variance = 0.0
        self._heading = 0.0

    def move(self, delta, sigma):
        """A part of the odometry: Δ 3 floats, Σ its covariance's 9 floats."""
        self._pose = compose_floats(self._pose, delta)
        self._variance += sigma[0] + sigma[4]
        self._heading += sigma[8]

    def add(self, t, index, bearing):
        """A detection at t (map index or None); the window drops what is older than
        ``seconds`` or beyond WINDOW_DETECTIONS."""
        entries = self._entries
        entries.append((t, self._pose, index, bearing, self._variance, self._heading))
        while entries and (entries[0][0] < t - self.seconds or len(entries) > WINDOW_DETECTIONS):
            entries.pop(0)

    def keep_since(self, t):
        """Drop the detections before t."""
        self._entries = [entry for entry in self._entries if entry[0] >= t]

    def identified(self):
        """How many of the window's detections have an id."""
        return sum(1 for entry in self._entries if entry[2] is not None)

    def detections(self):
        """WindowDetections of the window now."""
        now_inverse = inverse_floats(self._pose)
        times, offsets, bearings, indices, drift, turn = [], [], [], [], [], []
        for t, pose, index, bearing, variance, heading in self._entries:
            times.append(t)
            offsets.append(compose_floats(compose_floats(now_inverse, pose), self.mount))
            bearings.append(bearing)
            indices.append(-1 if index is None else index)
            drift.append(self._variance - variance)
            turn.append(self._heading - heading)
        return WindowDetections(*(np.array(a) for a in (times, offsets, bearings, indices, drift, turn)))
