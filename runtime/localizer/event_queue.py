"""The event queue: rows checked as they arrive, held, and replayed in time order.

Rows are processed once the newest time stamp seen is ``latency`` seconds past them (buffer
and replay): data in order, or out of order by at most ``latency``, gives exactly the same
operations as a plain loop over the sorted rows. At equal times a detection comes before
the odom row (it belongs to the interval that row ends). The odometry's ``delay`` is added
to each odom row's time as it arrives.

Bad rows: a row that would sort before one already released (time going back by more than
the window), a non-finite value, an odom row turning by π or more, a detection of an id
not on the map, and implausible rows: a bearing outside [−2π, 2π] (degrees, or a corrupt
number) and an odom row moving faster than ``max_speed`` or turning faster than
``max_turn_rate`` over its interval (checked as rows are released, in time order; the first
odom row's interval starts at the log's first row). With ``bad_rows="error"`` the first
raises LocalizerError naming the row; with ``"skip"`` each is skipped and counted
(``skipped_late``, ``skipped_nonfinite``, ``skipped_unknown_id``, ``skipped_implausible``).
Nothing else is dropped. The heap is the localizer's only buffer
of rows.
"""

import heapq
import math
from itertools import repeat
from math import isfinite
from operator import gt, le, mul, sub

_isfinite = math.isfinite
_DETECTION, _ODOM = 0, 1  # sort order at equal times: a detection at t_k belongs to (t_{k-1}, t_k]


class LocalizerError(ValueError):
    """A row the localizer cannot take (bad_rows="error"); the message names the row."""


