"""Feeding a log's rows to a localizer."""

import math
import time

from .rows import OdomRow


def run(localizer, rows, progress=None, total=None):
    """Feed the rows (rows.OdomRow, rows.BearingRow: a list, or any iterable read as it
    goes) to the localizer and finish it; returns events per second. progress(k, total),
    if given, is called about 30 times (total: len(rows) unless given)."""
    if progress is not None and total is None:
        total = len(rows)
    step = max((total or 0) // 30, 1)
    started = time.perf_counter()
    add_odometry, add_bearing = localizer.add_odometry, localizer.add_bearing
    k = -1
    for k, row in enumerate(rows):
        if type(row) is OdomRow:
            add_odometry(*row)  # (t, dx, dy, dpsi, line)
        else:
            add_bearing(row.t, row.landmark, row.bearing, row.line)
        if progress is not None and k % step == 0:
            progress(min(k, total), total)
    localizer.finish()
    seconds = time.perf_counter() - started
    if progress is not None:
        progress(total, total)
    return (k + 1) / seconds if seconds > 0 else math.inf
