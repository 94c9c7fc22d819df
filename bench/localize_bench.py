"""Inputs of the `localize` group: a MRCLAM-sized simulated log and the filter calls it
amounts to.

The log (issue 14: "a MRCLAM-sized simulated log"): 887 s, like UTIAS MRCLAM run 6's robot
3, with odom rows at 69 Hz (61 203 rows; MRCLAM's robot 3 has 61 158) and 4.9 detections a
second (4 346; 4 348 there), each of one of 15 landmarks with its id, in a ±32° camera's
field of view, bearing noise 0.007 rad. The robot drives a circle of radius 1.5 m at
0.2 m/s inside a ring of the landmarks at 4–5 m; its odometry rows carry noise drawn from
the localizer's own [odometry] model.

The anchor of each localize row is the same filter making the same calls with nothing
around them (`filter_calls`): every odometry interval already cut at its detections' times
(runtime.localizer.split_interval), one predict per part and one update per detection,
inputs precomputed. The ratio is the localizer's own cost over the filter's.
"""

import math

import numpy as np

from ..runtime import se2
from ..runtime.localizer import (
    BearingRow,
    FilterConfig,
    InitialConfig,
    LocalizerConfig,
    OdometryConfig,
    OdometryNoise,
    OdomRow,
    SensorConfig,
    split_interval,
)
from ..runtime.triangulation import wrap_angle

DURATION = 887.0
ODOM_RATE = 69.0
DETECTION_RATE = 4.9
FIELD_OF_VIEW = 1.117
BEARING_SIGMA = 0.007
GATE = 0.99
ODOMETRY = OdometryConfig(along=1e-3, cross=5e-4, heading=1e-3, heading_per_second=1e-5)
NOISE = OdometryNoise(ODOMETRY)
RADIUS, SPEED = 1.5, 0.2
INITIAL_SIGMA = (0.05, 0.05, 0.02)


def landmarks():
    """(15, 2) landmarks on a ring of radius 4–5 m, and their ids 6–20 (MRCLAM's)."""
    angle = np.linspace(0.0, 2.0 * math.pi, 15, endpoint=False) + 0.1
    ring = 4.0 + 1.0 * (np.arange(15) % 2)
    return np.column_stack([ring * np.cos(angle), ring * np.sin(angle)]), list(range(6, 21))


def _truth(t):
    """The true pose(s) at time(s) t."""
    angle = SPEED / RADIUS * np.asarray(t, dtype=float)
    return np.stack([RADIUS * np.cos(angle), RADIUS * np.sin(angle), wrap_angle(angle + math.pi / 2)], axis=-1)


def mrclam_sized_log(duration=DURATION, seed=14):
    """(rows in time order, initial (pose, covariance)): OdomRow and BearingRow as
    logs.events reads them; the initial pose is the truth with INITIAL_SIGMA."""
    rng = np.random.default_rng(seed)
    xy, ids = landmarks()
    rows = [OdomRow(0.0, 0.0, 0.0, 0.0)]
    times = np.arange(1, int(duration * ODOM_RATE) + 1) / ODOM_RATE
    normal = rng.standard_normal((len(times), 3))
    truth = _truth(np.concatenate([[0.0], times]))
    displacements = se2.between(truth[:-1], truth[1:])
    twists = se2.log(displacements)
    previous = 0.0
    for t, (n0, n1, n2), true, twist in zip(times, normal, displacements.tolist(), twists):
        sigma = NOISE.covariance(twist, t - previous)
        l00 = math.sqrt(sigma[0, 0])  # Σ's Cholesky factor; its xy block has no zero pivot
        l10 = sigma[1, 0] / l00
        l11 = math.sqrt(max(sigma[1, 1] - l10 * l10, 0.0))
        noise = (l00 * n0, l10 * n0 + l11 * n1, math.sqrt(sigma[2, 2]) * n2)
        rows.append(OdomRow(float(t), *(float(v + e) for v, e in zip(true, noise))))
        previous = t
    t = rng.exponential(1.0 / DETECTION_RATE)
    while t < duration:
        pose = _truth(t)
        bearings = wrap_angle(np.arctan2(xy[:, 1] - pose[1], xy[:, 0] - pose[0]) - pose[2])
        visible = np.flatnonzero(np.abs(bearings) <= 0.5 * FIELD_OF_VIEW)
        if len(visible):
            k = int(visible[rng.integers(len(visible))])
            z = float(wrap_angle(bearings[k] + rng.normal(0.0, BEARING_SIGMA)))
            rows.append(BearingRow(float(t), ids[k], z))
        t += rng.exponential(1.0 / DETECTION_RATE)
    rows.sort(key=lambda r: (r.t, type(r) is OdomRow))
    rows = [row._replace(line=k + 1) for k, row in enumerate(rows)]
    initial = (_truth(0.0), np.diag(INITIAL_SIGMA) ** 2)
    return rows, initial


def filter_calls(rows):
    """[("predict", Δ, Σ) | ("update", landmark id, bearing)]: the calls a Localizer with
    latency 0 and an initial pose makes on these time-sorted rows."""
    calls, pending, previous = [], [], None
    for row in rows:
        if type(row) is BearingRow:
            pending.append(row)
            continue
        delta = (row.dx, row.dy, row.dpsi)
        if previous is None:  # detections before the first odom row: the robot still
            calls.extend(("update", d.landmark, d.bearing) for d in pending)
            calls.append(("predict", np.array(delta), NOISE.covariance(se2.log(np.array(delta)), 0.0)))
        else:
            dt = row.t - previous
            fractions = [min(max((d.t - previous) / dt, 0.0), 1.0) if dt > 0 else 1.0 for d in pending]
            parts = split_interval(delta, dt, [s for s in fractions if s < 1.0], NOISE)
            k = 0
            for s, d in zip(fractions, pending):
                if s < 1.0:
                    calls.append(("predict", parts[k][0], parts[k][1]))
                    k += 1
                calls.append(("update", d.landmark, d.bearing))
            calls.extend(("predict", part, covariance) for part, covariance, _ in parts[k:])
        pending, previous = [], row.t
    return calls


def localizer_config(filter, backend):
    """The LocalizerConfig of the log: the filter type and backend, the truth at t = 0 with
    INITIAL_SIGMA as [initial]."""
    return LocalizerConfig(
        filter=FilterConfig(
            type=filter, backend=backend, bearing_sigma=BEARING_SIGMA, gate_probability=GATE, latency=0.0
        ),
        odometry=ODOMETRY,
        sensor=SensorConfig(range=(0.0, 10.0), field_of_view=FIELD_OF_VIEW),
        initial=InitialConfig(pose=tuple(_truth(0.0).tolist()), sigma=INITIAL_SIGMA),
    )


def run_calls(filter, calls):
    """Make the calls on a filter (the anchor of a localize row)."""
    predict, update = filter.predict, filter.update
    for kind, a, b in calls:
        if kind == "predict":
            predict(a, b)
        else:
            update(a, b)
