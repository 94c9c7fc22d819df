"""The start-up window: the latest detections with the dead-reckoned odometry at each.

Dead reckoning composes every part of the odometry (O ← O ⊕ Δ) and sums its position
variance (Σxx + Σyy) and heading variance (Σψψ). Each detection is kept with the
reckoning at its time, for ``seconds`` and at most WINDOW_DETECTIONS of them. The start-up
writes detection j relative to the pose P wanted now: the sensor was at P ⊕ Fj,
Fj = (O_now⁻¹ ⊕ O_j) ⊕ mount, with the odometry's variance accumulated since. The parts
are composed when the detections are asked for (``detections``: at a start-up attempt),
from the oldest detection kept on, all at once: nothing is composed while a track runs.
"""

from typing import NamedTuple

import numpy as np

from .. import se2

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


def reckoned(parts):
    """The poses (k + 1, 3) O_0 = 0, O_i = O_{i−1} ⊕ Δ_i of displacements (k, 3), heading
    wrapped: each Δ_i turned into the start frame by the generated pose ⊕ (at the heading
    O_{i−1,ψ} = Δ_1ψ + … + Δ_{i−1}ψ), the positions the running sums of those."""
    headings = np.concatenate([[0.0], np.cumsum(parts[:, 2])])
    turned = se2.compose(np.column_stack([np.zeros((len(parts), 2)), headings[:-1]]), parts)
    positions = np.concatenate([np.zeros((1, 2)), np.cumsum(turned[:, :2], axis=0)])
    return np.column_stack([positions, np.concatenate([[0.0], turned[:, 2]])])


class StartWindow:
    """Dead reckoning (``move``) and the window of detections (``add``)."""

    def __init__(self, seconds, mount):
        self.seconds = float(seconds)
        self.mount = mount
        self._entries = []  # (t, parts before it, landmark index or None, bearing, position var., heading var.)
        self._parts = []  # the odometry parts since the oldest detection kept, 3 floats each, flat
        self._dropped = 0  # how many parts came before _parts[0]
        self._variance = 0.0
        self._heading = 0.0

    def move(self, delta, sigma):
        """A part of the odometry: Δ 3 floats, Σ its covariance's 9 floats."""
        self._parts.extend(delta)
        self._variance += sigma[0] + sigma[4]
        self._heading += sigma[8]

    def move_run(self, deltas, states, count, stride):
        """``count`` odometry parts at once: deltas 3 floats each (flat), states ``stride``
        floats each ending with the part's Σxx, Σyy, Σψψ (the filter program's
        predict_odometry): as ``move`` of each."""
        self._parts.extend(deltas[: 3 * count])
        variance, heading = self._variance, self._heading
        for end in range(stride, stride * count + 1, stride):
            variance += states[end - 3] + states[end - 2]
            heading += states[end - 1]
        self._variance, self._heading = variance, heading

    def add(self, t, index, bearing):
        """A detection at t (map index or None); the window drops what is older than
        ``seconds`` or beyond WINDOW_DETECTIONS."""
        entries = self._entries
        entries.append((t, self._dropped + len(self._parts) // 3, index, bearing, self._variance, self._heading))
        while entries and (entries[0][0] < t - self.seconds or len(entries) > WINDOW_DETECTIONS):
            entries.pop(0)
        self._forget()

    def keep_since(self, t):
        """Drop the detections before t."""
        self._entries = [entry for entry in self._entries if entry[0] >= t]
        self._forget()

    def _forget(self):
        """Drop the parts before the oldest detection kept (all of them without one)."""
        first = self._entries[0][1] if self._entries else self._dropped + len(self._parts) // 3
        del self._parts[: 3 * (first - self._dropped)]
        self._dropped = first

    def identified(self):
        """How many of the window's detections have an id."""
        return sum(1 for entry in self._entries if entry[2] is not None)

    def detections(self):
        """WindowDetections of the window now."""
        entries = self._entries
        poses = reckoned(np.array(self._parts, dtype=float).reshape(-1, 3))
        at = poses[[entry[1] - self._dropped for entry in entries]]
        offsets = se2.compose(se2.between(poses[-1], at), np.array(self.mount, dtype=float)).reshape(-1, 3)
        return WindowDetections(
            np.array([entry[0] for entry in entries]),
            offsets,
            np.array([entry[3] for entry in entries]),
            np.array([-1 if entry[2] is None else entry[2] for entry in entries]),
            np.array([self._variance - entry[4] for entry in entries]),
            np.array([self._heading - entry[5] for entry in entries]),
        )
