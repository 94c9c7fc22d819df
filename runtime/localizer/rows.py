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
