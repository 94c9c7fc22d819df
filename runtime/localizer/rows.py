"""The rows a localizer takes (what logs.events reads from EVENTS.csv and writes back)."""

from typing import NamedTuple


class OdomRow(NamedTuple):
    """``t,odom,dx,dy,dpsi``: body-frame displacement since the previous odom row."""

    t: float
    dx: float
    dy: float
    dpsi: float
    line: int = 0


class BearingRow(NamedTuple):
    """``t,bearing,ID,bearing[,range]``: a detection in the sensor frame, landmark None when
    the reflector is unidentified."""

    t: float
    landmark: int | None
    bearing: float
    range: float | None = None
    line: int = 0


class OdomRun(NamedTuple):
    """Consecutive odom rows as one item (logs.events.iter_events with runs=True): their
    times, their displacements (dx, dy, dpsi of each in one flat list) and the first's line
    (the others' follow it). The same rows as ``rows()``'s OdomRows."""

    t: list
    delta: list
    line: int = 0

    def rows(self):
        """The OdomRows of the run."""
        delta = self.delta
        return [OdomRow(t, *delta[3 * k : 3 * k + 3], self.line + k) for k, t in enumerate(self.t)]
