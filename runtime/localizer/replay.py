"""Feeding a log's rows to a localizer."""

import math
import time

from .rows import OdomRow, OdomRun


def run(localizer, rows, progress=None, total=None):
    """Feed the rows (rows.OdomRow, rows.BearingRow, rows.OdomRun: a list, or any iterable
    read as it goes) to the localizer and finish it; returns events (rows) per second.
    progress(k, total), if given, is called about 30 times (total: len(rows) unless
    given)."""
    if progress is not None and total is None:
        total = len(rows)
    step = max((total or 0) // 30, 1)
    started = time.perf_counter()
    add_odometry, add_bearing, add_run = localizer.add_odometry, localizer.add_bearing, localizer.add_odometry_run
    k, due = 0, 0  # rows taken; the next progress report at
    for row in rows:
        kind = type(row)
        if kind is OdomRow:
            add_odometry(*row)  # (t, dx, dy, dpsi, line)
            k += 1
        elif kind is OdomRun:
            add_run(*row)
            k += len(row.t)
        else:
            add_bearing(row.t, row.landmark, row.bearing, row.line)
            k += 1
        if progress is not None and k > due:
            progress(min(k - 1, total), total)
            due += step * ((k - due - 1) // step + 1)
    localizer.finish()
    seconds = time.perf_counter() - started
    if progress is not None:
        progress(total, total)
    return k / seconds if seconds > 0 else math.inf