class EventQueue:
    """odometry(t, Δ 3 floats, row) and detection(t, map index or None, bearing, row) are
    called in time order as rows are released; ``index`` {landmark id: map index};
    ``counts`` the localizer's counts (odom_rows, bearing_rows, skipped_*)."""

    def __init__(self, latency, delay, bad_rows, index, counts, odometry, detection, limits=(math.inf, math.inf)):
        self.latency = float(latency)
        self._max_speed, self._max_turn_rate = (float(v) for v in limits)
        self._previous_odom_t = None
        self.largest_bearing = 0.0  # the largest finite |bearing| added (rad): the verdict's hint at degrees
        self._delay = float(delay)
        self._raise = bad_rows == "error"
        self._index = index
        self._counts = counts
        self._odometry = odometry
        self._detection = detection
        self._heap = []
        self._sequence = 0
        self._newest = -math.inf
        self._last_key = None

    def _bad(self, kind, row, message):
        if self._raise:
            where = f"row {row}" if row is not None else "a row"
            raise LocalizerError(f"{where}: {message}")
        self._counts[kind] += 1

    def add_odometry(self, t, dx, dy, dpsi, row=None):
        """An odom row: the body-frame displacement (dx, dy m, dpsi rad) over the interval
        since the previous odom row, ending at t (s)."""
        at, delta = float(t) + self._delay, (float(dx), float(dy), float(dpsi))
        self._counts["odom_rows"] += 1
        if not (_isfinite(at) and _isfinite(delta[0]) and _isfinite(delta[1]) and _isfinite(delta[2])):
            return self._bad("skipped_nonfinite", row, f"odom row at t={t!r} has a non-finite value {(at, *delta)}")
        if abs(delta[2]) >= math.pi:
            return self._bad("skipped_nonfinite", row, f"odom row at t={t!r}: |dpsi| must be below pi, got {dpsi!r}")
        self._push(at, _ODOM, delta, row)

    def add_bearing(self, t, landmark, bearing, row=None):
        """A detection at t (s): landmark id (None: an unidentified reflector), bearing (rad)
        in the sensor frame."""
        self._counts["bearing_rows"] += 1
        t, bearing = float(t), float(bearing)
        if not (math.isfinite(t) and math.isfinite(bearing)):
            return self._bad("skipped_nonfinite", row, f"bearing row has a non-finite time or bearing ({t}, {bearing})")
        if abs(bearing) > self.largest_bearing:
            self.largest_bearing = abs(bearing)
        if abs(bearing) > 2.0 * math.pi:
            return self._bad(
                "skipped_implausible", row, f"bearing {bearing!r} is outside [-2 pi, 2 pi] rad (in degrees?)"
            )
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
        if t > self._newest:
            self._newest = t
        until, heap = self._newest - self.latency, self._heap
        if not heap and t <= until:  # released as it comes (no latency, in order): the heap is not needed
            self._take(t, kind, payload, row)
            return
        heapq.heappush(heap, (t, kind, self._sequence, payload, row))
        self._sequence += 1
        if heap[0][0] <= until:
            self.release(until)

    def run_release(self, times, deltas, start, stop):
        """Odom rows start .. stop of a run (times, deltas 3 floats a row): their times with
        the delay when every one would be released as it comes (no latency, nothing held,
        in time order) and is good (finite, |dpsi| < pi, plausible): the rows
        ``add_odometry`` would pass on one by one. None otherwise (they go one by one).
        Nothing is changed: ``released`` commits them."""
        if self.latency != 0.0 or self._heap or self._last_key is None:
            return None
        delay = self._delay
        at = times[start:stop] if delay == 0.0 else [t + delay for t in times[start:stop]]
        moves = deltas[3 * start : 3 * stop]
        turns = list(map(abs, moves[2::3]))
        # finite (a sum of finite numbers can only overflow: then one by one, which decides),
        # in time order (a NaN is in no order), turning by less than pi
        if not (isfinite(sum(moves)) and at[0] >= self._last_key[0] and isfinite(at[-1]) and max(turns) < math.pi):
            return None
        if not all(map(le, at, at[1:])):
            return None
        intervals = list(map(sub, at, [self._previous_odom_t, *at[:-1]]))
        if self._max_speed != math.inf:
            limits = map(mul, repeat(self._max_speed), intervals)
            if any(map(gt, map(math.hypot, moves[0::3], moves[1::3]), limits)):
                return None
        if self._max_turn_rate != math.inf and any(map(gt, turns, map(mul, repeat(self._max_turn_rate), intervals))):
            return None
        return at

    def released(self, at, count):
        """The first ``count`` rows of a ``run_release`` were processed (at: their times)."""
        t = at[count - 1]
        self._counts["odom_rows"] += count
        self._last_key = (t, _ODOM)
        self._previous_odom_t = t
        if t > self._newest:
            self._newest = t

    def _plausible(self, t, delta, row):
        """Whether an odom row (released, in time order) moves and turns within the limits
        over its interval since the previous odom row (else a bad row)."""
        dt = t - self._previous_odom_t
        distance, turn = math.hypot(delta[0], delta[1]), abs(delta[2])
        if distance > self._max_speed * dt or turn > self._max_turn_rate * dt:
            self._bad(
                "skipped_implausible",
                row,
                f"odom row at t={t!r} moves {distance:.6g} m and turns {turn:.6g} rad in {dt:.6g} s: faster than "
                f"odometry.max_speed {self._max_speed:g} m/s or max_turn_rate {self._max_turn_rate:g} rad/s",
            )
            return False
        self._previous_odom_t = t
        return True

    def release(self, until=math.inf):
        """Process every held row up to time ``until`` (all of them by default: the end)."""
        heap = self._heap
        while heap and heap[0][0] <= until:
            t, kind, _, payload, row = heapq.heappop(heap)
            self._take(t, kind, payload, row)

    def _take(self, t, kind, payload, row):
        """Process one row released, in time order."""
        if self._last_key is None:
            self._previous_odom_t = t  # the first odom row's interval starts at the log's first row
        self._last_key = (t, kind)
        if kind == _ODOM:
            if self._plausible(t, payload, row):
                self._odometry(t, payload, row)
        else:
            self._detection(t, payload[0], payload[1], row)
