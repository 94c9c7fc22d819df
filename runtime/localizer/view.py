"""The sensor's view as the log shows it: where its bearings fall against the configured
field of view (a report, like the bearing noise: nothing in the filter changes).

Every detection's bearing (sensor frame, wrapped to (−π, π]) is counted in a histogram of
BINS equal bins over the circle, so a log of any length costs the same memory. The report
gives the smallest and largest bearing, the quantiles TAIL and 1 − TAIL (the span without
a few wild bearings, to a bin's width), how many bearings fall outside the configured
view ±field_of_view/2, and on each side of a bounded view the part of it that no bearing
reaches (from the edge to the nearest quantile). A side of the view that sees nothing on
a long log says the view is narrower there than configured: an occluded part of the image,
a sensor yawed on its mount, a field of view given too wide. The start-up without ids then
expects landmarks there that can never be seen (MRCLAM run 6's robot 4: bearings from
−0.245 to 0.572 rad against ±0.559, docs/localize.md); detections outside the configured
view say it is given too narrow.
"""

import math

from ...generated.py._helpers import _wrap_angle_float

BINS = 3600
"""Bins over the circle: the quantiles are known to 2π/BINS (1.7 mrad)."""

TAIL = 0.005
"""The quantiles reported beside the extremes: 0.5 % and 99.5 % of the bearings."""

MIN_DETECTIONS = 100
"""Below this many bearings the report names no unseen part of the view (``unseen`` None)."""

UNSEEN_SHARE = 0.1
"""A side of the view counts as unseen (``narrower``) when no quantile reaches this share
of the view's width from its edge."""


class BearingSpan:
    """The bearings of a log against a configured field of view (rad, in (0, 2π]), centred
    on the sensor's x axis."""

    def __init__(self, field_of_view):
        if not (isinstance(field_of_view, (int, float)) and 0.0 < field_of_view <= 2.0 * math.pi + 1e-9):
            raise ValueError(f"field_of_view must be a number in (0, 2 pi] rad, got {field_of_view!r}")
        self.field_of_view = float(field_of_view)
        self._bounded = self.field_of_view < 2.0 * math.pi
        self._counts = [0] * BINS
        self._outside = 0
        self._low = math.inf
        self._high = -math.inf

    def add(self, bearing):
        """One detection's bearing (rad, finite; ValueError otherwise)."""
        if not math.isfinite(bearing):
            raise ValueError(f"a bearing must be finite, got {bearing!r}")
        angle = _wrap_angle_float(float(bearing))
        self._counts[min(int((angle + math.pi) * BINS / (2.0 * math.pi)), BINS - 1)] += 1
        self._low, self._high = min(self._low, angle), max(self._high, angle)
        if self._bounded and abs(angle) > 0.5 * self.field_of_view:
            self._outside += 1

    @property
    def detections(self):
        return sum(self._counts)

    def _quantile(self, share, from_low):
        """The edge of the bin holding the bearing at ``share`` of them, counted from the
        low (the bin's lower edge) or the high end (its upper edge)."""
        wanted, seen = share * self.detections, 0
        order = range(BINS) if from_low else range(BINS - 1, -1, -1)
        for index in order:
            seen += self._counts[index]
            if seen > wanted:
                return -math.pi + 2.0 * math.pi * (index if from_low else index + 1) / BINS
        return math.nan  # unreachable with a detection

    def summary(self):
        """None without a bearing; else {"detections", "min", "max", "quantiles" [TAIL,
        1 − TAIL], "configured" [−fov/2, fov/2] (None: a full circle), "outside" (bearings
        beyond it), "unseen" [right, left] (rad of the view beyond the quantiles; None on a
        full circle or below MIN_DETECTIONS), "narrower" (the sides whose unseen part
        exceeds UNSEEN_SHARE of the view: "right", "left")}."""
        count = self.detections
        if count == 0:
            return None
        low = max(self._quantile(TAIL, True), self._low)
        high = min(self._quantile(TAIL, False), self._high)
        half = 0.5 * self.field_of_view
        unseen, narrower = None, []
        if self._bounded and count >= MIN_DETECTIONS:
            unseen = [max(0.0, low + half), max(0.0, half - high)]
            wide = UNSEEN_SHARE * self.field_of_view
            narrower = [side for side, part in zip(("right", "left"), unseen) if part > wide]
        return {
            "detections": count,
            "min": self._low,
            "max": self._high,
            "quantiles": [low, high],
            "configured": [-half, half] if self._bounded else None,
            "outside": self._outside,
            "unseen": unseen,
            "narrower": narrower,
        }
